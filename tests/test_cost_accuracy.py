"""The accuracy/time analysis on synthetic runs: deviations, Pareto front, choice of defaults."""
import pandas as pd
import pytest

from analysis import cost_accuracy as ca


def runs(rows):
    out = []
    for setting, time_ucs, e, nu, ucs, ts in rows:
        knobs = dict(DENSITY_SCALING=10, V_PLATEN=0.02, DT_SAFETY=0.4, DAMPING=0.5, STOP_FRACTION=0.8,
                     KE_TARGET=0, WD=45)
        out.append(dict(job=f"ucs_{setting}", steps=100, wall_time_s=time_ucs, E_GPa=e, nu=nu, UCS_MPa=ucs,
                        TS_MPa=None, **knobs))
        out.append(dict(job=f"dtt_{setting}", steps=10, wall_time_s=1.0, E_GPa=None, nu=None, UCS_MPa=None,
                        TS_MPa=ts, **knobs))
    return pd.DataFrame(out)


def test_deviation_front_and_choice():
    table = ca.settings_table(runs([
        ("reference", 1000, 10.0, 0.20, 50.0, 2.0),
        ("careful", 300, 10.05, 0.201, 50.3, 2.01),     # within 1 %
        ("cheap", 50, 10.0, 0.20, 55.0, 2.0),           # UCS 10 % off
        ("wasteful", 400, 10.3, 0.20, 50.0, 2.0),       # slower and worse than careful
    ]))
    assert table.loc["cheap", "dev_UCS_MPa_pct"] == pytest.approx(10.0)
    assert table.loc["careful", "worst_dev_pct"] == pytest.approx(0.6)
    assert table.loc["careful", "time_s"] == 301
    assert list(table[table["pareto"]].index) == ["cheap", "careful", "reference"]
    assert ca.choose(table) == "careful"
    assert ca.choose(table, test="dtt") == "cheap"          # TS of 'cheap' is exact
    assert ca.choose(table, test="ucs") == "careful"


def test_no_setting_within_tolerance_gives_no_choice():
    table = ca.settings_table(runs([("reference", 1000, 10, 0.2, 50, 2), ("cheap", 50, 11, 0.2, 50, 2)]))
    assert ca.choose(table) is None


def test_missing_reference_is_an_error():
    with pytest.raises(ValueError, match="reference"):
        ca.settings_table(runs([("cheap", 50, 11, 0.2, 50, 2)]))


def test_lab_test_defaults_are_the_ones_the_study_chose():
    """results/cost_accuracy/chosen.json (made by `make cost-accuracy`) is what the scenes use."""
    import json
    import os
    from analysis import parameters
    from conftest import REPO
    chosen = json.load(open(os.path.join(REPO, "results", "cost_accuracy", "chosen.json")))
    for test in ("ucs", "dtt"):
        assert chosen[test] is not None, f"the study found no setting for {test}"
        d = parameters.defaults(test)
        # the stop fraction is the stop-rule study's (tests/test_stop_rule.py)
        for knob in ("DENSITY_SCALING", "V_PLATEN", "DT_SAFETY", "DAMPING", "KE_TARGET"):
            assert d[knob] == pytest.approx(chosen[test][knob]), (test, knob)
