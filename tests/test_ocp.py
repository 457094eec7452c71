"""Optimal driving with an in-train force limit: the limit binds and the train's
acceleration is the one that force allows (derived by hand)."""
import numpy as np
import pytest

from symtrain.ocp import DrivingProblem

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
    prob = DrivingProblem(train, cat, horizon=8.0, intervals=8, steps=100, tension_max=F_lim,
                          compression_max=200e3, w_u=1e-4, w_du=1e-4)
    sol = prob.solve()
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
    from symtrain.ocp.driving import playback
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "50 %", "count": 19}],
                   manoeuvre={"kind": "start", "acceleration": "0.1 m/s2"},
                   simulation={"step": "10 ms", "duration": "20 s", "output_step": "0.1 s"})
    train, cat = build(d)
    F_lim = 150e3
    prob = DrivingProblem(train, cat, horizon=20.0, intervals=5, steps=267, tension_max=F_lim,
                          compression_max=300e3)
    sol = prob.solve()
    assert sol.success, sol.status
    assert sol.F_max.max() <= F_lim * 1.001 and sol.F_max.max() >= 0.97 * F_lim     # binding
    exact = playback(prob, sol.u.T)
    assert exact["F"].max() == pytest.approx(sol.F_max.max(), rel=0.02)
    assert exact["F"].max() <= 1.02 * F_lim
    assert exact["v_lead"][-1] == pytest.approx(sol.v_lead[-1], rel=0.02)
    moved = exact["x_lead"][-1] - exact["x_lead"][0]
    assert moved == pytest.approx(sol.x_lead[-1] - sol.x_lead[0], rel=0.02) and moved > 5.0
