"""Geometry of a 2D packing, independent of YADE: particle count, radii, bonded pairs, porosity."""
from __future__ import annotations

import hashlib
import json
import math

import numpy as np
from scipy.spatial import cKDTree

GENESIS_VERSION = 1  # bump when the genesis procedure changes: cached packings are rebuilt


def radius_range(width: float, wd: float, rmax_rmin: float):
    """r_min, r_max for radii uniform in [r_min, rmax_rmin r_min] with median diameter width/wd."""
    median_d = width / wd
    rmin = median_d / (1.0 + rmax_rmin)  # median radius of U(rmin, k rmin) is rmin (1 + k)/2
    return rmin, rmax_rmin * rmin


def particle_count(width, height, wd, rmax_rmin, porosity) -> int:
    """Number of disks whose area fills (1 - porosity) of the specimen."""
    a, b = radius_range(width, wd, rmax_rmin)
    mean_r2 = (a * a + a * b + b * b) / 3.0  # E[R^2] for R ~ U(a, b)
    return int(round((1.0 - porosity) * width * height / (math.pi * mean_r2)))


def porosity(radii, width, height) -> float:
    """2D porosity: void area over specimen area (overlaps, tiny after release, ignored)."""
    return 1.0 - float(np.sum(math.pi * np.asarray(radii) ** 2)) / (width * height)


def gap_pairs(positions, radii, g0):
    """Index pairs (i < j) whose surface gap |xi - xj| - Ri - Rj is at most g0 (overlaps included)."""
    xy = np.asarray(positions)[:, :2]
    radii = np.asarray(radii)
    tree = cKDTree(xy)
    pairs = tree.query_pairs(2.0 * radii.max() + g0, output_type="ndarray")
    if len(pairs) == 0:
        return pairs.reshape(0, 2), np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.linalg.norm(xy[i] - xy[j], axis=1) - radii[i] - radii[j]
    keep = gap <= g0
    order = np.lexsort((j[keep], i[keep]))
    return pairs[keep][order], gap[keep][order]


def coordination(pairs, n):
    """Number of pairs each particle belongs to."""
    return np.bincount(np.asarray(pairs).ravel(), minlength=n)


def specimen_key(inputs: dict) -> str:
    """Cache key of a packing: everything that defines it, and nothing else (not g0, not the law)."""
    defining = {k: inputs[k] for k in ("WD", "SEED", "POROSITY", "RMAX_RMIN", "WIDTH", "HEIGHT")}
    defining["genesis_version"] = GENESIS_VERSION
    text = json.dumps(defining, sort_keys=True)
    return "wd{:g}_seed{}_{}".format(inputs["WD"], inputs["SEED"], hashlib.sha1(text.encode()).hexdigest()[:10])


def interior_statistics(positions, radii, g0: float, inset: float) -> dict:
    """Statistics of a packing away from its boundary, so that a specimen packed between walls and
    one carved from a larger block compare on the same footing: the particles whose centres lie
    more than ``inset`` inside the packing's extent (its particles' outermost edges); their
    porosity over that window and their mean number of bonded neighbours (gap <= g0, counted over
    the whole packing).  Also the whole packing's particle count and bonds per particle."""
    xy = np.asarray(positions, float)[:, :2]
    r = np.asarray(radii, float)
    lo = (xy - r[:, None]).min(axis=0)
    hi = (xy + r[:, None]).max(axis=0)
    inside = np.all((xy > lo + inset) & (xy < hi - inset), axis=1)
    window = float(np.prod(hi - lo - 2 * inset))
    pairs, _ = gap_pairs(xy, r, g0)
    coord = coordination(pairs, len(r))
    return {"n_particles": int(len(r)), "extent_m": [float(v) for v in hi - lo],
            "bonds_per_particle": 2.0 * len(pairs) / len(r),
            "interior_particles": int(inside.sum()),
            "interior_porosity": 1.0 - float(np.sum(math.pi * r[inside] ** 2)) / window,
            "interior_bonds_per_particle": float(coord[inside].mean())}
