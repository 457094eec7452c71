"""Optimal control of the driving on the same symbolic train model (see :mod:`.driving`)."""
from symtrain.ocp.driving import DrivingProblem, DrivingSolution, SingleShooting

__all__ = ["DrivingProblem", "SingleShooting", "DrivingSolution"]
