"""Whether the envelopes' w/d resolves the confined strength (``make envelope-resolution``).

Reads ``results/envelope_resolution/runs.csv`` (campaign ``envelope_resolution``: the Table 4 base
at the envelope sweep's top confinement, σ3 = 36 MPa, about half its UCS, at w/d 20, 30 and 45, and
unconfined at w/d 20).  Per w/d: the seeds' mean and sd of σ1 at the peak, of the first peak, E, ν,
steps and wall time, and each mean's difference from the smallest w/d's with its standard error
(other specimens at each w/d: an unpaired comparison, Welch's).

What a change of σ1 means for an envelope: the two-point Hoek–Brown m_i through the unconfined
strength σci (the w/d 20 unconfined runs; UCS changes by about 1 % from w/d 20 to 45 in the w/d
sweep) and (σ3, σ1), m_i = ((σ1 − σ3)² / σci² − 1) σci / σ3, at each w/d.

The decision (``chosen.json``, read by ``make study``): the envelopes' w/d (parameters.ENVELOPE_WD)
is the smallest w/d from which σ1 at the peak of no larger w/d, alone or all of them pooled, differs
by more than two standard errors (DECISION_SE): the same rule as the loading settings' (a setting is
kept unless it can be told apart from the reference).  The report also gives each difference's m_i,
since three seeds cannot tell a few per cent apart.

Where along the loading the w/d tells (``along_the_curves``): each w/d's mean σ1, fraction of bonds
broken and volumetric strain at a few axial strains, read from the runs' curves, so that a difference
of the peaks can be placed in the elastic, the cracking or the broken, frictional stage.  Writes
``table.csv``, ``curves.csv``, ``chosen.json`` and ``report.md``.
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.model import parameters
from analysis.reporting import markdown_table
from analysis.studies.cost_accuracy import welch_differences

FOLDER = os.path.join(records.REPO, "results", "envelope_resolution")
PROPS = ("sigma1_peak_MPa", "sigma1_first_peak_MPa", "E_GPa", "nu")
DECISION_PROP = "sigma1_peak_MPa"
FIRST_PEAK_PROP = "sigma1_first_peak_MPa"
PEAKS = (DECISION_PROP, FIRST_PEAK_PROP)
DECISION_SE = 2.0
# axial strains at which the curves are compared: the first cracks come near 0.5 %, the peaks at 2-3 %
CURVE_STRAINS = (0.005, 0.01, 0.015, 0.02, 0.025)
CURVE_COLUMNS = {"sigma1_MPa": ("stress_Pa", 1e-6), "cracked_fraction": ("cracked_fraction", 1.0),
                 "volumetric_strain_pct": ("volumetric_strain", 100.0)}


def two_point_m_i(sigma_ci: float, sigma3: float, sigma1: float) -> float:
    """Hoek–Brown m_i through (0, σci) and (σ3, σ1): σ1 = σ3 + σci (m_i σ3/σci + 1)^0.5 solved for m_i."""
    return float(((sigma1 - sigma3) ** 2 / sigma_ci ** 2 - 1.0) * sigma_ci / sigma3)


def single_run_se(table: pd.DataFrame, ref: pd.DataFrame, props) -> pd.DataFrame:
    """Welch's standard error where a w/d has a single run (a w/d 45 test can outlast a session on two
    cores): that run taken with the reference's scatter, sd_ref √(1/n_ref + 1)."""
    table = table.copy()
    for prop in props:
        r = ref[prop].astype(float)
        alone = (table["seeds"] == 1) & table[f"se_diff_{prop}_pct"].isna()
        if alone.any() and len(r) > 1:
            table.loc[alone, f"se_diff_{prop}_pct"] = float(100.0 * r.std(ddof=1) * np.sqrt(1.0 / len(r) + 1.0) / abs(r.mean()))
    return table


def resolution(runs: pd.DataFrame) -> dict:
    """The confined runs' table by w/d (differences from the smallest w/d, and the larger ones
    pooled), σci, σ3, each w/d's two-point m_i and the w/d the rule chooses."""
    conf = runs[runs["SIGMA3"].astype(float) > 0]
    unconf = runs[runs["SIGMA3"].astype(float) == 0]
    sigma3 = float(conf["SIGMA3"].astype(float).iloc[0])
    wds = sorted(conf["WD"].astype(float).unique())
    by_wd = {wd: conf[conf["WD"].astype(float) == wd] for wd in wds}
    table = single_run_se(welch_differences([(wd, by_wd[wd]) for wd in wds], by_wd[wds[0]], PROPS), by_wd[wds[0]], PROPS)
    sigma_ci = float(unconf["sigma1_peak_MPa"].astype(float).mean()) if len(unconf) else float("nan")
    table["m_i_two_point"] = [two_point_m_i(sigma_ci, sigma3, s1) for s1 in table[DECISION_PROP]]
    larger = conf[conf["WD"].astype(float) > wds[0]]
    pooled = (single_run_se(welch_differences([(f"> {wds[0]:g}", larger)], by_wd[wds[0]], PEAKS),
                            by_wd[wds[0]], PEAKS) if len(larger) else None)
    return {"table": table, "pooled": pooled, "sigma3": sigma3, "sigma_ci": sigma_ci,
            "envelope_wd": choose(by_wd, DECISION_PROP),
            # the same rule on the intact specimens' first peaks: how much the choice rests on re-hardening
            "envelope_wd_first_peak": choose(by_wd, FIRST_PEAK_PROP),
            "rehardened": int(conf["rehardened"].astype(str).str.lower().eq("true").sum()) if "rehardened" in conf else 0,
            "confined_runs": len(conf)}


def choose(by_wd: dict, prop: str) -> float:
    """The smallest w/d from which no larger w/d's ``prop``, alone or all of them pooled, differs by
    more than DECISION_SE standard errors (the largest w/d if every smaller one is told apart)."""
    wds = sorted(by_wd)
    for i, wd in enumerate(wds[:-1]):
        larger = [(w, by_wd[w]) for w in wds[i + 1:]]
        if len(larger) > 1:
            larger.append(("pooled", pd.concat([g for _, g in larger])))
        d = single_run_se(welch_differences(larger, by_wd[wd], (prop,)), by_wd[wd], (prop,))
        if (d[f"diff_{prop}_pct"].abs() <= DECISION_SE * d[f"se_diff_{prop}_pct"]).all():
            return float(wd)
    return float(wds[-1])


def along_the_curves(runs: pd.DataFrame, curve_of) -> pd.DataFrame:
    """Per confined w/d and axial strain (CURVE_STRAINS): the seeds' mean σ1 (MPa), fraction of the
    bonds broken and volumetric strain (%), interpolated on each run's curve (``curve_of(job)``: its
    DataFrame, or None when it has none), and σ1 against the smallest w/d's at that strain (%).  A run
    whose curve ends before a strain is left out there (``curves``: how many runs count)."""
    conf = runs[runs["SIGMA3"].astype(float) > 0]
    read = {job: curve_of(job) for job in conf["job"]}
    rows = []
    for wd, group in conf.groupby(conf["WD"].astype(float)):
        curves = [read[job] for job in group["job"] if read[job] is not None]
        for e in CURVE_STRAINS:
            reached = [c for c in curves if c["axial_strain"].max() >= e]
            row = {"WD": wd, "strain_pct": 100 * e, "curves": len(reached)}
            for m, (column, scale) in CURVE_COLUMNS.items():
                row[m] = (float(np.mean([np.interp(e, c["axial_strain"], scale * c[column]) for c in reached]))
                          if reached else np.nan)
            rows.append(row)
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    ref = out[out["WD"] == out["WD"].min()].set_index("strain_pct")["sigma1_MPa"]
    out["sigma1_vs_smallest_wd_pct"] = 100 * (out["sigma1_MPa"] / out["strain_pct"].map(ref) - 1)
    return out.set_index(["WD", "strain_pct"])


def curves_note(curves: pd.DataFrame) -> list[str]:
    """The report's line on where along the loading the largest w/d departs from the smallest."""
    if curves.empty or len(curves.index.get_level_values("WD").unique()) < 2:
        return []
    wds = curves.index.get_level_values("WD").unique()
    top = curves.loc[wds[-1]]
    steps = [f"{d:+.1f} % at {e:g} % strain ({c:.2f} of the bonds broken)"
             for e, d, c in zip(top.index, top["sigma1_vs_smallest_wd_pct"], top["cracked_fraction"]) if np.isfinite(d)]
    return [f"σ1 at w/d {wds[-1]:g} against w/d {wds[0]:g}: " + ", ".join(steps) + "."] if steps else []


def chosen_json(res: dict, complete: bool, planned: int, ran: int) -> dict:
    return {"model_version": records.MODEL_VERSION, "campaign": {"complete": complete, "planned": planned, "runs": ran},
            "envelope_wd": res["envelope_wd"], "envelope_wd_first_peak": res["envelope_wd_first_peak"], "rule": f"smallest w/d whose {DECISION_PROP} no larger w/d (alone or "
            f"pooled) differs from by more than {DECISION_SE:g} standard errors", "sigma3_MPa": res["sigma3"]}


def wd_note(wd: float, folder: str = FOLDER) -> str | None:
    """What a user running an envelope at ``wd`` should know of the w/d check (None when it chose ``wd``
    or a coarser one): that it has not answered yet on the current model, or that it chose a finer w/d."""
    path = os.path.join(folder, "chosen.json")
    chosen = records.read(path) if os.path.exists(path) else {}
    if not records.decided(chosen):
        return (f"note: whether w/d {wd:g} resolves the confined strength is not checked on model version "
                f"{records.MODEL_VERSION} yet (make envelope-resolution); the envelope may differ at the "
                "calibration's w/d 45")
    if float(wd) < float(chosen["envelope_wd"]) - 1e-9:
        return (f"note: make envelope-resolution found w/d {wd:g} too coarse for the confined strength and "
                f"chose w/d {float(chosen['envelope_wd']):g} (results/envelope_resolution/report.md): WD= sets it")
    return None


def report(res: dict, complete: bool, curves: pd.DataFrame | None = None) -> str:
    t, wd0 = res["table"], res["table"].index[0]
    lines = [f"# Resolution of the confined strength (base, σ3 = {res['sigma3']:g} MPa)", "",
             "Made by `make envelope-resolution` from `results/envelope_resolution/runs.csv`: the Table 4 base at the "
             f"current loading defaults, σ3 = {res['sigma3']:g} MPa (the envelope sweep's top confinement), at each w/d "
             f"below; differences from w/d {wd0:g}'s mean with their standard errors (Welch: other specimens at each "
             "w/d). `m_i_two_point` is the Hoek–Brown m_i through the unconfined strength σci = "
             f"{res['sigma_ci']:.1f} MPa (w/d {wd0:g}) and the mean (σ3, σ1).", "",
             markdown_table(t), ""]
    single = [wd for wd, n in t["seeds"].items() if n == 1]
    if single:
        lines += [f"w/d {', '.join(f'{wd:g}' for wd in single)}: a single run; its standard error takes w/d {wd0:g}'s "
                  "scatter, σ_ref √(1/n_ref + 1). A run at this confinement and w/d that outlasts a session on two "
                  "cores cannot be scheduled here: why the table has one seed there is in "
                  "docs/confined_compression.md.", ""]
    if res["pooled"] is not None:
        p = res["pooled"].iloc[0]
        lines += [f"All larger w/d pooled ({int(p['seeds'])} runs): σ1 at the peak {p[f'diff_{DECISION_PROP}_pct']:+.1f} ± "
                  f"{p[f'se_diff_{DECISION_PROP}_pct']:.1f} % of w/d {wd0:g}'s, at the first peak "
                  f"{p[f'diff_{FIRST_PEAK_PROP}_pct']:+.1f} ± {p[f'se_diff_{FIRST_PEAK_PROP}_pct']:.1f} %.", ""]
    if curves is not None and len(curves):
        lines += ["## Along the loading", "",
                  "Each w/d's mean over the seeds' curves at a few axial strains (`curves.csv`): σ1 (MPa), the "
                  "fraction of the bonds broken, the volumetric strain (%, compression positive) and σ1 against "
                  f"w/d {wd0:g}'s at the same strain; a run whose curve ends before a strain is left out there.", "",
                  markdown_table(curves.reset_index().set_index("WD").astype({"curves": str})), ""]
        lines += curves_note(curves) + [""]
    top = t.index[-1]
    lines += ["## Decision", ""]
    if not complete:
        lines += ["The campaign is not complete: no decision yet (`make study` waits for it before the envelopes)."]
    else:
        m0, m1 = t.loc[wd0, "m_i_two_point"], t.loc[top, "m_i_two_point"]
        lines += [f"- The envelopes' w/d by the rule (no larger w/d's σ1, alone or pooled, more than {DECISION_SE:g} "
                  f"standard errors from it): **{res['envelope_wd']:g}** (parameters.ENVELOPE_WD is "
                  f"{parameters.ENVELOPE_WD:g}).",
                  f"- The same rule on the first peaks (the intact specimen's failure, before any re-hardening): "
                  f"w/d **{res['envelope_wd_first_peak']:g}**"
                  + (" too." if res["envelope_wd_first_peak"] == res["envelope_wd"] else
                     f": the choice rests on the runs that re-hardened ({res['rehardened']} of the {res['confined_runs']} "
                     "confined runs), that is on the envelopes' fitting the largest σ1, as the lab reports it."),
                  f"- σ1 at w/d {top:g} is {t.loc[top, f'diff_{DECISION_PROP}_pct']:+.1f} ± "
                  f"{t.loc[top, f'se_diff_{DECISION_PROP}_pct']:.1f} % of w/d {wd0:g}'s; the two-point m_i "
                  f"{m0:.1f} at w/d {wd0:g} against {m1:.1f} at w/d {top:g} ({100 * (m0 / m1 - 1):+.0f} %), where a "
                  "calibration's m_i tolerance is 10 %.",
                  f"- One run costs {t.loc[top, 'steps'] / t.loc[wd0, 'steps']:.2g} times the steps and "
                  f"{t.loc[top, 'wall_time_s'] / t.loc[wd0, 'wall_time_s']:.2g} times the wall time at w/d {top:g} "
                  f"as at w/d {wd0:g}."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from analysis.campaign import campaign_runner as cr
    runs = records.read_runs(os.path.join(FOLDER, "runs.csv"))
    rows = cr.read_table(os.path.join(records.REPO, "campaigns", "envelope_resolution.table"))
    complete = all(cr.finished(r) for r in rows)
    if "SIGMA3" not in runs or not (runs["SIGMA3"].astype(float) > 0).any():
        print("envelope-resolution: no confined run yet; nothing written")
        return 0
    res = resolution(runs)
    res["table"].to_csv(os.path.join(FOLDER, "table.csv"), float_format="%.5g")

    def curve_of(job):
        path = records.curve_path(os.path.join(FOLDER, "records", f"{job}.json"))
        return pd.read_csv(path) if os.path.exists(path) else None
    curves = along_the_curves(runs, curve_of)
    curves.to_csv(os.path.join(FOLDER, "curves.csv"), float_format="%.5g")
    records.write_text(os.path.join(FOLDER, "chosen.json"), records.fit_json(chosen_json(res, complete, len(rows), len(runs))))
    text = report(res, complete, curves)
    records.write_text(os.path.join(FOLDER, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
