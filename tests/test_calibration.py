"""Calibration maths with the paper's own coefficients: the paper's Table 7 is the first guess."""
import json
import math
import os

import pytest

from analysis.calibration import inversion as cal
from analysis.fits.regression import PAPER


def paper_coefficients():
    out = {}
    for name, coef in PAPER.items():
        terms = [k for k in coef if k not in ("const", "R2")]
        out[name] = {"terms": terms, "coefficients": {k: {"value": v} for k, v in coef.items() if k != "R2"}}
    return out


ROCKS = {"granite": cal.Target("granite", 192.0, 13.0, 72.0, 0.200),
         "coal": cal.Target("coal", 22.3, 0.88, 18.48, 0.303)}
# the paper's Table 7
TABLE7 = {"granite": (2.582, 73.774, 23.102, 84.53), "coal": (5.015, 21.662, 1.631, 11.01)}


@pytest.mark.parametrize("rock", list(ROCKS))
def test_first_guess_reproduces_the_papers_table_7(rock):
    g = cal.first_guess(ROCKS[rock], paper_coefficients(), phi_b=35.0)
    k, e, t, c = TABLE7[rock]
    assert g["K_STAR"] == pytest.approx(k, rel=0.01)
    assert g["E_STAR"] == pytest.approx(e, rel=0.01)
    assert g["T_BOND"] == pytest.approx(t, rel=0.01)
    assert g["C_BOND"] == pytest.approx(c, rel=0.03)


def test_unreachable_targets_are_refused_with_the_range():
    coef = paper_coefficients()
    with pytest.raises(cal.CalibrationError, match=r"nu=0.6|must be below 0.5"):
        cal.check_reachable(cal.Target("x", 100, 10, 50, 0.6), coef)
    # Eq 15 with 1 <= k* <= 20 gives 0.053 <= nu <= 0.517
    with pytest.raises(cal.CalibrationError, match=r"nu=0.04: out of reach.*0.053 <= nu <= 0.517"):
        cal.check_reachable(cal.Target("x", 100, 10, 50, 0.04), coef)
    with pytest.raises(cal.CalibrationError, match="UCS_MPa=20.*out of reach.*UCS >"):
        cal.check_reachable(cal.Target("x", 20, 15, 70, 0.2), coef)
    with pytest.raises(cal.CalibrationError, match="TS_MPa=-1"):
        cal.check_reachable(cal.Target("x", 100, -1, 50, 0.2), coef)


def test_a_correction_step_moves_each_property_toward_its_target():
    coef = paper_coefficients()
    target = ROCKS["granite"]
    micro = cal.first_guess(target, coef)
    achieved = {"UCS_MPa": 170.0, "TS_MPa": 12.0, "E_GPa": 70.0, "nu": 0.19}
    new = cal.correct(micro, target, achieved, coef)
    assert new["K_STAR"] > micro["K_STAR"]       # ν too low -> stiffer ratio
    assert new["C_BOND"] > micro["C_BOND"]       # UCS too low -> more cohesion
    assert new["T_BOND"] > micro["T_BOND"] and new["E_STAR"] > micro["E_STAR"]


def test_a_systematic_ucs_misfit_is_taken_out_in_one_correction():
    # a model whose UCS is Eq 20 x 1.18 (as a larger w/d gives) and TS Eq 19 x 1.1: one step lands
    coef = paper_coefficients()
    target = ROCKS["granite"]

    def model(m):
        a, b = cal.ucs_terms(m["K_STAR"], m["PHI_B"], m["E_STAR"], m["T_BOND"], coef)
        return {"UCS_MPa": 1.18 * (a * m["C_BOND"] + b),
                "TS_MPa": 1.1 * m["T_BOND"] * cal.at_k_star(coef, "eq19_TS", m["K_STAR"]),
                "E_GPa": m["E_STAR"] * cal.at_k_star(coef, "eq17_E", m["K_STAR"]),
                "nu": cal.at_k_star(coef, "eq15_nu", m["K_STAR"])}
    micro = cal.first_guess(target, coef)
    first = cal.errors_pct(target, model(micro))
    assert first["UCS_MPa"] > 15 and first["TS_MPa"] > 9
    after = cal.errors_pct(target, model(cal.correct(micro, target, model(micro), coef)))
    assert cal.converged(after) and abs(after["UCS_MPa"]) < 0.1


def test_metrics_of_the_paper():
    assert cal.cov_pair_pct(192, 188.53) == pytest.approx(1.289, abs=0.002)
    assert cal.aarep_pct([10, 20], [11, 18]) == pytest.approx(10.0)
    assert cal.converged({"E_GPa": 1.9, "nu": -1.0, "TS_MPa": 0.5, "UCS_MPa": 2.9})
    assert not cal.converged({"E_GPa": 1.9, "nu": -1.0, "TS_MPa": 0.5, "UCS_MPa": 3.1})


def test_an_elastic_probe_corrects_k_star_and_e_star_and_rederives_the_strengths():
    coef = paper_coefficients()
    target = ROCKS["granite"]
    micro = cal.first_guess(target, coef)
    new = cal.correct_elastic(micro, target, {"E_GPa": 66.0, "nu": 0.21}, coef)
    assert new["K_STAR"] < micro["K_STAR"]       # ν too high -> smaller k*
    assert new["E_STAR"] > micro["E_STAR"]       # E too low -> stiffer bonds
    # t and c are what the first guess would give for the corrected k*, E*
    assert {k: new[k] for k in ("T_BOND", "C_BOND")} == pytest.approx(
        cal.strength_guess(target, new["K_STAR"], new["E_STAR"], 35.0, coef))


def test_calibration_loop_runs_real_simulations_and_logs_each_iteration(tmp_path, cache_dir, monkeypatch):
    from analysis.calibration import calibrate_rock as cr
    monkeypatch.setenv("FJM_CACHE_DIR", cache_dir)
    target = cal.Target("tiny", 60.0, 2.5, 15.0, 0.17)
    said = []
    result = cr.calibrate(target, paper_coefficients(), wd=8, seeds=(1,), max_iter=1, elastic_iter=2, jobs=2,
                          work=str(tmp_path / "work"), echo=said.append)
    stages = [it["stage"] for it in result["iterations"]]
    assert stages[0] == "elastic" and stages[-1] == "full" and result["full_iterations"] == 1
    assert result["simulations_by_kind"] == {"elastic": stages.count("elastic"), "ucs": 1, "dtt": 1}
    assert result["simulations"] == stages.count("elastic") + 2
    # the runs' own times are summed (what a resumed calibration cost over all its calls)
    assert 0 < result["simulation_time_s"] <= 2 * result["wall_time_s"] + 1
    for key in ("UCS_MPa", "TS_MPa", "E_GPa", "nu"):
        assert set(result["achieved"][key]) == {"mean", "sd"} and math.isfinite(result["achieved"][key]["mean"])
    first = result["iterations"][0]
    assert first["micro"] == pytest.approx(cal.first_guess(target, paper_coefficients()))
    # the probe measured E and ν only; its correction moved E toward the target (or it was already there)
    assert set(first["errors_pct"]) == {"E_GPa", "nu"}
    e0 = abs(first["errors_pct"]["E_GPa"])
    e1 = abs(result["iterations"][-1]["errors_pct"]["E_GPa"])
    assert e1 < e0 or e1 <= cal.TOLERANCE_PCT["E_GPa"]
    # progress: one line per finished run, with what it measured
    runs = [line for line in said if line.strip().startswith(("elastic seed", "ucs seed", "dtt seed"))]
    assert len(runs) == result["simulations"]
    assert any("dtt seed 1: TS_MPa" in line for line in runs)
    # where its final runs are, relative to the repository: a clone elsewhere writes the same result
    assert not os.path.isabs(result["final_records"])
    assert os.path.isdir(os.path.join(cr.REPO, result["final_records"]))


def test_command_line_refusals_before_any_simulation(capsys):
    from analysis.calibration import calibrate_rock as cr
    assert cr.main(["ROCK=basalt"]) == 2
    assert "ROCK=basalt: not in" in capsys.readouterr().err
    assert cr.main(["NAME=x", "UCS=100", "TS=5"]) == 2
    assert "missing: E, NU" in capsys.readouterr().err
    assert cr.main(["NAME=x", "UCS=100", "TS=5", "E=-3", "NU=0.2"]) == 2
    assert "E_GPa=-3.0: must be a positive number" in capsys.readouterr().err
    assert cr.main(["ROCK=granite", "SEEDS=0"]) == 2
    assert "SEEDS=0: must be an integer in [1, 10]" in capsys.readouterr().err
    assert cr.main(["ROCK=granite", "PHI_B=95"]) == 2
    assert "PHI_B=95 is out of range" in capsys.readouterr().err


def test_a_verification_record_is_reused_only_for_the_same_inputs(tmp_path, cache_dir, monkeypatch):
    from analysis.calibration import calibrate_rock as cr
    monkeypatch.setenv("FJM_CACHE_DIR", cache_dir)
    micro = {"K_STAR": 2.0, "E_STAR": 20.0, "T_BOND": 4.0, "C_BOND": 40.0, "PHI_B": 35.0}
    first = cr.run_scene("elastic", micro, 8, 1, str(tmp_path))
    path = tmp_path / "elastic_seed1.json"
    stamp = path.stat().st_mtime_ns
    assert cr.run_scene("elastic", micro, 8, 1, str(tmp_path)) == first and path.stat().st_mtime_ns == stamp
    stiffer = cr.run_scene("elastic", dict(micro, E_STAR=40.0), 8, 1, str(tmp_path))
    assert stiffer["E_STAR"] == 40.0
    assert stiffer["E_GPa"] == pytest.approx(2 * first["E_GPa"], rel=0.01)   # E proportional to E*


def test_a_first_guess_outside_the_fitted_ranges_is_flagged():
    coef = dict(paper_coefficients(), domain={"K_STAR": [1.2, 8.0], "C_BOND": [15.0, 120.0]})
    inside = {"K_STAR": 2.5, "C_BOND": 100.0}
    assert cal.outside_domain(inside, coef) == []
    flagged = cal.outside_domain({"K_STAR": 12.0, "C_BOND": 100.0}, coef)
    assert flagged == ["K_STAR=12 outside the fitted [1.2, 8]"]
    assert cal.outside_domain(inside, paper_coefficients()) == []   # no domain recorded: nothing to say


def test_a_curved_eq15_is_inverted_on_its_monotonic_branch():
    coef = paper_coefficients()
    coef["eq15_nu"] = {"terms": ["ln_k_star", "ln_k_star_sq"],
                       "coefficients": {"const": {"value": 0.05}, "ln_k_star": {"value": 0.19},
                                        "ln_k_star_sq": {"value": -0.04}}}
    lo, hi = cal.k_star_bounds(coef)
    assert lo == 1.0 and hi == pytest.approx(math.exp(0.19 / 0.08))   # ν turns over at k* 10.75 (ν 0.276)
    k = cal.k_star_for(0.25, coef)
    assert 0.05 + 0.19 * math.log(k) - 0.04 * math.log(k) ** 2 == pytest.approx(0.25, abs=1e-9)
    with pytest.raises(cal.CalibrationError, match=r"nu=0.28: out of reach; with 1 <= k\* <= 10.8 the model gives 0.050 <= nu <= 0.276"):
        cal.check_reachable(cal.Target("x", 100, 8, 30, 0.28), coef)
    # an elastic correction moves ν by the error through the curve: ν 0.02 too high -> Eq 15 lower by 0.02
    target = cal.Target("x", 100, 8, 30, 0.22)
    new = cal.correct_elastic(cal.first_guess(target, coef), target, {"E_GPa": 30.0, "nu": 0.24}, coef)
    assert cal.at_k_star(coef, "eq15_nu", new["K_STAR"]) == pytest.approx(0.20, abs=1e-9)


def test_reuse_keeps_a_finished_calibration_of_the_same_target_without_simulating(tmp_path, monkeypatch, capsys):
    import json
    from analysis.calibration import calibrate_rock as cr
    monkeypatch.setattr(cr, "REPO", str(tmp_path))
    (tmp_path / "results" / "regression").mkdir(parents=True)
    (tmp_path / "results" / "calibration").mkdir(parents=True)
    (tmp_path / "results" / "regression" / "coefficients.json").write_text(json.dumps(paper_coefficients()))
    from analysis.campaign import records
    done = {"target": {"UCS_MPa": 100.0, "TS_MPa": 8.0, "E_GPa": 30.0, "nu": 0.22}, "wd": 45.0, "seeds": [1, 2, 3],
            "micro_parameters": {"PHI_B": 35.0}, "model_version": records.MODEL_VERSION,
            "coefficients_sha256": cr.file_sha256(str(tmp_path / "results" / "regression" / "coefficients.json"))}
    (tmp_path / "results" / "calibration" / "r.json").write_text(json.dumps(done))
    rock = ["NAME=r", "UCS=100", "TS=8", "E=30", "NU=0.22"]
    assert cr.main(rock + ["REUSE=1"]) == 0
    assert "r: already calibrated" in capsys.readouterr().out
    # another target under the same name is calibrated again: here refused before simulating
    assert cr.main(["NAME=r", "UCS=100", "TS=8", "E=30", "NU=0.6", "REUSE=1"]) == 2
    assert cr.main(rock + ["REUSE=2"]) == 2
    assert "REUSE=2: must be an integer in [0, 1]" in capsys.readouterr().err
    # a calibration made with an older model version, or from another regression fit, is not reused
    path = str(tmp_path / "results" / "calibration" / "r.json")
    target = cal.Target("r", 100.0, 8.0, 30.0, 0.22)
    o = {"WD": 45.0, "SEEDS": 3, "PHI_B": 35.0, "MODULUS": "initial", "coefficients_sha256": done["coefficients_sha256"]}
    assert cr.already_done(path, target, o)
    assert not cr.already_done(path, target, dict(o, coefficients_sha256="another fit"))
    (tmp_path / "results" / "calibration" / "r.json").write_text(json.dumps(dict(done, model_version=1)))
    assert not cr.already_done(path, target, o)
    # ... and is kept as model_v1/ when the new one replaces it
    cr.keep_older_model(path, str(tmp_path / "results" / "calibration"), "r")
    assert json.load(open(tmp_path / "results" / "calibration" / "model_v1" / "r.json"))["model_version"] == 1


def test_modulus_option_chooses_which_moduli_meet_the_targets(tmp_path, cache_dir, monkeypatch, capsys):
    """MODULUS=tangent50 matches E50 and ν50 of the UCS tests (no elastic probes, which measure
    initial moduli only); both pairs are kept in the result so that validation can compare them."""
    from analysis.calibration import calibrate_rock as cr
    rec = {"E_GPa": 20.0, "E50_GPa": 17.0, "nu": 0.2, "nu50": 0.5, "UCS_MPa": 70.0}
    assert cr.measured(rec, "E_GPa") == 20.0 and cr.measured(rec, "E_GPa", "tangent50") == 17.0
    assert cr.measured(rec, "nu", "tangent50") == 0.5 and cr.measured(rec, "UCS_MPa", "tangent50") == 70.0
    assert cr.main(["ROCK=granite", "MODULUS=secant"]) == 2
    assert "MODULUS=secant: must be one of initial, tangent50" in capsys.readouterr().err
    monkeypatch.setenv("FJM_CACHE_DIR", cache_dir)
    result = cr.calibrate(cal.Target("tiny", 60.0, 2.5, 15.0, 0.17), paper_coefficients(), wd=8, seeds=(1,),
                          max_iter=1, elastic_iter=2, jobs=2, work=str(tmp_path / "work"), echo=lambda s: None,
                          modulus="tangent50")
    assert result["simulations_by_kind"] == {"elastic": 0, "ucs": 1, "dtt": 1} and result["modulus"] == "tangent50"
    m = result["moduli"]
    assert result["achieved"]["E_GPa"]["mean"] == pytest.approx(m["E50_GPa"]["mean"])
    assert m["E50_GPa"]["mean"] < m["E_GPa"]["mean"]          # cracking softens the specimen by half the UCS


def test_a_verification_starts_the_costliest_runs_first_and_keeps_each_kinds_seed_order(tmp_path, monkeypatch):
    """Three UCS tests and three DTTs on two workers: the UCS tests go first (so the DTTs fill the
    second core while the third UCS test runs); the properties keep the seeds' order."""
    from analysis.calibration import calibrate_rock as cr
    started = []

    def fake(kind, micro, wd, seed, folder):
        started.append((kind, seed))
        return {"UCS_MPa": 100.0 + seed, "E_GPa": 50.0, "nu": 0.2, "stopped_by": "post_peak_drop"} if kind == "ucs" \
            else {"TS_MPa": 10.0 + seed, "stopped_by": "post_peak_drop"}
    monkeypatch.setattr(cr, "run_scene", fake)
    achieved, _ = cr.verify(dict(E_STAR=20.0, K_STAR=2.0, T_BOND=4.0, C_BOND=40.0, PHI_B=35.0), 10, (1, 2, 3),
                            str(tmp_path), jobs=1, kinds=("ucs", "dtt"))
    assert started == [("ucs", 1), ("ucs", 2), ("ucs", 3), ("dtt", 1), ("dtt", 2), ("dtt", 3)]
    assert achieved["UCS_MPa"]["values"] == [101.0, 102.0, 103.0] and achieved["TS_MPa"]["values"] == [11.0, 12.0, 13.0]


def test_a_calibration_resumed_without_its_runs_curves_keeps_its_figure(tmp_path):
    """In a fresh clone only the verification runs' records are committed, not their curves: the
    resumed calibration must not draw over the committed figure with empty axes."""
    from analysis.calibration import calibrate_rock
    result = {"final_records": str(tmp_path / "iter1"), "seeds": [1, 2], "rock": "granite",
              "target": {"UCS_MPa": 192.0, "TS_MPa": 13.0}}
    figure = tmp_path / "granite_curves.png"
    figure.write_bytes(b"the committed figure")
    calibrate_rock.plot_curves(result, str(figure))
    assert figure.read_bytes() == b"the committed figure"


def test_a_calibration_replayed_from_its_records_keeps_the_wall_time_of_the_runs():
    """A clean clone's `make calibrate ROCK=granite` replays the committed calibration from its
    verification records in seconds: the result must be the committed one, wall time included."""
    from analysis.calibration import calibrate_rock as cr
    old = {"micro_parameters": {"K_STAR": 2.5, "C_BOND": 99.6}, "simulations_by_kind": {"ucs": 6, "dtt": 6},
           "simulation_time_s": 7599.7, "full_iterations": 2, "iterations": [{"micro": {"K_STAR": 2.5}, "values": [1.0, 2.0]}],
           "wall_time_s": 6577.8}
    new = dict(old, wall_time_s=0.4, iterations=[{"micro": {"K_STAR": 2.5}, "values": (1.0, 2.0)}])
    assert cr.replayed(old, new)
    assert not cr.replayed(old, dict(new, simulation_time_s=7612.0))      # a run made anew
    assert not cr.replayed(old, dict(new, micro_parameters={"K_STAR": 2.6, "C_BOND": 99.6}))
    assert not cr.replayed({k: v for k, v in old.items() if k != "wall_time_s"}, new)
