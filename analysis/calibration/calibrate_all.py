"""``make validate``'s first step: calibrate every rock of ``campaigns/rocks.csv``.

    /usr/bin/python3 -m analysis.calibration.calibrate_all [ROCKS=granite,sandstone] [JOBS=2] [PLAN=1] [EXECUTOR=local|slurm] [SLURM options]

ROCKS: the rocks of the table to calibrate (default every one), the others' results kept as they are.

Locally, every rock's calibration starts at once, each with JOBS workers, and their lab tests share
JOBS cores (``analysis.campaign.core_slots``): a free core goes to the first rock in the order that
has a run waiting, the rocks ordered longest UCS test first (so that the longest runs take the
start of a session, as the campaign runner's pools do; each rock's place in line holds from before
any rock starts, and between its runs, not only while a run of it waits). A calibration's iteration
is three UCS tests and three shorter tensile tests (its elastic stage, three probes); on a fixed
share of the cores one of them would idle while the rock's last UCS test runs, but here the next
rock's runs take it. Inside ``make study`` the cores are the study's (shared with the campaigns'
lane, which comes after every rock).
Each calibration's output is appended to ``cache/logs/validate/<rock>.log`` (a line naming the call
first), and its summary line is echoed when it ends. With EXECUTOR=slurm the rocks go one after the other, each submitting its iterations
as job arrays (the cluster does the packing).

PLAN=1: every rock's plan (``make calibrate ROCK=<rock> PLAN=1``), one after the other; nothing runs,
nothing is written.

FINISH_BY=HH:MM (or epoch seconds; local only): no calibration starts a run that would not end
before it (calibrate_rock's FINISH_BY, checked when the run gets its core), and the command ends
with status 3 once the runs in flight have ended, naming the rocks left; the same command resumes them.
"""
from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
import time

from analysis import command_line
from analysis.calibration import calibrate_rock
from analysis.calibration.calibrate_rock import DEADLINE_EXIT
from analysis.campaign import campaign_runner, core_slots, records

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


def chosen_rocks(text: str, known: list[str]) -> list[str]:
    """The rocks ROCKS= names (comma-separated; empty: every rock of the table), each checked."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    for name in names:
        if name not in known:
            raise CalibrateAllError(f"ROCKS: {name!r} is not in campaigns/rocks.csv (its rocks: {', '.join(known)})")
    return names or list(known)


def plan_command(rock: str, workers: int, opts: dict) -> list[str]:
    """A rock's plan (nothing runs): its calibration's command with PLAN=1."""
    return command(rock, workers, {k: v for k, v in opts.items() if k != "FINISH_BY"}) + ["PLAN=1"]


def ucs_cost(rock: dict) -> float:
    """A rock's UCS test's cost weight: its w/d, and the micro-parameters of its last calibration (of
    any model version) where there is one."""
    path = os.path.join(REPO, "results", "calibration", f"{rock['name']}.json")
    micro = records.read(path).get("micro_parameters", {}) if os.path.exists(path) else {}
    row = {"!SCRIPT": calibrate_rock.SCENES["ucs"][0], "WD": rock.get("WD") or 45, **micro}
    return campaign_runner.cost_weight(row)


def order(costs: dict) -> list[str]:
    """The rocks in the order the cores go to them: their UCS tests longest first (stable: table
    order among equals), so that Hawkesbury's 90 min tests at w/d 67.5 start at the start of a session."""
    return sorted(costs, key=lambda r: -costs[r])


def run_all(rocks: list[str], jobs: int, make_command, log_dir: str, echo=print, poll_s: float = 2.0,
            finish_by: float | None = None, cores_dir: str | None = None,
            first_rank: int = 0) -> tuple[list[str], list[str]]:
    """Run ``make_command(rock, jobs)`` for every rock, each rock's output in ``log_dir/<rock>.log``.
    With ``cores_dir`` (local), all of them at once, their runs sharing ``jobs`` cores there in the
    order given (core_slots, ``first_rank`` plus the rock's place as its rank); without it (SLURM), one
    after the other.
    The rocks whose calibration failed, and those stopped for ``finish_by`` (epoch seconds; none
    starts after it)."""
    os.makedirs(log_dir, exist_ok=True)
    at_once = len(rocks) if cores_dir else 1
    pending, running, failed, stopped = list(rocks), {}, [], []
    if cores_dir:      # every rock's place in line, before any of them can ask for a core
        core_slots.expect(cores_dir, range(first_rank, first_rank + len(rocks)))
    while pending or running:
        if pending and finish_by is not None and time.time() >= finish_by:
            stopped += pending
            pending = []
            for rock in stopped if cores_dir else ():
                core_slots.arrived(cores_dir, first_rank + rocks.index(rock))
        while pending and len(running) < at_once:
            rock = pending.pop(0)
            log = os.path.join(log_dir, f"{rock}.log")
            # appended (a resumed calibration's log keeps the calls before it), this call's part read back
            cmd = make_command(rock, jobs)
            handle = open(log, "a")
            handle.write(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} {rock}: {' '.join(cmd[1:])}\n")
            handle.flush()
            start = handle.tell()
            # a rock's own stop is told by its exit status here, not by the mark of the whole command
            env = {k: v for k, v in os.environ.items() if k != command_line.DEADLINE_MARK}
            if cores_dir:
                env.update(core_slots.environment(jobs, cores_dir, first_rank + rocks.index(rock)))
            running[rock] = (subprocess.Popen(cmd, cwd=REPO, stdout=handle, env=env,
                                              stderr=subprocess.STDOUT), handle, log, start)
            echo(f"{rock}: calibrating (log {os.path.relpath(log, REPO)})")
        time.sleep(poll_s)
        for rock, (proc, handle, log, start) in list(running.items()):
            if proc.poll() is None:
                continue
            handle.close()
            del running[rock]
            if cores_dir:      # it ended without asking for a core: the rocks after it need not wait
                core_slots.arrived(cores_dir, first_rank + rocks.index(rock))
            with open(log, errors="replace") as f:
                f.seek(start)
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
        unknown = sorted(set(opts) - set(PASSED) - {"JOBS", "FINISH_BY", "PLAN", "ROCKS"})
        if unknown:
            raise CalibrateAllError(f"unknown option {unknown[0]}: allowed ROCKS, JOBS, FINISH_BY, PLAN, {', '.join(PASSED)}")
        chosen = chosen_rocks(opts.get("ROCKS", ""), rock_names())
        plan_only = command_line.flag(opts, "PLAN", CalibrateAllError)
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
    rows = [row for row in rock_rows() if row["name"] in chosen]
    rocks = [row["name"] for row in rows]
    if plan_only:      # each rock's own plan, in the table's order; no cores, no logs
        status = 0
        for rock in rocks:
            done = subprocess.run(plan_command(rock, jobs, opts), cwd=REPO, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
            print(done.stdout.rstrip(), flush=True)
            status = status or done.returncode
        print(f"(locally the rocks calibrate at once and share the {jobs} cores: their core-hours add up)")
        return status
    local = opts.get("EXECUTOR", "local") != "slurm"     # on SLURM the cluster packs the job arrays
    cores_dir, given, base = None, None, 0
    if local:
        rocks = order({row["name"]: ucs_cost(row) for row in rows})
        # `make study` gives the cores it shares with the campaigns beside (this command's rocks before them)
        given = core_slots.shared()
        if given:
            jobs, cores_dir, base = given
        else:
            cores_dir = core_slots.new_folder(os.path.join(REPO, "cache", "core_slots"))
        print(f"order: {', '.join(rocks)}; all at once, sharing {jobs} cores in this order", flush=True)
    try:
        failed, stopped = run_all(rocks, jobs, lambda rock, workers: command(rock, workers, opts),
                                  os.path.join(REPO, "cache", "logs", "validate"), echo=lambda s: print(s, flush=True),
                                  finish_by=finish_by, cores_dir=cores_dir, first_rank=base)
    finally:
        if cores_dir and not given:
            shutil.rmtree(cores_dir, ignore_errors=True)
    if failed:
        print(f"error: calibration failed for {', '.join(failed)}", file=sys.stderr)
        return 1
    if stopped:
        print(f"stopped for FINISH_BY: {', '.join(stopped)} not finished; the same command resumes them", file=sys.stderr)
        return command_line.stopped_for_deadline()
    return 0


if __name__ == "__main__":
    sys.exit(main())
