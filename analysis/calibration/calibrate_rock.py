"""Calibrate a rock: lab UCS, TS, E, ν in; micro-parameters of a YADE specimen that reproduces
them out, verified by real simulations on several seeds.

    /usr/bin/python3 -m analysis.calibration.calibrate_rock ROCK=granite
    /usr/bin/python3 -m analysis.calibration.calibrate_rock NAME=my-rock UCS=200 TS=9.3 E=69 NU=0.26

Options (same KEY=VALUE form): PHI_B (35), SEEDS (3), ELASTIC_ITER (3), MAX_ITER (6), WD (the
rock table's, else 45), JOBS (2), COEFFICIENTS (results/regression/coefficients.json), REUSE (0;
1 keeps an existing result for the same target and options instead of calibrating again, as
``make validate`` does), MODULUS (initial | tangent50: which E and ν of the UCS test are matched
to the lab's; default initial).

MODULUS: ``initial`` matches the lab E and ν to the specimen's initial, uncracked ones, which is
what the paper's relationships (Eqs 15, 17) and our regression describe and what the cheap
elastic probes measure.  ``tangent50`` matches them to the tangent values at 50 % of the UCS
(ISRM's usual report, E50 and ν50 of the record); they depend on cracking, so there are no
elastic probes and every iteration is a full one, corrected with the same fitted slopes.

Procedure: first guess from the fitted relationships (analysis.calibration.inversion.first_guess).  Then two
stages, both on every seed:
  elastic   E and ν do not depend on the bond strengths, so k* and E* are settled first with
            elastic probes (the UCS scene with ELASTIC_ONLY=1, stopped once its initial window has ended,
            about a sixth of a full test); t and c follow them through Eqs 19-20
            (analysis.calibration.inversion.correct_elastic), at most ELASTIC_ITER probes;
  full      a UCS test and a DTT on each seed, corrected (analysis.calibration.inversion.correct) until
            E, ν, TS are within 2 % and UCS within 3 % of the targets (mean over the seeds) or
            MAX_ITER is reached.
Every iteration is logged.  Writes results/calibration/<name>.json and <name>_curves.png; the
verification records stay under cache/calibration/<name>/.
"""
from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from analysis.calibration import inversion as cal
from analysis.campaign import campaign_runner, records
from analysis.model import parameters
from analysis.campaign.executors import slurm as slurm_executor

REPO = records.REPO
ROCKS = os.path.join(REPO, "campaigns", "rocks.csv")
# kind of verification run -> (scene, its extra inputs)
SCENES = {"ucs": ("yade_scripts/uniaxial_compression.py", {}),
          "dtt": ("yade_scripts/direct_tension.py", {}),
          "elastic": ("yade_scripts/uniaxial_compression.py", {"ELASTIC_ONLY": 1})}
# what each kind of run measures
MEASURES = {"ucs": ("UCS_MPa", "E_GPa", "nu"), "dtt": ("TS_MPa",), "elastic": cal.ELASTIC}
FULL = ("ucs", "dtt")
PROPS = ("UCS_MPa", "TS_MPa", "E_GPa", "nu")
MODULI = ("initial", "tangent50")
# record keys that stand for the target's E and ν under each MODULUS
MODULUS_KEYS = {"initial": {"E_GPa": "E_GPa", "nu": "nu"}, "tangent50": {"E_GPa": "E50_GPa", "nu": "nu50"}}
BOTH_MODULI = ("E_GPa", "E50_GPa", "nu", "nu50")


def measured(rec: dict, key: str, modulus: str = "initial") -> float:
    """The value of ``key`` (a target property) in a record, under the MODULUS convention."""
    return rec[MODULUS_KEYS[modulus].get(key, key)]


def rock_table() -> dict:
    with open(ROCKS) as f:
        return {row["name"]: row for row in csv.DictReader(f)}


def parse(argv) -> dict:
    opts = {}
    for arg in argv:
        if "=" not in arg:
            raise cal.CalibrationError(f"expected KEY=VALUE, got {arg!r}")
        key, value = arg.split("=", 1)
        if value != "":
            opts[key.upper()] = value
    return opts


def target_from(opts: dict):
    rocks = rock_table()
    if "ROCK" in opts:
        name = opts["ROCK"]
        if name not in rocks:
            raise cal.CalibrationError(f"ROCK={name}: not in {ROCKS}; known: {', '.join(rocks)} "
                                       "(or give NAME=... UCS=... TS=... E=... NU=...)")
        r = rocks[name]
        return cal.Target(name, float(r["UCS_MPa"]), float(r["TS_MPa"]), float(r["E_GPa"]), float(r["nu"])), \
            float(r["WD"]), r["source"]
    missing = [k for k in ("NAME", "UCS", "TS", "E", "NU") if k not in opts]
    if missing:
        raise cal.CalibrationError(f"give ROCK=<{'|'.join(rocks)}> or all of NAME, UCS, TS, E, NU "
                                   f"(missing: {', '.join(missing)})")
    values = {}
    for key in ("UCS", "TS", "E", "NU"):
        try:
            values[key] = float(opts[key])
        except ValueError:
            raise cal.CalibrationError(f"{key}={opts[key]!r} is not a number") from None
    return cal.Target(opts["NAME"], values["UCS"], values["TS"], values["E"], values["NU"]), 45.0, "command line"


# driver options: name -> (default, lowest, highest), integers; PHI_B and WD are checked by the
# parameter contract (analysis.model.parameters), PHI_B defaulting to its 35°, WD to the rock table's
OPTIONS = {"SEEDS": (3, 1, 10), "MAX_ITER": (6, 1, 20), "ELASTIC_ITER": (3, 0, 10), "JOBS": (2, 1, 64),
           "REUSE": (0, 0, 1)}


def options(opts: dict, wd_default: float) -> dict:
    """The driver options, checked (name and allowed range in the message) before any simulation."""
    out = {}
    executor = opts.get("EXECUTOR", "local")
    if executor not in ("local", "slurm"):
        raise cal.CalibrationError(f"EXECUTOR={executor}: must be one of local, slurm")
    out["SLURM"] = None
    if executor == "slurm":
        try:
            out["SLURM"] = campaign_runner.slurm_options_from(opts)
        except campaign_runner.CampaignError as err:
            raise cal.CalibrationError(str(err)) from None
    modulus = opts.get("MODULUS", "initial")
    if modulus not in MODULI:
        raise cal.CalibrationError(f"MODULUS={modulus}: must be one of {', '.join(MODULI)}")
    out["MODULUS"] = modulus
    for name, (default, lo, hi) in OPTIONS.items():
        raw = opts.get(name, default)
        try:
            value = int(raw)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise cal.CalibrationError(f"{name}={raw}: must be an integer in [{lo}, {hi}]")
        out[name] = value
    for name, default in (("PHI_B", parameters.SPECS["PHI_B"].default), ("WD", wd_default)):
        try:
            out[name] = parameters.SPECS[name].check(opts.get(name, default))
        except parameters.ParameterError as err:
            raise cal.CalibrationError(str(err)) from None
    return out


def already_done(path, target, o) -> bool:
    """Whether ``path`` holds a calibration of this very target with these options (REUSE=1)."""
    if not os.path.exists(path):
        return False
    old = records.read(path)
    return (records.model_version(old) == records.MODEL_VERSION
            and old.get("coefficients_sha256") in (None, o.get("coefficients_sha256"))
            and old.get("target") == target.as_dict() and old.get("wd") == o["WD"]
            and old.get("seeds") == list(range(1, o["SEEDS"] + 1))
            and old.get("micro_parameters", {}).get("PHI_B") == o["PHI_B"]
            and old.get("modulus", "initial") == o["MODULUS"])


def file_sha256(path: str) -> str:
    import hashlib
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def keep_older_model(path: str, folder: str, stem: str):
    """Before a calibration replaces one made with an older model version, keep that one as
    <folder>/model_v<N>/<stem>.json (once), so validation can say how far the micro-parameters moved."""
    if not os.path.exists(path):
        return
    old = records.read(path)
    version = records.model_version(old)
    if version == records.MODEL_VERSION:
        return
    keep = os.path.join(folder, f"model_v{version}", f"{stem}.json")
    if not os.path.exists(keep):
        os.makedirs(os.path.dirname(keep), exist_ok=True)
        with open(path) as src, open(keep, "w") as dst:
            dst.write(src.read())


def scene_inputs(kind, micro, wd, seed) -> tuple[str, dict]:
    scene, extra = SCENES[kind]
    return scene, dict(micro, WD=wd, SEED=seed, **extra)


def reusable(out, inputs) -> bool:
    """Whether ``out`` is a finished verification of these very inputs, by the current model."""
    if not os.path.exists(out):
        return False
    old = records.read(out)
    return records.model_version(old) == records.MODEL_VERSION and \
        all(math.isclose(float(old.get(k, math.nan)), float(v), rel_tol=1e-9) for k, v in inputs.items())


def run_scene(kind, micro, wd, seed, folder) -> dict:
    out = os.path.join(folder, f"{kind}_seed{seed}.json")
    scene, inputs = scene_inputs(kind, micro, wd, seed)
    if reusable(out, inputs):   # resumable: a finished verification of these very inputs is not run twice
        return records.read(out)
    env = dict(os.environ, FJM_OUT=out, **{f"FJM_{k}": repr(float(v)) for k, v in inputs.items()})
    proc = subprocess.run(["yade", "-n", "-x", scene], cwd=REPO, env=env, capture_output=True, text=True)
    if proc.returncode != 0 or not os.path.exists(out):
        raise RuntimeError(f"{kind} seed {seed} failed:\n{proc.stderr[-2000:]}")
    return records.read(out)


def run_on_slurm(tasks, micro, wd, folder, slurm, echo=None) -> list[dict]:
    """All runs of one iteration as one SLURM job array; their records, in the order of ``tasks``."""
    jobs, inputs_of = [], {}
    for kind, seed in tasks:
        scene, inputs = scene_inputs(kind, micro, wd, seed)
        name = f"{kind}_seed{seed}"
        inputs_of[name] = inputs
        jobs.append(slurm_executor.Task(name, scene, {k: repr(float(v)) for k, v in inputs.items()},
                                        os.path.join(folder, name + ".json")))
    failed = slurm_executor.run(jobs, os.path.join(folder, "slurm"), "calibration", slurm,
                                finished=lambda t: reusable(t.out, inputs_of[t.name]),
                                echo=echo or (lambda s: None))
    if failed:
        raise RuntimeError(f"{', '.join(failed)} failed on SLURM: logs in "
                           f"{os.path.join(folder, 'slurm', 'logs')}")
    return [records.read(j.out) for j in jobs]


def verify(micro, wd, seeds, folder, jobs, kinds=FULL, echo=None, modulus="initial", slurm=None) -> tuple[dict, list]:
    """Run ``kinds`` on every seed (on SLURM as one job array when ``slurm`` options are given);
    mean, sd and values of each property they measure.  Each run is announced to ``echo`` as it
    finishes (what it measured, how long it took)."""
    os.makedirs(folder, exist_ok=True)
    tasks = [(kind, seed) for seed in seeds for kind in kinds]

    def one(task):
        kind, seed = task
        start = time.time()
        rec = run_scene(kind, micro, wd, seed, folder)
        if echo:
            shown = ", ".join(f"{k} {measured(rec, k, modulus):.4g}" for k in MEASURES[kind])
            warning = ("" if records.peak_found(rec.get("stopped_by"))
                       else " WARNING: no peak before MAX_STRAIN, UCS is a lower bound")
            echo(f"    {kind} seed {seed}: {shown} ({time.time() - start:.0f} s){warning}")
        return rec
    if slurm is not None:
        results = run_on_slurm(tasks, micro, wd, folder, slurm, echo)
    else:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(one, tasks))
    values = {}
    for (kind, seed), rec in zip(tasks, results):
        for key in MEASURES[kind]:
            values.setdefault(key, []).append(measured(rec, key, modulus))
        if kind == "ucs":   # both conventions, so that a result can say how far apart they are
            for key in BOTH_MODULI:
                if rec.get(key) is not None:
                    values.setdefault("both:" + key, []).append(rec[key])
    achieved = {k: {"mean": float(np.mean(v)), "sd": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
                    "values": [float(x) for x in v]} for k, v in values.items()}
    return achieved, results


def _log(echo, micro, label, seeds):
    echo(f"{label}: " + ", ".join(f"{k}={v:.4g}" for k, v in micro.items()) + f" ({len(seeds)} seeds)")


def calibrate(target: cal.Target, coefficients: dict, phi_b=35.0, wd=45.0, seeds=(1, 2, 3), max_iter=6,
              jobs=2, work=None, echo=print, elastic_iter=3, modulus="initial", slurm=None) -> dict:
    start = time.time()
    if modulus != "initial":
        elastic_iter = 0   # the probes measure initial moduli only
    cal.check_reachable(target, coefficients, phi_b)   # before any simulation
    work = work or os.path.join(REPO, "cache", "calibration", target.name)
    micro = first = cal.first_guess(target, coefficients, phi_b)
    extrapolated = cal.outside_domain(micro, coefficients)
    if extrapolated:
        echo("warning: first guess extrapolates the regressions: " + "; ".join(extrapolated))
    iterations, runs = [], {kind: 0 for kind in SCENES}
    sim_seconds = 0.0                          # the runs' own wall times (a resumed call reuses finished runs)
    for it in range(elastic_iter):             # stage 1: k* and E* from cheap elastic probes
        _log(echo, micro, f"elastic probe {it}", seeds)
        achieved, recs = verify(micro, wd, seeds, os.path.join(work, f"elastic{it}"), jobs, kinds=("elastic",),
                               echo=echo, slurm=slurm)
        runs["elastic"] += len(recs)
        sim_seconds += sum(r.get("wall_time_s", 0.0) for r in recs)
        mean = {k: achieved[k]["mean"] for k in cal.ELASTIC}
        errors = {k: v for k, v in cal.errors_pct(target, dict(target.as_dict(), **mean)).items() if k in cal.ELASTIC}
        iterations.append({"stage": "elastic", "micro": dict(micro), "achieved": achieved, "errors_pct": errors})
        echo("  achieved " + ", ".join(f"{k} {mean[k]:.4g} ({errors[k]:+.2f} %)" for k in cal.ELASTIC))
        if cal.converged_elastic(errors):
            break
        micro = cal.correct_elastic(micro, target, mean, coefficients)
    full = []
    for it in range(max_iter):                 # stage 2: full verification, all four properties
        _log(echo, micro, f"iteration {it}", seeds)
        achieved, recs = verify(micro, wd, seeds, os.path.join(work, f"iter{it}" if modulus == "initial"
                                                          else f"{modulus}_iter{it}"), jobs, echo=echo,
                                modulus=modulus, slurm=slurm)
        for kind in FULL:
            runs[kind] += len(seeds)
        sim_seconds += sum(r.get("wall_time_s", 0.0) for r in recs)
        mean = {k: achieved[k]["mean"] for k in PROPS}
        errors = cal.errors_pct(target, mean)
        full.append({"stage": "full", "micro": dict(micro), "achieved": achieved, "errors_pct": errors})
        iterations.append(full[-1])
        echo("  achieved " + ", ".join(f"{k} {mean[k]:.4g} ({errors[k]:+.2f} %)" for k in PROPS))
        if cal.converged(errors):
            break
        micro = cal.correct(micro, target, mean, coefficients)
    final = full[-1]
    ok = cal.converged(final["errors_pct"])
    return {
        "rock": target.name, "target": target.as_dict(), "wd": wd, "seeds": list(seeds),
        "micro_parameters": final["micro"],
        "achieved": {k: {"mean": final["achieved"][k]["mean"], "sd": final["achieved"][k]["sd"]} for k in PROPS},
        "errors_pct": final["errors_pct"],
        "modulus": modulus,
        "moduli": {k: {"mean": final["achieved"]["both:" + k]["mean"], "sd": final["achieved"]["both:" + k]["sd"]}
                   for k in BOTH_MODULI if "both:" + k in final["achieved"]},
        "cov_pct": {k: cal.cov_pair_pct(target.as_dict()[k], final["achieved"][k]["mean"]) for k in PROPS},
        "converged": ok,
        "not_reached": [k for k in PROPS if abs(final["errors_pct"][k]) > cal.TOLERANCE_PCT[k]],
        "tolerance_pct": cal.TOLERANCE_PCT,
        "first_guess": first,
        "first_guess_outside_fitted_domain": extrapolated,
        "iterations": iterations, "full_iterations": len(full),
        "simulations": sum(runs.values()), "simulations_by_kind": runs,
        "wall_time_s": round(time.time() - start, 1),   # this call (a resumed one reuses finished runs)
        "simulation_time_s": round(sim_seconds, 1),
        "final_records": os.path.join(work, f"iter{len(full) - 1}" if modulus == "initial"
                                      else f"{modulus}_iter{len(full) - 1}"),
    }


def plot_curves(result: dict, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd
    folder = result["final_records"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for seed in result["seeds"]:
        for kind, ax in (("ucs", a), ("dtt", b)):
            curve = records.curve_path(os.path.join(folder, f"{kind}_seed{seed}.json"))
            if os.path.exists(curve):
                c = pd.read_csv(curve)
                ax.plot(100 * c["axial_strain"], c["stress_Pa"] / 1e6, label=f"seed {seed}")
    t = result["target"]
    a.axhline(t["UCS_MPa"], color="k", ls=":", lw=0.8, label="lab UCS")
    b.axhline(t["TS_MPa"], color="k", ls=":", lw=0.8, label="lab TS")
    a.set_title(f"{result['rock']}: uniaxial compression")
    b.set_title("direct tension")
    for ax in (a, b):
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel("stress (MPa)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    try:
        opts = parse(argv if argv is not None else sys.argv[1:])
        target, wd, source = target_from(opts)
        cal.validate_target(target)
        o = options(opts, wd)
        path = opts.get("COEFFICIENTS", os.path.join(REPO, "results", "regression", "coefficients.json"))
        if not os.path.exists(path):
            raise cal.CalibrationError(f"{path} is missing: run `make regression` first (the calibration inverts "
                                       "the fitted relationships)")
        coefficients = json.load(open(path))
        o["coefficients_sha256"] = file_sha256(path)
        stem = target.name if o["MODULUS"] == "initial" else f"{target.name}_{o['MODULUS']}"
        previous = os.path.join(REPO, "results", "calibration", f"{stem}.json")
        if o["REUSE"] and already_done(previous, target, o):
            print(f"{target.name}: already calibrated for this target and these options "
                  f"({os.path.relpath(previous, REPO)}; delete it to calibrate again)")
            return 0
        state = coefficients.get("campaign", {})
        if not state.get("complete", True):
            print(f"warning: {os.path.relpath(path, REPO)} was fitted on {state['sets_fitted']} of "
                  f"{state['sets_planned']} regression sets; the first guess is rougher, the verification "
                  "loop still decides", flush=True)
        result = calibrate(target, coefficients, phi_b=o["PHI_B"], wd=o["WD"], seeds=tuple(range(1, o["SEEDS"] + 1)),
                           max_iter=o["MAX_ITER"], elastic_iter=o["ELASTIC_ITER"], jobs=o["JOBS"], modulus=o["MODULUS"],
                           slurm=o["SLURM"],
                           echo=lambda s: print(s, flush=True))
    except cal.CalibrationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    result["source"] = source
    result["model_version"] = records.MODEL_VERSION
    result["coefficients"] = os.path.relpath(path, REPO)
    result["coefficients_sha256"] = o["coefficients_sha256"]
    result["coefficients_campaign"] = coefficients.get("campaign")   # what the first guess rested on
    folder = os.path.join(REPO, "results", "calibration")
    os.makedirs(folder, exist_ok=True)
    out = previous
    keep_older_model(out, folder, stem)
    tmp = out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(result, f, indent=1)
    os.replace(tmp, out)
    plot_curves(result, os.path.join(folder, f"{stem}_curves.png"))
    print(f"\n{target.name}: {'converged' if result['converged'] else 'NOT converged: ' + ', '.join(result['not_reached'])} "
          f"after {result['full_iterations']} full iteration(s), {result['simulations']} simulations "
          f"({result['simulations_by_kind']['elastic']} elastic probes), {result['wall_time_s']:.0f} s "
          f"({result['simulation_time_s']:.0f} s of simulation, summed over the runs)")
    print(f"{'property':10s} {'target':>9s} {'achieved':>18s} {'error %':>8s}")
    for k in PROPS:
        a = result["achieved"][k]
        print(f"{k:10s} {result['target'][k]:9.4g} {a['mean']:10.4g} ± {a['sd']:<6.2g} {result['errors_pct'][k]:8.2f}")
    print("micro-parameters: " + ", ".join(f"{k}={v:.4g}" for k, v in result["micro_parameters"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
