"""Campaigns and calibrations through a real single-node SLURM (started by the fixture, as
``make slurm-local`` does; needs root, as CI has).  Tiny specimens (w/d 8), seconds per job."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from analysis.campaign import campaign_runner as cr
from analysis.campaign import records
from analysis.campaign.executors import slurm as sx
from conftest import REPO
from test_campaign_runner import smoke_jobs

PROVENANCE = {"wall_time_s", "host", "threads", "git_commit", "bond_keeper_time_s", "curve_csv", "picture_png",
              "specimen_from_cache"}


@pytest.fixture(scope="module")
def cluster():
    if os.geteuid() != 0:
        pytest.skip("a local SLURM needs root (CI runs as root)")
    from analysis.campaign.executors import slurm_local
    return slurm_local.start()


def options(cache_dir, **kw):
    return sx.SlurmOptions(poll_s=0.5, env={"FJM_CACHE_DIR": cache_dir}, **kw)


def runner(table, cache_dir, *extra):
    """The runner as a user starts it, in its own process."""
    return subprocess.Popen([sys.executable, "-m", "analysis.campaign.campaign_runner", str(table), "--executor", "slurm",
                             "--poll", "0.5", *extra], cwd=REPO, env=dict(os.environ, FJM_CACHE_DIR=cache_dir),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def wait_for(predicate, timeout=120):
    end = time.time() + timeout
    while time.time() < end:
        if predicate():
            return True
        time.sleep(0.3)
    return False


def test_a_campaign_through_slurm_gives_the_records_yade_batch_gives(cluster, tmp_path, cache_dir):
    jobs = smoke_jobs(tmp_path / "local", levels=(4,))
    local = tmp_path / "local.table"
    cr.write_table(str(local), jobs)
    cr.run(str(local), jobs=2, collect_to=str(tmp_path / "local.csv"), echo=lambda s: None)
    remote = tmp_path / "slurm.table"
    cr.write_table(str(remote), [dict(j, OUT=j["OUT"].replace("/local/", "/slurm/")) for j in jobs])
    said = []
    summary = cr.run(str(remote), collect_to=str(tmp_path / "slurm.csv"), echo=said.append, executor="slurm",
                     slurm=options(cache_dir))
    assert summary["failed"] == [] and summary["ran"] == 2
    assert any("submitted 2 task(s) as array" in s for s in said)
    assert any(s.startswith("progress: 2/2 jobs done") for s in said)
    for j in jobs:
        a = records.read(j["OUT"])
        b = records.read(j["OUT"].replace("/local/", "/slurm/"))
        assert {k: v for k, v in a.items() if k not in PROVENANCE} == {k: v for k, v in b.items() if k not in PROVENANCE}


def test_a_killed_task_is_run_again_by_the_next_call_and_nothing_else(cluster, tmp_path, cache_dir, monkeypatch):
    monkeypatch.setattr(cr, "slurm_folder", lambda table: str(tmp_path / "slurm"))
    table = tmp_path / "kill.table"
    cr.write_table(str(table), smoke_jobs(tmp_path, levels=(4, 8)))
    arrays = tmp_path / "slurm" / "arrays.json"
    proc = subprocess.Popen([sys.executable, "-c", (
        "import sys; from analysis.campaign import campaign_runner as cr; from analysis.campaign.executors import slurm as sx;"
        f"cr.slurm_folder = lambda t: {str(tmp_path / 'slurm')!r};"
        f"cr.run({str(table)!r}, collect_to={str(tmp_path / 'runs.csv')!r}, echo=print, executor='slurm', "
        f"slurm=sx.SlurmOptions(poll_s=0.5, "
        f"env={{'FJM_CACHE_DIR': {cache_dir!r}}}))")], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    assert wait_for(arrays.exists)
    job_id = json.loads(arrays.read_text())[-1]["job_id"]
    assert wait_for(lambda: (job_id, 0) in sx.queued([job_id]) and sx.queued([job_id])[(job_id, 0)] == "R")
    subprocess.run(["scancel", f"{job_id}_0"], check=True)
    out = proc.communicate(timeout=300)[0]
    first = json.loads(arrays.read_text())[-1]["tasks"][0]
    assert f"FAILED {first}" in out
    finished = {t: os.path.getmtime(tmp_path / "records" / f"{t}.json")
                for t in json.loads(arrays.read_text())[-1]["tasks"][1:]}
    said = []
    summary = cr.run(str(table), echo=said.append, executor="slurm", slurm=options(cache_dir),
                     collect_to=str(tmp_path / "runs.csv"))
    assert any("submitted 1 task(s)" in s for s in said) and summary["failed"] == []
    assert all(os.path.getmtime(tmp_path / "records" / f"{t}.json") == m for t, m in finished.items())


def test_a_runner_killed_and_restarted_follows_its_array_instead_of_submitting_again(cluster, tmp_path, cache_dir,
                                                                                      monkeypatch):
    table = tmp_path / "restart.table"
    cr.write_table(str(table), smoke_jobs(tmp_path, levels=(4, 8)))
    folder = cr.slurm_folder(str(table))
    if os.path.exists(os.path.join(folder, "arrays.json")):
        os.remove(os.path.join(folder, "arrays.json"))
    first = runner(table, cache_dir, "--runs-csv", str(tmp_path / "runs.csv"))
    assert wait_for(lambda: os.path.exists(os.path.join(folder, "arrays.json")))
    first.send_signal(signal.SIGKILL)
    first.wait()
    second = runner(table, cache_dir, "--runs-csv", str(tmp_path / "runs.csv"))
    out = second.communicate(timeout=300)[0]
    assert second.returncode == 0, out
    assert "following" in out and "submitted" not in out
    assert len(json.load(open(os.path.join(folder, "arrays.json")))) == 1
    assert all(os.path.exists(tmp_path / "records" / f"{j['description']}.json") for j in smoke_jobs(tmp_path, (4, 8)))


def test_a_failed_task_is_listed_with_its_log(cluster, tmp_path, cache_dir):
    bad = sx.Task("bad_k", "yade_scripts/uniaxial_compression.py", {"WD": "8", "K_STAR": "-1"},
                  str(tmp_path / "bad.json"))
    failed = sx.run([bad], str(tmp_path / "slurm"), "bad", options(cache_dir), finished=lambda t: os.path.exists(t.out),
                    echo=lambda s: None)
    assert failed == ["bad_k"]
    assert "K_STAR=-1 is out of range" in open(sx.log_path(str(tmp_path / "slurm"), "bad_k")).read()


def test_one_calibration_iteration_is_one_job_array(cluster, tmp_path, cache_dir, monkeypatch):
    from analysis.calibration import calibrate_rock as crk
    monkeypatch.setenv("FJM_CACHE_DIR", cache_dir)
    micro = {"K_STAR": 2.0, "E_STAR": 20.0, "T_BOND": 4.0, "C_BOND": 40.0, "PHI_B": 35.0}
    achieved, recs = crk.verify(micro, 8, (1, 2), str(tmp_path / "iter0"), 2, slurm=options(cache_dir))
    arrays = json.load(open(tmp_path / "iter0" / "slurm" / "arrays.json"))
    assert len(arrays) == 1 and sorted(arrays[0]["tasks"]) == ["dtt_seed1", "dtt_seed2", "ucs_seed1", "ucs_seed2"]
    assert len(achieved["UCS_MPa"]["values"]) == 2 and all(r["model_version"] == records.MODEL_VERSION for r in recs)


def test_bad_slurm_configuration_fails_before_anything_is_submitted(cluster, tmp_path, monkeypatch):
    table = tmp_path / "t.table"
    cr.write_table(str(table), smoke_jobs(tmp_path, levels=(4,)))
    csv = str(tmp_path / "runs.csv")
    with pytest.raises(cr.CampaignError, match="PARTITION=nope: unknown partition; known: local"):
        cr.run(str(table), collect_to=csv, executor="slurm", slurm=sx.SlurmOptions(partition="nope"))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(cr.CampaignError, match="`sbatch` is not on PATH"):
        cr.run(str(table), collect_to=csv, executor="slurm")
    assert not os.path.exists(csv)
    assert not os.path.exists(cr.slurm_folder(str(table)))
