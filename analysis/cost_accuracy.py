"""Accuracy against time: what each loading setting costs and how far it moves E, ν, UCS and TS.

Reads ``results/cost_accuracy/runs.csv`` (the campaign's records, one row per run), pairs the UCS
test and the DTT of each setting, and compares them with the ``reference`` setting (the slowest,
most careful one).  Writes, under ``results/cost_accuracy/``:

* ``table.csv``    one row per setting: inputs that differ from the defaults, steps, wall time,
                   deviation of E, ν, UCS, TS from the reference (%), the worst of the four,
                   whether it is on the Pareto front of (time, worst deviation);
* ``error_vs_time.png``  worst deviation against wall time, one curve per knob, front marked;
* ``chosen.json``  the cheapest setting whose four deviations all stay within TOLERANCE_PCT.
* ``report.md``    the table and the choice, in words.
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np
import pandas as pd

from analysis import parameters, records
from analysis.reporting import markdown_table

TOLERANCE_PCT = 1.0
PROPERTIES = (("E_GPa", "ucs"), ("nu", "ucs"), ("UCS_MPa", "ucs"), ("TS_MPa", "dtt"))
KNOBS = ("DENSITY_SCALING", "V_PLATEN", "DT_SAFETY", "DAMPING", "STOP_FRACTION", "KE_TARGET", "WD")


def settings_table(runs: pd.DataFrame, reference: str = "reference") -> pd.DataFrame:
    """One row per setting (job names 'ucs_<setting>' and 'dtt_<setting>')."""
    runs = runs.copy()
    runs["kind"] = runs["job"].str.split("_", n=1).str[0]
    runs["setting"] = runs["job"].str.split("_", n=1).str[1]
    rows = []
    for setting, group in runs.groupby("setting", sort=False):
        by = {r["kind"]: r for _, r in group.iterrows()}
        if set(by) != {"ucs", "dtt"}:
            continue
        row = {"setting": setting}
        for knob in KNOBS:
            row[knob] = by["ucs"][knob]
        row["steps_ucs"] = int(by["ucs"]["steps"])
        row["steps_dtt"] = int(by["dtt"]["steps"])
        row["time_ucs_s"] = float(by["ucs"]["wall_time_s"])
        row["time_dtt_s"] = float(by["dtt"]["wall_time_s"])
        row["time_s"] = row["time_ucs_s"] + row["time_dtt_s"]
        for prop, kind in PROPERTIES:
            row[prop] = float(by[kind][prop])
        rows.append(row)
    table = pd.DataFrame(rows).set_index("setting")
    if reference not in table.index:
        raise ValueError(f"no complete '{reference}' setting (UCS and DTT) in the runs")
    ref = table.loc[reference]
    for prop, _ in PROPERTIES:
        table["dev_" + prop + "_pct"] = 100.0 * (table[prop] - ref[prop]) / abs(ref[prop])
    devs = [c for c in table.columns if c.startswith("dev_")]
    table["worst_dev_pct"] = table[devs].abs().max(axis=1)
    table["pareto"] = pareto_front(table["time_s"].to_numpy(), table["worst_dev_pct"].to_numpy())
    return table.sort_values("time_s")


def pareto_front(cost, error):
    """True where no other point is at least as cheap and at least as accurate, and better in one."""
    cost = np.asarray(cost, float)
    error = np.asarray(error, float)
    front = np.ones(len(cost), bool)
    for i in range(len(cost)):
        dominated = (cost <= cost[i]) & (error <= error[i]) & ((cost < cost[i]) | (error < error[i]))
        front[i] = not dominated.any()
    return front


def choose(table: pd.DataFrame, tolerance=TOLERANCE_PCT, reference: str = "reference"):
    """The cheapest non-reference setting whose four deviations are all within the tolerance."""
    ok = table[(table["worst_dev_pct"] <= tolerance) & (table.index != reference)]
    if ok.empty:
        return None
    return ok["time_s"].idxmin()


def knob_of(row, defaults) -> str:
    changed = [k for k in KNOBS if not np.isclose(float(row[k]), float(defaults[k]))]
    return "+".join(changed) if changed else "defaults"


def plot(table: pd.DataFrame, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    defaults = parameters.defaults()
    fig, ax = plt.subplots(figsize=(7.5, 5))
    table = table.assign(knob=[knob_of(r, defaults) for _, r in table.iterrows()])
    base = table[table["knob"] == "defaults"]
    for knob, group in table.groupby("knob"):
        pts = pd.concat([group, base]).drop_duplicates().sort_values("time_s") if knob != "defaults" else group
        ax.plot(pts["time_s"], pts["worst_dev_pct"].clip(lower=0.01), "o-", label=knob, alpha=0.8)
    front = table[table["pareto"]].sort_values("time_s")
    ax.plot(front["time_s"], front["worst_dev_pct"].clip(lower=0.01), "k--", lw=1, label="Pareto front")
    for name, r in table.iterrows():
        ax.annotate(name, (r["time_s"], max(r["worst_dev_pct"], 0.01)), fontsize=6, alpha=0.7)
    ax.axhline(TOLERANCE_PCT, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of one UCS test + one DTT at w/d 45 (s, one core)")
    ax.set_ylabel("worst deviation of E, ν, UCS, TS from the reference (%)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def report(table: pd.DataFrame, chosen, path: str):
    cols = ["steps_ucs", "time_ucs_s", "time_dtt_s", "dev_E_GPa_pct", "dev_nu_pct", "dev_UCS_MPa_pct",
            "dev_TS_MPa_pct", "worst_dev_pct", "pareto"]
    lines = ["# Accuracy against time (base parameters, w/d 45)", "",
             "Made by `make cost-accuracy` from `results/cost_accuracy/runs.csv`. Deviations are from",
             "the `reference` setting (real density, platens at 0.01 m/s). Times are wall-clock on one",
             "core of the 2-core machine with the other core running another job of the campaign.", "",
             markdown_table(table[cols]),
             ""]
    if chosen is None:
        lines.append(f"No setting stays within {TOLERANCE_PCT} % of the reference for all four properties.")
    else:
        r = table.loc[chosen]
        lines.append(f"Chosen: **{chosen}**, the cheapest setting within {TOLERANCE_PCT} % of the reference for "
                     f"E, ν, UCS and TS: UCS test {r['time_ucs_s']:.0f} s ({r['steps_ucs']} steps), "
                     f"DTT {r['time_dtt_s']:.0f} s.")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def main(argv=None) -> int:
    folder = os.path.join(records.REPO, "results", "cost_accuracy")
    runs = pd.read_csv(os.path.join(folder, "runs.csv"))
    table = settings_table(runs)
    chosen = choose(table)
    table.to_csv(os.path.join(folder, "table.csv"))
    plot(table, os.path.join(folder, "error_vs_time.png"))
    with open(os.path.join(folder, "chosen.json"), "w") as f:
        settings = None if chosen is None else {k: float(table.loc[chosen, k]) for k in KNOBS}
        json.dump({"chosen": chosen, "tolerance_pct": TOLERANCE_PCT, "settings": settings}, f, indent=1)
    report(table, chosen, os.path.join(folder, "report.md"))
    print(table[["time_s", "worst_dev_pct", "pareto"]].round(2).to_string())
    print(f"chosen: {chosen}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
