"""Compile stage: a :class:`Kernel` runs the fixed-step loop of one model.

It sees CasADi Functions and a few offsets (:class:`LoopSpec`), never a train or a YAML
file.  ``Backend.COMPILED``: the ``step`` and ``output`` Functions are generated as C and
compiled with the hand-written loop ``runner.c`` into one library through the one cache
(:func:`symtrain.codegen.cache.compile_bundle`), and the loop is called through ctypes
with one argument struct (:mod:`symtrain.codegen.entry`).

``Backend.VM``: the same loop in Python over CasADi's virtual machine.  It exists as a
fallback when no C compiler is available (with a warning) and as the reference for the
compiled == VM test.  It is slow by design.
"""
from __future__ import annotations

import ctypes
import re
import time
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from symtrain.codegen import entry
from symtrain.codegen.cache import Bundle, CompilerMissing, compile_bundle, require_compiler
from symtrain.codegen.entry import EXT_SIZE, INFO_SIZE, Bound, Ext, Info, Status
from symtrain.core.options import Backend, CompileOptions

RUNNER = Path(__file__).with_name("runner.c")
NO_BOUND = tuple(np.inf if b is Bound.J else 0.0 for b in Bound)   # Kernel.run's bound that never stops a run
PROGRESS_EVERY = 2000   # steps between the loop's progress calls (~30 ms of the reference train)
ROLES = ("step", "output")
# the named inputs and outputs runner.c uses (by the generated STEP_IN_<name> macros)
STEP_IO = (("S", "P", "t", "h", "u_del"), ("S_next", "u", "F"))
OUTPUT_IO = (("S", "P", "t", "u_del"), ("y",))


@dataclass(frozen=True, eq=False)
class LoopSpec:
    """What the loop needs to know of a model.

    ``step(S, P, t, h, u_del) -> (S_next, u, F)`` and ``output(S, P, t, u_del) -> y``
    (inputs and outputs by these names); the speeds of the ``n_vehicles`` vehicles start
    at ``v_offset`` in S; time-series inputs are written into ``P[series_offset:
    series_offset + series_size]``.  Sizes of S, P, F and y come from the Functions.
    """

    step: ca.Function
    output: ca.Function
    v_offset: int
    n_vehicles: int
    series_offset: int
    series_size: int
    link: tuple = ()          # black-box libraries the Functions call

    def __post_init__(self):
        for f, (ins, outs) in ((self.step, STEP_IO), (self.output, OUTPUT_IO)):
            if tuple(f.name_in()) != ins or tuple(f.name_out()) != outs:
                raise ValueError(f"{f.name()}: expected inputs {ins} and outputs {outs}, "
                                 f"got {tuple(f.name_in())} -> {tuple(f.name_out())}")
        if not 0 <= self.v_offset <= self.nS - self.n_vehicles:
            raise ValueError("speed block outside the state")
        if not 0 <= self.series_offset <= self.nP - self.series_size:
            raise ValueError("series block outside the parameters")

    @property
    def nS(self) -> int:
        return self.step.size1_in("S")

    @property
    def nP(self) -> int:
        return self.step.size1_in("P")

    @property
    def nC(self) -> int:
        return self.step.size1_out("F")

    @property
    def nY(self) -> int:
        return self.output.size1_out("y")

    @cached_property
    def bundle(self) -> Bundle:
        return Bundle("train kernel", (("step", self.step), ("output", self.output)),
                      sources=(RUNNER,), header=loop_header, exports=("run",), link=tuple(self.link))


_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def function_macros(prefix: str, functions: dict, roles) -> list[str]:
    """C macros naming each generated Function ``<ROLE>`` (and its ``_WORK``, ``_SPARSITY_IN``,
    ``_SPARSITY_OUT``), their prototypes, and the position of every named input and output
    (``<ROLE>_IN_<name>``, ``<ROLE>_OUT_<name>``), from the Functions themselves."""
    lines = ["#ifndef casadi_real", "#define casadi_real double", "#endif",
             "#ifndef casadi_int", "#define casadi_int long long int", "#endif"]
    for role in roles:
        f, up = functions[role], role.upper()
        for what in ("", "_work", "_sparsity_in", "_sparsity_out"):
            lines.append(f"#define {up}{what.upper()} {prefix}{role}{what}")
        lines += [f"int {up}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);",
                  f"int {up}_WORK(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);",
                  f"const casadi_int* {up}_SPARSITY_IN(casadi_int i);",
                  f"const casadi_int* {up}_SPARSITY_OUT(casadi_int i);"]
        for kind, names in (("IN", f.name_in()), ("OUT", f.name_out())):
            for i, n in enumerate(names):
                if not _IDENT.match(n):
                    raise ValueError(f"{role}: {n!r} is not a C identifier")
                lines.append(f"#define {up}_{kind}_{n} {i}")
    return lines


def loop_header(prefix: str, functions: dict) -> str:
    """``symtrain_loop.h``: status codes, the argument struct, the prefixed names and the
    position of every named input/output of the step and output Functions."""
    lines = ["/* generated by symtrain (codegen/kernel.py): do not edit */",
             "#ifndef SYMTRAIN_LOOP_H", "#define SYMTRAIN_LOOP_H", "#include <stdint.h>",
             entry.c_status(), entry.c_flush_denormals(), entry.c_struct(), entry.c_indices()]
    lines += function_macros(prefix, functions, ROLES) + [entry.c_dense()]
    lines += [f"#define RUN {prefix}run", f"int RUN(const {entry.STRUCT}* a);", "#endif", ""]
    return "\n".join(lines)


@dataclass
class RunOutput:
    """Raw result of one run (SI).  ``status`` is a :class:`Status`."""

    status: Status
    T: np.ndarray       # (n_rec,) record times [s]
    Y: np.ndarray       # (n_rec, nY) outputs
    S_final: np.ndarray
    ext: np.ndarray     # (nC, 4) max, t_max, min, t_min of coupler forces
    steps: int
    bad_index: int      # state index (or nS + coupler) of a failure, -1 if none
    bad_step: int
    wall: float         # seconds spent in the loop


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
    """

    def __init__(self, spec: LoopSpec, backend: Backend = Backend.COMPILED,
                 options: CompileOptions = CompileOptions(), eager: bool = True):
        self.spec, self.options = spec, options
        self.key = spec.bundle.key(options)
        self.backend = backend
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

    def _build(self):
        """Compile or load the library (the compiler is there: checked on construction)."""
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


def checked_bounds(bound, shape: tuple) -> np.ndarray:
    """``bound`` (None: :data:`NO_BOUND`) as a C-contiguous array of ``shape`` rows of
    :class:`Bound` entries (one row broadcast), checked: weights >= 0, no NaN."""
    b = np.array(NO_BOUND if bound is None else bound, dtype=float)
    if b.shape not in ((entry.BOUND_SIZE,), (*shape, entry.BOUND_SIZE)):
        raise ValueError("bound: expected (w_t >= 0, w_c >= 0, T0, C0, J)")
    b = np.ascontiguousarray(np.broadcast_to(b, (*shape, entry.BOUND_SIZE)))
    if (b[..., Bound.W_TENSION] < 0).any() or (b[..., Bound.W_COMPRESSION] < 0).any() or np.isnan(b).any():
        raise ValueError("bound: expected (w_t >= 0, w_c >= 0, T0, C0, J)")
    return b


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
