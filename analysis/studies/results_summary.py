"""README's summary of results, made from the committed results (`make results-summary`).

README keeps one block between BEGIN and END that nobody edits by hand: this module writes it from
``results/`` (each study's machine-readable outputs and its campaign's runs.csv), so README's
numbers are always those of the committed records, and a test checks that the block is what this
module makes of them.  The block opens with the state of every campaign (records of the current
model version out of the table's jobs), then gives a few lines per study whose records are all of
the current model and complete; a study still of an older model, or being re-run, gets its state
line only (its old outputs stay in its folder, or in git history, until the new ones are complete).

The maths here is only picking and formatting; ``summary(read)`` does no I/O of its own (it is given
a reader of repository files, as analysis.studies.findings), so a test can feed it a synthetic tree.
"""
from __future__ import annotations

import json
import math
import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.studies.findings import _csv, read_tree, reader_at

REPO = records.REPO
README = os.path.join(REPO, "README.md")
BEGIN = "<!-- results summary: made by `make results-summary` from results/; edit analysis/studies/results_summary.py, not this -->"
END = "<!-- end of results summary -->"
PROPS = ("E", "nu", "UCS", "TS")
# the studies whose campaign tables are committed, in the order of the paper and then ours
STUDIES = [("cost_accuracy", "loading defaults: what accuracy costs", "make cost-accuracy"),
           ("sensitivity", "sensitivity (Table 5, Fig 8)", "make sensitivity"),
           ("sensitivity_fixed_speed", "sensitivity at the fixed speed", "make sensitivity"),
           ("wd_sweep", "specimen resolution (Fig 7)", "make wd-sweep"),
           ("regression", "regressions (Eqs 15-20)", "make regression"),
           ("biaxial_cost", "confined test: what accuracy costs", "make biaxial-cost"),
           ("envelope_sweep", "what sets the envelope (φb, μ, k*, t/c)", "make envelope-sweep"),
           ("envelope_resolution", "the envelopes' w/d (σ1 at w/d 20, 30, 45)", "make envelope-resolution"),
           ("brazilian_rate", "Brazilian test: loading", "make brazilian-rate"),
           ("bts_ratio", "BTS against direct tension", "make bts-ratio"),
           ("model_change", "old model against new at the base", "make model-change"),
           ("stop_rule", "stop rule", "make stop-rule"),
           ("g0_rule", "installation gap rule", "make g0-rule"),
           ("carving", "carved against walled specimens", "make carving")]


def _json(read, path):
    text = read(path)
    return json.loads(text) if text is not None else None


def table_jobs(read, campaign: str) -> int | None:
    """Number of jobs in campaigns/<campaign>.table (comment and header lines left out)."""
    text = read(f"campaigns/{campaign}.table")
    if text is None:
        return None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    return max(0, len(lines) - 1)


def campaign_state(read, campaign: str) -> dict:
    """records: how many runs.csv holds; current: how many are of the current model version;
    jobs: the table's; complete: every job has a current record."""
    runs = _csv(read, f"results/{campaign}/runs.csv")
    jobs = table_jobs(read, campaign)
    if runs is None or not len(runs):
        return {"records": 0, "current": 0, "jobs": jobs, "versions": [], "complete": False}
    versions = [records.model_version(dict(r)) for _, r in runs.iterrows()]
    current = sum(v == records.MODEL_VERSION for v in versions)
    return {"records": len(runs), "current": current, "jobs": jobs, "versions": sorted(set(versions)),
            "complete": jobs is not None and current >= jobs}


def state_text(state: dict) -> str:
    if state["complete"]:
        return f"complete ({state['current']} runs)"
    old = state["records"] - state["current"]
    parts = [f"{state['current']} of {state['jobs']} runs" if state["jobs"] else f"{state['current']} runs"]
    if old:
        parts.append(f"{old} of model version {', '.join(str(v) for v in state['versions'] if v != records.MODEL_VERSION)}"
                     " still to be replaced")
    return "; ".join(parts)


def calibration_state(read, rocks: list[str]) -> dict:
    """Per rock of campaigns/rocks.csv: the model version of results/calibration/<rock>.json (None: none)."""
    out = {}
    for rock in rocks:
        cal = _json(read, f"results/calibration/{rock}.json")
        out[rock] = records.model_version(cal) if cal is not None else None
    return out


def _pct(x) -> str:
    return f"{x:+.2f} %"


def base_section(ucs: dict, dtt: dict) -> list[str]:
    if ucs is None or dtt is None:
        return []
    if records.model_version(ucs) != records.MODEL_VERSION or records.model_version(dtt) != records.MODEL_VERSION:
        return ["- The base tests (`results/ucs/`, `results/dtt/`) are of an older model: `make ucs`, `make dtt`."]
    return [f"- **Table 4 base** (w/d 45, seed 1; `make ucs`, `make dtt`): E {ucs['E_GPa']:.2f} GPa (gauge "
            f"{ucs['E_gauge_GPa']:.2f}), ν {ucs['nu']:.3f}, UCS {ucs['UCS_MPa']:.1f} MPa, TS {dtt['TS_MPa']:.2f} MPa, "
            f"UCS/TS {ucs['UCS_MPa'] / dtt['TS_MPa']:.1f} (the paper's Table 2: about 37); "
            f"{ucs['steps']:,} and {dtt['steps']:,} steps."]


def cost_section(chosen: dict, table: pd.DataFrame) -> list[str]:
    if chosen is None or table is None:
        return []
    out = []
    for test, prop in (("ucs", "UCS_MPa"), ("dtt", "TS_MPa")):
        setting = chosen[test]["setting"]
        row = table[(table["test"] == test) & (table["setting"] == setting)]
        if not len(row):
            continue
        r = row.iloc[0]
        out.append(f"{test.upper()} `{setting}` (density ×{r['DENSITY_SCALING']:g}, {r['V_PLATEN']:g} m/s, inertia "
                   f"×{r['INERTIA_SCALING']:g}): {r[f'dev_{prop}_pct']:+.1f} % of the reference's {prop.split('_')[0]} on "
                   f"{int(r['seeds'])} seeds, {r['steps']:,.0f} steps")
    if not out:
        return []
    resolution = chosen.get("resolution_pct", {}).get("ucs", {}).get("UCS_MPa")
    tail = f" (three seeds resolve UCS to about {resolution:.1f} %)" if resolution else ""
    return [f"- **Loading defaults** ([report](results/cost_accuracy/report.md)): the cheapest within "
            f"{chosen['tolerance_pct']:g} % — " + "; ".join(out) + tail + "."]


def sensitivity_section(table5: pd.DataFrame, paper: dict) -> list[str]:
    if table5 is None:
        return []
    ref = paper["table5_cov_pct"]
    names = {"k_star": "K_STAR", "E_star": "E_STAR", "t": "T_BOND", "c": "C_BOND", "phi_b": "PHI_B"}
    paper_t5 = pd.DataFrame({names[k]: ref[k] for k in names}, index=ref["columns"]).T
    parts = []
    for p in PROPS:
        if p not in table5:
            continue
        ours, theirs = table5[p].idxmax(), paper_t5[p].idxmax()
        label = {"nu": "ν"}.get(p, p)
        parts.append(f"{label}: {SYMBOL.get(ours, ours)} ({table5[p].max():.1f} %)"
                     + ("" if ours == theirs else f", the paper's {SYMBOL.get(theirs, theirs)}"))
    return ["- **Sensitivity** ([report](results/sensitivity/report.md)), the micro-parameter with the largest COV "
            "of each property (the paper's where it differs): " + "; ".join(parts) + "."]


def wd_section(table: pd.DataFrame, paper_smallest: dict, limit: float) -> list[str]:
    if table is None:
        return []
    from analysis.studies.wd_sweep import smallest_converged
    parts = []
    for name, label in (("UCS", "UCS"), ("E", "E"), ("nu", "ν")):
        wd = smallest_converged(table, (name,), limit)
        parts.append(f"{label} from w/d {wd:g}" if wd is not None else f"{label} never")
        parts[-1] += f" (paper {paper_smallest[name]})"
    ucs, hi = table["UCS_mean"], table.index.max()
    size = (f"; mean UCS {ucs.loc[45]:.1f} MPa at w/d 45, {ucs.loc[hi]:.1f} at {hi:g} "
            f"({100 * (ucs.loc[hi] / ucs.loc[45] - 1):+.1f} %)" if 45 in ucs.index else "")
    return [f"- **Resolution** ([report](results/wd_sweep/report.md)): COV ≤ {limit:g} % for "
            + ", ".join(parts) + size + "."]


TERM = {"const": "", "ln_k_star": "ln k*", "ln_k_star_sq": "(ln k*)²", "k_star": "k*", "tan_phi_b": "tan φb",
        "E_star_over_c": "E*/c", "t_over_c": "t/c"}


SYMBOL = {"K_STAR": "k*", "E_STAR": "E*", "T_BOND": "t", "C_BOND": "c", "PHI_B": "φb", "MU": "μ"}


def formula(coefficients: dict) -> str:
    out = ""
    order = [t for t in TERM if t in coefficients] + [t for t in coefficients if t not in TERM]
    for term in order:
        c = coefficients[term]
        v = c["value"]
        sign = "−" if v < 0 else "+"
        body = f"{abs(v):.4g}" + (f" {TERM.get(term, term)}" if term != "const" else "")
        out += (("−" if v < 0 else "") + body) if not out else f" {sign} {body}"
    return out


def paper_formula(paper: dict) -> str:
    return formula({k: {"value": v} for k, v in paper.items() if k != "R2"})


def regression_section(coefficients: dict) -> list[str]:
    if coefficients is None:
        return []
    lines = [f"- **Regressions** ([report](results/regression/report.md), {coefficients['campaign']['sets_fitted']} "
             "sets at w/d 45):", "",
             "  | relationship | ours | R² | leave-one-out error | paper |", "  | --- | --- | --- | --- | --- |"]
    for name, label in (("eq15_nu", "Eq 15 ν"), ("eq17_E", "Eq 17 E/E*"), ("eq19_TS", "Eq 19 TS/t"),
                        ("eq20_UCS", "Eq 20 UCS/c")):
        fit = coefficients.get(name)
        if fit is None:
            continue
        paper = fit.get("paper") or {}
        lines.append(f"  | {label} | {formula(fit['coefficients'])} | {fit['R2']:.4f} | {fit['loo_error_pct']:.2f} % | "
                     f"{paper_formula(paper) if paper else '—'} |")
    return lines + [""]


def calibration_section(cals: dict, rock_rows: dict, brazilian: dict | None = None) -> list[str]:
    """The calibrated rocks' table; ``brazilian``: {rock: its calibration with the TS read as a BTS
    (TS_TEST=brazilian)}, a row each below, and the bond tensile strength it took against the
    direct-tension calibration's."""
    if not cals:
        return []
    lines = ["- **Calibrated rocks** ([validation](results/calibration/validation.md)):", "",
             "  | rock | simulations | wall time | UCS | TS | E | ν | m_i (lab / ours) |",
             "  | --- | --- | --- | --- | --- | --- | --- | --- |"]
    rows = list(cals.items()) + [(f"{rock} (TS read as a BTS)", cal) for rock, cal in (brazilian or {}).items()]
    for rock, cal in rows:
        err = cal["errors_pct"]
        env = cal.get("achieved", {}).get("m_i")
        m_i = (f"{cal['target'].get('m_i', rock_rows.get(rock, {}).get('m_i', '')) or '—'} / "
               f"{env['mean']:.1f} ± {env['sd']:.1f}") if env else "—"
        lines.append(f"  | {rock} | {cal['simulations']} | {cal['wall_time_s'] / 60:.0f} min | "
                     + " | ".join(_pct(err[k]) for k in ("UCS_MPa", "TS_MPa", "E_GPa", "nu"))
                     + f" | {m_i} |" + ("" if cal.get("converged") else " not converged"))
    lines.append("")
    for rock, cal in (brazilian or {}).items():
        direct = cals.get(rock)
        if direct:
            t_b, t_d = cal["micro_parameters"]["T_BOND"], direct["micro_parameters"]["T_BOND"]
            lines += [f"  Read as a BTS (verified with the Brazilian scene), {rock}'s TS of "
                      f"{cal['target']['TS_MPa']:g} MPa takes t = {t_b:.1f} MPa, {100 * (t_b / t_d - 1):+.0f} % of the "
                      f"{t_d:.1f} MPa that direct tension takes (`results/calibration/{rock}_brazilian.json`).", ""]
    return lines


def envelope_section(summary: pd.DataFrame) -> list[str]:
    if summary is None or not len(summary):
        return []
    lines = ["- **Failure envelopes** ([summary](results/envelope/summary.md)):", "",
             "  | rock | w/d | lab m_i | our m_i [95 %] | φ (°) | c (MPa) | simulations | core-hours |",
             "  | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for rock, r in summary.iterrows():
        if r.get("model_version") != records.MODEL_VERSION:
            continue
        lab = "—" if pd.isna(r["m_i_lab"]) else f"{r['m_i_lab']:g}"
        wd = f"{r['wd']:g}" if "wd" in r and pd.notna(r["wd"]) else "—"
        lines.append(f"  | {rock} | {wd} | {lab} | {r['m_i']:.1f} [{r['m_i_lo']:.1f}, {r['m_i_hi']:.1f}] | "
                     f"{r['phi_deg']:.1f} | {r['c_MPa']:.1f} | {int(r['simulations'])} | {r['wall_time_h']:.1f} |")
    return lines + [""] if len(lines) > 4 else []


def resolution_section(chosen: dict, table: pd.DataFrame) -> list[str]:
    """The envelopes' w/d check: the w/d it kept and each larger w/d's σ1 (largest and first peak)."""
    if not chosen or table is None or not len(table):
        return []
    wd0 = table.index[0]
    parts = [f"w/d {wd:g} {r['diff_sigma1_peak_MPa_pct']:+.1f} ± {r['se_diff_sigma1_peak_MPa_pct']:.1f} % "
             f"({int(r['seeds'])} run{'s' if int(r['seeds']) > 1 else ''}; first peak "
             f"{r['diff_sigma1_first_peak_MPa_pct']:+.1f} ± {r['se_diff_sigma1_first_peak_MPa_pct']:.1f} %)"
             for wd, r in table.iloc[1:].iterrows()]
    return [f"- **The envelopes' w/d** ([report](results/envelope_resolution/report.md)): at σ3 = "
            f"{chosen['sigma3_MPa']:g} MPa, σ1 against w/d {wd0:g}'s {table.loc[wd0, 'sigma1_peak_MPa']:.1f} ± "
            f"{table.loc[wd0, 'sd_sigma1_peak_MPa']:.1f} MPa ({int(table.loc[wd0, 'seeds'])} seeds): " + "; ".join(parts)
            + f"; the envelopes run at w/d {chosen['envelope_wd']:g}."]


def bts_section(table: pd.DataFrame) -> list[str]:
    if table is None or not len(table):
        return []
    parts = [f"{rock} {r['BTS_over_TS']:.2f}" + (f" (published {r['published_BTS_over_TS']:.2f})"
                                                 if np.isfinite(r["published_BTS_over_TS"]) else "")
             for rock, r in table.iterrows()]
    return ["- **BTS/TS of the calibrated rocks** ([report](results/bts_rocks/report.md)): " + ", ".join(parts) + "."]


def brazilian_section(chosen: dict, rate: pd.DataFrame, ratio: pd.DataFrame, relationship: dict) -> list[str]:
    """The Brazilian test's loading choice and BTS against direct tension (bts-ratio)."""
    out = []
    if chosen and chosen.get("brazilian") and rate is not None:
        name = chosen["brazilian"]["setting"]
        r = rate.loc[f"brazilian:{name}"]
        out.append(f"loading `{name}` (density ×{r['DENSITY_SCALING']:g}, {r['V_PLATEN']:g} m/s): "
                   f"{r['dev_BTS_MPa_pct']:+.2f} % of the reference's BTS on {int(r['seeds'])} seeds, "
                   f"{r['steps']:,.0f} steps")
    if ratio is not None and "base" in ratio.index:
        b = ratio.loc["base"]
        ks = ratio[(ratio["T_BOND"] == b["T_BOND"]) & (ratio["PHI_B"] == b["PHI_B"]) & (ratio.index != "base")]
        others = ratio.loc[(ratio["K_STAR"] == b["K_STAR"]) & (ratio.index != "base"), "BTS_over_TS"]
        text = f"BTS/TS {b['BTS_over_TS']:.2f} ± {b['BTS_over_TS_sd']:.2f} at the base"
        text += "".join(f", {r['BTS_over_TS']:.2f} at k* {r['K_STAR']:g}" for _, r in ks.sort_values("K_STAR").iterrows())
        if len(others):
            text += f", {others.min():.2f}–{others.max():.2f} at the points of t and φb"
        out.append(text)
    fit = (relationship or {}).get("eq19_BTS")
    if fit:
        out.append(f"BTS/t on k* (the first guess of `TS_TEST=brazilian`): R² {fit['R2']:.2f}, leave-one-out "
                   f"error {fit['loo_error_pct']:.1f} %")
    if not out:
        return []
    return ["- **Brazilian test** ([loading](results/brazilian_rate/report.md), "
            "[BTS against TS](results/bts_ratio/report.md)): BTS is the split; " + "; ".join(out) + "."]


def findings_section(findings_md: str | None) -> list[str]:
    if findings_md is None:
        return []
    return ["- **What the corrected model changed in the paper's findings**: "
            "[results/model_change/findings.md](results/model_change/findings.md)."]


def rock_names(read) -> list[str]:
    rocks = _csv(read, "campaigns/rocks.csv")
    return list(rocks["name"]) if rocks is not None else []


def summary(read) -> str:
    """The README block (without its markers), from the repository files ``read`` returns."""
    paper = _json(read, "analysis/paper_reference.json")
    states = {c: campaign_state(read, c) for c in (s[0] for s in STUDIES)}
    rocks = rock_names(read)
    cal_versions = calibration_state(read, rocks)
    current_cals = [r for r, v in cal_versions.items() if v == records.MODEL_VERSION]
    lines = [f"Model version {records.MODEL_VERSION}. State of each study (runs of the current model out of its "
             "table's jobs; a study not complete is being re-run, and its older outputs stay until the new ones "
             "are complete):", "", "| study | target | state |", "| --- | --- | --- |"]
    for campaign, label, target in STUDIES:
        lines.append(f"| {label} | `{target}` | {state_text(states[campaign])} |")
    stale = [r for r, v in cal_versions.items() if v is not None and v != records.MODEL_VERSION]
    missing = [r for r, v in cal_versions.items() if v is None]
    cal_state = f"{len(current_cals)} of {len(rocks)} rocks on model version {records.MODEL_VERSION}"
    if stale:
        cal_state += f"; {', '.join(stale)} still of an older model"
    if missing:
        cal_state += f"; {', '.join(missing)} not calibrated"
    lines += [f"| calibrated rocks | `make validate` | {cal_state} |", ""]

    def done(c):
        return states[c]["complete"]
    body = base_section(_json(read, "results/ucs/ucs_wd45_seed1.json"), _json(read, "results/dtt/dtt_wd45_seed1.json"))
    if done("cost_accuracy"):
        body += cost_section(_json(read, "results/cost_accuracy/chosen.json"),
                             _csv(read, "results/cost_accuracy/table.csv", index_col=0))
    if done("sensitivity"):
        body += sensitivity_section(_csv(read, "results/sensitivity/table5.csv", index_col=0), paper)
    if done("wd_sweep"):
        from analysis.studies import wd_sweep
        body += wd_section(_csv(read, "results/wd_sweep/table.csv", index_col="WD"), wd_sweep.PAPER_SMALLEST_WD,
                           wd_sweep.COV_LIMIT_PCT)
    if done("regression"):
        body += regression_section(_json(read, "results/regression/coefficients.json"))
    if done("brazilian_rate") and done("bts_ratio"):
        body += brazilian_section(_json(read, "results/brazilian_rate/chosen.json"),
                                  _csv(read, "results/brazilian_rate/table.csv", index_col=0),
                                  _csv(read, "results/bts_ratio/table.csv", index_col=0),
                                  _json(read, "results/bts_ratio/relationship.json"))
    if done("envelope_resolution"):
        body += resolution_section(_json(read, "results/envelope_resolution/chosen.json"),
                                   _csv(read, "results/envelope_resolution/table.csv", index_col=0))
    cals = {r: _json(read, f"results/calibration/{r}.json") for r in current_cals}
    rock_rows = {}
    table = _csv(read, "campaigns/rocks.csv")
    if table is not None:
        rock_rows = {row["name"]: {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
                     for _, row in table.iterrows()}
    brazilian = {r: _json(read, f"results/calibration/{r}_brazilian.json") for r in current_cals}
    brazilian = {r: c for r, c in brazilian.items() if c and records.current(c)}
    body += calibration_section(cals, rock_rows, brazilian)
    body += envelope_section(_csv(read, "results/envelope/summary.csv", index_col=0))
    bts = _csv(read, "results/bts_rocks/table.csv", index_col=0)
    if bts is not None and all(v == records.MODEL_VERSION for v in cal_versions.values()):
        body += bts_section(bts)
    body += findings_section(read("results/model_change/findings.md"))
    return "\n".join(lines + body).rstrip() + "\n"


def replace_block(text: str, block: str) -> str:
    """``text`` with what lies between BEGIN and END replaced by ``block``."""
    if BEGIN not in text or END not in text:
        raise ValueError(f"README has no results block: put the lines\n{BEGIN}\n{END}\nwhere it goes")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + BEGIN + "\n" + block + END + tail


def current_block(text: str) -> str:
    return text.split(BEGIN, 1)[1].split(END, 1)[0].lstrip("\n")


def main(argv=None) -> int:
    """``COMMITTED=1``: from the files as committed at HEAD, not the working tree (what a clean clone
    holds: for a script that commits records while a campaign writes outputs beside them)."""
    argv = sys.argv[1:] if argv is None else argv
    committed = any(a.upper() in ("COMMITTED=1", "COMMITTED=YES") for a in argv)
    if committed:
        read = reader_at("HEAD")
    else:
        read = read_tree
    text = open(README).read()
    new = replace_block(text, summary(read))
    if new != text:
        records.write_text(README, new)
    print(current_block(new))
    return 0


if __name__ == "__main__":
    sys.exit(main())
