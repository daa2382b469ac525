"""Where the model starts to crack and to dilate under uniaxial compression, against the lab.

The paper calibrates UCS, TS, E and ν and does not look at the pre-peak cracking, yet it decides
how a calibrated rock bulks in a pillar or a tunnel wall.  This study reads the crack-initiation
and crack-damage thresholds (analysis/lab/crack_thresholds.py) off the UCS curves of the regression
campaign (46 sets spanning k*, E*, t, c, φb at w/d 45), fits how they depend on the
micro-parameters (OLS on k*, t/c and φb) and places each calibrated rock on that fit
(results/calibration/<rock>.json; their own curves are not committed) beside its tangent ν50,
which says on its own which side of half the strength its dilatancy starts.

The Table 4 base's thresholds under the default and under the careful reference loading come from
the UCS runs of ``make cost-accuracy`` (results/cost_accuracy/, its chosen.json).

Writes ``results/crack_thresholds/``: ``thresholds.csv`` (one row per set), ``fit.json``,
``rocks.csv``, ``loading.csv``, ``thresholds.png`` and ``report.md``.
"""
from __future__ import annotations

import glob
import json
import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.fits import regression
from analysis.lab import crack_thresholds as ct
from analysis.reporting import markdown_table, rank_correlation

FOLDER = os.path.join(records.REPO, "results", "crack_thresholds")
SOURCE = os.path.join(records.REPO, "results", "regression")
CALIBRATIONS = os.path.join(records.REPO, "results", "calibration")
ENVELOPES = os.path.join(records.REPO, "results", "envelope")
TERMS = ["K_STAR", "t_over_c", "PHI_B"]
# E* and c set the scale of stiffness and strength; at a given t/c they should not move a ratio of
# stresses: the fit is checked with them added
SCALE_TERMS = ["E_STAR", "C_BOND"]
RESPONSES = ["crack_initiation", "crack_damage"]
LABELS = {"crack_initiation": "σci / σc (broken bonds > 0.2 %)", "crack_damage": "σcd / σc (area-strain reversal)"}


def measure(runs: pd.DataFrame, folder: str) -> pd.DataFrame:
    """One row per UCS test that found its peak quasi-statically: its inputs, E, ν, ν50, UCS and
    the thresholds of its curve."""
    ucs = runs[runs["test"] == "uniaxial_compression"]
    ucs = ucs[regression.reached_peak(ucs) & regression.quasi_static(ucs)]
    rows = []
    for _, r in ucs.iterrows():
        curve = pd.read_csv(os.path.join(folder, "records", r["curve_csv"]))
        rows.append({"job": r["job"], "K_STAR": r["K_STAR"], "E_STAR": r["E_STAR"], "T_BOND": r["T_BOND"],
                     "C_BOND": r["C_BOND"], "t_over_c": r["T_BOND"] / r["C_BOND"], "PHI_B": r["PHI_B"],
                     "UCS_MPa": r["UCS_MPa"], "E_GPa": r["E_GPa"], "nu": r["nu"], "nu50": r["nu50"],
                     **ct.thresholds(curve)})
    return pd.DataFrame(rows).set_index("job").sort_index()


COST_ACCURACY = os.path.join(records.REPO, "results", "cost_accuracy")
THRESHOLDS = ("crack_initiation", "crack_damage", "crack_damage_boundary")


def loading_check(runs: pd.DataFrame, folder: str, chosen: str) -> pd.DataFrame:
    """The thresholds of the Table 4 base at w/d 45 under the careful reference loading and under the
    chosen default (cost_accuracy's UCS runs, same seeds): mean and sd of each, per setting."""
    from analysis.studies import cost_accuracy
    ucs = cost_accuracy.split_jobs(runs[runs["test"] == "uniaxial_compression"])
    ucs = ucs[ucs["setting"].isin([cost_accuracy.REFERENCE, chosen]) & (ucs["WD"].astype(float) == 45.0)]
    rows = [{"setting": r["setting"], "seed": r["seed"],
             **ct.thresholds(pd.read_csv(os.path.join(folder, "records", r["curve_csv"])))}
            for _, r in ucs.iterrows()]
    per = pd.DataFrame(rows).groupby("setting")[list(THRESHOLDS)]
    out = per.mean().join(per.std(ddof=1), rsuffix="_sd").join(per.size().rename("seeds"))
    return out.loc[[cost_accuracy.REFERENCE, chosen]]


def fit(table: pd.DataFrame, response: str, terms=TERMS):
    import statsmodels.api as sm
    X = sm.add_constant(table[terms].astype(float), has_constant="add")
    return sm.OLS(table[response].astype(float), X).fit()


def fits(table: pd.DataFrame) -> dict:
    out = {}
    for response in RESPONSES:
        model = fit(table, response)
        wider = fit(table, response, TERMS + SCALE_TERMS)
        out[response] = {"terms": TERMS, "n": int(model.nobs), "r_squared": float(model.rsquared),
                         "residual_sd": float(np.sqrt(model.scale)),
                         "coefficients": {k: {"value": float(v), "p_value": float(model.pvalues[k])}
                                          for k, v in model.params.items()},
                         "with_scale_terms": {"r_squared": float(wider.rsquared),
                                              "p_values": {k: float(wider.pvalues[k]) for k in SCALE_TERMS}}}
    return out


def predict(fitted: dict, response: str, k_star: float, t_over_c: float, phi_b: float) -> float:
    c = fitted[response]["coefficients"]
    return (c["const"]["value"] + c["K_STAR"]["value"] * k_star + c["t_over_c"]["value"] * t_over_c
            + c["PHI_B"]["value"] * phi_b)


FIT_JSON = os.path.join(FOLDER, "fit.json")


def early_dilatancy(micro: dict, fit_path: str = FIT_JSON) -> float | None:
    """σcd/σc the committed fit gives for micro-parameters (K_STAR, T_BOND, C_BOND, PHI_B; the
    Table 4 base's for those left out) when it lies below the lab's range, else None (also when no
    fit is committed)."""
    if not os.path.exists(fit_path):
        return None
    from analysis.model import parameters
    base = parameters.defaults("ucs")
    value = {k: float(micro.get(k, base[k])) for k in ("K_STAR", "T_BOND", "C_BOND", "PHI_B")}
    with open(fit_path) as f:
        fitted = json.load(f)
    ratio = predict(fitted, "crack_damage", value["K_STAR"], value["T_BOND"] / value["C_BOND"], value["PHI_B"])
    return ratio if ratio < ct.LAB_RANGES["crack_damage"][0] else None


def k_star_limit(fitted: dict, response: str, level: float, t_over_c: float, phi_b: float) -> float:
    """The k* above which the fitted ratio falls below ``level`` at a given t/c and φb."""
    c = fitted[response]["coefficients"]
    rest = c["const"]["value"] + c["t_over_c"]["value"] * t_over_c + c["PHI_B"]["value"] * phi_b
    return float((level - rest) / c["K_STAR"]["value"])


def nu50_agreement(table: pd.DataFrame) -> dict:
    """How often ν50 > 1 goes with σcd below half the strength (the definition's consequence, blurred
    by ν50's 40-60 % band)."""
    same = (table["nu50"] > 1.0) == (table["crack_damage"] < 0.5)
    return {"agree": int(same.sum()), "of": int(len(table)),
            "disagree_jobs": sorted(table.index[~same].tolist())}


def calibrated_rocks(fitted: dict, folder: str = CALIBRATIONS, envelopes: str = ENVELOPES) -> pd.DataFrame:
    """Each rock calibrated on the current model (results/calibration/<rock>.json: not a variant
    such as <rock>_brazilian.json, the TS read as a BTS), placed on the fits, with its measured ν50
    and, where its envelope is committed, the thresholds of that envelope's unconfined runs."""
    rows = []
    for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
        with open(path) as f:
            result = json.load(f)
        if "micro_parameters" not in result or not records.current(result) \
                or os.path.basename(path) != f"{result.get('rock')}.json":
            continue
        micro = result["micro_parameters"]
        tc = micro["T_BOND"] / micro["C_BOND"]
        row = {"rock": result["rock"], "K_STAR": micro["K_STAR"], "t_over_c": tc, "PHI_B": micro["PHI_B"],
               "wd": result.get("wd")}
        for response in RESPONSES:
            row[response + "_fit"] = predict(fitted, response, micro["K_STAR"], tc, micro["PHI_B"])
        moduli = result.get("moduli") or {}
        row["nu"] = moduli.get("nu", {}).get("mean", np.nan)
        row["nu50"] = moduli.get("nu50", {}).get("mean", np.nan)
        row.update(envelope_unconfined(result["rock"], micro, envelopes))
        rows.append(row)
    return pd.DataFrame(rows).set_index("rock") if rows else pd.DataFrame()


MEASURED = {"crack_initiation": "crack_initiation_measured", "crack_damage": "crack_damage_measured"}


def envelope_unconfined(rock: str, micro: dict, folder: str = ENVELOPES) -> dict:
    """The rock's own σci/σc and σcd/σc, read off the unconfined runs of its envelope (``make envelope``:
    results/envelope/<rock>.json and its committed curves, the calibration's verification curves are
    not committed) when that envelope is current and of these very micro-parameters; NaN otherwise.
    Its w/d (``measured_wd``) is the envelope's, not the calibration's."""
    none = {**{v: np.nan for v in MEASURED.values()}, "measured_seeds": 0, "measured_wd": np.nan}
    path = os.path.join(folder, f"{rock}.json")
    if not os.path.exists(path):
        return none
    with open(path) as f:
        env = json.load(f)
    same = set(env.get("micro_parameters", {})) >= set(micro) and all(
        np.isclose(float(env["micro_parameters"][k]), float(v), rtol=1e-9) for k, v in micro.items())
    runs_csv = os.path.join(folder, rock, "runs.csv")
    if not (same and records.current(env) and os.path.exists(runs_csv)):
        return none
    runs = records.read_runs(runs_csv)
    unconfined = runs[(runs["SIGMA3"].astype(float) == 0.0) & regression.reached_peak(runs)]
    found = [ct.thresholds(pd.read_csv(os.path.join(folder, rock, "records", c))) for c in unconfined["curve_csv"]]
    if not found:
        return none
    return {**{v: float(np.mean([t[k] for t in found])) for k, v in MEASURED.items()},
            "measured_seeds": len(found), "measured_wd": float(env["wd"])}


def plot(table: pd.DataFrame, rocks: pd.DataFrame, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    table, rocks = records.steady(table), records.steady(rocks)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), sharey=True, layout="constrained")
    for ax, response in zip(axes, RESPONSES):
        low, high = ct.LAB_RANGES[response]
        ax.axhspan(low, high, color="0.85", label="typical lab range")
        points = ax.scatter(table["K_STAR"], table[response], c=table["t_over_c"], cmap="viridis", s=22,
                            vmin=0.0, vmax=0.5, label="regression sets (w/d 45)")
        if len(rocks):
            ax.scatter(rocks["K_STAR"], rocks[response + "_fit"], marker="*", s=140, color="C3",
                       edgecolor="k", linewidth=0.5, zorder=3, label="rocks, by the fit")
            for rock, r in rocks.iterrows():
                ax.annotate(rock, (r["K_STAR"], r[response + "_fit"]), fontsize=7, xytext=(4, 4),
                            textcoords="offset points")
            seen = rocks[rocks["measured_seeds"] > 0] if "measured_seeds" in rocks else rocks.iloc[:0]
            if len(seen):
                ax.scatter(seen["K_STAR"], seen[MEASURED[response]], marker="D", s=40, facecolor="none",
                           edgecolor="C3", zorder=3, label="rocks, their envelope's σ3 = 0")
        ax.set_xlabel("k* = kn / ks")
        ax.set_ylabel(LABELS[response])
        ax.set_ylim(0, 1.05)
    # one legend where no set lies (high k*, late thresholds); lower left hid the sets of high k*
    axes[1].legend(fontsize=7, loc="upper right", bbox_to_anchor=(1.0, 0.76))
    fig.colorbar(points, ax=axes, label="t / c")
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


NAMES = {"K_STAR": "k*", "t_over_c": "t/c", "PHI_B": "φb"}


def effects(table: pd.DataFrame, fitted_response: dict) -> list:
    """(name, change of the fitted ratio from the smallest to the largest sampled value) per term."""
    c = fitted_response["coefficients"]
    return [(NAMES[t], c[t]["value"] * float(table[t].max() - table[t].min())) for t in TERMS]


def _band(table: pd.DataFrame, response: str) -> str:
    low, high = ct.LAB_RANGES[response]
    sides = table[response].map(lambda v: ct.lab_side(response, v))
    return (f"{int((sides == 'below').sum())} below, {int((sides == 'within').sum())} within and "
            f"{int((sides == 'above').sum())} above the lab's {low:g}–{high:g}")


def loading_lines(check: pd.DataFrame) -> list[str]:
    ref, chosen = check.index[0], check.index[1]

    def pair(name):
        return " against ".join(f"{check.loc[s, name]:.3f} ± {check.loc[s, name + '_sd']:.3f}" for s in (chosen, ref))
    from analysis.model import parameters
    base = parameters.defaults("ucs")

    def scatter(name):
        diff = check.loc[chosen, name] - check.loc[ref, name]
        se = np.hypot(check.loc[chosen, name + "_sd"], check.loc[ref, name + "_sd"]) / np.sqrt(check.loc[ref, "seeds"])
        return f"{diff:+.3f}, " + ("within" if abs(diff) <= 2 * se else "beyond") + " twice the seeds' standard error"

    def where(name):
        return ct.lab_side(name, check.loc[ref, name])
    return [f"- At the Table 4 base (k* {base['K_STAR']:g}, t/c {base['T_BOND'] / base['C_BOND']:g}; w/d 45, "
            f"{int(check.loc[ref, 'seeds'])} seeds, `make cost-accuracy`'s records) the default loading (`{chosen}`) "
            f"gives σci/σc {pair('crack_initiation')} and σcd/σc {pair('crack_damage')} under the careful `{ref}` "
            f"loading ({scatter('crack_initiation')} and {scatter('crack_damage')}). The base's σci is {where('crack_initiation')} "
            f"the lab's range and its σcd {where('crack_damage')} it."]


def measured_says(rock: pd.Series) -> str:
    """The envelope's measurement beside the fit's, in words ('' without one)."""
    if not rock.get("measured_seeds", 0):
        return ""
    fit, seen = rock["crack_damage_fit"], rock["crack_damage_measured"]
    return (f"; measured on its envelope's {int(rock['measured_seeds'])} unconfined runs (w/d {rock['measured_wd']:g}): "
            f"σcd {seen:.2f} σc ({seen - fit:+.2f} from the fit, {ct.lab_side('crack_damage', seen)} the lab's range), "
            f"σci {rock['crack_initiation_measured']:.2f} σc")


def report(table: pd.DataFrame, fitted: dict, rocks: pd.DataFrame, check: pd.DataFrame = None) -> str:
    agree = nu50_agreement(table)
    cd, ci = fitted["crack_damage"], fitted["crack_initiation"]
    low_k = table[table["K_STAR"] < 3.0]
    high_k = table[table["K_STAR"] >= 5.0]
    limits = {tc: k_star_limit(fitted, "crack_damage", ct.LAB_RANGES["crack_damage"][0], tc, 35.0)
              for tc in (0.1, 0.25, 0.4)}

    def coef_line(f):
        c = f["coefficients"]
        return (f"{c['const']['value']:.3f} {c['K_STAR']['value']:+.4f} k* {c['t_over_c']['value']:+.3f} t/c "
                f"{c['PHI_B']['value']:+.5f} φb  (R² {f['r_squared']:.3f}, residual sd {f['residual_sd']:.3f}, "
                f"n {f['n']}; adding E* and c: R² {f['with_scale_terms']['r_squared']:.3f}, p "
                + ", ".join(f"{k} {v:.2f}" for k, v in f["with_scale_terms"]["p_values"].items()) + ")")

    lines = [f"# Crack initiation and crack damage in uniaxial compression (model version {records.MODEL_VERSION})", "",
             "Made by `make crack-thresholds` from the UCS records of the regression campaign "
             "(`results/regression/records/`) and the calibrated rocks (`results/calibration/<rock>.json`). "
             "σci: the axial stress at which the broken bonds first exceed "
             f"{100 * ct.INITIATION_FRACTION:g} % of all bonds; σcd: the axial stress at the pre-peak maximum of "
             "the central gauge's area strain (the specimen starts to dilate; in the plane this is where the "
             "tangent ratio dε_l/dε_a reaches 1). Both as fractions of the peak σc. Lab values for brittle rock: "
             f"σci ≈ {ct.LAB_RANGES['crack_initiation'][0]:g}–{ct.LAB_RANGES['crack_initiation'][1]:g} σc, "
             f"σcd ≈ {ct.LAB_RANGES['crack_damage'][0]:g}–{ct.LAB_RANGES['crack_damage'][1]:g} σc "
             "(Martin and Chandler 1994; Hoek and Martin 2014).", "",
             "![thresholds](thresholds.png)", "",
             "## What the model does", "",
             f"- Over the {len(table)} sets, σcd/σc runs from {table['crack_damage'].min():.2f} to "
             f"{table['crack_damage'].max():.2f} ({_band(table, 'crack_damage')}), and σci/σc from "
             f"{table['crack_initiation'].min():.2f} to {table['crack_initiation'].max():.2f} "
             f"({_band(table, 'crack_initiation')}).",
             f"- k* decides it. Below k* 3 ({len(low_k)} sets) the median σcd/σc is "
             f"{low_k['crack_damage'].median():.2f}; from k* 5 on ({len(high_k)} sets) it is "
             f"{high_k['crack_damage'].median():.2f}: a specimen with a high ν (soft shear springs) starts "
             "to dilate at a small fraction of its strength. Across the sampled ranges the fit below moves "
             "σcd/σc by " + ", ".join(f"{effect:+.2f} with {name}" for name, effect in effects(table, cd))
             + " (each from its smallest to its largest value).",
             f"- σcd/σc = {coef_line(cd)}.",
             f"- σci/σc = {coef_line(ci)}.",
             "- E* and c, which only scale stiffness and strength, add nothing at a given t/c (their p-values "
             "above), as a ratio of stresses should.",
             f"- By the fit at φb 35°, σcd stays at or above {ct.LAB_RANGES['crack_damage'][0]:g} σc only for k* below "
             + ", ".join(f"{lim:.1f} (t/c {tc:g})" for tc, lim in limits.items()) + ".",
             f"- Read on the boundaries instead (the platens' strain and the specimen's width, as a lab's "
             f"platens and chain gauge), σcd/σc differs from the central gauge's by a median "
             f"{(table['crack_damage_boundary'] - table['crack_damage']).abs().median():.3f} (rank correlation "
             f"{rank_correlation(table['crack_damage'], table['crack_damage_boundary']):.2f}): the early "
             "dilatancy is the specimen's, not the gauge's.",
             *(loading_lines(check) if check is not None else []),
             f"- ν50 > 1 goes with σcd < σc/2 in {agree['agree']} of {agree['of']} sets"
             + (f" (not in {', '.join(agree['disagree_jobs'])}: σcd near σc/2, where ν50's 40–60 % band "
                "straddles the reversal)" if agree["disagree_jobs"] else "") + ".",
             "", "## The calibrated rocks", ""]
    if len(rocks):
        shown = rocks[["wd", "K_STAR", "t_over_c", "crack_initiation_fit", "crack_damage_fit", "nu", "nu50",
                       "measured_wd", *MEASURED.values()]]
        lines += ["σci/σc and σcd/σc from the fits at each rock's micro-parameters (the calibration's own UCS "
                  "curves are not committed), beside the ν and ν50 of its final UCS tests (`validation.md`), and, "
                  "where the rock's envelope is committed (`make envelope`, `results/envelope/`), both thresholds "
                  "measured on that envelope's unconfined runs (`_measured`, at the envelope's w/d, `measured_wd`, "
                  "mean of its seeds):", "",
                  markdown_table(shown, digits=3), ""]
        for rock, r in rocks.iterrows():
            dilates_early = ct.lab_side("crack_damage", r["crack_damage_fit"]) == "below"
            nu50_says = ("ν50 > 1: it dilates before half its strength" if r["nu50"] > 1 else
                         "ν50 < 1: it still compacts at half its strength")
            lines.append(f"- {rock}: σcd ≈ {r['crack_damage_fit']:.2f} σc "
                         + ("(below the lab's range)" if dilates_early else "(within or above the lab's range)")
                         + f"; {nu50_says}" + measured_says(r) + ".")
        early = rocks[rocks["crack_damage_fit"] < ct.LAB_RANGES["crack_damage"][0]]
        if len(early):
            lines += ["", f"{' and '.join(early.index)} (k* {', '.join(f'{k:.2f}' for k in early['K_STAR'])}, "
                      f"ν {', '.join(f'{v:.2f}' for v in early['nu'])}) match UCS, TS, E and ν, but begin to "
                      "dilate far earlier than rock does. In a confined or a structural scene they bulk early, and "
                      "what depends on dilatancy (the volumetric strain, a pillar's post-peak, the convergence of "
                      "a tunnel wall) should not be trusted for them. In this model a high ν needs a high k* "
                      "(soft shear springs), and across the sets a high k* goes with early dilatancy, so the "
                      "calibration cannot fix this by aiming elsewhere: it has no σci or σcd target, and reaching "
                      "ν ≈ 0.3 with a late σcd would need another way to raise ν (not studied here).", ""]
    else:
        lines += ["No rock is calibrated on the current model yet (`make validate`).", ""]
    lines += ["## The sets", "", "One row per regression set (also `thresholds.csv`):", "",
              markdown_table(table[["K_STAR", "t_over_c", "PHI_B", "UCS_MPa", "nu", "nu50", "crack_initiation",
                                    "crack_damage", "crack_damage_boundary", "cracked_fraction_at_peak"]]
                             .sort_values("K_STAR"), digits=3)]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    runs = records.read_runs(os.path.join(SOURCE, "runs.csv"))
    table = measure(runs, SOURCE)
    fitted = fits(table)
    rocks = calibrated_rocks(fitted)
    cost_runs = records.read_runs(os.path.join(COST_ACCURACY, "runs.csv"))
    with open(os.path.join(COST_ACCURACY, "chosen.json")) as f:
        check = loading_check(cost_runs, COST_ACCURACY, json.load(f)["ucs"]["setting"])
    os.makedirs(FOLDER, exist_ok=True)
    records.steady(check).to_csv(os.path.join(FOLDER, "loading.csv"), float_format="%.6g")
    records.steady(table).to_csv(os.path.join(FOLDER, "thresholds.csv"), float_format="%.6g")
    if len(rocks):
        records.steady(rocks).to_csv(os.path.join(FOLDER, "rocks.csv"), float_format="%.6g")
    records.write_text(os.path.join(FOLDER, "fit.json"), records.fit_json(fitted))
    plot(table, rocks, os.path.join(FOLDER, "thresholds.png"))
    text = report(records.steady(table, 8), records.steady(fitted, 8), records.steady(rocks, 8),
                  records.steady(check, 8))
    records.write_text(os.path.join(FOLDER, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
