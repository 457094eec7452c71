"""The runtime tables: one :class:`~symtrain.core.layout.Table` each, declared by the
component whose law reads it, through which every table is packed and sliced."""
import dataclasses

import casadi as ca
import numpy as np
import pytest

from symtrain import DEFAULT_TRAIN
from symtrain.components.brake import BRAKE_EVENTS
from symtrain.components.locomotive import Driver
from symtrain.components.pneumatic import COMMANDS
from symtrain.components.vehicle import Vehicle
from symtrain.core.layout import Column, Table
from symtrain.input.config import load
from symtrain.model import model_for, pack
from symtrain.model.pack import brake_table, limit_table, profile_table, track_table
from symtrain.model.tables import step_table

DEMO = Table("demo", (Column("t", "s", pad="last"), Column("x", "m"), Column("y", "-", group="why")),
             overflow="{n} demo {group} points, capacity {cap}")
OWNED = {"track": Vehicle.TRACK, "brake": BRAKE_EVENTS, "profile": Driver.PROFILE, "limits": Driver.LIMITS}


def test_pack_pads_each_column_by_its_rule_and_split_gives_back_what_was_packed():
    v = DEMO.pack(4, t=[1.0, 2.0], x=[3.0], y=[])
    assert v.tolist() == [1, 2, 2, 2, 3, 0, 0, 0, 0, 0, 0, 0]       # last repeated; zeros
    assert DEMO.size(4) == v.size == 12
    cols = DEMO.split(v, 4)
    assert list(cols) == ["t", "x", "y"]
    assert cols["x"].tolist() == [3, 0, 0, 0]
    assert v[DEMO.index("x", 4, 0)] == 3.0 and DEMO.index("y", 4, 3) == 11
    sym = DEMO.sym(4)
    assert sym.shape == (12, 1)
    got = ca.Function("f", [sym], [DEMO.split(sym, 4)["x"]])(v)
    assert np.array(got).ravel().tolist() == [3, 0, 0, 0]             # the same slice, symbolic
    lay = DEMO.layout(4)
    assert [(b.name, b.offset, b.rows, b.unit) for b in lay.blocks.values()] == [
        ("t", 0, 4, "s"), ("x", 4, 4, "m"), ("y", 8, 4, "-")]


def test_a_table_refuses_what_it_cannot_hold():
    with pytest.raises(ValueError, match=r"^3 demo why points, capacity 2$"):
        DEMO.pack(2, t=[1.0], x=[1.0], y=[1.0, 2.0, 3.0])
    with pytest.raises(KeyError, match="missing"):
        DEMO.pack(2, t=[1.0], x=[1.0])
    with pytest.raises(KeyError, match="not columns"):
        DEMO.pack(2, t=[1.0], x=[1.0], y=[], z=[])
    with pytest.raises(ValueError, match="no entry to repeat"):
        DEMO.pack(2, t=[], x=[], y=[])
    with pytest.raises(ValueError, match="expected 6 entries, got 5"):
        DEMO.split(np.zeros(5), 2)
    with pytest.raises(IndexError):
        DEMO.index("t", 2, 2)
    with pytest.raises(ValueError, match="pad"):
        Column("bad", pad="mean")


def test_a_table_longer_than_its_capacity_is_refused_with_its_message():
    tr, _ = load(DEFAULT_TRAIN)
    tr = _with_track(tr, gradient=((-2e3, 0.0), (100.0, 0.005), (200.0, 0.0)), curves=((10.0, 20.0, 500.0),))
    with pytest.raises(ValueError, match=r"^track gradient table has 3 entries, capacity 2$"):
        track_table(tr, 2)
    with pytest.raises(ValueError, match=r"^track curve table has 2 entries, capacity 1$"):
        Vehicle.TRACK.pack(1, s_grade=[0.0], d_grade=[0.0], s_curve=[1.0, 2.0], d_curve=[1.0, -1.0])
    with pytest.raises(ValueError, match=r"^2 speed-limit sections, capacity 1$"):
        limit_table(_with_track(tr, speed_limits=((0.0, 20.0), (500.0, 10.0))), 1)
    with pytest.raises(ValueError, match=r"^\d+ profile points, capacity 1$"):
        profile_table(tr, 1, 1.0)
    with pytest.raises(ValueError, match=r"^2 brake events, capacity 1$"):
        step_table(BRAKE_EVENTS, 1, [0.0, 1.0], d_reduction=[1e5, 0.0])
    with pytest.raises(ValueError, match=r"^2 brake events, capacity 1$"):
        step_table(COMMANDS, 1, [0.0, 1.0], d_reduction=[1e5, 0.0], d_emergency=[0.0, 0.0])


def test_step_table_holds_the_jumps_of_the_levels():
    v = step_table(COMMANDS, 3, [1.0, 2.0], d_reduction=[1e5, 4e4], d_emergency=[1.0, 0.0])
    c = COMMANDS.split(v, 3)
    assert c["t"].tolist() == [1, 2, 0]
    assert c["d_reduction"].tolist() == [1e5, -6e4, 0]
    assert c["d_emergency"].tolist() == [1, -1, 0]


def test_every_table_of_the_parameter_vector_is_its_owners_declaration():
    """The model's parameter blocks are the owners' tables at the structure's capacities,
    and the packed default train reads back column by column."""
    tr, cat = load(DEFAULT_TRAIN)
    model = model_for(tr.structure())
    tc = model.structure.tables
    caps = {"track": tc.track, "brake": tc.brake_events, "profile": tc.profile, "limits": tc.limits}
    _, P = pack(model, tr, cat)
    for name, table in OWNED.items():
        assert table.name == name
        assert model.params.blocks[name].size == table.size(caps[name])
        assert all(c.unit for c in table.columns), name
    prof = Driver.PROFILE.split(model.params.unpack(P, "profile"), tc.profile)
    assert np.all(np.diff(prof["t"]) >= 0)                       # padding repeats the last point
    assert prof["t"][-1] == prof["t"][-2]
    np.testing.assert_array_equal(model.params.unpack(P, "track"), track_table(tr, tc.track))
    np.testing.assert_array_equal(model.params.unpack(P, "brake"), brake_table(tr, tc.brake_events))
    assert Driver.LIMITS.split(model.params.unpack(P, "limits"), tc.limits)["s_limit"][0] == -1e9


def _with_track(tr, **kw):
    return dataclasses.replace(tr, track=dataclasses.replace(tr.track, **kw))
