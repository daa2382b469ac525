"""Which installation-gap rule makes the material independent of the resolution.

Reads ``results/g0_rule/runs.csv`` (campaign ``g0_rule``: UCS tests at w/d 20 and 30, seeds 1-3,
with g0 = R̄/6 and with the paper's fixed g0 = 1e-4 m) and the w/d 45 UCS tests of
``results/model_change/runs.csv`` (the two rules give the same gap there).  A rule is
resolution-consistent when E and UCS at w/d 20 and 30 stay within the seed scatter of w/d 45's.
Writes ``table.csv`` and ``report.md``.
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.reporting import markdown_table

FOLDER = os.path.join(records.REPO, "results", "g0_rule")
PROPS = ["UCS_MPa", "E_GPa", "nu", "bonds_per_particle"]


def rule_of(row) -> str:
    return "fixed 1e-4 m" if float(row.get("G0_RATIO", 0) or 0) == 0 else "R/6"


def per_rule(runs: pd.DataFrame, reference: pd.DataFrame) -> pd.DataFrame:
    rows = []
    both = pd.concat([runs.assign(rule=runs.apply(rule_of, axis=1)),
                      pd.concat([reference.assign(rule="R/6"), reference.assign(rule="fixed 1e-4 m")])])
    for (rule, wd), g in both.groupby(["rule", "WD"]):
        row = {"rule": rule, "WD": wd, "runs": len(g), "g0_over_R": float((g["g0_m"] / (0.5 * g["WIDTH"] / g["WD"])).mean())}
        for p in PROPS:
            row[p] = g[p].mean()
            row[p + "_sd"] = g[p].std(ddof=1)
        rows.append(row)
    table = pd.DataFrame(rows).set_index(["rule", "WD"]).sort_index()
    ref = table.xs(45.0, level="WD")
    for p in ("UCS_MPa", "E_GPa"):
        table[p + "_vs_wd45_pct"] = [100 * (v / ref.loc[r, p] - 1) for (r, _), v in table[p].items()]
    return table


def report(table: pd.DataFrame) -> str:
    def spread(rule, p):
        return float(table.loc[rule, p + "_vs_wd45_pct"].abs().max())
    sd45 = 100 * table.loc[("R/6", 45.0), "UCS_MPa_sd"] / table.loc[("R/6", 45.0), "UCS_MPa"]
    lines = ["# The installation gap: g0 = R̄/6 against the paper's fixed 1e-4 m", "",
             "Made by `make g0-rule` from `results/g0_rule/runs.csv` and the w/d 45 UCS tests of "
             "`results/model_change/runs.csv` (both rules give g0 = 1e-4 m there). Mean (and sample sd) "
             "of three seeds at the Table 4 base; `_vs_wd45_pct` is the change from w/d 45's mean.", "",
             markdown_table(table.reset_index().set_index("rule"), digits=4), "",
             "## Decision", "",
             f"- With g0 = R̄/6 the largest departure from w/d 45 is {spread('R/6', 'UCS_MPa'):.1f} % in UCS "
             f"and {spread('R/6', 'E_GPa'):.1f} % in E; with the fixed 1e-4 m it is "
             f"{spread('fixed 1e-4 m', 'UCS_MPa'):.1f} % and {spread('fixed 1e-4 m', 'E_GPa'):.1f} % "
             f"(one w/d-45 seed's UCS scatters by about {sd45:.1f} %).",
             f"- Bonds per particle: {table.loc['R/6', 'bonds_per_particle'].round(2).tolist()} with R̄/6, "
             f"{table.loc['fixed 1e-4 m', 'bonds_per_particle'].round(2).tolist()} with the fixed gap "
             "(w/d 20, 30, 45).",
             "- Default: G0_RATIO = 1/6. A fixed length makes the bond network, hence the material, depend on "
             "the particle size; a gap in proportion to the particles keeps the network, and at w/d 45 it is "
             "the paper's 1e-4 m, so the paper's Table 3 holds there. `G0_RATIO=0 G0=1e-4` gives the "
             "paper's rule at any resolution."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    runs = records.read_runs(os.path.join(FOLDER, "runs.csv"))
    ref = records.read_runs(os.path.join(records.REPO, "results", "model_change", "runs.csv"))
    ref = ref[ref["test"] == "uniaxial_compression"]
    records.require_one_version(pd.concat([runs, ref]))
    table = per_rule(runs, ref)
    text = report(table)
    table.to_csv(os.path.join(FOLDER, "table.csv"), float_format="%.5g")
    records.write_text(os.path.join(FOLDER, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
