"""w/d sweep (Section 3.1.4, Fig 7): scatter, means and COV of UCS, E and ν against w/d.

Reads ``results/wd_sweep/runs.csv``; writes ``results/wd_sweep/table.csv`` (per w/d: runs, mean,
sample standard deviation and COV of each property, with the specimen's particles, bonds per
particle and wall time), ``fig7.png`` and ``report.md``.  The report gives, for each property and
for all three together, the smallest w/d from which the COV stays at or below COV_LIMIT_PCT (the
paper: 40 for UCS, 10 for E, 45 for ν, hence 45), the trend of the mean with w/d against the
paper's, how far the mean still moves beyond the paper's w/d 45, and what each ratio costs.
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.reporting import cov_pct, markdown_table, rank_correlation

COV_LIMIT_PCT = 5.0
PROPERTIES = {"UCS": "UCS_MPa", "E": "E_GPa", "nu": "nu"}
PAPER_WD = 45
# Section 3.1.4: "the optimal ratios are 40 and 45 in terms of UCS and ν, but ... 10 for E"
PAPER_SMALLEST_WD = {"UCS": 40, "E": 10, "nu": 45}
# Section 3.1.4: "the average UCS and ν decrease while the E increases as the w/d ratio increases"
PAPER_TREND = {"UCS": "decreases", "E": "increases", "nu": "decreases"}
# a trend is named only when the means are monotone in w/d by Spearman's rank correlation
TREND_MIN_RHO = 0.7
# the cost exponent is fitted where a test's fixed start-up time no longer matters
COST_FIT_MIN_WD = 20
# per-specimen facts carried into the table (mean over the realisations)
SPECIMEN_COLUMNS = {"n_particles": "particles", "bonds_per_particle": "bonds_per_particle",
                    "wall_time_s": "wall_time_s"}


def per_ratio(runs: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for wd, group in runs.groupby("WD"):
        row = {"WD": wd, "runs": int(len(group))}
        for name, col in PROPERTIES.items():
            v = group[col].astype(float)
            row[f"{name}_mean"] = v.mean()
            row[f"{name}_sd"] = v.std(ddof=1)
            row[f"{name}_cov_pct"] = cov_pct(v)
        for col, label in SPECIMEN_COLUMNS.items():
            if col in group:
                row[label] = group[col].astype(float).mean()
        g0 = group["g0_m"] if "g0_m" in group else group.get("G0")      # the gap used (older records: G0)
        if g0 is not None and "mean_radius_m" in group:
            row["g0_over_R"] = (g0.astype(float) / group["mean_radius_m"].astype(float)).mean()
        rows.append(row)
    return pd.DataFrame(rows).set_index("WD").sort_index()


def split_rules(runs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(runs of the default installation-gap rule g0 = G0_RATIO R̄, runs of the fixed g0 = G0,
    G0_RATIO = 0); records without G0_RATIO (model version 1) used the fixed rule as their only one."""
    if "G0_RATIO" not in runs:
        return runs, runs.iloc[0:0]
    fixed = runs["G0_RATIO"].astype(float) == 0
    return runs[~fixed], runs[fixed]


def fixed_rule_table(runs: pd.DataFrame, fixed: pd.DataFrame) -> pd.DataFrame:
    """Per w/d of the fixed-gap runs: their mean UCS, E, ν beside the default rule's on the same
    seeds, and the paired deviation (%)."""
    rows = []
    for wd, group in fixed.groupby("WD"):
        same = runs[(runs["WD"] == wd) & runs["SEED"].isin(group["SEED"])].set_index("SEED")
        group = group.set_index("SEED")
        seeds = sorted(set(group.index) & set(same.index))
        row = {"WD": wd, "seeds": len(seeds)}
        if "g0_m" in group and "mean_radius_m" in group:
            row["g0_over_R_fixed"] = float((group["g0_m"] / group["mean_radius_m"]).mean())
        for name, col in PROPERTIES.items():
            f, d = group.loc[seeds, col].astype(float), same.loc[seeds, col].astype(float)
            row[f"{name}_fixed"] = f.mean()
            row[f"{name}_ratio_rule"] = d.mean()
            row[f"{name}_dev_pct"] = float(100 * ((f - d) / d).mean()) if seeds else np.nan
        rows.append(row)
    return pd.DataFrame(rows).set_index("WD").sort_index() if rows else pd.DataFrame()


def smallest_converged(table: pd.DataFrame, names=tuple(PROPERTIES), limit=COV_LIMIT_PCT):
    """Smallest w/d from which the COV of every named property stays within the limit (None if never)."""
    ok = (table[[f"{n}_cov_pct" for n in names]] <= limit).all(axis=1).to_numpy()
    for i in range(len(ok)):
        if ok[i:].all():
            return float(table.index[i])
    return None


def mean_trend(table: pd.DataFrame, name: str) -> tuple[str, float]:
    """'increases', 'decreases' or 'no monotone trend' for the mean of a property, with Spearman's rho."""
    rho = rank_correlation(table.index, table[f"{name}_mean"])
    if rho >= TREND_MIN_RHO:
        return "increases", rho
    if rho <= -TREND_MIN_RHO:
        return "decreases", rho
    return "no monotone trend", rho


def drift_beyond(table: pd.DataFrame, name: str, wd_from=PAPER_WD) -> dict | None:
    """Change of the mean from w/d ``wd_from`` to the largest w/d, in %, with its standard error.

    Tells whether the mean has settled at the chosen resolution, not only its scatter."""
    if wd_from not in table.index or table.index.max() <= wd_from:
        return None
    a, b = table.loc[wd_from], table.loc[table.index.max()]
    m, s = f"{name}_mean", f"{name}_sd"
    change = 100.0 * (b[m] / a[m] - 1.0)
    se = 100.0 * np.hypot(a[s] / np.sqrt(a["runs"]), b[s] / np.sqrt(b["runs"])) / a[m]
    return {"to_wd": float(table.index.max()), "change_pct": float(change), "se_pct": float(se)}


def plot(runs, table, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, (name, col) in zip(axes, PROPERTIES.items()):
        ax.plot(runs["WD"], runs[col], ".", color="grey", alpha=0.6, label="realisations")
        ax.plot(table.index, table[f"{name}_mean"], "o-", color="C0", label="mean")
        ax.set_xlabel("w/d")
        ax.set_ylabel(col)
        twin = ax.twinx()
        twin.plot(table.index, table[f"{name}_cov_pct"], "s--", color="C3", label="COV")
        twin.axhline(COV_LIMIT_PCT, color="C3", lw=0.7, ls=":")
        twin.set_ylabel("COV (%)", color="C3")
    # one legend for the three panels, above them, so no panel's data hides it
    handles = axes[0].get_lines() + twin.get_lines()[:1]
    fig.legend(handles, ["realisations", "mean", "COV (right axis)"], loc="upper center", ncol=3,
               fontsize=8, bbox_to_anchor=(0.5, 0.93))
    fig.suptitle(f"UCS, E and ν against w/d, {_seeds(table)} realisations each (YADE; cf. the paper's Fig 7); "
                 f"dotted: COV {COV_LIMIT_PCT:g} %")
    fig.tight_layout(rect=(0, 0, 1, 0.88))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _from_wd(value):
    return "never within the sweep" if value is None else f"from w/d = {value:g} on"


def _seeds(table):
    lo, hi = int(table["runs"].min()), int(table["runs"].max())
    return f"{lo}" if lo == hi else f"{lo}–{hi}"


def findings(table: pd.DataFrame) -> list[str]:
    """The report's statements, each set against the paper's Section 3.1.4."""
    lines = []
    overall = smallest_converged(table)
    lines.append(f"- **All three**: COV ≤ {COV_LIMIT_PCT:g} % {_from_wd(overall)} "
                 f"(the paper: {PAPER_WD}).")
    for name in PROPERTIES:
        wd = smallest_converged(table, names=(name,))
        trend, rho = mean_trend(table, name)
        agree = "as in the paper" if trend == PAPER_TREND[name] else f"the paper: it {PAPER_TREND[name]}"
        line = (f"- **{name}**: COV ≤ {COV_LIMIT_PCT:g} % {_from_wd(wd)} (the paper: "
                f"{PAPER_SMALLEST_WD[name]}); the mean {trend} with w/d (Spearman ρ {rho:+.2f}; {agree})")
        drift = drift_beyond(table, name)
        if drift is not None:
            line += (f"; from w/d {PAPER_WD} to {drift['to_wd']:g} it moves {drift['change_pct']:+.1f} % "
                     f"± {drift['se_pct']:.1f} % (one standard error)")
        lines.append(line + ".")
    return lines


def cost_lines(table: pd.DataFrame) -> list[str]:
    if "wall_time_s" not in table or PAPER_WD not in table.index:
        return []
    t = table["wall_time_s"]
    big = t[t.index >= COST_FIT_MIN_WD] if (t.index >= COST_FIT_MIN_WD).sum() >= 2 else t
    slope = np.polyfit(np.log(big.index.to_numpy(float)), np.log(big.to_numpy(float)), 1)[0]
    total_h = float((t * table["runs"]).sum()) / 3600.0
    return [f"- One UCS test at w/d {PAPER_WD} takes {t[PAPER_WD]:.0f} s of one core "
            f"({table.loc[PAPER_WD, 'particles']:.0f} particles); at w/d {table.index.max():g}, "
            f"{t.iloc[-1]:.0f} s; at w/d {table.index.min():g}, {t.iloc[0]:.1f} s.",
            f"- From w/d {big.index.min():g} on, wall time grows as (w/d)^{slope:.2f} (particles ∝ "
            "(w/d)² and the stable time step ∝ particle size, so about (w/d)³ is expected; below, "
            "start-up costs dominate).",
            f"- The whole sweep: {total_h:.1f} core-hours of tests (half that on two cores), "
            f"{100 * float(t.iloc[-1] * table['runs'].iloc[-1]) / 3600 / total_h:.0f} % of it at "
            f"w/d {table.index.max():g}."]


def report(runs: pd.DataFrame, table: pd.DataFrame, fixed_table: pd.DataFrame = None) -> str:
    lines = ["# Specimen resolution: the w/d sweep (Fig 7)", "",
             f"Made by `make wd-sweep` from `results/wd_sweep/runs.csv` ({len(runs)} UCS tests: "
             f"{table.index.size} ratios × {_seeds(table)} seeds, "
             "Table 4 base parameters, 54 × 108 mm). COV = sample standard deviation / mean.", "",
             markdown_table(table), "", "![Fig 7](fig7.png)", "",
             "## Against the paper (Section 3.1.4)", ""] + findings(table)
    cost = cost_lines(table)
    if cost:
        lines += ["", "## What resolution costs", ""] + cost
    if fixed_table is not None and not fixed_table.empty:
        lines += ["", "## The installation-gap rule", "",
                  "The sweep uses g0 = R̄/6 (the default: the same gap per particle at every w/d, and the paper's "
                  "1e-4 m at w/d 45). The paper's fixed g0 = 1e-4 m was run at a few ratios on the same seeds "
                  "(deviations are paired, fixed against the default rule):", "",
                  markdown_table(fixed_table), ""]
        worst = fixed_table["UCS_dev_pct"].abs().idxmax()
        lines.append(f"- With the fixed gap, UCS at w/d {worst:g} is {fixed_table.loc[worst, 'UCS_dev_pct']:+.1f} % "
                     f"from the default rule's (E {fixed_table.loc[worst, 'E_dev_pct']:+.1f} %): a fixed length is a "
                     "smaller gap per particle in a coarse specimen, so it has fewer bonds; the size effect of "
                     "the paper's Fig 7 is partly this.")
    if "bonds_per_particle" in table:
        b = table["bonds_per_particle"]
        lines += ["", "## Why the means move", "",
                  f"- Bonds per particle rise from {b.iloc[0]:.2f} at w/d {table.index.min():g} to "
                  f"{b.iloc[-1]:.2f} at {table.index.max():g}. Two things raise them: particles on the "
                  "specimen's sides have fewer bonded neighbours, and their share falls as d/w"]
        if "g0_over_R" in table:
            g = table["g0_over_R"]
            if np.isclose(g.min(), g.max(), rtol=0.02):
                lines[-1] += (f"; the installation gap is the same per particle at every ratio (g0 = "
                              f"{g.mean():.3f} R̄), so it is not a cause here")
            else:
                lines[-1] += (f"; and the installation gap g0 is a fixed length, so pairs up to "
                              f"{g.iloc[0]:.3f} R̄ apart are bonded at w/d {table.index.min():g} but up to "
                              f"{g.iloc[-1]:.3f} R̄ at {table.index.max():g}")
        lines[-1] += (". A denser bond network is stiffer and stronger, which fits the rise of E and UCS "
                      "with w/d; the sweep alone does not separate the two causes.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    folder = os.path.join(records.REPO, "results", "wd_sweep")
    runs, fixed = split_rules(records.read_runs(os.path.join(folder, "runs.csv")))
    table = per_ratio(runs)
    fixed_table = fixed_rule_table(runs, fixed)
    text = report(runs, table, fixed_table)   # everything computed before the first file is written
    table.to_csv(os.path.join(folder, "table.csv"), float_format="%.5g")
    if not fixed_table.empty:
        fixed_table.to_csv(os.path.join(folder, "fixed_g0.csv"), float_format="%.5g")
    plot(runs, table, os.path.join(folder, "fig7.png"))
    records.write_text(os.path.join(folder, "report.md"), text)
    print("\n".join(findings(table)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
