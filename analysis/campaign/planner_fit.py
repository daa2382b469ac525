"""The planner's confined-test cost, refitted on the finished runs (``make planner-fit``; runs nothing).

The campaign runner weighs a confined test as its UCS test's cost times

    (1 + a σ3/UCS_est) · (w/d / 20)^e      (e only at σ3 > 0)

(campaign_runner.CONFINED_COST_PER_SIGMA3 = a, CONFINED_WD_EXPONENT = e).  A campaign's own
finished jobs then set the seconds per unit of weight, so a and e decide how its jobs rank against
each other and how long a high confinement or a finer specimen is expected to take beside a
stop (FINISH_BY).  This fits ln(wall time) = ln r + ln(weight at σ3 = 0) + ln(1 + a x) + e ln(w/d / 20)
[x > 0] by least squares over every finished confined record of the current model (x = σ3/UCS_est),
and prints a and e with their standard errors beside the values in use.  The maths
(``fit_confined_cost``) does no I/O.
"""
from __future__ import annotations

import glob
import math
import os
import sys

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from analysis.campaign import campaign_runner as cr
from analysis.campaign import records
from analysis.model import parameters

CONFINED_SCENE = "yade_scripts/confined_compression.py"


def fit_confined_cost(samples: pd.DataFrame) -> dict:
    """a and e (with standard errors from the Jacobian) and the rms of the ln residuals, from
    ``samples`` with columns ``x`` (σ3/UCS_est), ``wd``, ``base`` (the job's weight at σ3 = 0) and
    ``wall_s``."""
    x = samples["x"].to_numpy(float)
    lwd = np.where(x > 0, np.log(samples["wd"].to_numpy(float) / cr.CONFINED_REFERENCE_WD), 0.0)
    y = np.log(samples["wall_s"].to_numpy(float)) - np.log(samples["base"].to_numpy(float))

    def residual(p):
        return y - (p[0] + np.log1p(p[1] * x) + p[2] * lwd)
    fit = least_squares(residual, [float(np.mean(y)), cr.CONFINED_COST_PER_SIGMA3, cr.CONFINED_WD_EXPONENT],
                        bounds=([-np.inf, 0.0, -3.0], [np.inf, 1e3, 3.0]))
    n, k = len(y), 3
    s2 = float(fit.fun @ fit.fun) / max(n - k, 1)
    j = fit.jac
    cov = s2 * np.linalg.pinv(j.T @ j)
    se = np.sqrt(np.diag(cov))
    if not (lwd != 0).any():          # no confined run off the reference w/d: e is not measured
        se[2] = math.nan
    return {"a": float(fit.x[1]), "a_se": float(se[1]), "e": float(fit.x[2]), "e_se": float(se[2]),
            "rms_ln": float(np.sqrt(np.mean(fit.fun ** 2))), "n": n,
            "wd_values": sorted({float(w) for w in samples["wd"]})}


def samples_of(rows: list[dict]) -> pd.DataFrame:
    """The finished confined jobs of table rows: x, w/d, weight at σ3 = 0 and wall time."""
    own = parameters.defaults("biaxial")
    out = []
    for row in rows:
        if row.get("!SCRIPT") != CONFINED_SCENE or not cr.finished(row):
            continue
        rec = records.read(cr.record_file(row))
        if not rec.get("wall_time_s") or int(rec.get("threads", 1) or 1) != 1:
            continue
        c = float(row.get("C_BOND") or own["C_BOND"])
        t = float(row.get("T_BOND") or own["T_BOND"])
        sigma3 = float(row.get("SIGMA3") or 0.0)
        out.append({"job": row["description"], "x": sigma3 / (cr.UCS_OVER_BOND_STRENGTH * min(c, 10.0 * t)),
                    "wd": float(row["WD"]), "base": cr.cost_weight(dict(row, SIGMA3="0")),
                    "wall_s": float(rec["wall_time_s"])})
    # a record copied from one campaign into another (record_reuse) is one run
    return pd.DataFrame(out).drop_duplicates(["x", "wd", "base", "wall_s"]) if out else pd.DataFrame(out)


def main(argv=None) -> int:
    rows = [r for path in sorted(glob.glob(os.path.join(records.REPO, "campaigns", "*.table")))
            for r in cr.read_table(path)]
    samples = samples_of(rows)
    if len(samples) < 4:
        print("planner-fit: fewer than 4 finished confined runs of the current model; nothing to fit")
        return 0
    f = fit_confined_cost(samples)
    print(f"planner-fit: {f['n']} confined runs of model version {records.MODEL_VERSION} "
          f"(w/d {', '.join(f'{w:g}' for w in f['wd_values'])}), rms of ln(wall time) {f['rms_ln']:.2f}")
    print(f"  CONFINED_COST_PER_SIGMA3 a = {f['a']:.1f} ± {f['a_se']:.1f} (in use: {cr.CONFINED_COST_PER_SIGMA3:g})")
    print(f"  CONFINED_WD_EXPONENT     e = {f['e']:.2f} ± {f['e_se']:.2f} (in use: {cr.CONFINED_WD_EXPONENT:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
