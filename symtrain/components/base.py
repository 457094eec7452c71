"""What a component is: declared parameters, states and one symbolic law.

A component class declares

* ``PARAMS``  - the physical parameters it reads from the catalogue (name, dimension,
  meaning), used to validate data files and to document the component;
* ``RUNTIME`` - the names of the entries of its runtime parameter vector (derived from
  ``PARAMS`` by :meth:`pack`; this is what the compiled kernel receives);
* ``STATES``  - names of its own continuous states;
* :meth:`function` - a CasADi ``Function`` for *one* instance.  The train model maps
  it over all instances, so the generated C holds one copy whatever the train length.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Param:
    """A physical parameter read from the catalogue.

    ``dimension`` is a :mod:`symtrain.units` dimension; values are SI once loaded.
    """

    name: str
    dimension: str
    doc: str


class Component:
    """Base protocol; subclasses fill the class attributes and the two methods."""

    KIND: str = ""
    PARAMS: tuple[Param, ...] = ()
    RUNTIME: tuple[str, ...] = ()
    STATES: tuple[str, ...] = ()

    @classmethod
    def pack(cls, phys: dict) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError



def vector(names: tuple[str, ...], values: dict) -> np.ndarray:
    """Stack ``values`` in the order of ``names`` (KeyError names the missing entry)."""
    return np.array([float(values[n]) for n in names], dtype=float)
