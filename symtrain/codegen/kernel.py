"""Compile stage: a :class:`Kernel` runs the fixed-step loop of one model structure.

``Backend.COMPILED``: CasADi writes C for the model's ``step`` and ``output`` Functions
(named with the kernel's unique prefix ``symtrain_<key12>_``), which is compiled with the
hand-written loop ``runner.c`` into one shared library, cached by content
(:mod:`symtrain.codegen.cache`) and called through ctypes: the time loop runs in C.

``Backend.VM``: the same loop in Python over CasADi's virtual machine.  It exists as a
fallback when no C compiler is available (with a warning) and as the reference for the
compiled == VM test.  It is slow by design.
"""
from __future__ import annotations

import ctypes
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..model import Model
from ..options import Backend, CompileOptions
from .cache import build_library, cache_dir, compiler_identity, kernel_key

RUNNER = Path(__file__).with_name("runner.c")

ST_OK, ST_NONFINITE, ST_RUNAWAY, ST_STOPPED, ST_NOMEM, ST_EVAL = range(6)


class CompilerMissing(RuntimeError):
    pass


@dataclass
class RunOutput:
    """Raw result of one run (SI).  ``status`` is one of the ``ST_*`` codes."""

    status: int
    T: np.ndarray       # (n_rec,) record times [s]
    Y: np.ndarray       # (n_rec, nY) outputs
    S_final: np.ndarray
    ext: np.ndarray     # (nC, 4) max, t_max, min, t_min of coupler forces
    steps: int
    bad_index: int      # state index (or nS + coupler) of a failure, -1 if none
    bad_step: int
    wall: float         # seconds spent in the loop


class Kernel:
    """A compiled (or VM) time loop for one :class:`Model`.

    Parameters
    ----------
    model : Model
    backend : Backend
    options : CompileOptions
    """

    _loaded: dict[str, ctypes.CDLL] = {}
    builds = 0  # C compilations done by this process (a study checks it equals its structures)

    def __init__(self, model: Model, backend: Backend = Backend.COMPILED,
                 options: CompileOptions = CompileOptions()):
        self.model, self.options = model, options
        self.key = kernel_key(model.structure, options)
        self.prefix = f"symtrain_{self.key[:12]}_"
        self.compiled_now = False
        self.build_seconds = 0.0
        self.backend = backend
        self._lib = None
        if backend is Backend.COMPILED:
            try:
                self._lib = self._load_or_build()
            except CompilerMissing as err:
                warnings.warn(f"{err}; falling back to the CasADi VM (much slower)", RuntimeWarning,
                              stacklevel=2)
                self.backend = Backend.VM

    # ----------------------------------------------------------------- build
    @property
    def folder(self) -> Path:
        """Where the compiled kernel (``lib.so``, C source, ``manifest.json``) lives."""
        return cache_dir() / self.key[:16]

    def _load_or_build(self):
        lib = self._loaded.get(self.key)
        if lib is not None:
            return lib
        if not compiler_identity(self.options.compiler):
            raise CompilerMissing(f"C compiler {self.options.compiler!r} not found")
        t0 = time.perf_counter()
        m, pre = self.model, self.prefix
        so, built = build_library(
            self.key, [_renamed(m.step, pre + "step"), _renamed(m.output, pre + "output")], self.options,
            extra_sources=[RUNNER],
            defines=[f"-DSTEP={pre}step", f"-DSTEP_WORK={pre}step_work", f"-DOUTPUT={pre}output",
                     f"-DOUTPUT_WORK={pre}output_work", f"-DRUN={pre}run"],
            manifest={"prefix": pre, "structure": asdict(m.structure)})
        if built:
            self.compiled_now = True
            Kernel.builds += 1
            self.build_seconds = time.perf_counter() - t0
        lib = ctypes.CDLL(str(so))
        fn = getattr(lib, pre + "run")
        fn.restype = ctypes.c_int
        D, I, L = ctypes.c_double, ctypes.c_int, ctypes.c_long
        pd = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        pl = np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")
        fn.argtypes = [I, I, I, I, I, I, pd, pd, D, D, L, L, L, D, D, pd, I, L, D, D, I,
                       pd, pd, pd, pd, pl]
        self._loaded[self.key] = lib
        return lib

    # ----------------------------------------------------------------- run
    def run(self, S0, P, t0: float, h: float, nsteps: int, stride: int, delay: int,
            F_runaway: float = 2e7, v_stop: float = 0.0, series=None) -> RunOutput:
        """Run ``nsteps`` steps.  ``series``: optional (t0, dt, array (K, 2N)) of cylinder
        and pipe gauge pressures written into ``p_bc_ext``/``p_bp_ext`` at every step."""
        m = self.model
        nS, nC, nY = m.states.size, m.nC, m.outputs.size
        nrec_max = nsteps // stride + 2
        S0 = np.ascontiguousarray(S0, dtype=float)
        P = np.ascontiguousarray(P, dtype=float)
        voff = m.states.blocks["v"].offset
        p_off = m.params.blocks["p_bc_ext"].offset
        if series is None:
            ts0, dts, arr = 0.0, 1.0, np.zeros((1, 0))
        else:
            ts0, dts, arr = series
        arr = np.ascontiguousarray(arr, dtype=float)
        if self.backend is Backend.COMPILED:
            Y = np.zeros((nrec_max, nY))
            T = np.zeros(nrec_max)
            ext = np.zeros((max(nC, 1), 4))
            S_out = np.zeros(nS)
            info = np.zeros(4, dtype=np.int64)
            w0 = time.perf_counter()
            st = getattr(self._lib, self.prefix + "run")(
                nS, nC, nY, voff, m.N, P.size, S0, P, t0, h, nsteps, stride, delay, F_runaway, v_stop,
                arr.reshape(-1) if arr.size else np.zeros(1), arr.shape[1], arr.shape[0], ts0, dts, p_off,
                S_out, Y, T, ext, info)
            wall = time.perf_counter() - w0
            n = int(info[1])
            return RunOutput(st, T[:n].copy(), Y[:n].copy(), S_out, ext[:nC], int(info[0]),
                             int(info[2]), int(info[3]), wall)
        return _run_vm(m, S0, P.copy(), t0, h, nsteps, stride, delay, F_runaway, v_stop,
                       (ts0, dts, arr, p_off))


def _renamed(f: ca.Function, name: str) -> ca.Function:
    ins = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(name, ins, f.call(ins), f.name_in(), f.name_out())


def _series_at(t, ts0, dts, arr):
    s = (t - ts0) / dts
    i = int(np.floor(s))
    if i < 0:
        i, s = 0, 0.0
    if i >= arr.shape[0] - 1:
        return arr[-1]
    f = s - i
    return arr[i] + f * (arr[i + 1] - arr[i])


def _run_vm(m: Model, S0, P, t0, h, nsteps, stride, delay, F_runaway, v_stop, series) -> RunOutput:
    """The loop of ``runner.c``, line for line, over the CasADi VM."""
    ts0, dts, arr, p_off = series
    step, out = m.step, m.output
    nS, nC = m.states.size, m.nC
    voff = m.states.blocks["v"].offset
    ring = np.zeros(max(delay, 1))
    ext = np.tile([-np.inf, t0, np.inf, t0], (nC, 1))
    S = S0.copy()
    Ys, Ts = [], []
    status, bad, bad_step, done = ST_OK, -1, -1, 0
    w0 = time.perf_counter()
    for k in range(nsteps + 1):
        t = t0 + k * h
        udel = ring[k % delay] if delay > 0 else 0.0
        if arr.shape[1]:
            P[p_off:p_off + arr.shape[1]] = _series_at(t, ts0, dts, arr)
        if k % stride == 0 or k == nsteps:
            Ys.append(np.array(out(S, P, t, udel)).ravel())
            Ts.append(t)
            if v_stop > 0 and k > 0 and np.max(np.abs(S[voff:voff + m.N])) < v_stop:
                status = ST_STOPPED
                break
        if k == nsteps:
            break
        Sn, u, F = step(S, P, t, h, udel)
        Sn, F = np.array(Sn).ravel(), np.array(F).ravel()
        if delay > 0:
            ring[k % delay] = float(u)
        badF = np.nonzero(~(np.abs(F) <= F_runaway))[0]
        if badF.size:
            c = int(badF[0])
            status = ST_RUNAWAY if np.isfinite(F[c]) else ST_NONFINITE
            bad, bad_step = nS + c, k
            break
        up = F > ext[:, 0]
        ext[up, 0], ext[up, 1] = F[up], t
        dn = F < ext[:, 2]
        ext[dn, 2], ext[dn, 3] = F[dn], t
        nf = np.nonzero(~np.isfinite(Sn))[0]
        if nf.size:
            status, bad, bad_step = ST_NONFINITE, int(nf[0]), k
            break
        S = Sn
        done = k + 1
    wall = time.perf_counter() - w0
    return RunOutput(status, np.array(Ts), np.array(Ys), S, ext, done, bad, bad_step, wall)
