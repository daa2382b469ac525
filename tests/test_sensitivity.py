"""Sensitivity analysis on synthetic runs of known trends: COVs, sweeps, verdicts on the claims."""
import numpy as np
import pandas as pd
import pytest

from analysis.campaign import campaign_tables as ct
from analysis.studies import sensitivity as sa


def fake_runs():
    rows = []
    for name, p in ct.sensitivity_settings().items():
        k, e, t, c, phi = p["K_STAR"], p["E_STAR"], p["T_BOND"], p["C_BOND"], p["PHI_B"]
        common = dict(WD=45, **p)
        rows.append(dict(test="uniaxial_compression", E_GPa=e * (1.15 - 0.185 * np.log(k)),
                         nu=0.155 * np.log(k) + 0.053, UCS_MPa=c * (1.2 + 0.8 * np.tan(np.radians(phi))) + t,
                         TS_MPa=None, **common))
        rows.append(dict(test="direct_tension", E_GPa=None, nu=None, UCS_MPa=None, TS_MPa=0.57 * t, **common))
    return pd.DataFrame(rows)


def test_table5_from_a_known_model():
    table = sa.settings(fake_runs())
    t5 = sa.table5(table)
    assert (t5["levels"] == 5).all()
    assert t5.loc["T_BOND", "TS"] == pytest.approx(sa.cov_pct(0.57 * np.array([2, 4, 6, 8, 10])))
    assert t5.loc["E_STAR", "nu"] == pytest.approx(0.0)
    assert t5.loc["C_BOND", "TS"] == pytest.approx(0.0)


def test_claims_are_judged_from_the_data():
    table = sa.settings(fake_runs())
    lines = sa.claims(sa.table5(table), sa.paper_table5())
    text = "\n".join(lines)
    assert "E driven by E* (GPa): reproduced" in text
    assert "nu driven by k*: reproduced" in text
    assert "TS driven by t (MPa): reproduced" in text


def test_cov_is_the_sample_cov():
    assert sa.cov_pct([1, 2, 3]) == pytest.approx(50.0)


def test_rate_effect_pairs_each_level_with_its_fixed_speed_run():
    scaled = sa.settings(fake_runs())
    fixed = []
    for job in ct.sensitivity_fixed_speed():
        if job["description"].endswith("_slow"):
            continue
        p = {k: job[k] for k in ct.SENSITIVITY_BASE}
        dynamic = 1 + 0.01 * p["E_STAR"] / p["C_BOND"]        # a made-up rate effect, stiff/weak: higher
        if job["!SCRIPT"] == ct.UCS:
            ucs = p["C_BOND"] * (1.2 + 0.8 * np.tan(np.radians(p["PHI_B"]))) + p["T_BOND"]
            fixed.append(dict(test="uniaxial_compression", UCS_MPa=ucs * dynamic, **p))
        else:
            fixed.append(dict(test="direct_tension", TS_MPa=0.57 * p["T_BOND"] * dynamic, **p))
    effect = sa.rate_effect(scaled, pd.DataFrame(fixed))
    assert len(effect) == 5 * 5          # UCS and TS along E* and t, UCS along c; 5 levels each
    base = effect[(effect["parameter"] == "C_BOND") & (effect["level"] == 40)]
    assert base["fixed_over_scaled_pct"].iloc[0] == pytest.approx(0.0)   # base: the same run
    e50 = effect[(effect["parameter"] == "E_STAR") & (effect["level"] == 50) & (effect["property"] == "UCS")]
    assert e50["fixed_over_scaled_pct"].iloc[0] == pytest.approx(100 * 0.01 * 50 / 40)
    assert "COV" in "\n".join(sa.rate_lines(effect))

    def scaled_effect(factor):
        out = effect.copy()
        out["fixed_speed"] = out["rate_scaled"] * (1 + factor * (effect["fixed_speed"] / effect["rate_scaled"] - 1))
        return "\n".join(sa.rate_lines(out))
    # the made-up effect adds about 1 point to UCS's rise along E*: half of it is within one run's
    # scatter and not claimed; three times it is reported as a rate effect
    assert "is not a loading-rate effect" in scaled_effect(0.5)
    assert "of the fixed-speed rise is a loading-rate effect" in scaled_effect(3.0)
