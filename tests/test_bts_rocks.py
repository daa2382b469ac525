"""`make bts-rocks` without YADE: the calibrated rocks' Brazilian tests are paired with the direct
tension tests their calibrations ran on the same seeds, set beside the ratio published for the rock's
class, and bad input is refused before anything runs."""
import json
import re

import pandas as pd
import pytest

from analysis.campaign import records
from analysis.studies import bts_rocks

MICRO = {"K_STAR": 2.57, "E_STAR": 86.0, "T_BOND": 21.96, "C_BOND": 98.5, "PHI_B": 35.0}


def calibration(micro=MICRO, ts=(13.0, 13.2, 12.8), version=records.MODEL_VERSION, ts_test="direct"):
    first = dict(micro, T_BOND=micro["T_BOND"] * 0.9)
    return {"model_version": version, "micro_parameters": micro, "wd": 45.0, "seeds": [1, 2, 3], "ts_test": ts_test,
            "iterations": [
                # an earlier iteration at other micro-parameters must not be paired
                {"stage": "full", "micro": first, "achieved": {"TS_MPa": {"values": [11.0, 11.1, 11.2]}}},
                {"stage": "full", "micro": dict(micro), "achieved": {"TS_MPa": {"values": list(ts)}}}]}


@pytest.fixture
def calibrated(tmp_path):
    folder = tmp_path / "calibration"
    folder.mkdir()
    (folder / "granite.json").write_text(json.dumps(calibration()))
    (folder / "coal.json").write_text(json.dumps(calibration(dict(MICRO, T_BOND=1.5), ts=(0.9, 0.88, 0.86),
                                                             ts_test="brazilian")))
    (folder / "sandstone.json").write_text(json.dumps(calibration(version=records.MODEL_VERSION - 1)))
    return folder


def test_direct_ts_is_the_calibrations_own_at_the_final_micro_parameters():
    assert bts_rocks.direct_ts(calibration()) == [13.0, 13.2, 12.8]
    assert bts_rocks.direct_ts(calibration(ts_test="brazilian")) is None    # its TS was a BTS


def test_each_rock_gets_a_disc_per_seed_and_a_dtt_only_where_none_was_run(calibrated, tmp_path):
    rocks = bts_rocks.resolve({"ROCKS": "granite,coal", "CALIBRATION_DIR": str(calibrated)})
    assert [r["rock_class"] for r in rocks] == ["igneous", "sedimentary"]
    names = [j["description"] for j in bts_rocks.jobs(rocks, str(tmp_path / "out"))]
    assert names == ["brazilian_granite_seed1", "brazilian_granite_seed2", "brazilian_granite_seed3",
                     "brazilian_coal_seed1", "dtt_coal_seed1", "brazilian_coal_seed2", "dtt_coal_seed2",
                     "brazilian_coal_seed3", "dtt_coal_seed3"]
    job = bts_rocks.jobs(rocks, str(tmp_path / "out"))[0]
    assert job["!SCRIPT"] == "yade_scripts/brazilian.py" and job["T_BOND"] == MICRO["T_BOND"] and job["WD"] == 45


@pytest.mark.parametrize("rocks, needle", [
    ("sandstone", "calibrated with model version"),
    ("hawkesbury", "has no calibration"),
    ("basalt", "'basalt' is not in campaigns/rocks.csv"),
])
def test_rocks_without_a_current_calibration_are_refused(calibrated, rocks, needle):
    with pytest.raises(bts_rocks.BtsRocksError, match=needle):
        bts_rocks.resolve({"ROCKS": rocks, "CALIBRATION_DIR": str(calibrated)})


def test_the_ratio_is_paired_per_seed_and_set_beside_the_published_one(calibrated, tmp_path):
    """Granite's discs at 1.3 x its own seed's TS give BTS/TS 1.3 with no scatter (the seeds' TS
    differ); coal's ratio comes from its own DTTs.  Written by main() with FIT_ONLY=1."""
    rows = [dict(job=f"brazilian_granite_seed{s}", BTS_MPa=1.3 * ts, first_cracks_on_diameter_fraction=1.0,
                 model_version=records.MODEL_VERSION) for s, ts in zip((1, 2, 3), (13.0, 13.2, 12.8))]
    rows += [dict(job=f"brazilian_coal_seed{s}", BTS_MPa=1.0, first_cracks_on_diameter_fraction=0.9,
                  model_version=records.MODEL_VERSION) for s in (1, 2, 3)]
    rows += [dict(job=f"dtt_coal_seed{s}", TS_MPa=0.8, model_version=records.MODEL_VERSION) for s in (1, 2, 3)]
    out = tmp_path / "repo"
    (out / "results" / "bts_rocks").mkdir(parents=True)
    pd.DataFrame(rows).to_csv(out / "results" / "bts_rocks" / "runs.csv", index=False)
    code = bts_rocks.main(["ROCKS=granite,coal", f"CALIBRATION_DIR={calibrated}", f"OUT_DIR={out}", "FIT_ONLY=1"])
    assert code == 0
    table = pd.read_csv(out / "results" / "bts_rocks" / "table.csv", index_col=0)
    assert table.loc["granite", "BTS_over_TS"] == pytest.approx(1.3)
    assert table.loc["granite", "BTS_over_TS_sd"] == pytest.approx(0.0, abs=1e-9)
    assert table.loc["granite", "published_BTS_over_TS"] == pytest.approx(1.25)     # DTS = 0.8 BTS, igneous
    assert table.loc["coal", "BTS_over_TS"] == pytest.approx(1.25)
    assert table.loc["coal", "ts_from"] == "dtt"
    text = (out / "results" / "bts_rocks" / "report.md").read_text()
    assert "granite: BTS 16.90 MPa against TS 13.00 MPa, BTS/TS 1.30 ± 0.00; +4 % against the 1.25" in text
    assert (out / "results" / "bts_rocks" / "bts_over_ts.png").stat().st_size > 1000
    assert (out / "campaigns" / "bts_rocks.table").exists()


def test_a_rock_whose_discs_crack_diffusely_before_they_split_is_named_with_its_scatter(tmp_path):
    """The fraction of bonds broken at the split is read from each disc's curve at its BTS's strain;
    a rock whose BTS varies by more than 10 % over its seeds is named, with that fraction."""
    curve = pd.DataFrame({"axial_strain": [0.0, 0.0005, 0.001, 0.002], "cracked_fraction": [0.0, 0.01, 0.03, 0.2]})
    curve.to_csv(tmp_path / "disc_curve.csv", index=False)
    run = pd.Series({"curve_csv": "disc_curve.csv", "strain_at_peak": 0.00098})
    assert bts_rocks.cracked_at_split(run, str(tmp_path)) == pytest.approx(0.03)
    assert pd.isna(bts_rocks.cracked_at_split(pd.Series({"strain_at_peak": 0.001}), str(tmp_path)))
    table = pd.DataFrame({"BTS_MPa": [14.3, 3.7], "BTS_sd_MPa": [0.5, 1.3], "cracked_at_split": [0.03, 0.09]},
                         index=["granite", "transjurane"])
    note = " ".join(bts_rocks.scatter_note(table))
    assert "transjurane (9 % broken, BTS ± 35 %) varies over the seeds by more than 10 %" in note
    assert "against granite (3 % broken, BTS ± 3 %)" in note
    assert bts_rocks.scatter_note(table.loc[["granite"]]) == []


def test_bad_jobs_is_refused_naming_it(calibrated, capsys):
    assert bts_rocks.main(["ROCKS=granite", f"CALIBRATION_DIR={calibrated}", "JOBS=0", "FIT_ONLY=1"]) == 2
    assert "JOBS=0 is out of range" in capsys.readouterr().err


def test_plan_prices_the_discs_left_and_writes_nothing(calibrated, tmp_path, capsys):
    out = tmp_path / "out"
    assert bts_rocks.main(["ROCKS=granite,coal", f"CALIBRATION_DIR={calibrated}", f"OUT_DIR={out}", "PLAN=1"]) == 0
    said = capsys.readouterr().out
    # a disc per seed of each rock, and coal's DTTs (its calibration ran none); none run there yet
    assert re.search(r"0 of 9 tests done, 9 to run, about [\d.]+ core-hours", said) and "granite, coal" in said
    assert not out.exists()
    assert bts_rocks.main(["ROCKS=granite", f"CALIBRATION_DIR={calibrated}", "PLAN=2"]) == 2
