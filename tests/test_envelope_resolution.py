"""The envelopes' resolution check (analysis.studies.envelope_resolution), on synthetic runs."""
import numpy as np
import pandas as pd
import pytest

from analysis.studies import envelope_resolution as er


def runs(shift_by_wd: dict, scatter=0.04, sigma3=36.0, sigma_ci=70.0, seeds=None):
    """σ1 at the peak of the base at ``sigma3`` by w/d (w/d 20's 250 MPa times 1 + shift), each seed
    off by ±scatter in turn, and three unconfined runs at w/d 20 around ``sigma_ci``."""
    rows, offsets = [], [-1.0, 0.0, 1.0, -0.5, 0.5, 0.0]
    for wd, shift in shift_by_wd.items():
        for i in range((seeds or {}).get(wd, 6 if wd == 20 else 3)):
            s1 = 250.0 * (1 + shift) * (1 + scatter * offsets[i])
            rows.append(dict(WD=wd, SIGMA3=sigma3, SEED=i + 1, sigma1_peak_MPa=s1, sigma1_first_peak_MPa=s1,
                             E_GPa=18.0, nu=0.17, steps=1000 * wd, wall_time_s=wd ** 3 / 100))
    for i in range(3):
        rows.append(dict(WD=20.0, SIGMA3=0.0, SEED=i + 1, sigma1_peak_MPa=sigma_ci * (1 + 0.02 * offsets[i]),
                         sigma1_first_peak_MPa=sigma_ci, E_GPa=18.0, nu=0.17, steps=1000, wall_time_s=1.0))
    return pd.DataFrame(rows)


def test_a_resolved_strength_keeps_the_smallest_w_d_and_a_size_effect_moves_it():
    same = er.resolution(runs({20.0: 0.0, 30.0: 0.01, 45.0: -0.01}))
    assert same["envelope_wd"] == 20.0 and same["sigma3"] == 36.0
    assert same["sigma_ci"] == pytest.approx(70.0)
    t = same["table"]
    assert list(t.index) == [20.0, 30.0, 45.0] and t.loc[20.0, "diff_sigma1_peak_MPa_pct"] == 0.0
    assert t.loc[45.0, "diff_sigma1_peak_MPa_pct"] == pytest.approx(-1.0)
    # σ1 12 % higher from w/d 30 on, with 4 % scatter: w/d 20 is told apart, 30 is not from 45
    grows = er.resolution(runs({20.0: 0.0, 30.0: 0.12, 45.0: 0.12}))
    assert grows["envelope_wd"] == 30.0
    assert grows["pooled"].iloc[0]["diff_sigma1_peak_MPa_pct"] == pytest.approx(12.0)
    # still growing at w/d 45: only the largest is left
    assert er.resolution(runs({20.0: 0.0, 30.0: 0.12, 45.0: 0.30}))["envelope_wd"] == 45.0
    # a shift within the scatter of three seeds passes, however large it looks
    noisy = er.resolution(runs({20.0: 0.0, 30.0: 0.05, 45.0: 0.05}, scatter=0.2))
    assert noisy["envelope_wd"] == 20.0


def test_a_w_d_of_a_single_run_is_compared_with_the_reference_s_scatter():
    """A w/d 45 test can outlast a session on two cores: the check decides on what finished."""
    one = {20.0: 6, 30.0: 3, 45.0: 1}
    assert er.resolution(runs({20.0: 0.0, 30.0: 0.01, 45.0: 0.0}, seeds=one))["envelope_wd"] == 20.0
    assert er.resolution(runs({20.0: 0.0, 30.0: 0.12, 45.0: 0.12}, seeds=one))["envelope_wd"] == 30.0
    alone = er.resolution(runs({20.0: 0.0, 30.0: 0.01, 45.0: 0.0}, seeds=one))["table"]
    sd20 = 250.0 * 0.04 * np.std([-1.0, 0.0, 1.0, -0.5, 0.5, 0.0], ddof=1)
    assert alone.loc[45.0, "se_diff_sigma1_peak_MPa_pct"] == pytest.approx(100 * sd20 * np.sqrt(1 / 6 + 1) / 250.0)
    assert "a single run" in er.report(er.resolution(runs({20.0: 0.0, 30.0: 0.01, 45.0: 0.0}, seeds=one)), True)
    # while only the w/d 45 run has finished, the pooled line has that run's standard error too
    partial = er.resolution(runs({20.0: 0.0, 45.0: 0.0}, seeds={20.0: 6, 45.0: 1}))
    assert partial["pooled"].iloc[0]["se_diff_sigma1_peak_MPa_pct"] == pytest.approx(
        alone.loc[45.0, "se_diff_sigma1_peak_MPa_pct"])
    assert "± nan" not in er.report(partial, False)
    two = {20.0: 6, 30.0: 3, 45.0: 2}
    assert er.resolution(runs({20.0: 0.0, 30.0: 0.01, 45.0: 0.0}, seeds=two))["envelope_wd"] == 20.0


def test_the_two_point_m_i_inverts_hoek_brown_and_grows_with_sigma1():
    sigma_ci, sigma3, m_i = 70.0, 36.0, 17.0
    sigma1 = sigma3 + sigma_ci * np.sqrt(m_i * sigma3 / sigma_ci + 1)
    assert er.two_point_m_i(sigma_ci, sigma3, sigma1) == pytest.approx(m_i)
    # 5 % more σ1 at σ3 = UCS/2 is far more than 5 % of m_i
    assert er.two_point_m_i(sigma_ci, sigma3, 1.05 * sigma1) / m_i > 1.12


def test_the_rule_is_also_told_on_the_first_peaks_and_the_report_says_when_they_disagree():
    """Where the finer specimens are stronger only by re-hardening after their first peak, the
    first peaks keep the smallest w/d, and the report names the runs the choice rests on."""
    table = runs({20.0: 0.0, 30.0: 0.12, 45.0: 0.12})
    finer = table["WD"] > 20
    table.loc[finer, "sigma1_first_peak_MPa"] = table.loc[finer, "sigma1_peak_MPa"] / 1.12
    table["rehardened"] = finer & (table["SIGMA3"] > 0)
    res = er.resolution(table)
    assert res["envelope_wd"] == 30.0 and res["envelope_wd_first_peak"] == 20.0
    assert res["rehardened"] == 6 and res["confined_runs"] == 12
    text = er.report(res, complete=True)
    assert "w/d **20**: the choice rests on the runs that re-hardened (6 of the 12" in text
    assert er.chosen_json(res, True, 15, 15)["envelope_wd_first_peak"] == 20.0
    same = er.resolution(runs({20.0: 0.0, 30.0: 0.12, 45.0: 0.12}))
    assert same["envelope_wd_first_peak"] == 30.0 and "w/d **30** too." in er.report(same, complete=True)


def test_the_report_says_the_decision_only_once_the_campaign_is_complete():
    res = er.resolution(runs({20.0: 0.0, 30.0: 0.12, 45.0: 0.12}))
    assert "no decision yet" in er.report(res, complete=False)
    text = er.report(res, complete=True)
    assert "**30**" in text and "m_i" in text
    chosen = er.chosen_json(res, True, 15, 15)
    assert chosen["envelope_wd"] == 30.0 and chosen["campaign"]["complete"]


def test_an_envelope_is_told_when_its_w_d_is_unchecked_or_coarser_than_the_check_chose(tmp_path):
    import json
    from analysis.campaign import records
    assert "not checked" in er.wd_note(20.0, str(tmp_path))           # no chosen.json yet
    chosen = {"model_version": records.MODEL_VERSION, "campaign": {"complete": False}, "envelope_wd": 20.0}
    (tmp_path / "chosen.json").write_text(json.dumps(chosen))
    assert "not checked" in er.wd_note(20.0, str(tmp_path))           # the campaign still running
    (tmp_path / "chosen.json").write_text(json.dumps(dict(chosen, campaign={"complete": True})))
    assert er.wd_note(20.0, str(tmp_path)) is None
    (tmp_path / "chosen.json").write_text(json.dumps(dict(chosen, campaign={"complete": True}, envelope_wd=30.0)))
    assert "chose w/d 30" in er.wd_note(20.0, str(tmp_path))
    assert er.wd_note(45.0, str(tmp_path)) is None                    # finer than needed: nothing to say
    (tmp_path / "chosen.json").write_text(json.dumps(dict(chosen, campaign={"complete": True},
                                                          model_version=records.MODEL_VERSION - 1)))
    assert "not checked" in er.wd_note(20.0, str(tmp_path))


def test_the_curves_are_compared_at_fixed_strains_where_each_run_reached_them():
    """σ1 of a w/d 45 curve 10 % above w/d 20's from 1 % strain on; the w/d 45 run ends at 2 %."""
    strain = np.linspace(0.0, 0.03, 301)

    def curve(scale, end=0.03):
        keep = strain <= end + 1e-12
        s1 = 1e10 * strain * np.where(strain >= 0.01, scale, 1.0)
        return pd.DataFrame({"axial_strain": strain[keep], "stress_Pa": s1[keep],
                             "cracked_fraction": 10 * strain[keep], "volumetric_strain": 0.1 * strain[keep]})
    table = runs({20.0: 0.0, 45.0: 0.1}, seeds={20.0: 2, 45.0: 1})
    table["job"] = [f"{wd:g}_{seed}_{s3:g}" for wd, seed, s3 in zip(table["WD"], table["SEED"], table["SIGMA3"])]
    curves = {"20_1_36": curve(1.0), "20_2_36": curve(1.0), "45_1_36": curve(1.1, end=0.02)}
    out = er.along_the_curves(table, curves.get)
    assert out.loc[(20.0, 0.5), "sigma1_MPa"] == pytest.approx(50.0)
    assert out.loc[(20.0, 1.5), "cracked_fraction"] == pytest.approx(0.15)
    assert out.loc[(20.0, 2.0), "volumetric_strain_pct"] == pytest.approx(0.2)
    assert int(out.loc[(20.0, 2.5), "curves"]) == 2 and int(out.loc[(45.0, 2.5), "curves"]) == 0
    assert np.isnan(out.loc[(45.0, 2.5), "sigma1_MPa"])
    assert out.loc[(45.0, 0.5), "sigma1_vs_smallest_wd_pct"] == pytest.approx(0.0)
    assert out.loc[(45.0, 1.5), "sigma1_vs_smallest_wd_pct"] == pytest.approx(10.0)
    note = er.curves_note(out)[0]
    assert "w/d 45 against w/d 20" in note and "+10.0 % at 1.5 % strain" in note and "2.5 %" not in note
    assert "## Along the loading" in er.report(er.resolution(table), False, out)
