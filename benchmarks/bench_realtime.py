"""Real-time figures of the stepping library, measured in C (no Python in the loop).

    python benchmarks/bench_realtime.py [train.yaml]     # default: the bundled reference train

Exports the stepping library of the train (``symtrain export --target lib``) into a
temporary folder, adds a timing host that replays the 60 s start manoeuvre and times every
``step`` (set_command + step + get_outputs, i.e. one HiL cycle) with CLOCK_MONOTONIC, and
prints: median, 99th and 99.9th percentile and maximum wall time per step, the memory the
caller must supply (sizeof(symtrain_stepper_mem)) and the library's code size, and the
headroom against 1 ms and 5 ms real-time steps (budget / worst case).  The same run is
repeated with the single-precision build to report what it loses at the force peaks.
"""
from __future__ import annotations

import argparse
import copy
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symtrain import DEFAULT_TRAIN, Simulator, parse  # noqa: E402
from symtrain.simulation.export import export_library  # noqa: E402

TIMING = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "symtrain_stepper.h"
#include "symtrain_train.h"
static symtrain_stepper_mem mem;
static double y[SYMTRAIN_NY];
static double* load(const char* f, long n) {
  FILE* fh = fopen(f, "rb"); double* a = malloc(sizeof(double) * (size_t)n);
  if (!fh || !a || fread(a, sizeof(double), (size_t)n, fh) != (size_t)n) { fprintf(stderr, "%s\n", f); exit(2); }
  fclose(fh); return a;
}
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(void) {
  double* S0 = load("S0.bin", SYMTRAIN_NS); double* P = load("P.bin", SYMTRAIN_NP);
  double* U = load("commands.bin", SYMTRAIN_REPLAY_STEPS * (SYMTRAIN_NL > 0 ? SYMTRAIN_NL : 1));
  double* dt = malloc(sizeof(double) * SYMTRAIN_REPLAY_STEPS);
  double tmax = 0, cmax = 0;
  if (SYMTRAIN_INIT(&mem, S0, P, 0.0, SYMTRAIN_REPLAY_H, SYMTRAIN_REPLAY_DELAY, SYMTRAIN_REPLAY_HOLD)) return 1;
  for (long k = 0; k < SYMTRAIN_REPLAY_STEPS; ++k) {
    double t0 = now();
    SYMTRAIN_SET_COMMAND(&mem, U + k * SYMTRAIN_NL);
    SYMTRAIN_GET_OUTPUTS(&mem, y);
    int st = k + 1 < SYMTRAIN_REPLAY_STEPS ? SYMTRAIN_STEP(&mem) : 0;
    dt[k] = now() - t0;
    if (st) return 1;
    for (int c = 0; c < SYMTRAIN_NC; ++c) { double f = y[SYMTRAIN_Y_F + c]; if (f > tmax) tmax = f; if (-f > cmax) cmax = -f; }
  }
  FILE* o = fopen("times.bin", "wb"); fwrite(dt, sizeof(double), SYMTRAIN_REPLAY_STEPS, o); fclose(o);
  printf("%zu %.9e %.9e\n", sizeof(mem), tmax, cmax);
  return 0;
}
"""


def build_and_time(folder: Path, extra_flags: list[str]) -> tuple[np.ndarray, int, float, float]:
    (folder / "timing.c").write_text(TIMING)
    gen = next(folder.glob("*_gen.c")).name
    exe = folder / ("timing" + ("-float" if extra_flags else ""))
    subprocess.run(["cc", "-O2", "-std=c99", "-ffp-contract=off", "-Wno-unused-parameter", *extra_flags,
                    "-I.", "-o", str(exe), "timing.c", gen, "stepper.c", "-lm"], cwd=folder, check=True)
    out = subprocess.run([str(exe)], cwd=folder, check=True, capture_output=True, text=True).stdout.split()
    return np.fromfile(folder / "times.bin"), int(out[0]), float(out[1]), float(out[2])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("train", nargs="?", default=str(DEFAULT_TRAIN))
    ap.add_argument("--duration", default="60 s")
    args = ap.parse_args()
    d = yaml.safe_load(Path(args.train).read_text())
    d.setdefault("simulation", {})["duration"] = args.duration
    train, cat = parse(copy.deepcopy(d), args.train)
    with tempfile.TemporaryDirectory(prefix="symtrain-rt-") as tmp:
        folder = export_library(train, cat, Path(tmp))
        subprocess.run(["make", "-s", "libsymtrain.a"], cwd=folder, check=True)
        code = subprocess.run(["size", "libsymtrain.a"], cwd=folder, capture_output=True, text=True).stdout
        text = sum(int(line.split()[0]) for line in code.splitlines()[1:] if line.split())
        times, mem, tmax, cmax = build_and_time(folder, [])
        _, _, ftmax, fcmax = build_and_time(folder, ["-Dcasadi_real=float"])
    res = Simulator(train, cat).run()
    us = times * 1e6
    worst = us.max()
    print(f"stepping library, {train.name}: {len(train.vehicles)} vehicles, step {train.simulation.step * 1e3:g} ms, "
          f"{len(times)} steps (one HiL cycle: set_command + get_outputs + step), one core\n")
    print(f"   median {np.median(us):8.1f} us   p99 {np.percentile(us, 99):8.1f} us   "
          f"p99.9 {np.percentile(us, 99.9):8.1f} us   max {worst:8.1f} us")
    print(f"   headroom: 1 ms step {1000 / worst:6.1f}x (worst case), {1000 / np.percentile(us, 99.9):6.1f}x (p99.9);"
          f"  5 ms step {5000 / worst:6.1f}x (worst case)")
    print(f"   memory supplied by the caller: {mem / 1024:.1f} KiB (of which the radio-delay ring "
          f"{4096 * (len(train.locos) + 1) * 8 / 1024:.1f} KiB); library code {text / 1024:.1f} KiB")
    print(f"   max tension / compression: double {tmax / 1e3:.3f} / {cmax / 1e3:.3f} kN "
          f"(simulator, every step: {res.max_tension.max() / 1e3:.3f} / {res.max_compression.max() / 1e3:.3f} kN)")
    print(f"   single-precision build:    {ftmax / 1e3:.3f} / {fcmax / 1e3:.3f} kN "
          f"({100 * (ftmax / tmax - 1):+.2f} % / {100 * (fcmax / cmax - 1):+.2f} %)")


if __name__ == "__main__":
    main()
