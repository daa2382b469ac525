"""One-at-a-time sensitivity (Section 3.2, Table 5, Fig 8) from the sensitivity campaign's runs.

For each micro-parameter, the runs where the other four sit at the Table 4 base form its sweep;
the COV (sample standard deviation over the mean, in %) of E, ν, UCS and TS over that sweep is its
row of Table 5.  Writes, under ``results/sensitivity/``: ``table5.csv``, ``fig8.png`` (each
property normalised by its maximum against each parameter, five panels) and ``report.md`` (our
Table 5 beside the paper's, and a verdict on each claim of Section 3.2).

Loading rate: the sweeps run with the rate-scaled speed (analysis.lab.loading).  The companion campaign
``sensitivity_fixed_speed`` repeats the runs whose speed that changes (UCS along E* and c, DTT along
E* and t) at the fixed base speed; ``rate_effect.csv`` / ``rate_effect.png`` and a section of the
report set both side by side.  Records made before RATE_SCALED existed were run at the fixed speed.
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.campaign.campaign_tables import SENSITIVITY_BASE, SENSITIVITY_LEVELS
from analysis.reporting import cov_pct, markdown_table

PROPERTIES = {"E": "E_GPa", "nu": "nu", "UCS": "UCS_MPa", "TS": "TS_MPa"}
PAPER_ROWS = {"K_STAR": "k_star", "E_STAR": "E_star", "T_BOND": "t", "C_BOND": "c", "PHI_B": "phi_b"}
LABELS = {"K_STAR": "k*", "E_STAR": "E* (GPa)", "T_BOND": "t (MPa)", "C_BOND": "c (MPa)", "PHI_B": "φb (°)"}
# Section 3.2: the property each parameter drives
PAPER_CLAIMS = [("E", "E_STAR"), ("nu", "K_STAR"), ("TS", "T_BOND"), ("UCS", "C_BOND"), ("UCS", "PHI_B")]


def settings(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per micro-parameter set: its inputs and the four properties (UCS and DTT merged)."""
    keys = list(SENSITIVITY_BASE)
    ucs = runs[runs["test"] == "uniaxial_compression"].set_index(keys)[["E_GPa", "nu", "UCS_MPa"]]
    dtt = runs[runs["test"] == "direct_tension"].set_index(keys)[["TS_MPa"]]
    return ucs.join(dtt, how="inner").reset_index()


def sweep(table: pd.DataFrame, parameter: str, levels_of: dict = None) -> pd.DataFrame:
    """The rows of one parameter's sweep, at its design levels, sorted."""
    levels = (levels_of or SENSITIVITY_LEVELS)[parameter]
    others = [k for k in SENSITIVITY_BASE if k != parameter]
    mask = np.ones(len(table), bool)
    for k in others:
        mask &= np.isclose(table[k].astype(float), SENSITIVITY_BASE[k])
    rows = table[mask & table[parameter].astype(float).apply(
        lambda x: any(np.isclose(x, lv) for lv in levels))]
    return rows.sort_values(parameter)


def table5(table: pd.DataFrame, levels_of: dict = None) -> pd.DataFrame:
    rows = {}
    for parameter in SENSITIVITY_LEVELS:
        s = sweep(table, parameter, levels_of)
        rows[parameter] = {p: cov_pct(s[c]) if len(s) > 1 else float("nan") for p, c in PROPERTIES.items()}
        rows[parameter]["levels"] = len(s)
    out = pd.DataFrame(rows).T
    out.index.name = "parameter"
    return out


def claims(ours: pd.DataFrame, paper: pd.DataFrame) -> list[str]:
    lines = []
    for prop, parameter in PAPER_CLAIMS:
        col = ours[prop]
        top = col.idxmax()
        if prop == "UCS":
            ok = parameter in col.sort_values(ascending=False).index[:2]
            rank = list(col.sort_values(ascending=False).index).index(parameter) + 1
            verdict = "reproduced" if ok else "not reproduced"
            if ok and col[parameter] < 0.5 * paper.loc[parameter, prop]:
                verdict = "reproduced in rank only, with less than half the paper's COV"
            lines.append(f"- {prop} driven by {LABELS[parameter]}: {verdict} (COV {col[parameter]:.2f} %, "
                         f"rank {rank} of 5 for UCS; paper {paper.loc[parameter, prop]:.2f} %).")
        else:
            verdict = "reproduced" if top == parameter else f"not reproduced (largest: {LABELS[top]})"
            lines.append(f"- {prop} driven by {LABELS[parameter]}: {verdict} (COV {col[parameter]:.2f} % against "
                         f"at most {col.drop(parameter).max():.2f} % for the others; paper "
                         f"{paper.loc[parameter, prop]:.2f} %).")
    for prop in PROPERTIES:
        o = list(ours[prop].sort_values(ascending=False).index)
        p = list(paper[prop].sort_values(ascending=False).index)
        same = "same" if o == p else "different"
        lines.append(f"- COV ranking for {prop}: ours {' > '.join(LABELS[x] for x in o)}; paper "
                     f"{' > '.join(LABELS[x] for x in p)} ({same}).")
    return lines


# sweeps whose loading speed the rate scaling changes, and the properties it changes there
RATE_SWEEPS = {"E_STAR": ("UCS", "TS"), "C_BOND": ("UCS",), "T_BOND": ("UCS", "TS")}


def rate_effect(scaled: pd.DataFrame, fixed_runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (parameter, level, property): the value at the scaled and at the fixed speed.
    Where both speeds are the same (the base, and levels the rule leaves alone) one run serves both."""
    from analysis.lab import loading
    from analysis.model import parameters
    keys = list(SENSITIVITY_BASE)
    rows = []
    for parameter, props in RATE_SWEEPS.items():
        s = sweep(scaled, parameter)
        for prop in props:
            test = "uniaxial_compression" if prop == "UCS" else "direct_tension"
            col = PROPERTIES[prop]
            f = fixed_runs[fixed_runs["test"] == test]
            for _, row in s.iterrows():
                level = float(row[parameter])
                lab_test = "ucs" if prop == "UCS" else "dtt"
                inputs = dict(parameters.defaults(lab_test), **{k: float(row[k]) for k in keys})
                if loading.platen_speed(lab_test, inputs) == float(inputs["V_PLATEN"]):   # rule leaves it alone
                    at_fixed = row[col]
                else:
                    match = f[np.logical_and.reduce([np.isclose(f[k].astype(float), float(row[k])) for k in keys])]
                    at_fixed = float(match[col].iloc[0]) if len(match) else float("nan")
                rows.append({"parameter": parameter, "level": level, "property": prop, "rate_scaled": row[col],
                             "fixed_speed": at_fixed, "fixed_over_scaled_pct": 100 * (at_fixed / row[col] - 1)})
    return pd.DataFrame(rows)


def plot_rate_effect(effect: pd.DataFrame, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    groups = list(effect.groupby(["parameter", "property"], sort=False))
    fig, axes = plt.subplots(1, len(groups), figsize=(4 * len(groups), 3.6))
    for ax, ((parameter, prop), g) in zip(np.atleast_1d(axes), groups):
        ax.plot(g["level"], g["rate_scaled"], "o-", label="rate-scaled speed")
        ax.plot(g["level"], g["fixed_speed"], "s--", label="fixed base speed")
        ax.set_xlabel(LABELS[parameter])
        ax.set_ylabel(f"{prop} ({PROPERTIES[prop].split('_')[1]})")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle("Loading rate: each sweep at the rate-scaled and at the fixed platen speed (w/d 45)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# a difference of rises below this (percentage points) is within one run's scatter (3-7 % in UCS)
RATE_GAP_NEGLIGIBLE_PCT = 1.0


def rate_lines(effect: pd.DataFrame, slow: pd.DataFrame = None) -> list[str]:
    lines = ["## Loading rate", "",
             "The runs above load every set after as many elastic wave transits as the base "
             "(`analysis/lab/loading.py`). At the paper's fixed speed instead, a stiffer or weaker set is "
             "loaded more dynamically. The same sweeps at the fixed base speed "
             "(`campaigns/sensitivity_fixed_speed.table`):", ""]
    table = effect.copy()
    table["parameter"] = table["parameter"].map(LABELS)
    table = table.rename(columns={"rate_scaled": "rate-scaled", "fixed_speed": "fixed speed",
                                  "fixed_over_scaled_pct": "fixed/scaled − 1 (%)"})
    lines += [markdown_table(table.set_index("parameter")), ""]
    for (parameter, prop), g in effect.groupby(["parameter", "property"], sort=False):
        if g["fixed_speed"].isna().any():
            lines.append(f"- {prop} along {LABELS[parameter]}: fixed-speed runs not all in yet.")
            continue
        lines.append(f"- {prop} along {LABELS[parameter]}: COV {cov_pct(g['rate_scaled']):.2f} % rate-scaled, "
                     f"{cov_pct(g['fixed_speed']):.2f} % at the fixed speed; fixed minus scaled from "
                     f"{g['fixed_over_scaled_pct'].min():+.1f} % to {g['fixed_over_scaled_pct'].max():+.1f} %.")
    if slow is not None and len(slow):
        v_slow = float(slow["V_PLATEN"].iloc[0]) if "V_PLATEN" in slow else float("nan")
        lines += ["", f"Slow references (fixed {v_slow:g} m/s, half the base speed) for strong cohesion, where "
                  "compression is paced by t: the rate-scaled runs against them:", ""]
        for _, r in slow.iterrows():
            match = effect[(effect["parameter"] == "C_BOND") & np.isclose(effect["level"], float(r["C_BOND"]))
                           & (effect["property"] == "UCS")]
            if len(match):
                scaled = float(match["rate_scaled"].iloc[0])
                lines.append(f"- c = {float(r['C_BOND']):g} MPa: UCS {scaled:.2f} MPa rate-scaled, {r['UCS_MPa']:.2f} MPa "
                             f"slow ({100 * (scaled / r['UCS_MPa'] - 1):+.1f} %).")
    e = effect[(effect["parameter"] == "E_STAR") & (effect["property"] == "UCS")].sort_values("level")
    if len(e) > 1 and not e["fixed_speed"].isna().any():
        rise = {k: 100 * (e[k].iloc[-1] / e[k].iloc[0] - 1) for k in ("fixed_speed", "rate_scaled")}
        share = 1 - rise["rate_scaled"] / rise["fixed_speed"] if rise["fixed_speed"] > 0 else float("nan")
        gap = rise["fixed_speed"] - rise["rate_scaled"]
        lines += ["", f"From E* = {e['level'].iloc[0]:g} to {e['level'].iloc[-1]:g} GPa, UCS rises by "
                  f"{rise['fixed_speed']:.1f} % at the fixed speed and by {rise['rate_scaled']:.1f} % when every set "
                  "is loaded equally quasi-statically."]
        if abs(gap) < RATE_GAP_NEGLIGIBLE_PCT:
            lines[-1] += (f" The loading rate adds {gap:+.1f} points to that rise, less than one single run's "
                          "scatter: at these loading defaults the E* dependence of UCS (the E*/c term of the "
                          "paper's Eq 20) is not a loading-rate effect.")
        else:
            lines[-1] += (f" {100 * share:.0f} % of the fixed-speed rise is a loading-rate effect. The paper's Eq 20 "
                          "has a positive E*/c term (UCS/c grows by 0.1419 per GPa/MPa); at a fixed platen speed "
                          "part of that term may be the same rate effect.")
    return lines + ["", "![rate effect](rate_effect.png)", ""]


def paper_table5() -> pd.DataFrame:
    ref = json.load(open(os.path.join(records.REPO, "analysis", "paper_reference.json")))["table5_cov_pct"]
    rows = {param: dict(zip(ref["columns"], ref[key])) for param, key in PAPER_ROWS.items()}
    out = pd.DataFrame(rows).T
    out.index.name = "parameter"
    return out


def plot(table: pd.DataFrame, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.6), sharey=True)
    for ax, parameter in zip(axes, SENSITIVITY_LEVELS):
        s = sweep(table, parameter)
        x = s[parameter].astype(float)
        for (name, col), marker in zip(PROPERTIES.items(), "osD^"):
            ax.plot(x, s[col] / s[col].max(), marker + "-", label=name)
        ax.set_xlabel(LABELS[parameter])
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("property / its maximum")
    axes[0].legend(fontsize=8)
    fig.suptitle("Macro-properties against each micro-parameter (YADE, w/d 45; cf. the paper's Fig 8)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    folder = os.path.join(records.REPO, "results", "sensitivity")
    runs = records.read_runs(os.path.join(folder, "runs.csv"))
    table = settings(runs)
    ours = table5(table)
    paper = paper_table5()
    ours.to_csv(os.path.join(folder, "table5.csv"), float_format="%.4g")
    plot(table, os.path.join(folder, "fig8.png"))
    side = pd.concat({"YADE": ours[list(PROPERTIES)], "paper (PFC2D)": paper[list(PROPERTIES)]}, axis=1)
    side.columns = [f"{a} {b}" for a, b in side.columns]
    side.index = [LABELS[i] for i in side.index]
    side.index.name = "COV (%)"
    ranges = "; ".join(f"{LABELS[k]} {v[0]:g}–{v[-1]:g}" for k, v in SENSITIVITY_LEVELS.items())
    lines = ["# Sensitivity of E, ν, UCS, TS to each micro-parameter (Table 5, Fig 8)", "",
             f"Made by `make sensitivity` from `results/sensitivity/runs.csv` ({len(runs)} runs, w/d "
             f"{runs['WD'].iloc[0]:g}). Levels: {ranges} (five each, others at the Table 4 base). The paper gives "
             "only the k* range, so COVs of the other rows depend on our ranges.", "",
             markdown_table(side), "", "![Fig 8](fig8.png)", "", "## The paper's claims (Section 3.2)", ""]
    lines += claims(ours, paper)
    fixed_csv = os.path.join(records.REPO, "results", "sensitivity_fixed_speed", "runs.csv")
    if os.path.exists(fixed_csv):
        fixed = records.read_runs(fixed_csv)
        is_slow = fixed["job"].str.endswith("_slow")
        effect = rate_effect(table, fixed[~is_slow])
        effect.to_csv(os.path.join(folder, "rate_effect.csv"), index=False, float_format="%.5g")
        plot_rate_effect(effect, os.path.join(folder, "rate_effect.png"))
        lines += [""] + rate_lines(effect, fixed[is_slow])
    records.write_text(os.path.join(folder, "report.md"), "\n".join(lines) + "\n")
    print(markdown_table(side))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
