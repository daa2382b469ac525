"""Confined (biaxial) compression on tiny specimens (w/d 10): the confinement is held, strength
rises with it, σ3 = 0 is the UCS scene, and bad input is refused before anything runs."""
import subprocess
import sys

import pytest

from analysis.campaign import records
from conftest import REPO, assert_refused

UCS = "uniaxial_compression"
BIAXIAL = "confined_compression"


def test_sigma3_zero_is_the_ucs_scene_step_for_step(scene):
    from analysis.model import parameters
    # the same loading (both scale the rotational inertia by default)
    inertia = parameters.defaults("biaxial")["INERTIA_SCALING"]
    ucs, biaxial = scene(UCS, INERTIA_SCALING=inertia), scene(BIAXIAL, SIGMA3=0)
    assert biaxial["E_GPa"] == pytest.approx(ucs["E_GPa"], rel=0.01)
    assert biaxial["nu"] == pytest.approx(ucs["nu"], rel=0.01)
    assert biaxial["sigma1_peak_MPa"] == pytest.approx(ucs["UCS_MPa"], rel=0.03)
    assert biaxial["steps"] == ucs["steps"]          # the same run, not just the same numbers


def test_peak_stress_rises_with_confinement_and_the_confinement_is_held(scene):
    runs = {s3: scene(BIAXIAL, SIGMA3=s3) for s3 in (0, 5, 10)}
    peaks = [runs[s3]["sigma1_peak_MPa"] for s3 in (0, 5, 10)]
    assert peaks[0] < peaks[1] < peaks[2]
    # a bonded rock strengthens by several times σ3 (Mohr-Coulomb slope above 1: friction and interlock)
    assert (peaks[2] - peaks[0]) / 10 > 2.0
    for s3 in (5, 10):
        r = runs[s3]
        assert r["confinement_mean_MPa"] == pytest.approx(s3, rel=0.02)
        assert r["confinement_max_dev_pct"] <= 2.0
        assert r["q_peak_MPa"] == pytest.approx(r["sigma1_peak_MPa"] - s3, rel=0.02)
        assert records.peak_found(r["stopped_by"])       # a drop past the peak, or a plateau on it
        # the first peak (the intact specimen's failure) is the largest unless the test re-hardened
        assert r["q_first_peak_MPa"] <= r["q_peak_MPa"] and r["strain_at_first_peak"] <= r["strain_at_peak"]
        assert r["rehardened"] == (r["q_first_peak_MPa"] < r["q_peak_MPa"])
        assert r["max_ke_over_work_prepeak"] < 0.05                    # quasi-static before the peak
        # E and ν are elastic constants: confinement moves them little
        assert r["E_GPa"] == pytest.approx(runs[0]["E_GPa"], rel=0.05)
        assert r["nu"] == pytest.approx(runs[0]["nu"], abs=0.02)


def test_isotropic_stage_settles_with_the_rotational_inertia_scaled(scene):
    """With INERTIA_SCALING 1.7 (a 1.24 times longer step) the isotropic stage's servo oscillated and
    never reached σ3 = 5 MPa; it now halves its gain once and settles, while at the real inertia it
    never needs to (those runs are the same, step for step, as before the guard)."""
    scaled, real = scene(BIAXIAL, SIGMA3=5, INERTIA_SCALING=1.7), scene(BIAXIAL, SIGMA3=5, INERTIA_SCALING=1.0)
    assert scaled["isotropic_servo_halvings"] >= 1 and real["isotropic_servo_halvings"] == 0
    assert scaled["isotropic_stage_steps"] < 5000
    assert scaled["confinement_mean_MPa"] == pytest.approx(5, rel=0.02) and scaled["confinement_max_dev_pct"] <= 2.0
    assert scaled["E_GPa"] == pytest.approx(real["E_GPa"], rel=0.01)
    assert scaled["sigma1_peak_MPa"] == pytest.approx(real["sigma1_peak_MPa"], rel=0.1)   # a single run's scatter


def test_confined_specimen_compacts_then_dilates_before_the_peak(scene):
    r = scene(BIAXIAL, SIGMA3=10)
    assert r["dilatancy_onset_MPa"] is not None
    assert 0.5 * r["sigma1_peak_MPa"] < r["dilatancy_onset_MPa"] <= r["sigma1_peak_MPa"]


def test_rigid_walls_hold_the_confinement_too(scene):
    """The servo walls (RIGID_SIDES=1, the alternative boundary) hold σ3 = 10 MPa within 2 % on this
    w/d 10 specimen at the real density (0.3 %), once they may retreat as fast as a crack burst
    pushes them (WALL_SPEED_FACTOR: with a cap of 10 platen speeds a window held 2.9 % high)."""
    r = scene(BIAXIAL, SIGMA3=10, RIGID_SIDES=1)
    assert r["confinement"] == "SideWalls"
    assert r["confinement_mean_MPa"] == pytest.approx(10, rel=0.01)
    assert r["confinement_max_dev_pct"] <= 2.0
    # straight rigid sides hinder the band that a flexible side lets bulge: a stronger specimen
    assert r["sigma1_peak_MPa"] > scene(BIAXIAL, SIGMA3=10)["sigma1_peak_MPa"]


@pytest.mark.parametrize("params, needle", [
    (dict(SIGMA3=-1), "SIGMA3=-1 is out of range"),
    (dict(SIGMA3=2000), "SIGMA3=2000 MPa is beyond what the scene can hold"),
    (dict(SIGMA3="ten"), "SIGMA3='ten' is not a number"),
    (dict(RIGID_SIDES=2), "RIGID_SIDES=2 is out of range"),
])
def test_bad_confinement_is_refused_before_anything_runs(tmp_path, cache_dir, params, needle):
    assert_refused(BIAXIAL, tmp_path, cache_dir, needle, **params)


def test_sigma3_is_refused_for_the_ucs_test():
    """`make ucs SIGMA3=10` stops before YADE: σ3 belongs to the confined test only."""
    proc = subprocess.run([sys.executable, "-m", "analysis.model.parameters", "ucs", "SIGMA3=10"], cwd=REPO,
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "SIGMA3 is an input of the biaxial test only" in proc.stderr
