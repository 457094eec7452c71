"""Run the whole hostile-input corpus (tests/hostile.py) and count the outcome classes.

    python benchmarks/hostile_corpus.py [--quick] [--list]

Prints, per class (clean: error / stop / ok; defects: traceback, signal, hang, outside,
bad-exit, nonsense-ok), the number of cases, and every defect with its last line.
"""
from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import hostile  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the reproductions only")
    ap.add_argument("--list", action="store_true", help="print every case's outcome")
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--others", action="store_true",
                    help="the reproductions through optimise, sensitivity and drive instead of run")
    args = ap.parse_args()
    cases = hostile.corpus(full=not (args.quick or args.others))
    counts = collections.Counter()
    defects = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for k, case in enumerate(cases):
            box = Path(tmp) / f"c{k}"
            box.mkdir()
            kind, o = hostile.judge(case, box, args.timeout, others=args.others)
            counts[(case.kind, kind)] += 1
            if kind not in hostile.CLEAN:
                defects.append((case.label, kind, o.detail))
            if args.list:
                print(f"{kind:12s} {case.label}  | {o.detail[:120]}")
    print(f"{len(cases)} cases in {time.perf_counter() - t0:.0f} s")
    for (file_kind, kind), n in sorted(counts.items()):
        print(f"  {file_kind:6s} {kind:12s} {n:5d}")
    print(f"defects: {len(defects)}")
    for label, kind, detail in defects:
        print(f"  [{kind}] {label}: {detail[:160]}")


if __name__ == "__main__":
    main()
