"""Crack thresholds of a compression test, read from its curve (as a laboratory reads them).

A rock loaded in uniaxial compression passes two thresholds before its peak:

* crack initiation σci: stable cracking starts. A laboratory infers it from the strains (the
  crack volumetric strain or the lateral strain leaving their linear trends); a bonded-particle
  model counts its cracks, so here σci is the axial stress at which the broken bonds first exceed
  ``INITIATION_FRACTION`` of all bonds (the fraction that also ends the elastic window of
  lab_measurements: a few bonds broken at the installation's stress concentrations do not count);
* crack damage σcd: the cracks grow fast enough that the specimen dilates; it is the reversal of
  the volumetric strain.  The specimen is a monolayer moving in its plane, so its volume strain is
  the in-plane area strain, read on the central strain gauge (the particles of the middle half):

      ε_A = ε_a − ε_l,  ε_a = −ε_yy (axial, compression positive),  ε_l = ε_xx (lateral, expansion
      positive),

  which grows while the specimen compacts and falls once it dilates.  σcd is the axial stress at the
  pre-peak maximum of ε_A: there the tangent ratio dε_l/dε_a reaches 1 (the 2D counterpart of
  ν = 0.5 in 3D), so a tangent Poisson's ratio ν50 above 1 places σcd below half the strength.
  (lab_measurements.dilatancy_onset reads it; the confined scene records it on its sides' volumetric
  strain as ``dilatancy_onset_MPa``.)

Both are given as fractions of the peak stress.  Typical laboratory values for brittle rock are
σci ≈ 0.3–0.5 σc and σcd ≈ 0.7–0.9 σc (Martin and Chandler 1994, Lac du Bonnet granite; Hoek and
Martin 2014's review): LAB_RANGES.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.lab.lab_measurements import WINDOW_CRACKED, dilatancy_onset

INITIATION_FRACTION = WINDOW_CRACKED
LAB_RANGES = {"crack_initiation": (0.3, 0.5), "crack_damage": (0.7, 0.9)}
COLUMNS = ("stress_Pa", "local_strain_xx", "local_strain_yy", "cracked_fraction")


class CurveError(ValueError):
    """A curve that cannot give the thresholds (missing columns, no loading)."""


def _pre_peak(curve: pd.DataFrame) -> pd.DataFrame:
    missing = [c for c in COLUMNS if c not in curve.columns]
    if missing:
        raise CurveError(f"curve: missing column(s) {', '.join(missing)} (a compression curve with the "
                         "central gauge's strains is needed)")
    stress = curve["stress_Pa"].to_numpy(float)
    if len(stress) < 3 or not np.nanmax(stress) > 0:
        raise CurveError("curve: fewer than 3 samples or no compressive stress")
    return curve.iloc[: int(np.nanargmax(stress)) + 1]


def area_strain(curve: pd.DataFrame) -> np.ndarray:
    """In-plane volumetric (area) strain of the central gauge, compaction positive."""
    return (-curve["local_strain_yy"] - curve["local_strain_xx"]).to_numpy(float)


def boundary_area_strain(curve: pd.DataFrame) -> np.ndarray:
    """The same area strain read on the boundaries: the platens' axial strain less the relative growth
    of the specimen's width (its particles' extent), as a lab reads it off platens and a chain gauge."""
    width = curve["extent_x_m"].to_numpy(float)
    return curve["axial_strain"].to_numpy(float) - (width / width[0] - 1.0)


def _damage(strain: np.ndarray, stress: np.ndarray) -> float:
    onset = dilatancy_onset(strain, stress)       # NaN when the largest compaction is at an end
    if np.isfinite(onset):
        return float(onset / stress[-1])
    return 1.0 if np.argmax(strain) == len(strain) - 1 else float(stress[0] / stress[-1])


def thresholds(curve: pd.DataFrame, fraction: float = INITIATION_FRACTION) -> dict:
    """σci/σc, σcd/σc and the broken fraction of the bonds at the peak, from one test's curve (and
    σcd/σc read on the boundaries, ``crack_damage_boundary``, where the curve has their columns).

    σci is 1 when the broken bonds never exceed ``fraction`` before the peak; σcd is 1 when the
    specimen compacts up to its peak."""
    pre = _pre_peak(curve)
    stress = pre["stress_Pa"].to_numpy(float)
    peak = stress[-1]
    cracked = pre["cracked_fraction"].to_numpy(float)
    above = np.flatnonzero(cracked > fraction)
    initiation = stress[above[0]] / peak if len(above) else 1.0
    out = {"crack_initiation": float(initiation), "crack_damage": _damage(area_strain(pre), stress),
           "cracked_fraction_at_peak": float(cracked[-1])}
    if {"axial_strain", "extent_x_m"} <= set(pre.columns):
        out["crack_damage_boundary"] = _damage(boundary_area_strain(pre), stress)
    return out


def lab_side(name: str, value: float) -> str:
    """Where a threshold ratio lies against rock's range: "below", "within" or "above"."""
    low, high = LAB_RANGES[name]
    return "below" if value < low else "above" if value > high else "within"
