"""Helpers shared by the train and the pneumatic model: runtime tables (numpy) and the
mapping of a per-instance Function with shared inputs."""
from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from symtrain.core.layout import Table

if TYPE_CHECKING:
    from symtrain.input.train import Train


def trimmed(f: ca.Function, name: str = "p") -> tuple[ca.Function, list[int]]:
    """``f`` with its input ``name`` cut to the entries some output depends on, and the
    indices of those entries.  A stage Function that reads 3 of a vehicle's 26 runtime
    parameters then carries 3 through every call and every reverse sweep, not 26 (the
    adjoint of an unused entry is a structural zero that the generated code would still
    copy and add, per instance and per stage)."""
    i = f.index_in(name)
    rows = sorted({int(c) for o in range(f.n_out()) for c in f.jac_sparsity(o, i).get_col()})
    if len(rows) == f.size1_in(i):
        return f, rows
    ins = [ca.SX.sym(n, f.sparsity_in(k)) for k, n in enumerate(f.name_in())]
    full = ca.SX.zeros(f.size1_in(i))
    ins[i] = ca.SX.sym(name, len(rows))
    full[rows] = ins[i]
    outs = f.call([full if k == i else x for k, x in enumerate(ins)])
    return ca.Function(f.name(), ins, outs, list(f.name_in()), list(f.name_out())), rows


def mapped(f: ca.Function, name: str, n: int, shared: tuple[str, ...]) -> ca.Function:
    """``f`` mapped over ``n`` instances; the ``shared`` inputs (by name) are passed once
    instead of being copied n times."""
    return f.map(name, "serial", n, [f.index_in(s) for s in shared], [])


def step_table(table: Table, cap: int, times, **levels) -> np.ndarray:
    """``table`` of piecewise-constant commands: the event ``times`` in its first column
    and, in each column named in ``levels``, the *changes* of that command's levels (from
    zero before the first event); padded by the table's columns (zeros: no change).

    The kernels evaluate ``sum_j change_j H(t - t_j)``, so each column holds the jump at
    each event.
    """
    changes = {}
    for name, col in levels.items():
        col = list(col)
        changes[name] = [b - a for a, b in zip([0.0] + col[:-1], col)]
    return table.pack(cap, **{table.columns[0].name: list(times)}, **changes)


def loco_selection(train: Train) -> np.ndarray:
    """0/1 matrix (vehicles x locomotives) placing the locomotives: runtime data."""
    sel = np.zeros((len(train.vehicles), len(train.locos)))
    for j, i in enumerate(train.locos):
        sel[i, j] = 1.0
    return sel


def air_brake(train: Train, veh) -> bool:
    """Does ``veh`` brake pneumatically?  Wagons always; locomotives unless the train file
    switches their air brake off (``brake.locomotive_air_brake: false``)."""
    return not veh.is_loco or train.brake.locomotive_air_brake
