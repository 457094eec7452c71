"""Compile stage: a CasADi Function as C over ``K`` lanes (SIMD across trains).

:func:`lane_source` writes C for a Function evaluated for ``K`` independent instances at
once: every value is ``K`` doubles wide, lanes innermost (nonzero ``e`` of lane ``l`` of an
argument at ``x[e*K + l]``), and every instruction of the Function's algorithm becomes a
loop over the lanes that the compiler turns into vector instructions (``K`` = 4 doubles
with AVX2, 8 with AVX-512).

The algorithm is CasADi's own, walked instruction by instruction (``instruction_id``,
``instruction_input``, ``instruction_output``): an MX Function's glue (inputs, nonzero
selections, concatenations, products, calls) and the SX Functions it calls, directly or
``map``-ped.  Each lane performs the operations of CasADi's scalar code in the same order
(products summed in CasADi's order; ``fmin``/``fmax``/``sign`` as glibc and CasADi define
them), and functions without a vector instruction (``exp``, ``tanh``, ``atan``) are
called per lane, so with ``-ffp-contract=off`` a lane's results are the scalar kernel's
bit for bit (the batch test checks it).  The code is emitted once per distinct Function
and a ``map`` is a loop of calls, so its size does not grow with the train's length
(except the index tables of the glue, like CasADi's own).

An operation it does not know raises :class:`LanesUnsupported`; the caller then runs the
trains one by one through the scalar kernel.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np


class LanesUnsupported(NotImplementedError):
    """A Function uses an operation the lane emitter does not write (e.g. an external
    black-box call)."""


_OPS = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}

# elementwise operations as C expressions of K-wide vectors (``vd``; {0}, {1}: the
# operands), each computing per lane what CasADi's generated scalar code computes
# (casadi_sq, casadi_sign, C99/glibc fmin and fmax, comparisons as 0/1); functions without a
# vector instruction are called per lane (V1/V2)
_EXPR = {
    "OP_ADD": "({0}+{1})", "OP_SUB": "({0}-{1})", "OP_MUL": "({0}*{1})", "OP_DIV": "({0}/{1})",
    "OP_NEG": "(-{0})", "OP_TWICE": "(SPLAT(2.)*{0})", "OP_INV": "(SPLAT(1.)/{0})", "OP_SQ": "({0}*{0})",
    "OP_LT": "B2D({0}<{1})", "OP_LE": "B2D({0}<={1})", "OP_EQ": "B2D({0}=={1})", "OP_NE": "B2D({0}!={1})",
    "OP_NOT": "B2D({0}==ZERO)", "OP_AND": "B2D(({0}!=ZERO)&({1}!=ZERO))", "OP_OR": "B2D(({0}!=ZERO)|({1}!=ZERO))",
    "OP_IF_ELSE_ZERO": "IFZ({0}!=ZERO, {1})",
    "OP_FMIN": "SEL(({0}<{1})|({1}!={1}), {0}, {1})", "OP_FMAX": "SEL(({0}>{1})|({1}!={1}), {0}, {1})",
    "OP_SIGN": "SEL({0}<ZERO, SPLAT(-1.), SEL({0}>ZERO, SPLAT(1.), {0}))",
    "OP_FABS": "VABS({0})", "OP_COPYSIGN": "VCOPYSIGN({0}, {1})",
}
_CALL1 = {"OP_EXP": "exp", "OP_LOG": "log", "OP_SQRT": "sqrt", "OP_SIN": "sin", "OP_COS": "cos", "OP_TAN": "tan",
          "OP_ASIN": "asin", "OP_ACOS": "acos", "OP_ATAN": "atan", "OP_SINH": "sinh", "OP_COSH": "cosh",
          "OP_TANH": "tanh", "OP_ASINH": "asinh", "OP_ACOSH": "acosh", "OP_ATANH": "atanh", "OP_ERF": "erf",
          "OP_LOG1P": "log1p", "OP_EXPM1": "expm1", "OP_FLOOR": "floor", "OP_CEIL": "ceil"}
_CALL2 = {"OP_POW": "pow", "OP_CONSTPOW": "pow", "OP_ATAN2": "atan2", "OP_FMOD": "fmod", "OP_HYPOT": "hypot"}
_EXPR.update({k: f"v_{c}({{0}})" for k, c in _CALL1.items()})
_EXPR.update({k: f"v_{c}({{0}},{{1}})" for k, c in _CALL2.items()})
EXPR = {getattr(ca, n): e for n, e in _EXPR.items() if hasattr(ca, n)}

# The value type and its operations.  LANES > 1: GCC/Clang vector extensions (comparisons
# give masks of all-one bits, selected and converted bitwise).  LANES == 1 (one train, its
# component laws in lanes of their own translation unit): plain doubles, so the compiler
# vectorises the glue's loops over nonzeros (a one-element vector type stops it); the same
# IEEE operations, and fabs/copysign are the same bit operations.
PRELUDE = "\n".join([
    "#include <math.h>", "#include <string.h>",
    "#ifndef LANES", '#error "LANES (the lane width) must be defined"', "#endif",
    '#define VISIBLE __attribute__((visibility("default")))',
    "#define LOOP for (int l = 0; l < LANES; ++l)",
    "#if LANES == 1",
    "typedef double vd;",
    "#define LD(p) (*(const double*)(p))",
    "#define ST(p, v) (*(double*)(p) = (v))",
    "#define SPLAT(c) ((double)(c))",
    "#define LANE(v, l) (v)",
    "#define B2D(m) ((m) ? 1.0 : 0.0)",
    "#define SEL(m, a, b) ((m) ? (a) : (b))",
    "#define IFZ(m, x) ((m) ? (x) : 0.0)",
    "#define VABS(x) fabs(x)",
    "#define VCOPYSIGN(x, y) copysign((x), (y))",
    *sorted({f"static inline vd v_{c}(vd x) {{ return {c}(x); }}" for c in _CALL1.values()}),
    *sorted({f"static inline vd v_{c}(vd x, vd y) {{ return {c}(x, y); }}" for c in _CALL2.values()}),
    "#else",
    "typedef double vd __attribute__((vector_size(8*LANES)));                /* K doubles */",
    "typedef double vdu __attribute__((vector_size(8*LANES), aligned(8)));   /* unaligned */",
    "typedef long long vl __attribute__((vector_size(8*LANES)));             /* masks */",
    "#define LD(p) (*(const vdu*)(p))",
    "#define ST(p, v) (*(vdu*)(p) = (v))",
    "static inline vd SPLAT(double c) { vd r; LOOP r[l] = c; return r; }",
    "#define LANE(v, l) ((v)[l])",
    "#define B2D(m) ((vd)((m)&(vl)SPLAT(1.)))                 /* a mask as 0/1 */",
    "#define SEL(m, a, b) ((vd)(((m)&(vl)(a))|(~(m)&(vl)(b))))  /* m ? a : b per lane */",
    "#define IFZ(m, x) ((vd)((m)&(vl)(x)))",
    "#define ABS_BITS (~(vl)SPLAT(-0.))",
    "#define VABS(x) ((vd)((vl)(x)&ABS_BITS))",
    "#define VCOPYSIGN(x, y) ((vd)(((vl)(x)&ABS_BITS)|((vl)(y)&~ABS_BITS)))",
    *sorted({f"static inline vd v_{c}(vd x) {{ vd r; LOOP r[l] = {c}(x[l]); return r; }}" for c in _CALL1.values()}),
    *sorted({f"static inline vd v_{c}(vd x, vd y) {{ vd r; LOOP r[l] = {c}(x[l], y[l]); return r; }}"
             for c in _CALL2.values()}),
    "#endif",
    "#define ZERO SPLAT(0.)",
    "#define VCOPY(dst, src, n) do { for (int e_ = 0; e_ < (n); ++e_) ST((dst) + e_*LANES, LD((src) + e_*LANES)); } while (0)",
    ""])


def _real(v: float) -> str:
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return f"({float(v)!r})"


def _exact_reciprocal(c) -> float | None:
    """1/c if ``c`` is a power of two whose reciprocal is a normal double (then x/c and
    x*(1/c) round the same quotient: equal to the bit), else None."""
    if c is None or not math.isfinite(c) or c == 0:
        return None
    m, e = math.frexp(abs(c))                  # |c| = m 2^e, m in [0.5, 1)
    if m != 0.5 or not -1022 <= 1 - e <= 1023:
        return None
    return math.copysign(math.ldexp(1.0, 1 - e), c)


def _op_name(op) -> str:
    return _OPS.get(op, str(op))


def _ints(name: str, values) -> str:
    body = ",".join(str(int(v)) for v in values) or "0"
    return f"static const int {name}[{max(len(values), 1)}] = {{{body}}};"


class LaneEmitter:
    """Collects the C of the lane versions of Functions (each distinct Function once).

    ``function(f)`` returns the C name of ``static void name(const double* const* arg,
    double* const* res, double* w)``: every ``arg[i]`` (``res[i]``) points to
    ``nnz_in(i) * K`` (``nnz_out(i) * K``) doubles, never NULL; ``w`` to
    ``work(name)`` doubles of scratch.
    """

    def __init__(self, prefix: str, laws: int = 0):
        self.prefix = prefix
        # laws > 1: a map of an SX law evaluates ``laws`` instances at a time in lanes (one
        # train's couplers, vehicles, ...), the law and the map's block loop written into a
        # translation unit of their own (``self.block``, compiled at that width)
        self.laws = laws
        self.block = LaneEmitter(f"{prefix}I", 0) if laws > 1 else None
        self.defs: list[str] = []
        self.names: dict[str, str] = {}
        self.count = 0
        self.work: dict[str, int] = {}      # per lane (times K in C)
        self.static: dict[str, int] = {}    # hoisted values per lane (functions with hoist)

    def function(self, f: ca.Function, broadcast: tuple = (), hoist: dict | None = None, blocked: tuple = ()) -> str:
        """The lane function of ``f``; for a map, ``broadcast``: the inputs every instance
        reads whole (one copy instead of a repmat: no per-instance offset).  ``hoist`` (an
        MX Function): see :meth:`_mx`; the function then takes ``const double* st`` last,
        filled by ``<name>_prep(arg, st, w)`` (``self.static[name]`` doubles per lane)."""
        key = f.serialize() + repr(broadcast) + repr(hoist) + repr(blocked)
        if key in self.names:
            return self.names[key]
        self.count += 1                      # unique also for a Function named while its callees are
        name = f"{self.prefix}L{self.count}_{''.join(c if c.isalnum() else '_' for c in f.name())[:40]}"
        kind = f.class_name()
        if kind == "SXFunction":
            text, work = self._sx(f, name)
        elif kind == "MXFunction":
            text, work = self._mx(f, name, hoist)
        elif kind == "Map":
            text, work = self._map(f, name, broadcast, blocked)
        else:
            raise LanesUnsupported(f"{f.name()}: a {kind} Function has no lane version")
        self.names[key] = name
        self.work[name] = work
        self.defs.append(text)
        return name

    # -- an SX Function: one local of K doubles per work register -------------------------
    def _sx(self, f: ca.Function, name: str):
        nw = max(f.sz_w(), 1)
        # inlined into its callers (a map's loop over instances): the argument pointers
        # become the loop's running offsets instead of arrays filled per instance
        out = [f"static inline __attribute__((always_inline)) void {name}(const double* const* arg, "
               "double* const* res, double* w)", "{",
               "  (void)w;", f"  vd {', '.join(f'a{j}' for j in range(nw))};"]
        const: dict[int, float] = {}          # registers holding a constant now
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            i, o = f.instruction_input(k), f.instruction_output(k)
            recip = _exact_reciprocal(const.get(i[1])) if op == ca.OP_DIV else None
            if op != ca.OP_OUTPUT:
                const.pop(o[0], None)          # (read above before it is overwritten)
            if op == ca.OP_INPUT:
                out.append(f"  a{o[0]} = LD(arg[{i[0]}] + {i[1]}*LANES);")
            elif op == ca.OP_OUTPUT:
                out.append(f"  ST(res[{o[0]}] + {o[1]}*LANES, a{i[0]});")
            elif op == ca.OP_CONST:
                const[o[0]] = f.instruction_constant(k)
                out.append(f"  a{o[0]} = SPLAT({_real(const[o[0]])});")
            elif recip is not None:
                # x / 2^k is x * 2^-k to the bit (one rounding of the same quotient); a
                # division costs several multiplications' time
                out.append(f"  a{o[0]} = (a{i[0]}*SPLAT({_real(recip)}));")
            elif op in EXPR:
                out.append(f"  a{o[0]} = {EXPR[op].format(*(f'a{j}' for j in i))};")
            else:
                raise LanesUnsupported(f"{f.name()}: SX operation {_op_name(op)} has no lane version")
        out.append("}")
        return "\n".join(out), 0

    # -- a map: the inner Function called once per instance -------------------------------
    def _map(self, f: ca.Function, name: str, broadcast: tuple = (), blocked: tuple = ()):
        info = f.info()
        inner, n = info["f"], int(info["n"])
        ni, no = inner.n_in(), inner.n_out()
        for j in range(ni):
            if f.nnz_in(j) != n * inner.nnz_in(j):
                raise LanesUnsupported(f"{f.name()}: input {j} is not {n} stacked instances")
        for j in range(no):
            if f.nnz_out(j) != n * inner.nnz_out(j):
                raise LanesUnsupported(f"{f.name()}: output {j} is not {n} stacked instances")
        if self.blocks(f):
            return self._block_map(f, name, inner, n, broadcast, blocked)
        g = self.function(inner)
        out = [f"static void {name}(const double* const* arg, double* const* res, double* w)", "{",
               f"  const double* a[{max(ni, 1)}]; double* r[{max(no, 1)}];",
               f"  for (int k = 0; k < {n}; ++k) {{"]
        out += [f"    a[{j}] = arg[{j}];" if j in broadcast else f"    a[{j}] = arg[{j}] + (long)k*{inner.nnz_in(j)}*LANES;"
                for j in range(ni)]
        out += [f"    r[{j}] = res[{j}] + (long)k*{inner.nnz_out(j)}*LANES;" for j in range(no)]
        out += [f"    {g}(a, r, w);", "  }", "}"]
        return "\n".join(out), self.work[g]

    def blocks(self, f: ca.Function) -> bool:
        """Is ``f`` a map this emitter evaluates a block of instances at a time?"""
        return (self.block is not None and f.class_name() == "Map" and int(f.info()["n"]) > 1
                and f.info()["f"].class_name() == "SXFunction")

    def _block_map(self, f: ca.Function, name: str, inner: ca.Function, n: int, broadcast: tuple,
                   blocked: tuple = ()):
        """A map over ``n`` instances of the SX law ``inner``, ``self.laws`` instances at a
        time: the caller's values are one wide (instance k's nonzero e of input j at
        ``arg[j][k*nnz + e]``); each block of instances is copied into lanes (the last block
        filled up with its last instance, whose extra results are not copied back), the law
        evaluated once over the lanes, and its results copied back.  Each instance performs
        the law's operations in CasADi's order, so its results are the scalar law's to the
        bit.  The block loop and the law are in the block translation unit (``self.block``,
        compiled with ``LANES`` = ``self.laws``); here only the declaration.  ``blocked``:
        the inputs the caller passes already in lanes (see :meth:`block_layout`: the
        parameters, arranged once per train), read in place."""
        blk = self.block
        g = blk.function(inner)
        K = self.laws
        ni, no = inner.n_in(), inner.n_out()
        nin = [inner.nnz_in(j) for j in range(ni)]
        nout = [inner.nnz_out(j) for j in range(no)]
        offs, at = [], 0
        for j, m in enumerate(nin + nout):     # lane buffers in w, K doubles per nonzero
            offs.append(at)
            at += 0 if j in blocked else m
        sig = f"void {name}(const double* const* arg, double* const* res, double* w)"
        body = [f"{sig}", "{",
                f"  const double* a[{max(ni, 1)}] = {{{', '.join('0' if j in blocked else f'w + {offs[j]}*LANES' for j in range(ni)) or '0'}}};",
                f"  double* r[{max(no, 1)}] = {{{', '.join(f'w + {offs[ni + j]}*LANES' for j in range(no)) or '0'}}};",
                f"  double* wi = w + {at}*LANES;"]
        for j in broadcast:                      # read whole by every instance: one copy per lane
            body.append(f"  for (int e = 0; e < {nin[j]}; ++e) ST(w + ({offs[j]} + e)*LANES, SPLAT(arg[{j}][e]));")
        body += [f"  for (int k0 = 0; k0 < {n}; k0 += LANES) {{",
                 f"    const int m = {n} - k0 < LANES ? {n} - k0 : LANES;"]
        for j in range(ni):
            if j in blocked:
                body.append(f"    a[{j}] = arg[{j}] + (long)k0*{nin[j]};")
            if j in broadcast or j in blocked or not nin[j]:
                continue
            # each nonzero's lanes built in registers and stored as one vector (the law loads
            # it whole: scalar stores under a vector load would stall store forwarding)
            ptrs = [f"s{l}" for l in range(K)]
            body.append("    { " + " ".join(f"const double* s{l} = arg[{j}] + (long)(k0 + ({l} < m ? {l} : m - 1))*{nin[j]};"
                                             for l in range(K))
                        + f" for (int e = 0; e < {nin[j]}; ++e) ST(w + ({offs[j]} + e)*LANES, "
                        f"((vd){{{', '.join(p + '[e]' for p in ptrs)}}})); }}")
        body.append(f"    {g}(a, r, wi);")
        for j in range(no):
            if not nout[j]:
                continue
            # each nonzero read back as one vector, its lanes stored per instance
            body.append("    if (m == LANES) { " + " ".join(f"double* d{l} = res[{j}] + (long)(k0 + {l})*{nout[j]};" for l in range(K))
                        + f" for (int e = 0; e < {nout[j]}; ++e) {{ const vd v = LD(w + ({offs[ni + j]} + e)*LANES); "
                        + " ".join(f"d{l}[e] = v[{l}];" for l in range(K)) + " } } else "
                        f"for (int l = 0; l < m; ++l) {{ double* d = res[{j}] + (long)(k0 + l)*{nout[j]}; "
                        f"const double* s = w + {offs[ni + j]}*LANES + l; for (int e = 0; e < {nout[j]}; ++e) d[e] = s[e*LANES]; }}")
        body += ["  }", "}"]
        blk.defs.append("\n".join(body))
        # the caller's work units are its own lanes' (one double each): K per lane buffer
        return sig + ";", K * (at + blk.work[g])

    def block_layout(self, f: ca.Function, j: int, src: str, dst: str) -> tuple[str, int]:
        """C copying input ``j`` of the block map ``f`` from the caller's layout (``src``:
        instance k's nonzero e at ``src[k*nnz + e]``) into lanes at ``dst`` (block b's
        nonzero e of lane l at ``dst[(b*nnz + e)*K + l]``, the last block filled up with the
        last instance), and the doubles ``dst`` needs."""
        n, m, K = int(f.info()["n"]), f.info()["f"].nnz_in(j), self.laws
        nb = -(-n // K)
        line = (f"  {{ const double* s = {src}; double* d = {dst}; for (int k = 0; k < {nb * K}; ++k) {{ "
                f"const double* sk = s + (long)(k < {n} ? k : {n - 1})*{m}; "
                f"for (int e = 0; e < {m}; ++e) d[((long)(k/{K})*{m} + e)*{K} + k%{K}] = sk[e]; }} }}")
        return line, nb * K * m

    # -- an MX Function: its glue, with every work value K wide ----------------------------
    def _mx(self, f: ca.Function, name: str, hoist: dict | None = None):
        n = f.n_instructions()
        size: dict[int, int] = {}
        seg: dict[int, list] = {}           # output -> [(segment, work)] in order

        def grow(j, nnz):
            if j >= 0:
                size[j] = max(size.get(j, 0), nnz)
        nodes = []
        for k in range(n):
            op = f.instruction_id(k)
            x = f.instruction_MX(k)
            i, o = list(f.instruction_input(k)), list(f.instruction_output(k))
            if op == ca.OP_CALL:
                g = x.which_function()
                for j, w in enumerate(o):
                    grow(w, g.nnz_out(j))
            elif op == ca.OP_OUTPUT:
                seg.setdefault(o[0], []).append(int(x.info()["offset"]))
            else:
                for w in o:
                    grow(w, x.nnz())
            nodes.append((op, x, i, o))
        # work layout (per lane): each work value, a zero block and a sink for unused outputs
        off, pos = {}, 0
        for j in sorted(size):
            off[j], pos = pos, pos + size[j]
        big = max([size[j] for j in size] + [f.nnz_in(j) for j in range(f.n_in())] + [1])
        callees = []
        zero, sink = pos, pos + big
        pos = sink + big
        tables, body = [], []
        tabn = [0]

        def table(values):
            t = f"{name}_t{tabn[0]}"
            tabn[0] += 1
            tables.append(_ints(t, values))
            return t

        def W(j):            # where an instruction writes work value j
            return f"(w + {off[j]}*LANES)"
        # Where work value j is read: its own storage, or, instead of a copy, a run inside the
        # inputs (nothing writes them during the call) or inside another value's storage as
        # long as nothing writes that storage before j's last read (CasADi reuses work values:
        # found by looking ahead along the straight-line glue).  loc[j] = (C pointer, the work
        # value whose storage it points into, or None for the inputs).
        loc: dict[int, tuple] = {}
        # (an input's "input" is the Function input's number, an output's "output" the
        # Function output's: neither is a work value)
        reads_of = [set() if op == ca.OP_INPUT else {j for j in i if j >= 0} for op, _, i, _ in nodes]
        writes_of = [set() if op == ca.OP_OUTPUT else {j for j in o if j >= 0} for op, _, _, o in nodes]

        def R(j):
            return loc.get(j, (W(j), j))

        def aliasable(j, k, base):
            """May value j, defined at instruction k, live in base's storage (None: the inputs)?
            Yes if nothing writes that storage from k + 1 to j's last read."""
            if base is None:
                return True
            last = k
            for q in range(k + 1, n):
                if j in reads_of[q]:
                    last = q
                if j in writes_of[q]:
                    break
            return not any(base in writes_of[q] for q in range(k + 1, last + 1))
        repeated: dict[int, int] = {}           # repmat values not materialised: their one copy's nnz

        def broadcastable(j, k, x, base):
            """Is the repmat j (at k) read only whole by maps of as many instances, each
            instance reading one copy, while its source's storage stays as it is?"""
            n_rep, inner = x.size2() // max(x.dep(0).size2(), 1), x.dep(0).nnz()
            if x.nnz() != n_rep * inner:
                return False
            for q in range(k + 1, n):
                if j in reads_of[q]:
                    op_q, x_q, i_q, _ = nodes[q]
                    if op_q != ca.OP_CALL or x_q.which_function().class_name() != "Map":
                        return False
                    g = x_q.which_function()
                    if int(g.info()["n"]) != n_rep or any(
                            g.info()["f"].nnz_in(jj) != inner for jj, w_ in enumerate(i_q) if w_ == j):
                        return False
                if j in writes_of[q]:
                    break
            return aliasable(j, k, base)
        zero_used = [False]
        # Hoisting (``hoist``: {input name: (first, end) of its nonzeros that change from step
        # to step}): an instruction whose values follow from constants and the other
        # nonzeros of those inputs only (e.g. parameter selections) runs once per train, in
        # the prep function, into its own storage (``st``), which the step reads as it reads
        # its inputs.
        stat: dict[int, bool] = {}
        p_input: dict[int, tuple] = {}          # slot -> (dynamic run) of a hoisted input
        cur, allocated, prep, spos = [False], {}, [], [0]

        def static_input(x):
            """Is the input read by ``x`` (an OP_INPUT) unchanged from step to step (a
            hoisted input with an empty dynamic run)?"""
            run = (hoist or {}).get(f.name_in(x.info()["ind"]))
            return run is not None and run[0] >= run[1]

        def fixed(j):
            """Is work value ``j`` fixed for the train (computed by the prep function, not
            a hoisted input's changing run)?"""
            return j >= 0 and stat.get(j, False) and j not in p_input

        def static_here(k, op, x, i):
            if hoist is not None and op == ca.OP_INPUT:
                return static_input(x)
            if hoist is None or op in (ca.OP_INPUT, ca.OP_OUTPUT):
                return False
            if op == ca.OP_CONST:
                return True
            if op in (ca.OP_GETNONZEROS, ca.OP_VERTCAT, ca.OP_HORZCAT, ca.OP_TRANSPOSE, ca.OP_HORZREPMAT):
                src = _sources(x)
                for q, j in enumerate(i):
                    if j in p_input:
                        lo, hi = p_input[j]
                        if any(sv is not None and sv[0] == q and -lo <= sv[1] < -hi for sv in src):
                            return False
                    elif j >= 0 and not stat.get(j, False):
                        return False
                return True
            return all(j < 0 or (stat.get(j, False) and j not in p_input) for j in i)

        def D(j):
            if not cur[0]:
                return W(j)
            if j not in allocated:
                allocated[j] = f"(st + {spos[0]}*LANES)"
                spos[0] += size[j]
            return allocated[j]

        def emit(line):
            (prep if cur[0] else body).append(line)

        def emit_all(lines):
            for line in lines:
                emit(line)

        # an elementwise value read only by the next instruction, itself elementwise over as
        # many nonzeros, is not stored: its expression goes into that loop (the same
        # operations per lane, in the same order)
        fused: dict[int, tuple] = {}

        def fusable(j, k, nn, operands):
            """May value j (at k, computed from ``operands``: (pointer, storage) each) be
            computed inside the next instruction's loop?"""
            if k + 1 >= n:
                return False
            op_n, x_n, i_n, o_n = nodes[k + 1]
            if op_n not in EXPR or x_n.nnz() != nn or j not in i_n:
                return False
            out_n = o_n[0]           # it writes its storage while reading j's operands: same place only
            if any(base == out_n and ptr != W(out_n) for ptr, base in operands):
                return False
            if j in writes_of[k + 1]:          # the next instruction is its last reader
                return True
            for q in range(k + 2, n):
                if j in reads_of[q]:
                    return False
                if j in writes_of[q]:
                    break
            return True
        # A call's output that is copied whole into an output of f, and read by nothing
        # else, is written by the call into f's output directly (the caller's storage of
        # that output is nobody's input); the copy is not emitted.
        direct: dict[tuple, str] = {}       # (call instruction, work value) -> res pointer
        direct_out: set[int] = set()        # output instructions with nothing to copy
        for q, (op_q, _, i_q, o_q) in enumerate(nodes):
            j = i_q[0] if op_q == ca.OP_OUTPUT else -1
            if hoist is not None or j < 0 or seg[o_q[0]] != [0]:
                continue
            k_def = next((r for r in range(q - 1, -1, -1) if j in writes_of[r]), None)
            if k_def is None or nodes[k_def][0] != ca.OP_CALL or any(
                    j in reads_of[r] for r in range(k_def + 1, q)):
                continue
            later = next((r for r in range(q + 1, n) if j in reads_of[r] or j in writes_of[r]), None)
            if later is not None and j in reads_of[later]:
                continue
            callee = nodes[k_def][1].which_function()
            if callee.nnz_out(nodes[k_def][3].index(j)) != f.nnz_out(o_q[0]):
                continue
            direct[(k_def, j)] = f"res[{o_q[0]}]"
            direct_out.add(q)
        for k, (op, x, i, o) in enumerate(nodes):
            outs_before = [w_ for w_ in o if w_ >= 0] if op != ca.OP_OUTPUT else []
            where = {j: R(j) for j in i if j >= 0}
            reads = {j: v[0] for j, v in where.items()}
            fz = {j: fused.pop(j) for j in i if j in fused}
            for w_ in outs_before:
                loc.pop(w_, None)
                repeated.pop(w_, None)
                fused.pop(w_, None)
            cur[0] = static_here(k, op, x, i)
            allocated.clear()
            if op == ca.OP_INPUT:
                info = x.info()
                loc[o[0]] = (f"(arg[{info['ind']}] + {int(info['offset'])}*LANES)", None)
                if hoist is not None and f.name_in(info["ind"]) in hoist and not static_input(x):
                    lo, hi = hoist[f.name_in(info["ind"])]
                    p_input[o[0]] = (int(info["offset"]) - lo, int(info["offset"]) - hi)   # its dynamic run
            elif op == ca.OP_OUTPUT and k in direct_out:
                pass                      # the call wrote it there
            elif op == ca.OP_OUTPUT:      # now: the work value may be reused after it
                at = int(x.info()["offset"])
                ends = sorted(v for v in seg[o[0]] if v > at) + [f.nnz_out(o[0])]
                emit(f"  VCOPY(res[{o[0]}] + {at}*LANES, {reads[i[0]]}, {ends[0] - at});")
            elif op == ca.OP_CONST:
                v = np.array(ca.evalf(x).nonzeros() if x.nnz() else [], float)
                if v.size != x.nnz():
                    raise LanesUnsupported(f"{f.name()}: a constant without its nonzeros")
                v = np.where(v == 0.0, 0.0, v)     # -0 as +0: CasADi's generated C writes it "0."
                if v.size and np.all(v == v[0]) and not np.signbit(v[0]):
                    emit(f"  {{ double* o = {D(o[0])}; for (int e = 0; e < {v.size}*LANES; ++e) "
                                f"o[e] = {_real(v[0])}; }}")
                else:
                    t = f"{name}_c{k}"
                    tables.append(f"static const double {t}[{max(v.size, 1)}] = "
                                  f"{{{','.join(_real(c) for c in v) or '0'}}};")
                    emit(f"  for (int e = 0; e < {v.size}; ++e) ST({D(o[0])} + e*LANES, SPLAT({t}[e]));")
            elif op == ca.OP_RESHAPE:
                if o[0] == i[0] and where[i[0]][1] == i[0]:
                    pass                                              # in place: nothing moves
                elif aliasable(o[0], k, where[i[0]][1]):
                    loc[o[0]] = where[i[0]]
                else:
                    emit(f"  VCOPY({D(o[0])}, {reads[i[0]]}, {x.nnz()});")
            elif op == ca.OP_HORZREPMAT and broadcastable(o[0], k, x, where[i[0]][1]):
                loc[o[0]] = where[i[0]]          # maps read the one copy (see the call below)
                repeated[o[0]] = x.dep(0).nnz()
            elif op in (ca.OP_GETNONZEROS, ca.OP_VERTCAT, ca.OP_HORZCAT, ca.OP_TRANSPOSE, ca.OP_HORZREPMAT):
                src = _sources(x)          # per output nonzero: (dep, nonzero) or None
                if o[0] in i:
                    raise LanesUnsupported(f"{f.name()}: {_op_name(op)} in place")
                d0 = src[0][0] if src and src[0] is not None else None
                if (d0 is not None and i[d0] >= 0 and all(sv == (d0, src[0][1] + e) for e, sv in enumerate(src))
                        and aliasable(o[0], k, where[i[d0]][1])):             # a run of one value
                    loc[o[0]] = (f"({reads[i[d0]]} + {src[0][1]}*LANES)", where[i[d0]][1])
                else:
                    emit_all(self._gather(D(o[0]), [reads[j] if j >= 0 else None for j in i], src, table))
            elif op == ca.OP_MTIMES and not cur[0] and _per_lane_sparse(x) and fixed(i[1]) \
                    and reads[i[1]].lstrip("(").startswith(("arg[", "st ")):
                # z + A y with A fixed for a train (e.g. the 0/1 locomotive selection): each
                # lane sums only its train's nonzeros of A, found once per train by the prep
                # function.  The dense sum's products 0 y change nothing while z = +0 and y is
                # finite (a running sum from +0 is never -0); a lane whose y is not finite
                # (the sum of its y is not) takes the dense sum, NaN for NaN.
                nr, nk, nc = x.dep(1).size1(), x.dep(1).size2(), x.dep(2).size2()
                at = f"(st + {spos[0]}*LANES)"
                spos[0] += nr * (nk + 1)
                A, z, y, dst = reads[i[1]], reads[i[0]], reads[i[2]], D(o[0])
                prep.append(f"  for (int j = 0; j < {nr}; ++j) for (int l = 0; l < LANES; ++l) {{ int c = 0; "
                            f"for (int k = 0; k < {nk}; ++k) if ({A}[(j + k*{nr})*LANES + l] != 0.0) "
                            f"{at}[(j*{nk + 1} + 1 + c++)*LANES + l] = k; {at}[j*{nk + 1}*LANES + l] = c; }}")
                emit(f"  for (int i = 0; i < {nc}; ++i) {{ vd s = ZERO; "
                     f"for (int k = 0; k < {nk}; ++k) s = s + LD({y} + (k + i*{nk})*LANES); "
                     f"for (int j = 0; j < {nr}; ++j) for (int l = 0; l < LANES; ++l) {{ "
                     f"double acc = {z}[(j + i*{nr})*LANES + l]; "
                     f"if (LANE(s, l) - LANE(s, l) == 0.0) {{ const double* ix = {at} + j*{nk + 1}*LANES + l; "
                     f"for (int c = 0; c < (int)ix[0]; ++c) {{ int k = (int)ix[(1 + c)*LANES]; "
                     f"acc = acc + {A}[(j + k*{nr})*LANES + l]*{y}[(k + i*{nk})*LANES + l]; }} }} "
                     f"else for (int k = 0; k < {nk}; ++k) acc = acc + {A}[(j + k*{nr})*LANES + l]*{y}[(k + i*{nk})*LANES + l]; "
                     f"{dst}[(j + i*{nr})*LANES + l] = acc; }} }}")
            elif op == ca.OP_MTIMES:
                emit_all(self._mtimes(x, [reads[j] for j in i], D(o[0]), table))
            elif op == ca.OP_DOT:
                nn = x.dep(0).nnz()
                if x.dep(1).sparsity() != x.dep(0).sparsity():
                    raise LanesUnsupported(f"{f.name()}: dot of two sparsity patterns")
                emit(f"  {{ const double* a = {reads[i[0]]}; const double* b = {reads[i[1]]}; vd r = ZERO; "
                            f"for (int e = 0; e < {nn}; ++e) r = r + LD(a + e*LANES)*LD(b + e*LANES); "
                            f"ST({D(o[0])}, r); }}")
            elif op == ca.OP_CALL:
                g = x.which_function()
                if set(o) & set(i) - {-1}:
                    raise LanesUnsupported(f"{f.name()}: a call in place")
                bcast = tuple(j for j, w_ in enumerate(i) if w_ in repeated and w_ >= 0)
                # a block map's inputs fixed for the train (parameters): put into lanes once
                # per train, by the prep function, not at every call
                blocked = tuple(j for j, w_ in enumerate(i) if j not in bcast and fixed(w_)) \
                    if hoist is not None and self.blocks(g) else ()
                # an MX Function called with inputs fixed for the train (a map of shared
                # inputs wraps its map so): those inputs hoisted in it too, its prep called
                # from this one's with its own static storage
                nested = None
                if hoist is not None and self.block is not None and g.class_name() == "MXFunction":
                    fixed_in = [fixed(w_) for w_ in i]
                    if any(fixed_in):
                        nested = {g.name_in(j): (0, 0) if fixed_in[j] else (0, g.nnz_in(j)) for j in range(g.n_in())}
                c = self.function(g, bcast, hoist=nested, blocked=blocked)
                callees.append(c)
                ins = []
                for j, w in enumerate(i):
                    if j in blocked:
                        at = f"(st + {spos[0]}*LANES)"
                        line, nbl = self.block_layout(g, j, reads[w], at)
                        prep.append(line)
                        spos[0] += nbl
                        ins.append(at)
                    elif w >= 0:
                        ins.append(reads[w])
                    else:
                        zero_used[0] = True
                        ins.append(f"(w + {zero}*LANES)")
                outs = [direct.get((k, w)) or D(w) if w >= 0 else f"(w + {sink}*LANES)" for w in o]
                for j in range(g.n_out()):
                    if o[j] < 0 and g.nnz_out(j) > big:
                        raise LanesUnsupported(f"{f.name()}: an unused output larger than the sink")
                for j in range(g.n_in()):
                    if i[j] < 0 and g.nnz_in(j) > big:
                        raise LanesUnsupported(f"{f.name()}: a missing input larger than the zero block")
                call_st = ""
                if c in self.static:               # a nested hoisted MX Function
                    at = f"(st + {spos[0]}*LANES)"
                    spos[0] += self.static[c]
                    prep.append(f"  {{ const double* a[{max(len(ins), 1)}] = {{{', '.join(ins) or '0'}}}; "
                                f"{c}_prep(a, {at}, w + {pos}*LANES); }}")
                    call_st = f", {at}"
                emit(f"  {{ const double* a[{max(len(ins), 1)}] = {{{', '.join(ins) or '0'}}}; "
                            f"double* r[{max(len(outs), 1)}] = {{{', '.join(outs) or '0'}}}; "
                            f"{c}(a, r, w + {pos}*LANES{call_st}); }}")
            elif op in EXPR:
                nn = x.nnz()
                ops_, scal = [], []
                for q, j in enumerate(i):
                    d = x.dep(q)
                    if j in fz and fz[j][2] == nn:           # the previous op's value, not stored
                        ops_.append(fz[j][0])
                        scal += fz[j][1]
                    elif d.nnz() == nn and (d.sparsity() == x.sparsity() or nn == 1):
                        ops_.append(f"LD({reads[j]} + e*LANES)")
                    elif d.nnz() == 1 and d.is_scalar():      # broadcast (read before any write)
                        scal.append(f"const vd q{k}_{q} = LD({reads[j]});")
                        ops_.append(f"q{k}_{q}")
                    else:
                        raise LanesUnsupported(f"{f.name()}: {_op_name(op)} of mismatched sparsity patterns")
                value = EXPR[op].format(*ops_)
                if not cur[0] and fusable(o[0], k, nn, [where[j] for j in i] + [v for j in i if j in fz for v in fz[j][3]]):
                    fused[o[0]] = (value, scal, nn, [where[j] for j in i if j not in fz]
                                   + [v for j in i if j in fz for v in fz[j][3]])   # computed in the next loop
                else:
                    emit(f"  {{ {' '.join(scal)} for (int e = 0; e < {nn}; ++e) "
                         f"ST({D(o[0])} + e*LANES, {value}); }}")
            else:
                raise LanesUnsupported(f"{f.name()}: MX operation {_op_name(op)} has no lane version")
            for w_ in outs_before:
                stat[w_] = cur[0]
                if w_ in allocated:
                    loc[w_] = (allocated[w_], None)
                if op != ca.OP_INPUT:
                    p_input.pop(w_, None)

        for ind in range(f.n_out()):        # every output written whole
            if ind not in seg and f.nnz_out(ind):
                body.append(f"  memset(res[{ind}], 0, sizeof(double)*{f.nnz_out(ind)}*LANES);")
        pre = [f"  memset(w + {zero}*LANES, 0, sizeof(double)*{big}*LANES);"] if zero_used[0] else []
        sig = "const double* const* arg, double* const* res, double* w"
        if hoist is not None:
            sig += ", const double* st"
            self.static[name] = spos[0]
            tables += [f"static void {name}_prep(const double* const* arg, double* st, double* w)", "{",
                       "  (void)arg; (void)st; (void)w;"] + pre + prep + ["}"]
        text = "\n".join(tables + [f"static void {name}({sig})",
                                   "{"] + pre + body + ["}"])
        return text, pos + max([self.work[c] for c in callees] + [0])

    @staticmethod
    def _gather(dst, deps, src, table):
        """dst[e] = dep[d][s] for src[e] = (d, s); zero for None."""
        lines = []
        by_dep: dict[int, tuple[list, list]] = {}
        zeros = []
        for e, s in enumerate(src):
            if s is None:
                zeros.append(e)
            else:
                by_dep.setdefault(s[0], ([], []))
                by_dep[s[0]][0].append(e)
                by_dep[s[0]][1].append(s[1])
        for d, (es, ss) in by_dep.items():
            if deps[d] is None:
                zeros += es
                continue
            if es == list(range(es[0], es[0] + len(es))) and ss == list(range(ss[0], ss[0] + len(ss))):
                lines.append(f"  VCOPY({dst} + {es[0]}*LANES, {deps[d]} + {ss[0]}*LANES, {len(es)});")
            else:
                te, ts = table(es), table(ss)
                lines.append(f"  for (int e = 0; e < {len(es)}; ++e) ST({dst} + {te}[e]*LANES, "
                             f"LD({deps[d]} + {ts}[e]*LANES));")
        if zeros:
            tz = table(zeros)
            lines.append(f"  for (int e = 0; e < {len(zeros)}; ++e) ST({dst} + {tz}[e]*LANES, ZERO);")
        return lines

    @staticmethod
    def _mtimes(x, deps, dst, table):
        """z + x*y, each output a sum in CasADi's order (the rows of y's column)."""
        spz, spx, spy = (x.dep(q).sparsity() for q in range(3))
        if x.sparsity() != spz:
            raise LanesUnsupported("mtimes with an output pattern other than its accumulator's")
        zi = {(r, c): k for k, (r, c) in enumerate(zip(spz.row(), spz.get_col()))}
        cx, rx = spx.colind(), spx.row()
        cy, ry = spy.colind(), spy.row()
        trip = []
        for cc in range(spy.size2()):
            for kk in range(cy[cc], cy[cc + 1]):
                rr = ry[kk]
                for k1 in range(cx[rr], cx[rr + 1]):
                    key = (rx[k1], cc)
                    if key in zi:
                        trip.append((zi[key], k1, kk))
        lines = []
        if spx.is_dense() and spy.is_dense() and spz.is_dense():       # loops instead of tables
            nr, nk, nc = spx.size1(), spx.size2(), spy.size2()
            lines.append(f"  for (int i = 0; i < {nc}; ++i) for (int j = 0; j < {nr}; ++j) {{ "
                         f"vd acc = LD({deps[0]} + (j + i*{nr})*LANES); for (int k = 0; k < {nk}; ++k) "
                         f"acc = acc + LD({deps[1]} + (j + k*{nr})*LANES)*LD({deps[2]} + (k + i*{nk})*LANES); "
                         f"ST({dst} + (j + i*{nr})*LANES, acc); }}")
            return lines
        if dst != deps[0]:
            lines.append(f"  VCOPY({dst}, {deps[0]}, {spz.nnz()});")
        if trip:
            to, tx, ty = table([t[0] for t in trip]), table([t[1] for t in trip]), table([t[2] for t in trip])
            lines.append(f"  for (int e = 0; e < {len(trip)}; ++e) ST({dst} + {to}[e]*LANES, LD({dst} + {to}[e]*LANES) "
                         f"+ LD({deps[1]} + {tx}[e]*LANES)*LD({deps[2]} + {ty}[e]*LANES));")
        return lines


SPARSE_FROM = 16     # inner dimension from which a per-lane sparse product pays


def _per_lane_sparse(x: ca.MX) -> bool:
    """Is ``x`` = z + A y a product worth summing per lane over A's nonzeros: every
    operand dense, z a constant +0, A's inner dimension at least :data:`SPARSE_FROM`?"""
    z, A, y = (x.dep(q) for q in range(3))
    # (a constant -0 is +0 in CasADi's generated C, and so in the lane C: see the constants)
    return (all(d.sparsity().is_dense() for d in (z, A, y)) and A.size2() >= SPARSE_FROM
            and z.is_constant() and z.is_zero())


def _slice(d: dict) -> range:
    return range(int(d["start"]), int(d["stop"]), int(d["step"]))


def _sources(x: ca.MX) -> list:
    """For a structural MX node (a selection of nonzeros, a concatenation, a transpose):
    per output nonzero, (dependency, its nonzero) it is copied from, or None (zero).  A
    selection says its nonzeros (``info()``); the others are found by applying the operation
    to symbols of the dependencies' patterns and evaluating it on nonzeros numbered 1, 2, ..."""
    op = x.op()
    if op == ca.OP_GETNONZEROS:
        info = x.info()
        if "nz" in info:
            nz = [int(v) for v in info["nz"]]
        elif "slice" in info:
            nz = list(_slice(info["slice"]))
        else:
            nz = [o + i for o in _slice(info["outer"]) for i in _slice(info["inner"])]
        return [(0, k) if k >= 0 else None for k in nz]
    deps = [x.dep(q) for q in range(x.n_dep())]
    syms = [ca.MX.sym(f"s{q}", d.sparsity()) for q, d in enumerate(deps)]
    rebuild = {ca.OP_VERTCAT: ca.vertcat, ca.OP_HORZCAT: ca.horzcat, ca.OP_TRANSPOSE: lambda s: s.T,
               ca.OP_HORZREPMAT: lambda s: ca.repmat(s, 1, x.size2() // max(s.size2(), 1))}
    y = rebuild[op](*syms)
    if y.sparsity() != x.sparsity():
        raise LanesUnsupported(f"{_op_name(op)}: could not rebuild the operation")
    base, vals, at = [], [], 1
    for d in deps:
        base.append(at)
        vals.append(ca.DM(d.sparsity(), np.arange(at, at + d.nnz(), dtype=float)))
        at += d.nnz()
    nz = np.array(ca.DM(ca.Function("tags", syms, [y])(*vals)).nonzeros(), float) if y.nnz() else []
    res = []
    for v in nz:
        q = int(np.searchsorted(base, v, side="right") - 1)
        res.append(None if v == 0 else (q, int(v) - base[q]))
    return res


def lane_source(functions: dict[str, ca.Function], prefix: str, hoist: dict | None = None,
                laws: int = 0) -> dict[str, str] | str:
    """C defining, for each ``role: Function``:

    * ``void <prefix><role>_lanes(const double* const* arg, double* const* res, double* w,
      const double* st)``: the Function over ``LANES`` lanes;
    * ``void <prefix><role>_lanes_prep(const double* const* arg, double* st, double* w)``:
      fills ``st`` with what ``hoist[role]`` lets it compute once (see
      :meth:`LaneEmitter._mx`; nothing without it); call it whenever an input changes
      outside the dynamic runs, before the Function;
    * ``long <prefix><role>_lanes_work(void)`` and ``long <prefix><role>_lanes_static(void)``:
      the doubles of ``w`` and ``st`` they need (``LANES`` times the per-lane sizes)."""
    em = LaneEmitter(f"{prefix}_", laws)
    heads = []
    for role, f in functions.items():
        h = (hoist or {}).get(role)
        c = em.function(f, hoist=h) if f.class_name() == "MXFunction" else em.function(f)
        hoisted = c in em.static
        heads += [f"VISIBLE void {prefix}{role}_lanes(const double* const* arg, double* const* res, double* w, "
                  f"const double* st) {{ (void)st; {c}(arg, res, w{', st' if hoisted else ''}); }}",
                  f"VISIBLE void {prefix}{role}_lanes_prep(const double* const* arg, double* st, double* w) "
                  f"{{ (void)arg; (void)st; (void)w; {f'{c}_prep(arg, st, w);' if hoisted else ''} }}",
                  f"VISIBLE long {prefix}{role}_lanes_work(void) {{ return (long){max(em.work[c], 1)}*LANES; }}",
                  f"VISIBLE long {prefix}{role}_lanes_static(void) "
                  f"{{ return (long){max(em.static.get(c, 0), 1)}*LANES; }}"]
    text = "\n".join(["/* generated by symtrain (codegen/lanes.py): do not edit */", PRELUDE] + em.defs + heads) + "\n"
    if em.block is None:
        return text
    block = "\n".join(["/* generated by symtrain (codegen/lanes.py): the component laws of one train, "
                       f"{laws} instances at a time: do not edit */", "#undef LANES", f"#define LANES {laws}",
                       PRELUDE] + em.block.defs) + "\n"
    return {"glue": text, "laws": block}


__all__ = ["LaneEmitter", "LanesUnsupported", "lane_source", "EXPR"]
