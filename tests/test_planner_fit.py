"""The planner's confined-test cost terms, refitted on runs (analysis.campaign.planner_fit)."""
import numpy as np
import pandas as pd
import pytest

from analysis.campaign import planner_fit as pf


def synthetic(a, e, noise=0.0, n=60, seed=1):
    rng = np.random.default_rng(seed)
    x = rng.choice([0.0, 0.17, 0.34, 0.51], n)
    wd = rng.choice([20.0, 30.0, 45.0], n)
    base = wd ** 3 * rng.uniform(0.5, 2.0, n)
    wall = 0.007 * base * (1 + a * x) * np.where(x > 0, (wd / 20.0) ** e, 1.0) * np.exp(noise * rng.standard_normal(n))
    return pd.DataFrame({"x": x, "wd": wd, "base": base, "wall_s": wall})


def test_the_fit_recovers_the_cost_terms_it_was_made_with():
    exact = pf.fit_confined_cost(synthetic(13.0, 0.4))
    assert exact["a"] == pytest.approx(13.0, rel=1e-6) and exact["e"] == pytest.approx(0.4, abs=1e-6)
    assert exact["rms_ln"] < 1e-6 and exact["n"] == 60
    noisy = pf.fit_confined_cost(synthetic(13.0, 0.4, noise=0.3, n=400))
    assert abs(noisy["a"] - 13.0) < 3 * noisy["a_se"] and abs(noisy["e"] - 0.4) < 3 * noisy["e_se"]
    assert noisy["rms_ln"] == pytest.approx(0.3, rel=0.15)


def test_without_runs_off_the_reference_w_d_the_w_d_term_is_not_measured():
    one = synthetic(8.0, 0.0)
    one["wd"] = 20.0
    f = pf.fit_confined_cost(one)
    assert f["a"] == pytest.approx(8.0, rel=1e-3) and np.isnan(f["e_se"])
