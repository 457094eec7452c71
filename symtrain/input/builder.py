"""Build a train from Python with the same validation and units as the YAML file.

The builder writes the input file's mapping, field by field, and :meth:`TrainBuilder.build`
reads it with the one reader (:func:`symtrain.input.config.parse`): a value the YAML file
would refuse is refused here with the same message (the field path names the builder's
field), and :meth:`TrainBuilder.to_yaml` gives a file that reads back to the same train.

    b = (TrainBuilder("my train")
         .locomotive("E402B")                      # the first is the lead
         .wagons("Sgmmns", payload="80 %", count=20)
         .locomotive("E402B", role="remote", radio_delay="1 s")
         .coupler("uic_screw")
         .manoeuvre(kind="start", acceleration="0.1 m/s2")
         .simulation(duration="60 s"))
    b.set_payload(5, "30 %")                       # the sixth vehicle
    train, catalogue = b.build()
    Path("my_train.yaml").write_text(b.to_yaml())
"""
from __future__ import annotations

import copy

import yaml

from symtrain.input.config import parse
from symtrain.input.reader import read_yaml

__all__ = ["TrainBuilder"]


class TrainBuilder:
    """A train input being written (see the module docstring).  Every method returns the
    builder; nothing is checked until :meth:`build` (which checks everything)."""

    def __init__(self, name: str = "train"):
        self._d: dict = {"name": name, "train": {"consist": []},
                         "manoeuvre": {"kind": "start"}}

    @classmethod
    def from_yaml(cls, path) -> "TrainBuilder":
        """Start from an existing input file (strictly read)."""
        b = cls()
        b._d = read_yaml(path)
        b._file = str(path)
        return b

    # --- consist
    def _consist(self) -> list:
        tr = self._d.setdefault("train", {})
        if "generate" in tr:
            raise ValueError("this train is drawn by train.generate; build its consist explicitly")
        return tr.setdefault("consist", [])

    def locomotive(self, type: str = "E402B", role: str | None = None, radio_delay: str | None = None,
                   count: int = 1) -> "TrainBuilder":
        """Append locomotives (the first of the train is the lead unless ``role`` says)."""
        c = self._consist()
        for _ in range(count):
            e = {"type": type, "role": role or ("lead" if not c else "multiple")}
            if radio_delay is not None:
                e["radio_delay"] = radio_delay
            c.append(e)
        return self

    def wagons(self, type: str = "Sgmmns", payload: str = "0 %", count: int = 1) -> "TrainBuilder":
        """Append ``count`` wagons with a payload (a fraction of capacity: ``"80 %"``)."""
        self._consist().append({"type": type, "payload": payload, "count": count})
        return self

    def _entries(self) -> list:
        """The consist with every ``count`` expanded (one entry per vehicle)."""
        out = []
        for e in self._consist():
            n = e.get("count", 1)
            out += [{k: v for k, v in e.items() if k != "count"} for _ in range(n if isinstance(n, int) else 1)]
        return out

    def set_payload(self, index: int, payload: str) -> "TrainBuilder":
        """Payload of the vehicle at ``index`` (0 = head), e.g. ``"30 %"``."""
        entries = self._entries()
        if not 0 <= index < len(entries) or "role" in entries[index]:
            raise IndexError(f"vehicle {index} is not a wagon of this train")
        entries[index]["payload"] = payload
        self._d["train"]["consist"] = entries
        return self

    def coupler(self, kind: str, at: int | None = None) -> "TrainBuilder":
        """The coupler type of the whole train, or of the interface ``at`` (0 = behind the head)."""
        tr = self._d["train"]
        if at is None:
            tr["coupler"] = kind
        else:
            tr.setdefault("couplers", {})[at] = kind
        return self

    # --- sections
    def _section(self, key: str, **fields) -> "TrainBuilder":
        self._d[key] = {**(self._d.get(key) or {}), **fields}
        return self

    def track(self, **fields) -> "TrainBuilder":
        return self._section("track", **fields)

    def manoeuvre(self, **fields) -> "TrainBuilder":
        self._d["manoeuvre"] = dict(fields)
        return self

    def simulation(self, **fields) -> "TrainBuilder":
        return self._section("simulation", **fields)

    def brake(self, **fields) -> "TrainBuilder":
        return self._section("brake", **fields)

    def vehicle_type(self, name: str, base: str, **params) -> "TrainBuilder":
        self._d.setdefault("vehicle_types", {})[name] = {"base": base, "params": dict(params)}
        return self

    # --- out
    def as_dict(self) -> dict:
        return copy.deepcopy(self._d)

    def build(self):
        """(Train, Catalogue), validated exactly as the YAML file would be."""
        return parse(self.as_dict(), getattr(self, "_file", "<builder>"))

    def to_yaml(self) -> str:
        """The input file of this train (reads back to the same train)."""
        return yaml.safe_dump(self._d, sort_keys=False, allow_unicode=True)
