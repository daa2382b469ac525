"""The committed campaign outputs are what their analyses make from the committed records."""
import glob
import os

import pandas as pd
import pytest

from analysis.studies import sensitivity, wd_sweep
from conftest import REPO

RESULTS = os.path.join(REPO, "results")


def committed(campaign):
    runs_csv = os.path.join(RESULTS, campaign, "runs.csv")
    if not os.path.exists(runs_csv):
        pytest.skip(f"no {campaign} campaign committed")
    return pd.read_csv(runs_csv)


@pytest.mark.parametrize("campaign", ["sensitivity", "wd_sweep", "regression"])
def test_runs_table_has_one_row_per_record(campaign):
    runs = committed(campaign)
    names = sorted(os.path.basename(p)[:-5] for p in glob.glob(os.path.join(RESULTS, campaign, "records", "*.json")))
    assert sorted(runs["job"]) == names


def test_wd_sweep_table_is_made_from_its_runs():
    path = os.path.join(RESULTS, "wd_sweep", "table.csv")
    runs = committed("wd_sweep")
    if not os.path.exists(path):
        pytest.skip("w/d sweep not finished yet")
    pd.testing.assert_frame_equal(pd.read_csv(path, index_col="WD"), wd_sweep.per_ratio(wd_sweep.split_rules(runs)[0]),
                                  check_dtype=False, check_index_type=False, rtol=1e-4)


def test_sensitivity_table5_is_made_from_its_runs():
    ours = sensitivity.table5(sensitivity.settings(committed("sensitivity")))
    table5 = pd.read_csv(os.path.join(RESULTS, "sensitivity", "table5.csv"), index_col=0)
    pd.testing.assert_frame_equal(table5, ours, check_dtype=False, check_names=False, rtol=1e-3, atol=1e-3)
