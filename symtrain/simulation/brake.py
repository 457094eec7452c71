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
    for _ in range(n):
        X = np.asarray(f(X, Pp, h)).ravel()
        ts.append(X[-1])
        bc.append(X[b_bc.slice()] - P_ATM)
        bp.append(X[b_p.slice()][::pm.nc] - P_ATM)
    wall = time.perf_counter() - w0
    if not np.all(np.isfinite(X)):
        raise FloatingPointError("pneumatic solution diverged (non-finite pressure)")
    return BrakeSeries(np.array(ts), np.array(bc), np.array(bp), wall)
