#!/usr/bin/env python3
"""Runs a wayglass batch plan on Ray: one Ray task per shard, then reduce.

    python3 scripts/batch_ray.py PLAN [--workers N] [--address auto]
                                      [--shards N] [--store URL]
                                      [--wayglass PATH]

Each Ray task (num_cpus=--cpus-per-shard, 1) calls `wayglass batch run
PLAN --shard I/N`, its thread pools (rayon's, llvmpipe's) held to as many
threads as it has CPUs, so that N tasks on N cores do not each take them
all.
Exit status 1 from it (what may pass on retry: the store, the disk) raises
an exception Ray retries (retry_exceptions, --retries times); exit 2 (bad
input) raises one it does not, and the driver exits 2. When every shard
has passed it runs `wayglass batch reduce PLAN` and prints its tables.

Without --address, Ray starts locally with --workers CPUs (its local mode
for CI and a laptop); with --address auto it joins the cluster it runs in
(KubeRay's RayJob, `ray start` on Slurm nodes). The binary must be on
every node (the same image or module).
"""

import argparse
import json
import os
import subprocess
import sys

import ray


class Retryable(Exception):
    """A shard that exited 1: it may pass on retry."""


class BadInput(Exception):
    """A shard that exited 2 (or otherwise): retrying will not help."""


def shard_command(binary, plan, index, count, store):
    cmd = [binary, "batch", "run", plan, "--shard", f"{index}/{count}"]
    if store:
        cmd += ["--store", store]
    return cmd


@ray.remote(num_cpus=1)
def run_shard(binary, plan, index, count, store, cpus):
    env = dict(os.environ)
    for var in ("RAYON_NUM_THREADS", "LP_NUM_THREADS"):
        env.setdefault(var, str(cpus))
    p = subprocess.run(
        shard_command(binary, plan, index, count, store),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    tail = p.stderr[-4000:]
    if p.returncode == 0:
        return index, tail
    if p.returncode == 1:
        raise Retryable(f"shard {index}/{count} exited 1:\n{tail}")
    raise BadInput(f"shard {index}/{count} exited {p.returncode}:\n{tail}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="CPUs for a local Ray (default: this machine's)")
    ap.add_argument("--address", default=None,
                    help="join this Ray cluster (auto: the one this runs in)")
    ap.add_argument("--shards", type=int, default=None,
                    help="shards (default: one per task, at most 10000)")
    ap.add_argument("--cpus-per-shard", type=int, default=1,
                    help="CPUs each shard's Ray task takes, and its threads (default 1)")
    ap.add_argument("--retries", type=int, default=3,
                    help="tries after the first for a shard that exits 1")
    ap.add_argument("--store", default=None, help="the store, in place of the plan's")
    ap.add_argument("--wayglass", default="wayglass", help="the wayglass binary")
    a = ap.parse_args()

    plan = os.path.abspath(a.plan)
    with open(plan) as f:
        tasks = len(json.load(f)["tasks"])
    shards = a.shards or max(1, min(tasks, 10000))
    if a.address:
        ray.init(address=a.address)
    else:
        ray.init(num_cpus=a.workers, include_dashboard=False)
    remote = run_shard.options(
        num_cpus=a.cpus_per_shard, max_retries=a.retries, retry_exceptions=[Retryable]
    )
    pending = [
        remote.remote(a.wayglass, plan, i, shards, a.store, a.cpus_per_shard)
        for i in range(shards)
    ]
    failed = []
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        try:
            index, _ = ray.get(ready[0])
            print(f"batch_ray: shard {index}/{shards} passed", file=sys.stderr, flush=True)
        except Exception as e:  # a shard's exception, as Ray raised it
            cause = getattr(e, "cause", e)
            failed.append(cause)
            print(f"batch_ray: {cause}", file=sys.stderr, flush=True)
    ray.shutdown()
    if failed:
        bad = any(isinstance(c, BadInput) for c in failed)
        print(f"batch_ray: {len(failed)} of {shards} shards failed", file=sys.stderr)
        sys.exit(2 if bad else 1)
    cmd = [a.wayglass, "batch", "reduce", plan] + (["--store", a.store] if a.store else [])
    sys.exit(subprocess.run(cmd).returncode)


if __name__ == "__main__":
    main()
