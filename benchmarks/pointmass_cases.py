"""The point-mass reference optimum (symtrain.ocp.pointmass) of a locomotive and nine loaded
wagons over 5 km, rest to rest in 600 s: the train fitted from its simulator, then on a
level track (60 km/h) and on examples/route_5km.yaml's track, recovery 0 / 0.7 / 1, with

* ``davis``: the model of the module docstring (Davis resistance, ED brake with its fade,
  an unbounded free brake), and
* ``ed_only``: as the route plan without ``air_brake`` — no free brake (the ED brake and the
  resistance stop the train) and the fitted starting resistance in R.

    python benchmarks/pointmass_cases.py [--n 1500] [--convergence]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_route import train_of  # noqa: E402
from symtrain.ocp.pointmass import REGIMES, fit_from_train, solve, track_tables  # noqa: E402

ROUTE = ROOT / "examples" / "route_5km.yaml"
SHORT = {"max_traction": "MA", "cruise": "cruise", "coast": "coast", "ed_brake": "ED", "free_brake": "free"}


def train_10():
    return train_of(10, ROUTE)         # a lead E.402B and nine Sgmmns at 80 % (bench_route's trains)


def row(name, sol):
    fd, ft = sol.fractions_distance, sol.fractions_time
    frac = " ".join(f"{SHORT[k]} {100 * fd[k]:.1f}/{100 * ft[k]:.1f}" for k in REGIMES if fd[k] > 5e-4 or ft[k] > 5e-4)
    return (f"| {name} | {sol.energy / 1e6:.2f} | {sol.energy_traction / 1e6:.2f} | {sol.energy_ed / 1e6:.2f} | "
            f"{sol.energy_free / 1e6:.2f} | {3.6 * sol.v.max():.1f} | {sol.structure()} | {frac} | "
            f"{sol.iterations} | {sol.build_seconds:.1f} + {sol.solve_seconds:.1f} s | {sol.status} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1500)
    ap.add_argument("--convergence", action="store_true", help="the level case at n/2, n, 2n")
    args = ap.parse_args()
    tr, cat = train_10()
    t0 = time.perf_counter()
    fit = fit_from_train(tr, cat)
    a, b, c = fit.davis
    dg = fit.diagnostics
    print(f"fit ({time.perf_counter() - t0:.1f} s): m = {fit.mass:.1f} kg (train data {dg['mass_from_train_data']:.1f}, "
          f"static {dg['static_mass']:.0f}); a = {a:.1f} N, b = {b:.3f} N s/m, c = {c:.4f} N s2/m2; "
          f"start resistance {fit.start_resistance[0]:.0f} N to {fit.start_resistance[1]:.3f} m/s; "
          f"rms residuals {', '.join(f'{k} {v:.0f} N' for k, v in dg['rms_residual_N'].items())}; "
          f"traction {fit.traction(0.0) / 1e3:.0f} kN to {fit.traction.v[1]:.2f} m/s then P/v; "
          f"ED {fit.ed_brake(10.0) / 1e3:.0f} kN, zero below {fit.ed_brake.v[1]:.3f} m/s")
    grade, lim = track_tables(tr.track, fit, distance=5000.0)
    tracks = {"level": ((), ((0.0, 60 / 3.6),)), "route_5km": (grade, lim)}
    variants = {"davis": dict(free_brake=math.inf), "ed_only": dict(free_brake=0.0, start_resistance=True)}
    print("\n| case | E [MJ] | traction | ED | free | v_max [km/h] | structure | % distance / % time | "
          "iterations | build + solve | status |\n" + "|---" * 11 + "|")
    for tname, (g, sl) in tracks.items():
        for vname, kw in variants.items():
            for eta in (0.0, 0.7, 1.0):
                p = fit.problem(5000.0, 600.0, recovery=eta, grade=g, speed_limit=sl, **kw)
                print(row(f"{tname} {vname} eta {eta:g}", solve(p, n=args.n)), flush=True)
    if args.convergence:
        for vname, kw in variants.items():
            p = fit.problem(5000.0, 600.0, recovery=0.0, speed_limit=((0.0, 60 / 3.6),), **kw)
            for n in (args.n // 2, args.n, 2 * args.n):
                s = solve(p, n=n)
                print(f"level {vname} eta 0, n = {n}: {s.energy / 1e6:.4f} MJ ({s.solve_seconds:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
