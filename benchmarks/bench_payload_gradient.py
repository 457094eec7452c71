"""Gradient-based payload distribution against the GNA on the same train, side by side.

    python benchmarks/bench_payload_gradient.py [train.yaml] [--iterations 30]

Both minimise the max tension of the file's manoeuvre (default: the reference train's
60 s start).  GNA (J1, Z = 20, the paper's stopping rule as in ``symtrain optimise``):
reorders wagons *and* moves locomotives; gradient (SLSQP on adjoint gradients of the
smooth peak, :mod:`symtrain.ocp.payload`): moves cargo between wagons, total kept,
locomotives stay.  Printed: exact max tension before/after (re-simulated with the exact
laws), simulations used (an adjoint sweep counted as its cost in simulations, measured here),
wall time.
"""
from __future__ import annotations

import argparse
import time

from symtrain.input.config import DEFAULT_TRAIN, load
from symtrain.input.reader import read_yaml
from symtrain.ocp.payload import optimise_payloads
from symtrain.ocp.sensitivity import Method, PayloadGradient
from symtrain.simulation.simulator import Simulator
from symtrain.studies.optimise import Composition


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("train", nargs="?", default=str(DEFAULT_TRAIN))
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    tr, cat = load(args.train)
    sim = Simulator(tr, cat)
    sim.run()                                # warm
    t0 = time.perf_counter()
    sim.run()
    t_sim = time.perf_counter() - t0
    t0 = time.perf_counter()
    prob = Composition(read_yaml(args.train), args.train, objective="J1")
    g = prob.run(size=20, iterations=100, tol=1e-4, patience=5, workers=args.workers)
    t_gna = time.perf_counter() - t0
    p = optimise_payloads(tr, cat, max_iterations=args.iterations)
    grad = PayloadGradient(tr, cat, method=Method.SMOOTH)   # what optimise_payloads sweeps
    grad()                                   # warm: compiled and loaded
    t0 = time.perf_counter()
    grad()
    adjoint_cost = (time.perf_counter() - t0) / t_sim     # simulations per adjoint sweep, measured
    print(f"{tr.name}: {len(tr.vehicles)} vehicles, one simulation {t_sim:.2f} s, "
          f"one adjoint sweep {adjoint_cost:.1f} simulations")
    print(f"{'method':34s} {'max tension before':>19s} {'after':>9s} {'change':>8s} {'simulations':>12s} {'wall':>8s}")
    print(f"{'GNA J1 (reorder + move locos)':34s} {g.baseline_fitness / 1e3:16.1f} kN {g.best_fitness / 1e3:6.1f} kN "
          f"{100 * (g.best_fitness / g.baseline_fitness - 1):+7.1f}% {g.evaluations:12d} {t_gna:7.1f}s")
    print(f"{'gradient (move cargo, SLSQP)':34s} {p.exact_before / 1e3:16.1f} kN {p.exact_after / 1e3:6.1f} kN "
          f"{100 * (p.exact_after / p.exact_before - 1):+7.1f}% {p.gradients * adjoint_cost:12.0f} {p.wall:7.1f}s"
          f"   ({p.gradients} adjoint sweeps; smooth peak {p.J_before / 1e3:.1f} -> {p.J_after / 1e3:.1f} kN)")


if __name__ == "__main__":
    main()
