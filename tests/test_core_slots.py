"""Cores shared by several calibrations (analysis.campaign.core_slots): never more runs than cores,
the first rock in the order first, a killed holder or waiter blocks nobody (no YADE)."""
import fcntl
import os
import subprocess
import sys
import threading
import time

import pytest

from analysis.campaign import core_slots

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _holder(folder, count, rank, seconds, stamp):
    """A separate process that holds a core for ``seconds`` and stamps when it had it."""
    code = (f"import time; from analysis.campaign import core_slots as c\n"
            f"with c.held(r'{folder}', {count}, {rank}, poll_s=0.02):\n"
            f"    t = time.time(); time.sleep({seconds}); open(r'{stamp}', 'w').write(f'{{t}} {{time.time()}}')\n")
    return subprocess.Popen([sys.executable, "-c", code], cwd=REPO)


def _locked(path) -> bool:
    if not path.exists():
        return False
    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except BlockingIOError:
        return True
    finally:
        os.close(fd)


def test_processes_never_hold_more_cores_than_there_are(tmp_path):
    procs = [_holder(tmp_path / "cores", 2, 0, 0.4, tmp_path / f"run{i}") for i in range(5)]
    for p in procs:
        assert p.wait(timeout=30) == 0
    spans = [tuple(map(float, (tmp_path / f"run{i}").read_text().split())) for i in range(5)]
    for t, _ in spans:   # at any start, at most two runs (this one included) hold a core
        assert sum(1 for a, b in spans if a <= t < b) <= 2
    assert max(b for _, b in spans) - min(a for a, _ in spans) >= 3 * 0.4 - 0.05     # 5 runs of 0.4 s on 2 cores


def test_a_free_core_goes_to_the_lowest_rank_waiting_not_to_the_first_come(tmp_path):
    folder, got = str(tmp_path / "cores"), []

    def wait(rank):
        with core_slots.held(folder, 1, rank, poll_s=0.02):
            got.append(rank)
            time.sleep(0.05)
    def queued(n):     # until n tickets wait (a thread may be slow to start on a loaded machine)
        deadline = time.time() + 10
        while len(os.listdir(os.path.join(folder, "waiting"))) < n and time.time() < deadline:
            time.sleep(0.01)
    with core_slots.held(folder, 1, 0, poll_s=0.02):       # the only core is busy
        later = threading.Thread(target=wait, args=(5,))
        later.start()
        queued(1)
        first = threading.Thread(target=wait, args=(1,))     # comes after rank 5, is served before it
        first.start()
        queued(2)
        assert got == []
    later.join(10)
    first.join(10)
    assert got == [1, 5]
    assert os.listdir(os.path.join(folder, "waiting")) == []          # no ticket left behind


def test_a_killed_holder_frees_its_core_and_a_dead_waiter_s_ticket_is_skipped(tmp_path):
    folder = tmp_path / "cores"
    holder = _holder(folder, 1, 0, 60, tmp_path / "never")
    deadline = time.time() + 20
    while not _locked(folder / "core0") and time.time() < deadline:     # until it holds the core
        time.sleep(0.05)
    assert _locked(folder / "core0")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (folder / "waiting").mkdir(exist_ok=True)
    (folder / "waiting" / f"0000_{1:020d}_{dead.pid}_1").touch()     # a waiter of rank 0 that died
    holder.kill()                                                      # kill -9: no finally runs
    holder.wait()
    start = time.time()
    with core_slots.held(str(folder), 1, 3, poll_s=0.02):
        assert time.time() - start < 5
    assert os.listdir(folder / "waiting") == []


def test_without_shared_cores_a_run_holds_nothing_and_bad_values_name_the_variable(tmp_path):
    with core_slots.claimed({}):          # a single `make calibrate`: every run starts at once
        pass
    env = core_slots.environment(2, str(tmp_path), 4)
    assert env == {core_slots.SHARED_CORES: f"2:{tmp_path}", core_slots.CORE_RANK: "4"}
    with core_slots.claimed(env):
        assert len(os.listdir(tmp_path / "waiting")) == 0      # holding: its ticket is gone
    for bad in ({core_slots.SHARED_CORES: "two:/x"}, {core_slots.SHARED_CORES: "0:/x"},
                {core_slots.SHARED_CORES: "2:/x", core_slots.CORE_RANK: "first"}):
        with pytest.raises(ValueError, match=core_slots.SHARED_CORES):
            core_slots.claimed(bad)


def test_two_calibrations_sharing_two_cores_leave_none_idle_while_either_has_a_run_waiting(tmp_path, monkeypatch):
    """Rock a's iteration is three UCS tests: alone on two cores its third would run while the
    other core idles. Beside it, rock b's runs take that core, and never more than two run at once."""
    from analysis.calibration import calibrate_rock as cr
    spans, lock = [], threading.Lock()

    def fake(kind, micro, wd, seed, folder):
        t = time.time()
        time.sleep(0.5)
        with lock:
            spans.append((os.path.basename(folder), t, time.time()))
        return {"UCS_MPa": 100.0, "E_GPa": 50.0, "nu": 0.2, "stopped_by": "post_peak_drop"}
    monkeypatch.setattr(cr, "run_scene", fake)
    monkeypatch.setattr(core_slots, "POLL_S", 0.02)
    monkeypatch.setenv(core_slots.SHARED_CORES, f"2:{tmp_path / 'cores'}")
    micro = dict(E_STAR=20.0, K_STAR=2.0, T_BOND=4.0, C_BOND=40.0, PHI_B=35.0)
    rocks = [threading.Thread(target=cr.verify, args=(micro, 10, (1, 2, 3), str(tmp_path / rock), 2),
                              kwargs={"kinds": ("ucs",)}) for rock in ("a", "b")]
    for r in rocks:
        r.start()
    for r in rocks:
        r.join(30)
    assert len(spans) == 6
    for _, t, _ in spans:
        assert sum(1 for _, a, b in spans if a <= t < b) <= 2
    # six runs of 0.5 s on two cores: three rounds, not the four of one rock after the other (2 + 2)
    assert max(b for _, _, b in spans) - min(a for _, a, _ in spans) < 3 * 0.5 + 0.35


def _rock(folder, rank, runs, gap, stamp):
    """A separate process like one rock's calibration: ``runs`` lab tests of the given seconds, one after
    the other, ``gap`` seconds of its own work between them, each stamped when it had its core."""
    code = (f"import time; from analysis.campaign import core_slots as c\n"
            f"c.POLL_S = 0.02\n"
            f"env = c.environment(1, r'{folder}', {rank})\n"
            f"for i, s in enumerate({list(runs)}):\n"
            f"    if i: time.sleep({gap})\n"
            f"    with c.claimed(env):\n"
            f"        t = time.time(); time.sleep(s)\n"
            f"        open(r'{stamp}' + str(i), 'w').write(f'{{t}} {{time.time()}}')\n")
    return subprocess.Popen([sys.executable, "-c", code], cwd=REPO)


def _span(path):
    return tuple(map(float, path.read_text().split()))


def test_a_rock_that_has_not_asked_yet_keeps_its_place_until_it_asks_or_ends(tmp_path):
    """At the start of make validate a rock later in the order may be ready first (it had less to read
    back): it must not take the core ahead of the rocks before it."""
    folder = tmp_path / "cores"
    core_slots.expect(str(folder), range(3))
    later = _rock(folder, 2, [0.2], 0, tmp_path / "later")
    time.sleep(0.6)
    assert not (tmp_path / "later0").exists()          # rank 0 has not asked yet: its place holds
    first = _rock(folder, 0, [0.3], 0, tmp_path / "first")
    assert first.wait(timeout=30) == 0
    time.sleep(0.3)
    assert not (tmp_path / "later0").exists()          # rank 1's place too, until it ends...
    core_slots.arrived(str(folder), 1)                 # ...without a claim (calibrate_all says so)
    assert later.wait(timeout=30) == 0
    assert _span(tmp_path / "later0")[0] >= _span(tmp_path / "first0")[1] - 0.01


def test_a_rock_between_two_of_its_runs_keeps_its_place_and_frees_it_when_it_ends(tmp_path):
    """A rock reading back its runs or working out its next iteration holds no core for a moment:
    the rock after it in the order must not take the core in that moment."""
    folder = tmp_path / "cores"
    first = _rock(folder, 0, [0.4, 0.2], 0.5, tmp_path / "first")
    deadline = time.time() + 20
    while not _locked(folder / "core0") and time.time() < deadline:
        time.sleep(0.02)
    later = _rock(folder, 1, [0.1], 0, tmp_path / "later")
    assert first.wait(timeout=30) == 0
    assert later.wait(timeout=30) == 0     # rank 0's idle marker died with it
    run1, run2, other = _span(tmp_path / "first0"), _span(tmp_path / "first1"), _span(tmp_path / "later0")
    assert run2[0] - run1[1] >= 0.45                  # the gap was there...
    assert other[0] >= run2[1] - 0.01                 # ...and rank 1 did not take the core in it
    assert [n for n in os.listdir(folder / "waiting") if not n.endswith("_idle")] == []


def test_a_single_test_wrapped_by_the_module_runs_holding_a_shared_core(tmp_path, monkeypatch):
    """`make ucs` inside make study (python -m analysis.campaign.core_slots -- yade ...): the command
    runs while its core is held, and its status is returned; without shared cores it just runs."""
    core = tmp_path / "cores" / "core0"
    probe = ("import fcntl, os, sys\n"
             f"fd = os.open(r'{core}', os.O_RDWR)\n"
             "try:\n    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\nexcept BlockingIOError:\n    sys.exit(7)\n"
             "sys.exit(0)\n")
    monkeypatch.setenv(core_slots.SHARED_CORES, f"1:{tmp_path / 'cores'}")
    monkeypatch.setenv(core_slots.CORE_RANK, "100")
    assert core_slots.main(["--", sys.executable, "-c", probe]) == 7        # the core was held meanwhile
    assert not _locked(core)                                                 # and freed after
    monkeypatch.delenv(core_slots.SHARED_CORES)
    assert core_slots.main(["--", sys.executable, "-c", "import sys; sys.exit(4)"]) == 4
    assert core_slots.main([]) == 2


def _ticket(waiting, rank, order, needs=None, finish_by=None, kind="1"):
    """A ticket of this (live) process, with what its run needs where given."""
    name = f"{rank:04d}_{order:020d}_{os.getpid()}_{kind}"
    (waiting / name).write_text(f"{needs:.0f} {finish_by:.0f}" if needs is not None else "")
    return name


def test_near_the_stop_the_longest_run_that_fits_goes_first_and_far_from_it_the_order_serves(tmp_path):
    """Session 37: Hawkesbury's short DTTs (rank 0) took both cores ahead of coal's UCS test, which
    then no longer fitted. When the waiting runs that fit need more than the time left, the longest
    of them goes first; a run that does not fit, a place marker and a pool's ticket are not passed."""
    waiting = tmp_path / "waiting"
    waiting.mkdir()
    now = time.time()

    def line(finish_by):
        for name in os.listdir(waiting):
            os.remove(waiting / name)
        dtt1 = _ticket(waiting, 0, 1, 700, finish_by)
        dtt2 = _ticket(waiting, 0, 2, 700, finish_by)
        ucs = _ticket(waiting, 2, 3, 1800, finish_by)
        return dtt1, dtt2, ucs
    dtt1, dtt2, ucs = line(now + 10_000)             # everything fits: rank, then time
    assert [core_slots._first_in_line(str(waiting), t) for t in (dtt1, dtt2, ucs)] == [True, False, False]
    dtt1, dtt2, ucs = line(now + 2_000)              # 3200 s of runs that fit, 2000 s left
    assert [core_slots._first_in_line(str(waiting), t) for t in (dtt1, dtt2, ucs)] == [False, False, True]
    os.remove(waiting / ucs)                          # the UCS test has its core: then the DTTs in order
    assert [core_slots._first_in_line(str(waiting), t) for t in (dtt1, dtt2)] == [True, False]

    dtt1, dtt2, ucs = line(now + 2_000)
    long = _ticket(waiting, 0, 0, 5_000, now + 2_000)    # refused anyway once it has a core: passed
    assert core_slots._first_in_line(str(waiting), ucs) and core_slots._first_in_line(str(waiting), long)
    os.remove(waiting / long)
    idle = waiting / core_slots._marker(1, os.getpid(), "idle")      # a rock between two runs
    idle.touch()
    assert not core_slots._first_in_line(str(waiting), ucs)
    os.remove(idle)
    # a rock between two runs that waits again holds its place with its runs, which may be passed
    # (session 39: granite's marker stopped sandstone's run, which granite's short runs gave way to)
    idle.touch()
    short = [_ticket(waiting, 1, i, 300, now + 2_000) for i in (4, 5)]
    assert core_slots._first_in_line(str(waiting), ucs)
    assert [core_slots._first_in_line(str(waiting), t) for t in short] == [False, False]
    os.remove(waiting / ucs)                          # the UCS test has its core: the normal order again
    assert [core_slots._first_in_line(str(waiting), t) for t in [dtt1] + short] == [True, False, False]
    ucs = _ticket(waiting, 2, 3, 1800, now + 2_000)
    for name in short + [idle.name]:
        os.remove(waiting / name)
    pool = _ticket(waiting, 1, 0, kind="queue")                       # a pool's ticket: no estimate
    assert not core_slots._first_in_line(str(waiting), ucs)
    os.remove(waiting / pool)
    assert core_slots._first_in_line(str(waiting), ucs)


def test_near_the_stop_waiting_runs_take_the_core_longest_first_and_none_is_stuck(tmp_path):
    folder, got = str(tmp_path / "cores"), []
    finish_by = time.time() + 35

    def wait(rank, needs):
        with core_slots.held(folder, 1, rank, poll_s=0.02, needs_s=needs, finish_by=finish_by):
            got.append((rank, needs))
    with core_slots.held(folder, 1, 0, poll_s=0.02):       # the only core is busy
        threads = []
        for rank, needs in ((0, 10), (0, 11), (3, 30)):      # 51 s that fit, 35 s left
            threads.append(threading.Thread(target=wait, args=(rank, needs)))
            threads[-1].start()
            deadline = time.time() + 10
            while len(os.listdir(os.path.join(folder, "waiting"))) < len(threads) and time.time() < deadline:
                time.sleep(0.01)
    for t in threads:
        t.join(10)
    # the longest first; then the other two (21 s) fit in the time left, and go in their order
    assert got == [(3, 30), (0, 10), (0, 11)]
    assert os.listdir(os.path.join(folder, "waiting")) == []


def test_near_the_stop_a_rock_between_runs_does_not_stop_a_longer_run_of_another(tmp_path):
    """Session 39: granite (rank 3) had freed its core (its idle marker) and waited with two short
    UCS tests; sandstone (rank 4) waited with a longer one. The short ones gave way to it, and it
    could not pass granite's marker: a free core stood idle."""
    folder, got = str(tmp_path / "cores"), []
    finish_by = time.time() + 35
    waiting = os.path.join(folder, "waiting")

    def wait(rank, needs):
        with core_slots.held(folder, 1, rank, poll_s=0.02, needs_s=needs, finish_by=finish_by):
            got.append((rank, needs))
    with core_slots.held(folder, 1, 0, poll_s=0.02):       # the only core is busy
        os.makedirs(waiting, exist_ok=True)
        open(os.path.join(waiting, core_slots._marker(3, os.getpid(), "idle")), "w").close()
        threads = []
        for rank, needs in ((3, 10), (3, 11), (4, 30)):      # 51 s that fit, 35 s left
            threads.append(threading.Thread(target=wait, args=(rank, needs)))
            threads[-1].start()
            deadline = time.time() + 10
            while len(os.listdir(waiting)) < len(threads) + 1 and time.time() < deadline:
                time.sleep(0.01)
    for t in threads:
        t.join(10)
    assert got == [(4, 30), (3, 10), (3, 11)]


def test_a_calibration_run_waits_with_its_estimate_and_the_stop_in_its_ticket(tmp_path, monkeypatch):
    import contextlib
    from analysis.calibration import calibrate_rock as cr
    from analysis.campaign import campaign_runner
    asked = []

    def claimed(environ=None, needs_s=None, finish_by=None):
        asked.append((needs_s, finish_by))
        return contextlib.nullcontext()
    monkeypatch.setattr(core_slots, "claimed", claimed)
    monkeypatch.setattr(cr, "run_scene", lambda *a: {"UCS_MPa": 100.0, "E_GPa": 50.0, "nu": 0.2,
                                                     "stopped_by": "post_peak_drop"})
    micro = dict(E_STAR=20.0, K_STAR=2.0, T_BOND=4.0, C_BOND=40.0, PHI_B=35.0)
    finish_by = time.time() + 3600
    cr.verify(micro, 10, (1,), str(tmp_path / "iter0"), 1, kinds=("ucs",), finish_by=finish_by,
              per_cost=lambda kind: 0.06)
    scene, inputs = cr.scene_inputs("ucs", micro, 10, 1)
    cost = campaign_runner.cost_weight(dict(inputs, **{"!SCRIPT": scene}))
    assert asked == [(pytest.approx(0.06 * cost * campaign_runner.DEADLINE_MARGIN), finish_by)]
    cr.verify(micro, 10, (2,), str(tmp_path / "iter0"), 1, kinds=("ucs",))      # no stop: no estimate
    assert asked[-1] == (None, None)


def test_a_core_left_free_while_runs_wait_is_reported_once_and_its_end_said(tmp_path):
    waiting = tmp_path / "waiting"
    waiting.mkdir()
    now = [0.0]
    watch = core_slots.IdleWatch(str(tmp_path), 2, limit_s=120, clock=lambda: now[0])
    busy = os.open(str(tmp_path / "core0"), os.O_CREAT | os.O_RDWR)
    fcntl.flock(busy, fcntl.LOCK_EX)                       # one core runs a test
    _ticket(waiting, 3, 0, kind="idle")                    # a marker alone waits for nothing
    assert watch.check() is None and core_slots.free_cores(str(tmp_path), 2) == 1
    name = _ticket(waiting, 4, 1)                          # a run waits, the other core stays free
    assert watch.check() is None                           # a poll's gap is no fault
    now[0] = 119.0
    assert watch.check() is None
    now[0] = 130.0
    said = watch.check()
    assert said.startswith("warning: 1 of 2 cores free for 130 s while 1 run(s) wait") and name in said
    assert "0003_" in said                                 # the marker that may hold it is named
    now[0] = 200.0
    assert watch.check() is None                           # said once per spell
    other = os.open(str(tmp_path / "core1"), os.O_CREAT | os.O_RDWR)
    fcntl.flock(other, fcntl.LOCK_EX)                      # the core is taken
    assert watch.check() == "the idle core is taken again after 200 s"
    assert watch.check() is None
    # the probe leaves the cores as it found them
    assert core_slots.free_cores(str(tmp_path), 2) == 0
    os.close(other)
    assert core_slots.free_cores(str(tmp_path), 2) == 1
    os.close(busy)
