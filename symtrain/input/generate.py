"""The paper's rule for drawing a consist: wagons appended until a mass or length limit.

Used by the train file's ``train.generate`` section (one train) and by the population
generator of :mod:`symtrain.studies.population` (many trains).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from symtrain.core.limits import MAX_VEHICLES


def room_problem(max_length: float, shortest_wagon: float) -> str | None:
    """Why a drawing rule with this length limit could exceed the vehicle limit (or None):
    checked before drawing, so a huge ``max_length`` is an error, not a hang."""
    if max_length / shortest_wagon > MAX_VEHICLES:
        return (f"room for about {max_length / shortest_wagon:.0f} wagons; a train has at most "
                f"{MAX_VEHICLES} vehicles")
    return None


class PayloadDraw(str, enum.Enum):
    """How a drawn wagon's payload is chosen (:class:`PayloadRule`)."""
    UNIFORM = "uniform"     # a fraction of the capacity uniform in [low, high]
    CHOICE = "choice"       # one of the fractions ``choices``, each as likely

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class PayloadRule:
    """A drawn wagon's payload fraction of its capacity [-]: uniform in ``[low, high]``
    (the paper's validation: 0 .. 1) or one of ``choices``."""

    draw: PayloadDraw = PayloadDraw.UNIFORM
    low: float = 0.0
    high: float = 1.0
    choices: tuple = ()

    def record(self) -> tuple:
        """The rule as plain data, in the form study folders have recorded it (their
        population digest) since before the rule was a class: ``("uniform", low, high)``
        or ``("choice", [fractions])``."""
        if self.draw is PayloadDraw.UNIFORM:
            return (self.draw.value, self.low, self.high)
        return (self.draw.value, list(self.choices))

    def sample(self, rng: np.random.Generator) -> float:
        if self.draw is PayloadDraw.UNIFORM:
            return float(rng.uniform(self.low, self.high))
        return float(rng.choice(self.choices))


def generate_consist(rng: np.random.Generator, loco, wagon, max_mass: float, max_length: float,
                     payload_min: float, payload_max: float, n_head: int, n_rear: int) -> list[float]:
    """Payload fractions of the wagons of one train (single wagon type).

    Wagons with payload fraction ~ U(payload_min, payload_max) are appended while the
    train (``n_head + n_rear`` locomotives included) stays within ``max_mass`` [kg] and
    ``max_length`` [m]; the first wagon that would break either limit is not added.
    """
    rows = draw_wagons(rng, loco, {wagon.name: (1.0, wagon)}, max_mass, max_length,
                       PayloadRule(low=payload_min, high=payload_max), n_head + n_rear)
    return [f for _, f in rows]


def draw_wagons(rng, loco, wagons: dict, max_mass, max_length, payload: PayloadRule, n_loco):
    """Wagons ``(type name, payload fraction)`` drawn (type by the probabilities of
    ``wagons``: {name: (probability, entry)}, payload by ``payload``) and appended while the
    train (``n_loco`` locomotives of type ``loco`` included) stays within ``max_mass`` [kg]
    and ``max_length`` [m]; the first that would break either limit is not added."""
    names = list(wagons)
    probs = np.array([wagons[n][0] for n in names], dtype=float)
    probs /= probs.sum()
    mass = n_loco * loco.params["mass"]
    length = n_loco * loco.params["length"]
    out = []
    while True:
        name = names[int(rng.choice(len(names), p=probs))] if len(names) > 1 else names[0]
        w = wagons[name][1].params
        f = payload.sample(rng)
        m = w["tare"] + f * w["capacity"]
        if mass + m > max_mass or length + w["length"] > max_length:
            return out
        out.append((name, f))
        mass += m
        length += w["length"]
