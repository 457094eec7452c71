"""The batched (SIMD-lane) kernel: every lane is the scalar kernel, bit for bit.

* the lane C of Functions using every operation the emitter writes equals CasADi's
  evaluation of the same Functions, per lane, exactly;
* many trains of one structure through the batched loop give, train for train, the scalar
  loop's records, extremes, final state, steps and status (bound, standstill, runaway),
  with more trains than lanes (refills), fewer, different radio delays;
* the GNA's batched candidate evaluation returns what the one-by-one evaluation returns;
* the instruction set and width are part of the compiled artefact's identity;
* one train with its component laws in lanes (``Kernel(laws=True)``, the default) gives
  the scalar loop's runs to the bit, manoeuvre for manoeuvre and status for status.
"""
from __future__ import annotations

import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest

from conftest import requires_cc
from factories import build, train_dict
from symtrain.codegen.batch import AVX2, SSE2, BatchKernel, batch_bundle, batch_options, machine_lanes
from symtrain.codegen.entry import Status, bound_of
from symtrain.codegen.lanes import EXPR, LanesUnsupported, lane_source
from symtrain.core.options import CompileOptions
from symtrain.model import pack
from symtrain.simulation.simulator import Simulator, loop_of

pytestmark = requires_cc


def _every_op_functions():
    """An SX law with every elementwise operation of the emitter, mapped and called from an
    MX glue with selections (slice, list, two-level), concatenations, a transpose, a
    repmat, sparse and dense products, a dot, constants and a broadcast."""
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    a, b = x[0], x[1]
    one = {"OP_NEG": -a, "OP_TWICE": 2 * a, "OP_INV": 1 / a, "OP_SQ": a ** 2, "OP_EXP": ca.exp(a / 4),
           "OP_LOG": ca.log(ca.fabs(a) + 1), "OP_SQRT": ca.sqrt(ca.fabs(a)), "OP_SIN": ca.sin(a),
           "OP_COS": ca.cos(a), "OP_TAN": ca.tan(a / 3), "OP_ASIN": ca.asin(ca.tanh(a)),
           "OP_ACOS": ca.acos(ca.tanh(b)), "OP_ATAN": ca.atan(a), "OP_SINH": ca.sinh(a / 3),
           "OP_COSH": ca.cosh(a / 3), "OP_TANH": ca.tanh(a), "OP_ASINH": ca.asinh(a),
           "OP_ACOSH": ca.acosh(ca.fabs(a) + 1), "OP_ATANH": ca.atanh(ca.tanh(a) / 2), "OP_ERF": ca.erf(a),
           "OP_LOG1P": ca.log1p(ca.fabs(a)), "OP_EXPM1": ca.expm1(a / 5), "OP_FLOOR": ca.floor(a),
           "OP_CEIL": ca.ceil(a), "OP_FABS": ca.fabs(a), "OP_SIGN": ca.sign(a), "OP_NOT": ca.logic_not(a > 0)}
    two = {"OP_ADD": a + b, "OP_SUB": a - b, "OP_MUL": a * b, "OP_DIV": a / b, "OP_POW": ca.fabs(a) ** b,
           "OP_CONSTPOW": ca.fabs(a) ** 1.5, "OP_ATAN2": ca.atan2(a, b), "OP_HYPOT": ca.hypot(a, b),
           "OP_LT": a < b, "OP_LE": a <= b, "OP_EQ": a == ca.floor(b), "OP_NE": a != b,
           "OP_AND": ca.logic_and(a > 0, b > 0), "OP_OR": ca.logic_or(a > 0, b > 0),
           "OP_FMOD": ca.fmod(a, b), "OP_FMIN": ca.fmin(a, b), "OP_FMAX": ca.fmax(a, b),
           "OP_COPYSIGN": ca.copysign(a, b), "OP_IF_ELSE_ZERO": ca.if_else(a > b, a * y, 0)}
    # divisions by constants: a power of two is a multiplication by its reciprocal in the
    # lane C (exact), other constants and a subnormal reciprocal stay divisions
    by_const = [a / 2, b / -0.25, a / 3, a / 2.0 ** 1023, b / 2.0 ** -1000]
    outs = [e * y + 0.5 for e in list(one.values()) + list(two.values()) + by_const]
    law = ca.Function("law", [x, y], [ca.vertcat(*outs)], ["x", "y"], ["z"])
    # the operations' own values (signed zeros kept: compared bit for bit)
    raw = ca.Function("raw", [x, y], [ca.vertcat(*list(one.values()), *list(two.values()), *by_const)],
                      ["x", "y"], ["z"])
    n = 5
    X, Y = ca.MX.sym("X", 2 * n), ca.MX.sym("Y", n)
    M = ca.MX.sym("M", ca.Sparsity.banded(n, 1))
    z = law.map(n, "serial")(ca.reshape(X, 2, n), ca.reshape(Y, 1, n))
    # a map with a shared input (CasADi wraps it in an MX Function that repeats it)
    zs = law.map("law_shared", "serial", n, [1], [])(ca.reshape(X, 2, n), Y[2])
    # the law called once, not mapped: with laws in lanes it is written at the glue's
    # width (LANES == 1: plain doubles), every operation through the scalar macros
    zd = ca.vertcat(law(X[5:7], Y[1]), law(-X[5:7], Y[1]),        # (both signs: X[:4] holds the specials)
                    raw(X[:2], Y[1]), raw(X[2:4], Y[1]), raw(-X[:2], Y[1]))
    zr = raw.map(n, "serial")(ca.reshape(X, 2, n), ca.reshape(Y, 1, n))
    sel = ca.vertcat(X[1:7], X[[0, 3, 3, 9]], ca.reshape(X, 5, 2)[1:3, :].T.reshape((-1, 1)))
    prod = ca.mtimes(M, Y[::-1]) + ca.mtimes(ca.DM.rand(3, n), Y) [0] * Y
    glue = ca.vertcat(ca.vec(z[3:40:4, :]), ca.vec(zs[5:40:7, :]), zd, ca.vec(zr), sel * 2.0, prod, ca.dot(X[:n], Y),
                      ca.vec(ca.repmat(Y[:2], 1, 3)), ca.horzcat(Y[:2], X[:2]).T.reshape((-1, 1)), ca.DM([1.5, -0.0, 3]))
    f = ca.Function("glue", [X, Y, M], [glue, z[:, 0]], ["X", "Y", "M"], ["g", "z0"])
    return law, f, one.keys() | two.keys()


def _lane_call(f, K, inputs, tmp_path, name, hoist=None, laws=0):
    """``f`` over ``K`` lanes (``laws`` > 1: K = 1, its maps' laws ``laws`` instances at a
    time, in a translation unit of their own)."""
    src = lane_source({name: f}, "t_", hoist and {name: hoist}, laws)
    assert isinstance(src, dict) == (laws > 1)
    if laws > 1:              # the maps' laws in blocks of instances, in their own unit
        assert "k0 += LANES" in src["laws"] and f"#define LANES {laws}" in src["laws"]
    units = src if isinstance(src, dict) else {"glue": src}
    cs = []
    for part, text in units.items():
        cs.append(tmp_path / f"{name}_{part}.c")
        cs[-1].write_text(text)
    so = tmp_path / f"{name}.so"
    lanes = machine_lanes()
    opts = batch_options(CompileOptions(), lanes)
    subprocess.run(["cc", *opts.flags[:-1], f"-DLANES={K}", "-o", str(so), *map(str, cs), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    getattr(lib, f"t_{name}_lanes_work").restype = ctypes.c_long
    work = np.zeros(getattr(lib, f"t_{name}_lanes_work")() + 1)
    argv = [np.ascontiguousarray(v.T).ravel() for v in inputs]        # lanes innermost
    resv = [np.zeros(f.nnz_out(j) * K) for j in range(f.n_out())]
    A = (ctypes.c_void_p * len(argv))(*[v.ctypes.data for v in argv])
    R = (ctypes.c_void_p * len(resv))(*[v.ctypes.data for v in resv])
    getattr(lib, f"t_{name}_lanes_static").restype = ctypes.c_long
    st = np.zeros(getattr(lib, f"t_{name}_lanes_static")())
    getattr(lib, f"t_{name}_lanes_prep")(A, st.ctypes.data_as(ctypes.c_void_p), work.ctypes.data_as(ctypes.c_void_p))
    work[:] = np.nan                      # the step reads nothing the prep left in its scratch
    getattr(lib, f"t_{name}_lanes")(A, R, work.ctypes.data_as(ctypes.c_void_p), st.ctypes.data_as(ctypes.c_void_p))
    return [r.reshape(-1, K) for r in resv], src


def _casadi_c(f, tmp_path, lanes_in):
    """``f`` through CasADi's generated C (what the scalar kernel compiles, with its flags
    but the symbols' visibility), once per lane of ``lanes_in`` (one array per input, rows
    = lanes): the outputs as ``_lane_call`` gives them."""
    cg = ca.CodeGenerator(f"ref_{f.name()}.c", {"with_header": False})
    cg.add(f)
    cg.generate(str(tmp_path) + "/")
    so = tmp_path / f"ref_{f.name()}.so"
    flags = [x for x in CompileOptions().flags if not x.startswith("-fvisibility")]
    subprocess.run(["cc", *flags, "-o", str(so), str(tmp_path / f"ref_{f.name()}.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    n_w = f.sz_w()
    outs = [np.zeros((f.nnz_out(j), lanes_in[0].shape[0])) for j in range(f.n_out())]
    for lane in range(lanes_in[0].shape[0]):
        argv = [np.ascontiguousarray(v[lane], dtype=float) for v in lanes_in]
        resv = [np.zeros(f.nnz_out(j)) for j in range(f.n_out())]
        A = (ctypes.c_void_p * max(f.sz_arg(), 1))(*[v.ctypes.data for v in argv])
        R = (ctypes.c_void_p * max(f.sz_res(), 1))(*[v.ctypes.data for v in resv])
        iw = (ctypes.c_longlong * max(f.sz_iw(), 1))()
        w = np.zeros(max(n_w, 1))
        assert getattr(lib, f.name())(A, R, iw, w.ctypes.data_as(ctypes.c_void_p), 0) == 0
        for j in range(f.n_out()):
            outs[j][:, lane] = resv[j]
    return outs


@pytest.mark.parametrize("K, hoist, laws", [(4, None, 0), (2, None, 0), (4, {"X": (0, 2)}, 0), (4, {"M": (0, 0)}, 0),
                                            (1, None, 4), (1, {"X": (0, 2)}, 4), (1, {"Y": (0, 0)}, 4),
                                            (1, {"Y": (0, 0)}, 2)])
def test_lanes_equal_casadi_bit_for_bit(tmp_path, K, hoist, laws):
    """(with ``hoist``: what depends on X but its first two nonzeros, or on all of M or Y,
    is computed once by the prep function; with ``laws``: one train, the maps' five
    instances ``laws`` at a time, the last block filled up, the fixed inputs put into
    lanes by the prep function, also through the shared-input map's MX Function)"""
    law, f, used = _every_op_functions()
    assert {n for n in used if hasattr(ca, n)} <= {n for n in dir(ca) if n.startswith("OP_") and getattr(ca, n) in EXPR}
    rng = np.random.default_rng(7)
    ins = [rng.uniform(-3, 3, (K, f.nnz_in(j))) for j in range(f.n_in())]
    ins[0][0, :4] = [0.0, -0.0, np.nan, np.inf]           # signed zero, NaN and inf through every law
    got, src = _lane_call(f, K, ins, tmp_path, "glue", hoist, laws)
    if laws > 1 and hoist == {"Y": (0, 0)}:
        # Y fixed: the maps' Y put into lanes once by the prep function and read in place,
        # and the shared-input map's MX Function hoisted with a prep of its own
        assert "a[1] = arg[1] + (long)k0*1;" in src["laws"] and "_prep(a, (st + " in src["glue"]
    # against CasADi's generated C (the scalar kernel's code) bit for bit, -0.0 is not 0.0;
    # against CasADi's VM by value (its fmin/fmax of +0 and -0 return the first operand,
    # glibc's, which the generated C calls, the second)
    c_ref = _casadi_c(f, tmp_path, ins)
    for lane in range(K):
        ref = f.call([ca.DM(f.sparsity_in(j), ins[j][lane]) for j in range(f.n_in())])
        for j in range(f.n_out()):
            want, g = np.array(ref[j].nonzeros()), np.ascontiguousarray(got[j][:, lane])
            same = (g == want) | (np.isnan(g) & np.isnan(want))
            assert same.all(), (lane, f.name_out(j), np.nonzero(~same)[0][:5])
            c = np.ascontiguousarray(c_ref[j][:, lane])
            same = (g.view(np.int64) == c.view(np.int64)) | (np.isnan(g) & np.isnan(c))
            assert same.all(), (lane, f.name_out(j), np.nonzero(~same)[0][:5], g[~same][:3], c[~same][:3])


def test_a_product_with_a_fixed_matrix_sums_each_lanes_nonzeros_bit_for_bit(tmp_path):
    """z + A y with A fixed per train (hoisted, like the locomotive selection): the lane C
    sums, per lane, A's nonzeros only (found by the prep function); the products 0 y it
    leaves out change nothing, so each lane equals CasADi's dense sum to the bit (also with
    signed zeros in y, a row of zeros and a different pattern in every lane); a lane whose
    y holds an inf or a NaN takes the dense sum (0 inf is NaN)."""
    from symtrain.codegen.lanes import SPARSE_FROM
    nk, K = SPARSE_FROM + 4, 4
    P, y = ca.MX.sym("P", 2 + 3 * nk), ca.MX.sym("y", nk)      # A: a block of the parameters
    A = ca.reshape(P[2:], 3, nk)
    f = ca.Function("sel", [P, y], [ca.mtimes(A, y), ca.mtimes(A.T, ca.DM([1.0, -2.0, 0.5])), P[0] * y[0]],
                    ["P", "y"], ["Ay", "ATc", "dyn"])
    hoist = {"P": (0, 2)}                      # P[0], P[1] change from step to step
    assert "ix[0]" in lane_source({"sel": f}, "t_", {"sel": hoist})
    rng = np.random.default_rng(3)
    a = np.zeros((K, 3, nk))
    for lane in range(K):                       # a 0/1 selection, a sparse and a dense matrix
        a[lane, 0, rng.integers(nk)] = 1.0
        a[lane, 1, rng.choice(nk, 3, replace=False)] = rng.uniform(-2, 2, 3)
        if lane % 2:
            a[lane, 2] = rng.uniform(-1, 1, nk)
    yv = rng.uniform(-5, 5, (K, nk))
    yv[:, :3] = [0.0, -0.0, -0.0]
    yv[0] = -0.0                               # every product -0: the sum stays +0
    yv[2, 7], yv[3, 11] = np.inf, np.nan       # non-finite speeds: NaN rows, as the dense sum
    ins = [np.hstack([rng.uniform(-1, 1, (K, 2)), a.transpose(0, 2, 1).reshape(K, -1)]), yv]   # A column-major
    got, _ = _lane_call(f, K, ins, tmp_path, "sel", hoist)
    for lane in range(K):
        ref = f.call([ca.DM(f.sparsity_in(j), ins[j][lane]) for j in range(f.n_in())])
        for j in range(f.n_out()):
            want = np.array(ref[j].nonzeros())
            assert np.array_equal(got[j][:, lane], want, equal_nan=True), (lane, j)
            assert np.array_equal(np.signbit(got[j][:, lane]), np.signbit(want)), (lane, j)
    assert np.isnan(got[0][:, 2]).any() and np.isnan(got[0][:, 3]).all()


def test_a_division_by_a_power_of_two_is_its_reciprocal_product():
    """x / 2^k and x * 2^-k round the same quotient (the lane C multiplies): only powers of
    two with a normal reciprocal qualify."""
    from symtrain.codegen.lanes import _exact_reciprocal
    assert [_exact_reciprocal(c) for c in (2.0, -4.0, 0.5, 1.0, 2.0 ** -1022, 2.0 ** 1022)] == \
        [0.5, -0.25, 2.0, 1.0, 2.0 ** 1022, 2.0 ** -1022]
    assert [_exact_reciprocal(c) for c in (3.0, 0.0, -0.0, float("inf"), float("nan"), 2.0 ** 1023, None)] == [None] * 7
    src = lane_source({"f": ca.Function("f", [x := ca.SX.sym("x")], [x / 2, x / 3])}, "t_")
    assert "*SPLAT((0.5))" in src and "/" in src.split("*SPLAT((0.5))")[1]


def test_an_operation_without_a_lane_version_is_refused():
    x = ca.MX.sym("x", 3)
    f = ca.Function("f", [x], [ca.solve(ca.MX.eye(3) + ca.diag(x), x)])
    with pytest.raises(LanesUnsupported):
        lane_source({"f": f}, "t_")


def _wagons_train(n=6, remote=True, duration="8 s"):
    consist = [{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "60 %", "count": n}]
    if remote:
        consist.append({"type": "E402B", "role": "remote", "radio_delay": "0.5 s"})
    d = train_dict(consist, manoeuvre={"kind": "start", "acceleration": "0.1 m/s2"},
                   simulation={"step": "5 ms", "duration": duration, "output_step": "0.1 s"})
    return build(d)


def _assert_same(o, r):
    assert o.status is r.status
    assert (o.steps, o.bad_index, o.bad_step) == (r.steps, r.bad_index, r.bad_step)
    for a, b in ((o.T, r.T), (o.Y, r.Y), (o.ext, r.ext), (o.S_final, r.S_final)):
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


@pytest.mark.parametrize("n_trains", [1, 3, 11])
def test_batched_runs_equal_scalar_runs_status_for_status(n_trains):
    train, cat = _wagons_train()
    sim = Simulator(train, cat, laws=False)     # CasADi's scalar step
    bk = BatchKernel(loop_of(sim.model))
    rng = np.random.default_rng(n_trains)
    h, nsteps, stride = 0.005, 1600, 20
    S0s, Ps, delays, bounds = [], [], [], []
    for i in range(n_trains):
        pay = [0.0 if v.is_loco else rng.uniform(0.1, 1.0) * v.type.params["capacity"] for v in train.vehicles]
        tr = train.with_payloads(pay)
        S0, P = pack(sim.model, tr, cat)
        S0s.append(S0), Ps.append(P)
        delays.append([0, 50, 100][i % 3])
        j = np.inf if i % 2 == 0 else rng.uniform(5e3, 3e4)          # every other one stops at a bound
        bounds.append(bound_of(w_tension=1.0, w_compression=0.5, t_floor=0.0, c_floor=0.0, j=j))
    outs = bk.run(np.array(S0s), np.array(Ps), 0.0, h, nsteps, stride, np.array(delays), bound=np.array(bounds))
    assert len(outs) == n_trains
    statuses = set()
    for i, o in enumerate(outs):
        r = sim.kernel.run(S0s[i], Ps[i], 0.0, h, nsteps, stride, delays[i], bound=bounds[i])
        _assert_same(o, r)
        statuses.add(o.status)
    if n_trains > 2:
        assert statuses == {Status.OK, Status.BOUND}


def test_batched_runaway_and_standstill_statuses_equal_scalar():
    train, cat = _wagons_train(remote=False)
    sim = Simulator(train, cat, laws=False)     # CasADi's scalar step
    bk = BatchKernel(loop_of(sim.model))
    S0, P = pack(sim.model, train, cat)
    # standstill: nothing pulls and the train starts at rest; runaway: a low force limit
    for kw in (dict(v_stop=0.05), dict(F_runaway=2e3)):
        outs = bk.run(np.array([S0] * 5), np.array([P] * 5), 0.0, 0.005, 800, 10, 0, **kw)
        ref = sim.kernel.run(S0, P, 0.0, 0.005, 800, 10, 0, **kw)
        assert ref.status in (Status.STOPPED, Status.RUNAWAY)
        for o in outs:
            _assert_same(o, ref)


def test_run_many_equals_run_and_keeps_the_simulators_train():
    train, cat = _wagons_train()
    sim = Simulator(train, cat, laws=False)     # CasADi's scalar step
    rng = np.random.default_rng(3)
    trains = [train.with_payloads([0.0 if v.is_loco else rng.uniform(0, 1) * v.type.params["capacity"]
                                   for v in train.vehicles]) for _ in range(6)]
    assert sim.run_many(trains[:2], duration=3.0, batch=False)[0].meta.get("lanes") is None
    many = sim.run_many(trains, duration=3.0, batch=True)
    assert sim.train is train
    for tr, res in zip(trains, many):
        one = sim.run(duration=3.0, train=tr)
        assert res.meta["lanes"] == machine_lanes().width
        assert np.array_equal(res["F"], one["F"]) and np.array_equal(res.ext, one.ext)
        assert np.array_equal(res.t, one.t) and res.steps == one.steps


def test_a_lazy_simulator_runs_batches_without_its_scalar_kernel():
    """``eager=False``: trains that all run in the lanes never compile the scalar kernel;
    a single run compiles it then, and every result equals the eager simulator's."""
    train, cat = _wagons_train()
    rng = np.random.default_rng(4)
    trains = [train.with_payloads([0.0 if v.is_loco else rng.uniform(0, 1) * v.type.params["capacity"]
                                   for v in train.vehicles]) for _ in range(5)]
    lazy, eager = Simulator(train, cat, eager=False), Simulator(train, cat, laws=False)
    assert lazy.kernel.library is None and eager.kernel.library is not None
    many = lazy.run_many(trains, duration=3.0, batch=True)
    assert lazy.kernel.library is None and many[0].meta["lanes"] == machine_lanes().width
    for tr, res in zip(trains, many):
        one = eager.run(duration=3.0, train=tr)
        assert np.array_equal(res["F"], one["F"]) and np.array_equal(res.ext, one.ext)
    alone = lazy.run(duration=3.0, train=trains[0])
    assert lazy.kernel.library is not None and np.array_equal(alone["F"], many[0]["F"])


def test_batched_gna_evaluation_equals_one_by_one():
    import yaml

    from symtrain import DEFAULT_TRAIN
    from symtrain.studies.optimise import Composition, _forces, _forces_batch, _shares
    raw = yaml.safe_load(DEFAULT_TRAIN.read_text())
    raw["simulation"] = dict(raw.get("simulation") or {}, duration="6 s")
    comp = Composition(raw, "reference.yaml", objective="J2", manoeuvres=("start", "emergency_brake"),
                       duration="6 s")
    rng = np.random.default_rng(0)
    orders = [list(range(comp.n))] + [list(rng.permutation(comp.n)) for _ in range(6)]
    base = _forces(comp.job(orders[0]))[:2]
    drop = ("J2", base, 1.0)              # the baseline's fitness: worse candidates are dropped
    one = [_forces(comp.job(o, drop, comp._mans if comp.manoeuvres is None else comp.manoeuvres)) for o in orders]
    job = (comp.raw, comp.file, orders, comp.fix_rear, tuple(comp.manoeuvres), comp.duration, drop, True)
    assert _forces_batch(job) == one
    assert any(not w for *_, w in one)                      # some were dropped at their bound
    assert [len(s) for s in _shares(list(range(7)), 3)] == [3, 2, 2]


def test_the_instruction_set_is_part_of_the_identity():
    train, cat = _wagons_train(n=3, remote=False)
    bundle = batch_bundle(loop_of(Simulator(train, cat).model))
    keys = {lanes.name: bundle.key(batch_options(CompileOptions(), lanes)) for lanes in (AVX2, SSE2)}
    assert keys["avx2"] != keys["sse2"]
    assert "-DLANES=4" in batch_options(CompileOptions(), AVX2).flags


def _sims(d):
    train, cat = build(d)
    return Simulator(train, cat, laws=False), Simulator(train, cat)


@pytest.mark.parametrize("case", ["start", "emergency brake, off-line pipe", "heun, dac couplers", "smooth laws",
                                  "standstill", "runaway", "bound, progress"])
def test_one_train_with_its_laws_in_lanes_equals_the_scalar_kernel(case):
    """``Simulator(laws=True)`` (the default) against CasADi's scalar step: the whole
    result, record for record, the extremes, steps and status."""
    consist = [{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "70 %", "count": 6},
               {"type": "Sgmmns", "payload": "5 %", "count": 2}, {"type": "E402B", "role": "remote", "radio_delay": "0.4 s"}]
    sim = {"step": "5 ms", "duration": "6 s", "output_step": "0.05 s"}
    man = {"kind": "start", "acceleration": "0.1 m/s2"}
    kw = {}
    if case == "emergency brake, off-line pipe":
        man = {"kind": "emergency_brake", "initial_speed": "60 km/h"}
    elif case == "heun, dac couplers":
        sim["scheme"] = "heun"
        kw["train_extra"] = {"coupler": "dac"}
    elif case == "smooth laws":
        sim["smoothing"] = True
    d = train_dict(consist, manoeuvre=man, simulation=sim)
    for k, v in kw.get("train_extra", {}).items():
        d["train"][k] = v
    scalar, lanes = _sims(d)
    assert scalar.kernel.lanes is None and lanes.kernel.lanes is not None
    if case in ("standstill", "runaway", "bound, progress"):
        S0, P = pack(scalar.model, scalar.train, scalar.catalogue)
        ticks = {"scalar": [], "lanes": []}
        kw = {"standstill": dict(v_stop=0.05), "runaway": dict(F_runaway=2e3),
              "bound, progress": dict(bound=bound_of(w_tension=1.0, w_compression=0.5, t_floor=0.0, c_floor=0.0,
                                                     j=6.0e4))}[case]
        ref = scalar.kernel.run(S0, P, 0.0, 0.005, 5000, 10, 80, progress=ticks["scalar"].append, **kw)
        got = lanes.kernel.run(S0, P, 0.0, 0.005, 5000, 10, 80, progress=ticks["lanes"].append, **kw)
        assert ref.status is {"standstill": Status.STOPPED, "runaway": Status.RUNAWAY,
                              "bound, progress": Status.BOUND}[case]
        _assert_same(got, ref)                  # (records, extremes, final state, steps, status)
        assert ticks["lanes"] == ticks["scalar"]
        if case == "bound, progress":           # and a whole run's progress calls
            ticks = {"scalar": [], "lanes": []}
            ref = scalar.kernel.run(S0, P, 0.0, 0.005, 5000, 10, 80, progress=ticks["scalar"].append)
            got = lanes.kernel.run(S0, P, 0.0, 0.005, 5000, 10, 80, progress=ticks["lanes"].append)
            _assert_same(got, ref)
            assert ticks["lanes"] == ticks["scalar"] == [2000, 4000]
        return
    a, b = scalar.run(), lanes.run()
    assert a.meta["braking"] == (case == "emergency brake, off-line pipe")
    assert a.steps == b.steps and np.array_equal(a.t, b.t)
    assert np.array_equal(a.ext, b.ext)
    for name in a.data:
        assert np.array_equal(a.data[name], b.data[name], equal_nan=True), name
    assert b.meta["kernel"] == lanes.kernel.key[:16] != a.meta["kernel"]
