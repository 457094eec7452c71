"""The stepping library (real-time / HiL target): equals the simulator, brake commands and
external forces from outside, sanitizer-clean and allocation-free after init."""
import copy
import shutil
import subprocess

import numpy as np
import pytest
import yaml

from symtrain import DEFAULT_TRAIN, Simulator, parse
from symtrain.codegen.stepper import Stepper
from symtrain.model import delay_steps, model_for, pack
from symtrain.simulation.export import export_library
from symtrain.simulation.simulator import stepper_of

from conftest import requires_cc
from factories import NO_RESISTANCE, build, train_dict

pytestmark = requires_cc

REF = yaml.safe_load(DEFAULT_TRAIN.read_text())


def reference(manoeuvre=None, duration="15 s", brake=None):
    d = copy.deepcopy(REF)
    if manoeuvre:
        d["manoeuvre"] = manoeuvre
    if brake:
        d["brake"] = brake
    d["simulation"].update(duration=duration, output_step=d["simulation"]["step"])
    return parse(d)


def replay(train, cat, brake_from_outside=False):
    """Step the library with the commands the simulator's driver produced; compare every
    record's coupler forces.  Returns (max relative error, simulator result)."""
    res = Simulator(train, cat).run()
    model = model_for(train.structure())
    st = Stepper(stepper_of(model))
    S0, P = pack(model, train, cat)
    if brake_from_outside:             # an empty brake table; the command comes via set_brake
        for name in ("brake",):
            P[model.params.blocks[name].slice()] = 0.0
    h = train.simulation.step
    st.init(S0, P, 0.0, h, delay_steps(train, h))
    if brake_from_outside:
        st.set_brake(sum(r for _, r in train.manoeuvre.brake_events), emergency=True)
    Fb = model.outputs.blocks["F"]
    scale = np.max(np.abs(res["F"]))
    err = 0.0
    for k in range(len(res.t)):
        st.set_command(res["u"][k, 0])
        err = max(err, float(np.max(np.abs(st.outputs()[Fb.slice()] - res["F"][k]))) / scale)
        if k + 1 < len(res.t):
            assert st.step() == 0
    assert st.time == pytest.approx(res.t[-1], abs=1e-12)
    st.terminate()
    return err, res


def test_start_replayed_through_the_library_equals_the_simulator():
    err, res = replay(*reference())
    assert res.max_tension.max() > 1e5          # the manoeuvre did load the couplers
    assert err <= 1e-9


def test_emergency_braking_replayed_through_the_library_equals_the_simulator():
    err, res = replay(*reference({"kind": "emergency_brake", "initial_speed": "30 km/h"}))
    assert res.max_compression.max() > 5e4
    assert err <= 1e-9


def test_brake_command_from_outside_equals_the_table():
    """An emergency application sent through set_brake at t = 0 on an empty brake table
    gives the simulator's emergency braking (whose table holds the same event)."""
    err, _ = replay(*reference({"kind": "emergency_brake", "initial_speed": "30 km/h"}), brake_from_outside=True)
    assert err <= 1e-9


def test_coupled_pneumatic_brake_command_from_outside():
    train, cat = reference({"kind": "emergency_brake", "initial_speed": "30 km/h"}, duration="8 s",
                           brake={"model": "coupled"})
    res = Simulator(train, cat).run()
    model = model_for(train.structure())
    st = Stepper(stepper_of(model))
    S0, P = pack(model, train, cat)
    P[model.params.blocks["brake"].slice()] = 0.0
    cmd = model.params.blocks["pneu"].offset + model.pneu.params.blocks["cmd"].offset
    P[cmd:cmd + model.pneu.params.blocks["cmd"].size] = 0.0
    st.init(S0, P, 0.0, train.simulation.step, int(round(1.0 / train.simulation.step)))
    st.set_brake(5e5, emergency=True)
    pb = model.outputs.blocks["p_bc"]
    for k in range(len(res.t) - 1):
        st.set_command(res["u"][k, 0])
        assert st.step() == 0
    assert np.max(np.abs(st.outputs()[pb.slice()] - res["p_bc"][-1])) <= 1e-9 * np.max(res["p_bc"][-1])


def test_external_force_accelerates_a_free_train():
    """A constant external force on the last of three frictionless wagons accelerates the
    whole train by F / sum(m_eq) once the couplings have settled (HiL coupling input)."""
    d = train_dict([{"type": "Free", "payload": "50 %", "count": 3}], coupler="uic_static",
                   vehicle_types={"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)}},
                   simulation={"step": "5 ms", "duration": "1 s", "output_step": "5 ms"})
    train, cat = build(d)
    model = model_for(train.structure())
    st = Stepper(stepper_of(model))
    S0, P = pack(model, train, cat)
    st.init(S0, P, 0.0, 5e-3, 0)
    F = 50e3
    st.set_forces([0.0, 0.0, -F])               # pushing the train backwards from the tail
    for _ in range(4000):
        assert st.step() == 0
    inv = model.params.unpack(P, "veh").reshape(3, -1)[:, 1]   # inv_m_eq (Vehicle.RUNTIME[1])
    v = st.outputs()[model.outputs.blocks["v"].slice()]
    assert np.mean(v) == pytest.approx(-F / np.sum(1 / inv) * 20.0, rel=1e-3)


def test_bad_calls_are_refused():
    train, cat = reference(duration="1 s")
    model = model_for(train.structure())
    st = Stepper(stepper_of(model))
    S0, P = pack(model, train, cat)
    with pytest.raises(RuntimeError, match="BADARG"):
        st.set_command(0.5)                         # before init
    with pytest.raises(RuntimeError, match="BADARG"):
        st.init(S0, P, 0.0, 5e-3, 10 ** 6)          # delay beyond the ring buffer
    bad = P.copy()
    bad[0] = np.nan
    with pytest.raises(RuntimeError, match="BADARG"):
        st.init(S0, bad, 0.0, 5e-3, 0)
    st.init(S0, P, 0.0, 5e-3, 200)
    with pytest.raises(RuntimeError, match="BADARG"):
        st.set_brake(-1.0)


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_exported_library_replay_is_sanitizer_clean_and_allocation_free(tmp_path):
    train, cat = reference(duration="5 s")
    folder = export_library(train, cat, tmp_path)
    out = subprocess.run(["make", "-s", "check"], cwd=folder, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "runtime error" not in out.stderr and "AddressSanitizer" not in out.stderr, out.stderr[-3000:]
    got = dict(line.split()[:2] for line in out.stdout.splitlines())
    assert got["status"] == "0" and got["allocations_after_init"] == "0"
    res = Simulator(train, cat).run()          # records at every step, the last one included
    assert float(got["max_tension_N"]) == pytest.approx(res["F"].max(), rel=1e-9)
    assert float(got["max_compression_N"]) == pytest.approx(-res["F"].min(), rel=1e-9)
    # and the plain build is warning-free under -Wall -Wextra -Werror
    subprocess.run(["make", "-s", "replay"], cwd=folder, check=True, capture_output=True, timeout=600)


def test_play_equals_the_host_driven_steps(monkeypatch):
    """``play`` (the loop in C) gives exactly what set_command / get_outputs / step called
    from the host give, radio delay included, also across its calls of PLAY_CHUNK steps
    (here 3 of them); a bad output index is refused."""
    import symtrain.codegen.stepper as stepper
    tr, cat = reference(duration="3 s")
    model = model_for(tr.structure())
    S0, P = pack(model, tr, cat)
    h = tr.simulation.step
    d = delay_steps(tr, h)
    n = 400
    monkeypatch.setattr(stepper, "PLAY_CHUNK", 150)     # read at each call

    u = np.clip(np.sin(np.linspace(0, 6, n + 1))[:, None] * np.linspace(0.5, 1.0, model.nL)[None, :], -1, 1)
    idx = np.arange(model.outputs.size)
    a, b = Stepper(stepper_of(model)), Stepper(stepper_of(model))
    a.init(S0, P, 0.0, h, d)
    b.init(S0, P, 0.0, h, d)
    Y = a.play(u, idx)
    for k in range(n + 1):
        b.set_command(u[k])
        assert np.array_equal(b.outputs(), Y[k])
        if k < n:
            assert b.step() == 0
    assert np.array_equal(a.state(), b.state())
    with pytest.raises(RuntimeError, match="BADARG"):
        a.play(u[:2], [model.outputs.size])


def test_the_brake_tables_columns_reach_the_c_from_their_owners():
    """The C adds a brake event as (t, d_reduction, d_emergency)[...] to each table: the
    stepper takes the columns from the tables' owners (components/brake.py, pneumatic.py),
    writes their counts into the header (the library tests above drive both tables through
    SET_BRAKE), and refuses columns in another order."""
    import dataclasses

    from symtrain.components.brake import BRAKE_EVENTS
    from symtrain.components.pneumatic import COMMANDS
    d = yaml.safe_load(DEFAULT_TRAIN.read_text())
    d["brake"] = {"model": "coupled"}
    tr, _ = parse(d)
    spec = stepper_of(model_for(tr.structure()))
    assert spec.brake.columns == BRAKE_EVENTS.names and spec.pneumatic_cmd.columns == COMMANDS.names
    with pytest.raises(ValueError, match="the C adds events"):
        dataclasses.replace(spec, brake=spec.brake._replace(columns=("t", "d_emergency")))
    with pytest.raises(ValueError, match="the C adds events"):
        dataclasses.replace(spec, pneumatic_cmd=spec.pneumatic_cmd._replace(columns=("d_reduction", "t")))
