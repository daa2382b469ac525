"""The accuracy/time analysis on synthetic seeded runs: paired deviations, Pareto front, choice."""
import numpy as np
import pandas as pd
import pytest

from analysis.studies import cost_accuracy as ca

KNOBS = dict(DENSITY_SCALING=10, V_PLATEN=0.02, INERTIA_SCALING=1, KEEPER_STEPS=10, DT_SAFETY=0.4, DAMPING=0.5,
             WD=45)
SEED_UCS = {1: 48.0, 2: 50.0, 3: 52.0}     # seed-to-seed scatter of a few per cent, as in the real runs


def runs(settings, seeds=(1, 2, 3)):
    """settings: name -> (ucs steps, E factor, UCS factor, TS factor, max KE/work)."""
    out = []
    for name, (steps, fe, fu, ft, ke) in settings.items():
        for seed in seeds:
            out.append(dict(job=f"ucs_{name}_s{seed}", steps=steps, wall_time_s=steps / 100, E_GPa=10.0 * fe,
                            nu=0.2, UCS_MPa=SEED_UCS[seed] * fu, TS_MPa=np.nan, max_ke_over_work_prepeak=ke,
                            bond_keeper_time_s=0.0, **KNOBS))
            out.append(dict(job=f"dtt_{name}_s{seed}", steps=steps / 10, wall_time_s=1.0, E_GPa=np.nan, nu=np.nan,
                            UCS_MPa=np.nan, TS_MPa=2.0 * ft, max_ke_over_work_prepeak=np.nan,
                            bond_keeper_time_s=0.0, **KNOBS))
    return pd.DataFrame(out)


def test_paired_deviation_front_and_choice():
    table = ca.settings_table(runs({
        "reference": (1000, 1.0, 1.0, 1.0, 0.001),
        "careful": (300, 1.005, 1.006, 1.002, 0.001),     # within 1 %
        "cheap": (50, 1.0, 1.10, 1.0, 0.001),             # UCS 10 % off, TS exact
        "wasteful": (400, 1.03, 1.0, 1.0, 0.001),         # slower and worse than careful
        "unstable": (20, 1.0, 1.0, 1.0, 5.0),             # right by chance, but not quasi-static
    }))
    assert table.loc["ucs:cheap", "dev_UCS_MPa_pct"] == pytest.approx(10.0)
    assert table.loc["ucs:careful", "worst_dev_pct"] == pytest.approx(0.6)
    assert table.loc["ucs:careful", "sd_paired_UCS_MPa_pct"] == pytest.approx(0.0, abs=1e-9)   # same factor every seed
    assert table.loc["ucs:careful", "seeds"] == 3
    front = set(table[table["pareto"] & (table["test"] == "ucs")]["setting"])
    assert front == {"cheap", "careful", "reference"}       # the unstable one is no option
    assert ca.choose(table, "ucs") == "careful"           # the unstable one is refused
    assert ca.choose(table, "dtt") == "unstable"          # TS runs carry no KE record: judged on TS


def test_a_setting_missing_seeds_is_not_chosen():
    r = runs({"reference": (1000, 1, 1, 1, 0.001), "cheap": (50, 1, 1, 1, 0.001)})
    r = r[r["job"] != "ucs_cheap_s3"]
    table = ca.settings_table(r)
    assert table.loc["ucs:cheap", "seeds"] == 2
    assert ca.choose(table, "ucs") is None
    assert ca.choose(table, "ucs", seeds=2) == "cheap"


def test_deviation_compares_means_over_the_same_seeds():
    """Seed 3 of the reference is missing: the setting is compared on seeds 1-2 only."""
    r = runs({"reference": (1000, 1, 1, 1, 0.001), "same": (50, 1, 1, 1, 0.001)})
    r = r[r["job"] != "ucs_reference_s3"]
    table = ca.settings_table(r)
    assert table.loc["ucs:same", "dev_UCS_MPa_pct"] == pytest.approx(0.0)
    assert table.loc["ucs:same", "seeds"] == 2


def test_no_setting_within_tolerance_gives_no_choice():
    table = ca.settings_table(runs({"reference": (1000, 1, 1, 1, 0.001), "cheap": (50, 1.1, 1, 1.1, 0.001)}))
    assert ca.choose(table, "ucs") is None
    assert ca.choose(table, "dtt") is None


def test_missing_reference_is_an_error():
    with pytest.raises(ValueError, match="reference"):
        ca.settings_table(runs({"cheap": (50, 1, 1, 1, 0.001)}))


def test_keeper_probe_flags_unstable_periods():
    rows = []
    for period, factor, ke in ((5, 1.0, 0.001), (10, 1.002, 0.002), (30, 10.0, 1900.0)):
        for seed in (1, 2, 3):
            rows.append(dict(job=f"ucs_wd20keeper{period}_s{seed}", steps=1000, wall_time_s=10.0, E_GPa=10.0,
                             nu=0.2, UCS_MPa=SEED_UCS[seed] * factor, TS_MPa=np.nan, bond_keeper_time_s=1.0,
                             max_ke_over_work_prepeak=ke, **dict(KNOBS, WD=20, KEEPER_STEPS=period)))
    keeper = ca.keeper_table(pd.DataFrame(rows)).loc[20]
    assert keeper.loc[10, "dev_UCS_pct"] == pytest.approx(0.2)
    assert keeper.loc[10, "se_dev_UCS_pct"] == pytest.approx(0.0, abs=1e-9)
    assert keeper.loc[30, "unstable_runs"] == 3 and keeper.loc[10, "unstable_runs"] == 0
    assert keeper.loc[5, "keeper_share_pct"] == pytest.approx(10.0)


@pytest.mark.parametrize("campaign, tests", [("cost_accuracy", ("ucs", "dtt")), ("brazilian_rate", ("brazilian",)),
                                             ("biaxial_cost", ("biaxial",))])
def test_lab_test_defaults_are_the_ones_the_study_chose(campaign, tests):
    """results/<campaign>/chosen.json (made by `make cost-accuracy`, `make brazilian-rate`, `make
    biaxial-cost`) is what the scenes use, once its campaign is complete."""
    import json
    import os
    from analysis.model import parameters
    from conftest import REPO
    path = os.path.join(REPO, "results", campaign, "chosen.json")
    if not os.path.exists(path):
        pytest.skip(f"{campaign} has not run yet")
    chosen = json.load(open(path))
    state = chosen.get("campaign", {"complete": True})
    if not state["complete"]:
        pytest.skip(f"{campaign} campaign partial ({state['runs']} of {state['planned']} runs): "
                    "the defaults follow only a complete study")
    for test in tests:
        assert chosen[test] is not None, f"the study found no setting for {test}"
        d = parameters.defaults(test)
        # the stop fraction is the stop-rule study's (tests/test_stop_rule.py)
        for knob in ("DENSITY_SCALING", "V_PLATEN", "INERTIA_SCALING", "KEEPER_STEPS", "DT_SAFETY", "DAMPING"):
            if knob in chosen[test]:
                assert d[knob] == pytest.approx(chosen[test][knob]), (test, knob)


def test_keeper_default_is_the_flat_joint_rule_period():
    from analysis.model import flatjoint, parameters
    assert parameters.SPECS["KEEPER_STEPS"].default == flatjoint.BROKEN_BOND_UPDATE_STEPS


def test_confined_campaign_settings_and_the_two_boundaries():
    rows = []
    for name, v, f in (("reference", 0.005, 1.0), ("default", 0.02, 1.004), ("v0.04", 0.04, 1.05)):
        for seed in (1, 2, 3):
            rows.append(dict(job=f"biaxial_{name}_s{seed}", steps=1000 / v, wall_time_s=10 / v, E_GPa=18.0, nu=0.16,
                             sigma1_peak_MPa=(300 + seed) * f, sigma1_first_peak_MPa=(290 + seed) * f, SIGMA3=35.0,
                             max_ke_over_work_prepeak=0.001,
                             **dict(KNOBS, V_PLATEN=v, WD=30)))
    for name, f in (("pressure", 1.0), ("walls", 1.3)):
        for seed in (1, 2, 3):
            rows.append(dict(job=f"sides_{name}_s{seed}", steps=1000, wall_time_s=10, E_GPa=18.0, nu=0.16,
                             sigma1_peak_MPa=130 * f, sigma1_first_peak_MPa=125 * f, SIGMA3=10.0,
                             confinement_max_dev_pct=0.5 if name == "walls"
                             else float("nan"), max_ke_over_work_prepeak=0.001, **KNOBS))
    runs = pd.DataFrame(rows)
    table = ca.settings_table(runs)
    assert set(table["test"]) == {"biaxial"}
    assert ca.choose(table, "biaxial") == "default"
    # the rate trend of σ1 over all settings and seeds (the reference at x = 0): +0.4 % at 0.015 m/s faster,
    # +5 % at 0.035, each times √10 in x = V √DS (density ×10 here)
    trend = ca.rate_trend(runs, "biaxial", "sigma1_peak_MPa")
    x = np.array([0.015, 0.035]) * np.sqrt(10)
    assert trend["runs"] == 6 and trend["slope_pct_per_m_s"] == pytest.approx(
        (x[0] * 0.4 + x[1] * 5.0) / (x @ x), rel=1e-6)
    sides = ca.sides_table(runs)
    assert sides.loc["walls", "dev_sigma1_peak_MPa_pct"] == pytest.approx(30.0)
    assert sides.loc["pressure", "seeds"] == 3
    # one envelope: 15 runs, each at most the top confinement's 500 s, scaled from w/d 30 to 45 as (w/d)^3.15
    cost = ca.envelope_cost(table, "default")
    assert cost["simulations"] == 15 and cost["at_most_core_hours"] == pytest.approx(15 * 500 / 3600)
    assert cost["at_most_core_hours_wd45"] == pytest.approx(15 * 500 / 3600 * 1.5 ** 3.15)



def test_the_confined_rule_rules_out_what_the_ucs_test_cannot_take_and_judges_sigma1_on_its_trend():
    """Seeds whose largest σ1 scatters by a few % around the rate effect (-0.5 % per 0.01 m/s of
    V √DS): no setting's 3-seed mean stays within 1 % of the reference's, yet none can be told
    apart from it.  The rule widens σ1's tolerance to the campaign's resolution and judges the bias
    on the pooled trend; a setting the UCS trend puts more than 1 % off at σ3 = 0 is out, however
    close its confined mean."""
    rows = []
    for name, v, ds, shift in (("reference", 0.01, 1, (0, 0, 0)), ("default", 0.02, 1, (1, -3, -2.5)),
                               ("v0.04", 0.04, 1, (-1, 1, -1.5)), ("ds10", 0.02, 10, (4, -4, 0))):
        for seed in (1, 2, 3):
            bias = -0.5 * (v - 0.01) / 0.01 if ds == 1 else 0.0
            f = 1 + (bias + shift[seed - 1]) / 100
            rows.append(dict(job=f"biaxial_{name}_s{seed}", steps=1000 / (v * ds ** 0.5), wall_time_s=1 / v,
                             E_GPa=18.0, nu=0.16, sigma1_peak_MPa=250 * f, sigma1_first_peak_MPa=250 * f, SIGMA3=35.0,
                             max_ke_over_work_prepeak=0.001, **dict(KNOBS, V_PLATEN=v, DENSITY_SCALING=ds, WD=20)))
    runs = pd.DataFrame(rows)
    table = ca.settings_table(runs)
    assert table.loc["biaxial:default", "dev_sigma1_peak_MPa_pct"] == pytest.approx(-2.0)
    assert ca.choose(table, "biaxial", excluded={"ds10": "x"}) is None      # the plain 1 % rule finds nothing
    trends = [ca.rate_trend(runs, "biaxial", p) for p in ("sigma1_peak_MPa", "sigma1_first_peak_MPa")]
    ucs_trend = {"x_ref": 0.01, "slope_pct_per_m_s": 67.0}          # the UCS study's: +0.67 % at 0.02 m/s
    tol, excluded = ca.confined_rule(table, trends, ucs_trend)
    assert tol["E_GPa"] == 1.0 and tol["nu"] == 1.0
    assert tol["sigma1_peak_MPa"] == pytest.approx(ca.resolution(table, "biaxial")["sigma1_peak_MPa"])
    assert tol["sigma1_peak_MPa"] > 2.0
    assert set(excluded) == {"v0.04", "ds10"} and "UCS" in excluded["v0.04"]      # +2.0 % and +3.6 % at σ3 = 0
    assert ca.choose(table, "biaxial", tol, excluded=excluded) == "default"
    # without the UCS study, the confined trend alone rules out the heavy specimen (x = 0.053: about -1.1 %)
    tol, excluded = ca.confined_rule(table, trends, None)
    assert set(excluded) == {"ds10"} and "confined rate trend" in excluded["ds10"]


def test_the_resolution_runs_are_compared_with_the_study_s_default_unpaired():
    rows = []
    for seed, (s20, s30) in enumerate(((300.0, 306.0), (310.0, 312.0), (320.0, 330.0)), start=1):
        rows.append(dict(job=f"biaxial_reference_s{seed}", steps=4000, wall_time_s=40, E_GPa=18.0, nu=0.16,
                         sigma1_peak_MPa=s20, sigma1_first_peak_MPa=s20, SIGMA3=35.0,
                         **dict(KNOBS, V_PLATEN=0.01, WD=20)))
        rows.append(dict(job=f"biaxial_default_s{seed}", steps=2000, wall_time_s=20, E_GPa=18.0, nu=0.16,
                         sigma1_peak_MPa=s20, sigma1_first_peak_MPa=s20, SIGMA3=35.0,
                         **dict(KNOBS, V_PLATEN=0.02, WD=20)))
        rows.append(dict(job=f"resolution_wd30_s{seed}", steps=3000, wall_time_s=70, E_GPa=18.2, nu=0.16,
                         sigma1_peak_MPa=s30, sigma1_first_peak_MPa=s30, SIGMA3=35.0,
                         **dict(KNOBS, V_PLATEN=0.02, WD=30)))
    runs = pd.DataFrame(rows)
    table = ca.settings_table(runs)          # the resolution runs are not a loading setting
    assert set(table["setting"]) == {"reference", "default"}
    res = ca.resolution_table(runs)
    assert list(res.index) == [20.0, 30.0] and res.loc[30.0, "seeds"] == 3
    assert res.loc[30.0, "diff_sigma1_peak_MPa_pct"] == pytest.approx(100 * (316 - 310) / 310)
    # Welch: sd 10 at w/d 20, sd √156 at w/d 30, three seeds each
    se = (10 ** 2 / 3 + 156 / 3) ** 0.5
    assert res.loc[30.0, "se_diff_sigma1_peak_MPa_pct"] == pytest.approx(100 * se / 310)
    text = "\n".join(ca.resolution_text(res))
    assert "+1.9 ± 3.0 %" in text and "within two standard errors" in text


def test_the_rate_trend_recovers_the_slope_and_inertia_shift_from_all_seeds():
    """UCS deviations made as 60 %/(m/s) x (V √DS - 0.01) - 0.5 % with inertia scaled, plus a
    seed-to-seed scatter of 1 %: the pooled fit recovers both within their intervals."""
    rng = np.random.default_rng(1)
    settings = {"reference": (1, 0.01, 1.0), "default": (10, 0.02, 1.0), "v0.01": (10, 0.01, 1.0),
                "inertia1.7": (10, 0.02, 1.7), "ds1": (1, 0.02, 1.0), "v0.04": (10, 0.04, 1.0)}
    rows = []
    for name, (ds, v, inertia) in settings.items():
        for seed in (1, 2, 3, 4):
            dev = 0.0 if name == "reference" else (60 * (v * np.sqrt(ds) - 0.01) - (0.5 if inertia != 1 else 0)
                                                   + rng.normal(0, 1.0))
            rows.append(dict(job=f"ucs_{name}_s{seed}", UCS_MPa=SEED_UCS.get(seed, 51.0) * (1 + dev / 100),
                             **dict(KNOBS, DENSITY_SCALING=ds, V_PLATEN=v, INERTIA_SCALING=inertia)))
    trend = ca.rate_trend(pd.DataFrame(rows))
    assert abs(trend["slope_pct_per_m_s"] - 60) < 3 * trend["slope_se"]
    assert abs(trend["inertia_shift_pct"] + 0.5) < 3 * trend["inertia_shift_se"]
    assert 0.5 < trend["residual_sd_pct"] < 1.6 and trend["runs"] == 20
    assert trend["fitted_dev_pct"]["ds1"] == pytest.approx(trend["slope_pct_per_m_s"] * 0.01)
    assert "rate trend" in "\n".join(ca.trend_text(trend))


def test_a_saving_that_changes_the_result_by_itself_is_ruled_out_of_the_choice():
    """Inertia scaling that lowers UCS by 2 % at a given rate: the setting that combines it with a
    slower platen lands within 1 % by cancellation and is not chosen; the slower plain one is."""
    table = ca.settings_table(runs({
        "reference": (1000, 1.0, 1.0, 1.0, 0.001),
        "v0.01": (500, 1.0, 1.008, 1.0, 0.001),
        "v0.02_inertia1.7": (200, 1.0, 1.002, 1.0, 0.001),
    }))
    table.loc["ucs:v0.02_inertia1.7", "INERTIA_SCALING"] = 1.7
    trend = {"property": "UCS_MPa", "inertia_shift_pct": -2.0, "inertia_shift_se": 0.5}
    excluded = ca.inertia_excluded(table, trend)
    assert set(excluded) == {"v0.02_inertia1.7"} and "-2.00 ± 0.50 %" in excluded["v0.02_inertia1.7"]
    assert ca.choose(table, "ucs") == "v0.02_inertia1.7"
    assert ca.choose(table, "ucs", excluded=excluded) == "v0.01"
    assert ca.inertia_excluded(table, dict(trend, inertia_shift_pct=-0.5)) == {}


def test_a_setting_whose_mean_passes_by_its_seeds_chance_is_ruled_out_by_the_rate_trend():
    """The trend of every seed puts ten times the density at 0.02 m/s +3 % off; its own 3-seed mean
    happens to be +0.5 %.  It is ruled out, and the slower setting the trend puts within 1 % is
    chosen; the confined rule reads the same trend the same way."""
    table = ca.settings_table(runs({
        "reference": (1000, 1.0, 1.0, 1.0, 0.001),
        "ds1": (400, 1.0, 1.006, 1.0, 0.001),
        "default": (150, 1.0, 1.005, 1.0, 0.001),
    }))
    for setting, ds, v in (("reference", 1, 0.01), ("ds1", 1, 0.02), ("default", 10, 0.02)):
        table.loc[f"ucs:{setting}", ["DENSITY_SCALING", "V_PLATEN"]] = [ds, v]
    trend = {"property": "UCS_MPa", "x_ref": 0.01, "slope_pct_per_m_s": 56.0, "slope_se": 16.0}
    assert ca.trend_deviation(trend, table.loc["ucs:default"]) == pytest.approx(56 * (0.02 * 10 ** 0.5 - 0.01))
    excluded = ca.rate_excluded(table, trend)
    assert set(excluded) == {"default"} and "+3.0 %" in excluded["default"]
    assert ca.choose(table, "ucs") == "default"
    assert ca.choose(table, "ucs", excluded=excluded) == "ds1"
    assert ca.rate_excluded(table, None) == {}


def test_the_resolution_says_what_three_seeds_can_tell_apart():
    """Paired deviations scattering by 2 % from seed to seed: 3 seeds resolve 2 x 2/√3 = 2.3 %; the
    choice still asks for 1 %, so a setting 1.6 % off is not chosen and nothing here is."""
    scatter = {1: -0.02, 2: 0.0, 3: 0.02}
    rows = []
    for name, (steps, fu) in {"reference": (1000, 1.0), "careful": (400, 1.016), "cheap": (100, 1.05)}.items():
        for seed in (1, 2, 3):
            f = fu * (1 + (scatter[seed] if name != "reference" else 0.0))
            rows.append(dict(job=f"ucs_{name}_s{seed}", steps=steps, wall_time_s=steps / 100, E_GPa=10.0, nu=0.2,
                             UCS_MPa=SEED_UCS[seed] * f, max_ke_over_work_prepeak=0.001, **KNOBS))
    table = ca.settings_table(pd.DataFrame(rows))
    res = ca.resolution(table, "ucs")
    assert res["UCS_MPa"] == pytest.approx(2 * 2.0 * 1.016 / np.sqrt(3), rel=0.05) and res["E_GPa"] == 0.0
    assert ca.choose(table, "ucs") is None


def test_a_brazilian_setting_that_shows_its_split_by_a_hair_is_ruled_out():
    from analysis.studies import cost_accuracy as ca
    cracked = [0, 0, 0.01, 0.02, 0.03, 0.04]
    clear = ([0, 1.0, 2.0, 2.5, 2.2, 2.1], cracked)          # falls 16 % below its split
    narrow = ([0, 1.0, 2.0, 2.5, 2.39, 2.45], cracked)        # 4.4 %: seen by the 4 % rule, not by 5 %
    margins = ca.split_margins({"reference": [clear, narrow], "slow": [clear, clear], "fast": [clear, narrow]})
    assert margins["slow"] == pytest.approx(0.16) and margins["fast"] == pytest.approx(0.044)
    excluded = ca.split_margin_excluded(margins)
    assert list(excluded) == ["fast"] and "4.4 %" in excluded["fast"] and "at least 5 %" in excluded["fast"]


def test_a_stop_at_the_first_failure_is_replayed_on_confined_curves(tmp_path):
    """A confined curve that peaks at q 100 MPa (1 % strain), falls 15 % and re-hardens to 120 MPa at
    3 %: a 10 % drop rule stops at the first peak after about half the steps; a 20 % one never fires."""
    import numpy as np
    strain = np.linspace(0, 0.04, 401)
    q = np.interp(strain, [0, 0.01, 0.012, 0.03, 0.04], [0, 100e6, 85e6, 120e6, 110e6])
    curve = pd.DataFrame({"step": np.arange(401) * 10, "axial_strain": strain, "deviator_Pa": q,
                          "stress_Pa": q + 35e6, "cracked_fraction": (strain > 0.005).astype(float)})
    (tmp_path / "records").mkdir()
    curve.to_csv(tmp_path / "records" / "c.csv", index=False)
    runs = pd.DataFrame([dict(job="biaxial_default_s1", curve_csv="c.csv", steps=4000, sigma1_peak_MPa=155.0,
                              sigma1_first_peak_MPa=135.0, rehardened=True)])
    stops = ca.first_peak_stops(runs, str(tmp_path))
    ten, twenty = stops.loc[10.0], stops.loc[20.0]
    assert ten["mean_dev_from_first_peak_pct"] == pytest.approx(0.0, abs=1e-9)
    assert ten["mean_dev_from_largest_pct"] == pytest.approx(100 * (135 - 155) / 155)
    assert 0.25 < ten["mean_share_of_steps"] < 0.35          # stopped near 1.2 % of 4 % strain
    assert twenty["mean_share_of_steps"] == pytest.approx(1.0) and twenty["mean_dev_from_largest_pct"] == pytest.approx(0)
    assert "1 of these 1 curves re-hardened" in "\n".join(ca.first_peak_text(stops, 1, 1))
