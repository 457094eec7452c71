"""Pneumatic brake benchmarks, measured side by side in one run.

    python benchmarks/bench_brake.py

1. offline pneumatic solution of a 1500 m train (108 Sgmmns + E.402B), 60 s emergency
   braking, one core (target <= 2 s), for 1 / 2 / 4 cells per vehicle;
2. the reference train, emergency braking from 30 km/h: empirical vs offline vs coupled
   (kernel run time, real-time factor, slow-down of the coupled kernel vs the offline path).
"""
from __future__ import annotations

import copy
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symtrain.input.config import DEFAULT_TRAIN, parse  # noqa: E402
from symtrain.core.options import PneumaticOptions  # noqa: E402
from symtrain.simulation.brake import solve_offline  # noqa: E402
from symtrain.simulation.simulator import Simulator  # noqa: E402


def main():
    os.environ.setdefault("SYMTRAIN_CACHE", tempfile.mkdtemp(prefix="symtrain-bench-"))
    print("1. offline pneumatic solution, 1500 m train, 60 s emergency braking")
    d = {"train": {"consist": [{"type": "E402B", "role": "lead"},
                               {"type": "Sgmmns", "payload": "100 %", "count": 108}]},
         "manoeuvre": {"kind": "emergency_brake"}, "simulation": {"duration": "60 s"}}
    train, cat = parse(d)
    print(f"   {len(train.vehicles)} vehicles, {train.length:.0f} m")
    for nc in (1, 2, 4):
        opts = PneumaticOptions(cells_per_vehicle=nc, step=2.5e-3 / nc, chunk_steps=20 * nc)
        solve_offline(train, cat, opts, duration=1.0)            # compile (cached), not timed
        best = min(solve_offline(train, cat, opts, duration=60.0).wall for _ in range(3))
        print(f"   {nc} cell(s)/vehicle, step {opts.step * 1e3:.3g} ms: {best:6.2f} s  "
              f"({60.0 / best:5.0f}x real time)")

    print("\n2. reference train, emergency braking from 30 km/h")
    ref = yaml.safe_load(DEFAULT_TRAIN.read_text())
    ref["manoeuvre"] = {"kind": "emergency_brake", "initial_speed": "30 km/h"}
    ref["simulation"].update(duration="25 s")
    rows = {}
    for model in ("empirical", "offline", "coupled"):
        dd = copy.deepcopy(ref)
        dd["brake"] = {"model": model}
        train, cat = parse(dd)
        sim = Simulator(train, cat)
        sim.run()                                                  # warm the caches
        best = None
        for _ in range(3):
            t0 = time.perf_counter()
            r = sim.run()
            total = time.perf_counter() - t0
            if best is None or total < best[0]:
                best = (total, r)
        total, r = best
        rows[model] = total
        print(f"   {model:<10} total {total:6.3f} s  (kernel {r.wall:6.3f} s, pneumatics "
              f"{r.meta.get('pneumatic_solve_s', 0.0):6.3f} s)  max LCF {r.max_compression.max() / 1e3:6.1f} kN  "
              f"RTF {r.sim_time / total:5.0f}x")
    print(f"   coupled vs offline path: {rows['coupled'] / rows['offline']:.2f}x the time; "
          f"coupled vs empirical: {rows['coupled'] / rows['empirical']:.2f}x")


if __name__ == "__main__":
    main()
