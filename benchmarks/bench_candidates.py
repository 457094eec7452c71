"""Cost of one composition candidate with the paper's brake route, against another revision.

    python benchmarks/bench_candidates.py [REV] [--candidates 20] [--rounds 2]   # default REV: dec1cef

The first train of examples/paper_population_2.yaml (the paper preset's set-up: the off-line
pneumatic brake), ``--candidates`` random arrangements (rear locomotive fixed) per round,
each round new ones (no pneumatic series shared between rounds), run through
``Simulator.run_many`` in the batched kernel as the optimiser runs them, in the start and in
the emergency brake, one core; the two trees alternately, fresh processes, the best round.
Every candidate's extremes must be equal in both trees (checked).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

from worktree import revision_parser, side_by_side

_RUN = r"""
import json, time
import numpy as np
from symtrain.input.catalogue import Catalogue
from symtrain.studies.optimise import Composition, _train_of, arranged
from symtrain.studies.population import generate_population
from symtrain.studies.population_optimise import _raw
from symtrain.studies.study import load_spec
spec = load_spec({study!r})
raw = _raw(spec, generate_population(spec.rule, 1, spec.seed, Catalogue())[0])
prob = Composition(raw, "<t>", objective="J1", fix_rear=True, manoeuvres=tuple(spec.manoeuvres))
rng = np.random.default_rng(0)
sets = [[list(rng.permutation(prob.n)) for _ in range({n})] for _ in range({rounds} + 1)]
out = {{}}
for m in spec.manoeuvres:
    train, _, sim = _train_of(raw, "<t>", m, None)
    sim.run_many([arranged(train, sets[0][0], True)], batch=True)       # built, loaded
    best, ext = 1e9, []
    for orders in sets[1:]:
        trains = [arranged(train, o, True) for o in orders]
        t0 = time.perf_counter()
        res = sim.run_many(trains, batch=True)
        best = min(best, time.perf_counter() - t0)
        ext.append([r.ext.tolist() for r in res])
    out[m] = {{"s": best / {n}, "ext": ext, "vehicles": len(train.vehicles)}}
print(json.dumps(out))
"""


def measure(tree, study, n, rounds) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    p = subprocess.run([sys.executable, "-c", _RUN.format(study=str(study), n=n, rounds=rounds)], cwd=tree, env=env,
                       capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = revision_parser(__doc__, "dec1cef")
    ap.add_argument("--candidates", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2, help="alternating measurements per tree")
    args = ap.parse_args()
    with side_by_side(args.rev, "symtrain-candidates-") as trees:
        study = trees["this tree"] / "examples" / "paper_population_2.yaml"
        got = {n: [] for n in trees}
        for _ in range(args.repeats):
            for name, tree in trees.items():
                got[name].append(measure(tree, study, args.candidates, args.rounds))
    names = list(trees)
    mans = list(got[names[0]][0])
    same = all(r[m]["ext"] == got[names[0]][0][m]["ext"] for n in names for r in got[n] for m in mans)
    print(f"one candidate of the paper's population 2 (train 0, {got[names[0]][0][mans[0]]['vehicles']} vehicles, "
          f"off-line brake), batched kernel, one core; s per candidate, best of {args.repeats} x {args.rounds} "
          f"rounds of {args.candidates}")
    print(f"{'manoeuvre':18s} {names[0]:>10s} {names[1]:>10s} {'ratio':>7s}")
    tot = {n: 0.0 for n in names}
    for m in mans:
        a, b = (min(r[m]["s"] for r in got[n]) for n in names)
        tot[names[0]] += a
        tot[names[1]] += b
        print(f"{m:18s} {a:10.4f} {b:10.4f} {b / a:7.3f}")
    print(f"{'both (whole runs)':18s} {tot[names[0]]:10.4f} {tot[names[1]]:10.4f} {tot[names[1]] / tot[names[0]]:7.3f}")
    print("extremes of every candidate equal in both trees:", "yes" if same else "NO")


if __name__ == "__main__":
    main()
