"""Strain gauge, elastic window and packing geometry, on synthetic data."""
import numpy as np
import pytest

from analysis import lab_measurements as lm
from analysis import packing


def test_affine_strain_recovers_a_homogeneous_deformation():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 1, (200, 2))
    moved = xy * [1 + 3e-4, 1 - 1e-3] + [0.1, -0.2]
    exx, eyy = lm.affine_strain(xy, moved)
    assert exx == pytest.approx(3e-4) and eyy == pytest.approx(-1e-3)


def test_elastic_constants_stop_at_the_first_crack():
    strain = np.linspace(0, 0.01, 101)
    stress = np.where(strain < 0.004, 10e9 * strain, 40e6 + 2e9 * (strain - 0.004))
    cracked = (strain >= 0.004).astype(float) * 0.05
    eyy = -strain
    exx = np.where(strain < 0.004, 0.2 * strain, 0.0008 + 0.6 * (strain - 0.004))
    out = lm.elastic_constants(strain, stress, eyy, exx, cracked)
    assert out["E"] == pytest.approx(10e9) and out["nu"] == pytest.approx(0.2)


def test_particle_count_at_the_papers_resolution():
    # w/d 45 at porosity 0.16 in a 54 x 108 mm specimen
    assert packing.particle_count(0.054, 0.108, 45, 1.66, 0.16) == pytest.approx(4244, abs=2)
    rmin, rmax = packing.radius_range(0.054, 45, 1.66)
    assert rmax / rmin == pytest.approx(1.66) and rmin + rmax == pytest.approx(0.054 / 45)


def test_gap_pairs_takes_pairs_within_g0_only():
    pos = np.array([[0, 0], [2.05e-3, 0], [0, 2.2e-3], [5e-3, 5e-3]])
    pairs, gap = packing.gap_pairs(pos, np.full(4, 1e-3), 1e-4)
    assert pairs.tolist() == [[0, 1]] and gap[0] == pytest.approx(5e-5)


def test_specimen_key_ignores_the_contact_law():
    a = dict(WD=45, SEED=1, POROSITY=0.16, RMAX_RMIN=1.66, WIDTH=0.054, HEIGHT=0.108)
    assert packing.specimen_key(dict(a, E_STAR=1, G0=1e-4)) == packing.specimen_key(dict(a, E_STAR=9, G0=0))
    assert packing.specimen_key(a) != packing.specimen_key(dict(a, SEED=2))
