"""Validation tables (Section 5): Table 6 and Table 7 equivalents and a figure like Fig 12.

Reads results/calibration/<rock>.json for every rock of campaigns/rocks.csv; writes, under
results/calibration/: table6.csv (lab, ours, COV per property, and the paper's numerical values),
table7.csv (our micro-parameters beside the paper's), fig12.png and validation.md with R² (Eq 21)
and AAREP (Eq 22) per property over the four rocks of Table 6.  It also says whether each result's
first guess is what the current results/regression/coefficients.json gives: a result calibrated
before a refit keeps its verified micro-parameters, only its starting point came from another fit.
"""
from __future__ import annotations

import json
import math
import os
import sys

import pandas as pd

from analysis.calibration import inversion as cal
from analysis.campaign import records
from analysis.model import parameters
from analysis.calibration.calibrate_rock import PROPS, rock_table

PAPER_NAMES = {"granite": "avro_granite", "sandstone": "sandstone", "transjurane": "transjurane_sandstone", "coal": "coal"}


def paper_numerical(paper: dict) -> dict:
    """The paper's numerical (PFC2D) properties and their COV % per rock: Table 6, and Table 8 for
    Hawkesbury.  Keys: the property names, and ``cov_<property>``."""
    t6, t8 = paper["table6_rocks"], paper["table8_hawkesbury_sandstone_wd_67_5"]
    out = {}
    for values, covs in zip(t6["numerical"], t6["cov_pct"]):
        out[values[0]] = dict(zip(t6["columns"][1:], values[1:]))
        out[values[0]].update({f"cov_{k}": v for k, v in zip(t6["columns"][1:], covs[1:])})
    out["hawkesbury"] = dict(t8["numerical"])
    out["hawkesbury"].update({f"cov_{k}": t8["cov_pct"][k.split("_")[0]] for k in PROPS})
    return out


def from_current_fit(result: dict, coefficients) -> bool | None:
    """Whether ``coefficients`` reproduce the first guess stored in ``result`` (None: cannot tell):
    the four micro-parameters the regressions give at its φb (an envelope calibration's first guess
    also names μ, which the regressions do not give)."""
    old = result.get("first_guess")
    if not old or not coefficients:
        return None
    t = result["target"]
    target = cal.Target(result["rock"], t["UCS_MPa"], t["TS_MPa"], t["E_GPa"], t["nu"])
    try:
        new = cal.first_guess(target, coefficients, phi_b=old["PHI_B"], check=False)
    except (KeyError, ValueError):
        return False
    return all(k in old and math.isclose(v, old[k], rel_tol=1e-9) for k, v in new.items())


def chain_start(result: dict, folder: str, name: str) -> dict:
    """The result whose first guess the regressions made: an envelope calibration started from the
    four-property one (kept as <rock>_four_properties.json) goes back to that one."""
    four = os.path.join(folder, f"{name}_four_properties.json")
    if result.get("first_guess_from") == "four-property calibration" and os.path.exists(four):
        return json.load(open(four))
    return result


def main(argv=None, folder=None, coefficients_path=None) -> int:
    folder = folder or os.path.join(records.REPO, "results", "calibration")
    coefficients_path = coefficients_path or os.path.join(records.REPO, "results", "regression", "coefficients.json")
    coefficients = json.load(open(coefficients_path)) if os.path.exists(coefficients_path) else None
    paper = json.load(open(os.path.join(records.REPO, "analysis", "paper_reference.json")))
    p6 = paper_numerical(paper)
    p7 = {r[0]: dict(zip(paper["table7_micro_parameters"]["columns"][1:], r[1:]))
          for r in paper["table7_micro_parameters"]["rows"]}
    rows6, rows7, missing, results = [], [], [], {}
    for name in rock_table():
        path = os.path.join(folder, f"{name}.json")
        if not os.path.exists(path):
            missing.append(name)
            continue
        r = json.load(open(path))
        results[name] = r
        fit = r.get("coefficients_campaign") or {}
        row = {"rock": name, "simulations": r["simulations"], "wall_time_min": r.get("wall_time_s", float("nan")) / 60,
               "simulation_time_min": r.get("simulation_time_s", float("nan")) / 60,
               "converged": r["converged"],
               # which regression fit made the first guess (results older than this field: unknown)
               "first_guess_fit_sets": fit.get("sets_fitted"),
               "first_guess_from_current_fit": from_current_fit(chain_start(r, folder, name), coefficients)}
        for k in PROPS:
            row[f"lab_{k}"] = r["target"][k]
            row[f"yade_{k}"] = r["achieved"][k]["mean"]
            row[f"sd_{k}"] = r["achieved"][k]["sd"]
            row[f"cov_{k}_pct"] = r["cov_pct"][k]
            row[f"paper_{k}"] = p6.get(PAPER_NAMES.get(name, name), {}).get(k)
            row[f"paper_cov_{k}_pct"] = p6.get(PAPER_NAMES.get(name, name), {}).get(f"cov_{k}")
        row.update(envelope_columns(name, r))
        rows6.append(row)
        m = r["micro_parameters"]
        rows7.append({"rock": name, **{f"yade_{k}": v for k, v in m.items()},
                      **{f"paper_{k}": v for k, v in p7.get(PAPER_NAMES.get(name, ""), {}).items()}})
    if not rows6:
        print("error: no calibration results; run `make calibrate ROCK=<name>` first", file=sys.stderr)
        return 2
    t6 = pd.DataFrame(rows6).set_index("rock")
    t7 = pd.DataFrame(rows7).set_index("rock")
    t6.to_csv(os.path.join(folder, "table6.csv"), float_format="%.5g")
    t7.to_csv(os.path.join(folder, "table7.csv"), float_format="%.5g")
    four = t6.loc[[n for n in t6.index if n in PAPER_NAMES]]
    stats = {k: {"R2": cal.r2_eq21(four[f"lab_{k}"], four[f"yade_{k}"]) if len(four) > 1 else float("nan"),
                 "AAREP_pct": cal.aarep_pct(four[f"lab_{k}"], four[f"yade_{k}"])} for k in PROPS}
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.8))
    for ax, k in zip(axes, PROPS):
        ax.plot(t6[f"lab_{k}"], t6[f"yade_{k}"], "o")
        for rock, rr in t6.iterrows():
            ax.annotate(rock, (rr[f"lab_{k}"], rr[f"yade_{k}"]), fontsize=7)
        lim = [0, 1.1 * max(t6[f"lab_{k}"].max(), t6[f"yade_{k}"].max())]
        ax.plot(lim, lim, "k-", lw=0.7)
        ax.set_xlabel(f"lab {k}")
        ax.set_ylabel(f"YADE {k}")
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "fig12.png"), dpi=110)
    plt.close(fig)
    lines = ["# Validation: calibrated YADE specimens against lab values (Tables 6-7, Fig 12)", "",
             "Made by `make validate` from results/calibration/<rock>.json (all numbers also in table6.csv "
             "and table7.csv).  YADE: mean ± sd over the verification seeds of the final micro-parameters; "
             "COV as the paper's Table 6 defines it (lab against model).", "",
             table6_markdown(t6), "", cost_markdown(t6), "", table7_markdown(t7), "",
             "| property | R² (Eq 21) | AAREP % (Eq 22) | paper R² | paper AAREP % |", "|---|---|---|---|---|"]
    for k in PROPS:
        short = k.split("_")[0]
        lines.append(f"| {k} | {stats[k]['R2']:.4f} | {stats[k]['AAREP_pct']:.3f} | "
                     f"{paper['table6_rocks']['R2'][short]} | {paper['table6_rocks']['AAREP_pct'][short]} |")
    lines += ["", "R² and AAREP over the four rocks of Table 6 (Hawkesbury, Table 8, is run at w/d 67.5 and "
              "kept apart, as in the paper)."]
    if coefficients:
        lines += ["", fit_check_markdown(results, coefficients)]
    earlier = [row["rock"] for row in rows6 if row["first_guess_from_current_fit"] is False]
    if earlier:
        lines += ["", f"First guess from an earlier regression fit than the current coefficients.json: "
                  f"{', '.join(earlier)} (their micro-parameters were verified by simulation all the same; "
                  "delete results/calibration/<rock>.json and run `make validate` to start them from the "
                  "current fit)."]
    if missing:
        lines += ["", f"Not yet calibrated: {', '.join(missing)}."]
    envelope_md = envelope_markdown(t6, folder)
    if envelope_md:
        lines += ["", envelope_md]
    lines += ["", moduli_markdown(results)]
    moved = moved_markdown(results, folder)
    if moved:
        lines += ["", moved]
    lines += ["", "![Fig 12](fig12.png)"]
    with open(os.path.join(folder, "validation.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


LABELS = {"UCS_MPa": "UCS (MPa)", "TS_MPa": "TS (MPa)", "E_GPa": "E (GPa)", "nu": "ν"}


def moved_micro_parameters(results: dict, folder: str) -> pd.DataFrame:
    """Per rock calibrated with the current model and kept from an older one (model_v<N>/<rock>.json):
    each micro-parameter's old and new value and the change (%)."""
    rows = []
    for rock, r in results.items():
        if records.model_version(r) != records.MODEL_VERSION:
            continue
        for version in range(records.MODEL_VERSION - 1, 0, -1):
            path = os.path.join(folder, f"model_v{version}", f"{rock}.json")
            if os.path.exists(path):
                old = json.load(open(path))["micro_parameters"]
                for k, new in r["micro_parameters"].items():
                    if k in old:
                        rows.append({"rock": rock, "parameter": k, "old_model": version, "old": old[k], "new": new,
                                     "change_pct": 100.0 * (new - old[k]) / abs(old[k]) if old[k] else float("nan")})
                break
    return pd.DataFrame(rows)


def moved_markdown(results: dict, folder: str) -> str:
    moved = moved_micro_parameters(results, folder)
    if moved.empty:
        return ""
    wide = moved.pivot(index="rock", columns="parameter", values="change_pct")
    lines = [f"## How far the micro-parameters moved (model version {records.MODEL_VERSION} against "
             f"{int(moved['old_model'].iloc[0])})", "",
             "Change (%) of each calibrated micro-parameter from the calibration of the same rock with the older "
             "model (kept in model_v<N>/), both verified by simulation:", "",
             "| rock | " + " | ".join(wide.columns) + " |", "|---|" + "---|" * len(wide.columns)]
    for rock, row in wide.iterrows():
        lines.append(f"| {rock} | " + " | ".join(f"{v:+.1f}" for v in row) + " |")
    return "\n".join(lines)


def moduli_markdown(results: dict) -> str:
    """Initial against tangent-at-50 % moduli of each calibrated rock's final UCS tests."""
    lines = ["Initial and tangent (at 50 % of the UCS) moduli of the final UCS tests (mean of the seeds); "
             "`MODULUS` says which pair was matched to the lab's E and ν.", "",
             "| rock | MODULUS | E (GPa) | E50 (GPa) | E50 / E | ν | ν50 |", "|---|---|---|---|---|---|---|"]
    older = []
    for rock, r in results.items():
        m = r.get("moduli")
        if not m or "E50_GPa" not in m:
            older.append(rock)
            continue
        e, e50, nu, nu50 = (m[k]["mean"] for k in ("E_GPa", "E50_GPa", "nu", "nu50"))
        lines.append(f"| {rock} | {r.get('modulus', 'initial')} | {e:.4g} | {e50:.4g} | {e50 / e:.3f} | "
                     f"{nu:.3f} | {nu50:.3f} |")
    dilating = [rock for rock, r in results.items() if (r.get("moduli") or {}).get("nu50", {}).get("mean", 0) > 1]
    if dilating:
        from analysis.lab.crack_thresholds import LAB_RANGES
        low, high = LAB_RANGES["crack_damage"]
        lines += ["", f"ν50 above 1 ({', '.join(dilating)}): at half the strength the lateral strain already grows "
                  "faster than the axial one, so the specimen dilates there (in the plane its area strain reverses "
                  "where dε_l/dε_a = 1): its crack-damage threshold lies below σc/2, where rock's lies at about "
                  f"{low:g}–{high:g} σc ([crack_thresholds/report.md](../crack_thresholds/report.md))."]
    if len(older) == len(results):
        lines = lines[:1]
    if older:
        lines += ["", f"Not recorded for {', '.join(older)}: calibrated with model version 1, before the "
                  "records carried E50 and ν50 (the re-run of the study recalibrates them)."]
    return "\n".join(lines)


def fit_check(result: dict, coefficients) -> dict:
    """How the current regressions predict a calibrated rock: the macro-properties they give at
    its final micro-parameters against the simulated means, and how far their first guess lies
    from those micro-parameters (both in %)."""
    micro = result["micro_parameters"]
    predicted = cal.predict_macro(micro, coefficients)
    t = result["target"]
    guess = cal.first_guess(cal.Target(result["rock"], t["UCS_MPa"], t["TS_MPa"], t["E_GPa"], t["nu"]),
                            coefficients, phi_b=micro["PHI_B"], check=False)
    out = {f"predicted_{k}_error_pct": 100 * (predicted[k] / result["achieved"][k]["mean"] - 1) for k in PROPS}
    out.update({f"first_guess_{k}_off_pct": 100 * (guess[k] / micro[k] - 1)
                for k in ("K_STAR", "E_STAR", "T_BOND", "C_BOND")})
    return out


def fit_check_markdown(results: dict, coefficients) -> str:
    state = coefficients.get("campaign", {})
    lines = [f"How the current regression fit ({state.get('sets_fitted', '?')} sets) predicts the calibrated "
             "rocks: left, its macro-properties at each rock's final micro-parameters against the simulated "
             "means (the fit's own error on these specimens); right, how far its first guess lies from the "
             "final micro-parameters (what a calibration started from it would have to correct). In %.", "",
             "| rock | w/d | UCS | TS | E | ν | k* | E* | t | c |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        f = fit_check(r, coefficients)
        cells = [f"{f[f'predicted_{k}_error_pct']:+.1f}" for k in PROPS]
        cells += [f"{f[f'first_guess_{k}_off_pct']:+.1f}" for k in ("K_STAR", "E_STAR", "T_BOND", "C_BOND")]
        lines.append(f"| {name} | {r.get('wd', '—')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _num(v, digits=4) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}g}"


def table6_markdown(t6: pd.DataFrame) -> str:
    """The paper's Table 6 layout: per rock, lab / ours / our COV / paper's PFC2D / paper's COV."""
    lines = ["| rock | | " + " | ".join(LABELS[k] for k in PROPS) + " |", "|---|---|" + "---|" * len(PROPS)]
    for rock, r in t6.iterrows():
        rows = (("lab", [_num(r[f"lab_{k}"]) for k in PROPS]),
                ("YADE (ours)", [f"{_num(r[f'yade_{k}'])} ± {_num(r[f'sd_{k}'], 2)}" for k in PROPS]),
                ("COV % (ours)", [_num(r[f"cov_{k}_pct"], 3) for k in PROPS]),
                ("PFC2D (paper)", [_num(r[f"paper_{k}"]) for k in PROPS]),
                ("COV % (paper)", [_num(r[f"paper_cov_{k}_pct"], 3) for k in PROPS]))
        for i, (what, cells) in enumerate(rows):
            lines.append(f"| {rock if i == 0 else ''} | {what} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def cost_markdown(t6: pd.DataFrame) -> str:
    """What each calibration cost and what it started from."""
    lines = ["| rock | converged | simulations | simulation time (min) | wall time (min) | first guess from "
             "(regression sets) | first guess = current fit |", "|---|---|---|---|---|---|---|"]
    for rock, r in t6.iterrows():
        current = {True: "yes", False: "no"}.get(r["first_guess_from_current_fit"], "—")
        lines.append(f"| {rock} | {'yes' if r['converged'] else 'NO'} | {r['simulations']} | "
                     f"{_num(r['simulation_time_min'], 3)} | {_num(r['wall_time_min'], 3)} | "
                     f"{_num(r['first_guess_fit_sets'], 3)} | {current} |")
    lines += ["", "Simulation time: the runs' own wall times summed (— for results older than that field); "
              "wall time: the calibration call that finished the result (a resumed call reuses runs). "
              "'First guess = current fit' recomputes the first guess from the current "
              "results/regression/coefficients.json and compares it with the stored one."]
    return "\n".join(lines)


def envelope_columns(name: str, r: dict) -> dict:
    """The envelope columns of Table 6: the lab m_i (the rock table's, or the calibration's target),
    and, where the calibration matched the envelope too (issue 18), what the specimen gave."""
    lab = (rock_table().get(name, {}).get("m_i") or "").strip()
    env = r.get("envelope")
    kind = env["kind"] if env else None
    out = {"lab_m_i": float(lab) if lab else r["target"].get("m_i", float("nan")),
           "envelope_calibrated": kind or "no"}
    if env:
        measured = env["measured"]
        out.update({"yade_m_i": measured["m_i"]["mean"], "sd_m_i": measured["m_i"]["sd"],
                    "yade_phi_deg": measured["phi_deg"]["mean"], "sd_phi_deg": measured["phi_deg"]["sd"],
                    f"error_{kind}": env["error"]})
    return out


def envelope_markdown(t6: pd.DataFrame, folder: str) -> str:
    """Rocks calibrated to their envelope too: m_i (or φ) against the lab's, and the cost beside the
    same rock's four-property calibration (kept as <rock>_four_properties.json) where there is one."""
    rows = t6[t6["envelope_calibrated"] != "no"] if "envelope_calibrated" in t6 else t6.iloc[0:0]
    if rows.empty:
        return ""
    lines = ["## The failure envelope (rocks calibrated to m_i or φ as well)", "",
             "| rock | lab m_i | YADE m_i | error | YADE φ (°) | φb (°) | μ | simulations | simulation time (min) | "
             "started from | four-property calibration: simulations, simulation time (min) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for rock, r in rows.iterrows():
        four = os.path.join(folder, f"{rock}_four_properties.json")
        if os.path.exists(four):
            f = json.load(open(four))
            other = f"{f['simulations']}, {_num(f.get('simulation_time_s', float('nan')) / 60, 3)}"
        else:
            other = "—"
        kind = r["envelope_calibrated"]
        err = r[f"error_{kind}"]
        result = json.load(open(os.path.join(folder, f"{rock}.json")))
        lines.append(f"| {rock} | {_num(r['lab_m_i'])} | {_num(r['yade_m_i'])} ± {_num(r['sd_m_i'], 2)} | "
                     f"{err:+.1f}{' %' if kind == 'm_i' else '°'} | {_num(r['yade_phi_deg'], 3)} | "
                     f"{_num(result['micro_parameters']['PHI_B'], 3)} | "
                     f"{_num(result['micro_parameters'].get('MU', parameters.SPECS['MU'].default), 3)} | {r['simulations']}"
                     + (f" (+{result['runs_copied']} copied)" if result.get("runs_copied") else "") + " | "
                     f"{_num(r['simulation_time_min'], 3)} | {result.get('first_guess_from', 'regressions')} | {other} |")
    lines += ["", "m_i within 10 % (φ within 2°) is the envelope's tolerance; each seed's m_i is a Hoek–Brown fit "
              "to its own confined peaks at 0, 0.25 and 0.5 × the target UCS, at the envelopes' w/d "
              f"({parameters.ENVELOPE_WD:g}). A calibration started from the four-property one (its verified "
              "micro-parameters, μ (or φb) for the target, no elastic probes) costs what the envelope adds to it; "
              "where the relationship already gives the target within half the tolerance at its own φb and μ, "
              "those micro-parameters are kept and its UCS tests and DTTs copied (not run again: \"copied\"); "
              "one started from the regressions costs the whole. μ (the broken interfaces' friction) is the envelope's "
              "lever, φb staying at 35° unless μ over the range the envelope sweep fitted cannot reach the target; an "
              "iteration whose confined tests miss the envelope runs no UCS test or DTT."]
    return "\n".join(lines)


def table7_markdown(t7: pd.DataFrame) -> str:
    """The paper's Table 7: micro-parameters, ours / the paper's."""
    pairs = (("K_STAR", "k_star", "k*"), ("E_STAR", "E_star_GPa", "E* (GPa)"), ("T_BOND", "t_MPa", "t (MPa)"),
             ("C_BOND", "c_MPa", "c (MPa)"), ("PHI_B", "phi_b_deg", "φb (°)"))
    lines = ["| micro-parameters, YADE (ours) / PFC2D (paper) | " + " | ".join(p[2] for p in pairs) + " |",
             "|---|" + "---|" * len(pairs)]
    for rock, r in t7.iterrows():
        cells = [f"{_num(r.get(f'yade_{ours}'))} / {_num(r.get(f'paper_{theirs}'))}" for ours, theirs, _ in pairs]
        lines.append(f"| {rock} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
