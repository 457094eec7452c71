"""Core-engine benchmarks, measured side by side in one run.

    python benchmarks/bench_core.py [--quick]

Prints:
1. real-time factor of the 60 s start manoeuvre at the default step, for the bundled
   reference train (54 vehicles) and a 76-vehicle train of the same rule (payloads up to
   60 %), on one core;
2. compiled kernel vs the same step evaluated by CasADi's VM (time per step, ratio);
3. cold build + compile and warm (cache hit) set-up times, each in a fresh process;
4. scaling: 40 / 75 / 150 / 300 vehicles, compile time and time per vehicle-step.

Timings are the best of several repetitions (the machine is shared and noisy).
"""
from __future__ import annotations

import argparse
import copy
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symtrain.input.config import DEFAULT_TRAIN, parse  # noqa: E402
from symtrain.model.pack import pack  # noqa: E402
from symtrain.simulation.simulator import Simulator  # noqa: E402

REF = yaml.safe_load(DEFAULT_TRAIN.read_text())


def rule_train(payload_max="100 %", seed=2025):
    d = copy.deepcopy(REF)
    d["train"]["generate"].update(payload_max=payload_max, seed=seed)
    return d


def n_vehicle_train(n, seed=7):
    """2 locos at the head, n - 3 wagons with random payloads, 1 remote loco at the rear."""
    rng = np.random.default_rng(seed)
    d = copy.deepcopy(REF)
    consist = [{"type": "E402B", "role": "lead"}, {"type": "E402B", "role": "multiple"}]
    consist += [{"type": "Sgmmns", "payload": f"{100 * p:.1f} %"} for p in rng.uniform(0, 1, n - 3)]
    consist += [{"type": "E402B", "role": "remote", "radio_delay": "1 s"}]
    d["train"] = {"consist": consist, "coupler": "uic_screw", "brake_mode": "G"}
    return d


def best_run(sim, reps=3, **kw):
    best = None
    for _ in range(reps):
        r = sim.run(**kw)
        if best is None or r.wall < best.wall:
            best = r
    return best


_SETUP = """
import sys, time, yaml
sys.path.insert(0, {root!r})
from symtrain.input.config import parse
from symtrain.simulation.simulator import Simulator
d = yaml.safe_load(open({file!r}))
t0 = time.perf_counter()
train, cat = parse(d)
sim = Simulator(train, cat)
print(time.perf_counter() - t0, int(sim.kernel.compiled_now))
"""


def setup_time(d, cache: str) -> tuple[float, bool]:
    """Parse + build + compile (or load) in a fresh process; imports excluded."""
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as fh:
        yaml.safe_dump(d, fh)
    env = dict(os.environ, SYMTRAIN_CACHE=cache)
    out = subprocess.run([sys.executable, "-c", _SETUP.format(root=str(ROOT), file=fh.name)],
                         env=env, capture_output=True, text=True, check=True).stdout.split()
    os.unlink(fh.name)
    return float(out[0]), out[1] == "1"


def vm_step_time(sim, steps=200) -> float:
    m = sim.model
    S, P = pack(m, sim.train, sim.catalogue)
    f = m.step
    t0 = time.perf_counter()
    for k in range(steps):
        S = f(S, P, k * 5e-3, 5e-3, 0.0)[0]
    return (time.perf_counter() - t0) / steps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, no 300-vehicle case")
    args = ap.parse_args()
    reps = 2 if args.quick else 3
    os.environ.setdefault("SYMTRAIN_CACHE", tempfile.mkdtemp(prefix="symtrain-bench-"))
    print(f"symtrain core benchmarks (cache {os.environ['SYMTRAIN_CACHE']})\n")

    print("1. start manoeuvre, 60 s, default step, one core")
    print(f"   {'train':<28}{'vehicles':>9}{'step':>8}{'run [s]':>10}{'RTF':>8}{'us/step':>9}")
    sims = {}
    for label, d in (("reference (bundled)", REF), ("paper rule, payload <= 60 %", rule_train("60 %"))):
        train, cat = parse(copy.deepcopy(d))
        sim = Simulator(train, cat)
        r = best_run(sim, reps)
        sims[label] = sim
        print(f"   {label:<28}{len(train.vehicles):>9}{r.step * 1e3:>6.0f}ms{r.wall:>10.3f}"
              f"{r.real_time_factor:>8.0f}{r.wall / r.steps * 1e6:>9.1f}")

    print("\n2. compiled kernel vs CasADi VM, same step function")
    for label, sim in sims.items():
        r = best_run(sim, reps, duration=10.0)
        c = r.wall / r.steps
        v = vm_step_time(sim)
        print(f"   {label:<28} compiled {c * 1e6:8.1f} us/step   VM {v * 1e6:9.1f} us/step   ratio {v / c:6.1f}x")

    print("\n3. set-up time of the reference train in a fresh process (imports excluded)")
    cache = tempfile.mkdtemp(prefix="symtrain-cold-")
    cold, built = setup_time(REF, cache)
    warm, rebuilt = setup_time(REF, cache)
    print(f"   cold (build + compile): {cold:6.2f} s  (compiled: {built})")
    print(f"   warm (cache hit)      : {warm:6.2f} s  (compiled: {rebuilt})   ratio {cold / warm:5.1f}x")

    print("\n4. scaling with train length (fresh cache per size)")
    print(f"   {'vehicles':>9}{'cold setup [s]':>16}{'us/step':>10}{'ns/vehicle-step':>17}{'RTF':>8}")
    for n in (40, 75, 150) + (() if args.quick else (300,)):
        d = n_vehicle_train(n)
        cold, _ = setup_time(d, tempfile.mkdtemp(prefix=f"symtrain-scale{n}-"))
        train, cat = parse(copy.deepcopy(d))
        sim = Simulator(train, cat)
        r = best_run(sim, reps, duration=20.0)
        per = r.wall / r.steps
        print(f"   {n:>9}{cold:>16.2f}{per * 1e6:>10.1f}{per / n * 1e9:>17.0f}{r.real_time_factor:>8.0f}")


if __name__ == "__main__":
    main()
