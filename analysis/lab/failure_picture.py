"""A picture of a failed specimen: particles in grey, cracks coloured by mode (no YADE needed).

Written beside the record's curve as ``<record>_failure.png``, small (a few tens of kB), and
atomically (temporary file, then rename), so a half-drawn picture never appears in results/.
"""
from __future__ import annotations

import os

import numpy as np

MODE_COLOURS = {"tensile": "#d62728", "shear": "#1f77b4"}


def picture_path(record_path: str) -> str:
    root, _ = os.path.splitext(record_path)
    return root + "_failure.png"


def draw(path: str, positions, radii, cracks, title: str = ""):
    """positions (n, 2) and radii (n,) of the particles now; cracks: (x, y, mode) tuples."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection

    xy = np.asarray(positions, float)[:, :2]
    r = np.asarray(radii, float)
    width = np.ptp(xy[:, 0]) + 2 * r.max()
    height = np.ptp(xy[:, 1]) + 2 * r.max()
    fig, ax = plt.subplots(figsize=(2.4, 2.4 * height / width + 0.5), dpi=100)
    ax.add_collection(EllipseCollection(2 * r, 2 * r, np.zeros_like(r), offsets=xy, units="xy",
                                        offset_transform=ax.transData, facecolors="#c8c8c8",
                                        edgecolors="none"))
    for mode, colour in MODE_COLOURS.items():
        pts = np.array([(x, y) for x, y, m in cracks if m == mode]).reshape(-1, 2)
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color=colour, label=f"{mode} ({len(pts)})")
    ax.set_xlim(xy[:, 0].min() - r.max(), xy[:, 0].max() + r.max())
    ax.set_ylim(xy[:, 1].min() - r.max(), xy[:, 1].max() + r.max())
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=6)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), fontsize=5, ncol=2, frameon=False,
              markerscale=4)
    fig.tight_layout(pad=0.2)
    tmp = path + ".tmp.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
