"""w/d sweep (Section 3.1.4, Fig 7): scatter, means and COV of UCS, E and ν against w/d.

Reads ``results/wd_sweep/runs.csv``; writes ``results/wd_sweep/table.csv`` (per w/d: runs, mean,
sample standard deviation and COV of each property), ``fig7.png`` and ``report.md`` with the
smallest w/d from which the COV of all three stays at or below COV_LIMIT_PCT (the paper: 45).
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pandas as pd

from analysis import records
from analysis.reporting import cov_pct, markdown_table

COV_LIMIT_PCT = 5.0
PROPERTIES = {"UCS": "UCS_MPa", "E": "E_GPa", "nu": "nu"}
PAPER_WD = 45


def per_ratio(runs: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for wd, group in runs.groupby("WD"):
        row = {"WD": wd, "runs": len(group)}
        for name, col in PROPERTIES.items():
            v = group[col].astype(float)
            row[f"{name}_mean"] = v.mean()
            row[f"{name}_sd"] = v.std(ddof=1)
            row[f"{name}_cov_pct"] = cov_pct(v)
        rows.append(row)
    return pd.DataFrame(rows).set_index("WD").sort_index()


def smallest_converged(table: pd.DataFrame, limit=COV_LIMIT_PCT):
    """Smallest w/d from which the COV of every property stays within the limit (None if never)."""
    ok = (table[[f"{n}_cov_pct" for n in PROPERTIES]] <= limit).all(axis=1).to_numpy()
    for i in range(len(ok)):
        if ok[i:].all():
            return float(table.index[i])
    return None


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
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("UCS, E and ν against w/d, 10 realisations each (YADE; cf. the paper's Fig 7)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    folder = os.path.join(records.REPO, "results", "wd_sweep")
    runs = pd.read_csv(os.path.join(folder, "runs.csv"))
    table = per_ratio(runs)
    table.to_csv(os.path.join(folder, "table.csv"), float_format="%.5g")
    plot(runs, table, os.path.join(folder, "fig7.png"))
    wd = smallest_converged(table)
    verdict = (f"The COV of UCS, E and ν stays at or below {COV_LIMIT_PCT:g} % from w/d = {wd:g} on "
               f"(the paper: {PAPER_WD})." if wd is not None else
               f"No w/d in the sweep keeps all three COVs at or below {COV_LIMIT_PCT:g} %.")
    lines = ["# Specimen resolution: the w/d sweep (Fig 7)", "",
             f"Made by `make wd-sweep` from `results/wd_sweep/runs.csv` ({len(runs)} runs).", "",
             markdown_table(table), "", "![Fig 7](fig7.png)", "", verdict]
    with open(os.path.join(folder, "report.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print(verdict)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
