"""``symtrain study`` on one study file, this checkout against another revision, measured
side by side in one run.

    python benchmarks/bench_study_compare.py [REV] [--file examples/study_small.yaml] [--workers 2]

REV (default 2ebe051) is checked out with ``git worktree`` into a temporary folder (removed
at the end).  Each tree runs the study twice in fresh output folders with its own kernel
cache: cold (every kernel compiled) and warm (the cache filled by the cold run); the trees
alternate.  Printed: wall times, runs, and their ratio.  Only the CLI is used.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from worktree import ROOT, other_revision


def run(tree: Path, cache: Path, file: Path, out: Path, workers: int) -> dict:
    env = dict(os.environ, SYMTRAIN_CACHE=str(cache), PYTHONPATH=str(tree))
    cmd = [sys.executable, "-m", "symtrain.cli", "study", str(file), "--out", str(out), "--workers", str(workers)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{tree}: {p.stderr.strip()[-2000:]}")
    rows = list((out / "rows").glob("*.json"))
    ok = sum(json.loads(r.read_text()).get("status") == "ok" for r in rows)
    return {"wall": wall, "runs": len(rows), "ok": ok}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rev", nargs="?", default="2ebe051")
    ap.add_argument("--file", default=str(ROOT / "examples" / "study_small.yaml"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    file = Path(args.file).resolve()
    with other_revision(args.rev, "symtrain-bench-study-") as (tmp, other):
        trees = {"this checkout": ROOT, args.rev: other}
        res = {}
        for phase in ("cold", "warm"):
            for name, tree in trees.items():
                res[(name, phase)] = run(tree, tmp / f"cache-{len(name)}", file, tmp / f"out-{len(name)}-{phase}",
                                         args.workers)
    print(f"symtrain study {file.name}, {args.workers} workers\n")
    print(f"   {'tree':<16}{'phase':<7}{'wall [s]':>10}{'runs':>7}{'ok':>6}")
    for (name, phase), r in res.items():
        print(f"   {name:<16}{phase:<7}{r['wall']:>10.1f}{r['runs']:>7}{r['ok']:>6}")
    for phase in ("cold", "warm"):
        a, b = res[("this checkout", phase)]["wall"], res[(args.rev, phase)]["wall"]
        print(f"   {phase}: this checkout / {args.rev} = {a / b:.3f}")


if __name__ == "__main__":
    main()
