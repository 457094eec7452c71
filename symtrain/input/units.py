"""Quantities with units at the input/output boundary.

Everything inside symtrain is SI (m, s, kg, N, Pa, rad).  Units exist only where a
person reads or writes a number: the YAML input file, the catalogue and the printed
summary.  This module owns the conversion and nothing else.

A quantity is written as ``"<number> <unit>"`` (``"280 kN"``, ``"30 km/h"``,
``"5 bar"``, ``"2.5 ‰"``); a bare number is accepted only where the field's unit is
dimensionless.
"""
from __future__ import annotations

import math
import re

__all__ = ["UnitError", "DIMENSIONS", "parse_quantity", "to_unit", "unit_of", "in_unit", "example"]


class UnitError(ValueError):
    """A quantity string could not be read, or has the wrong dimension."""


# unit -> (factor to SI, dimension)
_UNITS: dict[str, tuple[float, str]] = {
    # mass
    "kg": (1.0, "mass"), "t": (1000.0, "mass"),
    # length
    "m": (1.0, "length"), "mm": (1e-3, "length"), "cm": (1e-2, "length"), "km": (1e3, "length"),
    # time
    "s": (1.0, "time"), "ms": (1e-3, "time"), "min": (60.0, "time"), "h": (3600.0, "time"),
    # speed
    "m/s": (1.0, "speed"), "mm/s": (1e-3, "speed"), "km/h": (1 / 3.6, "speed"),
    # acceleration
    "m/s2": (1.0, "acceleration"), "m/s^2": (1.0, "acceleration"), "m/s²": (1.0, "acceleration"),
    # force
    "N": (1.0, "force"), "kN": (1e3, "force"), "MN": (1e6, "force"),
    # stiffness
    "N/m": (1.0, "stiffness"), "kN/m": (1e3, "stiffness"), "kN/mm": (1e6, "stiffness"),
    "MN/m": (1e6, "stiffness"),
    # damping
    "N.s/m": (1.0, "damping"), "Ns/m": (1.0, "damping"), "kN.s/m": (1e3, "damping"),
    "kNs/m": (1e3, "damping"),
    # pressure
    "Pa": (1.0, "pressure"), "kPa": (1e3, "pressure"), "bar": (1e5, "pressure"),
    "MPa": (1e6, "pressure"), "GPa": (1e9, "pressure"),
    # power
    "W": (1.0, "power"), "kW": (1e3, "power"), "MW": (1e6, "power"),
    # area
    "m2": (1.0, "area"), "m^2": (1.0, "area"), "m²": (1.0, "area"), "cm2": (1e-4, "area"),
    # inertia
    "kg.m2": (1.0, "inertia"), "kg.m^2": (1.0, "inertia"), "kg·m²": (1.0, "inertia"),
    "t.m2": (1e3, "inertia"),
    # volume, temperature
    "l": (1e-3, "volume"), "L": (1e-3, "volume"), "m3": (1.0, "volume"), "m^3": (1.0, "volume"),
    "K": (1.0, "temperature"),
    "bar/s": (1e5, "pressure_rate"), "Pa/s": (1.0, "pressure_rate"),
    "mm2": (1e-6, "area"), "mm^2": (1e-6, "area"), "mm²": (1e-6, "area"), "cm²": (1e-4, "area"),
    # ratios
    "‰": (1e-3, "ratio"), "permille": (1e-3, "ratio"), "%": (1e-2, "ratio"), "-": (1.0, "ratio"),
    # angle
    "rad": (1.0, "angle"), "deg": (3.141592653589793 / 180.0, "angle"), "°": (3.141592653589793 / 180.0, "angle"),
    # specific resistance (force per weight) N/kN is a ratio of 1e-3
    "N/kN": (1e-3, "ratio"),
    # rate of pressure / force
    "kN/s": (1e3, "force_rate"), "N/s": (1.0, "force_rate"),
    "s/m": (1.0, "slowness"),
    "1/s": (1.0, "rate"), "Hz": (1.0, "rate"), "1/s2": (1.0, "rate2"), "1/s^2": (1.0, "rate2"),
}

DIMENSIONS = frozenset(d for _, d in _UNITS.values())

_NUM = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def parse_quantity(value, dimension: str, *, where: str = "") -> float:
    """Convert ``value`` (``"280 kN"`` or a number) to SI for ``dimension``.

    Parameters
    ----------
    value : str or float or int
        The quantity as written by a person.  A bare number is taken as SI only for the
        ``"ratio"`` dimension; everywhere else the unit is required, so that ``280`` is never
        silently read as 280 N when kN was meant.
    dimension : str
        Expected dimension, one of :data:`DIMENSIONS`.
    where : str
        Field path used in error messages.

    Returns
    -------
    float
        Value in SI units.
    """
    if dimension not in DIMENSIONS:
        raise ValueError(f"unknown dimension {dimension!r}")
    prefix = f"{where}: " if where else ""
    if isinstance(value, bool):
        raise UnitError(f"{prefix}expected a {dimension} with a unit, got {value!r}")
    if isinstance(value, (int, float)):
        if dimension == "ratio":
            return _finite(float(value), value, prefix)
        raise UnitError(f"{prefix}expected a {dimension} with a unit (e.g. {example(dimension)!r}), "
                        f"got the bare number {value!r}")
    if not isinstance(value, str):
        raise UnitError(f"{prefix}expected a {dimension} such as {example(dimension)!r}, got {value!r}")
    m = _NUM.match(value)
    if not m:
        raise UnitError(f"{prefix}cannot read {value!r} as a {dimension} (e.g. {example(dimension)!r})")
    number, unit = float(m.group(1)), m.group(2)
    if unit == "" and dimension == "ratio":
        return _finite(number, value, prefix)
    if unit not in _UNITS:
        raise UnitError(f"{prefix}unknown unit {unit!r} in {value!r}; a {dimension} takes one of "
                        f"{', '.join(_units_of(dimension))}")
    factor, dim = _UNITS[unit]
    if dim != dimension:
        raise UnitError(f"{prefix}{value!r} is a {dim}, expected a {dimension} "
                        f"({', '.join(_units_of(dimension))})")
    return _finite(number * factor, value, prefix)


def _finite(x: float, value, prefix: str) -> float:
    if not math.isfinite(x):
        raise UnitError(f"{prefix}expected a finite number, got {value!r}")
    return x


def in_unit(value_si: float, written, dimension: str) -> str:
    """``value_si`` (a limit, for a message) in the unit ``written`` was given in."""
    unit = unit_of(written, dimension)
    return f"{to_unit(value_si, unit):g}" + ("" if unit == "-" else f" {unit}")


def unit_of(value, dimension: str) -> str:
    """The unit ``value`` was written in, if it is one of ``dimension`` (else the SI one)."""
    if isinstance(value, str):
        m = _NUM.match(value)
        if m and _UNITS.get(m.group(2), (0, ""))[1] == dimension:
            return m.group(2)
    return next((u for u, (f, d) in _UNITS.items() if d == dimension and f == 1.0), "")


def to_unit(value_si: float, unit: str) -> float:
    """Express an SI value in ``unit`` (for printing only)."""
    return value_si / _UNITS[unit][0]


def _units_of(dimension: str) -> list[str]:
    return [u for u, (_, d) in _UNITS.items() if d == dimension]


def example(dimension: str) -> str:
    """A quantity of ``dimension`` as a person writes it (for messages)."""
    return f"1 {_units_of(dimension)[0]}"
