"""The stop rule the scenes use is the one the stop-rule study chose, and it finds the peak."""
import json
import os

import numpy as np
import pandas as pd
import pytest

from analysis.lab import loading
from analysis.model import parameters
from analysis.studies import stop_rule
from conftest import REPO

FOLDER = os.path.join(REPO, "results", "stop_rule")


def test_a_replayed_rule_sees_the_peak_a_dip_hides_from_the_old_rule():
    strain = np.linspace(0, 0.008, 401)
    stress = 1e10 * strain - 1.1e12 * strain ** 2
    stress = np.where((strain > 0.003) & (strain < 0.0032), 0.85 * stress, stress)
    stress = np.where(strain > 0.0045, stress.max() - 2e10 * (strain - 0.0045), stress)
    curve = pd.DataFrame({"stress_Pa": stress, "axial_strain": strain, "cracked_fraction": strain > 0.001,
                          "step": np.arange(len(strain)) * 10})
    seen_old, _ = stop_rule.replay(curve, 0.95, 0.0)
    seen_new, steps = stop_rule.replay(curve, 0.7, 0.2)
    assert seen_old < 0.9 * stress.max() and seen_new == stress.max() and steps < curve["step"].iloc[-1]


def committed(name):
    path = os.path.join(FOLDER, name)
    if not os.path.exists(path):
        pytest.skip("stop-rule study not committed")
    return path


def test_the_scenes_use_the_chosen_rule():
    chosen = json.load(open(committed("chosen.json")))
    assert parameters.defaults("ucs")["STOP_FRACTION"] == chosen["ucs"]["fraction"]
    assert loading.PEAK_CONFIRM_STRAIN == chosen["ucs"]["confirm"]
    assert parameters.defaults("dtt")["STOP_FRACTION"] == chosen["dtt"]["fraction"]
    assert chosen["dtt"]["right_on_every_curve"]


def test_ten_wd10_seeds_give_the_peak_of_the_run_followed_to_half_of_it():
    pairs = pd.read_csv(committed("pairs.csv"), index_col="job")
    ucs = pairs[pairs.index.str.startswith("ucs_wd10")]
    assert len(ucs) == 10 and ucs["diff_pct"].abs().max() <= 0.5
    assert (pairs["steps_default"] <= pairs["steps_half"]).all()            # and never later,
    assert ucs["steps_default"].sum() < 0.95 * ucs["steps_half"].sum()      # sooner for the UCS tests


def test_the_chosen_rule_keeps_one_grid_step_of_margin():
    """On a grid where (0.9, 0.1) is the cheapest right rule but (0.95, 0.1) and (0.9, 0) are
    wrong, the choice is the cheapest rule whose less strict neighbours are right."""
    rows = []
    for f in stop_rule.FRACTIONS:
        for c in stop_rule.CONFIRMS:
            wrong = int(f >= 0.95 and c <= 0.2 or (f == 0.9 and c == 0.0))
            rows.append({"test": "ucs", "fraction": f, "confirm": c, "wrong": wrong,
                         "mean_steps_largest_wd": 1000 * (1 - f) + 1000 * c})
    table = pd.DataFrame(rows).set_index(["test", "fraction", "confirm"])
    chosen = stop_rule.choose(table, "ucs")
    assert (chosen["fraction"], chosen["confirm"]) == (0.8, 0.1)
    assert stop_rule.less_strict(0.8, 0.1) == [(0.9, 0.1), (0.8, 0.0)]


def _plateau_stop(curve: pd.DataFrame):
    """The sample at which loading.plateau_confirmed would have stopped this curve (on q for a
    confined test), else None."""
    track = {}
    q = curve["deviator_Pa"] if "deviator_Pa" in curve else curve["stress_Pa"]
    for i, (stress, strain, cracked) in enumerate(zip(q, curve["axial_strain"],
                                                      curve["cracked_fraction"])):
        if loading.plateau_confirmed(track, stress, strain, cracked > 0):
            return i
    return None


def test_the_plateau_stop_of_the_ucs_scene_changes_no_committed_ucs_test():
    """The UCS scene (and the confined one at σ3 = 0) gained the plateau stop after their
    model-version-2 campaigns had started: on every committed curve of that version (not followed
    down with POST_PEAK) it would not have stopped the test before the recorded stop, so those
    records are what the scenes make now."""
    from analysis.campaign import records
    seen = 0
    for folder in ("regression", "sensitivity", "cost_accuracy", "wd_sweep", "stop_rule", "envelope_sweep",
                   "biaxial_cost"):
        path = os.path.join(REPO, "results", folder, "records")
        for name in sorted(os.listdir(path)) if os.path.isdir(path) else []:
            if not name.endswith("_curve.csv"):
                continue
            record = records.read(os.path.join(path, name.replace("_curve.csv", ".json")))
            unconfined = record.get("test") == "uniaxial_compression" or (
                record.get("test") == "confined_compression" and float(record.get("SIGMA3") or 0) == 0)
            if (not unconfined or records.model_version(record) != records.MODEL_VERSION
                    or float(record.get("POST_PEAK") or 0) > 0 or int(record.get("ELASTIC_ONLY") or 0)):
                continue
            curve = pd.read_csv(os.path.join(path, name))
            stop = _plateau_stop(curve)
            assert stop is None or stop == len(curve) - 1, name
            seen += 1
    if not seen:
        pytest.skip("no model-version-2 UCS curve committed")
    # a ductile curve: 92 % of the peak held while the strain doubles stops there, not at MAX_STRAIN
    strain = np.linspace(0, 0.004, 401)
    stress = np.where(strain < 0.0009, 38e6 * strain / 0.0009, 35e6)
    curve = pd.DataFrame({"stress_Pa": stress, "axial_strain": strain, "cracked_fraction": strain > 0.0005})
    assert strain[_plateau_stop(curve)] == pytest.approx(0.0018, abs=2e-5)
