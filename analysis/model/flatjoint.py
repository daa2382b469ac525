r"""Flat-joint-style bonds: the one place where the micro-parameters become YADE attributes.

Conventions (PFC2D, "deformability method" of the flat-jointed model)
----------------------------------------------------------------------
The 2D specimen is a monolayer of spheres moving in the x-y plane; every particle stands for a
disk of out-of-plane thickness ``T = 1 m`` (PFC2D's unit thickness).  A bond between particles
of radii R1, R2 is a flat interface of

* half-width          r̄ = λ min(R1, R2), λ = 1 (PFC's radius multiplier),
* cross-section       A = 2 r̄ T,
* second moment       I = T (2 r̄)^3 / 12,
* length              L = R1 + R2 (centre to centre at installation, gap ignored as in PFC).

The micro-parameters of the paper map onto the interface as

* normal stiffness    kn = E* A / L                         (YADE ``kn``, N/m)
* shear stiffness     ks = kn / k*                          (``ks``)
* bending stiffness   kr = (E*/L) I = kn (2 r̄)^2 / 12       (``kr``, N m/rad)
* tensile strength    Fn,max = t A                          (``normalAdhesion``)
* shear strength      Fs,max = c A + Fn tan φb  (Mohr-Coulomb τ = c + σ tan φb)
                                                           (``shearAdhesion``, ``tangensOfFrictionAngle``)
* after breakage      see "Broken flat joints" below

Broken flat joints (model version 2; seated re-closing since version 3)
------------------------------------------------------------------------
A flat joint that breaks, in tension or in shear, keeps its notional surfaces (Potyondy 2012; the
paper's Section 2.2: "the fully de-bonded interface is not removed").  Let u_n be YADE's normal
displacement (``penetrationDepth``, positive in overlap) and u_n0 its value at installation
(negative for a bond installed across a gap).  The broken interface has no strength and carries

* normal force        F_n = kn (u_n - u_s)   if u_n >= u_s    (closed: back at or past its seat)
                      F_n = 0                 if u_n <  u_s    (open: no tension)
  with the seat u_s = u_n0, the installed position, up to the keeper's lag (below)
* shear force         |F_s| <= μ F_n          (Coulomb sliding, incremental, ks as the bond)
* bending moment      |M| <= r̄ F_n, elastic with kr below that limit (the flat interface
                      resists relative rotation until the normal force reaches its edge);
                      M = 0 while open

with the bond's own kn, ks, kr (``BROKEN_ROLLING=0``: kr = 0 and M = 0 always, a broken parallel
bond; only to measure what the interlock does).  A gapped bond therefore pushes back as soon as its interface
returns to the installed position, not when the spheres touch.  In YADE 2023.02a this is a
CohFrictPhys with fragile = False, unpMax = -1 (never erased, whatever the opening),
normalAdhesion = shearAdhesion = 0, tangensOfFrictionAngle = μ, maxRollPl = r̄ and unp = u_n0.
YADE's law is plastic in tension (it moves unp with the opening), so the scene's bond keeper
(``yade_scripts/specimen/bonded_specimen.BondKeeper``) runs every ``BROKEN_BOND_UPDATE_STEPS`` steps and

* turns every bond broken since its last pass into a broken interface (a bond broken in tension
  is erased by YADE: it is re-created between the same two particles);
* sets kn = ks = kr = 0 (and zeroes F_s, M) on an interface found open (u_n < u_n0), and
  restores them when the interface is found closed again, seated where it was found:
  u_s = u_n at that pass, so that it pushes back from zero force;
* on a closed interface lowers the seat to u_n if it relaxed below it (never below u_n0) and
  resets unp = u_s, undoing YADE's plastic shift if it opened and closed between passes;
* seats a freshly broken bond so that it keeps the normal force its pair carried at that step
  (u_s = u_n - F_n / kn, within [u_n0, u_n]; zero force for a bond YADE erased and that is
  re-created).

The seat is what keeps the rule from creating energy.  Model version 2 pushed back from u_n0 at
once: an interface that closed just after a pass was switched on at the next one with the force
kn (u_n - u_n0) of the whole lag, work it had never done; at keeper periods of 20 and 30 steps
that blew every w/d-20 test up (UCS 4-10 times too high), and once at the default 10 steps (a
weak-bond regression set).  Version 3 only ever switches on a force from zero or lowers one.

Contacts between particles that were never bonded are linear frictional contacts with the flat
joint's deformability (kn of a mean-radius pair, ks = kn / k*), friction μ and no rolling
resistance, erased when the particles separate (``new_contact_material``): what PFC's
flat-jointed material gives them as far as we could establish (its contact-model documentation
we could read describes the flat joint only; the material-modeling package assigns the linear
model to other contacts), not checked against PFC itself.

Platens
-------
The platens are rigid and frictionless: a particle a platen touches moves with it along the axis
(its y motion prescribed, x and rotation free) for as long as the specimen presses it on the
platen, so the platen contact is infinitely stiff by construction, at no cost in time step.  (A
penalty contact 100 times a bond's kn would need a time step about 4 times shorter: measured at
w/d 20, 4.6e-7 s against 1.2e-7 s.)  The walls' own soft contact only acts during the few steps
between a particle's first touch and the next check.  The direct-tension grips drive their
particles the same way.

What YADE's CohFrictMat moment law (2023.02a) cannot match exactly
------------------------------------------------------------------
* PFC's flat joint splits the interface into N_r elements that break one by one; here the
  interface is one element (the paper's Table 2 shows N_r has no effect on E, ν, UCS, TS).
* Breakage is checked on the interface's mean normal and shear forces; the bending moment of an
  intact bond is elastic and does not add to the edge stress (YADE 2023.02a has no bending
  strength for intact bonds, only ``maxRollPl * |Fn|`` which would break them at once).
* The broken-interface rule is applied by a pass every ``BROKEN_BOND_UPDATE_STEPS`` steps, so it
  lags by at most that many steps: a freshly broken bond slides with tan φb and keeps its
  bending, an interface that opens carries no tension but a little spurious compression if it
  re-closes before the next pass, one that closes again is seated up to the closing motion of
  those steps past its installed position (a compliance that the seat loses again as the
  interface unloads; under quasi-static loading, far below the elastic overlap of a contact).
* PFC deletes a broken flat joint once its notional surfaces are farther apart than the contact
  detection distance; here it is kept at any opening (it carries nothing while open).
* New contacts get YADE's own stiffness, kn = 2 Y R1 R2 / (R1 + R2); ``new_contact_material``
  chooses Y so that this equals the flat-joint kn for two particles of the mean radius.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

THICKNESS = 1.0          # m, out-of-plane thickness of the 2D model (PFC2D unit thickness)
RADIUS_MULTIPLIER = 1.0  # λ: interface half-width over the smaller radius
BROKEN_BOND_UPDATE_STEPS = 10


@dataclass(frozen=True)
class MicroParameters:
    """The paper's constitutive micro-parameters, in SI units."""
    E_star: float       # Pa
    k_star: float       # -
    t: float            # Pa
    c: float            # Pa
    phi_b: float        # rad
    mu: float           # -
    g0: float           # m

    @classmethod
    def from_inputs(cls, p: dict) -> "MicroParameters":
        """From the checked inputs of ``analysis.model.parameters`` (GPa, MPa, degrees)."""
        return cls(E_star=p["E_STAR"] * 1e9, k_star=p["K_STAR"], t=p["T_BOND"] * 1e6,
                   c=p["C_BOND"] * 1e6, phi_b=math.radians(p["PHI_B"]), mu=p["MU"], g0=installation_gap(p))


def nominal_mean_radius(width, wd):
    """Mean radius the packing is built for: half the median diameter width / (w/d)."""
    return 0.5 * width / wd


def installation_gap(p: dict) -> float:
    """g0 (m): G0_RATIO times the nominal mean radius, so that the bond density does not change
    with resolution, or the fixed length G0 (the paper's 1e-4 m) when G0_RATIO is 0."""
    ratio = float(p.get("G0_RATIO", 0.0) or 0.0)
    if ratio > 0:
        return ratio * nominal_mean_radius(float(p["WIDTH"]), float(p["WD"]))
    return float(p["G0"])


def interface_half_width(r1, r2):
    return RADIUS_MULTIPLIER * np.minimum(r1, r2)


def bond_attributes(r1, r2, micro: MicroParameters) -> dict:
    """Per-bond YADE CohFrictPhys attributes for arrays of radii (equations in the module doc)."""
    r1 = np.asarray(r1, float)
    r2 = np.asarray(r2, float)
    rbar = interface_half_width(r1, r2)
    area = 2.0 * rbar * THICKNESS
    length = r1 + r2
    kn = micro.E_star * area / length
    return {
        "kn": kn,
        "ks": kn / micro.k_star,
        "kr": kn * (2.0 * rbar) ** 2 / 12.0,
        "normalAdhesion": micro.t * area,
        "shearAdhesion": micro.c * area,
        "tangensOfFrictionAngle": np.full_like(kn, math.tan(micro.phi_b)),
        "maxRollPl": np.full_like(kn, -1.0),   # intact: elastic bending
        "broken_maxRollPl": rbar,               # broken: M <= r̄ |Fn|
        "broken_friction": np.full_like(kn, micro.mu),
    }


def broken_interface_attributes(micro: MicroParameters) -> dict:
    """CohFrictPhys attributes a broken flat joint shares with every other (module doc); its
    stiffnesses, u_n0 and r̄ are its own bond's."""
    return {"fragile": False, "unpMax": -1.0, "normalAdhesion": 0.0, "shearAdhesion": 0.0,
            "tangensOfFrictionAngle": float(micro.mu), "cohesionBroken": True}


def new_contact_material(mean_radius: float, micro: MicroParameters) -> dict:
    """CohFrictMat values so that YADE's Ip2 gives unbonded new contacts the flat-joint stiffness.

    Ip2 gives kn = 2 Y R1 R2/(R1+R2) = Y R for equal radii R; the flat joint gives E* 2 R T / 2R
    = E* T.  Hence Y = E* T / R̄ with R̄ the mean radius; ``poisson`` is YADE's ks/kn = 1/k*.
    """
    return {"young": micro.E_star * THICKNESS / mean_radius,
            "poisson": 1.0 / micro.k_star,
            "frictionAngle": math.atan(micro.mu)}


def intact_time_step(radii, masses, pairs, kn, ks, kr, safety, inertia_scaling=1.0):
    """Largest stable time step of the intact bonded specimen, an upper bound for the whole test.

    Per particle, K = Σ kn over its bonds bounds the largest eigenvalue of its translational
    stiffness (each bond adds kn along its normal and ks <= kn across), and Kr = Σ (ks R² + kr)
    is its rotational stiffness (YADE's GlobalStiffnessTimeStepper leaves kr out); the step is
    safety · √2 · min(√(m / K), √(I / Kr)) with I = s m R²/2 (s: ``inertia_scaling``).  Bonds only weaken and broken
    interfaces keep the bonds' stiffnesses, so the scenes cap the time stepper here: a stepper
    that grew the step while interfaces were open cannot see them close again (a k* = 20
    specimen blew up that way; the tighter bound from the diagonal stiffness Σ (kn n_x² +
    ks n_y²) was not enough either).  At the base the rotational bound is the smaller one."""
    radii = np.asarray(radii, float)
    masses = np.asarray(masses, float)
    pairs = np.asarray(pairs, int)
    n = len(radii)
    a, b = pairs[:, 0], pairs[:, 1]

    def per_particle(w_a, w_b):
        return np.bincount(a, weights=w_a, minlength=n) + np.bincount(b, weights=w_b, minlength=n)
    k = per_particle(kn, kn)
    rot = per_particle(ks * radii[a] ** 2 + kr, ks * radii[b] ** 2 + kr)
    bonded = k > 0
    trans = np.sqrt(masses[bonded] / k[bonded])
    rotational = np.sqrt(0.5 * inertia_scaling * masses[bonded] * radii[bonded] ** 2 / rot[bonded])
    return float(safety * math.sqrt(2.0) * min(trans.min(), rotational.min()))


def disk_mass(radius, density):
    """Mass of a disk of thickness THICKNESS; its moment of inertia is mass * radius**2 / 2."""
    return density * math.pi * np.asarray(radius, float) ** 2 * THICKNESS


def stress_from_force(force, width):
    """Macro stress of a 2D specimen: force over the cross-section w T."""
    return force / (width * THICKNESS)
