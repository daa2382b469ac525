"""Calibrating the failure envelope too: a rock's Hoek–Brown m_i (or Mohr–Coulomb φ) from φb.

No I/O and no YADE here.  The four-property calibration (``inversion``) keeps φb fixed at the
paper's 35°.  When the user gives m_i (``MI=``) or a friction angle (``PHI=``), φb becomes a
calibrated micro-parameter:

first guess   a relationship fitted on real confined runs (``fit_relationship``; the response is
              ln m_i or φ, the candidate regressors tan φb, tan² φb, μ, k* and t/c, each kept only if it earns
              its place, as for Eq 20) is inverted for φb at the other micro-parameters
              (``phi_b_for``), inside the φb range it was fitted on.  Where the relationship kept μ
              (the broken interfaces' friction), μ is the first lever (``levers_for``): the sweep found
              it moves m_i and φ without moving the UCS, so φb keeps the calibration's value (the
              paper's 35°) and the four calibrated properties stay; φb moves only for what μ over
              its fitted range cannot give.  A target outside what both ranges give is refused
              with the reachable range (``check_reachable``).
measurement   every verification adds confined tests at σ3 = CONFINEMENT_FRACTIONS × the target
              UCS on every seed; each seed's UCS peak and its confined peaks give that seed's
              Hoek–Brown m_i and Mohr–Coulomb φ (``achieved``; mean and sd over the seeds).
correction    the measured value over the relationship's prediction at the same micro-parameters
              is a factor for m_i (an offset for φ), the fit's error there; φb is then chosen so that
              factor × relationship gives the target (``correct_phi_b``), and c follows Eq 20 at that
              φb (``inversion.correct``'s ``phi_b``).  Where the factor is 1 this is the first guess.

Units: stresses in MPa, angles in degrees.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from analysis.fits import envelope as env
from analysis.fits.regression import ALPHA, Relationship, backward_elimination, drop_one_tests
from analysis.model import parameters

# σ3 of the confined verification tests, as fractions of the target UCS: with σ3 = 0, three of the
# five levels `make envelope` fits (0 to σci/2, the range Hoek fits m_i on), so that a calibrated m_i
# is the m_i of the rock's envelope.  The model's envelopes are straighter than Hoek–Brown's, so m_i
# depends on the range it is fitted over: on coal's committed envelope (3 seeds) the points at 0,
# 0.125 and 0.25 UCS give m_i 16.3, those at 0, 0.25 and 0.5 give 21.0, all five 21.9; at the sweep's
# base the two-point m_i is 11 to 0.18 UCS, 16 to 0.36, 19 to 0.54.  Levels at 0.1 and 0.25 would
# have calibrated an m_i some 25 % below the one `make envelope` then measures.
CONFINEMENT_FRACTIONS = (0.25, 0.5)
TOLERANCE = {"m_i": ("pct", 10.0), "phi_deg": ("abs", 2.0)}
ALLOWED = {"m_i": (1.0, 60.0), "phi_deg": (5.0, 75.0)}     # what the command line accepts
# tan² φb: whether ln m_i (or φ) curves in tan φb is tested as the other terms are (the partial sweep:
# ln m_i rises by 1.0 per unit of tan φb from 15° to 35°, by 1.4 from 35° to 60°)
CANDIDATE_TERMS = ["tan_phi_b", "tan_phi_b_sq", "mu", "k_star", "t_over_c"]
RESPONSE = {"m_i": "ln_m_i", "phi_deg": "phi_deg"}
MU_DEFAULT = parameters.SPECS["MU"].default     # the broken interfaces' friction where μ is not calibrated


class EnvelopeError(ValueError):
    """An envelope target that is invalid or out of the model's reach: refused before any simulation."""


@dataclass(frozen=True)
class EnvelopeTarget:
    kind: str          # "m_i" or "phi_deg"
    value: float

    def check(self):
        if self.kind not in ALLOWED:
            raise EnvelopeError(f"envelope target {self.kind!r}: must be one of {', '.join(ALLOWED)}")
        lo, hi = ALLOWED[self.kind]
        name = "MI" if self.kind == "m_i" else "PHI"
        if not isinstance(self.value, (int, float)) or not math.isfinite(self.value) or not lo <= self.value <= hi:
            shown = f"{self.value:g}" if isinstance(self.value, (int, float)) else repr(self.value)
            raise EnvelopeError(f"{name}={shown}: must be a number in [{lo:g}, {hi:g}]")
        return self


def confinements(ucs_target_mpa: float) -> list[float]:
    """The confining stresses of a verification (MPa, rounded to 0.1 MPa)."""
    return [round(f * ucs_target_mpa, 1) for f in CONFINEMENT_FRACTIONS]


def regressors(micro: dict) -> dict:
    """The candidate regressors of the relationship at micro-parameters (MU defaults to the scenes' 0.5)."""
    tan = math.tan(math.radians(micro["PHI_B"]))
    return {"tan_phi_b": tan, "tan_phi_b_sq": tan * tan, "mu": float(micro.get("MU", MU_DEFAULT)),
            "k_star": float(micro["K_STAR"]), "t_over_c": float(micro["T_BOND"]) / float(micro["C_BOND"])}


def predict(fit: dict, micro: dict) -> float:
    """m_i (or φ) the fitted relationship gives at micro-parameters."""
    x = regressors(micro)
    coef = fit["coefficients"]
    value = coef["const"]["value"] + sum(coef[t]["value"] * x[t] for t in fit["terms"])
    return math.exp(value) if fit["response"] == "ln_m_i" else value


def phi_b_bounds(fit: dict) -> tuple[float, float]:
    lo, hi = fit["domain"]["PHI_B"]
    return float(lo), float(hi)


def mu_bounds(fit: dict) -> tuple[float, float]:
    lo, hi = fit["domain"]["MU"]
    return float(lo), float(hi)


def mu_is_lever(fit: dict) -> bool:
    """Whether μ can move the envelope: the relationship kept it, over a range of μ."""
    lo, hi = mu_bounds(fit)
    return "mu" in fit["terms"] and hi > lo


PHI_B_TERMS = ("tan_phi_b", "tan_phi_b_sq")
# φb values at which a relationship curved in tan φb is scanned: its extremes and its roots lie
# between neighbours 0.5° apart or closer, well inside what the loop resolves
PHI_B_GRID_STEP = 0.5


def _phi_b_grid(fit: dict) -> np.ndarray:
    lo, hi = phi_b_bounds(fit)
    return np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / PHI_B_GRID_STEP)) + 1))


def _mus(fit: dict, micro: dict) -> tuple:
    """μ at the ends of its range where it is a lever (the relationship is linear in μ), else the micro's."""
    return mu_bounds(fit) if mu_is_lever(fit) else (float(micro.get("MU", MU_DEFAULT)),)


def _points(fit: dict, micro: dict) -> list[dict]:
    """The levers' range as micro-parameters: φb along its grid, μ at its ends where it is a lever."""
    return [dict(micro, PHI_B=float(p), MU=m) for p in _phi_b_grid(fit) for m in _mus(fit, micro)]


def reachable(fit: dict, micro: dict) -> tuple[float, float]:
    """The m_i (or φ) range the relationship gives over its fitted φb range (and μ range, where μ is a
    lever), the other micro-parameters fixed (φb scanned: the relationship may curve in tan φb)."""
    values = sorted(predict(fit, m) for m in _points(fit, micro))
    return values[0], values[-1]


def _ranges_text(fit: dict) -> str:
    p_lo, p_hi = phi_b_bounds(fit)
    text = f"{p_lo:g}° <= phi_b <= {p_hi:g}°"
    if mu_is_lever(fit):
        m_lo, m_hi = mu_bounds(fit)
        text += f" and {m_lo:g} <= mu <= {m_hi:g}"
    return text


def check_reachable(target: EnvelopeTarget, fit: dict, micro: dict, factor: float = 1.0):
    target.check()
    if not any(t in fit["terms"] for t in PHI_B_TERMS) and not mu_is_lever(fit):
        raise EnvelopeError(f"the fitted {target.kind} relationship depends on neither φb nor μ "
                            f"(terms kept: {', '.join(fit['terms']) or 'none'}): they cannot calibrate it")
    lo, hi = reachable(fit, micro)
    lo, hi = _scaled(target.kind, lo, factor), _scaled(target.kind, hi, factor)
    if not lo <= target.value <= hi:
        name = "MI" if target.kind == "m_i" else "PHI"
        raise EnvelopeError(f"{name}={target.value:g}: out of reach; with {_ranges_text(fit)} "
                            f"(the ranges the relationship was fitted on) the model gives "
                            f"{lo:.3g} <= {target.kind} <= {hi:.3g}")


def _scaled(kind, value, factor):
    """A measured misfit applied to a prediction: a factor for m_i, an offset for φ."""
    return value * factor if kind == "m_i" else value + factor - 1.0


def _gap(target: EnvelopeTarget, fit: dict, factor: float):
    return lambda m: _scaled(target.kind, predict(fit, m), factor) - target.value


def _solve_phi_b(target: EnvelopeTarget, fit: dict, micro: dict, factor: float):
    """φb in the fitted range at which (the misfit applied to) the relationship gives the target, the
    others fixed; None if none.  Where the relationship curves so that two φb give it, the one on a
    rising branch (a larger φb giving a larger m_i or φ), the smallest such."""
    f = lambda p: _gap(target, fit, factor)(dict(micro, PHI_B=float(p)))
    grid = _phi_b_grid(fit)
    values = [f(p) for p in grid]
    crossings = [(a, b, fa, fb) for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:])
                 if fa == 0 or fa * fb < 0 or (fb == 0 and b == grid[-1])]
    if not crossings:
        return None
    a, b, fa, fb = next((c for c in crossings if c[3] > c[2]), crossings[0])
    if fa == 0:
        return float(a)
    if fb == 0:
        return float(b)
    return float(brentq(f, a, b, xtol=1e-8))


def _solve_mu(target: EnvelopeTarget, fit: dict, micro: dict, factor: float):
    """μ in its fitted range giving the target at ``micro``'s φb (linear in μ); None if none."""
    f = lambda m: _gap(target, fit, factor)(dict(micro, MU=float(m)))
    lo, hi = mu_bounds(fit)
    f_lo, f_hi = f(lo), f(hi)
    if f_lo == 0:
        return lo
    if f_hi == 0:
        return hi
    if f_lo * f_hi > 0:
        return None
    return float(brentq(f, lo, hi, xtol=1e-10))


def phi_b_for(target: EnvelopeTarget, fit: dict, micro: dict, factor: float = 1.0) -> float:
    """φb at which (the misfit applied to) the relationship gives the target, other micro-parameters fixed."""
    return levers_for(target, fit, micro, factor)["PHI_B"]


def levers_for(target: EnvelopeTarget, fit: dict, micro: dict, factor: float = 1.0, home_phi_b: float | None = None) -> dict:
    """The calibrated levers for the target.  Where the relationship keeps μ: {"PHI_B": home_phi_b
    (the calibration's own φb, the paper's 35° by default; ``micro``'s if not given), "MU": the μ that
    gives the target} where μ over its fitted range reaches it, else {"PHI_B": the φb that gives it,
    "MU": the end of μ's range that comes nearer}.  Where it does not: {"PHI_B": the φb that gives it}.
    μ comes first because the sweep found it moves m_i and φ without moving the UCS (67.3, 67.3 and
    68.5 MPa at μ 0.1, 0.5, 1.0, against 48.5 to 92.7 MPa over φb 0 to 60°): the four calibrated
    properties stay where the four-property calibration put them, and φb keeps the paper's value.
    Refused where both ranges fall short."""
    check_reachable(target, fit, micro, factor)
    if not mu_is_lever(fit):
        return {"PHI_B": _solve_phi_b(target, fit, micro, factor)}
    home = dict(micro, PHI_B=float(micro["PHI_B"] if home_phi_b is None else home_phi_b))
    if not phi_b_bounds(fit)[0] <= home["PHI_B"] <= phi_b_bounds(fit)[1]:
        raise EnvelopeError(f"phi_b {home['PHI_B']:g}°: outside the range the relationship was fitted on ({_ranges_text(fit)})")
    mu = _solve_mu(target, fit, home, factor)
    if mu is not None:
        return {"PHI_B": home["PHI_B"], "MU": mu}
    gap = _gap(target, fit, factor)
    end = min(mu_bounds(fit), key=lambda m: abs(gap(dict(home, MU=m))))
    phi_b = _solve_phi_b(target, fit, dict(micro, MU=end), factor)
    if phi_b is None:
        raise EnvelopeError(f"{target.kind}={target.value:g}: not reached by mu at phi_b {home['PHI_B']:g}°, nor by "
                            f"phi_b at mu {end:g} ({_ranges_text(fit)})")
    return {"PHI_B": phi_b, "MU": end}


def misfit(kind: str, achieved_value: float, predicted_value: float) -> float:
    """What the relationship missed at the verified micro-parameters: measured/predicted for m_i,
    1 + (measured − predicted) for φ (so that ``_scaled`` applies it either way)."""
    if kind == "m_i":
        return achieved_value / predicted_value if predicted_value > 0 else 1.0
    return 1.0 + achieved_value - predicted_value


def correct_phi_b(target: EnvelopeTarget, fit: dict, micro: dict, achieved_value: float) -> float:
    """Next φb from one verification (``correct_levers``' φb)."""
    return correct_levers(target, fit, micro, achieved_value)["PHI_B"]


def correct_levers(target: EnvelopeTarget, fit: dict, micro: dict, achieved_value: float,
                   home_phi_b: float | None = None) -> dict:
    """Next levers (``levers_for``) from one verification: the measured misfit taken out; beyond the
    ranges after the misfit, the point of the ranges nearest the target (the loop decides)."""
    factor = misfit(target.kind, achieved_value, predict(fit, micro))
    try:
        return levers_for(target, fit, micro, factor, home_phi_b)
    except EnvelopeError:
        gap = _gap(target, fit, factor)
        best = min(_points(fit, micro), key=lambda m: abs(gap(m)))
        return {"PHI_B": best["PHI_B"], **({"MU": best["MU"]} if mu_is_lever(fit) else {})}


def error(target: EnvelopeTarget, achieved_value: float) -> float:
    """The error in the tolerance's own terms: % for m_i, degrees for φ."""
    mode, _ = TOLERANCE[target.kind]
    if mode == "pct":
        return 100.0 * (achieved_value - target.value) / target.value
    return achieved_value - target.value


def within_tolerance(target: EnvelopeTarget, achieved_value: float) -> bool:
    return abs(error(target, achieved_value)) <= TOLERANCE[target.kind][1]


def per_seed(ucs_peaks: dict, confined_peaks: dict) -> dict:
    """Each seed's envelope from its own peaks: ``ucs_peaks`` {seed: UCS}, ``confined_peaks``
    {seed: [(σ3, σ1 peak), ...]} (MPa).  Returns {seed: {"m_i", "sigma_ci_MPa", "phi_deg", "c_MPa"}}."""
    out = {}
    for seed, ucs in ucs_peaks.items():
        points = [(0.0, ucs)] + list(confined_peaks.get(seed, []))
        s3 = [p[0] for p in points]
        s1 = [p[1] for p in points]
        hb = env.fit_hoek_brown(s3, s1)
        mc = env.fit_mohr_coulomb(s3, s1)
        out[seed] = {"m_i": hb["m_i"], "sigma_ci_MPa": hb["sigma_ci_MPa"], "phi_deg": mc["phi_deg"],
                     "c_MPa": mc["c_MPa"]}
    return out


def achieved(ucs_peaks: dict, confined_peaks: dict) -> dict:
    """Mean and sd over the seeds of m_i, σci, φ and c (each seed fitted on its own peaks)."""
    seeds = per_seed(ucs_peaks, confined_peaks)
    out = {}
    for key in ("m_i", "sigma_ci_MPa", "phi_deg", "c_MPa"):
        values = [s[key] for s in seeds.values()]
        out[key] = {"mean": float(np.mean(values)), "sd": float(np.std(values, ddof=1)) if len(values) > 1 else 0.0,
                    "values": [float(v) for v in values]}
    return out


def fit_relationship(table, kind: str = "m_i") -> dict:
    """The first-guess relationship of m_i (as ln m_i) or φ on the candidate regressors.

    ``table``: one row per point (pandas DataFrame with PHI_B, MU, K_STAR, T_BOND, C_BOND and the
    point's m_i or phi_deg).  Starts from every candidate term that varies in the data and drops,
    one at a time, those that do not earn their place (F-test at 5 % and AIC, as Eq 20); reports
    coefficients with standard errors and 95 % intervals, R², the drop-one tests of the starting
    form, the leave-one-out error of m_i (or φ) itself, and the fitted domain of φb and μ."""
    import pandas as pd
    tan = np.tan(np.radians(table["PHI_B"].astype(float)))
    d = pd.DataFrame({
        "tan_phi_b": tan, "tan_phi_b_sq": tan ** 2,
        "mu": table["MU"].astype(float) if "MU" in table else MU_DEFAULT,
        "k_star": table["K_STAR"].astype(float),
        "t_over_c": table["T_BOND"].astype(float) / table["C_BOND"].astype(float)})
    values = table[kind].astype(float)
    if (values <= 0).any() and kind == "m_i":
        raise EnvelopeError("m_i must be positive at every point to fit ln m_i")
    d[RESPONSE[kind]] = np.log(values) if kind == "m_i" else values
    terms = [t for t in CANDIDATE_TERMS if d[t].nunique() > 1]
    if len(d) < len(terms) + 3:
        raise EnvelopeError(f"{len(d)} points are too few to fit {len(terms)} terms and test them")
    start = Relationship(kind, RESPONSE[kind], terms).fit(d)
    start_tests = drop_one_tests(d, start)
    chosen, steps = backward_elimination(d, start, dict(start_tests))
    summary = chosen.summary(d)
    summary.pop("paper", None)
    # leave-one-out error of the property itself (for ln m_i, of m_i = exp of the prediction)
    loo_resid = chosen.model.resid / (1.0 - chosen.model.get_influence().hat_matrix_diag)
    if kind == "m_i":
        loo_pred = np.exp(d[RESPONSE[kind]] - loo_resid)
        summary["loo_error_pct"] = float(100 * np.mean(np.abs(loo_pred - values) / values))
    else:
        summary["loo_error_deg"] = float(np.mean(np.abs(loo_resid)))
        summary.pop("loo_error_pct", None)
    summary.update({"starting_form_tests": start_tests, "eliminated": steps, "alpha": ALPHA,
                    "domain": {"PHI_B": [float(table["PHI_B"].min()), float(table["PHI_B"].max())],
                               "MU": [float(d["mu"].min()), float(d["mu"].max())]}})
    return summary
