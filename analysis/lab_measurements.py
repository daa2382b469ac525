"""Macro-properties from lab-test curves: strain of a particle region, E, ν, peak strength.

Definitions (stated in README):
* axial stress  σ = mean of the two platen (or grip) forces / (w T);
* axial strain  ε_a = platen approach / initial platen distance (compression positive);
* local strains ε_xx, ε_yy: affine fit of the displacements of the particles in the central half
  of the specimen (|y - y_mid| < h/4), i.e. a strain gauge on the specimen's middle;
* E: secant-free linear fit of σ against ε_a over the elastic window;
* ν: -dε_xx/dε_yy, the slope of the lateral against the axial local strain, over the same window;
* elastic window: from the first sample up to the last one before any bond has broken, and
  below 50 % of the peak (elastic constants must come from a stage without cracking; one crack
  already shifts the central gauge's ν); at least three samples are used even if a bond breaks
  earlier, and the record says how many were;
* UCS and TS: the peak stress.
"""
from __future__ import annotations

import numpy as np

WINDOW_HIGH = 0.50
MIN_SAMPLES = 3


def affine_strain(initial_xy, current_xy):
    """(ε_xx, ε_yy) of the best affine map between two sets of particle positions."""
    x0 = np.asarray(initial_xy, float)
    u = np.asarray(current_xy, float) - x0
    design = np.column_stack([np.ones(len(x0)), x0 - x0.mean(axis=0)])
    coef, *_ = np.linalg.lstsq(design, u, rcond=None)
    grad = coef[1:].T          # du_i/dx_j
    return float(grad[0, 0]), float(grad[1, 1])


def elastic_window(stress, cracked_fraction, high=WINDOW_HIGH):
    """Boolean mask of the samples used for E and ν (see the module doc); ``high`` caps the window
    at that fraction of the peak (1 for an elastic-only probe, whose 'peak' is its last sample)."""
    stress = np.asarray(stress, float)
    cracked = np.asarray(cracked_fraction, float)
    ipeak = int(np.argmax(stress))
    mask = np.zeros(len(stress), bool)
    mask[:ipeak + 1] = stress[:ipeak + 1] <= high * stress[ipeak]
    first_cracked = np.nonzero(cracked > 0)[0]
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


def elastic_constants(axial_strain, stress, local_axial, local_lateral, cracked_fraction, high=WINDOW_HIGH):
    """E (Pa) and ν from a compression curve, with the window used."""
    mask = elastic_window(stress, cracked_fraction, high)
    e = slope(np.asarray(axial_strain)[mask], np.asarray(stress)[mask])
    nu = -slope(np.asarray(local_axial)[mask], np.asarray(local_lateral)[mask])
    return {"E": e, "nu": nu, "window_samples": int(mask.sum()),
            "window_stress_Pa": [float(np.min(np.asarray(stress)[mask])), float(np.max(np.asarray(stress)[mask]))]}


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
