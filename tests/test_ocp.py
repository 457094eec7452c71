"""Optimal driving with an in-train force limit: the limit binds and the train's
acceleration is the one that force allows (derived by hand)."""
import numpy as np
import pytest

from symtrain.ocp import DrivingProblem, SingleShooting

from conftest import requires_cc
from factories import NO_RESISTANCE, build, train_dict


def test_tension_limit_sets_the_acceleration():
    vt = {"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)},
          "FreeLoco": {"base": "E402B", "params": dict(NO_RESISTANCE)}}
    ct = {"damped": {"base": "uic_static", "params": {"pretension": "100 kN", "drawgear_damping": "1500 kN.s/m"}}}
    d = train_dict([{"type": "FreeLoco", "role": "lead"}, {"type": "Free", "payload": "50 %", "count": 2}],
                   vehicle_types=vt, coupler="damped", coupler_types=ct,
                   manoeuvre={"kind": "custom", "initial_speed": "3 m/s", "profile": [{"t": "0 s", "command": 0}]})
    train, cat = build(d)
    F_lim = 60e3
    prob = DrivingProblem(train, cat, horizon=8.0, tension_max=F_lim, compression_max=200e3, w_u=1e-4, w_du=1e-4)
    sol = prob.solve(SingleShooting(intervals=8, steps=100))
    assert sol.success, sol.status
    assert np.all(sol.F_max <= F_lim * 1.001)
    assert np.max(sol.F_max[2:]) > 0.97 * F_lim          # the limit binds
    # with the first coupler at the limit, the two wagons accelerate at F_lim / m_eq
    from test_physics import _meq
    m_wagons = _meq(train, 1, cat) + _meq(train, 2, cat)
    a = np.polyfit(sol.t[2:], sol.v_lead[2:], 1)[0]
    assert a == pytest.approx(F_lim / m_wagons, rel=0.05)
    assert 0 < sol.u.max() < 1                            # traction throttled below full


def test_twenty_vehicle_start_from_standstill_with_binding_tension_limit():
    """Locomotive + 19 wagons from standstill, 20 s, 150 kN tension limit at every step:
    the limit binds, and the commands played back through the compiled stepping library
    with the exact laws give the plan's peak force, speed and distance within 2 %."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "50 %", "count": 19}],
                   manoeuvre={"kind": "start", "acceleration": "0.1 m/s2"},
                   simulation={"step": "10 ms", "duration": "20 s", "output_step": "0.1 s"})
    train, cat = build(d)
    F_lim = 150e3
    prob = DrivingProblem(train, cat, horizon=20.0, tension_max=F_lim, compression_max=300e3)
    sol = prob.solve(SingleShooting(intervals=5, steps=267))
    assert sol.success, sol.status
    assert sol.F_max.max() <= F_lim * 1.001 and sol.F_max.max() >= 0.97 * F_lim     # binding
    exact = sol.exact                          # the commands' playback with the exact laws
    assert exact["F"].max() == pytest.approx(sol.F_max.max(), rel=0.02)
    assert exact["F"].max() <= 1.02 * F_lim
    assert exact["v_lead"][-1] == pytest.approx(sol.v_lead[-1], rel=0.02)
    moved = exact["x_lead"][-1] - exact["x_lead"][0]
    assert moved == pytest.approx(sol.x_lead[-1] - sol.x_lead[0], rel=0.02) and moved > 5.0


def _three_vehicle_horizon():
    from symtrain.model import model_for, pack
    vt = {"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)},
          "FreeLoco": {"base": "E402B", "params": dict(NO_RESISTANCE)}}
    d = train_dict([{"type": "FreeLoco", "role": "lead"}, {"type": "Free", "payload": "50 %", "count": 2}],
                   vehicle_types=vt,
                   manoeuvre={"kind": "custom", "initial_speed": "3 m/s", "profile": [{"t": "0 s", "command": 0}]})
    train, cat = build(d)
    prob = DrivingProblem(train, cat, horizon=4.0, tension_max=60e3, compression_max=200e3)
    m = SingleShooting(intervals=8, steps=40)
    tr = m.smooth_train(prob)
    model = model_for(tr.structure())
    S0, P = pack(model, tr, cat)
    G, _ = prob.group_matrix()
    return prob, m, model, G, P, S0


def test_compiled_shooting_sweep_equals_the_casadi_horizon_and_finite_differences():
    """The C sweep (values; the Jacobian in two blocks of 4 command directions, the second
    starting at interval 4, in two threads and in one) against the same pieces as CasADi
    mapaccum Functions (the VM), and the Jacobian against central differences of the sweep."""
    from symtrain.ocp.driving import Horizon, _VMHorizon
    prob, m, model, G, P, S0 = _three_vehicle_horizon()
    hz, vm = Horizon(prob, m, model, G, P, S0), _VMHorizon(prob, m, model, G, P, S0)
    assert hz.sweep.spec.directions == 4
    U = np.linspace(0.2, 0.6, m.intervals)[None, :]
    for a, b in zip(hz.values(U), vm.values(U)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)
    ja = hz.jacobian(U)
    hz.sweep.workers = 1
    hz._jac = (None, None)
    for a, b, c in zip(ja, hz.jacobian(U), vm.jacobian(U)):
        np.testing.assert_array_equal(a, b)                      # threads change nothing
        np.testing.assert_allclose(a, c, rtol=1e-10, atol=1e-9 * np.abs(c).max())
    eps = 1e-6
    for j in (0, 5):
        Up, Um = U.copy(), U.copy()
        Up[0, j] += eps
        Um[0, j] -= eps
        fd = (hz.values(Up)[0] - hz.values(Um)[0]).T.ravel() / (2 * eps)
        np.testing.assert_allclose(ja[0][:, j], fd, rtol=1e-4, atol=1e-5 * np.abs(fd).max())
        assert np.all(ja[0][:3 * j, j] == 0.0)       # a command acts from its interval on


def _start_from_standstill(n_wagons=7, horizon=10.0, intervals=3):
    """A locomotive and loaded wagons on UIC screw couplings (buffers, slack), at rest."""
    from symtrain.model import model_for, pack
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "100 %", "count": n_wagons}],
                   manoeuvre={"kind": "start", "acceleration": "0.1 m/s2"})
    train, cat = build(d)
    steps = int(np.ceil(horizon / (intervals * 0.015)))
    prob = DrivingProblem(train, cat, horizon=horizon, tension_max=60e3, compression_max=200e3)
    m = SingleShooting(intervals=intervals, steps=steps)
    tr = m.smooth_train(prob)
    model = model_for(tr.structure())
    S0, P = pack(model, tr, cat)
    return prob, m, model, prob.group_matrix()[0], P, S0, int(tr.lead)


def test_the_plan_is_smooth_at_the_optimisers_scale_on_the_reference_start():
    """The reference train (54 vehicles, a remote locomotive at the rear) from standstill,
    24 s in 2 intervals: the slack closes and buffers touch at step scale.  With the plan's
    smoothing (PLAN_SMOOTHING, 1 mm) the sampled map is smooth at every scale an optimiser
    steps: the Jacobian of the path constraints and of the final speed equals central
    differences of the sweep at 1e-3, 1e-4 and 1e-5 of the command.  (With the
    sensitivities' 0.1 mm the same differences are off by 100 % and more, the final speed's
    by up to x15: measured, docs/optimal-control.md.)"""
    import copy
    import yaml
    from symtrain import DEFAULT_TRAIN, parse
    from symtrain.model import model_for, pack
    from symtrain.ocp.driving import PLAN_SMOOTHING, Horizon
    train, cat = parse(copy.deepcopy(yaml.safe_load(DEFAULT_TRAIN.read_text())))
    prob = DrivingProblem(train, cat, horizon=24.0, tension_max=150e3, compression_max=300e3)
    m = SingleShooting(intervals=2, steps=800)
    assert m.smoothing == PLAN_SMOOTHING
    tr = m.smooth_train(prob)
    model = model_for(tr.structure())
    S0, P = pack(model, tr, cat)
    hz = Horizon(prob, m, model, prob.group_matrix()[0], P, S0)
    vo = model.states.blocks["v"].offset + int(tr.lead)
    U = np.full((1, 2), 0.24)
    dg, dS, _ = hz.jacobian(U)
    assert hz.values(U)[1][vo] > 0.3                       # the train moves
    for eps in (1e-3, 1e-4, 1e-5):
        for j in range(2):
            Up, Um = U.copy(), U.copy()
            Up[0, j] += eps
            Um[0, j] -= eps
            a, b = hz.values(Up), hz.values(Um)
            fd_g = (a[0] - b[0]).T.ravel() / (2 * eps)
            np.testing.assert_allclose(dg[:, j], fd_g, rtol=0, atol=0.05 * np.abs(dg).max())
            assert dS[vo, j] == pytest.approx((a[1][vo] - b[1][vo]) / (2 * eps), rel=0.05)


def test_the_guess_is_the_largest_constant_command_within_the_limits():
    """The guess moves the train and keeps every path constraint within GUESS_MARGIN of
    its limit; a command one bisection step higher does not."""
    from symtrain.ocp.driving import GUESS_BISECTIONS, GUESS_MARGIN, Horizon, _constant_guess
    prob, m, model, G, P, S0, lead = _start_from_standstill()
    hz = Horizon(prob, m, model, G, P, S0)
    U0 = _constant_guess(hz, 1, m.intervals)
    c = U0[0, 0]
    assert np.all(U0 == c) and 0 < c < 1
    assert np.max(hz.values(U0)[0]) <= GUESS_MARGIN - 1
    assert np.max(hz.values(U0 + 2.0 ** -GUESS_BISECTIONS)[0]) > GUESS_MARGIN - 1
    assert hz.values(U0)[1][model.states.blocks["v"].offset + lead] > 0.05


def test_new_force_limits_reuse_the_compiled_sweep():
    """The limits are runtime data of the sweep: another tension limit, same library."""
    from dataclasses import replace
    from symtrain.ocp.driving import Horizon
    prob, m, model, G, P, S0 = _three_vehicle_horizon()
    a = Horizon(prob, m, model, G, P, S0)
    b = Horizon(replace(prob, tension_max=30e3), m, model, G, P, S0)
    assert a.sweep.library.key == b.sweep.library.key
    U = np.full((1, m.intervals), 0.5)
    ga, gb = a.values(U)[0], b.values(U)[0]
    assert np.all(gb[0] > ga[0])          # the tension constraint tighter with the lower limit
    np.testing.assert_array_equal(ga[1], gb[1])


@pytest.mark.parametrize("field, value", [("horizon", 0.0), ("horizon", float("nan")), ("horizon", 1e9),
                                          ("tension_max", -5e3), ("compression_max", float("inf")),
                                          ("intervals", 0), ("w_du", -1.0), ("distance", -10.0),
                                          ("smoothing", 0.0), ("smoothing", 1.0)])
def test_driving_problem_refuses_nonsense_before_building(field, value):
    """Bounded and finite before anything is built or allocated (1e9 s: 6.7e10 steps): the
    problem's fields by the problem, the method's (intervals, smoothing) by the method, the
    two together (the step, the playback's size) by the method for the problem."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "50 %", "count": 2}])
    train, cat = build(d)
    kw, mkw = dict(horizon=10.0), dict(intervals=2, steps=100)
    (mkw if field in ("intervals", "steps", "smoothing", "rho") else kw)[field] = value
    if value == 1e9:
        mkw["steps"] = 5 * 10 ** 10                      # at 10 ms
    with pytest.raises(ValueError, match=field):
        SingleShooting(**mkw).for_problem(DrivingProblem(train, cat, **kw))


ROUTE = ["--arrival", "600 s", "--distance", "5 km"]


@pytest.mark.parametrize("argv, flag", [(["--horizon", "0 s"], "--horizon"), (["--tension-max=-5 kN"], "--tension-max"),
                                        (["--distance=-3 m"], "--distance"), (["--horizon", "1e9 s"], "horizon"),
                                        (["--stop-at", "1 km", "100 s", "120 s"], "--stop-at"),
                                        ([*ROUTE, "--stop-at", "6 km", "100 s", "120 s"], "stop 1"),
                                        ([*ROUTE, "--stop-at", "1 km", "1 m", "120 s"], "--stop-at"),
                                        ([*ROUTE, "--window", "1 km", "1 kN", "120 s"], "--window"),
                                        ([*ROUTE, "--stop-at", "1 km", "300 s", "320 s", "--stop-at", "2 km", "310 s",
                                          "400 s"], "stop 2"),
                                        ([*ROUTE, "--stop-at", "1 km", "10 s", "20 s"], "leg 1"),
                                        (["--horizon", "nan s"], "--horizon"), (["--tension-max", "150 km"], "--tension-max"),
                                        (["--arrival", "-1 s", "--distance", "5 km"], "--arrival"),
                                        ([*ROUTE, "--recovery", "2"], "--recovery"),
                                        ([*ROUTE, "--time-weight", "nan"], "--time-weight")])
def test_drive_refuses_nonsense_with_the_flag_named(argv, flag, capsys, tmp_path):
    """One line naming the flag, exit 2, nothing written: before any build."""
    from symtrain.cli import main
    assert main(["drive", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out").exists()


@requires_cc
def test_a_horizon_result_saves_plots_and_loads_back(tmp_path):
    """problem -> method -> result: ``solve`` returns the plan with its exact playback and
    the problem's figures; the folder it saves (commands, trajectory, summary, plot) loads
    back with the same arrays, summary and report."""
    import hostile
    from symtrain.ocp.driving_result import DrivingSolution
    train, cat = build(hostile.BASE)
    sol = DrivingProblem(train, cat, horizon=2.0, tension_max=150e3,
                         compression_max=300e3).solve(SingleShooting(intervals=2, steps=67))
    assert sol.exact["F"].shape[0] == 2 * 67 + 1 and sol.problem["tension_max_N"] == 150e3
    folder = sol.save(tmp_path / "drive")
    assert sorted(p.name for p in folder.iterdir()) == [".symtrain", "commands.csv", "drive.png", "summary.json",
                                                        "trajectory.npz"]
    back = DrivingSolution.load(folder)
    for name in ("t", "u", "v_lead", "x_lead", "F_max", "F_min"):
        assert np.array_equal(getattr(back, name), getattr(sol, name)), name
    for k, v in sol.exact.items():
        assert np.array_equal(back.exact[k], v), k
    assert back.summary() == sol.summary() and back.report() == sol.report() and back.groups == sol.groups
    assert len(repr(back).splitlines()) == 1 and len(repr(back)) < 300
