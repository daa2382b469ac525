"""Physics of the two lab tests on tiny specimens (w/d 10, about 210 particles, seconds each).

Each assertion is a property of the flat-joint model the calibration relies on: E scales with
E*, ν grows with k*, TS scales with t, UCS grows with c, and a specimen is a function of its seed.
"""
import math
import os
import subprocess

import pytest

from conftest import REPO, run_scene

UCS = "uniaxial_compression"
DTT = "direct_tension"


def test_base_case_gives_finite_properties_and_a_realistic_strength_ratio(scene):
    ucs, dtt = scene(UCS), scene(DTT)
    for value in (ucs["E_GPa"], ucs["nu"], ucs["UCS_MPa"], dtt["TS_MPa"]):
        assert math.isfinite(value) and value > 0
    assert ucs["UCS_MPa"] / dtt["TS_MPa"] >= 8          # flat joints: interlock after breakage
    assert 0.05 < ucs["nu"] < 0.4
    assert ucs["stopped_by"] == "post_peak_drop" and dtt["stopped_by"] == "post_peak_drop"
    assert ucs["elastic_window_samples"] >= 5              # E and ν from an uncracked stage
    assert 3.0 <= ucs["bonds_per_particle"] <= 4.5


def test_doubling_E_star_doubles_E_and_keeps_nu(scene):
    base, stiff = scene(UCS), scene(UCS, E_STAR=40)
    assert stiff["E_GPa"] / base["E_GPa"] == pytest.approx(2.0, rel=0.05)
    assert abs(stiff["nu"] - base["nu"]) <= 0.01


def test_raising_k_star_raises_nu(scene):
    assert scene(UCS, K_STAR=3.5)["nu"] > scene(UCS)["nu"] + 0.02 > scene(UCS, K_STAR=1.2)["nu"] + 0.04


def test_doubling_t_doubles_TS(scene):
    assert scene(DTT, T_BOND=8)["TS_MPa"] / scene(DTT)["TS_MPa"] == pytest.approx(2.0, rel=0.10)


def test_raising_c_raises_UCS(scene):
    assert scene(UCS, C_BOND=80)["UCS_MPa"] > 1.1 * scene(UCS)["UCS_MPa"]


def test_same_seed_same_numbers_even_when_the_specimen_is_rebuilt(tmp_path, scene):
    first = scene(UCS, SEED=7)
    again, _ = run_scene(UCS, tmp_path / "again.json", tmp_path / "fresh_cache", SEED=7)
    assert again["specimen_from_cache"] is False
    for key in ("E_GPa", "nu", "UCS_MPa", "n_particles", "n_bonds", "steps"):
        assert again[key] == first[key]


def test_different_seed_different_specimen(scene):
    a, b = scene(UCS, SEED=7), scene(UCS, SEED=8)
    assert a["specimen_key"] != b["specimen_key"]
    assert (a["n_bonds"], a["UCS_MPa"]) != (b["n_bonds"], b["UCS_MPa"])


def test_record_carries_inputs_outputs_and_provenance(scene):
    r = scene(UCS)
    for key in ("E_STAR", "K_STAR", "T_BOND", "C_BOND", "PHI_B", "MU", "G0", "WD", "SEED",
                "E_GPa", "nu", "UCS_MPa", "porosity", "bonds_per_particle", "n_particles", "steps",
                "wall_time_s", "yade_version", "git_commit", "engines"):
        assert key in r
    assert r["yade_version"].startswith("2023")
    # the commit the scene started from (read at its start: records can be committed while it runs)
    head = subprocess.run(["git", "-C", REPO, "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert r["git_commit"].split("-")[0] == head
    assert not any("Wall" in e for e in scene(DTT)["engines"])   # no platens in direct tension
    assert any("Wall" in e for e in r["engines"])


def test_the_scene_refuses_bad_input_before_simulating(tmp_path, cache_dir):
    record, proc = run_scene(UCS, tmp_path / "bad.json", cache_dir, check=False, K_STAR=-2)
    assert proc.returncode == 2 and record is None
    assert "K_STAR=-2 is out of range" in proc.stderr


def test_yade_batch_runs_a_parameter_table(tmp_path, cache_dir):
    table = tmp_path / "table.txt"
    out1, out2 = tmp_path / "a.json", tmp_path / "b.json"
    table.write_text(f"description WD T_BOND OUT\nweak 10 4 '{out1}'\nstrong 10 8 '{out2}'\n")
    proc = subprocess.run(["yade-batch", "-j", "2", "--log", str(tmp_path / "@.log"), str(table),
                           os.path.join(REPO, "yade_scripts", DTT + ".py")],
                          cwd=tmp_path, env=dict(os.environ, FJM_CACHE_DIR=cache_dir),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    import json
    a, b = json.load(open(out1)), json.load(open(out2))
    assert (a["T_BOND"], b["T_BOND"]) == (4, 8) and b["TS_MPa"] > 1.5 * a["TS_MPa"]


def test_elastic_only_probe_measures_E_and_nu_without_breaking_the_specimen(scene):
    full, probe = scene(UCS), scene(UCS, ELASTIC_ONLY=1)
    assert probe["measures"] == ["E", "nu"] and probe["UCS_MPa"] is None
    assert probe["stopped_by"] == "initial_window_end"
    assert probe["E_GPa"] == pytest.approx(full["E_GPa"], rel=1e-3)
    assert probe["nu"] == pytest.approx(full["nu"], rel=1e-3)
    assert probe["steps"] < full["steps"] / 3


def test_rate_scaled_loading_keeps_a_stiff_weak_specimen_quasi_static(scene):
    """c 5 MPa, t 0.5 MPa, E* 80 GPa at the base's fixed 0.02 m/s fails after ~16 times fewer wave
    transits than the base: its UCS comes out wrong (high at the real rotational inertia; low, 8.1
    against 9.1 MPa, with the UCS test's default inertia x1.7).  The scaled speed
    (analysis.lab.loading) is as accurate as a run four times slower.  (With broken flat joints kept, c 10 / E* 40 is no
    longer dynamic enough at the fixed speed to tell the two apart at w/d 10.)"""
    weak = dict(T_BOND=0.5, C_BOND=5.0, E_STAR=80.0)
    fixed = scene("uniaxial_compression", RATE_SCALED=0, **weak)["UCS_MPa"]
    scaled_run = scene("uniaxial_compression", **weak)
    slow = scene("uniaxial_compression", V_PLATEN=0.005, **weak)["UCS_MPa"]
    scaled = scaled_run["UCS_MPa"]
    assert scaled_run["platen_speed_m_s"] == pytest.approx(0.02 * (0.5 / 4) * (20 / 80) ** 0.5)
    assert abs(scaled - slow) / slow < 0.03
    assert abs(fixed - slow) > 2 * abs(scaled - slow)
    assert abs(fixed - slow) / slow > 0.05      # the dynamic run is off by more than a seed's scatter


def test_a_failed_specimen_is_pictured_and_vtk_is_written_on_request(tmp_path, cache_dir):
    record, _ = run_scene(UCS, tmp_path / "v.json", cache_dir, WD=8, VTK=1)
    assert (tmp_path / record["picture_png"]).stat().st_size > 5000
    files = os.listdir(tmp_path / record["vtk_folder"])
    assert any("spheres" in f for f in files) and any("intrs" in f for f in files)
    assert record["final_cracks"]["tensile"] > record["final_cracks"]["shear"] > 0   # cracks by mode
