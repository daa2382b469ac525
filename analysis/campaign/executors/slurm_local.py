"""A single-node SLURM cluster on this machine, for trying the SLURM executor and for its tests.

    /usr/bin/python3 -m analysis.campaign.executors.slurm_local      (make slurm-local; idempotent)

Needs root and Debian's ``slurmctld``, ``slurmd``, ``slurm-client`` and ``munge`` (``make setup``
installs them).  Works without systemd or cgroups: a munge key made with ``mungekey``, ``munged``
run as the munge user, and a slurm.conf (under /var/lib/fjm-slurm-local/, outside any clone, so
that the cluster's state outlives the clone that started it; FJM_SLURM_LOCAL overrides) naming this host as
controller and only node with all its CPUs, process tracking by /proc, no task or accounting
plugins.  ``/etc/slurm/slurm.conf`` is pointed at it when no other configuration is there, so
``sbatch``, ``squeue`` and ``sinfo`` work from any shell.  Prints the partition's name.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import socket
import subprocess
import sys
import time

FOLDER = os.environ.get("FJM_SLURM_LOCAL", "/var/lib/fjm-slurm-local")
CONF = os.path.join(FOLDER, "slurm.conf")
SYSTEM_CONF = "/etc/slurm/slurm.conf"
PARTITION = "local"
DAEMONS = ("/usr/sbin/munged", "/usr/sbin/slurmctld", "/usr/sbin/slurmd")


class SlurmLocalError(RuntimeError):
    pass


def config_text(host: str, cpus: int, folder: str) -> str:
    return "\n".join([
        "# single-node SLURM written by analysis/campaign/executors/slurm_local.py",
        "ClusterName=fjm-local",
        f"SlurmctldHost={host}",
        "SlurmUser=root", "SlurmdUser=root", "AuthType=auth/munge", "MpiDefault=none",
        "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none", "JobAcctGatherType=jobacct_gather/none",
        "AccountingStorageType=accounting_storage/none", "JobCompType=jobcomp/none",
        "SchedulerType=sched/backfill", "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core",
        "ReturnToService=2", "SlurmctldTimeout=30", "SlurmdTimeout=30", "MinJobAge=600",
        f"StateSaveLocation={folder}/state", f"SlurmdSpoolDir={folder}/spool",
        f"SlurmctldPidFile={folder}/slurmctld.pid", f"SlurmdPidFile={folder}/slurmd.pid",
        f"SlurmctldLogFile={folder}/slurmctld.log", f"SlurmdLogFile={folder}/slurmd.log",
        f"NodeName={host} CPUs={cpus} State=UNKNOWN",
        f"PartitionName={PARTITION} Nodes={host} Default=YES MaxTime=INFINITE State=UP", ""])


def _run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def idle() -> bool:
    env = dict(os.environ, SLURM_CONF=CONF)
    out = _run(["sinfo", "-h", "-p", PARTITION, "-o", "%T"], env=env, timeout=20) if shutil.which("sinfo") else None
    return out is not None and out.returncode == 0 and any(s.strip("*") in ("idle", "mixed", "allocated")
                                                           for s in out.stdout.split())


def start(timeout: float = 60.0) -> str:
    missing = [d for d in DAEMONS if not os.path.exists(d)]
    if missing:
        raise SlurmLocalError(f"{', '.join(missing)} not installed: run `make setup` (Debian's slurmctld, slurmd, "
                              "slurm-client and munge)")
    if os.geteuid() != 0:
        raise SlurmLocalError("starting a local SLURM needs root (munged, slurmctld and slurmd)")
    os.makedirs(FOLDER, exist_ok=True)
    # one start at a time: two test workers (or two shells) starting the cluster at once would both
    # write its configuration and start a second set of daemons; the second waits, then finds it idle
    with open(os.path.join(FOLDER, "start.lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return _start(timeout)


def _start(timeout: float) -> str:
    if os.path.exists(CONF) and idle():
        return PARTITION
    for sub in ("state", "spool"):
        os.makedirs(os.path.join(FOLDER, sub), exist_ok=True)
    host = socket.gethostname()
    with open(CONF, "w") as f:
        f.write(config_text(host, os.cpu_count() or 1, FOLDER))
    if not os.path.exists(SYSTEM_CONF) or os.path.islink(SYSTEM_CONF):
        os.makedirs(os.path.dirname(SYSTEM_CONF), exist_ok=True)
        if os.path.islink(SYSTEM_CONF):
            os.remove(SYSTEM_CONF)
        os.symlink(CONF, SYSTEM_CONF)
    key = "/etc/munge/munge.key"
    if not os.path.exists(key):
        _run(["mungekey", "-c", "-f", "-k", key], check=True)
        shutil.chown(key, "munge", "munge")
        os.chmod(key, 0o400)
    if _run(["pgrep", "-x", "munged"]).returncode != 0:
        os.makedirs("/run/munge", exist_ok=True)
        shutil.chown("/run/munge", "munge", "munge")
        _run(["runuser", "-u", "munge", "--", "/usr/sbin/munged", "--force"], check=True)   # --force: a stale socket of a killed munged
    env = dict(os.environ, SLURM_CONF=CONF)
    for daemon in ("slurmctld", "slurmd"):
        if _run(["pgrep", "-x", daemon]).returncode != 0:
            proc = _run([f"/usr/sbin/{daemon}", "-f", CONF], env=env)
            if proc.returncode != 0:
                raise SlurmLocalError(f"{daemon} did not start: {proc.stderr.strip()[-500:]}")
    deadline = time.time() + timeout
    while time.time() < deadline:
        if idle():
            return PARTITION
        time.sleep(1)
    raise SlurmLocalError(f"the local node did not come up within {timeout:.0f} s; see {FOLDER}/slurmctld.log")


def main() -> int:
    try:
        print(start())
    except (SlurmLocalError, subprocess.CalledProcessError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
