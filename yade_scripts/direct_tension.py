"""Direct tension of a bonded 54 x 108 mm specimen: top and bottom bands of particles gripped
and pulled apart.

Standalone:  yade -n -x yade_scripts/direct_tension.py   (FJM_<NAME> env overrides)
Batch:       yade-batch table.txt yade_scripts/direct_tension.py
Records TS (peak tensile stress), the height of the main crack and the curve.  No walls, no
gravity; the grip bands are GRIP_DEPTH median diameters deep; their particles are driven along the
axis (infinitely stiff grips) but free to move sideways and to rotate, so that the gripped zones
contract laterally like the rest of the specimen instead of being held at their initial width
(a glued, frictionless end cap); they reach their speed over two elastic wave
transits (V_PLATEN scaled with t and E*, analysis.lab.loading); samples every STRAIN_STEP of strain
(finer for weak bonds); stops once the post-peak stress has fallen to STOP_FRACTION of the peak.
"""
import os
import sys
import time

# yade runs scenes with exec(): __file__ is yade itself, argv[0] is this script
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0]))))

import numpy as np
import yade
from yade.minieigenHP import Vector3

from analysis.lab import lab_measurements, loading
from analysis.model.flatjoint import stress_from_force
from analysis.model.parameters import REAL_DENSITY
from yade_scripts.specimen import bonded_specimen, specimen_genesis
from yade_scripts.lab import scene_io

O = yade.wrapper.Omega()
STRAIN_STEP = 2e-6   # largest strain between two samples (tensile failure comes at ~1e-4)
CONTROL_STEPS = 10
GRIP_DEPTH = 2.0     # grip bands, in median particle diameters from each end


def main():
    start = time.time()
    inputs, out = scene_io.read_inputs("dtt")
    spec = bonded_specimen.build(inputs, specimen_genesis.packing(inputs), platens=False)
    v = loading.platen_speed("dtt", inputs)
    depth = GRIP_DEPTH * inputs["WIDTH"] / inputs["WD"]
    y = spec["positions"][:, 1]
    top = [int(i) for i in spec["ids"][y > spec["ymax"] - depth]]
    bottom = [int(i) for i in spec["ids"][y < spec["ymin"] + depth]]
    for i in top + bottom:
        O.bodies[i].state.blockedDOFs = "yzXY"           # driven along y, free sideways and in rotation
    ramp = loading.ramp_time(spec["ymax"] - spec["ymin"], spec["micro"].E_star, REAL_DENSITY * inputs["DENSITY_SCALING"])

    def set_grip_speed():
        velocity = v * min(1.0, O.time / ramp)
        for ids, sense in ((top, 1.0), (bottom, -1.0)):
            for i in ids:
                st = O.bodies[i].state
                st.vel = Vector3(st.vel[0], sense * velocity, 0)   # sideways motion stays free
    gauge = float(np.min(y[top]) - np.max(y[bottom]))   # distance between the grips' inner rows
    width = spec["xmax"] - spec["xmin"]
    n_bonds = spec["info"]["n_bonds"]
    curve = []
    state = {"peak": 0.0, "peak_strain": 0.0, "next": 0.0}
    fraction = loading.stop_fraction(inputs)
    micro = spec["micro"]
    strain_step = loading.sampling_strain_step(STRAIN_STEP, micro.t, micro.E_star)

    def sample():
        if O.time < ramp + CONTROL_STEPS * O.dt:
            set_grip_speed()
        opening = O.bodies[top[0]].state.displ()[1] - O.bodies[bottom[0]].state.displ()[1]
        strain = opening / gauge
        if strain < state["next"]:
            return False
        state["next"] = strain + strain_step
        f_top = sum(O.forces.f(i)[1] for i in top)
        f_bottom = sum(O.forces.f(i)[1] for i in bottom)
        stress = stress_from_force(0.5 * (-f_top + f_bottom), width)   # tension positive
        counts = spec["keeper"].counts()
        curve.append({"step": O.iter, "time_s": O.time, "axial_strain": strain, "stress_Pa": stress,
                      "cracked_fraction": 1.0 - counts["intact_bonds"] / n_bonds,
                      "shear_cracks": counts["shear_cracks"], "tensile_cracks": counts["tensile_cracks"]})
        if stress > state["peak"]:
            state["peak"], state["peak_strain"] = stress, strain
        return loading.failure_confirmed(stress, strain, state["peak"], state["peak_strain"],
                                         counts["intact_bonds"] < n_bonds, fraction) \
            or strain > inputs["MAX_STRAIN"]

    scene_io.run_sampled(sample, CONTROL_STEPS, curve)
    s = scene_io.columns(curve)
    ipeak = int(np.argmax(s["stress_Pa"]))
    crack_y = [y for _, y, _ in spec["keeper"].crack_positions()]
    record = scene_io.outcome("direct_tension", inputs, spec, s, ipeak, start,
                              measures=["TS"], TS_MPa=float(s["stress_Pa"][ipeak]) / 1e6,
                              main_crack_height=lab_measurements.main_crack_height(
                                  crack_y, spec["ymin"], spec["ymax"], inputs["WIDTH"] / inputs["WD"]),
                              grip_particles=[len(bottom), len(top)], platen_speed_m_s=v)
    scene_io.finish(out, record, curve, spec)


main()
