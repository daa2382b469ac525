"""Brazilian (diametral compression) test of a bonded disc loaded by two rigid jaws.

Standalone:  yade -n -x yade_scripts/brazilian.py   (FJM_<NAME> env overrides; make brazilian)
Batch:       yade-batch table.txt yade_scripts/brazilian.py
Inputs: the DTT's, plus DIAMETER (m, ISRM's 54 mm by default) and JAW_ANGLE; WD is the diameter
over the median particle diameter.  The disc is carved from a larger packed block
(specimen_genesis.carved_packing: same porosity, radius ratio and bonding rules as the lab-test
specimens).  Jaws: the rim particles within JAW_ANGLE/2 of the top and of the bottom (angle at the
centre; rim: within one median diameter of the circumference; at least MIN_JAW_PARTICLES of them,
so a coarse disc gets a wider jaw, ``jaw_arc_deg`` in the record) are driven toward the centre along
the loaded diameter, free sideways and in rotation, as by rigid frictionless jaws that conform to
the disc over that arc (ISRM's curved jaws spread the load over an arc of about 10-20° at failure).
Flat platens were tried first: they load a round disc through one particle, which crushes first
(w/d 15: the first ten cracks all formed next to a platen and BTS came out at 0.6 TS).  The jaws
close at the DTT's rate-scaled speed (the disc fails in tension), reached over two wave transits.
BTS = 2 F_peak / (π D T) (ISRM; T the unit thickness), F the mean of the two jaws' forces.  The
record carries ``BTS_MPa``, the force-displacement curve, ``first_cracks_central_fraction`` (of
the first FIRST_CRACKS cracks, the fraction inside the central third of the loaded diameter:
|y - y_c| and |x - x_c| both within D/6; a valid test splits from the centre) and
``first_cracks_on_diameter_fraction`` (within D/6 of the loaded diameter anywhere along it: the
elastic tensile stress is nearly uniform over the middle of the diameter, and at w/d 30 the first
ten cracks all lay on it, three of them in the central third), ``first_cracks_elastic_stress_ratio``
(the mean, over the first cracks, of the elastic tensile stress where each formed over its value
at the centre, by Hondros's solution for the jaw arc: analysis.lab.lab_measurements; 1 for cracks
at the centre, 0 off the diameter, negative in the compressed zones by the jaws), the jaw
particles and the failure picture.  BTS is the load at the split: the disc then carries more as a
cracked structure (its halves and the broken interfaces still bear the jaws' compression; w/d 30:
split at 3.1 MPa, a 13 % drop, then up to 11.8 MPa).  The split is the first peak the load then
falls loading.SPLIT_DROP (4 %) below with bonds broken, even if the load rises again; the test
stops once the strain has gone PEAK_CONFIRM_STRAIN times the split's beyond it
(loading.split_confirmed; ``stopped_by`` "split"), or, with POST_PEAK, once the load is also below
that fraction of BTS.  STOP_FRACTION is not used by this test.
"""
import os
import sys
import time

# yade runs scenes with exec(): __file__ is yade itself, argv[0] is this script
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0]))))

import math

import numpy as np
import yade
from yade import utils
from yade.minieigenHP import Vector3

from analysis.campaign import records
from analysis.lab import lab_measurements, loading
from analysis.model import outline as outlines
from analysis.model.flatjoint import THICKNESS
from analysis.model.parameters import REAL_DENSITY
from yade_scripts.specimen import bonded_specimen, specimen_genesis
from yade_scripts.lab import scene_io

O = yade.wrapper.Omega()
STRAIN_STEP = 2e-6   # largest platen approach over D between two samples (splitting comes at ~1e-4)
CONTROL_STEPS = 10
FIRST_CRACKS = 10
MIN_JAW_PARTICLES = 3
# the split shows as a drop at w/d 30 and 45; at w/d 10 the cracked halves carried on without one
# to 2-8 times the w/d 45 BTS (seeds 1-3), so a coarser disc is run but warned of
SPLIT_SEEN_WD = 30


def central_fraction(cracks, centre, diameter, along=1.0 / 6) -> float:
    """Fraction of (x, y, mode) cracks within D/6 of the loaded (vertical) diameter and within
    ``along`` D of the centre along it (1/6: the central third; 1/2: anywhere on the diameter)."""
    if not cracks:
        return float("nan")
    cx, cy = centre
    inside = [abs(x - cx) <= diameter / 6 and abs(y - cy) <= along * diameter for x, y, _ in cracks]
    return float(np.mean(inside))


def jaw_particles(positions, radii, centre, diameter, jaw_angle, median_d):
    """Ids of the rim particles within jaw_angle/2 of the top and of the bottom of the disc, at
    least the MIN_JAW_PARTICLES nearest the vertical on each side, and the arc (degrees) the wider
    jaw then spans (jaw_angle, or more on a coarse disc).  Why the minimum: a jaw of one particle
    is a pin, free sideways, and a disc held between two pins turns out of the line of load with
    nothing to stop it (w/d 10, 20° jaws: one particle each, the disc slid out at 0.36 MPa, 0.09 t, without
    a single broken bond); two or more particles at prescribed heights hold its rotation."""
    rel = np.asarray(positions, float) - centre
    dist = np.hypot(rel[:, 0], rel[:, 1])
    rim = dist + np.asarray(radii) >= 0.5 * diameter - median_d
    off_vertical = np.degrees(np.arctan2(np.abs(rel[:, 0]), np.abs(rel[:, 1])))
    jaws, arc = [], jaw_angle
    for side in (rel[:, 1] > 0, rel[:, 1] < 0):
        candidates = np.nonzero(rim & side)[0]
        candidates = candidates[np.argsort(off_vertical[candidates], kind="stable")]
        within = candidates[off_vertical[candidates] <= 0.5 * jaw_angle]
        chosen = within if len(within) >= MIN_JAW_PARTICLES else candidates[:MIN_JAW_PARTICLES]
        arc = max(arc, 2.0 * float(np.max(off_vertical[chosen])))
        jaws.append(sorted(int(i) for i in chosen))
    return jaws[0], jaws[1], arc


def main():
    start = time.time()
    inputs, out = scene_io.read_inputs("brazilian")
    diameter = inputs["DIAMETER"]
    if inputs["WD"] < SPLIT_SEEN_WD:
        print(f"warning: WD={inputs['WD']:g} is below {SPLIT_SEEN_WD}: a disc this coarse may carry on past its "
              f"split without a 4 % drop, and BTS is then a later peak of the cracked disc", file=sys.stderr, flush=True)
    try:
        disc = outlines.Disc(diameter)
        outlines.check_size(disc, diameter / inputs["WD"], label=f"DIAMETER={diameter:g} m at WD={inputs['WD']:g}")
    except outlines.OutlineError as err:
        scene_io.refuse(str(err))
    # the installation gap follows the disc's own resolution (its nominal mean radius is D / (2 WD))
    spec = bonded_specimen.build(dict(inputs, WIDTH=diameter), specimen_genesis.carved_packing(inputs, disc),
                                 platens=False)
    v = loading.platen_speed("dtt", inputs)
    centre = np.array(disc.centre())
    top, bottom, jaw_arc = jaw_particles(spec["positions"], spec["radii"], centre, diameter, inputs["JAW_ANGLE"],
                                         diameter / inputs["WD"])
    for i in top + bottom:
        O.bodies[i].state.blockedDOFs = "yzXY"           # driven along y, free sideways and in rotation
    ramp = loading.ramp_time(diameter, spec["micro"].E_star, REAL_DENSITY * inputs["DENSITY_SCALING"])
    strain_step = loading.sampling_strain_step(STRAIN_STEP, spec["micro"].t, spec["micro"].E_star)
    n_bonds = spec["info"]["n_bonds"]
    curve = []
    state = {"next": 0.0, "work": 0.0, "approach": 0.0}
    split = {}                                  # loading.split_confirmed's track of the split

    def set_jaw_speed():
        velocity = v * min(1.0, O.time / ramp)
        for ids, sense in ((top, -1.0), (bottom, 1.0)):
            for i in ids:
                st = O.bodies[i].state
                st.vel = Vector3(st.vel[0], sense * velocity, 0)

    def control():
        if O.time < ramp + CONTROL_STEPS * O.dt:
            set_jaw_speed()
        approach = O.bodies[bottom[0]].state.displ()[1] - O.bodies[top[0]].state.displ()[1]
        # the jaws' force: the reactions that hold their particles on the prescribed motion; its work
        # at every check, for the kinetic energy's yardstick (stability)
        force = 0.5 * (sum(O.forces.f(i)[1] for i in top) - sum(O.forces.f(i)[1] for i in bottom))
        state["work"] += force * (approach - state["approach"])
        state["approach"] = approach
        strain = approach / diameter
        if strain < state["next"]:
            return False
        state["next"] = strain + strain_step
        stress = 2.0 * force / (math.pi * diameter * THICKNESS)     # the Brazilian formula, at every sample
        cracks, any_broken = scene_io.crack_columns(spec["keeper"], n_bonds)
        lo, hi = utils.aabbExtrema()
        curve.append({"step": O.iter, "time_s": O.time, "axial_strain": strain, "displacement_m": approach,
                      "force_N": force, "stress_Pa": stress, **cracks, "kinetic_energy_J": utils.kineticEnergy(),
                      "platen_work_J": state["work"], "extent_x_m": hi[0] - lo[0], "extent_y_m": hi[1] - lo[1]})
        return (loading.split_confirmed(split, stress, strain, any_broken, fraction=inputs["POST_PEAK"])
                or strain > inputs["MAX_STRAIN"])

    scene_io.run_sampled(control, CONTROL_STEPS, curve)
    s = scene_io.columns(curve)
    ipeak = lab_measurements.first_peak_index(s["stress_Pa"], s["cracked_fraction"], loading.SPLIT_DROP)
    first = spec["keeper"].crack_positions(first=FIRST_CRACKS)
    record = scene_io.outcome("brazilian", inputs, spec, s, ipeak, start,
                              measures=["BTS"], BTS_MPa=float(s["stress_Pa"][ipeak]) / 1e6,
                              stopped_by="split" if "split" in split else records.NO_PEAK,
                              split_drop=loading.SPLIT_DROP,
                              peak_force_N=float(s["force_N"][ipeak]),
                              first_cracks_central_fraction=central_fraction(first, centre, diameter),
                              first_cracks_on_diameter_fraction=central_fraction(first, centre, diameter, along=0.5),
                              first_cracks_elastic_stress_ratio=lab_measurements.first_cracks_stress_ratio(
                                  [((x - centre[0]) / (0.5 * diameter), (y - centre[1]) / (0.5 * diameter))
                                   for x, y, _ in first], math.radians(0.5 * jaw_arc)),
                              # where they formed, in disc radii from the centre (x across, y along the loading)
                              first_cracks_xy=[[round((x - centre[0]) / (0.5 * diameter), 3),
                                                round((y - centre[1]) / (0.5 * diameter), 3)] for x, y, _ in first],
                              jaw_particles=[len(bottom), len(top)], jaw_arc_deg=jaw_arc, platen_speed_m_s=v,
                              **lab_measurements.stability_indicators(s, (diameter, diameter), ipeak))
    scene_io.finish(out, record, curve, spec)


main()
