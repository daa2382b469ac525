"""Example: three-point bending of a notched beam of a calibrated rock (what the lab tests do not do).

    yade -n -x yade_scripts/examples/notched_beam.py                 # Table 4 base rock, w/d 40
    FJM_ROCK=granite FJM_WD=80 yade -n -x yade_scripts/examples/notched_beam.py
    yade-batch table.txt yade_scripts/examples/notched_beam.py        # columns: the names below

A beam LENGTH x DEPTH with a notch NOTCH_DEPTH deep and two particles wide at midspan of its lower
edge, on two supports SPAN apart, loaded at midspan from above at the DTT's rate-scaled speed (the
beam fails in tension).  Supports and loader act as frictionless rollers: the edge particles they
touch are held (driven) along y and free sideways and in rotation.  The specimen comes
from yade_scripts.calibrated_rock (the user interface); only the rollers and the loading are this
scene's.  One record (OUT, default results/examples/notched_beam.json): the peak load per unit
thickness, the nominal net-section stress σ_N = 3 F S / (2 T (h - a)²), the load-deflection
curve, and where the first cracks formed (distance from the notch tip in median diameters).
Stops once the load has fallen below half its peak at twice the deflection of the peak, or at a
deflection of MAX_DEFLECTION.
"""
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0])))))

import numpy as np
import yade
from yade.minieigenHP import Vector3

from analysis.lab import loading
from yade_scripts import calibrated_rock as rock
from yade_scripts.lab import scene_io

O = yade.wrapper.Omega()
PARAMS = dict(ROCK="", WD=40.0, SEED=1, LENGTH=0.1, DEPTH=0.025, SPAN=0.08, NOTCH_DEPTH=0.3,   # notch: of DEPTH
              MAX_DEFLECTION=0.002, OUT="")
CONTROL_STEPS = 10
RAMP_TRANSITS = 50   # span wave transits to reach the loading speed
SMOOTH = 5           # samples the load is averaged over for its peak


def read_params() -> dict:
    """PARAMS, from a yade-batch table or FJM_<NAME> variables (standalone)."""
    utils.readParamsFromTable(noTableOk=True, **PARAMS)
    from yade.params import table
    values = {k: getattr(table, k) for k in PARAMS}
    if not os.environ.get("YADE_BATCH"):
        for k, default in PARAMS.items():
            raw = os.environ.get("FJM_" + k, "")
            if raw != "":
                values[k] = type(default)(raw) if not isinstance(default, int) else int(float(raw))
    return values


def edge_particles(spec, x, median_d, side) -> list:
    """Ids of the particles on the top (side 1) or bottom (side -1) edge within one median diameter
    of ``x`` (at least the outermost one there)."""
    dx = np.abs(spec["positions"][:, 0] - x)
    near = np.nonzero(dx <= median_d)[0]
    edge_y = spec["positions"][near, 1] + side * spec["radii"][near]
    outer = edge_y.max() if side > 0 else edge_y.min()
    return [int(spec["ids"][i]) for i, y in zip(near, edge_y) if abs(y - outer) <= 0.5 * median_d]


def main():
    start = time.time()
    p = read_params()
    length, depth, span = float(p["LENGTH"]), float(p["DEPTH"]), float(p["SPAN"])
    median_d = length / float(p["WD"])
    notch = float(p["NOTCH_DEPTH"]) * depth
    half_gap = median_d                                    # the notch is two particles wide
    mid = 0.5 * length
    beam = rock.Polygon([(0, 0), (mid - half_gap, 0), (mid - half_gap, notch), (mid + half_gap, notch),
                         (mid + half_gap, 0), (length, 0), (length, depth), (0, depth)])
    try:
        if not 0 < span < length or not 0 <= p["NOTCH_DEPTH"] < 0.8:
            raise rock.RockError(f"SPAN={span:g} must lie in (0, LENGTH={length:g}) m and NOTCH_DEPTH="
                                 f"{p['NOTCH_DEPTH']:g} in [0, 0.8) of DEPTH")
        spec = rock.build(beam, wd=p["WD"], rock=p["ROCK"] or None, seed=int(p["SEED"]))
    except rock.RockError as err:
        scene_io.refuse(str(err))
    # rollers as the lab tests' platens: the particles they touch are driven (support: held) along y
    # and free sideways and in rotation; a rigid roller body rattled against the one particle it
    # touched, and its force swung between 0 and the peak from one sample to the next
    supports = [edge_particles(spec, mid + s * span / 2, median_d, -1) for s in (-1, 1)]
    loader = edge_particles(spec, mid, median_d, 1)
    for i in loader + supports[0] + supports[1]:
        O.bodies[i].state.blockedDOFs = "yzXY"
        O.bodies[i].state.vel = Vector3(0, 0, 0)
    v = loading.platen_speed("dtt", spec["inputs"])
    # the beam rings in bending (its period is many wave transits of its depth): reach the speed slowly
    ramp = loading.ramp_time(span, spec["micro"].E_star, 2650.0 * spec["inputs"]["DENSITY_SCALING"], transits=RAMP_TRANSITS)
    tip = np.array([mid, spec["ymin"] + notch])
    curve, state = [], {"peak": 0.0}

    def control():
        for i in loader:
            st = O.bodies[i].state
            st.vel = Vector3(st.vel[0], -v * min(1.0, O.time / ramp), 0)
        deflection = -O.bodies[loader[0]].state.displ()[1]
        force = sum(O.forces.f(i)[1] for i in loader)     # the beam pushes the loaded particles up
        curve.append({"step": O.iter, "deflection_m": deflection, "force_N_per_m": force})
        if force > state["peak"]:
            state["peak"], state["at_peak"] = force, deflection
        broken = spec["keeper"].counts()["intact_bonds"] < spec["info"]["n_bonds"]
        # the lab tests' stop rule: below half the peak, and well past it (a wobble does not stop it)
        return loading.failure_confirmed(force, deflection, state["peak"], state.get("at_peak", 0.0), broken, 0.5,
                                         confirm=1.0) or deflection > p["MAX_DEFLECTION"]

    scene_io.run_sampled(control, CONTROL_STEPS)
    # the peak of the load averaged over SMOOTH samples: a driven particle's reaction has spikes of a few steps
    force = np.convolve([c["force_N_per_m"] for c in curve], np.ones(SMOOTH) / SMOOTH, mode="same")
    ipeak = int(np.argmax(force))
    cracks = spec["keeper"].crack_positions(first=10)
    record = {**p, "micro_parameters": {k: spec["inputs"][k] for k in rock.MICRO},
              "peak_force_N_per_m": float(force[ipeak]),
              "nominal_stress_MPa": float(3 * force[ipeak] * span / (2 * (depth - notch) ** 2)) / 1e6,
              "deflection_at_peak_m": float(curve[ipeak]["deflection_m"]),
              "first_cracks_from_notch_tip_d": [float(np.hypot(x - tip[0], y - tip[1]) / median_d)
                                                for x, y, _ in cracks],
              "n_particles": spec["info"]["n_particles"], "steps": int(O.iter),
              "loaded_particles": len(loader), "support_particles": [len(x) for x in supports],
              **scene_io.provenance(start)}
    out = p["OUT"] or os.path.join(rock.REPO, "results", "examples", "notched_beam.json")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out + ".tmp", "w") as f:
        json.dump(dict(record, curve=curve), f, indent=1)
    os.replace(out + ".tmp", out)
    print(f"result: peak {force[ipeak]:.4g} N/m, nominal stress {record['nominal_stress_MPa']:.3g} MPa -> {out}",
          flush=True)


main()
