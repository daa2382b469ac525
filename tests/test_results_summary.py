"""README's results block is made from the committed results, and only from studies of the current
model that are complete (a study being re-run gets its state line only)."""
import json
import os

import pandas as pd

from analysis.campaign import records
from analysis.studies import results_summary as rs
from conftest import REPO

V = records.MODEL_VERSION


def test_readme_block_is_what_the_committed_results_give():
    """A record or an output committed without `make results-summary` leaves README's numbers behind."""
    text = open(os.path.join(REPO, "README.md")).read()
    assert rs.current_block(text) == rs.summary(rs.read_tree), "run `make results-summary` and commit README.md"


def synthetic_tree(sensitivity_versions, table5):
    """A reader of a repository with a 3-job sensitivity table, its runs and its Table 5."""
    runs = pd.DataFrame({"job": [f"j{i}" for i in range(len(sensitivity_versions))],
                         "model_version": sensitivity_versions})
    files = {"campaigns/sensitivity.table": "# a comment\ndescription !SCRIPT OUT\nj0 s o\nj1 s o\nj2 s o\n",
             "results/sensitivity/runs.csv": runs.to_csv(index=False),
             "results/sensitivity/table5.csv": table5.to_csv(),
             "analysis/paper_reference.json": open(os.path.join(REPO, "analysis", "paper_reference.json")).read(),
             "campaigns/rocks.csv": "name,rock\ngranite,Avro granite\n",
             "results/calibration/granite.json": json.dumps({"model_version": V - 1})}
    return files.get


TABLE5 = pd.DataFrame({"E": [1.0, 60.0, 0.1, 0.1, 0.1], "nu": [30.0, 0.3, 0.1, 0.1, 0.1],
                       "UCS": [3.0, 2.0, 0.1, 40.0, 20.0], "TS": [2.0, 0.5, 50.0, 0.0, 0.0]},
                      index=["K_STAR", "E_STAR", "T_BOND", "C_BOND", "PHI_B"])


def test_a_complete_current_study_is_summarised_against_the_paper():
    text = rs.summary(synthetic_tree([V, V, V], TABLE5))
    assert "| sensitivity (Table 5, Fig 8) | `make sensitivity` | complete (3 runs) |" in text
    # the paper's Table 5 puts φb first for UCS: said beside ours
    assert "E: E* (60.0 %); ν: k* (30.0 %); UCS: c (40.0 %), the paper's φb; TS: t (50.0 %)." in text
    assert "0 of 1 rocks on model version" in text and "granite still of an older model" in text


def test_a_study_being_re_run_gets_its_state_only():
    text = rs.summary(synthetic_tree([V, V - 1, V - 1], TABLE5))
    assert f"| `make sensitivity` | 1 of 3 runs; 2 of model version {V - 1} still to be replaced |" in text
    assert "**Sensitivity**" not in text


def test_the_block_replaces_only_what_lies_between_its_markers():
    text = f"head\n{rs.BEGIN}\nold\n{rs.END}\ntail\n"
    assert rs.replace_block(text, "new\n") == f"head\n{rs.BEGIN}\nnew\n{rs.END}\ntail\n"
    assert rs.current_block(rs.replace_block(text, "new\n")) == "new\n"
