"""Optimal control of the driving on the same symbolic train model (see :mod:`.driving`)."""
from .driving import DrivingProblem, DrivingSolution

__all__ = ["DrivingProblem", "DrivingSolution"]
