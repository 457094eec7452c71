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
        self.wall = 0.0

    def _gauge_bc(self, X):
        return X[self._bc] - P_ATM

    def _gauge_bp(self, X):
        return X[self._p][::self._nc] - P_ATM

    def until(self, duration: float) -> BrakeSeries:
        """The series from 0 to at least ``duration`` [s] (``ceil(duration / chunk)`` chunks)."""
        h, c = self.opts.step, self.opts.chunk_steps
        n = int(math.ceil(duration / (h * c)))
        w0 = time.perf_counter()
        if self._released is None or (self._released and n * h * c > self._checked):
            self._released = _released_throughout(self._f, self._X, self._Pp, h, n * h * c, self._train)
            self._checked = n * h * c
            if not self._released:           # (not expected) integrate on from the released state
                self._X = np.array(self._X, float)
                self._X[-1] = self.ts[-1]
        if self._released:
            # no brake event: the charged, released pipe is a fixed point of the chunk (checked,
            # bit for bit, at the start, middle and end of the first horizon asked for; the
            # model depends on time only through its empty command table), so every sample is
            # the first
            t = self.ts[-1]
            while len(self.ts) <= n:
                for _ in range(c):
                    t = t + h              # the chunk's clock, as it adds up
                self.ts.append(t)
                self.bc.append(self.bc[0])
                self.bp.append(self.bp[0])
        else:
            X = self._X
            while len(self.ts) <= n:
                X = np.asarray(self._f(X, self._Pp, h)).ravel()
                self.ts.append(X[-1])
                self.bc.append(self._gauge_bc(X))
                self.bp.append(self._gauge_bp(X))
            self._X = X
            if not np.all(np.isfinite(X)):
                raise FloatingPointError("pneumatic solution diverged (non-finite pressure)")
        self.wall += time.perf_counter() - w0
        k = n + 1
        return BrakeSeries(np.array(self.ts[:k]), np.array(self.bc[:k]), np.array(self.bp[:k]), self.wall)


def solve_offline(train, cat, options: PneumaticOptions | None = None, duration: float | None = None,
                  compiled: bool = True, data: dict | None = None) -> BrakeSeries:
    """Integrate the pneumatics of ``train`` alone and return the pressure series.

    The series is sampled every ``chunk_steps * step`` (default 20 x 2.5 ms = 50 ms).
    """
    return OfflineSolve(train, cat, options, compiled, data).until(duration or train.simulation.duration)
