"""Benchmark: the chosen loading defaults against a naive scene and against a scene with every
effect switched on, measured in one run (same machine, same moment).

naive        real density, platens at the paper's 0.02 m/s, no early stop (runs to MAX_STRAIN 1 %)
defaults     the lab tests' defaults (analysis/model/parameters.py)
all effects  the defaults plus gravity, energy tracking, side walls, per-check sampling

Prints wall time, steps and E, ν, UCS of each, the time ratios, and the deviations from the
cost-accuracy reference when results/cost_accuracy/table.csv exists (else from the naive run).
Not a test: it takes minutes (w/d 45) and its figures are printed, not asserted.

    make benchmark            # w/d 45
    make benchmark WD=20      # quicker
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

from analysis.campaign import records

SCENE = os.path.join("yade_scripts", "uniaxial_compression.py")
CASES = {
    "naive": dict(DENSITY_SCALING=1, V_PLATEN=0.02, STOP_FRACTION=0.01, MAX_STRAIN=0.01),
    "defaults": dict(),
    "all_effects": dict(ALL_EFFECTS=1),
}


def run_case(params: dict, wd: float, folder: str) -> dict:
    out = os.path.join(folder, "record.json")
    env = dict(os.environ, FJM_OUT=out, FJM_WD=str(wd))
    for k, v in params.items():
        env["FJM_" + k] = str(v)
    subprocess.run(["yade", "-n", "-x", SCENE], cwd=records.REPO, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return records.read(out)


def reference_values(wd):
    path = os.path.join(records.REPO, "results", "cost_accuracy", "table.csv")
    if wd == 45 and os.path.exists(path):
        import pandas as pd
        ref = pd.read_csv(path, index_col=0).loc["ucs:reference"]   # its 3-seed mean
        return "cost-accuracy reference", {k: float(ref[k]) for k in ("E_GPa", "nu", "UCS_MPa")}
    return None, None


def main(argv=None) -> int:
    wd = float(os.environ.get("WD") or 45)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, params in CASES.items():
            folder = os.path.join(tmp, name)
            os.makedirs(folder)
            print(f"running {name} at w/d {wd:g} ...", flush=True)
            results[name] = run_case(params, wd, folder)
    ref_name, ref = reference_values(wd)
    if ref is None:
        ref_name, ref = "naive run", {k: results["naive"][k] for k in ("E_GPa", "nu", "UCS_MPa")}
    print(f"\nw/d {wd:g}; deviations from the {ref_name}")
    print(f"{'scene':12s} {'wall s':>8s} {'steps':>8s} {'E GPa':>7s} {'nu':>6s} {'UCS MPa':>8s} "
          f"{'dE %':>6s} {'dnu %':>6s} {'dUCS %':>7s}")
    for name, r in results.items():
        dev = {k: 100 * (r[k] - ref[k]) / ref[k] for k in ref}
        print(f"{name:12s} {r['wall_time_s']:8.1f} {r['steps']:8d} {r['E_GPa']:7.2f} {r['nu']:6.3f} "
              f"{r['UCS_MPa']:8.2f} {dev['E_GPa']:6.2f} {dev['nu']:6.2f} {dev['UCS_MPa']:7.2f}")
    t = {n: results[n]["wall_time_s"] for n in results}
    print(f"\ntime ratio naive / defaults: {t['naive'] / t['defaults']:.1f}")
    print(f"time ratio all effects / defaults: {t['all_effects'] / t['defaults']:.2f} "
          f"(saved by the lean scene: {100 * (1 - t['defaults'] / t['all_effects']):.0f} %)")
    print(json.dumps({"wd": wd, "wall_time_s": t}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
