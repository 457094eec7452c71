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
__version__ = "0.1.0"

# the public names, imported when first used (PEP 562): ``symtrain --help`` or a command that
# never simulates need not import CasADi, scipy and the components
_LAZY = {"DEFAULT_TRAIN": "symtrain.input.config", "load": "symtrain.input.config", "parse": "symtrain.input.config",
         "Result": "symtrain.simulation.results", "load_result": "symtrain.simulation.results",
         "Simulator": "symtrain.simulation.simulator", "TrainBuilder": "symtrain.input.builder"}
__all__ = [*_LAZY, "__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'symtrain' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
