"""Driving a route: from standstill to a stop ``distance`` metres on at a given arrival
time, least energy, in-train force limits along the whole trajectory.

**Problem** (:class:`RouteProblem`, a description only).  The route is the train file's
track: gradients and curves along the distance, line speed limits.  Decisions: one
command per locomotive group (``"distributed"``: the lead group and each radio-remote
locomotive; ``"single"``: one for all), piecewise linear between ``knots`` evenly spaced
in time, so the command rate is a bound on knot differences and the command is
continuous (what a driver's controller or a distributed-power link applies).  With
``air_brake``, also the driver's brake valve: a brake-pipe reduction level
:math:`A_m \\in [0, 1]` x the full-service reduction held from knot :math:`m` to the next
(graduated service applications and releases, propagated along the pipe from the lead and
the radio-remote locomotives: :func:`_air_pressures`).

.. math::

    \\min_{U, A, T} \\; \\frac{E}{E_{ref}} + w_{du} \\Big(\\sum_k |U_{k+1} - U_k|^2
    + \\sum_m (A_{m+1} - A_m)^2\\Big) + w_A \\sum_m A_m + w_T \\frac{T}{T_{arr}},
    \\qquad E = \\int_0^T \\sum_l \\big(P_l^+ - \\eta\\, P_l^-\\big)\\, dt, \\quad P_l = F_{dem,l}\\, v

(:math:`P_l^\\pm`: the traction and the ED-brake power of locomotive :math:`l` at the rims;
:math:`\\eta` = ``recovery``, the share of the ED brake's energy counted as returned, 1 by
default; ``time_weight`` :math:`w_T = 0`, the default: least energy with the run time :math:`T`
fixed at the arrival time :math:`T_{arr}`; :math:`w_T > 0`: a weighted mix of energy and
time, :math:`T` free in :math:`[0.3, 1]\\, T_{arr}`, the arrival then being the latest;
:math:`w_A` = :data:`AIR_WEIGHT`: the air brake dissipates what the ED brake would return
and wears the blocks, so the plan applies it where the ED brake cannot do the job within
the limits; a correction round adds :math:`w_{prox} \\sum_k |U_k - U_k^{prev}|^2`,
:data:`W_PROX`, to stay near the previous round's commands while the modifiers follow)

subject to: the head ``distance`` on and at rest at ``T``; for every coupler and every
collocation node ``-C_max <= F_c <= T_max``; ``v <= v_lim`` at the head and at the rear
(a restriction holds until the whole train has passed it); ``|F_dem,l| <=`` the adhesion
limit of locomotive ``l`` (Polach peak at the current speed); ``|U_{k+1} - U_k| <=
rate_max dt_k``; ``-1 <= U <= 1``; the first knot at 0 (the train stands, the controller
is at zero).  The tractive and ED-brake curves (power limit) are the locomotive's.

**Transcription** (:func:`quasi_static`).  A 5 km route is ~10^5 steps of the coupler
dynamics; one simulation of the reference train takes about a second, its derivatives
with respect to every command tens of seconds, so shooting on the full model cannot give
an answer in minutes.  The route is therefore planned on the train's **quasi-static
model** — every vehicle at the same speed, each vehicle's resistance, gradient and curve
force at its own position along the track (the same component laws as the simulator:
:meth:`Vehicle.slow` for the gradient, curve and Coulomb resistances, the Davis terms, the
locomotive's :meth:`Locomotive.demand`), the coupler forces the algebraic ones that
transmit the common acceleration:

.. math::

    a = \\frac{\\sum_j (T_j - R_j)}{\\sum_j m_{eq,j}}, \\qquad
    F_c = \\sum_{j \\le c} (T_j - R_j - m_{eq,j} a) + \\Delta_{c}(t)

— and corrected by what the **full dynamic model with the exact laws** does with the
plan (modifier adaptation): the plan is played back through the compiled stepping library,
the excess of each coupler's played-back force envelope over its quasi-static force in
the neighbourhood of each node (slack run-out, the draft gears, the oscillations a command
change excites) becomes the modifier :math:`\\Delta_c(t_k)` (tension and compression
separately), likewise the speed and the arrival position, and the NLP is solved again
with these as parameters — until the playback's force peaks and arrival agree with the
plan's within ``tolerance`` and the exact train has stopped (:data:`ARRIVED_SPEED`).  If
the exact run is still moving at the end, the plan's stop moves forward by the time the
exact train needs to stop (a stop window of nodes at rest: an offset on the final speed
could not ask the plan for less than rest).  At convergence the played-back exact trajectory is the one
the constraints were imposed on: its peaks are within the limits by construction.  The
collocation is trapezoidal on ``nodes`` segments; the NLP (sparse) is
CasADi's (the node function SX with the train's data folded in, mapped over the nodes),
solved by IPOPT with a limited-memory Hessian by default.

**Verified** by the playback itself (:class:`RouteSolution` reports plan vs. exact), and
compared with the PID driver following a timetable speed profile on the same route
(:func:`pid_reference`).
"""
from __future__ import annotations

import dataclasses
import enum
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtrain.codegen.cache import Bundle, CompilerMissing, compile_bundle
from symtrain.components._law import Law
from symtrain.components.brake import two_lag_step
from symtrain.core import limits
from symtrain.core.layout import Layout
from symtrain.core.options import CompileOptions, Smoothing
from symtrain.input.config import table_capacity
from symtrain.components.locomotive import MAX_STABLE_STEP, N_AXLES, Locomotive, pwl_time
from symtrain.components.vehicle import Vehicle
from symtrain.model import model_for, pack
from symtrain.model.tables import mapped
from symtrain.ocp.driving import Groups, group_matrix, groups_of, play_commands
from symtrain.ocp.route_result import RouteSolution
from symtrain.ocp.sensitivity import smooth_train

E_REF = 1e8          # [J] energy scale of the objective (~28 kWh)
SPEED_EPS = 0.05     # [m/s] sign(v) smoothing of the Coulomb resistances in the plan
LIMIT_BLEND = 5.0    # [m] width of the speed-limit steps in the plan
LIMIT_LEAD = 15.0    # [m] the plan sees a restriction this much earlier (and later at the rear)
LIMIT_SHARPNESS = 50.0  # [s/m] soft minimum of the line speed over the train: below the least by <= log(N+2)/50 m/s
EXPAND = False       # the NLP as MX over the mapped node function: expanding it to SX took 87 s to build
STOP_SPEED = 0.05    # [m/s] "at rest" at the arrival, in the plan
ARRIVED_SPEED = 0.2  # [m/s] the exact playback has arrived if its final speed is below this
STOP_DECEL = 0.05    # [m/s^2] least deceleration assumed when the exact run is still moving at the end
STOP_WINDOW = 0.25   # the plan's stop may move forward by at most this fraction of the run
MAX_ITER = 1000      # IPOPT iterations per round (about 0.02 s each on 54 vehicles in C)
# IPOPT's "acceptable" stop, for a flat energy: with most of the braking energy returned the
# energy hardly depends on when the train brakes, the limited-memory duals never settle to
# 1e-6 and IPOPT wandered along the flat directions (54 vehicles, route_5km, recovery 1: the
# objective within 0.05 % after 50 iterations, 3112 in all, 265 s).  It stops once 10
# iterates in a row are feasible to 1e-4 (the scaled defects and limits) with complementarity
# 1e-4 and the objective changing by < 1e-5 relative: 98 iterations, the same energy
# (benchmarks/bench_eco.py).  The exact playback and the correction rounds judge the plan.
FLAT_STOP = {"acceptable_tol": 0.1, "acceptable_constr_viol_tol": 1e-4, "acceptable_compl_inf_tol": 1e-4,
             "acceptable_obj_change_tol": 1e-5, "acceptable_iter": 10}
T_MIN_FRACTION = 0.3  # with a time weight the run time is free down to this fraction of the arrival
S_SCALE, V_SCALE = 1e3, 10.0    # [m], [m/s]: the NLP's position and speed decisions are per these
AIR_SETTLED = 7.0   # the plan's air brake: a step has settled after this many of the largest time constants
AIR_WEIGHT = 1e-3   # objective per air-brake level [x full service] held over a knot interval: the blocks'
                    # wear; it also keeps the level's bound at zero strictly active where the air brake is not
                    # needed (below the return springs a small level brakes nothing: IPOPT stalled there)
AIR_ROUND = 5e3     # [Pa] the plan's rounding of the distributor cap and the return-spring threshold
AIR_SPLIT = 1e-3    # [x full service] smoothing of the split of a level change into application and release
P_SCALE = 1e6       # [W] the NLP's traction-power decisions (recovery < 1) are per this
# the command's resolution: a knot every KNOT_SPACING s places the switches of the
# energy-optimal run (full effort, coast, brake) within a few seconds; with the command rate
# bound (0.05 /s: 20 s from 0 to full) finer knots change the energy by < 0.1 %
# (benchmarks/bench_eco.py)
KNOT_SPACING = 10.0  # [s]
W_DU = 1e-3          # the command-change weight (RouteProblem.w_du)
W_DU_AIR = 1.0       # ... with the air brake as a decision: its steps and the commands together excite
                     # the couplers more than the modifiers follow (the descent tests did not converge in
                     # 6 rounds with 1e-3); the earlier default
W_PROX = 0.01        # weight of a correction round's distance from the previous round's commands
AIR_STEP_WEIGHT = 1.0  # weight of the air-brake level's steps (x full service, squared): graduated
                       # applications; free steps excite the couplers more than the modifiers follow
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
class RouteProblem:
    """Least-energy run to a stop ``distance`` [m] on at ``arrival`` [s] (module docstring).

    ``knots``: command knots (piecewise-linear commands; default one every
    :data:`KNOT_SPACING` s); ``nodes``: collocation segments (default :data:`NODES_PER_KNOT`
    per knot interval); ``rate_max`` [1/s]; ``w_du``: weight of the command changes (per
    unit squared, against the energy per :data:`E_REF`: 1e-3 makes a full-scale change worth
    0.1 MJ, so it never shapes a least-energy run; 1, the earlier default, held a level run at
    40 % effort, 19 % above the optimum); ``step``: the playback
    step of the exact model [s]; ``corrections``: at most this many playback/modifier
    rounds; ``tolerance``: relative agreement of plan and playback that ends them; ``rho``: sharpness
    of the log-sum-exp over the couplers (on F / limit); ``hessian``: IPOPT's
    ``"limited-memory"`` (default) or ``"exact"`` (the Lagrangian's Hessian, compiled like
    the other NLP functions: on 10 vehicles 93 iterations and 0.5 s of solve against 231
    and 1.2 s, but its symbolic construction and build grow fast with the train: on 54
    vehicles it had not finished building after 90 s, when it was stopped, while the whole
    limited-memory route solves in about 17 s).  ``air_brake``: the driver's brake valve is
    a decision too (service applications, :func:`_air_pressures`).  ``recovery``: the share
    of the ED brake's energy at the rims that counts as returned (1: all of it, the
    default; motor, converter and line losses and a line that cannot take it make it less):
    the energy is the traction energy minus ``recovery`` x the ED-brake energy.
    ``windows``: timetable points, ``((position [m], earliest [s], latest [s]), ...)``: the
    head passes ``position`` (from its start) between the two times (a point: earliest =
    latest); the plan's head position at the nodes, interpolated in time, is constrained,
    and the exact playback's passing times are reported and checked within ``tolerance`` x
    the arrival time.
    ``stops``: intermediate stops of the timetable, ``((position [m], arrival [s], departure
    [s]), ...)``: the head stands at ``position`` (from its start) from ``arrival`` to
    ``departure``.  With the train at rest at a stop nothing but the couplers' rest state
    links one leg to the next, so the run is planned **leg by leg** (:meth:`legs`: each leg a
    rest-to-rest problem with these settings, its track the same from the stop on; the leg's
    knots and nodes by the defaults), in order, each leg's exact playbacks starting from the
    state the previous one left (its stop, then standing through the dwell: ``start_state``),
    and played back as **one** exact run (the commands of each leg, at the stop ramped to
    zero at ``rate_max`` and held there), whose peaks, stopping positions and speeds at each
    departure are checked (:func:`quasi_static`).
    """

    train: object
    catalogue: object
    distance: float
    arrival: float
    tension_max: float = 400e3
    compression_max: float = 400e3
    groups: Groups = Groups.DISTRIBUTED
    knots: int | None = None          # default: one every KNOT_SPACING seconds (at least MIN_KNOTS)
    nodes: int | None = None          # default: NODES_PER_KNOT per knot interval (at least MIN_NODES)
    rate_max: float = 0.05
    w_du: float | None = None         # default W_DU, or W_DU_AIR with the air brake as a decision
    step: float = 5e-3
    corrections: int = 6
    tolerance: float = 0.02
    rho: float = 400.0
    hessian: Hessian = Hessian.LIMITED_MEMORY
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
        if self.knots is None and self.arrival > 0:
            object.__setattr__(self, "knots", max(MIN_KNOTS, int(np.ceil(self.arrival / KNOT_SPACING)) + 1))
        if self.w_du is None:
            object.__setattr__(self, "w_du", W_DU_AIR if self.air_brake else W_DU)
        if self.nodes is None and self.knots is not None:
            object.__setattr__(self, "nodes", max(MIN_NODES, NODES_PER_KNOT * (self.knots - 1)))
        if not tr.couplers or not tr.locos:
            raise ValueError(f"{tr.source}: a route problem needs a locomotive and at least one coupler")
        if self.distance <= 0 or self.arrival <= 0:
            raise ValueError("distance and arrival time must be positive")
        if self.step > MAX_STABLE_STEP:
            raise ValueError(f"playback step {self.step * 1e3:g} ms above the stable {MAX_STABLE_STEP * 1e3:g} ms")
        if not 0.0 <= self.time_weight <= 1e3:
            raise ValueError("time_weight must be between 0 and 1000")
        if not 0.0 <= self.recovery <= 1.0:
            raise ValueError("recovery (the share of the ED brake's energy that counts as returned) must be "
                             "between 0 and 1")
        object.__setattr__(self, "groups", groups_of(self.groups))
        try:
            object.__setattr__(self, "hessian", Hessian(self.hessian))
        except ValueError:
            raise ValueError(f"hessian must be one of {', '.join(h.value for h in Hessian)}, "
                             f"got {self.hessian!r}") from None
        if self.knots < 2 or self.nodes < self.knots:
            raise ValueError("need knots >= 2 and nodes >= knots")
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
        steps = self.arrival / self.step
        record = steps * len(tr.couplers) * 8           # the playback keeps every step's forces
        if steps > limits.MAX_STEPS or record > limits.MAX_RECORD_BYTES:
            raise ValueError(f"arrival {self.arrival:g} s at {self.step * 1e3:g} ms: {steps:.3g} steps, "
                             f"{record / 2 ** 30:.3g} GiB of forces; at most {limits.MAX_RECORD_BYTES / 2 ** 30:g} GiB")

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
                leg = dataclasses.replace(self, train=train, distance=x1 - x0, arrival=t1 - t0, knots=None,
                                          nodes=None, windows=tuple(wins), stops=())
            except ValueError as err:
                raise ValueError(f"leg {i + 1} ({x0:g} to {x1:g} m, {t0:g} to {t1:g} s): {err}") from None
            out.append((leg, t0, x0))
        return tuple(out)


def _speed_limit(law: Law, s, table, cap):
    """Line speed at the positions ``s`` (a column) from the pack's limit table, its steps
    blended over :data:`LIMIT_BLEND` metres by the (smooth) law's Heaviside."""
    starts, changes = table[:cap], table[cap:]
    n = s.shape[0]
    return ca.mtimes(law.step(ca.repmat(s.T, cap, 1) - ca.repmat(starts, 1, n), LIMIT_BLEND).T, changes)


def line_speed(track, x) -> np.ndarray:
    """The line speed limit [m/s] at the positions ``x`` [m] (numbers; the first section's
    limit holds before it, no limit on a track without any)."""
    sec = sorted(track.speed_limits)
    if not sec:
        return np.full(np.shape(x), np.inf)
    starts = np.array([a for a, _ in sec])
    vals = np.array([v for _, v in sec])
    return vals[np.clip(np.searchsorted(starts, x, side="right") - 1, 0, len(sec) - 1)]


def speed_excess(track, x_lead, v_lead, off) -> float:
    """Largest relative excess of the speed over the line speed anywhere along the train,
    max (v - v_lim) / v_lim (<= 0: kept), vehicle ``j`` at ``x_lead - off[j]`` [m]: a
    restriction holds while any vehicle is in it, also one shorter than the train."""
    lim = np.min(line_speed(track, np.subtract.outer(np.asarray(x_lead), np.asarray(off))), axis=1)
    v = np.asarray(v_lead, dtype=float)
    ratio = np.divide(v - lim, lim, out=np.full_like(v, -1.0), where=np.isfinite(lim) & (lim > 0))   # no limit: kept
    return float(np.max(ratio))


def _ks(x, rho):
    """Log-sum-exp of the vector ``x`` with sharpness ``rho``: >= max(x), by at most
    log(n)/rho.  Shifted by the max, which changes neither its value nor its derivative."""
    m = ca.mmax(x)
    return m + ca.log(ca.sum1(ca.exp(rho * (x - m)))) / rho


ADH_SPEEDS = np.linspace(0.0, 40.0, 21)     # [m/s] knots of the adhesion-limit table
ADH_SLIPS = np.geomspace(1e-3, 3.0, 60)      # [m/s] slip velocities searched for the peak


def adhesion_limits(model, tr, P) -> np.ndarray:
    """(locomotives x speeds) largest creep force of each locomotive [N] at the speeds
    ``ADH_SPEEDS``: the peak over slip of the same Polach law the simulator uses."""
    law = Law(tr.simulation.smoothing.law_for("locomotive"))
    w, v = ca.SX.sym("w"), ca.SX.sym("v")
    q = ca.SX.sym("q", len(Locomotive.RUNTIME))
    f = ca.Function("axle", [w, v, q], [4 * Locomotive.axle_force(law, w, v, dict(zip(Locomotive.RUNTIME, ca.vertsplit(q))))])
    loco = np.array(model.params.sym(ca.DM(P), "loco"))
    out = np.empty((model.nL, len(ADH_SPEEDS)))
    W, V = np.meshgrid(ADH_SLIPS, ADH_SPEEDS)
    fm = f.map(W.size)
    for l in range(model.nL):
        F = np.array(fm(W.ravel(), V.ravel(), np.tile(loco[:, l:l + 1], (1, W.size)))).reshape(W.shape)
        out[l] = F.max(axis=1)
    return out


def data_layout(model) -> Layout:
    """The runtime data of the plan's node function (one definition): the vehicles' and
    locomotives' runtime blocks, the locomotive placement, the track and speed-limit
    tables, each vehicle's offset behind the head [m] and the adhesion-limit table [N]."""
    P = model.params.blocks
    return Layout([(n, P[n].rows, P[n].cols) for n in ("veh", "loco", "sel", "track", "limits")]
                  + [("off", model.N, 1), ("adh", model.nL, len(ADH_SPEEDS))])


def route_data(model, tr, P, off) -> np.ndarray:
    """The numbers of :func:`data_layout` for the train ``tr`` with runtime vector ``P``."""
    lay = data_layout(model)
    P = np.asarray(P).ravel()
    vals = {n: model.params.unpack(P, n).reshape(lay.blocks[n].rows, lay.blocks[n].cols, order="F")
            for n in ("veh", "loco", "sel", "track", "limits")}
    return lay.pack(dict(vals, off=off, adh=adhesion_limits(model, tr, P)))


def air_responses(ages, q):
    """The response of every vehicle's brake cylinder to the window's brake-valve steps:
    ``(phi_fill, phi_release)``, (window, N) each, :math:`\\phi(a_i - t_{s,j}; \\tau_{bp,j},
    \\tau_{fill,j})` and the same with :math:`\\tau_{rel,j}` — step :math:`i` of age
    :math:`a_i` [s] (``ages``, a column) seen by vehicle :math:`j` after its signal delay
    :math:`t_{s,j}`, through its brake-pipe lag and its cylinder's filling or release lag
    (:func:`~symtrain.components.brake.two_lag_step`).  ``q``: the vehicles' runtime rows."""
    n = ages.shape[0]
    N = q["t_signal"].shape[1]
    rep = {k: ca.repmat(q[k], n, 1) for k in ("t_signal", "inv_tau_bp", "inv_tau_fill", "inv_tau_rel")}
    age = ca.repmat(ages, 1, N)
    x = age - rep["t_signal"]                                          # (window, N)
    # the cylinder lags' exponentials written as exp(-age/tau) exp(t_s/tau) (capped at 1 before
    # the signal arrives): the first factor is the same for every vehicle of a brake mode, so
    # once the train's numbers are folded in (:func:`folded`) they are shared
    return tuple(two_lag_step(x, 1.0 / rep["inv_tau_bp"], 1.0 / rep[k],
                              ca.fmin(ca.exp(-age * rep[k]) * ca.exp(rep["t_signal"] * rep[k]), 1.0))
                 for k in ("inv_tau_fill", "inv_tau_rel"))


def air_pressures(levels, phi_fill, phi_release, q, full_service: float):
    """Brake-cylinder pressure [Pa] of every vehicle (a (1, N) row) under the plan's
    air-brake command: the brake-valve level :math:`r(t)` [x the full-service reduction
    ``full_service`` Pa], constant between the knots, a step :math:`\\Delta r_m` at each,
    applications through the filling lag and releases through the release lag
    (:func:`air_responses`), the distributor mapping the reduction to a pressure
    (:func:`~symtrain.components.brake.distributor_target`), :func:`air_reduction` then
    :func:`air_distributor`:

    .. math:: p_{bc,j}(t) = p^*_j\\Big(r_{fs} \\big[r_0 + \\sum_m \\Delta r_m^+ \\phi(t - t_m - t_{s,j};
              \\tau_{bp,j}, \\tau_{fill,j}) + \\Delta r_m^- \\phi(t - t_m - t_{s,j}; \\tau_{bp,j},
              \\tau_{rel,j})\\big]\\Big)

    — the empirical brake's laws with its distributor limits applied after the cylinder lag
    instead of before it (what the exact playback then corrects).  ``levels``: the level
    settled before the node's window (``r_0``), then one per window knot; linear in them
    but for the split of each change into an application and a release (smoothed over
    :data:`AIR_SPLIT`).

    The distributor's cap and the return spring's threshold :math:`p_{th} = F_{ret} /
    A_{cyl}` (below it the blocks do not touch the wheel) are rounded over
    :data:`AIR_ROUND` Pa: the pressure returned is :math:`p_{th} + \\mathrm{ramp}(p - p_{th})`,
    so the block force is smooth in the level (with the exact corners IPOPT stalled at a
    level that just reaches the threshold; released, the rounding leaves ~50 N per vehicle)."""
    return air_distributor(air_reduction(levels, phi_fill, phi_release, full_service), q)


def air_reduction(levels, phi_fill, phi_release, full_service: float):
    """The brake-pipe reduction [Pa] each vehicle's distributor has followed (the linear part
    of :func:`air_pressures`, (1, N)); every argument may be a CasADi matrix or numbers."""
    d = levels[1:] - levels[:-1]
    up = 0.5 * (d + ca.sqrt(d * d + AIR_SPLIT ** 2))
    return full_service * (levels[0] + ca.mtimes(up.T, phi_fill) + ca.mtimes((d - up).T, phi_release))


def air_distributor(reduction, q):
    """Brake-cylinder pressure [Pa] from the followed reduction (the rounded distributor and
    return-spring threshold of :func:`air_pressures`)."""
    rnd = Law(Smoothing(enabled=True, width=AIR_ROUND))
    p = rnd.fmin(q["K_d"] * reduction, q["p_max"])
    p_th = q["F_ret"] / ca.fmax(q["A_cyl"], 1e-6)
    return q["has_brake"] * (p_th + rnd.ramp(p - p_th))


def _air_reduction_function(air: int, N: int, full_service: float, diff_responses: bool) -> ca.Function:
    """``air_reduction(A[air + 1], phi_fill, phi_release) -> reduction (1, N)`` of one node
    (:func:`air_reduction`).  Unless ``diff_responses`` the responses are marked as not to
    be differentiated (numbers when the run time is fixed): the constraint Jacobian then has
    only the levels' columns (the responses' would be 2 x window x N per node)."""
    levels = ca.SX.sym("A", air + 1)
    phi_f, phi_r = ca.SX.sym("phi_fill", air, N), ca.SX.sym("phi_release", air, N)
    return ca.Function("air_reduction", [levels, phi_f, phi_r], [air_reduction(levels, phi_f, phi_r, full_service)],
                       ["A", "phi_fill", "phi_release"], ["reduction"],
                       {"is_diff_in": [True, diff_responses, diff_responses]})


def _air_response_function(model, air: int) -> ca.Function:
    """``air_response(age[air], data) -> (phi_fill, phi_release)`` (:func:`air_responses`)
    with the vehicles' rows from the route data (:func:`data_layout`)."""
    lay = data_layout(model)
    data, age = ca.SX.sym("data", lay.size), ca.SX.sym("age", air)
    q = dict(zip(Vehicle.RUNTIME, ca.vertsplit(lay.sym(data, "veh"))))
    return ca.Function("air_response", [age, data], list(air_responses(age, q)), ["age", "data"],
                       ["phi_fill", "phi_release"])


def _node_function(model, tr, G, air: bool = False) -> ca.Function:
    """``qs(s, v, U_g, dT, dC, lim, data[, reduction]) -> (a, F[nC], g_T, g_C, power,
    loco_power[nL], v_lim, adh[nL], F_air)`` of the quasi-static train (``power``: at the
    rims, < 0 in ED braking; ``loco_power``: each locomotive's); ``data`` (:func:`data_layout`) holds every
    number of the train and the track (the transcription folds them in: :func:`folded`).
    ``g_T``, ``g_C``: the log-sum-exp over the couplers of the corrected forces against the
    limits ``lim = (T_max, C_max, rho)`` (<= 0).  With ``air``, the brake-pipe reduction
    each distributor has followed (:func:`air_reduction`, (1, N) [Pa]) sets the cylinder
    pressures (:func:`air_distributor`); ``F_air`` [N]: the train's total brake-block force."""
    law = Law(tr.simulation.smoothing.law_for("vehicle"))
    llaw = Law(tr.simulation.smoothing.law_for("locomotive"))
    tc = model.structure.tables
    N, nL = model.N, model.nL
    s, v = ca.SX.sym("s"), ca.SX.sym("v")
    Ug = ca.SX.sym("U", G.shape[1])
    lay = data_layout(model)
    data = ca.SX.sym("data", lay.size)
    pb = {n: lay.sym(data, n) for n in lay.blocks}
    off = pb["off"]
    slow = Vehicle.slow(law, tc.track, tc.brake_events)
    zero = ca.SX.zeros(1, N)
    veh = pb["veh"]
    q = dict(zip(Vehicle.RUNTIME, ca.vertsplit(veh)))     # rows: (1, N) each
    extra_in = []
    if air:
        reduction = ca.SX.sym("reduction", 1, N)
        p_bc = air_distributor(reduction, q)
        extra_in = [reduction]
    else:
        p_bc = zero
    # the cylinder pressures are the plan's (the brake-event table has no effect), whichever
    # model (empirical or pneumatic) the playback takes them from
    sl = slow.map(N, "serial")(x=(s - off).T, v=v * ca.SX.ones(1, N), p_bc=p_bc, bp_drop=zero,
                               p_bc_ext=p_bc, p=veh, t=0, h=1e-3, track=ca.repmat(pb["track"], 1, N),
                               brake=ca.SX.zeros(2 * tc.brake_events, N))
    sgn = v / ca.sqrt(v * v + SPEED_EPS ** 2)
    # the Davis B, C terms: the vehicle's own law (exact: the plan's speed is >= 0; with the
    # simulator's |v| the sum is the same number to the last bit)
    running = -Vehicle.resisted(Law(Smoothing())).map(N, "serial")(F=zero, v=v * ca.SX.ones(1, N), p=veh)["F_net"]
    R = (running + sl["F_grade"] + sl["F_coulomb"] * sgn).T
    u_l = ca.mtimes(ca.DM(G), Ug)
    loco = pb["loco"]
    ql = dict(zip(Locomotive.RUNTIME, ca.vertsplit(loco)))       # rows: (1, nL) each
    # the body's equivalent mass, plus the wheelsets' and motors' rotation on a locomotive
    # (it turns with the speed at the quasi-static, creep-free limit)
    m_eq = (1.0 / q["inv_m_eq"]).T + ca.mtimes(pb["sel"], (N_AXLES * ql["J_eq"] / ql["r"] ** 2).T)
    F_dem = ca.vertcat(*[Locomotive.demand(llaw, u_l[l], v, dict(zip(Locomotive.RUNTIME, ca.vertsplit(loco[:, l]))))
                         for l in range(nL)])
    exact = Law(Smoothing())        # the table's knots are numbers: plain linear interpolation
    margin = ca.vertcat(*[pwl_time(exact, v, ca.DM(ADH_SPEEDS), pb["adh"][l, :].T, len(ADH_SPEEDS)) - ca.fabs(F_dem[l])
                          for l in range(nL)])
    P_l = F_dem * v                                # (nL, 1) [W] at the rims, < 0 braking
    T = ca.mtimes(pb["sel"], F_dem)                # (N, 1) tractive force per vehicle
    a = ca.sum1(T - R) / ca.sum1(m_eq)
    net = T - R - m_eq * a
    F = ca.cumsum(net)[:N - 1]
    cap = tc.limits
    # the line speed at the head (seen LIMIT_LEAD early), at every vehicle and at the rear
    # (LIMIT_LEAD late): a restriction shorter than the train holds while any vehicle is in it
    pos = ca.vertcat(s + LIMIT_LEAD, s - off, s - off[N - 1] - LIMIT_LEAD)
    v_lim = -_ks(-_speed_limit(law, pos, pb["limits"], cap), LIMIT_SHARPNESS)
    dT, dC, lim = ca.SX.sym("dT", N - 1), ca.SX.sym("dC", N - 1), ca.SX.sym("lim", 3)
    gT = _ks((F + dT) / lim[0] - 1, lim[2])
    gC = _ks((dC - F) / lim[1] - 1, lim[2])
    return ca.Function("route_node", [s, v, Ug, dT, dC, lim, data] + extra_in,
                       [a, F, gT, gC, ca.sum1(P_l), P_l, v_lim, margin, ca.sum2(sl["F_B"])],
                       ["s", "v", "U", "dT", "dC", "lim", "data"] + (["reduction"] if air else []),
                       ["a", "F", "g_T", "g_C", "power", "loco_power", "v_lim", "adh_margin", "F_air"])


def _subset(f: ca.Function, names) -> ca.Function:
    """The SX Function ``f`` with only the outputs ``names`` (the rest of its graph pruned)."""
    ins = [ca.SX.sym(n, f.sparsity_in(k)) for k, n in enumerate(f.name_in())]
    out = f.call(dict(zip(f.name_in(), ins)))
    return ca.Function(f.name(), ins, [out[n] for n in names], list(f.name_in()), list(names))


def folded(f: ca.Function, name: str, value) -> ca.Function:
    """The SX Function ``f`` with its input ``name`` fixed to the numbers ``value``: SX
    propagates them, so what they decide is computed once (the padding entries of the
    track tables, the train's constant masses and resistances): the route's node function
    keeps about a third of its operations, in the virtual machine and in C."""
    i = f.index_in(name)
    ins = [ca.SX.sym(n, f.sparsity_in(k)) for k, n in enumerate(f.name_in()) if k != i]
    args = ins[:i] + [ca.DM(value)] + ins[i:]
    names = [n for k, n in enumerate(f.name_in()) if k != i]
    # equal subexpressions the numbers make (e.g. the same time constant on many vehicles)
    # computed once
    return ca.Function(f.name(), ins, ca.cse(f.call(args)), names, list(f.name_out()))


def quasi_static_forces(train, catalogue, s: float, v: float, u, groups: str = "single") -> dict:
    """The quasi-static train at head position ``s`` [m], speed ``v`` [m/s] and group
    commands ``u``: its acceleration ``a`` [m/s^2] and coupler forces ``F`` [N] (tension
    positive), with the train file's data and smooth laws — the plan's model, for checks."""
    tr = smooth_train(train)
    model = model_for(tr.structure())
    S0, P0 = pack(model, tr, catalogue)
    x0 = np.asarray(S0[model.states.blocks["x"].slice()]).ravel()
    G, _ = group_matrix(tr, groups)
    f = _node_function(model, tr, G)
    r = f(s=s, v=v, U=np.atleast_1d(u), dT=0, dC=0, lim=[1, 1, 1], data=route_data(model, tr, P0, x0[int(tr.lead)] - x0))
    return {"a": float(r["a"]), "F": np.array(r["F"]).ravel()}


def nlp_functions(x, p, f, g, exact_hessian: bool, dense_rows: int = 0):
    """The NLP's oracle ``(x, p) -> (f, g)`` and the derivatives IPOPT calls (objective
    gradient, constraint Jacobian with its sparsity, with ``exact_hessian`` the Lagrangian's
    Hessian), generated C through the kernel cache (keyed by their code: one build per
    problem structure, the train's numbers are parameters); returns the oracle, the
    ``nlpsol`` options that hand IPOPT the compiled derivatives, and whether they are
    compiled (without a C compiler: CasADi's virtual machine, as before).

    The last ``dense_rows`` rows of ``g`` (timetable windows: every node position) are
    differentiated on their own: in one Jacobian a dense row defeats the column colouring,
    one forward sweep per node (the test train's route: 426 instructions without a window,
    11,882 and a 34 s build with one; split: 587 and 1.7 s, the same plan)."""
    ng = g.shape[0]
    jac = (ca.vertcat(ca.jacobian(g[:ng - dense_rows], x), ca.jacobian(g[ng - dense_rows:], x)) if dense_rows
           else ca.jacobian(g, x))
    fns = [("nlp", ca.Function("nlp", [x, p], [f, g], ["x", "p"], ["f", "g"])),
           ("nlp_grad_f", ca.Function("nlp_grad_f", [x, p], [f, ca.gradient(f, x)], ["x", "p"], ["f", "grad_f_x"])),
           ("nlp_jac_g", ca.Function("nlp_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"]))]
    if exact_hessian:
        lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
        H = ca.triu(ca.hessian(lf * f + ca.dot(lg, g), x)[0])
        fns.append(("nlp_hess_l", ca.Function("nlp_hess_l", [x, p, lf, lg], [H], ["x", "p", "lam_f", "lam_g"],
                                              ["hess_gamma_x_x"])))
    base = {"print_time": False}
    try:
        # -O1: evaluated a few hundred times per solve, not per step; -O3 took 2.4x longer
        # to build the 54-vehicle route's functions (33 vs 14 s) for the same solve time
        lib = compile_bundle(Bundle("route NLP", tuple(fns)), CompileOptions().at_level("-O1"))
    except CompilerMissing:
        return fns[0][1], dict(base, expand=EXPAND), False
    ext = {role: lib.external(role) for role, _ in fns}
    opts = {"grad_f": ext["nlp_grad_f"], "jac_g": ext["nlp_jac_g"],
            # the multipliers come from IPOPT; the base class would differentiate the
            # oracle again to recompute them, which a compiled oracle does not offer
            "no_nlp_grad": True, "calc_lam_p": False, "calc_lam_x": False, "calc_f": False, "calc_g": False}
    if exact_hessian:
        opts["hess_lag"] = ext["nlp_hess_l"]
    return ext["nlp"], dict(base, **opts), True


class _Transcription:
    """The NLP of one problem's structure; the vehicle data and the modifiers are its
    parameters, so every correction round reuses it."""

    def __init__(self, prob: RouteProblem, model, tr, data):
        self.prob = prob
        G, self.names = prob.group_matrix()
        self.G = G
        nG, N, K, M = G.shape[1], model.N, prob.nodes, prob.knots
        nC = N - 1
        free = prob.time_weight > 0
        # nodes and knots evenly spaced over the run time T (fixed at the arrival time, or a
        # decision in [T_MIN_FRACTION, 1] x arrival with a time weight): the interpolation
        # weights do not depend on T
        tn, tkn = np.linspace(0, 1, K + 1), np.linspace(0, 1, M)
        W = np.array([_interpolation_row(tkn, tt) for tt in tn])
        self.tn, self.tkn = tn, tkn
        self.W = W
        # the air-brake levels, one per knot interval, and the window of knots whose steps
        # have not settled at a node (the settled ones add up to the window's base level)
        nA = M - 1 if prob.air_brake else 0
        self.window = _air_window(prob, model, data, M) if nA else 0
        # the decision vector (one definition): commands at the knots, air-brake levels,
        # scaled positions and speeds at the nodes, run time / arrival
        # and, when the ED brake returns less than all its energy, each locomotive's traction
        # power at each node (>= 0 and >= its power: its positive part at the optimum, exact
        # where a rounded max(P, 0) made the NLP stiff)
        split = prob.recovery < 1             # the traction power counts apart from the ED brake's
        nL = model.nL if split else 0
        self.x_layout = Layout([("U", nG, M), ("A", nA, 1), ("s", 1, K + 1), ("v", 1, K + 1), ("T", 1, 1),
                                ("Pp", nL, K + 1)])
        fn = folded(_node_function(model, tr, G, bool(nA)), "data", data)
        # what the NLP needs of each node, and what only the report needs (the coupler forces
        # one by one, the brake force), so the oracle and its derivatives carry only the former
        outs = ("a", "g_T", "g_C", "power", "v_lim", "adh_margin") + (("loco_power",) if split else ())
        node = mapped(_subset(fn, outs), "route_nodes", K + 1, ("lim",))
        node_report = mapped(_subset(fn, ("F", "F_air")), "route_report", K + 1, ("lim",))
        U = ca.MX.sym("U", nG, M)
        A = ca.MX.sym("A", nA)
        sn, vn = ca.MX.sym("s", 1, K + 1), ca.MX.sym("v", 1, K + 1)      # scaled decisions
        Tn = ca.MX.sym("T")                                              # run time / arrival
        Pp = ca.MX.sym("Pp", nL, K + 1)                                  # traction power / P_SCALE
        T = prob.arrival * Tn
        s, v = S_SCALE * sn, V_SCALE * vn
        dT, dC = ca.MX.sym("dT", nC, K + 1), ca.MX.sym("dC", nC, K + 1)
        dv, ds = ca.MX.sym("dv", 1, K + 1), ca.MX.sym("ds")
        stop = ca.MX.sym("stop", 1, K + 1)            # 1 at the nodes where the plan is at rest
        s0 = ca.MX.sym("s0")
        # timetable windows: each position [m from the start] and the interpolation of the node
        # positions at its earliest and latest time (data: the structure is their number)
        nw = len(prob.windows)
        win_x, win_lo, win_hi = ca.MX.sym("win_x", nw), ca.MX.sym("win_lo", nw, K + 1), ca.MX.sym("win_hi", nw, K + 1)
        Un = ca.mtimes(U, ca.sparsify(ca.DM(W.T)))          # (nG, K+1); two knots per node
        lim = ca.MX.sym("lim", 3)
        args = [s, v, Un, dT, dC, lim]
        nphi = (self.window, N * (K + 1)) if nA and not free else (0, 1)
        phi_f, phi_r = ca.MX.sym("phi_fill", *nphi), ca.MX.sym("phi_release", *nphi)
        self.phi = [np.zeros(nphi), np.zeros(nphi)]
        if nA:
            sel, age = _air_selection(tn, tkn, self.window)
            # the vehicles' responses to each node's window of steps, from the steps' ages:
            # numbers when the run time is fixed (NLP parameters: computed once, nothing to
            # differentiate), else functions of T; the reductions they give, linear in the
            # levels but for the application/release split, per node and vehicle
            nW = self.window
            resp = mapped(folded(_air_response_function(model, nW), "data", data), "air_responses", K + 1, ())
            if free:
                phi_f, phi_r = resp(T * ca.DM(age))
            else:
                self.phi = [np.array(r) for r in resp(prob.arrival * age)]
            L = ca.reshape(ca.mtimes(sel, A), nW + 1, K + 1)
            red = mapped(_air_reduction_function(nW, N, prob.catalogue.brake["full_service_reduction"], free),
                         "air_reductions", K + 1, ())
            args += [red(L, phi_f, phi_r)]
        a, gT, gC, pw, vl, adh, *pos = node(*args)
        F, F_air = node_report(*args)
        h = T / K
        if split:   # traction - recovery x ED brake = recovery x power + (1 - recovery) x traction
            pw = prob.recovery * pw + (1.0 - prob.recovery) * P_SCALE * ca.sum1(Pp)
        defect = ca.vertcat(s[1:] - s[:-1] - 0.5 * h * (v[1:] + v[:-1]),
                            v[1:] - v[:-1] - 0.5 * h * (a[1:] + a[:-1]))
        E = 0.5 * h * (ca.sum2(pw[:-1]) + ca.sum2(pw[1:]))
        dU = U[:, 1:] - U[:, :-1]
        dA = ca.sumsqr(A[1:] - A[:-1]) if nA > 1 else 0.0
        # a correction round stays near the previous round's commands (a proximal term,
        # W_PROX; 0 in the first round): with a flat energy (most of the braking energy
        # returned) the plan otherwise moves between rounds faster than the modifiers follow
        U_prev, w_prox = ca.MX.sym("U_prev", nG, M), ca.MX.sym("w_prox")
        f = (E / E_REF + prob.w_du * ca.sumsqr(dU) + AIR_STEP_WEIGHT * dA + w_prox * ca.sumsqr(U - U_prev)
             + prob.time_weight * Tn + AIR_WEIGHT * ca.sum1(A))
        # every coupler at every node, aggregated per node by a log-sum-exp over the couplers
        # (conservative: >= the largest, by at most log(nC)/rho of the limit)
        g = [ca.vec(defect[0, :]) / 10.0, ca.vec(defect[1, :]),
             ca.vec(gT), ca.vec(gC),
             ca.vec(v + dv - vl), ca.vec(adh) / 1e5, ca.vec(dU) / (prob.rate_max * T / (M - 1)),
             (s[0, -1] + ds - s0 - prob.distance) / 100.0, ca.vec(stop * v),
             ca.vec(Pp - pos[0] / P_SCALE) if split else ca.MX(0, 1),
             (ca.mtimes(win_lo, s.T) - s0 - win_x) / 100.0, (ca.mtimes(win_hi, s.T) - s0 - win_x) / 100.0]
        inf = np.inf
        nw = len(prob.windows)
        self.lbg = np.concatenate([np.zeros(2 * K), np.full(2 * (K + 1), -inf),
                                   np.full(K + 1, -inf), np.zeros(model.nL * (K + 1)),
                                   np.full(nG * (M - 1), -1.0), [0.0], np.full(K + 1, -inf), np.zeros(nL * (K + 1)),
                                   np.full(nw, -inf), np.zeros(nw)])
        self.ubg = np.concatenate([np.zeros(2 * K), np.zeros(2 * (K + 1)),
                                   np.zeros(K + 1), np.full(model.nL * (K + 1), inf),
                                   np.full(nG * (M - 1), 1.0), [0.0], np.full(K + 1, STOP_SPEED), np.full(nL * (K + 1), inf),
                                   np.zeros(nw), np.full(nw, inf)])
        ng = [K, K, K + 1, K + 1, K + 1, model.nL * (K + 1), nG * (M - 1), 1, K + 1, nL * (K + 1), nw, nw]
        assert sum(ng) == len(self.lbg)
        x = self.x_layout.stack({"U": U, "A": A, "s": sn, "v": vn, "T": Tn, "Pp": Pp})
        # the parameters (one definition): the modifiers, the start position, the limits
        # (tension, compression, log-sum-exp sharpness), the stop mask and, with the air brake
        # and a fixed run time, the vehicles' brake responses (:func:`air_responses`)
        self.p_layout = Layout([("U_prev", nG, M), ("w_prox", 1, 1), ("dT", nC, K + 1), ("dC", nC, K + 1), ("dv", 1, K + 1), ("ds", 1, 1),
                                ("s0", 1, 1), ("lim", 3, 1), ("stop", 1, K + 1),
                                ("phi_fill",) + nphi, ("phi_release",) + nphi,
                                ("win_x", nw, 1), ("win_lo", nw, K + 1), ("win_hi", nw, K + 1)])
        p = self.p_layout.stack({"U_prev": U_prev, "w_prox": w_prox, "dT": dT, "dC": dC, "dv": dv, "ds": ds, "s0": s0, "lim": lim,
                                 "stop": stop,
                                 "phi_fill": phi_f if not free else ca.MX(*nphi),
                                 "phi_release": phi_r if not free else ca.MX(*nphi),
                                 "win_x": win_x, "win_lo": win_lo, "win_hi": win_hi})
        self.shapes = dict(nG=nG, M=M, K=K, nC=nC, N=N)
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": MAX_ITER, "tol": 1e-6, "mu_strategy": "adaptive",
                 "linear_solver": "mumps", "hessian_approximation": prob.hessian.value, "limited_memory_max_history": 30}
        ipopt.update(FLAT_STOP)
        # the correction rounds start from the previous round's primal-dual solution: a warm
        # start keeps IPOPT near it instead of pushing it back into the interior
        warm = dict(ipopt, warm_start_init_point="yes", warm_start_bound_push=1e-6,
                    warm_start_slack_bound_push=1e-6, warm_start_mult_bound_push=1e-6, mu_init=1e-5)
        oracle, extra, self.compiled = nlp_functions(x, p, f, ca.vertcat(*g), prob.hessian is Hessian.EXACT,
                                                     dense_rows=2 * nw)   # the windows' rows, last
        self.solver = ca.nlpsol("route", "ipopt", oracle, dict(extra, ipopt=ipopt))
        self.warm_solver = ca.nlpsol("route_warm", "ipopt", oracle, dict(extra, ipopt=warm))
        self.evaluate = ca.Function("route_plan", [x, p], [F, F - dC, E, s, v, F + dT, F_air],
                                    ["x", "p"], ["F_qs", "F_comp", "E", "s", "v", "F_tens", "F_air"])

    def bounds(self, s0: float, v0: float):
        sh, lay = self.shapes, self.x_layout
        free = self.prob.time_weight > 0
        U_lo, U_hi = np.full((sh["nG"], sh["M"]), -1.0), np.full((sh["nG"], sh["M"]), 1.0)
        U_lo[:, 0] = U_hi[:, 0] = 0.0                    # the controller starts at zero
        nA = lay.blocks["A"].size
        s_lo, s_hi = np.full(sh["K"] + 1, -np.inf), np.full(sh["K"] + 1, np.inf)
        v_lo, v_hi = np.zeros(sh["K"] + 1), np.full(sh["K"] + 1, np.inf)
        s_lo[0] = s_hi[0] = s0 / S_SCALE
        v_lo[0] = v_hi[0] = v0 / V_SCALE
        nP = lay.blocks["Pp"].size
        lbx = lay.pack({"U": U_lo, "A": np.zeros(nA), "s": s_lo, "v": v_lo, "T": T_MIN_FRACTION if free else 1.0,
                        "Pp": np.zeros(nP)})
        ubx = lay.pack({"U": U_hi, "A": np.ones(nA), "s": s_hi, "v": v_hi, "T": 1.0, "Pp": np.full(nP, np.inf)})
        return lbx, ubx

    def guess(self, U, s, v) -> np.ndarray:
        """The decision vector of commands ``U`` (groups x knots), node positions and speeds
        [m, m/s], no air brake, the run time at the arrival."""
        return self.x_layout.pack({"U": U, "A": np.zeros(self.x_layout.blocks["A"].size),
                                   "s": s / S_SCALE, "v": v / V_SCALE, "T": 1.0,
                                   "Pp": np.zeros(self.x_layout.blocks["Pp"].size)})

    def window_data(self) -> dict:
        """The timetable windows as NLP parameters: positions, and the rows interpolating the
        node positions linearly in time at each earliest and latest time."""
        K1, T = len(self.tn), self.prob.arrival
        rows = {"win_lo": np.zeros((len(self.prob.windows), K1)), "win_hi": np.zeros((len(self.prob.windows), K1))}
        for j, (_, lo, hi) in enumerate(self.prob.windows):
            for key, t in (("win_lo", lo), ("win_hi", hi)):
                rows[key][j] = _interpolation_row(T * self.tn, t)
        return dict(rows, win_x=np.array([w[0] for w in self.prob.windows]))

    def unpack(self, x):
        """(commands (groups x knots), air-brake levels [x full service], node positions [m],
        node speeds [m/s], run time [s]) of the decision vector ``x``."""
        lay, x = self.x_layout, np.asarray(x).ravel()
        U = lay.unpack(x, "U").reshape(self.shapes["nG"], self.shapes["M"], order="F")
        # the air-brake levels clipped to their bounds (IPOPT relaxes them by ~1e-8)
        return (U, np.clip(lay.unpack(x, "A"), 0.0, 1.0), S_SCALE * lay.unpack(x, "s"), V_SCALE * lay.unpack(x, "v"),
                self.prob.arrival * float(lay.unpack(x, "T")[0]))


def _interpolation_row(t_nodes, t: float) -> np.ndarray:
    """Weights of the nodes (times ``t_nodes``) that interpolate a node quantity linearly at ``t``
    (the knots' commands at the nodes, the node positions at a window's times)."""
    w = np.zeros(len(t_nodes))
    j = min(max(int(np.searchsorted(t_nodes, t, side="right")) - 1, 0), len(t_nodes) - 2)
    a = (t - t_nodes[j]) / (t_nodes[j + 1] - t_nodes[j])
    w[j], w[j + 1] = 1.0 - a, a
    return w


def passing_times(t, x, positions) -> np.ndarray:
    """When a run (times ``t`` [s], head positions ``x`` [m] from its start) first reaches each
    position [m] (linear between samples; nan if it never does)."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    out = np.full(len(positions), np.nan)
    for j, p in enumerate(positions):
        k = np.flatnonzero(x >= p)
        if k.size:
            k = int(k[0])
            out[j] = t[0] if k == 0 else t[k - 1] + (p - x[k - 1]) / (x[k] - x[k - 1]) * (t[k] - t[k - 1])
    return out


def _air_window(prob: RouteProblem, model, data, M: int) -> int:
    """How many knots back an air-brake step still matters at a node: the latest signal
    arrival plus :data:`AIR_SETTLED` of the longest brake time constant (pipe, filling,
    release), in knot spacings at the shortest run time."""
    veh = data_layout(model).unpack(data, "veh").reshape(len(Vehicle.RUNTIME), model.N, order="F")
    row = dict(zip(Vehicle.RUNTIME, veh))
    tau = max(float(np.max(1.0 / row[k])) for k in ("inv_tau_bp", "inv_tau_fill", "inv_tau_rel"))
    settle = float(np.max(row["t_signal"])) + AIR_SETTLED * tau
    spacing = (T_MIN_FRACTION if prob.time_weight > 0 else 1.0) * prob.arrival / (M - 1)
    return int(min(M - 1, np.ceil(settle / spacing) + 1))


def _air_selection(tn, tkn, window: int):
    """Per node: which air-brake levels (one per knot interval, constant from its knot on)
    its window sees — a sparse selection ((window + 1) (nodes) x levels; before the first
    knot, level 0) — and each window step's age in run times ((window) x nodes)."""
    M, K1 = len(tkn), len(tn)
    rows, cols = [], []
    age = np.zeros((window, K1))
    for k, tt in enumerate(tn):
        m = min(int(np.searchsorted(tkn, tt, side="right")) - 1, M - 2)
        for i in range(window + 1):
            j = m - window + i
            if j >= 0:
                rows.append(k * (window + 1) + i)
                cols.append(j)
            if i and j >= 0:
                age[i - 1, k] = tt - tkn[j]
    sel = ca.DM(ca.Sparsity.triplet((window + 1) * K1, M - 1, rows, cols), 1.0)
    return sel, age


def route_train(prob: RouteProblem, t_events=(), levels=()):
    """The train as the route runs it: from rest with the brakes released, whatever the
    file's manoeuvre, and the plan's air-brake steps — service applications, brake-pipe
    reductions ``levels`` [Pa] from the times ``t_events`` [s] on — its only brake events."""
    tr = prob.train
    man = dataclasses.replace(tr.manoeuvre, name="route", initial_speed=0.0, settle=0.0, emergency=False,
                              brake_events=tuple((float(t), float(r)) for t, r in zip(t_events, levels)))
    return dataclasses.replace(tr, manoeuvre=man, tables=table_capacity(tr.track, man))


def playback_route(prob: RouteProblem, t_knots, U, G, air=None, S0=None) -> dict:
    """Commands linear between the knots (groups x knots) and, with ``air`` (one level per
    knot interval [x full service]), the air-brake steps at the knots, through the compiled
    stepping library with the exact laws (:func:`symtrain.ocp.driving.play_commands`) until
    the last knot, plus the times [s] and the group commands per step; ``energy`` counts
    ``prob.recovery`` of the ED brake's energy as returned."""
    n = int(round(t_knots[-1] / prob.step))
    t = np.arange(n + 1) * prob.step
    Ut = np.array([np.interp(t, t_knots, U[g]) for g in range(U.shape[0])])   # (groups, steps)
    if air is not None and len(air):
        train = route_train(prob, t_knots[:-1], np.asarray(air) * prob.catalogue.brake["full_service_reduction"])
    else:
        train = route_train(prob)
    out = play_commands(train, prob.catalogue, prob.step, G @ Ut, prob.recovery,
                        prob.start_state if S0 is None else S0)
    return dict(out, t=t, u=Ut)


def _window_extremes(pb, t_nodes, s_nodes):
    """Per node, the played-back force envelope over the node's neighbourhood in time (half
    a segment each side): (max, min) arrays (nodes, couplers); and the played-back speed's
    max where the head passed the node's plan position (the limits are along the track, and
    the exact run may be ahead of or behind the plan in time), in time where it did not."""
    h = t_nodes[1] - t_nodes[0]
    K1, nC = len(t_nodes), pb["F"].shape[1]
    idx = np.clip(np.round((pb["t"] / h)).astype(int), 0, K1 - 1)   # nearest node of each step
    Fmax, Fmin, vt, vs = (np.full((K1, nC), -np.inf), np.full((K1, nC), np.inf), np.full(K1, -np.inf),
                          np.full(K1, -np.inf))
    np.maximum.at(Fmax, idx, pb["F"])
    np.minimum.at(Fmin, idx, pb["F"])
    np.maximum.at(vt, idx, pb["v_lead"])
    # nearest node by position: the midpoints between the plan's node positions split the track
    mid = 0.5 * (s_nodes[1:] + s_nodes[:-1])
    js = np.searchsorted(mid, pb["x_lead"])
    np.maximum.at(vs, js, pb["v_lead"])
    return Fmax, Fmin, np.where(np.isfinite(vs), vs, vt)


def held_until_rear(speed_limits, length: float) -> tuple:
    """Line speed sections ``((s_from, v_max), ...)`` [m, m/s] as the head must keep them
    for a train ``length`` [m] long: a section's limit holds until the rear has left it
    (from its start to its end + ``length``), the lowest where they overlap."""
    sec = sorted(speed_limits)
    if not sec:
        return ()
    ends = [b[0] for b in sec[1:]] + [np.inf]
    cuts = sorted({s0 for s0, _ in sec} | {e + length for e in ends if np.isfinite(e)})

    def at(x):
        return min(v for (s0, v), e in zip(sec, ends) if s0 <= x < e + length)
    out = []
    for x in cuts:
        v = at(x)
        if not out or out[-1][1] != v:
            out.append((float(x), float(v)))
    return tuple(out)


def pid_reference(prob: RouteProblem, accel: float = 0.1, decel: float = 0.1, extra: float = 60.0,
                  rear_clears: bool = False):
    """The PID driver of the train file on the same route, following a timetable speed
    profile: accelerate at ``accel``, cruise, brake at ``decel`` to stand at the target at
    the arrival time (the cruising speed solves distance = area); the driver also holds the
    line speed limit at the head — with ``rear_clears`` each limit until the rear has passed
    it, as the route plan must (:func:`held_until_rear`).  Runs ``extra`` seconds past the
    arrival so the train can come to rest.  Returns the Result."""
    from symtrain.simulation.simulator import Simulator
    L, T = prob.distance, prob.arrival
    c = 0.5 / accel + 0.5 / decel
    disc = T * T - 4 * c * L
    if disc < 0:
        raise ValueError(f"{L:g} m in {T:g} s needs more than {accel:g}/{decel:g} m/s2")
    vc = (T - np.sqrt(disc)) / (2 * c)
    t1, t2 = vc / accel, T - vc / decel
    prof = ((0.0, 0.0, 0.0), (t1, vc, 0.0), (t2, vc, 0.0), (T, 0.0, 0.0))
    tr = route_train(prob)           # from rest, no brake events: the route's own start
    if rear_clears:
        length = float(sum(v.length for v in tr.vehicles))
        tr = dataclasses.replace(tr, track=dataclasses.replace(
            tr.track, speed_limits=held_until_rear(tr.track.speed_limits, length)))
    man = dataclasses.replace(tr.manoeuvre, pid=True, profile=prof, name="timetable")
    sim = dataclasses.replace(tr.simulation, duration=T + extra, step=prob.step, output_step=max(prob.step, 0.05),
                              outputs=("x", "v", "u"))   # what the plan reads, whatever the file records
    return Simulator(dataclasses.replace(tr, manoeuvre=man, simulation=sim, tables=table_capacity(tr.track, man)),
                     prob.catalogue).run()


def _windows_kept(prob: RouteProblem, passed) -> bool:
    """Whether the exact run passed every window's position within its times, give or take
    ``tolerance`` x the arrival time."""
    slack = prob.tolerance * prob.arrival
    return all(np.isfinite(t) and lo - slack <= t <= hi + slack for t, (_, lo, hi) in zip(passed, prob.windows))


def _stops_kept(prob: RouteProblem, legs, x_stop, v_stop) -> bool:
    """Each stop reached within ``tolerance`` x its leg's distance and at rest at its departure."""
    return all(abs(x - st[0]) <= prob.tolerance * leg.distance and v <= ARRIVED_SPEED
               for st, (leg, _, _), x, v in zip(prob.stops, legs, x_stop, v_stop))


def _stop_ramp(prob: RouteProblem, u_end, dwell: float) -> float:
    """[s] the command's way to zero at a stop: at the rate limit, within half the dwell."""
    return min(float(np.max(np.abs(u_end))) / prob.rate_max, 0.5 * dwell)


def _timetable(prob: RouteProblem, log=None, interrupted=lambda: False) -> RouteSolution:
    """The route with intermediate stops: each leg planned by :func:`quasi_static`, then the
    whole timetable as one exact run (at each stop the command ramped to zero at
    ``rate_max`` and held), checked like one leg plus each stop's position and rest."""
    t_setup = time.perf_counter()
    legs = list(prob.legs())
    sols, G = [], prob.group_matrix()[0]
    for i, (leg, t0, x0) in enumerate(legs):
        if i:   # the leg starts as the exact run left the train: its last leg, then standing at the stop
            prev, dwell = sols[-1], t0 - (legs[i - 1][1] + sols[-1].t_knots[-1])
            ramp = _stop_ramp(prob, prev.u[-1], dwell)
            tk = np.array([0.0, ramp, dwell]) if ramp > 0 else np.array([0.0, dwell])
            Us = np.column_stack([prev.u[-1]] + [np.zeros(len(prev.u[-1]))] * (len(tk) - 1))
            stand = playback_route(leg, tk, Us, G, S0=prev.playback["S_end"])
            leg = dataclasses.replace(leg, start_state=stand["S_end"])
            legs[i] = (leg, t0, x0)
        try:
            sols.append(_plan(leg, None if log is None else (lambda row, i=i: log(dict(row, leg=i + 1))), interrupted))
        except ValueError as err:
            raise ValueError(f"leg {i + 1}: {err}") from None
    tk, U = [], []
    for i, ((leg, t0, _), sol) in enumerate(zip(legs, sols)):
        tk.append(sol.t_knots + t0)
        U.append(sol.u.T)
        if i + 1 < len(legs):                   # at the stop: to zero at the rate limit, held until the departure
            t_arr, t_dep, u_end = t0 + sol.t_knots[-1], legs[i + 1][1], sol.u[-1]
            ramp = _stop_ramp(prob, u_end, t_dep - t_arr)
            if ramp > 0:
                tk.append(np.array([t_arr + ramp]))
                U.append(np.zeros((U[-1].shape[0], 1)))
    t_knots, Uall = np.concatenate(tk), np.hstack(U)
    t0 = time.perf_counter()
    pb = playback_route(prob, t_knots, Uall, G)
    t_play = time.perf_counter() - t0
    trs = smooth_train(route_train(prob))
    model = model_for(trs.structure())
    S0, _ = pack(model, trs, prob.catalogue)
    x0 = np.asarray(S0[model.states.blocks["x"].slice()]).ravel()
    off = x0[int(trs.lead)] - x0
    x = pb["x_lead"] - pb["x_lead"][0]
    dep = [int(round(t / prob.step)) for t in (legs[i + 1][1] for i in range(len(prob.stops)))]
    x_stop, v_stop = [float(x[k]) for k in dep], [float(abs(pb["v_lead"][k])) for k in dep]
    lasts = [sol.history[-1] for sol in sols]
    row = {"round": "timetable", "status": "; ".join(sorted({sol.status for sol in sols})),
           "iterations": sum(sol.iterations for sol in sols),
           "plan_tension_N": max(r["plan_tension_N"] for r in lasts),
           "plan_compression_N": min(r["plan_compression_N"] for r in lasts),
           "exact_tension_N": float(pb["F"].max()), "exact_compression_N": float(pb["F"].min()),
           "plan_distance_m": float(sum(r["plan_distance_m"] for r in lasts)), "exact_distance_m": float(x[-1]),
           "exact_final_speed": float(pb["v_lead"][-1]),
           "plan_energy_J": float(sum(sol.energy_plan for sol in sols)), "exact_energy_J": pb["energy"],
           "leg_exact_energy_J": [float(sol.playback["energy"]) for sol in sols],
           "arrival_s": float(t_knots[-1]), "max_air_brake": 0.0,
           "exact_speed_excess": speed_excess(prob.train.track, pb["x_lead"], pb["v_lead"], off),
           "exact_window_pass_s": passing_times(pb["t"], x, [w[0] for w in prob.windows]).tolist(),
           "exact_stop_m": x_stop, "exact_stop_departure_speed": v_stop}
    if log:
        log(row)
    agree = (abs(row["exact_tension_N"] - row["plan_tension_N"]) <= prob.tolerance * prob.tension_max
             and abs(row["exact_compression_N"] - row["plan_compression_N"]) <= prob.tolerance * prob.compression_max
             and abs(row["exact_distance_m"] - prob.distance) <= prob.tolerance * prob.distance
             and row["exact_final_speed"] <= ARRIVED_SPEED and row["exact_speed_excess"] <= prob.tolerance
             and _windows_kept(prob, row["exact_window_pass_s"]) and _stops_kept(prob, legs, x_stop, v_stop))
    done = all(sol.success for sol in sols) and agree
    status = row["status"] if done else (
        "; ".join(f"leg {i + 1}: {sol.status}" for i, sol in enumerate(sols) if not sol.success)
        or f"the whole timetable's exact run differs from the legs' plans by more than {100 * prob.tolerance:g} %")
    hist = [dict(r, leg=i + 1) for i, sol in enumerate(sols) for r in sol.history] + [row]
    cat = (lambda name: np.concatenate([getattr(sol, name) + (t0 if name == "t" else 0.0)
                                        for (_, t0, _), sol in zip(legs, sols)]))
    return RouteSolution(t_knots, Uall.T, sols[0].groups, cat("t"), cat("s"), cat("v"),
                         np.vstack([sol.F_plan for sol in sols]), np.vstack([sol.Fc_plan for sol in sols]),
                         row["plan_energy_J"], pb, hist, done, status, row["iterations"],
                         sum(sol.solve_seconds for sol in sols), t_play + sum(sol.playback_seconds for sol in sols),
                         time.perf_counter() - t_setup - t_play - sum(sol.solve_seconds + sol.playback_seconds
                                                                      for sol in sols),
                         (prob.tension_max, prob.compression_max), None)


def quasi_static(prob: RouteProblem, log=None) -> RouteSolution:
    """The plan of ``prob`` (module docstring; with stops leg by leg, :func:`_timetable`).
    Ctrl-C ends it in KeyboardInterrupt, also when it comes during an IPOPT solve (which
    CasADi would turn into a failed round and go on)."""
    from symtrain.codegen.entry import remembered_interrupt, without_interrupt_report
    with without_interrupt_report(), remembered_interrupt() as interrupted:
        sol = _timetable(prob, log, interrupted) if prob.stops else _plan(prob, log, interrupted)
    return dataclasses.replace(sol, problem=problem_record(prob))


def problem_record(prob: RouteProblem) -> dict:
    """The problem's figures a result keeps (plain data, SI): what its report, plot and
    saved folder say about the route without the train or catalogue objects."""
    return {"train": prob.train.name, "distance_m": float(prob.distance), "arrival_s": float(prob.arrival),
            "tension_max_N": float(prob.tension_max), "compression_max_N": float(prob.compression_max),
            "recovery": float(prob.recovery), "time_weight": float(prob.time_weight),
            "groups": prob.groups.value, "air_brake": bool(prob.air_brake),
            "windows": [list(w) for w in prob.windows], "stops": [list(w) for w in prob.stops],
            "full_service_reduction_Pa": float(prob.catalogue.brake["full_service_reduction"]),
            "speed_limits": [[float(a), float(v)] for a, v in sorted(prob.train.track.speed_limits)]}


def _plan(prob: RouteProblem, log=None, interrupted=lambda: False) -> RouteSolution:
    t_setup = time.perf_counter()
    # the plan's data from the train as the route runs it (its brake signal delays and time
    # constants those of a service application; the event levels do not enter the plan)
    M = prob.knots
    trs = smooth_train(route_train(prob, *((prob.arrival * np.linspace(0, 1, M)[:-1], np.zeros(M - 1))
                                           if prob.air_brake else ())))
    model = model_for(trs.structure())
    S0, P0 = pack(model, trs, prob.catalogue)
    xb = model.states.blocks["x"]
    x0 = np.asarray(S0[xb.slice()]).ravel()
    lead = int(trs.lead)
    off = x0[lead] - x0
    v0 = 0.0
    tp = _Transcription(prob, model, trs, route_data(model, trs, P0, off))
    sh = tp.shapes
    K1, nC = sh["K"] + 1, sh["nC"]
    # the guess: the PID driver on a timetable profile of the same route
    res = pid_reference(prob)
    tt = res.t
    s_g = np.interp(prob.arrival * tp.tn, tt, res["x"][:, lead])
    v_g = np.interp(prob.arrival * tp.tn, tt, res["v"][:, lead])
    u_g = np.interp(prob.arrival * tp.tkn, tt, res["u"][:, 0])
    U_g = np.tile(np.clip(u_g, -1, 1), (sh["nG"], 1))
    U_g[:, 0] = 0.0
    xg = tp.guess(U_g, s_g, v_g)
    lbx, ubx = tp.bounds(x0[lead], v0)
    mods = dict(dT=np.zeros((nC, K1)), dC=np.zeros((nC, K1)), dv=np.zeros(K1), ds=0.0)
    n_stop = 1                     # the plan is at rest at its last node ...
    setup = time.perf_counter() - t_setup
    hist, iters, t_solve, t_play = [], 0, 0.0, 0.0
    lam = {}
    sol = None
    for rnd in range(prob.corrections + 1):
        stop = np.zeros(K1)
        stop[K1 - n_stop:] = 1.0
        pd = dict(mods, s0=x0[lead], lim=[prob.tension_max, prob.compression_max, prob.rho],
                  stop=stop, phi_fill=tp.phi[0], phi_release=tp.phi[1], **tp.window_data())
        U_prev = tp.unpack(xg)[0]
        p = tp.p_layout.pack(dict(pd, U_prev=U_prev, w_prox=W_PROX if lam else 0.0))
        t0 = time.perf_counter()
        solver = tp.warm_solver if lam else tp.solver
        r = solver(x0=xg, p=p, lbx=lbx, ubx=ubx, lbg=tp.lbg, ubg=tp.ubg, **lam)
        if interrupted():
            raise KeyboardInterrupt
        t_solve += time.perf_counter() - t0
        st = solver.stats()
        if log:
            log({k: round(v, 3) for k, v in st.items() if k.startswith("t_wall")})
        it = int(st.get("iter_count", 0))
        iters += it
        xg = np.array(r["x"]).ravel()
        lam = {"lam_x0": r["lam_x"], "lam_g0": r["lam_g"]}
        U, A, s, v, T = tp.unpack(xg)
        t_nodes, t_knots = T * tp.tn, T * tp.tkn
        ev = tp.evaluate(x=xg, p=p)
        F_qs, F_comp, E, F_tens = (np.array(ev["F_qs"]), np.array(ev["F_comp"]), float(ev["E"]),
                                   np.array(ev["F_tens"]))
        t0 = time.perf_counter()
        pb = playback_route(prob, t_knots, U, tp.G, air=A)
        t_play += time.perf_counter() - t0
        Fmax, Fmin, vmax = _window_extremes(pb, t_nodes, s)
        row = {"round": rnd, "status": str(st.get("return_status")), "iterations": it,
               "plan_tension_N": float(F_tens.max()), "plan_compression_N": float(F_comp.min()),
               "exact_tension_N": float(pb["F"].max()), "exact_compression_N": float(pb["F"].min()),
               "plan_distance_m": float(s[-1] - s[0] + mods["ds"]),
               "exact_distance_m": float(pb["x_lead"][-1] - pb["x_lead"][0]),
               "exact_final_speed": float(pb["v_lead"][-1]), "plan_energy_J": E, "exact_energy_J": pb["energy"],
               "arrival_s": float(T), "max_air_brake": float(A.max()) if A.size else 0.0,
               "exact_speed_excess": speed_excess(prob.train.track, pb["x_lead"], pb["v_lead"], off),
               "exact_window_pass_s": passing_times(pb["t"], pb["x_lead"] - pb["x_lead"][0],
                                                    [w[0] for w in prob.windows]).tolist()}
        hist.append(row)
        if log:
            log(row)
        sol = (U, A, s, v, F_tens, F_comp, E, pb, st, t_nodes, t_knots)
        ok = st.get("success", False)
        agree = (abs(row["exact_tension_N"] - row["plan_tension_N"]) <= prob.tolerance * prob.tension_max
                 and abs(row["exact_compression_N"] - row["plan_compression_N"]) <= prob.tolerance * prob.compression_max
                 and abs(row["exact_distance_m"] - prob.distance) <= prob.tolerance * prob.distance
                 and row["exact_final_speed"] <= ARRIVED_SPEED
                 and row["exact_speed_excess"] <= prob.tolerance
                 and _windows_kept(prob, row["exact_window_pass_s"]))
        done = bool(ok and agree)
        if done and rnd > 0:
            break
        # modifiers: what the exact dynamics add to the quasi-static plan around each node
        # (the speed limit takes the window's largest speed)
        mods = dict(dT=Fmax.T - F_qs, dC=F_qs - Fmin.T, dv=vmax - v,
                    ds=float(pb["x_lead"][-1] - pb["x_lead"][0] - (s[-1] - s[0])))
        # ... and, if the exact run is still moving at the end, from as much earlier as the
        # exact run needs to stop at its deceleration over the last tenth of the run
        v_end = float(pb["v_lead"][-1])
        if v_end > STOP_SPEED:
            k9 = int(0.9 * (len(pb["t"]) - 1))
            dec = max((pb["v_lead"][k9] - v_end) / (pb["t"][-1] - pb["t"][k9]), STOP_DECEL)
            n_stop = min(n_stop + int(np.ceil(v_end / dec / (t_nodes[1] - t_nodes[0]))), max(1, int(STOP_WINDOW * K1)))
    U, A, s, v, F_tens, F_comp, E, pb, st, t_nodes, t_knots = sol
    status = str(st.get("return_status"))
    if st.get("success", False) and not done:
        status += f"; plan and exact playback still differ by more than {100 * prob.tolerance:g} %"
    # success: IPOPT solved the last round *and* the exact playback reproduces it
    return RouteSolution(t_knots, U.T, tp.names, t_nodes, s, v, F_tens.T, F_comp.T, E, pb, hist, done,
                         status, iters, t_solve, t_play, setup,
                         (prob.tension_max, prob.compression_max), A if prob.air_brake else None)


__all__ = ["RouteProblem", "RouteSolution", "quasi_static", "passing_times", "playback_route", "pid_reference", "held_until_rear",
           "quasi_static_forces",
           "route_train"]
