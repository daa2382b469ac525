"""Failure envelopes from confined compression peaks: Mohr–Coulomb and Hoek–Brown fits.

Mohr–Coulomb, linear in the principal stresses (compression positive):

    σ1 = σc + q σ3,   q = (1 + sin φ) / (1 - sin φ),   c = σc (1 - sin φ) / (2 cos φ) = σc / (2 √q)

fitted by ordinary least squares (statsmodels); φ and c take their standard errors from q's and
σc's by the delta method (with their covariance), and their 95 % intervals from the interval of q
(monotonic in φ) and the delta-method error of c.

Hoek–Brown for intact rock (Hoek & Brown 1980; Hoek's m_i):

    σ1 = σ3 + σci (m_i σ3 / σci + 1)^0.5

fitted by non-linear least squares on σ1 (scipy.optimize.curve_fit), started from Hoek's own
linearisation (σ1 - σ3)² = m_i σci σ3 + σci²; standard errors from the fit's covariance, 95 %
intervals from Student's t with n - 2 degrees of freedom, R² of σ1.

Only maths here (no I/O): ``fit_mohr_coulomb`` and ``fit_hoek_brown`` take arrays of σ3 and σ1
(MPa) and return plain dicts; ``hoek_brown_sigma1`` and ``mohr_coulomb_sigma1`` evaluate the
envelopes.
"""
from __future__ import annotations

import math

import numpy as np


class EnvelopeError(ValueError):
    """Too few or degenerate points for a fit."""


def _points(sigma3, sigma1):
    s3 = np.asarray(sigma3, float)
    s1 = np.asarray(sigma1, float)
    ok = np.isfinite(s3) & np.isfinite(s1)
    s3, s1 = s3[ok], s1[ok]
    if len(s3) < 3 or len(np.unique(s3)) < 2:
        raise EnvelopeError(f"an envelope needs at least 3 peaks at 2 or more confinements (got {len(s3)} peaks "
                            f"at {len(np.unique(s3))} confinements)")
    return s3, s1


def _t95(dof: int) -> float:
    from scipy import stats
    return float(stats.t.ppf(0.975, max(dof, 1)))


def mohr_coulomb_sigma1(sigma3, sigma_c, q):
    return sigma_c + q * np.asarray(sigma3, float)


def fit_mohr_coulomb(sigma3, sigma1) -> dict:
    """σ1 = σc + q σ3 and what it means: φ (degrees) and c (MPa), with errors and intervals."""
    import statsmodels.api as sm
    s3, s1 = _points(sigma3, sigma1)
    res = sm.OLS(s1, sm.add_constant(s3)).fit()
    (sigma_c, q), cov = res.params, res.cov_params()
    se_c0, se_q = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
    if q <= 1:
        raise EnvelopeError(f"the fitted slope q = {q:.3f} is not above 1: no positive friction angle")
    phi = math.asin((q - 1) / (q + 1))
    dphi_dq = 1.0 / ((q + 1) * math.sqrt(q))           # d/dq asin((q-1)/(q+1))
    c = sigma_c / (2 * math.sqrt(q))
    grad = np.array([1 / (2 * math.sqrt(q)), -sigma_c / (4 * q ** 1.5)])   # dc/d(σc, q)
    se_cohesion = float(math.sqrt(grad @ cov @ grad))
    t = _t95(len(s3) - 2)
    q_lo, q_hi = max(q - t * se_q, 1.0), q + t * se_q
    to_phi = lambda x: math.degrees(math.asin((x - 1) / (x + 1)))
    return {"sigma_c_MPa": float(sigma_c), "sigma_c_se_MPa": se_c0, "q": float(q), "q_se": se_q,
            "q_ci95": [float(q - t * se_q), float(q + t * se_q)],
            "phi_deg": math.degrees(phi), "phi_se_deg": math.degrees(dphi_dq * se_q),
            "phi_ci95_deg": [to_phi(q_lo), to_phi(q_hi)],
            "c_MPa": float(c), "c_se_MPa": se_cohesion, "c_ci95_MPa": [c - t * se_cohesion, c + t * se_cohesion],
            "R2": float(res.rsquared), "n": int(len(s3))}


def hoek_brown_sigma1(sigma3, sigma_ci, m_i):
    s3 = np.asarray(sigma3, float)
    return s3 + sigma_ci * np.sqrt(np.clip(m_i * s3 / sigma_ci + 1.0, 0.0, None))


def fit_hoek_brown(sigma3, sigma1) -> dict:
    """σ1 = σ3 + σci (m_i σ3/σci + 1)^0.5 by non-linear least squares, started from Hoek's linearisation."""
    from scipy.optimize import curve_fit
    s3, s1 = _points(sigma3, sigma1)
    y = (s1 - s3) ** 2
    slope, intercept = np.polyfit(s3, y, 1)
    sigma_ci0 = math.sqrt(intercept) if intercept > 0 else float(np.max(s1 - s3))
    m0 = max(slope / sigma_ci0, 0.1)
    # the start rounded: its last bits (polyfit's least squares, another CPU's BLAS) would otherwise
    # move where the iterations stop within their tolerance (1e-8), and the committed fit with them
    sigma_ci0, m0 = float(f"{sigma_ci0:.8g}"), float(f"{m0:.8g}")
    try:
        (sigma_ci, m_i), cov = curve_fit(hoek_brown_sigma1, s3, s1, p0=(sigma_ci0, m0), maxfev=20000)
    except RuntimeError as err:
        raise EnvelopeError(f"the Hoek-Brown fit did not converge: {err}") from None
    se = np.sqrt(np.diag(cov))
    residual = s1 - hoek_brown_sigma1(s3, sigma_ci, m_i)
    r2 = 1.0 - float(np.sum(residual ** 2)) / float(np.sum((s1 - s1.mean()) ** 2))
    t = _t95(len(s3) - 2)
    return {"sigma_ci_MPa": float(sigma_ci), "sigma_ci_se_MPa": float(se[0]),
            "sigma_ci_ci95_MPa": [float(sigma_ci - t * se[0]), float(sigma_ci + t * se[0])],
            "m_i": float(m_i), "m_i_se": float(se[1]), "m_i_ci95": [float(m_i - t * se[1]), float(m_i + t * se[1])],
            "R2": r2, "rms_residual_MPa": float(np.sqrt(np.mean(residual ** 2))), "n": int(len(s3)),
            "linearised_start": {"sigma_ci_MPa": sigma_ci0, "m_i": m0}}


def confinements(ucs_mpa: float, levels: int = 5, top_fraction: float = 0.5) -> list:
    """``levels`` confining stresses from 0 to ``top_fraction`` of the UCS, evenly spaced and
    rounded to 0.1 MPa (Hoek recommends σ3 up to half σci for the intact envelope)."""
    if not (ucs_mpa > 0 and levels >= 2):
        raise ValueError(f"confinements need a positive UCS and at least 2 levels (UCS={ucs_mpa}, levels={levels})")
    return [round(top_fraction * ucs_mpa * k / (levels - 1), 1) for k in range(levels)]
