"""Calibration maths (Sections 4.5 and 5): from a rock's UCS, TS, E and ν to micro-parameters.

No I/O and no YADE here: ``first_guess`` inverts the fitted relationships in the paper's order
(k* from ν, E* from E and k*, t from TS and k*, c from UCS), ``check_reachable`` refuses targets
the model cannot produce, and ``correct`` turns one verification (mean properties over seeds)
into the next micro-parameters.  Units: UCS, TS, t, c in MPa; E, E* in GPa; φb in degrees.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.optimize import brentq

from analysis.fits.regression import evaluate, k_star_regressors

K_STAR_MAX = 20.0     # the paper: k* should stay below 20 for a realistic ν
K_STAR_MIN = 1.0
TOLERANCE_PCT = {"E_GPa": 2.0, "nu": 2.0, "TS_MPa": 2.0, "UCS_MPa": 3.0}
ELASTIC = ("E_GPa", "nu")   # what an elastic probe measures


class CalibrationError(ValueError):
    """A target the model cannot reach, or an invalid number: refused before any simulation."""


@dataclass(frozen=True)
class Target:
    name: str
    UCS_MPa: float
    TS_MPa: float
    E_GPa: float
    nu: float

    def as_dict(self):
        return {"UCS_MPa": self.UCS_MPa, "TS_MPa": self.TS_MPa, "E_GPa": self.E_GPa, "nu": self.nu}


def at_k_star(coefficients, name: str, k_star: float) -> float:
    """Eq 15, 17 or 19 (straight or curved in ln k*, whichever the fit kept) at k*."""
    return float(evaluate(coefficients, name, **k_star_regressors(k_star)))


def k_star_bounds(coefficients) -> tuple[float, float]:
    """The k* interval the inversion of Eq 15 works on: K_STAR_MIN to K_STAR_MAX, cut at the
    turning point of a curved fit (ν = b + a1 ln k* + a2 ln² k* turns at ln k* = −a1 / 2a2) so
    that ν is monotonic there; of the two branches, the one holding the paper's base k* = 2."""
    coef = coefficients["eq15_nu"]["coefficients"]
    a1 = coef["ln_k_star"]["value"]
    a2 = coef.get("ln_k_star_sq", {}).get("value", 0.0)
    lo, hi = K_STAR_MIN, K_STAR_MAX
    if a2 != 0.0:
        turn = math.exp(-a1 / (2.0 * a2))
        if lo < turn < hi:
            lo, hi = (lo, turn) if turn > 2.0 else (turn, hi)
    return lo, hi


def nu_range(coefficients):
    lo, hi = k_star_bounds(coefficients)
    values = sorted([at_k_star(coefficients, "eq15_nu", lo), at_k_star(coefficients, "eq15_nu", hi)])
    return values[0], values[1]


def validate_target(target: Target):
    for key, value in target.as_dict().items():
        if value is None or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise CalibrationError(f"{key}={value!r}: must be a positive number")
    if target.nu >= 0.5:
        raise CalibrationError(f"nu={target.nu}: must be below 0.5")


def k_star_for(nu, coefficients):
    """k* whose Eq 15 gives ν (ν inside nu_range; a root on the monotonic interval)."""
    lo, hi = k_star_bounds(coefficients)
    return brentq(lambda k: at_k_star(coefficients, "eq15_nu", k) - nu, lo, hi, xtol=1e-10)


def ucs_terms(k_star, phi_b, e_star, t, coefficients):
    """Eq 20 as UCS = A c + B: the slope A (UCS/c part free of c) and the c-free part B (MPa)."""
    fit = coefficients["eq20_UCS"]
    coef = {k: v["value"] for k, v in fit["coefficients"].items()}
    a = coef["const"] + coef.get("k_star", 0.0) * k_star + coef.get("tan_phi_b", 0.0) * math.tan(math.radians(phi_b))
    b = coef.get("E_star_over_c", 0.0) * e_star + coef.get("t_over_c", 0.0) * t
    return a, b


def check_reachable(target: Target, coefficients, phi_b=35.0):
    """Refuse, with the reachable range, what the fitted model cannot produce."""
    validate_target(target)
    lo, hi = nu_range(coefficients)
    if not lo <= target.nu <= hi:
        k_lo, k_hi = k_star_bounds(coefficients)
        raise CalibrationError(f"nu={target.nu}: out of reach; with {k_lo:.3g} <= k* <= {k_hi:.3g} the "
                               f"model gives {lo:.3f} <= nu <= {hi:.3f}")
    guess = first_guess(target, coefficients, phi_b, check=False)
    a, b = ucs_terms(guess["K_STAR"], phi_b, guess["E_STAR"], guess["T_BOND"], coefficients)
    if a <= 0 or guess["C_BOND"] <= 0:
        raise CalibrationError(
            f"UCS_MPa={target.UCS_MPa}: out of reach for TS {target.TS_MPa} MPa and E {target.E_GPa} GPa; "
            f"Eq 20 needs UCS > {b:.1f} MPa (UCS/TS > {b / target.TS_MPa:.1f}) with phi_b {phi_b:g}°")


def first_guess(target: Target, coefficients, phi_b=35.0, check=True) -> dict:
    if check:
        check_reachable(target, coefficients, phi_b)
    k = k_star_for(target.nu, coefficients)
    e_star = target.E_GPa / at_k_star(coefficients, "eq17_E", k)
    return dict(K_STAR=k, E_STAR=e_star, **strength_guess(target, k, e_star, phi_b, coefficients), PHI_B=phi_b)


def strength_guess(target: Target, k_star, e_star, phi_b, coefficients) -> dict:
    """t from TS and k* (Eq 19), then c from UCS (Eq 20): the last two steps of the first guess."""
    t = target.TS_MPa / at_k_star(coefficients, "eq19_TS", k_star)
    a, b = ucs_terms(k_star, phi_b, e_star, t, coefficients)
    c = (target.UCS_MPa - b) / a if a > 0 else float("nan")
    return {"T_BOND": t, "C_BOND": c}


def predict_macro(micro: dict, coefficients) -> dict:
    """The macro-properties the fitted relationships give for micro-parameters (the forward
    model the first guess inverts): ν by Eq 15, E by Eq 17, TS by Eq 19, UCS by Eq 20."""
    k = micro["K_STAR"]
    a, b = ucs_terms(k, micro["PHI_B"], micro["E_STAR"], micro["T_BOND"], coefficients)
    return {"UCS_MPa": a * micro["C_BOND"] + b,
            "TS_MPa": micro["T_BOND"] * at_k_star(coefficients, "eq19_TS", k),
            "E_GPa": micro["E_STAR"] * at_k_star(coefficients, "eq17_E", k),
            "nu": at_k_star(coefficients, "eq15_nu", k)}


def outside_domain(micro: dict, coefficients) -> list[str]:
    """Micro-parameters outside the range the regressions were fitted on (an extrapolation: the
    first guess is rougher there, the verification loop still decides)."""
    out = []
    for name, (lo, hi) in coefficients.get("domain", {}).items():
        if name in micro and not lo <= micro[name] <= hi:
            out.append(f"{name}={micro[name]:.4g} outside the fitted [{lo:.4g}, {hi:.4g}]")
    return out


def errors_pct(target: Target, achieved: dict) -> dict:
    return {k: 100.0 * (achieved[k] - v) / v for k, v in target.as_dict().items()}


def converged(errors: dict, tolerance=TOLERANCE_PCT) -> bool:
    return all(abs(errors[k]) <= tolerance[k] for k in tolerance)


def converged_elastic(errors: dict, tolerance=TOLERANCE_PCT) -> bool:
    return all(abs(errors[k]) <= tolerance[k] for k in ELASTIC)


def _elastic_step(micro: dict, target: Target, achieved: dict, coefficients) -> tuple[float, float]:
    """ν: move k* so that Eq 15 changes by the ν error (for the straight form: ln k* shifted by
    the error over dν/dln k*), within the reachable range; E is proportional to E* at fixed k*
    (Eq 17): scale E* by the E ratio and by the change the k* step makes in E/E*."""
    k_old = micro["K_STAR"]
    lo, hi = nu_range(coefficients)
    wanted = at_k_star(coefficients, "eq15_nu", k_old) + target.nu - achieved["nu"]
    k_new = k_star_for(min(hi, max(lo, wanted)), coefficients)
    ratio_e = at_k_star(coefficients, "eq17_E", k_old) / at_k_star(coefficients, "eq17_E", k_new)
    return k_new, micro["E_STAR"] * target.E_GPa / achieved["E_GPa"] * ratio_e


def correct_elastic(micro: dict, target: Target, achieved: dict, coefficients) -> dict:
    """Next micro-parameters from an elastic probe (E and ν only): k* and E* corrected, t and c
    re-derived from Eqs 19-20 for them (strengths were not measured, so their first guess stands)."""
    k_new, e_star = _elastic_step(micro, target, achieved, coefficients)
    return dict(K_STAR=k_new, E_STAR=e_star, **strength_guess(target, k_new, e_star, micro["PHI_B"], coefficients),
                PHI_B=micro["PHI_B"])


def correct(micro: dict, target: Target, achieved: dict, coefficients, phi_b=None) -> dict:
    """Next micro-parameters from one full verification (UCS test and DTT).

    k* and E* as in ``correct_elastic``; TS is proportional to t at fixed k* (Eq 19): t is scaled
    by the TS ratio and by the change the k* step makes in TS/t.  UCS (the paper's adjustment of c):
    the measured UCS over what Eq 20 predicts for these micro-parameters is a factor f (a size
    effect at a w/d other than the fit's, or the fit's own error); c is then chosen so that
    f x Eq 20 at the new k*, E*, t gives the target.  Where f = 1 this is Eq 20 inverted; a
    systematic misfit is taken out in one step instead of being rediscovered each iteration.
    ``phi_b``: the next φb when it is calibrated too (to the envelope, ``envelope_target``); c is
    then chosen for it.  By default φb stays.
    """
    k_old = micro["K_STAR"]
    phi_b = micro["PHI_B"] if phi_b is None else phi_b
    k_new, e_star = _elastic_step(micro, target, achieved, coefficients)
    ratio_t = at_k_star(coefficients, "eq19_TS", k_old) / at_k_star(coefficients, "eq19_TS", k_new)
    t = micro["T_BOND"] * target.TS_MPa / achieved["TS_MPa"] * ratio_t
    predicted = predict_macro(micro, coefficients)["UCS_MPa"]
    factor = achieved["UCS_MPa"] / predicted if predicted > 0 else 1.0
    slope, rest = ucs_terms(k_new, phi_b, e_star, t, coefficients)
    c = max(0.05 * micro["C_BOND"], (target.UCS_MPa / factor - rest) / slope)
    return {"K_STAR": k_new, "E_STAR": e_star, "T_BOND": t, "C_BOND": c, "PHI_B": phi_b}


def cov_pair_pct(a, b) -> float:
    """The paper's COV of an (experiment, numerical) pair: |a − b| / (√2 · mean(a, b))."""
    return 100.0 * abs(a - b) / (math.sqrt(2) * 0.5 * (a + b))


def r2_eq21(observed, predicted) -> float:
    """Eq 21 as printed: 1 − Σ(obs − pred)² / Σ(obs − mean)², the mean taken of the numerical values."""
    import numpy as np
    obs = np.asarray(observed, float)
    pred = np.asarray(predicted, float)
    return float(1 - np.sum((obs - pred) ** 2) / np.sum((obs - pred.mean()) ** 2))


def aarep_pct(observed, predicted) -> float:
    """Eq 22: mean of |pred − obs| / obs, in %."""
    import numpy as np
    obs = np.asarray(observed, float)
    pred = np.asarray(predicted, float)
    return float(100 * np.mean(np.abs(pred - obs) / obs))
