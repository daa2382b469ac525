"""Accuracy against time: what each loading setting costs and how far it moves E, ν, UCS and TS.

Reads ``results/cost_accuracy/runs.csv`` (the campaign's records, one row per run; job names
``<test>_<setting>_s<seed>``, see ``analysis.campaign.campaign_tables.cost_accuracy``).  Every setting runs
on the same seeds, so each setting's mean is compared with the mean of the same seeds under the
``reference`` setting (the slowest, most careful loading of that test), and the per-seed paired
differences tell how sure that comparison is.  Writes, under ``results/cost_accuracy/``:

* ``table.csv``    one row per (test, setting): the knobs, seeds, mean steps, wall time and cost per
                   step, the mean of each property, the deviation of that mean from the reference's
                   (%), the standard deviation of the paired per-seed deviations, the worst |deviation|
                   of the test's properties, the largest kinetic energy over platen work before the
                   peak, and whether the setting is on the Pareto front of (steps, worst deviation) among the stable ones;
* ``keeper.csv``   the bond keeper's period probe (w/d 20): UCS against the 5-step period, stability;
* ``error_vs_time.png``  worst deviation against steps, one panel per test, front marked;
* ``chosen.json``  for each test, the cheapest setting (in steps, which are deterministic) whose
                   3-seed mean stays within TOLERANCE_PCT of the reference's on every property of the
                   test (UCS test: E, ν, UCS; DTT: TS), and for UCS that the rate trend of every seed
                   (``rate_trend``, finer than a 3-seed mean) puts within it too;
* ``report.md``    the tables and the choice, in words.

The maths (``settings_table``, ``keeper_table``, ``choose``, ``pareto_front``) does no I/O.
"""
from __future__ import annotations

import json
import os
import re
import sys

import numpy as np
import pandas as pd

from analysis.campaign import campaign_runner, records
from analysis.lab import loading
from analysis.reporting import markdown_table

TOLERANCE_PCT = 1.0
# a confined test's loading must give both its largest σ1 and its first peak (the intact specimen's
# failure) within the tolerance: which one an envelope uses is decided on this campaign's curves
PROPERTIES = {"ucs": ("E_GPa", "nu", "UCS_MPa"), "dtt": ("TS_MPa",),
              "biaxial": ("E_GPa", "nu", "sigma1_peak_MPa", "sigma1_first_peak_MPa"), "brazilian": ("BTS_MPa",)}
KNOBS = ("DENSITY_SCALING", "V_PLATEN", "INERTIA_SCALING", "KEEPER_STEPS", "DT_SAFETY", "DAMPING", "WD")
REFERENCE = "reference"
JOB = re.compile(r"^(?P<test>ucs|dtt|biaxial|brazilian|sides|resolution)_(?P<setting>.+)_s(?P<seed>\d+)$")
# the confined campaign's comparison of its two side boundaries, and its default at another w/d
# (not loading settings)
SIDES = "sides"
RESOLUTION = "resolution"
KEEPER = re.compile(r"^wd(?P<wd>\d+)keeper(?P<period>\d+)$")
# a run whose kinetic energy ever exceeded this fraction of the platen work before the peak was
# not quasi-static (the base's runs stay below 0.01)
KE_LIMIT = 0.1


def split_jobs(runs: pd.DataFrame) -> pd.DataFrame:
    """runs with columns test, setting, seed parsed from the job names; unparsable names refused."""
    parsed = runs["job"].str.extract(JOB)
    bad = runs.loc[parsed["test"].isna(), "job"].tolist()
    if bad:
        raise ValueError(f"job names not of the form <ucs|dtt>_<setting>_s<seed>: {bad[:5]}")
    out = runs.copy()
    out["test"], out["setting"], out["seed"] = parsed["test"], parsed["setting"], parsed["seed"].astype(int)
    return out


def _ke(group: pd.DataFrame) -> float:
    col = "max_ke_over_work_prepeak"
    return float(group[col].max()) if col in group and group[col].notna().any() else np.nan


def settings_table(runs: pd.DataFrame, reference: str = REFERENCE) -> pd.DataFrame:
    """One row per (test, setting) of the w/d-45 study, indexed 'ucs:<setting>' / 'dtt:<setting>'.

    A setting's deviations use only the seeds the reference has too (a paired comparison)."""
    runs = split_jobs(runs)
    runs = runs[~runs["setting"].str.match(KEEPER) & ~runs["test"].isin((SIDES, RESOLUTION))]
    rows = []
    for test, of_test in runs.groupby("test", sort=False):
        ref = of_test[of_test["setting"] == reference].set_index("seed")
        if ref.empty:
            raise ValueError(f"no '{reference}' {test} runs in the campaign")
        for setting, group in of_test.groupby("setting", sort=False):
            group = group.set_index("seed")
            seeds = sorted(set(group.index) & set(ref.index))
            row = {"test": test, "setting": setting, "seeds": len(seeds),
                   **{k: float(group[k].iloc[0]) for k in KNOBS + ("SIGMA3",) if k in group}}
            row["steps"] = float(group.loc[seeds, "steps"].mean()) if seeds else np.nan
            row["wall_time_s"] = float(group.loc[seeds, "wall_time_s"].mean()) if seeds else np.nan
            row["ms_per_step"] = 1e3 * row["wall_time_s"] / row["steps"] if seeds else np.nan
            row["max_ke_over_work"] = _ke(group)
            worst = 0.0
            for prop in PROPERTIES[test]:
                mean, ref_mean = group.loc[seeds, prop].mean(), ref.loc[seeds, prop].mean()
                paired = 100.0 * (group.loc[seeds, prop] - ref.loc[seeds, prop]) / ref.loc[seeds, prop].abs()
                row[prop] = float(mean)
                row[f"dev_{prop}_pct"] = float(100.0 * (mean - ref_mean) / abs(ref_mean)) if seeds else np.nan
                row[f"sd_paired_{prop}_pct"] = float(paired.std(ddof=1)) if len(seeds) > 1 else np.nan
                worst = max(worst, abs(row[f"dev_{prop}_pct"]))
            row["worst_dev_pct"] = worst if seeds else np.nan
            rows.append(row)
    table = pd.DataFrame(rows)
    table.index = table["test"] + ":" + table["setting"]
    table["pareto"] = False
    for test, sub in table.groupby("test"):
        ok = sub["steps"].notna() & ~(sub["max_ke_over_work"] > KE_LIMIT)   # unstable runs are no option
        table.loc[sub.index[ok], "pareto"] = pareto_front(sub.loc[ok, "steps"].to_numpy(),
                                                          sub.loc[ok, "worst_dev_pct"].to_numpy())
    return table.sort_values(["test", "steps"], ascending=[False, True])


def keeper_table(runs: pd.DataFrame) -> pd.DataFrame:
    """The keeper-period probes: per (w/d, period), mean UCS and its paired deviation from the
    shortest period's at the same w/d (with the standard error of that mean), the largest kinetic
    energy over work, and the keeper's share of the wall time."""
    runs = split_jobs(runs)
    probe = runs["setting"].str.extract(KEEPER)
    keep = probe["period"].notna()
    runs = runs[keep].assign(period=probe.loc[keep, "period"].astype(int), probe_wd=probe.loc[keep, "wd"].astype(int))
    if runs.empty:
        return pd.DataFrame()
    rows = []
    for wd, at_wd in runs.groupby("probe_wd"):
        shortest = at_wd[at_wd["period"] == at_wd["period"].min()].set_index("seed")
        for period, group in at_wd.groupby("period"):
            group = group.set_index("seed")
            seeds = sorted(set(group.index) & set(shortest.index))
            paired = 100.0 * (group.loc[seeds, "UCS_MPa"] - shortest.loc[seeds, "UCS_MPa"]) / shortest.loc[seeds, "UCS_MPa"]
            ke = group["max_ke_over_work_prepeak"]
            rows.append({"WD": int(wd), "KEEPER_STEPS": int(period), "seeds": len(group),
                         "UCS_MPa": float(group["UCS_MPa"].mean()), "dev_UCS_pct": float(paired.mean()),
                         "se_dev_UCS_pct": float(paired.std(ddof=1) / np.sqrt(len(seeds))) if len(seeds) > 1 else np.nan,
                         "max_abs_paired_dev_pct": float(paired.abs().max()),
                         "max_ke_over_work": float(ke.max()), "unstable_runs": int((ke > KE_LIMIT).sum()),
                         "steps": float(group["steps"].mean()),
                         "keeper_share_pct": float(100.0 * (group["bond_keeper_time_s"] / group["wall_time_s"]).mean())})
    return pd.DataFrame(rows).set_index(["WD", "KEEPER_STEPS"])


def sides_table(runs: pd.DataFrame) -> pd.DataFrame:
    """The confined campaign's boundary comparison: per boundary ('pressure', 'walls'), mean σ1 at
    the peak, E, ν, and the walls' paired deviation from the pressure (%)."""
    runs = split_jobs(runs)
    runs = runs[runs["test"] == SIDES]
    if runs.empty:
        return pd.DataFrame()
    by = {name: g.set_index("seed") for name, g in runs.groupby("setting")}
    rows = []
    for name, g in by.items():
        row = {"boundary": name, "seeds": len(g), "SIGMA3": float(g["SIGMA3"].iloc[0])}
        for prop in PROPERTIES["biaxial"]:
            row[prop] = float(g[prop].mean())
            if "pressure" in by and name != "pressure":
                seeds = sorted(set(g.index) & set(by["pressure"].index))
                ref = by["pressure"].loc[seeds, prop]
                row[f"dev_{prop}_pct"] = float((100 * (g.loc[seeds, prop] - ref) / ref).mean())
        row["confinement_max_dev_pct"] = float(g["confinement_max_dev_pct"].max()) \
            if "confinement_max_dev_pct" in g and g["confinement_max_dev_pct"].notna().any() else np.nan
        rows.append(row)
    return pd.DataFrame(rows).set_index("boundary")


def resolution_table(runs: pd.DataFrame, setting: str = "default") -> pd.DataFrame:
    """The confined campaign's default loading at each w/d it ran (the study's own and the
    'resolution_wd<N>' runs): per w/d, the seeds' mean and sd of σ1 at the peak, E, ν and the
    first peak, and each mean's difference from the study's w/d (%) with its standard error
    (different specimens at different w/d: an unpaired comparison, Welch's)."""
    runs = split_jobs(runs)
    base = runs[(runs["test"] == "biaxial") & (runs["setting"] == setting)]
    other = runs[runs["test"] == RESOLUTION]
    if base.empty or other.empty:
        return pd.DataFrame()
    props = [p for p in PROPERTIES["biaxial"] if p in runs]
    groups = [(float(base["WD"].iloc[0]), base)] + [(float(g["WD"].iloc[0]), g) for _, g in other.groupby("setting")]
    return welch_differences(groups, groups[0][1], props)


def welch_differences(groups: list, ref: pd.DataFrame, props) -> pd.DataFrame:
    """One row per (w/d, runs) of ``groups``: seeds, mean steps and wall time, and per property the
    mean, sd and the difference of the mean from ``ref``'s (%) with its standard error (Welch's:
    different specimens, so unpaired)."""
    rows = []
    for wd, g in groups:
        row = {"WD": wd, "seeds": len(g), "steps": float(g["steps"].mean()), "wall_time_s": float(g["wall_time_s"].mean())}
        for prop in props:
            x, r = g[prop].astype(float), ref[prop].astype(float)
            row[prop] = float(x.mean())
            row[f"sd_{prop}"] = float(x.std(ddof=1)) if len(x) > 1 else np.nan
            row[f"diff_{prop}_pct"] = float(100.0 * (x.mean() - r.mean()) / abs(r.mean()))
            se = np.sqrt(x.var(ddof=1) / len(x) + r.var(ddof=1) / len(r)) if len(x) > 1 and len(r) > 1 else np.nan
            row[f"se_diff_{prop}_pct"] = float(100.0 * se / abs(r.mean())) if g is not ref else 0.0
        rows.append(row)
    return pd.DataFrame(rows).set_index("WD")


def resolution_text(res: pd.DataFrame) -> list[str]:
    """The report's lines on the resolution block: whether σ1 at w/d of the study is the larger w/d's
    within two standard errors of the difference."""
    if res.empty:
        return []
    study_wd = res.index[0]
    lines = ["## Resolution under confinement", "",
             f"The default loading at w/d {study_wd:g} (this study's) and at the larger w/d of the resolution runs, same "
             "seeds but other specimens; differences from w/d {0:g} with their standard errors (Welch).".format(study_wd), "",
             markdown_table(res), ""]
    for wd, row in res.iloc[1:].iterrows():
        diff, se = row["diff_sigma1_peak_MPa_pct"], row["se_diff_sigma1_peak_MPa_pct"]
        within = abs(diff) <= 2 * se if np.isfinite(se) else False
        lines += [f"At w/d {wd:g}, σ1 at the peak is {diff:+.1f} ± {se:.1f} % of w/d {study_wd:g}'s: "
                  + ("within two standard errors, so at this confinement w/d {0:g} gives the same strength within "
                     "the seeds' scatter, for {1:.2g} times fewer steps per run and fewer particles.".format(
                         study_wd, row["steps"] / res.iloc[0]["steps"]) if within else
                     "more than two standard errors apart: the envelope campaigns need the larger w/d."), ""]
    return lines


# candidate stops at a confined test's first failure, replayed on the campaign's curves (which ran on
# to the largest stress): stop once the deviator has fallen DROP below its running peak with bonds
# broken and the strain has gone FIRST_PEAK_CONFIRM times the peak's strain past it
FIRST_PEAK_DROPS = (0.05, 0.10, 0.20)
FIRST_PEAK_CONFIRM = 0.1


def replay_first_peak_stop(curve: pd.DataFrame, drop: float, confirm: float = FIRST_PEAK_CONFIRM):
    """(σ1 at the peak seen, steps) of a stop at the first failure replayed on one confined curve;
    the curve's largest σ1 and last step if the rule never fires."""
    q = curve["deviator_Pa"].to_numpy(float)
    s1 = curve["stress_Pa"].to_numpy(float)
    strain = curve["axial_strain"].to_numpy(float)
    cracked = curve["cracked_fraction"].to_numpy(float) > 0
    peak, at = -np.inf, 0.0
    for k in range(len(q)):
        if q[k] > peak:
            peak, at = q[k], strain[k]
        elif peak > 0 and cracked[k] and q[k] < (1.0 - drop) * peak and strain[k] - at >= confirm * at:
            return float(s1[:k + 1].max()), int(curve["step"].iloc[k])
    return float(s1.max()), int(curve["step"].iloc[-1])


def first_peak_stops(runs: pd.DataFrame, folder: str) -> pd.DataFrame:
    """Each candidate first-failure stop replayed on every confined curve of the campaign (loading
    settings at the top confinement and the resolution runs): σ1 it would record against the
    record's first peak and largest σ1 (%), and the share of the steps it would have run."""
    runs = split_jobs(runs)
    runs = runs[runs["test"].isin(("biaxial", RESOLUTION)) & runs["curve_csv"].notna()] if "curve_csv" in runs \
        else runs.iloc[0:0]
    rows = []
    for drop in FIRST_PEAK_DROPS:
        diffs_first, diffs_largest, shares = [], [], []
        for _, r in runs.iterrows():
            curve = pd.read_csv(os.path.join(folder, "records", r["curve_csv"]))
            seen, steps = replay_first_peak_stop(curve, drop)
            diffs_first.append(100.0 * (seen - r["sigma1_first_peak_MPa"] * 1e6) / (r["sigma1_first_peak_MPa"] * 1e6))
            diffs_largest.append(100.0 * (seen - r["sigma1_peak_MPa"] * 1e6) / (r["sigma1_peak_MPa"] * 1e6))
            shares.append(steps / float(r["steps"]))
        if not shares:
            continue
        rows.append({"drop_pct": 100 * drop, "curves": len(shares),
                     "mean_dev_from_first_peak_pct": float(np.mean(diffs_first)),
                     "max_abs_dev_from_first_peak_pct": float(np.max(np.abs(diffs_first))),
                     "mean_dev_from_largest_pct": float(np.mean(diffs_largest)),
                     "min_dev_from_largest_pct": float(np.min(diffs_largest)),
                     "mean_share_of_steps": float(np.mean(shares)), "max_share_of_steps": float(np.max(shares))})
    return pd.DataFrame(rows).set_index("drop_pct") if rows else pd.DataFrame()


def first_peak_text(stops: pd.DataFrame, rehardened: int, curves: int) -> list[str]:
    if stops.empty:
        return []
    return ["## Stopping at the first failure (replayed)", "",
            f"The runs follow a confined specimen to its largest stress (the plateau rule); {rehardened} of these "
            f"{curves} curves re-hardened above their first peak (`rehardened`). A stop at the first failure, once the "
            f"deviator has fallen the given drop below its running peak with bonds broken and the strain has gone "
            f"{FIRST_PEAK_CONFIRM:g} times the peak's strain past it, replayed on every curve: σ1 it would record "
            "against the record's first peak and largest σ1, and the share of the steps it would have run.", "",
            markdown_table(stops), ""]


def rate_trend(runs: pd.DataFrame, test: str = "ucs", prop: str = "UCS_MPa", reference: str = REFERENCE) -> dict:
    """How the property moves with the loading rate, from every seed of every setting at once.

    Each run's paired deviation from the reference on its seed (%) is fitted by least squares as
    a (V √DS − V_ref √DS_ref) + b [INERTIA_SCALING ≠ 1]: V √DS (platen speed times the square root of
    the density factor) is the inertial number's share that the settings change, zero at the
    reference; b is what the inertia scaling adds.  Only settings that change V, DS and the inertia
    enter (the time-step factor and the keeper period are other knobs).  Returns a, b with standard
    errors, the residual sd (the seed-to-seed scatter of a paired deviation, what a 3-seed mean of
    a setting carries divided by √3) and each setting's fitted deviation; None without enough runs."""
    import statsmodels.api as sm
    runs = split_jobs(runs)
    runs = runs[(runs["test"] == test) & ~runs["setting"].str.match(KEEPER)]
    ref = runs[runs["setting"] == reference].set_index("seed")
    base = {k: float(ref[k].iloc[0]) for k in ("DT_SAFETY", "KEEPER_STEPS", "DAMPING", "WD") if k in ref}
    same = np.ones(len(runs), bool)
    for k, v in base.items():
        same &= np.isclose(runs[k].astype(float), v)
    runs = runs[same & runs["seed"].isin(ref.index) & (runs["setting"] != reference)]
    if len(runs) < 6 or ref.empty:
        return None
    x_ref = float(ref["V_PLATEN"].iloc[0]) * np.sqrt(float(ref["DENSITY_SCALING"].iloc[0]))
    x = runs["V_PLATEN"].astype(float) * np.sqrt(runs["DENSITY_SCALING"].astype(float)) - x_ref
    inertia = (~np.isclose(runs["INERTIA_SCALING"].astype(float), 1.0)).astype(float)
    y = 100.0 * (runs[prop].to_numpy(float) / ref.loc[runs["seed"], prop].to_numpy(float) - 1.0)
    X = np.column_stack([x, inertia]) if inertia.any() else x.to_numpy()[:, None]
    fit = sm.OLS(y, X).fit()
    out = {"property": prop, "x_ref": x_ref, "runs": int(len(y)), "slope_pct_per_m_s": float(fit.params[0]),
           "slope_se": float(fit.bse[0]), "residual_sd_pct": float(np.sqrt(fit.scale))}
    if inertia.any():
        out.update(inertia_shift_pct=float(fit.params[1]), inertia_shift_se=float(fit.bse[1]))
    fitted = {}
    for setting, g in runs.groupby("setting"):
        xs = float(g["V_PLATEN"].iloc[0]) * np.sqrt(float(g["DENSITY_SCALING"].iloc[0])) - x_ref
        fitted[setting] = out["slope_pct_per_m_s"] * xs + (out.get("inertia_shift_pct", 0.0)
                                                           if not np.isclose(float(g["INERTIA_SCALING"].iloc[0]), 1.0) else 0.0)
    out["fitted_dev_pct"] = fitted
    return out


def trend_deviation(trend: dict, row) -> float:
    """What the UCS rate trend (``rate_trend``) puts a setting's deviation at (%), from its V √DS
    and whether it scales the inertia: for any setting, also one the fit did not take in."""
    x = float(row["V_PLATEN"]) * np.sqrt(float(row["DENSITY_SCALING"])) - trend["x_ref"]
    return trend["slope_pct_per_m_s"] * x + (trend.get("inertia_shift_pct", 0.0)
                                             if not np.isclose(float(row["INERTIA_SCALING"]), 1.0) else 0.0)


def rate_excluded(table: pd.DataFrame, trend: dict, test: str = "ucs", tolerance: float = TOLERANCE_PCT,
                  reference: str = REFERENCE, why=None) -> dict:
    """Settings that the rate trend puts more than the tolerance off the reference.  The trend is
    fitted on every seed of every setting at once, so it resolves a setting's bias more finely
    than the setting's own 3-seed mean (whose resolution, ``resolution``, is coarser than 1 % for
    UCS): a setting whose mean passes while the trend puts it beyond the tolerance passes by its
    seeds' chance.  ``why(dev)``: the reason written for a deviation (default: the trend's own
    figures).  {} without a trend."""
    if not trend:
        return {}
    why = why or (lambda dev: f"the rate trend puts {trend['property']} {dev:+.1f} % off at its V √DS "
                              f"({trend['slope_pct_per_m_s']:+.0f} ± {trend['slope_se']:.0f} % per m/s)")
    out = {}
    for _, r in table[(table["test"] == test) & (table["setting"] != reference)].iterrows():
        dev = trend_deviation(trend, r)
        if abs(dev) > tolerance:
            out[str(r["setting"])] = why(dev)
    return out


def inertia_excluded(table: pd.DataFrame, trend: dict, test: str = "ucs") -> dict:
    """Settings that scale the rotational inertia, ruled out when the rate trend shows the scaling
    moving the property by itself (|b| above twice its standard error): that is a change of the
    physics, not of the loading rate, and a setting that passes the rule through it passes by two
    errors cancelling, which need not hold at other micro-parameters.  {} when it does not."""
    if not trend or "inertia_shift_pct" not in trend or abs(trend["inertia_shift_pct"]) <= 2 * trend["inertia_shift_se"]:
        return {}
    sub = table[(table["test"] == test) & ~np.isclose(table["INERTIA_SCALING"].astype(float), 1.0)]
    why = (f"the inertia scaling moves {trend['property']} by {trend['inertia_shift_pct']:+.2f} ± "
           f"{trend['inertia_shift_se']:.2f} % at a given V √DS")
    return {str(s): why for s in sub["setting"]}


# A loading setting must show the Brazilian split with a margin: on every seed the load falls at least
# SPLIT_MARGIN below BTS before the test stops.  At ten times the real density the split's drop is
# smoothed: at 0.005 and 0.01 m/s it was missed on seed 2 (BTS 2.4 and 3.1 times the split's), and at
# 0.0025 m/s, within 1 % of the reference, seed 2 fell 4.1 % against the 4 % that detects it; the real
# density's slowest seed fell 5.8 % (reference) and 9.8 % (0.0025 m/s).  A split seen so narrowly is
# missed on some seeds of a larger campaign.
SPLIT_MARGIN = 1.25 * loading.SPLIT_DROP


def split_margins(curves: dict) -> dict:
    """{setting: the smallest, over its seeds, fall of the load below the split (fraction)} from
    {setting: [(stress, cracked_fraction), ...]}."""
    from analysis.lab import lab_measurements
    out = {}
    for setting, runs in curves.items():
        drops = [lab_measurements.drop_after(s, lab_measurements.first_peak_index(s, c, loading.SPLIT_DROP))
                 for s, c in runs]
        out[setting] = float(np.min(drops)) if drops else float("nan")
    return out


def split_margin_excluded(margins: dict, margin: float = SPLIT_MARGIN, reference: str = REFERENCE) -> dict:
    """Brazilian settings whose split some seed showed by less than ``margin``, with why."""
    return {s: (f"on some seed the load fell only {100 * m:.1f} % below its split before the stop (at least "
                f"{100 * margin:g} % asked, {margin / loading.SPLIT_DROP:g} times the {100 * loading.SPLIT_DROP:g} % "
                "that detects the split): a split seen so narrowly is missed on some seeds of a larger campaign")
            for s, m in margins.items() if s != reference and m < margin}


def brazilian_curves(runs: pd.DataFrame, folder: str) -> dict:
    """{setting: [(stress, cracked_fraction) per seed]} of the Brazilian runs, from their curves."""
    out = {}
    for _, r in runs[runs["test"] == "brazilian"].iterrows():
        c = pd.read_csv(os.path.join(folder, "records", r["curve_csv"]))
        out.setdefault(r["setting"], []).append((c["stress_Pa"].to_numpy(), c["cracked_fraction"].to_numpy()))
    return out


def trend_text(trend: dict) -> list:
    if not trend:
        return []
    lines = ["### The rate trend, from all seeds at once", "",
             f"Each run's paired {trend['property']} deviation (%), fitted as a (V √DS − {trend['x_ref']:.3g}) "
             + ("+ b [inertia scaled] " if "inertia_shift_pct" in trend else "") + f"over {trend['runs']} runs: "
             f"a = {trend['slope_pct_per_m_s']:.1f} ± {trend['slope_se']:.1f} % per m/s"
             + (f", b = {trend['inertia_shift_pct']:+.2f} ± {trend['inertia_shift_se']:.2f} %"
                if "inertia_shift_pct" in trend else "")
             + f"; residual sd {trend['residual_sd_pct']:.2f} % (a 3-seed mean carries about "
             f"{trend['residual_sd_pct'] / np.sqrt(3):.2f} % of scatter, so the 1 % rule on 3-seed means is "
             "close to the noise). Fitted deviations: "
             + ", ".join(f"{s} {v:+.2f} %" for s, v in sorted(trend["fitted_dev_pct"].items(), key=lambda kv: kv[1]))
             + ".", ""]
    return lines


def pareto_front(cost, error):
    """True where no other point is at least as cheap and at least as accurate, and better in one."""
    cost = np.asarray(cost, float)
    error = np.asarray(error, float)
    front = np.ones(len(cost), bool)
    for i in range(len(cost)):
        dominated = (cost <= cost[i]) & (error <= error[i]) & ((cost < cost[i]) | (error < error[i]))
        front[i] = not dominated.any()
    return front


# a setting whose mean is this far off the reference's has changed the way the test fails (a Brazilian
# disc at density x10 ran past its split on some seeds, to a later peak up to 3.1 times higher): its seed
# scatter is that of two failure modes, not the noise of the comparison
REGIME_DEV_PCT = 25.0


def other_failure_mode(table: pd.DataFrame, test: str) -> list:
    """Settings of ``test`` whose mean deviation on some property exceeds REGIME_DEV_PCT."""
    sub = table[table["test"] == test]
    cols = [f"dev_{p}_pct" for p in PROPERTIES[test]]
    return list(sub.loc[(sub[cols].abs() > REGIME_DEV_PCT).any(axis=1), "setting"])


def resolution(table: pd.DataFrame, test: str, reference: str = REFERENCE) -> dict:
    """What the campaign can tell apart, per property of ``test``: twice the standard error of a
    setting's mean deviation, 2 s / √n, with s the paired per-seed sd pooled (root mean square)
    over the settings that ran on every seed of the reference (and fail the same way:
    ``other_failure_mode``), and n those seeds.  A tolerance finer than this is below the noise of
    the comparison: which settings pass it is chance."""
    sub = table[(table["test"] == test) & (table["setting"] != reference)
                & ~table["setting"].isin(other_failure_mode(table, test))]
    n = int(table.loc[f"{test}:{reference}", "seeds"])
    full = sub[sub["seeds"] >= n]
    out = {}
    for prop in PROPERTIES[test]:
        sd = full[f"sd_paired_{prop}_pct"].dropna()
        out[prop] = float(2.0 * np.sqrt(np.mean(sd ** 2)) / np.sqrt(n)) if len(sd) and n > 1 else 0.0
    return out


def confined_rule(table: pd.DataFrame, biaxial_trends: list, ucs_trend: dict = None, tolerance=TOLERANCE_PCT,
                  reference: str = REFERENCE):
    """The confined test's choice rule: (tolerance per property, {setting: why it is ruled out}).

    1. At σ3 = 0 the confined scene is the UCS test, and an envelope starts there: a setting is
       ruled out when the UCS study's rate trend (``ucs_trend``, every seed of that campaign)
       puts the unconfined strength at its V √DS more than the tolerance off.
    2. Where the campaign's resolution on a property is coarser than the tolerance (after about
       1.5 % strain one specimen's runs at two speeds climb other saw teeth to their largest σ1),
       a 3-seed mean cannot be held to the tolerance: it must stay within the resolution (not
       told apart from the reference), and the confined rate trend fitted on every setting and
       seed (``biaxial_trends``) must put the setting within the tolerance."""
    res = resolution(table, "biaxial", reference)
    tol = {p: max(tolerance, res[p]) for p in PROPERTIES["biaxial"]}
    excluded = rate_excluded(table, ucs_trend, "biaxial", tolerance, reference,
                             why=lambda dev: (f"the UCS study's rate trend puts the unconfined strength {dev:+.1f} % "
                                              "off at its V √DS (σ3 = 0 is the UCS test)"))
    for t in biaxial_trends or []:
        if tol[t["property"]] <= tolerance:
            continue
        for setting, dev in t["fitted_dev_pct"].items():
            if abs(dev) > tolerance and setting not in excluded:
                excluded[setting] = (f"the confined rate trend puts {t['property']} {dev:+.2f} % off "
                                     f"({t['slope_pct_per_m_s']:+.0f} ± {t['slope_se']:.0f} % per m/s of V √DS)")
    return tol, excluded


def choose(table: pd.DataFrame, test: str, tolerance=TOLERANCE_PCT, seeds: int = None, reference: str = REFERENCE,
           excluded=()):
    """The cheapest setting of ``test`` (fewest mean steps) within the tolerance on every property
    of the test (one value, or one per property), stable, and run on all the reference's seeds
    (or ``seeds``); None if there is none.  ``excluded``: settings ruled out for another reason
    (``inertia_excluded``, ``confined_rule``).  The report sets the tolerance beside the
    campaign's ``resolution``."""
    tol = dict(tolerance) if isinstance(tolerance, dict) else {prop: tolerance for prop in PROPERTIES[test]}
    sub = table[(table["test"] == test) & ~table["setting"].isin(list(excluded))]
    need = seeds or int(sub.loc[f"{test}:{reference}", "seeds"])
    stable = ~(sub["max_ke_over_work"] > KE_LIMIT)
    within = np.ones(len(sub), bool)
    for prop, limit in tol.items():
        within &= (sub[f"dev_{prop}_pct"].abs() <= limit).to_numpy()
    ok = sub[within & (sub["seeds"] >= need).to_numpy() & stable.to_numpy() & (sub["setting"] != reference).to_numpy()]
    if ok.empty:
        return None
    return str(ok["steps"].idxmin()).split(":", 1)[1]


def plot(table: pd.DataFrame, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = {"ucs": "UCS test: worst |deviation| of E, ν, UCS means (%)", "dtt": "DTT: |deviation| of the TS mean (%)",
              "biaxial": "confined test: worst |deviation| of E, ν, σ1 means (%)",
              "brazilian": "Brazilian test: |deviation| of the BTS mean (%)"}
    tests = [t for t in labels if t in set(table["test"])]
    fig, axes = plt.subplots(1, len(tests), figsize=(6.5 * len(tests), 5), squeeze=False)
    for ax, (test, label) in zip(axes[0], ((t, labels[t]) for t in tests)):
        sub = table[(table["test"] == test) & table["steps"].notna()]
        for name, r in sub.iterrows():
            sd = max(r[f"sd_paired_{p}_pct"] for p in PROPERTIES[test]) / np.sqrt(max(r["seeds"], 1))
            ax.errorbar(r["steps"], max(r["worst_dev_pct"], 0.01), yerr=sd if np.isfinite(sd) else None,
                        fmt="o", color="C3" if r["pareto"] else "C0", capsize=3)
            ax.annotate(r["setting"], (r["steps"], max(r["worst_dev_pct"], 0.01)), fontsize=7,
                        xytext=(4, 3), textcoords="offset points")
        front = sub[sub["pareto"]].sort_values("steps")
        ax.plot(front["steps"], front["worst_dev_pct"].clip(lower=0.01), "k--", lw=1, label="Pareto front")
        ax.axhline(TOLERANCE_PCT, color="grey", lw=0.8, ls=":", label=f"{TOLERANCE_PCT:g} % tolerance")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("steps per test (mean of the seeds, w/d 45)")
        ax.set_ylabel(label)
        ax.set_title(f"{test.upper()}: error bars are the paired SD over √seeds", fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def knobs_text(row) -> str:
    return ", ".join(f"{k}={row[k]:g}" for k in KNOBS if k in row and k != "WD")


# wall time of a lab test grows as (w/d)^3.15 from w/d 20 on (the w/d sweep's timings, model version 1)
COST_EXPONENT = 3.15


def envelope_cost(table: pd.DataFrame, setting: str, levels: int = 5, seeds: int = 3, wd_to: float = 45.0) -> dict:
    """What one envelope (``levels`` confinements x ``seeds``, `make envelope`) costs at a chosen
    confined-test setting, bounded above by the top confinement's run (confined tests near UCS/2 fail
    at the largest strain), at the campaign's w/d and scaled to ``wd_to`` by COST_EXPONENT."""
    r = table.loc[f"biaxial:{setting}"]
    hours = levels * seeds * float(r["wall_time_s"]) / 3600.0
    scale = (wd_to / float(r["WD"])) ** COST_EXPONENT
    return {"setting": setting, "simulations": levels * seeds, "wd": float(r["WD"]),
            "run_at_top_confinement_s": float(r["wall_time_s"]), "at_most_core_hours": hours,
            f"at_most_core_hours_wd{wd_to:g}": hours * scale}


def campaign_state(runs: int, planned: int) -> dict:
    """A partial campaign is said so in chosen.json and the report (the defaults follow only a
    complete one)."""
    return {"runs": int(runs), "planned": int(planned), "complete": int(runs) >= int(planned)}


def report(table: pd.DataFrame, keeper: pd.DataFrame, chosen: dict, path: str, state: dict = None,
           campaign: str = "cost_accuracy", sides: pd.DataFrame = None, trend: dict = None, excluded: dict = None,
           brazilian_excluded: dict = None, wd_check: pd.DataFrame = None, first_stops: tuple = None,
           biaxial_trends: list = None, biaxial_tolerance: dict = None, biaxial_excluded: dict = None):
    title = {"cost_accuracy": f"Accuracy against time (base parameters, w/d 45, model version {records.MODEL_VERSION})",
             "brazilian_rate": "Brazilian test: accuracy against time (base parameters, w/d 45)",
             "biaxial_cost": "Confined compression: accuracy against time (base parameters, w/d "
                             f"{table['WD'].iloc[0]:g}, σ3 = {table['SIGMA3'].iloc[0] if 'SIGMA3' in table else '?'} MPa)"
             }.get(campaign, campaign)
    lines = [f"# {title}", ""]
    if state and not state["complete"]:
        lines += [f"**Partial campaign: {state['runs']} of {state['planned']} runs.** The choice below rests on the "
                  "settings whose seeds are all in; `make cost-accuracy` resumes the rest, and the loading defaults "
                  "(analysis.model.parameters.TEST_DEFAULTS) follow the study only once it is complete.", ""]
    lines += [
             f"Made by `make {campaign.replace('_', '-')}` from `results/{campaign}/runs.csv`. Every setting ran on "
             "the same seeds as its test's `reference` ("
             + "; ".join(f"{test}: {knobs_text(table.loc[f'{test}:{REFERENCE}'])}" for test in PROPERTIES
                         if f"{test}:{REFERENCE}" in table.index)
             + "); a deviation is that of the setting's mean from the reference's mean over the same seeds, "
             "and `sd_paired` is the standard deviation of the per-seed paired deviations (the seed-to-seed scatter "
             "of a single run is 3-7 %, the paired one much less). Wall times are on one core of the 2-core machine "
             "while the other core ran another job of the campaign; steps are the deterministic cost.", ""]
    for test, props in PROPERTIES.items():
        sub = table[table["test"] == test]
        if sub.empty:
            continue
        cols = ["seeds", "steps", "wall_time_s", "ms_per_step"] + [c for p in props for c in (p, f"dev_{p}_pct",
                                                                                        f"sd_paired_{p}_pct")] \
            + ["max_ke_over_work", "pareto"] + (["min_split_drop_pct"] if "min_split_drop_pct" in sub else [])
        ref = sub.loc[f"{test}:{REFERENCE}"]
        lines += [f"## {test.upper()}", "", markdown_table(sub.set_index("setting")[cols]), "",
                  f"Reference means: " + ", ".join(f"{p} {ref[p]:.4g}" for p in props) + ".", ""]
        name = chosen.get(test)
        res = resolution(table, test)
        coarse = [p for p in props if res[p] > TOLERANCE_PCT]
        lines.append("Resolution of the comparison (2 standard errors of a setting's 3-seed mean deviation, from the "
                     "pooled paired sd): " + ", ".join(f"{p} {res[p]:.2f} %" for p in props) + "."
                     + (f" For {', '.join(coarse)} it is coarser than the {TOLERANCE_PCT:g} % tolerance: which of two "
                        "settings near the limit passes is partly chance"
                        + (", so the rate trend below is the better estimate of each setting's bias." if test == "ucs"
                           else ".") if coarse else ""))
        off = other_failure_mode(table, test)
        if off:
            lines.append("Left out of the resolution, as failing another way (mean more than "
                         f"{REGIME_DEV_PCT:g} % off the reference): "
                         + ", ".join(f"{o} ({table.loc[f'{test}:{o}', f'dev_{props[-1]}_pct']:+.0f} %, paired sd "
                                     f"{table.loc[f'{test}:{o}', f'sd_paired_{props[-1]}_pct']:.0f} %)" for o in off)
                         + (f". A disc whose load did not drop {100 * loading.SPLIT_DROP:g} % at its split runs on to a later, higher peak of the "
                            "cracked structure; at ten times the real density the split's drop is smoothed away on "
                            "some seeds." if test == "brazilian" else "."))
        lines.append("")
        if name is None:
            lines.append(f"No setting stays within the tolerance of the reference on every property.")
        else:
            r = table.loc[f"{test}:{name}"]
            within = (f"{TOLERANCE_PCT:g} %" if test != "biaxial" or not biaxial_tolerance else
                      "the tolerances below (" + ", ".join(f"{p} {v:.2f} %" for p, v in biaxial_tolerance.items()) + ")")
            lines.append(f"Chosen: **{name}**, the cheapest setting whose {int(r['seeds'])}-seed means stay within "
                         f"{within} of the reference's"
                         + (" and that the rate trend puts within it too" if test == "ucs" and trend else "")
                         + f" ({knobs_text(r)}): {r['steps']:.0f} steps, "
                         f"{r['wall_time_s']:.0f} s, {ref['steps'] / r['steps']:.1f} times fewer steps than the "
                         f"reference; worst deviation {r['worst_dev_pct']:.2f} %.")
            default = table.loc[f"{test}:default"] if f"{test}:default" in table.index else None
            if default is not None and name != "default":
                ratio = r["steps"] / default["steps"]
                lines.append(f"Against the defaults the campaign started from: {ratio:.2f} times the steps "
                             f"({'more accurate' if ratio > 1 else 'cheaper'}; wall time "
                             f"{r['wall_time_s'] / default['wall_time_s']:.2f} times).")
        lines.append("")
        if test == "biaxial" and name is not None:
            cost = envelope_cost(table, name)
            lines += [f"One envelope (`make envelope`: {cost['simulations']} confined tests, 5 confinements from 0 to "
                      f"UCS/2 x 3 seeds) at this setting costs at most {cost['at_most_core_hours']:.1f} core-hours at "
                      f"w/d {cost['wd']:g} (every run bounded by the top confinement's "
                      f"{cost['run_at_top_confinement_s'] / 60:.0f} min), about "
                      f"{cost['at_most_core_hours_wd45']:.1f} at a calibrated rock's w/d 45 (time as (w/d)^"
                      f"{COST_EXPONENT:g}).", ""]
        if test == "brazilian" and brazilian_excluded:
            lines += [f"Ruled out of the choice: {', '.join(sorted(brazilian_excluded))}, because "
                      f"{next(iter(brazilian_excluded.values()))} (`min_split_drop_pct`, the smallest over the "
                      "seeds).", ""]
        if test == "biaxial" and biaxial_tolerance:
            coarse = [p for p, v in biaxial_tolerance.items() if v > TOLERANCE_PCT]
            lines += ["The confined test's rule (`confined_rule`): at σ3 = 0 the scene is the UCS test, so a setting "
                      "the UCS study's rate trend puts more than "
                      f"{TOLERANCE_PCT:g} % off the unconfined strength is ruled out"
                      + (f"; for {', '.join(coarse)}, whose resolution is coarser than {TOLERANCE_PCT:g} %, the 3-seed "
                         "mean must stay within the resolution (not told apart from the reference) and the confined "
                         f"rate trend below must put the setting within {TOLERANCE_PCT:g} %" if coarse else "")
                      + "." + (" Ruled out: " + "; ".join(f"{k}, because {v}" for k, v in sorted(biaxial_excluded.items()))
                               + "." if biaxial_excluded else ""), ""]
        if test == "biaxial":
            # after about 1.5 % strain one specimen's runs at two speeds follow other saw teeth to their
            # largest stress, so a paired deviation is mostly that path's scatter: the trend over all
            # settings and seeds says what the rate itself does
            for t in biaxial_trends or []:
                lines += trend_text(t)
        if test == "ucs":
            lines += trend_text(trend)
            by_rate = {k: v for k, v in (excluded or {}).items() if v.startswith("the rate trend")}
            by_inertia = sorted(set(excluded or {}) - set(by_rate))
            if by_rate:
                lines += [f"Ruled out of the choice by the rate trend (it resolves a setting's bias more finely than the "
                          f"setting's own 3-seed mean): " + "; ".join(f"{k}, because {v}" for k, v in sorted(by_rate.items()))
                          + ".", ""]
            if by_inertia:
                lines += [f"Ruled out of the choice: {', '.join(by_inertia)}, because "
                          f"{excluded[by_inertia[0]]}: a change of the physics, not of the loading rate, and a "
                          "setting that passed the rule through it would pass by two errors cancelling.", ""]
    if sides is not None and not sides.empty:
        lines += ["## The two side boundaries", "",
                  "The default pressure on the outermost particles against servo-controlled rigid walls "
                  "(RIGID_SIDES=1), same seeds; deviations of the walls from the pressure are paired.", "",
                  markdown_table(sides), ""]
    lines += resolution_text(wd_check if wd_check is not None else pd.DataFrame())
    if first_stops is not None:
        lines += first_peak_text(*first_stops)
    if not keeper.empty:
        lines += ["## The bond keeper's period (UCS tests at w/d 10 and 20)", "",
                  "The broken-interface rule runs as a Python pass every KEEPER_STEPS steps; between passes an "
                  "open interface that closes carries no force. Deviations are paired, from the shortest period.", "",
                  markdown_table(keeper.set_axis([f"w/d {w}, every {k} steps" for w, k in keeper.index])), ""]
        unstable = keeper[keeper["unstable_runs"] > 0]
        if len(unstable):
            lines.append(f"Periods of {', '.join(sorted({str(p) for _, p in unstable.index}))} steps made runs unstable (kinetic "
                         f"energy above {KE_LIMIT:g} of the platen work before the peak): a longer period is not a "
                         "saving. The default stays analysis.model.flatjoint.BROKEN_BOND_UPDATE_STEPS.")
        lines.append("")
    with open(path, "w") as f:
        f.write("\n".join(lines))


def ucs_rate_trend() -> dict:
    """The UCS study's rate trend (``make cost-accuracy``'s chosen.json), None before it ran."""
    path = os.path.join(records.REPO, "results", "cost_accuracy", "chosen.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f).get("ucs_rate_trend")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    campaign = argv[0] if argv else "cost_accuracy"
    folder = os.path.join(records.REPO, "results", campaign)
    runs = records.read_runs(os.path.join(folder, "runs.csv"))
    table = settings_table(runs)
    keeper = keeper_table(runs)
    sides = sides_table(runs)
    wd_check = resolution_table(runs)
    first_stops = None
    if "rehardened" in runs:
        confined = split_jobs(runs)
        confined = confined[confined["test"].isin(("biaxial", RESOLUTION))]
        first_stops = (first_peak_stops(runs, folder), int((confined["rehardened"] == True).sum()), len(confined))
    tests = [t for t in PROPERTIES if t in set(table["test"])]
    trend = rate_trend(runs) if "ucs" in tests else None
    # the rate trend's exclusions first: a setting that scales the inertia while the scaling moves
    # the property by itself is ruled out for that, whatever the trend puts it at
    excluded = {"ucs": {**rate_excluded(table, trend), **inertia_excluded(table, trend)}} if trend else {}
    biaxial_trends = [t for t in (rate_trend(runs, "biaxial", p) for p in ("sigma1_peak_MPa", "sigma1_first_peak_MPa"))
                      if t] if "biaxial" in tests else []
    if "brazilian" in tests:
        margins = split_margins(brazilian_curves(split_jobs(runs), folder))
        table["min_split_drop_pct"] = [100 * margins.get(s, np.nan) if t == "brazilian" else np.nan
                                       for t, s in zip(table["test"], table["setting"])]
        excluded["brazilian"] = split_margin_excluded(margins)
    tolerances = {}
    if "biaxial" in tests:
        tolerances["biaxial"], excluded["biaxial"] = confined_rule(table, biaxial_trends, ucs_rate_trend())
        for t in biaxial_trends:     # the inertia scaling ruled out if it moves σ1 by itself
            excluded["biaxial"].update(inertia_excluded(table, t, "biaxial"))
    chosen = {test: choose(table, test, tolerances.get(test, TOLERANCE_PCT), excluded=excluded.get(test, {}))
              for test in tests}
    text_table = table.copy()
    table.to_csv(os.path.join(folder, "table.csv"))
    if not keeper.empty:
        keeper.to_csv(os.path.join(folder, "keeper.csv"))
    if not sides.empty:
        sides.to_csv(os.path.join(folder, "sides.csv"))
    if not wd_check.empty:
        wd_check.to_csv(os.path.join(folder, "resolution.csv"))
    if first_stops is not None and not first_stops[0].empty:
        first_stops[0].to_csv(os.path.join(folder, "first_peak_stops.csv"))
    plot(table, os.path.join(folder, "error_vs_time.png"))
    state = campaign_state(len(runs), len(campaign_runner.read_table(
        os.path.join(records.REPO, "campaigns", campaign + ".table"))))
    out = {"model_version": records.MODEL_VERSION, "tolerance_pct": TOLERANCE_PCT, "campaign": state,
           "resolution_pct": {test: resolution(table, test) for test in tests}}
    for test, name in chosen.items():
        out[test] = None if name is None else {"setting": name, **{k: float(table.loc[f"{test}:{name}", k])
                                                                  for k in KNOBS}}
    if out.get("biaxial"):
        out["envelope_cost"] = envelope_cost(table, out["biaxial"]["setting"])
    if trend:
        out["ucs_rate_trend"] = trend
        out["ucs_excluded"] = excluded["ucs"]
    if excluded.get("brazilian"):
        out["brazilian_excluded"] = excluded["brazilian"]
    if "biaxial" in tests:
        out["biaxial_tolerance_pct"] = tolerances["biaxial"]
        out["biaxial_excluded"] = excluded["biaxial"]
    if biaxial_trends:
        out["biaxial_rate_trend"] = {t["property"]: t for t in biaxial_trends}
    # rounded: its rate trends are least-squares fits, whose last bits differ between CPUs
    records.write_text(os.path.join(folder, "chosen.json"), records.fit_json(out))
    report(text_table, keeper, chosen, os.path.join(folder, "report.md"), state, campaign, sides, trend,
           excluded.get("ucs", {}), excluded.get("brazilian", {}), wd_check, first_stops, biaxial_trends,
           tolerances.get("biaxial"), excluded.get("biaxial", {}))
    print(table[["seeds", "steps", "wall_time_s", "worst_dev_pct"]].round(3).to_string())
    print(f"chosen: {chosen}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
