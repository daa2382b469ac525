"""`make envelope ROCK=<name>` (or NAME=<label> with micro-parameters): the failure envelope of a rock.

    /usr/bin/python3 -m analysis.studies.envelope_study ROCK=granite [SEEDS=3] [LEVELS=5] [WD=] [JOBS=2] [FIT_ONLY=1]
    /usr/bin/python3 -m analysis.studies.envelope_study NAME=base [E_STAR= K_STAR= T_BOND= C_BOND= PHI_B= MU=] [UCS=]
    OUT_DIR=<folder>: write the table, records and results under <folder> instead of the repository
    CALIBRATION_DIR=<folder>: read <rock>.json there (default results/calibration/); ANY_MODEL=1 accepts
    a calibration made with an older model version (refused by default)
    WD=: the specimens' w/d, by default parameters.ENVELOPE_WD (20: one envelope costs about a tenth of
    w/d 45's, and the w/d 30 check of results/biaxial_cost/ stays inside a confined run's scatter)

1. The rock's micro-parameters come from results/calibration/<rock>.json (ROCK=), or from the
   command line with the Table 4 base for those left out (NAME=).
2. The confinements: LEVELS values from 0 to half the UCS (analysis.fits.envelope.confinements; Hoek's
   range for intact-rock envelopes), the UCS being the calibration's achieved mean, UCS= if given,
   or else measured first by the σ3 = 0 tests of this campaign.
3. SEEDS confined compression tests at each confinement, through the campaign runner (resumable,
   progress, yade-batch or SLURM): table campaigns/envelope_<name>.table, records under
   results/envelope/<name>/records/.
4. Fits (analysis.fits.envelope): Mohr–Coulomb (c, φ) and Hoek–Brown (σci, m_i) with errors and
   intervals; writes results/envelope/<name>.json, <name>.png (σ1–σ3 points, both fits, and the
   lab's Hoek–Brown envelope where campaigns/rocks.csv gives m_i) and <name>_failures.png (the
   seed-1 failure pictures across σ3).  Where a run's largest stress came after its deviator had
   fallen more than 10 % (``rehardened``), both fits are also made on the first peaks (the intact
   specimen's failure): ``first_peak`` in the JSON, open markers in the figure.

Records stop at MAX_STRAIN = ENVELOPE_MAX_STRAIN: confined specimens fail at larger strain than
unconfined ones; a run that still has not peaked there is reported, and left out of the fits.
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np

from analysis import command_line
from analysis.campaign import campaign_runner as cr
from analysis.fits import envelope
from analysis.model import parameters
from analysis.campaign import records
from analysis.calibration.calibrate_rock import rock_table

REPO = records.REPO
SCENE = "yade_scripts/confined_compression.py"
ENVELOPE_MAX_STRAIN = parameters.ENVELOPE_MAX_STRAIN
DEFAULT_SEEDS = 3
DEFAULT_LEVELS = 5
MICRO_KEYS = ("E_STAR", "K_STAR", "T_BOND", "C_BOND", "PHI_B", "MU")


class EnvelopeStudyError(ValueError):
    """Bad input to the envelope study (refused before anything runs)."""


def parse(argv) -> dict:
    return command_line.key_values(argv, EnvelopeStudyError)


def _int(opts, key, default, low):
    return command_line.integer(opts, key, default, low, EnvelopeStudyError)


def resolve(opts: dict) -> dict:
    """What the study runs: name, micro-parameters, w/d, UCS (or None: measure it), lab m_i."""
    rocks = rock_table()
    seeds = _int(opts, "SEEDS", DEFAULT_SEEDS, 1)
    levels = _int(opts, "LEVELS", DEFAULT_LEVELS, 3)
    if "ROCK" in opts:
        name = opts["ROCK"]
        path = os.path.join(opts.get("CALIBRATION_DIR") or os.path.join(REPO, "results", "calibration"), name + ".json")
        if not os.path.exists(path):
            known = sorted(f[:-5] for f in os.listdir(os.path.dirname(path)) if f.endswith(".json"))
            raise EnvelopeStudyError(f"ROCK={name}: no calibration {os.path.relpath(path, REPO)} (calibrated: "
                                     f"{', '.join(known)}; run `make calibrate ROCK={name}` first, or give NAME= "
                                     "with micro-parameters)")
        cal = json.load(open(path))
        version = records.model_version(cal)
        if version != records.MODEL_VERSION and not opts.get("ANY_MODEL"):
            raise EnvelopeStudyError(f"ROCK={name}: {os.path.relpath(path, REPO)} was calibrated with model version "
                                     f"{version}, not the current {records.MODEL_VERSION}: its micro-parameters do not "
                                     f"give this rock any more; run `make calibrate ROCK={name}` first (ANY_MODEL=1 "
                                     "runs it anyway)")
        micro = dict(cal["micro_parameters"])
        # the confinements' UCS: the target's for a rock calibrated to its envelope (its last confined
        # tests ran at 0.25 and 0.5 of it: three of these levels, served by those runs), else the
        # calibrated specimen's mean
        ucs = float(cal["target"]["UCS_MPa"] if "envelope" in cal else cal["achieved"]["UCS_MPa"]["mean"])
        ucs_from = "the calibration's target" if "envelope" in cal else "the calibrated specimens' mean"
        wd = parameters.ENVELOPE_WD
        row = rocks.get(name, {})
        m_i = float(row["m_i"]) if row.get("m_i") else None
        source = f"results/calibration/{name}.json"
    else:
        if "NAME" not in opts:
            raise EnvelopeStudyError("give ROCK=<a calibrated rock> or NAME=<label> [E_STAR= K_STAR= T_BOND= C_BOND= "
                                     "PHI_B= MU=] [UCS=]")
        name = opts["NAME"]
        micro = {k: opts[k] for k in MICRO_KEYS if k in opts}
        ucs = float(opts["UCS"]) if "UCS" in opts else None
        ucs_from = "given"
        wd = parameters.ENVELOPE_WD
        m_i = float(opts["MI"]) if "MI" in opts else None
        source = "command line (Table 4 base for the rest)"
    if "WD" in opts:
        wd = float(opts["WD"])
    if not name.replace("-", "").replace("_", "").isalnum():
        raise EnvelopeStudyError(f"NAME={name!r}: letters, digits, - and _ only (it names files)")
    checked = parameters.validate(dict(micro, WD=wd, SIGMA3=0), "biaxial")   # refuses bad micro-parameters now
    if ucs is not None:
        top = 0.5 * ucs
        high = parameters.SIGMA3_MAX_OVER_E_STAR * 1e3 * checked["E_STAR"]
        if not 0 < top <= high:
            raise EnvelopeStudyError(f"UCS={ucs:g} MPa: the confinements up to {top:g} MPa must lie in (0, {high:g}] MPa")
    root = os.path.abspath(opts.get("OUT_DIR", REPO))
    return {"name": name, "micro": {k: float(checked[k]) for k in MICRO_KEYS}, "wd": wd, "ucs": ucs, "ucs_from": ucs_from,
            "m_i_lab": m_i, "seeds": seeds, "levels": levels, "source": source, "root": root,
            "results": os.path.join(root, "results", "envelope")}


def job_name(sigma3: float, seed: int) -> str:
    return f"biaxial_s3-{sigma3:g}_seed{seed}"


def jobs(study: dict, confinements) -> list[dict]:
    out = []
    for s3 in confinements:
        for seed in range(1, study["seeds"] + 1):
            job = job_name(s3, seed)
            out_path = os.path.join(study["results"], study["name"], "records", job + ".json")
            out.append({"description": job, "!SCRIPT": SCENE,
                        "OUT": os.path.relpath(out_path, REPO) if study["root"] == REPO else out_path,
                        **study["micro"], "WD": study["wd"], "SEED": seed, "SIGMA3": s3,
                        "MAX_STRAIN": ENVELOPE_MAX_STRAIN, "PICTURE": 1 if seed == 1 else 0})
    return out


def table_path(study: dict, label: str = "") -> str:
    return os.path.join(study["root"], "campaigns", f"envelope_{study['name']}{label}.table")


def plan(study: dict, jobs_: int = 2) -> dict:
    """What the envelope would cost, before anything runs (PLAN=1): its confinements and the campaign
    runner's estimate of the jobs left (done and copied ones cost nothing).  Where the UCS is not
    given it is measured first (the σ3 = 0 runs); the confinements priced are then those of the
    regressions' UCS (Eq 20) at these micro-parameters, said as an estimate."""
    ucs = study["ucs"]
    ucs_from = study["ucs_from"]
    if ucs is None:
        from analysis.calibration import inversion
        coefficients = json.load(open(os.path.join(REPO, "results", "regression", "coefficients.json")))
        ucs, ucs_from = inversion.predict_macro(study["micro"], coefficients)["UCS_MPa"], "Eq 20's estimate; the envelope measures it first"
    levels = envelope.confinements(ucs, study["levels"])
    rows = cr.parse_table(cr.table_text(jobs(study, levels)))      # as the written table would hold them
    est = cr.estimate_rows(rows, table_path(study), jobs_)
    return {"name": study["name"], "wd": study["wd"], "seeds": study["seeds"], "confinements_MPa": levels,
            "ucs_MPa": ucs, "ucs_from": ucs_from, **{k: est[k] for k in
            ("jobs", "done", "to_run", "to_copy", "core_hours", "wall_hours")}, "cores": jobs_}


def plan_lines(study: dict, p: dict) -> list:
    return [f"{p['name']}: the plan (PLAN=1: nothing runs, nothing is written)",
            f"  {len(p['confinements_MPa'])} confinements (σ3 = {', '.join(f'{s:g}' for s in p['confinements_MPa'])} MPa, "
            f"from UCS {p['ucs_MPa']:.1f} MPa, {p['ucs_from']}) × {p['seeds']} seeds at w/d {p['wd']:g}: "
            f"{p['jobs']} runs, {p['done']} done, {p['to_copy']} to copy from identical runs, {p['to_run']} to run",
            f"  about {p['core_hours']:.1f} core-hours, {p['wall_hours']:.1f} h on {p['cores']} cores "
            "(each run's cost weight times the seconds per unit of cost of the confined runs made so far)"]


def run_campaign(study: dict, job_list: list, opts: dict, label: str) -> str:
    table = table_path(study, label)
    os.makedirs(os.path.dirname(table), exist_ok=True)
    cr.write_table(table, job_list, comment=f"Failure envelope of {study['name']} ({study['source']}): confined "
                                            f"compression, {study['seeds']} seeds per confinement, w/d {study['wd']:g}")
    runs_csv = os.path.join(study["results"], study["name"], "runs.csv")
    if not opts.get("FIT_ONLY"):
        slurm = cr.slurm_options_from(opts) if opts.get("EXECUTOR", "local") == "slurm" else None
        cr.run(table, jobs=_int(opts, "JOBS", 2, 1), collect_to=runs_csv, executor=opts.get("EXECUTOR", "local"),
               slurm=slurm, finish_by=cr.parse_finish_by(opts.get("FINISH_BY", "")))
    return runs_csv


def peaks(runs) -> dict:
    """σ3, σ1 at peak and whether a peak was found, per run (pandas DataFrame in, arrays out)."""
    found = runs["stopped_by"].map(records.peak_found).to_numpy(bool)
    return {"sigma3": runs["SIGMA3"].to_numpy(float), "sigma1": runs["sigma1_peak_MPa"].to_numpy(float),
            "found": found, "seed": runs["SEED"].to_numpy(int), "job": runs["job"].tolist()}


def rehardened(runs) -> np.ndarray:
    """Per run: did its largest stress come after the deviator had fallen more than 10 % below a
    first peak (the confined scene's ``rehardened``; False for records without it)?"""
    if "rehardened" not in runs:
        return np.zeros(len(runs), bool)
    return runs["rehardened"].astype(str).str.lower().eq("true").to_numpy()


def first_peak_fits(sigma3, sigma1_first) -> dict:
    """Both fits on the first peaks (the intact specimen's failure), or why they could not be made."""
    try:
        return {"mohr_coulomb": envelope.fit_mohr_coulomb(sigma3, sigma1_first),
                "hoek_brown": envelope.fit_hoek_brown(sigma3, sigma1_first)}
    except envelope.EnvelopeError as err:
        return {"error": str(err)}


def damage_ratio(runs) -> np.ndarray:
    """Per run: the crack-damage threshold over the peak in deviator terms, (σcd − σ3)/(σ1 − σ3), from
    the confined scene's dilatancy onset: 1 for a specimen that compacted up to its peak (no onset
    recorded), NaN for records without the field. Rock keeps it at about 0.7–0.9 at every
    confinement (analysis.lab.crack_thresholds)."""
    import pandas as pd
    if "dilatancy_onset_MPa" not in runs:
        return np.full(len(runs), np.nan)
    s3 = runs["SIGMA3"].to_numpy(float)
    onset = pd.to_numeric(runs["dilatancy_onset_MPa"], errors="coerce").to_numpy(float)
    return np.where(np.isfinite(onset), (onset - s3) / (runs["sigma1_peak_MPa"].to_numpy(float) - s3), 1.0)


def summarize(study: dict, runs) -> dict:
    p = peaks(runs)
    damage = damage_ratio(runs)
    s3, s1 = p["sigma3"][p["found"]], p["sigma1"][p["found"]]
    result = {"rock": study["name"], "source": study["source"], "wd": study["wd"], "seeds": study["seeds"],
              "micro_parameters": study["micro"], "model_version": records.MODEL_VERSION,
              "loading_defaults": records.loading_defaults({"biaxial"}),
              "sigma3_MPa": p["sigma3"].tolist(), "sigma1_peak_MPa": p["sigma1"].tolist(), "job": p["job"],
              "peak_found": p["found"].tolist(),
              "by_confinement": [], "m_i_lab": study["m_i_lab"],
              "simulations": int(len(runs)), "wall_time_s": float(runs["wall_time_s"].sum()),
              "confinement_max_dev_pct": float(np.nanmax(runs["confinement_max_dev_pct"].to_numpy(float)))
              if runs["confinement_max_dev_pct"].notna().any() else None}
    for level in sorted(set(p["sigma3"])):
        at = p["sigma3"] == level
        vals = p["sigma1"][at & p["found"]]
        cd = damage[at & p["found"] & np.isfinite(damage)]
        result["by_confinement"].append({"sigma3_MPa": float(level), "runs": int(at.sum()),
                                         "peaks_found": int(len(vals)),
                                         "crack_damage_q_ratio_mean": float(cd.mean()) if len(cd) else None,
                                         "sigma1_mean_MPa": float(vals.mean()) if len(vals) else None,
                                         "sigma1_sd_MPa": float(vals.std(ddof=1)) if len(vals) > 1 else None})
    result["mohr_coulomb"] = envelope.fit_mohr_coulomb(s3, s1)
    result["hoek_brown"] = envelope.fit_hoek_brown(s3, s1)
    if "sigma1_first_peak_MPa" in runs:
        first, again = runs["sigma1_first_peak_MPa"].to_numpy(float), rehardened(runs)
        result["sigma1_first_peak_MPa"], result["rehardened"] = first.tolist(), again.tolist()
        result["first_peak"] = {"rehardened_runs": int((again & p["found"]).sum()),
                                **first_peak_fits(s3, first[p["found"]])}
    return result


def plot(result: dict, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    result = records.steady(result)      # the fits as committed, not their last bits
    s3 = np.array(result["sigma3_MPa"])
    s1 = np.array(result["sigma1_peak_MPa"])
    found = np.array(result["peak_found"], bool)
    grid = np.linspace(0, max(s3.max(), 1e-9) * 1.05, 100)
    mc, hb = result["mohr_coulomb"], result["hoek_brown"]
    fig, ax = plt.subplots(figsize=(6.5, 5))
    ax.plot(s3[found], s1[found], "o", color="k", label="peaks (each seed)")
    if (~found).any():
        ax.plot(s3[~found], s1[~found], "x", color="grey", label="no peak before MAX_STRAIN (left out)")
    again = np.array(result.get("rehardened", [False] * len(s3)), bool) & found
    if again.any():
        ax.plot(s3[again], np.array(result["sigma1_first_peak_MPa"])[again], "o", mfc="none", color="C1",
                label="first peak of a run that then carried more (q fell > 10 % first)")
    ax.plot(grid, envelope.mohr_coulomb_sigma1(grid, mc["sigma_c_MPa"], mc["q"]), "-", color="C0",
            label=f"Mohr–Coulomb: φ = {mc['phi_deg']:.1f}°, c = {mc['c_MPa']:.1f} MPa")
    ax.plot(grid, envelope.hoek_brown_sigma1(grid, hb["sigma_ci_MPa"], hb["m_i"]), "--", color="C3",
            label=f"Hoek–Brown: m_i = {hb['m_i']:.1f}, σci = {hb['sigma_ci_MPa']:.0f} MPa")
    if result.get("m_i_lab"):
        ax.plot(grid, envelope.hoek_brown_sigma1(grid, hb["sigma_ci_MPa"], result["m_i_lab"]), ":", color="C2",
                label=f"lab m_i = {result['m_i_lab']:g} (Hoek's table), same σci")
    ax.set_xlabel("σ3 (MPa)")
    ax.set_ylabel("σ1 at peak (MPa)")
    ax.set_title(f"{result['rock']}: w/d {result['wd']:g}, {result['seeds']} seeds per confinement", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def failure_row(result: dict, records_dir: str, path: str):
    """The seed-1 failure pictures side by side, from the lowest confinement to the highest."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt
    pictures = []
    for level in sorted(set(result["sigma3_MPa"])):
        png = os.path.join(records_dir, job_name(level, 1) + "_failure.png")
        if os.path.exists(png):
            pictures.append((level, png))
    if not pictures:
        return None
    fig, axes = plt.subplots(1, len(pictures), figsize=(2.6 * len(pictures), 4.2), squeeze=False)
    for ax, (level, png) in zip(axes[0], pictures):
        ax.imshow(mpimg.imread(png))
        ax.set_title(f"σ3 = {level:g} MPa", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _damage_at(result: dict, pick):
    """The mean crack-damage ratio at the lowest (``min``) or highest (``max``) confinement, or None."""
    levels = result.get("by_confinement") or []
    if not levels:
        return None
    return pick(levels, key=lambda b: b["sigma3_MPa"]).get("crack_damage_q_ratio_mean")


def summary_table(results: list) -> "pd.DataFrame":
    """One row per rock's envelope: lab m_i, ours with its interval, φ, c, σci, cost."""
    import pandas as pd
    rows = []
    for r in results:
        mc, hb = r["mohr_coulomb"], r["hoek_brown"]
        rows.append({"rock": r["rock"], "wd": r.get("wd"), "m_i_lab": r.get("m_i_lab"), "m_i": hb["m_i"],
                     "m_i_lo": hb["m_i_ci95"][0],
                     "m_i_hi": hb["m_i_ci95"][1], "sigma_ci_MPa": hb["sigma_ci_MPa"], "phi_deg": mc["phi_deg"],
                     "c_MPa": mc["c_MPa"], "R2_hb": hb["R2"],
                     "rehardened_runs": r.get("first_peak", {}).get("rehardened_runs"),
                     "m_i_first_peak": r.get("first_peak", {}).get("hoek_brown", {}).get("m_i"),
                     "qcd_over_q_unconfined": _damage_at(r, min), "qcd_over_q_top": _damage_at(r, max),
                     "simulations": r["simulations"],
                     "wall_time_h": r["wall_time_s"] / 3600.0, "model_version": r.get("model_version")})
    return pd.DataFrame(rows).set_index("rock").sort_index() if rows else pd.DataFrame()


def write_summary(folder: str):
    """results/envelope/summary.csv and summary.md from every <rock>.json there (remade by every run)."""
    from analysis.reporting import markdown_table
    results = [json.load(open(os.path.join(folder, f))) for f in sorted(os.listdir(folder))
               if f.endswith(".json") and f != "summary.json"]
    table = summary_table([r for r in results if "hoek_brown" in r])
    if table.empty:
        return
    table.to_csv(os.path.join(folder, "summary.csv"), float_format="%.5g")
    records.write_text(os.path.join(folder, "summary.md"),
                       "# Failure envelopes (`make envelope`)\n\nHoek–Brown m_i with its 95 % interval, Mohr–Coulomb "
                       "φ and c, against the lab m_i of Hoek's table where the rock type is in it; `qcd_over_q_unconfined` and "
                       "`_top`: the crack-damage threshold (the volumetric strain's reversal) over the peak, in deviator "
                       "terms, at the lowest and the highest confinement (rock: about 0.7–0.9 at every confinement); "
                       "cost in simulations and summed simulation hours.\n\n" + markdown_table(table) + "\n")


def main(argv=None) -> int:
    try:
        opts = parse(sys.argv[1:] if argv is None else argv)
        study = resolve(opts)
        if opts.get("EXECUTOR", "local") == "slurm":
            cr.slurm_options_from(opts)          # refused now, before any job, if SLURM is not usable
        cr.parse_finish_by(opts.get("FINISH_BY", ""))
        command_line.flag(opts, "PLAN", EnvelopeStudyError)
    except (EnvelopeStudyError, parameters.ParameterError, cr.CampaignError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from analysis.studies.envelope_resolution import wd_note
    note = wd_note(study["wd"])
    if note:
        print(note)
    if opts.get("PLAN") == "1":
        print("\n".join(plan_lines(study, plan(study, _int(opts, "JOBS", 2, 1)))))
        return 0
    import pandas as pd
    if study["ucs"] is None:         # measure the UCS first: the σ3 = 0 tests of the envelope
        runs_csv = run_campaign(study, jobs(study, [0.0]), opts, "_ucs")
        unconfined = records.read_runs(runs_csv)
        study["ucs"] = float(unconfined["sigma1_peak_MPa"].mean())
        print(f"UCS measured: {study['ucs']:.2f} MPa ({len(unconfined)} seeds)")
    levels = envelope.confinements(study["ucs"], study["levels"])
    runs_csv = run_campaign(study, jobs(study, levels), opts, "")
    runs = records.read_runs(runs_csv)
    folder = study["results"]
    result = summarize(study, runs)
    result["confinements_MPa"] = levels
    result["ucs_for_confinements_MPa"] = study["ucs"]
    plot(result, os.path.join(folder, study["name"] + ".png"))
    row = failure_row(result, os.path.join(folder, study["name"], "records"),
                      os.path.join(folder, study["name"] + "_failures.png"))
    result["failures_png"] = os.path.basename(row) if row else None
    records.write_text(os.path.join(folder, study["name"] + ".json"), records.fit_json(result))
    write_summary(folder)
    mc, hb = result["mohr_coulomb"], result["hoek_brown"]
    print(f"{study['name']}: Mohr-Coulomb phi = {mc['phi_deg']:.1f} deg, c = {mc['c_MPa']:.1f} MPa; "
          f"Hoek-Brown m_i = {hb['m_i']:.1f} [{hb['m_i_ci95'][0]:.1f}, {hb['m_i_ci95'][1]:.1f}], "
          f"sigma_ci = {hb['sigma_ci_MPa']:.1f} MPa -> {os.path.join(folder, study['name'] + '.json')}")
    first = result.get("first_peak", {})
    if first.get("rehardened_runs"):
        fits = (f"m_i = {first['hoek_brown']['m_i']:.1f}, phi = {first['mohr_coulomb']['phi_deg']:.1f} deg"
                if "hoek_brown" in first else first.get("error", ""))
        print(f"{first['rehardened_runs']} run(s) carried more after their deviator fell > 10 %; "
              f"on the first peaks: {fits}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
