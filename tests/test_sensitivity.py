"""Sensitivities: the default (scale) derivative against runs of the simulator; the local
derivative of the exact map (adjoint and forward mode) against each other and, where the
exact laws are smooth, against the scale derivative as the scale shrinks; the smooth
model's adjoint against central differences of the smooth model, for payloads (through
the packing code) and raw runtime parameters."""
import numpy as np
import pytest

from symtrain import Simulator
from symtrain.codegen.adjoint import Adjoint, AdjointSpec
from symtrain.model import model_for, pack
from symtrain.ocp.sensitivity import Method, Response, sensitivity, smooth_peak, smooth_train

from conftest import requires_cc
from factories import build, train_dict

pytestmark = requires_cc

CONSIST = [{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "70 %", "count": 4},
           {"type": "Sgmmns", "payload": "20 %", "count": 4}, {"type": "E402B", "role": "remote", "radio_delay": "0.5 s"}]


def train(manoeuvre=None, duration="8 s"):
    d = train_dict(CONSIST, manoeuvre=manoeuvre or {"kind": "custom", "profile": [
        {"t": "0 s", "command": 0}, {"t": "1 s", "command": 0.7}, {"t": "6 s", "command": 0.7},
        {"t": "7 s", "command": -0.4}]}, simulation={"step": "5 ms", "duration": duration, "output_step": "5 ms"})
    return build(d)


def peaks(res):
    return {"max_tension": res.max_tension.max(), "max_compression": res.max_compression.max()}


@pytest.mark.parametrize("quantity", ["max_tension", "max_compression"])
def test_the_default_derivative_is_the_simulators_response_over_the_scale(quantity):
    """The default answer: the peak is the simulator's (exact laws), and each payload's
    derivative is the simulator's response averaged over +- 100 kg, i.e. (f(p + h) -
    f(p - h)) / 2h of independent runs, with the one-sided differences beside it."""
    tr, cat = train()
    s = sensitivity(tr, cat, quantity)
    assert s.method is Method.SCALE and s.scale == 100.0
    sim = Simulator(tr, cat)
    f0 = peaks(sim.run())[quantity]
    assert s.value == f0
    pay = np.array([v.payload for v in tr.vehicles])
    for k in (1, 5, 8):
        f = {0.0: f0}
        for d in (-100.0, -50.0, 50.0, 100.0):
            p = pay.copy()
            p[k] += d
            f[d] = peaks(sim.run(train=tr.with_payloads(p)))[quantity]
        D = (f[100.0] - f[-100.0]) / 200.0
        assert s.dJ_dpayload[k] == pytest.approx(D, rel=1e-9, abs=1e-12)
        assert s.one_sided[k] == pytest.approx([(f0 - f[-100.0]) / 100.0, (f[100.0] - f0) / 100.0], rel=1e-9)
        x = sorted(f)
        spread = max(abs((f[b] - f[a]) / (b - a) - D) for a, b in zip(x, x[1:]))
        assert s.spread[k] == pytest.approx(spread, rel=1e-9)
        assert (s.response[k] is Response.RUGGED) == (spread > 0.2 * abs(D))
    assert all(s.dJ_dpayload[i] == 0 and s.response[i] is None for i in tr.locos)
    assert s.simulations == 1 + 4 * 8


@pytest.mark.parametrize("method", [Method.SCALE, Method.SMOOTH])
def test_a_sensitivity_saves_plots_and_loads_back(method, tmp_path):
    """The house pattern (core/saved.py): the folder (summary, arrays, figure) loads back with
    the same arrays, summary and report; the report names what the numbers are (the
    simulator's or the SMOOTH model's) and the relative effects are dJ/dP times P."""
    tr, cat = train()
    s = sensitivity(tr, cat, "max_tension", method)
    folder = s.save(tmp_path / method.value)
    assert sorted(q.name for q in folder.iterdir()) == [".symtrain", "sensitivity.png", "summary.json",
                                                        "trajectory.npz"]
    back = type(s).load(folder)
    for name in ("dJ_dpayload", "dJ_dP", "P", "one_sided", "local_dpayload", "spread"):
        a, b = getattr(s, name), getattr(back, name)
        assert (a is None and b is None) or np.array_equal(a, b, equal_nan=True), name
    assert back.summary() == s.summary() and back.report(5) == s.report(5)
    assert len(repr(back).splitlines()) == 1 and len(repr(back)) < 300
    assert ("SMOOTH model" in s.report()) == (method is Method.SMOOTH)
    comp = np.array([b in ("veh", "loco", "driver") or b.startswith("cp_") for b, _, _ in s.names])
    rel = s.relative_effects()
    assert comp.any() and np.array_equal(rel[comp], (s.dJ_dP * s.P)[comp]) and not rel[~comp].any()


def linear_train():
    """Linear couplings without slack, a moving start: the exact laws are smooth along the
    run, so the simulator's response is smooth in the payloads."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "70 %", "count": 3},
                    {"type": "Sgmmns", "payload": "20 %", "count": 3}],
                   manoeuvre={"kind": "custom", "initial_speed": "10 m/s", "profile": [
                       {"t": "0 s", "command": 0}, {"t": "1 s", "command": 0.8}, {"t": "4 s", "command": 0.8},
                       {"t": "5 s", "command": -0.5}]},
                   simulation={"step": "5 ms", "duration": "8 s", "output_step": "5 ms"}, coupler="lin",
                   coupler_types={"lin": {"base": "linear", "params": {
                       "stiffness": "20 MN/m", "damping": "100 kN.s/m", "slack": "0 mm", "breaking_load": "1 MN"}}})
    return build(d)


def test_scale_derivative_converges_to_the_exact_maps_derivative_where_the_response_is_smooth():
    """Where the exact laws are smooth along the run the three answers agree: the scale
    derivative tends to the local one (adjoint of the exact map) as the interval shrinks,
    forward mode gives the same local derivative, and nothing is flagged."""
    from symtrain.ocp.sensitivity import tangents
    tr, cat = linear_train()
    for q in ("max_tension", "max_compression"):
        loc = sensitivity(tr, cat, q, Method.LOCAL)
        big, small = sensitivity(tr, cat, q, scale=300.0), sensitivity(tr, cat, q, scale=10.0)
        assert big.value == small.value == loc.value
        wag = [i for i, v in enumerate(tr.vehicles) if not v.is_loco]
        ref = np.max(np.abs(loc.dJ_dpayload))
        err = lambda s: np.max(np.abs(s.dJ_dpayload[wag] - loc.dJ_dpayload[wag])) / ref   # noqa: E731
        assert err(small) < 1e-3 and err(small) < err(big)
        assert all(small.response[i] is Response.SMOOTH for i in wag)
        assert small.local_dpayload == pytest.approx(loc.dJ_dpayload, rel=1e-12)
    tg = tangents(tr, cat, ["payload:wagon002", "payload:wagon005"], Method.LOCAL)
    loc = sensitivity(tr, cat, "max_tension", Method.LOCAL)
    assert tg.derivatives["max_tension"] == pytest.approx(loc.dJ_dpayload[[2, 5]], rel=1e-6)


def test_a_jump_in_the_response_is_flagged_not_reported_as_a_slope():
    """The verdict on the half-interval slopes: a response with a jump inside the interval
    is rugged (its central difference is the interval's mean slope), a straight one is
    smooth, an empty wagon's interval is one-sided."""
    from symtrain.ocp.sensitivity import Probe, ScaleDerivative
    pr, empty = Probe("payload:w", 1000.0, 100.0, 100.0, vehicle=1), Probe("payload:w", 0.0, 0.0, 100.0, vehicle=1)

    def derivative(f, probe, offsets):
        return ScaleDerivative(probe, offsets, {"max_tension": np.array([f(probe.value + d) for d in offsets])})
    full = (-100.0, -50.0, 0.0, 50.0, 100.0)
    d = derivative(lambda p: 0.13 * p, pr, full)
    assert d.response("max_tension") is Response.SMOOTH and d.central["max_tension"] == pytest.approx(0.13)
    assert d.minus["max_tension"] == pytest.approx(0.13) and d.spread("max_tension") < 1e-12
    d = derivative(lambda p: 0.13 * p - (3.0 if p > 1070 else 0.0), pr, full)   # a jump between +50 and +100
    assert d.response("max_tension") is Response.RUGGED and d.central["max_tension"] == pytest.approx(0.115)
    d = derivative(lambda p: 0.13 * p, empty, (0.0, 50.0, 100.0))
    assert d.response("max_tension") is Response.ONE_SIDED and d.central["max_tension"] == pytest.approx(0.13)
    assert np.isnan(d.minus["max_tension"])


@pytest.mark.parametrize("manoeuvre", [None, {"kind": "start", "acceleration": "0.1 m/s2"}])
def test_payload_map_packs_what_pack_packs(manoeuvre):
    """The packing code traced with a symbolic payload (gradients, FMU parameters) gives the
    runtime vector :func:`pack` gives for the same payloads, with a command profile (its
    column is the command, not scaled with the mass) and with the PID driver."""
    from symtrain.model.pack import payload_map
    tr, cat = train(manoeuvre)
    model = model_for(tr.structure())
    P0 = pack(model, tr, cat)[1]
    pay = np.array([v.payload for v in tr.vehicles])
    pay[[2, 6]] += (900.0, -4000.0)
    want = pack(model, tr.with_payloads(pay), cat)[1]
    assert np.array(payload_map(tr, cat, model)(pay, P0)).ravel() == pytest.approx(want, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("quantity", ["max_tension", "max_compression"])
def test_payload_gradient_matches_central_differences(quantity):
    tr, cat = train()
    s = sensitivity(tr, cat, quantity, Method.SMOOTH)
    # the smooth max sits between the exact max and its bound, and the exact max is the
    # simulator's (smooth model, every step)
    res = Simulator(smooth_train(tr), cat).run()
    exact = res.max_tension.max() if quantity == "max_tension" else res.max_compression.max()
    assert s.exact == pytest.approx(exact, rel=1e-12)
    assert s.exact <= s.value <= s.exact + s.gap_bound
    pay = np.array([v.payload for v in tr.vehicles])
    scale = np.max(np.abs(s.dJ_dpayload))
    assert scale > 0 and np.all(s.dJ_dpayload[list(tr.locos)] == 0)
    for k in (1, 4, 8):
        dp = 0.1     # [kg]: the smooth laws are sharp (contacts 0.1 mm, the draw-gear friction
        #              element's stick spring ~3 um over its 1 kN clip): 1 kg steps truncate (2e-3),
        #              0.1 kg steps still by ~2e-4 of a small derivative (0.02 kg: 1.4e-4)
        pp, pm = pay.copy(), pay.copy()
        pp[k] += dp
        pm[k] -= dp
        fd = (smooth_peak(tr, cat, quantity, payload=pp) - smooth_peak(tr, cat, quantity, payload=pm)) / (2 * dp)
        assert abs(s.dJ_dpayload[k] - fd) <= 3e-4 * max(abs(fd), 1e-2 * scale), (k, s.dJ_dpayload[k], fd)


def test_raw_parameter_gradient_matches_central_differences():
    """A wagon's inertia, a draw-gear slope and a buffer spring, straight in the runtime
    vector (steps chosen where the differences are neither truncation- nor
    round-off-dominated)."""
    tr, cat = train()
    s = sensitivity(tr, cat, method=Method.SMOOTH)
    st = smooth_train(tr)
    model = model_for(st.structure())
    S0, P = pack(model, st, cat)
    adj = Adjoint(AdjointSpec(model.step))
    h, n, delay = st.simulation.step, int(round(st.simulation.duration / st.simulation.step)), 100
    names = s.names
    for want, rel in ((("veh", "inv_m_eq", "wagon006"), 1e-4), (("cp_uic_screw", "dk2", "wagon004-wagon005"), 1e-3),
                      (("cp_uic_screw", "k_s", "wagon002-wagon003"), 1e-2)):
        j = names.index(want)
        eps = rel * abs(P[j])
        Pp, Pm = P.copy(), P.copy()
        Pp[j] += eps
        Pm[j] -= eps
        fd = (adj.gradient(S0, Pp, 0.0, h, n, delay, backward=False).J
              - adj.gradient(S0, Pm, 0.0, h, n, delay, backward=False).J) / (2 * eps)
        assert s.dJ_dP[j] == pytest.approx(fd, rel=1e-4), want


def test_gradient_through_the_pid_driver():
    """With the PID start manoeuvre the driver's saturation switch is smooth too."""
    tr, cat = train({"kind": "start", "acceleration": "0.1 m/s2"}, duration="6 s")
    s = sensitivity(tr, cat, method=Method.SMOOTH)
    pay = np.array([v.payload for v in tr.vehicles])
    k = 3
    d = 0.1      # kg: the smooth switches are narrow, so the difference step is small
    pp, pm = pay.copy(), pay.copy()
    pp[k] += d
    pm[k] -= d
    fd = (smooth_peak(tr, cat, payload=pp) - smooth_peak(tr, cat, payload=pm)) / (2 * d)
    assert s.dJ_dpayload[k] == pytest.approx(fd, rel=1e-4, abs=1e-4 * np.max(np.abs(s.dJ_dpayload)))


def test_gradient_payload_distribution_lowers_the_exact_peak(tmp_path):
    """Adjoint gradients drive SLSQP to move cargo between wagons (total kept, within
    capacity); the exact re-simulation confirms the lower peak tension (distributed power:
    a remote locomotive at the tail, 1 s radio delay)."""
    from factories import build, train_dict
    from symtrain.ocp.payload import optimise_payloads
    d = train_dict([{"type": "E402B", "role": "lead"}]
                   + [{"type": "Sgmmns", "payload": p} for p in ("100 %", "100 %", "100 %", "0 %", "0 %", "0 %")]
                   + [{"type": "E402B", "role": "remote", "radio_delay": "1 s"}],
                   manoeuvre={"kind": "start", "acceleration": "0.1 m/s2"},
                   simulation={"step": "5 ms", "duration": "15 s", "output_step": "0.1 s"})
    tr, cat = build(d)
    r = optimise_payloads(tr, cat, max_iterations=15)
    cap = np.array([0.0 if v.is_loco else v.type.params["capacity"] for v in tr.vehicles])
    assert r.payload.sum() == pytest.approx(sum(v.payload for v in tr.vehicles), rel=1e-9)
    assert np.all(r.payload >= -1e-9) and np.all(r.payload <= cap + 1e-6)
    # (at least -3 % with the regularised-sign friction, -2.4 % with the stick-slip element, whose
    # locked draft gears transmit more of the start's pull)
    assert r.J_after < r.J_before and r.exact_after < 0.98 * r.exact_before
    # the house pattern: the exact peaks are the simulator's, and the folder loads back
    from symtrain.ocp.payload import PayloadResult
    from symtrain.simulation.simulator import Simulator
    assert r.exact_after == Simulator(tr.with_payloads(r.payload), cat).run().max_tension.max()
    back = PayloadResult.load(r.save(tmp_path / "p"))
    assert np.array_equal(back.payload, r.payload) and np.array_equal(back.payload_before, r.payload_before)
    assert back.summary() == r.summary() and back.report() == r.report()
    assert len(repr(back).splitlines()) == 1 and len(repr(back)) < 300
    assert (tmp_path / "p" / "payloads.png").exists()



def test_taped_reverse_equals_the_reverse_of_the_step():
    """The sweep's vector-Jacobian product reads the component calls' values from the
    forward run's tape instead of evaluating them again: the same numbers as CasADi's
    reverse of the whole step, and the same state, command and forces forward."""
    import casadi as ca
    from symtrain.codegen.adjoint import taped
    tr, cat = train()
    st = smooth_train(tr)
    model = model_for(st.structure())
    S0, P = pack(model, st, cat)
    step = model.step
    tape, rev = taped(step)
    assert tape.size1_out("Z") > 0
    calls = [rev.instruction_MX(k).which_function().name() for k in range(rev.n_instructions())
             if rev.instruction_id(k) == ca.OP_CALL]
    assert calls and all(c.startswith("adj") for c in calls)     # no forward call left
    rng = np.random.default_rng(1)
    S = S0 + 1e-3 * rng.standard_normal(S0.size)
    lam = [rng.standard_normal(step.size1_out(i)) for i in range(step.n_out())]
    args = dict(S=S, P=P, t=0.7, h=st.simulation.step, u_del=0.3)
    fwd, out = step(**args), tape(**args)
    for n in step.name_out():
        np.testing.assert_array_equal(np.array(out[n]), np.array(fwd[n]))
    ref = step.reverse(1)(**args, **{f"out_{n}": fwd[n] for n in step.name_out()},
                          **{f"adj_{n}": l for n, l in zip(step.name_out(), lam)})
    got = rev(**args, Z=out["Z"], **{f"lam_{n.replace('_next', '')}": l for n, l in zip(step.name_out(), lam)})
    for n in ("S", "P", "u_del"):
        np.testing.assert_allclose(np.array(got[f"adj_{n}"]), np.array(ref[f"adj_{n}"]), rtol=1e-12, atol=1e-9)


def test_a_tape_beyond_the_memory_limit_runs_in_segments(monkeypatch):
    """The tape grows with the run; beyond its limit the states are kept per segment with
    a checkpoint at each segment's start, and each earlier segment runs again before its
    reverse: the same gradient to the last bit, for any segment length; beyond the limit
    even in segments, a clear error before any allocation."""
    from symtrain.core import limits
    tr, cat = train(duration="2 s")
    st = smooth_train(tr)
    model = model_for(st.structure())
    S0, P = pack(model, st, cat)
    adj = Adjoint(AdjointSpec(model.step))
    n, h, delay = 400, st.simulation.step, 100
    whole = adj.gradient(S0, P, 0.0, h, n, delay)
    assert whole.segment == n
    for K in (1, 7, 100, 399):                    # 7: the last segment is shorter
        g = adj.gradient(S0, P, 0.0, h, n, delay, segment=K)
        assert g.segment == K and g.J == whole.J
        np.testing.assert_array_equal(g.dJ_dP, whole.dJ_dP)
        np.testing.assert_array_equal(g.dJ_dS0, whole.dJ_dS0)
    monkeypatch.setattr(limits, "MAX_TAPE_BYTES", adj.tape_bytes(n) - 1)
    g = adj.gradient(S0, P, 0.0, h, n, delay)
    assert g.segment == 20 and adj.tape_bytes(n, 20) < adj.tape_bytes(n) / 5
    np.testing.assert_array_equal(g.dJ_dP, whole.dJ_dP)
    monkeypatch.setattr(limits, "MAX_TAPE_BYTES", adj.tape_bytes(n, 20) - 1)
    with pytest.raises(ValueError, match="adjoint's tape of 400 steps"):
        adj.gradient(S0, P, 0.0, h, n, delay)


def braking_train():
    d = train_dict(CONSIST, manoeuvre={"kind": "emergency_brake", "initial_speed": "30 km/h"},
                   simulation={"step": "5 ms", "duration": "40 s", "output_step": "0.05 s"})
    return build(d)


def test_forward_mode_matches_central_differences_and_the_adjoint():
    """Emergency brake to rest: the peaks, the final speed and the stopping distance
    differentiated by one tangent run with respect to a payload and a buffer stiffness,
    against central differences of the same outputs (0.01 kg and 1e-5 relative steps: the
    smooth contact laws are sharp), and the smooth peaks against the adjoint."""
    from symtrain.ocp.sensitivity import TANGENT_OUTPUTS, tangents
    tr, cat = braking_train()
    k_s = "cp_uic_screw.k_s[wagon002-wagon003]"
    tg = tangents(tr, cat, ["payload:wagon003", k_s], Method.SMOOTH)
    assert set(tg.values) == set(TANGENT_OUTPUTS) and tg.at_rest
    assert tg.values["distance"] > 50 and abs(tg.values["final_speed"]) < 1e-6
    pay = np.array([v.payload for v in tr.vehicles])
    d = 0.01
    up, down = pay.copy(), pay.copy()
    up[3] += d
    down[3] -= d
    a = tangents(tr.with_payloads(up), cat, ["payload:wagon003"], Method.SMOOTH).values
    b = tangents(tr.with_payloads(down), cat, ["payload:wagon003"], Method.SMOOTH).values
    for k in ("max_tension", "max_compression", "smooth_max_tension", "smooth_max_compression", "distance"):
        fd = (a[k] - b[k]) / (2 * d)
        assert tg.derivatives[k][0] == pytest.approx(fd, rel=1e-3), k
    assert abs(tg.derivatives["final_speed"][0]) < 1e-12          # at rest whatever the payload
    # the raw stiffness: central differences through the same sweep
    from symtrain.codegen.tangent import TangentSpec, TangentSweep
    from symtrain.ocp.sensitivity import _setup, parameter_names
    st, model, S0, P, h, n, delay = _setup(tr, cat, None, method=Method.SMOOTH)
    j = [f"{b_}.{e}[{i}]" for b_, e, i in parameter_names(model, st)].index(k_s)
    sweep = TangentSweep(TangentSpec(model.step, 1, link=model.links))
    eps = 1e-5 * P[j]          # truncation and round-off balance here (1e-4: 2e-3 off, 1e-6: 7e-3)
    Pp, Pm = P.copy(), P.copy()
    Pp[j] += eps
    Pm[j] -= eps
    rp, rm = (sweep.run(S0, Q, 0.0, 0.0, 0.0, h, n, delay) for Q in (Pp, Pm))
    for k in ("max_compression", "smooth_max_compression"):
        assert tg.derivatives[k][1] == pytest.approx((rp.peaks[k] - rm.peaks[k]) / (2 * eps), rel=2e-3), k
    # the smooth peaks are the adjoint's J: the same derivatives by the other mode
    for q in ("max_tension", "max_compression"):
        s = sensitivity(tr, cat, q, Method.SMOOTH)
        assert tg.values[f"smooth_{q}"] == pytest.approx(s.value, rel=1e-12)
        assert tg.derivatives[f"smooth_{q}"][0] == pytest.approx(s.dJ_dpayload[3], rel=1e-7)
        assert tg.derivatives[f"smooth_{q}"][1] == pytest.approx(s.dJ_dP[j], rel=1e-7)


def test_forward_mode_names_are_checked():
    from symtrain.ocp.sensitivity import tangents
    tr, cat = train(duration="1 s")
    for wrt, msg in ((["payload:wagon03"], "did you mean wagon003"), (["payload:loco1"], "locomotive"),
                     (["cp_uic_screw.k_s[wagon002]"], "not a runtime parameter"), ([], "at least one"),
                     (["payload:wagon001", "payload:wagon001"], "twice"),
                     ([f"veh.inv_m_eq[wagon00{i % 8 + 1}]" for i in range(17)], "at most 16")):
        with pytest.raises(ValueError, match=msg):
            tangents(tr, cat, wrt)


def test_sensitivity_wrt_command(tmp_path):
    """``symtrain sensitivity --wrt``: JSON with every output, its unit and derivatives, the
    values file; a wrong name is one line and exit code 2."""
    import json
    import subprocess
    import sys

    import yaml
    d = train_dict(CONSIST, manoeuvre={"kind": "emergency_brake", "initial_speed": "30 km/h"},
                   simulation={"step": "5 ms", "duration": "20 s", "output_step": "0.05 s"})
    f = tmp_path / "brake.yaml"
    f.write_text(yaml.safe_dump(d, allow_unicode=True))
    cmd = [sys.executable, "-m", "symtrain.cli", "sensitivity", str(f)]
    p = subprocess.run(cmd + ["--wrt", "payload:wagon002", "cp_uic_screw.k_s[wagon002-wagon003]", "--json",
                              "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["wrt"] == ["payload:wagon002", "cp_uic_screw.k_s[wagon002-wagon003]"] and rep["at_rest"]
    assert rep["method"] == "scale" and rep["intervals"][0] == [100.0, 100.0]
    assert all(r in ("smooth", "rugged", "one-sided") for o in rep["outputs"].values() for r in o["response"])
    assert rep["outputs"]["distance"]["unit"] == "m" and rep["outputs"]["max_tension"]["unit"] == "N"
    assert all(len(o["derivatives"]) == 2 for o in rep["outputs"].values())
    assert rep["outputs"]["distance"]["derivatives"][0] > 0          # a heavier wagon stops later
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["summary"] == rep
    from symtrain.ocp.sensitivity import Tangents
    back = Tangents.load(tmp_path / "o")          # the folder loads back: the same summary and report
    assert back.summary() == rep and "d / d payload:wagon002" in back.report()
    assert sorted(q.name for q in (tmp_path / "o").iterdir()) == [".symtrain", "summary.json", "tangents.png",
                                                                  "trajectory.npz"]
    p = subprocess.run(cmd + ["--wrt", "payload:wagon02"], capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "did you mean wagon002" in p.stderr
    # a folder symtrain did not write is refused before anything runs, and left alone
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "summary.json").write_text("my notes")
    for extra in (["--wrt", "payload:wagon002"], []):
        p = subprocess.run(cmd + extra + ["--out", str(tmp_path / "mine")], capture_output=True, text=True)
        assert p.returncode == 2 and "not written by symtrain" in p.stderr, p.stderr
    assert (tmp_path / "mine" / "summary.json").read_text() == "my notes"
    for bad in (["--scale", "-1 kg"], ["--scale", "3 m"], ["--rho", "nan"], ["--rel-scale", "2"]):
        p = subprocess.run(cmd + bad, capture_output=True, text=True)
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and bad[0] in p.stderr, (bad, p.stderr)


def test_ctrl_c_stops_a_long_sweep():
    """A SIGINT (a terminal's Ctrl-C) during a sweep stops it within a few thousand steps
    and raises KeyboardInterrupt, instead of after the whole run: measured against the
    same sweep left to finish."""
    import os
    import signal
    import threading
    import time
    from symtrain.codegen.tangent import TangentSpec, TangentSweep
    tr, cat = train(duration="1 s")
    st = smooth_train(tr)
    model = model_for(st.structure())
    S0, P = pack(model, st, cat)
    n, h = 100_000, st.simulation.step
    adj, tan = Adjoint(AdjointSpec(model.step)), TangentSweep(TangentSpec(model.step, 1))
    runs = {"adjoint": lambda: adj.gradient(S0, P, 0.0, h, n, 0, segment=1000),
            "tangent": lambda: tan.run(S0, P, 0.0, 0.0, 0.0, h, n, 0)}
    for name, run in runs.items():
        t0 = time.perf_counter()
        run()
        whole = time.perf_counter() - t0
        timer = threading.Timer(0.1 * whole, os.kill, (os.getpid(), signal.SIGINT))
        t0 = time.perf_counter()
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            run()
        assert time.perf_counter() - t0 < 0.6 * whole, name
        timer.join()
