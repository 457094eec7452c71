"""Compile stage: the off-line pneumatic solves of several trains of one structure in SIMD
lanes.

:class:`ChunkLanes` compiles the lane version (:mod:`symtrain.codegen.lanes`) of one
pneumatic step ``step(X, Pp, h) -> X_next`` and a C loop of ``steps`` such steps per call:
one call advances ``K`` = :attr:`Lanes.width` trains' pneumatics by one chunk, each lane
doing, operation for operation, what the scalar chunk (CasADi's ``mapaccum`` of the same
step, compiled) does for one train, so with ``-ffp-contract=off`` every lane's states are
the scalar solve's bit for bit (``tests/test_pneumatic.py`` checks it).  It sees CasADi
Functions only.
"""
from __future__ import annotations

import ctypes
from functools import cached_property

import casadi as ca
import numpy as np

from symtrain.codegen.batch import Lanes, batch_options, machine_lanes
from symtrain.codegen.cache import Bundle, compile_bundle
from symtrain.codegen.lanes import lane_source
from symtrain.core.options import CompileOptions

STEP_IO = (("X", "Pp", "h"), ("X_next",))


def _loop(prefix: str) -> str:
    """``<prefix>chunk(X, P, h, tmp, w, steps, n)``: ``steps`` lane steps in place on ``X``
    (``n`` doubles: the state over the lanes)."""
    return "\n".join([
        f"void {prefix}pstep_lanes(const double* const* arg, double* const* res, double* w, const double* st);",
        f"VISIBLE void {prefix}chunk(double* X, const double* P, const double* h, double* tmp, double* w,",
        "                           long steps, long n) {",
        "  for (long s = 0; s < steps; ++s) {",
        "    const double* arg[3] = {X, P, h};",
        "    double* res[1] = {tmp};",
        f"    {prefix}pstep_lanes(arg, res, w, 0);",
        "    memcpy(X, tmp, (size_t)n * sizeof(double));",
        "  }",
        "}", ""])


class ChunkLanes:
    """``width`` pneumatic solves of one structure advanced a chunk (``steps`` steps of
    ``step``) per call.  Raises :class:`~symtrain.codegen.lanes.LanesUnsupported` or
    :class:`~symtrain.codegen.cache.CompilerMissing` when it cannot be built."""

    def __init__(self, step: ca.Function, steps: int, options: CompileOptions = CompileOptions(),
                 lanes: Lanes | None = None):
        if (tuple(step.name_in()), tuple(step.name_out())) != STEP_IO:
            raise ValueError(f"{step.name()}: expected {STEP_IO[0]} -> {STEP_IO[1]}")
        self.step, self.steps, self.lanes = step, int(steps), lanes or machine_lanes()
        self.nX, self.nP = step.nnz_in("X"), step.nnz_in("Pp")
        self.library = compile_bundle(self.bundle, batch_options(options, self.lanes))
        self._chunk = self.library.symbol("chunk")
        self._chunk.restype = None
        p = ctypes.POINTER(ctypes.c_double)
        self._chunk.argtypes = [p, p, p, p, p, ctypes.c_long, ctypes.c_long]
        work = self.library.symbol("pstep_lanes_work")
        work.restype = ctypes.c_long
        self._w = np.zeros(int(work()))

    @cached_property
    def bundle(self) -> Bundle:
        return Bundle("pneumatic chunk lanes", (), exports=("chunk", "pstep_lanes"),
                      generated=lambda prefix: {f"{prefix}lanes.c": lane_source({"pstep": self.step}, prefix)
                                                + _loop(prefix)})

    @property
    def width(self) -> int:
        return self.lanes.width

    def advance(self, X: np.ndarray, P: np.ndarray, h: float) -> np.ndarray:
        """The states ``X`` (trains x nX, at most ``width`` trains, parameters ``P``: trains
        x nP) one chunk on, at step ``h`` [s]; empty lanes repeat the last train."""
        X, P = np.atleast_2d(np.asarray(X, float)), np.atleast_2d(np.asarray(P, float))
        k, K = X.shape[0], self.width
        if not 0 < k <= K or X.shape != (k, self.nX) or P.shape != (k, self.nP):
            raise ValueError(f"expected 1..{K} trains of {self.nX} states and {self.nP} parameters")
        pad = np.r_[np.arange(k), np.full(K - k, k - 1)]
        Xl = np.ascontiguousarray(X[pad].T)              # (nX, K): entry e of lane l at e*K + l
        Pl = np.ascontiguousarray(P[pad].T)
        hl, tmp = np.full(K, float(h)), np.empty_like(Xl)
        ptr = ctypes.POINTER(ctypes.c_double)
        self._chunk(Xl.ctypes.data_as(ptr), Pl.ctypes.data_as(ptr), hl.ctypes.data_as(ptr), tmp.ctypes.data_as(ptr),
                    self._w.ctypes.data_as(ptr), self.steps, Xl.size)
        return Xl.T[:k].copy()


__all__ = ["ChunkLanes", "STEP_IO"]
