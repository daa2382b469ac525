"""Regressions on synthetic data drawn from the paper's own equations (plus noise)."""
import numpy as np
import pandas as pd
import pytest

from analysis.fits import regression as rg


def synthetic(n=90, with_k_in_ucs=True, seed=3):
    rng = np.random.default_rng(seed)
    k = np.exp(rng.uniform(np.log(1.2), np.log(8), n))
    e = rng.uniform(5, 90, n)
    t = rng.uniform(1, 40, n)
    c = rng.uniform(10, 150, n)
    phi = rng.uniform(20, 50, n)
    noise = lambda s: 1 + s * rng.standard_normal(n)
    ucs_c = 0.777 * np.tan(np.radians(phi)) + 0.1419 * e / c + 2.126 * t / c + 1.167
    if with_k_in_ucs:
        ucs_c += -0.056 * k
    return pd.DataFrame({"K_STAR": k, "E_STAR": e, "T_BOND": t, "C_BOND": c, "PHI_B": phi,
                         "nu": (0.155 * np.log(k) + 0.053) * noise(0.01),
                         "E_GPa": e * (-0.185 * np.log(k) + 1.151) * noise(0.01),
                         "TS_MPa": t * (-0.035 * np.log(k) + 0.596) * noise(0.01),
                         "UCS_MPa": c * ucs_c * noise(0.01)})


def test_recovers_the_papers_coefficients_within_their_intervals():
    fits = rg.fit_all(synthetic())
    for name, truth in rg.PAPER.items():
        for term, value in truth.items():
            if term in ("R2",) or term not in fits[name]["coefficients"]:
                continue
            lo, hi = fits[name]["coefficients"][term]["ci95"]
            assert lo - 0.02 * abs(value) <= value <= hi + 0.02 * abs(value), (name, term)
    assert fits["eq15_nu"]["R2"] > 0.98
    assert fits["eq20_UCS"]["k_star_test"]["k_star_kept"]
    assert all(fits[name]["loo_error_pct"] < 3 for name in rg.RELATIONSHIPS)


def test_drops_a_k_star_term_the_data_do_not_support():
    fits = rg.fit_all(synthetic(with_k_in_ucs=False))
    assert not fits["eq20_UCS"]["k_star_test"]["k_star_kept"]
    assert "k_star" not in fits["eq20_UCS"]["terms"]


def test_fit_is_deterministic():
    a, b = rg.fit_all(synthetic()), rg.fit_all(synthetic())
    assert a == b


def test_paper_eq20_gives_table2_ucs_in_the_papers_units():
    # k* 2, φb 35°, E* 20 GPa, c 40 MPa, t 4 MPa -> about 75 MPa (Table 2)
    coef = {"eq20_UCS": {"terms": ["k_star", "tan_phi_b", "E_star_over_c", "t_over_c"],
                         "coefficients": {k: {"value": v} for k, v in rg.PAPER["eq20_UCS"].items()}}}
    d = rg.design(pd.DataFrame({"K_STAR": [2], "E_STAR": [20], "T_BOND": [4], "C_BOND": [40], "PHI_B": [35],
                                "nu": [0.2], "E_GPa": [20], "TS_MPa": [2], "UCS_MPa": [75]}))
    ucs = 40 * rg.evaluate(coef, "eq20_UCS", **{t: d[t].iloc[0] for t in coef["eq20_UCS"]["terms"]})
    assert ucs == pytest.approx(75, rel=0.02)


def test_chang_misra_closed_forms():
    assert rg.chang_misra_nu(1.0) == 0 and rg.chang_misra_nu(1e9) == pytest.approx(0.25)
    # (2k*+3)/(4k*+1) is 1 at k* = 1
    assert rg.chang_misra_E_over_E_star(1.0, 1.0, 3.0, 1.0, 2.0) == pytest.approx(1.0)


def test_a_partial_campaign_is_said_so_in_the_coefficients_and_the_report():
    table = synthetic(n=30)
    fits = rg.fit_all(table)
    fits["campaign"] = rg.campaign_state(len(table), 90)
    assert fits["campaign"] == {"sets_fitted": 30, "sets_planned": 90, "complete": False}
    text = rg.report(fits, len(table))
    assert "Partial campaign: 30 of 90 sets" in text
    fits["campaign"] = rg.campaign_state(90, 90)
    assert "Partial" not in rg.report(fits, 90)


def test_drops_any_eq20_term_the_data_do_not_support_and_keeps_the_rest():
    table = synthetic()
    # UCS without its E*/c part: only that term should go
    table["UCS_MPa"] -= 0.1419 * table["E_STAR"]      # c · 0.1419 E*/c
    fits = rg.fit_all(table)
    assert fits["eq20_UCS"]["terms"] == ["k_star", "tan_phi_b", "t_over_c"]
    assert [s["dropped"] for s in fits["eq20_UCS"]["eliminated"]] == ["E_star_over_c"]
    assert fits["eq20_UCS"]["paper_form_tests"]["t_over_c"]["p"] < 1e-6


def test_says_when_a_group_left_out_of_eq19_matters():
    plain = rg.fit_all(synthetic())["eq19_TS"]["other_groups_test"]
    assert not plain["supported"]
    table = synthetic()
    table["TS_MPa"] *= 1 + 0.3 * table["T_BOND"] / table["C_BOND"]   # TS/t rising with t/c
    test = rg.fit_all(table)["eq19_TS"]["other_groups_test"]
    assert test["supported"] and test["coefficients_with"]["t_over_c"] > 0
    assert test["loo_error_pct_with"] < rg.fit_all(table)["eq19_TS"]["loo_error_pct"]
    assert "they do add to it" in rg.report(dict(rg.fit_all(table), campaign=rg.campaign_state(90, 90)), 90)


def test_coefficients_carry_the_range_they_were_fitted_on():
    table = synthetic()
    dom = rg.fit_all(table)["domain"]
    assert dom["K_STAR"] == [table["K_STAR"].min(), table["K_STAR"].max()]
    assert set(dom) == {"K_STAR", "E_STAR", "T_BOND", "C_BOND", "PHI_B"}


def test_keeps_curvature_in_ln_k_star_only_when_the_data_bend():
    straight = rg.fit_all(synthetic())["eq15_nu"]
    assert not straight["curvature_test"]["kept"] and straight["terms"] == ["ln_k_star"]
    table = synthetic()
    ln_k = np.log(table["K_STAR"])
    table["nu"] = 0.05 + 0.19 * ln_k - 0.03 * ln_k ** 2       # bends, as our YADE runs do
    curved = rg.fit_all(table)["eq15_nu"]
    assert curved["curvature_test"]["kept"] and curved["terms"] == ["ln_k_star", "ln_k_star_sq"]
    assert curved["coefficients"]["ln_k_star_sq"]["value"] == pytest.approx(-0.03, rel=0.1)
    assert curved["curvature_test"]["loo_error_pct_curved"] < curved["curvature_test"]["loo_error_pct_straight"]


def test_ucs_tests_without_a_peak_stay_out_of_eq20_but_serve_the_elastic_fits():
    # three sets whose UCS test stopped at MAX_STRAIN: their stress there is far below Eq 20
    table = synthetic()
    table["stopped_by"] = "post_peak_drop"
    censored = table.index[:3]
    table.loc[censored, "stopped_by"] = "max_strain"
    table.loc[censored, "UCS_MPa"] *= 0.4
    clean = rg.fit_all(synthetic())
    fits = rg.fit_all(table)
    assert fits["eq20_UCS"]["excluded_no_peak"] == [str(i) for i in censored]
    assert fits["eq20_UCS"]["n"] == len(table) - 3 and fits["eq15_nu"]["n"] == len(table)
    assert fits["eq20_UCS"]["loo_error_pct"] < 3
    for term, c in clean["eq20_UCS"]["coefficients"].items():
        assert fits["eq20_UCS"]["coefficients"][term]["value"] == pytest.approx(c["value"], rel=0.1, abs=0.01)
    assert "lower bound" in rg.report({**fits, "campaign": rg.campaign_state(len(table), 100)}, len(table))


def test_a_ucs_test_that_blew_up_stays_out_of_eq20():
    # one set whose kinetic energy outgrew the platens' work (set098 of model version 2: 394 times,
    # a "UCS" of 7.8 c where the others give at most 2.8 c): it alone took Eq 20's R² from 0.90 to 0.22
    table = synthetic()
    table["max_ke_over_work_prepeak"] = 1e-3
    table.loc[table.index[5], "max_ke_over_work_prepeak"] = 394.0
    table.loc[table.index[5], "UCS_MPa"] *= 3.0
    fits = rg.fit_all(table)
    assert fits["eq20_UCS"]["excluded_unstable"] == [str(table.index[5])]
    assert fits["eq20_UCS"]["n"] == len(table) - 1 and fits["eq17_E"]["n"] == len(table)
    assert fits["eq20_UCS"]["R2"] > 0.9
    assert "not quasi-static" in rg.report({**fits, "campaign": rg.campaign_state(len(table), 100)}, len(table))


def test_design_study_finds_how_many_sets_reproduce_the_full_fit():
    """Prefixes of a 90-set design plus a 10-set supplement: a large enough prefix keeps every term
    and coefficient of the full fit; the chosen size is the smallest such prefix."""
    from analysis.studies import regression_design as rd
    table = synthetic(n=100)
    table.index = [f"set{i:03d}" for i in range(100)]
    detail = rd.compare(table, prefixes=(16, 64))
    summ = rd.summary(detail)
    assert list(summ.index) == [16, 64, 90] and list(summ["sets"]) == [26, 74, 100]
    assert summ.loc[90, "coefficients_inside"] == f"{len(detail[detail.main_sets == 90])}/{len(detail[detail.main_sets == 90])}"
    chosen = rd.smallest_sufficient(summ)
    assert chosen in (16, 64, 90)
    # the sets kept are the first of the Sobol order and the whole supplement
    main, supplement = rd.split_sets(table)
    assert main[:2] == ["set000", "set001"] and supplement == [f"set{i:03d}" for i in range(90, 100)]
    # a cut design: the sets kept beyond its size are main (Sobol) sets, not supplement
    cut = table.loc[[f"set{i:03d}" for i in list(range(32)) + [42, 57] + list(range(90, 100))]]
    main, supplement = rd.split_sets(cut)
    assert main[-2:] == ["set042", "set057"] and len(main) == 34 and len(supplement) == 10
    assert "fewest main sets" in rd.report(summ, "synthetic", chosen)


def test_the_earlier_model_is_set_beside_ours_set_by_set_and_term_by_term():
    # the same sets run by two model versions: UCS 5 % lower now, the rest unchanged; one set blew up
    # on the earlier model, so its UCS is not compared (its E, nu and TS are)
    before = synthetic(n=40, with_k_in_ucs=False)
    before.index = [f"set{i:03d}" for i in range(len(before))]
    before["max_ke_over_work_prepeak"] = 1e-3
    before.loc["set007", ["max_ke_over_work_prepeak", "UCS_MPa"]] = [394.0, 5 * before.loc["set007", "UCS_MPa"]]
    now = before.drop(index=["set039"]).copy()          # a set not yet re-run
    now["max_ke_over_work_prepeak"] = 1e-3
    now["UCS_MPa"] = 0.95 * before.loc[now.index, "UCS_MPa"].where(now.index != "set007", now["UCS_MPa"] / 5)
    shift = rg.model_shift(now, before)
    assert len(shift) == 39 and np.isnan(shift.loc["set007", "UCS_MPa_change_pct"])
    summary = rg.shift_summary(shift)
    assert summary.loc["UCS_MPa", "sets"] == 38 and summary.loc["UCS_MPa", "mean_pct"] == pytest.approx(-5.0)
    assert summary.loc["E_GPa", "sets"] == 39 and summary.loc["E_GPa", "max_pct"] == pytest.approx(0.0)
    text = rg.comparison_markdown(rg.fit_all(now), rg.fit_all(before), 2, shift)
    assert "| UCS_MPa | 38 | -5.00 |" in text
    assert "## Against model version 2" in text and "| eq20_UCS | tan_phi_b |" in text


def test_a_loading_default_changed_between_the_versions_is_named_beside_the_shift():
    # v2 ran its UCS tests at the real rotational inertia, v3 at 1.7; the DTTs ran at 1.7 both times
    def runs(ucs_inertia):
        return pd.DataFrame({"job": ["ucs_set000", "dtt_set000", "ucs_set001", "dtt_set001"],
                             "test": ["uniaxial_compression", "direct_tension"] * 2,
                             "INERTIA_SCALING": [ucs_inertia, 1.7] * 2, "V_PLATEN": [0.02, 0.0025] * 2,
                             "PICTURE": [1, 1, 0, 0]})
    before, now = runs(1.0), runs(1.7)
    assert rg.loading_changes(now, before) == [("uniaxial_compression", "INERTIA_SCALING", "1", "1.7")]
    assert rg.loading_changes(before, before) == []
    data = synthetic(n=20, with_k_in_ucs=False)
    data.index = [f"set{i:03d}" for i in range(len(data))]
    data["max_ke_over_work_prepeak"] = 1e-3
    fits, shift = rg.fit_all(data), rg.model_shift(data, data)
    text = rg.comparison_markdown(fits, fits, 2, shift, rg.loading_changes(now, before))
    assert "except what a loading default changed between the versions (UCS tests: INERTIA_SCALING 1 (v2) → 1.7" in text
    assert "specimen and loading (%" in rg.comparison_markdown(fits, fits, 2, shift)


def test_a_campaign_being_re_run_pairs_no_sets():
    """A header-only runs.csv (its stale records removed for the re-run): no set, and the fit's
    clear refusal rather than a traceback."""
    import pandas as pd
    from analysis.fits import regression as reg
    assert len(reg.paired(pd.DataFrame(columns=["job", "test", "UCS_MPa", "TS_MPa", "model_version"]))) == 0


def test_the_cut_design_is_the_first_sobol_sets_and_keeps_the_sets_run_before_the_cut_unchanged():
    """32 main sets (a balanced 2^5 prefix), the sets that had run before the cut with the very
    parameters they had in the 64-set sequence, and the supplement under its own names."""
    from analysis.campaign import campaign_tables as ct
    jobs = ct.regression()
    ucs = {j["description"][4:]: j for j in jobs if j["description"].startswith("ucs_")}
    assert len(jobs) == 2 * ct.REGRESSION_SETS and len(ucs) == ct.REGRESSION_SETS
    kept = [f"set{i:03d}" for i in ct.RUN_BEFORE_THE_CUT]
    main = sorted(s for s in ucs if int(s[3:]) < ct.SUPPLEMENT_FIRST and s not in kept)
    assert main == [f"set{i:03d}" for i in range(ct.MAIN_SETS)]
    sequence = ct.regression_sets(64)
    for name in main + kept:
        expected = sequence[int(name[3:])]
        assert {k: ucs[name][k] for k in expected} == expected
    # each set's UCS test and DTT share its micro-parameters
    dtt = {j["description"][4:]: j for j in jobs if j["description"].startswith("dtt_")}
    assert all({k: dtt[s][k] for k in sequence[0]} == {k: ucs[s][k] for k in sequence[0]} for s in ucs)


def _nudged(value, by):
    if isinstance(value, float):
        return value * (1 + by)
    if isinstance(value, dict):
        return {k: _nudged(v, by) for k, v in value.items()}
    if isinstance(value, list):
        return [_nudged(v, by) for v in value]
    return value


def test_the_figures_do_not_follow_the_last_bits_of_the_fit(tmp_path):
    """Another CPU's BLAS and vector maths change a fit's last bits (session 38: on an AMD machine two
    committed figures came out a pixel apart): the PNGs must be byte-identical all the same."""
    import hashlib
    table = synthetic()
    fits = rg.fit_all(table)

    def digests(coefficients, folder):
        folder.mkdir()
        rg._plots(table, coefficients, str(folder))
        return {f.name: hashlib.sha1(f.read_bytes()).hexdigest() for f in sorted(folder.iterdir())}
    exact = digests(fits, tmp_path / "exact")
    assert len(exact) == 4
    for i, by in enumerate((3e-15, -5e-15, 1e-14)):
        assert digests(_nudged(fits, by), tmp_path / f"nudged{i}") == exact
