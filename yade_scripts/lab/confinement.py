"""Confining stress in 2D: how the specimen's sides carry σ3.

Two boundaries, with the same interface (``update(height)``, ``width()``, ``mean_stress(height)``,
``stop()``):

* ``FlexibleSides`` (the default): σ3 as forces on the outermost particle of each strip of the
  sides, as the oil pressure of a lab triaxial cell acts through its membrane.  The confinement is
  exact by construction at every σ3, and a side may bulge, so a shear band can form freely.
* ``SideWalls`` (``RIGID_SIDES=1``): two rigid, frictionless walls servo-controlled to σ3, the
  usual boundary of 2D biaxial tests of bonded particles (Potyondy & Cundall 2004).

Why the flexible boundary is the default, measured on w/d 10 (seed 1, Table 4 base): at σ3 = 10 MPa
the walls gave σ1 = 135.1 MPa against 102.7 MPa with the flexible sides (+32 %): straight rigid
sides keep the specimen from failing along a band that bulges a side, and a lab specimen is not
held that way.  And the walls cannot hold a small σ3: at 0.1 MPa a crack next to a wall spikes
its force by ~0.6 MPa for a few steps, so the held mean was 0.135 MPa (+35 %); with the walls'
speed cap raised to 100 platen speeds (confined_compression.WALL_SPEED_FACTOR) the mean is held
(0.1006 MPa at the real density) but a window of 1 % of the peak strain still deviates by 21 %,
while a pressure is held exactly.  results/envelope/ repeats the comparison at w/d 45.

Servo: every ``update()`` each wall moves inward at

    v = v_c + α (σ3 - σ_wall) A / (K Δt N)

where v_c is the mean inward velocity of the particles it touches (so that a dilating specimen is
followed without a standing error: PFC2D's proportional rule, v_c = 0, held σ3 = 10 MPa only to
+10 % near the peak of a w/d 10 test), and σ_wall = F_x / (H T) is
the wall's stress (force over the current height H between the platens, unit thickness T),
A = H T, K the summed normal stiffness of the wall's contacts, N the steps between two updates and
α = SERVO_ALPHA < 1 the fraction of the error corrected per update; |v| is capped by ``v_max``.
The platens are kinematic, so the axial servo of the isotropic stage (analysis.lab.loading.IsotropicServo) cannot
use a contact stiffness: a platen that changes speed by Δv sends a stress wave of ρ c Δv through
the specimen (0.9 MPa for 0.04 m/s at ten times the real density), and a speed switched between
±v_max every update made the platen stress oscillate by ±4 % around σ3 for ever.  Its speed is
instead proportional to the error over a band: v = v_max · clip((σ3 - σ_axial) / (AXIAL_BAND σ3)),
an exponential approach with a time constant of a few hundred steps at the base.  Its gain grows
with the time step: the servo halves its speed limit if it overshoots at every update (the class says
when), which a longer step (rotational inertia scaled) needs.
"""
from __future__ import annotations

import yade
from yade import utils
from yade.minieigenHP import Vector3

from analysis.lab.loading import AXIAL_BAND
from analysis.model.flatjoint import THICKNESS

O = yade.wrapper.Omega()
SERVO_ALPHA = 0.5


class SideWalls:
    """Two frictionless walls at the specimen's sides (x), holding σ3 (Pa) by servo control."""

    def __init__(self, spec: dict, material, sigma3: float, steps_per_update: int, v_max: float):
        self.left = O.bodies.append(utils.wall(spec["xmin"], axis=0, sense=1, material=material))
        self.right = O.bodies.append(utils.wall(spec["xmax"], axis=0, sense=-1, material=material))
        self.sense = {self.left: 1.0, self.right: -1.0}
        self.sigma3 = float(sigma3)
        self.steps = int(steps_per_update)
        self.v_max = float(v_max)

    def width(self) -> float:
        return O.bodies[self.right].state.pos[0] - O.bodies[self.left].state.pos[0]

    def stress(self, wall: int, height: float) -> float:
        """Compressive stress of one wall on the specimen (Pa)."""
        return -self.sense[wall] * O.forces.f(wall)[0] / (height * THICKNESS)

    def mean_stress(self, height: float) -> float:
        return 0.5 * (self.stress(self.left, height) + self.stress(self.right, height))

    def update(self, height: float):
        """Set each wall's velocity from its stress error."""
        for wall, sense in self.sense.items():
            k, follow, n = 0.0, 0.0, 0
            for i in O.bodies[wall].intrs():
                if i.isReal:
                    k += i.phys.kn
                    follow += sense * O.bodies[i.id1 if i.id2 == wall else i.id2].state.vel[0]
                    n += 1
            error = self.sigma3 - self.stress(wall, height)      # > 0: push in
            if k > 0:
                # follow the particles it touches (their mean inward speed), plus the correction
                v = follow / n + SERVO_ALPHA * error * height * THICKNESS / (k * O.dt * self.steps)
            else:
                v = self.v_max if error > 0 else 0.0               # not touching: approach
            v = max(-self.v_max, min(self.v_max, v))
            O.bodies[wall].state.vel = Vector3(sense * v, 0, 0)

    def stop(self):
        for wall in self.sense:
            O.bodies[wall].state.vel = Vector3(0, 0, 0)


def isotropic_speed(sigma3: float, e_star: float, density: float, v_loading: float) -> float:
    """Largest platen and wall speed of the isotropic stage: the loading speed, or less where its
    stress wave ρ c v would exceed the axial servo's band AXIAL_BAND σ3 (c = sqrt(E*/ρ)); at
    σ3 = 0.1 MPa a servo at the loading speed never settled."""
    return min(v_loading, AXIAL_BAND * sigma3 / (density * (e_star / density) ** 0.5))


class FlexibleSides:
    """σ3 as a pressure on the specimen's sides: a force σ3 (H/n) T along x, inward, on the outermost
    particle of each of n horizontal strips per side (n = the height over the mean diameter,
    strips re-cut to the current height H at every ``update()``).  The confinement is exact by
    construction wherever a strip has a particle, whatever σ3, and a side may bulge, so a shear band
    can form as in a membrane-confined lab specimen.  Only particles within SEARCH_DIAMETERS
    diameters of a side are searched (the set is renewed every RENEW_UPDATES updates), so an update
    costs a few hundred position reads at w/d 45.  ``ramp`` (s): the pressure rises linearly from 0
    over that time, with the platens of the isotropic stage."""

    SEARCH_DIAMETERS = 4.0
    RENEW_UPDATES = 100

    def __init__(self, spec: dict, sigma3: float, ramp: float):
        self.ids = [int(i) for i in spec["ids"]]
        self.radius = {int(i): float(r) for i, r in zip(spec["ids"], spec["radii"])}
        self.diameter = 2.0 * float(spec["radii"].mean())
        self.sigma3 = float(sigma3)
        self.ramp = float(ramp)
        self.t0 = O.time
        self.v_max = 0.0                    # SideWalls' interface; nothing moves here
        self.loaded = set()
        self.updates = 0
        self.edges = (spec["xmin"], spec["xmax"])
        self.covered = 1.0
        self._renew()

    def _renew(self):
        x = {i: O.bodies[i].state.pos[0] for i in self.ids}
        lo = min(x[i] - self.radius[i] for i in self.ids)
        hi = max(x[i] + self.radius[i] for i in self.ids)
        band = self.SEARCH_DIAMETERS * self.diameter
        self.candidates = ([i for i in self.ids if x[i] - self.radius[i] < lo + band],
                           [i for i in self.ids if x[i] + self.radius[i] > hi - band])

    def pressure(self) -> float:
        return self.sigma3 * min(1.0, (O.time - self.t0) / self.ramp) if self.ramp > 0 else self.sigma3

    def update(self, height: float):
        self.updates += 1
        if self.updates % self.RENEW_UPDATES == 0:
            self._renew()
        y_bottom = min(O.bodies[i].state.pos[1] - self.radius[i] for i in self.candidates[0] + self.candidates[1])
        strips = max(1, int(round(height / self.diameter)))
        dy = height / strips
        force = self.pressure() * dy * THICKNESS
        edges, now, filled = [], set(), 0
        for side, sense in ((0, 1.0), (1, -1.0)):
            best = {}
            for i in self.candidates[side]:
                pos = O.bodies[i].state.pos
                k = min(strips - 1, max(0, int((pos[1] - y_bottom) / dy)))
                outer = -sense * pos[0] + self.radius[i]     # distance outward from the axis, signed
                if k not in best or outer > best[k][0]:
                    best[k] = (outer, i)
            for outer, i in best.values():
                O.forces.setPermF(i, Vector3(sense * force, 0, 0))
                now.add(i)
            filled += len(best)
            edges.append(sum(-sense * o for o, _ in best.values()) / max(len(best), 1))
        for i in self.loaded - now:
            O.forces.setPermF(i, Vector3(0, 0, 0))
        self.loaded = now
        self.covered = filled / (2.0 * strips)
        self.edges = (edges[0], edges[1])

    def width(self) -> float:
        """Mean distance between the outer edges of the loaded particles of the two sides."""
        left, right = self.edges
        return abs(right - left)

    def mean_stress(self, height: float) -> float:
        """The pressure applied, over the strips that have a particle."""
        return self.pressure() * self.covered

    def stop(self):
        for i in self.loaded:
            O.forces.setPermF(i, Vector3(0, 0, 0))


class FreeSides:
    """The sides for σ3 = 0: nothing on them (the UCS scene's free sides); the width is
    that of the box around all particles."""

    sigma3 = 0.0
    v_max = 0.0

    def width(self) -> float:
        lo, hi = utils.aabbExtrema()
        return hi[0] - lo[0]

    def mean_stress(self, height: float) -> float:
        return 0.0

    def update(self, height: float):
        pass

    def stop(self):
        pass
