"""The user interface (yade_scripts.calibrated_rock) inside a YADE script: a disc and a notched
polygon of one rock, and whether every bond carries that rock's micro-parameters.  Prints one JSON
line (``result: {...}``); run by tests/test_calibrated_rock.py with ``yade -n -x``."""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0])))))

import numpy as np
import yade

from analysis.model import flatjoint
from yade_scripts.specimen import bonded_specimen
from yade_scripts import calibrated_rock as rock

O = yade.wrapper.Omega()
MICRO = {"E_STAR": 30.0, "K_STAR": 2.5, "T_BOND": 6.0, "C_BOND": 50.0, "PHI_B": 30.0, "MU": 0.4}
out = {}
shapes = {"disc": rock.Disc(0.05),
          "polygon": rock.Polygon([(0, 0), (0.04, 0), (0.04, 0.01), (0.06, 0.01), (0.06, 0), (0.1, 0), (0.1, 0.03),
                                   (0, 0.03)])}
for name, shape in shapes.items():
    spec = rock.build(shape, wd=20, micro=MICRO, seed=2)
    xy = np.array([[O.bodies[int(i)].state.pos[0], O.bodies[int(i)].state.pos[1]] for i in spec["ids"]])
    bonds = [i for i in O.interactions if i.isReal and i.phys.unpMax == bonded_specimen.BOND_MARK]
    r1 = np.array([O.bodies[i.id1].shape.radius for i in bonds])
    r2 = np.array([O.bodies[i.id2].shape.radius for i in bonds])
    want = flatjoint.bond_attributes(r1, r2, spec["micro"])
    worst = 0.0
    for key in ("kn", "ks", "kr", "normalAdhesion", "shearAdhesion", "tangensOfFrictionAngle"):
        got = np.array([getattr(i.phys, key) for i in bonds])
        worst = max(worst, float(np.max(np.abs(got - want[key]) / np.abs(want[key]))))
    out[name] = {"n_particles": len(spec["ids"]), "n_bonds": len(bonds), "all_inside": bool(shape.contains(xy).all()),
                 "worst_relative_difference": worst, "E_STAR": spec["inputs"]["E_STAR"],
                 "engines": [e.__class__.__name__ for e in O.engines], "dt": O.dt}
try:
    rock.build(rock.Polygon([(0, 0), (0.1, 0), (0.1, 0.01), (0, 0.01)]), wd=20, micro=MICRO)   # 2 particles deep
except rock.RockError as err:
    out["refused_small"] = str(err)
try:
    rock.build(rock.Disc(0.05), wd=20, micro={"E_STAR": -1})
except rock.RockError as err:
    out["refused_micro"] = str(err)
print("result: " + json.dumps(out), flush=True)
