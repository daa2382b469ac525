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


def stability_indicators(curve: dict, size) -> dict:
    """Signs of a numerically sound compression test, from its curve columns.

    * ``max_extent_ratio_elastic``: largest size of the box around all particles during the elastic
      stage (up to the first crack), over the specimen's initial size: 1 + strain when no particle
      leaves, much more when one flies off;
    * ``max_ke_over_work_prepeak``: largest kinetic energy over the work done by the platens, from
      10 % of the peak stress up to the peak (quasi-static loading keeps it small);
    * ``peak_after_elastic``: the peak comes after the elastic window.
    """
    stress = np.asarray(curve["stress_Pa"], float)
    ipeak = int(np.argmax(stress))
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
