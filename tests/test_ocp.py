"""Optimal driving with an in-train force limit: the limit binds and the train's
acceleration is the one that force allows (derived by hand)."""
import numpy as np
import pytest

from symtrain.ocp import DrivingProblem

from factories import NO_RESISTANCE, build, train_dict


def test_tension_limit_sets_the_acceleration():
    vt = {"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)},
          "FreeLoco": {"base": "E402B", "params": dict(NO_RESISTANCE)}}
    ct = {"damped": {"base": "simple", "params": {"pretension": "100 kN", "drawgear_damping": "1500 kN.s/m"}}}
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
