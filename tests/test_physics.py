"""Physics of the whole train model against cases derived by hand."""
import math

import numpy as np
import pytest

from symtrain.input.config import DEFAULT_TRAIN, load, parse
from symtrain.core.errors import SimulationError
from symtrain.model import model_for
from symtrain.simulation.simulator import Simulator
from symtrain.model.pack import pack
from symtrain.components.vehicle import Vehicle, G

from factories import build, free_wagons, run, train_dict, NO_RESISTANCE

SIM = {"step": "1 ms", "duration": "2 s", "output_step": "1 ms"}


def _meq(train, i, cat):
    model = model_for(train.structure())
    _, P = pack(model, train, cat)
    veh = model.params.unpack(P, "veh").reshape(len(Vehicle.RUNTIME), -1, order="F")
    return 1.0 / veh[Vehicle.RUNTIME.index("inv_m_eq"), i]


def test_two_mass_oscillation_frequency():
    # pretensioned simple coupler, no damping: linear spring k = k_s (buffers) + k2 (draw path)
    cp = {"pretension": "100 kN", "drawgear_damping": "0 N.s/m"}
    d = free_wagons(["50 %", "50 %"], coupler_params=cp, speeds=["0.05 m/s", "0 m/s"], simulation=SIM)
    train, cat = build(d)
    res = Simulator(train, cat).run()
    k2 = 1 / (2 / 4e6 + 1 / 4e7)
    k = 2.3e6 + k2
    m1, m2 = _meq(train, 0, cat), _meq(train, 1, cat)
    omega = math.sqrt(k * (1 / m1 + 1 / m2))
    F = res["F"][:, 0]
    s = np.sign(F)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    # linear interpolation of the zero crossings, half a period apart
    tz = res.t[idx] - F[idx] * (res.t[idx + 1] - res.t[idx]) / (F[idx + 1] - F[idx])
    half = np.diff(tz).mean()
    assert half == pytest.approx(math.pi / omega, rel=2e-3)
    # amplitude from energy: F_max = k dv / omega
    assert np.max(np.abs(F)) == pytest.approx(k * 0.05 / omega, rel=5e-3)


def test_buffer_impact_peak_force_and_momentum():
    # the rear wagon at 1 m/s runs into the standing front one, buffers touching; simple
    # coupler, no damping.
    # Energy 1/2 mu dv^2 = 2 [F_p (A - x_p) + k_s A^2 / 4], F_max = 2 (F_p + k_s A / 2)
    d = free_wagons(["50 %", "50 %"], coupler_params={"drawgear_damping": "0 N.s/m"},
                    speeds=["0 m/s", "1 m/s"], simulation={"step": "0.5 ms", "duration": "1 s", "output_step": "0.5 ms"})
    train, cat = build(d)
    res = Simulator(train, cat).run()
    m1, m2 = _meq(train, 0, cat), _meq(train, 1, cat)
    mu = m1 * m2 / (m1 + m2)
    E = 0.5 * mu * 1.0 ** 2
    Fp, xp, ks = 20e3, 0.5e-3, 2.3e6
    A = (-2 * Fp + math.sqrt(4 * Fp ** 2 + 4 * (ks / 2) * (E + 2 * Fp * xp))) / ks
    Fmax = 2 * (Fp + ks * A / 2)
    assert -res["F"][res.t < 0.4, 0].min() == pytest.approx(Fmax, rel=2e-3)
    p = m1 * res["v"][:, 0] + m2 * res["v"][:, 1]
    assert np.max(np.abs(p - p[0])) < 1e-9 * abs(p[0])       # momentum conserved
    # elastic buffers: when the heads part the relative speed is reversed (restitution 1)
    F = res["F"][:, 0]
    k = np.argmin(F[res.t < 0.4])                 # first impact (the draw gear catches later)
    k_sep = k + np.nonzero(F[k:] >= 0)[0][0]
    dv = res["v"][k_sep, 0] - res["v"][k_sep, 1]
    assert dv == pytest.approx(1.0, rel=2e-3)


def test_uniform_grade():
    d = free_wagons(["60 %"] * 3, track={"gradient": [{"from": "-1 km", "value": "-10 ‰"}]},
                    speeds=["5 m/s"] * 3, simulation={"step": "5 ms", "duration": "10 s", "output_step": "0.5 s"})
    train, cat = build(d)
    res = Simulator(train, cat).run()
    m, meq = train.vehicles[0].mass, _meq(train, 0, cat)
    a = G * 0.010 * m / meq                                  # downhill: accelerates
    assert res["v"][-1] == pytest.approx(5 + a * 10, rel=1e-9)
    assert np.max(np.abs(res["F"])) < 1e-6                   # identical wagons: no coupler force


def test_gradient_averaged_over_vehicle_length():
    # change from 0 to +20 per mille at s = 100 m; a 13.6 m wagon with its centre at 100 m
    d = free_wagons(["0 %"], track={"gradient": [{"from": "0 m", "value": "0 ‰"}, {"from": "100 m", "value": "20 ‰"}]})
    train, cat = build(d)
    model = model_for(train.structure())
    S, P = pack(model, train, cat)
    import casadi as ca
    slow = model._fn["slow"]
    veh = model.params.unpack(P, "veh").reshape(len(Vehicle.RUNTIME), -1, order="F")
    veh = veh[model._components[1]["slow"][1], :]        # the rows the slow Function reads
    out = slow(ca.DM([[100.0]]), 0, 0, 0, 0, veh, 0.0, 0.0, model.params.unpack(P, "track"), model.params.unpack(P, "brake"))
    assert float(out[0]) == pytest.approx(train.vehicles[0].mass * G * 0.010, rel=1e-12)


def test_momentum_balance_internal_forces_cancel():
    d = free_wagons(["0 %", "100 %", "30 %", "70 %", "10 %"], coupler="uic_screw")
    train, cat = build(d)
    model = model_for(train.structure())
    S, P = pack(model, train, cat)
    rng = np.random.default_rng(3)
    for _ in range(5):
        S2 = S.copy()
        x = model.states.blocks["x"].slice()
        v = model.states.blocks["v"].slice()
        S2[x] += rng.normal(0, 0.03, 5)
        S2[v] = rng.normal(3, 0.5, 5)
        dS = np.array(model.rhs(0.0, S2, P, 1e-3)).ravel()
        acc = dS[model.n_mech and v]
        masses = np.array([_meq(train, i, cat) for i in range(5)])
        forces = masses * acc
        assert abs(forces.sum()) < 1e-9 * np.abs(forces).max()


def test_steady_force_distribution_of_accelerating_train():
    # one locomotive pulls with a constant command; frictionless wagons, damped pretensioned
    # couplers: after the transient F_i = a * (inertia behind coupler i)
    vt = {"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)},
          "FreeLoco": {"base": "E402B", "params": dict(NO_RESISTANCE)}}
    consist = [{"type": "FreeLoco", "role": "lead"}] + [{"type": "Free", "payload": p} for p in
                                                        ("100 %", "20 %", "60 %", "0 %", "80 %")]
    ct = {"damped": {"base": "uic_static", "params": {"pretension": "150 kN", "drawgear_damping": "2000 kN.s/m"}}}
    d = train_dict(consist, vehicle_types=vt, coupler="damped", coupler_types=ct,
                   manoeuvre={"kind": "custom", "initial_speed": "5 m/s", "profile": [{"t": "0 s", "command": 0.5}]},
                   simulation={"step": "2 ms", "duration": "20 s", "output_step": "0.1 s"})
    train, cat = build(d)
    res = Simulator(train, cat).run()
    t, v = res.t, res["v"][:, 3]
    late = t > 15
    a = np.polyfit(t[late], v[late], 1)[0]
    behind = np.cumsum([_meq(train, i, cat) for i in range(5, 0, -1)])[::-1]
    F = res["F"][late].mean(axis=0)
    assert F == pytest.approx(a * behind, rel=5e-3)
    # the motors deliver 0.5 * 280 kN; the rails get that less what accelerates the axles:
    # F_creep = F_dem - n_axles J_eq a / r^2
    p = train.vehicles[0].type.params
    J = p["wheelset_inertia"] + p["gear_ratio"] ** 2 * p["rotor_inertia"]
    r = p["wheel_diameter"] / 2
    assert res["F_dem"][late, 0].mean() == pytest.approx(140e3, rel=1e-9)
    assert res["F_creep"][late, 0].mean() == pytest.approx(140e3 - 4 * J * a / r ** 2, rel=2e-3)


@pytest.mark.parametrize("scheme,order", [("euler", 1), ("heun", 2), ("midpoint", 2), ("rk3", 3), ("rk4", 4),
                                          ("semi_implicit_euler", 1)])
def test_scheme_order_on_the_train_model(scheme, order):
    cp = {"pretension": "100 kN", "drawgear_damping": "20 kN.s/m"}
    base = free_wagons(["50 %", "10 %", "90 %"], coupler_params=cp, speeds=["0.04 m/s", "0 m/s", "-0.03 m/s"])
    def final(h, sch):
        d = dict(base, simulation={"scheme": sch, "step": f"{h} s", "duration": "1 s", "output_step": "1 s"})
        train, cat = build(d)
        res = Simulator(train, cat).run()
        return res["x"][-1] - res["x"][0] + 0 * res["v"][-1], res["v"][-1]
    ref_x, ref_v = final(1 / 6400, "rk4")
    hs = (1 / 100, 1 / 200, 1 / 400) if order < 4 else (1 / 50, 1 / 100, 1 / 200)
    errs = [np.max(np.abs(final(h, scheme)[1] - ref_v)) for h in hs]
    p = np.log2(errs[1] / errs[2])
    assert p == pytest.approx(order, abs=0.4), errs


def test_reference_train_step_convergence():
    """Default step vs a 10x smaller one: the train's max tension and compression within 1 %.

    Per coupler the maxima agree within 3 % of the train maximum (measured 1.2 % tension,
    1.9 % compression): the small slack-impact and breakaway peaks near the head (~50 kN)
    are sensitive at the kN level whatever the step (they move by ~1 kN even between 0.25
    and 0.1 ms), so a tighter per-coupler bound would test that sensitivity, not the step.
    """
    train, cat = load(DEFAULT_TRAIN)
    sim = Simulator(train, cat)
    h = train.simulation.step
    a, b = sim.run(step=h), sim.run(step=h / 10)
    for got, ref in ((a.max_tension, b.max_tension), (a.max_compression, b.max_compression)):
        assert got.max() == pytest.approx(ref.max(), rel=0.01)          # train maximum
        assert np.max(np.abs(got - ref)) < 0.03 * ref.max()              # every coupler


def test_emergency_braking_from_30_kmh():
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "100 %", "count": 20},
                    {"type": "Sgmmns", "payload": "0 %", "count": 10}],
                   manoeuvre={"kind": "emergency_brake", "initial_speed": "30 km/h"},
                   simulation={"step": "5 ms", "duration": "120 s", "output_step": "0.1 s", "stop_when_stopped": True})
    res = run(d)
    assert res.stopped_early and res.sim_time < 60
    dist = res["x"][-1, 0] - res["x"][0, 0]
    assert 30 < dist < 200
    # cylinder of the last wagon: signal at ~ (position / 250 m/s), then G filling (t95 = 24 s)
    # loaded wagons head for 3.8 bar, empty ones for the empty-load setting 1.6 bar
    pbc = res["p_bc"][-1]
    assert pbc[1:21].max() <= 3.8e5 and pbc[21:].max() <= 1.6e5 + 1
    assert res.max_compression.max() > 10e3


def test_blow_up_names_time_and_place():
    d = free_wagons(["50 %", "50 %"], coupler="uic_screw", speeds=["3 m/s", "0 m/s"],
                    simulation={"step": "0.2 s", "duration": "10 s", "output_step": "0.2 s"})
    with pytest.raises(SimulationError) as info:
        run(d)
    msg = str(info.value)
    assert "t = " in msg and ("coupler" in msg or "wagon" in msg)


def test_speed_limit_caps_the_driver_target():
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "20 %", "count": 5}],
                   manoeuvre={"kind": "start", "acceleration": "0.3 m/s2"},
                   track={"speed_limits": [{"from": "-1 km", "value": "100 km/h"}, {"from": "20 m", "value": "15 km/h"}]},
                   simulation={"step": "5 ms", "duration": "60 s", "output_step": "0.1 s", "outputs": ["u"]})
    res = run(d)
    assert "slip" not in res.data and "u" in res.data
    vmax = res["v"][:, 0].max()
    assert 15 / 3.6 * 0.97 < vmax < 15 / 3.6 * 1.05        # reaches and holds the limit
    assert res["v_ref"][-1, 0] == pytest.approx(15 / 3.6)
    assert res["v"][-1, 0] == pytest.approx(15 / 3.6, rel=0.02)


@pytest.mark.parametrize("brake", ["empirical", "coupled"])
def test_emergency_braking_step_convergence(brake):
    """Reference train, emergency from 30 km/h: default step vs 10x smaller, max forces within 1 %."""
    import yaml
    d = yaml.safe_load(DEFAULT_TRAIN.read_text())
    d["manoeuvre"] = {"kind": "emergency_brake", "initial_speed": "30 km/h"}
    d["simulation"].update(duration="40 s", stop_when_stopped=True)
    d["brake"] = {"model": brake}
    train, cat = build(d)
    sim = Simulator(train, cat)
    h = train.simulation.step
    a, b = sim.run(step=h), sim.run(step=h / 10)
    assert a.max_compression.max() == pytest.approx(b.max_compression.max(), rel=0.01)
    assert a.max_tension.max() == pytest.approx(b.max_tension.max(), rel=0.01)
    assert a.sim_time == pytest.approx(b.sim_time, abs=0.2)            # stopping time


def _start_of_reference(driver=None):
    import copy
    from symtrain.input.config import DEFAULT_TRAIN
    from symtrain.input.reader import read_yaml
    d = copy.deepcopy(read_yaml(DEFAULT_TRAIN))
    d["simulation"]["duration"] = "120 s"
    d["manoeuvre"]["max_speed"] = "60 km/h"          # the ramp goes on for 167 s
    if driver:
        d["manoeuvre"]["driver"] = driver
    tr, cat = parse(d, "reference.yaml")
    r = Simulator(tr, cat).run()
    t, u = r.t, r["u"][:, 0]
    e_kmh = 3.6 * (r["v_ref"][:, 0] - r["v"][:, 0])

    def swing(a, b):     # peak-to-peak of the command about its linear trend in [a, b]
        m = (t >= a) & (t <= b)
        res = u[m] - np.polyval(np.polyfit(t[m], u[m], 1), t[m])
        return res.max() - res.min()
    return t, e_kmh, swing


def test_pid_driver_tracks_the_start_ramp_without_a_limit_cycle():
    """Reference train (54 vehicles, 3 locomotives, one radio-remote), 0.1 m/s^2 ramp: the
    default PID settles: its command's swing about the trend decays (a limit cycle would
    keep it), and the tracking error settles below 0.1 km/h."""
    t, e, swing = _start_of_reference()
    late = t >= 80
    assert np.abs(e[late]).max() < 0.1
    assert swing(80, 120) < 0.03
    assert swing(20, 50) > 3 * swing(80, 120)       # it decays
    # (the former PI gains, 0.9 /s and 0.25 /s^2, kept a limit cycle of 0.3 in the command
    # while the draw gears' friction was a regularised sign; with the stick-slip friction
    # element they settle too: the draft gears lock under the steady pull)


def test_braking_from_a_steady_run_starts_with_the_running_tension():
    """initial_state: steady: after the settling run at constant speed on level track every
    coupler carries the running resistance of the vehicles behind it (Davis A + B v + C v^2),
    so the braking starts from a stretched train; initial_state: rest starts unloaded."""
    from symtrain.components.vehicle import Vehicle
    consist = [{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "60 %", "count": 8}]
    v0 = 60 / 3.6
    out = {}
    for state in ("rest", "steady"):
        man = {"kind": "emergency_brake", "initial_speed": "60 km/h"}
        if state == "steady":
            man.update(initial_state="steady", settle="90 s")
        tr, cat = build(train_dict(consist, manoeuvre=man,
                                   simulation={"step": "5 ms", "duration": "0.5 s", "output_step": "5 ms"}))
        sim = Simulator(tr, cat)
        out[state] = (sim.run(), tr, cat, sim)
    res, tr, cat, sim = out["steady"]
    S0, P = pack(sim.model, tr, cat)
    veh = sim.model.params.unpack(P, "veh").reshape(len(Vehicle.RUNTIME), -1, order="F")
    R = (veh[Vehicle.RUNTIME.index("A_run")] + veh[Vehicle.RUNTIME.index("B_run")] * v0
         + veh[Vehicle.RUNTIME.index("C_run")] * v0 ** 2)
    behind = np.cumsum(R[::-1])[::-1][1:]          # resistance of the vehicles behind coupler k
    F0 = res["F"][0]
    assert F0 == pytest.approx(behind, rel=0.03)
    assert abs(res["v"][0, 0] - v0) < 0.01
    assert np.abs(out["rest"][0]["F"][0]).max() < 1e3


def test_linear_coupler_two_mass_frequency_and_slack():
    """The textbook coupling: two free wagons on a linear spring oscillate at
    omega = sqrt(k (1/m1 + 1/m2)); with slack g they first close the gap at the relative speed."""
    sim = {"step": "1 ms", "duration": "3 s", "output_step": "1 ms"}
    d = free_wagons(["50 %", "50 %"], coupler="linear", coupler_params={"stiffness": "4 MN/m"},
                    speeds=["0.05 m/s", "0 m/s"], simulation=sim)
    train, cat = build(d)
    res = Simulator(train, cat).run()
    m1, m2 = _meq(train, 0, cat), _meq(train, 1, cat)
    omega = math.sqrt(4e6 * (1 / m1 + 1 / m2))
    F = res["F"][:, 0]
    s = np.sign(F)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    tz = res.t[idx] - F[idx] * (res.t[idx + 1] - res.t[idx]) / (F[idx + 1] - F[idx])
    assert np.diff(tz).mean() == pytest.approx(math.pi / omega, rel=1e-3)
    assert np.max(np.abs(F)) == pytest.approx(4e6 * 0.05 / omega, rel=2e-3)
    # 20 mm slack (10 mm each way): the force starts when the 10 mm are closed at 0.05 m/s
    d = free_wagons(["50 %", "50 %"], coupler="linear", coupler_params={"stiffness": "4 MN/m", "slack": "20 mm"},
                    speeds=["0.05 m/s", "0 m/s"], simulation=sim)
    train, cat = build(d)
    res = Simulator(train, cat).run()
    first = res.t[np.argmax(np.abs(res["F"][:, 0]) > 0)]
    assert first == pytest.approx(0.010 / 0.05, abs=2e-3)


def test_initial_gap_starts_the_coupling_stretched():
    """train.initial_gaps: a linear coupling started 5 mm longer than at rest pulls with
    k * 5 mm at t = 0; the other couplings start unloaded."""
    d = free_wagons(["50 %", "50 %", "50 %"], coupler="linear", coupler_params={"stiffness": "4 MN/m"},
                    simulation={"step": "1 ms", "duration": "0.01 s", "output_step": "1 ms"})
    d["train"]["initial_gaps"] = {1: "5 mm"}
    train, cat = build(d)
    F0 = Simulator(train, cat).run()["F"][0]
    assert F0[1] == pytest.approx(4e6 * 0.005, rel=1e-9) and abs(F0[0]) < 1e-6   # (positions round off)
    d["train"]["initial_gaps"] = {5: "5 mm"}
    with pytest.raises(Exception, match="train.initial_gaps.5: unknown key"):
        build(d)


def test_train_held_under_steady_tension_shows_no_draft_gear_creep():
    """Wagons braked (full service, P mode), the locomotive pulling with a constant command:
    once the brakes hold, the coupler deflections stay put — the draw gears' friction
    elements stick (a friction law with a viscous band lets the gears creep towards the mean
    curve for as long as the pull lasts) — and the first coupling carries the pull (less
    what the locomotive's own brake holds)."""
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "100 %", "count": 3}],
                   manoeuvre={"kind": "custom", "profile": [{"t": "0 s", "command": 0}, {"t": "10 s", "command": 0.5},
                                                            {"t": "120 s", "command": 0.5}],
                              "brake": [{"t": "0 s", "application": "full_service"}]},
                   simulation={"step": "5 ms", "duration": "120 s", "output_step": "0.5 s"})
    d["train"]["brake_mode"] = "P"
    res = run(d)
    late = res.t >= 40.0
    delta = res["delta"][late]
    assert np.max(np.ptp(delta, axis=0)) < 1e-6                      # [m]: no creep
    assert np.all(np.abs(res["v"][late]) < 1e-6)                     # held
    F = res["F"][late]
    assert F[:, 0].min() > 20e3 and np.max(np.ptp(F, axis=0)) < 1.0   # [N]: steady tension
    # and the gear stays on its loading branch, (1 + beta) x the mean curve at its deflection:
    # it does not creep back to the mean curve (where a regularised-sign friction ends up)
    from symtrain.components.base import COUPLERS
    from symtrain.components._law import Law
    from symtrain.core.options import Smoothing
    train, cat = build(d)
    c = train.couplers[0]
    cls, ph = COUPLERS[c.kind], dict(c.params)
    f = cls.function(Law(Smoothing()))
    d0 = float(delta[-1, 0])
    mean = float(f(d0, 0.0, np.array(cls.initial_states(ph, d0), dtype=float), cls.pack(ph))[0])
    assert F[-1, 0] == pytest.approx((1 + ph["drawgear_hysteresis"]) * mean, rel=0.01)


def test_ideal_adhesion_is_a_traction_source_without_creep():
    """adhesion: ideal: the locomotive's rim effort reaches the body at once with no slip
    to speak of, so a frictionless locomotive + wagon accelerates at F_dem over the train's
    equivalent mass (bodies and the locomotive's rotating wheelsets); on dry rail the same
    run needs a slip of millimetres per second."""
    vt = {"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)},
          "FreeLoco": {"base": "E402B", "params": dict(NO_RESISTANCE)}}
    out = {}
    for adh in ("ideal", "dry"):
        d = train_dict([{"type": "FreeLoco", "role": "lead"}, {"type": "Free", "payload": "50 %"}], vehicle_types=vt,
                       coupler="uic_static", coupler_types=None,
                       manoeuvre={"kind": "custom", "initial_speed": "2 m/s",
                                  "profile": [{"t": "0 s", "command": 0.3}]},
                       simulation={"step": "5 ms", "duration": "20 s", "output_step": "0.5 s"})
        d["adhesion"] = adh
        train, cat = build(d)
        out[adh] = (train, cat, run(d))
    train, cat, res = out["ideal"]
    lp = train.vehicles[0].type.params
    m_rot = 4 * (lp["wheelset_inertia"] + lp["gear_ratio"] ** 2 * lp["rotor_inertia"]) / (lp["wheel_diameter"] / 2) ** 2
    M = _meq(train, 0, cat) + _meq(train, 1, cat) + m_rot
    late = res.t >= 10
    a = np.polyfit(res.t[late], res["v"][late, 0], 1)[0]
    assert a == pytest.approx(float(res["F_dem"][-1, 0]) / M, rel=2e-3)
    assert np.max(np.abs(res["slip"][late])) < 1e-4
    assert np.max(np.abs(out["dry"][2]["slip"][late])) > 1e-3
