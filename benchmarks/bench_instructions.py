"""Instructions per step of the batched kernel, by law, against another revision.

    python benchmarks/bench_instructions.py [REV] [--seconds 1] [--manoeuvre start]   # default REV: HEAD~1

Counts with valgrind's callgrind the machine instructions (``Ir``) that four candidates of
the paper's population 2 (train 0, the paper preset's set-up, rear locomotive fixed)
execute in the batched kernel (one lane each, AVX2) over ``--seconds`` of the manoeuvre,
and splits them by the lane function of the generated C they belong to: the component
laws (coupler, vehicle, slow vehicle quantities, locomotive creep and slip, driver) and
the step's glue (the integration scheme's stage sums, the selections and concatenations).
Instruction counts are exact and do not depend on the machine's load, so the ratio is
reproducible; they are not cycles (a division or a libm call counts one), so the
wall-clock benchmarks (``bench_candidates.py``, ``bench_paper_train.py``) confirm them.

The lane C is compiled with ``-g`` (line tables only; the generated instructions are the
same) into a private kernel cache per tree, removed at the end.  Calls into libm (``exp``,
``atan`` of the creep law) are counted in the total, not in the laws.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from worktree import revision_parser, side_by_side

_RUN = r"""
import dataclasses, json, sys
from dataclasses import replace
import numpy as np
import symtrain.codegen.batch as B
_options = B.batch_options
B.batch_options = lambda o, l: (lambda r: dataclasses.replace(r, flags=r.flags + ("-g",)))(_options(o, l))
from symtrain.input.catalogue import Catalogue
from symtrain.studies.optimise import Composition, _train_of, arranged
from symtrain.studies.population import generate_population
from symtrain.studies.population_optimise import _raw
from symtrain.studies.study import load_spec
spec = load_spec({study!r})
raw = _raw(spec, generate_population(spec.rule, 1, spec.seed, Catalogue())[0])
prob = Composition(raw, "<t>", objective="J1", fix_rear=True, manoeuvres=tuple(spec.manoeuvres))
rng = np.random.default_rng(0)
train, _, sim = _train_of(raw, "<t>", {manoeuvre!r}, None)
trains = [arranged(train, list(rng.permutation(prob.n)), True) for _ in range(sim.batch.width)]
trains = [replace(t, simulation=replace(t.simulation, duration={seconds!r})) for t in trains]
res = sim.run_many(trains, batch=True)
print(json.dumps({{"steps": res[0].steps, "lanes": sim.batch.width, "vehicles": len(train.vehicles),
                  "ext": [r.ext.tolist() for r in res]}}))
"""

_LINE = re.compile(r"-- line (\d+) -")
_COUNT = re.compile(r"\s*([\d,]+|\.)\s(.*)")
_DEF = re.compile(r"\s*(?:static |VISIBLE )?(?:inline )?(?:__attribute__\(\(\w+\)\) )?(?:vd|void) (\w+)\(")
# lane functions by the law they evaluate (the emitter names them <prefix>L<n>_<Function name>)
_LAWS = (("pneumatic brake (distributors, pipe; off-line lanes)", re.compile(r"distributor|bp_face|pneu|brake_valve|valves")),
         ("coupler", re.compile(r"uic_screw|coupler|buffer|hook|dac|cp_")),
         ("slow vehicle (track, brake)", re.compile(r"vehicle_slow|vehicles_slow")),
         ("vehicle", re.compile(r"vehicle")),
         ("locomotive (creep, slip)", re.compile(r"loco|creep|slip|v_exp|v_atan|v_tanh|v_sqrt")),
         ("driver", re.compile(r"driver")),
         ("step glue (stages, selections, copies)", re.compile(r"L1_step")))


def _law(function: str) -> str:
    for name, pat in _LAWS:
        if pat.search(function):
            return name
    return "other"


def _profile(tree: Path, tmp: Path, study: Path, manoeuvre: str, seconds: float) -> dict:
    cache = tmp / f"cache-{tree.name}"
    env = dict(os.environ, PYTHONPATH=str(tree), SYMTRAIN_CACHE=str(cache))
    code = _RUN.format(study=str(study), manoeuvre=manoeuvre, seconds=seconds)
    subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, check=True, capture_output=True)  # compiled
    out = tmp / f"callgrind-{tree.name}.out"
    p = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, "-c", code],
                       cwd=tree, env=env, check=True, capture_output=True, text=True)
    run = json.loads(p.stdout.strip().splitlines()[-1])
    entries = {f.name: f for f in cache.glob("*/*_lanes.c")}      # lane sources by file name
    # the line tables name the folder a library was built in (renamed into the cache
    # afterwards): that name is pointed at the cache entry so callgrind_annotate finds the source
    for path in set(re.findall(r"^c?f[lie]=\(\d+\) (/.*_lanes\.c)$", out.read_text(), re.M)):
        built = Path(path)
        if built.name in entries and not built.parent.exists() and built.parent.parent == cache:
            built.parent.symlink_to(entries[built.name].parent, target_is_directory=True)
    ann = subprocess.run(["callgrind_annotate", "--inclusive=no", "--auto=yes", "--show-percs=no", str(out)],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    laws: dict[str, int] = {}
    funcs: dict[str, int] = {}
    library = 0
    for line in ann:            # the function table: every function of the lane libraries
        m = re.match(r"\s*([\d,]+)\s+\S+ \[(.*)\]$", line)
        if m and Path(m.group(2)).parent.parent == cache:
            library += int(m.group(1).replace(",", ""))
    for i, line in enumerate(ann):
        if not (line.startswith("-- Auto-annotated source") and line.endswith("_lanes.c")):
            continue
        source = entries[Path(line.split(": ", 1)[1].strip()).name]
        owner, cur = {}, "prelude"
        for n, s in enumerate(source.read_text().splitlines(), 1):
            d = _DEF.match(s)
            if d:
                cur = d.group(1).split("__")[-1]
            owner[n] = cur
        lineno = None
        for l in ann[i + 2:]:          # past the header and its rule
            if l.startswith("-----") or (l.startswith("-- ") and not _LINE.match(l)):
                break                     # the next file's section or the summary
            lm = _LINE.match(l)
            if lm:
                lineno = int(lm.group(1))
                continue
            cm = _COUNT.match(l)
            if not cm or lineno is None or cm.group(2).lstrip().startswith("=>"):
                continue
            if cm.group(1) != ".":
                c = int(cm.group(1).replace(",", ""))
                f = owner.get(lineno, "?")
                funcs[f] = funcs.get(f, 0) + c
                laws[_law(f)] = laws.get(_law(f), 0) + c
            lineno += 1
    per = run["steps"] * run["lanes"]       # train-steps
    return {"run": run, "laws": {k: v / per for k, v in laws.items()},
            "functions": {k: v / per for k, v in funcs.items()}, "total": library / per}


def main():
    ap = revision_parser(__doc__, "HEAD~1")
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--manoeuvre", default="start", choices=("start", "emergency_brake"))
    ap.add_argument("--functions", action="store_true", help="also list every lane function")
    args = ap.parse_args()
    if not 0.01 <= args.seconds <= 60:                 # (NaN fails too)
        ap.error(f"--seconds {args.seconds}: expected 0.01 to 60 s of the manoeuvre (callgrind runs ~50x slower)")
    if subprocess.run(["git", "-C", str(Path(__file__).resolve().parents[1]), "rev-parse", "--verify", "--quiet",
                       f"{args.rev}^{{commit}}"], capture_output=True).returncode:
        ap.error(f"{args.rev}: not a revision of this repository")
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        sys.exit("bench_instructions: needs valgrind (apt-get install valgrind)")
    tmp = Path(tempfile.mkdtemp(prefix="symtrain-instructions-"))
    try:
        with side_by_side(args.rev, "symtrain-instructions-tree-") as trees:
            study = trees["this tree"] / "examples" / "paper_population_2.yaml"
            got = {name: _profile(tree, tmp, study, args.manoeuvre, args.seconds) for name, tree in trees.items()}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    a, b = (got[n] for n in got)
    names = list(got)
    r = a["run"]
    print(f"instructions (callgrind Ir) per train and step: paper population 2 train 0 ({r['vehicles']} vehicles), "
          f"{args.manoeuvre}, {r['lanes']} candidates in {r['lanes']} lanes, {r['steps']} steps")
    print(f"{'law':40s} {names[0]:>12s} {names[1]:>12s} {'ratio':>7s}")
    keys = sorted(set(a["laws"]) | set(b["laws"]), key=lambda k: -a["laws"].get(k, 0))
    for k in keys:
        x, y = a["laws"].get(k, 0.0), b["laws"].get(k, 0.0)
        if max(x, y) < 1:
            continue                      # (stray lines outside the laws: below one per step)
        print(f"{k:40s} {x:12.0f} {y:12.0f} {y / x if x else float('nan'):7.3f}")
    sa, sb = sum(a["laws"].values()), sum(b["laws"].values())
    print(f"{'all lane functions':40s} {sa:12.0f} {sb:12.0f} {sb / sa:7.3f}")
    print(f"{'the kernel libraries (+ loop, output)':40s} {a['total']:12.0f} {b['total']:12.0f} "
          f"{b['total'] / a['total'] if a['total'] else float('nan'):7.3f}")
    print("extremes of every candidate equal in both trees:", "yes" if a["run"]["ext"] == b["run"]["ext"] else "NO")
    if args.functions:
        for name in names:
            print(f"\n{name}:")
            for k, v in sorted(got[name]["functions"].items(), key=lambda kv: -kv[1]):
                print(f"  {v:10.0f}  {k}")


if __name__ == "__main__":
    main()
