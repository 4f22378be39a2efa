"""Runs the cells of a deer sweep as Ray tasks: what `deer sweep --executor ray` calls.

Reads the job file deer writes (the deer binary, the working folder, and each cell's
arguments, log file and thread budget), submits each cell as a task with
`num_cpus` = its thread budget, and prints one JSON line per finished cell,
{"name": ..., "rc": ...}, which deer reads. Every node runs the deer binary at the same
path, in the same working folder: a cluster needs both (and the configs) on every node,
and the sweep's folder on a file system they share.
"""

import argparse
import json
import subprocess
import sys

import ray


@ray.remote
def run_cell(exe, args, log, cwd):
    """Runs one cell's deer command on whichever node Ray picked; its exit code."""
    with open(log, "w") as out:
        done = subprocess.run(
            [exe] + args, cwd=cwd, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT
        )
    return done.returncode


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--jobs", required=True, help="the job file deer wrote (JSON)")
    parser.add_argument("--address", help="the Ray head's HOST:PORT (default: a new local Ray)")
    args = parser.parse_args()
    with open(args.jobs) as f:
        spec = json.load(f)
    if args.address:
        ray.init(address=args.address, log_to_driver=False)
    else:
        ray.init(num_cpus=spec["num_cpus"], include_dashboard=False, log_to_driver=False)
    pending = {
        run_cell.options(num_cpus=job["threads"]).remote(
            spec["exe"], job["args"], job["log"], spec["cwd"]
        ): job["name"]
        for job in spec["jobs"]
    }
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            name = pending.pop(ref)
            try:
                rc = ray.get(ref)
                error = None
            except Exception as e:  # a task that Ray could not run: say so, go on
                rc, error = -1, f"{type(e).__name__}: {e}"
            print(json.dumps({"name": name, "rc": rc, "error": error}), flush=True)
    ray.shutdown()


if __name__ == "__main__":
    sys.exit(main())
