"""The whole study on the current model in dependency order, resumable and aware of a stop (`make study`).

    /usr/bin/python3 -m analysis.campaign.whole_study [FINISH_BY=HH:MM] [JOBS=2] [PLAN=1] [KEEP_DEFAULTS=1] [EXECUTOR=...]

Every committed result comes from a campaign or a calibration, and several wait on others: the
five calibrations on the regression's fit (Eqs 15-20), the envelope calibrations (issue 18) on the
envelope sweep's m_i relationship, a rock's envelope on the rock's final calibration, its
Brazilian tests on its calibration of the moment. One call runs, in the order of ``STEPS``, every step whose inputs are complete on the
current model version, and looks again at what is complete after each step, so that a step that
becomes ready (the regression fitted once its last run ends) runs in the same call. A step whose
inputs are not complete is left for a later call; every step is resumable (campaigns skip their
finished jobs, calibrations their finished runs), so calling again goes on where the last call
stopped.

The loading defaults come first: every record after them depends on them, so on a new model
version ``make cost-accuracy`` re-checks them (its campaign, the calibration path filling the cores
beside its last jobs, then its analysis) before anything else. If its chosen settings
(``results/cost_accuracy/chosen.json``, of the current model) are the scenes' defaults
(``analysis/model/parameters.py``), the study goes on; if not, every step that runs lab tests waits,
and the study names each difference: change the defaults (the records and results that a changed
default affects are stale and run again: ``records.stale_inputs``, ``records.current``), or pass
``KEEP_DEFAULTS=1`` to go on with them (for a difference inside the study's resolution, say).
The confined and Brazilian tests' loadings are re-checked by campaigns of their own
(``SCENE_CHECKS``: ``make biaxial-cost`` at σ3 = 35 MPa, ``make brazilian-rate``): every step that
runs such tests (the envelope sweep and the rocks' envelopes; the BTS ratio, the Brazilian
calibration and the rocks' Brazilian tests) waits for its scene's chosen settings to be that
scene's defaults, as every lab test waits for the UCS and DTT ones; until then these campaigns
fill the cores in the envelope sweep's place.
The envelopes' w/d (``parameters.ENVELOPE_WD``) is checked by a campaign of its own, run with the
envelope sweep (``make envelope-resolution``: the base at σ3 = 36 MPa, w/d 20, 30 and 45): the sweep's
fit (the envelope calibrations' first guess) and every rock's envelope wait until its chosen w/d is
``ENVELOPE_WD`` (``KEEP_DEFAULTS=1`` goes on with it).
The base tests (``make ucs``, ``make dtt``: README's Table 4 base) run again whenever either
record is not of the current model and loading. Then the calibration path (the regression, the w/d sweep and the envelope sweep, or the scenes'
re-checks before it, filling the cores), then the calibrations and what is measured on the calibrated
rocks, then the other campaigns (the sensitivity among them), then the analyses of every complete
campaign, ``make findings`` and README's results block. A rock with an m_i in
``campaigns/rocks.csv`` is calibrated on the four properties first (φb = 35°, as the paper) and
again with its envelope once the m_i relationship is fitted; its envelope waits for that second
calibration, so that it is measured once, on the micro-parameters that stay. Its Brazilian tests
(short) do not wait: they run on the first calibration and again on the second.

Locally the steps run in two lanes at once (``run_lanes``): the rocks' steps, and the campaigns'
steps with the analyses, sharing JOBS cores (core_slots) with the rocks' runs first, so that a core
the rocks leave (a calibration's last UCS test alone) runs campaign jobs; on SLURM one step after
the other (``run_study``).

FINISH_BY (HH:MM or epoch seconds): no step starts after it, and each step gets it (the pools
order their jobs for it, calibrations start no run that would not end before it). A step stopped
for it before it (a calibration whose next runs do not fit) does not end the call: the steps after
it use the time left. The call ends with status 3 when the deadline stopped it with work left, 1
when a step failed (the others whose inputs are complete still run), 0 when nothing is left.
PLAN=1 prints the steps ready now, what each of the others waits for and the core-hours left (the
campaigns', and roughly the rocks' steps: ``rock_steps_estimate``), and runs nothing.
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

from analysis import command_line
from analysis.calibration import calibrate_rock
from analysis.campaign import campaign_runner as cr, core_slots, records

REPO = records.REPO
DEADLINE_EXIT = command_line.DEADLINE_EXIT
# the loading defaults' re-check: its chosen settings decide every later record's loading
DEFAULTS_CAMPAIGN = "cost_accuracy"
DEFAULTS_CHOSEN = os.path.join("results", "cost_accuracy", "chosen.json")
DEFAULTS_TESTS = ("ucs", "dtt")
# the confined and Brazilian tests' own re-checks of their loading (campaign: its test, its make
# target): a record of such a test waits for its scene's check, the other records do not; the confined
# check runs at the envelopes' w/d, so no check compares WD
CONFINED_CAMPAIGN, BRAZILIAN_CAMPAIGN = "biaxial_cost", "brazilian_rate"
SCENE_CHECKS = {CONFINED_CAMPAIGN: ("biaxial", "biaxial-cost"), BRAZILIAN_CAMPAIGN: ("brazilian", "brazilian-rate")}
SCENE_NAMES = {"biaxial": "confined", "brazilian": "Brazilian"}
# the campaigns that run a checked scene's tests
NEEDS_CHECK = {"envelope_sweep": CONFINED_CAMPAIGN, "envelope_resolution": CONFINED_CAMPAIGN, "bts_ratio": BRAZILIAN_CAMPAIGN}
# the calibration path: the regression, whose fit every calibration starts from (the paper runs its
# sensitivity study first, but nothing here reads it: it runs with the other campaigns, so that the
# calibrated rocks, and all that is measured on them, come about 19 core-hours sooner)
FIRST = ("regression",)
# the envelope calibrations' path (issue 18)
ENVELOPE_SWEEP = "envelope_sweep"
# whether the envelopes' w/d resolves the confined strength: its chosen w/d must be
# parameters.ENVELOPE_WD before the envelope relationship is fitted and any rock's envelope runs
ENVELOPE_RESOLUTION = "envelope_resolution"
ENVELOPE_RESOLUTION_CHOSEN = os.path.join("results", ENVELOPE_RESOLUTION, "chosen.json")
# BTS against direct tension (issue 19): short runs, in the envelopes' pool between the resolution check
# and the sweep, so that the Brazilian studies do not wait for the sweep and every other campaign
BTS_RATIO = "bts_ratio"
ENVELOPE_POOL = (ENVELOPE_RESOLUTION, BTS_RATIO, ENVELOPE_SWEEP)
# the sweep's m_i relationship, the envelope calibrations' first guess (calibrate_rock.ENVELOPE_FITS)
ENVELOPE_FIT = os.path.relpath(calibrate_rock.ENVELOPE_FITS["m_i"], REPO)
# campaigns that fill the cores beside the first ones, near a stop or beside their last jobs
FILL = (ENVELOPE_SWEEP, "wd_sweep")
# everything else, in the order a core takes their jobs: the outlines' check (issue 19), the
# sensitivity (Table 5, Fig 8), the size effect and the studies behind the defaults and the model
LAST = ("carving", "sensitivity", "sensitivity_fixed_speed", "wd_sweep", "model_change",
        "stop_rule", "g0_rule")
# every campaign of the study
CAMPAIGNS = tuple(sorted({DEFAULTS_CAMPAIGN, *SCENE_CHECKS, *FIRST, *FILL, *LAST, *ENVELOPE_POOL}))
# the make target that analyses each campaign (sensitivity's two tables share one)
ANALYSIS = {"sensitivity": ("sensitivity", "sensitivity_fixed_speed"), "regression": ("regression",),
            "envelope-sweep": (ENVELOPE_SWEEP,), "envelope-resolution": (ENVELOPE_RESOLUTION,), "wd-sweep": ("wd_sweep",), "cost-accuracy": ("cost_accuracy",),
            "biaxial-cost": ("biaxial_cost",), "brazilian-rate": ("brazilian_rate",), "bts-ratio": ("bts_ratio",),
            "model-change": ("model_change",), "stop-rule": ("stop_rule",), "g0-rule": ("g0_rule",),
            "carving": ("carving",)}
# the analyses the plan takes before the pools (the envelope sweep's, gated, comes right after them)
EARLY_ANALYSES = ("sensitivity", "regression", "envelope-resolution", "bts-ratio")
# the single base tests README's results block shows (Table 4 base, w/d 45, seed 1): their make
# targets and records
BASE_TESTS = {"ucs": os.path.join("results", "ucs", "ucs_wd45_seed1.json"),
              "dtt": os.path.join("results", "dtt", "dtt_wd45_seed1.json")}
# the rock calibrated to a Brazilian strength (issue 19: granite's 13 MPa read as a BTS), on the four
# properties only: what it shows is the tensile test's part
BRAZILIAN_ROCK = "granite"
PASSED = ("JOBS", "EXECUTOR", "PARTITION", "ACCOUNT", "TIME", "CPUS_PER_TASK", "SBATCH_ARGS")


class WholeStudyError(ValueError):
    """Bad input (refused before anything runs)."""


@dataclass
class Rock:
    name: str
    m_i: bool               # the rock table gives an m_i: calibrated with its envelope once it can be
    calibrated: bool        # results/calibration/<name>.json of the current model version
    envelope: bool          # ... and calibrated with the envelope target
    micro: str = ""         # its micro-parameters (a rock recalibrated is measured again)
    enveloped: str = ""     # the micro-parameters of its current envelope (results/envelope/<name>.json)


@dataclass
class State:
    """What is complete on the current model version: the campaigns, the rocks' calibrations."""
    complete: dict                      # campaign -> every job has its record
    rocks: list = field(default_factory=list)
    brazilian: bool = False             # BRAZILIAN_ROCK's Brazilian calibration
    # the loading defaults' re-check (defaults_check): None before it, else its differences ([]: none)
    defaults: list | None = field(default_factory=list)
    keep_defaults: bool = False         # KEEP_DEFAULTS=1: go on although the re-check differs
    # the scenes' re-checks (SCENE_CHECKS campaign -> as ``defaults``; a campaign left out is confirmed)
    checks: dict = field(default_factory=dict)
    base: bool = True       # the base tests (BASE_TESTS) are of the current model and loading
    # the envelopes' w/d check (envelope_wd_check): None before it, [] confirmed, else what differs
    envelope_wd: list | None = field(default_factory=list)
    fitted: bool = False    # the envelope sweep's m_i relationship is written (make envelope-sweep)

    def defaults_confirmed(self) -> bool:
        return self.defaults is not None and (not self.defaults or self.keep_defaults)

    def checked(self, campaign: str) -> bool:
        """The scene that ``campaign`` re-checks runs at its confirmed defaults."""
        differs = self.checks.get(campaign, [])
        return differs is not None and (not differs or self.keep_defaults)

    def envelope_wd_confirmed(self) -> bool:
        """The envelopes run at the w/d envelope_resolution chose (or KEEP_DEFAULTS=1 goes on with theirs)."""
        return self.envelope_wd is not None and (not self.envelope_wd or self.keep_defaults)

    def done(self, *campaigns) -> bool:
        return all(self.complete.get(c, False) for c in campaigns)

    def sweep_ready(self) -> bool:
        """The envelope sweep's fit may be made: the sweep is complete and the envelopes' w/d confirmed."""
        return self.done(ENVELOPE_SWEEP) and self.envelope_wd_confirmed()

    def relationship(self) -> bool:
        """The envelope calibrations' first guess is there: the sweep's fit made (not only its
        campaign complete: the rocks' lane would start the calibrations while the campaigns' lane
        is still fitting it, and calibrate on the four properties only)."""
        return self.sweep_ready() and self.fitted

    def final(self, rock: Rock) -> bool:
        """A rock whose calibration stays: calibrated, with its envelope where the table gives m_i (its
        four-property calibration is replaced once the sweep is complete)."""
        return rock.calibrated and (rock.envelope or not rock.m_i)


@dataclass
class Step:
    name: str
    make: Callable[[State], list]              # make target and its variables
    ready: Callable[[State], bool]
    waits_for: str | Callable[[State], str]    # what it waits for, when not ready (PLAN=1)
    key: Callable[[State], object] = lambda s: None   # a step runs again in a call when its key changes
    deadline: bool = False                     # takes FINISH_BY


def waits_for(step: Step, state: State) -> str:
    return step.waits_for(state) if callable(step.waits_for) else step.waits_for


def defaults_check(chosen: dict | None, defaults: Callable[[str], dict], tests=DEFAULTS_TESTS,
                   skip=()) -> list | None:
    """The loading defaults against what ``make cost-accuracy`` (or a scene's check, SCENE_CHECKS:
    its test, skip ("WD",)) chose (its chosen.json, as a dict): None if it has not chosen on the
    current model version with its campaign complete, else the list of (test, knob, chosen, default)
    where they differ ([] : the defaults are confirmed)."""
    if not records.decided(chosen):
        return None
    from analysis.studies.cost_accuracy import KNOBS
    knobs = [k for k in KNOBS if k not in skip]
    out = []
    for test in tests:
        setting, default = chosen.get(test), defaults(test)
        if not setting:
            out.append((test, "setting", None, "no setting within the tolerance"))
            continue
        out += [(test, k, setting[k], default[k]) for k in knobs
                if k in setting and abs(float(setting[k]) - float(default[k])) > 1e-9 * abs(float(default[k]))]
    return out


def envelope_wd_check(chosen: dict | None, envelope_wd: float) -> list | None:
    """The envelopes' w/d (parameters.ENVELOPE_WD) against envelope_resolution's choice (its
    chosen.json, as a dict): None before the campaign is complete on the current model version,
    [] where they agree, else [(chosen, envelope_wd)]."""
    if not records.decided(chosen):
        return None
    return [] if abs(float(chosen["envelope_wd"]) - float(envelope_wd)) < 1e-9 else [(float(chosen["envelope_wd"]), float(envelope_wd))]


def _envelope_wd_wait(state: State) -> str:
    if state.envelope_wd is None:
        return (f"the envelopes' w/d checked on the current model ({ENVELOPE_RESOLUTION} complete, "
                "make envelope-resolution)")
    (chosen, current), = state.envelope_wd
    return (f"the envelopes' w/d: make envelope-resolution chose w/d {chosen:g} where parameters.ENVELOPE_WD is "
            f"{current:g} (change it in analysis/model/parameters.py, or run with KEEP_DEFAULTS=1)")


def _defaults_wait(state: State, check: str | None = None) -> str:
    """What a step waits for: the loading defaults, or with ``check`` (a SCENE_CHECKS campaign) its scene's."""
    if check:
        test, target = SCENE_CHECKS[check]
        differs, what = state.checks.get(check, []), f"the {SCENE_NAMES[test]} test's loading defaults"
    else:
        differs, target, what = state.defaults, "cost-accuracy", "the loading defaults"
    if differs is None:
        return f"{what} re-checked on the current model (make {target})"
    return (f"the loading defaults: make {target} chose "
            + ", ".join(f"{t} {k}={c}" for t, k, c, _ in differs)
            + " where the scenes' defaults are " + ", ".join(f"{t} {k}={d}" for t, k, _, d in differs)
            + " (change analysis/model/parameters.py: the records and results a changed default affects run"
            " again, the others stay; or run with KEEP_DEFAULTS=1)")


def _checked(check: str, ready: Callable[[State], bool], waits) -> tuple:
    """(ready, waits_for) of a step that runs the tests of the scene ``check`` re-checks: it also
    waits for that scene's defaults."""
    return (lambda s: s.checked(check) and ready(s),
            lambda s: (waits(s) if callable(waits) else waits) if s.checked(check) else _defaults_wait(s, check))


def _runnable(state: State, names) -> list:
    """The incomplete campaigns among ``names`` whose scene's check (NEEDS_CHECK) is confirmed."""
    return [n for n in _incomplete(state, names) if state.checked(NEEDS_CHECK.get(n, ""))]


def _fills(state: State) -> list:
    """The calibration path's filling campaigns: the scenes' re-checks before the envelope sweep."""
    return _incomplete(state, [c for c in SCENE_CHECKS if not state.checked(c)]) + _runnable(state, FILL)


def _gated(step: Step) -> Step:
    """The step, waiting first for the loading defaults to be confirmed."""
    return Step(step.name, step.make, lambda s: s.defaults_confirmed() and step.ready(s),
                lambda s: waits_for(step, s) if s.defaults_confirmed() else _defaults_wait(s),
                step.key, step.deadline)


def _incomplete(state: State, names) -> list:
    return [n for n in names if not state.done(n)]


def _pool(tables, fills, local: bool) -> list:
    # FILL needs the local pool; on SLURM every campaign is one job array and the cluster shares them
    if not local:
        return ["campaigns", f"TABLES={' '.join(list(tables) + list(fills))}"]
    return ["campaigns", f"TABLES={' '.join(tables)}"] + ([f"FILL={' '.join(fills)}"] if fills else [])


def steps(rock_names: list, local: bool = True) -> list[Step]:
    """The study's steps in the order a call takes them (each time, the first ready one not yet run)."""
    first = [Step("campaigns: loading defaults",
                  lambda s: _pool([DEFAULTS_CAMPAIGN], _incomplete(s, FIRST) if local else [], local),
                  lambda s: not s.done(DEFAULTS_CAMPAIGN), "nothing (runs while its campaign is incomplete)",
                  deadline=True),
             Step("analysis: cost-accuracy", lambda s: ["cost-accuracy"], lambda s: s.done(DEFAULTS_CAMPAIGN),
                  f"campaign(s) {DEFAULTS_CAMPAIGN} complete")]
    out = [Step(f"analysis: {target}", lambda s, t=target: [t], lambda s, c=check: s.done(c), f"campaign(s) {check} complete")
           for check, (_, target) in SCENE_CHECKS.items()]
    out += [Step("base tests: the Table 4 base specimen", lambda s: list(BASE_TESTS), lambda s: not s.base,
                 "nothing (runs while a base test is not of the current model and loading)")]
    out += [Step("campaigns: calibration path",
                lambda s: _pool(_incomplete(s, FIRST), _fills(s), local),
                lambda s: bool(_incomplete(s, FIRST)), "nothing (runs while its campaigns are incomplete)",
                deadline=True)]
    # before the pools: a pool's step runs until FINISH_BY, and an analysis after it would wait a call
    for target in EARLY_ANALYSES:
        out.append(Step(f"analysis: {target}", lambda s, t=target: [t], lambda s, t=target: s.done(*ANALYSIS[t]),
                        f"campaign(s) {', '.join(ANALYSIS[target])} complete"))
    # the sweep's fit is the envelope calibrations' first guess: it waits for the envelopes' w/d too
    out.append(Step("analysis: envelope-sweep", lambda s: ["envelope-sweep"], lambda s: s.sweep_ready(),
                    lambda s: f"campaign(s) {ENVELOPE_SWEEP} complete" if not s.done(ENVELOPE_SWEEP) else _envelope_wd_wait(s)))
    out.append(Step("validate: calibrate every rock", lambda s: ["validate"], lambda s: s.done("regression"),
                    "the regression campaign complete",
                    key=lambda s: s.relationship(), deadline=True))
    out.append(Step(f"calibrate {BRAZILIAN_ROCK} to a Brazilian strength",
                    lambda s: ["calibrate", f"ROCK={BRAZILIAN_ROCK}", "TS_TEST=brazilian", "ENVELOPE=0"],
                    *_checked(BRAZILIAN_CAMPAIGN, lambda s: s.done("regression") and not s.brazilian,
                              "the regression campaign complete (and runs once)"), deadline=True))
    for name in rock_names:
        out.append(Step(f"envelope of {name}", lambda s, n=name: ["envelope", f"ROCK={n}"],
                        *_checked(CONFINED_CAMPAIGN, lambda s, n=name: s.final(_rock(s, n)) and s.envelope_wd_confirmed(),
                                  lambda s, n=name: "; ".join(
                                      ([] if s.final(_rock(s, n)) else
                                       [f"{n}'s final calibration (with its envelope where rocks.csv gives m_i)"])
                                      + ([] if s.envelope_wd_confirmed() else [_envelope_wd_wait(s)]))),
                        key=lambda s, n=name: _rock(s, n).micro, deadline=True))
    # on the rocks as calibrated now, and again for each rock an envelope calibration moves (its records
    # go stale; the others are kept): about 0.2 core-hours a rock, and the Brazilian study is not held
    # back by the envelope sweep and the envelope calibrations
    out.append(Step("bts-rocks: Brazilian tests of the calibrated rocks", lambda s: ["bts-rocks"],
                    *_checked(BRAZILIAN_CAMPAIGN, lambda s: bool(s.rocks) and all(r.calibrated for r in s.rocks),
                              "every rock calibrated on the current model"),
                    key=lambda s: tuple(r.micro for r in s.rocks), deadline=True))
    out.append(Step("campaigns: the scenes' loading defaults",
                    lambda s: _pool(_incomplete(s, SCENE_CHECKS), _incomplete(s, ["wd_sweep"]), local),
                    lambda s: bool(_incomplete(s, SCENE_CHECKS)), "nothing (runs while its campaigns are incomplete)",
                    deadline=True))
    # a pool takes its campaigns in order: the resolution check's w/d 45 runs take a core first, then
    # the BTS ratio's short runs, then the sweep; each campaign once its scene's loading is checked
    out.append(Step("campaigns: envelope resolution, BTS ratio, envelope sweep",
                    lambda s: _pool(_runnable(s, ENVELOPE_POOL), _incomplete(s, ["wd_sweep"]), local),
                    lambda s: bool(_runnable(s, ENVELOPE_POOL)),
                    lambda s: "; ".join(f"{n}: {_defaults_wait(s, NEEDS_CHECK[n])}" for n in _incomplete(s, ENVELOPE_POOL))
                    or "nothing (runs while the resolution check, the BTS ratio or the sweep is incomplete)",
                    deadline=True))
    out.append(Step("campaigns: the others", lambda s: _pool(_runnable(s, LAST), [], local),
                    lambda s: bool(_runnable(s, LAST)),
                    lambda s: "; ".join(f"{n}: {_defaults_wait(s, NEEDS_CHECK[n])}" for n in _incomplete(s, LAST)
                                        if n in NEEDS_CHECK)
                    or "nothing (runs while they are incomplete)", deadline=True))
    for target, campaigns in ANALYSIS.items():
        if target not in (*EARLY_ANALYSES, "envelope-sweep", "cost-accuracy") \
                and target not in [t for _, t in SCENE_CHECKS.values()]:
            out.append(Step(f"analysis: {target}", lambda s, t=target: [t], lambda s, c=campaigns: s.done(*c),
                            f"campaign(s) {', '.join(campaigns)} complete"))
    # reads the regression's curves, places the calibrated rocks on its fit and beside their envelopes'
    # unconfined runs: again whenever a rock moves or an envelope lands
    out.append(Step("analysis: crack-thresholds", lambda s: ["crack-thresholds"], lambda s: s.done("regression", "cost_accuracy"),
                    "campaign(s) regression, cost_accuracy complete",
                    key=lambda s: tuple((r.micro, r.enveloped) for r in s.rocks)))
    # the findings and README's block only read what is committed: they do not wait for the defaults
    return (first + [_gated(step) for step in out]
            + [Step("findings", lambda s: ["findings"], lambda s: True, ""),
               Step("README results", lambda s: ["results-summary"], lambda s: True, "")])


def _rock(state: State, name: str) -> Rock:
    for rock in state.rocks:
        if rock.name == name:
            return rock
    return Rock(name, False, False, False)


def next_step(plan: list[Step], state: State, ran: set):
    """The first step that is ready and has not run in this call with its present key."""
    for step in plan:
        if step.ready(state) and (step.name, step.key(state)) not in ran:
            return step
    return None


def run_study(plan: list[Step], read_state: Callable[[], State], execute: Callable[[list], int],
              deadline: float | None = None, echo=print, clock=time.time) -> int:
    """Run the plan's steps as they become ready (``execute(make_args)`` returns the exit status);
    0 when nothing is left, 1 if a step failed, DEADLINE_EXIT if the deadline stopped one (the steps
    after it still run while the deadline is ahead) or came before the steps left."""
    ran, failed, stopped = set(), [], []
    while True:
        state = read_state()
        step = next_step(plan, state, ran)
        if step is None:
            break
        if deadline is not None and clock() >= deadline:
            echo(f"study: past FINISH_BY, not starting '{step.name}'; run again to resume")
            return DEADLINE_EXIT
        ran.add((step.name, step.key(state)))
        args = step.make(state) + ([f"FINISH_BY={deadline:.0f}"] if step.deadline and deadline is not None else [])
        echo(f"study: {time.strftime('%H:%M:%S')} {step.name}: make {' '.join(args)}")
        status = execute(args)
        if status == DEADLINE_EXIT:
            # it ends once no run of its own fits before FINISH_BY, which can be long before it (a rock's
            # next UCS tests take 30-90 min): the steps after it use the time left with shorter runs
            echo(f"study: '{step.name}' stopped for FINISH_BY; run again to resume")
            stopped.append(step.name)
            continue
        if status != 0:
            echo(f"study: '{step.name}' failed (exit {status}); the steps that do not need it go on")
            failed.append(step.name)
    if failed:
        echo(f"study: failed: {', '.join(failed)}")
        return 1
    if stopped:
        return DEADLINE_EXIT
    waiting = [s for s in plan if not s.ready(read_state())]
    for s in waiting:
        echo(f"study: '{s.name}' waits for {waits_for(s, read_state())}")
    return 0


# Locally the steps run in two lanes at once, sharing JOBS cores (core_slots): the rocks' steps, whose
# runs take a free core first, and the campaigns and analyses, whose jobs take the cores the rocks'
# runs leave (a rock's last UCS test running alone, a calibration between iterations). Each lane takes
# its steps in the plan's order, one at a time; the findings and README's block come last, once
# neither lane has a step left to run.
ROCK_STEPS = ("validate:", "calibrate ", "envelope of ", "bts-rocks:")
FINAL_STEPS = ("findings", "README results")
LANES = ("rocks", "campaigns")
# a lane's core rank: calibrate_all's rocks take ranks 0 to 4 after the rocks' lane's own
LANE_RANKS = {"rocks": 0, "campaigns": 100}


def lane(step: Step) -> str:
    if step.name.startswith(ROCK_STEPS):
        return "rocks"
    return "final" if step.name in FINAL_STEPS else "campaigns"


def run_lanes(plan: list[Step], read_state: Callable[[], State], start: Callable[[list, str], object],
              deadline: float | None = None, echo=print, clock=time.time, poll_s: float = 5.0,
              sleep=time.sleep, watch=None) -> int:
    """run_study's local form: the rocks' steps and the campaigns' steps (``lane``) at once, each lane
    starting its first ready step whenever it is free (``start(make_args, lane)`` returns a handle
    whose ``poll()`` is None while the step runs, then its exit status), the final steps once neither
    lane has one ready. Statuses, deadline and failures as run_study. ``watch()``, called at every
    poll, returns a line to print or None (core_slots.IdleWatch: a core left free while runs wait)."""
    ran, failed, stopped, running = set(), [], [], {}
    past = None         # the first step the deadline held back
    state = read_state()
    while True:
        for name in LANES:
            if name in running:
                continue
            step = next_step([s for s in plan if lane(s) == name], state, ran)
            if step is None:
                continue
            if deadline is not None and clock() >= deadline:
                past = past or step
                continue
            ran.add((step.name, step.key(state)))
            args = step.make(state) + ([f"FINISH_BY={deadline:.0f}"] if step.deadline and deadline is not None else [])
            echo(f"study: {time.strftime('%H:%M:%S')} {step.name}: make {' '.join(args)}")
            running[name] = (step, start(args, name))
        if not running:
            step = next_step([s for s in plan if lane(s) == "final"], state, ran)
            if past is not None or (step is not None and deadline is not None and clock() >= deadline):
                echo(f"study: past FINISH_BY, not starting '{(past or step).name}'; run again to resume")
                return DEADLINE_EXIT
            if step is None:
                break
            ran.add((step.name, step.key(state)))
            echo(f"study: {time.strftime('%H:%M:%S')} {step.name}: make {' '.join(step.make(state))}")
            running["final"] = (step, start(step.make(state), "final"))
        sleep(poll_s)
        said = watch() if watch is not None else None     # a core left free while runs wait
        if said:
            echo(f"study: {time.strftime('%H:%M:%S')} {said}")
        ended = False
        for name, (step, handle) in list(running.items()):
            status = handle.poll()
            if status is None:
                continue
            del running[name]
            ended = True
            if status == DEADLINE_EXIT:
                echo(f"study: '{step.name}' stopped for FINISH_BY; run again to resume")
                stopped.append(step.name)
            elif status != 0:
                echo(f"study: '{step.name}' failed (exit {status}); the steps that do not need it go on")
                failed.append(step.name)
        if ended:          # what is complete changes when a step ends (reading it costs seconds)
            state = read_state()
    if failed:
        echo(f"study: failed: {', '.join(failed)}")
        return 1
    if stopped:
        return DEADLINE_EXIT
    for s in plan:
        if not s.ready(state):
            echo(f"study: '{s.name}' waits for {waits_for(s, state)}")
    return 0


def describe(plan: list[Step], state: State) -> list[str]:
    """PLAN=1: each step, ready or what it waits for."""
    return [f"{'ready ' if s.ready(state) else 'waits '} {s.name}" + ("" if s.ready(state) else f": {waits_for(s, state)}")
            for s in plan]


# the rocks' steps, roughly (PLAN=1): runs by kind, each at its cost weight times its scene's seconds
# per unit of cost measured in the campaigns (analysis.campaign.campaign_runner.cost_weight)
SCENE_OF_KIND = {**{kind: scene for kind, (scene, _) in calibrate_rock.SCENES.items()},
                 "confined": calibrate_rock.CONFINED_SCENE}
RATE_CAMPAIGN = {"ucs": "regression", "elastic": "regression", "dtt": "regression", "brazilian": "bts_ratio",
                 "confined": ENVELOPE_SWEEP}
ENVELOPE_LEVELS, ENVELOPE_SEEDS = 5, 3      # make envelope's defaults (analysis.studies.envelope_study)
DEFAULT_RUNS = {"ucs": 6, "dtt": 6, "elastic": 3}   # a calibration with no earlier one to go by (granite's)


def run_seconds(kind: str, micro: dict, wd: float, rates: dict, sigma3: float = 0.0) -> float:
    """One run's estimated seconds: its cost weight times its scene's seconds per unit of cost."""
    row = {"!SCRIPT": SCENE_OF_KIND[kind], "WD": str(wd), **{k: str(v) for k, v in micro.items()}}
    if kind == "elastic":
        row["ELASTIC_ONLY"] = "1"
    if kind == "confined":
        row["SIGMA3"] = str(sigma3)
    return cr.cost_weight(row) * rates[kind]


def rock_steps_estimate(rocks: list, state: State, rates: dict, envelope_wd: float | None = None) -> dict:
    """Core-hours left in the rocks' steps, if each calibration takes as many runs as the rock's last
    one (``rocks``: dicts of name, UCS_MPa, WD, m_i (bool), last = its last calibration's result or
    None): the four-property calibrations, the envelope calibrations (as many full iterations, each
    adding 3 confined tests per seed, no probes; an upper bound, since an iteration whose confined
    tests miss the envelope runs no UCS test or DTT), the Brazilian calibration, the envelopes (5
    confinements x 3 seeds at ``envelope_wd``, by default parameters.ENVELOPE_WD, less the three a rock's
    envelope calibration ran; an envelope made at another w/d is made again) and the Brazilian tests of the rocks (one per seed)."""
    from analysis.calibration import envelope_target
    from analysis.fits import envelope as fits
    from analysis.model import parameters
    hours = {"calibrations": 0.0, "envelope calibrations": 0.0, "Brazilian calibration": 0.0,
             "envelopes": 0.0, "Brazilian tests": 0.0}
    env_wd = float(parameters.ENVELOPE_WD if envelope_wd is None else envelope_wd)
    for rock in rocks:
        have = _rock(state, rock["name"])
        last = rock.get("last") or {}
        micro = {k: v for k, v in last.get("micro_parameters", {}).items() if k in ("K_STAR", "C_BOND", "T_BOND", "PHI_B")}
        runs = last.get("simulations_by_kind") or DEFAULT_RUNS
        seeds = len(last.get("seeds", [1, 2, 3]))
        wd = float(rock["WD"])
        sec = {k: run_seconds(k, micro, wd, rates) for k in ("ucs", "dtt", "elastic", "brazilian")}
        four = sum(runs.get(k, 0) * sec[k] for k in ("ucs", "dtt", "elastic"))
        if not have.calibrated:
            hours["calibrations"] += four / 3600
        if rock["name"] == BRAZILIAN_ROCK and not state.brazilian:
            hours["Brazilian calibration"] += (four - runs.get("dtt", 0) * (sec["dtt"] - sec["brazilian"])) / 3600
        confined = [run_seconds("confined", micro, env_wd, rates, s3)
                    for s3 in [0.0] + envelope_target.confinements(float(rock["UCS_MPa"]))]
        if rock["m_i"] and not have.envelope and rock.get("keeps_micro"):
            # it keeps the four-property micro-parameters: their confined tests, the rest copied
            hours["envelope calibrations"] += seeds * sum(confined) / 3600
        elif rock["m_i"] and not have.envelope:
            iterations = max(1, runs.get("ucs", seeds) // seeds)
            hours["envelope calibrations"] += iterations * seeds * (sec["ucs"] + sec["dtt"] + sum(confined)) / 3600
        made_here = rock.get("envelope_done") and abs(float(rock.get("envelope_wd") or env_wd) - env_wd) < 1e-9
        if not state.final(have) or not made_here:
            # a rock calibrated to its envelope: three of the levels are its last iteration's runs (copied)
            served = (set([0.0] + envelope_target.confinements(float(rock["UCS_MPa"])))
                      if rock["m_i"] and env_wd == float(parameters.ENVELOPE_WD) else set())
            hours["envelopes"] += ENVELOPE_SEEDS * sum(
                run_seconds("confined", micro, env_wd, rates, s3)
                for s3 in fits.confinements(float(rock["UCS_MPa"]), ENVELOPE_LEVELS) if s3 not in served) / 3600
        # measured on the calibration there is, and again on the envelope calibration of a rock with m_i
        times = (not rock.get("bts_done")) + bool(rock["m_i"] and not have.envelope and not rock.get("keeps_micro"))
        hours["Brazilian tests"] += times * seeds * sec["brazilian"] / 3600
    return hours


def read_rates(root: str = REPO) -> dict:
    """Seconds per unit of cost of each kind of run, from its campaign's finished records of its
    scene; while the campaign has fewer than MIN_RECORDS_PER_SCENE of them, the other campaigns'
    (as the campaign runner estimates a job: one envelope-sweep record at φb 60° is no rate)."""
    out = {}
    for kind, campaign in RATE_CAMPAIGN.items():
        table = os.path.join(root, "campaigns", f"{campaign}.table")
        rates = cr.scene_rates([r for r in cr.read_table(table) if cr.finished(r)], cr.borrowed_rates([table]))
        out[kind] = rates.get(SCENE_OF_KIND[kind], rates[None])
    return out


def read_rock_rows(root: str = REPO) -> list:
    """The rock table's rows with each rock's last calibration (of any model version) and whether its
    envelope and Brazilian tests are of the current model."""
    folder = os.path.join(root, "results", "calibration")
    bts_table = os.path.join(root, "campaigns", "bts_rocks.table")
    bts_done = os.path.exists(bts_table) and all(cr.finished(r) for r in cr.read_table(bts_table))
    out = []
    with open(os.path.join(root, "campaigns", "rocks.csv"), newline="") as f:
        for row in csv.DictReader(f):
            path = os.path.join(folder, f"{row['name']}.json")
            env = os.path.join(root, "results", "envelope", f"{row['name']}.json")
            envelope = records.read(env) if os.path.exists(env) else {}
            last = records.read(path) if os.path.exists(path) else None
            out.append({"name": row["name"], "UCS_MPa": row["UCS_MPa"], "WD": row.get("WD") or 45, "m_i": bool((row.get("m_i") or "").strip()),
                        "last": last, "keeps_micro": keeps_micro(row, last, root),
                        "envelope_done": bool(envelope) and records.current(envelope), "envelope_wd": envelope.get("wd"),
                        "bts_done": bts_done})
    return out


def keeps_micro(row: dict, last: dict | None, root: str = REPO) -> bool:
    """Whether the rock's envelope calibration will keep its four-property calibration's micro-
    parameters (calibrate_rock.kept_micro: the relationship gives its m_i there), so that only its
    confined tests run."""
    from analysis.calibration import envelope_target
    m_i = (row.get("m_i") or "").strip()
    fit_path = os.path.join(root, ENVELOPE_FIT)
    if not m_i or not last or "envelope" in last or not records.current(last) or not os.path.exists(fit_path):
        return False
    fit = json.load(open(fit_path))
    return calibrate_rock.kept_micro(envelope_target.EnvelopeTarget("m_i", float(m_i)), fit, last["micro_parameters"]) is not None


def campaign_complete(name: str) -> bool:
    path = os.path.join(REPO, "campaigns", f"{name}.table")
    return all(cr.finished(r) for r in cr.read_table(path))


def rock_table_names(root: str = REPO) -> list[str]:
    with open(os.path.join(root, "campaigns", "rocks.csv"), newline="") as f:
        return [row["name"] for row in csv.DictReader(f)]


def read_rocks(rocks_csv: str, folder: str) -> list[Rock]:
    """The rock table's rocks and the state of their calibrations in ``folder``."""
    out = []
    with open(rocks_csv, newline="") as f:
        for row in csv.DictReader(f):
            path = os.path.join(folder, f"{row['name']}.json")
            result = records.read(path) if os.path.exists(path) else {}
            current = bool(result) and records.current(result)
            envelope = os.path.join(os.path.dirname(folder), "envelope", f"{row['name']}.json")
            measured = records.read(envelope) if os.path.exists(envelope) else {}
            out.append(Rock(row["name"], bool((row.get("m_i") or "").strip()), current,
                            current and "envelope" in result,
                            json.dumps(result.get("micro_parameters"), sort_keys=True) if current else "",
                            json.dumps(measured.get("micro_parameters"), sort_keys=True)
                            if measured and records.current(measured) else ""))
    return out


def read_state(root: str = REPO, keep_defaults: bool = False) -> State:
    from analysis.model import parameters
    names = CAMPAIGNS
    folder = os.path.join(root, "results", "calibration")
    brazilian = os.path.join(folder, f"{BRAZILIAN_ROCK}_brazilian.json")
    chosen = os.path.join(root, DEFAULTS_CHOSEN)
    resolution = os.path.join(root, ENVELOPE_RESOLUTION_CHOSEN)
    fit = os.path.join(root, ENVELOPE_FIT)

    def check(campaign):
        path = os.path.join(root, "results", campaign, "chosen.json")
        return defaults_check(records.read(path) if os.path.exists(path) else None, parameters.defaults,
                              (SCENE_CHECKS[campaign][0],), skip=("WD",))
    return State({n: campaign_complete(n) for n in names},
                 read_rocks(os.path.join(root, "campaigns", "rocks.csv"), folder),
                 os.path.exists(brazilian) and records.current(records.read(brazilian)),
                 defaults_check(records.read(chosen) if os.path.exists(chosen) else None, parameters.defaults),
                 keep_defaults, {c: check(c) for c in SCENE_CHECKS}, all(base_current(p, root) for p in BASE_TESTS.values()),
                 envelope_wd_check(records.read(resolution) if os.path.exists(resolution) else None, parameters.ENVELOPE_WD),
                 os.path.exists(fit))


def base_current(path: str, root: str = REPO) -> bool:
    """Whether a base test's record (path under the repository) is of the current model version and
    ran with today's loading defaults (records.stale_inputs)."""
    full = os.path.join(root, path)
    if not os.path.exists(full):
        return False
    rec = records.read(full)
    return records.model_version(rec) == records.MODEL_VERSION and not records.stale_inputs(rec, {})


def make_runner(repo: str, passed: list, env: dict, mark: str) -> Callable[[list], int]:
    """``execute(make_args)``: runs ``make -C repo make_args passed`` and returns its status, or
    DEADLINE_EXIT where the step stopped for FINISH_BY: make says 2 for any failing recipe, so the
    step says it in the file ``mark`` (command_line.stopped_for_deadline)."""
    env = dict(env, **{command_line.DEADLINE_MARK: mark})
    os.makedirs(os.path.dirname(mark), exist_ok=True)

    def execute(args):
        if os.path.exists(mark):
            os.remove(mark)
        status = subprocess.run(["make", "--no-print-directory", "-C", repo] + args + passed, env=env).returncode
        stopped = os.path.exists(mark)
        if stopped:
            os.remove(mark)
        return DEADLINE_EXIT if status != 0 and stopped else status
    return execute


class _Step:
    """A running make step: ``poll()`` is None until it ends, then its status (DEADLINE_EXIT where it
    stopped for FINISH_BY, as make_runner tells it)."""

    def __init__(self, proc, mark):
        self.proc, self.mark, self.status = proc, mark, None

    def poll(self):
        if self.status is None and self.proc.poll() is not None:
            stopped = os.path.exists(self.mark)
            if stopped:
                os.remove(self.mark)
            self.status = DEADLINE_EXIT if self.proc.returncode != 0 and stopped else self.proc.returncode
        return self.status


def make_starter(repo: str, passed: list, env: dict, mark: str, cores: str, jobs: int) -> Callable[[list, str], _Step]:
    """``start(make_args, lane)``: starts ``make -C repo make_args passed`` with the lane's share of the
    cores in ``cores`` (core_slots: the rocks' lane before the campaigns') and a deadline mark of its own."""
    os.makedirs(os.path.dirname(mark), exist_ok=True)

    def start(args, lane_name):
        lane_mark = f"{mark}.{lane_name}"
        if os.path.exists(lane_mark):
            os.remove(lane_mark)
        lane_env = dict(env, **{command_line.DEADLINE_MARK: lane_mark},
                        **core_slots.environment(jobs, cores, LANE_RANKS.get(lane_name, 0)))
        proc = subprocess.Popen(["make", "--no-print-directory", "-C", repo] + args + passed, env=lane_env)
        return _Step(proc, lane_mark)
    return start


def main(argv=None) -> int:
    try:
        opts = command_line.key_values(sys.argv[1:] if argv is None else argv, WholeStudyError)
        unknown = sorted(set(opts) - set(PASSED) - {"FINISH_BY", "PLAN", "KEEP_DEFAULTS"})
        if unknown:
            raise WholeStudyError(f"unknown option(s) {', '.join(unknown)}; known: FINISH_BY, PLAN, KEEP_DEFAULTS, "
                                  f"{', '.join(PASSED)}")
        jobs = command_line.integer(opts, "JOBS", 2, 1, WholeStudyError)
        for name in ("PLAN", "KEEP_DEFAULTS"):
            command_line.flag(opts, name, WholeStudyError)
        deadline = cr.parse_finish_by(opts.get("FINISH_BY", ""))
    except (WholeStudyError, cr.CampaignError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    plan = steps(rock_table_names(), local=opts.get("EXECUTOR", "local") == "local")
    keep = opts.get("KEEP_DEFAULTS") == "1"
    state_now = lambda: read_state(keep_defaults=keep)
    if opts.get("PLAN") == "1":
        print("\n".join(describe(plan, state_now())))
        left = [cr.estimate(os.path.join(REPO, "campaigns", f"{n}.table"), int(opts.get("JOBS", 2)))
                for n in CAMPAIGNS]
        campaigns = sum(e["core_hours"] for e in left)
        print(f"campaigns left: {sum(e['to_run'] for e in left)} jobs, about {campaigns:.1f} core-hours (make campaign-costs)")
        state = state_now()
        rocks = rock_steps_estimate(read_rock_rows(), state, read_rates())
        print("the rocks' steps, roughly (each calibration taking as many runs as the rock's last one): "
              + ", ".join(f"{k} {v:.1f}" for k, v in rocks.items()) + " core-hours")
        total = campaigns + sum(rocks.values())
        print(f"in all about {total:.0f} core-hours, {total / int(opts.get('JOBS', 2)):.0f} h on {opts.get('JOBS', 2)} cores")
        if state.envelope_wd:       # the w/d check chose another w/d: what taking it would cost
            (chosen, current), = state.envelope_wd
            other = rock_steps_estimate(read_rock_rows(), state, read_rates(), envelope_wd=chosen)
            more = sum(other.values()) - sum(rocks.values())
            print(f"at the w/d make envelope-resolution chose ({chosen:g}; parameters.ENVELOPE_WD is {current:g}): "
                  f"envelope calibrations {other['envelope calibrations']:.1f}, envelopes {other['envelopes']:.1f} "
                  f"core-hours, {more:+.0f} core-hours in all")
        return 0
    passed = [f"{k}={opts[k]}" for k in PASSED if k in opts]

    # each step gets exactly the variables given here, not those of the `make study` that started this
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEOVERRIDES")}

    mark = os.path.join(REPO, "cache", f"study_deadline_mark.{os.getpid()}")
    echo = lambda s: print(s, flush=True)
    if opts.get("EXECUTOR", "local") == "local":
        cores = core_slots.new_folder(os.path.join(REPO, "cache", "core_slots"))
        try:
            status = run_lanes(plan, state_now, make_starter(REPO, passed, env, mark, cores, jobs),
                               deadline, echo=echo, watch=core_slots.IdleWatch(cores, jobs).check)
        finally:
            shutil.rmtree(cores, ignore_errors=True)
    else:        # on SLURM the cluster shares its nodes: one step after the other
        status = run_study(plan, state_now, make_runner(REPO, passed, env, mark), deadline, echo=echo)
    state = state_now()
    if status == 0 and state.defaults and not state.keep_defaults:
        print(f"error: the study waits for {_defaults_wait(state)}", file=sys.stderr)
        return 1
    differ = [c for c, d in state.checks.items() if d] if not state.keep_defaults else []
    if status == 0 and differ:
        print("error: the study waits for " + "; ".join(_defaults_wait(state, c) for c in differ), file=sys.stderr)
        return 1
    if status == 0 and state.envelope_wd and not state.keep_defaults:
        print(f"error: the study waits for {_envelope_wd_wait(state)}", file=sys.stderr)
        return 1
    return status


if __name__ == "__main__":
    sys.exit(main())
