"""Compile stage: the off-line pneumatic solves of several trains of one structure in SIMD
lanes.

:class:`ChunkLanes` compiles the lane version (:mod:`symtrain.codegen.lanes`) of one
pneumatic step ``step(X, Pp, h) -> X_next`` and a C loop of ``steps`` such steps per call:
one call advances ``K`` = :attr:`Lanes.width` trains' pneumatics by some chunks, each lane
doing, operation for operation, what the scalar chunk (CasADi's ``mapaccum`` of the same
step, compiled) does for one train, so with ``-ffp-contract=off`` every lane's states are
the scalar solve's bit for bit (``tests/test_pneumatic.py`` checks it).  It sees CasADi
Functions only.
"""
from __future__ import annotations

import ctypes
import operator
from functools import cached_property

import casadi as ca
import numpy as np

from symtrain.codegen.batch import Lanes, batch_options, machine_lanes
from symtrain.codegen.cache import Bundle, compile_bundle
from symtrain.codegen.lanes import lane_source
from symtrain.core.options import CompileOptions

STEP_IO = (("X", "Pp", "h"), ("X_next",))


def _loop(prefix: str) -> str:
    """``<prefix>chunks(X, P, h, tmp, w, steps, n, chunks, out)``: ``chunks`` times ``steps``
    lane steps in place on ``X`` (``n`` doubles: the state over the lanes), the state after
    each chunk copied to ``out`` (``chunks`` x ``n``)."""
    return "\n".join([
        f"void {prefix}pstep_lanes(const double* const* arg, double* const* res, double* w, const double* st);",
        f"VISIBLE void {prefix}chunks(double* X, const double* P, const double* h, double* tmp, double* w,",
        "                            long steps, long n, long chunks, double* out) {",
        "  for (long c = 0; c < chunks; ++c) {",
        "    for (long s = 0; s < steps; ++s) {",
        "      const double* arg[3] = {X, P, h};",
        "      double* res[1] = {tmp};",
        f"      {prefix}pstep_lanes(arg, res, w, 0);",
        "      memcpy(X, tmp, (size_t)n * sizeof(double));",
        "    }",
        "    memcpy(out + c * n, X, (size_t)n * sizeof(double));",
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
        self._chunks = self.library.symbol("chunks")
        self._chunks.restype = None
        p = ctypes.POINTER(ctypes.c_double)
        self._chunks.argtypes = [p, p, p, p, p, ctypes.c_long, ctypes.c_long, ctypes.c_long, p]
        work = self.library.symbol("pstep_lanes_work")
        work.restype = ctypes.c_long
        self._w = np.zeros(int(work()))

    @cached_property
    def bundle(self) -> Bundle:
        return Bundle("pneumatic chunk lanes", (), exports=("chunks", "pstep_lanes"),
                      generated=lambda prefix: {f"{prefix}lanes.c": lane_source({"pstep": self.step}, prefix)
                                                + _loop(prefix)})

    @property
    def width(self) -> int:
        return self.lanes.width

    def advance(self, X: np.ndarray, P: np.ndarray, h: float, chunks: int = 1) -> np.ndarray:
        """The states ``X`` (trains x nX, at most ``width`` trains, parameters ``P``: trains
        x nP) after each of ``chunks`` chunks, at step ``h`` [s]: (chunks, trains, nX).
        Empty lanes repeat the last train."""
        X, P = np.atleast_2d(np.asarray(X, float)), np.atleast_2d(np.asarray(P, float))
        k, K, chunks = X.shape[0], self.width, operator.index(chunks)
        if not 0 < k <= K or X.shape != (k, self.nX) or P.shape != (k, self.nP):
            raise ValueError(f"expected 1..{K} trains of {self.nX} states and {self.nP} parameters")
        if chunks < 1:
            raise ValueError(f"chunks must be >= 1, got {chunks}")
        pad = np.r_[np.arange(k), np.full(K - k, k - 1)]
        Xl = np.ascontiguousarray(X[pad].T)              # (nX, K): entry e of lane l at e*K + l
        Pl = np.ascontiguousarray(P[pad].T)
        hl, tmp = np.full(K, float(h)), np.empty_like(Xl)
        out = np.empty((chunks, self.nX, K))
        ptr = ctypes.POINTER(ctypes.c_double)
        self._chunks(Xl.ctypes.data_as(ptr), Pl.ctypes.data_as(ptr), hl.ctypes.data_as(ptr), tmp.ctypes.data_as(ptr),
                     self._w.ctypes.data_as(ptr), self.steps, Xl.size, chunks, out.ctypes.data_as(ptr))
        return out.transpose(0, 2, 1)[:, :k]


__all__ = ["ChunkLanes", "STEP_IO"]
