"""Uniaxial compression of a bonded 54 x 108 mm specimen between two rigid, frictionless platens.

Standalone:  yade -n -x yade_scripts/uniaxial_compression.py   (FJM_<NAME> env overrides)
Batch:       yade-batch table.txt yade_scripts/uniaxial_compression.py
Records E and E_gauge (platens and central gauge over the initial window), ν, E50 and ν50
(tangents at half the UCS), UCS (peak), the curve and a picture of the failed specimen.  The
platens are rigid and frictionless (bonded_specimen.Platens).  No gravity, no lateral walls;
samples every STRAIN_STEP of axial strain (finer for bonds so weak that they fail sooner); stops
once the stress has fallen below STOP_FRACTION of the peak, PEAK_CONFIRM_STRAIN of the peak strain
past it (analysis.lab.loading; POST_PEAK follows the softening further), on a plateau (no new high
by 1 % while the strain doubles: ``stopped_by`` "peak_plateau", as the confined scene; not with
POST_PEAK), or at MAX_STRAIN; with ELASTIC_ONLY=1 it measures E and ν only and stops once the initial
window has ended.

CARVED=1: the 54 x 108 mm rectangle is carved from a larger packed block (specimen_genesis.carved_packing,
as the Brazilian disc), the particles within one median diameter of each end ride with their platen
from the start (a capped end; ``capped_particles`` in the record) and the stress is over the
outline's width.

Platen speed: reached smoothly over two elastic wave transits, then fixed at V_PLATEN scaled so
that the specimen fails after as many wave transits as at the Table 4 base (analysis.lab.loading;
RATE_SCALED=0: V_PLATEN as it is), or, with KE_TARGET > 0, governed by how far the specimen is from
quasi-static: the ratio of its kinetic energy to the work done by the platens so far.  The speed
is raised while the ratio stays below KE_TARGET and cut as soon as it exceeds it, never above
that speed: fast in the elastic stage, slow where cracking releases energy.
"""
import os
import sys
import time

# yade runs scenes with exec(): __file__ is yade itself, argv[0] is this script
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0]))))

import numpy as np
import yade
from yade import utils
from yade.minieigenHP import Vector3

from analysis.lab import lab_measurements, loading
from analysis.model import outline as outlines, parameters
from analysis.model.flatjoint import stress_from_force
from analysis.model.parameters import REAL_DENSITY
from yade_scripts.specimen import bonded_specimen, specimen_genesis
from yade_scripts.lab import scene_io

O = yade.wrapper.Omega()
STRAIN_STEP = 2e-5   # largest axial strain between two samples of the curve
CONTROL_STEPS = 10   # steps between two checks of strain and speed
SLOWEST = 1e-3       # the adaptive speed never falls below this fraction of V_PLATEN


def switch_on_every_effect(spec, wall_mat):
    """For measuring what the lean scene saves: gravity, energy tracking, lateral walls (10 % of
    the width away, so that they do not change the test), a time step recomputed every step, and
    (in control) a sample at every check.  Never used for results."""
    O.trackEnergy = True
    for engine in O.engines:
        if isinstance(engine, yade.wrapper.NewtonIntegrator):
            engine.gravity = Vector3(0, -9.81, 0)
        if isinstance(engine, yade.wrapper.GlobalStiffnessTimeStepper):
            engine.timeStepUpdateInterval = 1
    gap = 0.1 * (spec["xmax"] - spec["xmin"])
    O.bodies.append(utils.wall(spec["xmin"] - gap, axis=0, sense=1, material=wall_mat))
    O.bodies.append(utils.wall(spec["xmax"] + gap, axis=0, sense=-1, material=wall_mat))


def main():
    start = time.time()
    inputs, out = scene_io.read_inputs("ucs")
    carved = bool(inputs["CARVED"])
    if carved:
        made = specimen_genesis.carved_packing(inputs, outlines.Rectangle(inputs["WIDTH"], inputs["HEIGHT"]))
    else:
        made = specimen_genesis.packing(inputs)
    spec = bonded_specimen.build(inputs, made, platens=True)
    v = loading.platen_speed("ucs", inputs)
    platens = bonded_specimen.Platens(spec)
    bottom, top = platens.bottom, platens.top
    if carved:
        # a carved end is rough by up to a particle diameter: the platen would seat on a few
        # protruding particles and crush them first (w/d 15, a cap half as deep: UCS 53 against
        # 93 MPa, the first cracks at the ends); a lab specimen's ends are ground flat or capped.
        # The caps are rigid, so E by the platens is high by about their depth over the height
        # (2 % at w/d 45, 18 % at w/d 8); the central gauge's E_gauge is not affected.
        platens.cap(spec, depth=inputs["WIDTH"] / inputs["WD"])
    if inputs["ALL_EFFECTS"]:
        switch_on_every_effect(spec, O.bodies[top].material)
    height0 = spec["ymax"] - spec["ymin"]
    # stress over the outline's width: a carved specimen's rim particles stick out of it
    width = inputs["WIDTH"] if carved else spec["xmax"] - spec["xmin"]
    ymid = 0.5 * (spec["ymin"] + spec["ymax"])
    central = [int(i) for i in spec["ids"][np.abs(spec["positions"][:, 1] - ymid) < height0 / 4]]
    central_xy0 = spec["positions"][central]
    n_bonds = spec["info"]["n_bonds"]
    curve = []
    adaptive = inputs["KE_TARGET"] > 0
    state = {"peak": 0.0, "peak_strain": 0.0, "next": 0.0, "work": 0.0, "approach": 0.0,
             "speed": 0.1 if adaptive else 1.0}
    plateau = {}                  # loading.plateau_confirmed's track of the stress
    fraction = loading.stop_fraction(inputs)
    crack_limit = lab_measurements.window_crack_limit(n_bonds)

    strain_step = loading.sampling_strain_step(STRAIN_STEP, spec["micro"].c, spec["micro"].E_star)
    ramp = loading.ramp_time(height0, spec["micro"].E_star, REAL_DENSITY * inputs["DENSITY_SCALING"])

    def set_speed(fraction):
        state["speed"] = fraction
        platens.set_speed(v * fraction * min(1.0, O.time / ramp))

    def control():
        approach = O.bodies[bottom].state.displ()[1] - O.bodies[top].state.displ()[1]
        force = 0.5 * (platens.force(top) + platens.force(bottom))
        platens.update()
        state["work"] += force * (approach - state["approach"])   # both platens: F times approach
        state["approach"] = approach
        speed = state["speed"]
        if adaptive and state["work"] > 0:
            u = utils.kineticEnergy() / state["work"]
            if u > inputs["KE_TARGET"]:
                speed = max(SLOWEST, 0.7 * speed)
            elif u < 0.5 * inputs["KE_TARGET"]:
                speed = min(1.0, 1.2 * speed)
        set_speed(speed)
        strain = approach / height0
        if strain < state["next"] and not inputs["ALL_EFFECTS"]:
            return False
        state["next"] = strain + strain_step
        return sample(strain, stress_from_force(force, width))

    def sample(strain, stress):
        lo, hi = utils.aabbExtrema()          # box around all particles: has any left the specimen?
        extent = hi - lo
        xy = np.array([[O.bodies[i].state.pos[0], O.bodies[i].state.pos[1]] for i in central])
        exx, eyy = lab_measurements.affine_strain(central_xy0, xy)
        counts = spec["keeper"].counts()
        curve.append({"step": O.iter, "time_s": O.time, "axial_strain": strain, "stress_Pa": stress,
                      "local_strain_xx": exx, "local_strain_yy": eyy,
                      "cracked_fraction": 1.0 - counts["intact_bonds"] / n_bonds,
                      "shear_cracks": counts["shear_cracks"], "tensile_cracks": counts["tensile_cracks"],
                      "kinetic_energy_J": utils.kineticEnergy(), "platen_work_J": state["work"],
                      "extent_x_m": extent[0], "extent_y_m": extent[1],
                      "platen_speed_m_s": v * state["speed"]})
        if stress > state["peak"]:
            state["peak"], state["peak_strain"] = stress, strain
        if inputs["ELASTIC_ONLY"]:   # E and ν are known once the initial window has ended
            return (curve[-1]["cracked_fraction"] > crack_limit * (1 + 1e-9)
                    and len(curve) > lab_measurements.MIN_SAMPLES) or strain > inputs["MAX_STRAIN"]
        any_broken = counts["intact_bonds"] < n_bonds
        if loading.failure_confirmed(stress, strain, state["peak"], state["peak_strain"], any_broken, fraction) \
                or strain > inputs["MAX_STRAIN"]:
            return True
        # a ductile set that holds most of its peak for long (k* 5.5, φb 52°, c/t 3.4: 85-96 % of it
        # up to twice the peak strain) would otherwise run to MAX_STRAIN, for many hours
        if not inputs["POST_PEAK"] and loading.plateau_confirmed(plateau, stress, strain, any_broken):
            state["stopped_by"] = "peak_plateau"
            return True
        return False

    scene_io.run_sampled(control, CONTROL_STEPS, curve)
    s = scene_io.columns(curve)
    elastic = lab_measurements.elastic_constants(s["axial_strain"], s["stress_Pa"], s["local_strain_yy"],
                                                 s["local_strain_xx"], s["cracked_fraction"],
                                                 high=1.0 if inputs["ELASTIC_ONLY"] else lab_measurements.WINDOW_HIGH,
                                                 n_bonds=n_bonds)
    tangent = lab_measurements.tangent_constants(s["axial_strain"], s["stress_Pa"], s["local_strain_yy"],
                                                 s["local_strain_xx"])
    ipeak = int(np.argmax(s["stress_Pa"]))
    full = not inputs["ELASTIC_ONLY"]
    record = scene_io.outcome(
        "uniaxial_compression", inputs, spec, s, ipeak, start,
        E_GPa=elastic["E"] / 1e9,
        E_gauge_GPa=elastic["E_gauge"] / 1e9,
        nu=elastic["nu"],
        E50_GPa=tangent["E50"] / 1e9 if full else None,
        nu50=tangent["nu50"] if full else None,
        tangent_samples=tangent["tangent_samples"] if full else None,
        post_peak_modulus_GPa=lab_measurements.post_peak_modulus(s["axial_strain"], s["stress_Pa"]) / 1e9
        if full else None,
        measures=["E", "nu"] if inputs["ELASTIC_ONLY"] else ["E", "nu", "UCS"],
        **({"stopped_by": "initial_window_end"} if inputs["ELASTIC_ONLY"] and s["cracked_fraction"][-1] > crack_limit else {}),
        **({"stopped_by": state["stopped_by"]} if "stopped_by" in state else {}),
        UCS_MPa=None if inputs["ELASTIC_ONLY"] else float(s["stress_Pa"][ipeak]) / 1e6,
        platen_speed_m_s=v,
        **({"capped_particles": [len(platens.driven[bottom]), len(platens.driven[top])]} if carved else {}),
        elastic_window_samples=elastic["window_samples"],
        elastic_window_stress_MPa=[x / 1e6 for x in elastic["window_stress_Pa"]],
        elastic_window_cracked_fraction=elastic["window_cracked_fraction"],
        **lab_measurements.stability_indicators(s, (width, height0)))
    scene_io.finish(out, record, curve, spec)


main()
