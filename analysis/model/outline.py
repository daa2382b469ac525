"""Specimen outlines (2D): rectangle, disc, closed polygon; which particles a carved specimen keeps.

A carved specimen keeps every particle of a larger packed block whose centre lies inside the
outline (PFC's material-modeling package carves its specimens the same way).  Its resolution is
the outline's width (rectangle, polygon: the extent along x) or diameter over the particles'
median diameter, so a carved specimen has the particle size a lab-test specimen of the same
resolution has.

Checks (``OutlineError`` names the parameter and what is allowed): positive sizes, a polygon of
at least three distinct vertices that does not cross itself, and an outline that holds at least
MIN_PARTICLES_ACROSS particles across its narrowest extent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_PARTICLES_ACROSS = 4


class OutlineError(ValueError):
    """An outline that cannot be a specimen."""


def _positive(name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise OutlineError(f"{name}={value!r} is not a number; it must be > 0 (m)") from None
    if not (math.isfinite(value) and value > 0):
        raise OutlineError(f"{name}={value:g} is out of range: it must be > 0 (m)")
    return value


@dataclass(frozen=True)
class Rectangle:
    width: float
    height: float

    def __post_init__(self):
        _positive("WIDTH", self.width)
        _positive("HEIGHT", self.height)

    def bounds(self):
        return 0.0, 0.0, float(self.width), float(self.height)

    def contains(self, xy):
        xy = np.asarray(xy, float)
        return (xy[:, 0] >= 0) & (xy[:, 0] <= self.width) & (xy[:, 1] >= 0) & (xy[:, 1] <= self.height)

    def area(self):
        return float(self.width * self.height)

    def across(self):
        """Narrowest extent: what must hold a few particles."""
        return float(min(self.width, self.height))

    def resolution_length(self):
        return float(self.width)


@dataclass(frozen=True)
class Disc:
    diameter: float

    def __post_init__(self):
        _positive("DIAMETER", self.diameter)

    def bounds(self):
        return 0.0, 0.0, float(self.diameter), float(self.diameter)

    def centre(self):
        r = 0.5 * self.diameter
        return r, r

    def contains(self, xy):
        xy = np.asarray(xy, float)
        cx, cy = self.centre()
        return (xy[:, 0] - cx) ** 2 + (xy[:, 1] - cy) ** 2 <= (0.5 * self.diameter) ** 2

    def area(self):
        return float(math.pi * self.diameter ** 2 / 4)

    def across(self):
        return float(self.diameter)

    def resolution_length(self):
        return float(self.diameter)


def _segments_cross(p1, p2, p3, p4) -> bool:
    """Proper crossing of segments p1p2 and p3p4 (touching at an end does not count)."""
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    d1, d2 = orient(p3, p4, p1), orient(p3, p4, p2)
    d3, d4 = orient(p1, p2, p3), orient(p1, p2, p4)
    return (d1 * d2 < 0) and (d3 * d4 < 0)


@dataclass(frozen=True)
class Polygon:
    vertices: tuple        # ((x, y), ...) closed implicitly, either orientation

    def __post_init__(self):
        try:
            v = np.asarray(self.vertices, float).reshape(-1, 2)
        except (TypeError, ValueError):
            raise OutlineError(f"VERTICES={self.vertices!r}: expected a list of (x, y) pairs in m") from None
        if not np.all(np.isfinite(v)):
            raise OutlineError("VERTICES: every coordinate must be a finite number (m)")
        if len(np.unique(v, axis=0)) < 3:
            raise OutlineError(f"VERTICES: a polygon needs at least 3 distinct vertices (got {len(np.unique(v, axis=0))})")
        n = len(v)
        for i in range(n):
            for j in range(i + 1, n):
                if abs(i - j) in (1, n - 1):
                    continue          # neighbouring edges share a vertex
                if _segments_cross(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]):
                    raise OutlineError(f"VERTICES: the polygon crosses itself (edge {i}-{(i + 1) % n} crosses edge "
                                       f"{j}-{(j + 1) % n}); give the vertices in order around the outline")
        if self.area() <= 0:
            raise OutlineError("VERTICES: the polygon has no area")

    def _v(self):
        return np.asarray(self.vertices, float).reshape(-1, 2)

    def bounds(self):
        v = self._v()
        return float(v[:, 0].min()), float(v[:, 1].min()), float(v[:, 0].max()), float(v[:, 1].max())

    def contains(self, xy):
        """Even-odd rule (ray casting along +x)."""
        xy = np.asarray(xy, float)
        v = self._v()
        x, y = xy[:, 0], xy[:, 1]
        inside = np.zeros(len(xy), bool)
        for (x1, y1), (x2, y2) in zip(v, np.roll(v, -1, axis=0)):
            crosses = (y1 > y) != (y2 > y)
            with np.errstate(divide="ignore", invalid="ignore"):
                xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            inside ^= crosses & (x < xc)
        return inside

    def area(self):
        v = self._v()
        x, y = v[:, 0], v[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    def across(self):
        """The narrowest extent, as the smaller of the convex hull's width (its least distance
        between two parallel supporting lines) and 4 area / perimeter (a disc's diameter, twice a
        thin arm's width: the bound for outlines that are not convex)."""
        from scipy.spatial import ConvexHull
        v = self._v()
        hull = v[ConvexHull(v).vertices]
        width = math.inf
        for a, b in zip(hull, np.roll(hull, -1, axis=0)):
            edge = b - a
            normal = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
            width = min(width, float(np.max(np.abs((hull - a) @ normal))))
        perimeter = float(np.sum(np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)))
        return min(width, 4.0 * self.area() / perimeter)

    def resolution_length(self):
        x0, _, x1, _ = self.bounds()
        return x1 - x0


def check_size(outline, median_diameter: float, label: str = "outline"):
    """Refuse an outline too small for a specimen of these particles."""
    across = outline.across()
    if across < MIN_PARTICLES_ACROSS * median_diameter:
        raise OutlineError(f"{label} is {across * 1e3:.3g} mm across, fewer than {MIN_PARTICLES_ACROSS} particles of "
                           f"{median_diameter * 1e3:.3g} mm: make it larger or the particles smaller (a higher WD)")


def block_for(outline, margin: float):
    """(x0, y0, width, height) of the packed block to carve from: the outline's bounding box plus
    ``margin`` on every side (so that the block's own walls do not order the packing inside)."""
    x0, y0, x1, y1 = outline.bounds()
    return x0 - margin, y0 - margin, (x1 - x0) + 2 * margin, (y1 - y0) + 2 * margin


def carve(outline, positions, radii):
    """Indices of the particles kept (centre inside the outline) and the carved porosity: one
    minus the kept particles' area over the outline's."""
    keep = np.nonzero(outline.contains(positions))[0]
    solid = float(np.sum(math.pi * np.asarray(radii, float)[keep] ** 2))
    return keep, 1.0 - solid / outline.area()
