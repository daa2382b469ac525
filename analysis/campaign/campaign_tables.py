"""Campaign tables from small specs: each function returns the jobs of one campaign.

``/usr/bin/python3 -m analysis.campaign.campaign_tables <name>`` writes campaigns/<name>.table (committed);
the table, not this module, is what yade-batch and the runner read.
"""
from __future__ import annotations

import os
import sys

import numpy as np

from analysis.campaign import campaign_runner as cr
from analysis.model import parameters

UCS, DTT, BIAXIAL, BRAZILIAN, CARVING = cr.SCENES


def _both(name: str, campaign: str, **inputs) -> list[dict]:
    """A UCS test and a DTT with the same inputs."""
    jobs = []
    for scene, tag in ((UCS, "ucs"), (DTT, "dtt")):
        job = f"{tag}_{name}"
        jobs.append({"description": job, "!SCRIPT": scene,
                     "OUT": f"results/{campaign}/records/{job}.json", **inputs})
    return jobs


# The accuracy/time study at the base parameters and w/d 45, on model version 2: every setting is
# run on seeds 1-3 (a single UCS scatters by 3-7 % from seed to seed, so one seed cannot tell 1 %
# apart; the same seeds in every setting make the comparison paired).  "reference" is the slowest,
# most careful loading of each test.  Every setting departs from its test's baseline, written out
# so that the table does not move with today's defaults (the baselines are the defaults this
# campaign was started from).
COST_ACCURACY_SEEDS = (1, 2, 3)
COST_ACCURACY_BASELINE = {
    "ucs": dict(DENSITY_SCALING=10, V_PLATEN=0.02, INERTIA_SCALING=1, KEEPER_STEPS=10, DT_SAFETY=0.4, DAMPING=0.5,
                STOP_FRACTION=0.8, KE_TARGET=0, WD=45, PICTURE=0),
    "dtt": dict(DENSITY_SCALING=1, V_PLATEN=0.0025, INERTIA_SCALING=1, KEEPER_STEPS=10, DT_SAFETY=0.4, DAMPING=0.5,
                STOP_FRACTION=0.8, KE_TARGET=0, WD=45, PICTURE=0),
}
# Savings not tried on the old model: the rotational inertia (the base's step is limited by
# rotation; 1.7 lets translation limit it, 1.29 times longer), a step closer to the stability limit
# (DT_SAFETY 0.48: DT_SAFETY * sqrt(1 + DAMPING) = 0.59 of analysis.model.parameters.STABILITY_LIMIT 0.6),
# and the old study's cheapest candidates (faster platens, heavier particles) re-checked with seeds.
COST_ACCURACY_SETTINGS = {
    "ucs": {
        "reference": dict(DENSITY_SCALING=1, V_PLATEN=0.01),
        "default": dict(),
        "inertia1.7": dict(INERTIA_SCALING=1.7),
        "dt0.48": dict(DT_SAFETY=0.48),
        "v0.04": dict(V_PLATEN=0.04),
        "ds100": dict(DENSITY_SCALING=100),
        "ds100_inertia1.7": dict(DENSITY_SCALING=100, INERTIA_SCALING=1.7),
        # added once seed 1 put the default 3.3 % above the reference: the next more careful step
        "v0.01": dict(V_PLATEN=0.01),
        # added once two seeds put the default 4.7 % and v0.01 2.5 % above the reference (UCS falls
        # with the platen speed times the square root of the density): steps between v0.01 and the reference
        "ds1": dict(DENSITY_SCALING=1),
        "ds1_inertia1.7": dict(DENSITY_SCALING=1, INERTIA_SCALING=1.7),
        # v0.005 (about 4 x the default's steps) was dropped unrun: ds1 is within 1 % at fewer steps
        # (about 2.9 x), so it could not be the choice
    },
    "dtt": {
        "reference": dict(V_PLATEN=0.00125),
        "default": dict(),
        "inertia1.7": dict(INERTIA_SCALING=1.7),
        "v0.005": dict(V_PLATEN=0.005),
        "v0.005_inertia1.7": dict(V_PLATEN=0.005, INERTIA_SCALING=1.7),
    },
}
# The bond keeper's period (analysis.model.flatjoint.BROKEN_BOND_UPDATE_STEPS) is a saving only if the
# broken-interface rule stays stable: probed on w/d 20 UCS tests (a 30-step period blew one up,
# kinetic energy 1900 times the platen work).
COST_ACCURACY_KEEPER_PERIODS = (5, 10, 20, 30)
COST_ACCURACY_KEEPER_WD = 20
# ... and whether the default period biases UCS: periods 2, 5, 10 on ten w/d 10 seeds (added later;
# w/d 20 with three seeds could not tell 1 % apart)
COST_ACCURACY_KEEPER_BIAS = dict(wd=10, periods=(2, 5, 10), seeds=range(1, 11))


def _settings_of_seed(scene, tag, campaign, seed, baseline, settings, **fixed) -> list[dict]:
    """One job per loading setting on ``seed``: '<tag>_<setting>_s<seed>' (analysis.studies.cost_accuracy's names)."""
    return [_job(scene, tag, f"{name}_s{seed}", campaign, **dict(baseline, **values, **fixed, SEED=seed))
            for name, values in settings.items()]


def cost_accuracy() -> list[dict]:
    jobs = []
    for period in COST_ACCURACY_KEEPER_PERIODS:
        for seed in COST_ACCURACY_SEEDS:
            jobs.append(_job(UCS, "ucs", f"wd{COST_ACCURACY_KEEPER_WD}keeper{period}_s{seed}", "cost_accuracy",
                             **dict(COST_ACCURACY_BASELINE["ucs"], WD=COST_ACCURACY_KEEPER_WD, KEEPER_STEPS=period,
                                    SEED=seed)))
    bias = COST_ACCURACY_KEEPER_BIAS
    for period in bias["periods"]:
        for seed in bias["seeds"]:
            jobs.append(_job(UCS, "ucs", f"wd{bias['wd']}keeper{period}_s{seed}", "cost_accuracy",
                             **dict(COST_ACCURACY_BASELINE["ucs"], WD=bias["wd"], KEEPER_STEPS=period, SEED=seed)))
    for seed in COST_ACCURACY_SEEDS:          # seed by seed, so that a partial campaign is paired
        for tag, scene in (("ucs", UCS), ("dtt", DTT)):
            jobs += _settings_of_seed(scene, tag, "cost_accuracy", seed, COST_ACCURACY_BASELINE[tag],
                                      COST_ACCURACY_SETTINGS[tag])
    for seed in COST_ACCURACY_SEEDS:          # settings added while the campaign ran: at the end, so
        for tag, scene in (("ucs", UCS),):    # that the line numbers of running jobs do not move
            jobs += _settings_of_seed(scene, tag, "cost_accuracy", seed, COST_ACCURACY_BASELINE[tag],
                                      COST_ACCURACY_LATE_SETTINGS[tag])
    return jobs


# added once three seeds put v0.01 1.8 % and inertia1.7 3.6 % above the reference (the default
# 4.8 %): both savings together, about 1.55 x the default's steps against ds1_inertia1.7's 2.45 x
COST_ACCURACY_LATE_SETTINGS = {"ucs": {"v0.01_inertia1.7": dict(V_PLATEN=0.01, INERTIA_SCALING=1.7)}}


# One-at-a-time levels around the Table 4 base (k* 2, E* 20 GPa, t 4 MPa, c 40 MPa, φb 35°).
# k* spans the paper's 1.4-3.6; the other ranges are ours (the paper does not state them), wide
# enough to show each trend: a factor 5 on E* and t, a factor 4 on c, 15-55° for φb.
SENSITIVITY_LEVELS = {
    "K_STAR": [1.4, 1.95, 2.5, 3.05, 3.6],
    "E_STAR": [10, 20, 30, 40, 50],
    "T_BOND": [2, 4, 6, 8, 10],
    "C_BOND": [20, 30, 40, 60, 80],
    "PHI_B": [15, 25, 35, 45, 55],
}
SENSITIVITY_BASE = {"K_STAR": 2, "E_STAR": 20, "T_BOND": 4, "C_BOND": 40, "PHI_B": 35}


def sensitivity_settings(levels_of: dict = None) -> dict:
    """Setting name -> micro-parameters; the base, shared by every parameter's sweep, once."""
    settings = {"base": dict(SENSITIVITY_BASE)}
    for name, levels in (levels_of or SENSITIVITY_LEVELS).items():
        for level in levels:
            if level != SENSITIVITY_BASE[name]:
                settings[f"{name}={level:g}"] = dict(SENSITIVITY_BASE, **{name: level})
    return settings


# The sensitivity, its fixed-speed twin, the w/d sweep's seeds 2-10 and the BTS/TS study's DTTs and
# Brazilian seeds 2-3 draw no failure picture: no analysis reads them (the sweep's seed 1 keeps one, a
# row of failure modes across the ratios; the BTS/TS study's seed 1 one split disc per point), and a
# job without one is served by a record of the same run with or without one (analysis.campaign.
# record_reuse: the sensitivity's base and the sweep's w/d 45 seeds 2 and 3 are cost_accuracy's runs).
# The sweep's first 20 records were made with pictures and keep them.
STUDY_PICTURE = 0


def sensitivity(wd: float = 45, levels_of: dict = None, campaign: str = "sensitivity") -> list[dict]:
    jobs = []
    for name, micro in sensitivity_settings(levels_of).items():
        jobs += _both(name, campaign, WD=wd, **micro, PICTURE=STUDY_PICTURE)
    return jobs


# The sensitivity jobs whose loading speed the rate scaling changes, run at the fixed base speed
# (RATE_SCALED=0): they show how much of a trend is the loading rate (the report sets both side by
# side).  Plus slow references (half the base speed, fixed) where the two rules disagree most for UCS.
RATE_SWEPT = {"ucs": ("E_STAR", "C_BOND", "T_BOND"), "dtt": ("E_STAR", "T_BOND")}
RATE_REFERENCES = {"ucs_C_BOND=60_slow": dict(C_BOND=60), "ucs_C_BOND=80_slow": dict(C_BOND=80)}


def sensitivity_fixed_speed(wd: float = 45, levels_of: dict = None,
                            campaign: str = "sensitivity_fixed_speed") -> list[dict]:
    from analysis.lab import loading
    from analysis.model import parameters
    levels_of = levels_of or SENSITIVITY_LEVELS
    jobs = []
    for (tag, swept), scene in zip(RATE_SWEPT.items(), (UCS, DTT)):
        for name in swept:
            for level in levels_of[name]:
                micro = dict(SENSITIVITY_BASE, **{name: level})
                inputs = dict(parameters.defaults(tag), **micro)
                if level == SENSITIVITY_BASE[name] or \
                        loading.platen_speed(tag, inputs) == loading.platen_speed(tag, dict(inputs, RATE_SCALED=0)):
                    continue
                job = f"{tag}_{name}={level:g}"
                jobs.append({"description": job, "!SCRIPT": scene, "OUT": f"results/{campaign}/records/{job}.json",
                             "WD": wd, **micro, "RATE_SCALED": 0, "PICTURE": STUDY_PICTURE})
    slow = 0.5 * parameters.defaults("ucs")["V_PLATEN"]      # half the base speed, fixed
    for job, change in RATE_REFERENCES.items():
        jobs.append({"description": job, "!SCRIPT": UCS, "OUT": f"results/{campaign}/records/{job}.json",
                     "WD": wd, **dict(SENSITIVITY_BASE, **change), "RATE_SCALED": 0, "V_PLATEN": slow,
                     "PICTURE": STUDY_PICTURE})
    return jobs


# w/d sweep (Section 3.1.4): 11 ratios from 5 to 60, 10 seeds each, UCS tests at the base.
WD_SWEEP_RATIOS = [5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 60]
WD_SWEEP_SEEDS = list(range(1, 11))


# The paper's fixed installation gap (g0 = 1e-4 m, G0_RATIO = 0) beside the default g0 = R̄/6, on
# the same seeds, at ratios where the two differ by a factor 1.5-4.5 (they coincide at w/d 45).
WD_SWEEP_FIXED_G0_RATIOS = [10, 20, 30]
WD_SWEEP_FIXED_G0_SEEDS = [1, 2, 3]


def wd_sweep(ratios=WD_SWEEP_RATIOS, seeds=WD_SWEEP_SEEDS, campaign: str = "wd_sweep",
             fixed_ratios=WD_SWEEP_FIXED_G0_RATIOS, fixed_seeds=WD_SWEEP_FIXED_G0_SEEDS) -> list[dict]:
    jobs = []
    for wd in ratios:
        for seed in seeds:
            job = f"ucs_wd{wd:g}_seed{seed}"
            jobs.append({"description": job, "!SCRIPT": UCS, "OUT": f"results/{campaign}/records/{job}.json",
                         "WD": wd, "SEED": seed, "PICTURE": 1 if seed == 1 else STUDY_PICTURE})
    for wd in fixed_ratios:
        for seed in fixed_seeds:
            job = f"ucs_wd{wd:g}_seed{seed}_fixedg0"
            jobs.append({"description": job, "!SCRIPT": UCS, "OUT": f"results/{campaign}/records/{job}.json",
                         "WD": wd, "SEED": seed, "G0_RATIO": 0, "G0": 1e-4, "PICTURE": STUDY_PICTURE})
    return jobs


# Regression campaign (Section 4): scrambled Sobol points, seeded, over ranges that cover real rocks
# (ν 0.10-0.35 needs k* about 1.3-7 by Eq 15; E up to 80 GPa; TS 0.5-25 MPa; UCS 15-250 MPa).
# t is sampled through t/c so that the strength ratio stays rock-like (the paper's Table 7 has
# t/c 0.15-0.53).  Sobol rather than a Latin hypercube: the campaign takes several sessions, and
# every prefix of a Sobol sequence is itself space-filling (centred L2 discrepancy of the first
# 16 / 32 / 90 of 90 points: Sobol 0.025 / 0.0077 / 0.0020, LHS 0.070 / 0.024 / 0.0040), so a fit
# on the sets finished so far already spans the ranges.
REGRESSION_SEED = 2018
REGRESSION_RANGES = {"K_STAR": (1.2, 8.0, "log"), "E_STAR": (5.0, 90.0, "lin"), "C_BOND": (15.0, 120.0, "lin"),
                     "T_OVER_C": (0.05, 0.5, "lin"), "PHI_B": (15.0, 55.0, "lin")}
# 32 = 2^5 sets, a balanced Sobol design: on the last complete campaign (model version 2's 64 sets
# and supplement, which version 3 matches in E, nu and TS and within 1 % in UCS), the first 32 and
# the supplement keep every term of the full fit and every coefficient inside its 95 % intervals,
# with leave-one-out errors within 0.5 points (UCS 3.98 % against 3.65 %; `make regression-design`,
# results/regression_design/).  Model versions 1 and 2 ran 90 and 64 sets; on version 1's runs the
# same rule asks for 56, held back by nu's very narrow intervals (`make regression-design OLD=b497748`;
# docs/cost.md).  The 32 sets saved are about 15 core-hours.
MAIN_SETS = 32
# Sobol sets past the first 32 that had run on model version 3 when the design was cut (the runner
# takes the longest first): kept, since they cost nothing more and add points to the fit
RUN_BEFORE_THE_CUT = (42, 45, 53, 57)
# the supplement keeps the names it had in the 90-set design, so that records of the same
# parameters compare set by set across model versions
SUPPLEMENT_FIRST = 90
# Weak rocks: UCS/c is 1.5-3, so UCS 15-25 MPa (coal's 22.3) needs c of 5-15 MPa, below the main
# design's 15 (a provisional fit put coal's first guess at c 11.8 MPa).  A supplement of its own
# Sobol sequence covers c 5-15 MPa, the other ranges unchanged; at 10 sets over 10 MPa its density
# in c matches the main design's 90 over 105 MPa, so the union is close to uniform over 5-120 MPa.
SUPPLEMENT_SETS = 10
SUPPLEMENT_SEED = 2019
SUPPLEMENT_RANGES = dict(REGRESSION_RANGES, C_BOND=(5.0, 15.0, "lin"))
REGRESSION_SETS = MAIN_SETS + len(RUN_BEFORE_THE_CUT) + SUPPLEMENT_SETS


def regression_sets(n=MAIN_SETS, seed=REGRESSION_SEED, ranges=REGRESSION_RANGES) -> list[dict]:
    from scipy.stats import qmc
    m = max(1, int(np.ceil(np.log2(n))))
    unit = qmc.Sobol(d=len(ranges), scramble=True, seed=seed).random_base2(m)[:n]
    sets = []
    for row in unit:
        p = {}
        for u, (name, (lo, hi, scale)) in zip(row, ranges.items()):
            p[name] = float(np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))) if scale == "log" else lo + u * (hi - lo)
        p["T_BOND"] = p.pop("T_OVER_C") * p["C_BOND"]
        sets.append({k: round(v, 4) for k, v in p.items()})
    return sets


def regression(wd: float = 45) -> list[dict]:
    """The main design (set000-set031, and the sets RUN_BEFORE_THE_CUT), then the weak-rock
    supplement (set090-set099)."""
    named = list(enumerate(regression_sets()))
    longer = regression_sets(max(RUN_BEFORE_THE_CUT) + 1)
    named += [(i, longer[i]) for i in RUN_BEFORE_THE_CUT]
    named += [(SUPPLEMENT_FIRST + i, micro) for i, micro in
              enumerate(regression_sets(SUPPLEMENT_SETS, SUPPLEMENT_SEED, SUPPLEMENT_RANGES))]
    jobs = []
    for i, micro in named:
        jobs += _both(f"set{i:03d}", "regression", WD=wd, **micro)
    return jobs


def _job(scene: str, tag: str, name: str, campaign: str, **inputs) -> dict:
    job = f"{tag}_{name}"
    return {"description": job, "!SCRIPT": scene, "OUT": f"results/{campaign}/records/{job}.json", **inputs}


# The stop rule (issue: a peak that is really the peak): tests run by the default rule and the
# same tests followed down to half their peak (POST_PEAK=0.5).  The w/d 10 specimens are where
# pre-peak dips happen (with g0 = R/6 and with the fixed 1e-4 m); three w/d 45 curves followed to
# half the peak tell what each candidate rule costs at the study's resolution.
STOP_RULE_SEEDS = range(1, 11)
STOP_RULE_WD45_SEEDS = range(1, 4)


def stop_rule() -> list[dict]:
    jobs = []
    for seed in STOP_RULE_SEEDS:
        for scene, tag in ((UCS, "ucs"), (DTT, "dtt")):
            jobs.append(_job(scene, tag, f"wd10_seed{seed}", "stop_rule", WD=10, SEED=seed, PICTURE=0))
            jobs.append(_job(scene, tag, f"wd10_seed{seed}_half", "stop_rule", WD=10, SEED=seed, POST_PEAK=0.5,
                             PICTURE=0))
    for seed in STOP_RULE_WD45_SEEDS:
        jobs.append(_job(UCS, "ucs", f"wd45_seed{seed}_half", "stop_rule", WD=45, SEED=seed, POST_PEAK=0.5))
    # appended: w/d 10 specimens with the paper's fixed gap (fewer bonds per particle) dip more
    # before their peak; a rule must be right on them too
    for seed in STOP_RULE_SEEDS:
        jobs.append(_job(UCS, "ucs", f"wd10_seed{seed}_fixedg0_half", "stop_rule", WD=10, SEED=seed, G0_RATIO=0,
                         G0=1e-4, POST_PEAK=0.5, PICTURE=0))
    return jobs


# The model change at the Table 4 base, w/d 45, three seeds: the new model's UCS tests and DTTs,
# set beside the old model's records (results/model_change/old_records/, run before the change).
MODEL_CHANGE_SEEDS = range(1, 4)


def model_change() -> list[dict]:
    jobs = []
    for seed in MODEL_CHANGE_SEEDS:
        jobs += _both(f"wd45_seed{seed}", "model_change", WD=45, SEED=seed)
    return jobs


# The installation-gap rule: a fixed g0 = 1e-4 m (the paper's; G0_RATIO=0) against g0 = R̄/6
# (the default; the same gap at w/d 45), at w/d 20 and 30, three seeds each; w/d 45 is the
# model_change campaign's (both rules coincide there).
G0_RULE_WDS = (20, 30)
G0_RULE_SEEDS = range(1, 4)


def g0_rule() -> list[dict]:
    jobs = []
    for wd in G0_RULE_WDS:
        for seed in G0_RULE_SEEDS:
            jobs.append(_job(UCS, "ucs", f"wd{wd}_seed{seed}_ratio", "g0_rule", WD=wd, SEED=seed, PICTURE=0))
            jobs.append(_job(UCS, "ucs", f"wd{wd}_seed{seed}_fixed", "g0_rule", WD=wd, SEED=seed, G0_RATIO=0,
                             G0=1e-4, PICTURE=0))
    return jobs


# Confined compression, what accuracy costs (issue: confined compression): at the highest confinement of
# the base's envelope (σ3 = 35 MPa, half the base UCS), where the test runs longest, seeds 1-3.  At
# the real density (the UCS default) a confined test near UCS/2 takes about nine times a UCS test's
# steps (calibrated granite at w/d 15: 10.8 times at σ3 = 0.55 UCS, its peak re-hardened to 2.4 %
# strain; on model version 3 the base takes 5.2 times), so the loading settings are compared at w/d 20
# (about 10 core-min a default run), where
# the same seed's specimen under every setting makes the comparison paired; the loading's rate
# error depends on the platen speed against the specimen's wave transit, which w/d leaves alone.
# The settings are relative to the confined test's defaults (the UCS test's,
# analysis.model.parameters.TEST_DEFAULTS): the reference loads at half their speed, two faster
# settings at 2 and 4 times it, and ten times the density; the rotational inertia is not scaled
# (the UCS study found it moves the strength by itself).  The other boundary (rigid servo walls) is
# measured against the default pressure at σ3 = 10 MPa.  And whether the envelope campaigns may run
# at w/d 20 (a third of w/d 30's cost, a ninth of w/d 45's): the default at w/d 30 on the same seeds
# ('resolution_wd30', other specimens, so an unpaired comparison).
BIAXIAL_COST_SIGMA3 = 35.0
BIAXIAL_COST_SEEDS = (1, 2, 3)
BIAXIAL_COST_WD = 20
BIAXIAL_RESOLUTION_WD = 30


# The baseline written out, as the cost/accuracy campaign's: the confined defaults this campaign was
# started from (model version 3), so that its table, and its records, do not move when its choice
# changes the defaults.  Half, twice and four times the default speed, ten times its density (the
# UCS test's earlier loading: whether confinement tolerates it decides what an envelope costs), and
# the UCS test's rotational inertia scaling (about a fifth fewer steps); the reference runs at the
# real inertia.
BIAXIAL_COST_BASELINE = dict(DENSITY_SCALING=1.0, V_PLATEN=0.02, INERTIA_SCALING=1.0, DT_SAFETY=0.4, DAMPING=0.5,
                             STOP_FRACTION=0.8, WD=BIAXIAL_COST_WD, MAX_STRAIN=0.08, PICTURE=0)
BIAXIAL_COST_SETTINGS = {"reference": dict(V_PLATEN=0.01, INERTIA_SCALING=1.0), "default": dict(),
                         "v0.04": dict(V_PLATEN=0.04), "v0.08": dict(V_PLATEN=0.08),
                         "ds10": dict(DENSITY_SCALING=10.0), "inertia1.7": dict(INERTIA_SCALING=1.7)}


def biaxial_cost() -> list[dict]:
    baseline = BIAXIAL_COST_BASELINE
    jobs = []
    for seed in BIAXIAL_COST_SEEDS:
        jobs += _settings_of_seed(BIAXIAL, "biaxial", "biaxial_cost", seed, baseline,
                                  BIAXIAL_COST_SETTINGS, SIGMA3=BIAXIAL_COST_SIGMA3)
        for rigid in (0, 1):
            jobs.append(_job(BIAXIAL, "sides", f"{'walls' if rigid else 'pressure'}_s{seed}", "biaxial_cost",
                             **dict(baseline, SIGMA3=10.0, RIGID_SIDES=rigid, SEED=seed)))
        jobs.append(_job(BIAXIAL, "resolution", f"wd{BIAXIAL_RESOLUTION_WD}_s{seed}", "biaxial_cost",
                         **dict(baseline, WD=BIAXIAL_RESOLUTION_WD, SIGMA3=BIAXIAL_COST_SIGMA3, SEED=seed)))
    return jobs


# What controls the envelope (issue: confined compression): φb and μ swept at the Table 4 base, and
# broken interfaces without their rotation limit, each at the same four confinements (0 to about
# half the base UCS), three seeds, at w/d 20 (biaxial_cost's; a trend study, so it stays at 20 even
# if envelope_resolution moves the envelopes' own w/d, parameters.ENVELOPE_WD).
ENVELOPE_SWEEP_SIGMA3 = (0.0, 12.0, 24.0, 36.0)
ENVELOPE_SWEEP_SEEDS = (1, 2, 3)
ENVELOPE_SWEEP_WD = 20.0
# ten points (120 runs, some 12 core-hours at w/d 20: the σ3 = 36 MPa runs fail at 2-4 % strain).  A
# point of k* and two of t/c (0.2 and 0.4 against the base's 0.1: the version-1 calibrations put
# granite at 0.22 and the sandstone at 0.38) let the calibration's m_i relationship (issue 18) test
# those groups too, over the two envelope targets' range: Hoek's m_i follows UCS/TS for many rocks,
# so t/c may set it as much as φb does.
ENVELOPE_SWEEP_POINTS = {
    "base": dict(),
    "phib0": dict(PHI_B=0), "phib15": dict(PHI_B=15), "phib60": dict(PHI_B=60),
    "mu0.1": dict(MU=0.1), "mu1": dict(MU=1.0),
    "k3.5": dict(K_STAR=3.5), "t8": dict(T_BOND=8), "t16": dict(T_BOND=16),
    "norolling": dict(BROKEN_ROLLING=0),
}


def envelope_sweep() -> list[dict]:
    jobs = []
    for point, micro in ENVELOPE_SWEEP_POINTS.items():
        for s3 in ENVELOPE_SWEEP_SIGMA3:
            for seed in ENVELOPE_SWEEP_SEEDS:
                jobs.append(_job(BIAXIAL, "biaxial", f"{point}_s3-{s3:g}_seed{seed}", "envelope_sweep",
                                 **micro, WD=ENVELOPE_SWEEP_WD, SIGMA3=s3, SEED=seed,
                                 MAX_STRAIN=parameters.ENVELOPE_MAX_STRAIN,
                                 PICTURE=1 if seed == 1 else 0))
    return jobs


# Whether the envelopes' w/d resolves the confined strength: the base at the sweep's top confinement
# at w/d 20, 30 and 45 (the calibrations' w/d), the current loading defaults.  On biaxial_cost's
# real-inertia runs w/d 30 gave σ1 +11.0 ± 6.2 % over w/d 20: within two standard errors, yet large,
# and the top confinement is where a re-hardening peak forms at a few % strain.  Six seeds at w/d 20
# (three are the envelope sweep's base runs, copied, not run again; three more cost some 6 min each)
# and three at w/d 30 (about 30 min each); the w/d 20 unconfined runs (the sweep's too) give the σci
# that turns a change of σ1 into one of m_i.  w/d 45 has one seed: its first two runs (planned at 70
# min from the w/d 20 rate scaled by (w/d)³) took over two hours each, the cost of a step doubling as
# half the bonds broke, and seed 2 re-hardened past 3 % strain without meeting the stop rule before
# the session's end (stopped, no record: docs/confined_compression.md).  A run that long cannot be
# scheduled inside a session's stop window here, so seed 1 alone stands for w/d 45, compared with
# w/d 20's scatter (envelope_resolution.single_run_se) and pooled with w/d 30.
ENVELOPE_RESOLUTION_SIGMA3 = max(ENVELOPE_SWEEP_SIGMA3)
ENVELOPE_RESOLUTION_SEEDS = {20.0: (1, 2, 3, 4, 5, 6), 30.0: (1, 2, 3), 45.0: (1,)}
ENVELOPE_RESOLUTION_UNCONFINED_SEEDS = (1, 2, 3)


def envelope_resolution() -> list[dict]:
    def job(wd, sigma3, seed):
        return _job(BIAXIAL, "biaxial", f"wd{wd:g}_s3-{sigma3:g}_seed{seed}", "envelope_resolution", WD=wd,
                    SIGMA3=sigma3, SEED=seed, MAX_STRAIN=parameters.ENVELOPE_MAX_STRAIN, PICTURE=1 if seed == 1 else 0)
    wd0 = min(ENVELOPE_RESOLUTION_SEEDS)
    return ([job(wd0, 0.0, seed) for seed in ENVELOPE_RESOLUTION_UNCONFINED_SEEDS]
            + [job(wd, ENVELOPE_RESOLUTION_SIGMA3, seed) for wd, seeds in ENVELOPE_RESOLUTION_SEEDS.items() for seed in seeds])


# The Brazilian test (issue: Brazilian test): its loading, at the base, w/d 45, seeds 1-3 ...
BRAZILIAN_RATE_SEEDS = (1, 2, 3)
BRAZILIAN_RATE_BASELINE = dict(DENSITY_SCALING=10, V_PLATEN=0.005, INERTIA_SCALING=1, DT_SAFETY=0.4, DAMPING=0.5,
                               STOP_FRACTION=0.95, WD=45, PICTURE=0)
BRAZILIAN_RATE_SETTINGS = {
    "reference": dict(DENSITY_SCALING=1, V_PLATEN=0.00125),
    "default": dict(),
    "ds1": dict(DENSITY_SCALING=1, V_PLATEN=0.0025),
    "v0.01": dict(V_PLATEN=0.01),
    "v0.0025": dict(V_PLATEN=0.0025),
    # model version 3: the UCS test's rotational inertia scaling on the chosen loading (a fifth fewer steps)
    "ds1_inertia1.7": dict(DENSITY_SCALING=1, V_PLATEN=0.0025, INERTIA_SCALING=1.7),
}


def brazilian_rate() -> list[dict]:
    return [job for seed in BRAZILIAN_RATE_SEEDS
            for job in _settings_of_seed(BRAZILIAN, "brazilian", "brazilian_rate", seed, BRAZILIAN_RATE_BASELINE,
                                         BRAZILIAN_RATE_SETTINGS)]


# ... and BTS against direct tension: a Brazilian test and a DTT per point, at the base and a few points
# each of k*, t/c (through t) and φb, three seeds, w/d 45 (the five rocks come from `make bts-rocks`).
BTS_RATIO_SEEDS = (1, 2, 3)
BTS_RATIO_POINTS = {
    "base": dict(), "k1.5": dict(K_STAR=1.5), "k3.5": dict(K_STAR=3.5),
    "t2": dict(T_BOND=2), "t8": dict(T_BOND=8), "phib15": dict(PHI_B=15), "phib55": dict(PHI_B=55),
}


def bts_ratio() -> list[dict]:
    jobs = []
    for point, micro in BTS_RATIO_POINTS.items():
        for seed in BTS_RATIO_SEEDS:
            # a picture of each point's split disc (seed 1); none of the DTTs (nothing reads them), so
            # that they and the others share runs with the sensitivity and cost_accuracy (record_reuse)
            jobs.append(_job(BRAZILIAN, "brazilian", f"{point}_seed{seed}", "bts_ratio", **micro, SEED=seed, WD=45,
                             PICTURE=1 if seed == 1 else STUDY_PICTURE))
            jobs.append(_job(DTT, "dtt", f"{point}_seed{seed}", "bts_ratio", **micro, SEED=seed, WD=45,
                             PICTURE=STUDY_PICTURE))
    return jobs


# Carved against walled specimens (issue: specimens of any outline): packing statistics only, at
# the resolutions of the tests (w/d 10, 20) and of the studies (45), three seeds each
CARVING_WD = (10, 20, 45)
CARVING_SEEDS = (1, 2, 3)


CARVING_UCS_WD = 45


def carving() -> list[dict]:
    # appended: UCS tests of the carved rectangle (capped ends) at the studies' resolution; their
    # walled twins are the accuracy/time study's runs at the loading defaults
    return [_job(CARVING, "carving", f"wd{wd}_seed{seed}", "carving", WD=wd, SEED=seed)
            for wd in CARVING_WD for seed in CARVING_SEEDS] + \
        [_job(UCS, "ucs", f"carved_wd{CARVING_UCS_WD}_seed{seed}", "carving", WD=CARVING_UCS_WD, SEED=seed, CARVED=1)
         for seed in CARVING_SEEDS]


CAMPAIGNS = {
    "carving": (carving, "A 54 x 108 mm rectangle carved from a block against the specimen packed in its walls: "
                "packing statistics, w/d 10/20/45 x seeds 1-3; UCS of the carved rectangle, w/d 45 x seeds 1-3"),
    "cost_accuracy": (cost_accuracy, "Accuracy against time at the base parameters, w/d 45 (issue: cost-accuracy)"),
    "sensitivity": (sensitivity, "One-at-a-time sensitivity around Table 4, w/d 45: a UCS test and a DTT per setting"),
    "sensitivity_fixed_speed": (sensitivity_fixed_speed, "The sensitivity sweeps whose loading speed the rate scaling "
                                "changes, at the fixed base speed (RATE_SCALED=0), w/d 45"),
    "regression": (regression, "Regression campaign: 32 scrambled-Sobol sets (and sets 042, 045, 053, 057 of the "
                   "sequence, run before the design was cut from 64), a 10-set weak-rock supplement (c 5-15 MPa), "
                   "a UCS test and a DTT each, w/d 45"),
    "wd_sweep": (wd_sweep, "w/d sweep: 11 ratios from 5 to 60, 10 seeds each, UCS at the Table 4 base"),
    "stop_rule": (stop_rule, "Stop rule: w/d 10 tests by the default rule and followed to half their peak, "
                  "three w/d 45 UCS curves followed to half their peak"),
    "model_change": (model_change, "The corrected model at the Table 4 base, w/d 45, seeds 1-3 (UCS + DTT)"),
    "g0_rule": (g0_rule, "Installation gap: g0 = R/6 against a fixed 1e-4 m at w/d 20 and 30, seeds 1-3"),
    "biaxial_cost": (biaxial_cost, "Confined compression, accuracy against time at sigma3 = 35 MPa (base, w/d 20, "
                     "seeds 1-3), the two side boundaries at sigma3 = 10 MPa, and the default at w/d 30"),
    "brazilian_rate": (brazilian_rate, "Brazilian test, accuracy against time at the base (w/d 45, seeds 1-3)"),
    "bts_ratio": (bts_ratio, "BTS against direct tension: a Brazilian test and a DTT per point (base, k*, t, phi_b), "
                  "seeds 1-3, w/d 45"),
    "envelope_sweep": (envelope_sweep, "What controls the envelope: phi_b, mu, k*, t/c and the broken interfaces' "
                       f"rotation limit around the base, four confinements x three seeds, w/d {ENVELOPE_SWEEP_WD:g}"),
    "envelope_resolution": (envelope_resolution, "Whether the envelopes' w/d resolves the confined strength: the base "
                            f"at sigma3 = {ENVELOPE_RESOLUTION_SIGMA3:g} MPa, w/d 20 (seeds 1-6), 30 (seeds 1-3) and 45 (seed 1), "
                            "and unconfined at w/d 20 (seeds 1-3)"),
}


def main(argv) -> int:
    for name in argv or CAMPAIGNS:
        if name not in CAMPAIGNS:
            print(f"error: unknown campaign {name}; known: {', '.join(CAMPAIGNS)}", file=sys.stderr)
            return 2
        make, comment = CAMPAIGNS[name]
        path = os.path.join(cr.REPO, "campaigns", name + ".table")
        cr.write_table(path, make(), comment=comment)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
