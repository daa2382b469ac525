"""make validate's first step: every rock calibrated, JOBS rocks side by side (no YADE: stand-in commands)."""
import os
import sys
import time

from analysis.calibration import calibrate_all as ca


class StampingStandIn:
    """A stand-in calibration command that stamps when each rock started and ended (and runs ``then``
    after), noting the workers it was given."""

    def __init__(self, folder, seconds, then=lambda rock: ""):
        self.stamps, self.seconds, self.then, self.workers = folder / "stamps", seconds, then, {}
        self.stamps.mkdir()

    def __call__(self, rock, n):
        self.workers[rock] = n
        code = (f"import time,sys; open(r'{self.stamps}/{rock}.start','w').write(repr(time.time())); "
                f"time.sleep({self.seconds}); open(r'{self.stamps}/{rock}.end','w').write(repr(time.time())); "
                + self.then(rock))
        return [sys.executable, "-c", code]

    def when(self):
        return {r: (float((self.stamps / f"{r}.start").read_text()), float((self.stamps / f"{r}.end").read_text()))
                for r in self.workers}


def test_rocks_run_side_by_side_and_a_failure_is_named(tmp_path):
    # says what a calibration says, fails for "coal"
    stand_in = StampingStandIn(tmp_path, 0.6, lambda rock: (
        f"print('iteration 0'); print('{rock}: converged after 1 full iteration(s)'); print('UCS 1 2 3'); "
        f"sys.exit(1 if '{rock}' == 'coal' else 0)"))
    said = []
    failed, stopped = ca.run_all(["granite", "sandstone", "coal"], 2, stand_in, str(tmp_path / "logs"),
                                 echo=said.append, poll_s=0.05)
    assert failed == ["coal"] and stopped == []
    assert stand_in.workers == {"granite": 1, "sandstone": 1, "coal": 2}     # the last one alone takes both cores
    when = stand_in.when()
    # two at a time: the first two overlap, the third starts once one of them has ended
    assert when["sandstone"][0] < when["granite"][1] and when["granite"][0] < when["sandstone"][1]
    assert when["coal"][0] >= min(when["granite"][1], when["sandstone"][1])
    assert "granite: granite: converged after 1 full iteration(s)" in said
    assert any(s.startswith("coal: FAILED (exit 1)") for s in said)
    assert (tmp_path / "logs" / "granite.log").read_text().count("\n") == 3


def test_a_deadline_stops_rocks_without_failing_them_and_starts_none_after_it(tmp_path):
    """FINISH_BY: a calibration that stops for it (exit 3) is named as stopped, not failed, and no
    rock starts once the deadline has passed; the deadline reaches every rock as one instant."""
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
    assert failed == [] and started == ["granite", "sandstone"]
    assert sorted(stopped) == ["coal", "granite"]
    cmd = ca.command("granite", 1, {"FINISH_BY": "1893456000"})
    assert cmd[-1] == "FINISH_BY=1893456000"


def test_each_local_calibration_gets_one_worker_and_the_slurm_options_pass_on():
    cmd = ca.command("granite", 1, {"EXECUTOR": "slurm", "PARTITION": "p", "JOBS": "2"})
    assert cmd[-5:] == ["ROCK=granite", "JOBS=1", "REUSE=1", "EXECUTOR=slurm", "PARTITION=p"]
    assert "granite" in ca.rock_names() and len(ca.rock_names()) == 5


def test_bad_input_is_refused_naming_the_parameter(capsys):
    assert ca.main(["JOBS=0"]) == 2 and "JOBS=0" in capsys.readouterr().err
    assert ca.main(["ROCKS=x"]) == 2 and "unknown option ROCKS" in capsys.readouterr().err


def test_the_longest_rock_goes_first_and_alone_when_one_worker_could_not_run_two_of_its_tests_before_the_stop():
    seconds = {"granite": 1800.0, "sandstone": 1700.0, "coal": 2400.0, "hawkesbury": 5500.0}
    order, alone = ca.plan(seconds, seconds_left=160 * 60)
    assert order == ["hawkesbury", "coal", "granite", "sandstone"]
    assert alone == {"hawkesbury"}             # 2 x 1.5 x 92 min > 160 min; coal's 2 x 1.5 x 40 min is not
    assert ca.plan(seconds, seconds_left=None) == (order, set())      # no stop: order only
    # estimated from the rock's w/d (and micro-parameters): Hawkesbury's w/d 67.5 is 3.4 times the cost
    rows = {r["name"]: r for r in ca.rock_rows()}
    ratio = ca.ucs_seconds(dict(rows["granite"], name="nowhere"), 1.0) / ca.ucs_seconds(
        dict(rows["granite"], name="nowhere", WD="67.5"), 1.0)
    assert abs(ratio - (45 / 67.5) ** 3) < 1e-9


def test_a_rock_alone_takes_every_worker_and_the_others_wait_for_it(tmp_path):
    stand_in = StampingStandIn(tmp_path, 0.4)
    failed, stopped = ca.run_all(["hawkesbury", "granite", "sandstone", "coal"], 2, stand_in, str(tmp_path / "logs"),
                                 echo=lambda s: None, poll_s=0.05, alone={"hawkesbury"})
    assert failed == stopped == []
    assert stand_in.workers == {"hawkesbury": 2, "granite": 1, "sandstone": 1, "coal": 2}
    when = stand_in.when()
    assert all(when[r][0] >= when["hawkesbury"][1] for r in ("granite", "sandstone", "coal"))
    assert when["sandstone"][0] < when["granite"][1]                  # the others side by side after it
