"""Campaign tables from small specs: each function returns the jobs of one campaign.

``/usr/bin/python3 -m analysis.campaign_tables <name>`` writes campaigns/<name>.table (committed);
the table, not this module, is what yade-batch and the runner read.
"""
from __future__ import annotations

import os
import sys

from analysis import campaign_runner as cr

UCS, DTT = cr.SCENES


def _both(name: str, campaign: str, **inputs) -> list[dict]:
    """A UCS test and a DTT with the same inputs."""
    jobs = []
    for scene, tag in ((UCS, "ucs"), (DTT, "dtt")):
        job = f"{tag}_{name}"
        jobs.append({"description": job, "!SCRIPT": scene,
                     "OUT": f"results/{campaign}/records/{job}.json", **inputs})
    return jobs


# Settings of the accuracy/time study at the base parameters and w/d 45.  "reference" is the
# slowest, most careful one (real density, platens at half the paper's speed).
COST_ACCURACY_SETTINGS = {
    "reference": dict(DENSITY_SCALING=1, V_PLATEN=0.01),
    "default": dict(),
    "ds1": dict(DENSITY_SCALING=1),
    "ds100": dict(DENSITY_SCALING=100),
    "ds1000": dict(DENSITY_SCALING=1000),
    "v0.01": dict(V_PLATEN=0.01),
    "v0.04": dict(V_PLATEN=0.04),
    "v0.1": dict(V_PLATEN=0.1),
    "dt0.2": dict(DT_SAFETY=0.2),
    "dt0.3": dict(DT_SAFETY=0.3),
    "damp0.2": dict(DAMPING=0.2),
    "damp0.3": dict(DAMPING=0.3),
    "damp0.7": dict(DAMPING=0.7, DT_SAFETY=0.25),
    "stop0.9": dict(STOP_FRACTION=0.9),
    "stop0.95": dict(STOP_FRACTION=0.95),
    "ke0.001": dict(KE_TARGET=0.001, V_PLATEN=0.2),
    "ke0.0003": dict(KE_TARGET=0.0003, V_PLATEN=0.2),
    "wd30": dict(WD=30),
    "ds100_v0.01": dict(DENSITY_SCALING=100, V_PLATEN=0.01),
    "ds1000_v0.005": dict(DENSITY_SCALING=1000, V_PLATEN=0.005),
}


def cost_accuracy() -> list[dict]:
    jobs = []
    for name, settings in COST_ACCURACY_SETTINGS.items():
        jobs += _both(name, "cost_accuracy", **settings)
    return jobs


CAMPAIGNS = {"cost_accuracy": (cost_accuracy, "Accuracy against time at the base parameters, w/d 45 (issue: cost-accuracy)")}


def main(argv) -> int:
    for name in argv or CAMPAIGNS:
        make, comment = CAMPAIGNS[name]
        path = os.path.join(cr.REPO, "campaigns", name + ".table")
        cr.write_table(path, make(), comment=comment)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
