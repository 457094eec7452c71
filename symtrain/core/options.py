"""Settings that change the generated code: frozen dataclasses and enums only.

Anything here is *structure*: it enters the kernel cache key.  Numbers that do not
change the generated C (masses, stiffnesses, gains, tables) are runtime data and live in
:class:`symtrain.input.train.Train`, never here.
"""
from __future__ import annotations

import enum
import dataclasses
from dataclasses import dataclass, field

from symtrain.core.schemes import Scheme


@dataclass(frozen=True)
class Smoothing:
    """Exact (default) or smooth non-smooth laws.

    Parameters
    ----------
    enabled : bool
        Replace max/min/Heaviside/abs by smooth approximations (for gradients).
    components : tuple of str
        Restrict the smooth variant to these component kinds (``coupler``, ``vehicle``,
        ``locomotive``, ``driver``, ``pneumatic``); empty means every component.
    width : float
        Transition width used by the smooth variants, in the unit of each argument
        (metres for gaps, m/s for slip, N for forces are scaled by the caller).
    """

    enabled: bool = False
    width: float = 1e-4
    components: tuple[str, ...] = ()   # with enabled: only these kinds (empty: all)

    def law_for(self, kind: str) -> "Smoothing":
        """The smoothing that applies to component ``kind`` (one of :data:`COMPONENT_KINDS`)."""
        on = self.enabled and (not self.components or kind in self.components)
        return Smoothing(enabled=on, width=self.width)


COMPONENT_KINDS = ("coupler", "vehicle", "locomotive", "driver", "pneumatic")


class Backend(enum.Enum):
    """Where the time loop runs."""

    COMPILED = "compiled"  # generated C + hand-written C loop, loaded with ctypes
    VM = "vm"              # CasADi virtual machine, Python loop (fallback, slow)


@dataclass(frozen=True)
class CompileOptions:
    """C compiler flags.  Part of the kernel identity.

    ``-march=native`` is deliberately not the default: a cached kernel must run on any
    machine that shares the cache directory.
    """

    compiler: str = "cc"
    # -fvisibility=hidden + -fno-semantic-interposition: CasADi's helpers (fabs, copy, sq)
    # are global functions; exported from a shared library every call to them would go
    # through the PLT and never be inlined (a fifth of the step time).  Only the kernel's
    # entry points are exported.  -ffp-contract=off keeps compiled == VM to the last bit.
    flags: tuple[str, ...] = ("-O3", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off",
                              "-fvisibility=hidden", "-fno-semantic-interposition")

    def at_level(self, level: str) -> "CompileOptions":
        """The same options with the optimisation level ``level`` (``"-O1"``): for code run
        per solver iteration rather than per step, where compile time matters more."""
        flags = tuple(level if f.startswith("-O") else f for f in self.flags)
        return dataclasses.replace(self, flags=flags if level in flags else (level,) + flags)


@dataclass(frozen=True)
class TableCapacity:
    """Fixed sizes of the runtime tables (a larger table means a new kernel).

    Tables are padded to these sizes, so tracks, schedules and brake commands with up to
    this many entries share one compiled kernel.
    """

    track: int = 8         # gradient and curve section changes
    profile: int = 8       # speed-target and command breakpoints
    brake_events: int = 4  # brake-pipe command events
    limits: int = 4        # line speed-limit sections


@dataclass(frozen=True)
class PneumaticOptions:
    """Grid and time step of the pneumatic brake (structure of its generated code).

    ``step`` is the pneumatic step [s] of the offline solver; inside the coupled train kernel
    the train step is divided into ``substeps``.  ``chunk_steps`` steps make one call of
    the offline kernel (its output sampling).
    """

    cells_per_vehicle: int = 1
    substeps: int = 2
    step: float = 2.5e-3
    chunk_steps: int = 20


class BrakeModel(enum.Enum):
    """How brake-cylinder pressures are obtained (the YAML ``brake.model``)."""

    EMPIRICAL = "empirical"   # signal propagation + first-order cylinders, in the kernel
    OFFLINE = "offline"       # pneumatic solver first, series fed to the kernel
    COUPLED = "coupled"       # pneumatic states inside the same kernel
    SERIES = "series"         # pressures computed elsewhere, read from a file, fed to the kernel

    @property
    def fed(self) -> bool:
        """Does the train kernel take the pressures as a time series (offline or external)?"""
        return self in (BrakeModel.OFFLINE, BrakeModel.SERIES)


@dataclass(frozen=True)
class Structure:
    """Everything that shapes the generated C for one train.

    Parameters
    ----------
    n_vehicles : int
        Vehicles in the chain, head first.
    n_locos : int
        Locomotives (their positions are runtime data).
    couplers : tuple of str
        Coupler class per interface (``n_vehicles - 1`` entries), e.g. ``"uic_screw"``.
    scheme : Scheme
        Integration scheme (see :mod:`symtrain.core.schemes`; its name is accepted).
    smoothing : Smoothing
    tables : TableCapacity
    """

    n_vehicles: int
    n_locos: int
    couplers: tuple[str, ...]
    scheme: Scheme = Scheme.RK4
    smoothing: Smoothing = field(default_factory=Smoothing)
    tables: TableCapacity = field(default_factory=TableCapacity)
    pneumatic: PneumaticOptions | None = None   # set: pneumatic brake coupled in the kernel

    def __post_init__(self):
        if self.n_vehicles < 1:
            raise ValueError("a train needs at least one vehicle")
        if len(self.couplers) != self.n_vehicles - 1:
            raise ValueError(f"{self.n_vehicles} vehicles need {self.n_vehicles - 1} couplers, "
                             f"got {len(self.couplers)}")
