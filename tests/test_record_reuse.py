"""A job another campaign has already run is copied, not run again (analysis.campaign.record_reuse)."""
import csv
import json
import os

from analysis.campaign import campaign_runner as cr
from analysis.campaign import record_reuse, records
from analysis.model import parameters

UCS, DTT = cr.SCENES[0], cr.SCENES[1]


def ucs_record(**change) -> dict:
    return {**parameters.defaults("ucs"), "test": "uniaxial_compression", "model_version": records.MODEL_VERSION,
            "UCS_MPa": 68.0, **change}


def write_run(folder, name, rec, picture=True) -> str:
    """A finished run's files as a scene leaves them: curve, picture, record."""
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, name + ".json")
    with open(records.curve_path(path), "w") as f:
        f.write("strain,stress_MPa\n0,0\n0.004,68\n")
    rec = dict(rec, curve_csv=os.path.basename(records.curve_path(path)))
    if picture:
        with open(path[:-len(".json")] + "_failure.png", "wb") as f:
            f.write(b"\x89PNG picture")
        rec["picture_png"] = name + "_failure.png"
    with open(path, "w") as f:
        json.dump(rec, f)
    return path


def row_for(out, **inputs) -> dict:
    return {"description": os.path.basename(out)[:-len(".json")], "!SCRIPT": UCS, "OUT": f"'{out}'", **inputs}


def test_a_run_serves_a_job_of_the_same_scene_inputs_and_model_version_only():
    rec = ucs_record(PICTURE=1)
    assert record_reuse.serves(rec, row_for("/x/a.json"))
    assert record_reuse.serves(rec, row_for("/x/a.json", PICTURE="0"))      # the picture is drawn after the test
    assert record_reuse.serves(rec, row_for("/x/a.json", WD=str(rec["WD"]), SEED="1"))
    assert not record_reuse.serves(rec, row_for("/x/a.json", SEED="2"))
    assert not record_reuse.serves(rec, row_for("/x/a.json", T_BOND=str(rec["T_BOND"] * (1 + 1e-6))))
    assert not record_reuse.serves(dict(rec, PICTURE=0), row_for("/x/a.json"))   # asks for a picture it lacks
    assert not record_reuse.serves(dict(rec, model_version=records.MODEL_VERSION - 1), row_for("/x/a.json"))
    assert not record_reuse.serves(dict(rec, test="direct_tension"), row_for("/x/a.json"))
    assert not record_reuse.serves({k: v for k, v in rec.items() if k != "KEEPER_STEPS"}, row_for("/x/a.json"))
    carving = dict(row_for("/x/a.json"), **{"!SCRIPT": cr.SCENES[4]})
    assert not record_reuse.serves(dict(rec, test="carving_statistics"), carving)
    # a record with a picture is not stale for a job that asks for none, and not the other way round
    assert records.stale_inputs(rec, {"PICTURE": "0"}) == []
    assert records.stale_inputs(dict(rec, PICTURE=0), {"PICTURE": "1"}) == ["PICTURE"]


def test_a_job_waits_for_a_running_twin_and_not_for_another_run():
    pending = [row_for("/b/same.json", PICTURE="0"), row_for("/b/other.json", SEED="2"),
               row_for("/b/wants_picture.json", PICTURE="1")]
    running = [row_for("/a/running.json", PICTURE="0")]
    assert cr.waiting_for_a_running_twin([pending], running) == [[pending[1], pending[2]]]
    assert cr.waiting_for_a_running_twin([pending], [row_for("/a/running.json")]) == [[pending[1]]]


def test_a_campaign_copies_the_runs_others_made_with_their_files_and_origin(tmp_path, monkeypatch):
    results = tmp_path / "results"
    monkeypatch.setattr(record_reuse, "RESULTS", str(results))
    donor = write_run(str(results / "cost_accuracy" / "records"), "ucs_s1", ucs_record(PICTURE=1))
    old = write_run(str(results / "old" / "records"), "ucs_s2", ucs_record(PICTURE=1, SEED=2,
                                                                           model_version=records.MODEL_VERSION - 1))
    folder = results / "study" / "records"
    rows = [row_for(str(folder / "ucs_base.json"), PICTURE="0"), row_for(str(folder / "ucs_seed2.json"), SEED="2")]
    table = str(tmp_path / "study.table")
    cr.write_table(table, [{k: v for k, v in r.items()} for r in rows])
    said = []
    campaign = cr._prepare(table, str(tmp_path / "runs.csv"), said.append)
    assert [r["description"] for r in campaign["todo"]] == ["ucs_seed2"]      # the old model's run is no donor
    assert campaign["skipped"] == 1
    copy = records.read(str(folder / "ucs_base.json"))
    assert copy["copied_from"] == donor and copy["UCS_MPa"] == 68.0
    assert open(folder / copy["curve_csv"]).read() == open(records.curve_path(donor)).read()
    assert (folder / "ucs_base_failure.png").read_bytes() == b"\x89PNG picture"
    assert not list(folder.glob("*.tmp")) and os.path.exists(old)
    assert any("ucs_base: the same run as" in s and "copied, not run again" in s for s in said)
    assert "1 copied from the same runs of other campaigns" in said[-1]
    assert cr.finished(campaign["rows"][0])
    assert [r["job"] for r in csv.DictReader(open(tmp_path / "runs.csv"))] == ["ucs_base"]
    # a copy of a copy names the first run
    third = row_for(str(results / "third" / "records" / "ucs.json"), PICTURE="0")
    found = record_reuse.donor_for(third, cr.record_file(third), [(str(folder / "ucs_base.json"), copy)])
    assert record_reuse.copy(*found, cr.record_file(third))["copied_from"] == donor
    # the campaign's estimate counts the copy as costing nothing
    os.remove(folder / "ucs_base.json")
    e = cr.estimate(table)
    assert (e["done"], e["to_run"], e["to_copy"]) == (0, 1, 1)


def test_a_pool_copies_a_run_its_other_campaign_makes_and_a_rerun_is_identical(tmp_path, monkeypatch):
    """Two campaigns on two cores share a tiny DTT: one runs it, the other waits for its record and
    copies it (while its other job runs on the second core); run again on its own, the same job
    gives the same record to the last digit: what the copy relies on."""
    monkeypatch.setenv("FJM_CACHE_DIR", str(tmp_path / "cache"))

    def dtt(campaign, name, **inputs):
        return {"description": name, "!SCRIPT": DTT, "OUT": str(tmp_path / campaign / "records" / f"{name}.json"),
                "WD": 6, **inputs}
    tables = [str(tmp_path / "a.table"), str(tmp_path / "b.table")]
    cr.write_table(tables[0], [dtt("a", "dtt_t4", T_BOND=4, PICTURE=1)])
    cr.write_table(tables[1], [dtt("b", "dtt_base", T_BOND=4, PICTURE=0), dtt("b", "dtt_t8", T_BOND=8, PICTURE=0)])
    lines = []
    summaries = cr.run_pool(tables, 2, echo=lines.append, collect_to=[str(tmp_path / "a.csv"), str(tmp_path / "b.csv")])
    assert [s["ran"] for s in summaries] == [1, 1] and summaries[1]["skipped"] == 1
    assert not any(s["failed"] for s in summaries)
    first = records.read(str(tmp_path / "a" / "records" / "dtt_t4.json"))
    copy = records.read(str(tmp_path / "b" / "records" / "dtt_base.json"))
    assert copy["copied_from"] == str(tmp_path / "a" / "records" / "dtt_t4.json")
    assert copy["TS_MPa"] == first["TS_MPa"] and copy["steps"] == first["steps"]
    assert not any(line.startswith("start: b dtt_base") for line in lines)
    ts = {r["job"]: float(r["TS_MPa"]) for r in csv.DictReader(open(tmp_path / "b.csv"))}
    assert ts["dtt_t8"] > 1.5 * ts["dtt_base"]
    # the same job run again, with no donor to copy: the same simulation, step for step
    monkeypatch.setattr(record_reuse, "candidates", lambda folders: [])
    cr.write_table(str(tmp_path / "c.table"), [dtt("c", "dtt_again", T_BOND=4, PICTURE=0)])
    assert cr.run(str(tmp_path / "c.table"), 1, collect_to=str(tmp_path / "c.csv"), echo=lines.append)["ran"] == 1
    again = records.read(str(tmp_path / "c" / "records" / "dtt_again.json"))
    assert "copied_from" not in again
    # everything but the provenance of the run (how long, whether the packing was cached) and the
    # picture asked for; the curve too, sample for sample
    differ = {k for k in set(first) | set(again) if first.get(k) != again.get(k)}
    # timings may happen to agree (the bond keeper's seconds, rounded, on a quiet machine)
    provenance = {"bond_keeper_time_s", "specimen_from_cache", "wall_time_s"}
    assert differ - provenance == {"PICTURE", "curve_csv", "picture_png"}, differ
    assert open(tmp_path / "c" / "records" / again["curve_csv"]).read() == \
        open(tmp_path / "a" / "records" / first["curve_csv"]).read()
    assert again["TS_MPa"] == first["TS_MPa"] and again["steps"] == first["steps"]


def test_the_single_base_test_make_ucs_leaves_serves_the_same_campaign_job(tmp_path, monkeypatch):
    results = tmp_path / "results"
    monkeypatch.setattr(record_reuse, "RESULTS", str(results))
    single = write_run(str(results / "ucs"), "ucs_wd45_seed1", ucs_record(PICTURE=1))       # `make ucs`
    sweep = row_for(str(results / "wd_sweep" / "records" / "ucs_wd45_seed1.json"), WD="45", SEED="1", PICTURE="1")
    found = record_reuse.donor_for(sweep, cr.record_file(sweep), record_reuse.candidates([]))
    assert found is not None and found[0] == single
    other_seed = dict(sweep, SEED="2")
    assert record_reuse.donor_for(other_seed, cr.record_file(other_seed), record_reuse.candidates([])) is None


def test_a_calibration_s_verification_run_serves_a_job_while_its_files_are_at_hand(tmp_path, monkeypatch):
    """An envelope calibration's last confined tests are three of the levels of the rock's envelope:
    the runner copies them from results/calibration/verification/.  Their curves and pictures are not
    committed, so on a clone (the record alone) the job runs."""
    results = tmp_path / "results"
    monkeypatch.setattr(record_reuse, "RESULTS", str(results))
    verification = results / "calibration" / "verification" / "granite" / "envelope" / "iter1"
    donor = write_run(str(verification), "ucs_seed1", ucs_record(PICTURE=1))
    row = row_for(str(results / "envelope" / "granite" / "records" / "a.json"), PICTURE="1")
    found = record_reuse.donor_for(row, cr.record_file(row), record_reuse.candidates([]))
    assert found is not None and found[0] == donor
    os.remove(records.curve_path(donor))              # a clone: the record without its curve
    assert record_reuse.donor_for(row, cr.record_file(row), record_reuse.candidates([])) is None
