"""The micro-parameter mapping, checked against its equations (PFC2D conventions)."""
import math

import numpy as np
import pytest

from analysis.model import flatjoint
from analysis.model.parameters import defaults


def micro(**changes):
    p = defaults()
    p.update(changes)
    return flatjoint.MicroParameters.from_inputs(p)


def test_units_of_the_inputs():
    m = micro()
    assert (m.E_star, m.t, m.c, m.phi_b) == (20e9, 4e6, 40e6, pytest.approx(math.radians(35)))


def test_equal_disks_give_kn_equal_to_E_star_times_thickness():
    # A = 2 r T, L = 2 r  ->  kn = E* T whatever r
    a = flatjoint.bond_attributes([1e-3, 5e-4], [1e-3, 5e-4], micro())
    assert a["kn"] == pytest.approx([20e9 * flatjoint.THICKNESS] * 2)


def test_stiffness_ratio_bending_and_strengths():
    r1, r2 = np.array([6e-4]), np.array([9e-4])
    a = flatjoint.bond_attributes(r1, r2, micro(K_STAR=2.5))
    area = 2 * 6e-4 * flatjoint.THICKNESS
    assert a["kn"][0] == pytest.approx(20e9 * area / 1.5e-3)
    assert a["ks"][0] == pytest.approx(a["kn"][0] / 2.5)
    assert a["kr"][0] == pytest.approx(a["kn"][0] * (1.2e-3) ** 2 / 12)
    assert a["normalAdhesion"][0] == pytest.approx(4e6 * area)
    assert a["shearAdhesion"][0] == pytest.approx(40e6 * area)
    assert a["tangensOfFrictionAngle"][0] == pytest.approx(math.tan(math.radians(35)))
    assert a["broken_friction"][0] == 0.5 and a["broken_maxRollPl"][0] == pytest.approx(6e-4)


def test_new_contacts_match_flat_joint_stiffness_at_mean_radius():
    m = micro()
    mat = flatjoint.new_contact_material(6e-4, m)
    # YADE's Ip2: kn = 2 Y R1 R2 / (R1 + R2) = Y R for equal radii
    assert mat["young"] * 6e-4 == pytest.approx(flatjoint.bond_attributes([6e-4], [6e-4], m)["kn"][0])
    assert mat["poisson"] == pytest.approx(1 / 2.0)


def test_macro_stress_is_force_over_width_times_thickness():
    assert flatjoint.stress_from_force(54e3, 0.054) == pytest.approx(1e6 / flatjoint.THICKNESS)


def test_intact_time_step_of_a_bonded_pair_is_its_rotational_bound():
    """Two equal disks, one bond: K = kn, Kr = ks R² + kr; with kr = kn (2R)²/12 and k* = 2 the
    rotation (I = m R²/2) limits the step: √(I/Kr) = √(m / (2 kn (1/2 + 1/3)))."""
    m, r = 2.0, 1e-3
    a = flatjoint.bond_attributes([r], [r], micro())
    dt = flatjoint.intact_time_step([r, r], [m, m], [[0, 1]], a["kn"], a["ks"], a["kr"], 0.4)
    kn = a["kn"][0]
    assert dt == pytest.approx(0.4 * math.sqrt(2) * math.sqrt(m / (2 * kn * (0.5 + 1 / 3))))
    assert dt < 0.4 * math.sqrt(2) * math.sqrt(m / kn)


def test_the_installation_gap_follows_the_resolution_unless_fixed():
    p = dict(defaults(), WD=45)
    assert flatjoint.installation_gap(p) == pytest.approx(1e-4)            # R̄/6 at w/d 45
    assert flatjoint.installation_gap(dict(p, WD=10)) == pytest.approx(4.5e-4)
    assert flatjoint.installation_gap(dict(p, WD=10, G0_RATIO=0, G0=1e-4)) == 1e-4
