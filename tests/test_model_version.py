"""One model version per analysis: records of the old model are recognised and never mixed in."""
import json

import pandas as pd
import pytest

from analysis.campaign import campaign_runner as cr
from analysis.campaign import records


def test_a_record_without_the_field_is_of_the_old_model():
    assert records.model_version({"E_GPa": 1.0}) == records.OLD_MODEL_VERSION < records.MODEL_VERSION
    assert records.model_version({"model_version": records.MODEL_VERSION}) == records.MODEL_VERSION
    assert records.model_version({"model_version": float("nan")}) == records.OLD_MODEL_VERSION   # blank CSV cell


def test_an_analysis_refuses_mixed_versions_and_names_the_stale_records(tmp_path):
    runs = pd.DataFrame([{"job": "ucs_a", "model_version": records.MODEL_VERSION},
                         {"job": "ucs_b"}, {"job": "dtt_c", "model_version": 1}])
    path = tmp_path / "runs.csv"
    runs.to_csv(path, index=False)
    with pytest.raises(records.MixedModelVersions, match=r"2 of 3 .*ucs_b \(v1\), dtt_c \(v1\)"):
        records.read_runs(str(path))
    one = runs.iloc[[1, 2]]
    one.to_csv(path, index=False)
    assert len(records.read_runs(str(path))) == 2            # one version, whichever: analysed


def test_the_campaign_runner_reruns_a_record_of_an_older_model(tmp_path):
    out = tmp_path / "r.json"
    row = {"description": "r", "OUT": str(out)}
    assert not cr.finished(row)
    out.write_text(json.dumps({"E_GPa": 1.0}))                # old model: stale, to be re-run
    assert not cr.finished(row)
    out.write_text(json.dumps({"E_GPa": 1.0, "model_version": records.MODEL_VERSION}))
    assert cr.finished(row)


def test_every_scene_record_carries_the_current_version(scene):
    assert scene("uniaxial_compression")["model_version"] == records.MODEL_VERSION
    assert scene("direct_tension")["model_version"] == records.MODEL_VERSION


def test_a_stale_record_leaves_the_campaign_before_its_job_runs_again(tmp_path, monkeypatch):
    """The runner removes an older model's record (and its curve and picture) before re-running
    the job, so that results/<campaign>/ and its runs.csv never mix model versions."""
    import pandas as pd
    folder = tmp_path / "records"
    folder.mkdir()
    current, stale = folder / "ucs_a.json", folder / "ucs_b.json"
    current.write_text(json.dumps({"E_GPa": 2.0, "model_version": records.MODEL_VERSION}))
    stale.write_text(json.dumps({"E_GPa": 1.0}))
    for extra in ("ucs_b_curve.csv", "ucs_b_failure.png"):
        (folder / extra).write_text("old")
    table = tmp_path / "t.table"
    cr.write_table(str(table), [{"description": "ucs_a", "!SCRIPT": cr.SCENES[0], "OUT": str(current), "WD": 8},
                                {"description": "ucs_b", "!SCRIPT": cr.SCENES[0], "OUT": str(stale), "WD": 8}])
    ran = []
    monkeypatch.setattr(cr, "_run_batch", lambda table_path, todo, *a, **k: ran.extend(r["description"] for r in todo))
    cr.run(str(table), collect_to=str(tmp_path / "runs.csv"), echo=lambda s: None)
    assert ran == ["ucs_b"]
    assert not stale.exists() and not (folder / "ucs_b_curve.csv").exists() and not (folder / "ucs_b_failure.png").exists()
    assert list(pd.read_csv(tmp_path / "runs.csv")["job"]) == ["ucs_a"]


def test_a_record_is_reused_only_for_the_inputs_it_ran_with():
    """One comparison serves the campaign runner (a table may carry inputs an older scene did not
    write back) and the calibration (every input must be in the record)."""
    rec = {"T_BOND": 4.0, "PHI_B": 35.0, "OUT": "results/x.json"}
    assert records.differing_inputs(rec, {"T_BOND": "4", "PHI_B": 35.0 * (1 + 1e-12)}) == []
    assert records.differing_inputs(rec, {"T_BOND": 4.1, "PHI_B": 35}) == ["T_BOND"]
    assert records.differing_inputs(rec, {"MU": 0.5}) == []
    assert records.differing_inputs(rec, {"MU": 0.5}, missing_differs=True) == ["MU"]
    assert records.differing_inputs(rec, {"OUT": "'results/x.json'"}) == []


def test_a_result_made_with_other_loading_defaults_is_not_current(monkeypatch):
    """A calibration or an envelope keeps the loading defaults it was made with: when one changes,
    the result is stale as its records are (a result that does not keep them: by version only)."""
    from analysis.model import parameters
    made = {"model_version": records.MODEL_VERSION, "loading_defaults": records.loading_defaults()}
    assert records.current(made) and records.current({"model_version": records.MODEL_VERSION})
    assert not records.current(dict(made, model_version=records.MODEL_VERSION - 1))
    changed = {t: dict(v) for t, v in parameters.TEST_DEFAULTS.items()}
    changed["ucs"]["INERTIA_SCALING"] = parameters.defaults("ucs")["INERTIA_SCALING"] + 0.5
    monkeypatch.setattr(parameters, "TEST_DEFAULTS", changed)
    assert not records.current(made)
    assert records.current({"model_version": records.MODEL_VERSION, "loading_defaults": records.loading_defaults()})


def test_a_result_is_stale_only_when_the_loading_of_a_test_it_ran_changed(monkeypatch):
    """A four-property calibration (UCS, elastic probes, DTT) stays current when the confined or the
    Brazilian test's loading changes; one with a Brazilian TS or an envelope does not; an envelope
    rests on the confined test alone."""
    from analysis.model import parameters
    kept = records.loading_defaults()
    four = {"model_version": records.MODEL_VERSION, "loading_defaults": kept,
            "simulations_by_kind": {"ucs": 9, "elastic": 3, "dtt": 6}}
    brazilian = dict(four, simulations_by_kind={"ucs": 6, "elastic": 3, "brazilian": 6})
    enveloped = dict(four, simulations_by_kind={"ucs": 6, "elastic": 3, "dtt": 6, "confined": 12})
    envelope = {"model_version": records.MODEL_VERSION, "loading_defaults": kept, "sigma3_MPa": [0.0, 10.0]}

    def change(test, **knobs):
        changed = {t: dict(v) for t, v in kept.items()}
        changed[test].update(knobs)
        monkeypatch.setattr(parameters, "TEST_DEFAULTS", changed)
    change("biaxial", INERTIA_SCALING=2.5)
    assert records.current(four) and records.current(brazilian)
    # a result keeps the stamp of the tests it ran only, and is judged on them
    trimmed = dict(four, loading_defaults=records.loading_defaults(records.loading_tests(four)))
    assert set(trimmed["loading_defaults"]) == {"ucs", "dtt"} and records.current(trimmed)
    assert not records.current(enveloped) and not records.current(envelope)
    change("brazilian", V_PLATEN=0.005)
    assert records.current(four) and not records.current(brazilian) and records.current(envelope)
    change("ucs", INERTIA_SCALING=1.0)
    assert not records.current(four) and not records.current(brazilian) and records.current(envelope)
    # a result that does not say which tests it ran: every test's loading counts
    change("biaxial", INERTIA_SCALING=2.5)
    assert not records.current({"model_version": records.MODEL_VERSION, "loading_defaults": kept})
