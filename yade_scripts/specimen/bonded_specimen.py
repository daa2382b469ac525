"""A bonded specimen in YADE: bodies from a cached packing, flat-joint-style bonds, base engines.

The micro-parameter mapping itself lives in ``analysis.model.flatjoint``; this module only applies it.
Bonds are created by hand for every pair whose gap is at most g0 (``analysis.model.packing.gap_pairs``),
made stress-free at installation (``unp`` = the current normal displacement, so the gap is not
read as tension), then given their per-bond flat-joint attributes.  Particles left with no bond
are removed (they would rattle freely in their pore); particles with one or two bonds are kept and
counted as floaters.
"""
from __future__ import annotations

import __main__
import time

import numpy as np

import yade
from yade import utils
from yade.wrapper import (Bo1_Sphere_Aabb, Bo1_Wall_Aabb, CohFrictMat, ForceResetter, FrictMat,
                          GlobalStiffnessTimeStepper, Ig2_Sphere_Sphere_ScGeom6D, Ig2_Wall_Sphere_ScGeom,
                          InsertionSortCollider, InteractionLoop, Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
                          Ip2_FrictMat_FrictMat_FrictPhys, Law2_ScGeom6D_CohFrictPhys_CohesionMoment,
                          Law2_ScGeom_FrictPhys_CundallStrack, NewtonIntegrator, PyRunner)
from yade.minieigenHP import Vector3

from analysis.model import flatjoint, packing as geometry
from analysis.model.parameters import REAL_DENSITY

O = yade.wrapper.Omega()
# unpMax of an intact bond's CohFrictPhys: negative (YADE: no limit on plastic opening) and
# different from the -1 of broken interfaces and the 0 of fresh contacts, so the keeper can tell
# whether an interaction still holds the bond's own physics
BOND_MARK = -2.0


class BondKeeper:
    """Keeps every broken bond as a broken flat joint (rule and equations: ``analysis.model.flatjoint``).

    ``update()`` runs every KEEPER_STEPS steps (default flatjoint.BROKEN_BOND_UPDATE_STEPS).  It finds the bonds broken since its
    last pass (erased by YADE in tension, ``cohesionBroken`` in shear), turns each into a broken
    interface between the same two particles, and switches every broken interface between open
    (nothing carried) and closed (compression from its installed position, friction μ, rolling
    limit r̄ Fn).  The crack counts and where each crack formed are kept here, so nothing has to
    walk all interactions to count them.
    """

    def __init__(self, interactions, attrs, pairs, micro, rolling: bool = True):
        self.watch = [(i, i.phys, k) for k, i in enumerate(interactions)]   # bonds not yet seen broken
        self.pairs = [(int(a), int(b)) for a, b in pairs]
        self.unp0 = [float(i.phys.unp) for i in interactions]
        self.seat = list(self.unp0)   # u_n from which a closed broken interface pushes back (>= u_n0)
        # a closed broken interface's stiffnesses: the bond's, without kr when it carries no moment
        kr = attrs["kr"].tolist() if rolling else [0.0] * len(interactions)
        self.stiff = list(zip(attrs["kn"].tolist(), attrs["ks"].tolist(), kr))
        self.rbar = attrs["broken_maxRollPl"].tolist() if rolling else [0.0] * len(interactions)
        self.common = flatjoint.broken_interface_attributes(micro)
        self.broken = []              # [geom, phys, k, is_open] of every broken interface
        self.n_bonds = len(interactions)
        self.shear_cracks = 0
        self.tensile_cracks = 0
        self.cracks = []              # (k, mode, step) in the order found
        self.elapsed = 0.0            # s spent in update(): the cost of the broken-interface rule

    def update(self):
        start = time.perf_counter()
        self._update()
        self.elapsed += time.perf_counter() - start

    def _update(self):
        still = []
        for entry in self.watch:
            i, phys, k = entry
            if not phys.cohesionBroken:
                if i.isReal:
                    still.append(entry)
                    continue
                mode = "tensile"      # YADE erased it
            else:
                mode = "shear"        # (possibly erased since, by a tension after the slip)
            self._keep_broken(self._interface(i, k), k, mode)
        self.watch = still
        for entry in self.broken:
            geom, phys, k, is_open = entry
            un = geom.penetrationDepth
            if un < self.unp0[k]:                 # the notional surfaces are apart: open
                if not is_open:
                    self._open(phys, k)
                    entry[3] = True
            elif is_open:                         # closed again since the last pass: seated where found
                phys.kn, phys.ks, phys.kr = self.stiff[k]
                self.seat[k] = un
                phys.unp = un
                entry[3] = False
            else:
                # a closed interface that relaxed is re-seated toward u_n0 (never past it); one YADE
                # shifted in tension between passes is put back on its seat
                self.seat[k] = min(self.seat[k], un)
                phys.unp = self.seat[k]

    def _interface(self, i, k):
        """The interaction that becomes bond k's broken interface: the bond itself if YADE kept it,
        a fresh contact if the particles touch again, else a new one between the same particles."""
        if i.isReal and i.phys.unpMax == BOND_MARK:
            return i
        a, b = self.pairs[k]
        if O.interactions.has(a, b):
            j = O.interactions[a, b]
            if j.isReal:
                return j
            O.interactions.erase(a, b)
        return utils.createInteraction(a, b)

    def _keep_broken(self, i, k, mode):
        phys, un = i.phys, i.geom.penetrationDepth
        # the force the pair carries now (0 on a re-created interaction), which the seat keeps
        carried = float(phys.normalForce.dot(i.geom.normal)) if phys.kn > 0 else 0.0
        for name, value in self.common.items():
            setattr(phys, name, value)
        phys.kn, phys.ks, phys.kr = self.stiff[k]
        phys.ktw = 0.0
        phys.maxRollPl = self.rbar[k]
        if mode == "tensile":
            phys.shearForce = Vector3(0, 0, 0)
            phys.moment_bending = Vector3(0, 0, 0)
            self.tensile_cracks += 1
        else:
            self.shear_cracks += 1
        self.cracks.append((k, mode, O.iter))
        is_open = un < self.unp0[k]
        if is_open:
            self._open(phys, k)
        else:
            self.seat[k] = min(max(un - max(carried, 0.0) / phys.kn, self.unp0[k]), un)
            phys.unp = self.seat[k]
        self.broken.append([i.geom, phys, k, is_open])

    def _open(self, phys, k):
        phys.kn = phys.ks = phys.kr = 0.0
        phys.unp = self.unp0[k]
        phys.shearForce = Vector3(0, 0, 0)
        phys.moment_bending = Vector3(0, 0, 0)

    def counts(self):
        """Intact bonds, shear and tensile cracks now."""
        self.update()
        return {"intact_bonds": len(self.watch), "shear_cracks": self.shear_cracks,
                "tensile_cracks": self.tensile_cracks}

    def crack_positions(self, first=None):
        """(x, y, mode) of every crack (or of the ``first`` ones found): the midpoint of its two
        particles now."""
        out = []
        for k, mode, _ in self.cracks[:first]:
            a, b = self.pairs[k]
            pa, pb = O.bodies[a].state.pos, O.bodies[b].state.pos
            out.append((0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1]), mode))
        return out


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
        b.state.inertia = Vector3(1, 1, 1) * (0.5 * inputs["INERTIA_SCALING"] * m * r * r)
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
    for k, i in enumerate(interactions):
        phys = i.phys
        for name in names:
            setattr(phys, name, float(attrs[name][k]))
        phys.ktw = 0.0
        phys.unpMax = BOND_MARK
        phys.unp = i.geom.penetrationDepth
        phys.shearForce = Vector3(0, 0, 0)
        phys.moment_bending = Vector3(0, 0, 0)
    for b in O.bodies:
        b.state.vel = b.state.angVel = Vector3(0, 0, 0)
    dt_max = flatjoint.intact_time_step(radii, masses, pairs, attrs["kn"], attrs["ks"], attrs["kr"],
                                        inputs["DT_SAFETY"], inputs["INERTIA_SCALING"])
    for e in O.engines:
        if isinstance(e, GlobalStiffnessTimeStepper):
            e.maxDt = dt_max
    O.dt = 1e-12
    O.step()                                  # let the time stepper see the bond stiffnesses
    if O.interactions.countReal() < len(pairs):
        raise RuntimeError("bonds were lost at installation: %d of %d remain" % (O.interactions.countReal(), len(pairs)))

    keeper = BondKeeper(interactions, attrs, pairs, micro, rolling=bool(inputs.get("BROKEN_ROLLING", 1)))
    __main__._fjm_bond_keeper = keeper        # PyRunner commands run in __main__'s namespace
    O.engines = O.engines[:-1] + [PyRunner(iterPeriod=inputs["KEEPER_STEPS"],
                                           command="_fjm_bond_keeper.update()", label="bond_keeper"),
                                  O.engines[-1]]
    x = positions[:, 0]
    y = positions[:, 1]
    return {
        "micro": micro,
        "keeper": keeper,
        "material": mat,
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
            "intact_time_step_s": dt_max,
            "porosity": float(specimen["info"]["porosity"]),
            "locked_in_stress_Pa": float(specimen["info"]["locked_in_stress_Pa"]),
            "specimen_key": specimen["info"]["key"],
            "specimen_from_cache": bool(specimen["info"].get("from_cache", False)),
        },
    }


class Platens:
    """Two rigid, frictionless platens at the specimen's ends (rule: ``analysis.model.flatjoint``, "Platens").

    A particle a platen touches is driven with it along the axis (y blocked, velocity the
    platen's) and left free sideways and in rotation: an infinitely stiff, frictionless platen.
    The walls only notice the first touch; their own contact (soft, about a bond's kn) acts for at
    most the steps until the next ``update()``.  A particle the specimen pulls away from its
    platen is released.  Platen forces are the walls' own plus the reactions of the particles they
    drive.
    """

    def __init__(self, spec: dict):
        micro = spec["micro"]
        mat = O.materials.append(FrictMat(young=1e3 * micro.E_star, poisson=1.0, frictionAngle=0.0, density=0.0))
        self.bottom = O.bodies.append(utils.wall(spec["ymin"], axis=1, sense=1, material=mat))
        self.top = O.bodies.append(utils.wall(spec["ymax"], axis=1, sense=-1, material=mat))
        self.sense = {self.bottom: 1.0, self.top: -1.0}     # inward normal of each platen (y)
        self.driven = {self.bottom: set(), self.top: set()}
        self.speed = 0.0
        spec["info"]["platen_contact"] = "kinematic (infinitely stiff)"

    def set_speed(self, speed: float):
        """Each platen moves inward at ``speed`` (m/s), and so does every particle it drives."""
        self.speed = speed
        for wall, sense in self.sense.items():
            O.bodies[wall].state.vel = Vector3(0, sense * speed, 0)
            for i in self.driven[wall]:
                st = O.bodies[i].state
                st.vel = Vector3(st.vel[0], sense * speed, 0)

    def update(self):
        """Drive the particles a platen touches now; release those the specimen pulls off it."""
        for wall, sense in self.sense.items():
            driven = self.driven[wall]
            touching = {}
            for i in O.bodies[wall].intrs():
                if i.isReal:
                    touching[i.id1 if i.id2 == wall else i.id2] = i.phys.normalForce.norm()
            for pid in list(driven):
                # the specimen's pull on the particle, along the inward normal (> 0: away from the platen)
                if sense * (O.forces.f(pid)[1] - sense * touching.get(pid, 0.0)) > 0:
                    driven.discard(pid)
                    O.bodies[pid].state.blockedDOFs = "zXY"
            for pid in touching:
                if pid not in driven:
                    driven.add(pid)
                    st = O.bodies[pid].state
                    st.blockedDOFs = "yzXY"
                    st.vel = Vector3(st.vel[0], sense * self.speed, 0)

    def cap(self, spec: dict, depth: float):
        """Drive, from the start, every particle whose far side lies within ``depth`` of a platen:
        a rough end capped by a rigid cap that fits it (still frictionless, and a particle the
        specimen pulls off its cap is released, as from a platen)."""
        top_of = spec["positions"][:, 1] + spec["radii"]
        bottom_of = spec["positions"][:, 1] - spec["radii"]
        for wall, near in ((self.top, top_of >= spec["ymax"] - depth), (self.bottom, bottom_of <= spec["ymin"] + depth)):
            for pid in spec["ids"][near]:
                self.driven[wall].add(int(pid))
                O.bodies[int(pid)].state.blockedDOFs = "yzXY"

    def force(self, wall: int) -> float:
        """Compressive force of a platen on the specimen (N): its walls' contacts plus the
        reactions that hold its driven particles on their prescribed motion."""
        sense = self.sense[wall]
        return -sense * (O.forces.f(wall)[1] + sum(O.forces.f(i)[1] for i in self.driven[wall]))
