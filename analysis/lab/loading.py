"""How fast a lab test loads its specimen: the platen (grip) speed rule and the start-up ramp.

Quasi-static means many elastic wave transits before failure.  With both platens at speed v, a
specimen of height H that fails at axial strain ε_f is loaded for T_f = ε_f H / (2 v), and a wave
crosses it in T_w = H / c_w with c_w = sqrt(E*/ρ) (ρ the scaled density), so the number of
transits to failure is

    N = T_f / T_w = ε_f c_w / (2 v).

At a fixed speed N varies with the micro-parameters: ε_f ∝ S / E* (S a bond strength; UCS/c,
TS/t and E/E* are order-one ratios) and c_w ∝ sqrt(E*), so N ∝ S / (sqrt(E*) v).  A stiff, weak
parameter set is then loaded far more dynamically than a soft, strong one, and a regression would
read the rate effect as a dependence on E*/c or t/c.  The paper drops V from its dimensional
analysis because "only quasi-static loading conditions were considered"; holding N fixed is what
makes that true here.  With RATE_SCALED = 1 (default) the speed keeps N at least at its value for
the Table 4 base, where the accuracy/time study chose V_PLATEN:

    v = V_PLATEN · s · sqrt(E*_base / E*)
    direct tension:        s = t / t_base
    uniaxial compression:  s = min(c / c_base, t / t_base)

with t_base = 4 MPa, c_base = 40 MPa, E*_base = 20 GPa; at the base v = V_PLATEN.  In compression
the damage that decides the peak starts with tensile bond breaks, at a stress set by t, so the
loading must be slow on the scale of whichever strength is reached first: scaled by c alone, a
strong-cohesion set (c 80 MPa, t 4 MPa, 0.04 m/s) came out 8.0 % above a run at 0.01 m/s, while at
min(...) (0.02 m/s) it was within 0.6 % (c 60 MPa: +3.4 % against −4.6 %, inside the ~3 % scatter
of one specimen).  With RATE_SCALED = 0 the speed is V_PLATEN for every set.  The dependence of
ε_f on k*, φb and t/c is left out (it makes N larger, i.e. slower, for k* > 2, and at most ~15 %
smaller for φb = 15°).
"""
from __future__ import annotations

import math

# Table 4 base, where the accuracy/time study fixed V_PLATEN (MPa, GPa as in analysis.model.parameters)
BASE_C_MPA = 40.0
BASE_T_MPA = 4.0
BASE_E_STAR_GPA = 20.0


def strength_scale(test: str, inputs: dict) -> float:
    """s of the module docstring: the bond strength that governs failure, over its base value."""
    t = float(inputs["T_BOND"]) / BASE_T_MPA
    if test == "dtt":
        return t
    return min(float(inputs["C_BOND"]) / BASE_C_MPA, t)


def platen_speed(test: str, inputs: dict) -> float:
    """Speed of each platen or grip (m/s) for ``test`` ('ucs' or 'dtt') with these inputs."""
    v = float(inputs["V_PLATEN"])
    if not int(inputs.get("RATE_SCALED", 1)):
        return v
    return v * strength_scale(test, inputs) * math.sqrt(BASE_E_STAR_GPA / float(inputs["E_STAR"]))


def ramp_time(height: float, e_star_pa: float, density: float, transits: float = 2.0) -> float:
    """Time over which platens or grips reach their speed: a few elastic wave transits of the
    specimen.  Started at full speed, they would send a stress wave of ρ c v (0.4 MPa at 0.02 m/s
    and ten times the real density) that breaks weak bonds before the test begins."""
    return transits * height / math.sqrt(e_star_pa / density)


SAMPLES_TO_FAILURE = 20   # samples of a curve at least before the bonds' failure strain


def sampling_strain_step(largest: float, bond_strength: float, e_star: float) -> float:
    """Strain between two samples of a test curve: ``largest`` (set by the base's failure strain),
    or finer for weak bonds, so that at least SAMPLES_TO_FAILURE samples come before the bonds'
    failure strain S/E* (S = t in tension, c in compression; any consistent units)."""
    return min(largest, bond_strength / e_star / SAMPLES_TO_FAILURE)


# A drop below the stop fraction is taken for failure only once the strain has gone this far past
# the peak (as a fraction of the strain at the peak): a crack that relieves the stress for a
# moment, before the specimen carries more again, does not stop the test (chosen in
# results/stop_rule/, from curves followed down to half their peak).
PEAK_CONFIRM_STRAIN = 0.1


def stop_fraction(inputs: dict) -> float:
    """Fraction of the peak at which a test stops: POST_PEAK when the user follows the softening
    branch, else STOP_FRACTION."""
    post = float(inputs.get("POST_PEAK", 0.0) or 0.0)
    return post if post > 0 else float(inputs["STOP_FRACTION"])


def failure_confirmed(stress, strain, peak, strain_at_peak, any_broken, fraction,
                      confirm=None) -> bool:
    """The stop rule: the stress has fallen below ``fraction`` of the peak, bonds have broken
    (not a wobble of the elastic stage), and the strain has gone ``confirm`` times the strain
    at the peak beyond the peak (PEAK_CONFIRM_STRAIN unless given)."""
    confirm = PEAK_CONFIRM_STRAIN if confirm is None else confirm
    return (stress < fraction * peak and any_broken
            and strain - strain_at_peak >= confirm * strain_at_peak)


# A Brazilian disc splits with a drop of the jaws' load, then its cracked halves carry more (they
# are still compressed between the jaws): BTS is the load at the split, the first peak that the load
# then falls SPLIT_DROP below with bonds broken, even if it rises again.  4 %: over the 36 Brazilian
# curves of brazilian_rate and bts_ratio, every split drop was 4.5 % or more (9.8 % or more in all but
# one disc, k* 3.5 seed 2, whose damage band had spanned the diameter at its 4.5 % drop at 2.55 MPa
# and which then carried on to 6.27 MPa) and every earlier local drop 3.1 % or less; the test used to
# stop at the 5 % of the other tests, and missed that split.
SPLIT_DROP = 0.04


def split_confirmed(track: dict, stress: float, strain: float, any_broken: bool, fraction: float = 0.0,
                    drop: float = SPLIT_DROP, confirm=None) -> bool:
    """The Brazilian stop rule: the split has been seen (the load fell ``drop`` below its peak with
    bonds broken; ``track`` keeps "peak", "peak_strain" and then "split", the (load, strain) of that
    peak) and the strain has gone ``confirm`` times the strain at the split beyond it (the crack
    runs through the disc in the picture), and, if ``fraction`` > 0 (POST_PEAK), the load is below
    ``fraction`` of the split's.  The split is analysis.lab.lab_measurements.first_peak_index(...,
    drop) of the same samples."""
    confirm = PEAK_CONFIRM_STRAIN if confirm is None else confirm
    if "split" not in track:
        if stress > track.get("peak", 0.0):
            track["peak"], track["peak_strain"] = stress, strain
        elif stress < (1.0 - drop) * track.get("peak", 0.0) and any_broken:
            track["split"] = (track["peak"], track["peak_strain"])
    if "split" not in track:
        return False
    load, at = track["split"]
    return strain - at >= confirm * at and (fraction <= 0 or stress < fraction * load)


# A confined specimen near UCS/2 may keep most of its strength after the peak (residual strength
# rises with σ3), so it may never fall below the stop fraction: its peak is then confirmed by a
# plateau, the stress staying within PLATEAU_TOLERANCE of its largest value while the strain goes
# PLATEAU_STRAIN times the strain at which that value was first reached (within the tolerance)
# further.  A curve that keeps hardening by more than the tolerance is not stopped by it.  The span
# is long because confined curves harden in saw teeth: at w/d 10 and σ3 = 10 MPa (rigid walls) q
# stayed within 1 % of 103 MPa from 0.65 to 1.0 % strain, then rose to 129 MPa at 2.6 %; half
# the strain at the peak would have stopped that test 20 % short of its strength.  The UCS scene
# stops on it too (and the confined one at σ3 = 0): a ductile set of the regression (k* 5.5,
# φb 52°, c/t 3.4) held 85-96 % of its 38.9 MPa peak up to twice its peak strain and would have run to
# MAX_STRAIN for days.  Over the 219 UCS curves of model version 2 in results/ it fired before
# the recorded stop only in one followed to half its peak (POST_PEAK, where it does not apply) and
# changed no UCS (tests/test_stop_rule.py replays it on the committed curves).
PLATEAU_TOLERANCE = 0.01
PLATEAU_STRAIN = 1.0


def plateau_confirmed(track: dict, stress: float, strain: float, any_broken: bool,
                      tolerance: float = PLATEAU_TOLERANCE, span: float = PLATEAU_STRAIN) -> bool:
    """The plateau rule above.  ``track`` carries, between calls, the stress that last rose more
    than ``tolerance`` above the one before ("level") and the strain where it did ("from")."""
    if stress > track.get("level", 0.0) * (1.0 + tolerance):
        track["level"], track["from"] = stress, strain
    start = track.get("from", 0.0)
    return any_broken and start > 0 and strain - start >= span * start



# The axial servo of a confined test's isotropic stage (yade_scripts.lab.confinement says why a band)
AXIAL_BAND = 0.1          # the platens reach full speed at an error of a tenth of σ3
OVERSHOOT_RUN = 8         # updates in a row whose error changes sign outside the tolerance: the loop oscillates


class IsotropicServo:
    """The platens' inward speed (m/s) that brings the axial stress to σ3 in a confined test's
    isotropic stage: proportional to the error over a band,

        v = v_max · clip((σ3 - σ_axial) / (AXIAL_BAND σ3), -1, 1),

    halving v_max (the loop's gain) whenever the error has changed sign at OVERSHOOT_RUN updates in a
    row while outside ``tolerance`` (a fraction of σ3).  Why: the stress gained per update at a given
    speed grows with the time step, and with the rotational inertia scaled by 1.7 (a 1.24 times longer
    step) the loop's gain went above 1: the error flipped sign at every update and grew until the
    speed switched between ±v_max, holding the stress at 0.9 σ3 for 400,000 steps (w/d 10, σ3 = 5 MPa).
    A gain below 1 approaches σ3 from one side and never changes sign (no flip at all in the runs
    at the real inertia, σ3 = 5 and 10 MPa), so the halving leaves such runs as they were;
    ``halvings`` counts them for the record."""

    def __init__(self, sigma3: float, v_max: float, tolerance: float):
        if sigma3 <= 0 or v_max <= 0 or tolerance <= 0:
            raise ValueError("IsotropicServo needs sigma3, v_max and tolerance > 0")
        self.sigma3, self.v_max, self.tolerance = float(sigma3), float(v_max), float(tolerance)
        self.halvings = 0
        self._run = 0
        self._last = 0.0

    def speed(self, sigma_axial: float) -> float:
        x = (self.sigma3 - sigma_axial) / (AXIAL_BAND * self.sigma3)   # as before the guard, to the bit
        outside = abs(x) * AXIAL_BAND > self.tolerance
        self._run = self._run + 1 if outside and x * self._last < 0 else 0
        if outside:
            self._last = x
        if self._run >= OVERSHOOT_RUN:
            self.v_max *= 0.5
            self.halvings += 1
            self._run = 0
        return self.v_max * max(-1.0, min(1.0, x))
