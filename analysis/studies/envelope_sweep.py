"""What controls the failure envelope: φb, μ, k*, t/c and the broken interfaces' rotation limit (`make envelope-sweep`).

Reads ``results/envelope_sweep/runs.csv`` (job names ``biaxial_<point>_s3-<σ3>_seed<k>``; the points
of ``analysis.campaign.campaign_tables.ENVELOPE_SWEEP_POINTS``), fits Mohr–Coulomb and Hoek–Brown
(``analysis.fits.envelope``) to each point's peaks, and writes under ``results/envelope_sweep/``:

* ``table.csv``  one row per point: φb, μ, k*, t, c, rotation limit, UCS (σ3 = 0 mean), φ and c with their
  95 % intervals, m_i and σci with theirs, R² of both fits, the runs that found no peak;
* ``phi_mi.png`` φ and m_i against φb and against μ (the base marked), and the point without the
  rotation limit beside the base;
* ``report.md``  the table, the trends (φ and m_i per degree of φb and per unit of μ, by least
  squares over the points of each sweep; the change at the k* and t/c points) and what the
  interlock adds;
* ``relationship_m_i.json``, ``relationship_phi_deg.json``  the calibration's first-guess
  relationships (``analysis.calibration.envelope_target.fit_relationship``): ln m_i and φ of each
  seed's own envelope (its peaks at the four confinements) on tan φb, μ, k* and t/c, terms tested, 95 %
  intervals, leave-one-out error; the points with the rotation limit only (it is not calibrated).

Runs that reached MAX_STRAIN without a peak are left out of the fits and counted.
"""
from __future__ import annotations

import os
import re
import sys

import numpy as np
import pandas as pd

from analysis.fits import envelope
from analysis.campaign import records
from analysis.studies import envelope_study
from analysis.reporting import markdown_table

JOB = re.compile(r"^biaxial_(?P<point>.+)_s3-(?P<sigma3>[0-9.]+)_seed(?P<seed>\d+)$")
BASE = "base"
# the micro-parameters a point may change beyond φb and μ (held at the base's along each sweep)
OTHER_MICRO = ("K_STAR", "T_BOND", "C_BOND")
FIT_COLUMNS = ("phi_deg", "phi_lo", "phi_hi", "c_MPa", "c_lo", "c_hi", "R2_mc",
               "m_i", "m_i_lo", "m_i_hi", "sigma_ci_MPa", "R2_hb")


def fit_points(runs: pd.DataFrame) -> pd.DataFrame:
    parsed = runs["job"].str.extract(JOB)
    if parsed["point"].isna().any():
        raise ValueError(f"job names not of the form biaxial_<point>_s3-<σ3>_seed<k>: "
                         f"{runs.loc[parsed['point'].isna(), 'job'].tolist()[:5]}")
    runs = runs.assign(point=parsed["point"])
    rows = []
    for point, group in runs.groupby("point", sort=False):
        found = group["stopped_by"].map(records.peak_found).to_numpy(bool)
        s3 = group["SIGMA3"].to_numpy(float)[found]
        s1 = group["sigma1_peak_MPa"].to_numpy(float)[found]
        row = {"point": point, "PHI_B": float(group["PHI_B"].iloc[0]), "MU": float(group["MU"].iloc[0]),
               **{k: float(group[k].iloc[0]) for k in OTHER_MICRO if k in group},
               "BROKEN_ROLLING": int(group["BROKEN_ROLLING"].iloc[0]) if "BROKEN_ROLLING" in group else 1,
               "WD": float(group["WD"].iloc[0]) if "WD" in group else float("nan"),
               "runs": int(len(group)), "no_peak": int((~found).sum()),
               "UCS_MPa": float(group.loc[group["SIGMA3"] == 0, "sigma1_peak_MPa"].mean())}
        try:
            mc, hb = envelope.fit_mohr_coulomb(s3, s1), envelope.fit_hoek_brown(s3, s1)
        except envelope.EnvelopeError as err:
            row["fit_error"] = str(err)
            rows.append(row)
            continue
        row.update(phi_deg=mc["phi_deg"], phi_lo=mc["phi_ci95_deg"][0], phi_hi=mc["phi_ci95_deg"][1],
                   c_MPa=mc["c_MPa"], c_lo=mc["c_ci95_MPa"][0], c_hi=mc["c_ci95_MPa"][1], R2_mc=mc["R2"],
                   m_i=hb["m_i"], m_i_lo=hb["m_i_ci95"][0], m_i_hi=hb["m_i_ci95"][1],
                   sigma_ci_MPa=hb["sigma_ci_MPa"], R2_hb=hb["R2"])
        if "sigma1_first_peak_MPa" in group:     # the same fits on the intact specimens' failures
            first = envelope_study.first_peak_fits(s3, group["sigma1_first_peak_MPa"].to_numpy(float)[found])
            row.update(rehardened=int((envelope_study.rehardened(group) & found).sum()),
                       m_i_first_peak=first.get("hoek_brown", {}).get("m_i"),
                       phi_first_peak_deg=first.get("mohr_coulomb", {}).get("phi_deg"))
        rows.append(row)
    table = pd.DataFrame(rows).set_index("point")
    for col in FIT_COLUMNS:      # present even where no point has a fit yet (a campaign under way)
        if col not in table:
            table[col] = np.nan
    return table


def per_seed(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (point, seed) with the rotation limit on: the micro-parameters and that seed's
    own Hoek–Brown m_i and Mohr–Coulomb φ (its peaks at every confinement).  A seed without its
    unconfined peak is left out, as the calibration's seeds always have one: Hoek–Brown's σci fitted
    to confined points alone is unanchored (a partial sweep gave a seed of φb 60° m_i 29,908 from its
    peaks at 12 to 36 MPa)."""
    parsed = runs["job"].str.extract(JOB)
    runs = runs.assign(point=parsed["point"], seed=parsed["seed"].astype(int))
    if "BROKEN_ROLLING" in runs:
        runs = runs[runs["BROKEN_ROLLING"].astype(float) == 1]
    rows = []
    for (point, seed), group in runs.groupby(["point", "seed"], sort=True):
        found = group["stopped_by"].map(records.peak_found).to_numpy(bool)
        try:
            s3, s1 = group["SIGMA3"].to_numpy(float)[found], group["sigma1_peak_MPa"].to_numpy(float)[found]
            if not (s3 == 0).any():
                continue
            hb, mc = envelope.fit_hoek_brown(s3, s1), envelope.fit_mohr_coulomb(s3, s1)
        except envelope.EnvelopeError:
            continue
        first = group.iloc[0]
        rows.append({"point": point, "seed": seed, **{k: float(first[k]) for k in ("PHI_B", "MU", "K_STAR", "T_BOND",
                                                                                    "C_BOND")},
                     "m_i": hb["m_i"], "phi_deg": mc["phi_deg"]})
    # the columns even with no row (a campaign under way), so that the fit refuses by its count
    return pd.DataFrame(rows, columns=["point", "seed", "PHI_B", "MU", "K_STAR", "T_BOND", "C_BOND", "m_i", "phi_deg"])


def relationships(seeds: pd.DataFrame) -> dict:
    """The first-guess relationships of m_i and φ (None where the points are too few)."""
    from analysis.calibration import envelope_target as et
    out = {}
    for kind in ("m_i", "phi_deg"):
        try:
            out[kind] = et.fit_relationship(seeds, kind)
        except et.EnvelopeError as err:
            out[kind] = {"error": str(err)}
    return out


def relationship_markdown(rels: dict) -> list:
    lines = ["", "## The calibration's first-guess relationships", "",
             "Each seed's own envelope (its peaks at the four confinements) at every point with the rotation limit; "
             "candidate terms tan φb, tan² φb, μ, k* and t/c (one point each for the last two), each kept only if it earns its "
             "place (F-test at 5 % and AIC). `make calibrate MI=…` (or PHI=…) inverts them for μ where they keep it "
             "(φb kept at 35°), and for φb too where μ over its fitted range cannot reach the target, or for φb "
             "alone where they do not keep μ (docs/calibration.md).", ""]
    for kind, fit in rels.items():
        response = "ln m_i" if kind == "m_i" else "φ (°)"
        if "error" in fit:
            lines.append(f"- {response}: not fitted ({fit['error']}).")
            continue
        terms = " + ".join(f"{c['value']:.4g} [{c['ci95'][0]:.3g}, {c['ci95'][1]:.3g}] {name}"
                           for name, c in fit["coefficients"].items())
        loo = (f"leave-one-out error of m_i {fit['loo_error_pct']:.1f} %" if kind == "m_i"
               else f"leave-one-out error of φ {fit['loo_error_deg']:.2f}°")
        dropped = ", ".join(s["dropped"] for s in fit["eliminated"]) or "none"
        lines.append(f"- {response} = {terms}; R² {fit['R2']:.3f}, n = {fit['n']}, {loo}; dropped: {dropped}.")
    return lines


def sweeps(table: pd.DataFrame) -> dict:
    """The points of each one-at-a-time sweep (the base included): {'PHI_B': ..., 'MU': ...}."""
    base = table.loc[BASE] if BASE in table.index else None
    out = {}
    for knob in ("PHI_B", "MU"):
        others = [k for k in ("PHI_B", "MU") + OTHER_MICRO if k != knob and k in table]
        same = np.ones(len(table), bool) & (table["BROKEN_ROLLING"] == 1).to_numpy()
        if base is not None:
            for k in others:
                same &= np.isclose(table[k].to_numpy(float), float(base[k]))
        out[knob] = table[same].sort_values(knob)
    return out


def trend(points: pd.DataFrame, knob: str, response: str) -> float:
    """Least-squares slope of ``response`` against ``knob`` over the sweep's points."""
    ok = points[response].notna()
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(points.loc[ok, knob].to_numpy(float), points.loc[ok, response].to_numpy(float), 1)[0])


def plot(table: pd.DataFrame, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    table = records.steady(table)      # the fits' values, not their last bits
    sw = sweeps(table)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for col, knob, label in ((0, "PHI_B", "φb (°)"), (1, "MU", "μ")):
        pts = sw[knob]
        for row, (resp, lo, hi, name) in enumerate((("phi_deg", "phi_lo", "phi_hi", "friction angle φ (°)"),
                                                    ("m_i", "m_i_lo", "m_i_hi", "Hoek–Brown m_i"))):
            ax = axes[row][col]
            ok = pts[resp].notna()
            x, y = pts.loc[ok, knob], pts.loc[ok, resp]
            ax.errorbar(x, y, yerr=[y - pts.loc[ok, lo], pts.loc[ok, hi] - y], fmt="o-", capsize=3)
            if BASE in table.index and "norolling" in table.index and np.isfinite(table.loc["norolling", resp]):
                ax.plot(table.loc["norolling", knob], table.loc["norolling", resp], "s", color="C3",
                        label="no rotation limit (base otherwise)")
                ax.legend(fontsize=7)
            ax.set_xlabel(label)
            ax.set_ylabel(name)
    fig.suptitle("What sets the envelope: one-at-a-time around the Table 4 base (95 % intervals)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(table: pd.DataFrame) -> str:
    sw = sweeps(table)
    cols = [c for c in ("PHI_B", "MU") + OTHER_MICRO + ("BROKEN_ROLLING", "runs", "no_peak", "UCS_MPa", "phi_deg", "phi_lo", "phi_hi",
                        "c_MPa", "m_i", "m_i_lo", "m_i_hi", "sigma_ci_MPa", "R2_mc", "R2_hb") if c in table]
    lines = ["# What controls the failure envelope (φb, μ, k*, t/c, the rotation limit)", "",
             "Made by `make envelope-sweep` from `results/envelope_sweep/runs.csv`: confined compression at the "
             "Table 4 base with one micro-parameter changed at a time (φb, μ, k*, t, the rotation limit), four confinements × three seeds each, "
             f"w/d {', '.join(f'{w:g}' for w in sorted(table['WD'].dropna().unique())) or '?'}; Mohr–Coulomb (φ, c) and Hoek–Brown (m_i, σci) fitted to each point's peaks, 95 % intervals.",
             "", markdown_table(table[cols]), "", "![φ and m_i](phi_mi.png)", ""]
    for knob, unit in (("PHI_B", "degree of φb"), ("MU", "unit of μ")):
        pts = sw[knob]
        if len(pts) >= 2:
            lines.append(f"- Across φb–sweep points {', '.join(f'{v:g}' for v in pts[knob])}: " if knob == "PHI_B" else
                         f"- Across μ–sweep points {', '.join(f'{v:g}' for v in pts[knob])}: ")
            lines[-1] += (f"φ changes by {trend(pts, knob, 'phi_deg'):+.3g}° and m_i by "
                          f"{trend(pts, knob, 'm_i'):+.3g} per {unit} (least squares), UCS by "
                          f"{trend(pts, knob, 'UCS_MPa'):+.3g} MPa.")
    if BASE in table.index:
        b = table.loc[BASE]
        for point in table.index:
            changed = [k for k in OTHER_MICRO if k in table and not np.isclose(table.loc[point, k], b[k])]
            if changed and np.isclose(table.loc[point, "BROKEN_ROLLING"], 1):
                p = table.loc[point]
                lines.append(f"- {', '.join(f'{k} {b[k]:g} → {p[k]:g}' for k in changed)}: φ {p.get('phi_deg', np.nan):.1f}° "
                             f"against {b.get('phi_deg', np.nan):.1f}°, m_i {p.get('m_i', np.nan):.1f} against "
                             f"{b.get('m_i', np.nan):.1f}, UCS {p['UCS_MPa']:.1f} against {b['UCS_MPa']:.1f} MPa.")
    if BASE in table.index and "norolling" in table.index:
        b, n = table.loc[BASE], table.loc["norolling"]
        lines.append(f"- Without the broken interfaces' rotation limit (they carry no moment, as a broken parallel "
                     f"bond): φ {n.get('phi_deg', float('nan')):.1f}° against {b.get('phi_deg', float('nan')):.1f}°, "
                     f"m_i {n.get('m_i', float('nan')):.1f} against {b.get('m_i', float('nan')):.1f}, UCS "
                     f"{n['UCS_MPa']:.1f} against {b['UCS_MPa']:.1f} MPa: what the flat joint's interlock adds.")
    lines.append(low_friction_verdict(table))
    return "\n".join(lines) + "\n"


HARD_ROCK_PHI = (45.0, 60.0)     # degrees: hard rocks' intact friction angles (the issue; Hoek's tables)


def low_friction_verdict(table: pd.DataFrame) -> str:
    """Whether this flat joint escapes the "excessively low" friction angle of round bonded
    particles (Wu & Xu 2016): the base point's φ with its interval against hard rocks' 45–60°,
    and the range of φ the sweep reaches."""
    head = ("- Bonded-particle models with round particles and no interlock are known for friction angles "
            f"well below hard rocks' {HARD_ROCK_PHI[0]:g}–{HARD_ROCK_PHI[1]:g}° (Wu & Xu 2016 call it 'excessively low'). ")
    if BASE not in table.index or "phi_deg" not in table or not np.isfinite(table.loc[BASE, "phi_deg"]):
        return head + "No fit at the base point yet."
    b = table.loc[BASE]
    lo, hi = float(b["phi_lo"]), float(b["phi_hi"])
    if hi < HARD_ROCK_PHI[0]:
        where = "below that range even at its upper 95 % bound: this flat joint does not escape it at the base"
    elif lo >= HARD_ROCK_PHI[0]:
        where = "inside or above that range with its whole 95 % interval: it escapes it at the base"
    else:
        where = "with an interval that reaches into that range: not told apart from it at the base"
    phis = table["phi_deg"].dropna()
    return (head + f"Here the base gives φ = {b['phi_deg']:.1f}° [{lo:.1f}, {hi:.1f}], {where}; across the sweep's "
            f"points φ runs from {phis.min():.1f}° ({phis.idxmin()}) to {phis.max():.1f}° ({phis.idxmax()}).")


def main(argv=None) -> int:
    folder = os.path.join(records.REPO, "results", "envelope_sweep")
    runs = records.read_runs(os.path.join(folder, "runs.csv"))
    table = fit_points(runs)
    rels = relationships(per_seed(runs))
    text = report(table) + "\n".join(relationship_markdown(rels)) + "\n"
    for kind, fit in rels.items():
        path = os.path.join(folder, f"relationship_{kind}.json")
        if "error" in fit:
            if os.path.exists(path):
                os.remove(path)
            continue
        records.write_text(path, records.fit_json(fit))
    table.to_csv(os.path.join(folder, "table.csv"), float_format="%.5g")
    plot(table, os.path.join(folder, "phi_mi.png"))
    records.write_text(os.path.join(folder, "report.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
