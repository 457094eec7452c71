"""Build stage: a :class:`~symtrain.core.options.Structure` becomes a :class:`Model` of
CasADi Functions (assembly of the mapped components, layouts, the brake-pipe model), and
:func:`pack` turns a described train into its runtime vectors (S0, P).

May import :mod:`symtrain.core`, :mod:`symtrain.components` and :mod:`symtrain.input`.
"""
from functools import lru_cache

from symtrain.core.options import Structure
from symtrain.model.assembly import Model
from symtrain.model.pack import delay_steps, pack


@lru_cache(maxsize=32)
def model_for(structure: Structure) -> Model:
    """One Model per structure per process (Models are immutable, their Functions are
    built lazily and kept)."""
    return Model(structure)


__all__ = ["Model", "model_for", "pack", "delay_steps"]
