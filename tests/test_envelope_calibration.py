"""Calibrating m_i (or φ) through φb: the maths on synthetic relationships (no YADE)."""
import math
import os
import time

import numpy as np
import pandas as pd
import pytest

from analysis.calibration import envelope_target as et
from analysis.fits import envelope as env

BASE = {"K_STAR": 2.0, "E_STAR": 20.0, "T_BOND": 4.0, "C_BOND": 40.0, "PHI_B": 35.0, "MU": 0.5}


def synthetic_table(n=24, noise=0.02, seed=0):
    """Points whose m_i follows ln m_i = 1.6 + 1.1 tan φb + 0.3 k* exactly (times a small noise);
    μ varies but does nothing."""
    rng = np.random.default_rng(seed)
    phi = rng.uniform(0, 60, n)
    k = rng.uniform(1.5, 3.5, n)
    mu = rng.uniform(0.1, 1.0, n)
    m = np.exp(1.6 + 1.1 * np.tan(np.radians(phi)) + 0.3 * k) * np.exp(rng.normal(0, noise, n))
    return pd.DataFrame({"PHI_B": phi, "K_STAR": k, "MU": mu, "T_BOND": 4.0, "C_BOND": 40.0, "m_i": m})


@pytest.fixture(scope="module")
def fit():
    return et.fit_relationship(synthetic_table())


def test_the_relationship_keeps_the_terms_that_matter_and_drops_the_others(fit):
    assert set(fit["terms"]) == {"tan_phi_b", "k_star"}
    assert "mu" in [s["dropped"] for s in fit["eliminated"]]
    c = fit["coefficients"]
    assert c["tan_phi_b"]["ci95"][0] < 1.1 < c["tan_phi_b"]["ci95"][1]
    assert c["k_star"]["ci95"][0] < 0.3 < c["k_star"]["ci95"][1]
    assert fit["R2"] > 0.98 and fit["loo_error_pct"] < 3.0
    assert fit["domain"]["PHI_B"][0] < 5 and fit["domain"]["PHI_B"][1] > 55


def test_phi_b_is_inverted_to_give_the_target_m_i(fit):
    for m_i in (15.0, 25.0, 32.0):
        target = et.EnvelopeTarget("m_i", m_i)
        phi_b = et.phi_b_for(target, fit, BASE)
        assert et.predict(fit, dict(BASE, PHI_B=phi_b)) == pytest.approx(m_i, rel=1e-6)
    # a larger m_i needs a larger φb
    assert et.phi_b_for(et.EnvelopeTarget("m_i", 32.0), fit, BASE) > et.phi_b_for(et.EnvelopeTarget("m_i", 15.0), fit, BASE)


def test_unreachable_envelopes_are_refused_with_the_reachable_range(fit):
    lo, hi = et.reachable(fit, BASE)
    assert 1.0 < 0.5 * lo and lo < hi
    with pytest.raises(et.EnvelopeError, match=r"MI=[0-9.]+: out of reach; with .* <= phi_b <= .* gives .* <= m_i <="):
        et.check_reachable(et.EnvelopeTarget("m_i", 0.5 * lo), fit, BASE)
    with pytest.raises(et.EnvelopeError, match=r"MI=-3: must be a number in \[1, 60\]"):
        et.EnvelopeTarget("m_i", -3.0).check()
    with pytest.raises(et.EnvelopeError, match=r"PHI=80: must be a number in \[5, 75\]"):
        et.EnvelopeTarget("phi_deg", 80.0).check()
    flat = dict(fit, terms=["k_star"])
    with pytest.raises(et.EnvelopeError, match="depends on neither φb nor μ"):
        et.check_reachable(et.EnvelopeTarget("m_i", 20.0), flat, BASE)


def test_a_relationship_on_mu_alone_calibrates_through_mu():
    """A refit that drops φb's terms (μ alone significant) still calibrates: μ is the lever, φb stays home."""
    fit = et.fit_relationship(mu_table())
    mu_only = dict(fit, terms=["mu"])
    lo, hi = et.reachable(mu_only, BASE)
    assert lo < hi
    target = et.EnvelopeTarget("m_i", 0.5 * (lo + hi))
    levers = et.levers_for(target, mu_only, BASE, home_phi_b=35.0)
    assert levers["PHI_B"] == 35.0 and et.predict(mu_only, dict(BASE, **levers)) == pytest.approx(target.value, rel=1e-6)
    with pytest.raises(et.EnvelopeError, match=r"out of reach; .* and .* <= mu <= .* gives"):
        et.check_reachable(et.EnvelopeTarget("m_i", hi * 1.01), mu_only, BASE)


def test_a_systematic_misfit_of_the_relationship_is_taken_out_in_one_correction(fit):
    """If the specimen's m_i is 1.25 x what the relationship says (a size effect, say), one
    correction lands on the target."""
    truth = lambda micro: 1.25 * et.predict(fit, micro)
    target = et.EnvelopeTarget("m_i", 24.0)
    micro = dict(BASE, PHI_B=et.phi_b_for(target, fit, BASE))
    assert et.error(target, truth(micro)) == pytest.approx(25.0, rel=1e-6)
    micro = dict(micro, PHI_B=et.correct_phi_b(target, fit, micro, truth(micro)))
    assert et.within_tolerance(target, truth(micro))
    assert truth(micro) == pytest.approx(24.0, rel=1e-6)


def mu_table(n=30, seed=1):
    """Points whose m_i follows ln m_i = 1.0 + 1.1 tan φb + 1.2 μ exactly (a small noise): both frictions matter."""
    rng = np.random.default_rng(seed)
    phi, mu = rng.uniform(0, 60, n), rng.uniform(0.1, 1.0, n)
    m = np.exp(1.0 + 1.1 * np.tan(np.radians(phi)) + 1.2 * mu) * np.exp(rng.normal(0, 0.01, n))
    return pd.DataFrame({"PHI_B": phi, "K_STAR": 2.0, "MU": mu, "T_BOND": 4.0, "C_BOND": 40.0, "m_i": m})


def test_mu_is_the_first_lever_and_phi_b_moves_only_for_what_mu_cannot_give():
    fit = et.fit_relationship(mu_table())
    assert et.mu_is_lever(fit) and {"tan_phi_b", "mu"} <= set(fit["terms"]) and "k_star" not in fit["terms"]
    p_lo, p_hi = et.phi_b_bounds(fit)
    m_lo, m_hi = et.mu_bounds(fit)
    top_at_home = et.predict(fit, dict(BASE, PHI_B=35.0, MU=m_hi))
    # within μ's reach at the calibration's φb: φb stays, μ gives the target
    inside = et.levers_for(et.EnvelopeTarget("m_i", 0.9 * top_at_home), fit, BASE, home_phi_b=35.0)
    assert inside["PHI_B"] == 35.0 and m_lo < inside["MU"] < m_hi
    assert et.predict(fit, dict(BASE, **inside)) == pytest.approx(0.9 * top_at_home, rel=1e-6)
    # the home φb defaults to the micro-parameters' own
    assert et.levers_for(et.EnvelopeTarget("m_i", 0.9 * top_at_home), fit, dict(BASE, PHI_B=35.0)) == inside
    # beyond it: μ at the top of its range, φb raised to give the rest
    beyond = et.EnvelopeTarget("m_i", 1.3 * top_at_home)
    levers = et.levers_for(beyond, fit, BASE, home_phi_b=35.0)
    assert levers["MU"] == m_hi and 35.0 < levers["PHI_B"] <= p_hi
    assert et.predict(fit, dict(BASE, **levers)) == pytest.approx(beyond.value, rel=1e-6)
    # below μ's reach: μ at the bottom, φb lowered
    low_at_home = et.predict(fit, dict(BASE, PHI_B=35.0, MU=m_lo))
    below = et.levers_for(et.EnvelopeTarget("m_i", 0.9 * low_at_home), fit, BASE, home_phi_b=35.0)
    assert below["MU"] == m_lo and below["PHI_B"] < 35.0
    # beyond both ranges: refused, naming both
    lo, hi = et.reachable(fit, BASE)
    assert hi == pytest.approx(et.predict(fit, dict(BASE, PHI_B=p_hi, MU=m_hi)))
    with pytest.raises(et.EnvelopeError, match=r"out of reach; with .* <= phi_b <= .* and .* <= mu <= .* gives"):
        et.check_reachable(et.EnvelopeTarget("m_i", min(59.0, 1.2 * hi)), fit, BASE)
    # a correction beyond both ranges goes to the nearest corner
    corner = et.correct_levers(beyond, fit, dict(BASE, **levers), 0.2 * beyond.value, home_phi_b=35.0)
    assert corner == {"PHI_B": p_hi, "MU": m_hi}


def test_an_envelope_calibration_moves_mu_and_keeps_phi_b_where_mu_reaches(tmp_path, monkeypatch):
    """The lab's m_i is 1.2 x the relationship's (SyntheticLab).  A target μ reaches at φb 35° is
    calibrated on μ alone, which every confined run then carries, as the result's micro-parameters
    do; one above what μ gives there raises φb too, μ at the top of its range."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    from analysis.campaign import records
    fit = et.fit_relationship(mu_table())
    monkeypatch.setattr(cr.subprocess, "run", SyntheticLab(fit))
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    micro = cal.first_guess(target, paper_coefficients(), 35.0)
    m_hi = et.mu_bounds(fit)[1]
    top = et.predict(fit, dict(micro, PHI_B=35.0, MU=m_hi))
    common = dict(phi_b=35.0, wd=10.0, seeds=(1, 2), max_iter=6, jobs=1, echo=lambda s: None, elastic_iter=0,
                  envelope_fit=fit)
    reached = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "mu"),
                           envelope=et.EnvelopeTarget("m_i", round(0.8 * 1.2 * top, 1)), **common)
    assert reached["converged"] and abs(reached["envelope"]["error"]) <= 10.0
    final = reached["micro_parameters"]
    assert final["PHI_B"] == 35.0 and final["MU"] != et.MU_DEFAULT
    folder = tmp_path / "mu" / "envelope" / os.path.basename(reached["final_records"])
    assert {records.read(str(p))["MU"] for p in folder.glob("*.json")} == {final["MU"]}
    beyond = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "both"),
                          envelope=et.EnvelopeTarget("m_i", round(min(1.25 * 1.2 * top, 0.9 * 1.2 * et.reachable(fit, micro)[1]), 1)),
                          **common)
    assert beyond["converged"] and abs(beyond["envelope"]["error"]) <= 10.0, beyond["envelope"]
    assert beyond["micro_parameters"]["MU"] == pytest.approx(m_hi) and beyond["micro_parameters"]["PHI_B"] > 35.0


def test_a_friction_angle_target_is_corrected_by_an_offset():
    table = synthetic_table()
    noise = np.random.default_rng(3).normal(0, 0.05, len(table))       # degrees, as a seed's scatter would
    table["phi_deg"] = 30 + 20 * np.tan(np.radians(table["PHI_B"])) + noise
    fit = et.fit_relationship(table, "phi_deg")
    assert fit["terms"] == ["tan_phi_b"] and fit["loo_error_deg"] < 0.1
    target = et.EnvelopeTarget("phi_deg", 50.0)
    truth = lambda micro: et.predict(fit, micro) - 3.0
    micro = dict(BASE, PHI_B=et.phi_b_for(target, fit, BASE))
    micro = dict(micro, PHI_B=et.correct_phi_b(target, fit, micro, truth(micro)))
    assert truth(micro) == pytest.approx(50.0, abs=1e-6)


def test_each_seed_envelope_recovers_known_hoek_brown_parameters():
    ucs = {1: 100.0, 2: 90.0, 3: 110.0}
    m_true = {1: 30.0, 2: 26.0, 3: 34.0}
    confined = {s: [(s3, float(env.hoek_brown_sigma1(s3, ucs[s], m_true[s]))) for s3 in et.confinements(100.0)]
                for s in ucs}
    result = et.achieved(ucs, confined)
    assert result["m_i"]["values"] == pytest.approx([30.0, 26.0, 34.0], rel=1e-4)
    assert result["m_i"]["mean"] == pytest.approx(30.0, rel=1e-4)
    assert result["m_i"]["sd"] == pytest.approx(4.0, rel=1e-3)
    assert result["sigma_ci_MPa"]["mean"] == pytest.approx(100.0, rel=1e-4)
    assert 40 < result["phi_deg"]["mean"] < 70


def test_verification_confinements_are_fractions_of_the_target_ucs():
    assert et.confinements(200.0) == [50.0, 100.0]


# --- the verification loop with a synthetic simulator (no YADE) ------------------------------------

def paper_coefficients():
    from analysis.fits.regression import PAPER
    return {name: {"terms": [k for k in coef if k not in ("const", "R2")],
                   "coefficients": {k: {"value": v} for k, v in coef.items() if k != "R2"}}
            for name, coef in PAPER.items()}


class SyntheticLab:
    """Stands in for ``yade``: writes the record a scene would, from the paper's relationships
    (UCS 8 % above Eq 20, as a resolution effect would make it) and an m_i 1.2 x the fitted
    relationship's; counts runs and can be made to die after a number of them (a killed calibration)."""

    def __init__(self, fit, die_after=None, m_i_factor=1.2):
        self.fit, self.die_after, self.calls, self.m_i_factor = fit, die_after, 0, m_i_factor

    def __call__(self, cmd, cwd=None, env=None, capture_output=True, text=True):
        from analysis.calibration import inversion as cal
        from analysis.campaign import records
        if self.die_after is not None and self.calls >= self.die_after:
            raise KeyboardInterrupt("killed")
        self.calls += 1
        inputs = {k[4:]: float(v) for k, v in env.items() if k.startswith("FJM_") and k != "FJM_OUT"}
        macro = cal.predict_macro(inputs, paper_coefficients())
        ucs = 1.08 * macro["UCS_MPa"]
        from analysis.model import parameters
        # every input the scene ran with, its defaults too, as a scene's record holds them
        test = records.SCENE_TESTS[os.path.basename(cmd[-1])[:-3]]
        rec = dict(parameters.defaults(test), **inputs)
        rec.update(model_version=records.MODEL_VERSION, wall_time_s=1.0, stopped_by="post_peak_drop",
                   E_GPa=macro["E_GPa"], nu=macro["nu"], UCS_MPa=ucs, TS_MPa=macro["TS_MPa"])
        if cmd[-1].endswith("brazilian.py"):   # a Brazilian strength 1.3 x the direct one, as a disc gives
            rec.update(test="brazilian", BTS_MPa=1.3 * macro["TS_MPa"])
            del rec["TS_MPa"]
        if "SIGMA3" in inputs:
            m_i = self.m_i_factor * et.predict(self.fit, inputs)
            rec["sigma1_peak_MPa"] = float(env_module.hoek_brown_sigma1(inputs["SIGMA3"], ucs, m_i))
        import json
        with open(env["FJM_OUT"], "w") as f:
            json.dump(rec, f)

        class Done:
            returncode, stderr = 0, ""
        return Done()


env_module = env


def test_an_envelope_calibration_lands_all_five_properties_and_resumes_after_a_kill(tmp_path, monkeypatch):
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    fit = et.fit_relationship(synthetic_table())
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    envelope = et.EnvelopeTarget("m_i", 32.0)
    kwargs = dict(phi_b=35.0, wd=10.0, seeds=(1, 2), max_iter=5, jobs=1, work=str(tmp_path), echo=lambda s: None,
                  elastic_iter=0, envelope=envelope, envelope_fit=fit)
    killed = SyntheticLab(fit, die_after=5)
    monkeypatch.setattr(cr.subprocess, "run", killed)
    with pytest.raises(KeyboardInterrupt):
        cr.calibrate(target, paper_coefficients(), **kwargs)
    lab = SyntheticLab(fit)
    monkeypatch.setattr(cr.subprocess, "run", lab)
    result = cr.calibrate(target, paper_coefficients(), **kwargs)
    assert result["converged"], result["errors_pct"]
    assert abs(result["envelope"]["error"]) <= 10.0
    assert result["target"]["m_i"] == 32.0 and result["achieved"]["m_i"]["mean"] == pytest.approx(32.0, rel=0.1)
    # σ3 = 0 and two confinements x two seeds in every iteration, a UCS/DTT pair per seed in the full
    # ones only; nothing run twice after the kill
    levels = 1 + len(et.CONFINEMENT_FRACTIONS)
    n_iter = len([i for i in result["iterations"] if i["stage"] in ("envelope", "full")])
    assert result["simulations_by_kind"]["confined"] == 2 * levels * n_iter
    assert result["simulations_by_kind"]["ucs"] == result["simulations_by_kind"]["dtt"] == 2 * result["full_iterations"]
    assert killed.calls + lab.calls == 2 * levels * n_iter + 2 * 2 * result["full_iterations"]
    # the envelope is measured at the envelopes' w/d, the four properties at the calibration's
    from analysis.campaign import records
    from analysis.model import parameters
    final = tmp_path / "envelope" / f"iter{result['full_iterations'] - 1}"
    assert {records.read(str(p))["WD"] for p in final.glob("confined_*.json")} == {parameters.ENVELOPE_WD}
    # and they stop where `make envelope` and the envelope sweep stop (the relationship's runs)
    assert {records.read(str(p))["MAX_STRAIN"] for p in final.glob("confined_*.json")} == {parameters.ENVELOPE_MAX_STRAIN}
    from analysis.campaign import campaign_tables
    from analysis.studies import envelope_study
    assert {r["MAX_STRAIN"] for r in campaign_tables.envelope_sweep()} == {parameters.ENVELOPE_MAX_STRAIN}
    assert envelope_study.ENVELOPE_MAX_STRAIN == parameters.ENVELOPE_MAX_STRAIN
    assert records.read(str(final / "ucs_seed1.json"))["WD"] == 10.0
    assert result["envelope"]["wd"] == parameters.ENVELOPE_WD
    assert result["envelope"]["ucs_MPa"] == result["envelope"]["confined_sigma1_MPa"]["confined_s3-0"]["values"]
    # φb moved off the paper's 35° to reach the envelope
    assert result["micro_parameters"]["PHI_B"] != pytest.approx(35.0, abs=0.5)


def test_where_the_confined_tests_miss_the_envelope_the_costly_tests_of_that_iteration_are_not_run(tmp_path, monkeypatch):
    """The lab's m_i is 1.2 x the relationship's, so the first guess misses m_i by 20 %: that iteration
    runs its confined tests only, corrects φb, and the next one (m_i now in) runs the UCS tests and
    DTTs beside its confined tests, which are read back, not run again."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    fit = et.fit_relationship(synthetic_table())
    lab = SyntheticLab(fit)
    monkeypatch.setattr(cr.subprocess, "run", lab)
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    result = cr.calibrate(target, paper_coefficients(), phi_b=35.0, wd=10.0, seeds=(1, 2), max_iter=5, jobs=1,
                          work=str(tmp_path), echo=lambda s: None, elastic_iter=0,
                          envelope=et.EnvelopeTarget("m_i", 32.0), envelope_fit=fit)
    first, second = result["iterations"][:2]
    assert first["stage"] == "envelope" and first["envelope_error"] == pytest.approx(20.0, abs=3.0)
    assert sorted(p.name.split("_seed")[0] for p in (tmp_path / "envelope" / "iter0").glob("*.json")) == \
        sorted(k for k in ["confined_s3-0", "confined_s3-48", "confined_s3-96"] for _ in (1, 2))
    assert second["stage"] == "full" and abs(second["envelope_error"]) <= 10.0
    assert second["micro"]["PHI_B"] < first["micro"]["PHI_B"]      # the lab's m_i above the relationship's
    # no full verification yet: k* and E* stay (the elastic stage's), t and c follow Eqs 19-20 at the new φb
    assert (second["micro"]["K_STAR"], second["micro"]["E_STAR"]) == (first["micro"]["K_STAR"], first["micro"]["E_STAR"])
    assert second["micro"]["C_BOND"] != first["micro"]["C_BOND"]
    assert (tmp_path / "envelope" / "iter1" / "ucs_seed1.json").exists()
    assert result["final_records"].endswith(os.path.join("envelope", f"iter{len(result['iterations']) - 1}"))
    levels = 1 + len(et.CONFINEMENT_FRACTIONS)
    assert lab.calls == 2 * levels * len(result["iterations"]) + 2 * 2 * result["full_iterations"]


def test_without_an_envelope_target_the_calibration_runs_what_it_always_ran(tmp_path, monkeypatch):
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    fit = et.fit_relationship(synthetic_table())
    lab = SyntheticLab(fit)
    monkeypatch.setattr(cr.subprocess, "run", lab)
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    result = cr.calibrate(target, paper_coefficients(), phi_b=35.0, wd=10.0, seeds=(1, 2), max_iter=5, jobs=1,
                          work=str(tmp_path), echo=lambda s: None, elastic_iter=0)
    assert "m_i" not in result["target"] and "envelope" not in result and "confined" not in result["simulations_by_kind"]
    assert result["micro_parameters"]["PHI_B"] == 35.0
    assert lab.calls == 4 * result["full_iterations"]
    assert not any(p.name.startswith("confined") for p in tmp_path.rglob("*.json"))


def test_envelope_targets_on_the_command_line_are_checked_before_any_simulation(tmp_path, monkeypatch, capsys):
    from analysis.calibration import calibrate_rock as cr
    import json
    monkeypatch.setattr(cr, "REPO", str(tmp_path))
    (tmp_path / "results" / "regression").mkdir(parents=True)
    (tmp_path / "results" / "regression" / "coefficients.json").write_text(json.dumps(paper_coefficients()))
    rock = ["NAME=r", "UCS=192", "TS=13", "E=72", "NU=0.2", f"COEFFICIENTS={tmp_path}/results/regression/coefficients.json"]
    monkeypatch.setattr(cr.subprocess, "run", lambda *a, **k: pytest.fail("simulated"))
    assert cr.main(rock + ["MI=32", "PHI=50"]) == 2
    assert "not both" in capsys.readouterr().err
    assert cr.main(rock + ["MI=0.2"]) == 2
    assert "MI=0.2: must be a number in [1, 60]" in capsys.readouterr().err
    assert cr.main(rock + ["MI=32", f"ENVELOPE_FIT={tmp_path}/none.json"]) == 2
    assert "no relationship of m_i on φb" in capsys.readouterr().err
    fit_path = tmp_path / "fit.json"
    fit_path.write_text(json.dumps(et.fit_relationship(synthetic_table())))
    assert cr.main(rock + ["MI=300", f"ENVELOPE_FIT={fit_path}"]) == 2
    assert "MI=300: must be a number" in capsys.readouterr().err
    assert cr.main(rock + ["MI=4", f"ENVELOPE_FIT={fit_path}"]) == 2
    assert "MI=4: out of reach" in capsys.readouterr().err


def test_the_curves_figure_gains_the_envelope(tmp_path, monkeypatch):
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    fit = et.fit_relationship(synthetic_table())
    monkeypatch.setattr(cr.subprocess, "run", SyntheticLab(fit))
    result = cr.calibrate(cal.Target("sandstone", 107.5, 11.3, 35.4, 0.252), paper_coefficients(), wd=10.0,
                          seeds=(1, 2), max_iter=5, jobs=1, work=str(tmp_path), echo=lambda s: None, elastic_iter=0,
                          envelope=et.EnvelopeTarget("m_i", 17.0), envelope_fit=fit)
    assert result["converged"] and len(result["envelope"]["ucs_MPa"]) == 2
    cr.plot_curves(result, str(tmp_path / "curves.png"))
    assert (tmp_path / "curves.png").stat().st_size > 10000
    # no curves at hand (only records, as on a clone): a figure drawn with the envelope is kept, one
    # without (the four-property calibration's) is drawn again, with the envelope
    figure = tmp_path / "sandstone_curves.png"
    figure.write_bytes(b"a figure")
    cr.plot_curves(dict(result, final_records=str(tmp_path / "nowhere")), str(figure), drawn_envelope=True)
    assert figure.read_bytes() == b"a figure"
    cr.plot_curves(dict(result, final_records=str(tmp_path / "nowhere")), str(figure), drawn_envelope=False)
    assert figure.stat().st_size > 10000


def test_a_brazilian_target_is_verified_with_the_brazilian_scene(tmp_path, monkeypatch):
    """TS_TEST=brazilian: the target TS is a BTS; the loop runs discs, not direct tension, and lands
    on it although the first guess (Eq 19, no BTS fit) reads the BTS as a direct TS."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    lab = SyntheticLab(None)
    monkeypatch.setattr(cr.subprocess, "run", lab)
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    result = cr.calibrate(target, paper_coefficients(), wd=10.0, seeds=(1, 2), max_iter=5, jobs=1,
                          work=str(tmp_path), echo=lambda s: None, elastic_iter=0, ts_test="brazilian")
    assert result["converged"] and result["ts_test"] == "brazilian"
    assert result["simulations_by_kind"]["brazilian"] > 0 and "dtt" not in result["simulations_by_kind"]
    assert result["full_iterations"] >= 2          # the first guess was 30 % off in BTS
    assert not list(tmp_path.rglob("dtt_seed*.json"))
    # t ends 1.3 x below what the direct-tension calibration gives
    direct = cr.calibrate(target, paper_coefficients(), wd=10.0, seeds=(1, 2), max_iter=5, jobs=1,
                          work=str(tmp_path / "direct"), echo=lambda s: None, elastic_iter=0)
    assert direct["micro_parameters"]["T_BOND"] / result["micro_parameters"]["T_BOND"] == pytest.approx(1.3, rel=0.03)


def test_ts_test_is_checked_and_a_brazilian_fit_replaces_eq19(tmp_path, monkeypatch, capsys):
    from analysis.calibration import calibrate_rock as cr
    import json
    rock = ["NAME=r", "UCS=192", "TS=13", "E=72", "NU=0.2"]
    assert cr.main(rock + ["TS_TEST=splitting"]) == 2
    assert "TS_TEST=splitting: must be one of direct, brazilian" in capsys.readouterr().err
    fit = {"eq19_BTS": {"terms": ["ln_k_star"], "coefficients": {"const": {"value": 0.8}, "ln_k_star": {"value": -0.05}}}}
    path = tmp_path / "bts.json"
    path.write_text(json.dumps(fit))
    swapped = cr.brazilian_coefficients(paper_coefficients(), str(path))
    assert swapped["eq19_TS"] == fit["eq19_BTS"] and swapped["eq17_E"] == paper_coefficients()["eq17_E"]
    assert cr.brazilian_coefficients(paper_coefficients(), str(tmp_path / "none.json")) == paper_coefficients()
    assert "reads the Brazilian strength as a direct tensile strength" in capsys.readouterr().out


def test_a_deadline_starts_no_run_that_would_not_end_before_it_and_the_next_call_resumes(tmp_path, monkeypatch):
    """FINISH_BY: with time for the DTTs but not the UCS tests, the iteration runs the DTTs, starts no
    UCS test and stops; the next call runs only what is missing and lands where an uninterrupted
    calibration lands."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    from analysis.campaign import campaign_runner
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    kwargs = dict(wd=10.0, seeds=(1, 2), max_iter=5, jobs=1, echo=lambda s: None, elastic_iter=0)
    per_cost = campaign_runner.FALLBACK_SECONDS_PER_COST       # nothing finished yet
    micro = cal.first_guess(target, paper_coefficients(), 35.0)

    def estimate(kind):
        scene, inputs = cr.scene_inputs(kind, micro, 10.0, 1)
        return per_cost * campaign_runner.cost_weight(dict(inputs, **{"!SCRIPT": scene}))
    assert estimate("dtt") < 0.5 * estimate("ucs")
    lab = SyntheticLab(None)
    monkeypatch.setattr(cr.subprocess, "run", lab)
    with pytest.raises(cr.DeadlineReached, match="ucs seed 1"):
        cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "a"),
                     finish_by=time.time() + 1.5 * 0.75 * estimate("ucs"), **kwargs)
    assert lab.calls == 2 and sorted(p.name for p in (tmp_path / "a").rglob("*.json")) == ["dtt_seed1.json",
                                                                                            "dtt_seed2.json"]
    resumed = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "a"), **kwargs)
    fresh_lab = SyntheticLab(None)
    monkeypatch.setattr(cr.subprocess, "run", fresh_lab)
    fresh = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "b"), **kwargs)
    assert lab.calls == fresh_lab.calls                     # nothing run twice
    assert resumed["micro_parameters"] == fresh["micro_parameters"] and resumed["converged"]


def test_finish_by_is_checked_before_any_simulation():
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    with pytest.raises(cal.CalibrationError, match="FINISH_BY=25:00"):
        cr.options({"FINISH_BY": "25:00"}, 45.0)
    with pytest.raises(cal.CalibrationError, match="FINISH_BY: for the local executor only"):
        cr.options({"FINISH_BY": "21:00", "EXECUTOR": "slurm", "PARTITION": "p"}, 45.0)
    assert cr.options({"FINISH_BY": "1000"}, 45.0)["FINISH_BY"] == 1000.0    # past: nothing starts


def test_a_calibration_stopped_for_the_deadline_exits_3_and_writes_no_result(tmp_path, monkeypatch, capsys):
    from analysis.calibration import calibrate_rock as cr
    import json
    monkeypatch.setattr(cr, "REPO", str(tmp_path))
    coefficients = tmp_path / "coefficients.json"
    coefficients.write_text(json.dumps(paper_coefficients()))
    lab = SyntheticLab(None)
    monkeypatch.setattr(cr.subprocess, "run", lab)
    argv = ["NAME=r", "UCS=192", "TS=13", "E=72", "NU=0.2", "WD=10", "SEEDS=2", "ELASTIC_ITER=0",
            f"COEFFICIENTS={coefficients}", "FINISH_BY=1000"]            # long past: nothing may start
    assert cr.main(argv) == cr.DEADLINE_EXIT
    assert "r: stopped for the deadline" in capsys.readouterr().out
    assert lab.calls == 0 and not list((tmp_path / "results").rglob("*.json"))    # no result, no record


def test_the_deadline_estimate_uses_the_calibration_s_own_runs_then_any_calibration_s(tmp_path, monkeypatch):
    from analysis.calibration import calibrate_rock as cr
    from analysis.campaign import campaign_runner, records
    import json
    v = records.MODEL_VERSION
    own, others = tmp_path / "own", tmp_path / "others" / "granite" / "iter0"
    own.mkdir()
    others.mkdir(parents=True)
    for seed, wall in ((1, 100.0), (2, 300.0), (3, 200.0)):
        (others / f"ucs_seed{seed}.json").write_text(json.dumps({"WD": 10.0, "wall_time_s": wall, "model_version": v}))
    (others / "dtt_seed1.json").write_text(json.dumps({"WD": 10.0, "model_version": v}))     # no wall time: left out
    # an older model's run (another loading) is left out too
    (others / "ucs_seed4.json").write_text(json.dumps({"WD": 10.0, "wall_time_s": 9000.0, "model_version": v - 1}))
    weight = campaign_runner.cost_weight({"WD": 10.0, "!SCRIPT": cr.SCENES["ucs"][0]})
    assert cr.seconds_per_cost(str(own), str(tmp_path / "others")) == pytest.approx(200.0 / weight)
    (own / "ucs_seed1.json").write_text(json.dumps({"WD": 10.0, "wall_time_s": 50.0, "model_version": v}))
    assert cr.seconds_per_cost(str(own), str(tmp_path / "others")) == pytest.approx(50.0 / weight)
    # no calibration has run: the regression campaign's UCS tests, else the runner's fallback
    monkeypatch.setattr(cr, "campaign_rate", lambda *scene: 0.05)
    assert cr.seconds_per_cost(str(tmp_path / "none")) == 0.05
    monkeypatch.setattr(cr, "campaign_rate", lambda *scene: None)
    assert cr.seconds_per_cost(str(tmp_path / "none")) == campaign_runner.FALLBACK_SECONDS_PER_COST


def test_a_run_s_deadline_estimate_comes_from_runs_of_its_own_kind_first(tmp_path, monkeypatch):
    """The cost weights of different kinds of run are rough against each other: a UCS test is
    estimated from UCS tests (the calibration's, then the regression's), an elastic probe from
    probes, and only a kind that has not run anywhere from the other kinds."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.campaign import campaign_runner, records
    import json
    v = records.MODEL_VERSION
    own = tmp_path / "own" / "elastic0"
    own.mkdir(parents=True)
    weight = {kind: campaign_runner.cost_weight(dict(cr.SCENES[kind][1], WD=10.0, **{"!SCRIPT": cr.SCENES[kind][0]}))
              for kind in ("ucs", "dtt", "elastic")}
    for seed in (1, 2, 3):   # probes that run 3 times longer per unit of weight than UCS tests do
        (own / f"elastic_seed{seed}.json").write_text(
            json.dumps({"WD": 10.0, "ELASTIC_ONLY": 1, "wall_time_s": 3.0 * weight["elastic"], "model_version": v}))
    scenes = []
    monkeypatch.setattr(cr, "campaign_rate", lambda scene=cr.SCENES["ucs"][0]: scenes.append(scene) or 1.0)
    folder = str(tmp_path / "own")
    assert cr.seconds_per_cost(folder, kind="elastic") == pytest.approx(3.0)
    assert cr.seconds_per_cost(folder, kind="ucs") == 1.0 and scenes == [cr.SCENES["ucs"][0]]
    assert cr.seconds_per_cost(folder, kind="dtt") == 1.0 and scenes[-1] == cr.SCENES["dtt"][0]
    assert cr.seconds_per_cost(folder) == pytest.approx(3.0)            # no kind: every run of the folder
    (own / "dtt_seed1.json").write_text(json.dumps({"WD": 10.0, "wall_time_s": 0.5 * weight["dtt"], "model_version": v}))
    assert cr.seconds_per_cost(folder, kind="dtt") == pytest.approx(0.5)
    # a confined test of any σ3 serves the others, and no campaign has them: else the other kinds'
    assert cr.kind_group(cr.confined_kind(10.0)) == cr.kind_group(cr.confined_kind(0.0)) == "confined"
    assert cr.seconds_per_cost(folder, kind=cr.confined_kind(10.0)) == pytest.approx(3.0)


def test_a_run_whose_iteration_has_two_finished_runs_of_its_kind_is_estimated_from_them(tmp_path):
    """Only the seed differs between a run and its siblings: the longest of them with a margin of
    1.15 (the longest already holds the seed's and the machine's part); so Hawkesbury's third 104 min
    UCS test starts with two hours left, where at 1.5 it needed 156 min."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.campaign import records
    import json
    v = records.MODEL_VERSION
    folder = tmp_path / "iter0"
    folder.mkdir()
    assert cr.sibling_estimate(str(folder), "ucs") is None
    (folder / "ucs_seed1.json").write_text(json.dumps({"wall_time_s": 6180.0, "model_version": v}))
    (folder / "ucs_seed9.json").write_text(json.dumps({"wall_time_s": 100.0, "model_version": v - 1}))   # older model
    assert cr.sibling_estimate(str(folder), "ucs") is None                  # one is not enough
    (folder / "ucs_seed2.json").write_text(json.dumps({"wall_time_s": 6240.0, "model_version": v}))
    seconds, margin = cr.sibling_estimate(str(folder), "ucs")
    assert seconds == 6240.0 and margin == pytest.approx(cr.SIBLING_MARGIN)
    assert cr.sibling_estimate(str(folder), "dtt") is None                  # its own kind only
    finish_by = time.time() + 7300.0     # two hours and a bit: 1.15 x 104 min fits, 1.5 x does not
    cr.check_deadline(1.0, 6240.0, finish_by, "ucs seed 3", siblings=(seconds, margin))
    with pytest.raises(cr.DeadlineReached, match="ucs seed 3: about 104 min"):
        cr.check_deadline(1.0, 6240.0, finish_by, "ucs seed 3")
    (folder / "dtt_seed1.json").write_text(json.dumps({"wall_time_s": 1290.0, "model_version": v}))
    (folder / "dtt_seed2.json").write_text(json.dumps({"wall_time_s": 1761.0, "model_version": v}))
    assert cr.sibling_estimate(str(folder), "dtt") == (1761.0, cr.SIBLING_MARGIN)
    # the next iteration (other micro-parameters): from the runs of that kind beside it, per unit of
    # cost weight, at a margin of 1.2
    from analysis.campaign import campaign_runner
    for seed, wall in ((1, 600.0), (2, 630.0)):
        (folder / f"ucs_seed{seed}.json").write_text(json.dumps({"WD": 10.0, "wall_time_s": wall, "model_version": v}))
    weight = campaign_runner.cost_weight({"WD": 10.0, "!SCRIPT": cr.SCENES["ucs"][0]})
    later = str(tmp_path / "iter1")
    assert cr.deadline_estimate(later, "ucs", 2 * weight) == (pytest.approx(1260.0), cr.OWN_MARGIN)
    assert cr.deadline_estimate(str(folder), "ucs", 2 * weight) == (630.0, cr.SIBLING_MARGIN)   # its own first
    assert cr.deadline_estimate(later, "elastic", weight) is None       # none of that kind: the 1.5 rule


def test_a_first_calibration_takes_its_estimate_from_the_regression_s_ucs_tests():
    from analysis.calibration import calibrate_rock as cr
    from analysis.campaign import campaign_runner
    rate = cr.campaign_rate()
    import os
    rows = [r for r in campaign_runner.read_table(os.path.join(campaign_runner.REPO, "campaigns", "regression.table"))
            if campaign_runner.finished(r)]
    ucs = [r for r in rows if r["!SCRIPT"] == cr.SCENES["ucs"][0]]
    if len(ucs) < campaign_runner.MIN_RECORDS_PER_SCENE:
        assert rate is None
    else:
        assert rate == pytest.approx(campaign_runner.seconds_per_cost(ucs))


def test_an_envelope_calibration_starts_from_the_four_property_one_without_elastic_probes(tmp_path, monkeypatch):
    """Its E* and k* were verified in full tests and φb does not move E and ν: the envelope
    calibration starts there (φb for the target, c for that φb, the four-property run's own UCS
    misfit taken out), skips the probes and runs fewer simulations than one from the regressions."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    fit = et.fit_relationship(synthetic_table())
    monkeypatch.setattr(cr.subprocess, "run", SyntheticLab(fit))
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    common = dict(phi_b=35.0, wd=10.0, seeds=(1, 2), max_iter=6, jobs=1, echo=lambda s: None, elastic_iter=3)
    four = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "four"), **common)
    assert four["converged"] and four["simulations_by_kind"]["elastic"] > 0
    envelope = et.EnvelopeTarget("m_i", 32.0)
    cold = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "cold"), envelope=envelope,
                        envelope_fit=fit, **common)
    warm = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "warm"), envelope=envelope,
                        envelope_fit=fit, warm=four, **common)
    assert warm["converged"] and abs(warm["envelope"]["error"]) <= 10.0
    assert warm["first_guess_from"] == "four-property calibration" and cold["first_guess_from"] == "regressions"
    assert warm["simulations_by_kind"]["elastic"] == 0 < cold["simulations_by_kind"]["elastic"]
    assert warm["simulations"] < cold["simulations"], (warm["simulations_by_kind"], cold["simulations_by_kind"])
    start, verified = warm["first_guess"], four["micro_parameters"]
    assert start["E_STAR"] == pytest.approx(verified["E_STAR"], rel=0.02)
    assert start["K_STAR"] == pytest.approx(verified["K_STAR"], rel=0.02)
    assert start["PHI_B"] != pytest.approx(35.0, abs=0.5)


def test_the_envelope_calibration_starts_only_from_a_four_property_calibration_of_the_same_target(tmp_path):
    import json
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    from analysis.campaign import records
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    o = {"WD": 45.0, "SEEDS": 3, "PHI_B": 35.0, "MODULUS": "initial", "TS_TEST": "direct",
         "coefficients_sha256": "fit-a", "ENVELOPE_TARGET": et.EnvelopeTarget("m_i", 32.0)}
    four = {"model_version": records.MODEL_VERSION, "coefficients_sha256": "fit-a", "target": target.as_dict(),
            "wd": 45.0, "seeds": [1, 2, 3], "micro_parameters": dict(BASE, PHI_B=35.0), "modulus": "initial",
            "ts_test": "direct"}
    paths = {name: tmp_path / f"{name}.json" for name in ("current", "kept")}
    write = lambda name, d: paths[name].write_text(json.dumps(d))
    both = [str(paths["current"]), str(paths["kept"])]
    assert cr.four_property_start(both, target, o) is None                       # none made yet
    write("current", four)
    assert cr.four_property_start(both, target, o) == str(paths["current"])
    write("current", dict(four, envelope={"kind": "m_i"}, target=dict(target.as_dict(), m_i=32.0)))
    write("kept", four)          # the envelope result replaced it, and kept it as <rock>_four_properties.json
    assert cr.four_property_start(both, target, o) == str(paths["kept"])
    for other in (dict(four, coefficients_sha256="fit-b"), dict(four, wd=20.0),
                  dict(four, model_version=records.MODEL_VERSION - 1), dict(four, target=dict(four["target"], UCS_MPa=150.0))):
        write("kept", other)
        assert cr.four_property_start(both, target, o) is None


def test_plan_prices_each_stage_and_runs_nothing(tmp_path, monkeypatch, capsys):
    """PLAN=1: the first guess and each stage's runs, core-hours and wall time on JOBS cores, from a
    rate per unit of cost weight; no simulation, no file written."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    from analysis.campaign import campaign_runner
    fit = et.fit_relationship(synthetic_table())
    monkeypatch.setattr(cr, "seconds_per_cost", lambda *folders, kind=None: 0.01)
    monkeypatch.setattr(cr.subprocess, "run", lambda *a, **k: pytest.fail("simulated"))
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    o = {"SEEDS": 3, "PHI_B": 35.0, "WD": 45.0, "TS_TEST": "direct", "MODULUS": "initial", "ELASTIC_ITER": 3,
         "JOBS": 2, "MAX_ITER": 6}
    four = cr.plan(target, paper_coefficients(), o, history=[1, 2])
    assert four["full"]["runs"] == 6 and four["envelope_only"] is None and four["elastic_probes_max"] == 3
    ucs_s = four["per_run_s"]["ucs"]
    scene, inputs = cr.scene_inputs("ucs", four["micro"], 45.0, 1)
    assert ucs_s == pytest.approx(0.01 * campaign_runner.cost_weight(dict(inputs, **{"!SCRIPT": scene})))
    assert four["full"]["core_s"] == pytest.approx(3 * (ucs_s + four["per_run_s"]["dtt"]))
    # two cores: three UCS tests and three DTTs end together, at two UCS tests' time at least
    assert four["full"]["wall_s"] == pytest.approx(cr.makespan([ucs_s] * 3 + [four["per_run_s"]["dtt"]] * 3, 2))
    assert four["full"]["core_s"] / 2 <= four["full"]["wall_s"] < four["full"]["core_s"]
    both = cr.plan(target, paper_coefficients(), o, et.EnvelopeTarget("m_i", 32.0), fit, history=[1, 2])
    assert both["full"]["runs"] == 3 * (2 + 1 + len(et.CONFINEMENT_FRACTIONS)) and both["envelope_only"]["runs"] == 9
    assert both["micro"]["PHI_B"] != pytest.approx(35.0, abs=0.5)
    text = "\n".join(cr.plan_lines("granite", both))
    assert "nothing runs" in text and "1–2 full iteration(s)" in text and "miss the envelope: 9 runs" in text
    assert cr.makespan([3.0, 3.0, 2.0, 2.0, 2.0], 2) == pytest.approx(7.0)   # longest first, as verify takes them
    # from the command line: the plan printed, nothing run, no result written
    results = os.path.join(cr.REPO, "results", "calibration")
    before = {n: os.path.getmtime(os.path.join(results, n)) for n in os.listdir(results)}
    assert cr.main(["ROCK=granite", "PLAN=1", "ENVELOPE=0"]) == 0
    assert "granite: the plan" in capsys.readouterr().out
    assert {n: os.path.getmtime(os.path.join(results, n)) for n in os.listdir(results)} == before
    assert cr.main(["ROCK=granite", "PLAN=2"]) == 2


def test_a_confinement_the_scene_cannot_hold_is_refused_before_any_simulation(monkeypatch):
    """σ3 = UCS/2 beyond 0.05 E* (the small-overlap limit of the confined scene) is refused by the
    parameter contract at the first guess, naming SIGMA3 and its allowed range."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    fit = et.fit_relationship(synthetic_table())
    monkeypatch.setattr(cr.subprocess, "run", lambda *a, **k: pytest.fail("simulated"))
    soft = cal.Target("soft", 200.0, 8.0, 1.5, 0.200)
    with pytest.raises(cal.CalibrationError, match=r"SIGMA3=100 MPa is beyond what the scene can hold .* allowed range \[0, "):
        cr.calibrate(soft, paper_coefficients(), seeds=(1,), jobs=1, echo=lambda s: None, elastic_iter=0,
                     envelope=et.EnvelopeTarget("m_i", 15.0), envelope_fit=fit)


def test_the_last_confined_tests_of_an_envelope_calibration_are_three_levels_of_the_rock_s_envelope(tmp_path):
    """make envelope on a rock calibrated to its envelope takes its confinements from the target UCS,
    so that σ3 = 0, 0.25 and 0.5 UCS are the calibration's own last runs: same scene, inputs (the
    micro-parameters as the table writes them, w/d, MAX_STRAIN, the seed-1 picture) and seeds; the
    record-reuse rule then copies them (test_record_reuse)."""
    import json
    from analysis.calibration import calibrate_rock as cr
    from analysis.campaign import campaign_runner, records, record_reuse
    from analysis.fits import envelope as fits
    from analysis.model import parameters
    from analysis.studies import envelope_study
    micro = {"K_STAR": 2.55, "E_STAR": 82.79883025888095, "T_BOND": 21.85, "C_BOND": 72.25318, "PHI_B": 57.9371, "MU": 0.7123}
    result = {"model_version": records.MODEL_VERSION, "micro_parameters": micro, "envelope": {"kind": "m_i"},
              "target": {"UCS_MPa": 192.0}, "achieved": {"UCS_MPa": {"mean": 188.7}}}
    (tmp_path / "granite.json").write_text(json.dumps(result))
    study = envelope_study.resolve({"ROCK": "granite", "CALIBRATION_DIR": str(tmp_path), "OUT_DIR": str(tmp_path)})
    levels = fits.confinements(study["ucs"], study["levels"])
    table = tmp_path / "envelope.table"
    campaign_runner.write_table(str(table), envelope_study.jobs(study, levels))
    rows = {(float(r["SIGMA3"]), int(r["SEED"])): r for r in campaign_runner.read_table(str(table))}
    served = [0.0] + et.confinements(192.0)
    assert set(served) <= set(levels) and len(levels) == 5
    for s3 in served:
        for seed in (1, 2, 3):
            scene, inputs = cr.scene_inputs(cr.confined_kind(s3), micro, 45.0, seed)
            record = dict(parameters.defaults("biaxial"), **inputs, test="confined_compression",
                          model_version=records.MODEL_VERSION)
            assert scene == rows[(s3, seed)]["!SCRIPT"]
            assert record_reuse.serves(record, rows[(s3, seed)]), (s3, seed)
    # a rock calibrated on the four properties only keeps the specimen's mean UCS (coal's committed envelope)
    del result["envelope"]
    (tmp_path / "coal.json").write_text(json.dumps(result))
    assert envelope_study.resolve({"ROCK": "coal", "CALIBRATION_DIR": str(tmp_path), "OUT_DIR": str(tmp_path)})["ucs"] == 188.7


def test_a_relationship_curved_in_tan_phi_b_is_inverted_on_its_rising_branch():
    """ln m_i = 2.6 - 0.6 tan φb + 1.2 tan² φb (a minimum near φb 14°): the fit keeps tan² φb, the
    reachable range's lower end is that minimum (not an end of the φb range), and a target that two
    φb give is reached on the rising branch."""
    rng = np.random.default_rng(5)
    phi = rng.uniform(0, 60, 30)
    tan = np.tan(np.radians(phi))
    m = np.exp(2.6 - 0.6 * tan + 1.2 * tan ** 2 + rng.normal(0, 0.01, 30))
    fit = et.fit_relationship(pd.DataFrame({"PHI_B": phi, "K_STAR": 2.0, "MU": 0.5, "T_BOND": 4.0,
                                            "C_BOND": 40.0, "m_i": m}))
    assert {"tan_phi_b", "tan_phi_b_sq"} <= set(fit["terms"])
    lo, hi = et.reachable(fit, BASE)
    at_ends = [et.predict(fit, dict(BASE, PHI_B=p)) for p in et.phi_b_bounds(fit)]
    assert lo < min(at_ends) and hi == pytest.approx(max(at_ends))
    for m_i in (32.0, 60.0):
        phi_b = et.phi_b_for(et.EnvelopeTarget("m_i", m_i), fit, BASE)
        assert et.predict(fit, dict(BASE, PHI_B=phi_b)) == pytest.approx(m_i, rel=1e-6)
    twice = 0.5 * (lo + at_ends[0])              # given on both sides of the minimum
    phi_b = et.phi_b_for(et.EnvelopeTarget("m_i", twice), fit, BASE)
    assert phi_b > 14.0 and et.predict(fit, dict(BASE, PHI_B=phi_b)) == pytest.approx(twice, rel=1e-6)
    with pytest.raises(et.EnvelopeError, match="out of reach"):
        et.check_reachable(et.EnvelopeTarget("m_i", 0.95 * lo), fit, BASE)


def test_a_warm_start_whose_levers_already_give_the_envelope_keeps_them_and_copies_its_runs(tmp_path, monkeypatch):
    """Where the relationship puts the four-property calibration's own φb and μ within half the
    tolerance of the target, those micro-parameters are kept: only the confined tests run, its UCS
    tests and DTTs are copied (named as such, neither counted as simulations nor timed), and the
    result is the four-property one with the envelope added.  A target further off moves μ as before."""
    from analysis.calibration import calibrate_rock as cr
    from analysis.calibration import inversion as cal
    from analysis.campaign import records
    fit = et.fit_relationship(mu_table())
    lab = SyntheticLab(fit, m_i_factor=1.0)        # the lab's m_i is the relationship's
    monkeypatch.setattr(cr.subprocess, "run", lab)
    monkeypatch.setattr(cr, "REPO", str(tmp_path))
    target = cal.Target("granite", 192.0, 13.0, 72.0, 0.200)
    common = dict(phi_b=35.0, wd=10.0, seeds=(1, 2), max_iter=6, jobs=1, echo=lambda s: None, elastic_iter=0)
    four = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "four"), **common)
    assert four["converged"]
    at_home = et.predict(fit, dict(four["micro_parameters"], MU=et.MU_DEFAULT))
    near = et.EnvelopeTarget("m_i", round(1.03 * at_home, 2))             # 3 % off: kept
    calls = lab.calls
    kept = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "kept"), envelope=near, envelope_fit=fit,
                        warm=four, **common)
    assert kept["converged"] and kept["micro_parameters"] == dict(four["micro_parameters"], MU=et.MU_DEFAULT)
    assert kept["full_iterations"] == 1 and kept["runs_copied"] == 4
    assert kept["simulations_by_kind"] == {"ucs": 0, "dtt": 0, "elastic": 0, "confined": 6}
    assert lab.calls - calls == 6 == kept["simulations"] and kept["simulation_time_s"] == 6.0
    assert kept["achieved"]["UCS_MPa"] == four["achieved"]["UCS_MPa"]
    copy = records.read(str(tmp_path / "kept" / "envelope" / "iter0" / "ucs_seed1.json"))
    assert copy["copied_from"].endswith(os.path.join(four["final_records"], "ucs_seed1.json"))
    # 8 % off (beyond half the 10 % tolerance): μ moves, c with it, and the UCS tests run again
    far = et.EnvelopeTarget("m_i", round(1.08 * at_home, 2))
    moved = cr.calibrate(target, paper_coefficients(), work=str(tmp_path / "moved"), envelope=far, envelope_fit=fit,
                         warm=four, **common)
    assert moved["first_guess"]["MU"] > et.MU_DEFAULT and moved["runs_copied"] == 0
    assert moved["simulations_by_kind"]["ucs"] >= 2
