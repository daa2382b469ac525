"""A carved rectangle against the specimen packed in its own walls (`make carving`).

Reads ``results/carving/runs.csv`` (campaign ``carving``: yade_scripts/carving_statistics.py at
w/d 10, 20, 45 x seeds 1-3, and UCS tests of the carved rectangle, CARVED=1, at w/d 45 x seeds
1-3) and writes ``results/carving/table.csv``, ``ucs.csv`` and ``report.md``: per resolution, the
mean and seed-to-seed sd of the walled and the carved specimen's porosity and bonds per particle,
whole and away from the boundary, and the carved-minus-walled difference in units of the seeds' sd
(the question of the issue: does carving give the lab specimen's material?); then UCS, E, E_gauge
and ν of the carved rectangle against the walled specimen's UCS tests at the same inputs and seeds,
which the accuracy/time study ran at the loading defaults (results/cost_accuracy/runs.csv), as two
samples (a seed makes unrelated packings for the two geneses).
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.model import parameters
from analysis.reporting import markdown_table

FOLDER = os.path.join(records.REPO, "results", "carving")
WALLED_UCS = os.path.join(records.REPO, "results", "cost_accuracy", "runs.csv")
MEASURES = ("porosity", "bonds_per_particle", "interior_porosity", "interior_bonds_per_particle")
UCS_MEASURES = ("UCS_MPa", "E_GPa", "E_gauge_GPa", "nu")
# inputs the walled test must share with the carved one (all but the carving itself)
SAME_INPUTS = [n for n in parameters.inputs_of("ucs") if n not in ("CARVED", "PICTURE", "VTK")]


def compare(runs: pd.DataFrame) -> pd.DataFrame:
    """Packing statistics, walled against carved, per w/d (the carving_statistics records)."""
    rows = []
    for wd, g in runs.dropna(subset=["walls_interior_porosity"]).groupby("WD"):
        row = {"WD": float(wd), "seeds": int(len(g))}
        for m in MEASURES:
            walls, carved = g[f"walls_{m}"].astype(float), g[f"carved_{m}"].astype(float)
            # two samples: one seed gives unrelated packings for the two geneses, so no pairing is used
            diff = carved.to_numpy() - walls.to_numpy()
            sd = float(np.sqrt(0.5 * (walls.var(ddof=1) + carved.var(ddof=1)))) if len(g) > 1 else float("nan")
            row.update({f"walls_{m}": float(walls.mean()), f"carved_{m}": float(carved.mean()),
                        f"diff_{m}": float(diff.mean()), f"diff_{m}_in_sd": float(diff.mean() / sd) if sd > 0 else np.nan})
        rows.append(row)
    return pd.DataFrame(rows).set_index("WD")


def walled_twins(carved: pd.DataFrame, walled_runs: pd.DataFrame) -> pd.DataFrame:
    """For each carved UCS test, the walled UCS test at the same seed and inputs (one row each, in
    the carved tests' order); LookupError naming the first carved test without one."""
    walled_runs = walled_runs[walled_runs["test"] == "uniaxial_compression"]
    twins = []
    for _, c in carved.iterrows():
        same = np.ones(len(walled_runs), bool)
        for name in SAME_INPUTS:
            if name in walled_runs and name in c:
                same &= np.isclose(walled_runs[name].astype(float), float(c[name]), rtol=1e-9, equal_nan=True)
        if not same.any():
            raise LookupError(f"no walled UCS test at the inputs of {c['job']} in {WALLED_UCS}")
        twins.append(walled_runs[same].iloc[0])
    return pd.DataFrame(twins).reset_index(drop=True)


def compare_ucs(carved: pd.DataFrame, walled: pd.DataFrame) -> pd.DataFrame:
    """Per measure: walled and carved means and seed-to-seed sds, the difference of the means (%),
    and that difference over its standard error.  The same seed makes unrelated packings for the
    two geneses (the carved block is a larger box), so the tests are two samples, not pairs."""
    rows = []
    for m in UCS_MEASURES:
        w, c = walled[m].astype(float).to_numpy(), carved[m].astype(float).to_numpy()
        sw = float(np.std(w, ddof=1)) if len(w) > 1 else float("nan")
        sc = float(np.std(c, ddof=1)) if len(c) > 1 else float("nan")
        se = float(np.sqrt(sw ** 2 / len(w) + sc ** 2 / len(c)))
        diff = float(c.mean() - w.mean())
        rows.append({"measure": m, "seeds": len(w), "walled": float(w.mean()), "carved": float(c.mean()),
                     "walled_sd": sw, "carved_sd": sc, "diff_pct": float(100 * diff / w.mean()),
                     "diff_in_se": diff / se if se > 0 else float("nan")})
    return pd.DataFrame(rows).set_index("measure")


def report_ucs(ucs: pd.DataFrame | None, wd=None) -> list[str]:
    lines = ["", "## UCS of the carved rectangle", ""]
    if ucs is None:
        return lines + ["Not run yet (`make carving` runs it: UCS tests with CARVED=1 at w/d 45, seeds 1-3)."]
    lines += [f"UCS tests at w/d {wd:g} of the carved rectangle (CARVED=1: its rough ends capped, the particles "
              "within a median diameter of each end riding with the platen from the start; stress over the "
              "outline's width) against the walled specimen's at the same inputs and seeds (the accuracy/time "
              "study's runs at the loading defaults). A seed makes unrelated packings for the two geneses, so "
              "the tests are two samples: `diff_pct` is carved mean minus walled mean, `diff_in_se` that "
              "difference over its standard error (both seed sds).", "", markdown_table(ucs), ""]
    within = [m for m, r in ucs.iterrows() if abs(r["diff_in_se"]) <= 2.0]
    lines.append(f"Within two standard errors (the seed scatter of a {int(ucs['seeds'].min())}-seed mean): "
                 f"{', '.join(within) if within else 'none'}"
                 f"{'; not: ' + ', '.join(m for m in ucs.index if m not in within) if len(within) < len(ucs) else ''}.")
    return lines


def report(table: pd.DataFrame, ucs: pd.DataFrame | None = None, ucs_wd=None) -> str:
    shown = table[[c for c in table.columns if c.startswith(("walls_interior", "carved_interior", "diff_interior"))
                   or c == "seeds"]]
    lines = ["# A carved rectangle against the specimen packed in its walls", "",
             "Made by `make carving` from `results/carving/runs.csv`: for each w/d and seed, the 54 × 108 mm lab "
             "specimen (radius expansion between four walls) and the same rectangle carved from a block packed with "
             "margins (as the Brazilian disc is), before any loading. Interior: particles more than 1.5 median "
             "diameters inside the packing's extent. Differences are the carved mean minus the walled mean (one seed "
             "gives unrelated packings for the two geneses, so the specimens are two samples), also in units of the "
             "seeds' pooled sd.", "", markdown_table(shown), ""]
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
    lines += report_ucs(ucs, ucs_wd)
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    runs = records.read_runs(os.path.join(FOLDER, "runs.csv"))
    table = compare(runs)
    table.to_csv(os.path.join(FOLDER, "table.csv"), float_format="%.5g")
    carved = runs[runs["test"] == "uniaxial_compression"] if "test" in runs else runs.iloc[:0]
    ucs, wd = None, None
    if len(carved):
        carved = carved.sort_values("SEED").reset_index(drop=True)
        ucs = compare_ucs(carved, walled_twins(carved, records.read_runs(WALLED_UCS)))
        wd = float(carved["WD"].iloc[0])
        records.write_text(os.path.join(FOLDER, "ucs.csv"), ucs.to_csv(float_format="%.5g"))
    text = report(table, ucs, wd)
    records.write_text(os.path.join(FOLDER, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
