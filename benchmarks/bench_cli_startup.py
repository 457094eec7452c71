"""Start-up time of the command line against another revision, side by side in one run.

    python benchmarks/bench_cli_startup.py [REV] [--reps 7]     # default REV: 2ebe051

Each command runs in a fresh interpreter (``python -m symtrain.cli ...``), the two trees
alternately, ``--reps`` times; the figure is the median wall time.  Commands: ``--help``,
``check`` of the bundled train (parses it: CasADi and the components are needed), and
``import symtrain`` alone.  Nothing is compiled (``check`` builds no kernel), so the kernel
caches do not enter.
"""
from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time

from worktree import revision_parser, side_by_side

COMMANDS = {"symtrain --help": ["-m", "symtrain.cli", "--help"],
            "symtrain check (bundled train)": ["-m", "symtrain.cli", "check", "symtrain/data/trains/reference.yaml"],
            "import symtrain": ["-c", "import symtrain"]}


def once(tree, argv) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *argv], cwd=tree, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def main():
    ap = revision_parser(__doc__, "2ebe051")
    ap.add_argument("--reps", type=int, default=7)
    args = ap.parse_args()
    with side_by_side(args.rev, "symtrain-startup-") as trees:
        times = {(n, c): [] for n in trees for c in COMMANDS}
        for c, argv in COMMANDS.items():
            for tree in trees.values():          # warm the file system and the byte-code caches
                once(tree, argv)
            for _ in range(args.reps):
                for n, tree in trees.items():
                    times[n, c].append(once(tree, argv))
    print(f"{'command':34s} {args.rev:>10s} {'this tree':>10s} {'ratio':>7s}   (median of {args.reps}, s)")
    for c in COMMANDS:
        a, b = (statistics.median(times[n, c]) for n in trees)
        print(f"{c:34s} {a:10.3f} {b:10.3f} {b / a:7.2f}")


if __name__ == "__main__":
    main()
