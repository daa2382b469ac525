"""What SLURM costs per job against yade-batch, on one small campaign run both ways in one call.

    /usr/bin/python3 -m analysis.studies.benchmark_executors [JOBS_PER_SIDE] [WD]     (make benchmark-executors)

Runs the same tiny campaign (UCS tests and DTTs at w/d WD, default 8, on different seeds) with the
local executor (yade-batch, two at a time) and with the SLURM one (one job array on the cluster
``sinfo`` shows, e.g. ``make slurm-local``), prints both wall times, the overhead per job, and
whether the records are the same numbers (everything but provenance: wall time, host, commit).
Nothing is written under results/ (the records go to a temporary folder).
"""
from __future__ import annotations

import os
import sys
import tempfile
import time

from analysis.campaign import campaign_runner as cr
from analysis.campaign import records
from analysis.campaign.executors import slurm as sx

PROVENANCE = {"wall_time_s", "host", "threads", "git_commit", "bond_keeper_time_s", "curve_csv", "picture_png",
              "specimen_from_cache"}


def jobs(folder: str, n: int, wd: float) -> list[dict]:
    out = []
    for k in range(n):
        scene, tag = cr.SCENES[k % 2], ("ucs", "dtt")[k % 2]
        name = f"{tag}_seed{k // 2 + 1}"
        out.append({"description": name, "!SCRIPT": scene, "OUT": os.path.join(folder, name + ".json"),
                    "WD": wd, "SEED": k // 2 + 1, "PICTURE": 0})
    return out


def main(argv=None) -> int:
    argv = argv if argv is not None else sys.argv[1:]
    n = int(argv[0]) if argv else 8
    wd = float(argv[1]) if len(argv) > 1 else 8.0
    with tempfile.TemporaryDirectory() as tmp:
        os.environ.setdefault("FJM_CACHE_DIR", os.path.join(tmp, "specimens"))
        warm = jobs(os.path.join(tmp, "warm"), n, wd)       # builds the packings once, outside the timing
        cr.write_table(os.path.join(tmp, "warm.table"), warm)
        cr.run(os.path.join(tmp, "warm.table"), jobs=2, collect_to=os.path.join(tmp, "warm.csv"), echo=lambda s: None)
        times = {}
        for executor in ("local", "slurm"):
            table = os.path.join(tmp, f"{executor}.table")
            cr.write_table(table, jobs(os.path.join(tmp, executor), n, wd))
            start = time.time()
            summary = cr.run(table, jobs=2, collect_to=os.path.join(tmp, f"{executor}.csv"), echo=lambda s: None,
                             executor=executor, slurm=sx.SlurmOptions(poll_s=0.5,
                                                                      env={"FJM_CACHE_DIR": os.environ["FJM_CACHE_DIR"]}))
            times[executor] = time.time() - start
            if summary["failed"]:
                print(f"error: {executor} jobs failed: {summary['failed']}", file=sys.stderr)
                return 1
        same = all({k: v for k, v in records.read(a["OUT"]).items() if k not in PROVENANCE}
                   == {k: v for k, v in records.read(a["OUT"].replace("/local/", "/slurm/")).items()
                       if k not in PROVENANCE}
                   for a in jobs(os.path.join(tmp, "local"), n, wd))
        scene_s = sum(records.read(a["OUT"])["wall_time_s"] for a in jobs(os.path.join(tmp, "local"), n, wd))
    print(f"{n} jobs at w/d {wd:g} (scenes' own time {scene_s:.1f} s summed), two at a time:")
    print(f"  yade-batch: {times['local']:.1f} s   SLURM array: {times['slurm']:.1f} s")
    print(f"  SLURM overhead: {(times['slurm'] - times['local']) / n:+.2f} s per job "
          f"({times['slurm'] / times['local']:.2f} x the local wall time)")
    print(f"  records identical (all but provenance): {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
