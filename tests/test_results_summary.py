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


def test_the_brazilian_line_gives_the_loading_choice_and_bts_over_ts_from_their_tables():
    import pandas as pd
    from analysis.studies import results_summary as rs
    chosen = {"brazilian": {"setting": "ds1"}}
    rate = pd.DataFrame({"DENSITY_SCALING": [1.0], "V_PLATEN": [0.0025], "dev_BTS_MPa_pct": [0.185], "seeds": [3],
                         "steps": [127763.0]}, index=["brazilian:ds1"])
    ratio = pd.DataFrame({"K_STAR": [2.0, 1.5, 2.0], "T_BOND": [4.0, 4.0, 8.0], "PHI_B": [35.0] * 3,
                          "BTS_over_TS": [1.14, 1.29, 1.13], "BTS_over_TS_sd": [0.02, 0.12, 0.02]},
                         index=["base", "k1.5", "t8"])
    line = rs.brazilian_section(chosen, rate, ratio, {"eq19_BTS": {"R2": 0.639, "loo_error_pct": 4.21}})[0]
    assert "loading `ds1` (density ×1, 0.0025 m/s): +0.18 % of the reference's BTS on 3 seeds, 127,763 steps" in line
    assert "BTS/TS 1.14 ± 0.02 at the base, 1.29 at k* 1.5, 1.13–1.13 at the points of t and φb" in line
    assert "R² 0.64, leave-one-out error 4.2 %" in line
    assert rs.brazilian_section(None, None, None, None) == []


def test_the_envelope_table_gives_each_current_rock_with_its_resolution_and_cost():
    """Issue 17's README table: rock, w/d, lab m_i (— if unknown), our m_i with its interval, φ, c and
    the cost in simulations and core-hours; envelopes of an older model version are left out."""
    from analysis.studies import envelope_study
    def result(rock, m_i_lab, version):
        return {"rock": rock, "wd": 20.0, "m_i_lab": m_i_lab, "simulations": 15, "wall_time_s": 9000.0,
                "model_version": version,
                "mohr_coulomb": {"phi_deg": 48.2, "c_MPa": 30.5},
                "hoek_brown": {"m_i": 21.4, "m_i_ci95": [15.0, 27.8], "sigma_ci_MPa": 190.0, "R2": 0.97}}
    summary = envelope_study.summary_table([result("granite", 32.0, V), result("coal", None, V),
                                            result("old", 17.0, V - 1)])
    lines = rs.envelope_section(summary)
    assert "  | granite | 20 | 32 | 21.4 [15.0, 27.8] | 48.2 | 30.5 | 15 | 2.5 |" in lines
    assert "  | coal | 20 | — | 21.4 [15.0, 27.8] | 48.2 | 30.5 | 15 | 2.5 |" in lines
    assert not any("| old |" in line for line in lines)


def test_a_brazilian_calibration_gets_a_row_and_its_bond_strength_beside_direct_tension_s():
    def cal(t, ts_err):
        return {"errors_pct": {"UCS_MPa": -2.8, "TS_MPa": ts_err, "E_GPa": 0.0, "nu": 0.1}, "achieved": {},
                "target": {"TS_MPa": 13.0}, "simulations": 15, "wall_time_s": 3720.0, "converged": True,
                "micro_parameters": {"T_BOND": t}}
    lines = rs.calibration_section({"granite": cal(21.76, 0.4)}, {}, {"granite": cal(19.44, -1.9)})
    text = "\n".join(lines)
    assert "| granite (TS read as a BTS) | 15 | 62 min | -2.80 % | -1.90 % |" in text
    assert "takes t = 19.4 MPa, -11 % of the 21.8 MPa that direct tension takes" in text
    assert rs.calibration_section({"granite": cal(21.76, 0.4)}, {}) == rs.calibration_section({"granite": cal(21.76, 0.4)}, {}, {})


def test_the_envelopes_w_d_check_is_summarised_with_each_larger_w_d_and_its_choice():
    table = pd.DataFrame({"seeds": [6, 3, 1], "sigma1_peak_MPa": [279.5, 286.6, 295.2], "sd_sigma1_peak_MPa": [25.0, 35.5, float("nan")],
                          "diff_sigma1_peak_MPa_pct": [0.0, 2.56, 5.64], "se_diff_sigma1_peak_MPa_pct": [0.0, 8.19, 9.67],
                          "diff_sigma1_first_peak_MPa_pct": [0.0, 1.43, 10.17],
                          "se_diff_sigma1_first_peak_MPa_pct": [0.0, 4.67, 7.33]}, index=pd.Index([20.0, 30.0, 45.0], name="WD"))
    line, = rs.resolution_section({"sigma3_MPa": 36.0, "envelope_wd": 20.0}, table)
    assert "w/d 20's 279.5 ± 25.0 MPa (6 seeds)" in line
    assert "w/d 30 +2.6 ± 8.2 % (3 runs; first peak +1.4 ± 4.7 %)" in line and "w/d 45 +5.6 ± 9.7 % (1 run;" in line
    assert line.endswith("the envelopes run at w/d 20.")
    assert rs.resolution_section({}, table) == [] and rs.resolution_section({"envelope_wd": 20.0}, None) == []
