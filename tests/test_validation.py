"""Validation tables: our calibrated properties beside the lab's and the paper's numerical ones."""
import json
import os

import pandas as pd
import pytest

from analysis.calibration import validation
from analysis.calibration.calibrate_rock import PROPS
from analysis.campaign.records import REPO


def fake_result(name, target, achieved):
    return {"rock": name, "simulations": 8, "converged": True, "target": target,
            "wall_time_s": 600.0, "simulation_time_s": 900.0,
            "coefficients_campaign": {"complete": True, "sets_fitted": 100, "sets_planned": 100},
            "achieved": {k: {"mean": v, "sd": 0.01 * v} for k, v in achieved.items()},
            "cov_pct": {k: 0.0 for k in PROPS},
            "micro_parameters": {"K_STAR": 2.5, "E_STAR": 70.0, "T_BOND": 20.0, "C_BOND": 80.0, "PHI_B": 35.0}}


def test_tables_put_the_papers_numerical_values_beside_ours(tmp_path):
    lab = {"UCS_MPa": 192.0, "TS_MPa": 13.0, "E_GPa": 72.0, "nu": 0.2}
    ours = {"UCS_MPa": 190.0, "TS_MPa": 13.1, "E_GPa": 71.0, "nu": 0.201}
    (tmp_path / "granite.json").write_text(json.dumps(fake_result("granite", lab, ours)))
    lab_h = {"UCS_MPa": 50.8, "TS_MPa": 4.0, "E_GPa": 11.0, "nu": 0.2}
    (tmp_path / "hawkesbury.json").write_text(json.dumps(fake_result("hawkesbury", lab_h, lab_h)))
    assert validation.main([], folder=str(tmp_path)) == 0
    t6 = pd.read_csv(tmp_path / "table6.csv", index_col="rock")
    assert t6.loc["granite", "paper_UCS_MPa"] == pytest.approx(188.53)     # the paper's Table 6
    assert t6.loc["hawkesbury", "paper_UCS_MPa"] == pytest.approx(58.6)    # the paper's Table 8
    assert t6.loc["granite", "yade_E_GPa"] == pytest.approx(71.0)
    assert t6.loc["granite", "first_guess_fit_sets"] == 100               # what the first guess rested on
    assert t6.loc["granite", "wall_time_min"] == pytest.approx(10.0)
    assert t6.loc["granite", "simulation_time_min"] == pytest.approx(15.0)
    t7 = pd.read_csv(tmp_path / "table7.csv", index_col="rock")
    assert t7.loc["granite", "paper_k_star"] == pytest.approx(2.582)
    assert t6.loc["granite", "paper_cov_UCS_MPa_pct"] == pytest.approx(1.289)   # the paper's COV
    assert t6.loc["hawkesbury", "paper_cov_UCS_MPa_pct"] == pytest.approx(10.08)
    text = (tmp_path / "validation.md").read_text()
    assert "Not yet calibrated: sandstone, transjurane, coal" in text
    assert "| granite | lab | 192 | 13 | 72 | 0.2 |" in text                 # Table 6 layout
    assert "|  | YADE (ours) | 190 ± 1.9 |" in text
    assert "| granite | 2.5 / 2.582 |" in text                              # Table 7: ours / paper's


def test_a_result_started_from_an_earlier_fit_is_named(tmp_path):
    from analysis.calibration import inversion as cal
    coefficients_path = validation.os.path.join(validation.records.REPO, "results", "regression", "coefficients.json")
    coefficients = json.load(open(coefficients_path))
    lab = {"UCS_MPa": 192.0, "TS_MPa": 13.0, "E_GPa": 72.0, "nu": 0.2}
    guess = cal.first_guess(cal.Target("granite", **lab), coefficients)
    current = dict(fake_result("granite", lab, lab), first_guess=guess)
    lab_s = {"UCS_MPa": 107.5, "TS_MPa": 11.3, "E_GPa": 35.4, "nu": 0.252}
    guess_s = cal.first_guess(cal.Target("sandstone", **lab_s), coefficients)
    earlier = dict(fake_result("sandstone", lab_s, lab_s), first_guess=dict(guess_s, C_BOND=1.05 * guess_s["C_BOND"]))
    (tmp_path / "granite.json").write_text(json.dumps(current))
    (tmp_path / "sandstone.json").write_text(json.dumps(earlier))
    assert validation.main([], folder=str(tmp_path), coefficients_path=coefficients_path) == 0
    t6 = pd.read_csv(tmp_path / "table6.csv", index_col="rock")
    assert bool(t6.loc["granite", "first_guess_from_current_fit"]) is True
    assert bool(t6.loc["sandstone", "first_guess_from_current_fit"]) is False
    text = (tmp_path / "validation.md").read_text()
    assert "earlier regression fit than the current coefficients.json: sandstone (" in text


def test_fit_check_measures_the_fits_error_on_a_calibrated_rock():
    from analysis.calibration import inversion as cal
    from analysis.fits.regression import PAPER
    coefficients = {name: {"terms": [k for k in coef if k not in ("const", "R2")],
                           "coefficients": {k: {"value": v} for k, v in coef.items() if k != "R2"}}
                    for name, coef in PAPER.items()}
    micro = {"K_STAR": 2.5, "E_STAR": 70.0, "T_BOND": 20.0, "C_BOND": 80.0, "PHI_B": 35.0}
    exact = cal.predict_macro(micro, coefficients)
    # the simulated rock is the fit's own prediction, but 10 % stronger in compression
    achieved = dict(exact, UCS_MPa=1.1 * exact["UCS_MPa"])
    check = validation.fit_check(fake_result("granite", achieved, achieved), coefficients)
    assert check["predicted_UCS_MPa_error_pct"] == pytest.approx(100 * (1 / 1.1 - 1))
    assert check["predicted_E_GPa_error_pct"] == pytest.approx(0, abs=1e-9)
    # the first guess for that rock's properties inverts the fit: same k*, E*, t; a c 10 % up
    assert check["first_guess_K_STAR_off_pct"] == pytest.approx(0, abs=1e-6)
    assert check["first_guess_E_STAR_off_pct"] == pytest.approx(0, abs=1e-6)
    assert check["first_guess_C_BOND_off_pct"] > 10


def test_micro_parameters_moved_from_the_older_model_calibration(tmp_path):
    import json
    from analysis.campaign import records
    from analysis.calibration import validation
    (tmp_path / "model_v1").mkdir()
    (tmp_path / "model_v1" / "granite.json").write_text(json.dumps(
        {"micro_parameters": {"E_STAR": 80.0, "K_STAR": 2.5, "T_BOND": 20.0}}))
    results = {"granite": {"model_version": records.MODEL_VERSION,
                           "micro_parameters": {"E_STAR": 84.0, "K_STAR": 2.5, "T_BOND": 19.0}},
               "coal": {"micro_parameters": {"E_STAR": 1.0}}}      # older model: nothing to compare
    moved = validation.moved_micro_parameters(results, str(tmp_path)).set_index("parameter")
    assert moved.loc["E_STAR", "change_pct"] == pytest.approx(5.0)
    assert moved.loc["T_BOND", "change_pct"] == pytest.approx(-5.0)
    text = validation.moved_markdown(results, str(tmp_path))
    assert "| granite |" in text and "+5.0" in text and "coal" not in text


def test_the_envelope_table_says_where_each_calibration_started_and_sets_the_four_property_cost_beside(tmp_path):
    import json
    import pandas as pd
    from analysis.calibration import validation
    t6 = pd.DataFrame({"envelope_calibrated": ["m_i", "no"], "error_m_i": [4.2, float("nan")], "lab_m_i": [32.0, 9.0],
                       "yade_m_i": [33.3, float("nan")], "sd_m_i": [1.1, float("nan")], "yade_phi_deg": [48.0, float("nan")],
                       "simulations": [21, 15], "simulation_time_min": [300.0, 200.0]}, index=["granite", "marble"])
    (tmp_path / "granite.json").write_text(json.dumps({"micro_parameters": {"PHI_B": 44.0},
                                                       "first_guess_from": "four-property calibration"}))
    (tmp_path / "granite_four_properties.json").write_text(json.dumps({"simulations": 15, "simulation_time_s": 9000.0}))
    text = validation.envelope_markdown(t6, str(tmp_path))
    row = next(line for line in text.splitlines() if line.startswith("| granite"))
    assert "four-property calibration | 15, 150" in row and "| 44 | 0.5 |" in row
    assert "marble" not in text                         # not calibrated to its envelope
    assert all(line.count("|") == 12 for line in text.splitlines() if line.startswith("|"))
    # its micro-parameters kept, the four-property runs copied: said beside the simulations run
    (tmp_path / "granite.json").write_text(json.dumps({"micro_parameters": {"PHI_B": 35.0, "MU": 0.5}, "runs_copied": 6,
                                                       "first_guess_from": "four-property calibration"}))
    row = next(line for line in validation.envelope_markdown(t6, str(tmp_path)).splitlines() if line.startswith("| granite"))
    assert "| 21 (+6 copied) |" in row


def test_a_rock_whose_tangent_nu50_exceeds_one_is_said_to_dilate_before_half_its_strength():
    def rock(nu50):
        return {"modulus": "initial", "moduli": {"E_GPa": {"mean": 20.0}, "E50_GPa": {"mean": 15.0},
                                                 "nu": {"mean": 0.3}, "nu50": {"mean": nu50}}}
    text = validation.moduli_markdown({"stiff": rock(0.45), "weak": rock(1.2)})
    assert "ν50 above 1 (weak)" in text and "stiff)" not in text
    assert "ν50 above 1" not in validation.moduli_markdown({"stiff": rock(0.45)})


def test_an_envelope_calibration_s_first_guess_is_traced_to_the_regressions_through_its_four_property_start(tmp_path):
    """An envelope first guess names μ, which the regressions do not give (compared on the four they
    give); one started from the four-property calibration is that one's first guess."""
    import json
    from analysis.calibration import inversion as cal
    from analysis.calibration import validation
    coefficients = json.load(open(os.path.join(REPO, "results", "regression", "coefficients.json")))
    target = {"UCS_MPa": 107.5, "TS_MPa": 11.3, "E_GPa": 35.4, "nu": 0.252}
    guess = cal.first_guess(cal.Target("sandstone", *target.values()), coefficients, phi_b=35.0, check=False)
    four = {"rock": "sandstone", "target": target, "first_guess": guess}
    assert validation.from_current_fit(dict(four, first_guess=dict(guess, MU=0.6)), coefficients) is True
    assert validation.from_current_fit(dict(four, first_guess=dict(guess, C_BOND=1.0)), coefficients) is False
    enveloped = dict(four, first_guess=dict(guess, C_BOND=1.0, MU=0.5), first_guess_from="four-property calibration")
    (tmp_path / "sandstone_four_properties.json").write_text(json.dumps(four))
    assert validation.from_current_fit(validation.chain_start(enveloped, str(tmp_path), "sandstone"), coefficients) is True
