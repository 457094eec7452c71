"""Driving a route (symtrain.ocp.route): the quasi-static model is the slow limit of the
dynamic one, and a route plan with a binding force limit is reproduced by the exact
playback within 2 % (the PID driver on a timetable of the same route sets the limit: 80 %
of its peak)."""
import numpy as np
import pytest

from symtrain.ocp.route import QuasiStaticCorrection, RouteProblem, pid_reference, quasi_static, quasi_static_forces
from symtrain.simulation.simulator import Simulator

from conftest import requires_cc
from factories import build, train_dict

# the tests' method: 12 command knots, 96 collocation segments, a 10 ms playback
FAST = QuasiStaticCorrection(knots=12, nodes=96, step=10e-3)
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
    base = RouteProblem(train, cat, distance=L, arrival=T)
    pid = pid_reference(base, step=FAST.step)
    lim = 0.8 * pid["F"].max()
    prob = RouteProblem(train, cat, distance=L, arrival=T, tension_max=lim, compression_max=300e3)
    sol = quasi_static(prob, method=FAST)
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
    kw = dict(distance=L, arrival=T, tension_max=150e3, compression_max=150e3)
    on_time = quasi_static(RouteProblem(train, cat, **kw), method=FAST)
    fast = quasi_static(RouteProblem(train, cat, time_weight=5.0, **kw), method=FAST)
    assert on_time.success and fast.success, fast.history
    assert on_time.t[-1] == pytest.approx(T)
    assert fast.t[-1] < 0.95 * T                                                   # earlier
    assert fast.playback["energy"] > on_time.playback["energy"]                    # at an energy cost
    last = fast.history[-1]
    assert last["exact_distance_m"] == pytest.approx(L, rel=0.02) and fast.playback["v_lead"][-1] < 0.2
    assert fast.playback["F"].max() <= 1.02 * 150e3 and np.all(fast.playback["v_lead"] <= 50 / 3.6 * 1.02)


DOWNHILL = {"gradient": [{"from": "-1 km", "value": "0 ‰"}, {"from": "300 m", "value": "-20 ‰"}],
            "speed_limits": [{"from": "-1 km", "value": "50 km/h"}]}


def test_the_plans_cylinder_pressures_follow_the_simulated_brake():
    """The plan's air-brake law (delayed steps through the pipe and cylinder lags) against
    the simulator's empirical brake for a graduated application, a further step and a
    partial release: the same cylinder pressures within 1 % of a full application."""
    import casadi as ca
    import dataclasses

    from symtrain.components.vehicle import Vehicle
    from symtrain.model import model_for, pack
    from symtrain.ocp.route import air_pressures, air_responses, route_train
    from symtrain.ocp.sensitivity import smooth_train
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 7}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "200 s", "output_step": "1 s"})
    train, cat = build(d)
    prob = RouteProblem(train, cat, distance=1500.0, arrival=300.0, air_brake=True)
    full = cat.brake["full_service_reduction"]
    t_ev, level = np.array([0.0, 20.0, 60.0, 100.0]), np.array([0.0, 0.33, 0.8, 0.1])
    tr = route_train(prob, t_ev, level * full)
    tr = dataclasses.replace(tr, manoeuvre=dataclasses.replace(tr.manoeuvre, pid=False, profile=((0.0, 0.0, 0.0),)))
    res = Simulator(tr, cat).run()
    trs = smooth_train(tr)
    model = model_for(trs.structure())
    _, P = pack(model, trs, cat)
    veh = np.array(model.params.sym(ca.DM(P), "veh"))
    q = {k: ca.DM(veh[i:i + 1, :]) for i, k in enumerate(Vehicle.RUNTIME)}
    n = len(t_ev)
    p_full = 3.8e5
    for t in (25.0, 40.0, 70.0, 90.0, 110.0, 150.0, 199.0):
        m = int(np.searchsorted(t_ev, t, side="right"))          # steps so far
        levels = np.concatenate([np.zeros(n + 1 - m), level[:m]])
        ages = np.concatenate([np.zeros(n - m), t - t_ev[:m]])
        phi_fill, phi_release = air_responses(ca.DM(ages), q)
        plan = np.array(air_pressures(ca.DM(levels), phi_fill, phi_release, q, full)).ravel()
        sim = res["p_bc"][np.argmin(np.abs(res.t - t))]
        braked = sim > 0.2e5           # above the return spring's threshold (the plan rounds it)
        assert braked.any()
        np.testing.assert_allclose(plan[braked], sim[braked], atol=0.01 * p_full)


def test_the_air_brake_stops_a_train_the_ed_brake_alone_cannot_hold_within_the_compression_limit():
    """Down a 20 per mille grade with a 60 kN compression limit the locomotive's ED brake
    cannot stop the train at the target (the wagons push it): infeasible.  With the air
    brake as a decision the plan applies it (graduated, at the end of the run), and the exact
    playback stops at the target within the limits."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 7}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "10 s"}, track=DOWNHILL)
    train, cat = build(d)
    L, C = 1500.0, 60e3
    kw = dict(distance=L, arrival=300.0, tension_max=150e3, compression_max=C)
    ed_only = quasi_static(RouteProblem(train, cat, **kw), method=FAST)
    assert not ed_only.success
    sol = quasi_static(RouteProblem(train, cat, air_brake=True, **kw), method=FAST)
    assert sol.success, sol.history
    assert sol.air.max() > 0.1                                                     # applied
    pb, last, ag = sol.playback, sol.history[-1], sol.agreement
    assert ag["tension"] < 0.02 and ag["compression"] < 0.02 and ag["arrival"] < 0.02
    assert pb["F"].min() >= -1.02 * C and pb["F"].max() <= 1.02 * 150e3
    assert last["exact_distance_m"] == pytest.approx(L, rel=0.02) and pb["v_lead"][-1] < 0.2
    assert np.all(pb["v_lead"] <= 50 / 3.6 * 1.02)


def test_a_restriction_shorter_than_the_train_holds_while_any_vehicle_is_in_it():
    """By hand: vehicles 0, 50 and 100 m behind the head, 30 km/h from 20 to 60 m, 60 km/h
    elsewhere.  With the head at 90 m neither end is in the restriction but the middle
    vehicle (at 40 m) is: the limit is 30 km/h there.  Then a route plan with such a
    restriction keeps it along the whole train in the exact playback."""
    from types import SimpleNamespace

    from symtrain.ocp.route import speed_excess
    track = SimpleNamespace(speed_limits=((-1e3, 60 / 3.6), (20.0, 30 / 3.6), (60.0, 60 / 3.6)))
    off = np.array([0.0, 50.0, 100.0])
    v = 40 / 3.6
    assert speed_excess(track, [90.0], [v], off) == pytest.approx(40 / 30 - 1)
    assert speed_excess(track, [170.0], [v], off) == pytest.approx(40 / 60 - 1)   # all past it
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 7}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "10 s"},
                   track={"speed_limits": [{"from": "-1 km", "value": "50 km/h"}, {"from": "700 m", "value": "30 km/h"},
                                           {"from": "760 m", "value": "50 km/h"}]})
    train, cat = build(d)
    sol = quasi_static(RouteProblem(train, cat, distance=1500.0, arrival=300.0, tension_max=300e3,
                                    compression_max=300e3), method=FAST)
    assert sol.success, sol.history
    assert sol.agreement["speed"] <= 0.02
    x = sol.playback["x_lead"] - sol.playback["x_lead"][0]
    head_past_rear_before = (x > 760.0 + 15) & (x - (train.vehicles[0].length + 7 * train.vehicles[1].length) < 700.0 - 15)
    assert head_past_rear_before.any()                     # the train spans the whole restriction ...
    assert np.all(sol.playback["v_lead"][head_past_rear_before] <= 30 / 3.6 * 1.02)   # ... and keeps it


def test_drive_route_command_writes_the_air_brake_plan(tmp_path):
    """``symtrain drive --arrival --air-brake`` on the downhill case: exit 0, the report as
    JSON with the exact playback's figures, the brake-pipe reduction per knot in the
    commands file and the plot."""
    import csv
    import json
    import subprocess
    import sys

    import yaml
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 7}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "10 s"}, track=DOWNHILL)
    f = tmp_path / "downhill.yaml"
    f.write_text(yaml.safe_dump(d, allow_unicode=True))
    p = subprocess.run([sys.executable, "-m", "symtrain.cli", "drive", str(f), "--distance", "1500 m", "--arrival",
                        "300 s", "--compression-max", "60 kN", "--air-brake", "--json", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["success"] and rep["exact_max_compression_N"] <= 1.02 * 60e3
    assert rep["exact_distance_m"] == pytest.approx(1500.0, rel=0.02) and rep["agreement"]["speed"] <= 0.02
    rows = list(csv.reader(open(tmp_path / "o" / "commands.csv")))
    assert rows[0][-1] == "air_brake_bar" and len(rows) == 1 + rep["knots"]
    air = np.array([float(r[-1]) for r in rows[1:]])
    assert air.min() >= -1e-6 and air.max() > 0.1
    assert air.max() == pytest.approx(rep["air_brake_max_reduction_Pa"] / 1e5, abs=1e-3)
    assert (tmp_path / "o" / "route.png").exists() and (tmp_path / "o" / "trajectory.npz").exists()


def test_the_air_brake_with_a_free_run_time():
    """With a time weight the brake responses are functions of the run time (the other
    branch of the transcription): the downhill run arrives earlier, braking harder with the
    air brake, and the exact playback still stops at the target within the limits."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 7}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "10 s"}, track=DOWNHILL)
    train, cat = build(d)
    kw = dict(distance=1500.0, arrival=300.0, tension_max=150e3, compression_max=60e3,
              air_brake=True)
    on_time, fast = quasi_static(RouteProblem(train, cat, **kw), method=FAST), quasi_static(RouteProblem(train, cat, time_weight=5.0, **kw), method=FAST)
    assert on_time.success and fast.success, fast.history
    assert fast.t[-1] < 0.9 * on_time.t[-1] and fast.air.max() > on_time.air.max()
    ag, pb = fast.agreement, fast.playback
    assert ag["tension"] < 0.02 and ag["compression"] < 0.02 and ag["arrival"] < 0.02 and ag["speed"] <= 0.02
    assert pb["F"].min() >= -1.02 * 60e3 and pb["v_lead"][-1] < 0.2


def test_route_only_options_without_a_route_are_refused():
    """``--air-brake`` and ``--time-weight`` mean nothing to the short-horizon problem: a
    one-line error, exit 2, instead of being ignored."""
    import subprocess
    import sys
    for extra in (["--air-brake"], ["--time-weight", "2"]):
        p = subprocess.run([sys.executable, "-m", "symtrain.cli", "drive", *extra], capture_output=True, text=True)
        assert p.returncode == 2 and "route mode only" in p.stderr and "Traceback" not in p.stderr


def test_a_restriction_holds_until_the_rear_has_passed_it():
    """The line speed as the head must keep it for an 800 m train, by hand: a 40 km/h
    section from 2000 to 2500 m holds to 3300 m; of two overlapping ones the lower holds."""
    from symtrain.ocp.route import held_until_rear
    assert held_until_rear(((0, 16.7), (2000, 11.1), (2500, 16.7)), 800) == ((0, 16.7), (2000, 11.1), (3300, 16.7))
    assert held_until_rear(((0, 16.7), (2000, 11.1), (2100, 16.7), (2300, 5.0), (2400, 16.7)), 800) == (
        (0, 16.7), (2000, 11.1), (2300, 5.0), (3200, 16.7))
    assert held_until_rear((), 800) == ()


def test_a_lower_ed_recovery_makes_the_plan_brake_less():
    """``recovery``: the energy is traction minus that share of the ED brake's energy.  The
    playback's energy is that sum, and when braking returns nothing the least-energy plan
    brakes less (it coasts to the stop) and draws no more traction than with everything
    returned."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 7}],
                   manoeuvre={"kind": "start"}, simulation={"step": "10 ms", "duration": "10 s"}, track=TRACK)
    train, cat = build(d)
    kw = dict(distance=1500.0, arrival=300.0)
    full, none = (quasi_static(RouteProblem(train, cat, recovery=eta, **kw), method=FAST) for eta in (1.0, 0.0))
    assert full.success and none.success
    for sol, eta in ((full, 1.0), (none, 0.0)):
        pb = sol.playback
        assert pb["energy"] == pytest.approx(pb["energy_traction"] - eta * pb["energy_braking"], rel=1e-12)
        assert pb["energy_traction"] > 0 and pb["v_lead"][-1] < 0.2
    assert none.playback["energy_braking"] < 0.5 * full.playback["energy_braking"]
    assert none.playback["energy_traction"] <= 1.01 * full.playback["energy_traction"]
    with pytest.raises(ValueError, match="recovery"):
        RouteProblem(train, cat, recovery=1.5, **kw)


@requires_cc
def test_a_route_result_saves_plots_and_loads_back(tmp_path):
    """problem -> method -> result: the solution says its summary and report, saves its
    folder (commands, trajectory, rounds, summary, plot) and loads back with the same
    arrays, summary and report; the command line writes exactly that folder."""
    import hostile
    train, cat = build(hostile.BASE)
    prob = RouteProblem(train, cat, distance=300.0, arrival=120.0)
    sol = quasi_static(prob, method=QuasiStaticCorrection())
    assert sol.problem["train"] == "hostile" and sol.problem["distance_m"] == 300.0
    assert sol.problem["method"] == QuasiStaticCorrection().for_problem(prob).record()     # knots 24, nodes 240
    assert sol.problem["method"]["knots"] == 24 and sol.problem["method"]["nodes"] == 240
    folder = sol.save(tmp_path / "route")
    assert sorted(p.name for p in folder.iterdir()) == [".symtrain", "commands.csv", "rounds.json", "route.png",
                                                        "summary.json", "trajectory.npz"]
    back = type(sol).load(folder)
    for name in ("t_knots", "u", "t", "s", "v", "F_plan", "Fc_plan"):
        assert np.array_equal(getattr(back, name), getattr(sol, name)), name
    for k, v in sol.playback.items():
        assert np.array_equal(back.playback[k], v), k
    assert back.summary() == sol.summary() and back.report() == sol.report()
    assert back.history == sol.history and back.groups == sol.groups
    assert len(repr(back).splitlines()) == 1 and len(repr(back)) < 300


def test_a_resistance_term_added_to_the_vehicle_law_reaches_the_plan_and_the_simulator(monkeypatch):
    """One law, one Function: the route plan's quasi-static train and the simulator's vehicle
    both call ``Vehicle.resisted``.  A term added there (1 kN more resistance on every
    vehicle) must appear in both: the plan's acceleration falls by N d / M_eq (M_eq between
    the train's mass and 1.15 times it: the rotating masses) and each coupler passes on
    its share: every vehicle's equivalent mass comes back from the couplers' changes), and
    the simulator's sliding vehicle decelerates by exactly d / m_eq more."""
    import casadi as ca

    from symtrain.components._law import Law
    from symtrain.components.vehicle import Vehicle
    from symtrain.core.options import Smoothing

    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 5}],
                   track=TRACK)
    train, cat = build(d)
    before = quasi_static_forces(train, cat, 200.0, 10.0, 0.5)
    original = Vehicle.resisted.__func__
    extra = 1e3

    def with_a_new_term(cls, law):
        f = original(cls, law)
        F, v, p = ca.SX.sym("F"), ca.SX.sym("v"), ca.SX.sym("p", len(cls.RUNTIME))
        return ca.Function("vehicle_resisted", [F, v, p], [f(F=F, v=v, p=p)["F_net"] - extra],
                           ["F", "v", "p"], ["F_net"])
    monkeypatch.setattr(Vehicle, "resisted", classmethod(with_a_new_term))
    after = quasi_static_forces(train, cat, 200.0, 10.0, 0.5)
    n = len(train.vehicles)
    da = after["a"] - before["a"]
    assert da < 0
    assert 1.0 <= n * extra / (-da * train.mass) <= 1.15
    # each vehicle's share: F_c = sum_{j<=c} (T_j - R_j - m_eq,j a), so the increments of the
    # change give every vehicle's equivalent mass back, each its own within the rotating share
    dF = np.r_[0.0, after["F"] - before["F"], 0.0]
    m_eq = (np.diff(dF) + extra) / -da
    masses = np.array([v.mass for v in train.vehicles])
    assert np.all(masses <= m_eq * (1 + 1e-9)) and np.all(m_eq <= 1.15 * masses)
    # the simulator's law: a vehicle sliding at 10 m/s
    law = Law(Smoothing())
    p = np.ones(len(Vehicle.RUNTIME))
    p[Vehicle.RUNTIME.index("inv_m_eq")] = 1 / 50e3
    args = dict(v=10.0, F_front=0.0, F_rear=0.0, F_ext=0.0, p=p, h=1e-3, F_grade=0.0, F_coulomb=0.0)
    a_new = float(Vehicle.function(law)(**args)["a"])
    monkeypatch.undo()
    a_old = float(Vehicle.function(law)(**args)["a"])
    assert a_new - a_old == pytest.approx(-extra / 50e3, rel=1e-9)
