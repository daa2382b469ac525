"""What the corrected model (model version 2) changed at the Table 4 base, w/d 45, seeds 1-3.

Reads the new model's records (``results/model_change/runs.csv``, campaign ``model_change``) and
the old model's (``results/model_change/old_records/``: the same tests run with the code before
the change, model version 1).  Quantities the old records do not carry (the gauge modulus, the
tangent values at 50 % of the UCS, the post-peak slope) are measured on their curves with the
same functions the scenes use.  Crack counts are taken at the peak (the two models stop at
different points after it).  Writes ``table.csv`` and ``report.md`` there.
"""
from __future__ import annotations

import glob
import os
import sys

import numpy as np
import pandas as pd

from analysis.lab import lab_measurements as lm
from analysis.campaign import records
from analysis.reporting import markdown_table

FOLDER = os.path.join(records.REPO, "results", "model_change")
QUANTITIES = ["E_GPa", "E_gauge_GPa", "E50_GPa", "nu", "nu50", "UCS_MPa", "TS_MPa", "UCS_over_TS",
              "strain_at_peak_pct", "post_peak_modulus_GPa", "tensile_cracks_at_peak", "shear_cracks_at_peak",
              "ucs_steps", "ucs_wall_time_s", "keeper_share_pct"]


COMMON_DROP = 0.95   # the old model's curves end there: both models' softening is measured to that point


def secant_after_peak(strain, stress, fraction) -> float:
    """Secant slope (Pa) from the peak to the first later sample below ``fraction`` of it."""
    stress = np.asarray(stress, float)
    strain = np.asarray(strain, float)
    ipeak = int(np.argmax(stress))
    below = np.nonzero(stress[ipeak:] < fraction * stress[ipeak])[0]
    if len(below) == 0:
        return float("nan")
    k = ipeak + int(below[0])
    return float((stress[k] - stress[ipeak]) / (strain[k] - strain[ipeak]))


def ucs_row(rec: dict, curve: pd.DataFrame) -> dict:
    """What the table needs from one UCS record and its curve (measured on the curve if absent)."""
    s = {k: curve[k].to_numpy() for k in curve.columns}
    el = lm.elastic_constants(s["axial_strain"], s["stress_Pa"], s["local_strain_yy"], s["local_strain_xx"],
                              s["cracked_fraction"], n_bonds=rec["n_bonds"]) if "E_gauge_GPa" not in rec else None
    tan = lm.tangent_constants(s["axial_strain"], s["stress_Pa"], s["local_strain_yy"], s["local_strain_xx"])
    ipeak = int(np.argmax(s["stress_Pa"]))
    return {"E_GPa": rec["E_GPa"],
            "E_gauge_GPa": rec["E_gauge_GPa"] if el is None else el["E_gauge"] / 1e9,
            "E50_GPa": rec.get("E50_GPa") or tan["E50"] / 1e9,
            "nu": rec["nu"], "nu50": rec.get("nu50") or tan["nu50"],
            "UCS_MPa": rec["UCS_MPa"], "strain_at_peak_pct": 100 * rec["strain_at_peak"],
            "post_peak_modulus_GPa": secant_after_peak(s["axial_strain"], s["stress_Pa"], COMMON_DROP) / 1e9,
            "tensile_cracks_at_peak": int(s["tensile_cracks"][ipeak]), "shear_cracks_at_peak": int(s["shear_cracks"][ipeak]),
            "ucs_steps": rec["steps"], "ucs_wall_time_s": rec["wall_time_s"],
            "keeper_share_pct": 100 * rec["bond_keeper_time_s"] / rec["wall_time_s"]
            if rec.get("bond_keeper_time_s") is not None else np.nan}


def per_seed(recs: dict) -> pd.DataFrame:
    """One row per seed from {(test, seed): (record, curve)}."""
    rows = []
    for seed in sorted({seed for _, seed in recs}):
        rec, curve = recs[("ucs", seed)]
        row = dict(seed=seed, **ucs_row(rec, curve))
        row["TS_MPa"] = recs[("dtt", seed)][0]["TS_MPa"]
        row["UCS_over_TS"] = row["UCS_MPa"] / row["TS_MPa"]
        row["main_crack_height"] = recs[("dtt", seed)][0].get("main_crack_height", np.nan)
        rows.append(row)
    return pd.DataFrame(rows).set_index("seed")


def load(paths) -> dict:
    out = {}
    for path in paths:
        rec = records.read(path)
        curve = pd.read_csv(records.curve_path(path))
        out[("ucs" if rec["test"] == "uniaxial_compression" else "dtt", int(rec["SEED"]))] = (rec, curve)
    records.require_one_version([r for r, _ in out.values()], names=[os.path.basename(p) for p in paths])
    return out


def comparison(old: pd.DataFrame, new: pd.DataFrame) -> pd.DataFrame:
    table = pd.DataFrame({"old_mean": old[QUANTITIES].mean(), "old_sd": old[QUANTITIES].std(ddof=1),
                          "new_mean": new[QUANTITIES].mean(), "new_sd": new[QUANTITIES].std(ddof=1)})
    table["change_pct"] = 100 * (table["new_mean"] / table["old_mean"] - 1)
    table.index.name = "quantity"
    return table


def report(table: pd.DataFrame, old: pd.DataFrame, new: pd.DataFrame) -> str:
    t = table
    step_new = t.loc["ucs_wall_time_s", "new_mean"] / t.loc["ucs_steps", "new_mean"] * 1e3
    step_old = t.loc["ucs_wall_time_s", "old_mean"] / t.loc["ucs_steps", "old_mean"] * 1e3
    lines = ["# The corrected model against the old one (Table 4 base, w/d 45, seeds 1-3)", "",
             "Made by `make model-change` from `results/model_change/runs.csv` (model version "
             f"{records.MODEL_VERSION}) and `results/model_change/old_records/` (model version "
             f"{records.OLD_MODEL_VERSION}, the same tests run before the change). Mean and sample sd over "
             "the three seeds; crack counts at the peak.", "",
             markdown_table(t, digits=4), "",
             "## What changed", "",
             f"- E from the platens rose {t.loc['E_GPa', 'change_pct']:+.1f} %: the old platens were about as "
             "soft as a bond and added their compliance; the rigid ones do not. The central gauge and the "
             f"platens now agree within {100 * abs(new['E_GPa'] / new['E_gauge_GPa'] - 1).max():.1f} % on "
             f"every seed (old model: {100 * abs(old['E_GPa'] / old['E_gauge_GPa'] - 1).max():.1f} %).",
             f"- ν {t.loc['nu', 'old_mean']:.3f} → {t.loc['nu', 'new_mean']:.3f}; the tangent values at half "
             f"the UCS are well below the initial E ({t.loc['E50_GPa', 'new_mean']:.1f} against "
             f"{t.loc['E_GPa', 'new_mean']:.1f} GPa) and far above its ν ({t.loc['nu50', 'new_mean']:.2f}): "
             "by then cracking opens the specimen sideways.",
             f"- UCS {t.loc['UCS_MPa', 'change_pct']:+.1f} %, TS {t.loc['TS_MPa', 'change_pct']:+.1f} %, "
             f"UCS/TS {t.loc['UCS_over_TS', 'old_mean']:.1f} → {t.loc['UCS_over_TS', 'new_mean']:.1f}. Broken "
             "interfaces that push back, slide with μ and resist rolling matter after the peak more than "
             f"before it: the secant from the peak to {100 * COMMON_DROP:.0f} % of it is "
             f"{t.loc['post_peak_modulus_GPa', 'new_mean']:.1f} GPa (old {t.loc['post_peak_modulus_GPa', 'old_mean']:.1f} GPa).",
             f"- The UCS test costs {t.loc['ucs_steps', 'new_mean']:.0f} steps instead of "
             f"{t.loc['ucs_steps', 'old_mean']:.0f}: the stop rule now follows the softening to 80 % of the peak, 10 % of the peak strain past it "
             "(results/stop_rule/) and the time step is capped at the intact specimen's, whose bending "
             "stiffness YADE's stepper leaves out.",
             f"- Cost per step: {step_new:.2f} ms (old {step_old:.2f} ms); the broken-interface keeper takes "
             f"{t.loc['keeper_share_pct', 'new_mean']:.1f} % of the wall time (a Python pass every "
             "10 steps over the intact bonds and the broken interfaces).", "",
             "Failure pictures (new model): " + ", ".join(
                 f"[seed {s}](records/ucs_wd45_seed{s}_failure.png)" for s in new.index) + "."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    new_runs = records.read_runs(os.path.join(FOLDER, "runs.csv"))
    if records.require_one_version(new_runs) != records.MODEL_VERSION:
        print("error: results/model_change/runs.csv is not of the current model version; run make model-change",
              file=sys.stderr)
        return 2
    new = per_seed(load(sorted(glob.glob(os.path.join(FOLDER, "records", "*_wd45_seed?.json")))))
    old = per_seed(load(sorted(glob.glob(os.path.join(FOLDER, "old_records", "*_wd45_seed?.json")))))
    table = comparison(old, new)
    text = report(table, old, new)
    table.to_csv(os.path.join(FOLDER, "table.csv"), float_format="%.5g")
    records.write_text(os.path.join(FOLDER, "report.md"), text)
    print(markdown_table(table, digits=4))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
