"""Small trains for tests, written as the YAML a user would write."""
from __future__ import annotations

import copy

from symtrain.input.config import parse

NO_RESISTANCE = {"davis_a": 0, "davis_a_axle": "0 N", "davis_b": "0 s/m",
                 "drag_area_loaded": "0 m2", "drag_area_empty": "0 m2", "start_resistance": 0}


def train_dict(consist, *, manoeuvre=None, simulation=None, coupler="uic_screw",
               vehicle_types=None, coupler_types=None, track=None, name="test"):
    d = {"name": name,
         "train": {"consist": consist, "coupler": coupler},
         "manoeuvre": manoeuvre or {"kind": "custom", "profile": [{"t": "0 s", "command": 0}]},
         "simulation": simulation or {"step": "5 ms", "duration": "10 s", "output_step": "0.05 s"}}
    if vehicle_types:
        d["vehicle_types"] = vehicle_types
    if coupler_types:
        d["coupler_types"] = coupler_types
    if track:
        d["track"] = track
    return d


def build(d, file="<test>"):
    return parse(copy.deepcopy(d), file)


def wagons_only(n, payload="50 %", **kw):
    """A lead locomotive that never pulls, then n frictionless wagons."""
    vt = {"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)},
          "FreeLoco": {"base": "E402B", "params": dict(NO_RESISTANCE)}}
    vt.update(kw.pop("vehicle_types", {}))
    consist = [{"type": "FreeLoco", "role": "lead"}, {"type": "Free", "payload": payload, "count": n}]
    return train_dict(consist, vehicle_types=vt, **kw)


def free_wagons(payloads, coupler="uic_static", coupler_params=None, speeds=None, **kw):
    """Frictionless wagons only (no locomotive), optional per-wagon initial speeds."""
    vt = {"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)}}
    consist = []
    for i, p in enumerate(payloads):
        item = {"type": "Free", "payload": p}
        if speeds is not None:
            item["speed"] = speeds[i]
        consist.append(item)
    ct = None
    if coupler_params:
        ct = {"testc": {"base": coupler, "params": coupler_params}}
        coupler = "testc"
    return train_dict(consist, vehicle_types=vt, coupler=coupler, coupler_types=ct, **kw)


def run(d, **kw):
    from symtrain.simulation.simulator import Simulator
    train, cat = build(d)
    return Simulator(train, cat, **{k: v for k, v in kw.items() if k in ("backend", "options")}).run(
        **{k: v for k, v in kw.items() if k in ("duration", "step", "output_step")})
