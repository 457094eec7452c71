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
from symtrain.model.pack import (_coupler_column, _coupler_states, _loco_column, _rest_deflection, _vehicle_column,
                                 brake_signals, delayed, pack)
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


def _fresh():
    """Forget every kept column (the next pack computes all of them anew)."""
    for f in (_vehicle_column, _loco_column, _coupler_column, _rest_deflection, _coupler_states):
        f.cache_clear()


def _changes(train, cat):
    """(label, change) for every input a kept column depends on; ``change()`` edits one
    value, keeping every name, and returns (the train to pack, undo or None)."""
    i = next(k for k, v in enumerate(train.vehicles) if not v.is_loco)
    w, c0 = train.vehicles[i], train.couplers[0]

    def vehicle(new):
        return replace(train, vehicles=tuple(new if j == i else v for j, v in enumerate(train.vehicles))), None

    def catalogue(d, key):
        old = d[key]
        d[key] = old * 1.1
        return train, lambda: d.__setitem__(key, old)

    longer = Entry(w.type.name, w.type.kind, {**w.type.params, "length": w.type.params["length"] * 1.01})
    stiffer = Entry(c0.name, c0.kind, {**c0.params, "buffer_stiffness": c0.params["buffer_stiffness"] * 1.1})
    return [("payload", lambda: vehicle(replace(w, payload=w.payload + 1000.0))),
            ("vehicle type, same name", lambda: vehicle(replace(w, type=longer))),
            ("coupler type, same name", lambda: (replace(train, couplers=(stiffer,) + train.couplers[1:]), None)),
            ("initial gap", lambda: (replace(train, initial_gaps=(0.01,) + (0.0,) * (len(train.couplers) - 1)), None)),
            ("catalogue brake", lambda: catalogue(cat.brake, "distributor_gain")),
            ("adhesion set", lambda: catalogue(cat.adhesion[train.adhesion], "mu0")),
            ("wheel-rail contact", lambda: catalogue(cat.contact, "youngs_modulus"))]


def test_a_changed_input_is_not_met_by_a_stale_result(reference):
    """Right after the unchanged train was packed (its columns kept), a train with one
    input changed packs exactly as with nothing kept (whole P and S0), and differently
    from the unchanged one."""
    train, cat, model = reference
    base = pack(model, train, cat)
    for label, change in _changes(train, cat):
        pack(model, train, cat)
        other, undo = change()
        try:
            kept = pack(model, other, cat)
            _fresh()
            anew = pack(model, other, cat)
        finally:
            if undo is not None:
                undo()
        assert all(np.array_equal(a, b) for a, b in zip(kept, anew)), label
        assert not all(np.array_equal(a, b) for a, b in zip(kept, base)), label
    _fresh()
    assert all(np.array_equal(a, b) for a, b in zip(pack(model, train, cat), base))


def test_an_entry_is_a_private_read_only_copy():
    params = {"a": 1.0}
    e = Entry("x", "wagon", params)
    params["a"] = 2.0                       # the caller's dict changes; the entry does not
    assert e.params["a"] == 1.0 and hash(e) == hash(Entry("x", "wagon", {"a": 1.0}))
    a, b = Entry("x", "wagon", {"a": 1.0, "b": 2.0}), Entry("x", "wagon", {"b": 2.0, "a": 1.0})
    assert a == b and hash(a) == hash(b)              # equal in any order, so one hash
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


def test_the_coupler_class_of_a_kind_is_part_of_the_key(reference, monkeypatch):
    """A kind bound to another class (a test's or a notebook's monkeypatch) packs with it."""
    train, cat, model = reference
    pack(model, train, cat)
    kind = train.couplers[0].kind

    class Zero(COUPLERS[kind]):
        @classmethod
        def pack(cls, phys):
            return np.zeros(len(cls.RUNTIME))

    monkeypatch.setitem(COUPLERS, kind, Zero)
    assert not _block(model, pack(model, train, cat)[1], f"cp_{kind}").any()
