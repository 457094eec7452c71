"""Ctrl-C on every long command, measured: seconds from SIGINT (to the process group, as a
terminal sends it) to the exit, the exit code, what it said and what it left.

    python benchmarks/bench_ctrl_c.py [--only NAME ...]

Each command runs in a fresh folder (the kernel cache warm from earlier runs); the delay
before the signal is chosen well inside the command's long phase.
The target of issue 23: exit 130 within 1 s, finished results kept, nothing half-written.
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

# (name, argv, seconds before Ctrl-C: each a run of its own)
CASES = (
    ("rig cycle (16 M steps)", ["rig", "--coupler", "uic_screw", "--cycles", "1000", "--rate", "10 mm/s"], (2, 4, 6)),
    ("rig fit (80 k samples)", ["rig", "--coupler", "uic_screw", "--fit", "loop.csv"], (1, 2, 3)),
    ("drive horizon (reference train)", ["drive"], (5, 10, 15)),
    ("drive route (reference train, 5 km)", ["drive", "--distance", "5 km", "--arrival", "600 s"], (4, 6, 8, 12)),
    ("sensitivity (reference train)", ["sensitivity"], (4, 8)),
    ("optimise (reference train)", ["optimise", "--iterations", "100", "--out", "best.yaml"], (4, 8)),
    ("export fmu (reference train)", ["export", "--target", "fmu", "--out", "gen"], (1, 3)),
)


def _loop(folder: Path) -> None:
    """An 80 000-sample measured loop: the catalogue screw coupling's own rig history (4 cycles)."""
    subprocess.run([sys.executable, "-m", "symtrain.cli", "rig", "--coupler", "uic_screw", "--cycles", "4", "--out", "src"],
                   cwd=folder, check=True, capture_output=True)
    (folder / "loop.csv").write_bytes((folder / "src" / "history.csv").read_bytes())


def measure(argv, delay: float, folder: Path):
    p = subprocess.Popen([sys.executable, "-m", "symtrain.cli", *argv], cwd=folder, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(delay)
    if p.poll() is not None:
        out, err = p.communicate()
        return None, p.returncode, f"finished before the signal: {err.strip()[-100:]}"
    t0 = time.monotonic()
    os.killpg(p.pid, signal.SIGINT)
    try:
        out, err = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        return None, None, "no exit within 120 s"
    return time.monotonic() - t0, p.returncode, " | ".join(err.strip().splitlines()[-2:])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*", help="substrings of the case names")
    args = ap.parse_args()
    print(f"{'command':38s} {'signal':>6s} {'after':>7s} {'exit':>5s}  left in the folder / says")
    for name, argv, delays in CASES:
        if args.only and not any(o in name for o in args.only):
            continue
        for delay in delays:
            with tempfile.TemporaryDirectory() as d:
                folder = Path(d)
                if "--fit" in argv:
                    _loop(folder)
                before = {p.name for p in folder.iterdir()}
                dt, code, says = measure(argv, delay, folder)
                left = sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                              if p.relative_to(folder).parts[0] not in before)
                shown = "-" if dt is None else f"{dt:.2f} s"
                print(f"{name:38s} {delay:5g}s {shown:>7s} {str(code):>5s}  {left[:2] or 'nothing'}; {says[:90]}",
                      flush=True)


if __name__ == "__main__":
    main()
