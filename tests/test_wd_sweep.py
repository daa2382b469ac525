"""w/d sweep analysis on synthetic realisations of known scatter and trends."""
import numpy as np
import pandas as pd
import pytest

from analysis.studies import wd_sweep as ws

RATIOS = [5, 10, 20, 30, 45, 60]


def fake_sweep(ucs_trend=-0.1, seed=1):
    """Scatter ∝ 1/(w/d): COV about 6 % at w/d 5 and 0.5 % at 60 (E's a fifth of that).

    UCS changes by ``ucs_trend`` per unit of ln(w/d), E rises, ν falls, as the paper's Fig 7."""
    rng = np.random.default_rng(seed)
    rows = []
    for wd in RATIOS:
        spread = 0.3 / wd
        for s in range(10):
            rows.append(dict(WD=wd, SEED=s,
                             UCS_MPa=70 * (1 + ucs_trend * np.log(wd)) * (1 + spread * rng.standard_normal()),
                             E_GPa=17 * (1 + 0.05 * np.log(wd)) * (1 + 0.2 * spread * rng.standard_normal()),
                             nu=0.16 * (1 - 0.05 * np.log(wd)) * (1 + spread * rng.standard_normal()),
                             n_particles=2.1 * wd ** 2, bonds_per_particle=5 - 8 / wd,
                             wall_time_s=0.002 * wd ** 3))
    return pd.DataFrame(rows)


def test_smallest_converged_ratio_for_all_and_for_each_property():
    table = ws.per_ratio(fake_sweep())
    assert (table["runs"] == 10).all()
    wd = ws.smallest_converged(table)
    assert wd is not None and wd <= 20
    assert (table.loc[table.index >= wd, ["UCS_cov_pct", "E_cov_pct", "nu_cov_pct"]] <= 5).all().all()
    # E scatters five times less, so it settles no later than the three together
    assert ws.smallest_converged(table, names=("E",)) <= wd


def test_a_ratio_that_exceeds_the_limit_again_moves_the_answer_past_it():
    table = ws.per_ratio(fake_sweep())
    table.loc[45, "UCS_cov_pct"] = 7.0          # one noisy ratio late in the sweep
    assert ws.smallest_converged(table) == 60
    table.loc[60, "UCS_cov_pct"] = 7.0
    assert ws.smallest_converged(table) is None


def test_trends_of_the_means_are_named_and_compared_with_the_paper():
    falling = ws.per_ratio(fake_sweep(ucs_trend=-0.1))
    assert ws.mean_trend(falling, "UCS")[0] == "decreases"
    assert ws.mean_trend(falling, "E")[0] == "increases"
    assert ws.mean_trend(falling, "nu")[0] == "decreases"
    rising = ws.per_ratio(fake_sweep(ucs_trend=+0.1))
    assert ws.mean_trend(rising, "UCS")[0] == "increases"
    text = "\n".join(ws.findings(rising))
    assert "UCS**" in text and "the paper: it decreases" in text
    assert text.count("as in the paper") == 2                # E and ν agree
    flat = ws.per_ratio(fake_sweep(ucs_trend=0.0))
    assert ws.mean_trend(flat, "UCS")[0] == "no monotone trend"


def test_drift_beyond_the_papers_ratio_is_the_change_of_the_mean():
    table = ws.per_ratio(fake_sweep(ucs_trend=+0.1))
    d = ws.drift_beyond(table, "UCS")
    expected = 100 * ((1 + 0.1 * np.log(60)) / (1 + 0.1 * np.log(45)) - 1)     # +2.0 %
    assert d["to_wd"] == 60
    assert d["change_pct"] == pytest.approx(expected, abs=3 * d["se_pct"])
    assert 0 < d["se_pct"] < 1
    assert ws.drift_beyond(table.loc[table.index <= 45], "UCS") is None


def test_report_states_cost_and_bond_density():
    runs = fake_sweep()
    text = ws.report(runs, ws.per_ratio(runs))
    assert "(w/d)^3.00" in text                       # wall time ∝ (w/d)³ exactly in the fake
    assert "60 UCS tests: 6 ratios × 10 seeds" in text
    assert "Bonds per particle rise from 3.40" in text


def test_table_carries_the_installation_gap_per_particle_radius():
    runs = fake_sweep().assign(G0=1e-4, mean_radius_m=lambda r: 0.027 / r["WD"])
    table = ws.per_ratio(runs)
    assert table.loc[45, "g0_over_R"] == pytest.approx(1e-4 * 45 / 0.027)
    assert table["g0_over_R"].is_monotonic_increasing
    assert "installation gap g0 is a fixed length" in ws.report(runs, table)
