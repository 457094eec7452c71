"""Compile stage: a :class:`Kernel` runs the fixed-step loop of one model.

It sees CasADi Functions and a few offsets (:class:`LoopSpec`), never a train or a YAML
file.  ``Backend.COMPILED``: by default (``laws=True``) the step is written as C with its
mapped component laws in SIMD lanes and run by the batched loop ``batch.c`` at width 1
(:mod:`symtrain.codegen.batch`); with ``laws=False``, or where the lane emitter cannot write
the model, CasADi generates the ``step`` and ``output`` Functions as C, compiled with the
hand-written loop ``runner.c``.  Either way one library through the one cache
(:func:`symtrain.codegen.cache.compile_bundle`), called through ctypes with one argument
struct (:mod:`symtrain.codegen.entry`), and the same results to the bit.

``Backend.VM``: the same loop in Python over CasADi's virtual machine.  It exists as a
fallback when no C compiler is available (with a warning) and as the reference for the
compiled == VM test.  It is slow by design.
"""
from __future__ import annotations

import ctypes
import time
import warnings
from pathlib import Path

import numpy as np

from symtrain.codegen import entry
from symtrain.codegen.batch import BatchKernel, lane_build, law_lanes
from symtrain.codegen.cache import BuildError, BuildTimeout, CompilerMissing, compile_bundle, require_compiler
from symtrain.codegen.entry import EXT_SIZE, INFO_SIZE, Bound, Ext, Info, Status
from symtrain.codegen.lanes import LanesUnsupported
from symtrain.codegen.loop import (NO_BOUND, PROGRESS_EVERY, ROLES, RUNNER, STEP_IO, OUTPUT_IO, LoopSpec, RunOutput,  # noqa: F401
                                   checked_bounds, function_macros, loop_header)
from symtrain.core.options import Backend, CompileOptions


_LANES_REFUSED: set = set()       # compile options whose compiler rejected a lane kernel (this process)


class Kernel:
    """A compiled (or VM) time loop for one :class:`LoopSpec`.

    Parameters
    ----------
    spec : LoopSpec
    backend : Backend
    options : CompileOptions
    eager : bool
        Build (or load) the library now; False: at the first :meth:`run` (a caller that may
        run everything in the batched kernel then never compiles this one).  Without a
        compiler the VM is chosen at once either way.
    laws : bool
        Compiled runs step the mapped component laws (couplers, vehicles, locomotives)
        :attr:`~symtrain.codegen.batch.Lanes.laws` instances at a time in SIMD lanes: the
        batched loop of one train (:func:`~symtrain.codegen.batch.law_lanes`), whose runs are
        this loop's to the bit.  False, or a model the lane emitter cannot write (a black-box
        component, no coupler): CasADi's generated step with ``runner.c``.
    """

    def __init__(self, spec: LoopSpec, backend: Backend = Backend.COMPILED,
                 options: CompileOptions = CompileOptions(), eager: bool = True, laws: bool = True):
        self.spec, self.options = spec, options
        self._key = self._lane_key = None
        self.backend = backend
        self.laws = bool(laws) and not spec.link and spec.nC > 0
        self.lanes = None           # the one-train lane kernel, once built (laws)
        self.compiled_now, self.build_seconds = False, 0.0
        self.library = None
        if backend is Backend.COMPILED:
            try:
                require_compiler(options)
            except CompilerMissing as err:
                warnings.warn(f"{err}; falling back to the CasADi VM (much slower)", RuntimeWarning,
                              stacklevel=2)
                self.backend = Backend.VM
            else:
                if eager:
                    self._build()

    @property
    def key(self) -> str:
        """The identity of what runs (the hash of its generated code, loop, compiler and
        flags): the lane kernel's while the laws are in lanes (also before it is built),
        else the scalar library's."""
        if self.lanes is not None:
            return self.lanes.key
        if self._wants_lanes() and self.backend is Backend.COMPILED:
            if self._lane_key is None:
                try:
                    bundle, options = lane_build(self.spec, self.options, law_lanes())
                    self._lane_key = bundle.key(options)
                except LanesUnsupported:
                    self.laws = False
            if self.laws:
                return self._lane_key
        if self._key is None:
            self._key = self.spec.bundle.key(self.options)
        return self._key

    def _wants_lanes(self) -> bool:
        """Are the laws (still) to be in lanes: asked for, and not refused by this compiler?"""
        if self.laws and self.options in _LANES_REFUSED:
            self.laws = False
        return self.laws

    def _build(self):
        """Compile or load the library (the compiler is there: checked on construction)."""
        if self._wants_lanes():
            try:
                lanes = BatchKernel(self.spec, self.options, law_lanes())
            except LanesUnsupported:
                self.laws = False
            except BuildTimeout:
                raise
            except BuildError as err:       # (e.g. a compiler without GCC's vector extensions)
                warnings.warn(f"the lane kernel did not compile ({str(err).splitlines()[0][:300]}); "
                              "running CasADi's scalar step (and so for these compile options from now on "
                              "in this process)", RuntimeWarning, stacklevel=3)
                _LANES_REFUSED.add(self.options)
                self.laws = False
            else:
                self.compiled_now, self.build_seconds = lanes.compiled_now, lanes.build_seconds
                self.lanes, self.library = lanes, lanes.library     # last: a run then finds it
                return
        lib = compile_bundle(self.spec.bundle, self.options)
        self.compiled_now, self.build_seconds = lib.built_now, lib.build_seconds
        self._run = entry.struct_entry(lib, "run", entry.RunArgs)
        self.library = lib          # last: a run that sees the library finds its entry point

    @property
    def folder(self) -> Path | None:
        """Where the compiled library (``lib.so``, C sources, ``manifest.json``) lives."""
        return self.library.folder if self.library is not None else None

    def run(self, S0, P, t0: float, h: float, nsteps: int, stride: int, delay: int,
            F_runaway: float = 2e7, v_stop: float = 0.0, series=None, progress=None, bound=None) -> RunOutput:
        """Run ``nsteps`` steps.  ``series``: optional (t0, dt, array (K, series_size)) written
        into the series block of P at every step (linear interpolation).  ``progress``:
        optional ``progress(steps_done)``, called every :data:`PROGRESS_EVERY` steps.
        ``bound``: optional ``(w_t, w_c, T0, C0, J)``: the run stops with ``Status.BOUND``
        once ``w_t max(T0, max tension) + w_c max(C0, max compression) >= J`` (forces in N,
        over every coupler and step so far; ``T0``, ``C0``: the forces of earlier runs).

        Ctrl-C during the run (main thread, Python's default handler) stops the loop within
        :data:`PROGRESS_EVERY` steps and raises ``KeyboardInterrupt`` here, instead of
        waiting for the whole run in C."""
        sp = self.spec
        S0 = np.ascontiguousarray(S0, dtype=float)
        P = np.ascontiguousarray(P, dtype=float)
        if S0.shape != (sp.nS,) or P.shape != (sp.nP,):
            raise ValueError(f"S0 and P must have {sp.nS} and {sp.nP} entries, got {S0.shape} and {P.shape}")
        if series is None:
            ts0, dts, arr = 0.0, 1.0, np.zeros((1, 0))
        else:
            ts0, dts, arr = series
            arr = np.ascontiguousarray(arr, dtype=float)
            if arr.ndim != 2 or arr.shape[1] != sp.series_size or arr.shape[0] < 1:
                raise ValueError(f"series must have {sp.series_size} columns, got shape {arr.shape}")
        bound = checked_bounds(bound, ())
        if self.backend is Backend.COMPILED and self.library is None:
            self._build()
        if self.backend is not Backend.COMPILED:
            return _run_vm(sp, S0, P.copy(), t0, h, nsteps, stride, delay, F_runaway, v_stop, (ts0, dts, arr),
                           progress, bound)
        if self.lanes is not None:          # the same loop over one train, its laws in lanes
            return self.lanes.run(S0[None], P[None], t0, h, nsteps, stride, delay, F_runaway, v_stop,
                                  None if series is None else (ts0, dts, arr[None]), progress, bound[None])[0]
        with entry.interruptible() as interrupted:
            out = self._run_compiled(S0, P, t0, h, nsteps, stride, delay, F_runaway, v_stop, ts0, dts, arr,
                                     entry.progress_tick(progress, interrupted), bound)
        return out          # (an interrupted run raised KeyboardInterrupt on leaving the block)

    def _run_compiled(self, S0, P, t0, h, nsteps, stride, delay, F_runaway, v_stop, ts0, dts, arr, tick, bound):
        sp = self.spec
        n_rec = nsteps // stride + 2
        buf = {"S_out": np.zeros(sp.nS), "Y": np.zeros((n_rec, sp.nY)), "T": np.zeros(n_rec),
               "ext": np.zeros((max(sp.nC, 1), EXT_SIZE)), "info": np.zeros(INFO_SIZE, dtype=np.int64)}
        series = arr.reshape(-1) if arr.size else np.zeros(1)
        args = entry.fill(dict(
            nS=sp.nS, nP=sp.nP, nC=sp.nC, nY=sp.nY, v_off=sp.v_offset, nv=sp.n_vehicles,
            S0=S0, P0=P, t0=t0, h=h, nsteps=nsteps, stride=stride, delay=delay, F_runaway=F_runaway,
            v_stop=v_stop, series=series, n_series=arr.shape[1], n_samp=arr.shape[0], t0s=ts0, dts=dts,
            p_off=sp.series_offset, n_rec=n_rec, progress=tick, progress_every=PROGRESS_EVERY, bound=bound, **buf))
        w0 = time.perf_counter()
        st = Status(self._run(ctypes.byref(args)))
        wall = time.perf_counter() - w0
        if st is Status.BADARG:
            raise ValueError("the compiled loop refused its arguments (sizes or offsets disagree)")
        info = buf["info"]
        n = int(info[Info.RECORDS])
        return RunOutput(st, buf["T"][:n].copy(), buf["Y"][:n].copy(), buf["S_out"], buf["ext"][:sp.nC],
                         int(info[Info.STEPS]), int(info[Info.BAD_INDEX]), int(info[Info.BAD_STEP]), wall)


def _series_at(t, ts0, dts, arr):
    s = (t - ts0) / dts
    i = int(np.floor(s))
    if i < 0:
        i, s = 0, 0.0
    if i >= arr.shape[0] - 1:
        return arr[-1]
    f = s - i
    return arr[i] + f * (arr[i + 1] - arr[i])


def _run_vm(sp: LoopSpec, S0, P, t0, h, nsteps, stride, delay, F_runaway, v_stop, series,
            progress=None, bound=NO_BOUND) -> RunOutput:
    """The loop of ``runner.c``, line for line, over the CasADi VM."""
    ts0, dts, arr = series
    step, out = sp.step, sp.output
    nS, nC, voff, N = sp.nS, sp.nC, sp.v_offset, sp.n_vehicles
    p_off = sp.series_offset
    ring = np.zeros(max(delay, 1))
    ext = np.zeros((nC, EXT_SIZE))
    ext[:, Ext.F_MAX], ext[:, Ext.T_MAX], ext[:, Ext.F_MIN], ext[:, Ext.T_MIN] = -np.inf, t0, np.inf, t0
    S = S0.copy()
    Ys, Ts = [], []
    status, bad, bad_step, done = Status.OK, -1, -1, 0
    Tmax = Cmax = -np.inf
    w0 = time.perf_counter()
    for k in range(nsteps + 1):
        t = t0 + k * h
        udel = ring[k % delay] if delay > 0 else 0.0
        if arr.shape[1]:
            P[p_off:p_off + arr.shape[1]] = _series_at(t, ts0, dts, arr)
        if k % stride == 0 or k == nsteps:
            Ys.append(np.array(out(S=S, P=P, t=t, u_del=udel)["y"]).ravel())
            Ts.append(t)
            if v_stop > 0 and k > 0 and np.max(np.abs(S[voff:voff + N])) < v_stop:
                status = Status.STOPPED
                break
        if k == nsteps:
            break
        r = step(S=S, P=P, t=t, h=h, u_del=udel)
        Sn, u, F = np.array(r["S_next"]).ravel(), float(r["u"]), np.array(r["F"]).ravel()
        if delay > 0:
            ring[k % delay] = u
        badF = np.nonzero(~(np.abs(F) <= F_runaway))[0]
        if badF.size:
            c = int(badF[0])
            status = Status.RUNAWAY if np.isfinite(F[c]) else Status.NONFINITE
            bad, bad_step = nS + c, k
            break
        up = F > ext[:, Ext.F_MAX]
        ext[up, Ext.F_MAX], ext[up, Ext.T_MAX] = F[up], t
        dn = F < ext[:, Ext.F_MIN]
        ext[dn, Ext.F_MIN], ext[dn, Ext.T_MIN] = F[dn], t
        if nC:
            Tmax, Cmax = max(Tmax, F.max()), max(Cmax, -F.min())
        if (bound[Bound.W_TENSION] * max(Tmax, bound[Bound.T_FLOOR])
                + bound[Bound.W_COMPRESSION] * max(Cmax, bound[Bound.C_FLOOR]) >= bound[Bound.J]):
            status, bad_step, S, done = Status.BOUND, k, Sn, k + 1
            break
        nf = np.nonzero(~np.isfinite(Sn))[0]
        if nf.size:
            status, bad, bad_step = Status.NONFINITE, int(nf[0]), k
            break
        S = Sn
        done = k + 1
        if progress is not None and done % PROGRESS_EVERY == 0:
            progress(done)
    wall = time.perf_counter() - w0
    return RunOutput(status, np.array(Ts), np.array(Ys), S, ext, done, bad, bad_step, wall)


__all__ = ["Kernel", "LoopSpec", "RunOutput", "Status", "loop_header", "RUNNER"]
