"""`make bts-rocks`: the Brazilian strength of every calibrated rock beside its direct tensile strength.

    /usr/bin/python3 -m analysis.studies.bts_rocks [ROCKS=granite,coal] [JOBS=2] [FIT_ONLY=1] [PLAN=1] [EXECUTOR=local|slurm]
    PLAN=1: the tests left to run and their core-hours; nothing runs, nothing is written.
    CALIBRATION_DIR=<folder>: read <rock>.json there (default results/calibration/); OUT_DIR=<folder>:
    write the table, records and results under <folder> instead of the repository

1. Each rock's micro-parameters, w/d and seeds come from results/calibration/<rock>.json (made by
   the current model version; an older one is refused, naming the rock).
2. A Brazilian test (yade_scripts/brazilian.py, a 54 mm disc) per rock and seed, through the
   campaign runner (resumable, progress, yade-batch or SLURM): table campaigns/bts_rocks.table,
   records under results/bts_rocks/records/.
3. The direct tensile strength of the same seed is the one the calibration measured at these very
   micro-parameters (its last full iteration): no test is run twice.  A rock calibrated to a
   Brazilian strength (TS_TEST=brazilian) has no direct test there, so its DTTs run here too.
4. Writes results/bts_rocks/table.csv, report.md and bts_over_ts.png: BTS, TS and the ratio paired
   per seed, beside the ratio published for the rock's class (Perras & Diederichs 2014: DTS = f BTS
   with f about 0.8 for igneous, 0.7 for sedimentary and 0.9 for metamorphic rocks) and the Table 4
   base of `make bts-ratio` where that has run.
"""
from __future__ import annotations

import json
import math
import os
import sys

import numpy as np
import pandas as pd

from analysis import command_line
from analysis.calibration.calibrate_rock import rock_table, scene_inputs
from analysis.campaign import campaign_runner as cr
from analysis.campaign import records
from analysis.reporting import markdown_table
from analysis.studies import bts_ratio

REPO = records.REPO
# Perras & Diederichs (2014), "A review of the tensile strength of rock": DTS = f BTS by rock class
PUBLISHED_DTS_OVER_BTS = {"igneous": 0.8, "sedimentary": 0.7, "metamorphic": 0.9}
MICRO_KEYS = ("E_STAR", "K_STAR", "T_BOND", "C_BOND", "PHI_B", "MU")


class BtsRocksError(ValueError):
    """Bad input to the study (refused before anything runs)."""


def parse(argv) -> dict:
    return command_line.key_values(argv, BtsRocksError)


def direct_ts(cal: dict) -> list | None:
    """Per-seed direct tensile strengths the calibration measured at its final micro-parameters
    (seed order of ``cal['seeds']``), or None if it measured none there (a Brazilian calibration)."""
    if cal.get("ts_test", "direct") != "direct":
        return None
    micro = cal["micro_parameters"]
    for it in reversed(cal.get("iterations", [])):
        same = all(math.isclose(float(it["micro"].get(k, math.nan)), float(v), rel_tol=1e-12) for k, v in micro.items())
        if it.get("stage") == "full" and same and "TS_MPa" in it.get("achieved", {}):
            values = it["achieved"]["TS_MPa"].get("values")
            if values and len(values) == len(cal["seeds"]):
                return [float(v) for v in values]
    return None


def resolve(opts: dict) -> list[dict]:
    """The rocks the study runs: name, rock class, micro-parameters, w/d, seeds, direct TS per seed."""
    table = rock_table()
    names = [n.strip() for n in opts["ROCKS"].split(",")] if "ROCKS" in opts else list(table)
    folder = opts.get("CALIBRATION_DIR") or os.path.join(REPO, "results", "calibration")
    rocks = []
    for name in names:
        if name not in table:
            raise BtsRocksError(f"ROCKS: {name!r} is not in campaigns/rocks.csv (known: {', '.join(table)})")
        path = os.path.join(folder, name + ".json")
        if not os.path.exists(path):
            raise BtsRocksError(f"ROCKS: {name} has no calibration {path}; run `make calibrate ROCK={name}` "
                                "(or `make validate`) first")
        cal = json.load(open(path))
        version = records.model_version(cal)
        if version != records.MODEL_VERSION:
            raise BtsRocksError(f"ROCKS: {name} was calibrated with model version {version}, not the current "
                                f"{records.MODEL_VERSION}; run `make calibrate ROCK={name}` first")
        rock_class = (table[name].get("rock_class") or "").strip()
        if rock_class and rock_class not in PUBLISHED_DTS_OVER_BTS:
            raise BtsRocksError(f"campaigns/rocks.csv: rock_class {rock_class!r} of {name} must be one of "
                                f"{', '.join(PUBLISHED_DTS_OVER_BTS)} (or blank)")
        rocks.append({"name": name, "rock": table[name].get("rock", name), "rock_class": rock_class or None,
                      "micro": {k: float(v) for k, v in cal["micro_parameters"].items()},
                      "wd": float(cal["wd"]), "seeds": [int(s) for s in cal["seeds"]],
                      "ts_direct": direct_ts(cal)})
    return rocks


def jobs(rocks: list[dict], results: str) -> list[dict]:
    """A Brazilian test per rock and seed (and a DTT where the calibration measured no direct TS)."""
    out = []
    for rock in rocks:
        kinds = ("brazilian",) if rock["ts_direct"] is not None else ("brazilian", "dtt")
        for seed in rock["seeds"]:
            for kind in kinds:
                scene, inputs = scene_inputs(kind, rock["micro"], rock["wd"], seed)
                name = f"{kind}_{rock['name']}_seed{seed}"
                out_path = os.path.join(results, "records", name + ".json")
                out.append({"description": name, "!SCRIPT": scene,
                            "OUT": os.path.relpath(out_path, REPO) if out_path.startswith(REPO + os.sep) else out_path,
                            **inputs, "PICTURE": 1 if seed == rock["seeds"][0] else 0})
    return out


def cracked_at_split(run: pd.Series, records_dir: str) -> float:
    """The fraction of the disc's bonds broken when it split (the curve's row at the BTS's strain,
    ``strain_at_peak``); NaN without a curve.  A disc that cracks diffusely before it splits (the
    rocks of high k*) carries load on, past small drops, to a strength that scatters from seed to seed."""
    name = run.get("curve_csv")
    path = os.path.join(records_dir, str(name)) if isinstance(name, str) and name else ""
    strain = pd.to_numeric(run.get("strain_at_peak"), errors="coerce")
    if not path or not os.path.exists(path) or not np.isfinite(strain):
        return np.nan
    curve = pd.read_csv(path)
    at = (curve["axial_strain"] - strain).abs().idxmin()
    return float(curve.loc[at, "cracked_fraction"])


def pair_table(rocks: list[dict], runs: pd.DataFrame, records_dir: str = "") -> pd.DataFrame:
    """Per rock: mean BTS and direct TS, the ratio paired per seed (mean, sd), the published ratio
    for its class, where the first cracks formed and how much of the disc had cracked when it
    split (``cracked_at_split``, the mean over the seeds; NaN without the records' curves)."""
    rows = []
    for rock in rocks:
        bts = runs[runs["job"].str.startswith(f"brazilian_{rock['name']}_seed")].copy()
        bts["seed"] = bts["job"].str.rsplit("seed", n=1).str[1].astype(int)
        bts = bts.set_index("seed")
        if rock["ts_direct"] is not None:
            ts = pd.Series(rock["ts_direct"], index=rock["seeds"])
        else:
            dtt = runs[runs["job"].str.startswith(f"dtt_{rock['name']}_seed")].copy()
            dtt["seed"] = dtt["job"].str.rsplit("seed", n=1).str[1].astype(int)
            ts = dtt.set_index("seed")["TS_MPa"]
        seeds = sorted(set(bts.index) & set(ts.index))
        ratio = bts.loc[seeds, "BTS_MPa"] / ts.loc[seeds]
        f = PUBLISHED_DTS_OVER_BTS.get(rock["rock_class"]) if rock["rock_class"] else None
        rows.append({"rock": rock["name"], "rock_class": rock["rock_class"] or "", "pairs": len(seeds),
                     "BTS_MPa": float(bts.loc[seeds, "BTS_MPa"].mean()) if seeds else np.nan,
                     "BTS_sd_MPa": float(bts.loc[seeds, "BTS_MPa"].std(ddof=1)) if len(seeds) > 1 else np.nan,
                     "TS_MPa": float(ts.loc[seeds].mean()) if seeds else np.nan,
                     "BTS_over_TS": float(ratio.mean()) if seeds else np.nan,
                     "BTS_over_TS_sd": float(ratio.std(ddof=1)) if len(seeds) > 1 else np.nan,
                     "published_BTS_over_TS": 1.0 / f if f else np.nan,
                     "cracks_on_diameter": float(bts.loc[seeds, "first_cracks_on_diameter_fraction"].mean())
                     if seeds and "first_cracks_on_diameter_fraction" in bts else np.nan,
                     "cracks_in_tension": float(bts_ratio.cracks_in_tension(bts.loc[seeds]).mean()) if seeds else np.nan,
                     "cracked_at_split": _mean_or_nan([cracked_at_split(bts.loc[k], records_dir) for k in seeds]),
                     "ts_from": "calibration" if rock["ts_direct"] is not None else "dtt"})
    return pd.DataFrame(rows).set_index("rock")


def base_row(bts_ratio_table: str) -> dict | None:
    """The Table 4 base of `make bts-ratio` (results/bts_ratio/table.csv), if it has run."""
    if not os.path.exists(bts_ratio_table):
        return None
    t = pd.read_csv(bts_ratio_table, index_col=0)
    return t.loc["base"].to_dict() if "base" in t.index else None


def report(table: pd.DataFrame, base: dict | None) -> str:
    lines = ["# Brazilian strength of the calibrated rocks", "",
             "Made by `make bts-rocks` from `results/bts_rocks/runs.csv` and `results/calibration/<rock>.json`: a "
             "Brazilian test (54 mm disc, 20° jaws, ISRM's BTS = 2F/(πDT)) per rock and calibration seed at the "
             "calibrated micro-parameters; TS is the direct tension test the calibration ran on the same seed and "
             "micro-parameters. The ratio BTS/TS is paired per seed. Published: Perras & Diederichs (2014), "
             "DTS = f BTS with f ≈ 0.8 for igneous, 0.7 for sedimentary and 0.9 for metamorphic rocks.", "",
             markdown_table(table), ""]
    if base is not None:
        lines.append(f"- Table 4 base (`make bts-ratio`): BTS/TS = {base['BTS_over_TS']:.2f} ± "
                     f"{base['BTS_over_TS_sd']:.2f}.")
    for rock, r in table.iterrows():
        pub = r["published_BTS_over_TS"]
        where = ("no published ratio for its class" if not np.isfinite(pub) else
                 f"{100 * (r['BTS_over_TS'] / pub - 1):+.0f} % against the {pub:.2f} published for "
                 f"{r['rock_class']} rocks")
        lines.append(f"- {rock}: BTS {r['BTS_MPa']:.2f} MPa against TS {r['TS_MPa']:.2f} MPa, BTS/TS "
                     f"{r['BTS_over_TS']:.2f} ± {r['BTS_over_TS_sd']:.2f}; {where}.")
    lines += scatter_note(table)
    return "\n".join(lines) + "\n"


def _mean_or_nan(values) -> float:
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else np.nan


# a rock's BTS scatters widely over its seeds above this coefficient of variation (the Table 4 base's is
# about 2 %, granite's 3 %)
WIDE_BTS_COV = 0.10


def scatter_note(table: pd.DataFrame) -> list[str]:
    """Where some rock's BTS scatters widely over its seeds: which, and how much of the disc had
    cracked when it split, against the rocks whose BTS does not."""
    if "cracked_at_split" not in table or not table["cracked_at_split"].notna().any():
        return []
    table = table[table["BTS_sd_MPa"].notna()]
    cov = table["BTS_sd_MPa"] / table["BTS_MPa"]
    wide, narrow = table[cov > WIDE_BTS_COV], table[~(cov > WIDE_BTS_COV)]
    if wide.empty:
        return []

    def listed(t):
        return ", ".join(f"{rock} ({100 * c:.0f} % broken, BTS ± {100 * s / b:.0f} %)"
                         for rock, c, s, b in zip(t.index, t["cracked_at_split"], t["BTS_sd_MPa"], t["BTS_MPa"]))
    lines = ["", f"Scatter: the BTS of {listed(wide)} varies over the seeds by more than {100 * WIDE_BTS_COV:g} % "
             "(in brackets, the mean fraction of the disc's bonds broken at the split, and the BTS's "
             "coefficient of variation)"]
    if not narrow.empty:
        lines[-1] += f", against {listed(narrow)}"
    lines[-1] += (". A disc that cracks diffusely before it splits carries the load on past small drops, to a "
                  "split whose strength varies from seed to seed: such a rock's BTS/TS is known only roughly "
                  "from three seeds.")
    return lines


def plot(table: pd.DataFrame, base: dict | None, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    x = np.arange(len(table))
    ax.errorbar(x, table["BTS_over_TS"], yerr=table["BTS_over_TS_sd"], fmt="o", capsize=4, label="model (3 seeds)")
    ax.scatter(x, table["published_BTS_over_TS"], marker="_", s=400, color="k",
               label="published for the rock class")
    if base is not None:
        ax.axhline(base["BTS_over_TS"], ls=":", color="gray", label="Table 4 base")
    ax.axhline(1.0, lw=0.5, color="k")
    ax.set_xticks(x, table.index)
    ax.set_ylabel("BTS / direct TS")
    ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, path)


def main(argv=None) -> int:
    try:
        opts = parse(sys.argv[1:] if argv is None else argv)
        rocks = resolve(opts)
        if opts.get("EXECUTOR", "local") == "slurm":
            cr.slurm_options_from(opts)
        cr.parse_finish_by(opts.get("FINISH_BY", ""))
        jobs_n = command_line.integer(opts, "JOBS", 2, 1, BtsRocksError)
        command_line.flag(opts, "PLAN", BtsRocksError)
    except ValueError as err:       # BtsRocksError, ParameterError, CampaignError, a bad JOBS
        print(f"error: {err}", file=sys.stderr)
        return 2
    root = os.path.abspath(opts.get("OUT_DIR", REPO))
    results = os.path.join(root, "results", "bts_rocks")
    table_path = os.path.join(root, "campaigns", "bts_rocks.table")
    if opts.get("PLAN") == "1":     # priced as the table would hold them, the table not written
        e = cr.estimate_rows(cr.parse_table(cr.table_text(jobs(rocks, results))), table_path, jobs_n)
        print(f"bts-rocks: the plan (PLAN=1: nothing runs, nothing is written): {e['done']} of {e['jobs']} tests "
              f"done, {e['to_run']} to run, about {e['core_hours']:.1f} core-hours, {e['wall_hours']:.1f} h on {jobs_n} cores "
              f"({', '.join(r['name'] for r in rocks)})")
        return 0
    os.makedirs(os.path.dirname(table_path), exist_ok=True)
    cr.write_table(table_path, jobs(rocks, results),
                   comment="Brazilian tests of the calibrated rocks (results/calibration/<rock>.json), one per seed")
    runs_csv = os.path.join(results, "runs.csv")
    if not opts.get("FIT_ONLY"):
        slurm = cr.slurm_options_from(opts) if opts.get("EXECUTOR", "local") == "slurm" else None
        cr.run(table_path, jobs=jobs_n, collect_to=runs_csv, executor=opts.get("EXECUTOR", "local"), slurm=slurm,
               finish_by=cr.parse_finish_by(opts.get("FINISH_BY", "")))
    table = pair_table(rocks, records.read_runs(runs_csv), os.path.join(results, "records"))
    base = base_row(os.path.join(root, "results", "bts_ratio", "table.csv"))
    text = report(table, base)
    table.to_csv(os.path.join(results, "table.csv"), float_format="%.5g")
    records.write_text(os.path.join(results, "report.md"), text)
    plot(table, base, os.path.join(results, "bts_over_ts.png"))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
