"""make validate's first step: every rock calibrated, all at once on shared cores (no YADE: stand-in commands)."""
import os
import sys
import time

import pytest

from analysis.calibration import calibrate_all as ca
from analysis.campaign import core_slots


class StampingStandIn:
    """A stand-in calibration command that stamps when each rock started and ended (and runs ``then``
    after), noting the workers it was given."""

    def __init__(self, folder, seconds, then=lambda rock: ""):
        self.stamps, self.seconds, self.then, self.workers = folder / "stamps", seconds, then, {}
        self.stamps.mkdir()

    def __call__(self, rock, n):
        self.workers[rock] = n
        code = (f"import time,sys,os; open(r'{self.stamps}/{rock}.start','w').write(repr(time.time())); "
                f"open(r'{self.stamps}/{rock}.env','w').write(os.environ.get('{core_slots.SHARED_CORES}', '') + ' ' "
                f"+ os.environ.get('{core_slots.CORE_RANK}', '')); "
                f"time.sleep({self.seconds}); open(r'{self.stamps}/{rock}.end','w').write(repr(time.time())); "
                + self.then(rock))
        return [sys.executable, "-c", code]

    def cores(self, rock):
        return (self.stamps / f"{rock}.env").read_text()

    def when(self):
        return {r: (float((self.stamps / f"{r}.start").read_text()), float((self.stamps / f"{r}.end").read_text()))
                for r in self.workers}


def test_rocks_start_at_once_on_shared_cores_in_their_order_and_a_failure_is_named(tmp_path):
    # says what a calibration says, fails for "coal"
    stand_in = StampingStandIn(tmp_path, 0.6, lambda rock: (
        f"print('iteration 0'); print('{rock}: converged after 1 full iteration(s)'); print('UCS 1 2 3'); "
        f"sys.exit(1 if '{rock}' == 'coal' else 0)"))
    said = []
    failed, stopped = ca.run_all(["granite", "sandstone", "coal"], 2, stand_in, str(tmp_path / "logs"),
                                 echo=said.append, poll_s=0.05, cores_dir=str(tmp_path / "cores"))
    assert failed == ["coal"] and stopped == []
    assert stand_in.workers == {"granite": 2, "sandstone": 2, "coal": 2}     # each may use every core...
    # ... of the two they share, the first rock in the order first
    assert [stand_in.cores(r) for r in ("granite", "sandstone", "coal")] == [f"2:{tmp_path / 'cores'} {i}" for i in range(3)]
    when = stand_in.when()
    assert max(s for s, _ in when.values()) < min(e for _, e in when.values())      # all at once
    assert "granite: granite: converged after 1 full iteration(s)" in said
    assert any(s.startswith("coal: FAILED (exit 1)") for s in said)
    log = (tmp_path / "logs" / "granite.log").read_text().splitlines()
    assert len(log) == 4 and log[0].startswith("=== ") and " granite: " in log[0]    # the call, then its output
    # a second call (a resumed calibration) appends to the log
    ca.run_all(["granite"], 2, stand_in, str(tmp_path / "logs"), echo=said.append, poll_s=0.05)
    assert (tmp_path / "logs" / "granite.log").read_text().splitlines()[:4] == log
    # each rock's place in line was held from before any started until it ended (these ask for no core)
    assert os.listdir(tmp_path / "cores" / "waiting") == []


def test_a_deadline_stops_rocks_without_failing_them_and_starts_none_after_it(tmp_path):
    """FINISH_BY: a calibration that stops for it (exit 3) is named as stopped, not failed, and (one
    rock after the other, as on SLURM) no rock starts once the deadline has passed; the deadline
    reaches every rock as one instant."""
    from analysis.calibration.calibrate_rock import DEADLINE_EXIT
    started = []

    def stand_in(rock, n):
        started.append(rock)
        code = (f"import time,sys; time.sleep(0.4); print('{rock}: stopped for the deadline'); "
                f"sys.exit({DEADLINE_EXIT} if '{rock}' == 'granite' else 0)")
        return [sys.executable, "-c", code]
    said = []
    failed, stopped = ca.run_all(["granite", "sandstone", "coal"], 2, stand_in, str(tmp_path / "logs"),
                                 echo=said.append, poll_s=0.05, finish_by=time.time() + 0.2)
    assert failed == [] and started == ["granite"]
    assert sorted(stopped) == ["coal", "granite", "sandstone"]
    cmd = ca.command("granite", 1, {"FINISH_BY": "1893456000"})
    assert cmd[-1] == "FINISH_BY=1893456000"


def test_a_calibration_is_told_its_workers_and_the_slurm_options_pass_on():
    cmd = ca.command("granite", 1, {"EXECUTOR": "slurm", "PARTITION": "p", "JOBS": "2"})
    assert cmd[-5:] == ["ROCK=granite", "JOBS=1", "REUSE=1", "EXECUTOR=slurm", "PARTITION=p"]
    assert "granite" in ca.rock_names() and len(ca.rock_names()) == 5


def test_bad_input_is_refused_naming_the_parameter(capsys):
    assert ca.main(["JOBS=0"]) == 2 and "JOBS=0" in capsys.readouterr().err
    assert ca.main(["ROCKSS=x"]) == 2 and "unknown option ROCKSS" in capsys.readouterr().err
    assert ca.main(["ROCKS=granite,basalt"]) == 2
    assert "ROCKS: 'basalt' is not in campaigns/rocks.csv (its rocks: granite, sandstone" in capsys.readouterr().err


def test_the_longest_rock_goes_first():
    costs = {"granite": 1800.0, "sandstone": 1700.0, "coal": 2400.0, "hawkesbury": 5500.0}
    assert ca.order(costs) == ["hawkesbury", "coal", "granite", "sandstone"]
    # estimated from the rock's w/d (and micro-parameters): Hawkesbury's w/d 67.5 is 3.4 times the cost
    rows = {r["name"]: r for r in ca.rock_rows()}
    ratio = ca.ucs_cost(dict(rows["granite"], name="nowhere")) / ca.ucs_cost(dict(rows["granite"], name="nowhere", WD="67.5"))
    assert abs(ratio - (45 / 67.5) ** 3) < 1e-9


def test_validate_shares_its_cores_through_a_folder_of_its_own_removed_at_the_end(monkeypatch, capsys):
    seen = {}

    def fake_run_all(rocks, jobs, make_command, log_dir, echo, finish_by, cores_dir, first_rank=0):
        seen.update(rocks=rocks, jobs=jobs, cores_dir=cores_dir, exists=os.path.isdir(cores_dir),
                    command=make_command(rocks[0], jobs), first_rank=first_rank)
        return [], []
    monkeypatch.setattr(ca, "run_all", fake_run_all)
    monkeypatch.delenv(core_slots.SHARED_CORES, raising=False)
    assert ca.main(["JOBS=2"]) == 0
    assert seen["rocks"][0] == "hawkesbury" and sorted(seen["rocks"]) == sorted(ca.rock_names())
    assert seen["exists"] and not os.path.exists(seen["cores_dir"]) and seen["first_rank"] == 0
    assert "JOBS=2" in seen["command"] and "sharing 2 cores" in capsys.readouterr().out


def test_inside_make_study_validate_shares_the_study_s_cores_and_leaves_them(monkeypatch, tmp_path):
    """make study gives its cores (shared with the campaigns beside): validate's rocks use them, from
    the rank given, and the folder stays for the study."""
    seen = {}

    def fake_run_all(rocks, jobs, make_command, log_dir, echo, finish_by, cores_dir, first_rank=0):
        seen.update(jobs=jobs, cores_dir=cores_dir, first_rank=first_rank)
        return [], []
    monkeypatch.setattr(ca, "run_all", fake_run_all)
    monkeypatch.setenv(core_slots.SHARED_CORES, f"2:{tmp_path}")
    monkeypatch.setenv(core_slots.CORE_RANK, "7")
    assert ca.main(["JOBS=2"]) == 0
    assert seen == {"jobs": 2, "cores_dir": str(tmp_path), "first_rank": 7} and tmp_path.is_dir()


def test_plan_prints_every_rock_s_plan_and_runs_nothing(monkeypatch, capsys):
    """make validate PLAN=1: each rock's calibration is asked for its plan (PLAN=1, the user's JOBS,
    no deadline), and no calibration starts."""
    asked = []

    class Done:
        returncode, stdout = 0, "a plan\n"

    def fake_subprocess_run(cmd, **kwargs):
        asked.append(cmd)
        return Done()
    monkeypatch.setattr(ca.subprocess, "run", fake_subprocess_run)
    monkeypatch.setattr(ca, "run_all", lambda *a, **k: pytest.fail("PLAN=1 started a calibration"))
    assert ca.main(["PLAN=1", "JOBS=2", "FINISH_BY=23:00"]) == 0
    assert [c[c.index("-m") + 2] for c in asked] == [f"ROCK={r}" for r in ca.rock_names()]
    assert all(c[-1] == "PLAN=1" and "JOBS=2" in c and not any(a.startswith("FINISH_BY") for a in c) for c in asked)
    assert capsys.readouterr().out.count("a plan") == len(ca.rock_names())
    assert ca.main(["PLAN=2"]) == 2 and "PLAN=2" in capsys.readouterr().err


def test_rocks_names_the_rocks_calibrated_in_their_cost_order(monkeypatch, capsys):
    seen = {}

    def fake_run_all(rocks, jobs, make_command, log_dir, echo, finish_by, cores_dir, first_rank=0):
        seen.update(rocks=rocks)
        return [], []
    monkeypatch.setattr(ca, "run_all", fake_run_all)
    monkeypatch.delenv(core_slots.SHARED_CORES, raising=False)
    assert ca.main(["ROCKS=sandstone, granite", "JOBS=2"]) == 0
    assert sorted(seen["rocks"]) == ["granite", "sandstone"]
    assert ca.chosen_rocks("", ["a", "b"]) == ["a", "b"]
