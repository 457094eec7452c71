"""Intermediate stops: the route plan with a stop, its DEFAULT settings, against an
independent optimum, measured in one run.

    python benchmarks/bench_stops.py [--sizes 10 54] [--routes level route_5km] [--recoveries 0 1]

5 km rest to rest with one stop at 1.2 km (arrive 240 s, depart 300 s, arrive at the end at
720 s; on route_5km the stop is on the level before the 5 per mille climb).  At rest at the
stop nothing but the couplers' rest state links the legs, so the optimum of the timetable
is the sum of the legs' optima:

* **plan**: ``quasi_static(RouteProblem(..., stops=((1200, 240, 300),)))`` (leg by leg, one
  exact playback of the whole timetable), force limits far above the run (20 MN);
* **optimum**: per leg, the point mass of the same train (:mod:`symtrain.ocp.pointmass`,
  fitted to the simulator as in ``bench_eco.py``) with the plan's braking (ED only, its fade,
  the starting resistance) on the leg's own stretch of track, solved on a fine distance
  grid; the two legs added;
* the exact run's head position at the departure and its speed then (at rest: 0).
"""
from __future__ import annotations

import argparse
import time

from bench_eco import FREE, ROUTES, train_of
from symtrain.ocp.pointmass import fit_from_train, solve, track_tables
from symtrain.ocp.route import RouteProblem, quasi_static

D, T = 5000.0, 720.0
STOP = (1200.0, 240.0, 300.0)


def leg_optimum(fit, leg, eta):
    grade, lim = track_tables(leg.train.track, fit, distance=leg.distance)
    return solve(fit.problem(leg.distance, leg.arrival, recovery=eta, grade=grade, speed_limit=lim,
                             free_brake=0.0, start_resistance=True))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 54])
    ap.add_argument("--routes", nargs="+", default=list(ROUTES), choices=list(ROUTES))
    ap.add_argument("--recoveries", type=float, nargs="+", default=[0.0, 1.0])
    args = ap.parse_args()
    print(f"5 km in {T:g} s with a stop at {STOP[0]:g} m from {STOP[1]:g} to {STOP[2]:g} s; default settings\n")
    print("| vehicles | route | recovery | plan (exact playback) | legs' optima, ED only | plan vs it | "
          "head at the departure | speed then | rounds | solve / playback | total | status |")
    print("|---" * 12 + "|")
    for n in args.sizes:
        for rname in args.routes:
            tr, cat = train_of(n, ROUTES[rname])
            fit = fit_from_train(tr, cat)
            for eta in args.recoveries:
                prob = RouteProblem(tr, cat, D, T, tension_max=FREE, compression_max=FREE, recovery=eta, stops=(STOP,))
                t0 = time.perf_counter()
                sol = quasi_static(prob)
                wall = time.perf_counter() - t0
                opt = [leg_optimum(fit, leg, eta) for leg, _, _ in prob.legs()]
                E, E_opt = sol.playback["energy"], sum(o.energy for o in opt)
                last = sol.history[-1]
                print(f"| {n} | {rname} | {eta:g} | {E / 1e6:.2f} MJ | {E_opt / 1e6:.2f} MJ "
                      f"({' + '.join(f'{o.energy / 1e6:.2f}' for o in opt)}) | {100 * (E / E_opt - 1):+.1f} % | "
                      f"{last['exact_stop_m'][0]:.1f} m | {last['exact_stop_departure_speed'][0] * 3.6:.2f} km/h | "
                      f"{len(sol.history) - 1} | {sol.solve_seconds:.1f} / {sol.playback_seconds:.1f} s | "
                      f"{wall:.1f} s | {sol.status}{'' if sol.success else ' (not kept)'} |", flush=True)


if __name__ == "__main__":
    main()
