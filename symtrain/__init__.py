"""symtrain: longitudinal dynamics of freight trains with CasADi components and generated C.

Public entry points::

    from symtrain import load, Simulator
    train, catalogue = load("my_train.yaml")
    result = Simulator(train, catalogue).run()
    result["F"], result.max_tension, result.summary()

Stages, each its own package, imports flowing one way: :mod:`symtrain.input` (describe)
-> :mod:`symtrain.model` (build) -> :mod:`symtrain.codegen` (compile) ->
:mod:`symtrain.simulation` (run); :mod:`symtrain.ocp` and :mod:`symtrain.studies` build on
them, :mod:`symtrain.core` and :mod:`symtrain.components` are shared by all.
"""
from symtrain.input.config import DEFAULT_TRAIN, load, parse
from symtrain.simulation.results import Result, load_result
from symtrain.simulation.simulator import Simulator
from symtrain.input.builder import TrainBuilder

__version__ = "0.1.0"
__all__ = ["DEFAULT_TRAIN", "load", "parse", "Result", "load_result", "Simulator", "TrainBuilder", "__version__"]
