"""Specimen genesis: a dense 2D packing of disks, built once per definition and cached.

Procedure (the PFC "radius expansion" genesis, frictionless so that the packing is isotropic):
1. a random cloud of N disks at 70 % of their final radii (less if they do not fit) inside four fixed walls of the
   specimen's size (N from the target porosity, radii uniform in [r_min, RMAX_RMIN r_min]);
2. radii grown to their final size in small steps, then cycled to equilibrium;
3. the locked-in stress released by shrinking all radii until the mean wall stress is about
   LOCKED_IN_TARGET (the reported isotropic stress);
4. positions and radii saved under ``cache/specimens/<key>.npz`` (``FJM_CACHE_DIR`` overrides),
   the key covering everything that defines the packing (``analysis.model.packing.specimen_key``).

Floaters (particles with fewer than three contacts) are counted here; bonds, and the removal of
particles left with no bond at all, belong to ``bonded_specimen``.

Specimens of any outline (``carved_packing``; analysis.model.outline) are carved from a block made by
the same procedure: the outline's bounding box plus CARVE_MARGIN_DIAMETERS median diameters on
every side (the block's walls order the particles next to them), with the particle size that
the outline's resolution gives (its width or diameter over WD).  The block is cached as any
packing; the carved specimen keeps the block's particles whose centres lie inside the outline.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

import yade
from yade import pack, utils
from yade.wrapper import (ForceResetter, FrictMat, GlobalStiffnessTimeStepper, InsertionSortCollider,
                          InteractionLoop, Bo1_Sphere_Aabb, Bo1_Wall_Aabb, Ig2_Sphere_Sphere_ScGeom,
                          Ig2_Wall_Sphere_ScGeom, Ip2_FrictMat_FrictMat_FrictPhys,
                          Law2_ScGeom_FrictPhys_CundallStrack, NewtonIntegrator)

from analysis.model import outline as outlines
from analysis.model import packing as geometry
from analysis.model.flatjoint import THICKNESS, stress_from_force

O = yade.wrapper.Omega()

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LOCKED_IN_TARGET = 1e5     # Pa: isotropic stress left after release (0.1 MPa)
GENESIS_MODULUS = 20e9     # Pa: contact modulus during genesis (only sets the overlaps' scale)
INITIAL_SCALE = 0.7        # cloud radii relative to final radii
GROWTH_STAGES = 30


def cache_dir() -> str:
    return os.environ.get("FJM_CACHE_DIR") or os.path.join(REPO, "cache", "specimens")


def packing(inputs: dict) -> dict:
    """The packing defined by ``inputs`` (checked inputs of analysis.model.parameters), from cache or built."""
    key = geometry.specimen_key(inputs)
    path = os.path.join(cache_dir(), key + ".npz")
    if os.path.exists(path):
        data = np.load(path)
        info = json.loads(str(data["info"]))
        info["from_cache"] = True
        return {"positions": data["positions"], "radii": data["radii"], "info": info}
    result = build(inputs)
    os.makedirs(cache_dir(), exist_ok=True)
    # atomic: a killed genesis never leaves a half-written packing; the temporary name is the process's
    # own, since two jobs of a campaign (or two test workers) may build the same packing at once
    tmp = f"{path}.{os.getpid()}.tmp.npz"
    np.savez(tmp, positions=result["positions"], radii=result["radii"], info=json.dumps(result["info"]))
    os.replace(tmp, path)
    result["info"]["from_cache"] = False
    return result


CARVE_MARGIN_DIAMETERS = 3.0


def carved_packing(inputs: dict, shape) -> dict:
    """The packing of ``shape`` (an analysis.model.outline outline, in m, at resolution inputs["WD"]),
    carved from a larger cached block; positions in the outline's own coordinates."""
    median_d = shape.resolution_length() / inputs["WD"]
    outlines.check_size(shape, median_d)
    x0, y0, width, height = outlines.block_for(shape, CARVE_MARGIN_DIAMETERS * median_d)
    block = packing(dict(inputs, WIDTH=width, HEIGHT=height, WD=width / median_d))
    xy = block["positions"] + np.array([x0, y0])
    keep, carved_porosity = outlines.carve(shape, xy, block["radii"])
    info = dict(block["info"])
    info.update(n_particles=int(len(keep)), porosity=float(carved_porosity),
                block_porosity=float(block["info"]["porosity"]), carved_from=block["info"]["key"],
                outline=repr(shape), key=block["info"]["key"] + "_carved")
    return {"positions": xy[keep], "radii": block["radii"][keep], "info": info}


def _wall_stresses(wall_ids, width, height):
    fx = [abs(O.forces.f(i)[0]) for i in wall_ids[:2]]
    fy = [abs(O.forces.f(i)[1]) for i in wall_ids[2:]]
    return np.mean([stress_from_force(f, height) for f in fx] + [stress_from_force(f, width) for f in fy])


def _contact_stats():
    depth, reach = [], []
    for i in O.interactions:
        if i.isReal and O.bodies[i.id1].shape.__class__.__name__ == "Sphere" and \
                O.bodies[i.id2].shape.__class__.__name__ == "Sphere":
            depth.append(i.geom.penetrationDepth)
            reach.append(i.geom.refR1 + i.geom.refR2)
    return (np.mean(depth) if depth else 0.0), (np.mean(reach) if reach else 1.0)


def _cycle_to_equilibrium(max_steps, tol=0.01, chunk=200):
    done = 0
    while done < max_steps:
        O.run(chunk, True)
        done += chunk
        if utils.unbalancedForce() < tol:
            break
    return done


def build(inputs: dict) -> dict:
    start = time.time()
    width, height = inputs["WIDTH"], inputs["HEIGHT"]
    rmin, rmax = geometry.radius_range(width, inputs["WD"], inputs["RMAX_RMIN"])
    n_target = geometry.particle_count(width, height, inputs["WD"], inputs["RMAX_RMIN"], inputs["POROSITY"])
    rmean = 0.5 * (rmin + rmax)

    O.reset()
    mat = O.materials.append(FrictMat(young=GENESIS_MODULUS * THICKNESS / rmean, poisson=0.5,
                                      frictionAngle=0.0, density=2650.0))
    walls = [O.bodies.append(utils.wall(pos, axis=ax, material=mat))
             for pos, ax in ((0.0, 0), (width, 0), (0.0, 1), (height, 1))]
    # random placement jams near 50 % area: start smaller when a coarse specimen does not fit
    for scale, margin in ((INITIAL_SCALE, rmax), (0.6, 0.5 * rmax), (0.5, 0.5 * rmax), (0.4, 0.5 * rmax)):
        cloud = pack.SpherePack()
        cloud.makeCloud((margin, margin, 0), (width - margin, height - margin, 0),
                        rMean=scale * rmean, rRelFuzz=(rmax - rmin) / (rmax + rmin), num=n_target,
                        seed=int(inputs["SEED"]) + 1)
        if len(cloud) == n_target:
            break
    else:
        raise RuntimeError(f"genesis placed only {len(cloud)} of {n_target} particles")
    for centre, radius in cloud:
        b = utils.sphere(centre, radius, material=mat)
        b.state.blockedDOFs = "zXY"
        O.bodies.append(b)

    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),
        InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
                        [Ip2_FrictMat_FrictMat_FrictPhys()],
                        [Law2_ScGeom_FrictPhys_CundallStrack()]),
        GlobalStiffnessTimeStepper(timestepSafetyCoefficient=0.8, timeStepUpdateInterval=20),
        NewtonIntegrator(damping=0.8),
    ]
    O.dt = 1e-9
    steps = 0
    growth = (1.0 / scale) ** (1.0 / GROWTH_STAGES)
    for _ in range(GROWTH_STAGES):
        utils.growParticles(growth, updateMass=True, dynamicOnly=True)
        O.run(100, True)
        steps += 100
    steps += _cycle_to_equilibrium(20000)
    locked_in_before = _wall_stresses(walls, width, height)

    # Release the locked-in stress: shrink radii by the mean overlap in excess of the target's.
    for _ in range(40):
        sigma = _wall_stresses(walls, width, height)
        if sigma < 2.0 * LOCKED_IN_TARGET:
            break
        depth, reach = _contact_stats()
        shrink = max(depth, 0.0) * (1.0 - LOCKED_IN_TARGET / sigma) / reach
        utils.growParticles(1.0 - min(shrink, 0.02), updateMass=True, dynamicOnly=True)
        steps += _cycle_to_equilibrium(4000)
    locked_in = _wall_stresses(walls, width, height)

    spheres = [b for b in O.bodies if b.shape.__class__.__name__ == "Sphere"]
    positions = np.array([[b.state.pos[0], b.state.pos[1]] for b in spheres])
    radii = np.array([b.shape.radius for b in spheres])
    contacts = geometry.gap_pairs(positions, radii, 0.0)[0]
    coordination = geometry.coordination(contacts, len(radii))
    info = {
        "n_particles": int(len(radii)),
        "r_min_m": float(radii.min()), "r_max_m": float(radii.max()),
        "median_diameter_m": float(np.median(2 * radii)),
        "porosity": geometry.porosity(radii, width, height),
        "locked_in_stress_before_release_Pa": float(locked_in_before),
        "locked_in_stress_Pa": float(locked_in),
        "contacts_per_particle": float(2 * len(contacts) / len(radii)),
        "floaters_lt3_contacts": int(np.sum(coordination < 3)),
        "genesis_steps": int(steps),
        "genesis_wall_time_s": round(time.time() - start, 2),
        "key": geometry.specimen_key(inputs),
    }
    O.reset()
    return {"positions": positions, "radii": radii, "info": info}
