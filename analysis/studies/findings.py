"""What the corrected model changed in the paper's findings: Table 5's ranking, Eqs 15–20, UCS/TS at
the base, the size effect — old model, new model and the paper side by side (`make findings`).

The old model's outputs are read from the git commit that last held them (OLD_COMMIT, the
repository's history keeps them; ``OLD=<rev>`` overrides), the new ones from the working tree, both
through the same ``extract`` (no I/O in it: it is given a reader).  Each finding is set against the
paper's, old and new, and called "toward" or "away from" the paper by a number:
  - Table 5: Spearman's rank correlation of the five micro-parameters' COVs with the paper's;
  - UCS/TS at the Table 4 base;
  - Eqs 15–20: the relationships' values at common points (k* 1.5, 2, 3 for Eqs 15, 17, 19; the
    Table 4 base and the paper's Table 7 micro-parameters for Eq 20), whatever form each model's
    fit kept, so that fits of different forms compare; the mean gap to the paper's values;
  - the size effect: from which w/d the COV stays within 5 % (the paper: UCS 40, E 10, ν 45) and
    the trend of each mean with w/d.
A study whose records in the working tree are not all of the current model version, or not all
there yet, is reported as such (its campaign table gives the planned count): Table 5 and the size
effect only from a complete study, the regression marked partial.  Writes
``results/model_change/findings.json`` and ``findings.md``.
"""
from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.campaign.campaign_runner import parse_table
from analysis.fits import regression
from analysis.reporting import rank_correlation
from analysis.studies import wd_sweep

REPO = records.REPO
# the last commit with every study of model version 1 (before the re-run on model version 2)
OLD_COMMIT = "b497748"
PROPS = ("E", "nu", "UCS", "TS")
PAPER_PARAMS = {"k_star": "K_STAR", "E_star": "E_STAR", "t": "T_BOND", "c": "C_BOND", "phi_b": "PHI_B"}
# the studies each finding comes from (folder under results/, table under campaigns/)
STUDIES = {"table5": "sensitivity", "regressions": "regression", "size_effect": "wd_sweep"}
STUDY_LABELS = {"table5": "the sensitivity study (Table 5, UCS/TS at the base)", "regressions": "the regression (Eqs 15–20)",
                "size_effect": "the w/d sweep (the size effect)"}
# within the paper's stated k* range (1.4–3.6), where both models' fits are interpolations
K_STAR_POINTS = (1.5, 2.0, 3.0)
K_STAR_RELATIONSHIPS = ("eq15_nu", "eq17_E", "eq19_TS")


def reader_at(commit: str):
    """A reader of repository files as they were at ``commit`` (None for a file it did not have)."""
    def read(path):
        proc = subprocess.run(["git", "-C", REPO, "show", f"{commit}:{path}"], capture_output=True, text=True)
        return proc.stdout if proc.returncode == 0 else None
    return read


def read_tree(path):
    full = os.path.join(REPO, path)
    return open(full).read() if os.path.exists(full) else None


def _csv(read, path, **kw):
    text = read(path)
    return pd.read_csv(io.StringIO(text), **kw) if text is not None else None


def _versions(runs: pd.DataFrame) -> pd.Series:
    return runs.apply(lambda r: records.model_version(dict(r)), axis=1) if len(runs) else pd.Series(dtype=int)


def study_status(read, study: str) -> dict | None:
    """Records of a study against its campaign's plan: runs, planned, model versions, complete."""
    runs = _csv(read, f"results/{study}/runs.csv")
    if runs is None:
        return None
    table = read(f"campaigns/{study}.table")
    planned = len(parse_table(table, study)) if table is not None else None
    versions = _versions(runs)
    current = int((versions == records.MODEL_VERSION).sum())
    return {"runs": int(len(runs)), "planned": planned, "model_versions": sorted(int(v) for v in set(versions)),
            "current_runs": current,
            "complete": planned is not None and current >= planned and current == len(runs)}


def eq20_points(paper: dict) -> dict:
    """Micro-parameter sets where Eq 20 is compared: the Table 4 base and the paper's Table 7 rocks."""
    base = paper["table4_sensitivity_base"]
    points = {"table4_base": dict(k_star=base["k_star"], E_star=base["E_star_GPa"], t=base["t_MPa"],
                                  c=base["c_MPa"], phi_b=base["phi_b_deg"])}
    cols = paper["table7_micro_parameters"]["columns"]
    for row in paper["table7_micro_parameters"]["rows"]:
        r = dict(zip(cols, row))
        points[r["rock"]] = dict(k_star=r["k_star"], E_star=r["E_star_GPa"], t=r["t_MPa"], c=r["c_MPa"],
                                 phi_b=r["phi_b_deg"])
    return points


def _eq20_regressors(p: dict) -> dict:
    return {"k_star": p["k_star"], "tan_phi_b": math.tan(math.radians(p["phi_b"])),
            "E_star_over_c": p["E_star"] / p["c"], "t_over_c": p["t"] / p["c"]}


def predictions(value, eq20_at: dict) -> dict:
    """Each relationship's value at the common points; ``value(name, regressors)`` evaluates a fit
    (None where the fit is missing)."""
    out = {name: {f"k*={k:g}": value(name, regression.k_star_regressors(k)) for k in K_STAR_POINTS}
           for name in K_STAR_RELATIONSHIPS}
    out["eq20_UCS"] = {label: value("eq20_UCS", _eq20_regressors(p)) for label, p in eq20_at.items()}
    return out


def fitted_value(coefficients: dict):
    def value(name, regressors):
        return float(regression.evaluate(coefficients, name, **regressors)) if name in coefficients else None
    return value


def paper_value(name, regressors):
    coef = regression.PAPER[name]
    return float(coef["const"] + sum(v * regressors[t] for t, v in coef.items() if t not in ("const", "R2")))


def extract(read, eq20_at: dict) -> dict:
    """The findings in one results tree: each entry missing if its study is."""
    out = {"studies": {key: study_status(read, study) for key, study in STUDIES.items()}}
    t5 = _csv(read, "results/sensitivity/table5.csv", index_col=0)
    if t5 is not None:
        out["table5_ranking"] = {p: list(t5[p].sort_values(ascending=False).index) for p in PROPS if p in t5}
        out["table5_cov_pct"] = {p: {k: float(v) for k, v in t5[p].items()} for p in PROPS if p in t5}
    runs = _csv(read, "results/sensitivity/runs.csv")
    if runs is not None and len(runs):      # a campaign being re-run has a header-only runs.csv
        base = runs.set_index("job")
        out["model_version"] = int(_versions(runs).max())
        if "ucs_base" in base.index and "dtt_base" in base.index:
            ucs, ts = float(base.loc["ucs_base", "UCS_MPa"]), float(base.loc["dtt_base", "TS_MPa"])
            out["base"] = {"UCS_MPa": ucs, "TS_MPa": ts, "UCS_over_TS": ucs / ts,
                           "E_GPa": float(base.loc["ucs_base", "E_GPa"]), "nu": float(base.loc["ucs_base", "nu"])}
    coef = read("results/regression/coefficients.json")
    if coef is not None:
        c = json.loads(coef)
        out["regressions"] = {name: {"terms": {t: v["value"] for t, v in c[name]["coefficients"].items()},
                                     "R2": c[name]["R2"], "n": c[name]["n"]}
                              for name in ("eq15_nu", "eq17_E", "eq19_TS", "eq20_UCS") if name in c}
        out["regression_campaign"] = c.get("campaign")
        out["predictions"] = predictions(fitted_value(c), eq20_at)
    wd = _csv(read, "results/wd_sweep/runs.csv")
    if wd is not None and len(wd):
        out["size_effect"] = size_effect(wd)
    return out


def size_effect(runs: pd.DataFrame) -> dict:
    """Per property: smallest w/d with COV ≤ 5 % from there on, the trend of the mean, the means at
    the smallest, the paper's and the largest w/d (runs of the default installation-gap rule)."""
    table = wd_sweep.per_ratio(wd_sweep.split_rules(runs)[0])
    lo, hi = table.index.min(), table.index.max()
    out = {"smallest_converged_wd": {n: wd_sweep.smallest_converged(table, names=(n,)) for n in wd_sweep.PROPERTIES},
           "trend": {n: wd_sweep.mean_trend(table, n)[0] for n in wd_sweep.PROPERTIES},
           "means": {f"{n}_at_wd{w:g}": float(table.loc[w, f"{n}_mean"]) for n in wd_sweep.PROPERTIES
                     for w in (lo, wd_sweep.PAPER_WD, hi) if w in table.index}}
    out["smallest_converged_wd"]["all"] = wd_sweep.smallest_converged(table)
    return out


def paper_findings(paper: dict) -> dict:
    t5 = paper["table5_cov_pct"]
    cols = t5["columns"]
    cov = {p: {PAPER_PARAMS[k]: t5[k][i] for k in PAPER_PARAMS} for i, p in enumerate(cols)}
    t2 = paper["table2_elements_per_bond"]
    row = dict(zip(t2["columns"], next(r for r in t2["rows"] if r[0] == 3)))      # Nr = 3, the paper's choice
    smallest = dict(wd_sweep.PAPER_SMALLEST_WD, all=wd_sweep.PAPER_WD)
    return {"table5_ranking": {p: sorted(cov[p], key=cov[p].get, reverse=True) for p in cols},
            "table5_cov_pct": cov, "base": {"UCS_MPa": row["UCS_MPa"], "TS_MPa": row["TS_MPa"],
                                            "UCS_over_TS": row["UCS_MPa"] / row["TS_MPa"]},
            "predictions": predictions(paper_value, eq20_points(paper)),
            "size_effect": {"smallest_converged_wd": smallest, "trend": dict(wd_sweep.PAPER_TREND)}}


def ranking_agreement(cov: dict, paper_cov: dict) -> float | None:
    """Spearman's ρ between a property's COVs over the paper's five micro-parameters and the paper's."""
    names = [k for k in paper_cov if k in cov]
    return rank_correlation([cov[k] for k in names], [paper_cov[k] for k in names]) if len(names) >= 3 else None


def mean_gap_pct(values: dict, paper_values: dict) -> float | None:
    """Mean |value − paper| / |paper| over the points both have, in %."""
    gaps = [abs(values[k] - v) / abs(v) for k, v in paper_values.items() if values.get(k) is not None and v]
    return 100.0 * float(np.mean(gaps)) if gaps else None


def toward(old, new, paper=0.0) -> str:
    """'toward the paper' if the new value is nearer to it than the old one, else 'away' ('' if unknown).
    With paper = 0, old and new are distances to the paper already."""
    if old is None or new is None or paper is None:
        return ""
    return "toward the paper" if abs(new - paper) < abs(old - paper) else "away from the paper" \
        if abs(new - paper) > abs(old - paper) else "no change"


def _fmt(v, spec=".4g"):
    return "" if v is None else f"{v:{spec}}"


def _status_line(label, status) -> str:
    if status is None:
        return f"- {label}: no records"
    done = f"{status['current_runs']} of {status['planned']} runs on model version {records.MODEL_VERSION}"
    if status["complete"]:
        return f"- {label}: re-run, {done}"
    older = status["runs"] - status["current_runs"]
    return f"- {label}: **not re-run yet**, {done} so far" + (f", {older} of an older version" if older else "")


def _complete(new: dict, key: str) -> bool:
    status = new.get("studies", {}).get(key)
    return bool(status and status["complete"])


def report(old: dict, new: dict, paper: dict, old_commit: str) -> str:
    lines = ["# What the corrected model changed in the paper's findings", "",
             f"Made by `make findings`: the old model's outputs as of commit {old_commit}, the new model's from the "
             "working tree, and the paper's (PFC2D). Where the new model's study is not complete yet, its column "
             "is left empty (the regression's is marked partial).", "",
             "The new model's studies:", ""]
    lines += [_status_line(f"{STUDY_LABELS[key]}, `results/{study}/`", new.get("studies", {}).get(key))
              for key, study in STUDIES.items()]
    lines += _table5_section(old, new, paper) + _base_section(old, new, paper)
    lines += _regression_section(old, new, paper) + _size_effect_section(old, new, paper)
    return "\n".join(lines) + "\n"


def _table5_section(old, new, paper):
    lines = ["", "## Table 5: which micro-parameter moves each property most", "",
             "Agreement with the paper's ordering: Spearman's ρ of the five micro-parameters' COVs with the paper's.",
             "", "| property | paper | old model | new model | ρ old | ρ new | new leader as the paper's | new against old |",
             "|---|---|---|---|---|---|---|---|"]
    new5 = new if _complete(new, "table5") else {}
    for p in PROPS:
        ranks = [d.get("table5_ranking", {}).get(p, []) for d in (paper, old, new5)]
        cells = [" > ".join(r[:3]) for r in ranks]
        rho = [ranking_agreement(d.get("table5_cov_pct", {}).get(p, {}), paper["table5_cov_pct"][p])
               for d in (old, new5)]
        leader = ("yes" if ranks[0][:1] == ranks[2][:1] else "no") if ranks[2] else ""
        lines.append(f"| {p} | " + " | ".join(cells) + f" | {_fmt(rho[0], '+.2f')} | {_fmt(rho[1], '+.2f')} | "
                     f"{leader} | {toward(None if rho[0] is None else 1 - rho[0], None if rho[1] is None else 1 - rho[1])} |")
    return lines


def _base_section(old, new, paper):
    # the base's two runs are final once they are of the current model: they need none of the sweeps
    ob, pb = old.get("base", {}), paper["base"]
    current = new.get("model_version") == records.MODEL_VERSION
    nb = new.get("base", {}) if _complete(new, "table5") or current else {}
    partial = " (the base's runs; the sensitivity's sweeps are still running)" if nb and not _complete(new, "table5") else ""
    return ["", "## UCS/TS at the Table 4 base", "",
            f"- old {_fmt(ob.get('UCS_over_TS'), '.1f')}, new {_fmt(nb.get('UCS_over_TS'), '.1f')}{partial}, "
            f"paper {pb['UCS_over_TS']:.1f} (its Table 2, Nr = 3: UCS {pb['UCS_MPa']:g}, TS {pb['TS_MPa']:g} MPa): "
            f"{toward(ob.get('UCS_over_TS'), nb.get('UCS_over_TS'), pb['UCS_over_TS']) or 'not comparable'}."]


def _regression_section(old, new, paper):
    campaign = new.get("regression_campaign") or {}
    partial = campaign and not campaign.get("complete", True)
    lines = ["", "## Eqs 15–20: the relationships' values beside the paper's", ""]
    if partial:
        lines += [f"**The new model's fit is partial**: {campaign.get('sets_fitted')} of {campaign.get('sets_planned')} "
                  "parameter sets so far.", ""]
    lines += ["Each fit is evaluated at the same points, whatever form it kept (the coefficients, with intervals, "
              "are in results/regression/report.md); the gap is the mean relative difference to the paper's values.",
              "", "| relationship | at | paper | old | new |", "|---|---|---|---|---|"]
    summary = []
    for name, points in paper["predictions"].items():
        o = old.get("predictions", {}).get(name, {})
        n = new.get("predictions", {}).get(name, {})
        for label, p in points.items():
            lines.append(f"| {name} | {label} | {p:.4g} | {_fmt(o.get(label))} | {_fmt(n.get(label))} |")
        go, gn = mean_gap_pct(o, points), mean_gap_pct(n, points)
        summary.append(f"- {name}: gap to the paper old {_fmt(go, '.1f')} %, new {_fmt(gn, '.1f')} %"
                       + (f": {toward(go, gn)}" + (" (partial fit)" if partial else "") if go is not None
                          and gn is not None else "") + ".")
    return lines + [""] + summary


def _size_effect_section(old, new, paper):
    ose = old.get("size_effect", {})
    nse = new.get("size_effect", {}) if _complete(new, "size_effect") else {}
    pse = paper["size_effect"]
    lines = ["", "## The size effect (w/d sweep, Fig 7)", "",
             "| property | COV ≤ 5 % from w/d: paper | old | new | new against old | mean with w/d: paper | old | new |",
             "|---|---|---|---|---|---|---|---|"]
    for n in ("UCS", "E", "nu", "all"):
        wd = [d.get("smallest_converged_wd", {}).get(n) for d in (pse, ose, nse)]
        gaps = [None if w is None else abs(w - wd[0]) for w in wd[1:]]
        trends = [d.get("trend", {}).get(n, "") for d in (pse, ose, nse)] if n != "all" else ["", "", ""]
        lines.append(f"| {n} | {_fmt(wd[0], 'g')} | {_fmt(wd[1], 'g')} | {_fmt(wd[2], 'g')} | "
                     f"{toward(*gaps) if nse else ''} | " + " | ".join(trends) + " |")
    lines += [""] + [f"- {key}: old {_fmt(ose.get('means', {}).get(key))}, new {_fmt(nse.get('means', {}).get(key))}"
                     for key in sorted(set(ose.get("means", {})) | set(nse.get("means", {})))]
    return lines


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    old_commit = next((a.split("=", 1)[1] for a in argv if a.startswith("OLD=") and a.split("=", 1)[1]), OLD_COMMIT)
    reference = json.load(open(os.path.join(REPO, "analysis", "paper_reference.json")))
    points = eq20_points(reference)
    old, new = extract(reader_at(old_commit), points), extract(read_tree, points)
    paper = paper_findings(reference)
    folder = os.path.join(REPO, "results", "model_change")
    records.write_text(os.path.join(folder, "findings.json"),
                       json.dumps(records.clean({"old_commit": old_commit, "old": old, "new": new, "paper": paper}),
                                  indent=1) + "\n")
    text = report(old, new, paper, old_commit)
    records.write_text(os.path.join(folder, "findings.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
