"""Eco-driving: the route plan's energy against an independent optimum and the PID
timetable run, with the plan's DEFAULT settings; measured side by side in one run.

    python benchmarks/bench_eco.py [--sizes 10 20 54] [--routes level route_5km] [--recoveries 0 0.7 1]

For each train (a lead E.402B and loaded Sgmmns wagons; 54: the reference train, three
E.402B, the third at the rear under radio control), route (``examples/route_level.yaml``:
level, straight, 60 km/h; ``examples/route_5km.yaml``: a 5 per mille climb, a curve, a
40 km/h restriction) and recovery (the share of the ED brake's energy counted as returned),
rest to rest over 5 km in 600 s:

* **plan**: ``quasi_static(RouteProblem(train, catalogue, 5000, 600, recovery=...))`` with
  force limits far above what the run needs (20 MN: they do not bind), its exact playback's
  energy at the rims (traction - recovery x ED brake) and its times;
* **optimum**: the point mass of the same train (:mod:`symtrain.ocp.pointmass`: its mass,
  Davis resistance and effort curves fitted from runs of the simulator; the grade and curve
  forces averaged over the train; restrictions held until the rear has passed) solved on a
  fine distance grid, with the plan's braking (the ED brake only, its fade, the starting
  resistance) - "ED only" - and, as a lower bound, with an unbounded free brake and no
  starting resistance - "free brake".  It has no command rate limit (the plan's 0.05 /s),
  no adhesion limit (it does not bind here) and no coupler dynamics;
* **PID**: the PID driver following the timetable profile (0.1 m/s^2 up, cruise, down),
  holding each restriction until its rear has passed (``pid_reference(rear_clears=True)``),
  its energy counted with the same recovery.

Then, on route_5km at recovery 0, the plan with force limits at 80 % of the PID run's
peaks (they bind): the exact playback's peaks against the limits.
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

from bench_route import pid_figures, train_of  # noqa: E402
from symtrain.ocp.pointmass import fit_from_train, solve, track_tables  # noqa: E402
from symtrain.ocp.route import RouteProblem, quasi_static  # noqa: E402

ROUTES = {"level": ROOT / "examples" / "route_level.yaml", "route_5km": ROOT / "examples" / "route_5km.yaml"}
FREE = 20e6          # [N] force limits that do not bind
D, T = 5000.0, 600.0


def optimum(fit, tr, eta, ed_only: bool):
    grade, lim = track_tables(tr.track, fit, distance=D)
    kw = dict(free_brake=0.0, start_resistance=True) if ed_only else dict(free_brake=math.inf)
    return solve(fit.problem(D, T, recovery=eta, grade=grade, speed_limit=lim, **kw))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 54])
    ap.add_argument("--routes", nargs="+", default=list(ROUTES), choices=list(ROUTES))
    ap.add_argument("--recoveries", type=float, nargs="+", default=[0.0, 0.7, 1.0])
    ap.add_argument("--no-binding", action="store_true", help="skip the binding-limit rows")
    args = ap.parse_args()
    print("| vehicles | route | recovery | plan (exact playback) | optimum, ED only | plan vs it | free-brake bound | "
          "PID | plan vs PID | plan peak speed / optimum's | rounds | IPOPT it. | set-up / solve / playback | status |")
    print("|---" * 14 + "|")
    bind = []
    for n in args.sizes:
        for rname in args.routes:
            tr, cat = train_of(n, ROUTES[rname])
            t0 = time.perf_counter()
            fit = fit_from_train(tr, cat)
            t_fit = time.perf_counter() - t0
            for eta in args.recoveries:
                prob = RouteProblem(tr, cat, D, T, tension_max=FREE, compression_max=FREE, recovery=eta)
                t0 = time.perf_counter()
                sol = quasi_static(prob)
                wall = time.perf_counter() - t0
                ed, fb = optimum(fit, tr, eta, True), optimum(fit, tr, eta, False)
                pid = pid_figures(RouteProblem(tr, cat, D, T, recovery=eta), rear_clears=True)
                E = sol.playback["energy"]
                vmax = max(sol.playback["v_lead"]) * 3.6
                print(f"| {n} | {rname} | {eta:g} | {E / 1e6:.2f} MJ | {ed.energy / 1e6:.2f} MJ | "
                      f"{100 * (E / ed.energy - 1):+.1f} % | {fb.energy / 1e6:.2f} MJ ({100 * (E / fb.energy - 1):+.1f} %) | "
                      f"{pid['energy'] / 1e6:.2f} MJ | {100 * (E / pid['energy'] - 1):+.1f} % | "
                      f"{vmax:.1f} / {ed.v.max() * 3.6:.1f} km/h | {len(sol.history)} | {sol.iterations} | "
                      f"{sol.setup_seconds:.1f} / {sol.solve_seconds:.1f} / {sol.playback_seconds:.1f} s "
                      f"(total {wall:.1f} s) | {sol.status} |", flush=True)
                if eta == 0.0 and rname == "route_5km" and not args.no_binding:
                    bind.append((n, tr, cat, pid))
            print(f"|   | (fit of the point mass: {t_fit:.1f} s; m = {fit.mass / 1e3:.1f} t, "
                  f"a, b, c = {fit.davis[0]:.0f} N, {fit.davis[1]:.2f} N s/m, {fit.davis[2]:.3f} N s2/m2) |"
                  + " |" * 12, flush=True)
    if bind:
        print("\n| vehicles | limits T / C (80 % of PID) | plan energy | exact T / C | over the limit | status | total |")
        print("|---" * 7 + "|")
    for n, tr, cat, pid in bind:
        lt, lc = round(0.8 * pid["tension"] / 1e3) * 1e3, round(0.8 * pid["compression"] / 1e3) * 1e3
        t0 = time.perf_counter()
        sol = quasi_static(RouteProblem(tr, cat, D, T, tension_max=lt, compression_max=lc, recovery=0.0))
        wall = time.perf_counter() - t0
        FT, FC = sol.playback["F"].max(), -sol.playback["F"].min()
        print(f"| {n} | {lt / 1e3:.0f} / {lc / 1e3:.0f} kN | {sol.playback['energy'] / 1e6:.2f} MJ | {FT / 1e3:.1f} / "
              f"{FC / 1e3:.1f} kN | {100 * (FT / lt - 1):+.1f} / {100 * (FC / lc - 1):+.1f} % | {sol.status} | "
              f"{wall:.1f} s |", flush=True)


if __name__ == "__main__":
    main()
