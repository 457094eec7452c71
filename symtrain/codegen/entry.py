"""The C entry point of the time loop, described once.

:data:`RUN_ARGS` lists the fields of the one struct that the loop ``RUN(const
symtrain_run_args*)`` takes.  From it are generated

* the C ``typedef`` (:func:`c_struct`), written into the kernel's generated header that
  ``runner.c`` includes (and into an exported bundle's header);
* the ctypes mirror (:class:`RunArgs`), used by :mod:`symtrain.codegen.kernel`.

:class:`Status` is the one list of the loop's status codes; its C ``#define`` s are
generated from it too (:func:`c_status`).  Nothing here is written twice by hand.
"""
from __future__ import annotations

import contextlib
import ctypes
import enum
import signal
import threading
from dataclasses import dataclass


class Status(enum.IntEnum):
    """What a run of the loop ended with (returned by ``RUN``)."""

    OK = 0          # all steps done
    NONFINITE = 1   # a state or coupler force became NaN/inf
    RUNAWAY = 2     # a coupler force exceeded the runaway limit
    STOPPED = 3     # the whole train stands still (v_stop reached)
    NOMEM = 4       # (kept for the stepping library: caller memory too small)
    EVAL = 5        # a generated function reported an evaluation error
    BADARG = 6      # sizes or offsets in the argument struct disagree with the kernel
    TABLE_FULL = 7  # a brake command found no free slot in the runtime event table
    INTERRUPTED = 8  # the progress callback asked to stop (Ctrl-C during a long run)
    BOUND = 9       # the forces so far reached the caller's bound (the rest of the run is not needed)


@dataclass(frozen=True)
class Field:
    name: str
    kind: str     # "int", "real", "in" (const real*), "out" (real*), "out_int" (int64*),
                  # "callback" (int (*)(int64_t), may be NULL)
    doc: str


# the progress callback of every whole-run loop (a progress bar, Ctrl-C)
PROGRESS_FIELDS: tuple[Field, ...] = (
    Field("progress", "callback", "called with the steps done every progress_every steps; nonzero: stop"),
    Field("progress_every", "int", "steps between progress calls (0: never)"),
)

RUN_ARGS: tuple[Field, ...] = (
    Field("nS", "int", "state size (checked against the step function)"),
    Field("nP", "int", "parameter size (checked against the step function)"),
    Field("nC", "int", "couplers: size of the step's coupler-force output (checked)"),
    Field("nY", "int", "output size (checked against the output function)"),
    Field("v_off", "int", "offset of the vehicle speeds in the state"),
    Field("nv", "int", "vehicles (speeds from v_off)"),
    Field("S0", "in", "initial state [nS]"),
    Field("P0", "in", "parameters [nP] (copied; series columns are written into the copy)"),
    Field("t0", "real", "start time [s]"),
    Field("h", "real", "step [s]"),
    Field("nsteps", "int", "steps to take"),
    Field("stride", "int", "record every stride steps (>= 1)"),
    Field("delay", "int", "radio delay of the remote command [steps] (>= 0)"),
    Field("F_runaway", "real", "|coupler force| limit of a run [N]"),
    Field("v_stop", "real", "stop when every |v| < v_stop, checked at records (0: never)"),
    Field("series", "in", "time series [n_samp x n_series], row-major"),
    Field("n_series", "int", "columns of the series (0: none)"),
    Field("n_samp", "int", "samples of the series"),
    Field("t0s", "real", "time of the first sample [s]"),
    Field("dts", "real", "sample spacing [s] (> 0)"),
    Field("p_off", "int", "where the series columns go in the parameter copy"),
    Field("n_rec", "int", "capacity of Y and T in records (>= nsteps / stride + 2)"),
    Field("S_out", "out", "final state [nS]"),
    Field("Y", "out", "records [n_rec x nY]"),
    Field("T", "out", "record times [n_rec]"),
    Field("ext", "out", "per coupler, the columns of Ext (max, t_max, min, t_min) [nC x EXT_SIZE]"),
    Field("info", "out_int", "the entries of Info (steps done, records written, bad index, bad step) [INFO_SIZE]"),
    *PROGRESS_FIELDS,
    Field("bound", "in", "the entries of Bound (w_t, w_c, T0, C0, J) [BOUND_SIZE]: stop with ST_BOUND once "
          "w_t max(T0, max tension) + w_c max(C0, max compression) >= J, forces [N] over every coupler and step "
          "so far; NULL: never"),
)


class Info(enum.IntEnum):
    """The loop's ``info`` array (int64), by entry: its C names are ``INFO_<NAME>``."""
    STEPS = 0        # steps done
    RECORDS = 1      # records written
    BAD_INDEX = 2    # index of the bad quantity (a state index, or nS + coupler); -1: none
    BAD_STEP = 3     # step of the failure; -1: none


class Ext(enum.IntEnum):
    """The columns of the loop's per-coupler ``ext`` array [nC x EXT_SIZE]: ``EXT_<NAME>``."""
    F_MAX = 0        # largest force [N] (+ tension)
    T_MAX = 1        # its time [s]
    F_MIN = 2        # smallest force [N]
    T_MIN = 3        # its time [s]


class Bound(enum.IntEnum):
    """The entries of the loop's ``bound`` input: ``BOUND_<NAME>`` (ST_BOUND once
    W_TENSION max(T_FLOOR, max tension) + W_COMPRESSION max(C_FLOOR, max compression) >= J)."""
    W_TENSION = 0
    W_COMPRESSION = 1
    T_FLOOR = 2      # [N]
    C_FLOOR = 3      # [N]
    J = 4


INFO_SIZE, EXT_SIZE, BOUND_SIZE = len(Info), len(Ext), len(Bound)


def bound_of(**entries: float) -> tuple:
    """A ``bound`` for the loop from its entries by name (``w_tension=..., ..., j=...``),
    in :class:`Bound` order; every entry must be given."""
    missing = [b.name.lower() for b in Bound if b.name.lower() not in entries]
    extra = sorted(set(entries) - {b.name.lower() for b in Bound})
    if missing or extra:
        raise TypeError(f"bound_of: missing {missing}, unknown {extra}")
    return tuple(float(entries[b.name.lower()]) for b in Bound)


def c_indices() -> str:
    """The ``#define`` s of :class:`Info`, :class:`Ext` and :class:`Bound` (and their sizes)."""
    lines = [f"#define {cls.__name__.upper()}_{e.name} {int(e)}" for cls in (Info, Ext, Bound) for e in cls]
    lines += [f"#define INFO_SIZE {INFO_SIZE}", f"#define EXT_SIZE {EXT_SIZE}", f"#define BOUND_SIZE {BOUND_SIZE}"]
    return "\n".join(lines)

# the adjoint (reverse) sweep of a smooth max of the coupler forces: codegen/adjoint.c
ADJ_ARGS: tuple[Field, ...] = (
    Field("nS", "int", "state size (checked against the step function)"),
    Field("nP", "int", "parameter size (checked)"),
    Field("nC", "int", "couplers (checked)"),
    Field("S0", "in", "initial state [nS]"),
    Field("P0", "in", "parameters [nP]"),
    Field("t0", "real", "start time [s]"),
    Field("h", "real", "step [s]"),
    Field("nsteps", "int", "steps"),
    Field("delay", "int", "radio delay [steps]"),
    Field("sign", "real", "+1: smooth max of the tension, -1: of the compression"),
    Field("rho", "real", "sharpness of the log-sum-exp (dimensionless, on F / F_ref)"),
    Field("F_ref", "real", "force scale of the log-sum-exp [N]"),
    Field("backward", "int", "1: the reverse sweep too, 0: only J (the forward run)"),
    Field("segment", "int", "steps K of a tape segment (1 .. nsteps; nsteps: the whole run, no recomputation)"),
    Field("tape", "out", "states of one segment's steps [K x nS] (workspace)"),
    Field("u_tape", "out", "driver command of every step [nsteps + 1] (workspace)"),
    Field("F_tape", "out", "coupler forces of every step [nsteps x nC] (workspace)"),
    Field("nZ", "int", "component-call values per step that the reverse reads (checked)"),
    Field("Z_tape", "out", "those values of one segment's steps [K x nZ] (workspace)"),
    Field("checkpoints", "out", "the state at each segment's start [ceil(nsteps / K) x nS] (workspace)"),
    Field("J", "out", "smooth max, exact max [2]"),
    Field("dJ_dP", "out", "gradient with respect to P [nP]"),
    Field("dJ_dS0", "out", "gradient with respect to S0 [nS]"),
    *PROGRESS_FIELDS,
)

# the tangent (forward-mode) sweep of a run's outputs along a few directions: codegen/tangent.c
TAN_ARGS: tuple[Field, ...] = (
    Field("nS", "int", "state size (checked against the step function)"),
    Field("nP", "int", "parameter size (checked)"),
    Field("nC", "int", "couplers (checked)"),
    Field("nd", "int", "directions (checked against the tangent step)"),
    Field("S0", "in", "initial state [nS]"),
    Field("P0", "in", "parameters [nP]"),
    Field("dS0", "in", "initial-state directions [nd x nS], one row per direction"),
    Field("dP", "in", "parameter directions [nd x nP], one row per direction"),
    Field("t0", "real", "start time [s]"),
    Field("h", "real", "step [s]"),
    Field("nsteps", "int", "steps"),
    Field("delay", "int", "radio delay [steps]"),
    Field("rho", "real", "sharpness of the log-sum-exp (dimensionless, on F / F_ref)"),
    Field("F_ref", "real", "force scale of the log-sum-exp [N]"),
    Field("S_out", "out", "final state [nS]"),
    Field("dS_out", "out", "its derivatives [nd x nS]"),
    Field("peaks", "out", "max tension, max compression (> 0), their smooth maxima [N] [4]"),
    Field("d_peaks", "out", "their derivatives [4 x nd]"),
    Field("where", "out_int", "step and coupler of the max tension, of the max compression [4]"),
    *PROGRESS_FIELDS,
)

# the shooting sweep of a horizon of piecewise-constant commands: codegen/shooting.c
SHOT_ARGS: tuple[Field, ...] = (
    Field("nX", "int", "augmented state size (checked against the step function)"),
    Field("nU", "int", "commands per interval (checked)"),
    Field("nP", "int", "parameter size (checked)"),
    Field("nY", "int", "node outputs (checked against the node function)"),
    Field("nd", "int", "directions of the block (checked against the tangent step)"),
    Field("N", "int", "intervals"),
    Field("M", "int", "steps per interval"),
    Field("h", "real", "step [s]"),
    Field("X0", "in", "initial augmented state [nX]"),
    Field("U", "in", "commands [N x nU], one row per interval"),
    Field("P0", "in", "parameters [nP]"),
    Field("tangents", "int", "1: the tangents too, 0: the primal only"),
    Field("first", "int", "first interval with a nonzero seed (the tangents are zero before it)"),
    Field("seed", "in", "command directions [nd x N x nU] (not read or written without tangents)"),
    Field("Xn", "out", "augmented state at each interval's end [N x nX]"),
    Field("Yn", "out", "node outputs [N x nY]"),
    Field("dXn", "out", "their tangents [N x nd x nX] (not read or written without tangents)"),
    Field("dYn", "out", "[N x nd x nY] (not read or written without tangents)"),
    *PROGRESS_FIELDS,
)

# many trains of one structure stepped in SIMD lanes (K at a time): codegen/batch.c
BATCH_ARGS: tuple[Field, ...] = (
    Field("lanes", "int", "the lane width K the library was compiled for (checked)"),
    Field("nS", "int", "state size (checked against the step function)"),
    Field("nP", "int", "parameter size (checked)"),
    Field("nC", "int", "couplers (checked)"),
    Field("nY", "int", "output size (checked against the output function)"),
    Field("v_off", "int", "offset of the vehicle speeds in the state"),
    Field("nv", "int", "vehicles (speeds from v_off)"),
    Field("n_trains", "int", "trains (rows of S0, P0, ...)"),
    Field("S0", "in", "initial states [n_trains x nS]"),
    Field("P0", "in", "parameters [n_trains x nP]"),
    Field("t0", "real", "start time [s]"),
    Field("h", "real", "step [s]"),
    Field("nsteps", "int", "steps to take"),
    Field("stride", "int", "record every stride steps (>= 1)"),
    Field("delay", "in_int", "radio delay of each train's remote command [steps] (>= 0) [n_trains]"),
    Field("F_runaway", "real", "|coupler force| limit of a run [N]"),
    Field("v_stop", "real", "stop when every |v| < v_stop, checked at records (0: never)"),
    Field("series", "in", "each train's time series [n_trains x n_samp x n_series], row-major"),
    Field("n_series", "int", "columns of the series (0: none)"),
    Field("n_samp", "int", "samples of the series"),
    Field("t0s", "real", "time of the first sample [s]"),
    Field("dts", "real", "sample spacing [s] (> 0)"),
    Field("p_off", "int", "where the series columns go in the parameter copy"),
    Field("n_rec", "int", "capacity of Y and T per train in records (>= nsteps / stride + 2)"),
    Field("S_out", "out", "final states [n_trains x nS]"),
    Field("Y", "out", "records [n_trains x n_rec x nY]"),
    Field("T", "out", "record times [n_trains x n_rec]"),
    Field("ext", "out", "per train and coupler, the columns of Ext [n_trains x nC x EXT_SIZE]"),
    Field("info", "out_int", "per train, the entries of Info [n_trains x INFO_SIZE]"),
    Field("status", "out_int", "per train, its Status [n_trains]"),
    Field("bound", "in", "per train, the entries of Bound [n_trains x BOUND_SIZE] (see RUN_ARGS); NULL: never"),
    *PROGRESS_FIELDS,
)

PEAKS = ("max_tension", "max_compression", "smooth_max_tension", "smooth_max_compression")

PROGRESS = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int64)   # int (*)(int64_t steps_done)
_C = {"int": "int64_t {}", "real": "double {}", "in": "const double* {}", "out": "double* {}",
      "in_int": "const int64_t* {}",
      "out_int": "int64_t* {}", "callback": "int (*{})(int64_t)"}     # C declarations of a field
_CTYPES = {"int": ctypes.c_int64, "real": ctypes.c_double, "in": ctypes.POINTER(ctypes.c_double),
           "in_int": ctypes.POINTER(ctypes.c_int64),
           "out": ctypes.POINTER(ctypes.c_double), "out_int": ctypes.POINTER(ctypes.c_int64),
           "callback": PROGRESS}
STRUCT = "symtrain_run_args"


ADJ_STRUCT = "symtrain_adj_args"
TAN_STRUCT = "symtrain_tan_args"
SHOT_STRUCT = "symtrain_shot_args"
BATCH_STRUCT = "symtrain_batch_args"


def c_struct(name: str = STRUCT, fields: tuple[Field, ...] = RUN_ARGS) -> str:
    lines = [f"typedef struct {name} {{"]
    lines += [f"  {_C[f.kind].format(f.name)};  /* {f.doc} */" for f in fields]
    lines.append(f"}} {name};")
    return "\n".join(lines)


def c_status() -> str:
    return "\n".join(f"#define ST_{s.name} {int(s)}" for s in Status)


def c_flush_denormals() -> str:
    """``FTZ_ON`` / ``FTZ_OFF``: flush denormals to zero inside a whole-run loop.  Relaxing
    internal states (Maxwell forces of separated buffers, smooth switches far from their
    threshold) decay into the denormal range, where x86 arithmetic is ~100x slower; values
    below 1e-308 carry no physics.  The caller's mode is restored on return."""
    return "\n".join([
        "#if defined(__SSE2__)", "#include <xmmintrin.h>",
        "#define FTZ_ON unsigned int csr_saved = _mm_getcsr(); _mm_setcsr(csr_saved | 0x8040);",
        "#define FTZ_OFF _mm_setcsr(csr_saved);",
        "#define FTZ_PAUSE _mm_setcsr(csr_saved);  /* around a call out (the caller's mode) */",
        "#define FTZ_RESUME _mm_setcsr(csr_saved | 0x8040);",
        "#else", "#define FTZ_ON", "#define FTZ_OFF", "#define FTZ_PAUSE", "#define FTZ_RESUME", "#endif"])


def c_dense() -> str:
    """``dense(sp, rows, cols)``: whether a generated sparsity pattern is a dense rows x cols
    matrix (CasADi writes {nrow, ncol, colind[ncol + 1], rows}, or {nrow, ncol, 1} for a
    dense one; colind[0] is 0 in the long form).  For the hand-written C to check the sizes
    of the generated functions it calls."""
    return "\n".join([
        "static inline int dense(const casadi_int* sp, int64_t rows, int64_t cols)",
        "{",
        "  return sp != 0 && sp[0] == rows && sp[1] == cols && (sp[2] == 1 || sp[2 + cols] == rows * cols);",
        "}"])


def progress_tick(progress, interrupted):
    """The loop's :data:`PROGRESS` callback: ``progress(steps_done)`` if given (a failing
    display never stops a run), and stop (nonzero) once ``interrupted()``."""
    def tick(done):
        if progress is not None:
            try:
                progress(int(done))
            except Exception:
                pass
        return 1 if interrupted() else 0
    return PROGRESS(tick)


def c_tick() -> str:
    """``TICK(count)``, for a sweep over an argument struct ``a`` with ``progress`` and
    ``progress_every``, a ``status`` and a ``done:`` label: every ``progress_every`` steps of
    work it calls the caller's callback (Ctrl-C) and stops with ``ST_INTERRUPTED`` on a
    nonzero answer."""
    return "\n".join([
        "#define TICK(count) do { \\",
        "    if (a->progress && a->progress_every > 0 && (count) % a->progress_every == 0) { \\",
        "      FTZ_PAUSE int stop_ = a->progress(count); FTZ_RESUME \\",
        "      if (stop_) { status = ST_INTERRUPTED; goto done; } \\",
        "    } } while (0)"])


class RunArgs(ctypes.Structure):
    _fields_ = [(f.name, _CTYPES[f.kind]) for f in RUN_ARGS]


class AdjArgs(ctypes.Structure):
    _fields_ = [(f.name, _CTYPES[f.kind]) for f in ADJ_ARGS]


class TanArgs(ctypes.Structure):
    _fields_ = [(f.name, _CTYPES[f.kind]) for f in TAN_ARGS]


class ShotArgs(ctypes.Structure):
    _fields_ = [(f.name, _CTYPES[f.kind]) for f in SHOT_ARGS]


class BatchArgs(ctypes.Structure):
    _fields_ = [(f.name, _CTYPES[f.kind]) for f in BATCH_ARGS]


# Set by every SIGINT handler of symtrain's: the command line maps whatever a Ctrl-C became
# on its way up (a KeyboardInterrupt, CasADi's RuntimeError, a compiler killed with the
# process group, a loop's INTERRUPTED status) to exit 130.
INTERRUPTED = threading.Event()
_OURS: set = set()


def _ours(handler):
    """``handler`` recorded as symtrain's (a nested block may replace it) and noting the
    interrupt in :data:`INTERRUPTED` before it acts."""
    def h(signum, frame):
        INTERRUPTED.set()
        return handler(signum, frame)
    _OURS.add(h)
    return h


def record_and_raise(signum, frame):
    """The command line's SIGINT handler: Python's default (KeyboardInterrupt), recorded."""
    INTERRUPTED.set()
    raise KeyboardInterrupt


_OURS.add(record_and_raise)


@contextlib.contextmanager
def _sigint(handler):
    """``handler`` for SIGINT while the block runs, then the one before again; only in the
    main thread and only over Python's default handler or one of symtrain's (a caller's
    handler, e.g. a study's, is left alone)."""
    before = signal.getsignal(signal.SIGINT)
    swap = (threading.current_thread() is threading.main_thread()
            and (before is signal.default_int_handler or before in _OURS))
    h = _ours(handler) if swap else None
    if swap:
        signal.signal(signal.SIGINT, h)
    try:
        yield
    finally:
        if swap:
            signal.signal(signal.SIGINT, before)
            _OURS.discard(h)


@contextlib.contextmanager
def interruptible():
    """While the C loop runs: Ctrl-C sets a flag (which the loop's progress call reads)
    instead of raising at once, where Python would only see it after the whole run; the
    block then ends in KeyboardInterrupt."""
    hit = []
    with _sigint(lambda *_: hit.append(True)):
        yield lambda: bool(hit)
    if hit:
        raise KeyboardInterrupt


@contextlib.contextmanager
def remembered_interrupt():
    """Around a solver that turns Ctrl-C into a failed evaluation and goes on (IPOPT through
    CasADi reports ``NonIpopt_Exception_Thrown`` and the caller would start its next round):
    Ctrl-C still raises at once (so the evaluation stops), and is remembered, so that the
    block ends in KeyboardInterrupt whatever the solver did with it; the yielded function
    tells whether it came."""
    hit = []

    def handler(*_):
        hit.append(True)
        raise KeyboardInterrupt
    with _sigint(handler):
        yield lambda: bool(hit)
    if hit:
        raise KeyboardInterrupt


@contextlib.contextmanager
def without_interrupt_report():
    """While the block runs, the process's standard error passes through a pipe that drops
    CasADi's own report of a Ctrl-C it caught in a solver (a ``WARNING("KeyboardInterrupt
    Exception")`` line): the command line says "interrupted" once.  Every other line goes
    on at once, unchanged."""
    import os
    import sys
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):      # no real file behind sys.stderr
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    r, w = os.pipe()
    os.dup2(w, fd)
    os.close(w)

    def forward():
        with os.fdopen(r, "rb") as src:
            for line in src:
                if b"KeyboardInterrupt" not in line:
                    os.write(saved, line)
    t = threading.Thread(target=forward, daemon=True)
    t.start()
    try:
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, fd)          # the pipe's last writer closed: the thread reads to its end
        t.join(5.0)
        os.close(saved)


def stop_on_interrupt(interrupted):
    """A :data:`PROGRESS` callback that asks the loop to stop once ``interrupted()``."""
    return PROGRESS(lambda done: 1 if interrupted() else 0)


def call(f, values: dict, cls, fields: tuple[Field, ...], progress_every: int):
    """Fill ``cls`` from ``values`` (:func:`fill`) with a progress callback that stops the
    loop on Ctrl-C (:func:`interruptible`) and call ``f`` with it: (status, wall seconds).
    Ctrl-C raises ``KeyboardInterrupt`` here once the loop has stopped."""
    import time
    w0 = time.perf_counter()
    with interruptible() as interrupted:
        tick = stop_on_interrupt(interrupted)
        args = fill(dict(values, progress=tick, progress_every=progress_every), cls, fields)
        st = Status(f(ctypes.byref(args)))
    return st, time.perf_counter() - w0


def struct_entry(library, name: str, cls):
    """The exported C function ``int name(const cls*)`` of a loaded ``library``."""
    f = library.symbol(name)
    f.restype = ctypes.c_int
    f.argtypes = [ctypes.POINTER(cls)]
    return f


INT64_MAX = 2 ** 63 - 1


def fill(values: dict, cls=RunArgs, fields: tuple[Field, ...] = RUN_ARGS):
    """A ``cls`` struct (:class:`RunArgs` by default) from ``values`` (numpy arrays for the
    pointer fields, which the caller keeps alive).  Every field must be given; integers
    must fit int64."""
    import numpy as np

    missing = [f.name for f in fields if f.name not in values]
    if missing:
        raise KeyError(f"run arguments missing: {', '.join(missing)}")
    a = cls()
    for f in fields:
        v = values[f.name]
        if f.kind == "int":
            v = int(v)
            if not -INT64_MAX <= v <= INT64_MAX:
                raise OverflowError(f"run argument {f.name} = {v} does not fit a 64-bit integer")
        elif f.kind == "real":
            v = float(v)
        elif f.kind == "callback":
            v = v if v is not None else PROGRESS()        # NULL: no calls
        else:
            want = np.int64 if f.kind in ("out_int", "in_int") else np.float64
            if not (isinstance(v, np.ndarray) and v.dtype == want and v.flags.c_contiguous):
                raise TypeError(f"run argument {f.name}: expected a C-contiguous {want.__name__} array")
            if f.kind not in ("in", "in_int") and not v.flags.writeable:
                raise TypeError(f"run argument {f.name}: output array is read-only")
            v = v.ctypes.data_as(_CTYPES[f.kind])
        setattr(a, f.name, v)
    return a


__all__ = ["Status", "PROGRESS", "RUN_ARGS", "RunArgs", "ADJ_ARGS", "AdjArgs", "TAN_ARGS", "TanArgs", "SHOT_ARGS", "ShotArgs",
           "BATCH_ARGS", "BatchArgs", "BATCH_STRUCT",
           "fill", "struct_entry", "interruptible", "remembered_interrupt", "without_interrupt_report",
           "INTERRUPTED", "record_and_raise",
           "stop_on_interrupt", "call", "progress_tick", "PROGRESS_FIELDS",
           "c_struct", "c_status", "c_tick", "c_dense", "STRUCT", "ADJ_STRUCT", "TAN_STRUCT", "SHOT_STRUCT", "PEAKS",
           "BOUND_SIZE", "Info", "Ext", "Bound", "INFO_SIZE", "EXT_SIZE", "c_indices", "bound_of"]
