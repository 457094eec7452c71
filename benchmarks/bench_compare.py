"""Speed of this checkout against another revision, measured side by side in one run.

    python benchmarks/bench_compare.py [REV]      # default REV: HEAD~1

REV is checked out with ``git worktree`` into a temporary folder (removed at the end).
The two trees are measured alternately, each in fresh processes with its own kernel
cache, so machine noise hits both alike; figures are the best of the repetitions:

* time per step and real-time factor of the 60 s start of the bundled reference train
  (54 vehicles) and of a 76-vehicle train of the same rule, one core;
* set-up time in a fresh process: cold (build + compile) and warm (cache hit).

Only the package's top-level API is used (``symtrain.parse``, ``symtrain.Simulator``), so
any revision since the first release can be compared.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from worktree import ROOT, other_revision

_RUN = r"""
import copy, json, sys, time, yaml
from symtrain import DEFAULT_TRAIN, Simulator, parse
d = yaml.safe_load(DEFAULT_TRAIN.read_text())
if {payload!r}:
    d["train"]["generate"].update(payload_max={payload!r}, seed=2025)
t0 = time.perf_counter()
train, cat = parse(copy.deepcopy(d))
sim = Simulator(train, cat)
setup = time.perf_counter() - t0
best = min((sim.run() for _ in range({reps})), key=lambda r: r.wall)
print(json.dumps(dict(vehicles=len(train.vehicles), setup=setup, wall=best.wall, steps=best.steps,
                      rtf=best.real_time_factor, built=bool(sim.kernel.compiled_now),
                      max_tension=float(best.max_tension.max()))))
"""


def measure(tree: Path, cache: Path, payload: str, reps: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), SYMTRAIN_CACHE=str(cache), OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _RUN.format(payload=payload, reps=reps)], env=env,
                         capture_output=True, text=True, check=True, cwd=tempfile.gettempdir())
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rev", nargs="?", default="HEAD~1")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds per tree")
    args = ap.parse_args()
    with other_revision(args.rev, "symtrain-compare-") as (tmp, other):
        trees = {"this": ROOT, args.rev: other}
        best = {}
        for case, payload in (("reference (54)", ""), ("rule, payload <= 60 %", "60 %")):
            for label, tree in trees.items():
                cache = tmp / f"cache-{label.replace('~', '_').replace('/', '_')}-{len(payload)}"
                cold = measure(tree, cache, payload, 1)          # builds the kernel
                best[(case, label, "cold")] = cold
            for _ in range(args.rounds):
                for label, tree in trees.items():
                    cache = tmp / f"cache-{label.replace('~', '_').replace('/', '_')}-{len(payload)}"
                    r = measure(tree, cache, payload, 3)
                    k = (case, label, "warm")
                    if k not in best or r["wall"] < best[k]["wall"]:
                        best[k] = {**r, "setup": min(r["setup"], best.get(k, r)["setup"])}
        print(f"symtrain: this checkout vs {args.rev}, best of {args.rounds} alternating rounds x 3 runs\n")
        print(f"{'case':<24}{'tree':<10}{'vehicles':>9}{'us/step':>9}{'RTF':>7}{'cold setup':>12}{'warm setup':>12}"
              f"{'max LTF [kN]':>14}")
        for case in ("reference (54)", "rule, payload <= 60 %"):
            for label in trees:
                w, c = best[(case, label, "warm")], best[(case, label, "cold")]
                print(f"{case:<24}{label:<10}{w['vehicles']:>9}{w['wall'] / w['steps'] * 1e6:>9.2f}{w['rtf']:>7.0f}"
                      f"{c['setup']:>11.2f}s{w['setup']:>11.2f}s{w['max_tension'] / 1e3:>14.6f}")
            a, b = best[(case, "this", "warm")], best[(case, args.rev, "warm")]
            print(f"{'':<24}ratio this / {args.rev}: time per step {a['wall'] / a['steps'] / (b['wall'] / b['steps']):.3f},"
                  f" warm setup {a['setup'] / b['setup']:.2f}, cold setup "
                  f"{best[(case, 'this', 'cold')]['setup'] / best[(case, args.rev, 'cold')]['setup']:.2f}\n")


if __name__ == "__main__":
    main()
