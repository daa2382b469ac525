"""Every complete study's committed outputs are what its make target makes from the committed
records: in a copy of the repository, the target's campaigns (all done, so they only collect
runs.csv) and its analysis are run again and every file of the study's folder must come out
byte-identical (issue 16: git status clean after each study target on a clean clone).  A study
whose campaign is still running is skipped; it is covered once it is complete."""
import os
import re
import shutil
import subprocess
import sys

import pytest

from analysis.campaign import campaign_runner, records

REPO = records.REPO
# make target -> the results folder its analysis writes
STUDY_TARGETS = {"cost-accuracy": "cost_accuracy", "brazilian-rate": "brazilian_rate", "biaxial-cost": "biaxial_cost",
                 "model-change": "model_change", "stop-rule": "stop_rule", "g0-rule": "g0_rule", "carving": "carving",
                 "crack-thresholds": "crack_thresholds",
                 "sensitivity": "sensitivity", "wd-sweep": "wd_sweep", "regression": "regression",
                 "bts-ratio": "bts_ratio", "envelope-sweep": "envelope_sweep",
                 "envelope-resolution": "envelope_resolution"}


def target_recipe(target: str) -> tuple[list[str], list[str]]:
    """The campaign tables a make target runs and its analysis command (python -m ... args), read
    from the Makefile itself so that the test follows the target."""
    text = open(os.path.join(REPO, "Makefile")).read()
    block = re.search(rf"^{re.escape(target)}:.*\n((?:\t.*\n)+)", text, re.M)
    assert block, f"no make target {target}"
    tables = re.findall(r"(campaigns/\w+\.table)", block.group(1))
    analysis = [line for line in block.group(1).splitlines() if "$(PY) -m analysis." in line and "campaign_runner" not in line]
    assert len(analysis) == 1, f"{target}: expected one analysis line, found {analysis}"
    return tables, analysis[0].split("$(PY)", 1)[1].split()


def complete(tables) -> bool:
    return all(campaign_runner.finished(row) for t in tables for row in campaign_runner.read_table(os.path.join(REPO, t)))


@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    root = tmp_path_factory.mktemp("regeneration") / "repo"
    shutil.copytree(REPO, root, ignore=shutil.ignore_patterns(".git", "cache", "__pycache__", "*.pyc"))
    return root


def files_under(folder):
    return sorted(os.path.relpath(os.path.join(d, f), folder) for d, _, names in os.walk(folder) for f in names
                  if "records" not in os.path.relpath(d, folder).split(os.sep))


@pytest.mark.parametrize("target", list(STUDY_TARGETS))
def test_a_complete_study_regenerates_its_outputs_byte_identical(copy, target):
    tables, analysis = target_recipe(target)
    if not complete(tables):
        pytest.skip(f"{target}: its campaign is not complete on the current model")
    env = dict(os.environ, FJM_CACHE_DIR=str(copy / "cache" / "specimens"))
    for table in tables:
        subprocess.run([sys.executable, "-m", "analysis.campaign.campaign_runner", table], cwd=copy, env=env,
                       check=True, capture_output=True)
    subprocess.run([sys.executable] + analysis, cwd=copy, env=env, check=True, capture_output=True)
    assert_same_outputs(copy, STUDY_TARGETS[target], target)


def assert_same_outputs(copy, folder, what):
    """The copy's results/<folder> holds the very files committed, byte for byte."""
    ours, theirs = os.path.join(REPO, "results", folder), os.path.join(copy, "results", folder)
    assert files_under(theirs) == files_under(ours), f"{what} made other files than are committed"
    changed = [f for f in files_under(ours)
               if open(os.path.join(ours, f), "rb").read() != open(os.path.join(theirs, f), "rb").read()]
    assert not changed, f"{what} regenerates these differently: {changed}"


def rock_names():
    import csv
    with open(os.path.join(REPO, "campaigns", "rocks.csv"), newline="") as f:
        return [row["name"] for row in csv.DictReader(f)]


def current(path) -> bool:
    return os.path.exists(path) and records.model_version(records.read(path)) == records.MODEL_VERSION


def table_complete(name) -> bool:
    path = os.path.join(REPO, "campaigns", f"{name}.table")
    return os.path.exists(path) and complete([os.path.relpath(path, REPO)])


# what is made from the calibrated rocks, by a command of its own: (command, results folder, whether
# its inputs are committed and complete on the current model)
ROCK_OUTPUTS = {
    "validate": (["-m", "analysis.calibration.validation"], "calibration",
                 lambda: all(current(os.path.join(REPO, "results", "calibration", f"{r}.json")) for r in rock_names())),
    "bts-rocks": (["-m", "analysis.studies.bts_rocks", "FIT_ONLY=1"], "bts_rocks", lambda: table_complete("bts_rocks")),
    **{f"envelope-{r}": (["-m", "analysis.studies.envelope_study", f"ROCK={r}", "FIT_ONLY=1"], "envelope",
                         lambda r=r: current(os.path.join(REPO, "results", "envelope", f"{r}.json"))
                         and table_complete(f"envelope_{r}"))
       for r in rock_names()},
}


@pytest.mark.parametrize("output", list(ROCK_OUTPUTS))
def test_what_is_made_from_the_calibrated_rocks_regenerates_byte_identical(copy, output):
    """make validate's tables and report, each rock's envelope and the rocks' Brazilian tests, from
    their committed records (FIT_ONLY: nothing runs); skipped until they are of the current model."""
    command, folder, ready = ROCK_OUTPUTS[output]
    if not ready():
        pytest.skip(f"{output}: not made on the current model yet")
    env = dict(os.environ, FJM_CACHE_DIR=str(copy / "cache" / "specimens"))
    subprocess.run([sys.executable] + command, cwd=copy, env=env, check=True, capture_output=True)
    assert_same_outputs(copy, folder, output)


def test_a_fit_s_output_does_not_depend_on_the_last_bits_of_its_least_squares_solution():
    """Two CPUs' BLAS kernels give the same fit to within ~1e-14 (relative), more for a coefficient that
    is nearly zero by cancellation; the committed JSON must be the same text for both."""
    ours = {"value": 0.992372369944339, "tan_phi_b": 1.0840602166549401e-05, "F": 0.0014564595136268967,
            "ci95": [0.8258603886993596, 1.1588843511893183], "missing": float("nan"), "n": 42}
    theirs = {"value": 0.9923723699443393, "tan_phi_b": 1.0840602166819364e-05, "F": 0.0014564595136195135,
              "ci95": [0.82586038869936, 1.1588843511893185], "missing": float("nan"), "n": 42}
    assert records.fit_json(ours) == records.fit_json(theirs)
    back = __import__("json").loads(records.fit_json(ours))
    assert back["value"] == 0.9923723699 and back["missing"] is None and back["n"] == 42


def test_the_regression_design_study_regenerates_from_the_committed_runs_it_reads(copy):
    """`make regression-design` reads the last complete regression campaign, committed beside the
    current one (results/regression/model_v2/runs.csv): its table and report come out the same."""
    subprocess.run([sys.executable, "-m", "analysis.studies.regression_design"], cwd=copy, check=True,
                   capture_output=True)
    assert_same_outputs(copy, "regression_design", "make regression-design")
