"""A broken flat joint on two particles driven kinematically (tests/scenes/two_particle_interface.py).

After a tensile break the interface carries no tension, pushes back as soon as it is back at its
installed position (0.05 mm apart: the bond was installed across a gap) with the bond's kn, and
resists relative rotation elastically up to r̄ |Fn|; a bond broken in shear is counted as a shear
crack and behaves the same way.  An interface that closes between two passes of the bond keeper is
seated where the pass finds it (model version 3), so it pushes back from zero force.
"""
import json
import os
import subprocess

import pytest

from conftest import REPO


def two_particles(mode):
    proc = subprocess.run(["yade", "-n", "-x", os.path.join("tests", "scenes", "two_particle_interface.py")],
                          cwd=REPO, env=dict(os.environ, MODE=mode), capture_output=True, text=True, timeout=300)
    line = [x for x in proc.stdout.splitlines() if x.startswith("result: ")]
    assert line, proc.stdout[-2000:] + proc.stderr[-2000:]
    return json.loads(line[0][len("result: "):])


@pytest.fixture(scope="module")
def tension():
    return two_particles("tension")


def test_a_pair_broken_in_tension_is_a_tensile_crack_and_carries_no_tension(tension):
    assert (tension["tensile_cracks"], tension["shear_cracks"], tension["intact_bonds"]) == (1, 0, 0)
    assert tension["max_tension_after_break_N"] == 0.0
    assert tension["force_while_open_N"] == 0.0          # nothing while the interface is open


def test_it_pushes_back_from_its_installed_position_not_from_touching(tension):
    assert tension["unp0"] == pytest.approx(-5e-5, rel=1e-6)      # installed 0.05 mm apart
    # compression starts within the keeper's lag of the installed position
    assert abs(tension["un_at_first_push_minus_unp0"]) <= tension["lag_distance"]
    assert tension["normal_force_N"] == pytest.approx(tension["kn_times_overlap_N"], rel=1e-6)
    assert tension["normal_force_N"] > 1e4


def test_it_resists_rotation_up_to_rbar_times_Fn(tension):
    assert tension["moment_N_m"] == pytest.approx(tension["moment_limit_N_m"], rel=1e-6)
    assert tension["max_moment_N_m"] <= tension["moment_limit_N_m"] * (1 + 1e-9)
    assert tension["shear_force_N"] <= 0.5 * tension["normal_force_N"] * (1 + 1e-9)   # μ = 0.5


def test_a_pair_broken_in_shear_is_a_shear_crack_with_the_same_interface():
    shear = two_particles("shear")
    assert (shear["shear_cracks"], shear["tensile_cracks"]) == (1, 0)
    assert shear["moment_N_m"] == pytest.approx(shear["moment_limit_N_m"], rel=1e-6)
    # it slid open and was pressed closed again between two keeper passes: seated where the pass
    # found it, at most one pass's closing motion past its installed position, never before it
    seat_offset = (shear["kn_times_overlap_N"] - shear["normal_force_N"]) / shear["bond_kn"]
    assert 0.0 <= seat_offset <= shear["lag_distance"]
    assert shear["normal_force_N"] > 1e4


def test_the_platens_add_no_compliance_to_a_bonded_column():
    """Two bonded particles between the platens: force over approach is the bond's own kn, so each
    platen contact is far stiffer than 100 x a bond (in series, two contacts of 100 kn would
    give 0.98 kn)."""
    column = two_particles("platen")
    assert column["driven"] == [1, 1]                      # each platen drives the particle it touches
    assert column["stiffness_N_per_m"] == pytest.approx(column["bond_kn"], rel=1e-6)
    assert column["stiffness_N_per_m"] > column["bond_kn"] / (1 + 2 / 100.0)
    assert column["force_bottom_N"] == pytest.approx(column["force_top_N"], rel=1e-9)
