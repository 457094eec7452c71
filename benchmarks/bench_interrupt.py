"""Faults of a study, measured: Ctrl-C latency and what a SIGKILL of the client leaves.

    python benchmarks/bench_interrupt.py [--repeat 3]

1. ``symtrain study`` (2 workers, 24 runs) gets SIGINT to its process group (a terminal's
   Ctrl-C) once a first row is on disk: seconds until it exits, its exit code, rows kept,
   processes left in its group.
2. The same study gets SIGKILL (the client only): processes of its group still alive 1 s
   later (workers must die with it).
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import hostile  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    for k in range(args.repeat):
        with tempfile.TemporaryDirectory() as d:
            proc, rows = hostile.start_study(Path(d), stderr=subprocess.PIPE)
            t0 = time.monotonic()
            os.killpg(proc.pid, signal.SIGINT)
            _, err = proc.communicate()
            dt = time.monotonic() - t0
            time.sleep(0.5)
            print(f"Ctrl-C #{k + 1}: exit {proc.returncode} after {dt:.2f} s, {len(list(rows.glob('*.json')))} "
                  f"of 24 rows kept, {len(hostile.alive(proc.pid))} processes left; says: {err.strip().splitlines()[-1]}")
        with tempfile.TemporaryDirectory() as d:
            proc, rows = hostile.start_study(Path(d), stderr=subprocess.DEVNULL)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            time.sleep(1.0)
            print(f"SIGKILL #{k + 1}: {len(hostile.alive(proc.pid))} processes of its group running 1 s later (zombies excluded)")


if __name__ == "__main__":
    main()
