"""Describe stage: the YAML train file, units and the catalogue become a
:class:`~symtrain.input.train.Train` (plain frozen data, SI).  No CasADi here.

May import :mod:`symtrain.core` and :mod:`symtrain.components` (whose parameter lists the
catalogue is validated against).
"""
from symtrain.input.config import DEFAULT_TRAIN, load, parse
from symtrain.input.train import Train

__all__ = ["DEFAULT_TRAIN", "load", "parse", "Train"]
