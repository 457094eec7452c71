"""Optimal driving against the PID driver, and solve times by train length, in one run.

    python benchmarks/bench_ocp.py [--quick]

For trains of 10, 20 and 54 vehicles (the 54 is the bundled reference train, three
locomotives, distributed power: the lead group and the rear remote commanded separately)
starting from standstill over 20 s:

1. the PID driver of the train file's start manoeuvre (0.1 m/s^2): its peak tension,
   distance and traction energy;
2. the fastest start under a tension limit at every step set to about 70 % of the PID
   run's peak (60 / 150 / 400 kN: it binds), maximising the final speed: IPOPT status, iterations, set-up and solve times, the plan's peak force and the
   peak force, speed and distance of the commands played back with the exact laws;
3. the least energy to cover the same distance as (2) in the same time under the limit.

Times are single runs on this 2-core machine (the compiled NLP functions are cached after
the first build, which the set-up column includes when it happened).
"""
from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symtrain import DEFAULT_TRAIN, Simulator, parse  # noqa: E402
from symtrain.model.tables import loco_selection  # noqa: E402
from symtrain.ocp import DrivingProblem, SingleShooting  # noqa: E402


def train_of(n: int):
    if n == 54:
        d = yaml.safe_load(DEFAULT_TRAIN.read_text())
    else:
        d = {"name": f"loco_{n - 1}_wagons",
             "train": {"consist": [{"type": "E402B", "role": "lead"},
                                   {"type": "Sgmmns", "payload": "50 %", "count": n - 1}], "coupler": "uic_screw"},
             "manoeuvre": {"kind": "start", "acceleration": "0.1 m/s2"}}
    d["simulation"] = {"step": "10 ms", "duration": "20 s", "output_step": "10 ms"}
    return parse(copy.deepcopy(d))


def pid_baseline(train, cat):
    res = Simulator(train, cat).run()
    v_l = res["v"] @ loco_selection(train)
    E = float(np.sum((res["F_dem"][:-1] * v_l[:-1]).sum(axis=1)) * train.simulation.step)
    return res.max_tension.max(), res["x"][-1, 0] - res["x"][0, 0], res["v"][-1, 0], E


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="10 and 20 vehicles only")
    args = ap.parse_args()
    limits = {10: 60e3, 20: 150e3, 54: 400e3}
    print("optimal start from standstill, 20 s, tension limit at every step (15 ms steps, 5 intervals)\n")
    hdr = (f"{'vehicles':>8} {'case':<22}{'status':<26}{'iter':>5}{'setup s':>9}{'solve s':>9}"
           f"{'plan Fmax':>11}{'exact Fmax':>12}{'v_end':>7}{'dist m':>8}{'energy MJ':>10}")
    print(hdr)
    for n in ((10, 20) if args.quick else (10, 20, 54)):
        train, cat = train_of(n)
        F_pid, d_pid, v_pid, E_pid = pid_baseline(train, cat)
        print(f"{n:>8} {'PID driver':<22}{'-':<26}{'':>5}{'':>9}{'':>9}{'':>11}{F_pid / 1e3:>10.1f}k"
              f"{v_pid:>7.2f}{d_pid:>8.1f}{E_pid / 1e6:>10.2f}")
        groups = "distributed" if len(train.locos) > 1 else "single"
        F_lim = limits[n]
        print(f"{n:>8} {'tension limit':<22}{F_lim / 1e3:.0f} kN")
        base = dict(horizon=20.0, tension_max=F_lim, compression_max=600e3, groups=groups)
        method = SingleShooting(intervals=5, steps=267)
        fast = DrivingProblem(train, cat, **base)
        sol = fast.solve(method)
        ex = sol.exact                 # the exact playback solve() made
        dist = ex["x_lead"][-1] - ex["x_lead"][0]
        print(f"{n:>8} {'fastest under limit':<22}{sol.status:<26}{sol.iterations:>5}{sol.setup_seconds:>9.1f}"
              f"{sol.solve_seconds:>9.1f}{sol.F_max.max() / 1e3:>10.1f}k{ex['F'].max() / 1e3:>11.1f}k"
              f"{ex['v_lead'][-1]:>7.2f}{dist:>8.1f}{ex['energy'] / 1e6:>10.2f}")
        eco = DrivingProblem(train, cat, **base, distance=float(sol.x_lead[-1] - sol.x_lead[0]),
                             w_energy=1.0, w_speed=0.0)
        sol2 = eco.solve(method, guess=sol.u.T)
        ex2 = sol2.exact
        print(f"{n:>8} {'least energy, same d':<22}{sol2.status:<26}{sol2.iterations:>5}{sol2.setup_seconds:>9.1f}"
              f"{sol2.solve_seconds:>9.1f}{sol2.F_max.max() / 1e3:>10.1f}k{ex2['F'].max() / 1e3:>11.1f}k"
              f"{ex2['v_lead'][-1]:>7.2f}{ex2['x_lead'][-1] - ex2['x_lead'][0]:>8.1f}{ex2['energy'] / 1e6:>10.2f}")


if __name__ == "__main__":
    main()
