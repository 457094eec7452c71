"""Describe stage: a train as plain, immutable data (no CasADi here).

A :class:`Train` is what the YAML file says, resolved against the catalogue and in SI.
:meth:`Train.structure` extracts the part that shapes the generated C; everything else
(masses, payloads, stiffnesses, locomotive positions, tables) is runtime data packed by
:class:`symtrain.model.Model`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from symtrain.input.catalogue import Entry
from symtrain.core.options import Backend, BrakeModel, PneumaticOptions, Smoothing, Structure, TableCapacity
from symtrain.core.schemes import Scheme

ROLES = ("lead", "multiple", "remote")


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle of the consist.

    Parameters
    ----------
    name : str
        Instance name, e.g. ``"loco1"``, ``"wagon007"``.
    type : Entry
        Catalogue type (parameters in SI).
    payload : float
        Payload [kg] (0 for locomotives).
    role : str or None
        ``lead`` (driver's cab), ``multiple`` (wired multiple unit, no delay) or
        ``remote`` (radio-remote, delayed command); None for wagons.
    radio_delay : float
        Command delay of a remote locomotive [s].
    brake_mode : str
        ``"G"`` or ``"P"``.
    """

    name: str
    type: Entry
    payload: float = 0.0
    role: str | None = None
    radio_delay: float = 0.0
    brake_mode: str = "G"
    initial_speed: float | None = None   # [m/s]; None: the manoeuvre's initial speed

    @property
    def is_loco(self) -> bool:
        return self.type.kind == "locomotive"

    @property
    def mass(self) -> float:
        p = self.type.params
        return (p["mass"] if self.is_loco else p["tare"] + self.payload)

    @property
    def length(self) -> float:
        return self.type.params["length"]


@dataclass(frozen=True)
class Track:
    """Track along the distance ``s`` [m] (train runs towards increasing s).

    ``gradient``: ((s_from, i), ...) piecewise-constant gradient [-] (+ uphill);
    ``curves``: ((s_from, s_to, radius), ...); ``curve_law``: ``"rockl"`` or ``"fs800"``.
    ``head_position``: where the head of the train stands at t = 0 [m].
    ``speed_limits``: ((s_from, v_max), ...) line speed, piecewise constant [m], [m/s];
    followed by the PID driver at the lead locomotive's position.
    """

    gradient: tuple = ((0.0, 0.0),)
    curves: tuple = ()
    curve_law: str = "rockl"
    head_position: float = 0.0
    speed_limits: tuple = ()


@dataclass(frozen=True, kw_only=True)      # eleven fields: built by name, never by position
class Manoeuvre:
    """What the driver and the brake do.

    ``profile``: ((t, v_ref, u_ff), ...) piecewise-linear in time; with ``pid`` the
    driver tracks v_ref, otherwise u_ff is the command (+1 full traction, -1 full
    electric brake).  ``brake_events``: ((t, reduction), ...): brake-pipe reduction [Pa]
    demanded from t on (a step each; 0 releases).  ``emergency`` selects the emergency
    propagation speed and time constants.
    """

    initial_speed: float = 0.0
    pid: bool = True
    kp: float = 0.3    # [1/s]
    ki: float = 0.02   # [1/s^2]
    profile: tuple = ((0.0, 0.0, 0.0),)
    brake_events: tuple = ()
    emergency: bool = False
    name: str = "custom"
    electro_pneumatic: bool = False   # EP braking (DAC data line): distributors follow the command
    kd: float = 0.5    # [-] derivative gain on the filtered measured acceleration
    settle: float = 0.0   # [s] > 0: start from the state of a steady run at initial_speed (brakes)
    tf: float = 2.0    # [s] time constant of the driver's speed filter


@dataclass(frozen=True)
class BrakeSettings:
    """Which brake model gives the cylinder pressures (``model``), the pneumatic grid, and
    electro-pneumatic control of the distributors (DAC trains)."""

    model: BrakeModel = BrakeModel.EMPIRICAL
    pneumatic: PneumaticOptions = field(default_factory=PneumaticOptions)
    ep_delay: float | None = None   # [s] electro-pneumatic command delay (None: catalogue)
    locomotive_air_brake: bool = True   # locomotives' own cylinders follow the pipe too
    series: object = None   # brake.model series: the PressureSeries read from brake.file


@dataclass(frozen=True)
class Simulation:
    """Numerical settings: scheme and step are structure or data as marked."""

    scheme: Scheme = Scheme.RK4         # structure
    step: float = 5e-3                  # data [s]
    duration: float = 60.0              # data [s]
    output_step: float = 0.1            # data [s]
    smoothing: Smoothing = field(default_factory=Smoothing)  # structure
    backend: Backend = Backend.COMPILED
    stop_when_stopped: bool = False     # end the run once the whole train stands still
    outputs: tuple = ()                 # recorded quantities to keep (empty: all)
    pressure_plot_times: tuple = (1.0, 2.0, 5.0, 10.0, 20.0)   # [s] pressure-along-train plot


@dataclass(frozen=True)
class Train:
    name: str
    vehicles: tuple[VehicleSpec, ...]
    couplers: tuple[Entry, ...]
    track: Track = field(default_factory=Track)
    manoeuvre: Manoeuvre = field(default_factory=Manoeuvre)
    simulation: Simulation = field(default_factory=Simulation)
    adhesion: str = "dry"
    source: str = "<python>"
    tables: TableCapacity = field(default_factory=TableCapacity)
    brake: BrakeSettings = field(default_factory=BrakeSettings)
    initial_gaps: tuple = ()        # [m] per coupling: extension beyond its rest deflection at t = 0

    def __post_init__(self):
        if len(self.couplers) != len(self.vehicles) - 1:
            raise ValueError("need one coupler per pair of adjacent vehicles")
        leads = [v for v in self.vehicles if v.role == "lead"]
        if any(v.is_loco for v in self.vehicles) and len(leads) != 1:
            raise ValueError("a train with locomotives needs exactly one lead locomotive")

    def with_payloads(self, payloads) -> "Train":
        """The same train with other payloads [kg] (one per vehicle, locomotives 0), each
        checked against its wagon's capacity: the runtime data of the same structure, so a
        :class:`~symtrain.simulation.simulator.Simulator` runs it without recompiling."""
        import math
        payloads = list(payloads)
        if len(payloads) != len(self.vehicles):
            raise ValueError(f"expected {len(self.vehicles)} payloads, got {len(payloads)}")
        out = []
        for v, p in zip(self.vehicles, payloads):
            p = float(p)
            cap = 0.0 if v.is_loco else v.type.params["capacity"]
            if not math.isfinite(p) or p < 0 or p > cap * (1 + 1e-12):
                raise ValueError(f"{v.name}: payload {p:g} kg outside 0 .. {cap:g} kg")
            out.append(replace(v, payload=p))
        return replace(self, vehicles=tuple(out))

    @property
    def coupler_names(self) -> list[str]:
        """Each coupling's label, ``<front vehicle>-<rear vehicle>``, head first."""
        return [f"{a.name}-{b.name}" for a, b in zip(self.vehicles[:-1], self.vehicles[1:])]

    @cached_property
    def locos(self) -> tuple[int, ...]:
        """Indices of the locomotives, head first (the lead one is among them); found once
        per train (the vehicles are a tuple: a train is immutable; packing asks often)."""
        return tuple(i for i, v in enumerate(self.vehicles) if v.is_loco)

    @property
    def lead(self) -> int:
        """Index of the lead locomotive (the driver reads its speed); 0 without locomotives."""
        return next((i for i, v in enumerate(self.vehicles) if v.role == "lead"), 0)

    @property
    def mass(self) -> float:
        return float(sum(v.mass for v in self.vehicles))

    @property
    def length(self) -> float:
        return float(sum(v.length for v in self.vehicles))

    def centre_offsets(self) -> np.ndarray:
        """Distance from the train head to each vehicle's centre [m]."""
        L = np.array([v.length for v in self.vehicles])
        return np.cumsum(L) - L / 2

    def structure(self) -> Structure:
        return Structure(n_vehicles=len(self.vehicles), n_locos=len(self.locos),
                         couplers=tuple(c.kind for c in self.couplers),
                         scheme=self.simulation.scheme, smoothing=self.simulation.smoothing,
                         tables=self.tables,
                         pneumatic=self._coupled_pneumatics())

    def _coupled_pneumatics(self):
        """Only the grid and the substep count shape the coupled kernel's code; the step
        itself is the train step divided at run time, so it is left out of the structure."""
        if self.brake.model is not BrakeModel.COUPLED:
            return None
        o = self.brake.pneumatic
        return PneumaticOptions(cells_per_vehicle=o.cells_per_vehicle, substeps=o.substeps)
