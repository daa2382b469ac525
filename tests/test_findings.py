"""The findings comparison on synthetic result trees: rankings, UCS/TS, regressions, size effect."""
import json

from analysis.studies import findings


def tree(ucs, ts, e_cov):
    files = {
        "results/sensitivity/table5.csv": "parameter,E,nu,UCS,TS,levels\n"
        f"K_STAR,8,33,2.8,1.7,5\nE_STAR,{e_cov},0.1,0.8,0.5,5\nT_BOND,0.2,0.3,5,60,5\nC_BOND,0.1,0.2,40,0.1,5\n"
        "PHI_B,0.1,0.2,30,0.1,5\n",
        "results/sensitivity/runs.csv": f"job,UCS_MPa,TS_MPa,E_GPa,nu,model_version\nucs_base,{ucs},,18,0.16,2\n"
                                        f"dtt_base,,{ts},,,2\n",
        "results/regression/coefficients.json": json.dumps({"eq15_nu": {"coefficients": {"const": {"value": 0.03}},
                                                                        "R2": 0.99, "n": 100}}),
        "results/wd_sweep/table.csv": "WD,UCS_mean,E_mean,nu_mean\n5,40,11,0.19\n45,70,18,0.16\n60,72,18.2,0.16\n"
                                      ,
    }
    return lambda path: files.get(path)


def test_findings_extracts_and_compares_with_the_paper():
    new = findings.extract(tree(72.0, 2.4, 52.0))
    assert new["table5_ranking"]["E"][0] == "E_STAR" and new["table5_ranking"]["UCS"][:2] == ["C_BOND", "PHI_B"]
    assert new["base"]["UCS_over_TS"] == 30.0 and new["model_version"] == 2
    assert new["size_effect"]["UCS_change_45_to_max_pct"] == 100 * (72 / 70 - 1)
    old = findings.extract(tree(70.0, 2.5, 52.0))
    paper = findings.paper_findings(json.load(open(findings.os.path.join(findings.REPO, "analysis",
                                                                           "paper_reference.json"))))
    assert paper["table5_ranking"]["UCS"][0] == "PHI_B"          # the paper's Table 5: φb leads UCS
    text = findings.report(old, new, paper, "abc123")
    assert "toward the paper" in text                          # 28 -> 30, the paper's 37
    assert "| UCS | PHI_B > C_BOND" in text and "| no |" in text
