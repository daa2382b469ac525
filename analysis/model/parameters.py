"""The parameter contract shared by the make targets, the YADE scenes and yade-batch tables.

Every input of a lab test has one name (the make variable, the parameter-table column and the
key in the result record), one unit, a default and an allowed range.  Defaults are the paper's
Table 3 (specimen, boundary) and Table 4 (constitutive base) values; the residual friction
coefficient MU is not given by the paper and defaults to 0.5.

``validate(values)`` is called before anything is simulated or written: a value that is not a
number, or lies outside its physical range, raises ``ParameterError`` naming the parameter, its
unit and its allowed range.

Command line: ``/usr/bin/python3 -m analysis.model.parameters [ucs|dtt] NAME=VALUE ...`` validates and
exits 2 on the first bad value (the make targets call it before they start YADE).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass


class ParameterError(ValueError):
    """A lab-test input is not a number or lies outside its allowed range."""


@dataclass(frozen=True)
class Spec:
    name: str
    default: float
    unit: str
    low: float
    high: float
    low_open: bool = False   # True: the lower bound itself is not allowed
    high_open: bool = False
    integer: bool = False
    meaning: str = ""

    def range_text(self) -> str:
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"{lo}{self.low:g}, {self.high:g}{hi}{unit}"

    def check(self, raw) -> float:
        try:
            value = float(raw)
        except (TypeError, ValueError):
            raise ParameterError(
                f"{self.name}={raw!r} is not a number; allowed range {self.range_text()} ({self.meaning})"
            ) from None
        bad = (not math.isfinite(value)
               or value < self.low or value > self.high
               or (self.low_open and value == self.low)
               or (self.high_open and value == self.high))
        if self.integer and math.isfinite(value) and value != int(value):
            bad = True
        if bad:
            kind = "an integer in " if self.integer else ""
            raise ParameterError(
                f"{self.name}={raw} is out of range: it must be {kind}{self.range_text()} ({self.meaning})"
            )
        return int(value) if self.integer else value


# Micro-parameters (paper's units), specimen, and the loading cost controls.
SPECS = {s.name: s for s in [
    # constitutive micro-parameters, Table 4 base
    Spec("E_STAR", 20.0, "GPa", 0.0, 1e4, low_open=True, meaning="effective modulus E* of the bonds"),
    Spec("K_STAR", 2.0, "", 0.0, 100.0, low_open=True, meaning="stiffness ratio k* = kn/ks"),
    Spec("T_BOND", 4.0, "MPa", 0.0, 1e5, low_open=True, meaning="bond tensile strength t"),
    Spec("C_BOND", 40.0, "MPa", 0.0, 1e5, low_open=True, meaning="bond cohesion c"),
    Spec("PHI_B", 35.0, "deg", 0.0, 90.0, high_open=True, meaning="local friction angle phi_b"),
    Spec("MU", 0.5, "", 0.0, 10.0, meaning="residual friction coefficient of broken bonds"),
    Spec("BROKEN_ROLLING", 1, "", 0, 1, integer=True,
         meaning="1: a broken flat joint resists rotation up to r̄|Fn| (the flat joint's interlock); "
                 "0: it carries no moment (a broken parallel bond), to measure what the interlock does"),
    Spec("G0", 1e-4, "m", 0.0, 1e-2, meaning="installation gap g0: pairs closer than this are bonded "
                                            "(a fixed length; used when G0_RATIO is 0)"),
    Spec("G0_RATIO", 1.0 / 6.0, "", 0.0, 2.0, meaning="installation gap over the nominal mean radius w/(2 w/d) "
                                                     "(1/6: the paper's 1e-4 m at w/d 45); 0: the fixed gap G0 instead"),
    # specimen, Table 3
    Spec("WD", 45.0, "", 4.0, 200.0, meaning="specimen width over median particle diameter w/d"),
    Spec("SEED", 1, "", 0, 2**31 - 1, integer=True, meaning="random seed of the packing"),
    Spec("POROSITY", 0.16, "", 0.0, 1.0, low_open=True, high_open=True,
         meaning="target 2D porosity of the packing"),
    Spec("RMAX_RMIN", 1.66, "", 1.0, 10.0, meaning="ratio of largest to smallest radius"),
    Spec("WIDTH", 0.054, "m", 0.0, 10.0, low_open=True, meaning="specimen width"),
    Spec("HEIGHT", 0.108, "m", 0.0, 10.0, low_open=True, meaning="specimen height"),
    # loading cost controls (what the accuracy/time study tunes)
    Spec("V_PLATEN", 0.02, "m/s", 0.0, 100.0, low_open=True,
         meaning="velocity of each platen or grip at the Table 4 base (see RATE_SCALED)"),
    Spec("RATE_SCALED", 1, "", 0, 1, integer=True,
         meaning="1: scale the speed with the bond strength and E* so that every set fails after as many "
                 "elastic wave transits as the base does (analysis.lab.loading); 0: V_PLATEN for every set"),
    Spec("DENSITY_SCALING", 10.0, "", 1.0, 1e8, meaning="factor on the real density 2650 kg/m3"),
    Spec("INERTIA_SCALING", 1.0, "", 1.0, 1e4,
         meaning="factor on each particle's rotational inertia m R^2/2 (on top of DENSITY_SCALING); the base's "
                 "time step is limited by rotation, so up to about 1.7 it lengthens the step"),
    Spec("KEEPER_STEPS", 10, "", 1, 1000, integer=True,
         meaning="steps between two passes of the broken-interface rule (analysis.model.flatjoint)"),
    Spec("DT_SAFETY", 0.4, "", 0.0, 1.0, low_open=True,
         meaning="time step as a fraction of the critical one (above 1 is unstable)"),
    Spec("DAMPING", 0.5, "", 0.0, 1.0, high_open=True, meaning="local (Cundall) damping coefficient"),
    Spec("STOP_FRACTION", 0.8, "", 0.0, 1.0, low_open=True, high_open=True,
         meaning="stop once the post-peak stress has fallen to this fraction of the peak"),
    Spec("KE_TARGET", 0.0, "", 0.0, 1.0,
         meaning="adaptive loading: kinetic energy over platen work the platen speed is governed to (0: fixed speed)"),
    Spec("ELASTIC_ONLY", 0, "", 0, 1, integer=True,
         meaning="1: UCS scene measures E and nu only and stops once its initial window has ended (0.2 % of the bonds broken)"),
    Spec("ALL_EFFECTS", 0, "", 0, 1, integer=True,
         meaning="1: switch on every effect (gravity, energy tracking, side walls, sampling every check) to measure their cost"),
    Spec("MAX_STRAIN", 0.03, "", 0.0, 1.0, low_open=True,
         meaning="stop in any case at this axial strain"),
    Spec("POST_PEAK", 0.0, "", 0.0, 1.0, high_open=True,
         meaning="follow the softening branch down to this fraction of the peak (0: stop by STOP_FRACTION)"),
    Spec("PICTURE", 1, "", 0, 1, integer=True,
         meaning="1: save a picture of the failed specimen (cracks by mode) beside the curve"),
    Spec("VTK", 0, "", 0, 1, integer=True,
         meaning="1: also write YADE's VTK files of the final state (spheres, bonds) for ParaView"),
    # uniaxial compression only
    Spec("CARVED", 0, "", 0, 1, integer=True,
         meaning="UCS test: 1 = the specimen is carved from a larger packed block (as the Brazilian disc) and its "
                 "rough ends are capped (the particles within a median diameter of each end ride with the platen)"),
    # confined (biaxial) compression only
    Spec("SIGMA3", 0.0, "MPa", 0.0, 1e4, meaning="confining stress on the specimen's sides (confined compression)"),
    # Brazilian (diametral compression) only
    Spec("DIAMETER", 0.054, "m", 0.0, 10.0, low_open=True,
         meaning="Brazilian disc diameter (ISRM: 54 mm); the resolution WD is the diameter over the median particle diameter"),
    Spec("JAW_ANGLE", 20.0, "deg", 0.0, 90.0, low_open=True,
         meaning="Brazilian test: arc of the disc's rim, at its top and bottom, that each rigid jaw loads (angle at the centre)"),
    Spec("RIGID_SIDES", 0, "", 0, 1, integer=True,
         meaning="confined compression: 0 = a pressure on the outermost particles (flexible, as a membrane); "
                 "1 = servo-controlled rigid frictionless walls"),
]}

# Inputs of each lab test, in the order they are listed in records.
MICRO = ["E_STAR", "K_STAR", "T_BOND", "C_BOND", "PHI_B", "MU", "BROKEN_ROLLING", "G0", "G0_RATIO"]
SPECIMEN = ["WD", "SEED", "POROSITY", "RMAX_RMIN", "WIDTH", "HEIGHT"]
LOADING = ["V_PLATEN", "RATE_SCALED", "DENSITY_SCALING", "INERTIA_SCALING", "KEEPER_STEPS", "DT_SAFETY", "DAMPING", "STOP_FRACTION", "KE_TARGET", "MAX_STRAIN", "POST_PEAK", "ELASTIC_ONLY", "ALL_EFFECTS", "PICTURE", "VTK"]
ALL = MICRO + SPECIMEN + LOADING
# inputs only some tests have
TEST_ONLY = {"ucs": ["CARVED"], "biaxial": ["SIGMA3", "RIGID_SIDES"], "brazilian": ["DIAMETER", "JAW_ANGLE"]}
# the side walls hold σ3 at most at this fraction of E*: bond overlaps then stay below about 5 % of a
# particle diameter (δ/2R ≈ σ3/E*), the limit of the small-overlap contact law
SIGMA3_MAX_OVER_E_STAR = 0.05


def inputs_of(test: str = None) -> list:
    """Names of the inputs of ``test`` (every test's, plus its own)."""
    return ALL + TEST_ONLY.get(test, [])

REAL_DENSITY = 2650.0  # kg/m3, a quartz-rich rock grain


# Loading defaults of each lab test where they differ from the common ones above, chosen by the
# accuracy/time study (``make cost-accuracy``, results/cost_accuracy/chosen.json), except the
# stop fraction, which the stop-rule study sets (``make stop-rule``, results/stop_rule/chosen.json).
# UCS (model version 3, seeds 1-3): the real density, platens at 0.02 m/s and the rotational inertia
# scaled by 1.7 (setting "ds1_inertia1.7": UCS +0.24 % of real density at 0.01 m/s, rate trend of all
# 27 runs +0.09 %; E, ν within 0.1 %), 22 % fewer steps than without the scaling ("ds1", +0.5 %, the
# version-2 choice).  On version 3 the scaling does not move UCS by itself (-0.64 ± 0.76 % at a given
# rate; version 2: -1.3 ± 0.6 %, when it was ruled out); ten times the density is +3.9 % by the trend.
# Stop once the
# stress has fallen to 80 % of the peak, at least 10 % of the peak strain past it
# (analysis.lab.loading.PEAK_CONFIRM_STRAIN): the cheapest rule that found the peak of every test
# followed down to half its peak, with a margin of one grid step.
# DTT: real density, grips at 0.0025 m/s and the rotational inertia scaled by 1.7 (setting
# "inertia1.7": TS within 0.4 % of the slowest DTT, 22 % fewer steps than without the scaling);
# at the paper's 0.02 m/s the DTT, which fails at ~30 times less strain, is dynamic and TS comes
# out 10-18 % high.
TEST_DEFAULTS = {"ucs": {"STOP_FRACTION": 0.8, "DENSITY_SCALING": 1.0, "INERTIA_SCALING": 1.7},
                 "dtt": {"DENSITY_SCALING": 1.0, "V_PLATEN": 0.0025, "INERTIA_SCALING": 1.7}}
# Confined compression loads like the UCS test: at σ3 = 0 it is the UCS test, and its own accuracy/time
# sweep at σ3 = 35 MPa (results/biaxial_cost/, w/d 20, 3 seeds, model version 3) chose the same loading,
# the UCS test's rotational inertia scaled by 1.7 included ("inertia1.7": σ1 −0.5 % and the first
# peak +0.7 % off the reference, in 23 % fewer steps than at the real inertia, which was −2.4 % off
# on σ1).  With that scaling the isotropic stage's servo used to oscillate (a w/d-10 specimen never
# reached σ3 = 5 MPa in 400,000 steps); it now halves its gain when it overshoots
# (analysis.lab.loading.IsotropicServo).  The faster settings it tried are within the campaign's
# resolution on σ1 there but the UCS study's rate trend rules them out at σ3 = 0 (+2.2 to +5.1 %); the
# campaign resolves σ1 to about 3 % only (each run climbs its own saw teeth after about 1.5 % strain).
TEST_DEFAULTS["biaxial"] = dict(TEST_DEFAULTS["ucs"])
# The envelopes' resolution (`make envelope`, `make envelope-sweep`): w/d 20, not the calibration's 45.
# A 5-level envelope of the base costs at most about 1.3 core-hours at w/d 20, 17 at w/d 45 (version 2: 3, 39; results/biaxial_cost/
# chosen.json, envelope_cost).  At σ3 = 35 MPa w/d 30 gave σ1 +11.0 ± 6.2 % (Welch, 3 seeds each, model
# version 3; version 2: +9.7 ± 7.8 %) and E +2.1 ± 1.0 % over w/d 20 (results/biaxial_cost/resolution.csv),
# within two standard errors on σ1; the UCS at w/d 20 is 70.5 MPa over 4 seeds against 69.8 at w/d 45 (results/wd_sweep/).
# Confirmed by its own campaign (results/envelope_resolution/, 13 runs at σ3 = 36 MPa): w/d 30 +2.6 ± 8.2 %
# and w/d 45 (one run) +5.6 ± 9.7 % over w/d 20's 6 seeds on the largest σ1, +1.4 ± 4.7 % and +10.2 ± 7.3 %
# on the first peaks; E +2.2 ± 0.7 % at w/d 30.
ENVELOPE_WD = 20.0
# Where a confined test stops if it has not peaked (MAX_STRAIN; the UCS test's 3 % default is too short):
# confined specimens fail at larger strains, and at σ3 = UCS/2 some climb again to a new high after a
# first failure (envelope_resolution: the largest σ1 at up to 3.9 % strain).  Every confined test that
# measures an envelope stops there: `make envelope`, the envelope sweep (whose relationship is the
# envelope calibration's first guess), the w/d check, and the envelope calibration's confined tests,
# so that a calibrated m_i is the m_i `make envelope` measures.
ENVELOPE_MAX_STRAIN = 0.08
# The Brazilian disc splits at the first peak, then carries more load as a cracked structure (w/d 30:
# split at 3.1 MPa, a 13 % drop, then up to 11.8 MPa): BTS is that peak (loading.SPLIT_DROP; its
# STOP_FRACTION is recorded but not used).  Loading from its
# rate sweep (results/brazilian_rate/, w/d 45, 3 seeds): the real density at 0.0025 m/s is within
# 0.11 % of the reference (0.00125 m/s) on model version 3 (0.19 % on version 2); at ten times the
# real density the split's drop was smoothed (version 2: missed on a seed at 0.005 and 0.01 m/s, BTS
# 2.4 and 3.1 times the split's; seen by 4.1 % only at 0.0025 m/s, which the study's split margin
# rules out).  The UCS test's rotational inertia scaling ("ds1_inertia1.7") put BTS 3.8 % off the
# reference (paired sd 6.8 %): the Brazilian test keeps the real inertia.
TEST_DEFAULTS["brazilian"] = {"DENSITY_SCALING": 1.0, "V_PLATEN": 0.0025, "STOP_FRACTION": 0.95}
TESTS = tuple(TEST_DEFAULTS)


def defaults(test: str = None) -> dict:
    values = {name: SPECS[name].default for name in inputs_of(test)}
    values.update(TEST_DEFAULTS.get(test, {}))
    return values


# Cundall's local damping can amplify a particle's force by (1 + DAMPING), which shortens the
# stable time step by sqrt(1 + DAMPING).  Measured on this scene (w/d 10, unbreakable bonds):
# DT_SAFETY 0.5 with DAMPING 0.5 (0.61) stable, with 0.6 (0.63) unstable.
STABILITY_LIMIT = 0.6


def validate(values: dict, test: str = None) -> dict:
    """Return the checked inputs (the test's defaults filled in); raise ParameterError on the first
    bad one."""
    known = inputs_of(test)
    unknown = [k for k in values if k not in known]
    if unknown:
        only = {k: t for t, names in TEST_ONLY.items() for k in names}
        why = "; ".join(f"{k} is an input of the {only[k]} test only" for k in unknown if k in only)
        raise ParameterError(f"unknown parameter(s) {', '.join(sorted(unknown))}{' (' + why + ')' if why else ''}; "
                             f"known: {', '.join(known)}")
    checked = defaults(test)
    for name, raw in values.items():
        checked[name] = SPECS[name].check(raw)
    effective = checked["DT_SAFETY"] * math.sqrt(1.0 + checked["DAMPING"])
    if effective > STABILITY_LIMIT:
        raise ParameterError(
            f"DT_SAFETY={checked['DT_SAFETY']:g} with DAMPING={checked['DAMPING']:g} cannot be stable: "
            f"DT_SAFETY*sqrt(1+DAMPING) = {effective:.3f} must be at most {STABILITY_LIMIT} "
            f"(allowed DT_SAFETY <= {STABILITY_LIMIT / math.sqrt(1 + checked['DAMPING']):.3f} at this damping)")
    if "SIGMA3" in checked:
        high = SIGMA3_MAX_OVER_E_STAR * 1e3 * checked["E_STAR"]
        if checked["SIGMA3"] > high:
            raise ParameterError(
                f"SIGMA3={checked['SIGMA3']:g} MPa is beyond what the scene can hold at E_STAR={checked['E_STAR']:g} GPa: "
                f"allowed range [0, {high:g}] MPa ({SIGMA3_MAX_OVER_E_STAR:g} E*, where bond overlaps reach about "
                f"{100 * SIGMA3_MAX_OVER_E_STAR:g} % of a particle diameter)")
    return checked


def _main(argv) -> int:
    pairs, test = {}, None
    if argv and argv[0] in TESTS:
        test, argv = argv[0], argv[1:]
    for arg in argv:
        if "=" not in arg:
            print(f"error: expected NAME=VALUE, got {arg!r}", file=sys.stderr)
            return 2
        name, raw = arg.split("=", 1)
        if raw == "":
            continue  # unset make variable: keep the default
        pairs[name] = raw
    try:
        validate(pairs, test)
    except ParameterError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
