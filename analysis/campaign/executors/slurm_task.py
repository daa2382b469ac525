"""One task of a SLURM job array: run the scene of entry <index> of a task file.

    python3 -m analysis.campaign.executors.slurm_task <tasks.json> <index>

The scene runs standalone (``yade -n -x``) with its inputs as FJM_<NAME> variables and FJM_OUT,
in the checkout; its output goes to ``<folder of tasks.json>/logs/<task name>.log``.  The exit
status is the scene's.
"""
import json
import os
import subprocess
import sys


def main(argv) -> int:
    task_file, index = argv[0], int(argv[1])
    with open(task_file) as f:
        task = json.load(f)[index]
    env = dict(os.environ, FJM_OUT=task["out"], **{f"FJM_{k}": str(v) for k, v in task["inputs"].items()})
    env.pop("YADE_BATCH", None)
    log = os.path.join(os.path.dirname(os.path.abspath(task_file)), "logs", task["name"] + ".log")
    with open(log, "a") as out:
        out.write(f"# task {index} of {task_file} on {os.uname().nodename}, array job "
                  f"{os.environ.get('SLURM_ARRAY_JOB_ID', '?')}\n")
        out.flush()
        return subprocess.call(["yade", "-n", "-x", task["script"]], env=env, stdout=out, stderr=subprocess.STDOUT)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
