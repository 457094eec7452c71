"""Packing the runtime vectors with the per-value cache (model/pack.py, core/memo.py):
every column is what the component's own ``pack`` gives, whatever was packed before, and a
changed input is never met by a stale result."""
from dataclasses import replace

import numpy as np
import pytest
import yaml

from symtrain import DEFAULT_TRAIN, Simulator, parse
from symtrain.components import COUPLERS
from symtrain.components.locomotive import Locomotive
from symtrain.components.vehicle import Vehicle
from symtrain.core.memo import memo
from symtrain.core.options import BrakeModel
from symtrain.input.catalogue import Entry
from symtrain.model.pack import brake_signals, delayed, pack
from symtrain.model.tables import air_brake
from symtrain.studies.optimise import arranged


@pytest.fixture(scope="module")
def reference():
    d = yaml.safe_load(DEFAULT_TRAIN.read_text())
    d["manoeuvre"] = {"kind": "emergency_brake"}
    train, cat = parse(d)
    return train, cat, Simulator(train, cat).model


def _by_definition(model, train, cat):
    """The vehicle, locomotive and coupler blocks of P from each component's ``pack``."""
    delays, dist = brake_signals(train, cat)
    external = train.brake.model is not BrakeModel.EMPIRICAL
    veh = np.array([Vehicle.pack(v.type.params, v.payload, v.is_loco, cat.brake, v.brake_mode,
                                 train.manoeuvre.emergency, delays[k], dist[k], external, air_brake(train, v))
                    for k, v in enumerate(train.vehicles)]).T
    loco = np.array([Locomotive.pack(train.vehicles[i].type.params, cat.adhesion[train.adhesion], cat.contact,
                                     delayed(train.vehicles[i], train.simulation.step)) for i in train.locos]).T
    cp = {k: np.array([COUPLERS[k].pack(dict(train.couplers[i].params)) for i in model.groups[k]]).T
          for k in model.kinds}
    return veh, loco, cp


def _block(model, P, name):
    b = model.params.blocks[name]
    return model.params.unpack(P, name).reshape(b.rows, b.cols, order="F")


def _blocks(model, P):
    return _block(model, P, "veh"), _block(model, P, "loco"), {k: _block(model, P, f"cp_{k}") for k in model.kinds}


def test_rearranged_candidates_pack_as_their_components_define(reference):
    """Candidates of an optimisation (the same vehicles rearranged, locomotives moved, so
    each vehicle's brake-signal delay changes with its place) after one another: every
    block equals the components' own pack, bit for bit."""
    train, cat, model = reference
    rng = np.random.default_rng(3)
    n = len(train.vehicles) - 2
    for _ in range(4):
        cand = arranged(train, list(rng.permutation(n)), True)
        _, P = pack(model, cand, cat)
        got, want = _blocks(model, P), _by_definition(model, cand, cat)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        assert got[2].keys() == want[2].keys() and all(np.array_equal(got[2][k], want[2][k]) for k in want[2])


def test_a_changed_input_is_not_met_by_a_stale_result(reference):
    """The cache keys on values: another payload, another catalogue brake value or another
    vehicle type with the same name give new columns."""
    train, cat, model = reference
    _, P0 = pack(model, train, cat)
    i = next(k for k, v in enumerate(train.vehicles) if not v.is_loco)
    heavier = replace(train, vehicles=tuple(replace(v, payload=v.payload + 1000.0) if k == i else v
                                            for k, v in enumerate(train.vehicles)))
    veh = lambda P: _block(model, P, "veh")
    m = Vehicle.RUNTIME.index("m")
    assert veh(pack(model, heavier, cat)[1])[m, i] == veh(P0)[m, i] + 1000.0
    w = train.vehicles[i]
    stiffer = Entry(w.type.name, w.type.kind, {**w.type.params, "length": w.type.params["length"] * 1.01})
    other = replace(train, vehicles=tuple(replace(v, type=stiffer) if k == i else v
                                          for k, v in enumerate(train.vehicles)))
    L = Vehicle.RUNTIME.index("inv_L")
    assert veh(pack(model, other, cat)[1])[L, i] == 1.0 / stiffer.params["length"]
    old = cat.brake["bp_tau0_emergency"]
    try:
        cat.brake["bp_tau0_emergency"] = old * 2
        changed = veh(pack(model, train, cat)[1])
    finally:
        cat.brake["bp_tau0_emergency"] = old
    assert not np.array_equal(changed, veh(P0))
    assert np.array_equal(veh(pack(model, train, cat)[1]), veh(P0))


def test_an_entry_is_a_private_read_only_copy():
    params = {"a": 1.0}
    e = Entry("x", "wagon", params)
    params["a"] = 2.0                       # the caller's dict changes; the entry does not
    assert e.params["a"] == 1.0 and hash(e) == hash(Entry("x", "wagon", {"a": 1.0}))
    with pytest.raises(TypeError):
        e.params["a"] = 3.0


def test_memo_calls_through_for_unhashable_arguments_and_returns_read_only():
    calls = []

    @memo
    def f(x):
        calls.append(x)
        return np.array([1.0, 2.0])

    a, b = f(1.0), f(1.0)
    assert calls == [1.0] and a is b and not a.flags.writeable
    f([1.0]), f([1.0])                  # a list cannot be a key: computed each time
    assert len(calls) == 3
