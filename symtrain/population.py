"""Consists drawn at random under the paper's rules (mass or length limit)."""
from __future__ import annotations

import numpy as np


def generate_consist(rng: np.random.Generator, loco, wagon, max_mass: float, max_length: float,
                     payload_min: float, payload_max: float, n_head: int, n_rear: int) -> list[float]:
    """Payload fractions of the wagons of one train.

    Wagons with payload fraction ~ U(payload_min, payload_max) are appended while the
    train (``n_head + n_rear`` locomotives included) stays within ``max_mass`` [kg] and
    ``max_length`` [m]; the first wagon that would break either limit is not added.
    """
    n_loco = n_head + n_rear
    mass = n_loco * loco.params["mass"]
    length = n_loco * loco.params["length"]
    tare, cap, L = wagon.params["tare"], wagon.params["capacity"], wagon.params["length"]
    fractions = []
    while True:
        f = float(rng.uniform(payload_min, payload_max))
        m = tare + f * cap
        if mass + m > max_mass or length + L > max_length:
            return fractions
        fractions.append(f)
        mass += m
        length += L
