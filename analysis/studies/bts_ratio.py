"""BTS against direct tension (`make bts-ratio`): the Brazilian strength over the direct tensile
strength of the same specimens' material, at the base and a few points of k*, t (t/c) and φb.

Reads ``results/bts_ratio/runs.csv`` (jobs ``brazilian_<point>_seed<k>`` and ``dtt_<point>_seed<k>``),
pairs each Brazilian test with the DTT of the same point and seed, and writes under
``results/bts_ratio/``: ``table.csv`` (per point: the micro-parameters that differ from the base,
mean BTS, mean TS, mean and sd of the paired ratio BTS/TS, the fraction of first cracks on the
loaded diameter), ``report.md`` and ``relationship.json``: BTS/t = a ln k* + b (curved in ln k* if
that earns its place; t/c, tan φb and E*/c tested and reported, as for Eq 19) fitted on every
Brazilian test, the first guess of a calibration to a Brazilian strength (``TS_TEST=brazilian``).  Laboratory Brazilian strengths are usually comparable to the
direct tensile strength or somewhat above it; the report says where the model stands and how the
ratio moves with each micro-parameter.
"""
from __future__ import annotations

import json
import os
import re
import sys

import numpy as np
import pandas as pd

from analysis.campaign import records
from analysis.reporting import markdown_table

JOB = re.compile(r"^(?P<test>brazilian|dtt)_(?P<point>.+)_seed(?P<seed>\d+)$")
MICRO = ("K_STAR", "E_STAR", "T_BOND", "C_BOND", "PHI_B", "MU")


def cracks_in_tension(runs: pd.DataFrame) -> pd.Series:
    """Per Brazilian run, the fraction of its first cracks that formed on the loaded diameter where
    the elastic tension is at least half the centre's (lab_measurements.first_cracks_in_tension_fraction,
    from the record's ``first_cracks_xy`` and the jaw's actual arc ``jaw_arc_deg``, which a coarse disc widens
    beyond ``JAW_ANGLE`` so that each jaw holds a few particles); NaN where the runs have no crack positions."""
    from analysis.lab import lab_measurements
    if "first_cracks_xy" not in runs:
        return pd.Series(np.nan, index=runs.index)

    def one(row):
        xy = row["first_cracks_xy"]
        xy = json.loads(xy) if isinstance(xy, str) else xy
        if not isinstance(xy, list):
            return np.nan
        arc = pd.to_numeric(row.get("jaw_arc_deg"), errors="coerce")
        if not np.isfinite(arc):  # records made before the jaw's arc was recorded: the input was the arc
            arc = float(row.get("JAW_ANGLE", 20.0))
        return lab_measurements.first_cracks_in_tension_fraction(xy, np.radians(arc) / 2)
    return runs.apply(one, axis=1)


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
        if "first_cracks_xy" in bts:
            row["cracks_in_tension"] = float(cracks_in_tension(bts).mean())
        rows.append(row)
    return pd.DataFrame(rows).set_index("point")


def bts_relationship(runs: pd.DataFrame) -> dict:
    """Eq 19's form for the Brazilian strength, on every Brazilian test of the campaign: stored as
    ``eq19_BTS`` with the fitted domain, so that a calibration can use it in place of Eq 19."""
    from analysis.fits import regression
    bts = runs[runs["job"].str.startswith("brazilian_")]
    k = bts["K_STAR"].astype(float)
    d = pd.DataFrame({"k_star": k, "ln_k_star": np.log(k), "ln_k_star_sq": np.log(k) ** 2,
                      "tan_phi_b": np.tan(np.radians(bts["PHI_B"].astype(float))),
                      "E_star_over_c": bts["E_STAR"].astype(float) / bts["C_BOND"].astype(float),
                      "t_over_c": bts["T_BOND"].astype(float) / bts["C_BOND"].astype(float),
                      "BTS_over_t": bts["BTS_MPa"].astype(float) / bts["T_BOND"].astype(float)})
    summary = regression.k_star_relationship(d, "eq19_BTS", "BTS_over_t")
    summary.pop("paper", None)
    return {"eq19_BTS": summary,
            "domain": {name: [float(bts[name].astype(float).min()), float(bts[name].astype(float).max())]
                       for name in ("K_STAR", "T_BOND", "C_BOND", "PHI_B")}}


def relationship_markdown(rel: dict) -> list:
    fit = rel["eq19_BTS"]
    terms = " + ".join(f"{c['value']:.4g} [{c['ci95'][0]:.3g}, {c['ci95'][1]:.3g}] {name}"
                       for name, c in fit["coefficients"].items())
    other = fit["other_groups_test"]
    return ["", "## BTS/t on k* (the first guess of `TS_TEST=brazilian`)", "",
            f"BTS/t = {terms} (95 % intervals); R² {fit['R2']:.3f}, n = {fit['n']}, leave-one-out error of BTS "
            f"{fit['loo_error_pct']:.1f} %. The groups Eq 19 leaves out ({', '.join(other['groups'])}): F = "
            f"{other['F']:.3g}, p = {other['p']:.3g} ({'they do add to it' if other['supported'] else 'nothing significant'}"
            f"; R² {other['R2_with']:.3f} with them); not added, as for Eq 19: the verification loop corrects "
            "what k* alone misses."]


def report(table: pd.DataFrame) -> str:
    lines = ["# Brazilian strength against direct tension", "",
             "Made by `make bts-ratio` from `results/bts_ratio/runs.csv`: a Brazilian test (disc of 54 mm, jaws of "
             "20°) and a direct tension test of the same micro-parameters and seed, w/d 45; the ratio is paired "
             "per seed. Where the disc began to crack: `cracks_on_diameter`, the fraction of its first ten cracks "
             "within D/6 of the loaded diameter; `cracks_in_tension`, of those where the elastic (Hondros) tension "
             "is at least half the centre's (a valid test splits from there; a seating crack by a jaw is not).",
             "", markdown_table(table), ""]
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
    runs = records.read_runs(os.path.join(folder, "runs.csv"))
    table = ratio_table(runs)
    rel = bts_relationship(runs)
    text = report(table) + "\n".join(relationship_markdown(rel)) + "\n"
    records.write_text(os.path.join(folder, "relationship.json"), records.fit_json(rel))
    table.to_csv(os.path.join(folder, "table.csv"), float_format="%.5g")
    records.write_text(os.path.join(folder, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
