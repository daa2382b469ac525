"""A calibrated rock in your own YADE scene: a bonded specimen of any outline, ready for your loading.

In a YADE script (run with ``yade -n -x your_scene.py`` from anywhere):

    import sys; sys.path.insert(0, "/path/to/this/repository")
    from yade_scripts import calibrated_rock as rock

    spec = rock.build(rock.Disc(0.10), wd=40, rock="granite")            # results/calibration/granite.json
    spec = rock.build(rock.Polygon([(0, 0), (0.2, 0), (0.2, 0.05), (0, 0.05)]), wd=60,
                      micro={"E_STAR": 30, "K_STAR": 2.2, "T_BOND": 6, "C_BOND": 50})   # or explicit
    # spec["ids"]: the specimen's bodies; spec["micro"]: its micro-parameters; O.engines: the law's
    # engines (collider, contact law, time stepper, bond keeper, integrator).  Add your walls,
    # loaders and PyRunners (before the NewtonIntegrator, the last engine), then O.run().

What ``build`` does: carves the outline from a packed block (same porosity, radius ratio and
bonding rules as the calibration's specimens; specimen_genesis.carved_packing), installs the
flat-joint bonds with the rock's micro-parameters (bonded_specimen.build: every bond gets kn, ks,
kr, t, c, φb, μ of the mapping in analysis.model.flatjoint), caps the time step at the intact bound and
starts the bond keeper that turns broken bonds into broken interfaces.  With ``other_bodies`` (the
default) the contact functors for walls and for plain frictional bodies (FrictMat spheres used as
supports or loaders) are in the scene too; ``rock.frictionless_material(spec)`` gives such a material.
Nothing else: no gravity, no walls, no loading.  Outline coordinates are in m, the specimen sits
where the outline is.  Bad input is refused with ``RockError`` before anything is built.
"""
from __future__ import annotations

import json
import os
import sys

from analysis.model import outline as outlines
from analysis.model import parameters
from analysis.model.outline import Disc, Polygon, Rectangle     # noqa: F401  (the outlines a user passes)

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MICRO = ("E_STAR", "K_STAR", "T_BOND", "C_BOND", "PHI_B", "MU")


class RockError(ValueError):
    """A rock or an outline that cannot be built."""


def micro_parameters(rock: str = None, micro: dict = None, folder: str = None) -> dict:
    """The rock's micro-parameters (paper's units): from ``folder``/<rock>.json (default
    results/calibration/), or ``micro`` (the Table 4 base for the ones left out); both: ``micro``
    overrides the calibration's."""
    values = {}
    if rock is not None:
        folder = folder or os.path.join(REPO, "results", "calibration")
        path = os.path.join(folder, f"{rock}.json")
        if not os.path.exists(path):
            known = sorted(f[:-5] for f in os.listdir(folder) if f.endswith(".json")) if os.path.isdir(folder) else []
            raise RockError(f"rock={rock!r}: no calibration {path} (calibrated: {', '.join(known) or 'none'})")
        result = json.load(open(path))
        from analysis.campaign import records
        if records.model_version(result) != records.MODEL_VERSION:
            print(f"warning: {path} was calibrated with model version {records.model_version(result)}, not the "
                  f"current {records.MODEL_VERSION}; its micro-parameters may no longer give the rock's properties "
                  f"(`make calibrate ROCK={rock}` recalibrates it)", file=sys.stderr, flush=True)
        values.update(result["micro_parameters"])
    unknown = sorted(set(micro or {}) - set(MICRO))
    if unknown:
        raise RockError(f"micro: unknown micro-parameter(s) {', '.join(unknown)}; known: {', '.join(MICRO)}")
    values.update(micro or {})
    _warn_early_dilatancy(values)
    return values


def _warn_early_dilatancy(values: dict):
    """A rock whose micro-parameters dilate far earlier than rock does (results/crack_thresholds/)
    still matches UCS, TS, E and ν, but not what depends on its dilatancy: say so."""
    from analysis.studies.crack_thresholds import early_dilatancy
    from analysis.lab.crack_thresholds import LAB_RANGES
    ratio = early_dilatancy(values)
    if ratio is not None:
        low, high = LAB_RANGES["crack_damage"]
        print(f"note: at k*={values.get('K_STAR')}, this model dilates from about {max(ratio, 0):.2f} of its "
              f"strength (crack damage σcd; rock: {low:g}-{high:g}); volumetric strain, bulking and post-peak "
              "in this scene will come early (results/crack_thresholds/report.md)", file=sys.stderr, flush=True)


def build(outline, wd: float, rock: str = None, micro: dict = None, seed: int = 1, other_bodies: bool = True,
          **loading) -> dict:
    """Build the specimen in the current YADE scene (which it resets) and return its description
    (bonded_specimen.build's dict: ids, positions, radii, micro, keeper, extents, info).

    ``wd``: resolution, the outline's width (or diameter) over the median particle diameter;
    ``seed``: the packing's; ``loading``: any loading input of analysis.model.parameters (DAMPING,
    DT_SAFETY, DENSITY_SCALING, ...), defaults otherwise."""
    from yade_scripts.specimen import bonded_specimen, specimen_genesis
    if not hasattr(outline, "contains"):
        raise RockError(f"outline={outline!r}: give rock.Rectangle(w, h), rock.Disc(d) or rock.Polygon(vertices)")
    values = dict(micro_parameters(rock, micro), WD=wd, SEED=seed, WIDTH=outline.resolution_length(), **loading)
    try:
        inputs = parameters.validate(values)
        outlines.check_size(outline, outline.resolution_length() / inputs["WD"])
    except (parameters.ParameterError, outlines.OutlineError) as err:
        raise RockError(str(err)) from None
    spec = bonded_specimen.build(inputs, specimen_genesis.carved_packing(inputs, outline), platens=other_bodies)
    spec["inputs"] = inputs
    return spec


def frictionless_material(spec: dict):
    """A material for rigid supports, loaders or walls touching the rock of ``spec``: frictionless,
    a thousand times stiffer than the rock's, so that a contact with it is about a bond's kn (the
    lab tests' platens use the same)."""
    import yade
    from yade.wrapper import FrictMat
    O = yade.wrapper.Omega()
    return O.materials.append(FrictMat(young=1e3 * spec["micro"].E_star, poisson=1.0, frictionAngle=0.0, density=0.0))
