# Flat-jointed BPM calibration in YADE.  `make calibrate ROCK=granite` (the main job) finds the
# micro-parameters of a rock; `make test` runs the test suite.  Every target installs what it needs.
SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -c
PY := /usr/bin/python3
YADE := yade -n -x
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
DEBIAN_PACKAGES := yade python3-numpy python3-scipy python3-pandas python3-statsmodels \
                   python3-matplotlib python3-pytest python3-pytest-xdist slurmctld slurmd slurm-client munge

# Lab-test inputs (paper's units); empty means the default of analysis/model/parameters.py
# (Table 3/4 of the paper).
PARAM_NAMES := E_STAR K_STAR T_BOND C_BOND PHI_B MU BROKEN_ROLLING G0 G0_RATIO WD SEED POROSITY RMAX_RMIN WIDTH HEIGHT \
               V_PLATEN RATE_SCALED DENSITY_SCALING INERTIA_SCALING KEEPER_STEPS DT_SAFETY DAMPING STOP_FRACTION KE_TARGET MAX_STRAIN POST_PEAK \
               ELASTIC_ONLY ALL_EFFECTS PICTURE VTK CARVED SIGMA3 RIGID_SIDES DIAMETER JAW_ANGLE
PARAM_ARGS = $(foreach p,$(PARAM_NAMES),$(p)=$($(p)))
PARAM_ENV = $(foreach p,$(PARAM_NAMES),FJM_$(p)='$($(p))') FJM_OUT='$(OUT)'
# yade's banner lines go to stdout; keep the scene's own output
# a single test inside `make study` holds one of the study's shared cores while it runs (else nothing)
CLAIM := $(PY) -m analysis.campaign.core_slots --
QUIET_YADE := grep -v -E "^(Welcome to Yade|Using python version|TCP python prompt|XMLRPC info provider|Running script)" || true

.PHONY: setup planner-fit ucs biaxial brazilian dtt envelope biaxial-cost envelope-sweep envelope-resolution brazilian-rate bts-ratio bts-rocks findings test clean-cache cost-accuracy benchmark benchmark-body-order sensitivity wd-sweep regression calibrate validate \
        model-change stop-rule g0-rule crack-thresholds slurm-local benchmark-executors regression-design study carving results-summary \
        campaign-costs campaigns
JOBS ?= 2
# where campaign jobs and calibration runs execute: local (yade-batch, JOBS at a time) or slurm
# (one job array; PARTITION, ACCOUNT, TIME per task, CPUS_PER_TASK, SBATCH_ARGS)
EXECUTOR ?= local
SLURM_ARGS = --partition '$(PARTITION)' --account '$(ACCOUNT)' --time '$(TIME)' \
             --cpus-per-task '$(or $(CPUS_PER_TASK),1)' --sbatch-args '$(SBATCH_ARGS)'
# FINISH_BY=HH:MM: when this machine stops (a session's end); the runner then orders the jobs so that
# the last hour runs ones that end before it, instead of starting long ones that would be lost
# PLAN=1 on any target that runs simulations: what it would run and cost, nothing run, nothing written
# (a campaign's target: the runner's --estimate of the jobs it has left; its analysis, which would
# rewrite results/ from the records as they are, is skipped, as are single tests and benchmarks)
PLANNING = $(filter 1,$(PLAN))
# (`echo … || command`: the echo succeeds, so the command, pipe included, does not run)
UNLESS_PLAN = $(if $(PLANNING),echo "PLAN=1: skipped (nothing run, nothing written)" ||,)
RUNNER = $(PY) -m analysis.campaign.campaign_runner --executor '$(EXECUTOR)' $(SLURM_ARGS) -j $(JOBS) \
         --finish-by '$(FINISH_BY)' $(if $(PLANNING),--estimate)

# the main job's rock when none is named (neither ROCK= nor NAME=)
ROCK ?= $(if $(NAME),,granite)

## setup: install YADE and Debian's python3 packages (idempotent, quick when already there)
setup:
	@if command -v yade >/dev/null 2>&1 && command -v yade-batch >/dev/null 2>&1 && \
	    $(PY) -c "import numpy, scipy, pandas, statsmodels, matplotlib, pytest, xdist" 2>/dev/null; then \
	  echo "setup: yade and python packages present"; \
	else \
	  $(SUDO) apt-get update && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y --no-install-recommends $(DEBIAN_PACKAGES); \
	fi

## slurm-local: a single-node SLURM on this machine (root; idempotent), to try EXECUTOR=slurm
slurm-local: setup
	$(PY) -m analysis.campaign.executors.slurm_local

## benchmark-executors: the same small campaign through yade-batch and through SLURM, timed in one run
benchmark-executors: slurm-local
	$(UNLESS_PLAN) $(PY) -m analysis.studies.benchmark_executors

## ucs: one uniaxial compression test (record: OUT, default results/ucs/ucs_wd<WD>_seed<SEED>.json)
ucs: setup
	@$(PY) -m analysis.model.parameters ucs $(PARAM_ARGS)
	@$(UNLESS_PLAN) $(PARAM_ENV) $(CLAIM) $(YADE) yade_scripts/uniaxial_compression.py 2>&1 | $(QUIET_YADE)

## biaxial: one confined compression test at SIGMA3 (MPa) (record: OUT, default results/biaxial/biaxial_s3-<SIGMA3>_wd<WD>_seed<SEED>.json)
biaxial: setup
	@$(PY) -m analysis.model.parameters biaxial $(PARAM_ARGS)
	@$(UNLESS_PLAN) $(PARAM_ENV) $(CLAIM) $(YADE) yade_scripts/confined_compression.py 2>&1 | $(QUIET_YADE)

## brazilian: one Brazilian (diametral compression) test of a disc of DIAMETER (m, default 54 mm) carved at resolution WD
##   (record: OUT, default results/brazilian/brazilian_wd<WD>_seed<SEED>.json)
brazilian: setup
	@$(PY) -m analysis.model.parameters brazilian $(PARAM_ARGS)
	@$(UNLESS_PLAN) $(PARAM_ENV) $(CLAIM) $(YADE) yade_scripts/brazilian.py 2>&1 | $(QUIET_YADE)

## dtt: one direct tension test (record: OUT, default results/dtt/dtt_wd<WD>_seed<SEED>.json)
dtt: setup
	@$(PY) -m analysis.model.parameters dtt $(PARAM_ARGS)
	@$(UNLESS_PLAN) $(PARAM_ENV) $(CLAIM) $(YADE) yade_scripts/direct_tension.py 2>&1 | $(QUIET_YADE)

## test: the test suite (tiny specimens and a real single-node SLURM), in two pytest-xdist workers, one per
##   core (each test is one single-threaded scene or less): about 10 minutes on two cores
test: setup
	$(PY) -m pytest -q -n 2 tests

clean-cache:
	rm -rf cache/specimens

## cost-accuracy: the accuracy/time campaign (resumable) and its table, plot and chosen defaults
cost-accuracy: setup
	$(RUNNER) campaigns/cost_accuracy.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.cost_accuracy

## benchmark-body-order: a step's cost with the particles in the packing's random order and numbered row by row
##   (what a renumbered specimen, a new model version, would save), timed in one run (WD=45 default)
benchmark-body-order: setup
	$(UNLESS_PLAN) FJM_WD='$(or $(WD),45)' $(YADE) yade_scripts/benchmarks/body_order.py 2>&1 | grep '^body_order:'

## benchmark: defaults vs a naive scene and vs every effect on, timed in one run (WD=45 default)
benchmark: setup
	$(UNLESS_PLAN) WD='$(WD)' $(PY) -m analysis.studies.benchmark_loading

## model-change: the corrected model at the Table 4 base, w/d 45, seeds 1-3, against the old one's records
model-change: setup
	$(RUNNER) campaigns/model_change.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.model_change

## stop-rule: w/d 10 tests by the default rule and followed to half their peak; every candidate rule replayed
stop-rule: setup
	$(RUNNER) campaigns/stop_rule.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.stop_rule

## g0-rule: g0 = R/6 against the fixed 1e-4 m at w/d 20 and 30 (w/d 45 from model-change)
g0-rule: setup model-change
	$(RUNNER) campaigns/g0_rule.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.g0_rule

## sensitivity: one-at-a-time campaign at w/d 45 (resumable), Table 5, Fig 8, the rate effect and the report
sensitivity: setup
	$(RUNNER) campaigns/sensitivity.table campaigns/sensitivity_fixed_speed.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.sensitivity

## wd-sweep: 11 ratios x 10 seeds of UCS tests (resumable), Fig 7, COV table and report
wd-sweep: setup
	$(RUNNER) campaigns/wd_sweep.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.wd_sweep

## regression: the 46-set campaign (32 Sobol, 4 more of the sequence, 10 weak-rock; resumable), fits of Eqs 15/17/19/20, coefficients.json, report
##   FIT_ONLY=1 fits the records already there without running more jobs (a partial campaign is
##   marked as such in coefficients.json and the report)
regression: setup
	if [ -z '$(FIT_ONLY)' ]; then $(RUNNER) campaigns/regression.table; fi
	$(UNLESS_PLAN) $(PY) -m analysis.fits.regression

## crack-thresholds: crack initiation and damage (σci/σc, σcd/σc) of the regression's UCS curves, fitted on
##   k*, t/c, φb, against the lab's ranges; the calibrated rocks placed on the fit; the base under the
##   default and the reference loading (cost-accuracy's runs); results/crack_thresholds/
crack-thresholds: setup
	$(RUNNER) campaigns/regression.table campaigns/cost_accuracy.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.crack_thresholds

## regression-design: how many Sobol sets the fit needs: prefixes of a finished campaign refitted (default: model
##   version 2's 74 sets, results/regression/model_v2/; OLD=<rev> the runs at a revision, e.g. version 1's
##   OLD=b497748; RUNS=<runs.csv> for another); results/regression_design/
regression-design: setup
	$(PY) -m analysis.studies.regression_design RUNS='$(RUNS)' OLD='$(OLD)'

## calibrate: micro-parameters for ROCK=<name in campaigns/rocks.csv>, or NAME= UCS= TS= E= NU=
##   (PLAN=1: the first guess and what each stage would cost, nothing run)
calibrate: setup
	$(PY) -m analysis.calibration.calibrate_rock ROCK='$(ROCK)' NAME='$(NAME)' UCS='$(UCS)' TS='$(TS)' E='$(E)' NU='$(NU)' \
	    PHI_B='$(PHI_B)' SEEDS='$(SEEDS)' MAX_ITER='$(MAX_ITER)' ELASTIC_ITER='$(ELASTIC_ITER)' WD='$(WD)' JOBS='$(JOBS)' MODULUS='$(MODULUS)' \
	    MI='$(MI)' PHI='$(PHI)' ENVELOPE='$(ENVELOPE)' ENVELOPE_FIT='$(ENVELOPE_FIT)' TS_TEST='$(TS_TEST)' BTS_FIT='$(BTS_FIT)' \
	    FINISH_BY='$(FINISH_BY)' PLAN='$(PLAN)' \
	    EXECUTOR='$(EXECUTOR)' PARTITION='$(PARTITION)' ACCOUNT='$(ACCOUNT)' TIME='$(TIME)' \
	    CPUS_PER_TASK='$(CPUS_PER_TASK)' SBATCH_ARGS='$(SBATCH_ARGS)'

## envelope: failure envelope of ROCK=<calibrated rock> (or NAME= with micro-parameters, UCS= optional):
##   LEVELS confinements from 0 to UCS/2 x SEEDS confined tests (resumable), Mohr-Coulomb and Hoek-Brown fits,
##   results/envelope/<rock>.json, .png, _failures.png (PLAN=1: the confinements and the core-hours, nothing run)
envelope: setup
	$(PY) -m analysis.studies.envelope_study ROCK='$(if $(NAME),,$(ROCK))' NAME='$(NAME)' UCS='$(UCS)' MI='$(MI)' \
	    E_STAR='$(E_STAR)' K_STAR='$(K_STAR)' T_BOND='$(T_BOND)' C_BOND='$(C_BOND)' PHI_B='$(PHI_B)' MU='$(MU)' \
	    WD='$(WD)' SEEDS='$(SEEDS)' LEVELS='$(LEVELS)' JOBS='$(JOBS)' FIT_ONLY='$(FIT_ONLY)' ANY_MODEL='$(ANY_MODEL)' \
	    FINISH_BY='$(FINISH_BY)' PLAN='$(PLAN)' \
	    EXECUTOR='$(EXECUTOR)' PARTITION='$(PARTITION)' ACCOUNT='$(ACCOUNT)' TIME='$(TIME)' \
	    CPUS_PER_TASK='$(CPUS_PER_TASK)' SBATCH_ARGS='$(SBATCH_ARGS)'

## biaxial-cost: confined compression at sigma3 = 35 MPa, loading settings x 3 seeds (w/d 20, the default also at 30), and the two side
##   boundaries at 10 MPa (resumable); results/biaxial_cost/ table, plot, chosen loading, report
biaxial-cost: setup
	$(RUNNER) campaigns/biaxial_cost.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.cost_accuracy biaxial_cost

## envelope-sweep: phi_b, mu, a point of k* and two of t/c, and the broken interfaces' rotation limit around the base,
##   4 confinements x 3 seeds, w/d 20 (parameters.ENVELOPE_WD)
##   (resumable); results/envelope_sweep/ table (phi, c, m_i per point), figure, report
envelope-sweep: setup
	$(RUNNER) campaigns/envelope_sweep.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.envelope_sweep

## envelope-resolution: whether the envelopes' w/d resolves the confined strength: the base at sigma3 = 36 MPa,
##   w/d 20 (6 seeds), 30 (3 seeds) and 45 (1 seed), unconfined at w/d 20 (resumable); results/envelope_resolution/
##   table, the curves compared at fixed strains, chosen envelope w/d (make study waits for it before the envelopes), report
envelope-resolution: setup
	$(RUNNER) campaigns/envelope_resolution.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.envelope_resolution

## brazilian-rate: the Brazilian test's loading settings at the base x 3 seeds (w/d 45; resumable); results/brazilian_rate/
brazilian-rate: setup
	$(RUNNER) campaigns/brazilian_rate.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.cost_accuracy brazilian_rate

## bts-ratio: a Brazilian test and a DTT at the base and a few points of k*, t, phi_b x 3 seeds (w/d 45; resumable);
##   results/bts_ratio/ table.csv, report.md
bts-ratio: setup
	$(RUNNER) campaigns/bts_ratio.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.bts_ratio

## bts-rocks: a Brazilian test of every calibrated rock on each calibration seed (resumable), paired with the
##   calibration's direct tension test of that seed; results/bts_rocks/ table.csv, report.md, bts_over_ts.png
bts-rocks: setup
	$(PY) -m analysis.studies.bts_rocks ROCKS='$(ROCKS)' JOBS='$(JOBS)' FIT_ONLY='$(FIT_ONLY)' FINISH_BY='$(FINISH_BY)' PLAN='$(PLAN)' \
	    EXECUTOR='$(EXECUTOR)' PARTITION='$(PARTITION)' ACCOUNT='$(ACCOUNT)' TIME='$(TIME)' \
	    CPUS_PER_TASK='$(CPUS_PER_TASK)' SBATCH_ARGS='$(SBATCH_ARGS)'

## carving: a 54 x 108 mm rectangle carved from a block against the specimen packed in its walls (packing
##   statistics at w/d 10/20/45 x 3 seeds; UCS with capped ends at w/d 45 x 3 seeds; resumable);
##   results/carving/ table.csv, ucs.csv, report.md
carving: setup
	$(RUNNER) campaigns/carving.table
	$(UNLESS_PLAN) $(PY) -m analysis.studies.carving

## findings: what the corrected model changed in the paper's findings (Table 5, Eqs 15-20, UCS/TS, size effect),
##   old model (from git history) against new; results/model_change/findings.json, findings.md
findings: setup
	$(PY) -m analysis.studies.findings OLD='$(OLD)'

## campaigns: the jobs of several campaigns as one pool of JOBS cores, in the order given, without their analyses
##   (TABLES="biaxial_cost regression": names under campaigns/); no core idles on a campaign's last job, and
##   with FINISH_BY short jobs of a later campaign fill the time before the stop. Then `make <study>` analyses each.
##   FILL="wd_sweep": campaigns whose jobs only fill (near the stop, or beside the others' last jobs)
campaigns: setup
	@if [ -z '$(TABLES)' ]; then echo 'TABLES="<campaign> ...": the campaigns under campaigns/ to run as one pool' >&2; exit 2; fi
	$(RUNNER) $(foreach t,$(TABLES),campaigns/$(t).table) $(foreach t,$(FILL),--fill campaigns/$(t).table)

## campaign-costs: what every campaign has left and its estimated core-hours and wall time on JOBS cores (runs nothing)
campaign-costs: setup
	$(PY) -m analysis.campaign.campaign_runner --estimate -j $(JOBS) campaigns/*.table

## planner-fit: the confined test's cost terms of the planner (campaign_runner.CONFINED_COST_PER_SIGMA3,
##   CONFINED_WD_EXPONENT) fitted on the finished confined runs, beside the values in use (runs nothing)
planner-fit: setup
	$(PY) -m analysis.campaign.planner_fit

## results-summary: README's results block, from the committed results (a test checks it is up to date)
results-summary: setup
	$(PY) -m analysis.studies.results_summary

## study: the whole study on the current model (analysis/campaign/whole_study.py): every campaign, the regression, the
##   five calibrations (and the envelope ones), the envelopes, the Brazilian tests and every analysis, each step once
##   its inputs are complete; resumable (run it again to go on), FINISH_BY-aware; PLAN=1 shows what is ready and what waits;
##   the loading defaults are re-checked first (make cost-accuracy): if it chose others, the lab tests wait (KEEP_DEFAULTS=1: go on)
study: setup
	$(PY) -m analysis.campaign.whole_study FINISH_BY='$(FINISH_BY)' PLAN='$(PLAN)' KEEP_DEFAULTS='$(KEEP_DEFAULTS)' \
	    JOBS='$(JOBS)' EXECUTOR='$(EXECUTOR)' \
	    PARTITION='$(PARTITION)' ACCOUNT='$(ACCOUNT)' TIME='$(TIME)' CPUS_PER_TASK='$(CPUS_PER_TASK)' \
	    SBATCH_ARGS='$(SBATCH_ARGS)'

## validate: calibrate every rock of the table (keeping results already there; locally all at once, sharing JOBS
##   cores longest UCS test first, logs in cache/logs/validate/), then Tables 6-7, R2, AAREP, Fig 12;
##   ROCKS=granite,sandstone: those rocks only (the others' results kept); PLAN=1: every rock's plan (what it
##   would run and cost), nothing runs
validate: setup
	$(PY) -m analysis.calibration.calibrate_all ROCKS='$(ROCKS)' JOBS='$(JOBS)' FINISH_BY='$(FINISH_BY)' PLAN='$(PLAN)' \
	    EXECUTOR='$(EXECUTOR)' PARTITION='$(PARTITION)' ACCOUNT='$(ACCOUNT)' TIME='$(TIME)' \
	    CPUS_PER_TASK='$(CPUS_PER_TASK)' SBATCH_ARGS='$(SBATCH_ARGS)'
	if [ '$(PLAN)' != 1 ]; then $(PY) -m analysis.calibration.validation; fi
