"""Calibrate every rock of ``campaigns/rocks.csv`` (``make validate``'s first step), keeping the
results already there (REUSE=1).

    /usr/bin/python3 -m analysis.calibration.calibrate_all [JOBS=2] [EXECUTOR=local|slurm] [SLURM options]

Locally, the rocks run JOBS at a time, each calibration with one worker (the last one with JOBS),
instead of one rock at a time with JOBS workers; they start longest UCS test first, and with
FINISH_BY a rock whose UCS tests are too long for one worker to run two before it runs alone with
JOBS workers first (``plan``). A calibration's iteration is three UCS tests and three shorter tensile tests
(its elastic stage, three probes), which two workers finish in the time of two UCS tests (two
probes) while one of them idles for part of it: about 13 % (25 %) of the machine. Two rocks side by
side keep both cores busy. Each calibration's output goes to ``cache/logs/validate/<rock>.log``,
and its summary line is echoed when it ends. With EXECUTOR=slurm the rocks go one after
the other, each submitting its iterations as job arrays (the cluster does the packing).

FINISH_BY=HH:MM (or epoch seconds; local only): no calibration starts a run that would not end
before it (calibrate_rock's FINISH_BY), no rock starts after it, and the command ends with status 3
once the runs in flight have ended, naming the rocks left; the same command resumes them.
"""
from __future__ import annotations

import csv
import os
import subprocess
import sys
import time

from analysis import command_line
from analysis.calibration import calibrate_rock
from analysis.calibration.calibrate_rock import DEADLINE_EXIT
from analysis.campaign import campaign_runner, records

REPO = records.REPO
ROCKS_CSV = os.path.join(REPO, "campaigns", "rocks.csv")
PASSED = ("EXECUTOR", "PARTITION", "ACCOUNT", "TIME", "CPUS_PER_TASK", "SBATCH_ARGS")


class CalibrateAllError(ValueError):
    """Bad input (refused before any simulation)."""


def rock_rows(path: str = ROCKS_CSV) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def rock_names(path: str = ROCKS_CSV) -> list[str]:
    return [row["name"] for row in rock_rows(path)]


def command(rock: str, workers: int, opts: dict) -> list[str]:
    passed = [f"{k}={opts[k]}" for k in PASSED + ("FINISH_BY",) if opts.get(k)]
    return [sys.executable, "-m", "analysis.calibration.calibrate_rock", f"ROCK={rock}", f"JOBS={workers}",
            "REUSE=1"] + passed


def ucs_seconds(rock: dict, per_cost: float) -> float:
    """A rock's UCS test's estimated seconds: its cost weight (w/d, and the micro-parameters of its
    last calibration, of any model version, where there is one) times the seconds per unit of cost."""
    path = os.path.join(REPO, "results", "calibration", f"{rock['name']}.json")
    micro = records.read(path).get("micro_parameters", {}) if os.path.exists(path) else {}
    row = {"!SCRIPT": calibrate_rock.SCENES["ucs"][0], "WD": rock.get("WD") or 45, **micro}
    return campaign_runner.cost_weight(row) * per_cost


def plan(seconds: dict, seconds_left: float | None) -> tuple[list[str], set]:
    """The rocks in the order they start (their UCS tests longest first, so that the longest runs
    take the start of a session, as the campaign runner's pools do) and those that run alone with
    every worker: where a stop is set and one worker could not run two of the rock's UCS tests one
    after the other before it (at the runner's margin). Side by side on one worker each, such a rock
    would run one UCS test a session; alone, its JOBS first ones start together (Hawkesbury's, at w/d
    67.5, take about 90 min), and the other rocks take the cores once it has stopped or ended."""
    order = sorted(seconds, key=lambda r: -seconds[r])          # stable: table order among equals
    if seconds_left is None:
        return order, set()
    return order, {r for r in order if 2 * campaign_runner.DEADLINE_MARGIN * seconds[r] > seconds_left}


def run_all(rocks: list[str], jobs: int, make_command, log_dir: str, echo=print, poll_s: float = 2.0,
            finish_by: float | None = None, alone=frozenset()) -> tuple[list[str], list[str]]:
    """Run ``make_command(rock, workers)`` for every rock, ``jobs`` at a time (in the order given)
    with one worker each, except the last rock, which takes all ``jobs`` workers (with five rocks it
    would otherwise run alone on one core), and the rocks in ``alone``, which start once nothing
    else runs, take every worker, and hold back the others until they end; each rock's output in
    ``log_dir/<rock>.log``. The rocks whose calibration failed, and those stopped for ``finish_by``
    (epoch seconds; none starts after it)."""
    os.makedirs(log_dir, exist_ok=True)
    pending, running, failed, stopped = list(rocks), {}, [], []
    while pending or running:
        if pending and finish_by is not None and time.time() >= finish_by:
            stopped += pending
            pending = []
        while pending and len(running) < jobs and not (set(running) & set(alone)) \
                and not (pending[0] in alone and running):
            rock = pending.pop(0)
            workers = jobs if rock in alone or not pending else 1
            log = os.path.join(log_dir, f"{rock}.log")
            handle = open(log, "w")
            # a rock's own stop is told by its exit status here, not by the mark of the whole command
            env = {k: v for k, v in os.environ.items() if k != command_line.DEADLINE_MARK}
            running[rock] = (subprocess.Popen(make_command(rock, workers), cwd=REPO, stdout=handle, env=env,
                                              stderr=subprocess.STDOUT), handle, log)
            echo(f"{rock}: calibrating (log {os.path.relpath(log, REPO)})")
        time.sleep(poll_s)
        for rock, (proc, handle, log) in list(running.items()):
            if proc.poll() is None:
                continue
            handle.close()
            del running[rock]
            with open(log) as f:
                lines = [line.rstrip() for line in f if line.strip()]
            # the calibration's own summary ("granite: converged after ...", "already calibrated", an error)
            said = [line for line in lines if line.startswith((f"{rock}:", "error:"))]
            last = said[-1] if said else (lines[-1] if lines else "(no output)")
            if proc.returncode == DEADLINE_EXIT:
                stopped.append(rock)
                echo(f"{rock}: {last}")
            elif proc.returncode != 0:
                failed.append(rock)
                echo(f"{rock}: FAILED (exit {proc.returncode}): {last}; log {log}")
            else:
                echo(f"{rock}: {last}")
    return failed, stopped


def main(argv=None) -> int:
    try:
        opts = command_line.key_values(sys.argv[1:] if argv is None else argv, CalibrateAllError)
        jobs = command_line.integer(opts, "JOBS", 2, 1, CalibrateAllError)
        unknown = sorted(set(opts) - set(PASSED) - {"JOBS", "FINISH_BY"})
        if unknown:
            raise CalibrateAllError(f"unknown option {unknown[0]}: allowed JOBS, FINISH_BY, {', '.join(PASSED)}")
        try:
            finish_by = campaign_runner.parse_finish_by(opts.get("FINISH_BY", ""))
        except campaign_runner.CampaignError as err:
            raise CalibrateAllError(str(err)) from None
        if finish_by is not None and opts.get("EXECUTOR", "local") == "slurm":
            raise CalibrateAllError("FINISH_BY: for the local executor only (a cluster's jobs outlive this machine)")
        if finish_by is not None:    # one instant for every rock (a clock time read later would be tomorrow's)
            opts["FINISH_BY"] = f"{finish_by:.0f}"
    except CalibrateAllError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rows = rock_rows()
    # on SLURM one rock at a time: its iterations are job arrays, and the cluster packs them
    side_by_side = 1 if opts.get("EXECUTOR", "local") == "slurm" else jobs
    alone = set()
    rocks = [row["name"] for row in rows]
    if side_by_side > 1:
        per_cost = calibrate_rock.seconds_per_cost(os.path.join(REPO, "results", "calibration", "verification"), kind="ucs")
        rocks, alone = plan({row["name"]: ucs_seconds(row, per_cost) for row in rows},
                            None if finish_by is None else finish_by - time.time())
        print(f"order: {', '.join(rocks)}" + (f"; alone with {jobs} workers: {', '.join(r for r in rocks if r in alone)}"
                                               if alone else ""), flush=True)
    failed, stopped = run_all(rocks, side_by_side,
                              lambda rock, workers: command(rock, jobs if side_by_side == 1 else workers, opts),
                              os.path.join(REPO, "cache", "logs", "validate"), echo=lambda s: print(s, flush=True),
                              finish_by=finish_by, alone=alone)
    if failed:
        print(f"error: calibration failed for {', '.join(failed)}", file=sys.stderr)
        return 1
    if stopped:
        print(f"stopped for FINISH_BY: {', '.join(stopped)} not finished; the same command resumes them", file=sys.stderr)
        return command_line.stopped_for_deadline()
    return 0


if __name__ == "__main__":
    sys.exit(main())
