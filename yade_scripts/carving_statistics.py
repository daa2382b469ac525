"""Does a rectangle carved from a larger block have the statistics of a specimen packed in its own
walls?  (Issue: specimens of any outline.)  One record per resolution and seed, no loading.

Standalone:  yade -n -x yade_scripts/carving_statistics.py   (FJM_WD, FJM_SEED, FJM_OUT)
Batch:       yade-batch campaigns/carving.table
Inputs: the UCS scene's (only the packing's are used: WD, SEED, POROSITY, RMAX_RMIN, WIDTH,
HEIGHT, G0_RATIO, G0).  For the lab specimen (specimen_genesis.packing, radius expansion between
four walls) and for the same 54 x 108 mm rectangle carved from a block packed with margins
(specimen_genesis.carved_packing, as the Brazilian disc is): the whole specimen's particle
count, porosity as its genesis reports it and bonds per particle, and, away from the boundary
(more than 1.5 median diameters inside: analysis.model.packing.interior_statistics), porosity
and bonds per particle.
"""
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0]))))

from analysis.campaign import records
from analysis.model import flatjoint, outline as outlines, packing as geometry
from yade_scripts.lab import scene_io
from yade_scripts.specimen import specimen_genesis

INSET_DIAMETERS = 1.5


def main():
    start = time.time()
    inputs, out = scene_io.read_inputs("ucs")
    g0 = flatjoint.installation_gap(inputs)
    median_d = inputs["WIDTH"] / inputs["WD"]
    record = dict(inputs, test="carving_statistics", model_version=records.MODEL_VERSION, g0_m=g0,
                  inset_m=INSET_DIAMETERS * median_d)
    rectangle = outlines.Rectangle(inputs["WIDTH"], inputs["HEIGHT"])
    for kind, made in (("walls", specimen_genesis.packing(inputs)),
                       ("carved", specimen_genesis.carved_packing(inputs, rectangle))):
        stats = geometry.interior_statistics(made["positions"], made["radii"], g0, INSET_DIAMETERS * median_d)
        stats["porosity"] = float(made["info"]["porosity"])
        record.update({f"{kind}_{k}": v for k, v in stats.items()})
    record.update(scene_io.provenance(start))
    records.write(out, record, [])
    print(f"carving w/d {inputs['WD']:g} seed {inputs['SEED']}: interior porosity walls "
          f"{record['walls_interior_porosity']:.4f} carved {record['carved_interior_porosity']:.4f}; bonds/particle "
          f"{record['walls_interior_bonds_per_particle']:.3f} / {record['carved_interior_bonds_per_particle']:.3f}")


main()
