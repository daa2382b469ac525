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


def in_progress(campaign, runs) -> bool:
    """Whether the campaign's committed runs are fewer than its table's jobs (a re-run under way:
    its outputs of the older model stay in git history until the new ones are complete)."""
    from analysis.campaign import campaign_runner as cr
    return len(runs) < len(cr.read_table(os.path.join(REPO, "campaigns", campaign + ".table")))


def test_wd_sweep_table_is_made_from_its_runs():
    path = os.path.join(RESULTS, "wd_sweep", "table.csv")
    runs = committed("wd_sweep")
    if not os.path.exists(path) or in_progress("wd_sweep", runs):
        pytest.skip("w/d sweep not finished yet on the current model")
    pd.testing.assert_frame_equal(pd.read_csv(path, index_col="WD"), wd_sweep.per_ratio(wd_sweep.split_rules(runs)[0]),
                                  check_dtype=False, check_index_type=False, rtol=1e-4)


def test_sensitivity_table5_is_made_from_its_runs():
    path = os.path.join(RESULTS, "sensitivity", "table5.csv")
    runs = committed("sensitivity")
    if not os.path.exists(path) or in_progress("sensitivity", runs):
        pytest.skip("sensitivity campaign in progress on the current model (table 5 comes when it is complete)")
    ours = sensitivity.table5(sensitivity.settings(runs))
    table5 = pd.read_csv(path, index_col=0)
    pd.testing.assert_frame_equal(table5, ours, check_dtype=False, check_names=False, rtol=1e-3, atol=1e-3)


def test_a_carved_rectangle_has_the_lab_specimens_statistics_at_the_studies_resolution():
    """At w/d 45 the rectangle carved from a block and the specimen packed in its walls agree away
    from their boundaries within two seed-sd (porosity, bonds per particle); at w/d 10-20 the
    walled specimen is looser inside (its walls' loose layers reach across a small box)."""
    from analysis.studies import carving
    runs = committed("carving")
    if in_progress("carving", runs):
        pytest.skip("carving campaign in progress on the current model (its comparison comes when it is complete)")
    table = carving.compare(runs)
    at45 = table.loc[45.0]
    assert abs(at45["diff_interior_porosity_in_sd"]) <= 2.0 and abs(at45["diff_interior_porosity"]) < 0.005
    assert abs(at45["diff_interior_bonds_per_particle_in_sd"]) <= 2.0
    assert abs(at45["diff_interior_bonds_per_particle"]) / at45["walls_interior_bonds_per_particle"] < 0.01
    assert table.loc[10.0, "diff_interior_porosity"] < table.loc[45.0, "diff_interior_porosity"] < 0.0
    pd.testing.assert_frame_equal(pd.read_csv(os.path.join(RESULTS, "carving", "table.csv"), index_col="WD"), table,
                                  check_dtype=False, check_index_type=False, rtol=1e-4)


def test_every_committed_brazilian_strength_is_the_split_of_its_curve():
    """BTS is the first peak the jaws' load falls loading.SPLIT_DROP below (the split), not a later
    peak of the cracked disc, in every committed Brazilian record."""
    from analysis.campaign import records
    from analysis.lab import lab_measurements, loading
    paths = [p for p in glob.glob(os.path.join(RESULTS, "*", "records", "brazilian*.json"))
             + glob.glob(os.path.join(RESULTS, "*", "*", "records", "brazilian*.json"))]
    if not paths:
        pytest.skip("no Brazilian record committed")
    for path in paths:
        rec, curve = records.read(path), pd.read_csv(path[:-5] + "_curve.csv")
        split = lab_measurements.first_peak_index(curve["stress_Pa"], curve["cracked_fraction"], loading.SPLIT_DROP)
        assert rec["BTS_MPa"] == pytest.approx(curve["stress_Pa"][split] / 1e6, rel=1e-9), os.path.basename(path)
