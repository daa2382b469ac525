"""Accuracy against time: what each loading setting costs and how far it moves E, ν, UCS and TS.

Reads ``results/cost_accuracy/runs.csv`` (the campaign's records, one row per run), pairs the UCS
test and the DTT of each setting, and compares them with the ``reference`` setting (the slowest,
most careful one).  Writes, under ``results/cost_accuracy/``:

* ``table.csv``    one row per setting: inputs that differ from the defaults, steps, wall time,
                   deviation of E, ν, UCS, TS from the reference (%), the worst of the four,
                   whether it is on the Pareto front of (time, worst deviation);
* ``error_vs_time.png``  worst deviation against wall time, one curve per knob, front marked;
* ``chosen.json``  for each test, the cheapest setting whose deviations stay within TOLERANCE_PCT:
                   the UCS test's setting judged on E, ν and UCS, the DTT's on TS (the two tests
                   can then use different loading defaults; see analysis.parameters.TEST_DEFAULTS).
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


def settings_table(runs: pd.DataFrame, reference: str = "reference", dtt_reference: str = "reference_slow") -> pd.DataFrame:
    """One row per setting (job names 'ucs_<setting>' and/or 'dtt_<setting>').

    E, ν and UCS deviate from the UCS test of ``reference``; TS from the DTT of ``dtt_reference``
    when the campaign has it (a slower DTT than the common reference), else of ``reference``.
    """
    runs = runs.copy()
    runs["kind"] = runs["job"].str.split("_", n=1).str[0]
    runs["setting"] = runs["job"].str.split("_", n=1).str[1]
    rows = []
    for setting, group in runs.groupby("setting", sort=False):
        by = {r["kind"]: r for _, r in group.iterrows()}
        any_run = by.get("ucs", by.get("dtt"))
        row = {"setting": setting, **{knob: any_run[knob] for knob in KNOBS}}
        for kind in ("ucs", "dtt"):
            r = by.get(kind)
            row[f"steps_{kind}"] = int(r["steps"]) if r is not None else np.nan
            row[f"time_{kind}_s"] = float(r["wall_time_s"]) if r is not None else np.nan
        row["time_s"] = row["time_ucs_s"] + row["time_dtt_s"]
        for prop, kind in PROPERTIES:
            row[prop] = float(by[kind][prop]) if kind in by else np.nan
        rows.append(row)
    table = pd.DataFrame(rows).set_index("setting")
    if reference not in table.index or table.loc[reference, ["E_GPa", "TS_MPa"]].isna().any():
        raise ValueError(f"no complete '{reference}' setting (UCS and DTT) in the runs")
    ts_ref = dtt_reference if dtt_reference in table.index and np.isfinite(table.loc[dtt_reference, "TS_MPa"]) \
        else reference
    table.attrs["ts_reference"] = ts_ref
    for prop, kind in PROPERTIES:
        ref = table.loc[ts_ref if kind == "dtt" else reference, prop]
        table["dev_" + prop + "_pct"] = 100.0 * (table[prop] - ref) / abs(ref)
    devs = [c for c in table.columns if c.startswith("dev_")]
    table["worst_dev_pct"] = table[devs].abs().max(axis=1, skipna=False)
    table["worst_ucs_dev_pct"] = table[["dev_E_GPa_pct", "dev_nu_pct", "dev_UCS_MPa_pct"]].abs().max(axis=1, skipna=False)
    table["worst_dtt_dev_pct"] = table["dev_TS_MPa_pct"].abs()
    for flag, time, worst in (("pareto", "time_s", "worst_dev_pct"), ("pareto_ucs", "time_ucs_s", "worst_ucs_dev_pct"),
                              ("pareto_dtt", "time_dtt_s", "worst_dtt_dev_pct")):
        ok = table[time].notna() & table[worst].notna()
        table[flag] = False
        table.loc[ok, flag] = pareto_front(table.loc[ok, time].to_numpy(), table.loc[ok, worst].to_numpy())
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


def choose(table: pd.DataFrame, tolerance=TOLERANCE_PCT, reference: str = "reference", test: str = None):
    """The cheapest non-reference setting within the tolerance: on all four properties and the
    summed time, or, for test 'ucs' (E, ν, UCS) or 'dtt' (TS), on that test's own."""
    # per test, cost is counted in steps (deterministic; wall time carries a few % of timing noise)
    worst, time = {None: ("worst_dev_pct", "time_s"), "ucs": ("worst_ucs_dev_pct", "steps_ucs"),
                   "dtt": ("worst_dtt_dev_pct", "steps_dtt")}[test]
    references = {reference, table.attrs.get("ts_reference", reference)}
    ok = table[(table[worst] <= tolerance) & ~table.index.isin(references)]
    if ok.empty:
        return None
    return ok[time].idxmin()


def knob_of(row, defaults) -> str:
    changed = [k for k in KNOBS if not np.isclose(float(row[k]), float(defaults[k]))]
    return "+".join(changed) if changed else "defaults"


def plot(table: pd.DataFrame, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    defaults = parameters.defaults()
    table = table.assign(knob=[knob_of(r, defaults) for _, r in table.iterrows()])
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.5))
    panels = [("time_ucs_s", "worst_ucs_dev_pct", "pareto_ucs", "UCS test: worst deviation of E, ν, UCS (%)"),
              ("time_dtt_s", "worst_dtt_dev_pct", "pareto_dtt", "DTT: deviation of TS (%)")]
    for ax, (time, worst, front_col, label) in zip(axes, panels):
        sub = table[table[time].notna() & table[worst].notna()]
        base = sub[sub["knob"] == "defaults"]
        for knob, group in sub.groupby("knob"):
            pts = pd.concat([group, base]).drop_duplicates().sort_values(time) if knob != "defaults" else group
            ax.plot(pts[time], pts[worst].clip(lower=0.01), "o-", label=knob, alpha=0.8)
        front = sub[sub[front_col]].sort_values(time)
        ax.plot(front[time], front[worst].clip(lower=0.01), "k--", lw=1.2, label="Pareto front")
        for name, r in sub.iterrows():
            ax.annotate(name, (r[time], max(r[worst], 0.01)), fontsize=6, alpha=0.7)
        ax.axhline(TOLERANCE_PCT, color="grey", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time at w/d 45 (s, one core)")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def report(table: pd.DataFrame, chosen: dict, path: str):
    cols = ["steps_ucs", "time_ucs_s", "steps_dtt", "time_dtt_s", "dev_E_GPa_pct", "dev_nu_pct", "dev_UCS_MPa_pct",
            "dev_TS_MPa_pct", "worst_ucs_dev_pct", "pareto_ucs", "pareto_dtt"]
    ref = table.loc["reference"]
    ts_ref = table.attrs.get("ts_reference", "reference")
    lines = ["# Accuracy against time (base parameters, w/d 45)", "",
             "Made by `make cost-accuracy` from `results/cost_accuracy/runs.csv`. Deviations (%) of E, ν and UCS",
             f"are from the `reference` UCS test (real density, platens at 0.01 m/s): E {ref['E_GPa']:.3f} GPa, "
             f"ν {ref['nu']:.4f}, UCS {ref['UCS_MPa']:.2f} MPa; of TS from the `{ts_ref}` DTT: "
             f"TS {table.loc[ts_ref, 'TS_MPa']:.3f} MPa. Times are wall-clock on one core of the 2-core machine "
             "while the other core ran another job of the campaign.", "",
             markdown_table(table[cols]), ""]
    careful = table[(table["DENSITY_SCALING"] <= 10) & (table["V_PLATEN"] <= 0.02) & (table["KE_TARGET"] == 0)
                    & (table["WD"] == 45) & table["UCS_MPa"].notna()]
    lines += [f"Numerical scatter: over the {len(careful)} settings that are at least as careful as the defaults "
              f"(density scaling ≤ 10, platens ≤ 0.02 m/s, fixed speed), UCS deviates from the reference by "
              f"{careful['dev_UCS_MPa_pct'].min():+.2f} to {careful['dev_UCS_MPa_pct'].max():+.2f} % (standard deviation "
              f"{careful['dev_UCS_MPa_pct'].std(ddof=1):.2f} %), against "
              f"{careful[['dev_E_GPa_pct', 'dev_nu_pct']].abs().max().max():.2f} % at most for E and ν: brittle failure "
              "is sensitive to any perturbation of the integration (like a change of seed), so a single run pins UCS "
              "to a few per cent, not 1 %; the calibration therefore averages several seeds.", ""]
    for test, what in (("ucs", "E, ν and UCS"), ("dtt", "TS")):
        name = chosen.get(test)
        if name is None:
            lines.append(f"- {test}: no setting stays within {TOLERANCE_PCT} % of the reference on {what}.")
            continue
        r = table.loc[name]
        t = r["time_ucs_s"] if test == "ucs" else r["time_dtt_s"]
        steps = r["steps_ucs"] if test == "ucs" else r["steps_dtt"]
        lines.append(f"- {test}: **{name}** is the cheapest setting within {TOLERANCE_PCT} % on {what}: "
                     f"{t:.0f} s, {steps} steps ({', '.join(f'{k}={r[k]:g}' for k in KNOBS)}).")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def main(argv=None) -> int:
    folder = os.path.join(records.REPO, "results", "cost_accuracy")
    runs = records.read_runs(os.path.join(folder, "runs.csv"))
    table = settings_table(runs)
    chosen = {test: choose(table, test=test) for test in ("ucs", "dtt")}
    table.to_csv(os.path.join(folder, "table.csv"))
    plot(table, os.path.join(folder, "error_vs_time.png"))
    out = {"tolerance_pct": TOLERANCE_PCT}
    for test, name in chosen.items():
        out[test] = None if name is None else {"setting": name, **{k: float(table.loc[name, k]) for k in KNOBS}}
    with open(os.path.join(folder, "chosen.json"), "w") as f:
        json.dump(out, f, indent=1)
    report(table, chosen, os.path.join(folder, "report.md"))
    print(table[["time_ucs_s", "worst_ucs_dev_pct", "time_dtt_s", "worst_dtt_dev_pct"]].round(2).to_string())
    print(f"chosen: {chosen}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
