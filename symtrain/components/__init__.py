"""Components: the physics of one instance each, as CasADi Functions (see :mod:`.base`).

May import :mod:`symtrain.core` only.  Importing this package imports every component
module, so each coupler class registers itself in :data:`COUPLERS`.
"""
from symtrain.components import adhesion, blackbox, brake, coupler, locomotive, pneumatic, vehicle  # noqa: F401
from symtrain.components.base import COUPLERS, Component, Coupler, Param, State, register_coupler

__all__ = ["COUPLERS", "Component", "Coupler", "Param", "State", "register_coupler"]
