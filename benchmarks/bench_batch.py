"""Candidate throughput: trains per second on one core, the batched (SIMD-lane) kernel
against the scalar kernel, measured side by side in one process.

    python benchmarks/bench_batch.py [--trains 24] [--rounds 3] [--duration 60]

For each train (the bundled reference train, 54 vehicles, and trains of 20 and 100
vehicles of the same kinds: E.402B at the head, a remote one at the tail, Sgmmns wagons),
``--trains`` candidates of one structure (payloads drawn per candidate) run the start
manoeuvre

* one by one: ``Simulator.run(train=candidate)`` (the scalar kernel, what the optimiser
  did before), and
* together: ``Simulator.run_many(candidates)`` (the lanes),

alternately, ``--rounds`` times; figures are the best round of each.  Printed: trains per
second (whole call, packing and results included), the C loop's microseconds per train and
step, their ratios, and whether every candidate's coupler forces are bit-identical.  One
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
from symtrain.codegen.batch import machine_lanes         # noqa: E402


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
    sim = Simulator(train, cat)
    t0 = time.perf_counter()
    batch = sim.batch
    build = time.perf_counter() - t0
    cands = candidates(train, k)
    best = {"one": None, "many": None}
    same = True
    for _ in range(rounds):
        t0 = time.perf_counter()
        one = [sim.run(train=c) for c in cands]
        w1 = time.perf_counter() - t0
        t0 = time.perf_counter()
        many = sim.run_many(cands, batch=True)
        w2 = time.perf_counter() - t0
        same &= all(np.array_equal(a["F"], b["F"]) and np.array_equal(a.ext, b.ext) for a, b in zip(one, many))
        steps = sum(r.steps for r in one)
        for key, wall, loop in (("one", w1, sum(r.wall for r in one)), ("many", w2, sum(r.wall for r in many))):
            if best[key] is None or wall < best[key][0]:
                best[key] = (wall, loop)
    return dict(label=label, vehicles=len(train.vehicles), k=k, steps=steps, same=same, build=build,
                one=best["one"], many=best["many"], width=batch.width if batch else 1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trains", type=int, default=24)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the start [s]")
    args = ap.parse_args()
    lanes = machine_lanes()
    cases = [("reference", yaml.safe_load(DEFAULT_TRAIN.read_text())), ("20 vehicles", consist(20)),
             ("100 vehicles", consist(100))]
    rows = [measure(label, d, args.trains, args.rounds, args.duration) for label, d in cases]
    print(f"symtrain batched kernel: {lanes.name}, {lanes.width} lanes; {args.trains} candidates per train, "
          f"start {args.duration:g} s, best of {args.rounds} alternating rounds, one core\n")
    print(f"{'train':<14}{'vehicles':>9}{'one by one':>12}{'batched':>10}{'ratio':>7}"
          f"{'loop us/step':>14}{'batched':>9}{'ratio':>7}{'identical':>11}{'build [s]':>11}")
    print(f"{'':<14}{'':>9}{'[trains/s]':>12}{'[trains/s]':>10}{'':>7}{'one by one':>14}")
    for r in rows:
        n1, n2 = r["k"] / r["one"][0], r["k"] / r["many"][0]
        l1, l2 = r["one"][1] / r["steps"] * 1e6, r["many"][1] / r["steps"] * 1e6
        print(f"{r['label']:<14}{r['vehicles']:>9}{n1:>12.2f}{n2:>10.2f}{n2 / n1:>7.2f}{l1:>14.2f}{l2:>9.2f}"
              f"{l1 / l2:>7.2f}{'yes' if r['same'] else 'NO':>11}{r['build']:>11.1f}")


if __name__ == "__main__":
    main()
