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
* after breakage      Fs,max = μ Fn, and the flat interface keeps resisting relative rotation
                      up to M,max = r̄ Fn (the normal force shifted to the interface's edge)
                                                           (``tangensOfFrictionAngle`` := μ,
                                                            ``maxRollPl`` := r̄)

Macro stress is force over the specimen's cross-section: σ = F / (w T), so that E/E*, ν, TS/t and
UCS/c are the dimensionless ratios of the paper.  Every particle's mass is that of its disk,
m = ρ π R² T (with ρ the real grain density times the density-scaling factor), and its moment of
inertia is m R²/2.

What YADE's CohFrictMat moment law (2023.02a) cannot match exactly
------------------------------------------------------------------
* PFC's flat joint splits the interface into N_r elements that break one by one; here the
  interface is one element (the paper's Table 2 shows N_r has no effect on E, ν, UCS, TS).
* Breakage is checked on the interface's mean normal and shear forces; the bending moment of an
  intact bond is elastic and does not add to the edge stress (YADE 2023.02a has no bending
  strength for intact bonds, only ``maxRollPl * |Fn|`` which would break them at once).
* A bond broken in tension is erased by YADE; if the two particles touch again they form a new,
  unbonded frictional contact (see ``new_contact_material``) that does not resist rotation.
  A bond broken in shear stays: it slides with μ and resists rotation up to r̄ Fn.
* YADE switches a broken bond's friction from tan φb to μ only when told: the scene's bond
  keeper does so every few steps (``BROKEN_BOND_UPDATE_STEPS``), so a freshly broken bond slides
  with tan φb for at most that many steps.
* New contacts get YADE's own stiffness, kn = 2 Y R1 R2 / (R1 + R2); ``new_contact_material``
  chooses Y so that this equals the flat-joint kn for two particles of the mean radius.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

THICKNESS = 1.0          # m, out-of-plane thickness of the 2D model (PFC2D unit thickness)
RADIUS_MULTIPLIER = 1.0  # λ: interface half-width over the smaller radius
BROKEN_BOND_UPDATE_STEPS = 20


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
        """From the checked inputs of ``analysis.parameters`` (GPa, MPa, degrees)."""
        return cls(E_star=p["E_STAR"] * 1e9, k_star=p["K_STAR"], t=p["T_BOND"] * 1e6,
                   c=p["C_BOND"] * 1e6, phi_b=math.radians(p["PHI_B"]), mu=p["MU"], g0=p["G0"])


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


def new_contact_material(mean_radius: float, micro: MicroParameters) -> dict:
    """CohFrictMat values so that YADE's Ip2 gives unbonded new contacts the flat-joint stiffness.

    Ip2 gives kn = 2 Y R1 R2/(R1+R2) = Y R for equal radii R; the flat joint gives E* 2 R T / 2R
    = E* T.  Hence Y = E* T / R̄ with R̄ the mean radius; ``poisson`` is YADE's ks/kn = 1/k*.
    """
    return {"young": micro.E_star * THICKNESS / mean_radius,
            "poisson": 1.0 / micro.k_star,
            "frictionAngle": math.atan(micro.mu)}


def disk_mass(radius, density):
    """Mass of a disk of thickness THICKNESS; its moment of inertia is mass * radius**2 / 2."""
    return density * math.pi * np.asarray(radius, float) ** 2 * THICKNESS


def stress_from_force(force, width):
    """Macro stress of a 2D specimen: force over the cross-section w T."""
    return force / (width * THICKNESS)
