"""UIC pneumatic brake: the figures UIC requires, conservation, grid convergence, and the
offline and coupled routes on a braking manoeuvre."""
import numpy as np
import pytest

from symtrain.components._law import Law
from symtrain.components.pneumatic import P_ATM, R_AIR, Distributor
from symtrain.input.config import DEFAULT_TRAIN
from symtrain.core.options import PneumaticOptions, Smoothing
from symtrain.model.pneumatic import PneumaticModel, pack_pneumatics, pneumatic_data
from symtrain.simulation.brake import solve_offline

from conftest import requires_cc
from factories import build, train_dict
from symtrain.core.errors import InputError
from symtrain.simulation.simulator import Simulator

LEAD = {"type": "E402B", "role": "lead"}


def pipe_train(n_wagons, manoeuvre, payload="100 %", mode="G", duration="60 s", **kw):
    d = train_dict([LEAD, {"type": "Sgmmns", "payload": payload, "count": n_wagons, "brake_mode": mode}],
                   manoeuvre=manoeuvre, simulation={"duration": duration}, **kw)
    return build(d)


def test_emergency_propagation_speed_on_1500_m():
    train, cat = pipe_train(108, {"kind": "emergency_brake"})
    assert 1450 < train.length < 1510
    s = solve_offline(train, cat, duration=15.0)
    pos = train.centre_offsets()
    for drop in (0.3e5, 0.6e5):
        arr = s.arrival_times(drop)
        far = pos > 200
        speed = 1 / np.polyfit(pos[far], arr[far], 1)[0]
        assert 250 <= speed <= 300, speed


def test_full_service_gives_3_8_bar_and_3_5_bar_pipe():
    train, cat = pipe_train(20, {"kind": "service_brake"})
    s = solve_offline(train, cat, duration=60.0)
    assert s.p_bc[-1, 1:] == pytest.approx(3.8e5, abs=0.1e5)
    assert s.p_bp[-1] == pytest.approx(3.5e5, abs=0.05e5)


def test_empty_wagon_load_device():
    train, cat = pipe_train(3, {"kind": "emergency_brake"}, payload="0 %")
    s = solve_offline(train, cat, duration=60.0)
    assert s.p_bc[-1, 1:] == pytest.approx(1.6e5, abs=0.05e5)


def _fill_release(mode, release_at):
    man = {"kind": "custom", "profile": [{"t": "0 s", "command": 0}],
           "brake": [{"t": "1 s", "application": "emergency"}, {"t": f"{release_at} s", "application": "release"}]}
    train, cat = pipe_train(1, man, mode=mode, duration=f"{release_at + 70} s")
    s = solve_offline(train, cat, duration=release_at + 70.0)
    bc, t = s.p_bc[:, 1], s.t
    start = t[np.argmax(bc > 0.05e5)]
    t95 = t[np.argmax(bc >= 0.95 * 3.8e5)] - start
    after = t >= release_at
    t_rel = t[after][np.argmax(bc[after] <= 0.4e5)] - release_at
    return t95, t_rel


def test_G_mode_times_inside_UIC_bands():
    fill, release = _fill_release("G", 40)
    assert 18 <= fill <= 30 and 45 <= release <= 60, (fill, release)


def test_P_mode_times_inside_UIC_bands():
    fill, release = _fill_release("P", 15)
    assert 3 <= fill <= 5 and 15 <= release <= 20, (fill, release)


def _distributor_response(rate_bar_s, duration):
    """BC gauge pressure [bar] when the pipe at a distributor falls at a constant rate."""
    d = pneumatic_data()
    law = Law(Smoothing())
    f = Distributor.function(law, 4)
    q = dict(V_AR=d["aux_reservoir_volume"], V_BC=d["cylinder_volume"], A_fill=d["fill_area_G"],
             A_rel=d["release_area_G"], A_fs=d["first_stage_area"], p_fs=d["first_stage_pressure"],
             A_qs=d["quick_service_area"], A_ar=d["aux_charge_area"], th=d["sensitivity_threshold"],
             inv_tau_CR=1 / d["control_reservoir_tau"], K_d=d["distributor_gain"], p_max=3.8e5,
             w_ep=0.0, t_ep=0.0, has_brake=1.0, A_acc=d["accelerator_area"],
             th_acc=d["accelerator_threshold"], inv_tau_acc=1 / d["accelerator_tau"])
    p = [q[n] for n in Distributor.RUNTIME]
    RT = R_AIR * 293.0
    p0 = P_ATM + 5e5
    CR, AR, BC, ACC = p0, p0, P_ATM, p0
    h = 2.5e-3
    peak = 0.0
    for k in range(int(duration / h)):
        pbp = p0 - rate_bar_s * 1e5 * k * h
        CR, AR, BC, ACC, _ = (float(v) for v in f(pbp, CR, AR, BC, ACC, p, k * h, h, [np.sqrt(RT), RT], np.zeros(12)))
        peak = max(peak, BC - P_ATM)
    return peak / 1e5


def test_insensitive_to_slow_drop():
    # 0.3 bar in 60 s (leakage): the brake must not apply
    assert _distributor_response(0.3 / 60, 60.0) < 0.05


def test_sensitive_to_0_6_bar_in_6_s():
    assert _distributor_response(0.6 / 6, 6.0) > 0.4


def test_air_mass_conserved_in_closed_pipe():
    # wagons only (no brake valve), pipe pressures perturbed upwards (no application):
    # air moves between cells and into the auxiliary reservoirs, none leaves
    d = train_dict([{"type": "Sgmmns", "payload": "50 %", "count": 12}])
    train, cat = build(d)
    pm = PneumaticModel(12, 0, PneumaticOptions(cells_per_vehicle=2), 4)
    S0, Pp = pack_pneumatics(pm, train, cat)
    st = pm.states
    S0 = S0.copy()
    j = np.arange(pm.M)
    S0[st.blocks["p"].slice()] += 0.2e5 * (1 + np.sin(j / 3.0)) / 2
    data = pneumatic_data()
    RT = R_AIR * data["temperature"]
    V = RT / pm.params.unpack(Pp, "cell")

    def mass(S):
        return (np.sum(st.unpack(S, "p") * V) + np.sum(st.unpack(S, "AR")) * data["aux_reservoir_volume"]
                + np.sum(st.unpack(S, "BC")) * data["cylinder_volume"]) / RT

    X = np.concatenate([S0, [0.0]])
    m0 = mass(S0)
    f = pm.chunk
    for _ in range(5):
        X = np.asarray(f(X, Pp, 1e-3)).ravel()
    S = X[:-1]
    assert np.ptp(st.unpack(S, "p")) < np.ptp(st.unpack(S0, "p"))     # the pipe equalises
    assert abs(mass(S) - m0) < 1e-12 * m0


def test_grid_convergence_of_the_pipe():
    """Refining the pipe grid (same time step) shrinks the change of the solution."""
    train, cat = pipe_train(30, {"kind": "service_brake"})
    res = {}
    for nc in (1, 2, 4):
        s = solve_offline(train, cat, PneumaticOptions(cells_per_vehicle=nc, step=2.5e-3 / 4, chunk_steps=80),
                          duration=6.0)
        res[nc] = (s.p_bp[np.searchsorted(s.t, 3.0)], s.p_bc[np.searchsorted(s.t, 5.0)])
    for q in (0, 1):
        e12 = np.max(np.abs(res[1][q] - res[2][q]))
        e24 = np.max(np.abs(res[2][q] - res[4][q]))
        assert e24 < e12, (q, e12, e24)
    assert np.max(np.abs(res[2][1] - res[4][1])) < 0.01e5        # cylinders within 10 mbar


@requires_cc
def test_braking_offline_and_coupled_agree():
    """Reference train, emergency from 30 km/h: max compressive force within 2 %."""
    import yaml
    d = yaml.safe_load(DEFAULT_TRAIN.read_text())
    d["manoeuvre"] = {"kind": "emergency_brake", "initial_speed": "30 km/h"}
    d["simulation"].update(duration="40 s", stop_when_stopped=True)
    from symtrain.simulation.simulator import Simulator
    out = {}
    for model in ("offline", "coupled"):
        d["brake"] = {"model": model}
        train, cat = build(d)
        out[model] = Simulator(train, cat).run()
    a, b = out["offline"], out["coupled"]
    assert a.max_compression.max() == pytest.approx(b.max_compression.max(), rel=0.02)
    assert a.stopped_early and b.stopped_early
    # both read the same pneumatics: cylinder pressures agree to the series sampling
    k = min(len(a.t), len(b.t))
    assert np.max(np.abs(a["p_bc"][:k] - b["p_bc"][:k])) < 0.05e5


@requires_cc
def test_electro_pneumatic_applies_all_at_once():
    man = {"kind": "emergency_brake", "initial_speed": "30 km/h"}
    d = train_dict([LEAD, {"type": "Sgmmns", "payload": "100 %", "count": 60}], manoeuvre=man,
                   simulation={"duration": "30 s", "stop_when_stopped": True})
    d["brake"] = {"model": "offline", "electro_pneumatic": True}
    train, cat = build(d)
    s = solve_offline(train, cat, duration=10.0)
    start = np.array([s.t[np.argmax(s.p_bc[:, k] > 0.05e5)] for k in range(1, len(train.vehicles))])
    assert np.ptp(start) < 0.1                      # every distributor at once (0.1 s EP delay)
    from symtrain.simulation.simulator import Simulator
    ep = Simulator(train, cat).run()
    d["brake"] = {"model": "offline"}
    conv = Simulator(*build(d)).run()
    assert ep.max_compression.max() < conv.max_compression.max()


def test_load_proportional_device():
    man = {"kind": "emergency_brake"}
    d = train_dict([LEAD, {"type": "Prop", "payload": "50 %", "count": 2}], manoeuvre=man,
                   simulation={"duration": "60 s"},
                   vehicle_types={"Prop": {"base": "Sgmmns", "params": {"load_device": "proportional"}}})
    train, cat = build(d)
    s = solve_offline(train, cat, duration=60.0)
    assert s.p_bc[-1, 1:] == pytest.approx(1.6e5 + 0.5 * (3.8e5 - 1.6e5), abs=0.05e5)


def test_configurable_ep_delay():
    d = train_dict([LEAD, {"type": "Sgmmns", "payload": "100 %", "count": 10}],
                   manoeuvre={"kind": "emergency_brake"}, simulation={"duration": "5 s"})
    d["brake"] = {"model": "offline", "electro_pneumatic": True, "ep_delay": "0.6 s"}
    train, cat = build(d)
    s = solve_offline(train, cat, duration=5.0)
    start = np.array([s.t[np.argmax(s.p_bc[:, k] > 0.05e5)] for k in range(1, 11)])
    assert np.all(start >= 0.6) and np.ptp(start) < 0.1


def test_external_series_reproduces_the_offline_route(tmp_path):
    """brake.model: series fed with the offline route's own pressures (npz exactly, CSV in
    bar with 17 digits) gives the same run."""
    import csv
    from symtrain.simulation.brake import solve_offline
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 6},
                    {"type": "E402B", "role": "remote", "radio_delay": "1 s"}],
                   manoeuvre={"kind": "emergency_brake", "initial_speed": "30 km/h"},
                   simulation={"step": "5 ms", "duration": "12 s", "output_step": "0.1 s"})
    d["brake"] = {"model": "offline"}
    tr, cat = build(d)
    ref = Simulator(tr, cat).run()
    bs = solve_offline(tr, cat, tr.brake.pneumatic, duration=13.0)
    names = [v.name for v in tr.vehicles]
    np.savez(tmp_path / "p.npz", t=bs.t, p_bc=bs.p_bc, p_bp=bs.p_bp)
    with open(tmp_path / "p.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t [s]"] + [f"p_bc.{n} [bar]" for n in names] + [f"p_bp.{n} [bar]" for n in names])
        for k in range(len(bs.t)):
            w.writerow([repr(float(bs.t[k]))] + [repr(float(x / 1e5)) for x in bs.p_bc[k]]
                       + [repr(float(x / 1e5)) for x in bs.p_bp[k]])
    for name, tol in (("p.npz", 0.0), ("p.csv", 1e-9)):
        d["brake"] = {"model": "series", "file": name}
        tr2, cat2 = build(d, file=str(tmp_path / "train.yaml"))
        res = Simulator(tr2, cat2).run()
        assert np.allclose(res["F"], ref["F"], rtol=tol, atol=tol * 1e6), name
        assert np.allclose(res["p_bc"], ref["p_bc"], rtol=tol, atol=tol * 1e5), name
        assert ref.max_compression.max() > 20e3          # the brakes did act


def test_external_series_errors(tmp_path):
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns"}],
                   manoeuvre={"kind": "emergency_brake"}, simulation={"duration": "5 s"})
    (tmp_path / "short.csv").write_text("t [s],p_bc.loco1 [bar],p_bc.wagon001 [bar]\n0,0,0\n1,1,1\n")
    (tmp_path / "nounit.csv").write_text("t,p_bc.loco1,p_bc.wagon001\n0,0,0\n")
    (tmp_path / "missing.csv").write_text("t [s],p_bc.loco1 [bar]\n0,0\n10,1\n")
    for name, msg in (("short.csv", "covers 0 to 1 s"), ("nounit.csv", "expected 'name .unit.'"),
                      ("missing.csv", "no column for p_bc.wagon001"), ("none.csv", "not found")):
        d["brake"] = {"model": "series", "file": name}
        with pytest.raises(InputError, match=msg):
            build(d, file=str(tmp_path / "train.yaml"))


def test_hostile_series_files_are_refused_before_they_are_read(tmp_path):
    """A duplicated column (which one counts?), a 200 kB field, an npz whose header promises
    125e6 x 4 samples (a few MiB on disk, 4 GB unpacked), a structured array, a truncated
    archive and an .npy renamed .npz: one error each naming the file, no traceback."""
    import io
    import zipfile
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns"}],
                   manoeuvre={"kind": "emergency_brake"}, simulation={"duration": "5 s"})
    (tmp_path / "dup.csv").write_text("t [s],p_bc.loco1 [bar],p_bc.wagon001 [bar],p_bc.wagon001 [bar]\n"
                                      "0,0,0,0\n10,1,1,2\n")
    (tmp_path / "field.csv").write_text("t [s],p_bc.loco1 [bar],p_bc.wagon001 [bar]\n0,0," + "1" * 200_000 + "\n")
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (125_000_000, 4)})
    with zipfile.ZipFile(tmp_path / "bomb.npz", "w") as z:       # a header and no data
        z.writestr("p_bc.npy", buf.getvalue())
    np.savez(tmp_path / "struct.npz", t=np.zeros(3, dtype=[("a", "f8"), ("b", "f8")]), p_bc=np.zeros((3, 2)))
    np.savez(tmp_path / "good.npz", t=np.linspace(0, 10, 11), p_bc=np.zeros((11, 2)))
    (tmp_path / "cut.npz").write_bytes((tmp_path / "good.npz").read_bytes()[:300])
    np.save(tmp_path / "plain.npy", np.zeros(4))
    (tmp_path / "plain.npy").rename(tmp_path / "plain.npz")
    for name, msg in (("dup.csv", "given twice"), ("field.csv", "cannot read it"), ("bomb.npz", "larger than a series"),
                      ("struct.npz", "expected numbers"), ("cut.npz", "not a readable npz"),
                      ("plain.npz", "not a readable npz")):
        d["brake"] = {"model": "series", "file": name}
        with pytest.raises(InputError, match=msg):
            build(d, file=str(tmp_path / "train.yaml"))


@requires_cc
@pytest.mark.parametrize("manoeuvre", [{"kind": "start", "acceleration": "0.1 m/s2"},
                                       {"kind": "emergency_brake", "initial_speed": "30 km/h"}])
def test_a_run_without_brake_events_skips_the_solve_bit_for_bit(manoeuvre, monkeypatch):
    """No brake event: the charged, released pipe is a fixed point, and the series is the
    first sample repeated, on the chunk clock, equal to the full solve to the last bit;
    with an event the full solve runs."""
    import symtrain.simulation.brake as brake
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "70 %", "count": 6},
                    {"type": "E402B", "role": "remote", "radio_delay": "1 s"}], manoeuvre=manoeuvre)
    d["brake"] = {"model": "offline"}
    train, cat = build(d)
    real, taken = brake._released_throughout, []
    monkeypatch.setattr(brake, "_released_throughout", lambda *a: taken.append(real(*a)) or taken[-1])
    fast = solve_offline(train, cat, duration=12.0)
    monkeypatch.setattr(brake, "_released_throughout", lambda *a: False)
    full = solve_offline(train, cat, duration=12.0)
    for a, b in ((fast.t, full.t), (fast.p_bc, full.p_bc), (fast.p_bp, full.p_bp)):
        assert a.shape == b.shape and np.array_equal(a, b)
    braking = bool(train.manoeuvre.brake_events)
    assert (full.p_bc.max() > 1e5) == braking and taken == [not braking]


@requires_cc
def test_the_offline_brake_solved_in_stages_gives_the_same_runs(monkeypatch):
    """A braking run to standstill first gets a fifth of its series; if it came to rest
    within it, the run is that of the whole series to the last bit; if not (short first
    horizons here), the solve is continued to the next horizon and the run repeated, up to
    the whole series.  The same through run_many; a continued solve is the solve at once."""
    import symtrain.simulation.simulator as simulator
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "70 %", "count": 6}],
                   manoeuvre={"kind": "emergency_brake", "initial_speed": "20 km/h"},
                   simulation={"step": "5 ms", "duration": "60 s", "output_step": "0.1 s",
                               "stop_when_stopped": True})
    d["brake"] = {"model": "offline"}
    train, cat = build(d)
    sim = Simulator(train, cat)
    trains = [train.with_payloads([0.0 if v.is_loco else f * v.type.params["capacity"] for v in train.vehicles])
              for f in (0.2, 0.5, 0.9)]
    staged = [sim.run(train=t) for t in trains] + sim.run_many(trains, batch=True)
    monkeypatch.setattr(simulator, "HORIZONS", (0.05, 0.1))          # 3 s, 6 s: not at rest yet, repeated
    repeated = [sim.run(train=t) for t in trains] + sim.run_many(trains, batch=True)
    from symtrain.simulation.brake import OfflineSolve
    grown = OfflineSolve(train, cat)
    parts = [grown.until(T) for T in (2.0, 2.01, 7.3, 7.3, 31.0)]
    once = solve_offline(train, cat, duration=31.0)
    for a, b in ((parts[-1].t, once.t), (parts[-1].p_bc, once.p_bc), (parts[-1].p_bp, once.p_bp)):
        assert a.shape == b.shape and np.array_equal(a, b)
    assert np.array_equal(parts[2].p_bc, once.p_bc[:len(parts[2].t)]) and parts[2].t[-1] >= 7.3
    monkeypatch.setattr(simulator, "series_horizons", lambda tr, T, v: (T,))
    whole = [sim.run(train=t) for t in trains] + sim.run_many(trains, batch=True)
    assert all(r.stopped_early and r.t[-1] < 20.0 for r in staged), [r.t[-1] for r in staged]    # within a third
    for a, b, c in zip(staged, repeated, whole):
        for x, y in ((a, c), (b, c)):
            assert np.array_equal(x["F"], y["F"]) and np.array_equal(x.ext, y.ext) and np.array_equal(x.t, y.t)


@requires_cc
def test_trains_with_equal_pneumatic_inputs_share_one_solve():
    """Two wagons swapped on the same side of the empty/loaded changeover leave every packed
    pneumatic input equal: one solve serves both (its series is what each would get alone);
    a wagon moved across the changeover gets its own."""
    from symtrain.simulation.brake import OfflineSolve
    d = train_dict([{"type": "E402B", "role": "lead"}] + [{"type": "Sgmmns", "payload": p} for p in
                                                          ("90 %", "60 %", "0 %", "80 %")],
                   manoeuvre={"kind": "emergency_brake", "initial_speed": "20 km/h"},
                   simulation={"step": "5 ms", "duration": "10 s"})
    d["brake"] = {"model": "offline"}
    train, cat = build(d)
    loads = [v.payload for v in train.vehicles]
    swapped = train.with_payloads([loads[0], loads[2], loads[1]] + loads[3:])      # 90 % <-> 60 %: both loaded
    across = train.with_payloads([loads[0], loads[3], loads[2], loads[1], loads[4]])  # 90 % <-> 0 %
    a = OfflineSolve.of(train, cat)
    assert OfflineSolve.of(swapped, cat) is a and OfflineSolve.of(across, cat) is not a
    alone = solve_offline(swapped, cat, duration=6.0)
    shared = a.until(6.0)
    assert np.array_equal(alone.p_bc, shared.p_bc) and np.array_equal(alone.p_bp, shared.p_bp)
    # the empty setting caps that wagon's cylinder once it reaches 1.6 bar
    assert not np.array_equal(solve_offline(across, cat, duration=15.0).p_bc, a.until(15.0).p_bc)


@requires_cc
def test_offline_solves_in_simd_lanes_are_the_solves_one_by_one():
    """Five trains of one structure (two lane groups of the machine's width 4 or 2), one of
    them listed twice, advanced together in SIMD lanes (advance_together): every series
    equals, bit for bit, the scalar solve of that train alone, over a first horizon and
    continued to a second."""
    from symtrain.simulation.brake import OfflineSolve, _lanes, advance_together
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "50 %", "count": 7}],
                   manoeuvre={"kind": "emergency_brake", "initial_speed": "20 km/h"},
                   simulation={"step": "5 ms", "duration": "10 s"})
    d["brake"] = {"model": "offline"}
    train, cat = build(d)
    caps = [v.type.params["capacity"] if not v.is_loco else 0.0 for v in train.vehicles]
    rng = np.random.default_rng(3)
    trains = [train.with_payloads(list(rng.uniform(0, 1, len(caps)) * caps)) for _ in range(5)]
    solves = [OfflineSolve(t, cat) for t in trains]
    assert _lanes(solves[0]._pm) is not None and _lanes(solves[0]._pm).width >= 2
    for horizon in (2.0, 6.5):
        advance_together([(s, horizon) for s in solves] + [(solves[1], horizon)])
        for t, s in zip(trains, solves):
            alone, together = solve_offline(t, cat, duration=horizon), s.until(horizon)
            assert alone.t.shape == together.t.shape and together.t[-1] >= horizon - 1e-9
            for a, b in ((alone.t, together.t), (alone.p_bc, together.p_bc), (alone.p_bp, together.p_bp)):
                assert np.array_equal(a, b)
    assert solves[0].until(6.5).p_bc.max() > 1e5                       # the brakes applied
    # different horizons in one group: the lanes that need fewer chunks leave the call first
    fresh = [OfflineSolve(t, cat) for t in trains]
    horizons = (1.0, 7.3, 3.05, 0.05, 5.0)
    advance_together(list(zip(fresh, horizons)))
    for t, s, horizon in zip(trains, fresh, horizons):
        assert len(s.ts) == int(np.ceil(horizon / (s.opts.step * s.opts.chunk_steps) - 1e-9)) + 1
        alone, together = solve_offline(t, cat, duration=horizon), s.until(horizon)
        for a, b in ((alone.t, together.t), (alone.p_bc, together.p_bc), (alone.p_bp, together.p_bp)):
            assert np.array_equal(a, b)
