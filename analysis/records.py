"""Result records: one JSON per run (inputs, outputs, provenance) and its curve as CSV.

Both are written atomically (temporary file, then rename) and the curve first: a record that
exists is a finished run, which is what the campaign runner relies on to resume.
"""
from __future__ import annotations

import csv
import json
import math
import os
import subprocess

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def git_commit() -> str:
    try:
        sha = subprocess.run(["git", "-C", REPO, "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10).stdout.strip()
        # results/ changes as records arrive; only code and tables make a run "dirty"
        dirty = subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--untracked-files=no", "--",
                                ".", ":(exclude)results"], capture_output=True, text=True, timeout=10).stdout.strip()
        return (sha or "unknown") + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# how a lab test that never saw its stress fall past STOP_FRACTION of the peak is marked: it
# stopped at MAX_STRAIN, so its "peak" is a lower bound on the strength
NO_PEAK = "max_strain"


def peak_found(stopped_by) -> bool:
    return stopped_by != NO_PEAK


def curve_path(record_path: str) -> str:
    root, _ = os.path.splitext(record_path)
    return root + "_curve.csv"


def _clean(value):
    """JSON has no NaN/inf: store them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def write(record_path: str, record: dict, curve: list[dict]):
    """Write the curve CSV, then the record JSON, each atomically."""
    os.makedirs(os.path.dirname(os.path.abspath(record_path)), exist_ok=True)
    cpath = curve_path(record_path)
    if curve:
        tmp = cpath + ".tmp"
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(curve[0].keys()))
            writer.writeheader()
            writer.writerows(curve)
        os.replace(tmp, cpath)
    record = dict(record, curve_csv=os.path.basename(cpath) if curve else None)
    tmp = record_path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(_clean(record), f, indent=1, sort_keys=False)
        f.write("\n")
    os.replace(tmp, record_path)


def read(record_path: str) -> dict:
    with open(record_path) as f:
        return json.load(f)


def write_text(path: str, text: str):
    """Write a report atomically (a reader never sees half of it)."""
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)
