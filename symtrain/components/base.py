"""What a component is: declared parameters, states, packing and one symbolic law.

Every component class (couplers, vehicle body, locomotive, driver, brakes, pneumatics)
declares, in the same style:

* ``PARAMS``  - :class:`Param` s: the physical parameters it reads from the catalogue
  (name, dimension, bounds, meaning); the catalogue validates data files against them and
  the documentation lists them;
* ``RUNTIME`` - names of the entries of its runtime parameter vector, what the compiled
  kernel receives; ``pack`` derives them from the physical parameters (SI);
* ``STATES``  - :class:`State` s: its own continuous states (name, unit, typical size);
* ``function(law)`` (or several, e.g. ``slow``) - CasADi ``Function`` s for *one*
  instance, built from the operations of :class:`~symtrain.components._law.Law` so the
  exact/smooth switch reaches them.  The model maps them over all instances, so the
  generated C holds one copy whatever the train length.

Couplers are looked up by kind in :data:`COUPLERS`; :func:`register_coupler` adds one
(also from outside the package, see ``docs/developing.md``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtrain.core.errors import ComponentError


@dataclass(frozen=True)
class Param:
    """A physical parameter read from the catalogue.

    ``dimension`` is a :mod:`symtrain.input.units` dimension (values are SI once loaded),
    ``"choice"`` with the allowed strings in ``choices``, or ``"curve:<x>:<y>"``: a table of
    ``[x, y]`` pairs (x strictly increasing from 0, y >= 0, at most :data:`CURVE_POINTS`
    pairs) given as quantities of dimensions x and y.  Values must be ``>= minimum``
    (``> minimum`` with ``strict``) and ``<= maximum``.  An ``optional`` parameter may be
    left out of a catalogue entry (its value is then None).
    """

    name: str
    dimension: str
    doc: str
    minimum: float = 0.0
    strict: bool = False
    choices: tuple = ()
    maximum: float = math.inf
    optional: bool = False

    def check(self, value, fmt=None) -> str | None:
        """What is wrong with ``value`` (SI), or None.  ``fmt(limit_si)`` writes a limit in
        the user's unit (default: the SI number)."""
        fmt = fmt or (lambda x: f"{x:g} (SI)")
        if self.dimension == "choice":
            return None if value in self.choices else f"expected one of {', '.join(self.choices)}"
        if self.dimension.startswith("curve:"):
            if not 2 <= len(value) <= CURVE_POINTS:
                return f"expected 2 to {CURVE_POINTS} [x, y] pairs"
            xs = [x for x, _ in value]
            if xs[0] != 0 or any(b <= a for a, b in zip(xs, xs[1:])):
                return "the first column must start at 0 and increase"
            if any(y < 0 or not math.isfinite(y) for _, y in value):
                return "the second column must be finite and not negative"
            return None
        if not math.isfinite(value):
            return "must be finite"
        if value < self.minimum or (self.strict and value == self.minimum):
            if self.minimum == 0:
                return "must be positive" if self.strict else "must not be negative"
            return f"must be {'>' if self.strict else '>='} {fmt(self.minimum)}"
        if value > self.maximum:
            return f"must be <= {fmt(self.maximum)}"
        return None


CURVE_POINTS = 16     # knots of a table parameter (compiled capacity: padding repeats the last)


def positive(name, dimension, doc) -> Param:
    return Param(name, dimension, doc, 0.0, True)


@dataclass(frozen=True)
class State:
    """A continuous state of one component instance: name, SI unit, typical magnitude."""

    name: str
    unit: str
    scale: float = 1.0
    doc: str = ""


class Component:
    """Base protocol; subclasses fill the class attributes and the methods."""

    KIND: str = ""
    PARAMS: tuple[Param, ...] = ()
    RUNTIME: tuple[str, ...] = ()
    STATES: tuple[State, ...] = ()

    @classmethod
    def pack(cls, phys: dict) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class Coupler(Component):
    """A coupling between two vehicles (see :mod:`symtrain.components.coupler`).

    ``function(law)`` must be ``f(delta [m], ddelta [m/s], s [len(STATES)], p [len(RUNTIME)])
    -> (F [N], s_dot)``, F positive in tension; ``pack(phys)`` the runtime vector;
    ``rest_deflection(phys)`` the deflection at rest [m] (0: buffers just touching).
    """

    LINK: tuple = ()   # compiled libraries the law calls (black boxes, see components.blackbox)

    @classmethod
    def rest_deflection(cls, phys: dict) -> float:
        return 0.0

    @classmethod
    def function(cls, law):  # pragma: no cover - interface
        raise NotImplementedError

    @classmethod
    def projection(cls, law):
        """``project(delta, s, p) -> s_next``, applied to the coupler's states once after every
        step (a friction element's return mapping), or None (states integrated only)."""
        return None

    @classmethod
    def initial_states(cls, phys: dict, delta0: float) -> list:
        """The states at t = 0 for a coupling at deflection ``delta0`` [m]: relaxed (zero),
        and a friction anchor (state ``friction_anchor``) at ``delta0`` (unloaded)."""
        return [delta0 if st.name == "friction_anchor" else 0.0 for st in cls.STATES]


COUPLERS: dict[str, type[Coupler]] = {}


COUPLER_IO = (("delta", "ddelta", "s", "p"), ("F", "s_dot"))   # a coupler law's inputs and outputs, by name


def coupler_function(cls: type[Coupler], law) -> ca.Function:
    """``cls.function(law)``, checked: an SX Function with the inputs and outputs of
    :data:`COUPLER_IO` in that order and the sizes the class declares (a user's class that
    misnames one fails here, naming it, not later as a bare ``KeyError``)."""
    f = cls.function(law)
    where = f"{cls.__module__}.{cls.__name__}.function"
    if not isinstance(f, ca.Function):
        raise ComponentError(f"{where} must return a casadi.Function, got {type(f).__name__}")
    if (tuple(f.name_in()), tuple(f.name_out())) != COUPLER_IO:
        raise ComponentError(f"{where}: inputs {f.name_in()} and outputs {f.name_out()}; expected "
                        f"inputs {list(COUPLER_IO[0])} and outputs {list(COUPLER_IO[1])}")
    ns, npar = len(cls.STATES), len(cls.RUNTIME)
    sizes = {"delta": 1, "ddelta": 1, "s": ns, "p": npar}
    bad = [n for n, k in sizes.items() if f.numel_in(n) != k] + \
          [n for n, k in (("F", 1), ("s_dot", ns)) if f.numel_out(n) != k]
    if bad:
        raise ComponentError(f"{where}: {', '.join(bad)} of the wrong size (delta, ddelta, F: 1; s, s_dot: "
                        f"{ns} = len(STATES); p: {npar} = len(RUNTIME))")
    return f


PLUGIN_GROUP = "symtrain.plugins"     # entry points: modules that register components on import


def load_plugins() -> list[str]:
    """Import every module an installed package declares under the entry-point group
    :data:`PLUGIN_GROUP` (e.g. ``[project.entry-points."symtrain.plugins"] mine =
    "mypackage.couplers"``), so that the components it registers reach the command line;
    the names loaded.  Only installed packages are read: a train file never names code."""
    from importlib.metadata import entry_points
    loaded = []
    for ep in sorted(entry_points(group=PLUGIN_GROUP), key=lambda e: e.name):
        try:
            ep.load()
        except Exception as err:
            raise ComponentError(f"plugin {ep.name!r} ({ep.value}, entry point {PLUGIN_GROUP}) failed to load: "
                              f"{type(err).__name__}: {err}") from err
        loaded.append(ep.name)
    return loaded


def register_coupler(cls: type[Coupler]) -> type[Coupler]:
    """Make coupler class ``cls`` known under ``cls.KIND`` (usable as a decorator)."""
    if not (isinstance(cls, type) and issubclass(cls, Coupler)):
        raise TypeError(f"{cls!r} is not a Coupler subclass")
    if not cls.KIND or not cls.KIND.isidentifier():
        raise ValueError(f"{cls.__name__}.KIND must be an identifier, got {cls.KIND!r}")
    names = [p.name for p in cls.PARAMS]
    if len(set(names)) != len(names) or len(set(cls.RUNTIME)) != len(cls.RUNTIME):
        raise ValueError(f"{cls.__name__}: parameter or runtime names repeat")
    if not all(isinstance(s, State) for s in cls.STATES):
        raise TypeError(f"{cls.__name__}.STATES must be State entries")
    other = COUPLERS.get(cls.KIND)
    if other is not None and other is not cls:
        raise ValueError(f"coupler kind {cls.KIND!r} is already {other.__module__}.{other.__name__}")
    COUPLERS[cls.KIND] = cls
    return cls


def vector(names: tuple[str, ...], values: dict):
    """Stack ``values`` in the order of ``names`` (KeyError names the missing entry).

    Numbers give a numpy vector; if any value is a CasADi expression (a ``pack`` traced
    with a symbolic input, e.g. the payload an FMU takes as a parameter) an SX column.
    """
    vals = [values[n] for n in names]
    # (by exact type, in C: packing runs for every vehicle of every candidate; a subclass
    # of SX would not pass float() below silently)
    if not _SYMBOLIC.isdisjoint(map(type, vals)):
        return ca.vertcat(*vals)
    return np.array(list(map(float, vals)), dtype=float)


_SYMBOLIC = frozenset((ca.SX, ca.MX))


def symbolic(x) -> bool:
    return isinstance(x, (ca.SX, ca.MX))


def clip(x, lo, hi):
    """min(max(x, lo), hi) for numbers and CasADi expressions alike."""
    return ca.fmin(ca.fmax(x, lo), hi) if symbolic(x) else min(hi, max(lo, x))


def if_ge(a, b, c, d):
    """``c if a >= b else d`` for numbers and CasADi expressions alike."""
    if symbolic(a) or symbolic(b):
        return ca.if_else(a >= b, c, d)
    return c if a >= b else d
