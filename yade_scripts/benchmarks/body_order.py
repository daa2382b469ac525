"""Benchmark: the cost of a step with the particles in the packing's order against the same
particles numbered row by row (make benchmark-body-order [WD=45]).

The genesis numbers the particles in the random order of its cloud, so two bonded neighbours lie
far apart in memory (consecutive ids are as far apart as random ones: 43 mm at w/d 45). Numbered
row by row (rows one mean diameter high, x within a row), a bond's two particles are at most about
one row (w/d ids) apart. The physics is the same, but the order in which forces are summed is not,
so the records would differ in their last digits: a change of the specimen's numbering is a new
model version, and this only measures what it would save. Alternates the two orders twice, each on
a freshly built specimen, loaded elastically by the platens as the UCS scene does; prints one line.
"""
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0])))))

import numpy as np
import yade

from analysis.lab import loading
from yade_scripts.lab import scene_io
from yade_scripts.specimen import bonded_specimen, specimen_genesis

O = yade.wrapper.Omega()
WARM_STEPS, TIMED_STEPS = 500, 3000


def row_by_row(made: dict) -> dict:
    positions, radii = made["positions"], made["radii"]
    row = np.floor((positions[:, 1] - positions[:, 1].min()) / (2 * radii.mean())).astype(int)
    order = np.lexsort((positions[:, 0], row))
    return dict(made, positions=positions[order], radii=radii[order])


def ms_per_step(inputs: dict, made: dict) -> float:
    spec = bonded_specimen.build(inputs, made, platens=True)
    platens = bonded_specimen.Platens(spec)
    platens.set_speed(loading.platen_speed("ucs", inputs))
    O.engines = O.engines[:-1] + [yade.wrapper.PyRunner(iterPeriod=10, command="_platens.update()"), O.engines[-1]]
    import __main__
    __main__._platens = platens
    O.run(WARM_STEPS, True)
    start = time.time()
    O.run(TIMED_STEPS, True)
    return 1e3 * (time.time() - start) / TIMED_STEPS


def main():
    inputs, _ = scene_io.read_inputs("ucs")
    made = specimen_genesis.packing(inputs)
    sorted_made = row_by_row(made)
    times = {"as_packed": [], "row_by_row": []}
    for _ in range(2):
        times["as_packed"].append(ms_per_step(inputs, made))
        times["row_by_row"].append(ms_per_step(inputs, sorted_made))
    best = {k: min(v) for k, v in times.items()}
    print("body_order: " + json.dumps({"WD": inputs["WD"], "particles": len(made["radii"]), "ms_per_step": times,
                                       "row_by_row_over_as_packed": best["row_by_row"] / best["as_packed"]}), flush=True)


main()
