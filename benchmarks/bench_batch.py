"""Candidate throughput: trains per second on one core, the batched (SIMD-lane) kernel
against the scalar kernel, measured side by side in one process.

    python benchmarks/bench_batch.py [--trains 24] [--rounds 3] [--duration 60]

For each train (the bundled reference train, 54 vehicles, and trains of 20 and 100
vehicles of the same kinds: E.402B at the head, a remote one at the tail, Sgmmns wagons),
``--trains`` candidates of one structure (payloads drawn per candidate) run the start
manoeuvre

* one by one on CasADi's generated scalar step: ``Simulator(laws=False).run(train=...)``
  (what the optimiser did before the lanes),
* one by one with each train's component laws in lanes: ``Simulator().run(train=...)``
  (the default single run), and
* together: ``Simulator.run_many(candidates)`` (trains in lanes),

alternately, ``--rounds`` times; figures are the best round of each.  Printed: trains per
second (whole call, packing and results included), the C loop's microseconds per train and
step, their ratios, and whether every candidate's coupler forces are bit-identical in all three.  One
core (OMP/BLAS threads 1); do not run it beside other work.
"""
from __future__ import annotations

import argparse
import copy
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np    # noqa: E402
import yaml           # noqa: E402

from symtrain import DEFAULT_TRAIN, Simulator, parse    # noqa: E402
from symtrain.codegen.batch import law_lanes, machine_lanes    # noqa: E402


def consist(n: int) -> dict:
    d = yaml.safe_load(DEFAULT_TRAIN.read_text())
    d["train"] = {"consist": [{"type": "E402B", "role": "lead"}, {"type": "E402B", "role": "multiple"},
                              {"type": "Sgmmns", "payload": "60 %", "count": n - 3},
                              {"type": "E402B", "role": "remote", "radio_delay": "1 s"}],
                  "coupler": "uic_screw", "brake_mode": "G"}
    return d


def candidates(train, k: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    return [train.with_payloads([0.0 if v.is_loco else rng.uniform(0.0, 1.0) * v.type.params["capacity"]
                                 for v in train.vehicles]) for _ in range(k)]


def measure(label: str, d: dict, k: int, rounds: int, duration: float) -> dict:
    d = copy.deepcopy(d)
    d["simulation"] = dict(d.get("simulation") or {}, duration=f"{duration} s")
    train, cat = parse(d)
    sims = {"scalar": Simulator(train, cat, laws=False), "laws": Simulator(train, cat)}
    t0 = time.perf_counter()
    batch = sims["laws"].batch
    build = time.perf_counter() - t0
    cands = candidates(train, k)
    best = {}
    same = True
    for _ in range(rounds):
        got = {}
        for key in ("scalar", "laws", "batched"):
            t0 = time.perf_counter()
            if key == "batched":
                got[key] = sims["laws"].run_many(cands, batch=True)
            else:
                got[key] = [sims[key].run(train=c) for c in cands]
            wall = time.perf_counter() - t0
            loop = sum(r.wall for r in got[key])
            if key not in best or wall < best[key][0]:
                best[key] = (wall, loop)
        same &= all(np.array_equal(a["F"], b["F"]) and np.array_equal(a.ext, b.ext)
                    for other in ("laws", "batched") for a, b in zip(got["scalar"], got[other]))
    steps = sum(r.steps for r in got["scalar"])
    return dict(label=label, vehicles=len(train.vehicles), k=k, steps=steps, same=same, build=build,
                best=best, width=batch.width if batch else 1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trains", type=int, default=24)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the start [s]")
    args = ap.parse_args()
    lanes, laws = machine_lanes(), law_lanes()
    cases = [("reference", yaml.safe_load(DEFAULT_TRAIN.read_text())), ("20 vehicles", consist(20)),
             ("100 vehicles", consist(100))]
    rows = [measure(label, d, args.trains, args.rounds, args.duration) for label, d in cases]
    print(f"symtrain: 'scalar' = CasADi's generated step, one train per run (Simulator(laws=False)); 'laws' = one "
          f"train per run, its component laws {laws.laws} instances at a time ({laws.name}, the default); "
          f"'batched' = {lanes.width} trains in {lanes.name} lanes (run_many).\n{args.trains} candidates per train, "
          f"start {args.duration:g} s, best of {args.rounds} alternating rounds, one core\n")
    print("trains per second (whole calls, packing and results included)")
    print(f"{'train':<14}{'vehicles':>9}{'scalar':>9}{'laws':>9}{'batched':>9}{'laws/scalar':>13}"
          f"{'batched/scalar':>16}{'batched/laws':>14}{'identical':>11}{'build [s]':>11}")
    for r in rows:
        n = {key: r["k"] / r["best"][key][0] for key in r["best"]}
        print(f"{r['label']:<14}{r['vehicles']:>9}{n['scalar']:>9.2f}{n['laws']:>9.2f}{n['batched']:>9.2f}"
              f"{n['laws'] / n['scalar']:>13.2f}{n['batched'] / n['scalar']:>16.2f}{n['batched'] / n['laws']:>14.2f}"
              f"{'yes' if r['same'] else 'NO':>11}{r['build']:>11.1f}")
    print("\nthe C loop's microseconds per train and step")
    print(f"{'train':<14}{'vehicles':>9}{'scalar':>9}{'laws':>9}{'batched':>9}{'scalar/laws':>13}"
          f"{'scalar/batched':>16}{'laws/batched':>14}")
    for r in rows:
        u = {key: r["best"][key][1] / r["steps"] * 1e6 for key in r["best"]}
        print(f"{r['label']:<14}{r['vehicles']:>9}{u['scalar']:>9.2f}{u['laws']:>9.2f}{u['batched']:>9.2f}"
              f"{u['scalar'] / u['laws']:>13.2f}{u['scalar'] / u['batched']:>16.2f}{u['laws'] / u['batched']:>14.2f}")


if __name__ == "__main__":
    main()
