"""Regressions of the macro-properties on the micro-parameters (Section 4, Eqs 15, 17, 19, 20).

Fit objects do no I/O: ``fit_all(table)`` takes one row per parameter set (k*, E*, t, c, φb and
E, ν, UCS, TS) and returns the fitted relationships; ``main()`` reads
``results/regression/runs.csv`` and writes ``coefficients.json`` (the only input the calibration
reads), figures and ``report.md``.  Where the campaign of an earlier model version is kept
(``results/regression/model_v<N>/runs.csv``, frozen when that version was replaced), the report
sets its fit beside ours and gives each property's shift on the sets both versions ran
(``model_shift.csv``).

Forms, as in the paper:
  Eq 15  ν      = a ln k* + b
  Eq 17  E/E*   = a ln k* + b
  Eq 19  TS/t   = a ln k* + b
  (each also fitted with a curvature term a2 (ln k*)², kept only if it earns its place)
  Eq 20  UCS/c  = a1 k* + a2 tan φb + a3 E*/c + a4 t/c + a0
Eq 20 is fitted only on UCS tests that reached a peak and stayed quasi-static (a test whose
kinetic energy outgrew the platens' work blew up: records.KE_OVER_WORK_LIMIT): a test stopped at MAX_STRAIN before its
stress fell gives a lower bound, not a strength (it happens where c/E* is large, bond strains of
1 % or more, far from real rocks); such sets are listed in the result, and still serve Eqs 15-19.
Every term of Eq 20 is tested (F-test of the nested fit without it, and AIC), starting with the
k* term the paper doubts; terms that do not earn their place are dropped one at a time (backward
elimination) and the form the data support is kept.  Eqs 15, 17 and 19 are tested for curvature
in ln k* (kept if it earns its place) and for the groups the paper leaves out (tan φb, E*/c, t/c),
which are reported but never added: the calibration inverts these three one after the other on
k* alone.  Every relationship reports coefficients with standard errors and 95 % intervals, R²
and the leave-one-out prediction error of the property itself, in percent.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import statsmodels.api as sm

from analysis.campaign import records
from analysis.model import parameters

PAPER = {
    "eq15_nu": {"ln_k_star": 0.155, "const": 0.053, "R2": 0.995},
    "eq17_E": {"ln_k_star": -0.185, "const": 1.151, "R2": 0.991},
    "eq19_TS": {"ln_k_star": -0.035, "const": 0.596, "R2": 0.965},
    "eq20_UCS": {"k_star": -0.056, "tan_phi_b": 0.777, "E_star_over_c": 0.1419, "t_over_c": 2.126, "const": 1.167},
}


def design(table: pd.DataFrame) -> pd.DataFrame:
    """Regressors and responses from the parameter sets (units: GPa, MPa, degrees)."""
    d = pd.DataFrame(index=table.index)
    d["k_star"] = table["K_STAR"].astype(float)
    d["ln_k_star"] = np.log(d["k_star"])
    d["ln_k_star_sq"] = d["ln_k_star"] ** 2     # curvature, tested against the paper's forms
    d["tan_phi_b"] = np.tan(np.radians(table["PHI_B"].astype(float)))
    # the paper's E*/c is E* in GPa over c in MPa (with it, Eq 20 gives its Table 2 UCS of 75 MPa)
    d["E_star_over_c"] = table["E_STAR"].astype(float) / table["C_BOND"].astype(float)
    d["t_over_c"] = table["T_BOND"].astype(float) / table["C_BOND"].astype(float)
    d["nu"] = table["nu"].astype(float)
    d["E_over_E_star"] = table["E_GPa"].astype(float) / table["E_STAR"].astype(float)
    d["TS_over_t"] = table["TS_MPa"].astype(float) / table["T_BOND"].astype(float)
    d["UCS_over_c"] = table["UCS_MPa"].astype(float) / table["C_BOND"].astype(float)
    return d


@dataclass
class Relationship:
    """One fitted relationship: response = sum(coef * term)."""
    name: str
    response: str
    terms: list
    scale: str = ""            # input column the ratio is taken of (E*, t, c), to get the property back
    model: object = field(default=None, repr=False)

    def fit(self, d: pd.DataFrame):
        X = sm.add_constant(d[self.terms], has_constant="add")
        self.model = sm.OLS(d[self.response], X).fit()
        return self

    def predict(self, d: pd.DataFrame) -> np.ndarray:
        X = sm.add_constant(d[self.terms], has_constant="add")
        return np.asarray(self.model.predict(X))

    def loo_error_pct(self, d: pd.DataFrame) -> float:
        """Mean absolute leave-one-out error of the property itself, in % (exact for OLS: the
        left-out residual is e_i / (1 - h_ii)); the property's scale (E*, t, c) cancels."""
        influence = self.model.get_influence()
        loo_residual = self.model.resid / (1.0 - influence.hat_matrix_diag)
        return float(100 * np.mean(np.abs(loo_residual / d[self.response])))

    def summary(self, d: pd.DataFrame) -> dict:
        m = self.model
        ci = m.conf_int(0.05)
        coef = {}
        for term in ["const"] + self.terms:
            coef[term] = {"value": float(m.params[term]), "se": float(m.bse[term]),
                          "ci95": [float(ci.loc[term, 0]), float(ci.loc[term, 1])],
                          "p": float(m.pvalues[term])}
        return {"response": self.response, "terms": self.terms, "coefficients": coef,
                "R2": float(m.rsquared), "n": int(m.nobs), "aic": float(m.aic),
                "loo_error_pct": self.loo_error_pct(d), "paper": PAPER.get(self.name)}


RELATIONSHIPS = ("eq15_nu", "eq17_E", "eq19_TS", "eq20_UCS")
EQ20_TERMS = ["k_star", "tan_phi_b", "E_star_over_c", "t_over_c"]
# the dimensionless groups the paper leaves out of Eqs 15, 17 and 19
OTHER_GROUPS = ["tan_phi_b", "E_star_over_c", "t_over_c"]
ALPHA = 0.05


def drop_one_tests(d: pd.DataFrame, rel: Relationship) -> dict:
    """For each term of a fitted relationship: F-test and AIC of the same fit without it."""
    out = {}
    for term in rel.terms:
        reduced = Relationship(rel.name, rel.response, [t for t in rel.terms if t != term]).fit(d)
        f_value, p_value, _ = rel.model.compare_f_test(reduced.model)
        out[term] = {"F": float(f_value), "p": float(p_value), "aic_with": float(rel.model.aic),
                     "aic_without": float(reduced.model.aic)}
    return out


def earns_its_place(test: dict) -> bool:
    """A term stays if it is significant (F-test, 5 %) and lowers the AIC."""
    return test["p"] < ALPHA and test["aic_with"] < test["aic_without"]


def backward_elimination(d: pd.DataFrame, rel: Relationship, tests: dict = None) -> tuple[Relationship, list]:
    """Start from a fitted form (the paper's) and its drop-one ``tests`` if already made; drop,
    one at a time, the least significant term that does not earn its place.  Returns the kept
    fit and the steps (term dropped, its test)."""
    steps = []
    while rel.terms:
        tests = tests or drop_one_tests(d, rel)
        worst = max(tests, key=lambda t: tests[t]["p"])
        if earns_its_place(tests[worst]):
            break
        steps.append({"dropped": worst, **tests[worst]})
        rel = Relationship(rel.name, rel.response, [t for t in rel.terms if t != worst]).fit(d)
        tests = None
    return rel, steps


def other_groups_test(d: pd.DataFrame, rel: Relationship) -> dict:
    """Does the response depend on the groups the paper's form leaves out?  F-test of the form
    against the form plus OTHER_GROUPS, with the R² and leave-one-out error either would give."""
    wider = Relationship(rel.name, rel.response, rel.terms + OTHER_GROUPS).fit(d)
    f_value, p_value, _ = wider.model.compare_f_test(rel.model)
    return {"groups": OTHER_GROUPS, "F": float(f_value), "p": float(p_value), "supported": bool(p_value < ALPHA),
            "R2_with": float(wider.model.rsquared), "loo_error_pct_with": wider.loo_error_pct(d),
            "coefficients_with": {t: float(wider.model.params[t]) for t in OTHER_GROUPS}}


def curvature_test(d: pd.DataFrame, rel: Relationship) -> tuple[dict, Relationship]:
    """Is the paper's a ln k* + b straight enough?  F-test and AIC of adding (ln k*)²; returns
    the test and the curved fit."""
    curved = Relationship(rel.name, rel.response, rel.terms + ["ln_k_star_sq"]).fit(d)
    test = drop_one_tests(d, curved)["ln_k_star_sq"]
    return dict(test, kept=earns_its_place(test), loo_error_pct_straight=rel.loo_error_pct(d),
                loo_error_pct_curved=curved.loo_error_pct(d)), curved


def k_star_relationship(d: pd.DataFrame, name: str, response: str) -> dict:
    """A relationship of the Eq 15/17/19 kind: ``response`` = a ln k* + b, curved in ln k* if that
    earns its place; the groups the paper leaves out are tested and reported, never added (the
    calibration inverts these relationships on k* alone)."""
    straight = Relationship(name, response, ["ln_k_star"]).fit(d)
    curvature, curved = curvature_test(d, straight)
    rel = curved if curvature["kept"] else straight
    summary = rel.summary(d)
    summary["curvature_test"] = curvature
    summary["other_groups_test"] = other_groups_test(d, rel)
    return summary


def fit_all(table: pd.DataFrame) -> dict:
    d = design(table)
    result = {}
    for name, response in (("eq15_nu", "nu"), ("eq17_E", "E_over_E_star"), ("eq19_TS", "TS_over_t")):
        result[name] = k_star_relationship(d, name, response)
    peaked = reached_peak(table)
    steady = quasi_static(table)
    d20 = d[peaked & steady]
    full = Relationship("eq20_UCS", "UCS_over_c", EQ20_TERMS).fit(d20)
    paper_form_tests = drop_one_tests(d20, full)
    chosen, steps = backward_elimination(d20, full, paper_form_tests)
    summary = chosen.summary(d20)
    summary["excluded_no_peak"] = [str(s) for s in table.index[~peaked]]
    summary["excluded_unstable"] = [str(s) for s in table.index[peaked & ~steady]]
    summary["paper_form_tests"] = paper_form_tests
    summary["eliminated"] = steps
    k_test = summary["paper_form_tests"]["k_star"]
    summary["k_star_test"] = {"F": k_test["F"], "p": k_test["p"], "aic_with_k_star": k_test["aic_with"],
                              "aic_without_k_star": k_test["aic_without"], "k_star_kept": "k_star" in chosen.terms}
    result["eq20_UCS"] = summary
    result["domain"] = domain(table)
    return result


def reached_peak(table: pd.DataFrame) -> pd.Series:
    """Whether each set's UCS test found its peak (False where it stopped at MAX_STRAIN)."""
    if "stopped_by" not in table:
        return pd.Series(True, index=table.index)
    return table["stopped_by"].astype(str).map(records.peak_found)


def quasi_static(table: pd.DataFrame) -> pd.Series:
    """Whether each set's UCS test stayed quasi-static up to its peak (max_ke_over_work_prepeak at
    most records.KE_OVER_WORK_LIMIT; True for records without it)."""
    if "max_ke_over_work_prepeak" not in table:
        return pd.Series(True, index=table.index)
    return table["max_ke_over_work_prepeak"].map(records.quasi_static).astype(bool)


DOMAIN_INPUTS = ("K_STAR", "E_STAR", "T_BOND", "C_BOND", "PHI_B")


def domain(table: pd.DataFrame) -> dict:
    """Smallest and largest value of each micro-parameter among the fitted sets: outside it, a
    first guess is an extrapolation of the fits."""
    return {name: [float(table[name].astype(float).min()), float(table[name].astype(float).max())]
            for name in DOMAIN_INPUTS}


def evaluate(coefficients: dict, name: str, **regressors) -> float:
    """Value of a fitted relationship for given regressors (as in ``design``)."""
    coef = coefficients[name]["coefficients"]
    return coef["const"]["value"] + sum(coef[t]["value"] * regressors[t] for t in coefficients[name]["terms"])


def k_star_regressors(k_star) -> dict:
    """The regressors of Eqs 15, 17, 19 (either form) at a given k*."""
    ln_k = np.log(k_star)
    return {"k_star": k_star, "ln_k_star": ln_k, "ln_k_star_sq": ln_k ** 2}


def chang_misra_nu(k_star):
    """Eq 16: ν = (k* − 1)/(4k* + 1)."""
    k = np.asarray(k_star, float)
    return (k - 1) / (4 * k + 1)


def chang_misra_E_over_E_star(k_star, radius, contacts, kn_over_E_star, volume):
    """Eq 18 divided by E*: E/E* = 2 r² N (kn/E*) / (3V) · (2k* + 3)/(4k* + 1)."""
    k = np.asarray(k_star, float)
    return 2 * radius ** 2 * contacts * kn_over_E_star / (3 * volume) * (2 * k + 3) / (4 * k + 1)


def _plots(table, coefficients, folder):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from analysis.model.flatjoint import THICKNESS
    coefficients = records.steady(coefficients)    # as committed, not the fit's last bits
    d = design(table)
    k = np.linspace(d["k_star"].min(), d["k_star"].max(), 100)
    paper = {"eq15_nu": (0.155, 0.053), "eq17_E": (-0.185, 1.151), "eq19_TS": (-0.035, 0.596)}
    specs = [("eq15_nu", "nu", "ν", "fig9_nu.png"), ("eq17_E", "E_over_E_star", "E/E*", "fig10_E.png"),
             ("eq19_TS", "TS_over_t", "TS/t", "fig11_TS.png")]
    for name, col, label, fname in specs:
        fig, (ax, res) = plt.subplots(1, 2, figsize=(10, 4))
        ax.plot(d["k_star"], d[col], "o", ms=4, label="YADE runs")
        ours = records.steady(evaluate(coefficients, name, **k_star_regressors(k)))
        ax.plot(k, ours, "-", label=f"fit (R² {coefficients[name]['R2']:.3f})")
        a, b = paper[name]
        ax.plot(k, records.steady(a * np.log(k) + b), "--", label="paper (PFC2D)")
        if name == "eq15_nu":
            ax.plot(k, records.steady(chang_misra_nu(k)), ":", label="Chang & Misra Eq 16")
        if name == "eq17_E" and "mean_radius_m" in table:
            r = table["mean_radius_m"].astype(float).mean()
            n_c = table["n_bonds"].astype(float).mean()
            kn = (table["mean_bond_kn_N_per_m"].astype(float) / (table["E_STAR"].astype(float) * 1e9)).mean()
            vol = (table["WIDTH"].astype(float) * table["HEIGHT"].astype(float)).mean() * THICKNESS
            ax.plot(k, records.steady(chang_misra_E_over_E_star(k, r, n_c, kn, vol)), ":", label="Chang & Misra Eq 18")
        ax.set_xlabel("k*")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
        fitted = records.steady(evaluate(coefficients, name, **k_star_regressors(d["k_star"])))
        res.plot(fitted, records.steady(d[col] - fitted), "o", ms=4)
        res.axhline(0, color="k", lw=0.7)
        res.set_xlabel(f"fitted {label}")
        res.set_ylabel("residual")
        fig.tight_layout()
        fig.savefig(os.path.join(folder, fname), dpi=110)
        plt.close(fig)
    fig, (ax, res) = plt.subplots(1, 2, figsize=(10, 4))
    terms = coefficients["eq20_UCS"]["terms"]
    fitted = records.steady(evaluate(coefficients, "eq20_UCS", **{t: d[t] for t in terms}))
    peaked = reached_peak(table)
    ax.plot(d["UCS_over_c"][peaked], fitted[peaked], "o", ms=4, label="fitted sets")
    if (~peaked).any():
        ax.plot(d["UCS_over_c"][~peaked], fitted[~peaked], "o", ms=5, mfc="none",
                label="no peak by MAX_STRAIN (lower bound, not fitted)")
        ax.legend(fontsize=8)
    lim = [d["UCS_over_c"].min(), d["UCS_over_c"].max()]
    ax.plot(lim, lim, "k-", lw=0.7)
    ax.set_xlabel("UCS/c (YADE)")
    ax.set_ylabel("UCS/c (Eq 20 fit)")
    res.plot(fitted[peaked], records.steady(d["UCS_over_c"] - fitted)[peaked], "o", ms=4)
    res.axhline(0, color="k", lw=0.7)
    res.set_xlabel("fitted UCS/c")
    res.set_ylabel("residual")
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "eq20_UCS.png"), dpi=110)
    plt.close(fig)


def paired(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per parameter set: the UCS record's columns plus TS_MPa of its DTT (none from a
    header-only runs.csv, a campaign being re-run)."""
    if runs.empty:
        return pd.DataFrame(columns=list(runs.columns) + ["set"]).set_index("set")
    runs = runs.copy()
    runs["set"] = runs["job"].str.split("_", n=1).str[1]
    ucs = runs[runs["test"] == "uniaxial_compression"].set_index("set")
    dtt = runs[runs["test"] == "direct_tension"].set_index("set")[["TS_MPa"]]
    return ucs.drop(columns=["TS_MPa"], errors="ignore").join(dtt, how="inner")


def campaign_state(n_sets: int, planned: int) -> dict:
    """What the fit rests on: a partial campaign is said so in the coefficients and the report."""
    return {"sets_fitted": int(n_sets), "sets_planned": int(planned), "complete": int(n_sets) >= int(planned)}


def report(coefficients: dict, n_sets: int) -> str:
    state = coefficients["campaign"]
    lines = ["# Regressions of macro-properties on micro-parameters (Section 4)", "",
             f"Made by `make regression` from `results/regression/runs.csv` ({n_sets} parameter sets, "
             "a UCS test and a DTT each, w/d 45). Ours beside the paper's (PFC2D). How many sets the design "
             "needs: [results/regression_design/report.md](../regression_design/report.md).", ""]
    if not state["complete"]:
        lines += [f"**Partial campaign: {state['sets_fitted']} of {state['sets_planned']} sets.** The "
                  "coefficients will move when the rest are in (`make regression` resumes).", ""]
    for name in RELATIONSHIPS:
        fit = coefficients[name]
        lines += [f"## {name}: {fit['response']} on {', '.join(fit['terms'])}", "",
                  "| term | ours | SE | 95 % interval | paper |", "|---|---|---|---|---|"]
        for term, c in fit["coefficients"].items():
            paper = (fit["paper"] or {}).get(term, "")
            lines.append(f"| {term} | {c['value']:.4g} | {c['se']:.2g} | [{c['ci95'][0]:.4g}, {c['ci95'][1]:.4g}] | {paper} |")
        lines += ["", f"R² = {fit['R2']:.4f} (paper {(fit['paper'] or {}).get('R2', '—')}), n = {fit['n']}, "
                  f"leave-one-out error of the property: {fit['loo_error_pct']:.2f} %.", ""]
        if "curvature_test" in fit:
            t = fit["curvature_test"]
            lines += [f"Curvature: adding (ln k*)² gives F = {t['F']:.3g}, p = {t['p']:.3g}, AIC {t['aic_with']:.1f} "
                      f"against {t['aic_without']:.1f}; leave-one-out error {t['loo_error_pct_curved']:.2f} % curved, "
                      f"{t['loo_error_pct_straight']:.2f} % straight: "
                      + ("**kept** (the data do not support the paper's straight line in ln k*)." if t["kept"]
                         else "not kept (the paper's form fits)."), ""]
        if "other_groups_test" in fit:
            t = fit["other_groups_test"]
            verdict = ("they do add to it" if t["supported"] else "they add nothing significant")
            lines += [f"Groups the paper leaves out ({', '.join(t['groups'])}), added to this form: F = {t['F']:.3g}, "
                      f"p = {t['p']:.3g}: {verdict} (R² {t['R2_with']:.4f} with them, leave-one-out error "
                      f"{t['loo_error_pct_with']:.2f} %). They are not added: the calibration inverts "
                      "Eqs 15, 17, 19 in turn on k* alone, and its verification loop corrects what that misses.", ""]
        if fit.get("excluded_no_peak"):
            lines += [f"Not fitted: {', '.join(fit['excluded_no_peak'])}, whose UCS test reached the strain limit "
                      "(MAX_STRAIN) before its stress fell, so their UCS is a lower bound, not a strength "
                      "(large c/E*: bond strains of 1 % or more, unlike any rock; their E, ν and TS serve Eqs 15-19).", ""]
        if fit.get("excluded_unstable"):
            lines += [f"Not fitted: {', '.join(fit['excluded_unstable'])}, whose UCS test was not quasi-static: its "
                      "kinetic energy outgrew the platens' work before the peak "
                      "(energy the loading did not give; the other tests stay near 1e-3), so its UCS is not a strength "
                      "(its E and ν, measured before, and its TS serve Eqs 15-19).", ""]
        if "paper_form_tests" in fit:
            lines += ["Does each term of the paper's form earn its place? (F-test and AIC of the fit without it)", "",
                      "| term | F | p | AIC with | AIC without |", "|---|---|---|---|---|"]
            for term, t in fit["paper_form_tests"].items():
                lines.append(f"| {term} | {t['F']:.3g} | {t['p']:.3g} | {t['aic_with']:.1f} | {t['aic_without']:.1f} |")
            dropped = [s_["dropped"] for s_ in fit["eliminated"]]
            lines += ["", ("Dropped, one at a time (p ≥ 0.05 or no lower AIC): " + ", ".join(dropped) + "."
                           if dropped else "Every term earns its place: the paper's form is kept.")
                      + f" Kept: {', '.join(fit['terms'])}.", ""]
    if "domain" in coefficients:
        lines += ["Fitted on " + ", ".join(f"{k} {lo:.3g}–{hi:.3g}" for k, (lo, hi) in coefficients["domain"].items())
                  + " (GPa, MPa, degrees); a calibration whose first guess falls outside says so.", ""]
    lines += ["![ν](fig9_nu.png) ![E](fig10_E.png) ![TS](fig11_TS.png) ![UCS](eq20_UCS.png)"]
    return "\n".join(lines) + "\n"


SHIFT_PROPERTIES = ("nu", "E_GPa", "TS_MPa", "UCS_MPa")


def earlier_model_runs(folder: str) -> tuple[int, str] | None:
    """(version, path) of the newest earlier model's frozen campaign under ``folder`` (model_v<N>/runs.csv)."""
    for version in range(records.MODEL_VERSION - 1, 0, -1):
        path = os.path.join(folder, f"model_v{version}", "runs.csv")
        if os.path.exists(path):
            return version, path
    return None


def model_shift(now: pd.DataFrame, before: pd.DataFrame) -> pd.DataFrame:
    """Per parameter set run by both model versions (``paired`` tables): each property then and now
    and its change (%).  UCS is compared only where both tests found a quasi-static peak."""
    common = now.index.intersection(before.index)
    out = pd.DataFrame(index=common)
    usable = {"now": reached_peak(now) & quasi_static(now), "before": reached_peak(before) & quasi_static(before)}
    for prop in SHIFT_PROPERTIES:
        a, b = before.loc[common, prop].astype(float), now.loc[common, prop].astype(float)
        if prop == "UCS_MPa":
            ok = usable["now"].reindex(common, fill_value=False) & usable["before"].reindex(common, fill_value=False)
            a, b = a.where(ok), b.where(ok)
        out[f"{prop}_before"], out[f"{prop}_now"] = a, b
        out[f"{prop}_change_pct"] = 100.0 * (b / a - 1.0)
    out.index.name = "set"
    return out.sort_index()


# the tests as a report names them
TEST_NAMES = {"uniaxial_compression": "UCS tests", "direct_tension": "DTTs"}


def loading_changes(now_runs: pd.DataFrame, before_runs: pd.DataFrame) -> list:
    """The loading inputs (parameters.LOADING, PICTURE and VTK aside) that differ between two
    model versions' runs of the campaign, per test: [(test, input, value before, value now)].  A
    loading default changed between the versions (the UCS test's rotational inertia from v2 to v3)
    is part of what the paired shift measures, and the report says so."""
    out = []
    shown = [c for c in parameters.LOADING if c not in ("PICTURE", "VTK")]
    for test in sorted(set(now_runs.get("test", ())) & set(before_runs.get("test", ()))):
        a, b = before_runs[before_runs["test"] == test], now_runs[now_runs["test"] == test]
        for column in [c for c in shown if c in a.columns and c in b.columns]:
            was, is_ = sorted(set(a[column].dropna().astype(float))), sorted(set(b[column].dropna().astype(float)))
            if was != is_:
                out.append((test, column, "/".join(f"{v:g}" for v in was), "/".join(f"{v:g}" for v in is_)))
    return out


def shift_summary(shift: pd.DataFrame) -> pd.DataFrame:
    """Mean, sd, range of each property's paired change (%) over the sets."""
    rows = []
    for prop in SHIFT_PROPERTIES:
        c = shift[f"{prop}_change_pct"].dropna()
        rows.append({"property": prop, "sets": len(c), "mean_pct": c.mean(), "sd_pct": c.std(ddof=1) if len(c) > 1 else float("nan"),
                     "min_pct": c.min(), "max_pct": c.max()})
    return pd.DataFrame(rows).set_index("property")


def comparison_markdown(coefficients: dict, earlier: dict, version: int, shift: pd.DataFrame,
                        loading: list = ()) -> str:
    """The fits of both model versions term by term (with the paper's), and the paired shifts
    (``loading``: loading_changes between the two versions' runs)."""
    lines = [f"## Against model version {version}", "",
             f"The same campaign run with model version {version} (`model_v{version}/runs.csv`, kept when that "
             "version was replaced) and fitted by the same code. Coefficients:", "",
             f"| relationship | term | ours (v{records.MODEL_VERSION}) | v{version} | paper |", "|---|---|---|---|---|"]
    for name in RELATIONSHIPS:
        now, old = coefficients[name]["coefficients"], earlier[name]["coefficients"]
        paper = PAPER.get(name, {})
        for term in list(now) + [t for t in old if t not in now]:
            cell = lambda c, t: f"{c[t]['value']:.4g} ± {c[t]['se']:.2g}" if t in c else "dropped"
            lines.append(f"| {name} | {term} | {cell(now, term)} | {cell(old, term)} | {paper.get(term, '')} |")
        lines.append(f"| {name} | R², leave-one-out error | {coefficients[name]['R2']:.4f}, "
                     f"{coefficients[name]['loo_error_pct']:.2f} % | {earlier[name]['R2']:.4f}, "
                     f"{earlier[name]['loo_error_pct']:.2f} % | {paper.get('R2', '')} |")
    summary = shift_summary(shift)
    if loading:
        changed = "; ".join(f"{TEST_NAMES.get(t, t)}: {c} {was} (v{version}) → {now} (v{records.MODEL_VERSION})"
                            for t, c, was, now in loading)
        same = (f"specimen and loading, except what a loading default changed between the versions ({changed}): "
                "that change is part of the shift")
    else:
        same = "specimen and loading"
    lines += ["", f"Each property's change from v{version} to v{records.MODEL_VERSION} on the same parameter set, "
              f"{same} (%; UCS only where both tests found a quasi-static peak; per set in "
              "`model_shift.csv`):", "",
              "| property | sets | mean | sd | min | max |", "|---|---|---|---|---|---|"]
    for prop, r in summary.iterrows():
        lines.append(f"| {prop} | {int(r['sets'])} | {r['mean_pct']:+.2f} | {r['sd_pct']:.2f} | "
                     f"{r['min_pct']:+.2f} | {r['max_pct']:+.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from analysis.campaign import campaign_tables
    folder = os.path.join(records.REPO, "results", "regression")
    runs = records.read_runs(os.path.join(folder, "runs.csv"))
    table = paired(runs)
    if len(table) < 12:
        print(f"error: {len(table)} complete parameter sets in results/regression/runs.csv; at least 12 are "
              "needed for the fits (run `make regression`)", file=sys.stderr)
        return 2
    coefficients = fit_all(table)
    coefficients["campaign"] = campaign_state(len(table), campaign_tables.REGRESSION_SETS)
    records.write_text(os.path.join(folder, "coefficients.json"), records.fit_json(coefficients))
    _plots(table, coefficients, folder)
    text = report(coefficients, len(table))
    earlier = earlier_model_runs(folder)
    if earlier:
        version, path = earlier
        before_runs = records.read_runs(path)
        before = paired(before_runs)
        shift = model_shift(table, before)
        shift.to_csv(os.path.join(folder, "model_shift.csv"), float_format="%.6g")
        text += "\n" + comparison_markdown(coefficients, fit_all(before), version, shift,
                                           loading_changes(runs, before_runs))
    records.write_text(os.path.join(folder, "report.md"), text)
    for name in RELATIONSHIPS:
        fit = coefficients[name]
        print(f"{name}: R2 {fit['R2']:.4f}, LOO error {fit['loo_error_pct']:.2f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
