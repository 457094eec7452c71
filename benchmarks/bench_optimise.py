"""One composition optimisation of the reference train, this checkout against another
revision, measured side by side in one run.

    python benchmarks/bench_optimise.py [REV] [--objective J2] [--seeds 1]   # default REV: 748d4cd

The case of issue 12: ``symtrain optimise`` on the bundled reference train (54 vehicles),
J2, the standard start and emergency-brake manoeuvres, Z = 20 and the paper's stopping rule
(the CLI's defaults), seed 1 (or each of ``--seeds``), two workers.  REV is checked out with ``git worktree`` into a
temporary folder (removed at the end); each tree runs in a fresh process with its own
kernel cache, first once to build its kernels (not timed), then timed.  Printed: wall time,
iterations, distinct candidates evaluated (and how many were dropped after their first
manoeuvre, where the revision reports it), time per candidate, the fitness reached, and
the ratio of the wall times.  Only the CLI is used, so any revision with ``optimise
--json`` can be compared.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from worktree import ROOT, other_revision


def run(tree: Path, cache: Path, objective: str, seed: int = 1, workers: int = 2) -> dict:
    env = dict(os.environ, SYMTRAIN_CACHE=str(cache), PYTHONPATH=str(tree))
    cmd = [sys.executable, "-m", "symtrain.cli", "optimise", "--objective", objective,
           "--manoeuvres", "start", "emergency_brake", "--seed", str(seed), "--workers", str(workers), "--json"]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{tree}: {out.stderr.strip()[-2000:]}")
    rep = json.loads(out.stdout)
    rep["wall_process"] = wall
    return rep


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rev", nargs="?", default="748d4cd")
    ap.add_argument("--objective", default="J2", choices=("J1", "J2"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    with other_revision(args.rev, "symtrain-bench-opt-") as (tmp, other):
        trees = {"this checkout": (ROOT, tmp / "cache-this"), args.rev: (other, tmp / "cache-other")}
        for tree, cache in trees.values():          # build the kernels; not timed
            run(tree, cache, args.objective)
        # the trees alternate seed by seed, so a slow spell of the machine hits both
        reps = {seed: {name: run(tree, cache, args.objective, seed, args.workers)
                       for name, (tree, cache) in trees.items()}
                for seed in args.seeds}
    print(f"reference train, {args.objective}, start + emergency brake, Z = 20, {args.workers} workers (warm cache)\n")
    print(f"   {'seed':<6}{'tree':<16}{'wall [s]':>10}{'iterations':>12}{'candidates':>12}{'dropped':>9}"
          f"{'s/candidate':>13}{'fitness':>14}")
    for seed, rs in reps.items():
        for name, r in rs.items():
            wall = r.get("wall_s", r["wall_process"])
            print(f"   {seed:<6}{name:<16}{wall:>10.1f}{r['iterations']:>12}{r['evaluations']:>12}"
                  f"{str(r.get('abandoned', '-')):>9}{wall / r['evaluations']:>13.4f}{r['best']:>14.6g}")
        a, b = (rs[k].get("wall_s", rs[k]["wall_process"]) for k in rs)
        print(f"   {'':<6}wall time, this checkout / {args.rev}: {a / b:.3f}")


if __name__ == "__main__":
    main()
