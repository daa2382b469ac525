"""Macro-properties from lab-test curves: strain of a particle region, E, ν, peak strength.

Definitions (stated in README):
* axial stress  σ = mean of the two platen (or grip) forces / (w T);
* axial strain  ε_a = platen approach / initial platen distance (compression positive);
* local strains ε_xx, ε_yy: affine fit of the displacements of the particles in the central half
  of the specimen (|y - y_mid| < h/4), i.e. a strain gauge on the specimen's middle;
* E: linear fit of σ against ε_a over the initial (elastic) window (platen strain);
* E_gauge: the same against the central gauge's axial strain -ε_yy;
* ν: -dε_xx/dε_yy, the slope of the lateral against the axial local strain, over the same window;
* initial window: from the first sample up to the last one before the broken bonds exceed
  WINDOW_CRACKED of all bonds (and at least WINDOW_MIN_CRACKS bonds, so that one bond broken
  early, at a stress concentration of the installation, does not cut it short), and below 50 %
  of the peak; at least three samples are used in any case, and the record says how many were;
* E50, ν50 (ISRM's tangent values at 50 % of the strength): the same slopes fitted over the
  pre-peak samples between TANGENT_BAND[0] and TANGENT_BAND[1] of the peak stress;
* UCS and TS: the peak stress; the post-peak modulus is the secant slope from the peak to the
  last sample.
"""
from __future__ import annotations

import numpy as np

WINDOW_HIGH = 0.50
MIN_SAMPLES = 3
WINDOW_CRACKED = 0.002      # broken fraction of the bonds that ends the initial window
WINDOW_MIN_CRACKS = 2       # ... but never fewer broken bonds than this
TANGENT_BAND = (0.40, 0.60)


def affine_strain(initial_xy, current_xy):
    """(ε_xx, ε_yy) of the best affine map between two sets of particle positions."""
    x0 = np.asarray(initial_xy, float)
    u = np.asarray(current_xy, float) - x0
    design = np.column_stack([np.ones(len(x0)), x0 - x0.mean(axis=0)])
    coef, *_ = np.linalg.lstsq(design, u, rcond=None)
    grad = coef[1:].T          # du_i/dx_j
    return float(grad[0, 0]), float(grad[1, 1])


def window_crack_limit(n_bonds: int) -> float:
    """Broken fraction above which the initial window ends (module doc)."""
    return max(WINDOW_CRACKED, WINDOW_MIN_CRACKS / max(int(n_bonds), 1))


def elastic_window(stress, cracked_fraction, high=WINDOW_HIGH, n_bonds=None):
    """Boolean mask of the samples used for E and ν (see the module doc); ``high`` caps the window
    at that fraction of the peak (1 for an elastic-only probe, whose 'peak' is its last sample).
    Without ``n_bonds`` the window ends at the first broken bond."""
    stress = np.asarray(stress, float)
    cracked = np.asarray(cracked_fraction, float)
    ipeak = int(np.argmax(stress))
    mask = np.zeros(len(stress), bool)
    mask[:ipeak + 1] = stress[:ipeak + 1] <= high * stress[ipeak]
    limit = 0.0 if n_bonds is None else window_crack_limit(n_bonds) * (1 + 1e-9)
    first_cracked = np.nonzero(cracked > limit)[0]
    if len(first_cracked):
        mask[first_cracked[0]:] = False
    if mask.sum() < MIN_SAMPLES:  # cracking began at once: the first samples are the best we have
        mask[:] = False
        mask[:min(MIN_SAMPLES, ipeak + 1)] = True
    return mask


def slope(x, y):
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if len(x) < 2 or np.ptp(x) == 0:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0])


def _moduli(mask, axial_strain, stress, local_axial, local_lateral):
    stress = np.asarray(stress, float)[mask]
    return {"E": slope(np.asarray(axial_strain)[mask], stress),
            "E_gauge": slope(-np.asarray(local_axial)[mask], stress),
            "nu": -slope(np.asarray(local_axial)[mask], np.asarray(local_lateral)[mask])}


def elastic_constants(axial_strain, stress, local_axial, local_lateral, cracked_fraction, high=WINDOW_HIGH,
                      n_bonds=None):
    """Initial E (Pa, platens), E_gauge (Pa, central gauge) and ν from a compression curve, with
    the window used (compression positive in ``axial_strain``; local strains signed, so the
    gauge's axial strain is negative in compression)."""
    mask = elastic_window(stress, cracked_fraction, high, n_bonds)
    out = _moduli(mask, axial_strain, stress, local_axial, local_lateral)
    out.update({"window_samples": int(mask.sum()),
                "window_stress_Pa": [float(np.min(np.asarray(stress)[mask])),
                                     float(np.max(np.asarray(stress)[mask]))],
                "window_cracked_fraction": float(np.max(np.asarray(cracked_fraction)[mask]))})
    return out


def tangent_constants(axial_strain, stress, local_axial, local_lateral, band=TANGENT_BAND):
    """E50 (Pa) and ν50: the slopes of the module doc over the pre-peak samples whose stress lies
    in ``band`` of the peak (NaN when fewer than two samples lie there)."""
    stress = np.asarray(stress, float)
    ipeak = int(np.argmax(stress))
    mask = np.zeros(len(stress), bool)
    pre = stress[:ipeak + 1]
    mask[:ipeak + 1] = (pre >= band[0] * stress[ipeak]) & (pre <= band[1] * stress[ipeak])
    out = _moduli(mask, axial_strain, stress, local_axial, local_lateral)
    return {"E50": out["E"], "nu50": out["nu"], "tangent_samples": int(mask.sum())}


def post_peak_modulus(axial_strain, stress) -> float:
    """Secant slope (Pa) from the peak to the last sample; NaN if the curve ends at its peak."""
    stress = np.asarray(stress, float)
    strain = np.asarray(axial_strain, float)
    ipeak = int(np.argmax(stress))
    if ipeak == len(stress) - 1 or strain[-1] == strain[ipeak]:
        return float("nan")
    return float((stress[-1] - stress[ipeak]) / (strain[-1] - strain[ipeak]))


def main_crack_height(crack_y, ymin, ymax, bin_height) -> float:
    """Height of the main crack as a fraction of the specimen's (0 bottom, 1 top): the centre of
    the horizontal band, ``bin_height`` high, that holds the most cracks."""
    y = np.asarray(crack_y, float)
    if len(y) == 0:
        return float("nan")
    bins = max(1, int(round((ymax - ymin) / bin_height)))
    counts, edges = np.histogram(y, bins=bins, range=(ymin, ymax))
    k = int(np.argmax(counts))
    return float((0.5 * (edges[k] + edges[k + 1]) - ymin) / (ymax - ymin))


CONFINEMENT_WINDOW = 0.01   # of the strain at the peak: the span a confinement reading averages over


def confinement_held(checks, strain_at_peak: float, sigma3: float, window: float = CONFINEMENT_WINDOW) -> dict:
    """How well the side walls held σ3 (Pa) from the start of axial loading to the peak.

    ``checks``: (axial strain, wall stress) at every servo check.  The confinement is judged on its
    means over consecutive strain windows of ``window`` times the strain at the peak (a hundred
    readings before the peak, as a lab's pressure gauge averages; a crack that bursts next to a
    wall spikes the wall force for a few steps): their mean, the largest |deviation| from σ3 and
    that in % of σ3 (NaN when σ3 = 0).  The largest deviation of a single check is given beside."""
    held = np.asarray(checks, float).reshape(-1, 2)
    held = held[held[:, 0] <= strain_at_peak]
    nan = float("nan")
    if not len(held):
        return {"confinement_mean": nan, "confinement_max_dev": nan, "confinement_max_instant_dev": nan,
                "max_dev_pct": nan}
    span = window * strain_at_peak if strain_at_peak > 0 else 1.0
    _, index = np.unique(np.floor(held[:, 0] / span), return_inverse=True)
    means = np.bincount(index, weights=held[:, 1]) / np.bincount(index)
    dev = float(np.max(np.abs(means - sigma3)))
    return {"confinement_mean": float(np.mean(held[:, 1])), "confinement_max_dev": dev,
            "confinement_max_instant_dev": float(np.max(np.abs(held[:, 1] - sigma3))),
            "max_dev_pct": 100.0 * dev / sigma3 if sigma3 > 0 else nan}


# A confined specimen can fail, lose a tenth or more of its deviator and then carry more again as a
# confined assembly of broken pieces (w/d 12, σ3 = 10 MPa: q 116 MPa at 0.76 % strain, down to 103,
# then up to 132 at 1.65 %).  The peak of the record is the largest stress, as the lab reports it;
# the first peak is the intact specimen's failure, kept beside it so the envelope can be read both ways.
FIRST_PEAK_DROP = 0.10


def first_peak_index(stress, cracked_fraction, drop: float = FIRST_PEAK_DROP) -> int:
    """Index of the first peak that the stress later falls more than ``drop`` below, with bonds
    broken (a wobble of the elastic stage does not count); the largest stress's if none does."""
    stress = np.asarray(stress, float)
    cracked = np.asarray(cracked_fraction, float)
    best = 0
    for i in range(len(stress)):
        if stress[i] > stress[best]:
            best = i
        elif stress[i] < (1.0 - drop) * stress[best] and cracked[i] > 0:
            return best
    return int(np.argmax(stress)) if len(stress) else 0


def drop_after(stress, index: int) -> float:
    """How far the stress fell below its value at ``index`` afterwards, as a fraction of it (the
    Brazilian split's margin over the SPLIT_DROP that detects it)."""
    stress = np.asarray(stress, float)
    return float(1.0 - np.min(stress[index:]) / stress[index]) if stress[index] > 0 else float("nan")


def dilatancy_onset(volumetric_strain, stress) -> float:
    """Stress where the specimen turns from compaction to dilation before the peak (the largest
    volumetric strain, compression positive; Martin & Chandler's crack-damage stress σ_cd), or
    NaN if it never turns before the last sample given."""
    ev = np.asarray(volumetric_strain, float)
    i = int(np.argmax(ev))
    return float(np.asarray(stress, float)[i]) if 0 < i < len(ev) - 1 else float("nan")


def stability_indicators(curve: dict, size, ipeak: int = None) -> dict:
    """Signs of a numerically sound compression test, from its curve columns.

    * ``max_extent_ratio_elastic``: largest size of the box around all particles during the elastic
      stage (up to the first crack), over the specimen's initial size: 1 + strain when no particle
      leaves, much more when one flies off;
    * ``max_ke_over_work_prepeak``: largest kinetic energy over the work done by the platens, from
      10 % of the peak stress up to the peak (quasi-static loading keeps it small);
    * ``peak_after_elastic``: the peak comes after the elastic window.

    The peak is the largest stress's sample unless ``ipeak`` is given (the Brazilian split).
    """
    stress = np.asarray(curve["stress_Pa"], float)
    ipeak = int(np.argmax(stress)) if ipeak is None else int(ipeak)
    window = elastic_window(stress, curve["cracked_fraction"])
    elastic = np.zeros(len(stress), bool)
    elastic[:int(np.nonzero(window)[0].max()) + 1] = True
    ratio = max(np.max(np.asarray(curve["extent_x_m"])[elastic]) / size[0],
                np.max(np.asarray(curve["extent_y_m"])[elastic]) / size[1])
    pre = np.zeros(len(stress), bool)
    pre[:ipeak + 1] = stress[:ipeak + 1] >= 0.1 * stress[ipeak]
    work = np.asarray(curve["platen_work_J"], float)[pre]
    ke = np.asarray(curve["kinetic_energy_J"], float)[pre]
    return {"max_extent_ratio_elastic": float(ratio),
            "max_ke_over_work_prepeak": float(np.max(ke / np.where(work > 0, work, np.inf))) if pre.any() else float("nan"),
            "peak_after_elastic": bool(ipeak > int(np.nonzero(window)[0].max()))}


def brazilian_tensile_ratio(rho, half_arc_rad: float):
    """The elastic tensile stress across the loaded diameter of a Brazilian disc, as a fraction of
    its value at the centre, at ρ = distance from the centre along that diameter over the radius,
    for a uniform radial pressure over an arc of 2α at each end (Hondros 1959):

        σθ(ρ) ∝ (1 − ρ²) sin 2α / (1 − 2ρ² cos 2α + ρ⁴) − arctan((1 + ρ²)/(1 − ρ²) · tan α)

    (compression positive; the ratio is negative where it is compressive).  For α = 10° (jaws of
    20°) it stays within 4 % of the centre's over
    the central third (ρ ≤ 1/3), falls to 0.88 at ρ = 0.5 and 0.74 at 0.6, and turns compressive at
    ρ ≈ 0.75: the first cracks of a valid test lie where it is high, not only in the central third."""
    rho = np.clip(np.abs(np.asarray(rho, float)), 0.0, 1.0 - 1e-9)
    a = half_arc_rad

    def sigma(r):
        return ((1 - r ** 2) * np.sin(2 * a) / (1 - 2 * r ** 2 * np.cos(2 * a) + r ** 4)
                 - np.arctan((1 + r ** 2) / (1 - r ** 2) * np.tan(a)))
    return sigma(rho) / sigma(0.0)


def first_cracks_stress_ratio(xy, half_arc_rad: float, band: float = 1.0 / 3) -> float:
    """Mean over cracks at (x, y) (in disc radii from the centre, y along the loaded diameter) of
    the elastic tensile stress where each formed over the centre's (``brazilian_tensile_ratio``);
    a crack farther than ``band`` radii from the diameter (D/6) counts 0.  Near 1: the test split
    where the tension is highest; at or below 0: the cracks began by the jaws."""
    if len(xy) == 0:
        return float("nan")
    xy = np.asarray(xy, float)
    ratio = brazilian_tensile_ratio(xy[:, 1], half_arc_rad)
    return float(np.mean(np.where(np.abs(xy[:, 0]) <= band, ratio, 0.0)))


def first_cracks_in_tension_fraction(xy, half_arc_rad: float, threshold: float = 0.5, band: float = 1.0 / 3) -> float:
    """Fraction of the cracks at (x, y) (disc radii, y along the loaded diameter) that formed within
    ``band`` of the diameter where the elastic tension is at least ``threshold`` of the centre's
    (|ρ| ≤ 0.7 or so for 20° jaws).  Unlike the mean ratio above, one seating crack by a jaw, where
    Hondros's stress is strongly compressive, counts as one crack out of place and no more (at w/d 45
    one such crack of ten took the mean ratio from about 0.9 to 0.32)."""
    if len(xy) == 0:
        return float("nan")
    xy = np.asarray(xy, float)
    ratio = brazilian_tensile_ratio(xy[:, 1], half_arc_rad)
    return float(np.mean((np.abs(xy[:, 0]) <= band) & (ratio >= threshold)))


def progress_line(curve: list, step: int, wall_s: float) -> str:
    """One line of a running test's progress for its log (the scenes print it every
    scene_io.PROGRESS_SECONDS of wall time): the step, the last curve sample's strain, stress and
    cracked fraction, and the peak so far.  A test can run for hours (weak-rock sets of the
    regression: over two), and its record is written only at the end."""
    head = f"progress: step {step}, {wall_s / 60:.1f} min"
    if not curve:
        return head + ", no curve sample yet (the specimen is being prepared or confined)"
    last = curve[-1]
    peak = max(curve, key=lambda c: c["stress_Pa"])
    return (head + f", strain {100 * last['axial_strain']:.4f} %, stress {last['stress_Pa'] / 1e6:.3f} MPa"
            f" (peak {peak['stress_Pa'] / 1e6:.3f} MPa at {100 * peak['axial_strain']:.4f} %),"
            f" cracked {100 * last.get('cracked_fraction', 0.0):.2f} % of the bonds")
