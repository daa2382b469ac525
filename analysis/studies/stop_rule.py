"""When a lab test may stop: the stop rule that finds the real peak, at the least cost.

Reads ``results/stop_rule/runs.csv`` (campaign ``stop_rule``): tests at w/d 10 run by the default
rule and the same tests followed down to half their peak (``*_half``, POST_PEAK=0.5), and UCS
tests at w/d 45 followed down to half their peak.  The simulation before a stop does not depend on
the rule, so every candidate rule can be replayed on the ``_half`` curves: it stops at the first
sample where the stress is below ``fraction`` of the running peak, bonds have broken, and the
strain is ``confirm`` times the peak strain past the running peak (``analysis.lab.loading``).  A rule
is right on a curve when the peak it saw is within TOLERANCE_PCT of the curve's true peak.

Writes ``rules.csv`` (every candidate: curves it got wrong, worst error, mean steps at w/d 45),
``pairs.csv`` (default rule against half-peak run, test by test), ``chosen.json`` (the cheapest
rule right on every curve, for UCS and for direct tension) and ``report.md``.
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np
import pandas as pd

from analysis.lab import loading
from analysis.model import parameters
from analysis.campaign import records
from analysis.reporting import markdown_table

FOLDER = os.path.join(records.REPO, "results", "stop_rule")
TOLERANCE_PCT = 0.5
FRACTIONS = (0.95, 0.9, 0.8, 0.75, 0.7, 0.65, 0.6)
CONFIRMS = (0.0, 0.1, 0.2, 0.3, 0.5)


def replay(curve: pd.DataFrame, fraction: float, confirm: float) -> tuple[float, int]:
    """(peak seen, steps) of a rule replayed on a curve followed to half its peak."""
    s = curve["stress_Pa"].to_numpy()
    e = curve["axial_strain"].to_numpy()
    cracked = curve["cracked_fraction"].to_numpy() > 0
    peak = peak_strain = 0.0
    for k in range(len(s)):
        if s[k] > peak:
            peak, peak_strain = s[k], e[k]
        if loading.failure_confirmed(s[k], e[k], peak, peak_strain, cracked[k], fraction, confirm):
            return float(s[:k + 1].max()), int(curve["step"].iloc[k])
    return float(s.max()), int(curve["step"].iloc[-1])


def candidates(curves: dict) -> pd.DataFrame:
    """Every (fraction, confirm) replayed on every curve; ``curves``: job -> (test, wd, curve)."""
    rows = []
    for f in FRACTIONS:
        for c in CONFIRMS:
            for job, (test, wd, curve) in curves.items():
                seen, steps = replay(curve, f, c)
                true = float(curve["stress_Pa"].max())
                rows.append({"test": test, "fraction": f, "confirm": c, "job": job, "wd": wd,
                             "error_pct": 100 * (seen - true) / true, "steps": steps,
                             "steps_to_half": int(curve["step"].iloc[-1])})
    return pd.DataFrame(rows)


def summary(cands: pd.DataFrame) -> pd.DataFrame:
    g = cands.groupby(["test", "fraction", "confirm"])
    out = pd.DataFrame({"curves": g.size(),
                        "wrong": g["error_pct"].apply(lambda x: int((x < -TOLERANCE_PCT).sum())),
                        "worst_error_pct": g["error_pct"].min()})
    largest = cands[cands["wd"] == cands.groupby("test")["wd"].transform("max")]
    gl = largest.groupby(["test", "fraction", "confirm"])
    out["mean_steps_largest_wd"] = gl["steps"].mean()
    out["steps_over_half"] = gl["steps"].mean() / gl["steps_to_half"].mean()
    return out


def less_strict(fraction: float, confirm: float) -> list[tuple]:
    """The next rules on the grid that stop sooner: the next higher fraction, the next shorter
    confirmation."""
    out = []
    f = sorted(FRACTIONS)
    c = sorted(CONFIRMS)
    if f.index(fraction) + 1 < len(f):
        out.append((f[f.index(fraction) + 1], confirm))
    if c.index(confirm) > 0:
        out.append((fraction, c[c.index(confirm) - 1]))
    return out


def choose(table: pd.DataFrame, test: str) -> dict | None:
    """The cheapest rule (fewest steps at the largest w/d) that is right on every curve and whose
    less strict neighbours on the grid are right too: a margin of one grid step for specimens
    the campaign does not hold (the cheapest right rule always borders a wrong one).  Ties: the
    higher fraction."""
    t = table.loc[test]
    right = {(f, c) for (f, c), w in t["wrong"].items() if w == 0}
    ok = t[[(f, c) in right and len(less_strict(f, c)) == 2 and all(n in right for n in less_strict(f, c))
            for f, c in t.index]].reset_index()
    if ok.empty:
        return None
    best = ok.sort_values(["mean_steps_largest_wd", "fraction", "confirm"], ascending=[True, False, True]).iloc[0]
    return {"fraction": float(best["fraction"]), "confirm": float(best["confirm"]),
            "mean_steps_largest_wd": float(best["mean_steps_largest_wd"])}


def pairs(runs: pd.DataFrame) -> pd.DataFrame:
    """Each w/d-10 test by the default rule against the same test followed to half its peak."""
    by = runs.set_index("job")
    rows = []
    for job in by.index:
        if job.endswith("_half") and f"{job[:-5]}" in by.index:
            d, h = by.loc[job[:-5]], by.loc[job]
            key = "UCS_MPa" if d["test"] == "uniaxial_compression" else "TS_MPa"
            rows.append({"job": job[:-5], "strength_default": d[key], "strength_half": h[key],
                         "diff_pct": 100 * (d[key] / h[key] - 1), "steps_default": d["steps"], "steps_half": h["steps"]})
    return pd.DataFrame(rows).set_index("job")


def cheapest_note(table: pd.DataFrame) -> str:
    t = table.loc["ucs"]
    right = t[t["wrong"] == 0].sort_values("mean_steps_largest_wd")
    f, c = right.index[0]
    return (f"The cheapest right rule without that margin is ({f:g}, {c:g}) at "
            f"{right.iloc[0]['mean_steps_largest_wd']:.0f} steps, next to wrong ones.")


def report(table: pd.DataFrame, chosen: dict, pair: pd.DataFrame) -> str:
    ucs, dtt = chosen["ucs"], chosen["dtt"]
    defaults = {t: parameters.defaults(t)["STOP_FRACTION"] for t in ("ucs", "dtt")}
    old = table.loc[("ucs", 0.95, 0.0)]
    lines = ["# The stop rule (a peak that is really the peak)", "",
             "Made by `make stop-rule` from `results/stop_rule/runs.csv`. Each candidate rule is replayed "
             "on the curves followed down to half their peak (the run before a stop does not depend on the "
             f"rule); it is right on a curve when it saw the true peak within {TOLERANCE_PCT} %.", "",
             "## Candidates (UCS: 10 curves at w/d 10, 3 at w/d 45; DTT: 10 at w/d 10)", "",
             markdown_table(table.reset_index().set_index("test"), digits=4), "",
             "## Chosen", "",
             f"- UCS: stop below {ucs['fraction']:g} of the peak once the strain is {ucs['confirm']:g} × the "
             f"peak strain past it ({ucs['mean_steps_largest_wd']:.0f} steps at w/d 45): the cheapest rule right "
             "on every curve whose next less strict rules (a higher fraction, a shorter confirmation) are "
             f"right too. {cheapest_note(table)} The old rule "
             f"(0.95, no confirmation) got {int(old['wrong'])} of {int(old['curves'])} curves wrong (worst "
             f"{old['worst_error_pct']:.1f} %) at {old['mean_steps_largest_wd']:.0f} steps.",
             f"- Direct tension: below {dtt['fraction']:g} of the peak, confirmation {dtt['confirm']:g} "
             "(it fails in one step from its peak; every candidate is right, the default keeps the "
             "accuracy/time study's 0.8).",
             f"- The scenes' defaults: STOP_FRACTION {defaults['ucs']:g} (UCS), {defaults['dtt']:g} (DTT), "
             f"PEAK_CONFIRM_STRAIN {loading.PEAK_CONFIRM_STRAIN:g}.",
             f"- A compression test that holds more than the stop fraction of its peak (a ductile set, or "
             f"confined) stops on a plateau instead: no new high by {100 * loading.PLATEAU_TOLERANCE:g} % "
             f"while the strain goes {loading.PLATEAU_STRAIN:g} times the strain of the last one further "
             "(analysis.lab.loading.plateau_confirmed; not with POST_PEAK).", "",
             "## Check: the default rule against the same run followed to half its peak (w/d 10)", "",
             markdown_table(pair, digits=5), "",
             f"Largest difference: {pair['diff_pct'].abs().max():.3f} % (required: within {TOLERANCE_PCT} %)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    runs = records.read_runs(os.path.join(FOLDER, "runs.csv"))
    curves = {}
    for _, r in runs.iterrows():
        if r["job"].endswith("_half"):
            test = "ucs" if r["test"] == "uniaxial_compression" else "dtt"
            curves[r["job"]] = (test, float(r["WD"]), pd.read_csv(os.path.join(FOLDER, "records", r["curve_csv"])))
    table = summary(candidates(curves))
    chosen = {"tolerance_pct": TOLERANCE_PCT, "ucs": choose(table, "ucs"),
              "dtt": {"fraction": 0.8, "confirm": loading.PEAK_CONFIRM_STRAIN}}
    dtt_ok = table.loc[("dtt", 0.8, loading.PEAK_CONFIRM_STRAIN), "wrong"] == 0
    chosen["dtt"]["right_on_every_curve"] = bool(dtt_ok)
    pair = pairs(runs)
    text = report(table, chosen, pair)
    table.to_csv(os.path.join(FOLDER, "rules.csv"), float_format="%.5g")
    pair.to_csv(os.path.join(FOLDER, "pairs.csv"), float_format="%.6g")
    records.write_text(os.path.join(FOLDER, "chosen.json"), json.dumps(chosen, indent=1) + "\n")
    records.write_text(os.path.join(FOLDER, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
