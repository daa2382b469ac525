"""A job whose simulation another campaign has already run is copied, not run again.

Several studies share runs: the sensitivity's base DTT is a seed of the BTS/TS study's base, the
g0 study's w/d 20 and 30 runs are the w/d sweep's, the stop-rule study's w/d 10 runs too.  A run is
determined by its scene, its inputs (every default filled in) and the model version: the specimen
is made from its seed and one yade thread runs the same steps (two records of one DTT made at
different commits, with and without a picture, have the same steps and strength to the last digit).
So a record of the current model version whose scene and inputs equal a job's is that job's record;
the runner copies it (record, curve and picture) with ``copied_from`` naming the run it came from,
instead of spending the core-time again.

Only the failure picture may differ (``records.OUTPUT_ONLY``): it is drawn after the test ends, so a
record with a picture serves a job that asks for none, and not the other way round.
"""
from __future__ import annotations

import glob
import json
import os
import shutil

from analysis.campaign import records
from analysis.lab import failure_picture
from analysis.model import parameters

RESULTS = os.path.join(records.REPO, "results")
# the lab-test scenes whose records can stand for each other (a scene's record names it in ``test``)
LAB_SCENES = tuple(f"{scene}.py" for scene in records.SCENE_TESTS)


def scene_of(script: str) -> str | None:
    """A table's !SCRIPT as the scene name its records carry in ``test``, None if not a lab test."""
    base = os.path.basename(script.strip("'\""))
    return base[:-len(".py")] if base in LAB_SCENES else None


def job_inputs(row: dict) -> dict:
    """Every input a table row runs with: its own over its test's current defaults."""
    scene = scene_of(row["!SCRIPT"])
    own = {k: v for k, v in row.items() if k not in ("description", "!SCRIPT", "OUT") and not k.startswith("_")}
    return {**parameters.defaults(records.SCENE_TESTS[scene]), **own}


def _differing(have: dict, wanted: dict) -> list:
    """The inputs of ``wanted`` that ``have`` lacks or holds otherwise, but for an OUTPUT_ONLY one
    that ``have`` gives at least."""
    return records.not_given(have, wanted, records.differing_inputs(have, wanted, missing_differs=True))


def serves(record: dict, row: dict) -> bool:
    """Whether ``record`` is the run ``row`` asks for: a lab test of the row's scene at the current
    model version that ran every one of the row's inputs (defaults filled in) with the same value,
    a picture where the row asks for one."""
    scene = scene_of(row["!SCRIPT"])
    if scene is None or record.get("test") != scene or records.model_version(record) != records.MODEL_VERSION:
        return False
    return not _differing(record, job_inputs(row))


def same_run(row: dict, other: dict) -> bool:
    """Whether the job ``other`` (running, say) will write a record that serves ``row``."""
    if scene_of(row["!SCRIPT"]) is None or scene_of(row["!SCRIPT"]) != scene_of(other["!SCRIPT"]):
        return False
    mine, theirs = job_inputs(row), job_inputs(other)
    return set(mine) == set(theirs) and not _differing(theirs, mine)


# the single tests ``make ucs`` and ``make dtt`` leave at their default OUT (the Table 4 base, w/d 45,
# seed 1, with a picture): the w/d sweep's ucs_wd45_seed1 is the same run
SINGLE_TEST_FOLDERS = ("ucs", "dtt")
# the calibrations' verification runs: an envelope calibration's last confined tests (σ3 = 0, 0.25 and
# 0.5 x the target UCS at w/d 20, the calibrated micro-parameters) are three of the five levels of that
# rock's `make envelope`.  Their curves and pictures are not committed (.gitignore): on a clone such a
# record serves no job (``files_present``), and the job runs.
VERIFICATION = os.path.join("calibration", "verification")


def candidates(folders: list) -> list:
    """(path, record) of every record of the current model version in ``folders`` (and in the
    campaigns' record folders under RESULTS, and the single tests' folders)."""
    paths = set(glob.glob(os.path.join(RESULTS, "*", "records", "*.json")))
    paths.update(glob.glob(os.path.join(RESULTS, VERIFICATION, "**", "*.json"), recursive=True))
    for folder in SINGLE_TEST_FOLDERS:
        paths.update(glob.glob(os.path.join(RESULTS, folder, "*.json")))
    for folder in folders:
        paths.update(glob.glob(os.path.join(folder, "*.json")))
    found = []
    for path in sorted(paths):
        try:
            rec = records.read(path)
        except (OSError, ValueError):       # being written by a job right now (it renames when done)
            continue
        if isinstance(rec, dict) and records.model_version(rec) == records.MODEL_VERSION \
                and rec.get("test") in records.SCENE_TESTS:
            found.append((os.path.abspath(path), rec))
    return found


def files_present(path: str, record: dict) -> bool:
    """Whether the curve and picture a record names lie beside it (a copy takes them along)."""
    folder = os.path.dirname(os.path.abspath(path))
    return all(os.path.exists(os.path.join(folder, record[k])) for k in ("curve_csv", "picture_png") if record.get(k))


def donor_for(row: dict, target: str, donors: list):
    """The first (path, record) of ``donors`` that serves ``row``, other than its own record, with its
    curve and picture at hand."""
    return next(((p, r) for p, r in donors if p != os.path.abspath(target) and serves(r, row)
                 and files_present(p, r)), None)


def _copy_file(source: str, target: str):
    tmp = target + ".tmp"
    shutil.copyfile(source, tmp)
    os.replace(tmp, target)


def copy(donor_path: str, donor: dict, target: str) -> dict:
    """Copy a record to ``target`` with its curve and picture (each atomically, the record last, so
    that a record that exists is complete); the copy names its origin in ``copied_from`` (the first
    run, relative to the repository when it lies in it).  A curve or picture the donor names but has
    not at hand (a calibration's verification run on a clone: only its record is committed) is not
    copied; the copy names it as the donor does, as absent."""
    folder = os.path.dirname(os.path.abspath(donor_path))
    os.makedirs(os.path.dirname(os.path.abspath(target)), exist_ok=True)
    copied = dict(donor)
    for key, path_of in (("curve_csv", records.curve_path), ("picture_png", failure_picture.picture_path)):
        if donor.get(key):
            copied[key] = os.path.basename(path_of(target))
            if os.path.exists(os.path.join(folder, donor[key])):
                _copy_file(os.path.join(folder, donor[key]), path_of(target))
    origin = os.path.abspath(donor_path)
    copied["copied_from"] = donor.get("copied_from") or (
        os.path.relpath(origin, records.REPO) if origin.startswith(records.REPO + os.sep) else origin)
    tmp = target + ".tmp"
    with open(tmp, "w") as f:
        json.dump(copied, f, indent=1, sort_keys=False)
        f.write("\n")
    os.replace(tmp, target)
    return copied


def copy_identical(rows: list, target_of, donors: list, echo=print) -> list:
    """Copy onto each of ``rows`` (jobs still to run) a donor that serves it; returns the rows copied.
    A copy joins the donors, so two identical jobs waiting in two campaigns both take the first run."""
    done = []
    for row in rows:
        found = donor_for(row, target_of(row), donors)
        if found is None:
            continue
        copied = copy(*found, target_of(row))
        donors.append((os.path.abspath(target_of(row)), copied))
        done.append(row)
        echo(f"{row['description']}: the same run as {copied['copied_from']} (model version "
             f"{records.MODEL_VERSION}, same scene and inputs): copied, not run again")
    return done
