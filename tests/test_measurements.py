"""Strain gauge, elastic window and packing geometry, on synthetic data."""
import numpy as np
import pytest

from analysis.lab import lab_measurements as lm
from analysis.model import packing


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


def test_one_early_isolated_crack_does_not_change_E_or_nu():
    """A bond broken at the first sample (as in w/d 35 seed 2 of the old sweep) used to end the
    window after three samples; the initial window now runs to 0.2 % broken bonds."""
    strain = np.linspace(0, 0.004, 201)
    rng = np.random.default_rng(3)
    stress = 10e9 * strain * (1 + 2e-3 * rng.standard_normal(len(strain)))
    eyy, exx = -strain, 0.2 * strain
    n_bonds = 10000
    clean = np.where(strain > 0.002, 0.01, 0.0)               # cracking starts at 20 MPa
    early = np.where(strain > 0.0, 1.0 / n_bonds, 0.0) + clean  # plus one bond at the first sample
    a = lm.elastic_constants(strain, stress, eyy, exx, clean, n_bonds=n_bonds)
    b = lm.elastic_constants(strain, stress, eyy, exx, early, n_bonds=n_bonds)
    assert b["E"] == a["E"] and b["nu"] == a["nu"] and b["window_samples"] == a["window_samples"] > 50
    assert a["E"] == pytest.approx(10e9, rel=2e-3)
    # the old rule (window ends at the first broken bond) kept three samples
    assert lm.elastic_constants(strain, stress, eyy, exx, early)["window_samples"] == 3


def test_gauge_modulus_from_the_central_strain():
    strain = np.linspace(0, 0.002, 50)
    stress = 20e9 * strain
    out = lm.elastic_constants(strain, stress, -0.98 * strain, 0.25 * 0.98 * strain, np.zeros(50))
    assert out["E"] == pytest.approx(20e9) and out["E_gauge"] == pytest.approx(20e9 / 0.98)
    assert out["nu"] == pytest.approx(0.25)


def test_tangent_modulus_and_poisson_ratio_at_half_the_strength():
    """σ = A ε - B ε² up to the peak at ε_p = A / 2B: the tangent at σ = UCS / 2 is A √(1/2)."""
    A, B = 20e9, 2.5e12
    eps_p = A / (2 * B)
    strain = np.linspace(0, 1.3 * eps_p, 4001)
    stress = np.where(strain <= eps_p, A * strain - B * strain ** 2, A * eps_p - B * eps_p ** 2 - 5e9 * (strain - eps_p))
    # lateral strain with a tangent Poisson's ratio 0.2 + 100 ε (dilatancy grows with strain)
    exx = 0.2 * strain + 50 * strain ** 2
    out = lm.tangent_constants(strain, stress, -strain, exx)
    eps50 = (A - np.sqrt(A * A - 2 * B * (A * eps_p - B * eps_p ** 2))) / (2 * B)
    assert out["E50"] == pytest.approx(A - 2 * B * eps50, rel=0.01)
    assert out["E50"] == pytest.approx(A * np.sqrt(0.5), rel=0.01)
    assert out["nu50"] == pytest.approx(0.2 + 100 * eps50, rel=0.02)
    assert lm.post_peak_modulus(strain, stress) == pytest.approx(-5e9, rel=3e-3)


def test_main_crack_height_is_the_band_with_most_cracks():
    y = np.r_[np.full(40, 0.071), np.random.default_rng(1).uniform(0, 0.108, 30)]
    assert lm.main_crack_height(y, 0.0, 0.108, 0.0024) == pytest.approx(0.071 / 0.108, abs=0.02)


def test_brazilian_elastic_tension_is_flat_over_the_middle_and_compressive_by_the_jaws():
    import math
    import numpy as np
    from analysis.lab import lab_measurements as lm
    a = math.radians(10)                     # jaws of 20°
    r = lm.brazilian_tensile_ratio([0.0, 1 / 3, 0.5, 0.6, 0.9], a)
    assert r[0] == pytest.approx(1.0) and r[1] == pytest.approx(0.964, abs=0.002)
    assert 0.85 < r[2] < 0.9 and 0.7 < r[3] < 0.78 and r[4] < 0
    # a narrower arc (toward the line load, uniform tension along the whole diameter) keeps the
    # tension high farther out
    assert lm.brazilian_tensile_ratio(0.6, math.radians(1)) > r[3]
    # cracks at the centre score 1, by the jaws below 0, off the diameter 0
    assert lm.first_cracks_stress_ratio([(0.0, 0.0), (0.05, -0.1)], a) == pytest.approx(1.0, abs=0.01)
    assert lm.first_cracks_stress_ratio([(0.0, 0.9), (0.0, -0.95)], a) < 0
    assert lm.first_cracks_stress_ratio([(0.6, 0.0)], a) == 0.0
    assert np.isnan(lm.first_cracks_stress_ratio([], a))


def test_progress_line_gives_the_last_sample_and_the_peak_so_far():
    from analysis.lab.lab_measurements import progress_line
    curve = [{"axial_strain": 0.001, "stress_Pa": 5e6, "cracked_fraction": 0.01},
             {"axial_strain": 0.002, "stress_Pa": 4e6, "cracked_fraction": 0.02}]
    line = progress_line(curve, 1000, 125.0)
    assert line.startswith("progress: step 1000, 2.1 min")
    assert "stress 4.000 MPa (peak 5.000 MPa at 0.1000 %)" in line and "cracked 2.00 %" in line
    assert "no curve sample yet" in progress_line([], 5, 1.0)
