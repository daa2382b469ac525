"""Two bonded particles driven kinematically: break the bond in tension (or shear), then close the
interface again and rotate it; or (MODE=platen) a column of the two pressed between the rigid
platens.  Prints one JSON line (``result: {...}``) with what happened.  Run by
tests/test_broken_interface.py with ``yade -n -x``; MODE=tension|shear|platen.
"""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0])))))

import numpy as np
import yade
from yade.minieigenHP import Vector3

from analysis.model import flatjoint, parameters
from yade_scripts.specimen import bonded_specimen

O = yade.wrapper.Omega()
R, GAP = 1e-3, 5e-5
MODE = os.environ.get("MODE", "tension")
SPEED = 1e-2            # m/s of the driven particle (2e-10 m a step)
inputs = parameters.validate({"G0": 1e-4, "G0_RATIO": 0, "T_BOND": 4, "C_BOND": 40, "MU": 0.5}, "ucs")
column = MODE == "platen"
specimen = {"positions": np.array([[0.0, 0.0], [0.0, 2 * R + GAP] if column else [2 * R + GAP, 0.0]]),
            "radii": np.array([R, R]), "info": {"porosity": 0.0, "locked_in_stress_Pa": 0.0, "key": "two-particles"}}
spec = bonded_specimen.build(inputs, specimen, platens=column)
if column:
    # the column pressed by the platens: force over approach is the bond's kn alone if the
    # platen contacts add no compliance (a platen 100 x stiffer than the bond would give 0.98 kn)
    platens = bonded_specimen.Platens(spec)
    for e in O.engines:
        if isinstance(e, yade.wrapper.GlobalStiffnessTimeStepper):
            e.dead = True
    O.dt = 1e-8
    platens.set_speed(1e-3)
    for _ in range(50):
        O.step()
        platens.update()
    f0 = platens.force(platens.top)
    d0 = O.bodies[platens.bottom].state.displ()[1] - O.bodies[platens.top].state.displ()[1]
    for _ in range(2000):
        O.step()
        platens.update()
    f1 = platens.force(platens.top)
    d1 = O.bodies[platens.bottom].state.displ()[1] - O.bodies[platens.top].state.displ()[1]
    print("result: " + json.dumps({"stiffness_N_per_m": (f1 - f0) / (d1 - d0), "bond_kn": spec["keeper"].stiff[0][0],
                                   "driven": [len(v) for v in platens.driven.values()],
                                   "force_bottom_N": platens.force(platens.bottom), "force_top_N": f1}), flush=True)
    sys.exit(0)
keeper = spec["keeper"]
for b in O.bodies:
    b.state.blockedDOFs = "xyzXYZ"          # both driven: forces are the interface's alone
for e in O.engines:
    if isinstance(e, yade.wrapper.GlobalStiffnessTimeStepper):
        e.dead = True
O.dt = 2e-8
a, b = O.bodies[0], O.bodies[1]
unp0 = keeper.unp0[0]
rbar = R * flatjoint.RADIUS_MULTIPLIER


def interaction():
    return O.interactions[0, 1] if O.interactions.has(0, 1) and O.interactions[0, 1].isReal else None


def normal_force():
    i = interaction()
    return 0.0 if i is None else float(i.phys.normalForce.dot(i.geom.normal))   # > 0: compression


def drive(vel, steps, angvel=0.0):
    b.state.vel = Vector3(*vel)
    b.state.angVel = Vector3(0, 0, angvel)
    rows = []
    for _ in range(steps):
        O.step()
        i = interaction()
        rows.append((i.geom.penetrationDepth if i else float("nan"), normal_force(),
                     float(i.phys.moment_bending.norm()) if i else 0.0,
                     float(i.phys.shearForce.norm()) if i else 0.0))
    return np.array(rows)


# how far an interface closes between two keeper passes, at the closing speed of both modes
out = {"unp0": unp0, "rbar": rbar, "bond_kn": keeper.stiff[0][0],
       "lag_distance": SPEED * O.dt * flatjoint.BROKEN_BOND_UPDATE_STEPS}
if MODE == "tension":
    pulled = drive((SPEED, 0, 0), 4000)        # opens 0.8 µm: the bond (t A / kn = 0.4 µm) breaks
else:
    pulled = drive((0, 10 * SPEED, 0), 6000)   # slides 12 µm: the bond (c A / ks = 8 µm) breaks in shear
keeper.update()
out.update(keeper.counts())
out["max_tension_after_break_N"] = float(-min(0.0, np.nanmin(pulled[-2000:, 1])))
if MODE == "tension":
    back = drive((-SPEED, 0, 0), 8000)         # closes back past the installed position
    closed = np.nonzero(back[:, 1] > 0)[0]
    out["un_at_first_push_minus_unp0"] = float(back[closed[0], 0] - unp0) if len(closed) else None
    out["force_while_open_N"] = float(np.max(np.abs(back[back[:, 0] < unp0 - 2 * out["lag_distance"], 1]))) \
        if np.any(back[:, 0] < unp0 - 2 * out["lag_distance"]) else 0.0
else:
    back = drive((-SPEED, 0, 0), 4000)         # press the slid pair together
hold = drive((0, 0, 0), 200)
out["normal_force_N"] = normal_force()
out["kn_times_overlap_N"] = float(keeper.stiff[0][0] * (interaction().geom.penetrationDepth - unp0))
rolled = drive((0, 0, 0), 3000, angvel=100.0)   # rotate the driven particle by 6 mrad
out["moment_N_m"] = float(rolled[-1, 2])
out["moment_limit_N_m"] = rbar * abs(normal_force())
out["max_moment_N_m"] = float(np.max(rolled[:, 2]))
out["shear_force_N"] = float(rolled[-1, 3])
print("result: " + json.dumps(out), flush=True)
