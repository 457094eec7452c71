"""Driving a route: least energy to a stop at a target and arrival time, in one run.

    python benchmarks/bench_route.py [--quick]

The route is ``examples/route_5km.yaml``: level, 5 per mille up from 1.5 to 3.5 km, a
500 m curve, a 40 km/h restriction (60 km/h elsewhere); stop at 5 km at t = 600 s.  For
trains of 10, 20 and 54 vehicles (the 54 is the reference train: three E.402B, the third
at the rear under radio control; the others a lead E.402B and loaded Sgmmns wagons):

1. the PID driver following a timetable speed profile (0.1 m/s^2 up, cruise, 0.1 m/s^2
   down to the target at the arrival time): its energy at the rims, peaks, where it stopped;
   holding the line speed at the head only, and (energy) holding each restriction until the
   rear has passed it, as the plan must (``pid_reference(rear_clears=True)``);
2. the route OCP (``symtrain.ocp.route``) with the tension and compression limits at 80 %
   of the PID run's peaks (they bind; the PID run breaks them) and, on the reference train,
   at 105 % (the PID run respects them too: the energy comparison is like for like): rounds, IPOPT iterations, set-up, solve and
   playback times, the plan's and the exact playback's peaks, distance and energy;
   then on 20 and 54 vehicles with 70 % of the ED brake's energy counted as returned
   (``recovery=0.7``, the PID run's energy counted alike; ``--recovery-only``: only these);
3. the reference train on ``examples/route_descent.yaml`` (10 per mille down from 1 km to the
   stop at 5 km, a 40 km/h restriction shorter than the train) with 400 / 250 kN limits:
   with the ED brake alone (it cannot hold the train at rest on the grade) and with the air
   brake as a decision (``air_brake=True``).

Times are single runs on this 2-core machine.
"""
from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symtrain import parse  # noqa: E402
from symtrain.model.tables import loco_selection  # noqa: E402
from symtrain.ocp.driving import rim_energy  # noqa: E402
from symtrain.ocp.route import RouteProblem, pid_reference, quasi_static  # noqa: E402

ROUTE = ROOT / "examples" / "route_5km.yaml"
DESCENT = ROOT / "examples" / "route_descent.yaml"


def train_of(n: int, route=ROUTE):
    d = yaml.safe_load(route.read_text())
    if n != 54:
        d["name"] = f"loco_{n - 1}_wagons"
        d["train"] = {"consist": [{"type": "E402B", "role": "lead"},
                                  {"type": "Sgmmns", "payload": "80 %", "count": n - 1}], "coupler": "uic_screw"}
    return parse(copy.deepcopy(d), str(route))


def pid_figures(prob, rear_clears=False):
    res = pid_reference(prob, rear_clears=rear_clears)
    tr = prob.train
    v_l = res["v"] @ loco_selection(tr)
    E = rim_energy(np.diff(res.t), res["F_dem"][:-1], v_l[:-1], prob.recovery)["energy"]
    lead = int(tr.lead)
    x = res["x"][:, lead] - res["x"][0, lead]
    k = int(np.searchsorted(res.t, prob.arrival))
    return {"energy": E, "tension": float(res["F"].max()), "compression": float(-res["F"].min()),
            "distance_at_arrival": float(x[min(k, len(x) - 1)]), "stopped_at": float(x[-1])}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="10 and 20 vehicles only")
    ap.add_argument("--recovery-only", action="store_true", help="only the cases with 70 %% of the ED brake's "
                    "energy returned")
    args = ap.parse_args()
    sizes = (10, 20) if args.quick else (10, 20, 54)
    rows = []
    # (route, vehicles, limits as a fraction of the PID run's peaks or (T, C) [N], air brake, recovery)
    cases = [(ROUTE, n, 0.8, False, 1.0) for n in sizes] + ([] if args.quick else [
        (ROUTE, 54, 1.05, False, 1.0), (DESCENT, 54, (400e3, 250e3), False, 1.0),
        (DESCENT, 54, (400e3, 250e3), True, 1.0)])
    recovery = [(ROUTE, 20, 0.8, False, 0.7)] + ([] if args.quick else [(ROUTE, 54, 0.8, False, 0.7)])
    cases = recovery if args.recovery_only else cases + recovery
    for route, n, lim, air, eta in cases:
        tr, cat = train_of(n, route)
        base = RouteProblem(tr, cat, distance=5000.0, arrival=600.0, groups="distributed", recovery=eta)
        pid = pid_figures(base)
        pid["energy_rear"] = pid_figures(base, rear_clears=True)["energy"]
        if isinstance(lim, tuple):
            lim_t, lim_c = lim
        else:
            lim_t = round(lim * pid["tension"] / 10e3) * 10e3
            lim_c = round(lim * pid["compression"] / 10e3) * 10e3
        prob = RouteProblem(tr, cat, distance=5000.0, arrival=600.0, tension_max=lim_t, compression_max=lim_c,
                            air_brake=air, groups="distributed", recovery=eta)
        t0 = time.perf_counter()
        sol = quasi_static(prob)
        wall = time.perf_counter() - t0
        last, pb = sol.history[-1], sol.playback
        name = f"{n}{' descent' if route is DESCENT else ''}{' air' if air else ''}{'' if eta == 1 else f' recovery {eta:g}'}"
        rows.append((name, pid, lim_t, lim_c, sol, wall, last, pb))
        print(f"{name} vehicles: {sol.status}, {len(sol.history)} rounds, {wall:.1f} s", flush=True)
    print()
    print("| vehicles | PID energy (head / rear clears) | PID max T / C | PID at 600 s / stopped | limits T / C | status | rounds | "
          "IPOPT it. | set-up | solve | playback | total | plan T / C | exact T / C | exact distance | "
          "exact energy | energy vs PID |")
    print("|---" * 17 + "|")
    for n, pid, lt, lc, sol, wall, last, pb in rows:
        print(f"| {n} | {pid['energy'] / 1e6:.0f} / {pid['energy_rear'] / 1e6:.0f} MJ | {pid['tension'] / 1e3:.0f} / {pid['compression'] / 1e3:.0f} kN | "
              f"{pid['distance_at_arrival']:.0f} / {pid['stopped_at']:.0f} m | {lt / 1e3:.0f} / {lc / 1e3:.0f} kN | "
              f"{sol.status} | {len(sol.history)} | {sol.iterations} | {sol.setup_seconds:.1f} s | "
              f"{sol.solve_seconds:.1f} s | {sol.playback_seconds:.1f} s | {wall:.1f} s | "
              f"{last['plan_tension_N'] / 1e3:.1f} / {-last['plan_compression_N'] / 1e3:.1f} kN | "
              f"{last['exact_tension_N'] / 1e3:.1f} / {-last['exact_compression_N'] / 1e3:.1f} kN | "
              f"{last['exact_distance_m']:.1f} m | {pb['energy'] / 1e6:.0f} MJ | "
              f"{100 * (pb['energy'] - pid['energy']) / abs(pid['energy']):+.1f} / "
              f"{100 * (pb['energy'] - pid['energy_rear']) / abs(pid['energy_rear']):+.1f} % |")
        ag = sol.agreement
        air = "" if sol.air is None else f"; air brake up to {100 * sol.air.max():.0f} % of full service"
        print(f"|   | agreement plan vs exact: tension {100 * ag['tension']:.2f} %, compression "
              f"{100 * ag['compression']:.2f} %, arrival {100 * ag['arrival']:.3f} %; exact final speed "
              f"{pb['v_lead'][-1] * 3.6:.2f} km/h; largest speed {100 * (1 + ag['speed']):.1f} % of the line speed"
              f"{air} |" + " |" * 15)


if __name__ == "__main__":
    main()
