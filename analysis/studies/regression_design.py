"""How many regression sets the fit needs (`make regression-design`): prefixes of the Sobol design.

Reads a finished regression campaign's ``runs.csv`` (by default the last complete one, model
version 2's 64 Sobol sets and supplement, kept in ``results/regression/model_v2/``; ``OLD=<rev>`` for
the regression runs at a git revision, e.g. model version 1's 90-set run at ``findings.OLD_COMMIT``;
``RUNS=<path>`` for any other) and refits Eqs 15, 17, 19, 20
(``analysis.fits.regression.fit_all``) on the first n sets of the scrambled Sobol sequence
(n = 16, 24, ... 56, all) plus the weak-rock supplement.  Every prefix
of a Sobol sequence is space-filling, and the first 2^k points are a balanced design.  For each n:
the terms each relationship keeps, every coefficient beside the full fit's with whether it falls
inside the full fit's 95 % interval, and the leave-one-out error of each property (what the
calibration's first guess misses).  Writes ``results/regression_design/table.csv`` and
``report.md``; the campaign's MAIN_SETS is chosen from it (analysis.campaign.campaign_tables).
"""
from __future__ import annotations

import io
import os
import sys

import numpy as np
import pandas as pd

from analysis.campaign import campaign_tables, records
from analysis.fits import regression as rg
from analysis.reporting import markdown_table
from analysis.studies import findings

FOLDER = os.path.join(records.REPO, "results", "regression_design")
PREFIXES = (16, 24, 32, 40, 48, 56, 64)
# the last complete regression campaign
LAST_COMPLETE_RUNS = os.path.join("results", "regression", "model_v2", "runs.csv")


def split_sets(table: pd.DataFrame) -> tuple[list, list]:
    """Names of the main design's sets (in Sobol order) and of the weak-rock supplement's.

    Split on the supplement's numbering (campaign_tables.SUPPLEMENT_FIRST), not on a design size:
    a cut design keeps main sets beyond its size (RUN_BEFORE_THE_CUT), and they are Sobol points."""
    main = sorted(s for s in table.index if int(s[3:]) < campaign_tables.SUPPLEMENT_FIRST)
    return main, [s for s in table.index if s not in main]


def compare(table: pd.DataFrame, prefixes=PREFIXES) -> pd.DataFrame:
    """One row per (prefix, relationship, term): the coefficient against the full fit's."""
    main, supplement = split_sets(table)
    full = rg.fit_all(table)
    d = rg.design(table)
    rows = []
    for n in [p for p in prefixes if p < len(main)] + [len(main)]:
        fit = full if n == len(main) else rg.fit_all(table.loc[main[:n] + supplement])
        for name in rg.RELATIONSHIPS:
            ref, new = full[name], fit[name]
            change = max(abs(predicted(fit, name, d) / predicted(full, name, d) - 1.0)) * 100
            for term, c in ref["coefficients"].items():
                got = new["coefficients"].get(term)
                lo, hi = c["ci95"]
                rows.append({"main_sets": n, "sets": n + len(supplement), "relationship": name, "term": term,
                             "full": c["value"], "value": got["value"] if got else float("nan"),
                             "se": got["se"] if got else float("nan"),
                             "inside_full_ci95": bool(got and lo <= got["value"] <= hi),
                             "same_terms": new["terms"] == ref["terms"],
                             "loo_error_pct": new["loo_error_pct"], "full_loo_error_pct": ref["loo_error_pct"],
                             "largest_prediction_change_pct": change})
    return pd.DataFrame(rows)


def predicted(fit: dict, name: str, d: pd.DataFrame) -> np.ndarray:
    """A fitted relationship's value (its response: ν, E/E*, TS/t, UCS/c) at every set of ``d``
    (regression.design's columns)."""
    return np.array([rg.evaluate(fit, name, **row) for row in d.to_dict("records")])


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per prefix: terms kept as the full fit, coefficients inside its intervals, LOO errors."""
    out = []
    for n, g in table.groupby("main_sets"):
        row = {"main_sets": n, "sets": int(g["sets"].iloc[0]), "same_terms": bool(g["same_terms"].all()),
               "coefficients_inside": f"{int(g['inside_full_ci95'].sum())}/{len(g)}"}
        for name, h in g.groupby("relationship"):
            row[f"loo_{name}_pct"] = float(h["loo_error_pct"].iloc[0])
        row["largest_prediction_change_pct"] = float(g["largest_prediction_change_pct"].max())
        out.append(row)
    return pd.DataFrame(out).set_index("main_sets")


def smallest_sufficient(summ: pd.DataFrame, slack_pct: float = 0.5) -> int | None:
    """The fewest main sets whose fit keeps the full fit's terms, every coefficient inside its
    95 % intervals, and every leave-one-out error within ``slack_pct`` points of the full fit's."""
    full = summ.iloc[-1]
    loo = [c for c in summ.columns if c.startswith("loo_")]
    for n, row in summ.iterrows():
        inside, total = (int(x) for x in row["coefficients_inside"].split("/"))
        if row["same_terms"] and inside == total and all(row[c] <= full[c] + slack_pct for c in loo):
            return int(n)
    return None


def report(summ: pd.DataFrame, source: str, chosen: int | None) -> str:
    lines = ["# How many regression sets the fit needs", "",
             f"Made by `make regression-design` from {source}: Eqs 15, 17, 19, 20 refitted on the first n sets of the "
             "scrambled Sobol design plus the weak-rock supplement, against the fit on all of them. 'Coefficients "
             "inside': of the full fit's coefficients, how many the smaller fit puts inside the full fit's 95 % "
             "interval. LOO: leave-one-out error of the property (%), what a first guess from the fit misses. "
             "Largest prediction change: over every relationship and every set of the campaign, how far (%) the "
             "smaller fit's value lies from the full fit's.", "",
             markdown_table(summ), ""]
    if chosen is not None:
        lines.append(f"The fewest main sets that keep every term and coefficient of the full fit, with leave-one-out "
                     f"errors within 0.5 points of it: **{chosen}** (+ the supplement). The campaign runs "
                     f"{campaign_tables.MAIN_SETS} main sets"
                     + (f", and sets {', '.join(f'{i:03d}' for i in campaign_tables.RUN_BEFORE_THE_CUT)} of the "
                        "sequence, which had run on the current model before the design was cut to them"
                        if campaign_tables.RUN_BEFORE_THE_CUT else "") + ".")
    else:
        lines.append("No prefix reproduces the full fit within its intervals: the full design is needed.")
    lines += ["", f"`make regression-design OLD={findings.OLD_COMMIT}` makes the same table from model version 1's "
              "90-set run (100 sets with the supplement)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    argv = argv or []
    opts = dict(a.split("=", 1) for a in argv if "=" in a)
    if opts.get("OLD"):
        commit = opts["OLD"]
        text = findings.reader_at(commit)("results/regression/runs.csv")
        if text is None:
            print(f"error: results/regression/runs.csv is not in commit {commit}", file=sys.stderr)
            return 2
        runs, source = pd.read_csv(io.StringIO(text)), f"the regression runs at commit {commit}"
    else:
        path = opts.get("RUNS") or LAST_COMPLETE_RUNS
        runs = records.read_runs(os.path.join(records.REPO, path))
        versions = sorted({int(v) for v in runs.get("model_version", pd.Series(dtype=float)).dropna()})
        source = f"`{path}`" + (f" (model version {', '.join(map(str, versions))}, {len(runs)} runs)" if versions else "")
    table = rg.paired(runs)
    detail = compare(table)
    summ = summary(detail)
    os.makedirs(FOLDER, exist_ok=True)
    detail.to_csv(os.path.join(FOLDER, "table.csv"), index=False, float_format="%.5g")
    text = report(summ, source, smallest_sufficient(summ))
    records.write_text(os.path.join(FOLDER, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
