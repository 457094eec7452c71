"""The route planner (symtrain.ocp.route.quasi_static, ``symtrain drive --arrival``) against
an optimum known in closed form (Pontryagin: symtrain.ocp.pointmass.closed_form_level).

The case is one where the closed form is the planner's own problem but for the planner's
extra constraints: a locomotive and three loaded wagons whose resistance is exactly
``a + b v`` (no aerodynamic term, no starting resistance), level straight track, a line speed
that never binds, coupler force limits far above the run's, recovery 0, 3 km rest to rest in
500 s.  Two of the locomotive's catalogue data are overridden so that the closed form's
assumptions hold and its structure can be seen through the planner's command rate limit
(0.05 /s, 20 s from coasting to full effort):

* ``max_tractive_effort`` 100 kN (catalogue 280 kN): full traction then lasts about 40 s
  (at 280 kN about 14 s: the rate-limited command never reached full effort), and the
  power limit 6 MW / 100 kN = 60 m/s is far above the run (constant ``F``);
* the ED brake's fade from 0.1 to 1 km/h (catalogue 3 to 10 km/h): the closed form brakes
  at full effort down to rest; with the catalogue fade the ED brake alone cannot stop the
  train (the last 3 km/h are a coast at 0.015 m/s^2, ~1 min): the point-mass optimum with
  that fade, ED-only braking, is 8.2 % above the closed form on this case and the planner
  10.8 % (33 % and 44 % on 2 km in 300 s with the catalogue's 280 kN): no bound worth testing.

``m``, ``a``, ``b``, ``F``, ``B`` are the planner's own, from the packed runtime data (the
equivalent mass as the plan's node function has it: each vehicle's ``1 / inv_m_eq`` plus
the locomotive's four wheelsets with their motors through the gear, ``4 J_eq / r^2``),
checked against the catalogue by hand and against the plan's quasi-static acceleration.

Measured (2 cores): closed form 19.249 MJ (MA-C-MB, peak 9.73 m/s, no hold); the point-mass
optimum with the planner's braking (ED only, this fade) 19.312 MJ (+0.33 %); the planner's
exact playback 19.598 MJ (+1.81 %; +2.03 % at the default 5 ms playback step), peak
9.55 m/s, in about 10 s.  What is left is the command's ramp: 20 s from 0 to full (the
rate limit) costs the run ~10 s, and the closed form at 490 s is +1.2 %, the point mass
+1.55 %; with rate_max = 1 (a 10 s ramp, one knot interval) the planner is at +1.39 %, with
4 s knots too at +0.62 % (not the defaults; not tested here).
"""
import numpy as np
import pytest

from symtrain.ocp.pointmass import Curve, PointMassProblem, closed_form_level, solve
from symtrain.ocp.route import QuasiStaticCorrection, RouteProblem, quasi_static, quasi_static_forces

from factories import build, train_dict

D, T = 3000.0, 500.0          # [m], [s]
WAGONS = 3
LINEAR = {"drag_area_loaded": "0 m2", "drag_area_empty": "0 m2", "start_resistance": 0}
LOCO = dict(LINEAR, max_tractive_effort="100 kN", ed_fade_low="0.1 km/h", ed_fade_high="1 km/h")


def linear_train():
    vt = {"LinearE402B": {"base": "E402B", "params": LOCO}, "LinearSgmmns": {"base": "Sgmmns", "params": LINEAR}}
    d = train_dict([{"type": "LinearE402B", "role": "lead"},
                    {"type": "LinearSgmmns", "payload": "100 %", "count": WAGONS}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "10 s"}, vehicle_types=vt,
                   track={"speed_limits": [{"from": "-1 km", "value": "80 km/h"}]})
    return build(d)


def planner_point_mass(train, cat):
    """(m, a, b, F, B, (v_fade_low, v_fade_high), (P_tr, P_ed)) of the train as the route
    plan models it, from the packed runtime data (the smooth train the plan uses)."""
    import casadi as ca

    from symtrain.components.locomotive import N_AXLES, Locomotive
    from symtrain.components.vehicle import Vehicle
    from symtrain.model import model_for, pack
    from symtrain.ocp.sensitivity import smooth_train
    tr = smooth_train(train)
    model = model_for(tr.structure())
    _, P = pack(model, tr, cat)
    q = dict(zip(Vehicle.RUNTIME, np.array(model.params.sym(ca.DM(P), "veh"))))
    ql = dict(zip(Locomotive.RUNTIME, np.array(model.params.sym(ca.DM(P), "loco"))))
    assert np.all(q["C_run"] == 0) and np.all(q["R_start"] == 0)            # R = a + b v exactly
    m = float(np.sum(1.0 / q["inv_m_eq"]) + np.sum(N_AXLES * ql["J_eq"] / ql["r"] ** 2))
    return (m, float(np.sum(q["A_run"])), float(np.sum(q["B_run"])), float(np.sum(ql["F_max"])),
            float(np.sum(ql["F_ed"])), (float(ql["v_ed1"][0]), float(ql["v_ed2"][0])),
            (float(ql["P_max"][0] / ql["F_max"][0]), float(ql["P_ed"][0] / ql["F_ed"][0])))


def test_the_route_plan_reaches_the_closed_form_optimum():
    train, cat = linear_train()
    m, a, b, F, B, (v1, v2), (v_tr, v_ed) = planner_point_mass(train, cat)
    # the same numbers by hand from the catalogue (E402B: 89 t, 1.03, four wheelsets of
    # 150 kg m^2 and rotors of 50 kg m^2 through 91/23 on 1250 mm wheels; Sgmmns loaded: 90 t,
    # 1.04; Davis A 1.5 / 1.2 per mille + 120 N per wagon axle, B 3e-6 s/m of the weight)
    from symtrain.components.vehicle import G
    loco, wagon = train.vehicles[0].type.params, train.vehicles[1].type.params
    J = loco["wheelset_inertia"] + loco["gear_ratio"] ** 2 * loco["rotor_inertia"]
    mw = wagon["tare"] + wagon["capacity"]
    m_hand = (loco["mass"] * (1 + loco["rotating_mass_factor"]) + 4 * J / (loco["wheel_diameter"] / 2) ** 2
              + WAGONS * mw * (1 + wagon["rotating_mass_factor_loaded"]))
    a_hand = loco["davis_a"] * loco["mass"] * G + WAGONS * (wagon["davis_a"] * mw * G
                                                            + wagon["davis_a_axle"] * wagon["axles"])
    b_hand = (loco["davis_b"] * loco["mass"] + WAGONS * wagon["davis_b"] * mw) * G
    assert (m, a, b) == pytest.approx((m_hand, a_hand, b_hand), rel=1e-12)
    assert m == pytest.approx(382022.8, abs=0.1) and a == pytest.approx(5926.54, abs=0.01)
    assert (F, B) == (100e3, 150e3)
    # ... and they are the plan's model: its quasi-static acceleration at 6 m/s in full
    # traction, in full ED braking and coasting (the plan's smooth demand has ramp(0) = 5e-4 of
    # each effort at u = 0: 5e-4 (F - B) = -25 N coasting, 0.4 % of a; the playback's is exact)
    x = train.track.head_position + 100.0
    for u, force, tol in ((1.0, F, 1e-5), (-1.0, -B, 1e-5), (0.0, 0.0, 6e-4 * (F + B))):
        qs = quasi_static_forces(train, cat, x, 6.0, u)
        assert qs["a"] * m == pytest.approx(force - a - b * 6.0, rel=1e-5, abs=tol)

    cf = closed_form_level(m, a, b, F, B, D, T)
    assert cf["structure"] == "MA-C-MB"                   # full traction, coast, full brake: no hold
    V = cf["V"]
    assert v_tr > 2 * V and v_ed > 2 * V                  # both efforts constant over the run ...
    assert v2 < 0.15 * cf["W"]                            # ... the ED brake down to near rest

    # the point-mass optimum with the planner's braking (ED only, with its fade): what the
    # ED-only braking costs, without the command rate limit
    ed = Curve([0.0, v1, v2], [0.0, 0.0, B])
    pm = solve(PointMassProblem(mass=m, distance=D, time=T, davis=(a, b, 0.0), traction=F, ed_brake=ed,
                                free_brake=0.0), n=1000)
    assert pm.success, pm.status
    assert cf["energy"] * (1 - 1e-4) <= pm.energy <= 1.005 * cf["energy"]

    # the planner, its defaults (knots every 10 s, 240 nodes, rate 0.05 /s, w_du 1e-3)
    prob = RouteProblem(train, cat, distance=D, arrival=T, tension_max=2e6, compression_max=2e6, recovery=0.0)
    sol = quasi_static(prob, method=QuasiStaticCorrection(step=10e-3))
    assert sol.success, sol.history
    pb = sol.playback
    E = pb["energy"]
    assert E == pytest.approx(pb["energy_traction"], rel=1e-12)       # recovery 0: traction alone
    # the closed form is a lower bound (the planner has more constraints: the command rate,
    # ED-only braking with a fade); the planner is within 3 % of it (measured +1.8 %)
    assert E >= cf["energy"] * (1 - 2e-3)
    assert E >= pm.energy * (1 - 2e-3)
    assert E <= 1.03 * cf["energy"], (E, cf["energy"])
    # the structure: full effort early, a long coast, braking at the end
    u, tk = sol.u[:, 0], sol.t_knots
    assert np.any((u >= 0.999) & (tk <= T / 4))
    coast = np.abs(u) <= 0.01
    assert np.all(coast[(tk >= T / 4) & (tk <= 0.9 * T)]) and coast.mean() >= 0.8
    assert np.all(u[tk < 0.9 * T] >= -0.01)                           # no braking before the end ...
    assert u[-1] < -0.5                                                # ... and braking there
    assert pb["v_lead"].max() == pytest.approx(V, rel=0.03)           # measured -1.8 %
    assert pb["v_lead"][-1] < 0.2 and pb["x_lead"][-1] - pb["x_lead"][0] == pytest.approx(D, rel=2e-3)


def test_a_timetable_window_against_the_point_mass_optimum_with_the_same_window():
    """The head may pass 1000 m no earlier than 150 s (a departure time; the unconstrained
    optimum passes it at 129 s): the planner with that window against the point-mass optimum
    with the same window (its own code: a grid node at 1000 m, its time bounded), both with
    the planner's braking.  Measured: point mass 19.87 MJ (+2.9 % on the free run), planner
    19.91 MJ (+0.2 %), the exact run passing at 150.4 s."""
    from symtrain.ocp.route import passing_times
    train, cat = linear_train()
    m, a, b, F, B, (v1, v2), _ = planner_point_mass(train, cat)
    ed = Curve([0.0, v1, v2], [0.0, 0.0, B])
    window = (1000.0, 150.0, T)
    base = dict(mass=m, distance=D, time=T, davis=(a, b, 0.0), traction=F, ed_brake=ed, free_brake=0.0)
    free, pm = solve(PointMassProblem(**base), n=500), solve(PointMassProblem(**base, windows=(window,)), n=500)
    assert free.success and pm.success, (free.status, pm.status)
    assert np.interp(1000.0, free.s, free.t) < 135.0           # the window binds ...
    assert np.interp(1000.0, pm.s, pm.t) == pytest.approx(150.0, abs=1e-3)
    assert pm.energy > 1.01 * free.energy                      # ... and costs energy
    prob = RouteProblem(train, cat, distance=D, arrival=T, tension_max=2e6, compression_max=2e6, recovery=0.0,
                        windows=(window,))
    sol = quasi_static(prob, method=QuasiStaticCorrection(step=10e-3))
    assert sol.success, sol.history
    pb = sol.playback
    plan_pass = passing_times(sol.t, sol.s - sol.s[0], [1000.0])[0]
    exact_pass = passing_times(pb["t"], pb["x_lead"] - pb["x_lead"][0], [1000.0])[0]
    assert plan_pass >= 150.0 - 1e-3
    assert exact_pass >= 150.0 - QuasiStaticCorrection.tolerance * T            # the playback keeps it within the tolerance
    assert sol.history[-1]["exact_window_pass_s"] == [exact_pass]
    E = pb["energy"]
    assert pm.energy * (1 - 2e-3) <= E <= 1.03 * pm.energy, (E, pm.energy)


def test_an_intermediate_stop_against_the_point_mass_optimum_of_its_legs():
    """3 km with a stop at 1500 m: arrive there at 260 s, depart at 290 s, arrive at the end
    at 550 s.  At rest at the stop nothing but the couplers' rest state links the legs, so
    the optimum is the two legs' (1500 m in 260 s each) point-mass optima added; the planner
    (leg by leg, one exact playback of the whole timetable) against that sum, and the exact
    run standing at the stop through the dwell."""
    train, cat = linear_train()
    m, a, b, F, B, (v1, v2), _ = planner_point_mass(train, cat)
    ed = Curve([0.0, v1, v2], [0.0, 0.0, B])
    pm = solve(PointMassProblem(mass=m, distance=D / 2, time=260.0, davis=(a, b, 0.0), traction=F, ed_brake=ed,
                                free_brake=0.0), n=1000)
    assert pm.success, pm.status
    # the command rate 1 /s (the default 0.05 /s, 20 s from coasting to full effort, costs a
    # 260 s leg +5.9 % against this point mass, which has no rate limit: measured)
    prob = RouteProblem(train, cat, distance=D, arrival=550.0, tension_max=2e6, compression_max=2e6, recovery=0.0,
                        rate_max=1.0, stops=((D / 2, 260.0, 290.0),))
    legs = prob.legs()
    assert [(leg.distance, leg.arrival, t0, x0) for leg, t0, x0 in legs] == [(1500.0, 260.0, 0.0, 0.0),
                                                                             (1500.0, 260.0, 290.0, 1500.0)]
    sol = quasi_static(prob, method=QuasiStaticCorrection(step=10e-3))
    assert sol.success, sol.history[-1]
    pb, last = sol.playback, sol.history[-1]
    E = pb["energy"]
    assert 2 * pm.energy * (1 - 2e-3) <= E <= 1.03 * 2 * pm.energy, (E, 2 * pm.energy)
    # each leg is planned from the state the exact run leaves at its start (the stop, the
    # dwell): the whole run is the legs' own playbacks end to end
    assert E == pytest.approx(sum(last["leg_exact_energy_J"]), rel=1e-6)
    x = pb["x_lead"] - pb["x_lead"][0]
    dwell = (pb["t"] >= 260.0 + 15.0) & (pb["t"] <= 290.0)
    assert np.all(np.abs(x[dwell] - D / 2) <= 5.0), (x[dwell].min(), x[dwell].max())
    assert np.all(np.abs(pb["v_lead"][dwell]) <= 0.05)
    assert np.all(pb["u"][:, dwell] == 0.0)                    # the controller at zero at the stop
    assert last["exact_stop_m"][0] == pytest.approx(D / 2, abs=5.0)
    assert abs(x[-1] - D) < 1.0 and pb["v_lead"][-1] < 0.2
    assert sol.t_knots[-1] == pytest.approx(550.0)
    assert np.all(np.diff(sol.t_knots) > 0)


@pytest.mark.parametrize("stops, field", [(((4000.0, 100.0, 120.0),), "position"),
                                          (((1000.0, 120.0, 100.0),), "departure"),
                                          (((1000.0, 100.0, 120.0), (900.0, 200.0, 220.0)), "stop 2"),
                                          (((1000.0, 10.0, 20.0),), "leg 1"),
                                          (((1000.0, float("nan"), 20.0),), "finite")])
def test_stops_refused_with_the_stop_named(stops, field):
    train, cat = linear_train()
    with pytest.raises(ValueError, match=field):
        RouteProblem(train, cat, distance=D, arrival=T, stops=stops)
