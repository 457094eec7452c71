"""Helpers shared by the train and the pneumatic model: runtime tables (numpy) and the
mapping of a per-instance Function with shared inputs."""
from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from symtrain.input.train import Train


def mapped(f: ca.Function, name: str, n: int, shared: tuple[str, ...]) -> ca.Function:
    """``f`` mapped over ``n`` instances; the ``shared`` inputs (by name) are passed once
    instead of being copied n times."""
    return f.map(name, "serial", n, [f.index_in(s) for s in shared], [])


def step_table(times, columns, cap: int, what: str) -> np.ndarray:
    """Times and per-column *changes* of piecewise-constant commands, padded to ``cap``.

    The kernels evaluate ``sum_j change_j H(t - t_j)``, so each column holds the jump at
    each event; padding entries have zero change.
    """
    if len(times) > cap:
        raise ValueError(f"{len(times)} {what}, capacity {cap}")
    pad = [0.0] * (cap - len(times))
    out = list(times) + pad
    for col in columns:
        col = list(col)
        out += [b - a for a, b in zip([0.0] + col[:-1], col)] + pad
    return np.array(out)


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
