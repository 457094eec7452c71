"""Run stage: :class:`Simulator` (a train on a compiled kernel) -> :class:`Result`, the
plots, the offline pneumatic brake solve and the train-side standalone export.

May import :mod:`symtrain.core`, :mod:`symtrain.components`, :mod:`symtrain.input`,
:mod:`symtrain.model` and :mod:`symtrain.codegen`.
"""
from symtrain.simulation.results import Result, load_result
from symtrain.simulation.simulator import Simulator

__all__ = ["Simulator", "Result", "load_result"]
