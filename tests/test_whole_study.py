"""`make study`: the whole study in dependency order (analysis.campaign.whole_study), on a simulated
repository whose campaigns and calibrations complete as their steps run."""
import glob
import os
import re

import pytest

from analysis.campaign import whole_study as ws

ROCKS = [("granite", True), ("sandstone", True), ("coal", False)]


class FakeStudy:
    """A repository's state that each make call moves on, as the real targets would."""

    def __init__(self, complete=(), fail=(), stop_at=None, chosen_differs=(), keep_defaults=False,
                 check_differs=None, envelope_wd_differs=()):
        names = set(ws.CAMPAIGNS)
        self.complete = {n: n in complete for n in names}
        # the loading defaults' re-check: done (and agreeing) where its campaign is given as complete
        self.defaults = [] if ws.DEFAULTS_CAMPAIGN in complete else None
        self.chosen_differs, self.keep_defaults = list(chosen_differs), keep_defaults
        # the scenes' re-checks (SCENE_CHECKS): done and agreeing where their campaign is given as complete
        self.checks = {c: [] if c in complete else None for c in ws.SCENE_CHECKS}
        self.check_differs = dict(check_differs or {})
        # the envelopes' w/d check: confirmed where its campaign is given as complete
        self.envelope_wd = [] if ws.ENVELOPE_RESOLUTION in complete else None
        self.envelope_wd_differs = list(envelope_wd_differs)
        self.fitted = False                 # the sweep's m_i relationship, written by make envelope-sweep
        self.rocks = {name: ws.Rock(name, m_i, False, False) for name, m_i in ROCKS}
        self.brazilian = False
        self.calls = []
        self.fail, self.stop_at = fail, stop_at

    def state(self):
        return ws.State(dict(self.complete), [ws.Rock(**vars(r)) for r in self.rocks.values()], self.brazilian,
                        self.defaults, self.keep_defaults, dict(self.checks), envelope_wd=self.envelope_wd,
                        fitted=self.fitted)

    def execute(self, args):
        self.calls.append(args)
        target = args[0]
        if target in self.fail:
            return 1
        if self.stop_at == target:
            return ws.DEADLINE_EXIT
        if target == "campaigns":
            for arg in args[1:]:
                if arg.startswith("TABLES="):
                    for t in arg.split("=", 1)[1].split():
                        self.complete[t] = True
        elif target == "validate":
            sweep = self.fitted                 # calibrate_rock reads the relationship file
            for r in self.rocks.values():
                if not r.calibrated or (r.m_i and sweep and not r.envelope):
                    r.calibrated, r.envelope = True, r.m_i and sweep
                    r.micro = f"{r.name}-{'envelope' if r.envelope else 'four'}"
        elif target == "calibrate":
            self.brazilian = True
        elif target == "envelope":
            rock = self.rocks[args[1].split("=", 1)[1]]
            rock.enveloped = rock.micro
        elif target == "envelope-sweep":
            self.fitted = True
        elif target == "envelope-resolution":
            self.envelope_wd = list(self.envelope_wd_differs)
        elif target == "cost-accuracy":
            self.defaults = list(self.chosen_differs)
        elif target in [t for _, t in ws.SCENE_CHECKS.values()]:
            check = next(c for c, (_, t) in ws.SCENE_CHECKS.items() if t == target)
            self.checks[check] = list(self.check_differs.get(check, []))
        return 0


def run(fake, **kw):
    plan = ws.steps([n for n, _ in ROCKS])
    return ws.run_study(plan, fake.state, fake.execute, echo=lambda s: None, **kw)


def targets(fake):
    return [" ".join(a for a in args if not a.startswith("FINISH_BY=")) for args in fake.calls]


def test_from_nothing_every_step_runs_once_its_inputs_are_complete_and_in_dependency_order():
    fake = FakeStudy()
    assert run(fake) == 0
    calls = targets(fake)
    # the loading defaults re-checked first (the calibration path filling beside its last jobs)
    assert calls[:3] == ["campaigns TABLES=cost_accuracy FILL=regression",
                         "cost-accuracy",
                         "campaigns TABLES=regression FILL=biaxial_cost brazilian_rate wd_sweep"]
    assert calls.index("regression") < calls.index("validate")
    # nothing reads the sensitivity: it runs with the other campaigns, after what the rocks need
    assert calls.index("campaigns TABLES=" + " ".join(ws.LAST)) > calls.index("validate")
    assert calls.index("sensitivity") > calls.index("campaigns TABLES=" + " ".join(ws.LAST))
    # the four-property calibrations first; the rock without m_i has its envelope measured as soon as
    # the envelopes' w/d is checked (the resolution campaign runs with the sweep, its analysis first)
    first_validate = calls.index("validate")
    envelopes = calls.index("campaigns TABLES=envelope_resolution bts_ratio envelope_sweep FILL=wd_sweep")
    assert first_validate < envelopes < calls.index("envelope-resolution") < calls.index("envelope-sweep")
    assert calls.index("envelope ROCK=coal") > calls.index("envelope-resolution")
    # the rocks with m_i: calibrated again with the envelope once the sweep is fitted, then measured
    second_validate = len(calls) - 1 - calls[::-1].index("validate")
    assert calls.index("envelope-sweep") < second_validate
    assert calls.index("envelope ROCK=granite") > second_validate
    # the Brazilian tests of the rocks as first calibrated, and again once the envelope calibrations
    # moved the rocks with m_i (their records go stale, coal's are kept)
    first_bts = calls.index("bts-rocks")
    # the BTS ratio runs in the envelopes' pool, ahead of the sweep, and its analysis comes before the
    # pools' steps (which run until FINISH_BY): it does not wait for the sweep's fit
    assert calls.index("bts-ratio") < calls.index("envelope-sweep")
    assert first_validate < first_bts < calls.index("envelope-sweep")
    assert len(calls) - 1 - calls[::-1].index("bts-rocks") > second_validate and calls.count("bts-rocks") == 2
    assert calls.count("envelope ROCK=granite") == calls.count("envelope ROCK=coal") == 1
    assert calls.count("calibrate ROCK=granite TS_TEST=brazilian ENVELOPE=0") == 1
    # the rest after the calibration path, then every analysis, the findings and README's block last
    assert calls.index("campaigns TABLES=" + " ".join(ws.LAST)) > calls.index("bts-rocks")
    assert calls[-2:] == ["findings", "results-summary"]
    for target in ws.ANALYSIS:
        assert calls.count(target) == 1, target
    # the crack thresholds place the calibrated rocks on their fit: made again once the rocks moved
    assert len(calls) - 1 - calls[::-1].index("crack-thresholds") > second_validate
    assert all(fake.complete.values()) and all(fake.state().final(r) for r in fake.state().rocks)


def test_a_second_call_on_a_finished_study_only_regenerates_the_analyses():
    fake = FakeStudy()
    run(fake)
    fake.calls.clear()
    assert run(fake) == 0
    calls = targets(fake)
    assert not any(c.startswith("campaigns") for c in calls)      # no campaign is left to run
    assert "calibrate ROCK=granite TS_TEST=brazilian ENVELOPE=0" not in calls
    assert calls.count("validate") == 1 and calls[-1] == "results-summary"


def test_the_deadline_is_passed_on_and_no_step_starts_after_it():
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN,))
    now = [1000.0]

    def clock():
        return now[0]

    def execute(args):
        now[0] += 600                       # every step takes ten minutes
        return fake.execute(args)

    plan = ws.steps([n for n, _ in ROCKS])
    status = ws.run_study(plan, fake.state, execute, deadline=3400.0, echo=lambda s: None, clock=clock)
    assert status == ws.DEADLINE_EXIT
    # started at 1000, 1600, 2200 and 2800 (the scenes' loading checks' pool); nothing at 3400
    assert [a[0] for a in fake.calls] == ["cost-accuracy", "regression", "validate", "campaigns"]
    assert fake.calls[2] == ["validate", "FINISH_BY=3400"] and fake.calls[3][-1] == "FINISH_BY=3400"
    assert not any(a.startswith("FINISH_BY") for a in fake.calls[0] + fake.calls[1])   # analyses need none


def test_a_step_stopped_for_the_deadline_lets_the_later_steps_use_the_time_left_and_the_next_call_resumes_it():
    # validate ends early when no rock's next UCS test fits before FINISH_BY: the envelope sweep's
    # shorter runs take the cores meanwhile, instead of both idling until the stop
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN,), stop_at="validate")
    assert run(fake) == ws.DEADLINE_EXIT
    calls = targets(fake)
    assert calls.index("campaigns TABLES=envelope_resolution bts_ratio envelope_sweep FILL=wd_sweep") > calls.index("validate")
    # nothing that needs validate's rocks ran
    assert not any(c.startswith("envelope ROCK") or c == "bts-rocks" for c in calls)
    fake.stop_at, fake.calls = None, []
    assert run(fake) == 0
    assert "validate" in targets(fake) and "envelope ROCK=coal" in targets(fake)


def test_a_failed_step_holds_back_only_what_needs_it():
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN,), fail=("validate",))
    assert run(fake) == 1
    calls = targets(fake)
    assert not any(c.startswith("envelope ROCK") or c == "bts-rocks" for c in calls)
    assert "calibrate ROCK=granite TS_TEST=brazilian ENVELOPE=0" in calls      # needs only the regression
    assert "campaigns TABLES=envelope_resolution bts_ratio envelope_sweep FILL=wd_sweep" in calls and calls[-1] == "results-summary"


def test_on_slurm_the_filling_campaigns_are_submitted_with_the_others():
    plan = ws.steps(["coal"], local=False)
    state = FakeStudy().state()
    step = ws.next_step(plan, state, set())
    # the loading defaults' campaign alone: a job array of the regression beside it would not wait for them
    assert step.make(state) == ["campaigns", "TABLES=cost_accuracy"]
    state = FakeStudy(complete=(ws.DEFAULTS_CAMPAIGN,)).state()
    step = ws.next_step(plan, state, {("analysis: cost-accuracy", None)})
    assert step.make(state) == ["campaigns", "TABLES=regression biaxial_cost brazilian_rate wd_sweep"]


def test_other_loading_defaults_chosen_hold_back_every_lab_test_until_changed_or_kept(capsys):
    differs = [("ucs", "V_PLATEN", 0.01, 0.02)]
    fake = FakeStudy(chosen_differs=differs)
    lines = []
    assert run_with_echo(fake, lines) == 0
    calls = targets(fake)
    assert calls[:2] == ["campaigns TABLES=cost_accuracy FILL=regression", "cost-accuracy"]
    # nothing that runs lab tests after it; the analyses of what is committed still run
    assert not any(c.startswith(("campaigns", "validate", "calibrate", "envelope ", "bts-rocks")) for c in calls[2:])
    assert calls[-2:] == ["findings", "results-summary"]
    said = "\n".join(lines)
    assert "ucs V_PLATEN=0.01" in said and "ucs V_PLATEN=0.02" in said and "KEEP_DEFAULTS=1" in said
    # KEEP_DEFAULTS=1: the study goes on with the defaults
    fake.keep_defaults = True
    fake.calls.clear()
    run(fake)
    assert "validate" in targets(fake)


def run_with_echo(fake, lines):
    return ws.run_study(ws.steps([n for n, _ in ROCKS]), fake.state, fake.execute, echo=lines.append)


def test_the_defaults_check_reads_the_chosen_settings_of_the_current_model_only():
    from analysis.campaign import records
    from analysis.model import parameters
    ucs, dtt = parameters.defaults("ucs"), parameters.defaults("dtt")
    knobs = ("DENSITY_SCALING", "V_PLATEN", "INERTIA_SCALING", "KEEPER_STEPS", "DT_SAFETY", "DAMPING", "WD")
    chosen = {"model_version": records.MODEL_VERSION, "campaign": {"complete": True},
              "ucs": {"setting": "ds1", **{k: float(ucs[k]) for k in knobs}},
              "dtt": {"setting": "inertia1.7", **{k: float(dtt[k]) for k in knobs}}}
    assert ws.defaults_check(chosen, parameters.defaults) == []
    assert ws.defaults_check({**chosen, "model_version": records.MODEL_VERSION - 1}, parameters.defaults) is None
    assert ws.defaults_check({**chosen, "campaign": {"complete": False}}, parameters.defaults) is None
    assert ws.defaults_check(None, parameters.defaults) is None
    other = {**chosen, "ucs": {**chosen["ucs"], "V_PLATEN": 0.01}}
    assert ws.defaults_check(other, parameters.defaults) == [("ucs", "V_PLATEN", 0.01, ucs["V_PLATEN"])]
    none = {**chosen, "dtt": None}
    assert ws.defaults_check(none, parameters.defaults)[0][:2] == ("dtt", "setting")


def test_every_committed_campaign_and_every_target_named_is_the_study_s():
    repo = ws.REPO
    tables = {os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(repo, "campaigns", "*.table"))}
    # the tables `make envelope` (envelope_<rock>) and `make bts-rocks` write for the rocks of their call
    own = {t for t in tables if t == ws.ENVELOPE_SWEEP or not (t.startswith("envelope_") or t == "bts_rocks")}
    assert own <= set(ws.CAMPAIGNS)
    assert {c for cs in ws.ANALYSIS.values() for c in cs} == set(ws.CAMPAIGNS)
    makefile = open(os.path.join(repo, "Makefile")).read()
    defined = set(re.findall(r"^([a-z][a-z0-9-]*):", makefile, re.M))
    fake = FakeStudy()
    run(fake)
    assert {args[0] for args in fake.calls} <= defined


def test_plan_lists_what_is_ready_and_what_waits(capsys):
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN, *ws.SCENE_CHECKS))
    lines = ws.describe(ws.steps(["granite", "coal"]), fake.state())
    assert any(line.startswith("ready") and "validate" in line for line in lines)
    assert any(line.startswith("waits") and "envelope of granite" in line and "final calibration" in line
               for line in lines)
    # before the scenes' re-checks, their steps wait for them first
    lines = ws.describe(ws.steps(["granite", "coal"]), FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN,)).state())
    assert any(line.startswith("waits") and "envelope sweep" in line and "make biaxial-cost" in line for line in lines)
    assert any(line.startswith("waits") and "to a Brazilian strength" in line and "make brazilian-rate" in line
               for line in lines)


def test_confined_and_brazilian_records_wait_for_their_scenes_own_defaults_check():
    """The envelope sweep and the rocks' envelopes run confined tests, the BTS ratio, the Brazilian
    calibration and the rocks' BTS Brazilian ones: none starts before make biaxial-cost (make
    brazilian-rate) has confirmed that scene's loading; the calibration path fills its cores with
    those campaigns instead; with other settings chosen, they wait (the rest goes on)."""
    fake = FakeStudy()
    run(fake)
    calls = targets(fake)
    checks = calls.index("campaigns TABLES=biaxial_cost brazilian_rate FILL=wd_sweep")
    assert checks < calls.index("biaxial-cost") and checks < calls.index("brazilian-rate")
    for c in ("campaigns TABLES=envelope_resolution bts_ratio envelope_sweep FILL=wd_sweep", "envelope ROCK=coal", "envelope ROCK=granite"):
        assert calls.index(c) > calls.index("biaxial-cost")
    for c in ("calibrate ROCK=granite TS_TEST=brazilian ENVELOPE=0", "bts-rocks"):
        assert calls.index(c) > calls.index("brazilian-rate")
    assert not any("FILL=envelope_sweep" in c for c in calls[:calls.index("biaxial-cost")])
    # the confined loading differs: nothing confined runs, the Brazilian steps do
    lines = []
    fake = FakeStudy(check_differs={ws.CONFINED_CAMPAIGN: [("biaxial", "INERTIA_SCALING", 1.7, 1.0)]})
    assert run_with_echo(fake, lines) == 0
    calls = targets(fake)
    assert "biaxial-cost" in calls and "validate" in calls and "calibrate ROCK=granite TS_TEST=brazilian ENVELOPE=0" in calls
    assert not any(c.startswith("envelope ROCK") or "envelope_sweep" in c for c in calls)
    assert "campaigns TABLES=" + " ".join(ws.LAST) in calls
    said = "\n".join(lines)
    assert "biaxial INERTIA_SCALING=1.7" in said and "make biaxial-cost" in said
    fake.keep_defaults, fake.calls = True, []
    run(fake)
    assert "envelope ROCK=coal" in targets(fake)
    # the Brazilian loading differs: the BTS ratio and the Brazilian calibration wait, the envelopes run
    fake = FakeStudy(check_differs={ws.BRAZILIAN_CAMPAIGN: [("brazilian", "V_PLATEN", 0.005, 0.0025)]})
    run(fake)
    calls = targets(fake)
    assert "envelope ROCK=coal" in calls and "brazilian-rate" in calls
    assert not any("TS_TEST=brazilian" in c or c == "bts-rocks" or "bts_ratio" in c for c in calls)


def test_the_confined_defaults_check_leaves_the_envelopes_resolution_alone():
    from analysis.campaign import records
    from analysis.model import parameters
    loading = {k: parameters.defaults("biaxial")[k] for k in ("DENSITY_SCALING", "V_PLATEN", "INERTIA_SCALING",
                                                              "KEEPER_STEPS", "DT_SAFETY", "DAMPING")}
    chosen = {"model_version": records.MODEL_VERSION, "campaign": {"complete": True},
              "biaxial": dict(loading, WD=20.0, setting="default")}
    assert ws.defaults_check(chosen, parameters.defaults, ("biaxial",), skip=("WD",)) == []
    other = {**chosen, "biaxial": dict(chosen["biaxial"], INERTIA_SCALING=2.5)}
    assert ws.defaults_check(other, parameters.defaults, ("biaxial",), skip=("WD",)) == \
        [("biaxial", "INERTIA_SCALING", 2.5, loading["INERTIA_SCALING"])]


@pytest.mark.parametrize("argv, named", [(["JOBS=0"], "JOBS"), (["PLAN=2"], "PLAN"), (["FINISH_BY=25:00"], "FINISH_BY"),
                                         (["ROCK=granite"], "ROCK"), (["oops"], "KEY=VALUE")])
def test_bad_input_is_refused_naming_the_parameter(argv, named, capsys):
    assert ws.main(argv) == 2
    assert named in capsys.readouterr().err


def test_plan_on_this_repository_names_every_step_and_runs_nothing(monkeypatch, capsys):
    real = ws.subprocess.run

    def run(cmd, *a, **k):          # a make call is a step; libraries may call others (platform's `uname -p`)
        if cmd and cmd[0] == "make":
            pytest.fail("PLAN=1 ran a step")
        return real(cmd, *a, **k)
    monkeypatch.setattr(ws.subprocess, "run", run)
    assert ws.main(["PLAN=1"]) == 0
    out = capsys.readouterr().out.splitlines()
    names = [s.name for s in ws.steps(ws.rock_table_names())]
    assert [line.split(None, 1)[1].split(":")[0] for line in out[:len(names)]] == [n.split(":")[0] for n in names]
    assert all(line.split()[0] in ("ready", "waits") for line in out[:len(names)])
    # (then, where the w/d check chose another w/d than parameters.ENVELOPE_WD, what taking it costs)
    i = next(k for k, line in enumerate(out) if line.startswith("campaigns left:"))
    assert out[i + 1].startswith("the rocks' steps, roughly") and out[i + 2].startswith("in all about")
    assert out[i + 3:] == [] or (len(out) == i + 4 and out[-1].startswith("at the w/d make envelope-resolution chose"))
    total = float(out[i + 2].split()[3])
    parts = [float(x) for x in re.findall(r"(\d+\.\d) core-hours \(make", out[i])] + \
        [float(x) for x in re.findall(r" (\d+\.\d)(?:,| core-hours)", out[i + 1])]
    assert abs(total - sum(parts)) <= 1.0


def test_the_rocks_steps_are_estimated_from_each_rock_s_last_calibration_and_the_campaigns_rates():
    rates = {k: 1.0 for k in ws.RATE_CAMPAIGN}           # one second per unit of cost, every kind
    micro = {"K_STAR": 2.0, "C_BOND": 40.0, "T_BOND": 4.0, "PHI_B": 35.0}
    last = {"micro_parameters": micro, "simulations_by_kind": {"ucs": 6, "dtt": 6, "elastic": 3}, "seeds": [1, 2, 3]}
    rock = {"name": "coal", "UCS_MPa": 70.0, "WD": 45, "m_i": False, "last": last}
    nothing = ws.State({}, [ws.Rock("coal", False, False, False)])
    hours = ws.rock_steps_estimate([rock], nothing, rates)
    one = {k: ws.run_seconds(k, micro, 45, rates) for k in ("ucs", "dtt", "elastic", "brazilian")}
    assert hours["calibrations"] * 3600 == pytest.approx(6 * one["ucs"] + 6 * one["dtt"] + 3 * one["elastic"])
    assert hours["envelope calibrations"] == 0 and hours["Brazilian calibration"] == 0      # no m_i; not granite
    assert hours["Brazilian tests"] * 3600 == pytest.approx(3 * one["brazilian"])
    assert hours["envelopes"] > 0
    # calibrated, its envelope and Brazilian tests made: nothing left
    done = ws.State({}, [ws.Rock("coal", False, True, False, "x")])
    assert sum(ws.rock_steps_estimate([dict(rock, envelope_done=True, bts_done=True)], done, rates).values()) == 0
    # a rock with m_i: its envelope calibration has the last one's full iterations (2), each adding
    # three confined tests per seed, and no probes
    granite = dict(rock, name="granite", m_i=True)
    four_done = ws.State({}, [ws.Rock("granite", True, True, False, "x")], brazilian=True)
    h = ws.rock_steps_estimate([granite], four_done, rates)
    assert h["calibrations"] == 0 and h["envelope calibrations"] > 2 * 3 * (one["ucs"] + one["dtt"]) / 3600
    # its Brazilian tests on the four-property calibration, and again on the envelope one
    assert h["Brazilian tests"] * 3600 == pytest.approx(2 * 3 * one["brazilian"])
    tested = ws.rock_steps_estimate([dict(granite, bts_done=True)], four_done, rates)
    assert tested["Brazilian tests"] * 3600 == pytest.approx(3 * one["brazilian"])
    # at another envelope w/d the confined runs cost more, and an envelope made at w/d 20 is made again
    made = dict(rock, envelope_done=True, envelope_wd=20.0, bts_done=True)
    assert ws.rock_steps_estimate([made], done, rates, envelope_wd=20.0)["envelopes"] == 0
    at30 = ws.rock_steps_estimate([made], done, rates, envelope_wd=30.0)
    assert at30["envelopes"] > (30 / 20) ** 3 * hours["envelopes"] * 0.99
    assert ws.rock_steps_estimate([granite], four_done, rates, envelope_wd=30.0)["envelope calibrations"] > h["envelope calibrations"]
    # a rock with m_i: its envelope's levels at 0, 0.25 and 0.5 UCS are its envelope calibration's last
    # runs (copied), so only the other two levels cost
    from analysis.fits import envelope as fits
    levels = fits.confinements(float(rock["UCS_MPa"]), ws.ENVELOPE_LEVELS)
    others = [s3 for s3 in levels if s3 not in [0.0] + ws_confinements(float(rock["UCS_MPa"]))]
    assert len(others) == 2
    assert h["envelopes"] * 3600 == pytest.approx(3 * sum(ws.run_seconds("confined", micro, 20.0, rates, s3) for s3 in others))
    assert hours["envelopes"] > h["envelopes"]                  # coal (no m_i) runs all five
    # one whose envelope calibration keeps its four-property micro-parameters (calibrate_rock.kept_micro):
    # its confined tests once, its UCS tests, DTTs and Brazilian tests copied
    kept = ws.rock_steps_estimate([dict(granite, keeps_micro=True)], four_done, rates)
    confined = sum(ws.run_seconds("confined", micro, 20.0, rates, s3) for s3 in [0.0] + ws_confinements(70.0))
    assert kept["envelope calibrations"] * 3600 == pytest.approx(3 * confined)
    assert kept["Brazilian tests"] * 3600 == pytest.approx(3 * one["brazilian"])


def test_a_rock_keeps_its_micro_parameters_where_the_relationship_gives_its_m_i_there(tmp_path):
    import json
    import shutil
    from analysis.campaign import records
    sweep = tmp_path / "results" / "envelope_sweep"
    sweep.mkdir(parents=True)
    shutil.copy(os.path.join(ws.REPO, "results", "envelope_sweep", "relationship_m_i.json"), sweep)
    fit = json.load(open(sweep / "relationship_m_i.json"))
    from analysis.calibration import envelope_target as et
    micro = {"K_STAR": 2.5, "E_STAR": 12.5, "T_BOND": 7.0, "C_BOND": 25.0, "PHI_B": 35.0}
    here = et.predict(fit, dict(micro, MU=et.MU_DEFAULT))
    last = {"model_version": records.MODEL_VERSION, "micro_parameters": micro}
    assert ws.keeps_micro({"m_i": f"{1.02 * here:.3f}"}, last, str(tmp_path))
    assert not ws.keeps_micro({"m_i": f"{1.3 * here:.3f}"}, last, str(tmp_path))
    assert not ws.keeps_micro({"m_i": ""}, last, str(tmp_path))
    assert not ws.keeps_micro({"m_i": "17"}, dict(last, envelope={"kind": "m_i"}), str(tmp_path))   # done already


def test_a_rock_s_calibration_counts_only_on_the_current_model_and_with_its_envelope_where_it_has_m_i(tmp_path):
    import json
    from analysis.campaign import records
    (tmp_path / "rocks.csv").write_text("name,m_i\ngranite,32\ncoal,\nmarble,9\n")
    folder = tmp_path / "calibration"
    folder.mkdir()
    v = records.MODEL_VERSION
    (folder / "granite.json").write_text(json.dumps({"model_version": v, "micro_parameters": {"C_BOND": 100}}))
    (folder / "coal.json").write_text(json.dumps({"model_version": v, "micro_parameters": {"C_BOND": 12}}))
    (folder / "marble.json").write_text(json.dumps({"model_version": v - 1, "envelope": {}, "micro_parameters": {}}))
    rocks = {r.name: r for r in ws.read_rocks(str(tmp_path / "rocks.csv"), str(folder))}
    state = ws.State({}, list(rocks.values()))
    assert rocks["granite"].calibrated and not rocks["granite"].envelope and not state.final(rocks["granite"])
    assert state.final(rocks["coal"]) and '"C_BOND": 12' in rocks["coal"].micro
    assert not rocks["marble"].calibrated and not state.final(rocks["marble"])      # an older model's


def test_a_step_stopped_for_the_deadline_is_told_from_a_failure_through_make(tmp_path):
    # make says 2 for any failing recipe; the stopped command says it in the study's mark file
    stop = ("from analysis import command_line; import sys; "
            "sys.exit(command_line.stopped_for_deadline())")
    (tmp_path / "Makefile").write_text(f"stop:\n\t/usr/bin/python3 -c '{stop}'\nfail:\n\texit 3\nok:\n\ttrue\n")
    env = dict(os.environ, PYTHONPATH=ws.REPO)
    execute = ws.make_runner(str(tmp_path), [], env, str(tmp_path / "cache" / "mark"))
    assert execute(["stop"]) == ws.DEADLINE_EXIT
    assert execute(["fail"]) == 2               # a plain exit 3 is a failure, as make says
    assert execute(["ok"]) == 0
    assert not (tmp_path / "cache" / "mark").exists()


class FakeLanes:
    """make_starter's stand-in: each step runs for ``ticks`` polls of the lane loop, its effect on the
    repository (FakeStudy.execute) landing when it ends; notes when each step ran."""

    def __init__(self, fake, ticks=3, clock=None, longer=None):
        self.fake, self.ticks, self.now, self.spans, self.clock = fake, ticks, 0, [], clock
        self.longer = dict(longer or {})     # make target -> its ticks

    def sleep(self, _seconds):
        self.now += 1
        if self.clock is not None:
            self.clock[0] += 600              # every poll, ten minutes

    def start(self, args, lane):
        lanes, entry = self, {"args": args, "lane": lane, "start": self.now, "end": None}
        self.spans.append(entry)

        class Handle:
            def poll(self):
                if entry["end"] is None and lanes.now - entry["start"] >= lanes.longer.get(args[0], lanes.ticks):
                    entry["end"], entry["status"] = lanes.now, lanes.fake.execute(args)
                return entry.get("status")
        return Handle()

    def named(self, text):
        return [e for e in self.spans if " ".join(a for a in e["args"] if not a.startswith("FINISH_BY=")) == text]


def test_locally_the_campaigns_run_beside_the_rocks_steps_and_the_findings_come_last():
    """make study's two lanes: while the rocks are calibrated (a rock's last UCS test alone on a
    core), the campaigns' jobs take the cores the rocks leave; each lane one step at a time, and a
    rock's step still waits for what it needs."""
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN,))
    lanes = FakeLanes(fake, longer={"validate": 10, "envelope": 30})   # an envelope outlasts the analyses beside it
    plan = ws.steps([n for n, _ in ROCKS])
    assert ws.run_lanes(plan, fake.state, lanes.start, echo=lambda s: None, sleep=lanes.sleep) == 0
    validate = lanes.named("validate")[0]
    beside = [e for e in lanes.spans if e["lane"] == "campaigns" and e["args"][0] == "campaigns"
              and e["start"] < validate["end"] and e["end"] > validate["start"]]
    assert beside, "no campaign ran beside the calibrations"
    for name in ws.LANES:                    # one step at a time in each lane
        mine = sorted((e["start"], e["end"]) for e in lanes.spans if e["lane"] == name)
        assert all(a[1] <= b[0] for a, b in zip(mine, mine[1:]))
    assert {e["lane"] for e in lanes.spans if e["args"][0] in ("validate", "envelope", "bts-rocks", "calibrate")} == {"rocks"}
    # the rocks with m_i are calibrated again once the envelope sweep is complete, and measured after
    sweep = lanes.named("campaigns TABLES=envelope_resolution bts_ratio envelope_sweep FILL=wd_sweep")[0]
    second = [e for e in lanes.named("validate") if e["start"] >= sweep["end"]]
    assert second and lanes.named("envelope ROCK=granite")[0]["start"] >= second[0]["end"]
    assert lanes.named("envelope ROCK=coal")[0]["start"] >= validate["end"]
    last = max(e["end"] for e in lanes.spans if e["lane"] != "final")
    assert [" ".join(e["args"]) for e in lanes.spans if e["lane"] == "final"] == ["findings", "results-summary"]
    assert all(e["start"] >= last for e in lanes.spans if e["lane"] == "final")
    assert all(fake.complete.values()) and all(fake.state().final(r) for r in fake.state().rocks)
    for target in ws.ANALYSIS:
        assert len(lanes.named(target)) == 1, target
    # the crack thresholds read the envelopes' unconfined runs too: made again after the last envelope
    # landed, although the campaigns' lane reached them while the rocks' lane was still measuring
    envelopes = [e for e in lanes.spans if e["args"][0] == "envelope"]
    assert max(e["end"] for e in lanes.named("crack-thresholds")) > max(e["end"] for e in envelopes)


def test_locally_no_step_starts_after_the_deadline_and_the_running_ones_end():
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN,))
    clock = [1000.0]
    lanes = FakeLanes(fake, ticks=2, clock=clock)
    plan = ws.steps([n for n, _ in ROCKS])
    status = ws.run_lanes(plan, fake.state, lanes.start, deadline=4000.0, echo=lambda s: None,
                          clock=lambda: clock[0], sleep=lanes.sleep)
    assert status == ws.DEADLINE_EXIT
    assert all(e["end"] is not None for e in lanes.spans)        # what ran at the deadline ended
    # every start before 4000: polls at 1000, 1600, ..., 3400 (the sixth poll, 4600, is past it)
    assert lanes.spans and max(e["start"] for e in lanes.spans) <= 5
    assert not any(e["lane"] == "final" for e in lanes.spans)
    validate = lanes.named("validate")[0]
    assert validate["args"][-1] == "FINISH_BY=4000"


def test_the_lanes_get_their_share_of_the_cores_and_a_deadline_mark_each(tmp_path):
    from analysis.campaign import core_slots
    stop = ("from analysis import command_line; import sys; "
            "sys.exit(command_line.stopped_for_deadline())")
    (tmp_path / "Makefile").write_text(
        f"env:\n\techo $${core_slots.SHARED_CORES} $${core_slots.CORE_RANK} > $(OUT)\n"
        f"stop:\n\t/usr/bin/python3 -c '{stop}'\n")
    env = dict(os.environ, PYTHONPATH=ws.REPO)
    start = ws.make_starter(str(tmp_path), [], env, str(tmp_path / "cache" / "mark"), "/cores", 2)
    for lane_name in ws.LANES:
        out = tmp_path / f"{lane_name}.txt"
        handle = start(["env", f"OUT={out}"], lane_name)
        while handle.poll() is None:
            pass
        assert handle.poll() == 0
        assert out.read_text().split() == ["2:/cores", str(ws.LANE_RANKS[lane_name])]
    rocks, campaigns = start(["stop"], "rocks"), start(["env", f"OUT={tmp_path / 'x'}"], "campaigns")
    while rocks.poll() is None or campaigns.poll() is None:
        pass
    assert rocks.poll() == ws.DEADLINE_EXIT and campaigns.poll() == 0     # each lane's stop is its own


def test_the_base_tests_run_once_they_are_not_of_the_current_model_and_only_then(tmp_path):
    """README's base tests (make ucs, make dtt) are part of the study: on a new model version (or a
    changed loading default) they run again, in the campaigns' lane (they take a shared core)."""
    import json
    from analysis.campaign import records
    plan = ws.steps([n for n, _ in ROCKS])
    base = next(s for s in plan if s.name.startswith("base tests"))
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN,))
    state = fake.state()
    assert not base.ready(state) and ws.lane(base) == "campaigns"
    state.base = False
    assert base.ready(state) and base.make(state) == ["ucs", "dtt"]
    state.defaults = ["ucs: v differs"]               # waits for the loading defaults, as every lab test
    assert not base.ready(state)
    for name, path in ws.BASE_TESTS.items():
        (tmp_path / os.path.dirname(path)).mkdir(parents=True)
    ucs, dtt = (tmp_path / p for p in ws.BASE_TESTS.values())
    current = records.read(os.path.join(ws.REPO, ws.BASE_TESTS["ucs"]))
    ucs.write_text(json.dumps(current))
    dtt.write_text(json.dumps(dict(records.read(os.path.join(ws.REPO, ws.BASE_TESTS["dtt"])))))
    assert ws.base_current(ws.BASE_TESTS["ucs"], str(tmp_path)) == (records.model_version(current) == records.MODEL_VERSION)
    ucs.write_text(json.dumps(dict(current, model_version=records.MODEL_VERSION - 1)))
    assert not ws.base_current(ws.BASE_TESTS["ucs"], str(tmp_path))
    os.remove(dtt)
    assert not ws.base_current(ws.BASE_TESTS["dtt"], str(tmp_path))


def test_locally_what_the_core_watch_says_is_printed_with_the_steps():
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN,))
    lanes = FakeLanes(fake)
    said, lines = iter(["warning: 1 of 2 cores free for 130 s while 1 run(s) wait"]), []
    plan = ws.steps([n for n, _ in ROCKS])
    assert ws.run_lanes(plan, fake.state, lanes.start, echo=lines.append, sleep=lanes.sleep,
                        watch=lambda: next(said, None)) == 0
    assert sum("cores free for 130 s" in line for line in lines) == 1


def test_the_plan_s_rate_of_a_kind_is_borrowed_while_its_campaign_has_few_records(tmp_path):
    """The envelope sweep's one record (φb 60°) is no rate for the rocks' envelopes: until it has
    MIN_RECORDS_PER_SCENE, the plan takes the confined scene's rate from the other campaigns (as the
    campaign runner does), not the pooled rate of that one record."""
    import json
    from analysis.campaign import campaign_runner as cr, records
    (tmp_path / "campaigns").mkdir()
    conf = ws.SCENE_OF_KIND["confined"]

    def campaign(name, scene, walls):
        folder, jobs = tmp_path / "results" / name, []
        folder.mkdir(parents=True)
        for i, wall in enumerate(walls):
            out = folder / f"j{i}.json"
            out.write_text(json.dumps(dict(wall_time_s=wall, model_version=records.MODEL_VERSION)))
            jobs.append({"description": f"j{i}", "!SCRIPT": scene, "OUT": str(out), "WD": 20})
        cr.write_table(str(tmp_path / "campaigns" / f"{name}.table"), jobs)
    for name in set(ws.RATE_CAMPAIGN.values()) - {ws.ENVELOPE_SWEEP}:
        campaign(name, ws.SCENE_OF_KIND["ucs"], [100.0, 100.0, 100.0])
    campaign(ws.ENVELOPE_SWEEP, conf, [5000.0])
    campaign("biaxial_cost", conf, [200.0, 300.0, 400.0])
    weight = cr.cost_weight({"!SCRIPT": conf, "WD": 20})
    assert ws.read_rates(str(tmp_path))["confined"] * weight == pytest.approx(300.0)
    # with records enough of its own, the campaign's own rate rules
    import shutil
    shutil.rmtree(tmp_path / "results" / ws.ENVELOPE_SWEEP)
    campaign(ws.ENVELOPE_SWEEP, conf, [500.0, 600.0, 700.0])
    assert ws.read_rates(str(tmp_path))["confined"] * weight == pytest.approx(600.0)


def test_the_envelopes_wait_for_their_w_d_check_and_stop_where_it_chose_another():
    """envelope_resolution's chosen w/d must be parameters.ENVELOPE_WD before the sweep's fit (the
    envelope calibrations' first guess) and any rock's envelope: otherwise they wait, naming both."""
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN, *ws.SCENE_CHECKS), envelope_wd_differs=[(30.0, 20.0)])
    for r in fake.rocks.values():
        r.calibrated, r.micro = True, f"{r.name}-four"
    plan = ws.steps([n for n, _ in ROCKS])
    state = fake.state()
    assert not state.envelope_wd_confirmed() and not state.relationship()
    text = "\n".join(ws.describe(plan, state))
    assert "waits  envelope of coal: the envelopes' w/d checked on the current model" in text
    assert run(fake) == 0
    calls = targets(fake)
    assert "envelope-resolution" in calls
    assert not any(c.startswith("envelope ROCK=") for c in calls) and "envelope-sweep" not in calls
    assert not any(r.envelope for r in fake.rocks.values())       # no envelope calibration either
    assert "chose w/d 30 where parameters.ENVELOPE_WD is 20" in ws._envelope_wd_wait(fake.state())
    # KEEP_DEFAULTS=1 goes on at the current w/d
    fake.keep_defaults = True
    assert fake.state().envelope_wd_confirmed() and fake.state().sweep_ready()


def test_the_envelope_w_d_check_reads_a_complete_campaign_of_the_current_model_only():
    from analysis.campaign import records
    ok = {"model_version": records.MODEL_VERSION, "campaign": {"complete": True}, "envelope_wd": 20.0}
    assert ws.envelope_wd_check(ok, 20.0) == []
    assert ws.envelope_wd_check(dict(ok, envelope_wd=45.0), 20.0) == [(45.0, 20.0)]
    assert ws.envelope_wd_check(dict(ok, campaign={"complete": False}), 20.0) is None
    assert ws.envelope_wd_check(dict(ok, model_version=records.MODEL_VERSION - 1), 20.0) is None
    assert ws.envelope_wd_check(None, 20.0) is None


def test_the_envelope_calibrations_start_once_the_sweep_s_fit_is_written_not_when_its_campaign_ends():
    """In two lanes the rocks' lane would otherwise start `make validate` as soon as the sweep's
    campaign is complete, while the campaigns' lane is still fitting its relationship: calibrate_rock
    then finds no relationship file and keeps the four-property calibrations, and validate, having
    run with that key, does not run again in the call."""
    fake = FakeStudy(complete=ws.FIRST + (ws.DEFAULTS_CAMPAIGN, *ws.SCENE_CHECKS, ws.ENVELOPE_SWEEP,
                                          ws.ENVELOPE_RESOLUTION))
    for r in fake.rocks.values():
        r.calibrated, r.micro = True, f"{r.name}-four"
    assert fake.state().sweep_ready() and not fake.state().relationship()
    lanes = FakeLanes(fake)
    plan = ws.steps([n for n, _ in ROCKS])
    assert ws.run_lanes(plan, fake.state, lanes.start, echo=lambda s: None, sleep=lanes.sleep) == 0
    fit = lanes.named("envelope-sweep")[0]
    validates = lanes.named("validate")
    assert any(v["start"] >= fit["end"] for v in validates)
    assert all(r.envelope for r in fake.rocks.values() if r.m_i)


def test_plan_says_what_the_w_d_the_check_chose_would_cost(monkeypatch, capsys):
    """Where make envelope-resolution chose another w/d than parameters.ENVELOPE_WD, PLAN=1 adds what
    taking it would cost (the study waits for that choice before any envelope)."""
    import dataclasses
    real = ws.read_state
    monkeypatch.setattr(ws, "read_state", lambda *a, **k: dataclasses.replace(real(*a, **k), envelope_wd=[(30.0, 20.0)]))
    run = ws.subprocess.run
    monkeypatch.setattr(ws.subprocess, "run",
                        lambda cmd, *a, **k: pytest.fail("PLAN=1 ran a step") if cmd and cmd[0] == "make" else run(cmd, *a, **k))
    assert ws.main(["PLAN=1"]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith("at the w/d make envelope-resolution chose (30; parameters.ENVELOPE_WD is 20)")
    assert float(re.search(r"envelopes (\d+\.\d) core-hours", last).group(1)) > 0


def ws_confinements(ucs):
    from analysis.calibration import envelope_target
    return envelope_target.confinements(ucs)
