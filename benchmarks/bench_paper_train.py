"""One train of the paper's study optimised with the paper preset, against another revision.

    python benchmarks/bench_paper_train.py [REV] [--population 2] [--train 0] [--objective J1] [--workers 1]

The train ``--train`` of examples/paper_population_<N>.yaml (the paper preset: its GNA, the
off-line brake; population 2 with the rear locomotive fixed), optimised once in each tree
(fresh processes, this tree first, warm caches: a first run of each builds its kernels and
is not timed), ``--workers`` processes for the candidates.  Prints the wall time per train,
the iterations, the candidates and the ratio; the two trees' rows (consist after, forces,
iterations, evaluations) must be equal, and the projection of the full study (2 populations
x 1000 trains x J1 and J2) in core-hours from this train's time.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

from worktree import revision_parser, side_by_side

_RUN = r"""
import json, time
from symtrain.input.catalogue import Catalogue
from symtrain.studies.population import generate_population
from symtrain.studies.population_optimise import _raw, optimise_train
from symtrain.studies.study import load_spec
spec = load_spec({study!r})
row = generate_population(spec.rule, {train} + 1, spec.seed, Catalogue())[{train}]
raw = _raw(spec, row)
t0 = time.perf_counter()
r = optimise_train(raw, {train}, "bench", {objective!r}, {fix_rear}, tuple(spec.manoeuvres), None,
                   spec.optimise, {workers})
wall = time.perf_counter() - t0
keep = ("ltf_before_kN", "ltf_after_kN", "lcf_before_kN", "lcf_after_kN", "iterations", "evaluations", "order",
        "population_size")
print(json.dumps(dict({{k: r[k] for k in keep}}, wall=wall)))
"""


def measure(tree, study, args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = _RUN.format(study=str(study), train=args.train, objective=args.objective,
                       fix_rear=args.population == 2, workers=args.workers)
    p = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = revision_parser(__doc__, "dec1cef")
    ap.add_argument("--population", type=int, choices=(1, 2), default=2)
    ap.add_argument("--train", type=int, default=0)
    ap.add_argument("--objective", choices=("J1", "J2"), default="J1")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--no-warm", action="store_true", help="time the first run (kernels possibly built)")
    args = ap.parse_args()
    with side_by_side(args.rev, "symtrain-paper-train-") as trees:
        study = trees["this tree"] / "examples" / f"paper_population_{args.population}.yaml"
        got = {}
        for name, tree in reversed(list(trees.items())):
            if not args.no_warm:
                measure(tree, study, args)
            got[name] = measure(tree, study, args)
    names = list(trees)
    a, b = got[names[0]], got[names[1]]
    same = {k: v for k, v in a.items() if k != "wall"} == {k: v for k, v in b.items() if k != "wall"}
    print(f"paper preset, population {args.population}, train {args.train}, {args.objective}, {args.workers} worker(s)")
    print(f"{'tree':12s} {'wall [s]':>9s} {'iterations':>10s} {'candidates':>10s} {'Z':>4s}  LTF after  LCF after")
    for n in names:
        r = got[n]
        print(f"{n:12s} {r['wall']:9.1f} {r['iterations']:10d} {r['evaluations']:10d} {r['population_size']:4d}  "
              f"{r['ltf_after_kN']:8.1f}  {r['lcf_after_kN']:8.1f}")
    print(f"wall time, this tree / {names[0]}: {b['wall'] / a['wall']:.3f}; rows equal: {'yes' if same else 'NO'}")
    for n in names:
        core_s = got[n]["wall"] * args.workers
        print(f"  {n}: projected full study (4000 optimisations at this train's cost): "
              f"{4000 * core_s / 3600:.0f} core-hours")


if __name__ == "__main__":
    main()
