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

from .components.coupler import COUPLERS
from .errors import InputError
from .units import UnitError, parse_quantity

BUNDLED = Path(__file__).parent / "data" / "catalogue"

BLOCK_TYPES = ("cast_iron", "composite")
LOAD_DEVICES = ("changeover", "proportional", "none")

_COMMON = {
    "length": "length", "axles": "ratio", "wheel_diameter": "length",
    "davis_a": "ratio", "davis_a_axle": "force", "davis_b": "slowness",
    "drag_area_loaded": "area", "drag_area_empty": "area",
    "start_resistance": "ratio", "start_speed": "speed", "capacity": "mass",
    "brake_cylinder_area": "area", "brake_return_spring": "force",
    "brake_rigging_ratio": "ratio", "brake_rigging_efficiency": "ratio",
    "brake_blocks": "ratio", "brake_block_type": "block", "bc_max_loaded": "pressure",
    "bc_max_empty": "pressure", "empty_loaded_threshold": "mass", "load_device": "device",
}
VEHICLE_PARAMS = {
    "wagon": {**_COMMON, "tare": "mass", "rotating_mass_factor_loaded": "ratio",
              "rotating_mass_factor_empty": "ratio"},
    "locomotive": {**_COMMON, "mass": "mass", "gear_ratio": "ratio",
                   "wheelset_inertia": "inertia", "rotor_inertia": "inertia",
                   "rotating_mass_factor": "ratio", "max_tractive_effort": "force",
                   "traction_power": "power", "ed_brake_effort": "force",
                   "ed_brake_power": "power", "ed_fade_low": "speed", "ed_fade_high": "speed"},
}
ADHESION_PARAMS = {"kA": "ratio", "kS": "ratio", "mu0": "ratio", "A": "ratio", "B": "slowness"}
CONTACT_PARAMS = {"youngs_modulus": "pressure", "poisson_ratio": "ratio",
                  "shear_modulus": "pressure", "rail_crown_radius": "length",
                  "creep_speed_floor": "speed"}
BRAKE_PARAMS = {
    "signal_speed_emergency": "speed", "signal_speed_service": "speed",
    "bp_tau0_emergency": "time", "bp_tau0_service": "time",
    "bp_tau_per_m_emergency": "slowness", "bp_tau_per_m_service": "slowness",
    "distributor_gain": "ratio", "fill_time_G": "time", "fill_time_P": "time",
    "release_time_G": "time", "release_time_P": "time", "emergency_reduction": "pressure",
    "full_service_reduction": "pressure",
}


@dataclass(frozen=True)
class Entry:
    """A named set of SI parameters with the source of each."""

    name: str
    kind: str
    params: MappingProxyType
    sources: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))


# parameters that must be strictly positive (others must be >= 0, except angles)
POSITIVE = {"tare", "mass", "length", "axles", "wheel_diameter", "brake_blocks", "start_speed",
            "buffer_preload_onset", "buffer_stiffness", "buffer_k1", "buffer_c1", "buffer_k2",
            "buffer_c2", "buffer_friction_speed", "buffer_stroke", "buffer_end_stiffness",
            "drawgear_preload_onset", "drawgear_stiffness", "drawgear_travel",
            "drawgear_end_stiffness", "screw_stiffness", "drawgear_hysteresis_speed",
            "draftgear_preload_onset", "draftgear_stiffness_initial", "draftgear_stiffness_final",
            "draftgear_stroke", "draftgear_end_stiffness", "hysteresis_speed",
            "youngs_modulus", "shear_modulus", "rail_crown_radius", "creep_speed_floor",
            "max_tractive_effort", "traction_power", "wheelset_inertia"}


def read_values(raw, spec: dict, file, path: str, *, partial: bool = False) -> tuple[dict, dict]:
    """Parse ``{name: {value, source}}`` or ``{name: value}`` against ``spec``.

    Unknown names, missing names (unless ``partial``) and values of the wrong dimension
    raise :class:`InputError` naming the field.
    """
    if not isinstance(raw, dict):
        raise InputError(file, path, f"expected a mapping of parameters, got {type(raw).__name__}")
    values, sources = {}, {}
    for name, item in raw.items():
        where = f"{path}.{name}"
        if name not in spec:
            raise InputError(file, where, f"unknown parameter; expected one of {', '.join(sorted(spec))}")
        src = ""
        if isinstance(item, dict):
            extra = set(item) - {"value", "source"}
            if "value" not in item or extra:
                raise InputError(file, where, "expected {value: ..., source: ...}")
            src = str(item.get("source", ""))
            item = item["value"]
        dim = spec[name]
        if dim in ("block", "device"):
            options = BLOCK_TYPES if dim == "block" else LOAD_DEVICES
            if item not in options:
                raise InputError(file, where, f"expected one of {', '.join(options)}, got {item!r}")
            values[name] = item
        else:
            try:
                values[name] = parse_quantity(item, dim)
            except UnitError as err:
                raise InputError(file, where, str(err)) from None
            if name in POSITIVE and values[name] <= 0:
                raise InputError(file, where, f"must be positive, got {item!r}")
            if dim != "angle" and values[name] < 0:
                raise InputError(file, where, f"must not be negative, got {item!r}")
        sources[name] = src
    if not partial:
        missing = sorted(set(spec) - set(values))
        if missing:
            raise InputError(file, path, f"missing parameters: {', '.join(missing)}")
    return values, sources


def _load_yaml(file: Path):
    try:
        with open(file, encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except yaml.YAMLError as err:
        raise InputError(file, "", f"not valid YAML: {err}") from None


def max_cylinder_pressure(veh) -> float:
    """Load device: maximum brake-cylinder pressure [Pa gauge] of a vehicle.

    ``changeover``: empty setting below the threshold gross mass, loaded above;
    ``proportional``: linear in the payload between the empty and loaded settings
    (automatic load-proportional braking); ``none``: always the loaded setting.
    """
    p = veh.type.params
    dev = p["load_device"]
    if dev == "none":
        return p["bc_max_loaded"]
    if dev == "proportional" and p["capacity"] > 0:
        f = min(1.0, max(0.0, veh.payload / p["capacity"]))
        return p["bc_max_empty"] + f * (p["bc_max_loaded"] - p["bc_max_empty"])
    return p["bc_max_loaded"] if veh.mass >= p["empty_loaded_threshold"] else p["bc_max_empty"]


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
                         for k in ("dry", "wet")}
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
            spec = {p.name: p.dimension for p in COUPLERS[kind].PARAMS}
            values, sources = read_values(item.get("params"), spec, file, f"{name}.params")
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
        spec = {p.name: p.dimension for p in COUPLERS[b.kind].PARAMS}
        vals, _ = read_values(overrides or {}, spec, file, f"{path}.params", partial=True)
        return Entry(name, b.kind, MappingProxyType({**b.params, **vals}), b.sources)
