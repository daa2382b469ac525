"""The Makefile's PLAN=1 contract: on any target that runs simulations, nothing runs and nothing is
written (make's dry run, `make -n`, shows what each target would do; no YADE)."""
import os
import re
import subprocess

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# targets that run no simulation (installing, testing, analysing committed records, pricing)
NO_SIMULATION = {"setup", "test", "clean-cache", "slurm-local", "findings", "campaign-costs", "planner-fit",
                 "results-summary", "regression-design"}
# what a target needs besides PLAN=1 to get past its own checks
NEEDS = {"campaigns": ["TABLES=carving", "FILL=wd_sweep"]}


def phony_targets() -> list:
    text = open(os.path.join(REPO, "Makefile")).read().replace("\\\n", " ")
    return re.search(r"^\.PHONY:(.*)$", text, re.M).group(1).split()


def dry_run(target: str, *args) -> list:
    """The shell commands ``make -n`` would run (continuation lines joined), the setup step's left out."""
    out = subprocess.run(["make", "-n", "-s", target, *args], cwd=REPO, capture_output=True, text=True, check=True).stdout
    commands = out.replace("\\\n", " ").splitlines()
    return [c.strip() for c in commands if c.strip() and "apt-get" not in c]


def safe_under_plan(command: str) -> bool:
    return (command.startswith('echo "PLAN=1: skipped')          # the command after `||` does not run
            or ("campaign_runner" in command and "--estimate" in command)
            or "PLAN='1'" in command                               # the module prints its plan and returns
            or "analysis.model.parameters" in command              # the inputs' check (bad input refused)
            or command.startswith("if [ '1' != 1 ]")
            or command.startswith("if [ -z 'carving' ]")           # make campaigns' TABLES check
            or "analysis.campaign.executors.slurm_local" in command)   # an install step, as setup


@pytest.mark.parametrize("target", sorted(set(phony_targets()) - NO_SIMULATION))
def test_plan_runs_no_simulation_and_writes_nothing(target):
    commands = dry_run(target, "PLAN=1", *NEEDS.get(target, []))
    assert commands, target
    unsafe = [c for c in commands if not safe_under_plan(c)]
    assert not unsafe, f"make {target} PLAN=1 would run: {unsafe}"


def test_without_plan_the_same_targets_run_their_simulations_and_analyses():
    sensitivity = dry_run("sensitivity")
    assert not any("--estimate" in c for c in sensitivity)
    assert any(c.startswith("/usr/bin/python3 -m analysis.studies.sensitivity") for c in sensitivity)
    assert any("yade_scripts/uniaxial_compression.py" in c and not c.startswith("echo") for c in dry_run("ucs"))


def test_plan_on_a_campaign_prices_what_it_has_left():
    out = subprocess.run(["make", "-s", "bts-ratio", "PLAN=1"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    assert re.search(r"bts_ratio: \d+ of 42 jobs done, \d+ to run: about [\d.]+ core-hours", out)
    assert "PLAN=1: skipped" in out
