"""The Brazilian scene on a small disc (w/d 30, about 750 particles, ~10 s): the split load scales
with the bond tensile strength; impossible discs are refused before anything runs."""
import pytest

from conftest import assert_refused

BRAZILIAN = "brazilian"
WD = 30


def test_bts_scales_with_t_and_comes_near_the_direct_tension_strength(scene):
    base, strong = scene(BRAZILIAN, WD=WD), scene(BRAZILIAN, WD=WD, T_BOND=8)
    assert strong["BTS_MPa"] / base["BTS_MPa"] == pytest.approx(2.0, rel=0.2)
    # the split, not the later crushing of the cracked disc: of the order of TS (2.3-2.4 MPa at the base)
    assert 1.5 < base["BTS_MPa"] < 6.0
    assert base["stopped_by"] == "split" and base["jaw_particles"][0] >= 3
    # the disc splits along its loaded diameter (not at the jaws), its first cracks where the
    # elastic tension is highest (Hondros: within 4 % of the centre's over the central third, 74 %
    # at 0.6 R, compressive beyond 0.75 R for jaws of 20°)
    assert base["first_cracks_on_diameter_fraction"] >= 0.8
    assert base["first_cracks_elastic_stress_ratio"] >= 0.75


@pytest.mark.parametrize("params, needle", [
    (dict(DIAMETER=0), "DIAMETER=0 is out of range"),
    (dict(DIAMETER=-0.05), "DIAMETER=-0.05 is out of range"),
    (dict(JAW_ANGLE=0), "JAW_ANGLE=0 is out of range"),
])
def test_impossible_discs_are_refused_before_anything_runs(tmp_path, cache_dir, params, needle):
    assert_refused(BRAZILIAN, tmp_path, cache_dir, needle, **params)


def test_bts_ratio_pairs_each_disc_with_its_direct_tension_test():
    import pandas as pd
    from analysis.studies import bts_ratio
    rows = []
    for point, t, factor in (("base", 4.0, 1.25), ("t8", 8.0, 1.5)):
        for seed in (1, 2, 3):
            ts = 0.6 * t * (1 + 0.01 * seed)
            rows.append(dict(job=f"brazilian_{point}_seed{seed}", T_BOND=t, K_STAR=2.0, BTS_MPa=factor * ts,
                             TS_MPa=float("nan"), first_cracks_on_diameter_fraction=1.0))
            rows.append(dict(job=f"dtt_{point}_seed{seed}", T_BOND=t, K_STAR=2.0, BTS_MPa=float("nan"), TS_MPa=ts))
    table = bts_ratio.ratio_table(pd.DataFrame(rows))
    assert table.loc["base", "BTS_over_TS"] == pytest.approx(1.25)
    assert table.loc["base", "BTS_over_TS_sd"] == pytest.approx(0.0, abs=1e-12)
    assert table.loc["t8", "pairs"] == 3
    assert "T_BOND 4 → 8: BTS/TS 1.50 (+20 %)" in bts_ratio.report(table)


def test_bts_relationship_is_fitted_in_eq19s_form_for_the_brazilian_calibration():
    """Synthetic Brazilian tests with BTS/t = 0.9 - 0.1 ln k* (and a small scatter): the fit
    recovers it; t/c and φb, which do nothing here, are reported as not significant."""
    import math
    import numpy as np
    import pandas as pd
    from analysis.studies import bts_ratio
    rng = np.random.default_rng(5)
    rows = []
    for point, (k, t, phib) in {"base": (2.0, 4.0, 35), "k1.5": (1.5, 4.0, 35), "k3.5": (3.5, 4.0, 35),
                                "t2": (2.0, 2.0, 35), "t8": (2.0, 8.0, 35), "phib15": (2.0, 4.0, 15)}.items():
        for seed in (1, 2, 3):
            bts = t * (0.9 - 0.1 * math.log(k)) * (1 + rng.normal(0, 0.005))
            rows.append(dict(job=f"brazilian_{point}_seed{seed}", K_STAR=k, T_BOND=t, C_BOND=40.0, E_STAR=20.0,
                             PHI_B=phib, BTS_MPa=bts))
    rel = bts_ratio.bts_relationship(pd.DataFrame(rows))
    fit = rel["eq19_BTS"]
    assert fit["coefficients"]["ln_k_star"]["ci95"][0] < -0.1 < fit["coefficients"]["ln_k_star"]["ci95"][1]
    assert fit["loo_error_pct"] < 1.0 and not fit["other_groups_test"]["supported"]
    assert rel["domain"]["K_STAR"] == [1.5, 3.5]
    assert "BTS/t on k*" in "\n".join(bts_ratio.relationship_markdown(rel))


def test_one_seating_crack_by_a_jaw_counts_as_one_crack_out_of_place():
    """The first ten cracks of the w/d 45 reference disc (seed 1, brazilian_rate): nine on the
    diameter in its tensile zone, one by the bottom jaw where Hondros's stress is about -5 times the
    centre's tension.  The mean stress ratio falls to 0.32 with that one crack; the fraction in
    tension says 0.9."""
    import math
    from analysis.lab import lab_measurements as lm
    xy = [[0.168, -0.94], [-0.111, 0.423], [-0.116, -0.024], [-0.087, -0.058], [-0.048, -0.408],
          [0.008, 0.191], [0.059, 0.275], [0.034, 0.566], [0.049, 0.359], [-0.004, -0.213]]
    assert lm.first_cracks_in_tension_fraction(xy, math.radians(10)) == pytest.approx(0.9)
    assert lm.first_cracks_stress_ratio(xy, math.radians(10)) < 0.4
    assert lm.first_cracks_in_tension_fraction([[0.5, 0.0]], math.radians(10)) == 0.0     # off the diameter


def test_cracks_in_tension_are_judged_by_the_jaws_actual_arc():
    """A coarse disc's jaw is widened to hold three particles (w/d 10: up to 32°, against the 20°
    input): Hondros's tension then turns to compression nearer the centre, so a crack at 0.6 R on
    the diameter is in tension under a 20° jaw (ratio 0.74) and not under a 32° one (0.42)."""
    import pandas as pd
    from analysis.studies import bts_ratio
    runs = pd.DataFrame([{"first_cracks_xy": "[[0.0, 0.6]]", "JAW_ANGLE": 20.0, "jaw_arc_deg": 20.0},
                         {"first_cracks_xy": "[[0.0, 0.6]]", "JAW_ANGLE": 20.0, "jaw_arc_deg": 32.0},
                         {"first_cracks_xy": "[[0.0, 0.6]]", "JAW_ANGLE": 20.0}])   # older record: the input
    assert bts_ratio.cracks_in_tension(runs).tolist() == [1.0, 0.0, 1.0]
