"""The full-model horizon problem (``symtrain drive --horizon``), this checkout against
another revision, side by side in one run.

    python benchmarks/bench_horizon.py [REV] [--quick]     # default REV: 59e3476 (before the 1 mm plan smoothing); 1f3eab3 before the C sweep

Cases: a locomotive and 19 wagons (20 vehicles) and the bundled reference train (54, three
locomotives, one command), from standstill, the fastest start (final speed) under the
``drive`` defaults' limits (150 kN tension, 300 kN compression at every 15 ms step), over
a 10 s horizon with 3 intervals and a 60 s horizon with 5 intervals (the ``drive`` default).
Each case runs in a fresh process per tree, alternately, each tree with its own kernel
cache (the set-up column includes the compilation where it happened); ``solve s`` is
IPOPT with the compiled functions loaded.  The commands found are played back with the
exact laws (``exact Fmax``, final speed).  ``--quick``: the 10 s cases only.  For this tree an independent reference is printed
beside it: interval by interval, the largest command whose exact-law playback keeps both
limits up to that interval's end (derivative-free; a feasible plan on the simulator's laws).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from worktree import ROOT, other_revision

_RUN = r"""
import copy, json, sys, time, yaml
import numpy as np
from symtrain import DEFAULT_TRAIN, parse
from symtrain.ocp import DrivingProblem
from symtrain.ocp.driving import playback
n, T, N = {n}, {T}, {N}
if n == 54:
    d = yaml.safe_load(DEFAULT_TRAIN.read_text())
else:
    d = {{"name": f"loco_{{n - 1}}_wagons",
         "train": {{"consist": [{{"type": "E402B", "role": "lead"}},
                               {{"type": "Sgmmns", "payload": "50 %", "count": n - 1}}], "coupler": "uic_screw"}},
         "manoeuvre": {{"kind": "start", "acceleration": "0.1 m/s2"}}}}
train, cat = parse(copy.deepcopy(d))
steps = max(1, int(np.ceil(T / (N * 0.015))))
t0 = time.perf_counter()
try:                            # the method object since a8551bb's successor; older trees: settings in the problem
    from symtrain.ocp import SingleShooting
    prob = DrivingProblem(train, cat, horizon=T, tension_max=150e3, compression_max=300e3)
    method = SingleShooting(intervals=N, steps=steps)
    sol = prob.solve(method)
    play = lambda U: playback(prob, method, U)
except ImportError:
    prob = DrivingProblem(train, cat, horizon=T, intervals=N, steps=steps, tension_max=150e3, compression_max=300e3)
    sol = prob.solve()
    play = lambda U: playback(prob, U)
total = time.perf_counter() - t0
ex = getattr(sol, "exact", None) or play(sol.u.T)   # solve() includes it since aa1c344 (older trees: not)
out = dict(status=sol.status, iterations=sol.iterations, setup=sol.setup_seconds, solve=sol.solve_seconds,
           total=total, F_exact=float(ex["F"].max()), v_end=float(ex["v_lead"][-1]), objective=float(sol.objective))
if {reference}:
    # the independent reference: interval by interval, the largest command (bisection, 1e-3)
    # whose exact-law playback keeps both limits up to that interval's end, later intervals
    # holding it (derivative-free, on the simulator's laws; a feasible plan the optimum
    # must not fall below)
    U = np.zeros((1, N))
    for k in range(N):
        lo, hi = 0.0, 1.0
        while hi - lo > 1e-3:
            mid = 0.5 * (lo + hi)
            U[0, k:] = mid
            o = play(U)
            F = o["F"][:(k + 1) * steps + 1]
            lo, hi = (mid, hi) if F.max() <= prob.tension_max and -F.min() <= prob.compression_max else (lo, mid)
        U[0, k:] = lo
    o = play(U)
    out.update(ref_v_end=float(o["v_lead"][-1]), ref_F=float(o["F"].max()), ref_u=U.ravel().tolist())
print(json.dumps(out))
"""

CASES = ((20, 10.0, 3), (54, 10.0, 3), (20, 60.0, 5), (54, 60.0, 5))
TIMEOUT = 1200


def measure(tree: Path, cache: Path, case, reference: bool = False) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), SYMTRAIN_CACHE=str(cache), OMP_NUM_THREADS="1")
    n, T, N = case
    try:
        p = subprocess.run([sys.executable, "-c", _RUN.format(n=n, T=T, N=N, reference=reference)], cwd=tree, env=env,
                           capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        return {"status": f"> {TIMEOUT} s"}
    if p.returncode != 0:
        return {"status": "failed: " + (p.stderr.strip().splitlines() or ["?"])[-1][:60]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def row(label, case, r):
    n, T, N = case
    if "solve" not in r:
        return f"{label:<8}{n:>4}{T:>6.0f}{N:>4}  {r['status']}"
    return (f"{label:<8}{n:>4}{T:>6.0f}{N:>4}  {r['status']:<26}{r['iterations']:>5}{r['setup']:>9.1f}{r['solve']:>9.1f}"
            f"{r['solve'] / max(r['iterations'], 1):>9.2f}{r['F_exact'] / 1e3:>15.1f}{r['v_end'] * 3.6:>12.2f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rev", nargs="?", default="59e3476")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    cases = CASES[:2] if args.quick else CASES
    print(f"horizon problem, fastest start under 150 kN / 300 kN; this tree against {args.rev}\n")
    print(f"{'tree':<8}{'veh':>4}{'T s':>6}{'N':>4}  {'status':<26}{'iter':>5}{'setup s':>9}{'solve s':>9}"
          f"{'s/iter':>9}{'exact Fmax kN':>15}{'v_end km/h':>12}")
    with other_revision(args.rev, "symtrain-bench-horizon-") as (tmp, tree):
        results = []
        for case in cases:
            new = measure(ROOT, tmp / "cache-new", case, reference=True)
            old = measure(tree, tmp / "cache-old", case)
            results.append((case, new, old))
            print(row("this", case, new))
            print(row(args.rev[:7], case, old))
            if "ref_v_end" in new:
                print(f"{'':<8}reference (interval by interval, the largest command the exact laws allow): "
                      f"{new['ref_v_end'] * 3.6:.2f} km/h, peak {new['ref_F'] / 1e3:.1f} kN, commands "
                      + " ".join(f"{u:.3f}" for u in new["ref_u"]))
            if "solve" in new and "solve" in old:
                print(f"{'':<8}solve time ratio (old / this): {old['solve'] / new['solve']:.1f}x, per iteration "
                      f"{(old['solve'] / max(old['iterations'], 1)) / (new['solve'] / max(new['iterations'], 1)):.1f}x")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
