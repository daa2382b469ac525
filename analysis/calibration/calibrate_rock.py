"""Calibrate a rock: lab UCS, TS, E, ν in; micro-parameters of a YADE specimen that reproduces
them out, verified by real simulations on several seeds.

    /usr/bin/python3 -m analysis.calibration.calibrate_rock ROCK=granite
    /usr/bin/python3 -m analysis.calibration.calibrate_rock NAME=my-rock UCS=200 TS=9.3 E=69 NU=0.26

Options (same KEY=VALUE form): PHI_B (35), SEEDS (3), ELASTIC_ITER (3), MAX_ITER (6), WD (the
rock table's, else 45), JOBS (2), COEFFICIENTS (results/regression/coefficients.json), REUSE (0;
1 keeps an existing result for the same target and options instead of calibrating again, as
``make validate`` does), MODULUS (initial | tangent50: which E and ν of the UCS test are matched
to the lab's; default initial), FINISH_BY (HH:MM or epoch seconds, local executor: when the machine
stops; a run that would not end before it, at 1.5 times its estimate from this calibration's
finished runs, is not started, and the command ends with status 3 once the runs in flight have
ended; the same command resumes).

Envelope (issue 18): ``MI=<Hoek–Brown m_i>`` or ``PHI=<friction angle, degrees>`` (or the rock
table's ``m_i`` column) makes φb a calibrated micro-parameter too: its first guess inverts the
relationship fitted on real confined runs (ENVELOPE_FIT, default results/envelope_sweep/
relationship_m_i.json or relationship_phi_deg.json, made by ``make envelope-sweep``), every full
iteration adds confined tests at σ3 = 0, 0.25 and 0.5 × the target UCS on every seed, and the loop
stops when m_i is also within 10 % (φ within 2°).  The confined tests of an iteration run first:
where they miss the envelope, its UCS tests and DTTs are not run (they would verify micro-parameters
about to change) and the levers are corrected at once, c following φb (Eq 20 with the last full
verification's misfit); the last iteration allowed is always a full one.  Where the relationship
keeps μ, μ is the lever and φb stays at PHI_B (35°) unless μ over its fitted range cannot reach
the target (envelope_target.levers_for); the micro-parameters then carry MU.  Where a four-property calibration of the same
target and options is there (results/calibration/<rock>.json before it is replaced, or
<rock>_four_properties.json; same regression fit), the envelope calibration starts from it
instead of the regressions: its micro-parameters corrected from what it measured, φb for the
target and c for that φb, and no elastic probes (its E* and k* already gave E and ν, and φb does not
move them); where the relationship gives the target within half the tolerance at its own φb and μ,
its micro-parameters as they are, its UCS tests and DTTs copied (warm_first_guess).  The confined tests run at the envelopes' w/d
(parameters.ENVELOPE_WD, 20), where ``make envelope`` measures m_i and the relationship was
fitted, each seed's m_i from its own three peaks: at the calibration's w/d 45 they would cost
about seven times the UCS test and DTT of an iteration.  ``ENVELOPE=0`` ignores the envelope target.  A
rock-table m_i without a fitted relationship yet is reported and left out (the four properties
are calibrated with φb fixed, as the paper); an m_i or φ given on the command line is then refused.

TS_TEST (``direct`` | ``brazilian``; the rock table's ``ts_test`` column, else direct, as the
paper): ``brazilian`` reads the target TS as a Brazilian strength and verifies it with the
Brazilian scene instead of direct tension.  Its first guess takes t from BTS/t = a ln k* + b
(``make bts-ratio`` fits it, results/bts_ratio/relationship.json, BTS_FIT) in place of Eq 19; without
that fit it starts from Eq 19 (a BTS read as a direct tensile strength) and the loop corrects.
The result goes to <rock>_brazilian.json when the rock table's test is direct.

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
verification records go to results/calibration/verification/<name>/ as they finish (their JSON
is committed with the results, their curves and pictures are not: .gitignore), so a calibration
interrupted on one machine resumes from them on another.
"""
from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from analysis import command_line
from analysis.calibration import envelope_target as et
from analysis.calibration import inversion as cal
from analysis.campaign import campaign_runner, core_slots, record_reuse, records
from analysis.model import parameters
from analysis.campaign.executors import slurm as slurm_executor

REPO = records.REPO
ROCKS = os.path.join(REPO, "campaigns", "rocks.csv")
# kind of verification run -> (scene, its extra inputs)
SCENES = {"ucs": ("yade_scripts/uniaxial_compression.py", {}),
          "dtt": ("yade_scripts/direct_tension.py", {}),
          "brazilian": ("yade_scripts/brazilian.py", {}),
          "elastic": ("yade_scripts/uniaxial_compression.py", {"ELASTIC_ONLY": 1})}
# what each kind of run measures
MEASURES = {"ucs": ("UCS_MPa", "E_GPa", "nu"), "dtt": ("TS_MPa",), "brazilian": ("TS_MPa",), "elastic": cal.ELASTIC}
# exit status of a calibration stopped by FINISH_BY (not a failure: the same command resumes it)
DEADLINE_EXIT = command_line.DEADLINE_EXIT
TS_TESTS = {"direct": "dtt", "brazilian": "brazilian"}     # TS_TEST -> the kind of run that measures TS
BTS_FIT = os.path.join(REPO, "results", "bts_ratio", "relationship.json")
CONFINED_SCENE = "yade_scripts/confined_compression.py"
ENVELOPE_FITS = {kind: os.path.join(REPO, "results", "envelope_sweep", f"relationship_{kind}.json")
                 for kind in et.ALLOWED}
FULL = ("ucs", "dtt")
PROPS = ("UCS_MPa", "TS_MPa", "E_GPa", "nu")
MODULI = ("initial", "tangent50")
# record keys that stand for the target's E and ν under each MODULUS
MODULUS_KEYS = {"initial": {"E_GPa": "E_GPa", "nu": "nu"}, "tangent50": {"E_GPa": "E50_GPa", "nu": "nu50"}}
BOTH_MODULI = ("E_GPa", "E50_GPa", "nu", "nu50")


def measured(rec: dict, key: str, modulus: str = "initial") -> float:
    """The value of ``key`` (a target property) in a record, under the MODULUS convention; a
    Brazilian record's BTS stands for TS (the target is then a Brazilian strength)."""
    if key == "TS_MPa" and rec.get("test") == "brazilian":
        return rec["BTS_MPa"]
    return rec[MODULUS_KEYS[modulus].get(key, key)]


def rock_table() -> dict:
    with open(ROCKS) as f:
        return {row["name"]: row for row in csv.DictReader(f)}


def parse(argv) -> dict:
    return command_line.key_values(argv, cal.CalibrationError)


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
           "REUSE": (0, 0, 1), "ENVELOPE": (1, 0, 1), "PLAN": (0, 0, 1)}


def envelope_target_from(opts: dict):
    """The envelope target (MI= or PHI= on the command line, else the rock table's m_i), or None;
    and whether it was asked for explicitly."""
    given = [k for k in ("MI", "PHI") if k in opts]
    if len(given) == 2:
        raise cal.CalibrationError("give MI (Hoek-Brown m_i) or PHI (friction angle), not both")
    if given:
        key = given[0]
        try:
            value = float(opts[key])
        except ValueError:
            raise cal.CalibrationError(f"{key}={opts[key]!r} is not a number") from None
        kind = "m_i" if key == "MI" else "phi_deg"
        explicit = True
    else:
        row = rock_table().get(opts.get("ROCK", ""), {})
        if not (row.get("m_i") or "").strip():
            return None, False
        kind, value, explicit = "m_i", float(row["m_i"]), False
    try:
        return et.EnvelopeTarget(kind, value).check(), explicit
    except et.EnvelopeError as err:
        raise cal.CalibrationError(str(err)) from None


def options(opts: dict, wd_default: float) -> dict:
    """The driver options, checked (name and allowed range in the message) before any simulation."""
    out = {}
    executor = opts.get("EXECUTOR", "local")
    if executor not in ("local", "slurm"):
        raise cal.CalibrationError(f"EXECUTOR={executor}: must be one of local, slurm")
    out["SLURM"] = None
    raw = str(opts.get("FINISH_BY", "")).strip()
    try:   # epoch seconds as given (one already past starts nothing), or the next HH:MM
        out["FINISH_BY"] = float(raw) if raw.replace(".", "", 1).isdigit() else campaign_runner.parse_finish_by(raw)
    except campaign_runner.CampaignError as err:
        raise cal.CalibrationError(str(err)) from None
    if out["FINISH_BY"] is not None and executor == "slurm":
        raise cal.CalibrationError("FINISH_BY: for the local executor only (a cluster's jobs outlive this machine)")
    if executor == "slurm":
        try:
            out["SLURM"] = campaign_runner.slurm_options_from(opts)
        except campaign_runner.CampaignError as err:
            raise cal.CalibrationError(str(err)) from None
    ts_test = opts.get("TS_TEST") or (rock_table().get(opts.get("ROCK", ""), {}).get("ts_test") or "").strip() or "direct"
    if ts_test not in TS_TESTS:
        raise cal.CalibrationError(f"TS_TEST={ts_test}: must be one of {', '.join(TS_TESTS)}")
    out["TS_TEST"] = ts_test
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


def target_dict(target, envelope=None) -> dict:
    """The targets a result records: the four properties, and m_i or φ when calibrated too."""
    return dict(target.as_dict(), **({envelope.kind: envelope.value} if envelope is not None else {}))


def already_done(path, target, o) -> bool:
    """Whether ``path`` holds a calibration of this very target with these options (REUSE=1)."""
    if not os.path.exists(path):
        return False
    old = records.read(path)
    return (records.current(old)
            and old.get("coefficients_sha256") in (None, o.get("coefficients_sha256"))
            and old.get("target") == target_dict(target, o.get("ENVELOPE_TARGET")) and old.get("wd") == o["WD"]
            and old.get("seeds") == list(range(1, o["SEEDS"] + 1))
            and (o.get("ENVELOPE_TARGET") is not None or old.get("micro_parameters", {}).get("PHI_B") == o["PHI_B"])
            and old.get("modulus", "initial") == o["MODULUS"]
            and old.get("ts_test", "direct") == o.get("TS_TEST", "direct"))


def replayed(old: dict, new: dict) -> bool:
    """Whether ``new`` is ``old`` made again from the same verification records, no run made anew:
    the same micro-parameters, runs and summed run times.  Its wall time is then ``old``'s, the time
    those runs took (a clean clone's `make calibrate ROCK=granite` replays the committed calibration
    in seconds and must write the same result)."""
    keys = ("micro_parameters", "simulations_by_kind", "simulation_time_s", "full_iterations", "iterations")
    as_written = json.loads(json.dumps({k: new.get(k) for k in keys}))     # as the result file holds it
    return "wall_time_s" in old and all(old.get(k) == as_written[k] for k in keys)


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


def confined_kind(sigma3: float) -> str:
    return f"confined_s3-{sigma3:g}"


def sigma3_of(kind: str):
    """σ3 (MPa) of a confined kind of run, None for the others."""
    return float(kind.split("-", 1)[1]) if kind.startswith("confined_s3-") else None


def measures(kind: str) -> tuple:
    return ("sigma1_peak_MPa",) if sigma3_of(kind) is not None else MEASURES[kind]


def keep_four_property(path: str, folder: str, stem: str):
    """Before an envelope calibration replaces a four-property one of the same model version, keep
    that one as <stem>_four_properties.json, so that validation can set their costs side by side,
    and its curves figure as <stem>_four_properties_curves.png (an envelope calibration that keeps
    its micro-parameters copies its runs' records, whose curves a clone does not have)."""
    if not os.path.exists(path):
        return
    old = records.read(path)
    if "envelope" not in old and records.model_version(old) == records.MODEL_VERSION:
        with open(path) as src, open(os.path.join(folder, f"{stem}_four_properties.json"), "w") as dst:
            dst.write(src.read())
        figure = os.path.join(folder, f"{stem}_curves.png")
        if os.path.exists(figure):
            shutil.copyfile(figure, os.path.join(folder, f"{stem}_four_properties_curves.png"))


def scene_inputs(kind, micro, wd, seed) -> tuple[str, dict]:
    sigma3 = sigma3_of(kind)
    if sigma3 is not None:     # the envelope is measured where and as `make envelope` measures it (seed 1
        # with its failure picture, as there, so that the last iteration's runs serve the rock's envelope)
        return CONFINED_SCENE, dict(micro, WD=parameters.ENVELOPE_WD, SEED=seed, SIGMA3=sigma3,
                                    MAX_STRAIN=parameters.ENVELOPE_MAX_STRAIN, PICTURE=1 if seed == 1 else 0)
    scene, extra = SCENES[kind]
    return scene, dict(micro, WD=wd, SEED=seed, **extra)


def reusable(out, inputs) -> bool:
    """Whether ``out`` is a finished verification of these very inputs, by the current model."""
    if not os.path.exists(out):
        return False
    old = records.read(out)
    return records.model_version(old) == records.MODEL_VERSION and \
        not records.stale_inputs(old, inputs, missing_differs=True)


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


class DeadlineReached(RuntimeError):
    """A run that would not end before FINISH_BY was not started (it would be lost at the stop);
    the calibration resumes from its finished runs when called again."""


def kind_group(kind: str) -> str:
    """The kind of run a deadline estimate takes its rate from: the confined tests of every σ3
    together, each other kind alone."""
    return "confined" if sigma3_of(kind) is not None else kind


def seconds_per_cost(*folders: str, kind: str | None = None) -> float:
    """Median wall time per unit of cost weight of the finished runs under the first of ``folders``
    that has any (a calibration's own folder, every iteration; then every calibration's, since a
    rock's micro-parameters move its UCS test between 12 and 108 min at w/d 45); with none yet, the
    regression campaign's UCS tests' (campaign_rate), else the campaign runner's fallback.

    With ``kind``, runs of that kind (kind_group) come first: in each folder, then the regression
    campaign's runs of its scene; the rule above only where none has run.  The cost weights of
    different kinds are rough against each other (hawkesbury at w/d 67.5: an elastic probe took
    0.033 s per unit, its DTTs 0.016, the regression's UCS tests 0.019), and a UCS test estimated
    from probes at 142 min, with the 1.5 margin, would never start in a session."""
    import glob
    found = {folder: glob.glob(os.path.join(folder, "**", "*_seed*.json"), recursive=True) for folder in folders}
    if kind is not None:
        group = kind_group(kind)
        for folder in folders:
            rates = _rates(p for p in found[folder] if kind_group(os.path.basename(p).rsplit("_seed", 1)[0]) == group)
            if rates:
                return float(np.median(rates))
        scene, extra = SCENES.get(kind, (None, None))
        rate = campaign_rate(scene) if scene and not extra else None    # the regression runs no probes
        if rate:
            return rate
    for folder in folders:
        rates = _rates(found[folder])
        if rates:
            return float(np.median(rates))
    return campaign_rate() or campaign_runner.FALLBACK_SECONDS_PER_COST


def campaign_rate(scene: str = SCENES["ucs"][0]) -> float | None:
    """Seconds per unit of cost of the regression campaign's finished tests of ``scene`` (its UCS
    tests by default: the calibration's own scene and loading, on this model version), or None if it
    has fewer than three.  A first calibration on a new machine starts from it: the runner's fixed
    fallback (a 20 min UCS test at w/d 45) is 0.63 times what the regression's 62 UCS tests took, so
    with the 1.5 margin a run started near the stop would not end before it."""
    return campaign_runner.scene_rate(os.path.join(REPO, "campaigns", "regression.table"), scene)


def _rates(paths) -> list:
    rates = []
    for path in paths:
        rec = records.read(path)
        kind = os.path.basename(path).rsplit("_seed", 1)[0]
        wall = rec.get("wall_time_s")
        if not isinstance(wall, (int, float)) or wall <= 0 or (kind not in SCENES and sigma3_of(kind) is None) \
                or records.model_version(rec) != records.MODEL_VERSION:     # an older model ran another loading
            continue
        scene, extra = (CONFINED_SCENE, {}) if sigma3_of(kind) is not None else SCENES[kind]
        row = dict(extra, **{k: v for k, v in rec.items() if isinstance(v, (int, float))}, **{"!SCRIPT": scene})
        rates.append(wall / campaign_runner.cost_weight(row))
    return rates


# A run whose iteration has two finished runs of its kind (same rock, micro-parameters, w/d: only
# the seed differs) is estimated from them: the longest, times this margin. The runner's 1.5 covers
# what an estimate from other micro-parameters misses (0.6-2 times); the longest sibling already
# holds what the seed and the machine's load did (Hawkesbury's UCS tests at w/d 67.5: 103 and 104 min
# beside test runs, 71 min alone; sandstone's: 21.5 and 29.3 min), and at 1.5 a third Hawkesbury
# UCS test needed 156 min of a 180 min session, so it never started after the session's first minute.
SIBLING_MARGIN = 1.15


def sibling_estimate(folder: str, kind: str) -> tuple[float, float] | None:
    """(seconds, margin) of a run of ``kind`` from the finished runs of that kind in its iteration's
    ``folder`` (current model version): the longest and SIBLING_MARGIN, or None with fewer than two."""
    import glob
    walls = []
    for path in glob.glob(os.path.join(folder, f"{kind}_seed*.json")):
        rec = records.read(path)
        wall = rec.get("wall_time_s")
        if isinstance(wall, (int, float)) and wall > 0 and records.model_version(rec) == records.MODEL_VERSION:
            walls.append(float(wall))
    return (max(walls), SIBLING_MARGIN) if len(walls) >= 2 else None


# From the rock's runs of that kind in its other iterations (two at least; micro-parameters a few
# per cent apart, which the cost weight follows): the longest per unit of cost, times this margin
# (Hawkesbury's next iteration: 125 min, not 156)
OWN_MARGIN = 1.2


def deadline_estimate(folder: str, kind: str, task_cost: float) -> tuple[float, float] | None:
    """(seconds, margin) of a run of ``kind`` and cost weight ``task_cost`` in the iteration folder
    ``folder``: from its siblings (sibling_estimate), else from the runs of that kind in the other
    iterations of the same calibration (the folders beside it), or None with fewer than two."""
    import glob
    siblings = sibling_estimate(folder, kind)
    if siblings is not None:
        return siblings
    rates = _rates(glob.glob(os.path.join(os.path.dirname(folder), "*", f"{kind}_seed*.json")))
    if len(rates) < 2:
        return None
    return max(rates) * task_cost, OWN_MARGIN


def needed(task_cost: float, per_cost: float, siblings=None) -> tuple[float, float]:
    """(seconds, margin) of a run for the deadline: ``siblings`` (deadline_estimate) where given, else
    its cost weight at ``per_cost`` seconds per unit and the campaign runner's margin (1.5)."""
    return siblings or (per_cost * task_cost, campaign_runner.DEADLINE_MARGIN)


def check_deadline(task_cost: float, per_cost: float, finish_by, what: str, siblings=None):
    """Refuse to start a run that would not end before ``finish_by`` even at its margin (``needed``)."""
    if finish_by is None:
        return
    seconds, margin = needed(task_cost, per_cost, siblings)
    if time.time() + margin * seconds > finish_by:
        raise DeadlineReached(f"{what}: about {seconds / 60:.0f} min (x{margin:.2f}), not started before FINISH_BY "
                              f"{time.strftime('%H:%M', time.localtime(finish_by))}")


def run_local(one, tasks, jobs) -> list:
    """``one(task)`` for every task, ``jobs`` at a time, in order.  A run that fails stops the rest
    (those not started are cancelled); a run refused for the deadline does not: the shorter runs
    after it may still end before the stop, and DeadlineReached is raised once they have."""
    pool = ThreadPoolExecutor(max_workers=jobs)
    futures = [pool.submit(one, task) for task in tasks]
    results, stop = [], None
    try:
        for future in futures:
            try:
                results.append(future.result())
            except DeadlineReached as err:
                stop = stop or err
                results.append(None)
    except BaseException:
        for future in futures:
            future.cancel()
        raise
    finally:
        pool.shutdown(wait=True)
    if stop is not None:
        raise stop
    return results


def verify(micro, wd, seeds, folder, jobs, kinds=FULL, echo=None, modulus="initial", slurm=None,
           finish_by=None, per_cost=None, donors=()) -> tuple[dict, list]:
    """Run ``kinds`` on every seed (on SLURM as one job array when ``slurm`` options are given);
    mean, sd and values of each property they measure, and the records (kinds, then seeds, in the
    order given).  Each run is announced to ``echo`` as it finishes (what it measured, how long it
    took).  With ``finish_by``, ``per_cost`` (kind -> seconds per unit of cost weight) estimates each
    run, and one that would not end before it is not started.  A finished run of the very same inputs
    in one of the ``donors`` folders is copied, not run (``copy_from_donors``)."""
    os.makedirs(folder, exist_ok=True)
    for kind in kinds:
        for seed in seeds:
            copy_from_donors(kind, seed, scene_inputs(kind, micro, wd, seed)[1], folder, donors)
    # the costliest runs first (stable, so each kind keeps the seeds' order): with two workers, three
    # UCS tests and three DTTs then end together (2 UCS times) instead of one core idling while the
    # last UCS test runs alone (2.15); confined tests, longer the higher their σ3, before them
    def cost(task):
        scene, inputs = scene_inputs(task[0], micro, wd, task[1])
        return campaign_runner.cost_weight(dict(inputs, **{"!SCRIPT": scene}))
    tasks = sorted(((kind, seed) for seed in seeds for kind in kinds), key=lambda task: -cost(task))

    def one(task):
        kind, seed = task
        out = os.path.join(folder, f"{kind}_seed{seed}.json")
        runs = not reusable(out, scene_inputs(kind, micro, wd, seed)[1])     # else read back, no core needed
        # one of the cores shared with the other rocks (make validate); the deadline is checked once
        # the run has its core, and the ticket carries the estimate for the order near the stop
        estimate = (needed(cost(task), per_cost(kind), deadline_estimate(folder, kind, cost(task)))
                    if runs and finish_by is not None else None)
        needs = estimate[0] * estimate[1] if estimate else None
        with core_slots.claimed(needs_s=needs, finish_by=finish_by) if runs else contextlib.nullcontext():
            start = time.time()
            if estimate:      # again: a sibling may have ended meanwhile
                check_deadline(cost(task), per_cost(kind), finish_by, f"{kind} seed {seed}",
                               siblings=deadline_estimate(folder, kind, cost(task)))
            rec = run_scene(kind, micro, wd, seed, folder)
        if echo:
            shown = ", ".join(f"{k} {measured(rec, k, modulus):.4g}" for k in measures(kind))
            took = f"copied from {rec['copied_from']}" if rec.get("copied_from") else f"{time.time() - start:.0f} s"
            warning = ("" if records.peak_found(rec.get("stopped_by"))
                       else " WARNING: no peak before MAX_STRAIN, UCS is a lower bound")
            ke = rec.get("max_ke_over_work_prepeak")
            if not records.quasi_static(ke):     # as set098 of the regression
                warning += f" WARNING: not quasi-static (kinetic energy {ke:.3g} times the platens' work before the peak)"
            echo(f"    {kind} seed {seed}: {shown} ({took}){warning}")
        return rec
    if slurm is not None:
        results = run_on_slurm(tasks, micro, wd, folder, slurm, echo)
    else:
        results = run_local(one, tasks, jobs)
    values = {}
    for (kind, seed), rec in zip(tasks, results):
        for key in measures(kind):
            values.setdefault(key if sigma3_of(kind) is None else kind, []).append(measured(rec, key, modulus))
        if kind == "ucs":   # both conventions, so that a result can say how far apart they are
            for key in BOTH_MODULI:
                if rec.get(key) is not None:
                    values.setdefault("both:" + key, []).append(rec[key])
    achieved = {k: {"mean": float(np.mean(v)), "sd": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
                    "values": [float(x) for x in v]} for k, v in values.items()}
    confined = [k for k in kinds if sigma3_of(k) is not None]
    if confined:   # each seed's own envelope from its confined peaks (σ3 = 0 among them, at their w/d)
        peaks = {kind: {seed: rec for (kd, seed), rec in zip(tasks, results) if kd == kind} for kind in kinds}
        unconfined = confined_kind(0.0)
        ucs = ({seed: rec["sigma1_peak_MPa"] for seed, rec in peaks[unconfined].items()} if unconfined in peaks
               else {seed: rec["UCS_MPa"] for seed, rec in peaks["ucs"].items()})
        points = {seed: [(sigma3_of(k), peaks[k][seed]["sigma1_peak_MPa"]) for k in confined if k != unconfined]
                  for seed in ucs}
        achieved["envelope"] = et.achieved(ucs, points)
    by_task = dict(zip(tasks, results))
    return achieved, [by_task[(kind, seed)] for kind in kinds for seed in seeds]


def donor_folders(warm) -> tuple:
    """Where an envelope calibration may find its runs already made: the warm start's final runs."""
    return (os.path.join(REPO, warm["final_records"]),) if warm and warm.get("final_records") else ()


def donor_record(kind, seed, inputs, donors, other_than=None) -> str | None:
    """The first of ``donors`` holding a finished run of these very inputs (same scene, every input
    equal, the current model) under the run's name: its record's path, or None."""
    for donor in donors:
        source = os.path.join(donor, f"{kind}_seed{seed}.json")
        if (other_than is None or os.path.abspath(source) != os.path.abspath(other_than)) and reusable(source, inputs):
            return source
    return None


def copy_from_donors(kind, seed, inputs, folder, donors) -> bool:
    """Copy into ``folder`` a donor's run of these very inputs (``donor_record``), unless ``folder``
    has it already: an envelope calibration that keeps the four-property calibration's micro-
    parameters takes that one's UCS tests and DTTs (``record_reuse.copy``: ``copied_from`` names the
    run, the curve and picture go along where they are at hand)."""
    out = os.path.join(folder, f"{kind}_seed{seed}.json")
    source = None if reusable(out, inputs) else donor_record(kind, seed, inputs, donors, other_than=out)
    if source is None:
        return False
    record_reuse.copy(source, records.read(source), out)
    return True


def own_runs(kinds, seeds, recs) -> dict:
    """How many of an iteration's runs (``verify``'s records, kinds then seeds) were run, not copied,
    by kind ("confined" for every σ3), and their wall time."""
    count, seconds = {}, 0.0
    for (kind, _seed), rec in zip(((k, s) for k in kinds for s in seeds), recs):
        if not rec.get("copied_from"):
            count[kind_group(kind)] = count.get(kind_group(kind), 0) + 1
            seconds += rec.get("wall_time_s", 0.0)
    return {"count": count, "seconds": seconds}


def _log(echo, micro, label, seeds):
    echo(f"{label}: " + ", ".join(f"{k}={v:.4g}" for k, v in micro.items()) + f" ({len(seeds)} seeds)")


def calibrate(target: cal.Target, coefficients: dict, phi_b=35.0, wd=45.0, seeds=(1, 2, 3), max_iter=6,
              jobs=2, work=None, echo=print, elastic_iter=3, modulus="initial", slurm=None,
              envelope=None, envelope_fit=None, ts_test="direct", finish_by=None, warm=None) -> dict:
    """The verification loop.  ``envelope`` (an ``et.EnvelopeTarget``) with its fitted relationship
    ``envelope_fit`` calibrates φb too; without them φb stays at ``phi_b`` (the paper's way).
    ``warm``: a four-property calibration of this target (its result), where an envelope calibration
    starts (warm_first_guess) instead of from the regressions, without elastic probes.
    ``finish_by`` (epoch seconds): a run that would not end before it is not started, and the loop
    raises DeadlineReached once the runs already started have ended (a second call resumes)."""
    start = time.time()
    cache = os.path.join(REPO, "results", "calibration", "verification")     # every calibration's runs
    micro, elastic_iter, kinds, work = starting_point(target, coefficients, phi_b, envelope, envelope_fit, warm,
                                                      ts_test, modulus, elastic_iter, work or os.path.join(cache, target.name))
    first = micro

    def deadline_rate():       # kind -> seconds per unit of cost, for FINISH_BY only
        return None if finish_by is None else (lambda kind: seconds_per_cost(work, cache, kind=kind))
    extrapolated = cal.outside_domain(micro, coefficients)
    if extrapolated:
        echo("warning: first guess extrapolates the regressions: " + "; ".join(extrapolated))
    iterations, runs = [], {kind: 0 for kind in ("ucs", TS_TESTS[ts_test], "elastic")}
    if envelope is not None:
        runs["confined"] = 0
    sim_seconds = 0.0                          # the runs' own wall times (a resumed call reuses finished runs)
    for it in range(elastic_iter):             # stage 1: k* and E* from cheap elastic probes
        _log(echo, micro, f"elastic probe {it}", seeds)
        achieved, recs = verify(micro, wd, seeds, os.path.join(work, f"elastic{it}"), jobs, kinds=("elastic",),
                               echo=echo, slurm=slurm, finish_by=finish_by, per_cost=deadline_rate())
        runs["elastic"] += len(recs)
        sim_seconds += sum(r.get("wall_time_s", 0.0) for r in recs)
        mean = {k: achieved[k]["mean"] for k in cal.ELASTIC}
        errors = {k: v for k, v in cal.errors_pct(target, dict(target.as_dict(), **mean)).items() if k in cal.ELASTIC}
        iterations.append({"stage": "elastic", "micro": dict(micro), "achieved": achieved, "errors_pct": errors})
        echo("  achieved " + ", ".join(f"{k} {mean[k]:.4g} ({errors[k]:+.2f} %)" for k in cal.ELASTIC))
        if cal.converged_elastic(errors):
            break
        micro = cal.correct_elastic(micro, target, mean, coefficients)
    full, folders = [], []
    # where c follows a φb moved on the confined tests alone: the last full verification (its
    # micro-parameters and what they measured), or the warm start's, else Eqs 19-20 at k* and E* now
    measured_at = (warm["micro_parameters"], {k: warm["achieved"][k]["mean"] for k in PROPS}) if warm else None
    confined_kinds = tuple(k for k in kinds if sigma3_of(k) is not None)
    donors = donor_folders(warm)     # they serve where its micro-parameters are kept (warm_first_guess)
    copied = 0
    for it in range(max_iter):                 # stage 2: full verification, all four properties
        _log(echo, micro, f"iteration {it}", seeds)
        folder = os.path.join(work, f"iter{it}" if modulus == "initial" else f"{modulus}_iter{it}")
        verify_here = lambda which: verify(micro, wd, seeds, folder, jobs, kinds=which, echo=echo, modulus=modulus,
                                           slurm=slurm, finish_by=finish_by, per_cost=deadline_rate(),
                                           donors=donors)
        if envelope is not None and it < max_iter - 1:
            # the confined tests first (w/d 20, minutes): where they miss the envelope, the iteration's
            # UCS and tensile tests at the calibration's w/d (the costly part) would verify
            # micro-parameters about to change, so they are not run; μ (or φb) is corrected at once
            achieved, recs = verify_here(confined_kinds)
            value = achieved["envelope"][envelope.kind]["mean"]
            if not et.within_tolerance(envelope, value):
                own = own_runs(confined_kinds, seeds, recs)
                runs["confined"] += own["count"].get("confined", 0)
                sim_seconds += own["seconds"]
                copied += len(recs) - sum(own["count"].values())
                miss = et.error(envelope, value)
                iterations.append({"stage": "envelope", "micro": dict(micro), "achieved": achieved,
                                   "envelope_error": miss})
                echo(f"  achieved {envelope.kind} {value:.4g} ({miss:+.2f}{' %' if envelope.kind == 'm_i' else '°'}):"
                     " the UCS and tensile tests wait for the corrected levers")
                levers = et.correct_levers(envelope, envelope_fit, micro, value, home_phi_b=phi_b)
                if measured_at:
                    micro = with_levers(cal.correct(measured_at[0], target, measured_at[1], coefficients,
                                                    phi_b=levers["PHI_B"]), levers)
                else:      # no full verification yet: k* and E* as they are (the probes'), t and c by Eqs 19-20
                    micro = with_levers(dict(micro, **cal.strength_guess(target, micro["K_STAR"], micro["E_STAR"],
                                                                         levers["PHI_B"], coefficients)), levers)
                continue
        # every kind (the confined runs just made are read back, not run again)
        achieved, recs = verify_here(kinds)
        folders.append(folder)
        own = own_runs(kinds, seeds, recs)
        for group, n in own["count"].items():
            runs[group] += n
        sim_seconds += own["seconds"]
        copied += len(recs) - sum(own["count"].values())
        mean = {k: achieved[k]["mean"] for k in PROPS}
        errors = cal.errors_pct(target, mean)
        full.append({"stage": "full", "micro": dict(micro), "achieved": achieved, "errors_pct": errors})
        iterations.append(full[-1])
        echo("  achieved " + ", ".join(f"{k} {mean[k]:.4g} ({errors[k]:+.2f} %)" for k in PROPS))
        done = cal.converged(errors)
        if envelope is not None:
            value = achieved["envelope"][envelope.kind]["mean"]
            full[-1]["envelope_error"] = et.error(envelope, value)
            echo(f"  achieved {envelope.kind} {value:.4g} ({full[-1]['envelope_error']:+.2f}"
                 f"{' %' if envelope.kind == 'm_i' else '°'})")
            done = done and et.within_tolerance(envelope, value)
        if done:
            break
        levers = {} if envelope is None else et.correct_levers(envelope, envelope_fit, micro, value, home_phi_b=phi_b)
        measured_at = (dict(micro), mean)
        micro = with_levers(cal.correct(micro, target, mean, coefficients, phi_b=levers.get("PHI_B")), levers)
    final = full[-1]
    ok = cal.converged(final["errors_pct"])
    result = {
        "rock": target.name, "target": target.as_dict(), "wd": wd, "seeds": list(seeds),
        "micro_parameters": final["micro"],
        "achieved": {k: {"mean": final["achieved"][k]["mean"], "sd": final["achieved"][k]["sd"]} for k in PROPS},
        "errors_pct": final["errors_pct"],
        "modulus": modulus,
        "ts_test": ts_test,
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
        # this call's (a call that replays an earlier one from its records keeps that one's: replayed())
        "wall_time_s": round(time.time() - start, 1),
        "simulation_time_s": round(sim_seconds, 1),
        # relative to the repository, so that a clean clone anywhere writes the same result
        "final_records": os.path.relpath(folders[-1], REPO),
    }
    if donors:      # runs copied from the warm start's (the same inputs): no simulation, no time
        result["runs_copied"] = copied
    if envelope is not None:
        add_envelope(result, final, envelope, envelope_fit)
        result["first_guess_from"] = "four-property calibration" if warm is not None else "regressions"
    return result


def with_levers(micro: dict, levers: dict) -> dict:
    """``micro`` (from the four-property maths, which knows φb but not μ) with the envelope's levers:
    φb, and μ where it is calibrated."""
    return dict(micro, **levers)


def starting_point(target, coefficients, phi_b, envelope, envelope_fit, warm, ts_test, modulus, elastic_iter,
                   work) -> tuple[dict, int, tuple, str]:
    """Where a calibration starts (refused before any simulation if the target is out of reach):
    the first guess, the elastic probes it allows, the kinds of run of each full iteration and its
    work folder."""
    if modulus != "initial":
        elastic_iter = 0   # the probes measure initial moduli only
    cal.check_reachable(target, coefficients, phi_b)
    micro = cal.first_guess(target, coefficients, phi_b)
    kinds = ("ucs", TS_TESTS[ts_test])
    if ts_test != "direct":
        work = os.path.join(work, ts_test)
    if envelope is not None and warm is not None:
        # its E* and k* already gave E and ν in full tests, and φb does not move them: no probes
        micro = warm_first_guess(target, coefficients, envelope, envelope_fit, warm)
        elastic_iter = 0
    elif envelope is not None:
        micro = envelope_first_guess(target, coefficients, envelope, envelope_fit, micro)
    if envelope is not None:
        kinds = kinds + tuple(confined_kind(s) for s in [0.0] + et.confinements(target.UCS_MPa))
        work = os.path.join(work, "envelope")
        for kind in kinds:      # a confinement the scene cannot hold is refused now, not in a run
            if sigma3_of(kind) is not None:
                try:
                    # (scene_inputs gives a confined test the envelope's w/d, whatever is passed)
                    parameters.validate(scene_inputs(kind, micro, parameters.ENVELOPE_WD, 1)[1], "biaxial")
                except parameters.ParameterError as err:
                    raise cal.CalibrationError(f"the envelope's confined tests at the first guess: {err}") from None
    return micro, elastic_iter, kinds, work


def makespan(seconds: list, jobs: int) -> float:
    """Wall time of runs taken longest first by ``jobs`` workers, each run going to the first free one
    (as ``verify`` orders them)."""
    free = [0.0] * max(1, jobs)
    for s in sorted(seconds, reverse=True):
        free[free.index(min(free))] += s
    return max(free)


def plan(target, coefficients, o: dict, envelope=None, envelope_fit=None, warm=None, history=()) -> dict:
    """What a calibration would cost, before anything runs (``make calibrate ... PLAN=1``): its first
    guess and, per stage, the runs and their estimated seconds (each run's cost weight times the
    seconds per unit of cost of the runs of its kind already made here: ``seconds_per_cost``).
    ``history``: the full iterations the calibrations already made took (for the likely total)."""
    cache = os.path.join(REPO, "results", "calibration", "verification")
    seeds = range(1, o["SEEDS"] + 1)
    micro, probes, kinds, work = starting_point(target, coefficients, o["PHI_B"], envelope, envelope_fit, warm,
                                                o["TS_TEST"], o["MODULUS"], o["ELASTIC_ITER"],
                                                os.path.join(cache, target.name))

    def seconds(kind):
        scene, inputs = scene_inputs(kind, micro, o["WD"], 1)
        return seconds_per_cost(work, cache, kind=kind) * campaign_runner.cost_weight(dict(inputs, **{"!SCRIPT": scene}))
    per_run = {kind: seconds(kind) for kind in kinds + (("elastic",) if probes else ())}
    # the warm start's runs of the very same inputs are copied, not run (warm_first_guess keeps its levers)
    donors = donor_folders(warm)
    copyable = lambda kind, seed: donor_record(kind, seed, scene_inputs(kind, micro, o["WD"], seed)[1], donors) is not None
    full = [per_run[k] for k in kinds for _ in seeds]
    first = [per_run[k] for k in kinds for s in seeds if not copyable(k, s)]
    confined = [per_run[k] for k in kinds if sigma3_of(k) is not None for _ in seeds]
    probe = [per_run["elastic"] for _ in seeds] if probes else []
    return {"micro": micro, "first_guess_from": "four-property calibration" if warm is not None else "regressions",
            "seeds": len(seeds), "wd": o["WD"], "jobs": o["JOBS"], "per_run_s": per_run,
            "elastic_probes_max": probes, "probe": {"runs": len(probe), "core_s": sum(probe), "wall_s": makespan(probe, o["JOBS"])},
            "full": {"runs": len(full), "core_s": sum(full), "wall_s": makespan(full, o["JOBS"])},
            # the first full iteration, less the runs it copies
            "first": {"runs": len(first), "core_s": sum(first), "wall_s": makespan(first, o["JOBS"]),
                      "copied": len(full) - len(first)},
            "envelope_only": ({"runs": len(confined), "core_s": sum(confined), "wall_s": makespan(confined, o["JOBS"])}
                              if envelope is not None else None),
            "max_iter": o["MAX_ITER"], "history": sorted(history)}


def plan_lines(name: str, p: dict) -> list:
    hours = lambda s: f"{s / 3600:.1f}"
    label = {"ucs": "UCS test", "dtt": "DTT", "brazilian": "Brazilian test", "elastic": "elastic probe"}
    runs = ", ".join(f"{label.get(k, k.replace('confined_s3-', 'confined σ3 = ') + ' MPa')} {s / 60:.0f} min"
                     for k, s in p["per_run_s"].items())
    lines = [f"{name}: the plan (PLAN=1: nothing runs, nothing is written)",
             f"  first guess (from the {p['first_guess_from']}): "
             + ", ".join(f"{k}={v:.4g}" for k, v in p["micro"].items()),
             f"  each run, estimated from the runs of its kind made so far: {runs} "
             f"({p['seeds']} seeds, w/d {p['wd']:g}; confined tests at w/d {parameters.ENVELOPE_WD:g})"]
    if p["elastic_probes_max"]:
        lines.append(f"  elastic probes: at most {p['elastic_probes_max']}, each {p['probe']['runs']} runs, "
                     f"{hours(p['probe']['core_s'])} core-hours ({hours(p['probe']['wall_s'])} h on {p['jobs']} cores)")
    f, first = p["full"], p["first"]
    lines.append(f"  a full iteration: {f['runs']} runs, {hours(f['core_s'])} core-hours "
                 f"({hours(f['wall_s'])} h on {p['jobs']} cores)")
    if first["copied"]:
        lines.append(f"  the first copies {first['copied']} runs of the four-property calibration (its micro-parameters "
                     f"kept): {first['runs']} runs, {hours(first['core_s'])} core-hours ({hours(first['wall_s'])} h)")
    # n full iterations: the first (less its copies) and n - 1 whole ones
    wall = lambda n: first["wall_s"] + (n - 1) * f["wall_s"]
    if p["envelope_only"]:
        e = p["envelope_only"]
        lines.append(f"  an iteration whose confined tests miss the envelope: {e['runs']} runs, {hours(e['core_s'])} "
                     f"core-hours ({hours(e['wall_s'])} h)")
    probe_wall = p["probe"]["wall_s"]
    if p["history"]:
        lo, hi = p["history"][0], p["history"][-1]
        lines.append(f"  the calibrations made so far took {lo}–{hi} full iteration(s): about "
                     f"{hours(wall(lo) + probe_wall)}–{hours(wall(hi) + probe_wall)} h on {p['jobs']} cores "
                     f"(at most {p['max_iter']} iterations: {hours(wall(p['max_iter']) + p['elastic_probes_max'] * probe_wall)} h)")
    else:
        lines.append(f"  at least {hours(wall(1) + probe_wall)} h on {p['jobs']} cores (one full iteration), "
                     f"at most {hours(wall(p['max_iter']) + p['elastic_probes_max'] * probe_wall)} h")
    return lines


def full_iterations_so_far(folder: str) -> list:
    """How many full iterations each calibration of the current model under ``folder`` took."""
    out = []
    for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
        if name.endswith(".json"):
            r = records.read(os.path.join(folder, name))
            if isinstance(r, dict) and records.model_version(r) == records.MODEL_VERSION and r.get("full_iterations"):
                out.append(int(r["full_iterations"]))
    return out


def _levers_and_c(envelope, fit, micro: dict, step, home_phi_b=None) -> dict:
    """The levers for the envelope target (μ first where the relationship keeps it, φb for what μ cannot
    give; φb alone where it does not: the relationship
    at ``micro``) and the micro-parameters ``step(φb)`` gives for them, repeated until they agree,
    since t/c (a candidate regressor of the relationship) moves with c; refused before any
    simulation if out of reach."""
    try:
        for _ in range(20):
            levers = et.levers_for(envelope, fit, micro, home_phi_b=home_phi_b)
            nxt = with_levers(step(levers["PHI_B"]), levers)
            if abs(nxt["PHI_B"] - micro["PHI_B"]) < 1e-6 and abs(nxt["C_BOND"] - micro["C_BOND"]) < 1e-9 * micro["C_BOND"] \
                    and abs(nxt.get("MU", et.MU_DEFAULT) - micro.get("MU", et.MU_DEFAULT)) < 1e-9:
                return nxt
            micro = nxt
        return micro
    except et.EnvelopeError as err:
        raise cal.CalibrationError(str(err)) from None


def envelope_first_guess(target, coefficients, envelope, fit, micro) -> dict:
    """From the regressions: φb for the envelope target, and c for that φb (Eq 20)."""
    return _levers_and_c(envelope, fit, micro, lambda phi_b: cal.first_guess(target, coefficients, phi_b),
                        home_phi_b=micro["PHI_B"])


# where the relationship puts the four-property calibration's own levers (φb, μ) within this share of
# the envelope's tolerance of the target, the envelope calibration keeps them (warm_first_guess)
KEEP_LEVERS_SHARE = 0.5


def kept_micro(envelope, fit, micro: dict) -> dict | None:
    """A four-property calibration's ``micro``-parameters as an envelope calibration keeps them (μ
    named where it is a lever), if the relationship gives the target there within KEEP_LEVERS_SHARE
    of the tolerance; else None."""
    own = dict(micro, MU=float(micro.get("MU", et.MU_DEFAULT))) if et.mu_is_lever(fit) else dict(micro)
    if abs(et.error(envelope, et.predict(fit, own))) <= KEEP_LEVERS_SHARE * et.TOLERANCE[envelope.kind][1]:
        return own
    return None


def warm_first_guess(target, coefficients, envelope, fit, four: dict) -> dict:
    """An envelope calibration's start from a four-property calibration of the same target.  Where
    the relationship gives the target within half the envelope's tolerance at that calibration's own
    φb and μ (the scenes' 0.5 where it gave none): its micro-parameters as they are, μ named, so that
    only the confined tests run and its UCS tests and DTTs serve (copied: they verified these very
    micro-parameters); moving μ by a few per cent to close a gap far inside the relationship's own
    leave-one-out error would cost a full iteration for nothing.  Else its verified micro-parameters
    corrected, as after a verification iteration, from what it measured, with the levers for the
    envelope (the relationship at those micro-parameters) and c for them (Eq 20 with that
    calibration's own misfit factor)."""
    base = dict(four["micro_parameters"])
    own = kept_micro(envelope, fit, base)
    if own is not None:
        return own
    mean = {k: four["achieved"][k]["mean"] for k in PROPS}
    return _levers_and_c(envelope, fit, base, lambda phi_b: cal.correct(base, target, mean, coefficients, phi_b=phi_b),
                        home_phi_b=base["PHI_B"])


def four_property_start(paths, target, o: dict):
    """The first of ``paths`` holding a four-property calibration of this target with these options
    (current model, same regression fit, w/d, seeds, modulus, tensile test, φb): where an envelope
    calibration starts.  None if there is none."""
    four = dict(o, ENVELOPE_TARGET=None)
    for path in paths:
        if already_done(path, target, four) and "envelope" not in records.read(path):
            return path
    return None


def add_envelope(result: dict, final: dict, envelope, fit):
    """The envelope columns of a result: target and achieved m_i (or φ), the other envelope
    measures, the confined peaks, and whether all five properties are in tolerance."""
    achieved = final["achieved"]["envelope"]
    kind = envelope.kind
    ok = et.within_tolerance(envelope, achieved[kind]["mean"])
    result["target"][kind] = envelope.value
    result["achieved"][kind] = {"mean": achieved[kind]["mean"], "sd": achieved[kind]["sd"]}
    result["envelope"] = {"kind": kind, "error": final["envelope_error"],
                          "tolerance": dict(zip(("mode", "value"), et.TOLERANCE[kind])),
                          "confinements_MPa": [sigma3_of(k) for k in final["achieved"] if sigma3_of(k) is not None],
                          "confined_sigma1_MPa": {k: final["achieved"][k] for k in final["achieved"]
                                                  if sigma3_of(k) is not None},
                          "measured": achieved,
                          "wd": parameters.ENVELOPE_WD,
                          "ucs_MPa": final["achieved"][confined_kind(0.0)]["values"],
                          "relationship_terms": fit["terms"]}
    result["converged"] = result["converged"] and ok
    if not ok:
        result["not_reached"].append(kind)

def plot_curves(result: dict, path: str, drawn_envelope: bool = True):
    """The final runs' stress-strain curves beside the lab strengths (and the envelope).  The
    verification runs' curves are not committed, only their records: a calibration resumed from
    those in a fresh clone has none to draw, and then keeps the figure it already has, unless that
    figure lacks the envelope this result has (``drawn_envelope`` False: the figure was a four-property
    calibration's); a panel without curves then says where they are drawn."""
    folder = os.path.join(REPO, result["final_records"])     # (absolute in results written before)
    curves = [records.curve_path(os.path.join(folder, f"{kind}_seed{seed}.json"))
              for seed in result["seeds"] for kind in ("ucs", "dtt")]
    at_hand = any(os.path.exists(c) for c in curves)
    if os.path.exists(path) and not at_hand and (drawn_envelope or not result.get("envelope")):
        print(f"note: the final runs' curves are not here (only their records are committed): kept {path}")
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd
    envelope = result.get("envelope")
    fig, axes = plt.subplots(1, 3 if envelope else 2, figsize=(15 if envelope else 10, 4))
    a, b = axes[0], axes[1]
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
    stem = os.path.basename(path)[:-len("_curves.png")]
    first = os.path.join(folder, f"ucs_seed{result['seeds'][0]}.json")
    copied = os.path.exists(first) and records.read(first).get("copied_from")
    note = (f"the curves of these runs (copied from the\nfour-property calibration's): {stem}_four_properties_curves.png"
            if copied else "the curves are not at hand\n(only the runs' records are committed)")
    for ax in (a, b):
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel("stress (MPa)")
        ax.legend(fontsize=8)
        if not at_hand:
            ax.text(0.5, 0.25, note, transform=ax.transAxes, ha="center", va="center", fontsize=8)   # below the lab line
    if envelope:
        plot_envelope(axes[2], result)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def brazilian_coefficients(coefficients: dict, path: str) -> dict:
    """The regression fit with Eq 19 replaced by BTS/t on k* (``make bts-ratio``) for a calibration
    to a Brazilian strength; without that fit, Eq 19 itself (the BTS read as a direct TS), said so."""
    if not os.path.exists(path):
        print(f"warning: {os.path.relpath(path, REPO)} is missing (`make bts-ratio` fits BTS/t on k*): the first "
              "guess reads the Brazilian strength as a direct tensile strength (Eq 19); the verification loop, "
              "which runs the Brazilian scene, corrects t", flush=True)
        return coefficients
    fit = json.load(open(path))
    return dict(coefficients, eq19_TS=fit["eq19_BTS"], bts_fit_sha256=file_sha256(path))


def envelope_of(opts: dict, o: dict):
    """The envelope target and its fitted relationship, or (None, None) for a four-property
    calibration: ENVELOPE=0, no target, or (rock table's m_i only) no relationship fitted yet."""
    envelope, explicit = envelope_target_from(opts)
    if envelope is None or not o["ENVELOPE"]:
        return None, None
    path = opts.get("ENVELOPE_FIT", ENVELOPE_FITS[envelope.kind])
    if not os.path.exists(path):
        message = (f"{os.path.relpath(path, REPO)} is missing: no relationship of {envelope.kind} on φb has been "
                   "fitted yet (`make envelope-sweep`)")
        if explicit:
            raise cal.CalibrationError(message)
        print(f"warning: {message}; calibrating UCS, TS, E and ν with phi_b {o['PHI_B']:g}° (the paper's way), "
              f"not the rock table's {envelope.kind} {envelope.value:g}", flush=True)
        return None, None
    fit = json.load(open(path))
    o["envelope_fit_sha256"] = file_sha256(path)
    return envelope, fit


def plot_envelope(ax, result: dict):
    """σ1 at peak against σ3 of the final verification, the specimen's Hoek–Brown envelope (mean of
    the seeds' fits) and the lab's (target m_i, or φ as Mohr–Coulomb, through the target UCS)."""
    from analysis.fits import envelope as env
    e, t = result["envelope"], result["target"]
    s3, s1 = [], []
    for kind, peaks in e["confined_sigma1_MPa"].items():
        s3 += [sigma3_of(kind)] * len(peaks["values"])
        s1 += peaks["values"]
    ax.plot(s3, s1, "o", label="YADE peaks (all seeds)")
    grid = np.linspace(0, 1.1 * max(s3), 50)
    m = e["measured"]
    ax.plot(grid, env.hoek_brown_sigma1(grid, m["sigma_ci_MPa"]["mean"], m["m_i"]["mean"]), "-",
            label=f"specimen: m_i {m['m_i']['mean']:.3g}, φ {m['phi_deg']['mean']:.3g}°")
    if e["kind"] == "m_i":
        lab = env.hoek_brown_sigma1(grid, t["UCS_MPa"], t["m_i"])
        label = f"lab: m_i {t['m_i']:g}"
    else:
        q = (1 + math.sin(math.radians(t["phi_deg"]))) / (1 - math.sin(math.radians(t["phi_deg"])))
        lab = env.mohr_coulomb_sigma1(grid, t["UCS_MPa"], q)
        label = f"lab: φ {t['phi_deg']:g}°"
    ax.plot(grid, lab, "k:", lw=1, label=label)
    ax.set_xlabel("σ3 (MPa)")
    ax.set_ylabel("σ1 at peak (MPa)")
    ax.set_title("failure envelope")
    ax.legend(fontsize=8)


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
        envelope, envelope_fit = envelope_of(opts, o)
        o["ENVELOPE_TARGET"] = envelope
        if o["TS_TEST"] == "brazilian":
            coefficients = brazilian_coefficients(coefficients, opts.get("BTS_FIT", BTS_FIT))
        stem = target.name if o["MODULUS"] == "initial" else f"{target.name}_{o['MODULUS']}"
        table_test = (rock_table().get(opts.get("ROCK", ""), {}).get("ts_test") or "").strip() or "direct"
        if o["TS_TEST"] != table_test:
            stem += f"_{o['TS_TEST']}"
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
        warm = None
        if envelope is not None:       # start from the four-property calibration of this target, if made
            start_from = four_property_start(
                [previous, os.path.join(REPO, "results", "calibration", f"{stem}_four_properties.json")], target, o)
            if start_from is not None:
                warm = records.read(start_from)
                print(f"{target.name}: starting from the four-property calibration {os.path.relpath(start_from, REPO)} "
                      "(no elastic probes)", flush=True)
        if o["PLAN"]:
            folder = os.path.join(REPO, "results", "calibration")
            print("\n".join(plan_lines(target.name, plan(target, coefficients, o, envelope, envelope_fit, warm,
                                                          full_iterations_so_far(folder)))))
            return 0
        result = calibrate(target, coefficients, phi_b=o["PHI_B"], wd=o["WD"], seeds=tuple(range(1, o["SEEDS"] + 1)),
                           max_iter=o["MAX_ITER"], elastic_iter=o["ELASTIC_ITER"], jobs=o["JOBS"], modulus=o["MODULUS"],
                           slurm=o["SLURM"], envelope=envelope, envelope_fit=envelope_fit, ts_test=o["TS_TEST"],
                           finish_by=o["FINISH_BY"], echo=lambda s: print(s, flush=True), warm=warm)
    except cal.CalibrationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except DeadlineReached as stop:
        print(f"{target.name}: stopped for the deadline ({stop}); its finished runs are kept, and the same "
              "command resumes from them", flush=True)
        return command_line.stopped_for_deadline()
    if already_done(previous, target, o) and replayed(records.read(previous), result):
        result["wall_time_s"] = records.read(previous)["wall_time_s"]
    result["source"] = source
    result["model_version"] = records.MODEL_VERSION
    result["loading_defaults"] = records.loading_defaults(records.loading_tests(result))
    result["coefficients"] = os.path.relpath(path, REPO)
    result["coefficients_sha256"] = o["coefficients_sha256"]
    result["coefficients_campaign"] = coefficients.get("campaign")   # what the first guess rested on
    if o["TS_TEST"] == "brazilian":
        result["bts_fit_sha256"] = coefficients.get("bts_fit_sha256")   # None: Eq 19 stood in for it
    folder = os.path.join(REPO, "results", "calibration")
    os.makedirs(folder, exist_ok=True)
    out = previous
    # whether the figure there already draws an envelope (else it is the four-property calibration's)
    drawn_envelope = os.path.exists(out) and "envelope" in records.read(out)
    keep_older_model(out, folder, stem)
    if envelope is not None:
        keep_four_property(out, folder, stem)
        result["envelope"]["fit"] = os.path.relpath(opts.get("ENVELOPE_FIT", ENVELOPE_FITS[envelope.kind]), REPO)
        result["envelope"]["fit_sha256"] = o["envelope_fit_sha256"]
    tmp = out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(result, f, indent=1)
    os.replace(tmp, out)
    plot_curves(result, os.path.join(folder, f"{stem}_curves.png"), drawn_envelope)
    print(f"\n{target.name}: {'converged' if result['converged'] else 'NOT converged: ' + ', '.join(result['not_reached'])} "
          f"after {result['full_iterations']} full iteration(s), {result['simulations']} simulations "
          f"({result['simulations_by_kind']['elastic']} elastic probes), {result['wall_time_s']:.0f} s "
          f"({result['simulation_time_s']:.0f} s of simulation, summed over the runs)")
    print(f"{'property':10s} {'target':>9s} {'achieved':>18s} {'error %':>8s}")
    for k in PROPS + ((envelope.kind,) if envelope is not None else ()):
        a = result["achieved"][k]
        err = result["errors_pct"][k] if k in result["errors_pct"] else result["envelope"]["error"]
        print(f"{k:10s} {result['target'][k]:9.4g} {a['mean']:10.4g} ± {a['sd']:<6.2g} {err:8.2f}")
    print("micro-parameters: " + ", ".join(f"{k}={v:.4g}" for k, v in result["micro_parameters"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
