"""The paper's validation study at full size, one model, on this machine.

    python benchmarks/bench_study.py [--size 1000] [--workers 2] [--scheduler ADDR]

1000 trains (3 x E.402B + Sgmmns, payloads to 3200 t / 1500 m, two locomotives at the
head, one at the rear) x 2 manoeuvres (start 0.1 m/s^2 for 60 s; emergency braking from
30 km/h), detailed coupler model, in a fresh study folder and a fresh kernel cache
(compilation included).  Prints wall time, trains per second, runs per second and the
number of kernel compilations next to the number of distinct structures.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--scheduler")
    args = ap.parse_args()
    os.environ["SYMTRAIN_CACHE"] = tempfile.mkdtemp(prefix="symtrain-study-cache-")
    from symtrain.studies.study import parse_spec, read_rows, run_study
    spec = parse_spec({"name": "paper-validation", "population": {"size": args.size, "seed": 2025},
                       "manoeuvres": ["start", "emergency_brake"],
                       "variants": {"detailed": {"coupler": "uic_screw"}}})
    out = Path(tempfile.mkdtemp(prefix="symtrain-study-"))
    t0 = time.perf_counter()
    rep = run_study(spec, out, workers=args.workers, scheduler=args.scheduler, progress=False)
    wall = time.perf_counter() - t0
    rows = read_rows(out)
    structures = {(r["n_vehicles"], r["variant"]) for r in rows}
    print(f"{args.size} trains x 2 manoeuvres = {rep.runs} runs on {args.workers} worker(s)")
    print(f"   wall time            {wall:8.1f} s  (target <= 600 s)")
    print(f"   trains per second    {args.size / wall:8.2f}")
    print(f"   runs per second      {rep.runs / wall:8.2f}")
    print(f"   failed runs          {rep.failed:8d}")
    print(f"   kernel compilations  {rep.compilations:8d}  distinct structures {len(structures)}")
    sim = sum(r["run_time_s"] for r in rows)
    print(f"   sum of run times     {sim:8.1f} s  (parallel efficiency {sim / wall / args.workers:5.2f})")


if __name__ == "__main__":
    main()
