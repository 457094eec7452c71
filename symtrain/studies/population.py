"""Populations of trains drawn under the paper's rules (mass or length limit).

A population is plain data: one row per train with everything needed to rebuild its
consist (``PopulationRow.consist()``), saved as CSV by :func:`save_population`.
"""
from __future__ import annotations

import csv
import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from symtrain.input.generate import PayloadRule, draw_wagons


@dataclass(frozen=True)
class Rule:
    """How to draw a train (every field of the paper's validation rule, and more).

    ``wagons``: {type: probability}; ``payload``: a :class:`~symtrain.input.generate.PayloadRule`;
    ``middle``: positions of extra remote locomotives as fractions of the wagon sequence.
    """

    locomotive: str = "E402B"
    wagons: tuple = (("Sgmmns", 1.0),)
    max_mass: float = 3200e3
    max_length: float = 1500.0
    payload: PayloadRule = PayloadRule()
    head_locomotives: int = 2
    rear_locomotives: int = 1
    middle: tuple = ()
    radio_delay: float = 1.0


@dataclass
class PopulationRow:
    train_id: int
    seed: int
    locomotive: str
    wagons: list            # [(type, payload fraction)] head to tail
    head: int
    middle: list            # wagon indices before which a remote loco stands
    rear: int
    radio_delay: float
    mass_t: float = 0.0
    length_m: float = 0.0
    n_vehicles: int = 0

    def consist(self) -> list[dict]:
        """The consist as YAML-style entries (roles: lead, multiple, remote)."""
        out = [{"type": self.locomotive, "role": "lead" if j == 0 else "multiple"} for j in range(self.head)]
        for k, (name, f) in enumerate(self.wagons):
            if k in self.middle:
                out.append({"type": self.locomotive, "role": "remote", "radio_delay": f"{self.radio_delay} s"})
            out.append({"type": name, "payload": f"{100 * f:.6f} %"})
        out += [{"type": self.locomotive, "role": "remote", "radio_delay": f"{self.radio_delay} s"}
                for _ in range(self.rear)]
        return out


def generate_population(rule: Rule, size: int, seed: int, catalogue) -> list[PopulationRow]:
    """``size`` trains; train i is drawn from its own child seed, so any row can be
    regenerated alone and the population is reproducible from ``seed``."""
    loco = catalogue.vehicles[rule.locomotive]
    wagons = {n: (p, catalogue.vehicles[n]) for n, p in rule.wagons}
    n_loco = rule.head_locomotives + rule.rear_locomotives + len(rule.middle)
    rows = []
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(size)):
        child = int(ss.generate_state(1)[0])
        rng = np.random.default_rng(child)
        drawn = draw_wagons(rng, loco, wagons, rule.max_mass, rule.max_length, rule.payload, n_loco)
        n = len(drawn)
        middle = sorted({int(round(fr * n)) for fr in rule.middle})
        mass = n_loco * loco.params["mass"] + sum(wagons[w][1].params["tare"] + f * wagons[w][1].params["capacity"]
                                                  for w, f in drawn)
        length = n_loco * loco.params["length"] + sum(wagons[w][1].params["length"] for w, _ in drawn)
        rows.append(PopulationRow(i, child, rule.locomotive, drawn, rule.head_locomotives, middle,
                                  rule.rear_locomotives, rule.radio_delay, mass / 1e3, length, n + n_loco))
    return rows


FIELDS = ("train_id", "seed", "locomotive", "head", "middle", "rear", "radio_delay",
          "n_vehicles", "mass_t", "length_m", "wagons")


def save_population(rows: list[PopulationRow], path) -> None:
    """One CSV row per train; ``wagons`` and ``middle`` as JSON (exact round trip)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=".population-", dir=path.parent)
    with os.fdopen(fd, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(FIELDS)
        for r in rows:
            d = asdict(r)
            w.writerow([json.dumps(d[k]) if k in ("wagons", "middle") else d[k] for k in FIELDS])
    os.replace(tmp, path)


def load_population(path) -> list[PopulationRow]:
    rows = []
    with open(path, newline="") as fh:
        for d in csv.DictReader(fh):
            rows.append(PopulationRow(int(d["train_id"]), int(d["seed"]), d["locomotive"],
                                      [tuple(x) for x in json.loads(d["wagons"])], int(d["head"]),
                                      json.loads(d["middle"]), int(d["rear"]), float(d["radio_delay"]),
                                      float(d["mass_t"]), float(d["length_m"]), int(d["n_vehicles"])))
    return rows
