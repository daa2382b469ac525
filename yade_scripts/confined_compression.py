"""Confined (biaxial) compression of a bonded 54 x 108 mm specimen: σ3 on the sides, platens on the ends.

Standalone:  yade -n -x yade_scripts/confined_compression.py   (FJM_<NAME> env overrides; make biaxial)
Batch:       yade-batch table.txt yade_scripts/confined_compression.py
Inputs: the UCS scene's, plus SIGMA3 (MPa) and RIGID_SIDES.  Two stages:

1. isotropic: the sides (yade_scripts.lab.confinement: a pressure on the outermost particles, or with
   RIGID_SIDES=1 servo-controlled frictionless walls; that module says why the pressure is the
   default) and the platens (rigid, frictionless, kinematic: bonded_specimen.Platens, servoed on
   their force) bring the specimen to σ1 = σ3 = SIGMA3; the stage ends once both stresses have
   stayed within ISO_TOLERANCE of the target for ISO_HOLD checks in a row;
2. axial: the platens close at the UCS scene's rate-scaled speed (reached over two wave transits)
   while the sides keep σ3.  Strains count from the start of this stage; σ1 is the platen force
   over the width at that moment (the lab's engineering stress), the deviator q = σ1 - σ_side.

The record: ``sigma3_MPa`` (target), the confinement held from the start of axial loading to the
peak (``confinement_mean_MPa``, ``confinement_max_dev_MPa`` and ``_pct``: the walls' measured
stress, or the pressure over the strips that had a particle), ``sigma1_peak_MPa`` and
``q_peak_MPa`` (the largest, as the lab reports it), ``sigma1_first_peak_MPa`` and
``q_first_peak_MPa`` (the first peak that q then fell more than 10 % below: the intact specimen's
failure; ``rehardened`` when the largest came later, lab_measurements.first_peak_index), E and
ν (deviator against axial and local strains over the initial window, as the UCS scene), E50 and ν50, the volumetric strain (ε_a + ε_lateral from the sides' separation,
compression positive) at the peak and the stress at which dilatancy starts (largest ε_v), the
curve and the failure picture.  Stops as the UCS scene, judged on q (analysis.lab.loading), also
on a plateau of q (``stopped_by`` "peak_plateau"; loading.plateau_confirmed): a confined
specimen may keep more than STOP_FRACTION of its peak.
SIGMA3=0 skips stage 1 and leaves the sides free: the UCS scene on the same specimen, step for
step (walls servoed to zero still pushed up to 0.4 MPa near the peak, raising σ1 by 4 % at w/d 10).
"""
import os
import sys
import time

# yade runs scenes with exec(): __file__ is yade itself, argv[0] is this script
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0]))))

import numpy as np
import yade
from yade import utils

from analysis.lab import lab_measurements, loading
from analysis.model.flatjoint import THICKNESS
from analysis.model.parameters import REAL_DENSITY
from yade_scripts.specimen import bonded_specimen, specimen_genesis
from yade_scripts.lab import confinement, scene_io

O = yade.wrapper.Omega()
STRAIN_STEP = 2e-5       # largest axial strain between two samples of the curve
CONTROL_STEPS = 10       # steps between two servo updates and checks
ISO_TOLERANCE = 0.005    # isotropic stage: both stresses within 0.5 % of σ3 ...
ISO_HOLD = 20            # ... for this many checks in a row
ISO_MAX_STEPS = 400000   # give up the isotropic stage (the record says so) after this many steps
ISO_SPEED_FACTOR = 4     # the isotropic stage may load this many times faster than the axial one (nothing fails)
# rigid side walls move at most this many times the platen speed: a crack burst next to a wall
# pushes it out fast, and with a cap of 10 the walls at the real density fell behind such bursts
# (a window of σ3 = 10 MPa held 2.9 % high at w/d 10; 0.3 % with this cap, 1.2 % at density x10)
WALL_SPEED_FACTOR = 100


def main():
    start = time.time()
    inputs, out = scene_io.read_inputs("biaxial")
    spec = bonded_specimen.build(inputs, specimen_genesis.packing(inputs), platens=True)
    sigma3 = inputs["SIGMA3"] * 1e6
    e_star = spec["micro"].E_star                 # Pa
    v = loading.platen_speed("ucs", inputs)
    platens = bonded_specimen.Platens(spec)
    bottom, top = platens.bottom, platens.top
    # isotropic stage: platens and walls no faster than ISO_SPEED_FACTOR loading speeds (at w/d 45 and
    # σ3 = 35 MPa the stage took 26,700 steps at one), nor than the speed whose
    # stress wave ρ c v is a tenth of σ3 (confinement.isotropic_speed); axial stage: the walls
    # follow the specimen's dilation up to WALL_SPEED_FACTOR times the platen speed
    v_iso = confinement.isotropic_speed(sigma3, e_star, REAL_DENSITY * inputs["DENSITY_SCALING"], ISO_SPEED_FACTOR * v)
    servo = loading.IsotropicServo(sigma3, v_iso, ISO_TOLERANCE) if sigma3 > 0 else None
    if sigma3 <= 0:
        sides = confinement.FreeSides()
    elif inputs["RIGID_SIDES"]:
        sides = confinement.SideWalls(spec, O.bodies[top].material, sigma3, CONTROL_STEPS, v_iso)
    else:   # the pressure rises with the platens' isotropic loading (at least over two wave transits)
        iso_ramp = max(sigma3 / e_star * (spec["ymax"] - spec["ymin"]) / (2.0 * v_iso),
                       loading.ramp_time(spec["ymax"] - spec["ymin"], e_star, REAL_DENSITY * inputs["DENSITY_SCALING"]))
        sides = confinement.FlexibleSides(spec, sigma3, iso_ramp)
    spec["info"]["confinement"] = type(sides).__name__
    ymid = 0.5 * (spec["ymin"] + spec["ymax"])
    height_initial = spec["ymax"] - spec["ymin"]
    central = [int(i) for i in spec["ids"][np.abs(spec["positions"][:, 1] - ymid) < height_initial / 4]]
    n_bonds = spec["info"]["n_bonds"]
    crack_limit = lab_measurements.window_crack_limit(n_bonds)
    strain_step = loading.sampling_strain_step(STRAIN_STEP, spec["micro"].c, spec["micro"].E_star)
    ramp = loading.ramp_time(height_initial, e_star, REAL_DENSITY * inputs["DENSITY_SCALING"])
    curve, held = [], []          # held: (axial strain, wall stress) at every check of stage 2
    plateau = {}                  # loading.plateau_confirmed's track of the deviator
    state = {"axial": sigma3 <= 0, "hold": 0, "iso_steps": 0, "peak": 0.0, "peak_strain": 0.0, "next": 0.0,
             "work": 0.0, "approach": 0.0}

    def height():
        return O.bodies[top].state.pos[1] - O.bodies[bottom].state.pos[1]

    def platen_force():
        return 0.5 * (platens.force(top) + platens.force(bottom))

    def start_axial():
        sides.v_max = WALL_SPEED_FACTOR * v
        # the ramp starts at time 0 without an isotropic stage, as in the UCS scene: loading that
        # differs by 1e-6 gives another brittle failure (UCS moves by 3 % at w/d 10 when dt moves by 2.5e-5)
        state.update(axial=True, t0=O.time if sigma3 > 0 else 0.0, h0=height(), w0=sides.width(), cracks0=n_bonds - spec["keeper"].counts()["intact_bonds"],
                     xy0=np.array([[O.bodies[i].state.pos[0], O.bodies[i].state.pos[1]] for i in central]),
                     y_bottom0=O.bodies[bottom].state.pos[1], y_top0=O.bodies[top].state.pos[1],
                     iso_steps=O.iter)

    if state["axial"]:
        start_axial()

    def isotropic():
        platens.update()
        h, w = height(), sides.width()
        s_axial = platen_force() / (w * THICKNESS)
        sides.update(h)
        platens.set_speed(servo.speed(s_axial))
        s_wall = sides.mean_stress(h)
        close = abs(s_axial - sigma3) <= ISO_TOLERANCE * sigma3 and abs(s_wall - sigma3) <= ISO_TOLERANCE * sigma3
        state["hold"] = state["hold"] + 1 if close else 0
        if state["hold"] >= ISO_HOLD:
            start_axial()
        return O.iter > ISO_MAX_STEPS

    def axial():
        # the UCS scene's order (measure, then drive), so that SIGMA3=0 runs the same steps
        approach = (O.bodies[bottom].state.pos[1] - state["y_bottom0"]) - (O.bodies[top].state.pos[1] - state["y_top0"])
        force = platen_force()
        platens.update()
        h = height()
        sides.update(h)
        state["work"] += force * (approach - state["approach"])
        state["approach"] = approach
        state["dt"] = O.dt          # read here: O.dt after the run was 0 in two σ3 = 35 MPa runs (cause not found)
        platens.set_speed(v * min(1.0, (O.time - state["t0"]) / ramp))
        strain = approach / state["h0"]
        s_wall = sides.mean_stress(h)
        held.append((strain, s_wall))
        if strain < state["next"]:
            return False
        state["next"] = strain + strain_step
        return sample(strain, force / (state["w0"] * THICKNESS), s_wall)

    def sample(strain, sigma1, s_wall):
        lo, hi = utils.aabbExtrema()
        extent = hi - lo
        xy = np.array([[O.bodies[i].state.pos[0], O.bodies[i].state.pos[1]] for i in central])
        exx, eyy = lab_measurements.affine_strain(state["xy0"], xy)
        cracks, any_broken = scene_io.crack_columns(spec["keeper"], n_bonds, state["cracks0"])
        lateral = (state["w0"] - sides.width()) / state["w0"]        # compression positive
        q = sigma1 - s_wall
        curve.append({"step": O.iter, "time_s": O.time, "axial_strain": strain, "stress_Pa": sigma1,
                      "lateral_stress_Pa": s_wall, "deviator_Pa": q, "lateral_strain": lateral,
                      "volumetric_strain": strain + lateral,
                      "local_strain_xx": exx, "local_strain_yy": eyy,
                      **cracks, "kinetic_energy_J": utils.kineticEnergy(), "platen_work_J": state["work"],
                      "extent_x_m": extent[0], "extent_y_m": extent[1], "platen_speed_m_s": platens.speed})
        stop = scene_io.past_failure(state, q, strain, any_broken, inputs)
        if not stop and not inputs["POST_PEAK"] and loading.plateau_confirmed(plateau, q, strain, any_broken):
            stop, state["stopped_by"] = True, "peak_plateau"
        if inputs["ELASTIC_ONLY"]:
            return (curve[-1]["cracked_fraction"] > crack_limit * (1 + 1e-9)
                    and len(curve) > lab_measurements.MIN_SAMPLES) or strain > inputs["MAX_STRAIN"]
        return stop

    scene_io.run_sampled(lambda: axial() if state["axial"] else isotropic(), CONTROL_STEPS, curve)
    sides.stop()
    if not curve:
        scene_io.refuse(f"the isotropic stage did not reach SIGMA3={inputs['SIGMA3']:g} MPa "
                                  f"within {ISO_MAX_STEPS} steps; nothing written")
    s = scene_io.columns(curve)
    q = s["deviator_Pa"]
    elastic = lab_measurements.elastic_constants(s["axial_strain"], q, s["local_strain_yy"], s["local_strain_xx"],
                                                 s["cracked_fraction"],
                                                 high=1.0 if inputs["ELASTIC_ONLY"] else lab_measurements.WINDOW_HIGH,
                                                 n_bonds=n_bonds)
    tangent = lab_measurements.tangent_constants(s["axial_strain"], q, s["local_strain_yy"], s["local_strain_xx"])
    ipeak = int(np.argmax(q))
    ifirst = lab_measurements.first_peak_index(q, s["cracked_fraction"])
    full = not inputs["ELASTIC_ONLY"]
    confinement_held = lab_measurements.confinement_held(held, s["axial_strain"][ipeak], sigma3)
    dilatancy = lab_measurements.dilatancy_onset(s["volumetric_strain"][:ipeak + 1], s["stress_Pa"][:ipeak + 1])
    stability = lab_measurements.stability_indicators(dict(s, stress_Pa=q), (state["w0"], state["h0"]))
    record = scene_io.outcome(
        "confined_compression", inputs, spec, dict(s, stress_Pa=q), ipeak, start,
        sigma3_MPa=inputs["SIGMA3"],
        dt_s=float(state.get("dt", O.dt)),
        isotropic_stage_steps=int(state["iso_steps"]),
        isotropic_servo_halvings=servo.halvings if servo else 0,
        sigma1_peak_MPa=float(s["stress_Pa"][ipeak]) / 1e6 if full else None,
        q_peak_MPa=float(q[ipeak]) / 1e6 if full else None,
        # the intact specimen's failure where the largest stress came after a drop of > 10 %
        sigma1_first_peak_MPa=float(s["stress_Pa"][ifirst]) / 1e6 if full else None,
        q_first_peak_MPa=float(q[ifirst]) / 1e6 if full else None,
        strain_at_first_peak=float(s["axial_strain"][ifirst]),
        rehardened=bool(full and ifirst != ipeak),
        **{k + "_MPa": val / 1e6 for k, val in confinement_held.items() if k != "max_dev_pct"},
        confinement_max_dev_pct=confinement_held["max_dev_pct"],
        E_GPa=elastic["E"] / 1e9,
        E_gauge_GPa=elastic["E_gauge"] / 1e9,
        nu=elastic["nu"],
        E50_GPa=tangent["E50"] / 1e9 if full else None,
        nu50=tangent["nu50"] if full else None,
        post_peak_modulus_GPa=lab_measurements.post_peak_modulus(s["axial_strain"], q) / 1e9 if full else None,
        volumetric_strain_at_peak=float(s["volumetric_strain"][ipeak]),
        dilatancy_onset_MPa=dilatancy / 1e6 if np.isfinite(dilatancy) else None,
        measures=["E", "nu"] if inputs["ELASTIC_ONLY"] else ["E", "nu", "sigma1_peak"],
        platen_speed_m_s=v,
        elastic_window_samples=elastic["window_samples"],
        **stability,
        **({"stopped_by": state["stopped_by"]} if "stopped_by" in state else {}))
    scene_io.finish(out, record, curve, spec)


main()
