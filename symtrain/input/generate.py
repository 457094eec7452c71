"""The paper's rule for drawing a consist: wagons appended until a mass or length limit.

Used by the train file's ``train.generate`` section (one train) and by the population
generator of :mod:`symtrain.studies.population` (many trains).
"""
from __future__ import annotations

import numpy as np

from symtrain.core.limits import MAX_VEHICLES


def room_problem(max_length: float, shortest_wagon: float) -> str | None:
    """Why a drawing rule with this length limit could exceed the vehicle limit (or None):
    checked before drawing, so a huge ``max_length`` is an error, not a hang."""
    if max_length / shortest_wagon > MAX_VEHICLES:
        return (f"room for about {max_length / shortest_wagon:.0f} wagons; a train has at most "
                f"{MAX_VEHICLES} vehicles")
    return None


def generate_consist(rng: np.random.Generator, loco, wagon, max_mass: float, max_length: float,
                     payload_min: float, payload_max: float, n_head: int, n_rear: int) -> list[float]:
    """Payload fractions of the wagons of one train (single wagon type).

    Wagons with payload fraction ~ U(payload_min, payload_max) are appended while the
    train (``n_head + n_rear`` locomotives included) stays within ``max_mass`` [kg] and
    ``max_length`` [m]; the first wagon that would break either limit is not added.
    """
    rows = draw_wagons(rng, loco, {wagon.name: (1.0, wagon)}, max_mass, max_length,
                       ("uniform", payload_min, payload_max), n_head + n_rear)
    return [f for _, f in rows]


def draw_wagons(rng, loco, wagons: dict, max_mass, max_length, payload, n_loco):
    names = list(wagons)
    probs = np.array([wagons[n][0] for n in names], dtype=float)
    probs /= probs.sum()
    mass = n_loco * loco.params["mass"]
    length = n_loco * loco.params["length"]
    out = []
    while True:
        name = names[int(rng.choice(len(names), p=probs))] if len(names) > 1 else names[0]
        w = wagons[name][1].params
        if payload[0] == "uniform":
            f = float(rng.uniform(payload[1], payload[2]))
        else:
            f = float(rng.choice(payload[1]))
        m = w["tare"] + f * w["capacity"]
        if mass + m > max_mass or length + w["length"] > max_length:
            return out
        out.append((name, f))
        mass += m
        length += w["length"]
