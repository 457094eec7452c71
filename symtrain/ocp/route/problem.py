"""The route problem, a description only (:class:`RouteProblem`; its maths in
:mod:`symtrain.ocp.route`): the settings and their defaults, the objective's scales and
weights, and the legs between the stops of a timetable."""
from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass

import numpy as np

from symtrain.components.locomotive import MAX_STABLE_STEP
from symtrain.core import limits
from symtrain.ocp.driving import Groups, group_matrix, groups_of

E_REF = 1e8          # [J] energy scale of the objective (~28 kWh)
STOP_SPEED = 0.05    # [m/s] "at rest" at the arrival, in the plan
AIR_WEIGHT = 1e-3   # objective per air-brake level [x full service] held over a knot interval: the blocks'
                    # wear; it also keeps the level's bound at zero strictly active where the air brake is not
                    # needed (below the return springs a small level brakes nothing: IPOPT stalled there)
AIR_STEP_WEIGHT = 1.0  # weight of the air-brake level's steps (x full service, squared): graduated
                       # applications; free steps excite the couplers more than the modifiers follow
# the command's resolution: a knot every KNOT_SPACING s places the switches of the
# energy-optimal run (full effort, coast, brake) within a few seconds; with the command rate
# bound (0.05 /s: 20 s from 0 to full) finer knots change the energy by < 0.1 %
# (benchmarks/bench_eco.py)
KNOT_SPACING = 10.0  # [s]
W_DU = 1e-3          # the command-change weight (QuasiStaticCorrection.w_du)
W_DU_AIR = 1.0       # ... with the air brake as a decision: its steps and the commands together excite
                     # the couplers more than the modifiers follow (the descent tests did not converge in
                     # 6 rounds with 1e-3); the earlier default
MAX_WINDOWS = 64     # timetable windows of one route plan
MAX_STOPS = 16       # intermediate stops of one route plan
MIN_KNOTS = 24
NODES_PER_KNOT = 4
MIN_NODES = 240


class Hessian(str, enum.Enum):
    """IPOPT's Hessian of the route NLP's Lagrangian."""
    LIMITED_MEMORY = "limited-memory"   # L-BFGS (default)
    EXACT = "exact"                      # compiled like the other derivatives

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class QuasiStaticCorrection:
    """The route plan's method, solved by :func:`~symtrain.ocp.route.modifier.quasi_static`
    (``quasi_static(problem, method=...)``): the plan on the quasi-static train, corrected
    by the exact playback's modifiers.

    ``knots``: command knots (piecewise-linear commands; default one every
    :data:`KNOT_SPACING` s of the problem's arrival, at least :data:`MIN_KNOTS`); ``nodes``:
    collocation segments (default :data:`NODES_PER_KNOT` per knot interval, at least
    :data:`MIN_NODES`); ``w_du``: weight of the command changes (per unit squared, against the
    energy per :data:`E_REF`: 1e-3 makes a full-scale change worth 0.1 MJ, so it never shapes
    a least-energy run; 1, the earlier default, held a level run at 40 % effort, 19 % above
    the optimum; default :data:`W_DU`, :data:`W_DU_AIR` with the air brake as a decision);
    ``step``: the playback step of the exact model [s]; ``corrections``: at most this many
    playback/modifier rounds; ``tolerance``: relative agreement of plan and playback that
    ends them; ``rho``: sharpness of the log-sum-exp over the couplers (on F / limit);
    ``hessian``: IPOPT's ``"limited-memory"`` (default) or ``"exact"`` (the Lagrangian's
    Hessian, compiled like the other NLP functions: on 10 vehicles 93 iterations and 0.5 s of
    solve against 231 and 1.2 s, but its symbolic construction and build grow fast with the
    train: on 54 vehicles it had not finished building after 90 s, when it was stopped, while
    the whole limited-memory route solves in about 17 s).  A default left None is fixed for
    a problem by :meth:`for_problem`.
    """

    knots: int | None = None
    nodes: int | None = None
    w_du: float | None = None
    step: float = 5e-3
    corrections: int = 6
    tolerance: float = 0.02
    rho: float = 400.0
    hessian: Hessian = Hessian.LIMITED_MEMORY

    def __post_init__(self):
        try:
            object.__setattr__(self, "hessian", Hessian(self.hessian))
        except ValueError:
            raise ValueError(f"hessian must be one of {', '.join(h.value for h in Hessian)}, "
                             f"got {self.hessian!r}") from None
        if self.step > MAX_STABLE_STEP:
            raise ValueError(f"playback step {self.step * 1e3:g} ms above the stable {MAX_STABLE_STEP * 1e3:g} ms")

    def for_problem(self, prob: "RouteProblem") -> "QuasiStaticCorrection":
        """These settings with the defaults of ``prob`` filled in, checked against it."""
        knots = self.knots
        if knots is None:
            knots = max(MIN_KNOTS, int(np.ceil(prob.arrival / KNOT_SPACING)) + 1)
        nodes = self.nodes if self.nodes is not None else max(MIN_NODES, NODES_PER_KNOT * (knots - 1))
        w_du = self.w_du if self.w_du is not None else (W_DU_AIR if prob.air_brake else W_DU)
        if knots < 2 or nodes < knots:
            raise ValueError("need knots >= 2 and nodes >= knots")
        steps = prob.arrival / self.step
        record = steps * len(prob.train.couplers) * 8           # the playback keeps every step's forces
        if steps > limits.MAX_STEPS or record > limits.MAX_RECORD_BYTES:
            raise ValueError(f"arrival {prob.arrival:g} s at {self.step * 1e3:g} ms: {steps:.3g} steps, "
                             f"{record / 2 ** 30:.3g} GiB of forces; at most {limits.MAX_RECORD_BYTES / 2 ** 30:g} GiB")
        return dataclasses.replace(self, knots=knots, nodes=nodes, w_du=w_du)

    def record(self) -> dict:
        """The settings as plain data (a result keeps them; None: by each leg's arrival)."""
        return {**dataclasses.asdict(self), "hessian": self.hessian.value}


@dataclass(frozen=True)
class RouteProblem:
    """Least-energy run to a stop ``distance`` [m] on at ``arrival`` [s] (:mod:`symtrain.ocp.route`).

    ``rate_max`` [1/s]: the command rate bound.  (How the plan is computed — knots, nodes,
    weights, the playback step, the rounds — is the method's: :class:`QuasiStaticCorrection`.)
    ``air_brake``: the driver's brake valve is
    a decision too (service applications, :func:`~symtrain.ocp.route.air.air_pressures`).
    ``recovery``: the share of the ED brake's energy at the rims that counts as returned (1:
    all of it, the default; motor, converter and line losses and a line that cannot take it
    make it less):
    the energy is the traction energy minus ``recovery`` x the ED-brake energy.
    ``windows``: timetable points, ``((position [m], earliest [s], latest [s]), ...)``: the
    head passes ``position`` (from its start) between the two times (a point: earliest =
    latest); the plan's head position at the nodes, interpolated in time, is constrained,
    and the exact playback's passing times are reported and checked within the method's
    ``tolerance`` x the arrival time.
    ``stops``: intermediate stops of the timetable, ``((position [m], arrival [s], departure
    [s]), ...)``: the head stands at ``position`` (from its start) from ``arrival`` to
    ``departure``.  With the train at rest at a stop nothing but the couplers' rest state
    links one leg to the next, so the run is planned **leg by leg** (:meth:`legs`: each leg a
    rest-to-rest problem with these settings, its track the same from the stop on; the
    method's knots and nodes by each leg's own arrival), in order, each leg's exact playbacks starting from the
    state the previous one left (its stop, then standing through the dwell: ``start_state``),
    and played back as **one** exact run (the commands of each leg, at the stop ramped to
    zero at ``rate_max`` and held there), whose peaks, stopping positions and speeds at each
    departure are checked (:func:`~symtrain.ocp.route.modifier.quasi_static`).
    """

    train: object
    catalogue: object
    distance: float
    arrival: float
    tension_max: float = 400e3
    compression_max: float = 400e3
    groups: Groups = Groups.DISTRIBUTED
    rate_max: float = 0.05
    time_weight: float = 0.0
    air_brake: bool = False
    recovery: float = 1.0
    windows: tuple = ()
    stops: tuple = ()
    # the train's state at the start (a leg after a stop: as the exact run left it; None: the
    # train file's settled start); set by the timetable, not a setting
    start_state: object = dataclasses.field(default=None, compare=False, repr=False)

    def __post_init__(self):
        tr = self.train
        object.__setattr__(self, "windows", tuple(tuple(float(x) for x in w) for w in self.windows))
        object.__setattr__(self, "stops", tuple(tuple(float(x) for x in w) for w in self.stops))
        if not tr.couplers or not tr.locos:
            raise ValueError(f"{tr.source}: a route problem needs a locomotive and at least one coupler")
        if self.distance <= 0 or self.arrival <= 0:
            raise ValueError("distance and arrival time must be positive")
        if not 0.0 <= self.time_weight <= 1e3:
            raise ValueError("time_weight must be between 0 and 1000")
        if not 0.0 <= self.recovery <= 1.0:
            raise ValueError("recovery (the share of the ED brake's energy that counts as returned) must be "
                             "between 0 and 1")
        object.__setattr__(self, "groups", groups_of(self.groups))
        if self.distance / self.arrival * 3.6 > 300:
            raise ValueError(f"{self.distance:g} m in {self.arrival:g} s is not a train run")
        if len(self.windows) > MAX_WINDOWS:
            raise ValueError(f"{len(self.windows)} timetable windows; at most {MAX_WINDOWS}")
        for j, w in enumerate(self.windows):
            if len(w) != 3 or not all(np.isfinite(w)):
                raise ValueError(f"window {j + 1}: expected (position [m], earliest [s], latest [s]), finite")
            x, lo, hi = w
            if not (0 < x < self.distance and 0 <= lo <= hi <= self.arrival):
                raise ValueError(f"window {j + 1}: need 0 < position {x:g} m < distance {self.distance:g} m and "
                                 f"0 <= earliest {lo:g} s <= latest {hi:g} s <= arrival {self.arrival:g} s")
        if self.windows and self.time_weight > 0:
            raise ValueError("timetable windows need a fixed run time (time_weight 0)")
        self._check_stops()

    def group_matrix(self):
        return group_matrix(self.train, self.groups)

    def _check_stops(self):
        if len(self.stops) > MAX_STOPS:
            raise ValueError(f"{len(self.stops)} intermediate stops; at most {MAX_STOPS}")
        x_prev, t_prev = 0.0, 0.0
        for j, st in enumerate(self.stops):
            if len(st) != 3 or not all(np.isfinite(st)):
                raise ValueError(f"stop {j + 1}: expected (position [m], arrival [s], departure [s]), finite")
            x, ta, td = st
            if not (x_prev < x < self.distance and t_prev < ta <= td < self.arrival):
                raise ValueError(f"stop {j + 1}: need {x_prev:g} m < position {x:g} m < distance {self.distance:g} m "
                                 f"and {t_prev:g} s < arrival {ta:g} s <= departure {td:g} s < the final arrival "
                                 f"{self.arrival:g} s (stops in order along the route)")
            x_prev, t_prev = x, td
        if self.stops and (self.time_weight > 0 or self.air_brake):
            raise ValueError("intermediate stops need a fixed run time (time_weight 0) and no air-brake decisions "
                             "(not planned across a stop)")
        for k, w in enumerate(self.windows):
            if any(w[0] == st[0] for st in self.stops):
                raise ValueError(f"window {k + 1} at {w[0]:g} m is a stop's position: the stop's times are its window")
        if self.stops:
            self.legs()             # every leg checked now, before anything is built

    def legs(self) -> tuple:
        """The rest-to-rest legs between the stops: ``(problem, departure [s], start [m])``
        per leg, each problem the train standing at the leg's start (its track's head
        position moved on), with this problem's settings and the windows that fall on it
        (their times from the leg's departure, clipped to the leg)."""
        bounds = [(0.0, 0.0)] + [(x, td) for x, _, td in self.stops]
        ends = [(x, ta) for x, ta, _ in self.stops] + [(self.distance, self.arrival)]
        out = []
        for i, ((x0, t0), (x1, t1)) in enumerate(zip(bounds, ends)):
            wins = []
            for k, (x, lo, hi) in enumerate(self.windows):
                if x0 < x < x1:
                    lo, hi = max(lo, t0), min(hi, t1)
                    if lo > hi:
                        raise ValueError(f"window {k + 1} at {x:g} m: its times are outside leg {i + 1} "
                                         f"({t0:g} to {t1:g} s)")
                    wins.append((x - x0, lo - t0, hi - t0))
            train = dataclasses.replace(self.train, track=dataclasses.replace(
                self.train.track, head_position=self.train.track.head_position + x0))
            try:
                leg = dataclasses.replace(self, train=train, distance=x1 - x0, arrival=t1 - t0,
                                          windows=tuple(wins), stops=())
            except ValueError as err:
                raise ValueError(f"leg {i + 1} ({x0:g} to {x1:g} m, {t0:g} to {t1:g} s): {err}") from None
            out.append((leg, t0, x0))
        return tuple(out)
