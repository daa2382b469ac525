"""The SLURM executor: lab-test jobs as one job array, followed until every task has ended.

A job (``Task``) is a scene, its inputs and the record it writes.  ``run(tasks, ...)`` submits the
tasks whose record is missing (or stale) as one ``sbatch --array`` (one task per job), follows them
with ``squeue``, prints progress and time left as records arrive, and returns the names of the
tasks that ended without a record (their logs are ``<folder>/logs/<name>.log``).  It resumes after
anything:

* the runner killed and started again: ``<folder>/arrays.json`` lists the arrays submitted; tasks
  of those still pending or running are followed, not submitted again;
* a task killed (or the node lost): it is no longer queued and has no record, so the next call
  submits it again, and nothing else;
* the cluster restarted: nothing is queued any more, every missing record is submitted again.

Records are written atomically by the scenes (temporary file + rename in the same folder), so a
half-written record is never read, also on a shared file system.  Each task runs
``python3 -m analysis.campaign.executors.slurm_task <tasks.json> <index>``: the scene standalone, with its
inputs as ``FJM_<NAME>`` variables (exactly the values of the table's cells), in the checkout the
runner was started from, which must be on a file system the nodes share.
"""
from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import time
from dataclasses import dataclass, field

from analysis.campaign import records

REPO = records.REPO
PYTHON = "/usr/bin/python3"


class SlurmError(RuntimeError):
    """SLURM cannot be used as configured; nothing was submitted."""


@dataclass(frozen=True)
class Task:
    name: str                 # unique within a campaign; names its log
    script: str               # scene, relative to the checkout
    inputs: dict              # parameter name -> value (as the table gives it)
    out: str                  # record path


@dataclass
class SlurmOptions:
    partition: str = ""
    account: str = ""
    time_limit: str = ""          # sbatch --time, e.g. 02:00:00
    cpus_per_task: int = 1
    extra: str = ""               # further sbatch arguments, shell-quoted
    poll_s: float = 5.0
    max_parallel: int = 0         # sbatch --array=...%N (0: no limit)
    env: dict = field(default_factory=dict)   # extra environment for the tasks (e.g. FJM_CACHE_DIR)

    def sbatch_args(self) -> list[str]:
        args = [f"--cpus-per-task={self.cpus_per_task}"]
        if self.partition:
            args.append(f"--partition={self.partition}")
        if self.account:
            args.append(f"--account={self.account}")
        if self.time_limit:
            args.append(f"--time={self.time_limit}")
        return args + shlex.split(self.extra)


def _cmd(args, timeout=60) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout)


def check(options: SlurmOptions):
    """Refuse at once a configuration that cannot work: no sbatch/squeue, an unknown partition."""
    for tool in ("sbatch", "squeue", "sinfo"):
        if shutil.which(tool) is None:
            raise SlurmError(f"EXECUTOR=slurm: `{tool}` is not on PATH (install slurm-client, or load the "
                             "cluster's SLURM module); nothing was submitted")
    out = _cmd(["sinfo", "-h", "-o", "%R"])
    if out.returncode != 0:
        raise SlurmError(f"EXECUTOR=slurm: sinfo failed ({out.stderr.strip()[-300:]}); is the cluster up? "
                         "(`make slurm-local` starts one on this machine)")
    known = sorted(set(out.stdout.split()))
    if options.partition and options.partition not in known:
        raise SlurmError(f"PARTITION={options.partition}: unknown partition; known: {', '.join(known) or 'none'}")


def queued(job_ids) -> dict:
    """{(job id, array index): state} of the tasks still pending or running."""
    if not job_ids:
        return {}
    out = _cmd(["squeue", "-h", "-r", "-j", ",".join(str(j) for j in job_ids), "-o", "%F %K %t"])
    tasks = {}
    if out.returncode != 0:        # squeue refuses ids it no longer knows (controller restarted)
        return tasks
    for line in out.stdout.split("\n"):
        parts = line.split()
        if len(parts) == 3 and parts[1].isdigit():
            tasks[(parts[0], int(parts[1]))] = parts[2]
    return tasks


def _state_path(folder):
    return os.path.join(folder, "arrays.json")


def _load_arrays(folder) -> list[dict]:
    try:
        with open(_state_path(folder)) as f:
            return json.load(f)
    except (OSError, ValueError):
        return []


def _save_arrays(folder, arrays):
    records.write_text(_state_path(folder), json.dumps(arrays, indent=1) + "\n")


def submit(tasks: list[Task], folder: str, name: str, options: SlurmOptions) -> str:
    """One job array for ``tasks``; returns its job id."""
    os.makedirs(os.path.join(folder, "logs"), exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}"
    task_file = os.path.join(folder, f"tasks-{stamp}.json")
    records.write_text(task_file, json.dumps([t.__dict__ for t in tasks], indent=1) + "\n")
    array = f"0-{len(tasks) - 1}" + (f"%{options.max_parallel}" if options.max_parallel else "")
    env = ",".join(["ALL"] + [f"{k}={v}" for k, v in options.env.items()])
    cmd = (["sbatch", "--parsable", f"--array={array}", f"--job-name=fjm-{name}", f"--chdir={REPO}",
            f"--output={os.path.join(folder, 'logs', 'slurm-%A_%a.out')}", f"--export={env}"]
           + options.sbatch_args()
           + ["--wrap", f"exec {PYTHON} -m analysis.campaign.executors.slurm_task {shlex.quote(task_file)} $SLURM_ARRAY_TASK_ID"])
    out = _cmd(cmd)
    if out.returncode != 0:
        raise SlurmError(f"sbatch refused the array: {out.stderr.strip()[-500:]}")
    job_id = out.stdout.strip().split(";")[0]
    return job_id


def run(tasks: list[Task], folder: str, name: str, options: SlurmOptions, finished, echo=print,
        on_done=lambda: None, weight=lambda t: 1.0) -> list[str]:
    """Run the unfinished ``tasks`` on SLURM (module doc); ``finished(task)`` says whether a task's
    record is there and current.  Returns the names of tasks that ended without one."""
    check(options)
    todo = [t for t in tasks if not finished(t)]
    if not todo:
        return []
    arrays = _load_arrays(folder)
    alive = queued([a["job_id"] for a in arrays])
    running_names = {}
    for a in arrays:
        for index, task_name in enumerate(a["tasks"]):
            if (a["job_id"], index) in alive:
                running_names[task_name] = a["job_id"]
    fresh = [t for t in todo if t.name not in running_names]
    followed = sorted(set(running_names.values()))
    if running_names:
        echo(f"slurm: following {len(running_names)} task(s) already queued in array(s) {', '.join(followed)}")
    if fresh:
        job_id = submit(fresh, folder, name, options)
        arrays = [a for a in arrays if a["job_id"] in followed] + [{"job_id": job_id, "tasks": [t.name for t in fresh]}]
        _save_arrays(folder, arrays)
        followed.append(job_id)
        echo(f"slurm: submitted {len(fresh)} task(s) as array {job_id}")
    start = time.time()
    done, remaining = [], {t.name: t for t in todo}
    while True:
        for t in [t for t in remaining.values() if finished(t)]:
            done.append(remaining.pop(t.name))
            left = sum(weight(r) for r in remaining.values()) * (time.time() - start) / max(
                sum(weight(d) for d in done), 1e-12)
            echo(f"progress: {len(tasks) - len(todo) + len(done)}/{len(tasks)} jobs done, "
                 f"about {_duration(left)} left")
            on_done()
        if not remaining or not queued(followed):
            break
        time.sleep(options.poll_s)
    for t in [t for t in remaining.values() if finished(t)]:   # the last records, written as the array ended
        done.append(remaining.pop(t.name))
        on_done()
    return sorted(remaining)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else f"{seconds // 60}m{seconds % 60:02d}s"


def log_path(folder: str, task_name: str) -> str:
    return os.path.join(folder, "logs", task_name + ".log")
