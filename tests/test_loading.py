"""The loading-speed rule: every parameter set fails after as many wave transits as the base."""
import math
import numpy as np

import pytest

from analysis.lab import loading
from analysis.model import parameters


def transits_to_failure(test, inputs):
    """N = ε_f c_w / (2 v) with the rule's own estimate ε_f ∝ S/E*, c_w ∝ sqrt(E*)."""
    s = min(inputs["C_BOND"] / 40, inputs["T_BOND"] / 4) if test == "ucs" else inputs["T_BOND"] / 4
    return (s / inputs["E_STAR"]) * math.sqrt(inputs["E_STAR"]) / loading.platen_speed(test, inputs)


@pytest.mark.parametrize("test", ["ucs", "dtt"])
def test_speed_is_v_platen_at_the_base_and_keeps_transits_to_failure_elsewhere(test):
    base = parameters.defaults(test)
    assert loading.platen_speed(test, base) == pytest.approx(base["V_PLATEN"])
    n_base = transits_to_failure(test, base)
    for change in ({"E_STAR": 90.0}, {"E_STAR": 5.0, "C_BOND": 120.0, "T_BOND": 30.0}, {"C_BOND": 15.0, "T_BOND": 0.8},
                   {"C_BOND": 80.0}):
        assert transits_to_failure(test, dict(base, **change)) == pytest.approx(n_base)


def test_stiffer_or_weaker_sets_are_loaded_more_slowly():
    base = parameters.defaults("ucs")
    assert loading.platen_speed("ucs", dict(base, E_STAR=80.0)) == pytest.approx(0.5 * base["V_PLATEN"])
    assert loading.platen_speed("ucs", dict(base, C_BOND=20.0)) == pytest.approx(0.5 * base["V_PLATEN"])
    assert loading.platen_speed("dtt", dict(parameters.defaults("dtt"), T_BOND=8.0)) == pytest.approx(0.005)
    assert loading.platen_speed("ucs", dict(base, C_BOND=20.0, RATE_SCALED=0)) == base["V_PLATEN"]
    # compression: the weaker of c and t (relative to the base) sets the pace
    assert loading.platen_speed("ucs", dict(base, C_BOND=80.0)) == pytest.approx(base["V_PLATEN"])
    assert loading.platen_speed("ucs", dict(base, T_BOND=2.0)) == pytest.approx(0.5 * base["V_PLATEN"])


def test_sampling_step_is_finer_for_weak_bonds_only():
    # base compression: c/E* = 40 MPa / 20 GPa = 2e-3, /20 = 1e-4 > 2e-5: the largest step holds
    assert loading.sampling_strain_step(2e-5, 40e6, 20e9) == 2e-5
    # hard case t = c = 0.1 MPa: failure strain 5e-6, so 20 samples need 2.5e-7
    assert loading.sampling_strain_step(2e-5, 0.1e6, 20e9) == pytest.approx(2.5e-7)


def _stop_index(strain, stress, fraction, confirm):
    peak = peak_strain = 0.0
    for k, (e, s) in enumerate(zip(strain, stress)):
        if s > peak:
            peak, peak_strain = s, e
        if loading.failure_confirmed(s, e, peak, peak_strain, e > 0.001, fraction, confirm):
            return k
    return len(stress) - 1


def test_the_stop_rule_does_not_stop_on_a_pre_peak_dip():
    """A curve that drops by 12 % at 0.3 % strain (a crack relieving the load), recovers, and peaks
    at 0.45 %: the old rule (first 5 % drop) reported the dip as the UCS, the confirmed one does not."""
    strain = np.linspace(0, 0.008, 801)
    stress = 1e10 * strain - 1.1e12 * strain ** 2
    dip = (strain > 0.0030) & (strain < 0.0033)
    stress = np.where(dip, stress * 0.88, stress)
    stress = np.where(strain > 0.0045, stress.max() - 2e10 * (strain - 0.0045), stress)
    true_peak = stress.max()
    old = _stop_index(strain, stress, 0.95, 0.0)
    assert stress[:old + 1].max() < 0.9 * true_peak                  # stopped at the dip
    new = _stop_index(strain, stress, loading.stop_fraction(parameters.defaults("ucs")),
                      loading.PEAK_CONFIRM_STRAIN)
    assert stress[:new + 1].max() == true_peak and new < len(stress) - 1   # found the peak, then stopped


def test_post_peak_follows_the_softening_branch():
    p = parameters.validate({"POST_PEAK": 0.5}, "ucs")
    assert loading.stop_fraction(p) == 0.5
    assert loading.stop_fraction(parameters.defaults("ucs")) == parameters.defaults("ucs")["STOP_FRACTION"]


def test_a_confined_plateau_confirms_the_peak_but_saw_tooth_hardening_does_not():
    from analysis.lab import loading

    def stop_strain(curve, broken=True):
        track = {}
        for strain, stress in curve:
            if loading.plateau_confirmed(track, stress, strain, broken):
                return strain
        return None
    strains = [0.0005 * i for i in range(1, 200)]
    # elastic to 100 at 1 % strain, then flat within 0.5 %: stops once the strain has doubled
    flat = [(e, min(100.0, 1e4 * e) * (1 + 0.005 * ((i % 2) - 0.5))) for i, e in enumerate(strains)]
    assert stop_strain(flat) == pytest.approx(0.02, abs=0.001)
    # saw teeth that climb 5 % every 0.5 % of strain: never a plateau
    teeth = [(e, min(100.0, 1e4 * e) * (1 + 10 * max(0.0, e - 0.01)) * (0.97 if i % 3 else 1.0))
             for i, e in enumerate(strains)]
    assert stop_strain(teeth) is None
    assert stop_strain(flat, broken=False) is None        # an elastic wobble is not a peak


def test_the_first_peak_is_the_failure_before_a_confined_specimen_rehardens():
    from analysis.lab import lab_measurements
    # rises to 116, a wobble of 5 %, a drop of 11 % with bonds broken, then carries 132
    q = [0, 50, 100, 110, 105, 116, 103, 110, 125, 132, 80]
    cracked = [0, 0, 0, 0, 0.01, 0.05, 0.2, 0.25, 0.3, 0.3, 0.5]
    assert lab_measurements.first_peak_index(q, cracked) == 5
    # the same drop with no bond broken is an elastic wobble; a curve that only softens has one peak
    assert lab_measurements.first_peak_index(q, [0] * 10 + [0.5]) == 9
    assert lab_measurements.first_peak_index([0, 50, 100, 90, 70], [0, 0, 0.1, 0.2, 0.4]) == 2


def brazilian_stop(stress, cracked, strain, post_peak=0.0):
    """Sample index where the Brazilian stop rule fires on a curve, and its track."""
    track = {}
    for i, (s, c, e) in enumerate(zip(stress, cracked, strain)):
        if loading.split_confirmed(track, s, e, c > 0, fraction=post_peak):
            return i, track
    return None, track


def test_the_brazilian_split_is_the_first_four_percent_drop_even_if_the_cracked_disc_carries_more():
    from analysis.lab import lab_measurements
    # a 3 % local drop at 2.0, the split at 2.55 (a 4.5 % drop), then the cracked disc carries 6.3
    stress = [0, 1.0, 2.0, 1.94, 2.3, 2.55, 2.435, 2.45, 2.6, 2.8, 3.0, 4.0, 6.3, 5.0]
    cracked = [0, 0, 0.01, 0.012, 0.02, 0.05, 0.055, 0.056, 0.06, 0.06, 0.07, 0.1, 0.15, 0.2]
    strain = [0.1 * i for i in range(len(stress))]
    split = lab_measurements.first_peak_index(stress, cracked, loading.SPLIT_DROP)
    assert stress[split] == 2.55
    # the stop rule sees the same split and stops once the strain has gone 10 % of the split's beyond it
    stop, track = brazilian_stop(stress, cracked, strain)
    assert track["split"] == (2.55, strain[split])
    assert stop == 6 and strain[stop] - strain[split] >= loading.PEAK_CONFIRM_STRAIN * strain[split]
    # POST_PEAK follows the cracked disc until its load is below that fraction of BTS
    assert brazilian_stop(stress, cracked, strain, post_peak=0.99)[0] == 6
    assert brazilian_stop(stress, cracked, strain, post_peak=0.5)[0] is None
    # the same drops with no bond broken are elastic wobbles: no split, the test runs on
    assert brazilian_stop(stress, [0] * len(stress), strain)[0] is None


def _servo_run(gain: float, start: float = 0.0, updates: int = 400):
    """The isotropic servo on a plant whose stress gains gain · AXIAL_BAND σ3 per update at full
    speed (the loop's gain), from ``start`` σ3: the errors (fractions of σ3) and the servo."""
    sigma3, v_max = 5e6, 0.07
    servo = loading.IsotropicServo(sigma3, v_max, tolerance=0.005)
    k = gain * loading.AXIAL_BAND * sigma3 / v_max          # stress per update per m/s
    sigma, errors = start * sigma3, []
    for _ in range(updates):
        sigma += k * servo.speed(sigma)
        errors.append((sigma3 - sigma) / sigma3)
    return errors, servo


def test_isotropic_servo_below_unit_gain_approaches_from_one_side_untouched():
    errors, servo = _servo_run(0.6)
    assert servo.halvings == 0 and servo.v_max == 0.07
    assert all(e >= 0 for e in errors)                      # never overshoots
    assert abs(errors[-1]) < 1e-6


@pytest.mark.parametrize("gain", [2.5, 4.0])
def test_isotropic_servo_above_twice_unit_gain_backs_off_and_settles(gain):
    """A gain above 2 diverges until the speed switches between ±v_max (the stress stuck off σ3, as
    with the scaled rotational inertia); the servo halves its gain until the loop settles."""
    errors, servo = _servo_run(gain, start=0.97)
    assert max(abs(e) for e in errors[:5]) > 0.1            # it does diverge at first
    assert servo.halvings >= 1
    assert gain * servo.v_max / 0.07 < 2.0                   # a stable loop at the end
    assert max(abs(e) for e in errors[-50:]) < 0.005         # within the stage's tolerance
