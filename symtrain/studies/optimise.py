"""Composition optimisation by the Global Neighbourhood Algorithm (Alazzam & Lewis, 2013).

The paper's case study: reorder the wagons (with their payloads) and place the locomotives
of a given train so that the in-train forces of its manoeuvres are smallest.

* Decision: the order of all vehicles after the lead locomotive (the lead stays at the head;
  ``fix_rear`` also keeps the last locomotive at the tail).  Every candidate has the same
  vehicles, hence the same structure: one compiled kernel serves the whole optimisation.
* Fitness: ``J1`` = largest tensile force over all couplers and manoeuvres; ``J2`` =
  0.5 LTF/LTF_0 + 0.5 LCF/LCF_0 with the baseline composition's forces (so J2 = 1 for
  the baseline).  Lower is better.
* GNA: Z random candidates; each iteration makes Z/2 new random candidates (global
  search) and Z/2 neighbours of the best so far (two wagons swapped, or a locomotive moved
  by up to ``move`` places), evaluates them, keeps the best Z.  It stops after
  ``iterations`` or when the best improved by less than ``tol`` (relative) over
  ``patience`` iterations.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from symtrain.studies.study import run_dict


@dataclass
class GNAResult:
    best: list                  # best order (indices into the original consist)
    best_fitness: float
    baseline_fitness: float
    history: list = field(default_factory=list)    # best fitness after each iteration
    evaluations: int = 0
    iterations: int = 0


def gna(fitness, n: int, rng: np.random.Generator, *, size: int = 20, iterations: int = 100,
        tol: float = 1e-4, patience: int = 5, neighbour=None, random_candidate=None,
        baseline=None, evaluate_many=None) -> GNAResult:
    """Minimise ``fitness(order)`` over orders of ``n`` items (generic GNA).

    ``neighbour(order, rng)`` and ``random_candidate(rng)`` define the search space (default:
    permutations with two-element swaps); ``evaluate_many(list_of_orders)`` may evaluate a
    batch in parallel (default: one by one).
    """
    size = max(2, size - size % 2)
    random_candidate = random_candidate or (lambda r: list(r.permutation(n)))

    def swap(order, r):
        o = list(order)
        i, j = r.choice(len(o), 2, replace=False)
        o[i], o[j] = o[j], o[i]
        return o
    neighbour = neighbour or swap
    evaluate_many = evaluate_many or (lambda orders: [fitness(o) for o in orders])
    pop = [random_candidate(rng) for _ in range(size)]
    if baseline is not None:
        pop[0] = list(baseline)
    fit = list(evaluate_many(pop))
    evals = len(pop)
    base = fit[0] if baseline is not None else None
    order = np.argsort(fit)
    pop, fit = [pop[i] for i in order], [fit[i] for i in order]
    history, stall, it = [fit[0]], 0, 0
    for it in range(1, iterations + 1):
        kids = [random_candidate(rng) for _ in range(size // 2)]
        kids += [neighbour(pop[0], rng) for _ in range(size // 2)]
        kf = list(evaluate_many(kids))
        evals += len(kids)
        allp, allf = pop + kids, fit + kf
        order = np.argsort(allf, kind="stable")[:size]
        pop, fit = [allp[i] for i in order], [allf[i] for i in order]
        improved = history[-1] - fit[0] > tol * abs(history[-1])
        history.append(fit[0])
        stall = 0 if improved else stall + 1
        if stall >= patience:
            break
    return GNAResult(pop[0], fit[0], base if base is not None else float("nan"), history, evals, it)


def _forces(args):
    """Max tension and compression [N] of one consist over the manoeuvres (worker)."""
    from symtrain.input.config import parse
    from symtrain.simulation.simulator import Simulator
    consist, coupler, manoeuvres, simulation = args
    ltf = lcf = 0.0
    for m in manoeuvres:
        d = run_dict(consist, m, {"coupler": coupler}, simulation, name="candidate", output_step="1 s")
        train, cat = parse(d, "<optimise>")
        r = Simulator(train, cat).run()
        ltf, lcf = max(ltf, float(r.max_tension.max())), max(lcf, float(r.max_compression.max()))
    return ltf, lcf


@dataclass
class Composition:
    """The optimisation problem for one train (its consist as YAML entries)."""

    consist: list
    objective: str = "J1"
    manoeuvres: tuple = ("start", "emergency_brake")
    coupler: str = "uic_screw"
    fix_rear: bool = False
    move: int = 5
    simulation: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.consist[0].get("role") != "lead":
            raise ValueError("the first vehicle must be the lead locomotive")
        if self.objective not in ("J1", "J2"):
            raise ValueError("objective must be J1 or J2")
        self.body = self.consist[1:-1] if self.fix_rear else self.consist[1:]
        self.locos = [i for i, v in enumerate(self.body) if "role" in v]

    def arrange(self, order) -> list:
        tail = [self.consist[-1]] if self.fix_rear else []
        return [self.consist[0]] + [self.body[i] for i in order] + tail

    def neighbour(self, order, rng):
        o = list(order)
        pos = {v: k for k, v in enumerate(o)}
        if self.locos and rng.random() < 0.5:     # move a locomotive by up to `move` places
            k = pos[int(rng.choice(self.locos))]
            j = int(np.clip(k + rng.integers(-self.move, self.move + 1), 0, len(o) - 1))
            o.insert(j, o.pop(k))
        else:                                     # swap two wagons
            wag = [k for k, v in enumerate(o) if v not in self.locos]
            if len(wag) >= 2:
                a, b = rng.choice(wag, 2, replace=False)
                o[a], o[b] = o[b], o[a]
        return o

    def run(self, *, size=20, iterations=100, tol=1e-4, patience=5, seed=0, workers=None) -> GNAResult:
        n = len(self.body)
        jobs = lambda orders: [(self.arrange(o), self.coupler, self.manoeuvres, self.simulation)  # noqa: E731
                               for o in orders]
        workers = workers or os.cpu_count() or 1
        with ProcessPoolExecutor(max_workers=workers) as pool:
            base_ltf, base_lcf = _forces(jobs([list(range(n))])[0])

            def value(f):
                ltf, lcf = f
                if self.objective == "J1":
                    return ltf
                return 0.5 * ltf / base_ltf + 0.5 * lcf / base_lcf

            def many(orders):
                return [value(f) for f in pool.map(_forces, jobs(orders))]
            res = gna(None, n, np.random.default_rng(seed), size=size, iterations=iterations, tol=tol,
                      patience=patience, neighbour=self.neighbour, baseline=list(range(n)),
                      evaluate_many=many)
        res.baseline_fitness = value((base_ltf, base_lcf))
        return res


def consist_of(train) -> list:
    """YAML consist entries of a :class:`~symtrain.input.train.Train` (payloads as % of capacity)."""
    out = []
    for v in train.vehicles:
        if v.is_loco:
            e = {"type": v.type.name, "role": v.role}
            if v.role == "remote":
                e["radio_delay"] = f"{v.radio_delay} s"
        else:
            cap = v.type.params["capacity"]
            e = {"type": v.type.name, "payload": f"{100 * v.payload / cap if cap else 0:.6f} %"}
        out.append(e)
    return out
