"""Offline pneumatic brake (the paper's route): the pipe is solved first, alone, and the
cylinder pressures are fed to the train kernel as a time series."""
from __future__ import annotations

import math
import time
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


def _chunk_function(pm: PneumaticModel, compiled: bool):
    """The chunk Function, compiled to C through the one cache when a compiler exists
    (else the CasADi VM evaluates it: correct, slower)."""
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


def solve_offline(train, cat, options: PneumaticOptions | None = None, duration: float | None = None,
                  compiled: bool = True, data: dict | None = None) -> BrakeSeries:
    """Integrate the pneumatics of ``train`` alone and return the pressure series.

    The series is sampled every ``chunk_steps * step`` (default 10 x 5 ms = 50 ms).
    """
    opts = options or PneumaticOptions()
    pm = PneumaticModel(len(train.vehicles), len(train.locos), opts, train.tables.brake_events)
    S0, Pp = pack_pneumatics(pm, train, cat, data)
    f = _chunk_function(pm, compiled)
    h = opts.step
    T = duration or train.simulation.duration
    n = int(math.ceil(T / (h * opts.chunk_steps)))
    X = np.concatenate([S0, [0.0]])
    b_bc, b_p = pm.states.blocks["BC"], pm.states.blocks["p"]
    ts, bc, bp = [0.0], [X[b_bc.slice()] - P_ATM], [X[b_p.slice()][::pm.nc] - P_ATM]
    w0 = time.perf_counter()
    if _released_throughout(f, X, Pp, h, n * h * opts.chunk_steps, train):
        # no brake event: the charged, released pipe is a fixed point of the chunk (checked,
        # bit for bit, at the start, middle and end of the run), so every sample is the first
        ts, t = [0.0], 0.0
        for _ in range(n):
            for _ in range(opts.chunk_steps):
                t = t + h              # the chunk's clock, as it adds up
            ts.append(t)
        return BrakeSeries(np.array(ts), np.array(bc * (n + 1)), np.array(bp * (n + 1)), time.perf_counter() - w0)
    for _ in range(n):
        X = np.asarray(f(X, Pp, h)).ravel()
        ts.append(X[-1])
        bc.append(X[b_bc.slice()] - P_ATM)
        bp.append(X[b_p.slice()][::pm.nc] - P_ATM)
    wall = time.perf_counter() - w0
    if not np.all(np.isfinite(X)):
        raise FloatingPointError("pneumatic solution diverged (non-finite pressure)")
    return BrakeSeries(np.array(ts), np.array(bc), np.array(bp), wall)
