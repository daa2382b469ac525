"""Shared helpers: run a YADE scene on a tiny specimen and read its record."""
import json
import os
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

TINY_WD = 10   # about 210 particles: a test runs in seconds


@pytest.fixture(autouse=True)
def no_committed_donors(tmp_path_factory, monkeypatch):
    """A test's campaigns copy no committed record (a tiny job can be a real w/d 10 run of the w/d
    sweep): the runner looks for the same runs in an empty results folder, and in the test's own."""
    from analysis.campaign import record_reuse
    monkeypatch.setattr(record_reuse, "RESULTS", str(tmp_path_factory.mktemp("no_results")))


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    """One packing cache for the whole session (genesis runs once per seed and size)."""
    return str(tmp_path_factory.mktemp("specimens"))


def run_scene(scene, out, cache, check=True, **params):
    """Run yade_scripts/<scene>.py standalone with FJM_ overrides; return (record or None, process)."""
    env = dict(os.environ, FJM_OUT=str(out), FJM_CACHE_DIR=str(cache))
    params.setdefault("WD", TINY_WD)
    for name, value in params.items():
        env["FJM_" + name] = str(value)
    proc = subprocess.run(["yade", "-n", "-x", os.path.join("yade_scripts", scene + ".py")],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"{scene} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    record = json.load(open(out)) if os.path.exists(out) else None
    return record, proc


def assert_refused(scene, tmp_path, cache, needle, **params):
    """The scene refuses these inputs before simulating: exit code 2, ``needle`` on stderr, no record."""
    out = tmp_path / "bad.json"
    record, proc = run_scene(scene, out, cache, check=False, **params)
    assert proc.returncode == 2 and record is None and not out.exists(), proc.stderr[-2000:]
    assert needle in proc.stderr


@pytest.fixture(scope="session")
def scene(cache_dir, tmp_path_factory):
    """scene('uniaxial_compression', E_STAR=40, ...) -> record; identical calls are run once."""
    done = {}
    folder = tmp_path_factory.mktemp("records")

    def run(name, **params):
        key = (name, tuple(sorted(params.items())))
        if key not in done:
            out = folder / f"{name}_{len(done)}.json"
            done[key] = run_scene(name, out, cache_dir, **params)[0]
        return done[key]
    return run
