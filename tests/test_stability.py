"""Hard cases stay numerically stable (small specimens, w/d 8 unless the case is w/d itself).

Each case must finish with finite numbers, keep every particle near the specimen during the
elastic stage, load quasi-statically (kinetic energy small against the platens' work before the
peak) and give a plausible curve (positive E, peak after the elastic stage).
"""
import math

import pytest

from analysis.model import parameters

HARD_CASES = {
    "k*=1": dict(K_STAR=1), "k*=20": dict(K_STAR=20),
    "E*=1GPa": dict(E_STAR=1), "E*=200GPa": dict(E_STAR=200),
    "t,c=0.1MPa": dict(T_BOND=0.1, C_BOND=0.1), "t,c=1000MPa": dict(T_BOND=1000, C_BOND=1000),
    "phi_b=0": dict(PHI_B=0), "phi_b=60": dict(PHI_B=60),
    "w/d=5": dict(WD=5),
    "platens x10": dict(V_PLATEN=0.2),
    "density x1": dict(DENSITY_SCALING=1), "density x1e4": dict(DENSITY_SCALING=1e4),
}
# Kinetic energy over the platens' work before the peak.  A numerical instability creates energy
# (the ratio grows past 1); the base case is quasi-static (below 1 %); the deliberately dynamic
# cases (platens x10, density x1e4, bonds so weak the specimen is a loose granular column) reach
# 10-25 % and must stay bounded.
KE_LIMIT = 0.3
KE_LIMIT_BASE = 0.01
EXTENT_LIMIT = 1.05   # no particle more than 5 % of the specimen's size outside it (elastic stage)


@pytest.mark.parametrize("case", list(HARD_CASES))
def test_hard_case_is_stable(scene, case):
    params = {"WD": 8, **HARD_CASES[case]}
    r = scene("uniaxial_compression", **params)
    for key in ("E_GPa", "nu", "UCS_MPa"):
        assert r[key] is not None and math.isfinite(r[key]), key
    assert r["E_GPa"] > 0 and r["UCS_MPa"] > 0
    assert r["max_extent_ratio_elastic"] < EXTENT_LIMIT
    assert r["max_ke_over_work_prepeak"] < KE_LIMIT
    assert r["peak_after_elastic"]
    t = scene("direct_tension", **params)
    assert t["TS_MPa"] is not None and math.isfinite(t["TS_MPa"]) and t["TS_MPa"] > 0


def test_base_case_is_quasi_static(scene):
    r = scene("uniaxial_compression", WD=8)
    assert r["max_ke_over_work_prepeak"] < KE_LIMIT_BASE
    assert r["max_extent_ratio_elastic"] < 1.01


# The bond keeper's lag creates no energy (model version 3): at a keeper period three times the
# default the broken interfaces that close again between passes are seated where they are found.
# Model version 2 pushed them back from their installed position at once, and this w/d-10 test came
# out at 455-1240 MPa with kinetic energy 1400 times the platens' work (seeds 1-3), as regression
# set098 did once at the default period (UCS 7.8 c).
def test_a_long_keeper_period_creates_no_energy(scene):
    common = dict(WD=10, DENSITY_SCALING=10, SEED=2)
    lagging = scene("uniaxial_compression", KEEPER_STEPS=30, **common)
    careful = scene("uniaxial_compression", KEEPER_STEPS=5, **common)
    assert lagging["max_ke_over_work_prepeak"] < KE_LIMIT_BASE
    assert lagging["UCS_MPa"] == pytest.approx(careful["UCS_MPa"], rel=0.15)


def test_a_setting_that_cannot_be_stable_is_refused():
    with pytest.raises(parameters.ParameterError, match="cannot be stable"):
        parameters.validate({"DT_SAFETY": 0.6, "DAMPING": 0.5})
    with pytest.raises(parameters.ParameterError, match=r"DT_SAFETY=1.5 is out of range"):
        parameters.validate({"DT_SAFETY": 1.5})


# Confined compression (w/d 8): the isotropic stage settles and the axial stage stays quasi-static
# from a near-unconfined σ3 to one of the order of the UCS, at the micro-parameter extremes.
CONFINED_HARD_CASES = {
    "sigma3=0.1MPa": dict(SIGMA3=0.1), "sigma3=60MPa": dict(SIGMA3=60),
    "k*=1": dict(K_STAR=1, SIGMA3=10), "k*=20": dict(K_STAR=20, SIGMA3=10),
    "phi_b=0": dict(PHI_B=0, SIGMA3=10), "phi_b=60": dict(PHI_B=60, SIGMA3=10),
    "t,c=0.1MPa": dict(T_BOND=0.1, C_BOND=0.1, SIGMA3=0.05), "t,c=1000MPa": dict(T_BOND=1000, C_BOND=1000, SIGMA3=100),
    # the envelope calibration's levers at the ends of the sweep's ranges, and their strongest corner
    "mu=0.1": dict(MU=0.1, SIGMA3=10), "mu=1": dict(MU=1.0, SIGMA3=10),
    "phi_b=60,mu=1,sigma3=60MPa": dict(PHI_B=60, MU=1.0, SIGMA3=60),
}


@pytest.mark.parametrize("case", list(CONFINED_HARD_CASES))
def test_confined_hard_case_is_stable(scene, case):
    params = {"WD": 8, "MAX_STRAIN": 0.04, **CONFINED_HARD_CASES[case]}
    r = scene("confined_compression", **params)
    for key in ("E_GPa", "nu", "sigma1_peak_MPa"):
        assert r[key] is not None and math.isfinite(r[key]), key
    assert r["E_GPa"] > 0 and r["sigma1_peak_MPa"] > params["SIGMA3"]
    assert r["confinement_mean_MPa"] == pytest.approx(params["SIGMA3"], rel=0.02)
    assert r["max_ke_over_work_prepeak"] < KE_LIMIT
    assert r["max_extent_ratio_elastic"] < EXTENT_LIMIT


# The Brazilian disc, coarse (w/d 10, about 80 particles) at the micro-parameter extremes: each jaw
# holds at least three particles (one alone is a pin: the disc turned out of the line of load at
# 0.1 t with no bond broken, kinetic energy 22 % of the jaws' work), the load stays quasi-static
# and the disc splits at a load of the order of its bonds' strength.  MAX_STRAIN 1 %: k* 20 crushes
# by the jaws at 2 % strain; stability, not the peak, is the point here.
BRAZILIAN_HARD_CASES = {
    "w/d=10": {}, "k*=1": dict(K_STAR=1), "k*=20": dict(K_STAR=20),
    "t,c=0.1MPa": dict(T_BOND=0.1, C_BOND=0.1), "t,c=1000MPa": dict(T_BOND=1000, C_BOND=1000),
}


@pytest.mark.parametrize("case", list(BRAZILIAN_HARD_CASES))
def test_brazilian_hard_case_is_stable(scene, case):
    params = {"WD": 10, "MAX_STRAIN": 0.01, **BRAZILIAN_HARD_CASES[case]}
    r = scene("brazilian", **params)
    assert r["BTS_MPa"] is not None and math.isfinite(r["BTS_MPa"]) and r["BTS_MPa"] > 0
    assert min(r["jaw_particles"]) >= 3 and r["jaw_arc_deg"] >= 20
    assert r["max_ke_over_work_prepeak"] < (KE_LIMIT_BASE if not case.startswith("t,c") else KE_LIMIT)
    assert r["max_extent_ratio_elastic"] < EXTENT_LIMIT
    t = params.get("T_BOND", parameters.defaults("brazilian")["T_BOND"])
    # the strong disc is still elastic at 1 % strain; on this coarse disc the split can come early
    # (k* 20, shear bonds ten times softer: its first 4 % drop at 0.23 t)
    if t < 100:
        assert r["BTS_MPa"] > 0.2 * t
