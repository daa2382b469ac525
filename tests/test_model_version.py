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
