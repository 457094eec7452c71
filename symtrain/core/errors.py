"""Errors shown to a user without a traceback."""
from __future__ import annotations


class InputError(ValueError):
    """Bad input: names the file, the field path and what was expected."""

    def __init__(self, file, path: str, message: str):
        self.file, self.path, self.message = str(file), path, message
        super().__init__(f"{self.file}: {path}: {message}" if path else f"{self.file}: {message}")


class SimulationError(RuntimeError):
    """A run stopped: names the time, the vehicle or coupler and the quantity."""


class ComponentError(TypeError):
    """A component class (a user's or a plugin's) that does not follow the interface: names
    the class and what it should provide."""
