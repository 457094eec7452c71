"""The bundled, user-extensible catalogue of vehicles, couplers, adhesion and brake data.

Each catalogue value is written ``{value: "<quantity>", source: "<where from>"}`` so a
user can audit every number; :class:`Catalogue` keeps the source next to the SI value.
Extra folders (same layout: ``vehicles/*.yaml``, ``couplers.yaml``) are searched before
the bundled one, so a user can add a type or shadow a bundled one.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import yaml

from symtrain.components import COUPLERS
from symtrain.components.adhesion import ADHESION_PARAMS, CONTACT_PARAMS

ADHESION_SETS = ("dry", "wet", "ideal")   # the bundled Polach sets (ideal: no creep, no limit)
from symtrain.components.base import Param
from symtrain.components.brake import PARAMS as BRAKE_PARAMS
from symtrain.components.locomotive import LOCOMOTIVE_PARAMS
from symtrain.components.vehicle import WAGON_PARAMS
from symtrain.core.errors import InputError
from symtrain.input.units import UnitError, in_unit, parse_quantity

BUNDLED = Path(__file__).resolve().parent.parent / "data" / "catalogue"

# what each kind of vehicle type declares (the components own their parameter lists)
VEHICLE_PARAMS = {"wagon": WAGON_PARAMS, "locomotive": LOCOMOTIVE_PARAMS}


@dataclass(frozen=True)
class Entry:
    """A named set of SI parameters with the source of each.

    Immutable: the parameters are a read-only copy taken at construction, so an entry can
    key a cache by value (:func:`symtrain.core.memo.memo`).  Entries compare and hash by
    value (name, kind, parameters); the hash is computed once.
    """

    name: str
    kind: str
    params: MappingProxyType
    sources: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self):
        # a private copy: nobody holds the mapping behind it, so the values cannot change
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        object.__setattr__(self, "sources", MappingProxyType(dict(self.sources)))

    def __hash__(self):
        h = self.__dict__.get("_hash")
        if h is None:           # (unhashable values, e.g. a list, raise TypeError here)
            h = hash((self.name, self.kind, frozenset(self.params.items())))   # (equal in any order)
            object.__setattr__(self, "_hash", h)
        return h


def read_values(raw, spec: tuple[Param, ...], file, path: str, *, partial: bool = False) -> tuple[dict, dict]:
    """Parse ``{name: {value, source}}`` or ``{name: value}`` against the component's
    declared :class:`~symtrain.components.base.Param` s.

    Unknown names, missing names (unless ``partial``), values of the wrong dimension and
    values outside the declared bounds raise :class:`InputError` naming the field.
    """
    if not isinstance(raw, dict):
        raise InputError(file, path, f"expected a mapping of parameters, got {type(raw).__name__}")
    params = {p.name: p for p in spec}
    values, sources = {}, {}
    for name, item in raw.items():
        where = f"{path}.{name}"
        if name not in params:
            raise InputError(file, where, f"unknown parameter; expected one of {', '.join(sorted(params))}")
        src = ""
        if isinstance(item, dict):
            extra = set(item) - {"value", "source"}
            if "value" not in item or extra:
                raise InputError(file, where, "expected {value: ..., source: ...}")
            src = item.get("source", "")
            if not isinstance(src, str):
                raise InputError(file, f"{where}.source", f"expected text (where the value comes from), got {src!r}")
            item = item["value"]
        p = params[name]
        if p.dimension == "choice":
            value = item
        elif p.dimension.startswith("curve:"):
            value = _curve(item, p, file, where)
        else:
            try:
                value = parse_quantity(item, p.dimension)
            except UnitError as err:
                raise InputError(file, where, str(err)) from None
        problem = p.check(value, None if p.dimension in ("choice",) or p.dimension.startswith("curve:")
                          else (lambda x, raw=item, dim=p.dimension: in_unit(x, raw, dim)))
        if problem:
            raise InputError(file, where, f"{problem}, got {item!r}")
        values[name] = value
        sources[name] = src
    if not partial:
        for p in spec:
            if p.optional and p.name not in values:
                values[p.name], sources[p.name] = None, ""
        missing = sorted(set(params) - set(values))
        if missing:
            raise InputError(file, path, f"missing parameters: {', '.join(missing)}")
    return values, sources


def _curve(item, p: Param, file, where) -> tuple:
    """``[[x, y], ...]`` with units (``[["0 km/h", "280 kN"], ...]``) -> ((x, y), ...) SI."""
    _, dx, dy = p.dimension.split(":")
    if not isinstance(item, list) or not all(isinstance(r, list) and len(r) == 2 for r in item):
        raise InputError(file, where, f"expected a list of [{dx}, {dy}] pairs")
    try:
        return tuple((parse_quantity(x, dx), parse_quantity(y, dy)) for x, y in item)
    except UnitError as err:
        raise InputError(file, where, str(err)) from None


def _load_yaml(file: Path):
    try:
        with open(file, encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except yaml.YAMLError as err:
        raise InputError(file, "", f"not valid YAML: {err}") from None


class Catalogue:
    """Vehicle types, coupler sets, adhesion sets and brake data, in SI.

    Parameters
    ----------
    extra : sequence of path
        User catalogue folders, searched before the bundled one.
    """

    _bundled_cache = None

    @classmethod
    def bundled(cls) -> "Catalogue":
        """A fresh copy of the bundled catalogue (read from disk once per process)."""
        if cls._bundled_cache is None:
            cls._bundled_cache = cls()
        base = cls._bundled_cache
        new = cls.__new__(cls)
        new.vehicles, new.couplers = dict(base.vehicles), dict(base.couplers)
        new.contact, new.adhesion, new.brake = base.contact, base.adhesion, base.brake
        return new

    def __init__(self, extra=()):
        self.vehicles: dict[str, Entry] = {}
        self.couplers: dict[str, Entry] = {}
        # bundled first, then user folders override
        for folder in [BUNDLED, *map(Path, extra)]:
            if not folder.is_dir():
                raise InputError(folder, "", "catalogue folder does not exist")
            for f in sorted((folder / "vehicles").glob("*.yaml")):
                self._add_vehicle(f)
            if (folder / "couplers.yaml").exists():
                self._add_couplers(folder / "couplers.yaml")
        adh = _load_yaml(BUNDLED / "adhesion.yaml")
        self.contact = read_values(adh["contact"], CONTACT_PARAMS, BUNDLED / "adhesion.yaml", "contact")[0]
        self.adhesion = {k: read_values(adh[k], ADHESION_PARAMS, BUNDLED / "adhesion.yaml", k)[0]
                         for k in ADHESION_SETS}
        self.brake = read_values(_load_yaml(BUNDLED / "brake.yaml"), BRAKE_PARAMS, BUNDLED / "brake.yaml", "")[0]

    def _add_vehicle(self, file: Path):
        raw = _load_yaml(file)
        if not isinstance(raw, dict):
            raise InputError(file, "", "expected a mapping with name, kind, params")
        kind = raw.get("kind")
        if kind not in VEHICLE_PARAMS:
            raise InputError(file, "kind", f"expected 'wagon' or 'locomotive', got {kind!r}")
        name = raw.get("name")
        if not isinstance(name, str):
            raise InputError(file, "name", "expected the type name as a string")
        values, sources = read_values(raw.get("params"), VEHICLE_PARAMS[kind], file, "params")
        self.vehicles[name] = Entry(name, kind, MappingProxyType(values), MappingProxyType(sources))

    def _add_couplers(self, file: Path):
        raw = _load_yaml(file)
        for name, item in (raw or {}).items():
            kind = item.get("kind") if isinstance(item, dict) else None
            if kind not in COUPLERS:
                raise InputError(file, f"{name}.kind", f"expected one of {', '.join(COUPLERS)}, got {kind!r}")
            values, sources = read_values(item.get("params"), COUPLERS[kind].PARAMS, file, f"{name}.params")
            self.couplers[name] = Entry(name, kind, MappingProxyType(values), MappingProxyType(sources))

    def derive_vehicle(self, base: str, name: str, overrides: dict, file, path: str) -> Entry:
        """A new vehicle type from ``base`` with some parameters overridden."""
        if base not in self.vehicles:
            raise InputError(file, f"{path}.base", f"unknown vehicle type {base!r}; known: "
                             f"{', '.join(sorted(self.vehicles))}")
        b = self.vehicles[base]
        vals, srcs = read_values(overrides or {}, VEHICLE_PARAMS[b.kind], file, f"{path}.params", partial=True)
        return Entry(name, b.kind, MappingProxyType({**b.params, **vals}),
                     MappingProxyType({**b.sources, **{k: f"override in {file}" for k in vals}}))

    def derive_coupler(self, base: str, name: str, overrides: dict, file, path: str) -> Entry:
        if base not in self.couplers:
            raise InputError(file, f"{path}.base", f"unknown coupler {base!r}; known: {', '.join(sorted(self.couplers))}")
        b = self.couplers[base]
        vals, _ = read_values(overrides or {}, COUPLERS[b.kind].PARAMS, file, f"{path}.params", partial=True)
        return Entry(name, b.kind, MappingProxyType({**b.params, **vals}), b.sources)
