"""Run the whole hostile-input corpus (tests/hostile.py) and count the outcome classes.

    python benchmarks/hostile_corpus.py [--quick] [--list] [--others] [--commands [--before REV]]

Prints, per class (clean: error / stop / ok; defects: traceback, signal, hang, outside,
bad-exit, nonsense-ok), the number of cases, and every defect with its last line.

``--commands``: the commands and inputs built since issue 8 (issue 23: every flag of rig,
drive, sensitivity, optimise and export --target fmu mutated, and the measured loops and
pressure series mutated as files), with the peak memory of the largest refused input.
``--before REV`` runs the same cases on revision REV (a git worktree) first and prints both
tables side by side.
"""
from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(1, str(HERE))
import hostile  # noqa: E402

DEFECTS = ("traceback", "signal", "hang", "outside", "bad-exit", "nonsense-ok")


def run(cases, timeout, others=False, listing=False):
    """(counts per (file kind, outcome), defects, largest refused peak (MiB, label), seconds)."""
    counts = collections.Counter()
    defects = []
    peak = (0.0, "")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for k, case in enumerate(cases):
            box = Path(tmp) / f"c{k}"
            box.mkdir()
            kind, o = hostile.judge(case, box, timeout, others=others)
            group = case.label.split(":")[0] if case.kind == "command" else case.kind
            counts[(group, kind)] += 1
            if kind not in hostile.CLEAN:
                defects.append((case.label, kind, o.detail))
            if kind == "error" and o.peak_mib > peak[0]:
                peak = (o.peak_mib, case.label)
            if listing:
                print(f"{kind:12s} {case.label!r}  | {o.detail[:120]!r}", flush=True)
    return counts, defects, peak, time.perf_counter() - t0


def table(counts):
    groups = sorted({g for g, _ in counts})
    rows = []
    for g in groups:
        n = sum(v for (gg, _), v in counts.items() if gg == g)
        rows.append((g, n, *(counts[(g, k)] for k in ("error", "stop", "ok")),
                     *(counts[(g, k)] for k in DEFECTS)))
    return rows


def show(title, res):
    counts, defects, peak, dt = res
    print(f"\n{title}: {sum(counts.values())} cases in {dt:.0f} s")
    print(f"  {'surface':22s} {'cases':>5s} {'error':>5s} {'stop':>4s} {'ok':>4s} " +
          " ".join(f"{k:>9s}" for k in DEFECTS))
    for g, n, e, s, o, *d in table(counts):
        print(f"  {g:22s} {n:5d} {e:5d} {s:4d} {o:4d} " + " ".join(f"{x:9d}" for x in d))
    tot = collections.Counter()
    for (_, k), v in counts.items():
        tot[k] += v
    print(f"  {'all':22s} {sum(tot.values()):5d} {tot['error']:5d} {tot['stop']:4d} {tot['ok']:4d} " +
          " ".join(f"{tot[k]:9d}" for k in DEFECTS))
    print(f"  largest peak memory of a refused input: {peak[0]:.0f} MiB ({peak[1]})")
    print(f"defects: {len(defects)}")
    for label, kind, detail in defects:
        print(f"  [{kind}] {label!r}: {detail[:160]!r}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the reproductions only")
    ap.add_argument("--list", action="store_true", help="print every case's outcome")
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--others", action="store_true",
                    help="the reproductions through optimise, sensitivity and drive instead of run")
    ap.add_argument("--commands", action="store_true", help="the newer commands' flags and input files")
    ap.add_argument("--before", help="with --commands: run the cases on this revision too (side by side)")
    ap.add_argument("--every", type=int, default=1, help="every n-th case only")
    args = ap.parse_args()
    if args.commands:
        cases = (hostile.command_cases() + hostile.file_cases())[::args.every]
    else:
        cases = hostile.corpus(full=not (args.quick or args.others))[::args.every]
    if args.before:
        # the old tree's package first on the path, in a fresh interpreter (one symtrain per process)
        import subprocess
        from worktree import other_revision
        with other_revision(args.before, "symtrain-hostile-") as (_, tree):
            cmd = [sys.executable, __file__, "--commands", "--timeout", str(args.timeout), "--every", str(args.every)]
            cmd += ["--list"] if args.list else []
            env = {**__import__("os").environ, "PYTHONPATH": str(tree)}
            print(f"== before: {args.before}", flush=True)
            subprocess.run(cmd, env=env, check=False)
        print("\n== now", flush=True)
        show("now", run(cases, args.timeout, listing=args.list))
        return
    import symtrain
    where = Path(symtrain.__file__).resolve().parent.parent
    show(f"tree {where}", run(cases, args.timeout, others=args.others, listing=args.list))


if __name__ == "__main__":
    main()
