"""Campaign runner: a yade-batch parameter table in, one result record per job out, resumable.

A campaign is a table under ``campaigns/`` in yade-batch's format: a header line, then one job a
line, with the columns
  description  the job's name (unique; names its log),
  !SCRIPT      the scene (yade_scripts/uniaxial_compression.py or yade_scripts/direct_tension.py),
  OUT          the record the job writes (results/<campaign>/records/<description>.json),
and any inputs of ``analysis.model.parameters`` (missing ones take their defaults).

``run(table)`` checks the whole table before anything starts (unknown column, bad value, duplicate
name: refused, nothing written), skips every job whose record exists (records are written
atomically, so a killed campaign resumes with no finished record lost and none doubled), runs the
rest with ``yade-batch`` (one job per core), shows jobs done / total and the time left, lists the
failed jobs with their logs, and collects all records into ``results/<campaign>/runs.csv``.

With ``executor="slurm"`` the jobs run on a SLURM cluster instead, as one job array
(``analysis.campaign.executors.slurm``: resumable the same way, and a runner started again follows the
array it had submitted instead of submitting it twice).

Command line:  /usr/bin/python3 -m analysis.campaign.campaign_runner campaigns/<name>.table... [-j N]
                   [--executor local|slurm] [--partition P] [--account A] [--time HH:MM:SS]
                   [--cpus-per-task N] [--sbatch-args "..."] [--finish-by HH:MM]
               /usr/bin/python3 -m analysis.campaign.campaign_runner --estimate campaigns/*.table [-j N]

``--finish-by`` (``make … FINISH_BY=21:15``) says when the machine will stop, e.g. the end of a
session: jobs in flight then are lost, so the jobs are ordered to fill the last hour with ones that
end before it (``deadline_order``).

Several tables (``campaign_runner campaigns/a.table campaigns/b.table``, ``make campaigns
TABLES="a b"``) run as one pool (``run_pool``): b's jobs start as soon as a core is free of a's,
instead of that core idling while a's last job runs, and near a stop a short job of b fills the time
no job of a fits in. ``--fill campaigns/c.table`` (``FILL="c"``) adds a campaign that only fills:
its jobs run near the stop when none of the others' fits, or while the others' last jobs run, and
the pool ends with the others.

A job whose yade process is still alive on this machine (left running by an earlier runner, e.g. a
run longer than a session carried over its stop) is neither started again nor has its files
cleared, and it holds one of the ``-j`` cores until it ends (``running_jobs``); its record is
collected into runs.csv by the next runner or ``make`` target that collects.

A job whose parameter set another test of its campaign has already finished (the DTT of a
regression set whose UCS test is done) goes before the others (``completes_a_set``): the analyses
need both tests of a set, so a campaign spread over many sessions has complete sets as early as it
can (the regression's fit takes them from 12 on) instead of all its UCS tests first.

A job whose run another campaign has already made (the same scene and inputs at the current model
version: the sensitivity's base DTT is a seed of the BTS/TS study's) is copied from that record,
with ``copied_from``, instead of run again (``analysis.campaign.record_reuse``); in a pool, a job
waits for an identical one that is running rather than run beside it.

A pool stopped with jobs in flight (SIGTERM, Ctrl-C: the end of a session) notes each job's time so
far in ``results/<campaign>/interrupted.csv`` beside runs.csv, committed with the records. The next
pool, on any machine, estimates that job at no less than INTERRUPTED_MARGIN times its longest
interrupted attempt, so a job found longer than its cost weight says is no longer started near a stop
only to be lost again (``interrupted_seconds``).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time

from analysis import command_line
from analysis.model import parameters
from analysis.campaign import core_slots, record_reuse, records
from analysis.campaign.executors import slurm as slurm_executor

REPO = records.REPO
SCENES = ("yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py",
          "yade_scripts/confined_compression.py", "yade_scripts/brazilian.py",
          "yade_scripts/carving_statistics.py")
# the parameter contract each scene reads (the carving statistics take the UCS specimen's inputs)
TEST_OF_SCENE = dict(zip(SCENES, ("ucs", "dtt", "biaxial", "brazilian", "ucs")))
SPECIAL = ("description", "!SCRIPT", "OUT")


class CampaignError(ValueError):
    """The campaign table is malformed; nothing was run."""


def test_of(script: str) -> str:
    """The parameter-contract test ('ucs', 'dtt' or 'biaxial') a scene runs."""
    for scene, test in TEST_OF_SCENE.items():
        if script.endswith(os.path.basename(scene)):
            return test
    raise CampaignError(f"!SCRIPT {script} is none of {', '.join(SCENES)}")


def campaign_name(table_path: str) -> str:
    return os.path.splitext(os.path.basename(table_path))[0]


def read_table(path: str) -> list[dict]:
    """Rows as dicts of strings, each with its line number in the file (yade-batch's --lines)."""
    with open(path) as f:
        return parse_table(f.read(), path)


def parse_table(text: str, path: str = "table") -> list[dict]:
    """The rows of a table's text (as ``read_table``; for a table read from git history)."""
    rows, header = [], None
    for number, line in enumerate(text.splitlines(), start=1):
        cells = line.split("#", 1)[0].split()
        if not cells:
            continue
        if header is None:
            header = cells
            continue
        if len(cells) != len(header):
            raise CampaignError(f"{path}:{number}: {len(cells)} values for {len(header)} columns")
        rows.append(dict(zip(header, cells), _line=number))
    if header is None:
        raise CampaignError(f"{path}: empty table")
    return rows


def check(rows: list[dict], path: str = "table"):
    """Refuse a table with a missing or unknown column, a bad value or a duplicate job."""
    if not rows:
        raise CampaignError(f"{path}: no jobs")
    columns = [k for k in rows[0] if k != "_line"]
    missing = [c for c in SPECIAL if c not in columns]
    if missing:
        raise CampaignError(f"{path}: missing column(s) {', '.join(missing)} (needed: {', '.join(SPECIAL)})")
    unknown = [c for c in columns if c not in SPECIAL and c not in parameters.SPECS]
    if unknown:
        raise CampaignError(f"{path}: unknown column(s) {', '.join(unknown)}; "
                            f"known inputs: {', '.join(parameters.ALL)}")
    names = set()
    for row in rows:
        where = f"{path}:{row['_line']}"
        if row["description"] in names:
            raise CampaignError(f"{where}: duplicate description {row['description']}")
        names.add(row["description"])
        if row["!SCRIPT"] not in SCENES:
            raise CampaignError(f"{where}: !SCRIPT must be one of {', '.join(SCENES)}")
        try:
            parameters.validate({c: row[c] for c in columns if c not in SPECIAL}, test_of(row["!SCRIPT"]))
        except parameters.ParameterError as err:
            raise CampaignError(f"{where}: {err}") from None


def record_file(row: dict) -> str:
    out = row["OUT"].strip("'\"")
    return out if os.path.isabs(out) else os.path.join(REPO, out)


def finished(row: dict) -> bool:
    """A job is done when its record exists, comes from the current model version and ran the
    row's inputs; a record of an older model version, or of other inputs (a table remade for a
    recalibrated rock, or a loading default changed), is stale and its job runs again (the new record replaces it)."""
    path = record_file(row)
    if not os.path.exists(path):
        return False
    rec = records.read(path)
    return records.model_version(rec) == records.MODEL_VERSION and not stale_inputs(row, rec)


def stale_inputs(row: dict, rec: dict) -> list:
    """The inputs the row runs with now (its own, over its test's current defaults) that its record
    ran with other values (the inputs a record keeps): ``records.stale_inputs``."""
    return records.stale_inputs(rec, {k: v for k, v in row.items()
                                      if k not in ("!SCRIPT", "OUT", "description", "_line")})


def _log_dir(table_path: str) -> str:
    return os.path.join(REPO, "cache", "logs", campaign_name(table_path))


EXECUTORS = ("local", "slurm")


def slurm_folder(table_path: str) -> str:
    return os.path.join(REPO, "cache", "slurm", campaign_name(table_path))


def as_task(row: dict) -> slurm_executor.Task:
    inputs = {k: v for k, v in row.items() if k not in SPECIAL and not k.startswith("_")}
    return slurm_executor.Task(row["description"], row["!SCRIPT"], inputs, record_file(row))


def run(table_path: str, jobs: int = 2, collect_to: str | None = None, echo=print, executor: str = "local",
        slurm: slurm_executor.SlurmOptions | None = None, finish_by: float | None = None) -> dict:
    """Run the table's unfinished jobs; ``finish_by`` (epoch seconds, local executor only) is when the
    machine will stop: see ``deadline_order``."""
    if executor not in EXECUTORS:
        raise CampaignError(f"EXECUTOR={executor}: must be one of {', '.join(EXECUTORS)}")
    if executor == "slurm":
        slurm = slurm or slurm_executor.SlurmOptions()
        campaign = _prepare(table_path, collect_to, echo, check_first=lambda: _check_slurm(slurm))
    else:
        campaign = _prepare(table_path, collect_to, echo)
    rows, todo = campaign["rows"], campaign["todo"]
    if todo and executor == "slurm":
        by_name = {r["description"]: r for r in rows}
        campaign["logs"] = os.path.join(slurm_folder(table_path), "logs")
        slurm_executor.run([as_task(r) for r in rows], slurm_folder(table_path), campaign_name(table_path), slurm,
                           finished=lambda t: finished(by_name[t.name]), echo=echo,
                           on_done=lambda: collect(rows, campaign["runs_csv"]),
                           weight=lambda t: cost_weight(by_name[t.name]))
    elif todo and finish_by is None and core_slots.shared() is None:
        # runs.csv is refreshed after every finished job: a campaign stopped at any point leaves a
        # table that matches its records
        free = max(1, jobs - len(campaign["carried"]))       # jobs still running from before hold cores
        _run_batch(table_path, run_order(todo), free, campaign["logs"], len(rows), campaign["skipped"], echo,
                   on_done=lambda: collect(rows, campaign["runs_csv"]))
    elif todo:
        _run_pool([campaign], jobs, echo, finish_by)
    return _summary(campaign, echo)


def run_pool(table_paths: list, jobs: int = 2, echo=print, finish_by: float | None = None,
             collect_to: list | None = None, fill_paths: list | None = None) -> list:
    """Several campaigns on one pool of ``jobs`` cores (local executor), so that no core idles while
    a campaign's last job runs: a core that frees takes the next job of the first campaign in the
    list that still has one (longest first), and, with a stop in sight (``finish_by``), the longest
    job of the first campaign that has one ending before it (``next_pooled``). Every table is
    checked before anything runs; each campaign keeps its own records, logs and runs.csv
    (``collect_to``: one path per table, default results/<campaign>/runs.csv). The campaigns of
    ``fill_paths`` only fill: their jobs run when none of the others' ends before the stop, or while
    the others' last jobs run (next_pooled); the pool ends with the others."""
    fill_paths = list(fill_paths or [])
    everything = list(table_paths) + fill_paths
    collect_to = collect_to or [None] * len(everything)
    campaigns = [_prepare(t, csv_path, echo) for t, csv_path in zip(_checked_all(everything), collect_to)]
    if any(c["todo"] for c in campaigns[:len(table_paths)]):
        _run_pool(campaigns, jobs, echo, finish_by, fills=len(fill_paths))
    return [_summary(c, echo) for c in campaigns]


def _checked_all(table_paths: list) -> list:
    if len(set(map(os.path.abspath, table_paths))) != len(table_paths):
        raise CampaignError("a campaign table is given twice")
    for t in table_paths:             # every table refused before any campaign's job runs
        check(read_table(t), t)
    return table_paths


def _check_slurm(slurm):
    try:
        slurm_executor.check(slurm)
    except slurm_executor.SlurmError as err:
        raise CampaignError(str(err)) from None


def running_jobs(table_path: str, proc: str = "/proc") -> dict:
    """The table's jobs whose yade process is alive on this machine, {table line: pid}: a job left
    running by an earlier pool (a run longer than a session, carried over its stop) or by another
    runner on the same table.  yade-batch gives each job's process YADE_BATCH=<table>:<line>."""
    wanted = f"YADE_BATCH={os.path.abspath(table_path)}:".encode()
    alive = {}
    for pid in (p for p in os.listdir(proc) if p.isdigit()):
        try:
            with open(os.path.join(proc, pid, "environ"), "rb") as f:
                env = f.read().split(b"\0")
        except OSError:              # ended meanwhile, or not ours to read
            continue
        for var in env:
            if var.startswith(wanted) and var[len(wanted):].isdigit():
                alive[int(var[len(wanted):])] = int(pid)
    return alive


def _alive(pid: int, proc: str = "/proc") -> bool:
    """Whether the process runs (a zombie, ended but not yet reaped, does not)."""
    try:
        with open(os.path.join(proc, str(pid), "stat")) as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _prepare(table_path: str, collect_to: str | None, echo, check_first=lambda: None) -> dict:
    """Check a campaign's table, clear what a killed job left and the records of an older model
    version among its jobs to run; returns the campaign's rows, jobs to run, log folder and runs.csv."""
    rows = read_table(table_path)
    check(rows, table_path)
    check_first()
    # a job still running is neither started again nor has its files cleared; it holds a core
    running = running_jobs(table_path)
    carried = {r["_line"]: running[r["_line"]] for r in rows if r["_line"] in running and not finished(r)}
    todo = [r for r in rows if not finished(r) and r["_line"] not in carried]
    stale = sum(1 for r in todo if os.path.exists(record_file(r)))
    for r in todo:   # leftovers of a job killed while writing
        for leftover in (record_file(r) + ".tmp", records.curve_path(record_file(r)) + ".tmp"):
            if os.path.exists(leftover):
                os.remove(leftover)
        # a stale record (an older model version, or other inputs) goes before its job runs again, so
        # that the campaign's folder and runs.csv never mix them (the old one stays in git history)
        if os.path.exists(record_file(r)):
            stem = record_file(r)[:-len(".json")]
            for old in (record_file(r), records.curve_path(record_file(r)), stem + "_failure.png"):
                if os.path.exists(old):
                    os.remove(old)
    # a job another campaign has already run (same scene, inputs and model version) is copied
    folders = sorted({os.path.dirname(record_file(r)) for r in rows})
    copied = record_reuse.copy_identical(todo, record_file, record_reuse.candidates(folders), echo)
    todo = [r for r in todo if r not in copied]
    runs_csv = collect_to or default_runs_csv(table_path)
    if stale or copied:
        collect(rows, runs_csv)
    skipped = len(rows) - len(todo) - len(carried)
    echo(f"campaign {campaign_name(table_path)}: {len(rows)} jobs, {skipped} already done"
         + (f" ({len(copied)} copied from the same runs of other campaigns)" if copied else "")
         + f", {len(todo)} to run"
         + (f" ({stale} of them replace stale records: an older model version or other inputs)" if stale else "")
         + (f"; {len(carried)} still running from before (" + ", ".join(
             f"{r['description']}, pid {carried[r['_line']]}" for r in rows if r["_line"] in carried)
            + "), not started again" if carried else ""))
    logs = _log_dir(table_path)
    os.makedirs(logs, exist_ok=True)
    return {"table": table_path, "rows": rows, "todo": todo, "skipped": skipped, "logs": logs, "runs_csv": runs_csv,
            "carried": sorted(carried.values()), "carried_rows": {pid: line for line, pid in carried.items()},
            "interrupted": interrupted_seconds(interrupted_csv(runs_csv)), "borrowed": borrowed_rates([table_path])}


def _summary(campaign: dict, echo) -> dict:
    rows, todo, skipped = campaign["rows"], campaign["todo"], campaign["skipped"]
    started = campaign.get("started", todo)      # a filling campaign starts only some of its jobs
    failed = [r for r in started if not finished(r)]
    for r in failed:
        echo(f"FAILED {r['description']}: log {os.path.join(campaign['logs'], r['description'] + '.log')}")
    ran = len(started) - len(failed)
    table_csv = collect(rows, campaign["runs_csv"])
    left = len(todo) - len(started)
    echo(f"summary: {ran} ran, {skipped} skipped, {len(failed)} failed" + (f", {left} left to run" if left else "")
         + f"; table {table_csv}")
    return {"ran": ran, "skipped": skipped, "failed": [r["description"] for r in failed], "runs_csv": table_csv,
            "left": left}


def _run_batch(table_path, todo, jobs, logs, total, skipped, echo, on_done=lambda: None):
    # yade-batch runs the lines in the order given
    lines = ",".join(str(r["_line"]) for r in todo)
    cmd = ["yade-batch", "-j", str(jobs), "--job-threads", "1", "--log", os.path.join(logs, "@.log"),
           "--lines", lines, os.path.abspath(table_path)]
    start = time.time()
    done, remaining = [], {r["description"]: r for r in todo}
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for line in proc.stdout:
        name = finished_job(line, remaining)
        if name is not None:
            done.append(remaining.pop(name))
            left = time_left(time.time() - start, done, list(remaining.values()))
            echo(f"progress: {skipped + len(done)}/{total} jobs done, about {_duration(left)} left")
            on_done()
    proc.wait()


def next_job(pending: list, seconds_left: float, estimate, margin: float | None = None,
             completes=lambda row: False) -> dict:
    """The job a core that frees now takes: the longest that would end before the stop even at
    ``margin`` (DEADLINE_MARGIN) times its estimate, else the longest (deadline_order's choice,
    made with what is known now); jobs that complete a set (``completes``) first."""
    margin = DEADLINE_MARGIN if margin is None else margin
    by_cost = longest_first(pending, estimate, completes)
    return next((r for r in by_cost if margin * estimate(r) <= seconds_left), by_cost[0])


def next_pooled(pendings: list, seconds_left: float | None, estimates: list, margin: float | None = None,
                fills: int = 0, free_for: float | None = None, completes=lambda row: False):
    """(campaign index, job) a core that frees takes from several campaigns' pending jobs (in the
    campaigns' order), or None to leave it free for now.

    The first campaign's longest job; with a stop in sight (``seconds_left``), the longest job of the
    first campaign that has one ending before it (next_job), else the first campaign's longest (it
    runs again after the stop if it does not end). The last ``fills`` campaigns only fill: their jobs
    run when no job of the others ends before the stop, or, once the others have nothing left to
    start, when they end within ``free_for`` seconds (before the others' last running job is
    estimated to end), so that they never hold up what comes after the pool. In each campaign the
    jobs that complete a set (``completes``, see completes_a_set) come first."""
    margin = DEADLINE_MARGIN if margin is None else margin
    main = [i for i in range(len(pendings) - fills) if pendings[i]]
    fill = [i for i in range(len(pendings) - fills, len(pendings)) if pendings[i]]

    def fitting(indices, limit):
        for i in indices:
            pick = next_job(pendings[i], limit, estimates[i], margin, completes)
            if margin * estimates[i](pick) <= limit:
                return i, pick
        return None

    if main:
        longest = longest_first(pendings[main[0]], estimates[main[0]], completes)[0]
        if seconds_left is None:
            return main[0], longest
        return fitting(main, seconds_left) or fitting(fill, seconds_left) or (main[0], longest)
    limits = [x for x in (free_for, seconds_left) if x is not None]
    return fitting(fill, min(limits)) if limits and free_for is not None else None


def _drop_finished_elsewhere(campaigns: list, pendings: list, echo):
    """Take out of the pending jobs those whose record another process (a second runner, a
    hand-started yade-batch of a few lines) has finished since the pool started: they count as
    skipped, not run again."""
    for c, pending in zip(campaigns, pendings):
        for row in [r for r in pending if os.path.exists(record_file(r)) and finished(r)]:
            pending.remove(row)
            c["todo"].remove(row)
            c["skipped"] += 1
            echo(f"{row['description']}: finished meanwhile by another process, not run again")


def _copy_to_pending(campaigns: list, pendings: list, row: dict, echo):
    """Copy the record a pool's job has just written onto the pending jobs (of any campaign) it
    serves (record_reuse): they count as done before, not run."""
    if not finished(row):
        return
    donors = [(os.path.abspath(record_file(row)), records.read(record_file(row)))]
    for c, pending in zip(campaigns, pendings):
        copied = record_reuse.copy_identical(pending, record_file, donors, echo)
        for r in copied:
            pending.remove(r)
            c["todo"].remove(r)
            c["skipped"] += 1
        if copied:
            collect(c["rows"], c["runs_csv"])


def waiting_for_a_running_twin(pendings: list, running_rows: list) -> list:
    """``pendings`` without the jobs that a running job will serve (record_reuse.same_run): they
    wait for its record instead of running the same simulation on the other core."""
    return [[r for r in pending if not any(record_reuse.same_run(r, other) for other in running_rows)]
            for pending in pendings]


def _run_pool(campaigns: list, jobs: int, echo, finish_by: float | None, fills: int = 0):
    """One yade-batch call per job, ``jobs`` at a time, each core's next job chosen when it frees
    (next_pooled) from the time then left and the wall times of each campaign's records so far;
    the last ``fills`` campaigns only fill (next_pooled).
    (One yade-batch call runs its lines in a fixed order, which can neither follow jobs that run
    longer than their estimate nor take lines of another table.)"""
    n_main = len(campaigns) - fills
    if finish_by is not None:
        per_cost = scene_rates([r for c in campaigns for r in c["rows"] if finished(r)],
                               borrowed_rates([c["table"] for c in campaigns]))
        every = [r for c in campaigns[:n_main] for r in c["todo"]]
        lower = {job: s for c in campaigns[:n_main] for job, s in c.get("interrupted", {}).items()}
        _, ending = deadline_order(every, jobs, finish_by - time.time(), job_estimate(per_cost, lower),
                                   completes=completes_a_set([r for c in campaigns for r in c["rows"]]))
        echo(f"finish by {time.strftime('%H:%M', time.localtime(finish_by))}: {ending} of the {len(every)} jobs "
             f"planned to end before it (the longest that fit, then the short ones), the rest after it; "
             "the next job is chosen again whenever a core frees"
             + (f"; {sum(len(c['todo']) for c in campaigns[n_main:])} jobs can fill" if fills else ""))
    pendings = [list(c["todo"]) for c in campaigns]
    for c in campaigns:
        c["started"] = []
    done = [[] for _ in campaigns]
    running = []      # (process, campaign index, row, estimated end, start)
    carried = [pid for c in campaigns for pid in c.get("carried", [])]
    previous = _on_stop_signals(_stop_requested)
    given = core_slots.shared()     # cores shared with the calibrations of `make study` (core_slots)
    queue = core_slots.Queue(given[1], given[0], given[2]) if given else None
    try:
        _pool_loop(campaigns, jobs, echo, finish_by, n_main, pendings, done, running, carried, queue)
    except PoolStopped as stop:
        _on_stop_signals(signal.SIG_IGN)          # a second signal must not cut the noting short
        _stop_running(campaigns, running, echo, stop)
        raise
    finally:
        if queue is not None:
            queue.withdraw()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _on_stop_signals(handler) -> dict:
    """Set SIGTERM's and SIGINT's handler; returns the ones before (none outside the main thread,
    where signals cannot be caught)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}


class PoolStopped(Exception):
    """The pool was asked to stop (SIGTERM, Ctrl-C) with jobs in flight."""

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop_requested(signum, _frame):
    raise PoolStopped(signum)


def _stop_running(campaigns: list, running: list, echo, stop: PoolStopped):
    """End the pool's jobs in flight (their yade-batch call and its yade process) and note each one's
    time so far in its campaign's interrupted.csv; a job carried over from an earlier pool is noted
    with its process's age and left running (it is not this pool's)."""
    now = time.time()
    for c_index, c in enumerate(campaigns):
        attempts = []
        alive = running_jobs(c["table"])
        for proc, i, row, _, started in running:
            if i != c_index:
                continue
            proc.terminate()
            if row["_line"] in alive:
                try:
                    os.kill(alive[row["_line"]], signal.SIGTERM)
                except OSError:
                    pass
            attempts.append((row["description"], now - started))
        for pid, line in c.get("carried_rows", {}).items():
            age = process_age(pid, now)
            if age is not None:
                attempts.append((next(r["description"] for r in c["rows"] if r["_line"] == line), age))
        # a job whose record came out meanwhile was not interrupted
        attempts = [(job, s) for job, s in attempts
                    if not finished(next(r for r in c["rows"] if r["description"] == job))]
        if os.path.exists(c["runs_csv"] + ".tmp"):        # a collect the signal cut short
            os.remove(c["runs_csv"] + ".tmp")
        note_interrupted(interrupted_csv(c["runs_csv"]), attempts, now)
        for job, seconds in attempts:
            echo(f"stopped ({stop}): {job} after {_duration(seconds)}, noted in {interrupted_csv(c['runs_csv'])}")
    for proc, *_ in running:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def process_age(pid: int, now: float | None = None, proc: str = "/proc") -> float | None:
    """Seconds since the process started (/proc/<pid>/stat's start time after boot), None if it
    does not run."""
    try:
        with open(os.path.join(proc, str(pid), "stat")) as f:
            fields = f.read().rsplit(")", 1)[1].split()
        with open(os.path.join(proc, "stat")) as f:
            boot = next(float(line.split()[1]) for line in f if line.startswith("btime "))
    except (OSError, IndexError, StopIteration, ValueError):
        return None
    started = boot + float(fields[19]) / os.sysconf("SC_CLK_TCK")     # field 22 of stat
    return (time.time() if now is None else now) - started


def _count_carried_ends(campaigns: list, ended: list, echo=lambda s: None) -> list:
    """A job carried over from an earlier pool that ended with its record counts as done before
    (skipped) in the progress lines, and goes into its campaign's runs.csv; returns the rows that ended."""
    ended_rows = []
    for c in campaigns:
        lines = [c.get("carried_rows", {}).pop(pid) for pid in ended if pid in c.get("carried_rows", {})]
        rows = [r for r in c["rows"] if r["_line"] in lines]
        ended_rows += rows
        for r in rows:
            echo(f"{'done' if finished(r) else 'ended without its record'}: {r['description']} "
                 f"(carried over from an earlier pool)")
        if any(finished(r) for r in rows):
            c["skipped"] += sum(1 for r in rows if finished(r))
            collect(c["rows"], c["runs_csv"])
    return ended_rows


def carried_over(campaigns: list) -> list:
    """The rows of the jobs carried over from an earlier pool that still run."""
    return [r for c in campaigns for r in c["rows"] if r["_line"] in c.get("carried_rows", {}).values()]


def pool_time_left(campaigns: list, pendings: list, running: list, n_main: int, jobs: int) -> float:
    """Seconds until the pool's campaigns (not the filling ones) are done: every job still to start
    at its campaign's estimate (job_estimate, from the campaign's records) and what the running ones
    have left of theirs, shared by the cores.  (The pool's own time so far per finished job would
    count the cores that jobs of an earlier pool held, and a first job that ran long, many times.)"""
    now = time.time()
    to_start = sum(job_estimate(scene_rates([r for r in campaigns[k]["rows"] if finished(r)],
                                            campaigns[k].get("borrowed")),
                                campaigns[k].get("interrupted", {}))(r)
                   for k in range(n_main) for r in pendings[k])
    in_flight = sum(max(0.0, e[3] - now) for e in running if e[1] < n_main)
    return (to_start + in_flight) / max(1, jobs)


def _pool_loop(campaigns, jobs, echo, finish_by, n_main, pendings, done, running, carried, queue=None):
    """_run_pool's loop: start jobs while cores are free, collect each one's record as it ends.
    ``running`` is the pool's own list, so that a stop can end and note what is in flight. With a
    ``queue`` (core_slots.Queue) each job first takes one of the cores shared with other processes,
    and frees it when it ends."""
    fills = len(campaigns) - n_main
    cores = {}                 # a running job's process -> the shared core it holds
    while any(pendings[:n_main]) or running:
        choice, too_late = None, False
        ended = [pid for pid in carried if not _alive(pid)]
        carried = [pid for pid in carried if pid not in ended]     # jobs of an earlier pool hold their cores
        for row in _count_carried_ends(campaigns, ended, echo):
            _copy_to_pending(campaigns, pendings, row, echo)
        while len(running) + len(carried) < jobs:
            _drop_finished_elsewhere(campaigns, pendings, echo)
            estimates = [job_estimate(scene_rates([r for r in c["rows"] if finished(r)], c.get("borrowed")),
                                      c.get("interrupted", {}))
                         for c in campaigns]
            now = time.time()
            startable = waiting_for_a_running_twin(pendings, [e[2] for e in running] + carried_over(campaigns))
            main_running = [e[3] - now for e in running if e[1] < n_main]
            free_for = max(0.0, max(main_running)) if main_running and not any(startable[:n_main]) else None
            completes = completes_a_set([r for c in campaigns for r in c["rows"]])
            choice = next_pooled(startable, None if finish_by is None else finish_by - now, estimates,
                                 fills=fills, free_for=free_for, completes=completes)
            if choice is None:
                break
            if queue is not None and finish_by is not None \
                    and DEADLINE_MARGIN * estimates[choice[0]](choice[1]) > finish_by - now:
                # on cores shared with the calibrations a job lost at the stop is not started: a rock's
                # run that fits may want the core; the pool ends once its own jobs have
                choice, too_late = None, True
                break
            core = queue.take() if queue is not None else None
            if queue is not None and core is None:
                break         # every shared core is busy, or a calibration waits before this pool
            i, row = choice
            pendings[i].remove(row)
            c = campaigns[i]
            c["started"].append(row)
            cmd = ["yade-batch", "-j", "1", "--job-threads", "1", "--log", os.path.join(c["logs"], "@.log"),
                   "--lines", str(row["_line"]), os.path.abspath(c["table"])]
            running.append((subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL), i, row,
                            now + estimates[i](row), now))
            cores[running[-1][0]] = core
            echo(f"start: {'' if len(campaigns) == 1 else campaign_name(c['table']) + ' '}{row['description']} "
                 f"(estimated {_duration(estimates[i](row))})")
            choice = None
        if queue is not None and choice is None:
            queue.withdraw()        # nothing it could start now (or no slot): no place to keep in line
        if too_late and not running and not carried:
            break
        time.sleep(1.0)
        for entry in [e for e in running if e[0].poll() is not None]:
            running.remove(entry)
            if queue is not None:
                if any(pendings):
                    queue.hold_place()        # its next job goes before the waiters after it
                core_slots.Queue.release(cores.pop(entry[0], None))
            i, row = entry[1], entry[2]
            c = campaigns[i]
            done[i].append(row)
            left = pool_time_left(campaigns, pendings, running, n_main, jobs)
            echo(f"progress: {'' if len(campaigns) == 1 else campaign_name(c['table']) + ' '}"
                 f"{c['skipped'] + len(done[i])}/{len(c['rows'])} jobs done, about {_duration(left)} left"
                 + ("" if len(campaigns) == 1 else " (all campaigns)"))
            collect(c["rows"], c["runs_csv"])
            _copy_to_pending(campaigns, pendings, row, echo)


def finished_job(line: str, names) -> str | None:
    """The description of the job a yade-batch output line reports done, if any (and if one of ``names``).

    yade-batch names a job of a table with a !SCRIPT column "<script>.<description>"."""
    finished = re.search(r"^#\d+ \((.*?)\) done ", line)
    if not finished:
        return None
    job_id = finished.group(1)
    for name in names:
        if job_id == name or job_id.endswith("." + name):
            return name
    return None


# a test's cost relative to a UCS test at the same w/d and loading (wall times at w/d 45, model
# version 2 defaults, two jobs at a time: UCS 15-40 min, DTT about 3, Brazilian disc about 2.4; an
# elastic probe stops after about a sixth of a UCS test).  A confined test runs to a larger strain
# the higher its σ3: CONFINED_COST_PER_SIGMA3 below.
SCENE_COST = {"uniaxial_compression.py": 1.0, "direct_tension.py": 0.15, "brazilian.py": 0.13,
              "confined_compression.py": 1.0}
ELASTIC_ONLY_COST = 1 / 6
# a confined test's cost over the UCS test's: 1 + a σ3/UCS_est, times (w/d / 20)^e at σ3 > 0, the UCS
# estimated from the bond strengths as 1.75 min(c, 10 t) (the base: 69 MPa at c 40, t 4).  a and e are
# fitted on the finished confined runs of the current model by `make planner-fit`
# (analysis.campaign.planner_fit): on model version 3, 91 runs of the envelope sweep, the envelope
# resolution, coal's envelope and the confined loading study (w/d 20, 30, 45; σ3 up to 0.53 UCS_est)
# gave a = 13.7 ± 2.2 and e = 0.79 ± 0.36, with a scatter of exp(±0.43) about the fit (a run that
# re-hardens after its first peak goes on far longer), which the deadline margin covers.  e rests on
# six w/d 30 runs (about 4.7 times w/d 20's wall time) and one w/d 45 run (14 times, where the fit
# says 22); 65 of these runs had given 13.4 ± 2.0 and 0.38 ± 0.33.  Before that
# fit a was 8.4, from σ3 = 10 and 35 MPa of the loading study alone, and e 0.5: they put a w/d 20 run at
# σ3 = 36 MPa at 5.3 times its unconfined run, where it took 9.6 times (its time per step grows once
# bonds break: 0.8 ms at σ3 = 36 MPa against 0.6 unconfined).
CONFINED_COST_PER_SIGMA3 = 13.7
UCS_OVER_BOND_STRENGTH = 1.75
CONFINED_WD_EXPONENT = 0.79
CONFINED_REFERENCE_WD = 20.0
# a compression test's wall time against its micro-parameters, relative to the Table 4 base
# (k* 2, c/t 10, φb 35°): a least-squares fit of ln(wall time) on ln k*, ln(c/t) and φb over the
# 46 UCS tests of the regression on model version 2 (w/d 45).  Frictional broken joints keep the
# specimen carrying load longer before it softens (φb 15° → 55°: 0.7 → 1.4 times the base's time);
# the fit leaves a scatter of exp(±0.32) (set 045: 84 min for 35 predicted), so the deadline
# margin stays.  Direct-tension tests vary much less (±0.2 in ln, no clear trend) and keep weight 1.
COMPRESSION_SCENES = ("uniaxial_compression.py", "confined_compression.py")
# the rotational bound on the time step over the translational one, at the real inertia: scaling
# the inertia by 1.7 lengthens the step 1.285 times in cost_accuracy (UCS at DS 1, 10 and 100, and
# DTT, model version 3), after which the translational bound rules.  So a job at the real inertia
# takes 1.285 times the steps of one at 1.7 (biaxial_cost: 1.30).
ROTATIONAL_STEP_BOUND = 1 / 1.285
COST_EXPONENT_K_STAR = 0.30
COST_EXPONENT_C_OVER_T = 0.25
COST_PER_PHI_B_DEG = 0.84 / 50.0


def _number(row: dict, key: str):
    value = row.get(key)
    try:
        return float(value) if value not in (None, "") else None
    except ValueError:
        return None


def cost_weight(row: dict) -> float:
    """Relative cost of a job: a specimen of w/d has ~(w/d)² particles and needs ~w/d times more
    steps to load, so (w/d)³, times its scene's SCENE_COST; a slower platen or a lighter specimen
    than its test's default takes more steps (V_default/V √(DS_default/DS)), and so does one with
    less rotational inertia while that bounds the time step (_step_gain); a compression test
    takes longer the stiffer its shear, the weaker its tension against its cohesion and the more
    frictional its broken joints (_micro_cost), a confined test the higher its σ3
    (CONFINED_COST_PER_SIGMA3) and, at a σ3 above 0, somewhat faster with w/d (CONFINED_WD_EXPONENT).
    Jobs without a WD column weigh the same."""
    wd = _number(row, "WD")
    weight = wd ** 3 if wd is not None else 1.0
    scene = os.path.basename(str(row.get("!SCRIPT", "")))
    weight *= SCENE_COST.get(scene, 1.0)
    if str(row.get("ELASTIC_ONLY", "0")).strip() not in ("", "0"):
        weight *= ELASTIC_ONLY_COST
    test = TEST_OF_SCENE.get(f"yade_scripts/{scene}")
    if test is not None:
        own = parameters.defaults(test)
        v, ds = _number(row, "V_PLATEN"), _number(row, "DENSITY_SCALING")
        if v:
            weight *= float(own["V_PLATEN"]) / v
        if ds:
            weight *= math.sqrt(float(own["DENSITY_SCALING"]) / ds)
        inertia = _number(row, "INERTIA_SCALING")
        if inertia:
            weight *= _step_gain(float(own["INERTIA_SCALING"])) / _step_gain(inertia)
        if scene in COMPRESSION_SCENES:
            weight *= _micro_cost(row, own)
        sigma3 = _number(row, "SIGMA3")
        if test == "biaxial" and sigma3:
            c = _number(row, "C_BOND") or float(own["C_BOND"])
            t = _number(row, "T_BOND") or float(own["T_BOND"])
            weight *= 1.0 + CONFINED_COST_PER_SIGMA3 * sigma3 / (UCS_OVER_BOND_STRENGTH * min(c, 10.0 * t))
            if wd is not None:
                weight *= (wd / CONFINED_REFERENCE_WD) ** CONFINED_WD_EXPONENT
    return weight


def _step_gain(inertia_scaling: float) -> float:
    """The time step with the rotational inertia scaled by ``inertia_scaling``, over the
    translational bound: min(1, ROTATIONAL_STEP_BOUND √I) (the step is the smaller of the two
    bounds, and the rotational one grows as √I)."""
    return min(1.0, ROTATIONAL_STEP_BOUND * math.sqrt(inertia_scaling))


def _micro_cost(row: dict, own: dict) -> float:
    """A compression test's time over the base's, by its k*, c/t and φb (the row's, else its test's
    defaults): COST_EXPONENT_K_STAR, COST_EXPONENT_C_OVER_T and COST_PER_PHI_B_DEG."""
    def value(key):
        v = _number(row, key)
        return v if v is not None and v > 0 else float(own[key])
    k_ratio = value("K_STAR") / float(own["K_STAR"])
    ct_ratio = (value("C_BOND") / value("T_BOND")) / (float(own["C_BOND"]) / float(own["T_BOND"]))
    return (k_ratio ** COST_EXPONENT_K_STAR * ct_ratio ** COST_EXPONENT_C_OVER_T
            * math.exp(COST_PER_PHI_B_DEG * (value("PHI_B") - float(own["PHI_B"]))))


def run_order(todo: list) -> list:
    """The jobs longest first (ties in table order), so that the campaign does not end on one long
    job while the other cores idle (a w/d 60 test last in the w/d sweep costs 40 minutes alone)."""
    return sorted(todo, key=lambda r: -cost_weight(r))


def longest_first(todo: list, estimate, completes=lambda row: False) -> list:
    """run_order by estimated seconds (``estimate(row)``), which a job's interrupted attempts can
    raise above its cost weight's share; ties keep run_order's order. The jobs that complete a set
    (``completes(row)``, see completes_a_set) go before all others, the shortest first among them
    (so that as many sets as can be are complete soonest)."""
    return sorted(run_order(todo), key=lambda r: (False, estimate(r)) if completes(r) else (True, -estimate(r)))


def parameter_set(row: dict) -> tuple:
    """What a job shares with the other tests of its parameter set: its campaign (the folder of its
    record) and its inputs (every column but the job's name, scene and record)."""
    folder = os.path.dirname(row["OUT"].strip("'\"")) if "OUT" in row else ""
    return folder, tuple(sorted((k, str(v)) for k, v in row.items()
                                if k not in SPECIAL and not k.startswith("_")))


def completes_a_set(rows: list, done=None):
    """A predicate: does this job run a parameter set (``parameter_set``) another test of which has
    finished (``done(row)``, default ``finished``)? The regression's UCS and DTT tests of one set,
    the sensitivity study's UCS and DTT of one variation."""
    done = finished if done is None else done
    sets = {parameter_set(r) for r in rows if done(r)}
    return lambda row: parameter_set(row) in sets


# a job stopped before its end needs more than the time it had: it is estimated at no less than this
# times its longest interrupted attempt (a lower bound; nothing says how far it was from its end)
INTERRUPTED_MARGIN = 1.25
INTERRUPTED_COLUMNS = ("job", "model_version", "seconds", "stopped")


def interrupted_csv(runs_csv: str) -> str:
    """Where a campaign notes its interrupted jobs: interrupted.csv beside its runs.csv."""
    return os.path.join(os.path.dirname(runs_csv), "interrupted.csv")


def note_interrupted(path: str, attempts: list, stopped: float | None = None):
    """Add (job, seconds run) pairs to the campaign's interrupted.csv, atomically, with the current
    model version and the time of the stop."""
    if not attempts:
        return
    rows = list(csv.DictReader(open(path))) if os.path.exists(path) else []
    when = time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(time.time() if stopped is None else stopped))
    rows += [{"job": job, "model_version": records.MODEL_VERSION, "seconds": f"{seconds:.0f}", "stopped": when}
             for job, seconds in attempts]
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=INTERRUPTED_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def interrupted_seconds(path: str) -> dict:
    """{job: longest interrupted attempt, seconds} of the current model version (an attempt on an
    older model says nothing of this one's time)."""
    if not os.path.exists(path):
        return {}
    longest = {}
    for row in csv.DictReader(open(path)):
        try:
            same = int(row["model_version"]) == records.MODEL_VERSION
            seconds = float(row["seconds"])
        except (KeyError, TypeError, ValueError):
            continue
        if same:
            longest[row["job"]] = max(seconds, longest.get(row["job"], 0.0))
    return longest


# a scene's own finished records set its seconds per unit of cost once it has this many: SCENE_COST's
# ratios are not every campaign's (the regression's DTTs ran 0.77 times and its UCS tests 1.22
# times the pooled median, so a UCS test near a stop overran the 1.5 margin one time in four)
MIN_RECORDS_PER_SCENE = 3


def scene_rates(done: list, borrowed: dict | None = None) -> dict:
    """Seconds per unit of cost of a campaign's finished jobs: {None: all of them (seconds_per_cost),
    scene: that scene's own, where it has MIN_RECORDS_PER_SCENE records, else the ``borrowed`` rate
    of that scene (borrowed_rates), if any}."""
    rates = {None: seconds_per_cost(done)}
    rates.update(borrowed or {})
    for scene in {r.get("!SCRIPT") for r in done}:
        own = [r for r in done if r.get("!SCRIPT") == scene]
        if len(own) >= MIN_RECORDS_PER_SCENE:
            rates[scene] = seconds_per_cost(own)
    return rates


def borrowed_rates(table_paths: list) -> dict:
    """{scene: seconds per unit of cost} from the finished records of the other campaigns in the
    tables' folder, for each scene they hold MIN_RECORDS_PER_SCENE records of: the estimate of a
    scene a campaign has fewer records of.  (The campaign's pooled median of two or three records
    of different scenes is no estimate: model_change's one DTT ran 4290 s beside the test suite, 20
    times every other campaign's rate, and made each of its UCS tests 2.4 h, which never fitted in a
    session, where the other campaigns' UCS tests give 20 min.)"""
    if not table_paths:
        return {}
    import glob
    own = {os.path.abspath(t) for t in table_paths}
    folder = os.path.dirname(os.path.abspath(table_paths[0]))
    done = []
    for path in sorted(glob.glob(os.path.join(folder, "*.table"))):
        if os.path.abspath(path) in own:
            continue
        try:
            done += [r for r in read_table(path) if finished(r)]
        except (CampaignError, OSError):
            continue          # a table being written, or not one: it lends nothing
    return {scene: rate for scene, rate in scene_rates(done).items() if scene is not None}


def scene_rate(table_path: str, scene: str) -> float | None:
    """Seconds per unit of cost of one scene's finished jobs in a campaign (scene_rates), or None
    if the campaign has no table or fewer than MIN_RECORDS_PER_SCENE of them."""
    if not os.path.exists(table_path):
        return None
    return scene_rates([r for r in read_table(table_path) if finished(r)]).get(scene)


def job_estimate(per_cost, interrupted: dict):
    """A campaign's estimate of a job's seconds: its cost weight times the seconds per unit of cost
    (a number, or scene_rates: the job's scene's, else all jobs'), and no less than
    INTERRUPTED_MARGIN times its longest interrupted attempt."""
    rates = per_cost if isinstance(per_cost, dict) else {None: per_cost}
    return lambda r: max(rates.get(r.get("!SCRIPT"), rates[None]) * cost_weight(r),
                         INTERRUPTED_MARGIN * interrupted.get(r["description"], 0.0))


# seconds per unit of cost_weight when a campaign has no finished record to measure it on: a UCS
# test at w/d 45 takes about 30 min beside another job (model version 2, per unit of cost: the
# regression's 74 a median of 35 min, the sensitivity's 30, the w/d sweep's 23)
FALLBACK_MINUTES_PER_WD45_UCS = 30
FALLBACK_SECONDS_PER_COST = FALLBACK_MINUTES_PER_WD45_UCS * 60.0 / 45 ** 3
# a job counts as ending before the stop only if it would with this much more time than estimated
# (UCS tests of one campaign take 0.6-2 times their median, by their micro-parameters)
DEADLINE_MARGIN = 1.5


def seconds_per_cost(done: list) -> float:
    """Median wall time per unit of cost of a campaign's finished jobs (their records'
    wall_time_s), or FALLBACK_SECONDS_PER_COST if none has one."""
    rates = []
    for r in done:
        wall = records.read(record_file(r)).get("wall_time_s")
        if isinstance(wall, (int, float)) and wall > 0:
            rates.append(wall / cost_weight(r))
    if not rates:
        return FALLBACK_SECONDS_PER_COST
    rates.sort()
    mid = len(rates) // 2
    return rates[mid] if len(rates) % 2 else 0.5 * (rates[mid - 1] + rates[mid])


def deadline_order(todo: list, jobs: int, seconds_left: float, estimate, margin: float = DEADLINE_MARGIN,
                   completes=lambda row: False):
    """The run order for a machine that stops in ``seconds_left`` (a session's end), and how many of
    the jobs are planned to end before it.

    A job still running at the stop is lost, and a long one loses the most. So the order is
    planned on ``jobs`` slots with each job's estimated seconds (``estimate(row)``): whenever a
    slot frees, it takes the longest job that would still end before the stop with ``margin``
    times its estimate; when none would, the longest left (it runs again after the stop if it does
    not end). Without a stop in sight this is ``run_order``: the tail of a session runs the short
    jobs the plain order leaves to the end of the campaign. The jobs that complete a set
    (``completes``) as things stand go first (the plan does not foresee the sets that the jobs it
    runs will open: the pool decides again whenever a core frees)."""
    pending = longest_first(todo, estimate, completes)
    slots = [0.0] * max(1, jobs)
    order, ending = [], 0
    while pending:
        slot = min(range(len(slots)), key=slots.__getitem__)
        start = slots[slot]
        pick = next((r for r in pending if start + margin * estimate(r) <= seconds_left), None)
        if pick is not None:
            ending += 1
        else:
            pick = pending[0]
        pending.remove(pick)
        order.append(pick)
        slots[slot] = start + estimate(pick)
    return order, ending


def estimate(table_path: str, jobs: int = 2) -> dict:
    """What a campaign has left, before anything runs: jobs done and to run, and the core-hours and
    wall hours (on ``jobs`` cores) of the rest, from its cost weights and the wall time per unit of
    weight of its own finished records (scene_rates, with the other campaigns' rates of a scene it
    has few records of; FALLBACK_SECONDS_PER_COST if there are none)."""
    rows = read_table(table_path)
    check(rows, table_path)
    return estimate_rows(rows, table_path, jobs)


def estimate_rows(rows: list, table_path: str, jobs: int = 2) -> dict:
    """``estimate`` of a campaign's ``rows`` (as its table at ``table_path`` would hold them, the file
    needing not exist: ``make envelope ... PLAN=1`` prices a table it has not written)."""
    done = [r for r in rows if finished(r)]
    donors = record_reuse.candidates(sorted({os.path.dirname(record_file(r)) for r in rows}))
    # a job another campaign's record serves will be copied, at no cost
    todo = [r for r in rows if not finished(r) and record_reuse.donor_for(r, record_file(r), donors) is None]
    borrowed = borrowed_rates([table_path])
    job_s = job_estimate(scene_rates(done, borrowed),
                         interrupted_seconds(interrupted_csv(default_runs_csv(table_path))))
    core_s = sum(job_s(r) for r in todo)
    longest = max((job_s(r) for r in todo), default=0.0)
    return {"campaign": campaign_name(table_path), "jobs": len(rows), "done": len(done), "to_run": len(todo),
            "to_copy": len(rows) - len(done) - len(todo),
            "measured": bool(done), "borrowed": all(r["!SCRIPT"] in borrowed for r in todo),
            "core_hours": core_s / 3600.0,
            # the pool ends no earlier than its longest job
            "wall_hours": max(core_s / max(1, jobs), longest) / 3600.0}


def parse_finish_by(text: str, now: float | None = None) -> float | None:
    """Epoch seconds of FINISH_BY: "HH:MM" (the next time the clock reads it) or epoch seconds;
    None for ""."""
    text = (text or "").strip()
    if not text:
        return None
    now = time.time() if now is None else now
    clock = re.fullmatch(r"(\d{1,2}):(\d{2})", text)
    if clock:
        hour, minute = int(clock.group(1)), int(clock.group(2))
        if hour > 23 or minute > 59:
            raise CampaignError(f"FINISH_BY={text}: must be a clock time HH:MM (00:00-23:59) or epoch seconds")
        local = time.localtime(now)
        target = time.mktime((local.tm_year, local.tm_mon, local.tm_mday, hour, minute, 0, 0, 0, -1))
        return target + 86400 if target <= now else target
    try:
        value = float(text)
    except ValueError:
        raise CampaignError(f"FINISH_BY={text}: must be a clock time HH:MM (00:00-23:59) or epoch seconds") from None
    if value <= now:
        raise CampaignError(f"FINISH_BY={text}: epoch seconds in the past (now {now:.0f})")
    return value


def time_left(elapsed: float, done: list, remaining: list) -> float:
    """Seconds left: the time so far per unit of cost, times the cost still to run (so a sweep
    that runs its small specimens first is not promised an early end)."""
    spent = sum(cost_weight(r) for r in done)
    return elapsed / spent * sum(cost_weight(r) for r in remaining) if spent > 0 else float("nan")


def _duration(seconds: float) -> str:
    if seconds != seconds:
        return "unknown time"
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else f"{seconds // 60}m{seconds % 60:02d}s"


def default_runs_csv(table_path: str) -> str:
    return os.path.join(REPO, "results", campaign_name(table_path), "runs.csv")


def flatten(record: dict) -> dict:
    """One row: scalars as they are, lists and dicts as JSON text."""
    row = {}
    for key, value in record.items():
        row[key] = json.dumps(value) if isinstance(value, (list, dict)) else value
    return row


def collect(rows: list[dict], out_csv: str) -> str:
    """Gather the campaign's existing records into one tidy CSV (one row per run), atomically."""
    table = []
    for r in rows:
        path = record_file(r)
        if os.path.exists(path):
            table.append(dict(job=r["description"], **flatten(records.read(path))))
    os.makedirs(os.path.dirname(out_csv), exist_ok=True)
    columns = []
    for row in table:
        columns += [k for k in row if k not in columns]
    tmp = out_csv + ".tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns or ["job"])
        writer.writeheader()
        writer.writerows(table)
    os.replace(tmp, out_csv)
    return out_csv


def table_text(jobs: list[dict], comment: str = "") -> str:
    """A campaign table's text from job dicts (description, !SCRIPT, OUT and inputs)."""
    columns = list(SPECIAL)
    for job in jobs:
        columns += [k for k in job if k not in columns]
    lines = [f"# {line}" for line in comment.strip().splitlines()] + [" ".join(columns)]
    for job in jobs:
        # a cell the job leaves out takes its own test's default (the DTT's speed is not the UCS's)
        own = parameters.defaults(test_of(job["!SCRIPT"]))
        cells = [_cell(job.get(c, own.get(c, ""))) for c in columns]
        cells[columns.index("OUT")] = f"'{job['OUT']}'"   # a path: quoted so yade reads it as text
        lines.append(" ".join(cells))
    return "".join(line + "\n" for line in lines)


def write_table(path: str, jobs: list[dict], comment: str = ""):
    """Write a campaign table from job dicts (description, !SCRIPT, OUT and inputs)."""
    with open(path, "w") as f:
        f.write(table_text(jobs, comment))


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.12g}"
    return str(value)


def add_slurm_arguments(ap):
    ap.add_argument("--partition", default="")
    ap.add_argument("--account", default="")
    ap.add_argument("--time", default="", help="time limit of each task (sbatch --time)")
    ap.add_argument("--cpus-per-task", default="1")
    ap.add_argument("--sbatch-args", default="", help="further sbatch arguments")
    ap.add_argument("--poll", default="5", help="seconds between two looks at the queue")


def slurm_options_from(opts: dict) -> slurm_executor.SlurmOptions:
    """SLURM options from a study's KEY=VALUE inputs (PARTITION, ACCOUNT, TIME, CPUS_PER_TASK,
    SBATCH_ARGS), checked against the scheduler before anything is submitted."""
    try:
        cpus = int(opts.get("CPUS_PER_TASK", 1))
    except ValueError:
        raise CampaignError(f"CPUS_PER_TASK={opts['CPUS_PER_TASK']}: must be an integer") from None
    options = slurm_executor.SlurmOptions(partition=opts.get("PARTITION", ""), account=opts.get("ACCOUNT", ""),
                                          time_limit=opts.get("TIME", ""), cpus_per_task=cpus,
                                          extra=opts.get("SBATCH_ARGS", ""))
    try:
        slurm_executor.check(options)
    except slurm_executor.SlurmError as err:
        raise CampaignError(str(err)) from None
    return options


def slurm_options(args) -> slurm_executor.SlurmOptions:
    try:
        cpus, poll = int(args.cpus_per_task or 1), float(args.poll or 5)
    except ValueError:
        raise SystemExit(f"error: CPUS_PER_TASK={args.cpus_per_task!r} / POLL={args.poll!r}: must be numbers")
    return slurm_executor.SlurmOptions(partition=args.partition, account=args.account, time_limit=args.time,
                                       cpus_per_task=cpus, extra=args.sbatch_args, poll_s=poll)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", nargs="+", help="campaign table(s); several run as one pool of cores, in the order given")
    ap.add_argument("-j", "--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--estimate", action="store_true",
                    help="run nothing: print what each table has left and its estimated core-hours and wall time")
    ap.add_argument("--runs-csv", default=None)
    ap.add_argument("--fill", action="append", default=[], metavar="TABLE",
                    help="a campaign whose jobs only fill the pool: near the stop, or while the others' last jobs run")
    ap.add_argument("--executor", default="local")
    ap.add_argument("--finish-by", default="",
                    help="when this machine stops (HH:MM or epoch seconds): the session's last hour runs "
                         "jobs that end before it")
    add_slurm_arguments(ap)
    args = ap.parse_args(argv)
    if args.estimate:
        try:
            for table in args.table + args.fill:
                e = estimate(table, args.jobs)
                print(f"{e['campaign']}: {e['done']} of {e['jobs']} jobs done, {e['to_run']} to run"
                      + (f" ({e['to_copy']} more to copy from the same runs of other campaigns)" if e["to_copy"] else "")
                      + ": about "
                      f"{e['core_hours']:.1f} core-hours, {e['wall_hours']:.1f} h on {args.jobs} cores"
                      + ("" if e["measured"] or not e["to_run"] else
                         " (no record yet: from the other campaigns' runs of its scenes)" if e["borrowed"] else
                         f" (no record yet: a w/d 45 UCS test taken as {FALLBACK_MINUTES_PER_WD45_UCS} min)"))
        except CampaignError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        return 0
    echo = lambda s: print(s, flush=True)
    if (len(args.table) > 1 or args.fill) and args.runs_csv:
        print("error: --runs-csv: several campaign tables each write their own runs.csv", file=sys.stderr)
        return 2
    executor = args.executor or "local"
    try:
        if args.fill and executor != "local":
            print("error: --fill (FILL=): filling campaigns need the local executor's pool", file=sys.stderr)
            return 2
        if (len(args.table) > 1 or args.fill) and executor == "local":
            summaries = run_pool(args.table, args.jobs, echo=echo, finish_by=parse_finish_by(args.finish_by),
                                 fill_paths=args.fill)
        else:   # on SLURM each campaign is one job array, and the cluster shares the arrays out
            summaries = [run(t, args.jobs, args.runs_csv, echo=echo, executor=executor, slurm=slurm_options(args),
                             finish_by=parse_finish_by(args.finish_by)) for t in _checked_all(args.table)]
    except CampaignError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except PoolStopped as stop:
        print(f"stopped by {stop}: the jobs in flight were ended and noted; run again to resume", file=sys.stderr)
        return 128 + stop.signum
    if any(s["failed"] for s in summaries):
        return 1
    # a pool on shared cores ends with jobs left when none fits before FINISH_BY (make study's lanes)
    if args.finish_by and core_slots.shared() is not None and any(s["left"] for s in summaries[:len(args.table)]):
        return command_line.stopped_for_deadline()
    return 0


if __name__ == "__main__":
    sys.exit(main())
