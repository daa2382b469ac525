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

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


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


# The model a record comes from.  Bump it whenever the law, a scene or a measurement changes what
# a lab test reports; analyses refuse to mix records of different versions.
#   1  (records without the field) bonds broken in tension erased, platens 0.75 x a bond's kn,
#      stop at the first 5 % drop, E and ν up to the first broken bond
#   2  broken flat joints kept (analysis.model.flatjoint), platens 100 x, stop rule confirmed past the
#      peak, initial window to 0.2 % broken bonds, E_gauge / E50 / ν50, free-sided DTT grips
#   3  a broken interface found closed again is seated where it was found (and a freshly broken one
#      keeps the force its pair carries), instead of pushing back at once from u_n0: the bond keeper's
#      lag no longer creates energy (version 2 blew up at keeper periods of 20 and 30 steps, and once
#      at 10, regression set098)
MODEL_VERSION = 3
OLD_MODEL_VERSION = 1   # what a record without ``model_version`` is


class MixedModelVersions(ValueError):
    """Records of more than one model version were given to one analysis."""


def model_version(record: dict) -> int:
    value = record.get("model_version")
    try:
        return OLD_MODEL_VERSION if value is None or value != value else int(value)
    except (TypeError, ValueError):
        return OLD_MODEL_VERSION


def require_one_version(rows, names=None) -> int:
    """The one model version of ``rows`` (records as dicts, or a DataFrame of them); raise
    MixedModelVersions naming the records not of the newest version when there are several.

    ``names``: how to name each record (default its ``job`` column, else its position)."""
    if hasattr(rows, "to_dict"):
        rows = rows.to_dict("records")
    rows = list(rows)
    versions = [model_version(r) for r in rows]
    if len(set(versions)) <= 1:
        return versions[0] if versions else MODEL_VERSION
    newest = max(versions)
    stale = [(names[k] if names is not None else r.get("job", k), v)
             for k, (r, v) in enumerate(zip(rows, versions)) if v != newest]
    shown = ", ".join(f"{n} (v{v})" for n, v in stale[:8]) + (" ..." if len(stale) > 8 else "")
    raise MixedModelVersions(
        f"records of model versions {sorted(set(versions))} cannot be analysed together: "
        f"{len(stale)} of {len(rows)} are older than v{newest}: {shown}; delete the stale records "
        f"and re-run them with the current scenes (the campaign target resumes with exactly those)")


def differing_inputs(record: dict, inputs: dict, missing_differs: bool = False) -> list:
    """The keys of ``inputs`` whose values ``record`` ran with differently (numbers to 1e-9 relative,
    anything else as text without quotes).  An input the record does not keep counts as differing
    only with ``missing_differs`` (a calibration asks for inputs every verification record keeps; a
    campaign table may carry inputs an older scene did not write back)."""
    out = []
    for key, wanted in inputs.items():
        if key not in record:
            if missing_differs:
                out.append(key)
            continue
        value = record[key]
        try:
            same = math.isclose(float(wanted), float(value), rel_tol=1e-9, abs_tol=1e-12)
        except (TypeError, ValueError):
            same = str(wanted).strip("'\"") == str(value)
        if not same:
            out.append(key)
    return out


# a lab test's name in its record -> its inputs' name in analysis.model.parameters
SCENE_TESTS = {"uniaxial_compression": "ucs", "direct_tension": "dtt", "confined_compression": "biaxial",
               "brazilian": "brazilian"}


def stale_inputs(record: dict, inputs: dict, missing_differs: bool = False) -> list:
    """The inputs a scene given only ``inputs`` runs with today (``inputs`` over the current defaults
    of the record's test) that ``record`` ran with differently.  A record keeps every input it ran
    with, so a changed loading default makes stale exactly the records it changes, without a new
    model version: the model is the same, and records of explicit settings stay current.  A record with a failure
    picture (OUTPUT_ONLY) is not stale for a job that asks for none.
    ``missing_differs`` as in ``differing_inputs``, for ``inputs`` only (a default the record does
    not keep is an input its scene did not have then)."""
    from analysis.model import parameters
    test = SCENE_TESTS.get(record.get("test"))
    defaults = {k: v for k, v in parameters.defaults(test).items() if k not in inputs} if test else {}
    wanted = {**defaults, **inputs}
    return not_given(record, wanted, differing_inputs(record, inputs, missing_differs)
                     + differing_inputs(record, defaults))


# inputs that change what a run writes beside its record, not what it simulates (the failure picture
# is drawn after the test has ended): a record made with more of them serves a job asking for less
OUTPUT_ONLY = ("PICTURE",)


def not_given(record: dict, wanted: dict, keys: list) -> list:
    """Those of ``keys`` (inputs ``record`` ran otherwise than ``wanted``) that it does not make up
    for: all but an OUTPUT_ONLY input it gives at least."""
    return [k for k in keys if not (k in OUTPUT_ONLY and k in record and at_least(record[k], wanted[k]))]


def at_least(have, wanted) -> bool:
    """Whether an OUTPUT_ONLY input ``have`` gives at least what ``wanted`` asks (1 ≥ 0)."""
    try:
        return float(have) >= float(wanted)
    except (TypeError, ValueError):
        return False


def loading_defaults(tests=None) -> dict:
    """The lab tests' loading defaults of today (``analysis.model.parameters.TEST_DEFAULTS``), as
    a result made from lab tests (a calibration, an envelope) keeps them: of ``tests`` only when
    given (the tests it ran, so that it does not carry the stamp of a test it never ran)."""
    from analysis.model import parameters
    kept = json.loads(json.dumps(parameters.TEST_DEFAULTS))
    return kept if tests is None else {t: kept[t] for t in sorted(tests) if t in kept}


# the lab test (TEST_DEFAULTS key) behind each kind of run a calibration counts (simulations_by_kind)
KIND_TEST = {"ucs": "ucs", "elastic": "ucs", "dtt": "dtt", "brazilian": "brazilian", "confined": "biaxial"}


def loading_tests(result: dict) -> set | None:
    """The lab tests whose loading a result rests on: a calibration's kinds of run, an envelope's
    confined test; None when it does not say (then every test's defaults count)."""
    kinds = result.get("simulations_by_kind")
    if kinds:
        return {KIND_TEST.get(k, k) for k in kinds}
    if "sigma3_MPa" in result:
        return {"biaxial"}
    return None


def decided(chosen: dict | None) -> bool:
    """Whether a study's chosen.json (as a dict) is a decision: made on its complete campaign and of
    the current model version (the loading defaults', the w/d check's; a partial one is a progress note)."""
    return bool(chosen) and chosen.get("model_version") == MODEL_VERSION \
        and bool((chosen.get("campaign") or {}).get("complete"))


def current(result: dict) -> bool:
    """Whether a result made from lab tests is of the current model version and, when it keeps
    them, of today's loading defaults for the tests it ran (a changed default makes it stale as it
    makes its records; a four-property calibration does not rest on the confined test's loading,
    session 40: the confined test's inertia scaling would have sent all five rocks to be recalibrated)."""
    if model_version(result) != MODEL_VERSION:
        return False
    kept = result.get("loading_defaults")
    if kept is None:
        return True
    now = loading_defaults()
    tests = loading_tests(result) or set(now) | set(kept)
    return all(kept.get(t) == now.get(t) for t in tests)


def read_runs(path: str):
    """A campaign's runs.csv as a DataFrame, refused (MixedModelVersions) if it mixes model versions."""
    import pandas as pd
    runs = pd.read_csv(path)
    require_one_version(runs)
    return runs


# how a lab test that never saw its stress fall past STOP_FRACTION of the peak is marked: it
# stopped at MAX_STRAIN, so its "peak" is a lower bound on the strength
NO_PEAK = "max_strain"


def peak_found(stopped_by) -> bool:
    return stopped_by != NO_PEAK


# a test whose kinetic energy exceeded the platens' work before its peak gained energy the loading
# did not give it (the 305 compression records of model version 2: median 8e-4, 99 % below 1): it
# blew up, and its peak is not a strength
KE_OVER_WORK_LIMIT = 1.0


def quasi_static(max_ke_over_work_prepeak) -> bool:
    """Whether a test stayed quasi-static up to its peak (True where the record has no such value)."""
    try:
        return not float(max_ke_over_work_prepeak) > KE_OVER_WORK_LIMIT
    except (TypeError, ValueError):
        return True


def curve_path(record_path: str) -> str:
    root, _ = os.path.splitext(record_path)
    return root + "_curve.csv"


def clean(value):
    """``value`` with every NaN or infinite float replaced by None (JSON has neither)."""
    return _clean(value)


def _clean(value):
    """JSON has no NaN/inf: store them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


# significant digits of a fit's numbers in an analysis output: the last bits of a least-squares
# solution differ between CPUs (BLAS kernels), and a committed output must regenerate byte-identical
# on any machine; ten digits are far below any quantity's uncertainty
FIT_DIGITS = 10


def fit_json(value, digits: int = FIT_DIGITS) -> str:
    """JSON text of an analysis output with every float rounded to ``digits`` significant digits
    (NaN and infinities as null), keys sorted."""
    return json.dumps(steady(_clean(value), digits), indent=1, sort_keys=True) + "\n"


def steady(value, digits: int = FIT_DIGITS):
    """``value`` as a figure should draw it: every float (in dicts, lists, numpy arrays, pandas
    frames) rounded to ``digits`` significant digits, NaN kept. A fit's last bits move autoscaled
    axes by a pixel from one CPU to another (the regression's figures on an AMD machine), and the
    committed PNG must regenerate byte-identical."""
    import numpy as np
    import pandas as pd
    if isinstance(value, (float, np.floating)):
        return float(f"{value:.{digits}g}") if math.isfinite(value) else float(value)
    if isinstance(value, dict):
        return {k: steady(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(steady(v, digits) for v in value)
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return np.vectorize(lambda v: steady(float(v), digits), otypes=[float])(value) if value.size else value
    if isinstance(value, pd.DataFrame):
        out = value.copy()
        for col in out.columns:
            if out[col].dtype.kind == "f":
                out[col] = steady(out[col].to_numpy(), digits)
        return out
    if isinstance(value, pd.Series) and value.dtype.kind == "f":
        return pd.Series(steady(value.to_numpy(), digits), index=value.index, name=value.name)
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
