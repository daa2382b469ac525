"""A carved rectangle against the specimen packed in its own walls (`make carving`).

Reads ``results/carving/runs.csv`` (campaign ``carving``: yade_scripts/carving_statistics.py at
w/d 10, 20, 45 x seeds 1-3) and writes ``results/carving/table.csv`` and ``report.md``: per
resolution, the mean and seed-to-seed sd of the walled and the carved specimen's porosity and
bonds per particle, whole and away from the boundary, and the carved-minus-walled difference in
units of the seeds' sd (the question of the issue: does carving give the lab specimen's material?).
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.reporting import markdown_table

FOLDER = os.path.join(records.REPO, "results", "carving")
MEASURES = ("porosity", "bonds_per_particle", "interior_porosity", "interior_bonds_per_particle")


def compare(runs: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for wd, g in runs.groupby("WD"):
        row = {"WD": float(wd), "seeds": int(len(g))}
        for m in MEASURES:
            walls, carved = g[f"walls_{m}"].astype(float), g[f"carved_{m}"].astype(float)
            diff = carved.to_numpy() - walls.to_numpy()      # paired by seed (same genesis seed)
            sd = float(np.sqrt(0.5 * (walls.var(ddof=1) + carved.var(ddof=1)))) if len(g) > 1 else float("nan")
            row.update({f"walls_{m}": float(walls.mean()), f"carved_{m}": float(carved.mean()),
                        f"diff_{m}": float(diff.mean()), f"diff_{m}_in_sd": float(diff.mean() / sd) if sd > 0 else np.nan})
        rows.append(row)
    return pd.DataFrame(rows).set_index("WD")


def report(table: pd.DataFrame) -> str:
    shown = table[[c for c in table.columns if c.startswith(("walls_interior", "carved_interior", "diff_interior"))
                   or c == "seeds"]]
    lines = ["# A carved rectangle against the specimen packed in its walls", "",
             "Made by `make carving` from `results/carving/runs.csv`: for each w/d and seed, the 54 × 108 mm lab "
             "specimen (radius expansion between four walls) and the same rectangle carved from a block packed with "
             "margins (as the Brazilian disc is), before any loading. Interior: particles more than 1.5 median "
             "diameters inside the packing's extent. Differences are carved minus walled, paired by seed, also in "
             "units of the seeds' sd.", "", markdown_table(shown), ""]
    for wd, r in table.iterrows():
        lines.append(f"- w/d {wd:g}: interior porosity {r['walls_interior_porosity']:.4f} walled, "
                     f"{r['carved_interior_porosity']:.4f} carved ({r['diff_interior_porosity']:+.4f}, "
                     f"{r['diff_interior_porosity_in_sd']:+.1f} sd); interior bonds per particle "
                     f"{r['walls_interior_bonds_per_particle']:.3f} against {r['carved_interior_bonds_per_particle']:.3f} "
                     f"({100 * r['diff_interior_bonds_per_particle'] / r['walls_interior_bonds_per_particle']:+.1f} %, "
                     f"{r['diff_interior_bonds_per_particle_in_sd']:+.1f} sd).")
    lines += ["", "Whole-specimen porosity is not comparable: the walled specimen's is over its walls' box (loose "
              "layers along the walls included), the carved one's over the outline with its rim particles whole "
              "(they stick out of it)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    runs = records.read_runs(os.path.join(FOLDER, "runs.csv"))
    table = compare(runs)
    table.to_csv(os.path.join(FOLDER, "table.csv"), float_format="%.5g")
    text = report(table)
    records.write_text(os.path.join(FOLDER, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
