"""Driving a route (symtrain.ocp.route): the quasi-static model is the slow limit of the
dynamic one, and a route plan with a binding force limit is reproduced by the exact
playback within 2 % (the PID driver on a timetable of the same route sets the limit: 80 %
of its peak)."""
import numpy as np
import pytest

from symtrain.ocp.route import RouteProblem, pid_reference, quasi_static, quasi_static_forces
from symtrain.simulation.simulator import Simulator

from factories import build, train_dict

TRACK = {"gradient": [{"from": "-1 km", "value": "0 ‰"}, {"from": "600 m", "value": "6 ‰"}],
         "speed_limits": [{"from": "-1 km", "value": "50 km/h"}]}


def test_quasi_static_forces_are_the_slow_limit_of_the_dynamics():
    """A slow command ramp from a running start, the train straddling a gradient change:
    the exact model's coupler forces equal the quasi-static ones (every vehicle at the same
    speed, each with its own resistance and gradient force) within 1 % of the peak."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 6}],
                   manoeuvre={"kind": "custom", "initial_speed": "8 m/s",
                              "profile": [{"t": "0 s", "command": 0.1}, {"t": "100 s", "command": 0.6}]},
                   simulation={"step": "5 ms", "duration": "100 s", "output_step": "0.5 s"}, track=TRACK)
    train, cat = build(d)
    res = Simulator(train, cat).run()
    lead = int(train.lead)
    x_head = res["x"][:, lead]
    k = int(np.argmax(x_head > 640.0))        # the gradient change is under the train
    assert 0 < k < len(res.t) - 1
    qs = quasi_static_forces(train, cat, x_head[k], res["v"][k, lead], res["u"][k, 0])
    F = res["F"][k]
    assert np.max(np.abs(F)) > 50e3
    np.testing.assert_allclose(F, qs["F"], atol=0.01 * np.max(np.abs(F)))
    assert qs["a"] == pytest.approx(np.gradient(res["v"][:, lead], res.t)[k], abs=2e-3)


def test_route_plan_with_binding_tension_limit_is_reproduced_by_the_exact_playback():
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 7}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "10 s"}, track=TRACK)
    train, cat = build(d)
    L, T = 1500.0, 300.0
    base = RouteProblem(train, cat, distance=L, arrival=T, knots=12, nodes=96, step=10e-3)
    pid = pid_reference(base)
    lim = 0.8 * pid["F"].max()
    prob = RouteProblem(train, cat, distance=L, arrival=T, knots=12, nodes=96, step=10e-3,
                        tension_max=lim, compression_max=300e3)
    sol = quasi_static(prob)
    assert sol.success, sol.history
    last, pb = sol.history[-1], sol.playback
    assert last["plan_tension_N"] == pytest.approx(lim, rel=0.02)                  # binding
    assert pb["F"].max() <= 1.02 * lim                                             # respected by the exact run
    ag = sol.agreement
    assert ag["tension"] < 0.02 and ag["compression"] < 0.02 and ag["arrival"] < 0.02
    assert last["exact_distance_m"] == pytest.approx(L, rel=0.02)
    assert pb["v_lead"][-1] < 0.2                                                  # stopped
    assert np.all(pb["v_lead"] <= 50 / 3.6 * 1.02)                                 # line speed


def test_a_time_weight_trades_energy_for_an_earlier_arrival():
    """With a weight on the run time the arrival time becomes the latest: the plan arrives
    earlier, uses more energy, and still stops at the target within the limits (exact
    playback)."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 7}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "10 s"}, track=TRACK)
    train, cat = build(d)
    L, T = 1500.0, 300.0
    kw = dict(distance=L, arrival=T, knots=12, nodes=96, step=10e-3, tension_max=150e3, compression_max=150e3)
    on_time = quasi_static(RouteProblem(train, cat, **kw))
    fast = quasi_static(RouteProblem(train, cat, time_weight=5.0, **kw))
    assert on_time.success and fast.success, fast.history
    assert on_time.t[-1] == pytest.approx(T)
    assert fast.t[-1] < 0.95 * T                                                   # earlier
    assert fast.playback["energy"] > on_time.playback["energy"]                    # at an energy cost
    last = fast.history[-1]
    assert last["exact_distance_m"] == pytest.approx(L, rel=0.02) and fast.playback["v_lead"][-1] < 0.2
    assert fast.playback["F"].max() <= 1.02 * 150e3 and np.all(fast.playback["v_lead"] <= 50 / 3.6 * 1.02)
