"""The campaign runner on a smoke campaign: tables checked, jobs resumed after kill -9."""
import csv
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from analysis.campaign import campaign_runner as cr
from analysis.campaign import records
from conftest import REPO

UCS, DTT, BIAXIAL, BRAZILIAN, CARVING = cr.SCENES


def exec_done(proc, timeout=5.0):
    """Wait until a just-started process's /proc environ is its own: Popen returns once exec is past
    its point of no return, but the kernel sets the new environ's bounds a moment later, and a read
    in that window is empty (the CI flake of stop 36)."""
    end = time.time() + timeout
    while time.time() < end:
        with open(f"/proc/{proc.pid}/environ", "rb") as f:
            if f.read():
                return proc
        time.sleep(0.01)
    raise AssertionError(f"process {proc.pid} has no environ after {timeout} s")


def smoke_jobs(folder, levels=(4, 8)):
    jobs = []
    for t in levels:
        for scene, tag in ((UCS, "ucs"), (DTT, "dtt")):
            name = f"{tag}_t{t}"
            jobs.append({"description": name, "!SCRIPT": scene, "OUT": str(folder / "records" / f"{name}.json"),
                         "WD": 8, "T_BOND": t})
    return jobs


def test_a_table_with_an_unknown_or_missing_column_is_refused(tmp_path):
    table = tmp_path / "bad.table"
    cr.write_table(str(table), [{"description": "a", "!SCRIPT": UCS, "OUT": "x.json", "WD": 8}])
    text = table.read_text()
    table.write_text(text.replace(" WD", " YOUNG"))
    with pytest.raises(cr.CampaignError, match="unknown column.*YOUNG"):
        cr.run(str(table), collect_to=str(tmp_path / "runs.csv"))
    table.write_text(text.replace("description ", "name "))
    with pytest.raises(cr.CampaignError, match="missing column.*description"):
        cr.run(str(table), collect_to=str(tmp_path / "runs.csv"))
    assert not (tmp_path / "runs.csv").exists()


def test_a_table_with_a_bad_value_is_refused_before_anything_runs(tmp_path):
    table = tmp_path / "bad.table"
    cr.write_table(str(table), [{"description": "a", "!SCRIPT": UCS, "OUT": str(tmp_path / "a.json"), "E_STAR": -1}])
    with pytest.raises(cr.CampaignError, match=r"bad.table:2: E_STAR=-1 is out of range"):
        cr.run(str(table), collect_to=str(tmp_path / "runs.csv"))
    assert not (tmp_path / "a.json").exists()


def test_killed_campaign_resumes_with_exactly_one_record_per_job(tmp_path):
    jobs = smoke_jobs(tmp_path)
    table = tmp_path / "killed_smoke.table"
    cr.write_table(str(table), jobs, comment="smoke campaign")
    cmd = [sys.executable, "-m", "analysis.campaign.campaign_runner", str(table), "-j", "2",
           "--runs-csv", str(tmp_path / "runs.csv")]
    env = dict(os.environ, FJM_CACHE_DIR=str(tmp_path / "cache"))
    first = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, start_new_session=True)
    records = tmp_path / "records"
    deadline = time.time() + 300
    while time.time() < deadline and not (records.exists() and any(p.suffix == ".json" for p in records.iterdir())):
        time.sleep(0.2)
    os.killpg(first.pid, signal.SIGKILL)          # the runner, yade-batch and its jobs, at once
    first.wait()
    finished = sorted(p.name for p in records.glob("*.json"))
    assert 1 <= len(finished) < len(jobs)
    # resumed with a stop in sight: the order is planned on the finished records' wall times
    second = subprocess.run(cmd + ["--finish-by", f"{time.time() + 3600:.0f}"], cwd=REPO, env=env,
                            capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stdout + second.stderr
    left = len(jobs) - len(finished)
    assert f"{left} of the {left} jobs planned to end before it" in second.stdout
    assert f"{len(finished)} already done" in second.stdout
    assert "progress: " in second.stdout and "about" in second.stdout
    # jobs of seconds each: every estimate is minutes, not the hours a miscounted job gives
    estimates = re.findall(r"about (\S+) left", second.stdout)
    assert estimates and all(re.fullmatch(r"\d+m\d\ds", e) for e in estimates), estimates
    assert sorted(p.name for p in records.glob("*.json")) == sorted(j["description"] + ".json" for j in jobs)
    assert not list(records.glob("*.tmp"))
    rows = list(csv.DictReader(open(tmp_path / "runs.csv")))
    assert sorted(r["job"] for r in rows) == sorted(j["description"] for j in jobs)
    ts = {r["job"]: float(r["TS_MPa"]) for r in rows if r["job"].startswith("dtt")}
    assert ts["dtt_t8"] > 1.5 * ts["dtt_t4"]       # the records are real runs of their own inputs
    third = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert f"0 ran, {len(jobs)} skipped, 0 failed" in third.stdout


def test_smoke_sensitivity_and_wd_sweep_campaigns(tmp_path):
    """Both campaigns at smoke size (w/d 8, two levels) run through the runner and their analyses."""
    from analysis.campaign import campaign_tables as ct
    from analysis.studies import sensitivity as sa
    from analysis.studies import wd_sweep as ws
    levels = {k: [v[0], v[-1]] for k, v in ct.SENSITIVITY_LEVELS.items()}
    jobs = ct.sensitivity(wd=8, levels_of=levels, campaign="smoke")
    jobs += ct.wd_sweep(ratios=[6, 8], seeds=[1, 2], campaign="smoke_wd", fixed_ratios=[8], fixed_seeds=[1])
    for job in jobs:
        job["OUT"] = str(tmp_path / job["OUT"])
    table = tmp_path / "smoke.table"
    cr.write_table(str(table), jobs)
    env = dict(os.environ, FJM_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.run([sys.executable, "-m", "analysis.campaign.campaign_runner", str(table), "-j", "2",
                           "--runs-csv", str(tmp_path / "runs.csv")], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:]
    import pandas as pd
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert len(runs) == len(jobs)
    sens = runs[~runs["job"].str.contains("_wd")]
    t5 = sa.table5(sa.settings(sens), levels)
    assert t5.loc["T_BOND", "TS"] > 20          # t 2 -> 10 MPa moves TS a lot ...
    assert t5.loc["E_STAR", "E"] > 20           # ... and E* moves E
    assert t5.loc["C_BOND", "TS"] < 5           # c leaves TS alone
    sweep, fixed = ws.split_rules(runs[runs["job"].str.contains("_wd")])
    wd = ws.per_ratio(sweep)
    assert list(wd.index) == [6, 8] and (wd["runs"] == 2).all()
    assert len(fixed) == 1
    # at w/d 8 the fixed 1e-4 m is a smaller gap per particle than R/6: fewer bonds per particle
    pair = ws.fixed_rule_table(sweep, fixed)
    assert pair.loc[8, "seeds"] == 1 and pair.loc[8, "g0_over_R_fixed"] < 1 / 6


@pytest.mark.parametrize("name", ["cost_accuracy", "sensitivity", "sensitivity_fixed_speed", "wd_sweep", "regression",
                                  "biaxial_cost", "envelope_sweep", "envelope_resolution", "brazilian_rate",
                                  "bts_ratio"])
def test_committed_campaign_tables_are_what_their_specs_generate(tmp_path, name):
    from analysis.campaign import campaign_tables as ct
    make, comment = ct.CAMPAIGNS[name]
    fresh = tmp_path / f"{name}.table"
    cr.write_table(str(fresh), make(), comment=comment)
    committed = os.path.join(cr.REPO, "campaigns", f"{name}.table")
    assert fresh.read_text() == open(committed).read()


def test_finished_jobs_are_recognised_in_yade_batch_output():
    names = ["ucs_wd5_seed1", "ucs_wd45_seed1"]
    # yade-batch prefixes the script to a job's description when the table has a !SCRIPT column
    line = ("#84 (yade_scripts/uniaxial_compression.py.ucs_wd45_seed1) done    (exit status 0), "
            "duration 00:03:41, log /tmp/x.log\n")
    assert cr.finished_job(line, names) == "ucs_wd45_seed1"
    assert cr.finished_job(line.replace("wd45", "wd5"), names) == "ucs_wd5_seed1"
    assert cr.finished_job("#3 (ucs_wd5_seed1) done    (exit status 0)", names) == "ucs_wd5_seed1"
    assert cr.finished_job("#84 (yade_scripts/uniaxial_compression.py.ucs_wd45_seed1) started on", names) is None
    assert cr.finished_job(line, ["other"]) is None


def test_jobs_run_longest_first():
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    todo = [dict(description="ucs_wd10", WD="10", **{"!SCRIPT": ucs}),
            dict(description="dtt_wd45", WD="45", **{"!SCRIPT": dtt}),
            dict(description="ucs_wd45", WD="45", **{"!SCRIPT": ucs}),
            dict(description="probe_wd45", WD="45", ELASTIC_ONLY="1", **{"!SCRIPT": ucs}),
            dict(description="ucs_wd10_b", WD="10", **{"!SCRIPT": ucs})]
    assert [r["description"] for r in cr.run_order(todo)] == ["ucs_wd45", "probe_wd45", "dtt_wd45", "ucs_wd10", "ucs_wd10_b"]
    assert cr.cost_weight(todo[1]) / cr.cost_weight(todo[2]) == pytest.approx(cr.SCENE_COST["direct_tension.py"])


def test_time_left_weighs_jobs_by_specimen_size():
    # two w/d-10 jobs took 100 s; one w/d-20 job costs (20/10)³ = 8 of them
    done = [{"WD": "10"}, {"WD": "10"}]
    assert cr.time_left(100.0, done, [{"WD": "20"}]) == pytest.approx(400.0)
    assert cr.time_left(100.0, [{}, {}], [{}, {}, {}]) == pytest.approx(150.0)   # no WD: equal weights
    assert cr._duration(cr.time_left(0.0, [], [{}])) == "unknown time"


def test_near_a_stop_the_jobs_that_end_before_it_go_first():
    # two cores, 60 min left; UCS tests take 25 min, DTTs 4 min (estimates)
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    todo = ([dict(description=f"ucs{i}", WD="45", **{"!SCRIPT": ucs}) for i in range(6)]
            + [dict(description=f"dtt{i}", WD="45", **{"!SCRIPT": dtt}) for i in range(6)])
    minutes = {ucs: 25 * 60, dtt: 4 * 60}
    order, ending = cr.deadline_order(todo, 2, 3600.0, lambda r: minutes[r["!SCRIPT"]], margin=1.0)
    names = [r["description"] for r in order]
    # each core: one UCS (0-25 min), a second one would end at 50 min: both cores take two UCS
    # tests, then fill 50-60 min with two DTTs each; the rest (two UCS, two DTTs) come after
    assert names[:4] == ["ucs0", "ucs1", "ucs2", "ucs3"]
    assert names[4:8] == ["dtt0", "dtt1", "dtt2", "dtt3"]
    assert sorted(names[8:]) == ["dtt4", "dtt5", "ucs4", "ucs5"] and names[8:10] == ["ucs4", "ucs5"]
    assert ending == 8 and sorted(names) == sorted(r["description"] for r in todo)
    # with the margin, a job must end before the stop even if it takes 1.5 times its estimate:
    # a second UCS (25-50 min, 62.5 with the margin) no longer fits, so the cores turn to DTTs
    order, ending = cr.deadline_order(todo, 2, 3600.0, lambda r: minutes[r["!SCRIPT"]], margin=1.5)
    assert [r["description"] for r in order][:2] == ["ucs0", "ucs1"]
    assert all(r["!SCRIPT"] == dtt for r in order[2:8]) and ending == 2 + 6
    # far from any stop, the plain longest-first order
    far, ending = cr.deadline_order(todo, 2, 1e9, lambda r: minutes[r["!SCRIPT"]])
    assert far == cr.run_order(todo) and ending == len(todo)


def test_finish_by_is_a_clock_time_or_refused_naming_it():
    now = time.mktime((2026, 12, 16, 18, 30, 0, 0, 0, -1))
    assert cr.parse_finish_by("21:15", now) - now == pytest.approx(2 * 3600 + 45 * 60)
    assert cr.parse_finish_by("08:00", now) - now == pytest.approx(13.5 * 3600)     # the next 08:00
    assert cr.parse_finish_by("", now) is None
    assert cr.parse_finish_by(str(now + 60), now) == pytest.approx(now + 60)
    for bad in ("25:00", "9pm", str(now - 60)):
        with pytest.raises(cr.CampaignError, match="FINISH_BY"):
            cr.parse_finish_by(bad, now)


def test_the_time_per_unit_of_cost_is_measured_on_the_campaign_s_own_records(tmp_path):
    ucs = "yade_scripts/uniaxial_compression.py"
    rows = []
    for i, wall in enumerate((900.0, 1200.0, 3000.0)):
        out = tmp_path / f"r{i}.json"
        out.write_text(json.dumps({"wall_time_s": wall}))
        rows.append(dict(description=f"r{i}", WD="10", OUT=str(out), **{"!SCRIPT": ucs}))
    assert cr.seconds_per_cost(rows) == pytest.approx(1200.0 / 10 ** 3)       # the median, per (w/d)³
    assert cr.seconds_per_cost([]) == cr.FALLBACK_SECONDS_PER_COST


def test_a_job_s_cost_grows_with_slower_loading_lighter_specimens_and_confinement():
    ucs, conf = "yade_scripts/uniaxial_compression.py", "yade_scripts/confined_compression.py"
    base = cr.cost_weight({"!SCRIPT": ucs, "WD": "30", "V_PLATEN": "0.02", "DENSITY_SCALING": "1"})
    assert cr.cost_weight({"!SCRIPT": ucs, "WD": "30", "V_PLATEN": "0.01", "DENSITY_SCALING": "1"}) == pytest.approx(2 * base)
    assert cr.cost_weight({"!SCRIPT": ucs, "WD": "30", "V_PLATEN": "0.02", "DENSITY_SCALING": "100"}) == pytest.approx(base / 10)
    # the real rotational inertia bounds the time step (1.285 times shorter than at the default
    # ×1.7); more inertia than that gains nothing, the translational bound ruling
    real = cr.cost_weight({"!SCRIPT": ucs, "WD": "30", "INERTIA_SCALING": "1"})
    assert real / cr.cost_weight({"!SCRIPT": ucs, "WD": "30", "INERTIA_SCALING": "1.7"}) == pytest.approx(1.285)
    assert cr.cost_weight({"!SCRIPT": ucs, "WD": "30", "INERTIA_SCALING": "10"}) == pytest.approx(base)
    unconfined = cr.cost_weight({"!SCRIPT": conf, "WD": "30", "SIGMA3": "0"})
    assert unconfined == pytest.approx(base)
    # the base (c 40, t 4: UCS about 70 MPa) at σ3 = 36 MPa took 9.6 times its unconfined run's
    # wall time (w/d 20, model version 3; the planner's fit, make planner-fit, leaves exp(±0.36))
    at20 = lambda sigma3: cr.cost_weight({"!SCRIPT": conf, "WD": "20", "SIGMA3": sigma3, "C_BOND": "40", "T_BOND": "4"})
    half = at20("36")
    assert 9.6 / 1.5 < half / at20("0") < 9.6 * 1.5
    assert 1 < at20("18") / at20("0") < half / at20("0")
    # and confined, it grows faster than (w/d)³ with w/d: w/d 30 took about 4.7 times w/d 20's wall
    # time (6 runs), w/d 45 14 times (1 run; the base at σ3 = 35-36 MPa; the fit leaves exp(±0.43))
    at = lambda wd: cr.cost_weight({"!SCRIPT": conf, "WD": wd, "SIGMA3": "35"})
    assert 4.7 / 1.25 < at("30") / at("20") < 4.7 * 1.25 and 14.0 / 1.6 < at("45") / at("20") < 14.0 * 1.6


def test_a_compression_test_s_cost_follows_its_micro_parameters_and_a_dtt_s_does_not():
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    weight = lambda scene, **micro: cr.cost_weight(dict({"!SCRIPT": scene, "WD": "45"}, **micro))
    base = weight(ucs)
    # the Table 4 base's own micro-parameters weigh as a row without them
    assert weight(ucs, K_STAR="2", C_BOND="40", T_BOND="4", PHI_B="35") == pytest.approx(base)
    # frictional broken joints: φb 55° about twice φb 15° (exp(0.84 · 40/50) = 1.96)
    assert weight(ucs, PHI_B="55") / weight(ucs, PHI_B="15") == pytest.approx(1.96, rel=0.01)
    assert weight(ucs, K_STAR="8") > base > weight(ucs, K_STAR="1.2")
    assert weight(ucs, C_BOND="100", T_BOND="5") > base > weight(ucs, C_BOND="20", T_BOND="10")
    # direct tension: the micro-parameters change little, its weight stays the scene's
    assert weight(dtt, PHI_B="55", K_STAR="8") == pytest.approx(weight(dtt))
    # a confined test adds its confinement's cost on top
    conf = "yade_scripts/confined_compression.py"
    assert weight(conf, PHI_B="55", SIGMA3="0") == pytest.approx(weight(ucs, PHI_B="55"))


def test_a_campaign_s_cost_is_estimated_before_anything_runs(tmp_path):
    from analysis.campaign import records
    jobs = smoke_jobs(tmp_path)            # UCS and DTT at t 4 and 8, w/d 8
    table = tmp_path / "estimate_smoke.table"
    cr.write_table(str(table), jobs)
    (tmp_path / "records").mkdir()
    # one UCS test (t 4) finished in 600 s: the three left cost the UCS test at t 8 (c/t 5: a
    # little cheaper) + 2 × 0.15 × 600 s (DTTs)
    rec = dict(wall_time_s=600.0, model_version=records.MODEL_VERSION)
    (tmp_path / "records" / "ucs_t4.json").write_text(json.dumps(rec))
    e = cr.estimate(str(table), jobs=2)
    assert (e["done"], e["to_run"], e["measured"]) == (1, 3, True)
    ucs_t8 = 600 * 0.5 ** cr.COST_EXPONENT_C_OVER_T
    assert e["core_hours"] == pytest.approx((ucs_t8 + 2 * 600 * cr.SCENE_COST["direct_tension.py"]) / 3600)
    assert e["wall_hours"] == pytest.approx(max(e["core_hours"] / 2, ucs_t8 / 3600))
    out = subprocess.run([sys.executable, "-m", "analysis.campaign.campaign_runner", "--estimate", str(table)],
                         cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0 and "1 of 4 jobs done, 3 to run" in out.stdout
    assert not (tmp_path / "runs.csv").exists() and not list((tmp_path / "records").glob("dtt*"))


def test_a_scene_with_few_records_of_its_own_is_estimated_on_the_other_campaigns_runs(tmp_path):
    """model_change's one DTT ran 4290 s beside the test suite (20 times every other campaign's rate):
    the median of its two records made each UCS test left 2.4 h, which never fitted in a session."""
    def campaign(name, walls, todo=(), wd=45):
        jobs, folder = [], tmp_path / name
        folder.mkdir()
        for i, (scene, wall) in enumerate(list(walls) + [(scene, None) for scene in todo]):
            out = folder / f"j{i}.json"
            if wall is not None:
                out.write_text(json.dumps(dict(wall_time_s=wall, model_version=records.MODEL_VERSION)))
            jobs.append({"description": f"j{i}", "!SCRIPT": scene, "OUT": str(out), "WD": wd})
        cr.write_table(str(tmp_path / f"{name}.table"), jobs)
        return str(tmp_path / f"{name}.table")
    own = campaign("model_change", [(UCS, 1200.0), (DTT, 4290.0)], todo=(UCS, UCS))
    ucs_row = {"!SCRIPT": UCS, "WD": 45, "description": "u"}
    alone = cr.estimate(own)
    assert alone["core_hours"] > 2 * 2.0           # the pooled median of a UCS test and an outlier DTT
    others = campaign("regression", [(UCS, 1000.0), (UCS, 1100.0), (UCS, 1300.0), (DTT, 200.0)])
    lent = cr.borrowed_rates([own])
    assert set(lent) == {UCS}                      # one DTT lends no rate
    assert lent[UCS] * cr.cost_weight(ucs_row) == pytest.approx(1100.0)
    e = cr.estimate(own)
    assert e["core_hours"] == pytest.approx(2 * 1100.0 / 3600)
    # a scene with records enough of its own keeps its own rate; the other table lends nothing to itself
    assert cr.borrowed_rates([others]) == {}
    rates = cr.scene_rates([r for r in cr.read_table(others) if cr.finished(r)], {UCS: 1.0, DTT: 2.0})
    assert rates[UCS] * cr.cost_weight(ucs_row) == pytest.approx(1100.0) and rates[DTT] == 2.0
    out = subprocess.run([sys.executable, "-m", "analysis.campaign.campaign_runner", "--estimate",
                          campaign("fresh", [], todo=(UCS,), wd=30)], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0 and "from the other campaigns' runs of its scenes" in out.stdout, out.stdout


def test_a_job_still_running_from_an_earlier_pool_is_not_started_again_nor_cleared(tmp_path):
    # a run longer than a session, left going at its stop: the next pool must neither start it a
    # second time (two processes writing one record) nor remove the files it is writing
    jobs = smoke_jobs(tmp_path, levels=(4,))
    table = tmp_path / "carried.table"
    cr.write_table(str(table), jobs)
    (tmp_path / "records").mkdir()
    rows = cr.read_table(str(table))
    ucs_row = next(r for r in rows if r["description"] == "ucs_t4")
    writing = tmp_path / "records" / "ucs_t4.json.tmp"
    writing.write_text("{")
    env = dict(os.environ, YADE_BATCH=f"{table}:{ucs_row['_line']}")
    job = exec_done(subprocess.Popen(["sleep", "30"], env=env))
    try:
        assert cr.running_jobs(str(table)) == {ucs_row["_line"]: job.pid}
        assert cr.running_jobs(str(tmp_path / "other.table")) == {}
        said = []
        campaign = cr._prepare(str(table), None, said.append)
        assert [r["description"] for r in campaign["todo"]] == ["dtt_t4"]
        assert campaign["carried"] == [job.pid] and writing.exists()
        assert "1 still running from before (ucs_t4, pid" in said[0]
    finally:
        job.kill()
        job.wait()
    # once it has ended without its record, it is a job to run like any other
    assert [r["description"] for r in cr._prepare(str(table), None, lambda _: None)["todo"]] == ["ucs_t4", "dtt_t4"]
    assert not writing.exists()


def test_a_job_carried_over_from_an_earlier_pool_holds_its_core(tmp_path, monkeypatch):
    jobs = smoke_jobs(tmp_path, levels=(4, 8))
    table = tmp_path / "held.table"
    cr.write_table(str(table), jobs)
    (tmp_path / "records").mkdir()
    line = next(r["_line"] for r in cr.read_table(str(table)) if r["description"] == "ucs_t8")
    # the carried job ends after about 2.5 s with its record (the pool looks every second)
    record = json.dumps({"model_version": records.MODEL_VERSION, "WD": 8.0, "T_BOND": 8.0})
    # one process, as a yade job's own (a shell's `sleep` child would carry YADE_BATCH too, and be taken
    # for the job, ending before its record is written)
    carried = subprocess.Popen([sys.executable, "-c", f"import time; time.sleep(2.3); "
                                f"open({str(tmp_path / 'records' / 'ucs_t8.json')!r}, 'w').write({record!r})"],
                               env=dict(os.environ, YADE_BATCH=f"{table}:{line}"))
    exec_done(carried)
    started, live = [], []

    class Job:                       # a yade-batch call that takes 2 s (the carried job ends mid-way through the second)
        def __init__(self, cmd, **_):
            started.append((time.time(), carried.poll() is None, len(live)))
            self.end = time.time() + 2.0
            live.append(self)

        def poll(self):
            if time.time() < self.end:
                return None
            if self in live:
                live.remove(self)
            return 0

    monkeypatch.setattr(cr.subprocess, "Popen", Job)
    try:
        campaign = cr._prepare(str(table), str(tmp_path / "runs.csv"), lambda _: None)
        said = []
        cr._run_pool([campaign], 2, said.append, finish_by=None)
    finally:
        carried.kill()
        carried.wait()
    assert len(started) == 3                                  # ucs_t4 and the two DTTs, not ucs_t8
    # the log says what starts, with its estimate, and when the carried job ends
    assert sorted(line.split()[1] for line in said if line.startswith("start: ")) == ["dtt_t4", "dtt_t8", "ucs_t4"]
    assert all("(estimated " in line for line in said if line.startswith("start: "))
    assert "done: ucs_t8 (carried over from an earlier pool)" in said
    # once it ended, the carried job counts as done and is in runs.csv
    assert campaign["skipped"] == 1 and "ucs_t8" in open(campaign["runs_csv"]).read()
    # while the carried job lived, the pool ran one job at a time on the other core
    assert all(others == 0 for _, alive, others in started if alive)
    assert any(not alive and others == 1 for _, alive, others in started), started


def test_a_record_of_other_inputs_is_stale_and_its_job_runs_again(tmp_path):
    """A table remade with other micro-parameters (a recalibrated rock's envelope) must not take the
    old records as its own: only a record of the current model with the row's inputs is finished."""
    from analysis.campaign import records
    out = tmp_path / "ucs.json"
    row = {"description": "ucs", "!SCRIPT": "yade_scripts/uniaxial_compression.py", "OUT": f"'{out}'",
           "WD": "20", "T_BOND": "4", "PHI_B": "35", "_line": 3}
    rec = dict(WD=20.0, T_BOND=4.0, PHI_B=35.0, SEED=1, model_version=records.MODEL_VERSION)
    out.write_text(json.dumps(rec))
    assert cr.finished(row) and cr.stale_inputs(row, rec) == []
    out.write_text(json.dumps(dict(rec, T_BOND=4.000001)))
    assert not cr.finished(row) and cr.stale_inputs(row, records.read(str(out))) == ["T_BOND"]
    out.write_text(json.dumps(dict(rec, model_version=records.MODEL_VERSION - 1)))
    assert not cr.finished(row)
    # inputs a record does not keep are not compared
    out.write_text(json.dumps({k: v for k, v in rec.items() if k != "PHI_B"}))
    assert cr.finished(row)


def test_a_changed_loading_default_makes_stale_exactly_the_records_it_changes(tmp_path, monkeypatch):
    """A table that leaves a loading knob to the scene's default ran with the default of its day
    (a record keeps every input): when the default changes, its record is stale, while a row that
    sets the knob itself, and a test whose defaults did not change, stay done."""
    from analysis.campaign import records
    from analysis.model import parameters
    ucs_rec = dict(parameters.defaults("ucs"), test="uniaxial_compression", model_version=records.MODEL_VERSION)
    dtt_rec = dict(parameters.defaults("dtt"), test="direct_tension", model_version=records.MODEL_VERSION)
    rows = {}
    for name, rec, extra in (("ucs_default", ucs_rec, {}), ("ucs_explicit", ucs_rec, {"INERTIA_SCALING": str(ucs_rec["INERTIA_SCALING"])}),
                             ("dtt_default", dtt_rec, {})):
        out = tmp_path / f"{name}.json"
        out.write_text(json.dumps(rec))
        rows[name] = {"description": name, "!SCRIPT": "x.py", "OUT": f"'{out}'", "WD": "45", **extra}
    assert all(cr.finished(r) for r in rows.values())
    changed = {t: dict(v) for t, v in parameters.TEST_DEFAULTS.items()}
    changed["ucs"]["INERTIA_SCALING"] = ucs_rec["INERTIA_SCALING"] + 0.5
    monkeypatch.setattr(parameters, "TEST_DEFAULTS", changed)
    assert not cr.finished(rows["ucs_default"])
    assert cr.stale_inputs(rows["ucs_default"], ucs_rec) == ["INERTIA_SCALING"]
    assert cr.finished(rows["ucs_explicit"]) and cr.finished(rows["dtt_default"])
    # a calibration's verification record is reused only for the defaults of today too
    assert records.stale_inputs(ucs_rec, {"WD": 45.0}, missing_differs=True) == ["INERTIA_SCALING"]


def test_a_core_that_frees_near_the_stop_takes_a_job_that_still_ends_before_it():
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    pending = [dict(description="ucs", WD="45", **{"!SCRIPT": ucs}), dict(description="dtt", WD="45", **{"!SCRIPT": dtt})]
    minutes = {ucs: 25 * 60, dtt: 4 * 60}
    est = lambda r: minutes[r["!SCRIPT"]]
    assert cr.next_job(pending, 3600, est)["description"] == "ucs"       # 1.5 × 25 min fits in an hour
    assert cr.next_job(pending, 1800, est)["description"] == "dtt"       # 37.5 min does not fit in 30
    assert cr.next_job(pending, 60, est)["description"] == "ucs"         # nothing fits: the longest


def test_the_other_test_of_a_set_with_a_finished_test_goes_first():
    # regression-like rows: set A's UCS test is done; its DTT (4 min) goes before set B's UCS (25 min)
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    inputs = {"A": dict(K_STAR="1.5", C_BOND="40"), "B": dict(K_STAR="3", C_BOND="80")}

    def row(test, name):
        return dict(description=f"{test}_{name}", OUT=f"'results/regression/records/{test}_{name}.json'",
                    WD="45", _line=1, **inputs[name], **{"!SCRIPT": ucs if test == "ucs" else dtt})

    inputs.update(C=dict(K_STAR="2", C_BOND="60"), D=dict(K_STAR="2", C_BOND="50"))
    rows = [row("ucs", "A"), row("dtt", "A"), row("ucs", "B"), row("dtt", "B")]
    done = {"ucs_A"}
    completes = cr.completes_a_set(rows, done=lambda r: r["description"] in done)
    pending = [r for r in rows if r["description"] not in done]
    minutes = {ucs: 25 * 60, dtt: 4 * 60}
    est = lambda r: minutes[r["!SCRIPT"]]
    assert [r["description"] for r in cr.longest_first(pending, est)] == ["ucs_B", "dtt_A", "dtt_B"]
    assert [r["description"] for r in cr.longest_first(pending, est, completes)] == ["dtt_A", "ucs_B", "dtt_B"]
    assert cr.next_job(pending, 1e9, est, completes=completes)["description"] == "dtt_A"
    assert cr.next_pooled([pending], None, [est], completes=completes) == (0, rows[1])
    # the same inputs in another campaign's folder are another set
    other = dict(rows[1], OUT="'results/sensitivity/records/dtt_A.json'")
    assert not completes(other) and not completes(rows[3])
    # among the jobs that complete a set, the shortest first: set D's DTT is done, C's and A's UCS
    more = rows + [row("ucs", "C"), row("dtt", "C"), row("ucs", "D"), row("dtt", "D")]
    done |= {"ucs_C", "dtt_D"}
    completes_more = cr.completes_a_set(more, done=lambda r: r["description"] in done)
    left = [r for r in more if r["description"] not in done]
    assert ([r["description"] for r in cr.longest_first(left, est, completes_more)]
            == ["dtt_A", "dtt_C", "ucs_D", "ucs_B", "dtt_B"])
    # near a stop (one core, 20 min) the set's DTT first, then the longest that still ends before it
    order, ending = cr.deadline_order(pending, 1, 20 * 60, est, margin=1.0, completes=completes)
    assert [r["description"] for r in order] == ["dtt_A", "dtt_B", "ucs_B"] and ending == 2


def test_a_core_that_frees_takes_the_next_campaign_s_job_when_none_of_the_first_fits():
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    first = [dict(description="ucs", WD="45", **{"!SCRIPT": ucs})]
    second = [dict(description="dtt", WD="45", **{"!SCRIPT": dtt}), dict(description="ucs2", WD="45", **{"!SCRIPT": ucs})]
    minutes = {ucs: 25 * 60, dtt: 4 * 60}
    est = [lambda r: minutes[r["!SCRIPT"]]] * 2
    assert cr.next_pooled([first, second], None, est) == (0, first[0])          # no stop: campaigns in order
    assert cr.next_pooled([[], second], None, est) == (1, second[1])            # then the next one, longest first
    assert cr.next_pooled([first, second], 3600, est) == (0, first[0])          # the first campaign's job fits
    assert cr.next_pooled([first, second], 1800, est) == (1, second[0])         # only the next one's DTT fits
    assert cr.next_pooled([first, second], 60, est) == (0, first[0])            # nothing fits: the first's longest
    # the second campaign only fills: not while the first has jobs to start and no stop is near ...
    assert cr.next_pooled([first, second], None, est, fills=1) == (0, first[0])
    assert cr.next_pooled([first, second], 1800, est, fills=1) == (1, second[0])
    # ... and once the first has nothing left to start, only what ends before its last running job
    assert cr.next_pooled([[], second], None, est, fills=1, free_for=1800) == (1, second[0])
    assert cr.next_pooled([[], second], None, est, fills=1, free_for=300) is None
    assert cr.next_pooled([[], second], 300, est, fills=1, free_for=3600) is None     # nor past the stop
    assert cr.next_pooled([[], second], None, est, fills=1) is None                   # the first is done


def test_campaigns_in_one_pool_share_the_cores_and_keep_their_own_records(tmp_path, monkeypatch, capsys):
    """A campaign of one long job and one of two short ones on two cores: the short ones run beside the
    long one (run one after the other, a core would idle), each campaign gets its records and runs.csv."""
    long_jobs = [{"description": "ucs_long", "!SCRIPT": UCS, "OUT": str(tmp_path / "a" / "records" / "ucs_long.json"),
                  "WD": 10}]
    short_jobs = [{"description": f"dtt_t{t}", "!SCRIPT": DTT, "OUT": str(tmp_path / "b" / "records" / f"dtt_t{t}.json"),
                   "WD": 6, "T_BOND": t} for t in (4, 8)]
    tables = [str(tmp_path / "pool_a.table"), str(tmp_path / "pool_b.table")]
    cr.write_table(tables[0], long_jobs)
    cr.write_table(tables[1], short_jobs)
    # a campaign that only fills: a DTT that fits beside the long job, a UCS test that does not
    fill_jobs = [{"description": "fill_dtt", "!SCRIPT": DTT, "OUT": str(tmp_path / "c" / "records" / "fill_dtt.json"),
                  "WD": 6, "T_BOND": 6},
                 {"description": "fill_ucs", "!SCRIPT": UCS, "OUT": str(tmp_path / "c" / "records" / "fill_ucs.json"),
                  "WD": 14}]
    cr.write_table(str(tmp_path / "pool_c.table"), fill_jobs)
    bad = str(tmp_path / "pool_bad.table")
    cr.write_table(bad, [dict(short_jobs[0], description="bad", E_STAR=-1)])
    monkeypatch.setenv("FJM_CACHE_DIR", str(tmp_path / "cache"))
    assert cr.main(["-j", "2", tables[0], bad]) == 2
    assert "E_STAR=-1 is out of range" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()                  # the good table's job did not start either
    lines = []
    csvs = [str(tmp_path / "a.csv"), str(tmp_path / "b.csv"), str(tmp_path / "c.csv")]
    summaries = cr.run_pool(tables, 2, echo=lines.append, collect_to=csvs, fill_paths=[str(tmp_path / "pool_c.table")])
    assert [s["ran"] for s in summaries[:2]] == [1, 2] and not any(s["failed"] for s in summaries)
    walls = {p.stem: json.load(open(p))["wall_time_s"] for p in tmp_path.glob("*/records/*.json")}
    # the filling UCS test (estimated at more than the long job) never started; the pool ended with the long job
    assert "fill_ucs" not in walls and summaries[2]["left"] >= 1
    assert sorted(w for w in walls if not w.startswith("fill")) == ["dtt_t4", "dtt_t8", "ucs_long"]
    progress = [line for line in lines if line.startswith("progress: ") and " pool_c " not in line]
    assert len(progress) == 3 and "(all campaigns)" in progress[0]
    if walls["ucs_long"] > 2 * (walls["dtt_t4"] + walls["dtt_t8"]):
        # the short campaign ran on the other core while the long job ran
        assert progress[0].startswith("progress: pool_b ") and progress[-1].startswith("progress: pool_a ")
    # the filling DTT ran only if it was estimated to end before the long job (unit test above)
    assert summaries[2]["ran"] == ("fill_dtt" in walls) and summaries[2]["left"] == 2 - summaries[2]["ran"]
    for path, names in zip(csvs[:2], (["ucs_long"], ["dtt_t4", "dtt_t8"])):
        assert sorted(r["job"] for r in csv.DictReader(open(path))) == names
    ts = {r["job"]: float(r["TS_MPa"]) for r in csv.DictReader(open(csvs[1]))}
    assert ts["dtt_t8"] > 1.5 * ts["dtt_t4"]               # real runs of their own inputs
    again = cr.run_pool(tables, 2, echo=lines.append, collect_to=csvs[:2])
    assert [s["ran"] for s in again] == [0, 0] and [s["skipped"] for s in again] == [1, 2]


def test_a_job_finished_meanwhile_by_another_process_is_not_run_again(tmp_path):
    """A pool reads its jobs once; a record that a hand-started yade-batch of a few of its lines
    writes meanwhile takes the job out of the pool (counted as skipped)."""
    rows = [{"description": f"dtt_t{t}", "!SCRIPT": DTT, "OUT": str(tmp_path / "records" / f"dtt_t{t}.json"),
             "WD": "6", "T_BOND": str(t)} for t in (4, 8)]
    campaign = {"todo": list(rows), "skipped": 0}
    pendings = [list(rows)]
    os.makedirs(tmp_path / "records")
    json.dump({"model_version": records.MODEL_VERSION, "WD": 6.0, "T_BOND": 8.0}, open(rows[1]["OUT"], "w"))
    said = []
    cr._drop_finished_elsewhere([campaign], pendings, said.append)
    assert pendings == [[rows[0]]] and campaign["todo"] == [rows[0]] and campaign["skipped"] == 1
    assert said == ["dtt_t8: finished meanwhile by another process, not run again"]
    json.dump({"model_version": records.MODEL_VERSION, "T_BOND": 5.0}, open(rows[0]["OUT"], "w"))
    cr._drop_finished_elsewhere([campaign], pendings, said.append)      # other inputs: still to run
    assert pendings == [[rows[0]]] and campaign["skipped"] == 1


def test_an_interrupted_attempt_makes_its_job_no_shorter_than_it_ran(tmp_path):
    """Set 046 was estimated at 32 min and was lost twice at a stop before it ran its 108 min: the
    time a job had when it was interrupted is a lower bound on its next estimate, of this model only."""
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    path = str(tmp_path / "interrupted.csv")
    cr.note_interrupted(path, [("ucs_long", 1500.0)])
    cr.note_interrupted(path, [("ucs_long", 2400.0), ("dtt", 30.0)])
    with open(path, "a") as f:                            # an attempt on an older model says nothing
        f.write(f"ucs_other,{records.MODEL_VERSION - 1},9000,2026-12-01T10:00:00\n")
    assert cr.interrupted_seconds(path) == {"ucs_long": 2400.0, "dtt": 30.0}
    assert cr.interrupted_seconds(str(tmp_path / "none.csv")) == {}
    pending = [dict(description=n, WD="45", **{"!SCRIPT": ucs}) for n in ("ucs_long", "ucs_other")]
    pending.append(dict(description="dtt", WD="45", **{"!SCRIPT": dtt}))
    per_cost = 1500.0 / cr.cost_weight(pending[0])      # a UCS test's weight says 25 min
    est = cr.job_estimate(per_cost, cr.interrupted_seconds(path))
    assert est(pending[0]) == pytest.approx(cr.INTERRUPTED_MARGIN * 2400.0)
    assert est(pending[1]) == pytest.approx(1500.0)       # no attempt of this model: its weight's share
    assert est(pending[2]) == pytest.approx(1500.0 * cr.SCENE_COST["direct_tension.py"])   # above 1.25 × 30 s
    # an hour before the stop, the weight alone would start ucs_long (1.5 × 25 min fits); it ran 40 min
    # last time, so the other UCS test goes instead; far from a stop it is the longest, so it goes first
    plain = cr.job_estimate(per_cost, {})
    assert cr.next_job(pending, 3600, plain)["description"] == "ucs_long"
    assert cr.next_job(pending, 3600, est)["description"] == "ucs_other"
    assert cr.next_pooled([pending], None, [est]) == (0, pending[0])
    order, _ = cr.deadline_order(pending, 1, 1e9, est)
    assert [r["description"] for r in order] == ["ucs_long", "ucs_other", "dtt"]


def test_a_pool_stopped_by_sigterm_ends_its_jobs_and_notes_how_long_they_ran(tmp_path):
    """The end of a session: SIGTERM to the runner ends the yade-batch calls in flight, leaves no
    record or half-written file, and notes each job's time in interrupted.csv beside runs.csv."""
    jobs = smoke_jobs(tmp_path, levels=(4,))
    table = tmp_path / "stopped.table"
    cr.write_table(str(table), jobs)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "yade-batch"               # a job that would take a minute; it says it started
    fake.write_text(f"#!/bin/sh\necho $$ >> {tmp_path}/started\nexec sleep 60\n")
    fake.chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}")
    runs_csv = tmp_path / "out" / "runs.csv"
    proc = subprocess.Popen([sys.executable, "-m", "analysis.campaign.campaign_runner", "-j", "2", str(table),
                             "--runs-csv", str(runs_csv), "--finish-by", str(time.time() + 86000)],
                            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 30
    while time.time() < deadline and len(open(tmp_path / "started").read().split()
                                         if (tmp_path / "started").exists() else []) < 2:
        time.sleep(0.2)
    time.sleep(1.5)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "run again to resume" in err
    noted = list(csv.DictReader(open(tmp_path / "out" / "interrupted.csv")))
    assert sorted(r["job"] for r in noted) == ["dtt_t4", "ucs_t4"]
    assert all(int(r["model_version"]) == records.MODEL_VERSION and 1 <= float(r["seconds"]) < 30 for r in noted)
    assert out.count("stopped (SIGTERM): ") == 2
    pids = [int(p) for p in open(tmp_path / "started").read().split()]
    time.sleep(0.5)
    assert not any(cr._alive(p) for p in pids)          # the jobs in flight were ended
    assert not list(tmp_path.glob("records/*")) and not list((tmp_path / "out").glob("*.tmp"))
    # the next pool reads them as lower bounds
    campaign = cr._prepare(str(table), str(runs_csv), lambda _: None)
    assert set(campaign["interrupted"]) == {"dtt_t4", "ucs_t4"}


def test_a_process_s_age_is_read_from_proc():
    """A job carried over from an earlier pool is noted with its process's age at a stop."""
    child = subprocess.Popen(["sleep", "5"])
    try:
        time.sleep(1.0)
        age = cr.process_age(child.pid)
        assert 0.8 < age < 3.0
    finally:
        child.kill()
        child.wait()
    assert cr.process_age(child.pid) is None


def test_the_pool_s_time_left_is_its_jobs_estimates_shared_by_the_cores(tmp_path):
    """Not the pool's own time per finished job: a pool that began beside two carried jobs and
    whose first job ran twice its estimate would promise days for hours."""
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    out = tmp_path / "done.json"
    out.write_text(json.dumps({"wall_time_s": 1500.0, "model_version": records.MODEL_VERSION, "WD": 45.0}))
    rows = [dict(description="done", WD="45", OUT=str(out), **{"!SCRIPT": ucs})]
    rows += [dict(description=f"ucs{i}", WD="45", OUT=str(tmp_path / f"u{i}.json"), **{"!SCRIPT": ucs}) for i in range(3)]
    rows += [dict(description="dtt", WD="45", OUT=str(tmp_path / "d.json"), **{"!SCRIPT": dtt})]
    fill = [dict(description="fill", WD="60", OUT=str(tmp_path / "f.json"), **{"!SCRIPT": ucs})]
    campaigns = [{"rows": rows}, {"rows": fill}]
    now = time.time()
    running = [(None, 0, rows[1], now + 600.0, now - 900.0)]          # 10 min of its estimate left
    left = cr.pool_time_left(campaigns, [rows[2:], fill], running, n_main=1, jobs=2)
    dtt_s = 1500.0 * cr.SCENE_COST["direct_tension.py"]
    assert left == pytest.approx((2 * 1500.0 + dtt_s + 600.0) / 2, rel=1e-3)   # the filling job not counted


def test_a_scene_with_records_of_its_own_is_estimated_on_them(tmp_path):
    """The regression's DTTs ran 0.77 times and its UCS tests 1.22 times the campaign's pooled rate:
    each scene with three records of its own is estimated on them."""
    ucs, dtt = "yade_scripts/uniaxial_compression.py", "yade_scripts/direct_tension.py"
    done = []
    for i, (scene, wall) in enumerate([(ucs, 1800.0), (ucs, 2000.0), (ucs, 2200.0), (dtt, 100.0), (dtt, 120.0)]):
        out = tmp_path / f"r{i}.json"
        out.write_text(json.dumps({"wall_time_s": wall}))
        done.append(dict(description=f"r{i}", WD="45", OUT=str(out), **{"!SCRIPT": scene}))
    rates = cr.scene_rates(done)
    assert set(rates) == {None, ucs}                       # two DTTs are not enough of their own
    assert rates[ucs] * cr.cost_weight(done[0]) == pytest.approx(2000.0)
    est = cr.job_estimate(rates, {})
    assert est(dict(description="u", WD="45", **{"!SCRIPT": ucs})) == pytest.approx(2000.0)
    dtt_row = dict(description="d", WD="45", **{"!SCRIPT": dtt})
    assert est(dtt_row) == pytest.approx(rates[None] * cr.cost_weight(dtt_row))
    assert cr.job_estimate(rates[None], {})(dtt_row) == est(dtt_row)       # a plain rate still works


def test_a_pool_given_shared_cores_takes_only_those_the_calibrations_leave(tmp_path, monkeypatch):
    """make study runs a campaign pool beside the calibrations on the same cores (core_slots): a rock's
    run holds one of the two, so the pool runs one job at a time beside it; a rock's run that asks
    while the pool holds both gets the first core that frees, before the pool's next job."""
    import threading
    from analysis.campaign import core_slots
    jobs = smoke_jobs(tmp_path, levels=(4, 8, 12, 16))
    table = tmp_path / "shared.table"
    cr.write_table(str(table), jobs)
    (tmp_path / "records").mkdir()
    folder = str(tmp_path / "cores")
    monkeypatch.setenv(core_slots.SHARED_CORES, f"2:{folder}")
    monkeypatch.setenv(core_slots.CORE_RANK, "100")
    monkeypatch.setattr(core_slots, "POLL_S", 0.02)
    events, lock = [], threading.Lock()        # (time, what, +1 / -1 cores)

    def note(what, step):
        with lock:
            events.append((time.time(), what, step))

    class Job:                                 # a yade-batch call of 0.8 s
        def __init__(self, cmd, **_):
            self.end = time.time() + 0.8
            self.name = cmd[-3]
            note("pool", +1)

        def poll(self):
            if time.time() < self.end:
                return None
            if self.end is not None and not getattr(self, "noted", False):
                self.noted = True
                note("pool", -1)
            return 0

    def rock(hold_s, delay_s):
        time.sleep(delay_s)
        asked = time.time()
        with core_slots.held(folder, 2, 0, poll_s=0.02):
            note("rock", +1)
            got = time.time()
            time.sleep(hold_s)
            note("rock", -1)
        with lock:
            events.append((asked, "asked", 0))
            events.append((got, "got", 0))

    monkeypatch.setattr(cr.subprocess, "Popen", Job)
    first = threading.Thread(target=rock, args=(1.9, 0.0))      # holds a core from the start
    first.start()
    time.sleep(0.2)
    campaign = cr._prepare(str(table), str(tmp_path / "runs.csv"), lambda _: None)
    second = threading.Thread(target=rock, args=(0.5, 2.2))     # asks while the pool holds both
    second.start()
    cr._run_pool([campaign], 2, lambda _: None, finish_by=None)
    first.join(10)
    second.join(10)
    events.sort()
    held, pool, most_pool_beside_rock = 0, 0, 0
    for _, what, step in events:
        held += step if what in ("pool", "rock") else 0
        pool += step if what == "pool" else 0
        assert held <= 2                                        # never more runs than cores
    starts = [t for t, what, step in events if what == "pool" and step == 1]
    assert len(starts) == 8
    rock_span = [t for t, what, step in events if what == "rock"][:2]
    assert sum(1 for t in starts if rock_span[0] <= t < rock_span[1]) >= 1      # it used the free core
    asked = [t for t, what, _ in events if what == "asked"][1]
    got = [t for t, what, _ in events if what == "got"][1]
    assert got - asked > 0.05                                   # it had to wait (the pool held both)...
    assert not any(asked < t < got for t in starts)             # ...and went first
    assert not os.listdir(os.path.join(folder, "waiting")) or all(
        n.endswith(("_idle", "_starting")) for n in os.listdir(os.path.join(folder, "waiting")))


def test_a_pool_on_shared_cores_starts_no_job_lost_at_the_stop_and_says_it_stopped(tmp_path, monkeypatch):
    """Beside the calibrations (make study's lanes), a job that would not end before FINISH_BY is not
    started (a rock's run that fits may want the core); the pool ends with it left, as a stop."""
    from analysis import command_line
    from analysis.campaign import core_slots
    table = tmp_path / "late.table"
    # full-size tests (about 30 min each, never run here) a minute before the stop
    cr.write_table(str(table), [dict(job, WD=45) for job in smoke_jobs(tmp_path, levels=(4,))])
    monkeypatch.setenv(core_slots.SHARED_CORES, f"2:{tmp_path / 'cores'}")
    monkeypatch.setenv(core_slots.CORE_RANK, "100")
    monkeypatch.setenv(command_line.DEADLINE_MARK, str(tmp_path / "mark"))
    monkeypatch.setattr(cr.subprocess, "Popen", lambda *a, **k: pytest.fail("a job was started"))
    start = time.time()
    status = cr.main(["-j", "2", "--finish-by", f"{time.time() + 60:.0f}", "--runs-csv", str(tmp_path / "runs.csv"),
                      str(table)])
    assert status == command_line.DEADLINE_EXIT and (tmp_path / "mark").exists()
    assert time.time() - start < 10
    waiting = tmp_path / "cores" / "waiting"
    assert not waiting.exists() or os.listdir(waiting) == []       # it left no place in line
