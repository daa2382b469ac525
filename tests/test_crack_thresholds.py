"""Crack initiation and crack damage read off compression curves (no YADE): the thresholds of
curves whose answer is known, and what the committed regression records say about the model."""
import json
import os

import numpy as np
import pandas as pd
import pytest

from analysis.lab import crack_thresholds as ct
from analysis.studies import crack_thresholds as study
from conftest import REPO


def synthetic_curve(peak=100e6, nu=0.25, dilation_from=None, b=625.0, crack_from=None, n=201, E=50e9):
    """A compression curve up to its peak: elastic (lateral = ν × axial); above ``dilation_from`` (a
    fraction of the peak) the lateral strain gains b ε_x², ε_x = (σ - σ0)/E, so that the tangent ratio
    dε_l/dε_a = ν + 2 b ε_x reaches 1 at σ = σ0 + E (1 - ν) / (2 b); cracks (1 % of the bonds) from
    ``crack_from`` (a fraction of the peak) on."""
    stress = np.linspace(0.0, peak, n)
    axial = stress / E
    lateral = nu * axial
    if dilation_from is not None:
        lateral = lateral + b * (np.clip(stress - dilation_from * peak, 0.0, None) / E) ** 2
    cracked = np.zeros(n) if crack_from is None else np.where(stress > crack_from * peak, 0.01, 0.0)
    return pd.DataFrame({"stress_Pa": stress, "local_strain_xx": lateral, "local_strain_yy": -axial,
                         "cracked_fraction": cracked})


def test_an_elastic_curve_compacts_to_its_peak_and_never_cracks():
    t = ct.thresholds(synthetic_curve())
    assert t["crack_damage"] == 1.0 and t["crack_initiation"] == 1.0 and t["cracked_fraction_at_peak"] == 0.0


def test_the_damage_threshold_is_where_the_tangent_ratio_reaches_one():
    peak, E, nu, b = 100e6, 50e9, 0.25, 625.0
    for start in (0.1, 0.3, 0.5):
        curve = synthetic_curve(peak=peak, nu=nu, dilation_from=start, b=b, E=E, n=4001)
        sigma_cd = start * peak + E * (1 - nu) / (2 * b)          # 30 MPa above the start
        assert ct.thresholds(curve)["crack_damage"] == pytest.approx(sigma_cd / peak, abs=1e-3)
    # dilatancy that would start past the peak: the specimen compacts up to it
    assert ct.thresholds(synthetic_curve(dilation_from=0.9, b=b))["crack_damage"] == 1.0


def test_the_initiation_threshold_is_the_first_stress_past_the_broken_fraction():
    curve = synthetic_curve(crack_from=0.42, n=1001)
    assert ct.thresholds(curve)["crack_initiation"] == pytest.approx(0.42, abs=2e-3)
    assert ct.thresholds(curve, fraction=0.02)["crack_initiation"] == 1.0


def test_samples_after_the_peak_are_not_read():
    curve = synthetic_curve(crack_from=0.5)
    tail = pd.DataFrame({"stress_Pa": [50e6, 20e6], "local_strain_xx": [1.0, 2.0], "local_strain_yy": [-1.0, -1.0],
                         "cracked_fraction": [0.5, 0.6]})
    t = ct.thresholds(pd.concat([curve, tail], ignore_index=True))
    assert t["crack_damage"] == 1.0 and t["cracked_fraction_at_peak"] == pytest.approx(0.01)


def test_a_curve_without_the_gauge_strains_is_refused_naming_them():
    curve = synthetic_curve().drop(columns=["local_strain_xx"])
    with pytest.raises(ct.CurveError, match="local_strain_xx"):
        ct.thresholds(curve)


@pytest.fixture(scope="module")
def regression_table():
    runs_csv = os.path.join(REPO, "results", "regression", "runs.csv")
    if not os.path.exists(runs_csv):
        pytest.skip("no regression campaign committed")
    from analysis.campaign import records
    return study.measure(records.read_runs(runs_csv), os.path.join(REPO, "results", "regression"))


def test_on_the_regression_records_a_high_k_star_dilates_early_and_e_star_and_c_do_not_matter(regression_table):
    fitted = study.fits(regression_table)
    cd = fitted["crack_damage"]
    assert cd["coefficients"]["K_STAR"]["value"] < 0 and cd["coefficients"]["K_STAR"]["p_value"] < 1e-6
    assert cd["coefficients"]["t_over_c"]["value"] > 0
    assert cd["r_squared"] > 0.8
    # scale-free: E* and c add nothing to a ratio of stresses at a given t/c
    assert min(cd["with_scale_terms"]["p_values"].values()) > 0.05
    low = regression_table[regression_table["K_STAR"] < 3]["crack_damage"].median()
    high = regression_table[regression_table["K_STAR"] > 5]["crack_damage"].median()
    assert low > 0.8 and high < 0.5
    # the boundaries (platens, the specimen's width) tell the same story as the central gauge
    from analysis.reporting import rank_correlation
    assert rank_correlation(regression_table["crack_damage"], regression_table["crack_damage_boundary"]) > 0.8
    # cracking starts before dilatancy in every set
    assert (regression_table["crack_initiation"] <= regression_table["crack_damage"] + 1e-9).all()


def test_a_tangent_nu50_above_one_goes_with_dilatancy_before_half_the_strength(regression_table):
    agree = study.nu50_agreement(regression_table)
    assert agree["agree"] >= 0.9 * agree["of"]


def test_a_user_s_rock_that_dilates_early_is_said_so_and_a_stiff_one_is_not(capsys):
    if not os.path.exists(study.FIT_JSON):
        pytest.skip("no crack-threshold fit committed")
    from yade_scripts import calibrated_rock
    calibrated_rock.micro_parameters(micro={"K_STAR": 6.5, "T_BOND": 2.0, "C_BOND": 20.0})
    err = capsys.readouterr().err
    assert "dilates from about" in err and "k*=6.5" in err
    calibrated_rock.micro_parameters(micro={"K_STAR": 1.8, "T_BOND": 10.0, "C_BOND": 30.0})
    assert "dilates" not in capsys.readouterr().err


def test_the_base_s_thresholds_do_not_depend_on_the_default_loading():
    folder = study.COST_ACCURACY
    if not os.path.exists(os.path.join(folder, "chosen.json")):
        pytest.skip("no cost-accuracy campaign committed")
    import json
    from analysis.campaign import records
    chosen = json.load(open(os.path.join(folder, "chosen.json")))["ucs"]["setting"]
    check = study.loading_check(records.read_runs(os.path.join(folder, "runs.csv")), folder, chosen)
    assert list(check.index) == ["reference", chosen] and (check["seeds"] == 3).all()
    assert abs(check.loc[chosen, "crack_initiation"] - check.loc["reference", "crack_initiation"]) < 0.02
    assert abs(check.loc[chosen, "crack_damage"] - check.loc["reference", "crack_damage"]) < 0.1


def test_the_rocks_placed_on_the_fit_are_the_rock_table_s_calibrations_not_their_variants(tmp_path):
    """granite_brazilian.json (granite's TS read as a BTS) is granite too: one row per rock."""
    import os
    import shutil
    from analysis.studies import crack_thresholds as ct_study
    folder = os.path.join(ct_study.records.REPO, "results", "calibration")
    for name in ("granite.json", "granite_brazilian.json"):
        shutil.copy(os.path.join(folder, name), tmp_path / name)
    fitted = {r: {"coefficients": {k: {"value": v} for k, v in (("const", 0.5), ("K_STAR", 0.0), ("t_over_c", 0.0),
                                                                  ("PHI_B", 0.0))}} for r in ct_study.RESPONSES}
    rocks = ct_study.calibrated_rocks(fitted, str(tmp_path))
    assert list(rocks.index) == ["granite"]
    assert rocks.loc["granite", "t_over_c"] > 0.2          # direct tension's t (21.8 of c 99.6), not the BTS one's


def test_a_rock_s_own_thresholds_are_read_off_its_envelope_s_unconfined_runs_of_the_same_micro_parameters(tmp_path):
    """The calibration's UCS curves are not committed; its envelope's are: its σ3 = 0 runs give the
    rock's measured σci and σcd beside the fit's, but only for the micro-parameters calibrated."""
    from analysis.campaign import records
    micro = {"E_STAR": 25.0, "K_STAR": 5.3, "T_BOND": 1.6, "C_BOND": 11.8, "PHI_B": 35.0}
    (tmp_path / "coal" / "records").mkdir(parents=True)
    rows = []
    for seed, (dilation, crack) in enumerate([(0.3, 0.1), (0.3, 0.2)], start=1):   # σcd 0.6, σci 0.1 and 0.2
        synthetic_curve(dilation_from=dilation, crack_from=crack).to_csv(tmp_path / "coal" / "records" / f"s0_{seed}.csv")
        rows.append({"job": f"s0_{seed}", "SIGMA3": 0.0, "stopped_by": "post_peak_drop", "curve_csv": f"s0_{seed}.csv"})
    rows.append({"job": "s10_1", "SIGMA3": 10.0, "stopped_by": "post_peak_drop", "curve_csv": "missing.csv"})
    pd.DataFrame(rows).to_csv(tmp_path / "coal" / "runs.csv", index=False)
    envelope = {"rock": "coal", "wd": 20.0, "micro_parameters": dict(micro, MU=0.5),
                "model_version": records.MODEL_VERSION, "loading_defaults": records.loading_defaults()}
    (tmp_path / "coal.json").write_text(json.dumps(envelope))
    seen = study.envelope_unconfined("coal", micro, str(tmp_path))
    assert seen["measured_seeds"] == 2 and seen["measured_wd"] == 20.0
    assert seen["crack_damage_measured"] == pytest.approx(0.6, abs=0.01)
    assert seen["crack_initiation_measured"] == pytest.approx(0.15, abs=0.01)
    # a rock calibrated again since (another c) or an envelope of an older model is not its measurement
    for other, env in ((dict(micro, C_BOND=12.5), envelope), (micro, dict(envelope, model_version=records.MODEL_VERSION - 1))):
        (tmp_path / "coal.json").write_text(json.dumps(env))
        missed = study.envelope_unconfined("coal", other, str(tmp_path))
        assert missed["measured_seeds"] == 0 and np.isnan(missed["crack_damage_measured"])
    assert study.envelope_unconfined("granite", micro, str(tmp_path))["measured_seeds"] == 0
