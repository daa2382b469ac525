"""BTS against direct tension (`make bts-ratio`): the Brazilian strength over the direct tensile
strength of the same specimens' material, at the base and a few points of k*, t (t/c) and φb.

Reads ``results/bts_ratio/runs.csv`` (jobs ``brazilian_<point>_seed<k>`` and ``dtt_<point>_seed<k>``),
pairs each Brazilian test with the DTT of the same point and seed, and writes under
``results/bts_ratio/``: ``table.csv`` (per point: the micro-parameters that differ from the base,
mean BTS, mean TS, mean and sd of the paired ratio BTS/TS, the fraction of first cracks on the
loaded diameter) and ``report.md``.  Laboratory Brazilian strengths are usually comparable to the
direct tensile strength or somewhat above it; the report says where the model stands and how the
ratio moves with each micro-parameter.
"""
from __future__ import annotations

import os
import re
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.reporting import markdown_table

JOB = re.compile(r"^(?P<test>brazilian|dtt)_(?P<point>.+)_seed(?P<seed>\d+)$")
MICRO = ("K_STAR", "E_STAR", "T_BOND", "C_BOND", "PHI_B", "MU")


def ratio_table(runs: pd.DataFrame) -> pd.DataFrame:
    parsed = runs["job"].str.extract(JOB)
    if parsed["test"].isna().any():
        raise ValueError(f"job names not of the form <brazilian|dtt>_<point>_seed<k>: "
                         f"{runs.loc[parsed['test'].isna(), 'job'].tolist()[:5]}")
    runs = runs.assign(test=parsed["test"], point=parsed["point"], seed=parsed["seed"].astype(int))
    rows = []
    for point, group in runs.groupby("point", sort=False):
        bts = group[group["test"] == "brazilian"].set_index("seed")
        ts = group[group["test"] == "dtt"].set_index("seed")
        seeds = sorted(set(bts.index) & set(ts.index))
        ratio = bts.loc[seeds, "BTS_MPa"] / ts.loc[seeds, "TS_MPa"]
        row = {"point": point, **{k: float(group[k].iloc[0]) for k in MICRO if k in group}, "pairs": len(seeds),
               "BTS_MPa": float(bts["BTS_MPa"].mean()) if len(bts) else np.nan,
               "TS_MPa": float(ts["TS_MPa"].mean()) if len(ts) else np.nan,
               "BTS_over_TS": float(ratio.mean()) if seeds else np.nan,
               "BTS_over_TS_sd": float(ratio.std(ddof=1)) if len(seeds) > 1 else np.nan}
        if "first_cracks_on_diameter_fraction" in bts:
            row["cracks_on_diameter"] = float(bts["first_cracks_on_diameter_fraction"].mean())
        rows.append(row)
    return pd.DataFrame(rows).set_index("point")


def report(table: pd.DataFrame) -> str:
    lines = ["# Brazilian strength against direct tension", "",
             "Made by `make bts-ratio` from `results/bts_ratio/runs.csv`: a Brazilian test (disc of 54 mm, jaws of "
             "20°) and a direct tension test of the same micro-parameters and seed, w/d 45; the ratio is paired "
             "per seed.", "", markdown_table(table), ""]
    if "base" in table.index:
        b = table.loc["base"]
        lines.append(f"- At the Table 4 base BTS/TS = {b['BTS_over_TS']:.2f} ± {b['BTS_over_TS_sd']:.2f} "
                     f"(BTS {b['BTS_MPa']:.2f}, TS {b['TS_MPa']:.2f} MPa). Laboratory Brazilian strengths are usually "
                     "comparable to the direct tensile strength or somewhat above it.")
        for point, r in table.drop(index="base").iterrows():
            changed = [k for k in MICRO if k in table and not np.isclose(r[k], b[k])]
            what = ", ".join(f"{k} {b[k]:g} → {r[k]:g}" for k in changed)
            lines.append(f"- {what}: BTS/TS {r['BTS_over_TS']:.2f} ({100 * (r['BTS_over_TS'] / b['BTS_over_TS'] - 1):+.0f} %).")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    folder = os.path.join(records.REPO, "results", "bts_ratio")
    table = ratio_table(records.read_runs(os.path.join(folder, "runs.csv")))
    text = report(table)
    table.to_csv(os.path.join(folder, "table.csv"), float_format="%.5g")
    records.write_text(os.path.join(folder, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
