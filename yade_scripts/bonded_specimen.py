"""A bonded specimen in YADE: bodies from a cached packing, flat-joint-style bonds, base engines.

The micro-parameter mapping itself lives in ``analysis.flatjoint``; this module only applies it.
Bonds are created by hand for every pair whose gap is at most g0 (``analysis.packing.gap_pairs``),
made stress-free at installation (``unp`` = the current normal displacement, so the gap is not
read as tension), then given their per-bond flat-joint attributes.  Particles left with no bond
are removed (they would rattle freely in their pore); particles with one or two bonds are kept and
counted as floaters.
"""
from __future__ import annotations

import __main__

import numpy as np

import yade
from yade import utils
from yade.wrapper import (Bo1_Sphere_Aabb, Bo1_Wall_Aabb, CohFrictMat, ForceResetter, FrictMat,
                          GlobalStiffnessTimeStepper, Ig2_Sphere_Sphere_ScGeom6D, Ig2_Wall_Sphere_ScGeom,
                          InsertionSortCollider, InteractionLoop, Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
                          Ip2_FrictMat_FrictMat_FrictPhys, Law2_ScGeom6D_CohFrictPhys_CohesionMoment,
                          Law2_ScGeom_FrictPhys_CundallStrack, NewtonIntegrator, PyRunner)
from yade.minieigenHP import Vector3

from analysis import flatjoint, packing as geometry
from analysis.parameters import REAL_DENSITY

O = yade.wrapper.Omega()


class BondKeeper:
    """Turns freshly shear-broken bonds into flat, sliding interfaces (friction μ, rolling r̄|Fn|).

    YADE keeps tan φb on a bond broken in shear; every BROKEN_BOND_UPDATE_STEPS steps this switches
    it to μ and gives the broken interface its rotational resistance.  Bonds broken in tension are
    erased by YADE itself.
    """

    def __init__(self, bonds, micro):
        self.watch = bonds            # list of (phys, r̄) of bonds not yet seen broken
        self.mu = micro.mu
        self.n_bonds = len(bonds)
        self.shear_cracks = 0

    def update(self):
        still = []
        for phys, rbar in self.watch:
            if phys.cohesionBroken:
                phys.tangensOfFrictionAngle = self.mu
                phys.maxRollPl = rbar
                self.shear_cracks += 1
            else:
                still.append((phys, rbar))
        self.watch = still

    def counts(self):
        """Intact bonds, shear cracks and tensile cracks now (walks the interactions once)."""
        self.update()
        intact = sum(1 for i in O.interactions
                     if i.isReal and isinstance(i.phys, yade.wrapper.CohFrictPhys) and not i.phys.cohesionBroken)
        return {"intact_bonds": intact, "shear_cracks": self.shear_cracks,
                "tensile_cracks": self.n_bonds - intact - self.shear_cracks}


def build(inputs: dict, specimen: dict, platens: bool):
    """Make the bonded specimen in a fresh scene; return a dict describing it.

    ``platens``: whether wall-sphere contacts can occur (only then are their functors in the scene).
    """
    micro = flatjoint.MicroParameters.from_inputs(inputs)
    positions, radii = specimen["positions"], specimen["radii"]
    pairs, _ = geometry.gap_pairs(positions, radii, micro.g0)
    bonds_of = geometry.coordination(pairs, len(radii))
    keep = bonds_of > 0
    index = -np.ones(len(radii), int)
    index[keep] = np.arange(keep.sum())
    positions, radii = positions[keep], radii[keep]
    pairs = index[pairs]
    bonds_of = bonds_of[keep]

    O.reset()
    density = REAL_DENSITY * inputs["DENSITY_SCALING"]
    mat = O.materials.append(CohFrictMat(
        density=density, isCohesive=True, momentRotationLaw=True, fragile=True,
        alphaKr=0.0, alphaKtw=0.0, etaRoll=-1.0, etaTwist=-1.0,
        # placeholders for the installation step only (YADE breaks bonds with negative
        # adhesion at once); every bond gets its flat-joint strengths right after
        normalCohesion=1e30, shearCohesion=1e30,
        **flatjoint.new_contact_material(float(np.mean(radii)), micro)))
    masses = flatjoint.disk_mass(radii, density)
    for (x, y), r, m in zip(positions, radii, masses):
        b = utils.sphere((x, y, 0.0), r, material=mat)
        b.state.blockedDOFs = "zXY"          # 2D: in-plane motion, rotation about z only
        b.state.mass = m
        b.state.inertia = Vector3(1, 1, 1) * (0.5 * m * r * r)
        O.bodies.append(b)

    bounders = [Bo1_Sphere_Aabb()] + ([Bo1_Wall_Aabb()] if platens else [])
    geoms = [Ig2_Sphere_Sphere_ScGeom6D()] + ([Ig2_Wall_Sphere_ScGeom()] if platens else [])
    physs = [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()] + ([Ip2_FrictMat_FrictMat_FrictPhys()] if platens else [])
    laws = [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True, always_use_moment_law=True)]
    if platens:
        laws.append(Law2_ScGeom_FrictPhys_CundallStrack())
    O.engines = [
        ForceResetter(),
        InsertionSortCollider(bounders),
        InteractionLoop(geoms, physs, laws),
        GlobalStiffnessTimeStepper(timestepSafetyCoefficient=inputs["DT_SAFETY"], timeStepUpdateInterval=50,
                                   label="timestepper"),
        NewtonIntegrator(damping=inputs["DAMPING"], label="newton"),
    ]

    # Install the bonds: create each interaction by hand, mark it for cohesion from its current
    # state, step once with nothing moving, then give it its flat-joint attributes.
    interactions = []
    for a, b in pairs:
        i = utils.createInteraction(int(a), int(b))
        i.phys.unp = i.geom.penetrationDepth
        i.phys.initCohesion = True
        interactions.append(i)
    O.dt = 1e-12
    O.step()
    attrs = flatjoint.bond_attributes(radii[pairs[:, 0]], radii[pairs[:, 1]], micro)
    names = ("kn", "ks", "kr", "normalAdhesion", "shearAdhesion", "tangensOfFrictionAngle", "maxRollPl")
    bonds = []
    for k, i in enumerate(interactions):
        phys = i.phys
        for name in names:
            setattr(phys, name, float(attrs[name][k]))
        phys.ktw = 0.0
        phys.unp = i.geom.penetrationDepth
        phys.shearForce = Vector3(0, 0, 0)
        phys.moment_bending = Vector3(0, 0, 0)
        bonds.append((phys, float(attrs["broken_maxRollPl"][k])))
    for b in O.bodies:
        b.state.vel = b.state.angVel = Vector3(0, 0, 0)
    O.dt = 1e-12
    O.step()                                  # let the time stepper see the bond stiffnesses
    if O.interactions.countReal() < len(pairs):
        raise RuntimeError("bonds were lost at installation: %d of %d remain" % (O.interactions.countReal(), len(pairs)))

    keeper = BondKeeper(bonds, micro)
    __main__._fjm_bond_keeper = keeper        # PyRunner commands run in __main__'s namespace
    O.engines = O.engines[:-1] + [PyRunner(iterPeriod=flatjoint.BROKEN_BOND_UPDATE_STEPS,
                                           command="_fjm_bond_keeper.update()", label="bond_keeper"),
                                  O.engines[-1]]
    x = positions[:, 0]
    y = positions[:, 1]
    return {
        "micro": micro,
        "keeper": keeper,
        "ids": np.arange(len(radii)),
        "positions": positions,
        "radii": radii,
        "xmin": float(np.min(x - radii)), "xmax": float(np.max(x + radii)),
        "ymin": float(np.min(y - radii)), "ymax": float(np.max(y + radii)),
        "info": {
            "n_particles": int(len(radii)),
            "removed_unbonded": int((~keep).sum()),
            "n_bonds": int(len(pairs)),
            "bonds_per_particle": float(2 * len(pairs) / len(radii)),
            "floaters_lt3_bonds": int(np.sum(bonds_of < 3)),
            "mean_radius_m": float(np.mean(radii)),
            "mean_bond_kn_N_per_m": float(np.mean(attrs["kn"])),   # for Chang & Misra's Eq 18
            "porosity": float(specimen["info"]["porosity"]),
            "locked_in_stress_Pa": float(specimen["info"]["locked_in_stress_Pa"]),
            "specimen_key": specimen["info"]["key"],
            "specimen_from_cache": bool(specimen["info"].get("from_cache", False)),
        },
    }


def platen_material(micro):
    """Frictionless, much stiffer than the particles: wall-sphere kn ≈ 2 Y R (Ip2's harmonic mean)."""
    return FrictMat(young=1e3 * micro.E_star, poisson=1.0, frictionAngle=0.0, density=0.0)
