"""Inputs and outputs of a lab-test scene.

Inputs come from ``readParamsFromTable`` (so yade-batch drives a scene with a parameter table);
run standalone, a scene takes the defaults, overridden by environment variables ``FJM_<NAME>``
(that is how the make targets pass E_STAR=..., WD=..., OUT=...).  Everything is validated before
any simulation: a bad value prints one line naming the parameter and its range, and the scene
exits with status 2 having written nothing.
"""
from __future__ import annotations

import os
import socket
import sys
import time

import yade
from yade import utils

from analysis.lab import failure_picture, lab_measurements, loading
from analysis.model import parameters
from analysis.campaign import records

REPO = records.REPO
# the code the scene runs: read when it starts, since commits (of records, say) can land while it runs
GIT_COMMIT_AT_START = records.git_commit()


def read_inputs(test_name: str) -> tuple[dict, str]:
    """Checked inputs and the path of the record to write."""
    defaults = parameters.defaults(test_name)
    try:
        utils.readParamsFromTable(noTableOk=True, unknownOk=False, OUT="", **defaults)
    except Exception as err:  # an unknown column in a yade-batch table
        _refuse(f"parameter table: {err}")
    from yade.params import table
    names = parameters.inputs_of(test_name)
    raw = {name: getattr(table, name) for name in names}
    out = table.OUT
    if not os.environ.get("YADE_BATCH"):   # standalone: make passes FJM_<NAME> variables
        for name in names:
            value = os.environ.get("FJM_" + name, "")
            if value != "":
                raw[name] = value
        out = os.environ.get("FJM_OUT", "") or out
    try:
        inputs = parameters.validate(raw, test_name)
    except parameters.ParameterError as err:
        _refuse(str(err))
    if not out:
        confined = "_s3-{:g}".format(inputs["SIGMA3"]) if "SIGMA3" in inputs else ""
        out = os.path.join(REPO, "results", test_name,
                           "{}{}_wd{:g}_seed{}.json".format(test_name, confined, inputs["WD"], inputs["SEED"]))
    return inputs, out


def refuse(message: str):
    """Stop the scene with an error on stderr and exit code 2, writing nothing."""
    _refuse(message)


def _refuse(message: str):
    print("error: " + message, file=sys.stderr, flush=True)
    os._exit(2)  # leave YADE at once, nothing written


def provenance(start_time: float) -> dict:
    return {
        "yade_version": yade.config.version,
        "git_commit": GIT_COMMIT_AT_START,
        "host": socket.gethostname(),
        "threads": yade.wrapper.Omega().numThreads,
        "wall_time_s": round(time.time() - start_time, 3),
    }


def engines_run() -> list[str]:
    """Names of the engines (and functors) the scene ran: the record says what was simulated."""
    names = []
    for e in yade.wrapper.Omega().engines:
        name = e.__class__.__name__
        if name == "InteractionLoop":
            name += "[" + ",".join(f.__class__.__name__ for f in
                                   list(e.geomDispatcher.functors) + list(e.physDispatcher.functors)
                                   + list(e.lawDispatcher.functors)) + "]"
        elif getattr(e, "label", ""):
            name += "(" + e.label + ")"
        names.append(name)
    omega = yade.wrapper.Omega()
    if omega.trackEnergy:
        names.append("trackEnergy")
    return names


# a running test prints a progress line to its log this often (wall time, seconds)
PROGRESS_SECONDS = 60.0
STOPPED = {"iter": None}     # run_sampled's stop: the iteration its stop rule fired at


def run_sampled(sample, iter_period: int, curve: list | None = None):
    """Run the scene, calling ``sample()`` every ``iter_period`` steps, until it returns True (its
    stop criterion).  With ``curve`` (the samples the scene appends to), it prints a progress line
    (lab_measurements.progress_line) every PROGRESS_SECONDS; that reads the curve and changes
    nothing in the run."""
    import __main__
    from yade.wrapper import PyRunner
    omega = yade.wrapper.Omega()
    started = time.time()
    shown = {"at": started}
    STOPPED["iter"] = None

    def guarded():
        if sample():
            # the step the stop rule fired at: the loop may run one more before the pause takes
            # (a record's "steps" then differed by one between two runs of the same job)
            STOPPED["iter"] = omega.iter
            omega.pause()
        elif curve is not None and time.time() - shown["at"] >= PROGRESS_SECONDS:
            shown["at"] = time.time()
            print(lab_measurements.progress_line(curve, omega.iter, shown["at"] - started), flush=True)
    __main__._fjm_sample = guarded              # PyRunner commands run in __main__'s namespace
    omega.engines = omega.engines + [PyRunner(iterPeriod=iter_period, command="_fjm_sample()",
                                              label="sampler")]
    omega.run()
    omega.wait()


def crack_columns(keeper, n_bonds: int, broken_before: int = 0) -> tuple[dict, bool]:
    """The crack columns of a curve sample (broken fraction since ``broken_before`` bonds were
    broken, cracks by mode), and whether any bond has broken since then (a crack of a confined
    test's isotropic stage must not let its stop rule fire at the first sample)."""
    counts = keeper.counts()
    broken = n_bonds - counts["intact_bonds"] - broken_before
    return ({"cracked_fraction": broken / n_bonds,
             "shear_cracks": counts["shear_cracks"], "tensile_cracks": counts["tensile_cracks"]}, broken > 0)


def past_failure(state: dict, stress: float, strain: float, any_broken: bool, inputs: dict) -> bool:
    """Track the peak in ``state`` ("peak", "peak_strain") and apply the lab tests' stop rule
    (analysis.lab.loading.failure_confirmed, or MAX_STRAIN)."""
    if stress > state["peak"]:
        state["peak"], state["peak_strain"] = stress, strain
    return loading.failure_confirmed(stress, strain, state["peak"], state["peak_strain"], any_broken,
                                     loading.stop_fraction(inputs)) or strain > inputs["MAX_STRAIN"]


def columns(curve: list[dict]) -> dict:
    import numpy as np
    return {k: np.array([row[k] for row in curve]) for k in curve[0]}


def outcome(test: str, inputs: dict, spec: dict, s: dict, ipeak: int, start_time: float, **specific) -> dict:
    """The record of a lab test: inputs, the test's own outputs, what every test reports, provenance."""
    omega = yade.wrapper.Omega()
    record = dict(inputs)
    record["test"] = test
    record["model_version"] = records.MODEL_VERSION
    fraction = loading.stop_fraction(inputs)
    record.update({
        "g0_m": spec["micro"].g0,
        "peak_confirm_strain": loading.PEAK_CONFIRM_STRAIN,
        "strain_at_peak": float(s["axial_strain"][ipeak]),
        "stopped_by": "post_peak_drop" if s["stress_Pa"][-1] < fraction * s["stress_Pa"][ipeak]
                      else records.NO_PEAK,
        "steps": int(omega.iter if STOPPED["iter"] is None else STOPPED["iter"]),
        "dt_s": float(omega.dt),
        "final_cracks": {"shear": int(s["shear_cracks"][-1]), "tensile": int(s["tensile_cracks"][-1])},
        "engines": engines_run(),
        "bond_keeper_time_s": round(spec["keeper"].elapsed, 3),
        # where the first cracks formed (0 bottom, 1 top): seating at a platen or the specimen's body
        "first_crack_heights": [round((y - spec["ymin"]) / (spec["ymax"] - spec["ymin"]), 3)
                                for _, y, _ in spec["keeper"].crack_positions(first=10)],
        **spec["info"],
    })
    record.update(specific)   # the test's own outputs (and overrides, e.g. why it stopped)
    record.update(provenance(start_time))
    return record


def finish(out: str, record: dict, curve: list[dict], spec: dict):
    """Write the picture (PICTURE=1) and VTK files (VTK=1) of the final state, then the record."""
    omega = yade.wrapper.Omega()
    if record.get("PICTURE"):
        ids = spec["ids"]
        xy = [[omega.bodies[int(i)].state.pos[0], omega.bodies[int(i)].state.pos[1]] for i in ids]
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        failure_picture.draw(failure_picture.picture_path(out), xy, spec["radii"],
                             spec["keeper"].crack_positions(),
                             title="{} w/d {:g} seed {}".format(record["test"], record["WD"], record["SEED"]))
        record["picture_png"] = os.path.basename(failure_picture.picture_path(out))
    if record.get("VTK"):
        from yade import export
        folder = os.path.splitext(out)[0] + "_vtk"
        os.makedirs(folder, exist_ok=True)
        vtk = export.VTKExporter(os.path.join(folder, "final"))
        vtk.exportSpheres(ids=[int(i) for i in spec["ids"]])
        vtk.exportInteractions(what={"normalForce": "i.phys.normalForce.norm()"})
        record["vtk_folder"] = os.path.basename(folder)
    records.write(out, record, curve)
    print("result: " + " ".join(f"{k}={record[k]:.4g}" for k in ("E_GPa", "nu", "UCS_MPa", "TS_MPa", "sigma1_peak_MPa", "BTS_MPa")
                                  if isinstance(record.get(k), (int, float))) + f" -> {out}", flush=True)
