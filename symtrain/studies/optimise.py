"""Composition optimisation by the Global Neighbourhood Algorithm (Alazzam & Lewis, 2013).

The paper's case study: reorder the wagons (with their payloads) and place the locomotives
of a given train so that the in-train forces of its manoeuvres are smallest.

* Decision: the order of all vehicles after the lead locomotive (the lead stays at the head;
  ``fix_rear`` also keeps the last locomotive at the tail).  Every candidate has the same
  vehicles, hence the same structure: one compiled kernel serves the whole optimisation.
  A candidate is the input file's train reordered (:func:`arranged`): its track, brake,
  simulation settings, custom types and manoeuvre are kept; a locomotive moved away from
  the head becomes radio-remote (see :func:`arranged` for the rule).
* Fitness: ``J1`` = largest tensile force over all couplers and manoeuvres; ``J2`` =
  0.5 LTF/LTF_0 + 0.5 LCF/LCF_0 with the baseline composition's forces (so J2 = 1 for
  the baseline; a baseline force below 1 kN, e.g. braking tension, normalises by 1 kN).  Lower is better.
* GNA (:mod:`symtrain.studies.gna`, its settings and the ``symtrain`` / ``paper`` presets):
  Z random candidates; each iteration makes Z/2 new random candidates (global search) and
  Z/2 neighbours of the best so far, evaluates them, keeps the best Z.
"""
from __future__ import annotations

import contextlib
import copy
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from symtrain.studies.composition_result import CompositionResult
from symtrain.studies.gna import GNAResult, GnaSettings, Neighbourhood, gna
from symtrain.studies.study import DURATIONS, MANOEUVRES


_PARSED: dict = {}
BATCH_PAYS = 32     # candidates of a search from which its batched kernel is built
J2_FLOOR = 1e3      # [N] J2 normaliser of a baseline force below it


def _train_of(raw: dict, file: str, manoeuvre, duration: str | None = None):
    """The train of a file (``manoeuvre``: None for the file's own, else a standard one with
    its standard duration or ``duration``), its catalogue and its Simulator: parsed, built
    and loaded once per worker (every arrangement has the same structure, so the kernel,
    its cache key and the loaded library serve every candidate the worker evaluates)."""
    import json

    from symtrain.input.config import parse
    from symtrain.simulation.simulator import Simulator
    key = (json.dumps(raw, sort_keys=True, default=str), file, manoeuvre, duration)
    if key not in _PARSED:
        d = copy.deepcopy(raw)
        if manoeuvre is not None:
            d["manoeuvre"] = copy.deepcopy(MANOEUVRES[manoeuvre])
            sim = dict(d.get("simulation") or {})
            sim["duration"] = duration or DURATIONS[manoeuvre]
            if manoeuvre != "start":
                sim["stop_when_stopped"] = True
            d["simulation"] = sim
        _PARSED.clear() if len(_PARSED) > 8 else None
        train, cat = parse(d, file)
        _PARSED[key] = (train, cat, Simulator(train, cat))
    return _PARSED[key]


def arranged(train, order, fix_rear: bool):
    """``train`` with its vehicles after the lead in ``order`` (indices into the body: the
    vehicles after the lead, and before the last one with ``fix_rear``).

    Operating rule for the locomotives: the lead stays at the head; a locomotive in the
    unbroken block of locomotives right behind the lead is wired to it (``multiple``, no
    delay); every other locomotive is radio-remote with the train's radio delay (that of
    its remote locomotives, 1 s if it has none).  Couplings keep their place in the train.
    """
    vs = list(train.vehicles)
    body = vs[1:-1] if fix_rear else vs[1:]
    new = [vs[0]] + [body[i] for i in order] + ([vs[-1]] if fix_rear else [])
    delays = [v.radio_delay for v in vs if v.role == "remote"]
    delay = delays[0] if delays else 1.0
    out, head_block = [new[0]], True
    for v in new[1:]:
        if v.is_loco:
            role = "multiple" if head_block else "remote"
            v = replace(v, role=role, radio_delay=0.0 if role == "multiple" else delay)
        else:
            head_block = False
        out.append(v)
    return replace(train, vehicles=tuple(out))


def fitness_weights(objective: str, base: tuple) -> tuple:
    """(w_t, w_c): the fitness is ``w_t * max tension + w_c * max compression`` [N].  J1:
    (1, 0), the max tension; J2: the mean of the two, each per the baseline's (``base``:
    its (max tension, max compression) [N]; a force the baseline does not have, e.g. braking
    tension ~ 0, per 1 kN)."""
    if objective == "J1":
        return 1.0, 0.0
    return 0.5 / max(base[0], J2_FLOOR), 0.5 / max(base[1], J2_FLOOR)


def fitness_of(objective: str, ltf: float, lcf: float, base: tuple) -> float:
    """The fitness of forces ``ltf``, ``lcf`` [N] (:func:`fitness_weights`).  It grows with
    either force, so the forces of some manoeuvres, or of part of a run, bound the fitness of
    the whole from below."""
    w_t, w_c = fitness_weights(objective, base)
    return w_t * ltf + w_c * lcf


def _in_manoeuvre(raw, file, order, fix_rear, manoeuvre, duration, bound=None) -> tuple:
    """(max tension [N], max compression [N], simulated time [s], complete) of one
    arrangement in one manoeuvre; ``bound``: stop the run once the forces reach it
    (:meth:`~symtrain.simulation.simulator.Simulator.run`), then the forces so far and
    ``complete`` False."""
    train, _, sim = _train_of(raw, file, manoeuvre, duration)
    r = sim.run(train=arranged(train, order, fix_rear), bound=bound)
    return (float(r.max_tension.max()), float(r.max_compression.max()), float(r.t[-1]),
            not r.meta.get("bound_reached", False))


def _bound(objective: str, base: tuple, ltf: float, lcf: float, worse_than: float) -> tuple:
    """The run bound (:meth:`Simulator.run`) at which a candidate with forces ``ltf``,
    ``lcf`` so far reaches fitness ``worse_than``."""
    from symtrain.codegen.entry import bound_of
    w_t, w_c = fitness_weights(objective, base)
    return bound_of(w_tension=w_t, w_compression=w_c, t_floor=ltf, c_floor=lcf, j=worse_than)


def _per_manoeuvre(args) -> list:
    """:func:`_in_manoeuvre` of one arrangement in each manoeuvre, in order."""
    raw, file, order, fix_rear, manoeuvres, duration, _ = args
    return [_in_manoeuvre(raw, file, order, fix_rear, m, duration)[:3] for m in manoeuvres]


def _forces(args):
    """Max tension and compression [N] of one arrangement over the manoeuvres (worker), and
    whether they are complete.  With ``drop = (objective, baseline forces, worse_than)`` the
    candidate is dropped as soon as its fitness so far is no better than ``worse_than``
    (the rest of the run and the remaining manoeuvres can only raise it): every run stops
    at the step where its forces reach that (:func:`_bound`); forces so far, False."""
    raw, file, order, fix_rear, manoeuvres, duration, drop = args
    ltf = lcf = 0.0
    for m in manoeuvres:
        bound = _bound(drop[0], drop[1], ltf, lcf, drop[2]) if drop is not None else None
        t, c, _, whole = _in_manoeuvre(raw, file, order, fix_rear, m, duration, bound)
        ltf, lcf = max(ltf, t), max(lcf, c)
        if not whole or (drop is not None and fitness_of(drop[0], ltf, lcf, drop[1]) >= drop[2]):
            return ltf, lcf, False
    return ltf, lcf, True


def _forces_batch(args) -> list:
    """:func:`_forces` of several arrangements (one worker's share of a GNA batch), the
    candidates of each manoeuvre run together in the SIMD lanes of the batched kernel
    (:meth:`~symtrain.simulation.simulator.Simulator.run_many`), each with its own bound;
    the same values as :func:`_forces` of each, in order."""
    raw, file, orders, fix_rear, manoeuvres, duration, drop, batch = args
    n = len(orders)
    ltf, lcf = [0.0] * n, [0.0] * n
    alive, whole = [True] * n, [True] * n
    for m in manoeuvres:
        idx = [i for i in range(n) if alive[i]]
        if not idx:
            break
        train, _, sim = _train_of(raw, file, m, duration)
        bounds = [_bound(drop[0], drop[1], ltf[i], lcf[i], drop[2]) if drop is not None else None for i in idx]
        # ``batch``: the search is long enough for the batched kernel's build to pay
        results = sim.run_many([arranged(train, orders[i], fix_rear) for i in idx], bounds=bounds, batch=batch)
        for i, r in zip(idx, results):
            ltf[i] = max(ltf[i], float(r.max_tension.max()))
            lcf[i] = max(lcf[i], float(r.max_compression.max()))
            if r.meta.get("bound_reached", False) or (
                    drop is not None and fitness_of(drop[0], ltf[i], lcf[i], drop[1]) >= drop[2]):
                alive[i] = whole[i] = False
    return [(ltf[i], lcf[i], whole[i]) for i in range(n)]


def _shares(items: list, parts: int) -> list[list]:
    """``items`` in at most ``parts`` contiguous shares of nearly equal size."""
    parts = max(1, min(parts, len(items)))
    q, r = divmod(len(items), parts)
    out, at = [], 0
    for k in range(parts):
        m = q + (k < r)
        out.append(items[at:at + m])
        at += m
    return out


class _Serial:
    """A process pool's ``map`` in this process."""

    @staticmethod
    def map(fn, items):
        return map(fn, items)


@dataclass
class Composition:
    """The optimisation problem for the train of one input file (its raw YAML mapping).

    Every candidate is the file's train with its vehicles reordered: track, brake model,
    simulation settings, custom vehicle and coupler types and (by default) the file's own
    manoeuvre are those of the file.  ``manoeuvres``: None for the file's manoeuvre, or
    standard ones (``start``, ``emergency_brake``, ``service_brake``) run on the file's train.
    """

    raw: dict
    file: str = "<optimise>"
    objective: str = "J1"
    manoeuvres: tuple | None = None
    fix_rear: bool = False
    move: int = 5
    duration: str | None = None      # of the standard manoeuvres (default: their standard ones)

    def __post_init__(self):
        from symtrain.input.config import parse
        if self.objective not in ("J1", "J2"):
            raise ValueError("objective must be J1 or J2")
        for m in self.manoeuvres or ():
            if m not in MANOEUVRES:
                raise ValueError(f"unknown manoeuvre {m!r}; expected one of {', '.join(MANOEUVRES)}")
        train, _ = parse(copy.deepcopy(self.raw), self.file)
        if not train.vehicles[0].is_loco or train.vehicles[0].role != "lead":
            raise ValueError(f"{self.file}: the first vehicle must be the lead locomotive")
        if len({c.kind for c in train.couplers}) > 1:
            raise ValueError(f"{self.file}: optimise needs one coupler kind for the whole train")
        self.train = train
        body = train.vehicles[1:-1] if self.fix_rear else train.vehicles[1:]
        if len(body) < 2:
            raise ValueError(f"{self.file}: {len(train.vehicles)} vehicles: nothing to rearrange")
        self.n = len(body)
        self.locos = [i for i, v in enumerate(body) if v.is_loco]
        self._mans = tuple(self.manoeuvres) if self.manoeuvres else (None,)

    def job(self, order, drop=None, manoeuvres=None) -> tuple:
        """The worker's task of evaluating ``order`` (``drop``: see :func:`_forces`) in the
        ``manoeuvres`` (default: the problem's, in its order)."""
        return (self.raw, self.file, list(order), self.fix_rear, manoeuvres or self._mans, self.duration, drop)

    def arrange(self, order):
        """The arranged :class:`~symtrain.input.train.Train` of ``order``."""
        return arranged(self.train, order, self.fix_rear)

    def neighbour(self, order, rng, how: Neighbourhood = Neighbourhood.SWAP_OR_MOVE, move: int = 5):
        """A neighbour of ``order`` (:class:`~symtrain.studies.gna.Neighbourhood`)."""
        o = list(order)
        if how is Neighbourhood.SWAP_TWO:              # the paper: two vehicles swapped
            a, b = rng.choice(len(o), 2, replace=False)
            o[a], o[b] = o[b], o[a]
            return o
        pos = {v: k for k, v in enumerate(o)}
        if self.locos and rng.random() < 0.5:     # move a locomotive by up to `move` places
            k = pos[int(rng.choice(self.locos))]
            j = int(np.clip(k + rng.integers(-move, move + 1), 0, len(o) - 1))
            o.insert(j, o.pop(k))
        else:                                     # swap two wagons
            wag = [k for k, v in enumerate(o) if v not in self.locos]
            if len(wag) >= 2:
                a, b = rng.choice(wag, 2, replace=False)
                o[a], o[b] = o[b], o[a]
        return o

    def solve(self, method: GnaSettings = GnaSettings(), *, workers=None, progress=None,
              drop=True) -> CompositionResult:
        """The optimisation by ``method`` (the search: :meth:`run`), as a result that
        reports, plots, writes the optimised train file and saves
        (:class:`~symtrain.studies.composition_result.CompositionResult`)."""
        res = self.run(size=method.population_size(self.n), iterations=method.iterations, tol=method.tol,
                       patience=method.patience, seed=method.seed, workers=workers, progress=progress, drop=drop,
                       neighbourhood=method.neighbourhood, move=method.move, seed_baseline=method.seed_baseline)
        best = self.arrange(res.best)
        return CompositionResult(
            objective=self.objective, manoeuvres=list(self.manoeuvres or [self.train.manoeuvre.name]),
            settings=method.record(), search=res, file=self.file, name=self.train.name,
            before=consist_of(self.train), after=consist_of(best),
            vehicles_before=[v.name for v in self.train.vehicles], vehicles_after=[v.name for v in best.vehicles],
            mass_before=np.array([v.mass for v in self.train.vehicles]),
            mass_after=np.array([v.mass for v in best.vehicles]), raw=self.raw, file_manoeuvre=not self.manoeuvres)

    def run(self, *, size=20, iterations=100, tol=1e-4, patience=5, seed=0, workers=None,
            progress=None, drop=True, neighbourhood=Neighbourhood.SWAP_OR_MOVE, move=5,
            seed_baseline=True) -> GNAResult:
        """``progress(iteration, best_fitness, evaluations)`` is called after every batch.
        ``workers=1`` evaluates in this process (no pool: e.g. inside a Dask worker).
        ``drop``: a candidate whose forces so far already make it no better than the
        population's worst is not simulated further: its run stops at that step, its
        other manoeuvres are not run (:func:`_forces`; the search and its result are the
        same, ``abandoned`` counts them).  ``seed_baseline``: the baseline is one of the
        first candidates (else it is simulated only for the reference forces)."""
        workers = workers or os.cpu_count() or 1
        # a search of at least BATCH_PAYS candidates builds the batched kernel (its build, ~3 s,
        # is repaid after ~25 candidates); a smaller one uses it only if it is there already
        batch = True if size * (iterations + 1) >= BATCH_PAYS else None
        memo: dict = {}          # order -> fitness (of a dropped candidate: a lower bound)
        forces: dict = {}        # order -> (max tension, max compression) [N], complete or not
        from symtrain.core.process import quiet_worker
        with (ProcessPoolExecutor(max_workers=workers, initializer=quiet_worker) if workers > 1
              else contextlib.nullcontext(_Serial())) as pool:
            base = tuple(range(self.n))
            parts = _per_manoeuvre(self.job(base))
            ltf0, lcf0 = max(p[0] for p in parts), max(p[1] for p in parts)
            forces[base] = ltf0, lcf0
            dropped = set()

            def value(f):
                return fitness_of(self.objective, f[0], f[1], (ltf0, lcf0))
            # the candidates' manoeuvres in the order that bounds their fitness soonest: the
            # most fitness per simulated second on the baseline first (J1: the start, which
            # makes the tension; J2: the short emergency brake, which makes the compression)
            mans = tuple(m for _, m in sorted(((-value(p[:2]) / max(p[2], 1e-3), k), m)
                                              for k, (p, m) in enumerate(zip(parts, self._mans))))

            def many(orders, worse_than):
                # repeated candidates are evaluated once
                new = [o for o in dict.fromkeys(tuple(o) for o in orders) if o not in memo]
                cut = (self.objective, (ltf0, lcf0), worse_than) if drop and worse_than is not None else None
                shares = _shares(new, workers)
                jobs = [(self.raw, self.file, [list(o) for o in share], self.fix_rear, mans, self.duration, cut,
                         batch)
                        for share in shares]
                got = [v for part in pool.map(_forces_batch, jobs) for v in part] if new else []
                for o, (ltf, lcf, whole) in zip(new, got):
                    forces[o], memo[o] = (ltf, lcf), value((ltf, lcf))
                    if not whole:
                        dropped.add(o)
                if progress is not None:
                    progress(len(memo), min(memo.values()), len(memo))
                return [memo[tuple(o)] for o in orders]
            memo[base] = value(forces[base])          # the baseline is not evaluated twice
            res = gna(None, self.n, np.random.default_rng(seed), size=size, iterations=iterations, tol=tol,
                      patience=patience, neighbour=lambda o, r: self.neighbour(o, r, neighbourhood, move),
                      baseline=list(range(self.n)) if seed_baseline else None, evaluate_many=many)
        assert tuple(res.best) not in dropped
        res.baseline_fitness = value(forces[base])
        res.evaluations, res.abandoned = len(memo), len(dropped)
        res.baseline_forces, res.best_forces = forces[base], forces[tuple(res.best)]
        return res


def consist_of(train) -> list:
    """YAML consist entries of a :class:`~symtrain.input.train.Train` (payloads as % of
    capacity; roles and radio delays as the train has them; per-vehicle brake modes)."""
    out = []
    for v in train.vehicles:
        if v.is_loco:
            e = {"type": v.type.name, "role": v.role}
            if v.role == "remote":
                e["radio_delay"] = f"{v.radio_delay} s"
        else:
            cap = v.type.params["capacity"]
            e = {"type": v.type.name, "payload": f"{100 * v.payload / cap if cap else 0:.6f} %"}
        e["brake_mode"] = v.brake_mode
        if v.initial_speed is not None:
            e["speed"] = f"{v.initial_speed} m/s"
        out.append(e)
    return out
