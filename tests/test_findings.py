"""The findings comparison on synthetic result trees: rankings, UCS/TS, regressions at common points,
the size effect, and the state of each study (complete on the current model or not)."""
import json
import math

import numpy as np

from analysis.campaign import records
from analysis.studies import findings

PAPER = json.load(open(findings.os.path.join(findings.REPO, "analysis", "paper_reference.json")))
V = records.MODEL_VERSION


def table(study, n):
    return "# synthetic\ndescription !SCRIPT OUT\n" + "".join(f"job{i} s.py out{i}.json\n" for i in range(n))


def wd_runs(version, seeds=4):
    """UCS that settles with w/d (scatter shrinking as 1/w/d), E rising, ν falling."""
    rng = np.random.default_rng(0)
    rows = ["job,WD,SEED,G0_RATIO,UCS_MPa,E_GPa,nu,model_version"]
    for wd in (5, 10, 20, 45, 60):
        for s in range(seeds):
            scatter = rng.standard_normal() * 0.6 / wd
            rows.append(f"w{wd}s{s},{wd},{s},0.17,{70 * (1 + scatter) - 100 / wd},{18 * (1 + scatter) - 30 / wd},"
                        f"{0.16 * (1 + scatter) + 0.1 / wd},{version}")
    rows.append(f"w45fixed,45,1,0,10,1,0.3,{version}")           # the other g0 rule: left out of the size effect
    return "\n".join(rows) + "\n", 5 * seeds + 1


def tree(ucs, ts, e_cov, version=V, nu_slope=0.2, wd_planned_extra=0, sets=(10, 10)):
    wd, n_wd = wd_runs(version)
    files = {
        "results/sensitivity/table5.csv": "parameter,E,nu,UCS,TS,levels\n"
        f"K_STAR,8,33,2.8,1.7,5\nE_STAR,{e_cov},0.1,0.8,0.5,5\nT_BOND,0.2,0.3,5,60,5\nC_BOND,0.1,0.2,40,0.1,5\n"
        "PHI_B,0.1,0.2,30,0.1,5\n",
        "results/sensitivity/runs.csv": f"job,UCS_MPa,TS_MPa,E_GPa,nu,model_version\nucs_base,{ucs},,18,0.16,{version}\n"
                                        f"dtt_base,,{ts},,,{version}\n",
        "campaigns/sensitivity.table": table("sensitivity", 2),
        "results/regression/coefficients.json": json.dumps({
            "campaign": {"complete": sets[0] == sets[1], "sets_fitted": sets[0], "sets_planned": sets[1]},
            "eq15_nu": {"terms": ["ln_k_star"], "R2": 0.99, "n": 100,
                        "coefficients": {"const": {"value": 0.05}, "ln_k_star": {"value": nu_slope}}},
            "eq20_UCS": {"terms": ["tan_phi_b", "t_over_c"], "R2": 0.9, "n": 100,
                         "coefficients": {"const": {"value": 1.2}, "tan_phi_b": {"value": 0.7},
                                          "t_over_c": {"value": 1.0}}}}),
        "results/wd_sweep/runs.csv": wd,
        "campaigns/wd_sweep.table": table("wd_sweep", n_wd + wd_planned_extra),
    }
    return lambda path: files.get(path)


def extract(read):
    return findings.extract(read, findings.eq20_points(PAPER))


def test_findings_extracts_each_study_and_its_state():
    new = extract(tree(72.0, 2.4, 52.0))
    assert new["table5_ranking"]["E"][0] == "E_STAR" and new["table5_ranking"]["UCS"][:2] == ["C_BOND", "PHI_B"]
    assert new["base"]["UCS_over_TS"] == 30.0 and new["model_version"] == V
    assert new["studies"]["table5"] == {"runs": 2, "planned": 2, "model_versions": [V], "current_runs": 2,
                                        "complete": True}
    assert new["studies"]["regressions"] is None                        # no runs.csv in this tree
    # the fit evaluated at the common points: ν = 0.05 + 0.2 ln k*; UCS/c at the Table 4 base
    assert math.isclose(new["predictions"]["eq15_nu"]["k*=2"], 0.05 + 0.2 * math.log(2))
    assert math.isclose(new["predictions"]["eq20_UCS"]["table4_base"], 1.2 + 0.7 * math.tan(math.radians(35)) + 0.1)
    assert new["predictions"]["eq17_E"]["k*=2"] is None                  # a fit the tree does not have
    # the size effect from the default g0 rule's runs: UCS rises and settles, ν falls
    se = new["size_effect"]
    assert se["trend"]["UCS"] == "increases" and se["trend"]["nu"] == "decreases"
    assert se["smallest_converged_wd"]["UCS"] is not None and se["means"]["UCS_at_wd45"] > se["means"]["UCS_at_wd5"]
    old = extract(tree(72.0, 2.4, 52.0, version=1))
    assert old["studies"]["table5"]["complete"] is False and old["studies"]["table5"]["model_versions"] == [1]


def test_paper_side_reproduces_its_own_numbers():
    paper = findings.paper_findings(PAPER)
    assert paper["table5_ranking"]["UCS"][0] == "PHI_B"          # the paper's Table 5: φb leads UCS
    # Eq 20 at its own Table 4 base gives its Table 2 UCS of 75 MPa (c = 40 MPa)
    assert abs(40 * paper["predictions"]["eq20_UCS"]["table4_base"] - 75.13) < 1.0
    assert math.isclose(paper["predictions"]["eq15_nu"]["k*=2"], 0.155 * math.log(2) + 0.053)
    assert paper["size_effect"]["smallest_converged_wd"] == {"UCS": 40, "E": 10, "nu": 45, "all": 45}


def test_report_says_toward_or_away_with_numbers_and_hides_incomplete_studies():
    paper = findings.paper_findings(PAPER)
    old = extract(tree(70.0, 2.5, 52.0, version=1, nu_slope=0.1))
    new = extract(tree(72.0, 2.4, 52.0, nu_slope=0.155, sets=(4, 10), wd_planned_extra=5))
    text = findings.report(old, new, paper, "abc123")
    assert "toward the paper" in text                           # UCS/TS 28 -> 30, the paper's 37
    assert "| UCS | PHI_B > C_BOND" in text and "| no |" in text
    # ν's slope moved to the paper's: its gap shrinks, and the fit is marked partial
    line = next(l for l in text.splitlines() if l.startswith("- eq15_nu: gap"))
    assert "toward the paper (partial fit)" in line
    assert "**The new model's fit is partial**: 4 of 10" in text
    # the w/d sweep is 5 runs short: not re-run yet, its new column empty
    assert "the w/d sweep (the size effect), `results/wd_sweep/`: **not re-run yet**, 21 of 26" in text
    ucs_row = next(l for l in text.splitlines() if l.startswith("| UCS | 40 |"))
    assert ucs_row.split("|")[4].strip() == ""
    done = findings.report(old, extract(tree(72.0, 2.4, 52.0)), paper, "abc123")
    ucs_row = next(l for l in done.splitlines() if l.startswith("| UCS | 40 |"))
    assert ucs_row.split("|")[4].strip() != "" and "re-run, 21 of 21 runs" in done


def test_a_campaign_being_re_run_has_no_findings_yet_and_does_not_stop_the_others():
    """Its runs.csv is a header only (the older model's records removed for the re-run)."""
    files = tree(72.0, 2.4, 52.0)
    empty = {"results/sensitivity/runs.csv": "job,UCS_MPa,TS_MPa,E_GPa,nu,model_version\n"}
    new = extract(lambda path: empty.get(path, files(path)))
    assert "base" not in new and "model_version" not in new
    assert new["studies"]["table5"]["runs"] == 0 and new["studies"]["table5"]["complete"] is False
    assert "size_effect" in new


def test_the_base_s_ucs_over_ts_is_reported_once_its_two_runs_are_current_before_the_sweeps_end():
    paper = findings.paper_findings(PAPER)
    old = extract(tree(70.0, 2.5, 52.0, version=1))
    files = tree(72.0, 2.4, 52.0)
    running = {"campaigns/sensitivity.table": table("sensitivity", 44)}       # 2 of 44 runs
    new = extract(lambda path: running.get(path, files(path)))
    assert new["studies"]["table5"]["complete"] is False
    line = next(l for l in findings.report(old, new, paper, "abc").splitlines() if l.startswith("- old 28.0"))
    assert "new 30.0 (the base's runs; the sensitivity's sweeps are still running)" in line
    assert "toward the paper" in line
    # the Table 5 ranking still waits for the whole study
    ucs = next(l for l in findings.report(old, new, paper, "abc").splitlines() if l.startswith("| UCS | PHI_B"))
    assert ucs.split("|")[4].strip() == ""
