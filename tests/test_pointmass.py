"""The point-mass reference solver (symtrain.ocp.pointmass): its direct transcription
against the closed form derived by hand from the minimum principle (level track,
R = a + b v, constant traction and brake, no recovery), energy monotone in the run time,
the recovery ordering, grades and speed limits, and the fit of a symtrain train from its
simulator."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from symtrain.ocp.pointmass import (Curve, PointMassProblem, closed_form_level, fit_from_train, level_segment,
                                    solve, steps)

from factories import build, train_dict

# about a locomotive and nine loaded wagons (the resistance barely rises with speed: the hold
# and its end are weakly determined, the energy is not)
FREIGHT = dict(m=8.1e5, a=1.36e4, b=22.5, F=2.8e5, B=1.5e5)
# a resistance that rises steeply with speed: the hold speed and the braking speed matter
STEEP = dict(m=5e5, a=5e3, b=500.0, F=2e5, B=1.5e5)


def problem(c, D, T, **kw):
    kw.setdefault("free_brake", c["B"])
    return PointMassProblem(mass=c["m"], distance=D, time=T, davis=(c["a"], c["b"], 0.0), traction=c["F"], **kw)


def closed(c, D, T):
    return closed_form_level(c["m"], c["a"], c["b"], c["F"], c["B"], D, T)


def switch_points(sol):
    """End of full traction, start of the coast, start of braking [m], and the mean speed of
    the hold [m/s] (nan without one); runs shorter than 0.5 % of the distance (the one or
    two intervals with an intermediate force at a switch) are left out."""
    D = sol.s[-1]
    segs = [g for g in sol.segments() if g["s1"] - g["s0"] > 0.005 * D]
    first = lambda name: next(g for g in segs if g["regime"] == name)  # noqa: E731
    brake = [g for g in segs if g["regime"] == "free_brake"]
    cruise = sol.regime == 1
    return (first("max_traction")["s1"], first("coast")["s0"], brake[-1]["s0"] if brake else D,
            float(np.mean(sol.v[:-1][cruise])) if cruise.sum() > 0.05 * len(cruise) else math.nan)


@pytest.mark.parametrize("c, T", [(FREIGHT, 600.0), (STEEP, 700.0)])
def test_the_closed_form_runs_the_distance_in_the_time(c, T):
    """The closed form's phases integrated numerically (m dv/dt = u - a - b v): at rest at
    D at T, with the energy F s_MA + (a + b V) L_h."""
    D = 5000.0 if c is FREIGHT else 8000.0
    cf = closed(c, D, T)
    m, a, b = c["m"], c["a"], c["b"]

    def phase(u, y0, t0, v_end):
        ev = lambda t, y: y[1] - v_end  # noqa: E731
        ev.terminal = True
        r = solve_ivp(lambda t, y: [y[1], (u - a - b * y[1]) / m, max(u, 0.0) * y[1]], [t0, t0 + 1e5], y0,
                      events=ev, rtol=1e-11, atol=1e-9)
        return r.y[:, -1], r.t[-1]
    y, t = phase(c["F"], [0.0, 0.0, 0.0], 0.0, cf["V"])
    assert t == pytest.approx(cf["t_ma"], rel=1e-8) and y[0] == pytest.approx(cf["s_ma"], rel=1e-8)
    L = cf["hold_length"]
    y, t = [y[0] + L, y[1], y[2] + (a + b * cf["V"]) * L], t + L / cf["V"]
    y, t = phase(0.0, y, t, cf["W"])
    assert y[0] == pytest.approx(cf["s_brake"], rel=1e-8)
    y, t = phase(-c["B"], y, t, 0.0)
    assert t == pytest.approx(T, rel=1e-8) and y[0] == pytest.approx(D, rel=1e-8)
    assert y[2] == pytest.approx(cf["energy"], rel=1e-8)
    # the braking speed of a hold: theta(W) = 0, W = b V^2 / (a + 2 b V)
    if cf["structure"] == "MA-H-C-MB":
        assert cf["W"] == pytest.approx(b * cf["V"] ** 2 / (a + 2 * b * cf["V"]))


@pytest.mark.parametrize("c, D, T, structure", [
    (FREIGHT, 5000.0, 600.0, "MA-C-MB"),          # no time for a hold: coast from the peak
    (FREIGHT, 5000.0, 420.0, "MA-C-MB"),
    (STEEP, 8000.0, 500.0, "MA-C-MB"),
    (STEEP, 8000.0, 700.0, "MA-H-C-MB"),          # full traction, hold, coast, brake
])
def test_the_transcription_finds_the_closed_form(c, D, T, structure):
    cf = closed(c, D, T)
    assert cf["structure"] == structure
    sol = solve(problem(c, D, T), n=1000)
    assert sol.success, sol.status
    assert sol.t[-1] == pytest.approx(T, rel=1e-9) and sol.v[0] == 0 and sol.v[-1] == 0
    assert sol.energy == pytest.approx(cf["energy"], rel=5e-3)
    assert sol.energy == pytest.approx(cf["energy"], rel=1e-4)        # what it does (at n = 1000)
    assert sol.energy_ed == 0 and sol.energy_free > 0
    s_ma, s_coast, s_brake, V = switch_points(sol)
    assert s_ma == pytest.approx(cf["s_ma"], abs=0.002 * D)
    assert s_brake == pytest.approx(cf["s_brake"], abs=0.002 * D)
    if structure == "MA-H-C-MB":
        assert V == pytest.approx(cf["V"], rel=0.01)
        assert s_coast == pytest.approx(cf["s_hold"], abs=0.01 * D)
    else:
        assert math.isnan(V) and s_coast == pytest.approx(cf["s_ma"], abs=0.002 * D)
        assert sol.v.max() == pytest.approx(cf["V"], rel=2e-3)


def test_energy_falls_as_the_run_time_grows():
    Ts = [450.0, 500.0, 600.0, 800.0, 1000.0]
    E = []
    for T in Ts:
        sol = solve(problem(FREIGHT, 5000.0, T), n=400)
        assert sol.success
        assert sol.energy == pytest.approx(closed(FREIGHT, 5000.0, T)["energy"], rel=5e-3)
        E.append(sol.energy)
    assert np.all(np.diff(E) < 0), E
    # a hold only when time allows (here from about 790 s)
    assert [closed(FREIGHT, 5000.0, T)["structure"] for T in Ts] == ["MA-C-MB"] * 3 + ["MA-H-C-MB"] * 2


def test_recovered_braking_lowers_the_energy_and_is_used_more():
    """An ED brake (150 kN, fading below 10 km/h) with the free brake unbounded: at
    recovery 0 it is worth nothing (the optimum is that without it), at 0.7 and 1 the run
    brakes more with it and uses less energy; with everything returned there is no coast."""
    ed = Curve([0.0, 0.83, 2.78], [0.0, 0.0, 150e3])
    base = dict(free_brake=math.inf, ed_brake=ed)
    sols = {eta: solve(problem(FREIGHT, 5000.0, 600.0, recovery=eta, **base), n=800) for eta in (0.0, 0.7, 1.0)}
    assert all(s.success for s in sols.values())
    without = solve(problem(FREIGHT, 5000.0, 600.0, free_brake=math.inf), n=800)
    assert sols[0.0].energy == pytest.approx(without.energy, rel=1e-4)
    assert sols[0.0].energy > sols[0.7].energy > sols[1.0].energy
    assert sols[0.0].energy_ed < sols[0.7].energy_ed < sols[1.0].energy_ed
    assert sols[1.0].fractions_distance["coast"] < 0.01 < sols[0.7].fractions_distance["coast"]
    for eta, s in sols.items():
        assert s.energy == pytest.approx(s.energy_traction - eta * s.energy_ed)


def test_a_uniform_grade_is_more_resistance_and_a_speed_limit_is_held():
    """G = 5 kN everywhere is the level problem with a + 5 kN; a 45 km/h limit (below the
    free optimum's 48 km/h) is kept at every node and the run holds it."""
    G0 = 5e3
    up = solve(problem(FREIGHT, 5000.0, 600.0, grade=((0.0, G0), (5000.0, G0))), n=600)
    same = solve(problem(dict(FREIGHT, a=FREIGHT["a"] + G0), 5000.0, 600.0), n=600)
    assert up.energy == pytest.approx(same.energy, rel=1e-6)
    # a step table: 5 kN over the first half only lies between level and uniform
    half = solve(problem(FREIGHT, 5000.0, 600.0, grade=steps([(0.0, G0), (2500.0, 0.0)])), n=600)
    level = solve(problem(FREIGHT, 5000.0, 600.0), n=600)
    assert level.energy < half.energy < up.energy
    lim = 45 / 3.6
    held = solve(problem(FREIGHT, 5000.0, 600.0, speed_limit=((0.0, lim),)), n=600)
    assert held.success and held.v.max() <= lim * (1 + 1e-6)
    assert held.fractions_distance["cruise"] > 0.05 and held.energy > level.energy


def test_curves():
    c = Curve.power_limited(280e3, 6e6, v_top=40.0)
    v = np.linspace(0.0, 40.0, 801)
    exact = np.minimum(280e3, 6e6 / np.maximum(v, 1e-9))
    assert np.max(np.abs(c(v) - exact) / exact) < 0.03 ** 2 / 4 * 1.01
    s = Curve.sampled(v, exact, tol=50.0)
    assert np.max(np.abs(s(v) - exact)) <= 50.0 and len(s.v) < 60
    assert level_segment(1e5, 1e3, 0.0, 2e3, 0.0, 10.0) == pytest.approx((1000.0, 5000.0))


def test_fit_from_the_simulator_recovers_the_train_data():
    """A locomotive and three loaded wagons on the simulator: the fitted effective mass,
    Davis terms and curves against the catalogue's numbers for these vehicles, by hand."""
    from symtrain.components.vehicle import G, RHO_AIR
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 3}],
                   manoeuvre={"kind": "start"}, simulation={"step": "5 ms", "duration": "10 s", "output_step": "0.5 s"})
    train, cat = build(d)
    fit = fit_from_train(train, cat)
    loco, wagon = train.vehicles[0].type.params, train.vehicles[1].type.params
    mw = wagon["tare"] + 0.8 * wagon["capacity"]
    A = loco["davis_a"] * loco["mass"] * G + 3 * (wagon["davis_a"] * mw * G + wagon["davis_a_axle"] * wagon["axles"])
    B = wagon["davis_b"] * (loco["mass"] + 3 * mw) * G
    C = 0.5 * RHO_AIR * (loco["drag_area_loaded"] + 3 * (wagon["drag_area_empty"] + 0.8 * (
        wagon["drag_area_loaded"] - wagon["drag_area_empty"])))
    lam = wagon["rotating_mass_factor_empty"] + 0.8 * (wagon["rotating_mass_factor_loaded"]
                                                       - wagon["rotating_mass_factor_empty"])
    J = loco["wheelset_inertia"] + loco["gear_ratio"] ** 2 * loco["rotor_inertia"]
    m_eq = loco["mass"] * (1 + loco["rotating_mass_factor"]) + 4 * J / (loco["wheel_diameter"] / 2) ** 2 \
        + 3 * mw * (1 + lam)
    a, b, c = fit.davis
    assert fit.mass == pytest.approx(m_eq, rel=1e-3)
    assert a == pytest.approx(A, rel=2e-3) and c == pytest.approx(C, rel=1e-2) and b == pytest.approx(B, rel=0.1)
    assert fit.traction(5.0) == pytest.approx(280e3) and fit.traction(30.0) == pytest.approx(200e3, rel=1e-3)
    assert fit.ed_brake(0.5) == 0.0 and fit.ed_brake(10.0) == pytest.approx(150e3)
    R0, vs = fit.start_resistance
    assert R0 == pytest.approx(3e-3 * train.mass * G, rel=0.02) and vs == pytest.approx(1.5, rel=0.02)
    assert fit.diagnostics["traction_run_vs_curve_max_N"] < 500.0
