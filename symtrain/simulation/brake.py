"""Offline pneumatic brake (the paper's route): the pipe is solved first, alone, and the
cylinder pressures are fed to the train kernel as a time series."""
from __future__ import annotations

import functools
import math
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from symtrain.codegen.cache import Bundle, CompilerMissing, compile_bundle
from symtrain.codegen.lanes import LanesUnsupported
from symtrain.codegen.pneumatic_lanes import ChunkLanes
from symtrain.components.pneumatic import P_ATM
from symtrain.core.options import PneumaticOptions
from symtrain.model.pneumatic import PneumaticModel, pack_pneumatics


@dataclass
class BrakeSeries:
    """Pneumatic solution on a uniform time grid: gauge pressures [Pa]."""

    t: np.ndarray        # (K,)
    p_bc: np.ndarray     # (K, N) brake-cylinder gauge pressure
    p_bp: np.ndarray     # (K, N) brake-pipe gauge pressure at each distributor
    wall: float          # seconds spent solving

    def arrival_times(self, drop: float = 0.3e5) -> np.ndarray:
        """First time the pipe pressure at each vehicle is ``drop`` below its start [s]."""
        below = self.p_bp <= self.p_bp[0] - drop
        idx = np.argmax(below, axis=0).astype(float)
        t = self.t[idx.astype(int)]
        t[~below.any(axis=0)] = np.nan
        return t


@functools.lru_cache(maxsize=16)
def _structure(n_vehicles: int, n_locos: int, options: PneumaticOptions, events: int) -> PneumaticModel:
    """The pneumatic model of one structure, built once per process (its chunk Function
    too): a composition search solves the pneumatics of many arrangements of one train."""
    return PneumaticModel(n_vehicles, n_locos, options, events)


@functools.lru_cache(maxsize=16)
def _chunk_function(pm: PneumaticModel, compiled: bool):
    """The chunk Function, compiled to C through the one cache when a compiler exists
    (else the CasADi VM evaluates it: correct, slower); kept per model (per process)."""
    f = pm.chunk
    if not compiled:
        return f
    try:
        lib = compile_bundle(Bundle("pneumatic chunk", (("chunk", f),)))
    except CompilerMissing:
        return f
    return lib.external("chunk")


@functools.lru_cache(maxsize=16)
def _lanes(pm: PneumaticModel) -> ChunkLanes | None:
    """The lane chunk of one structure (per process), or None where it cannot be built (no
    compiler, an operation without a lane version): the solves then go one by one."""
    try:
        return ChunkLanes(pm.step_function, pm.opts.chunk_steps)
    except (LanesUnsupported, CompilerMissing):
        return None


def _released_throughout(f, X0, Pp, h, T, train) -> bool:
    """Is the state ``X0`` (pipe charged, brakes released) unchanged by a chunk started at
    0, T/2 and T, with no brake event in the manoeuvre?  Without events the model depends on
    time only through its (empty) command table, so the whole solution is then ``X0``."""
    if train.manoeuvre.brake_events:
        return False
    for t in (0.0, 0.5 * T, T):
        X = np.array(X0, float)
        X[-1] = t
        if not np.array_equal(np.asarray(f(X, Pp, h)).ravel()[:-1], X[:-1]):
            return False
    return True


class OfflineSolve:
    """The pneumatics of one train integrated alone, extended on demand: :meth:`until`
    continues the same sequence of chunks from where the last call stopped, so a series
    grown in stages is, sample for sample, the series solved at once to its end.

    :meth:`of` shares one solve between trains whose packed pneumatic inputs are equal to
    the bit (e.g. two arrangements of a composition search that differ by two wagons on the
    same side of the empty/loaded changeover): the same inputs give the same series."""

    _shared: "OrderedDict[bytes, OfflineSolve]" = OrderedDict()
    SHARED = 24          # solves kept per process (a 90 s series of 60 vehicles is ~2 MB)

    @classmethod
    def of(cls, train, cat, options: PneumaticOptions | None = None, compiled: bool = True) -> "OfflineSolve":
        """The solve of ``train``: a kept one with the same inputs, or a new one (kept)."""
        new = cls(train, cat, options, compiled)
        key = new.key
        old = cls._shared.get(key)
        if old is not None:
            cls._shared.move_to_end(key)
            return old
        cls._shared[key] = new
        while len(cls._shared) > cls.SHARED:
            cls._shared.popitem(last=False)
        return new

    def __init__(self, train, cat, options: PneumaticOptions | None = None, compiled: bool = True,
                 data: dict | None = None):
        self.opts = opts = options or PneumaticOptions()
        pm = _structure(len(train.vehicles), len(train.locos), opts, train.tables.brake_events)
        S0, self._Pp = pack_pneumatics(pm, train, cat, data)
        self._pm, self._compiled = pm, compiled
        self._f = _chunk_function(pm, compiled)
        self._bc, self._p, self._nc = pm.states.blocks["BC"].slice(), pm.states.blocks["p"].slice(), pm.nc
        self._X = np.concatenate([S0, [0.0]])
        self._train = train
        # everything the series depends on: the packed inputs, the grid, the evaluator
        self.key = b"|".join([S0.tobytes(), np.asarray(self._Pp, float).tobytes(), repr(opts).encode(),
                              repr(bool(train.manoeuvre.brake_events)).encode(), repr(compiled).encode(),
                              repr(self._f.name() if hasattr(self._f, "name") else "").encode()])
        self._released = None            # known only once asked (it needs the horizon)
        self._checked = 0.0              # the horizon the fixed point was checked to
        self.ts, self.bc, self.bp = [0.0], [self._gauge_bc(self._X)], [self._gauge_bp(self._X)]
        self._arrays = None              # (t, p_bc, p_bp) stacked so far (read-only), see _series
        self.wall = 0.0

    def _gauge_bc(self, X):
        """Brake-cylinder gauge pressures [Pa] of a state ``X`` (or of each row of a stack)."""
        return X[..., self._bc] - P_ATM

    def _gauge_bp(self, X):
        """Pipe gauge pressures [Pa] at each distributor's cell, as :meth:`_gauge_bc`."""
        return X[..., self._p][..., ::self._nc] - P_ATM

    def _chunks(self, duration: float) -> int:
        """The chunks a series to ``duration`` [s] needs; the fixed-point check (no brake
        event: the charged, released pipe) made or extended to that horizon."""
        h, c = self.opts.step, self.opts.chunk_steps
        n = int(math.ceil(duration / (h * c)))
        if self._released is None or (self._released and n * h * c > self._checked):
            self._released = _released_throughout(self._f, self._X, self._Pp, h, n * h * c, self._train)
            self._checked = n * h * c
            if not self._released:           # (not expected) integrate on from the released state
                self._X = np.array(self._X, float)
                self._X[-1] = self.ts[-1]
        return n

    def _extend(self, Xs) -> None:
        """The states ``Xs`` (chunks x states) after as many more chunks: the next samples."""
        self.ts.extend(Xs[:, -1].tolist())
        self.bc.extend(self._gauge_bc(Xs))
        self.bp.extend(self._gauge_bp(Xs))
        self._X = Xs[-1].copy()

    def _check_finite(self) -> None:
        if not np.all(np.isfinite(self._X)):
            raise FloatingPointError("pneumatic solution diverged (non-finite pressure)")

    def until(self, duration: float) -> BrakeSeries:
        """The series from 0 to at least ``duration`` [s] (``ceil(duration / chunk)`` chunks)."""
        h, c = self.opts.step, self.opts.chunk_steps
        w0 = time.perf_counter()
        n = self._chunks(duration)
        if self._released:
            # no brake event: the charged, released pipe is a fixed point of the chunk (checked,
            # bit for bit, at the start, middle and end of the first horizon asked for; the
            # model depends on time only through its empty command table), so every sample is
            # the first
            m = n + 1 - len(self.ts)
            if m > 0:
                # the chunk's clock as it adds up, h after h (add.accumulate sums in order:
                # the same numbers as the loop t = t + h), every c-th value a sample
                clock = np.add.accumulate(np.concatenate([[self.ts[-1]], np.full(m * c, h)]))
                self.ts.extend(clock[c::c].tolist())
                self.bc.extend([self.bc[0]] * m)
                self.bp.extend([self.bp[0]] * m)
        else:
            while len(self.ts) <= n:
                self._extend(np.asarray(self._f(self._X, self._Pp, h)).reshape(1, -1))
            self._check_finite()
        self.wall += time.perf_counter() - w0
        return BrakeSeries(*self._series(n + 1), self.wall)

    def _series(self, k: int) -> tuple:
        """The first ``k`` samples as arrays (t, p_bc, p_bp): the samples only grow, so the
        arrays stacked for an earlier call are extended by the new samples, not stacked
        again from the lists (a candidate's solve is asked for at every horizon stage).
        Read-only views: every series of this solve shares them."""
        have = 0 if self._arrays is None else len(self._arrays[0])
        if have < k:
            if self._released:             # every sample the first: repeated in C, not stacked
                new = (np.array(self.ts[have:k]), np.repeat(self.bc[0][None, :], k - have, axis=0),
                       np.repeat(self.bp[0][None, :], k - have, axis=0))
            else:
                new = (np.array(self.ts[have:k]), np.array(self.bc[have:k]), np.array(self.bp[have:k]))
            arrays = new if self._arrays is None else tuple(np.concatenate([a, b]) for a, b in zip(self._arrays, new))
            for a in arrays:
                a.flags.writeable = False
            self._arrays = arrays
        return tuple(a[:k] for a in self._arrays)


def advance_together(wanted) -> None:
    """Each ``(solve, duration)`` of ``wanted`` extended to ``duration`` [s] as its
    :meth:`OfflineSolve.until` would, the solves of one structure that need chunks advanced
    together in the SIMD lanes of :class:`~symtrain.codegen.pneumatic_lanes.ChunkLanes`
    (every lane the compiled scalar chunk bit for bit: the same series, sample for sample;
    a solve listed twice, or shared by two trains, is advanced once).  What cannot go in
    lanes (the VM, a structure without a lane version) is left to :meth:`~OfflineSolve.until`."""
    need: dict[int, tuple] = {}
    for solve, duration in wanted:
        w0 = time.perf_counter()
        n = solve._chunks(duration)
        solve.wall += time.perf_counter() - w0
        if not solve._released and solve._compiled and len(solve.ts) <= n:
            n = max(n, need.get(id(solve), (solve, 0))[1])
            need[id(solve)] = (solve, n)
    groups: dict[int, list] = {}
    for solve, n in need.values():
        groups.setdefault(id(solve._pm), []).append((solve, n))
    for group in groups.values():
        lanes = _lanes(group[0][0]._pm)
        if lanes is None:
            continue
        for first in range(0, len(group), lanes.width):
            part = group[first:first + lanes.width]
            w0 = time.perf_counter()
            h = part[0][0].opts.step
            while True:
                live = [(s, n) for s, n in part if len(s.ts) <= n]
                if not live:
                    break
                # every live lane on by the chunks the first of them to be done needs (one
                # call; each lane's states are its own, whatever the other lanes do)
                m = min(n + 1 - len(s.ts) for s, n in live)
                X = lanes.advance(np.array([s._X for s, _ in live]),
                                  np.array([np.asarray(s._Pp, float).ravel() for s, _ in live]), h, m)
                for j, (s, _) in enumerate(live):
                    s._extend(X[:, j])
            share = (time.perf_counter() - w0) / len(part)
            for s, _ in part:
                s.wall += share
                s._check_finite()


def solve_offline(train, cat, options: PneumaticOptions | None = None, duration: float | None = None,
                  compiled: bool = True, data: dict | None = None) -> BrakeSeries:
    """Integrate the pneumatics of ``train`` alone and return the pressure series.

    The series is sampled every ``chunk_steps * step`` (default 20 x 2.5 ms = 50 ms).
    """
    return OfflineSolve(train, cat, options, compiled, data).until(duration or train.simulation.duration)
