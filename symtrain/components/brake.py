"""Empirical UIC brake: signal propagation, brake-pipe drop, distributor target.

This is the fast model of the core engine (physics.md section 6.2).  The full pneumatic
brake (1D pipe flow, distributors) is a separate piece of work.

* Signal arrival at vehicle k: :math:`t_k = t_{radio}(source) + d_k / c_p`, with
  :math:`d_k` the pipe distance to the nearest active source (lead locomotive, or a
  radio-remote locomotive that vents locally after its delay).  Computed per vehicle as
  runtime data by :func:`signal_delays`.
* Brake-pipe reduction seen at k follows the commanded steps ``(t_j, dp_j)`` with a
  first-order lag (a state per vehicle):

  .. math:: \\tau_{bp,k}\\, \\dot{\\Delta p}_{bp,k} = \\sum_j dp_j H(t - t_j - t_k) - \\Delta p_{bp,k}

  i.e. :math:`\\Delta p = dp (1 - e^{-(t - t_j - t_k)/\\tau})` after each step
  (``dp_j`` is the change of the reduction, negative for a release step).
* Distributor target (linear law, capped by the load device):
  :math:`p^*_{bc} = \\min(p_{max}, K_d \\Delta p_{bp})^+`, K_d = 3.8 / 1.5.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from symtrain.components._law import Law
from symtrain.components.base import Param, clip, if_ge, positive
from symtrain.core.layout import Column, Table

LOAD_DEVICES = ("changeover", "proportional", "none")

# the empirical brake's catalogue data (data/catalogue/brake.yaml)
PARAMS = (
    positive("signal_speed_emergency", "speed", "propagation speed of an emergency application"),
    positive("signal_speed_service", "speed", "propagation speed of a service application"),
    Param("bp_tau0_emergency", "time", "local brake-pipe time constant at the source, emergency"),
    Param("bp_tau0_service", "time", "local brake-pipe time constant at the source, service"),
    Param("bp_tau_per_m_emergency", "slowness", "growth of that time constant per metre from the source"),
    Param("bp_tau_per_m_service", "slowness", "the same, service"),
    Param("distributor_gain", "ratio", "K_d: cylinder pressure per pipe reduction"),
    positive("fill_time_G", "time", "cylinder filling time to 95 %, G"),
    positive("fill_time_P", "time", "cylinder filling time to 95 %, P"),
    positive("release_time_G", "time", "cylinder release time to 0.4 bar, G"),
    positive("release_time_P", "time", "cylinder release time to 0.4 bar, P"),
    Param("emergency_reduction", "pressure", "pipe reduction of an emergency application"),
    Param("full_service_reduction", "pressure", "pipe reduction of a full-service application"),
)


def load_device_pressure(params, payload: float, mass: float) -> float:
    """Maximum brake-cylinder pressure [Pa gauge] set by the load device.

    ``changeover``: empty setting below the threshold gross mass, loaded above;
    ``proportional``: linear in the payload between the empty and loaded settings
    (automatic load-proportional braking); ``none``: always the loaded setting.
    Numbers or CasADi expressions (see :func:`~symtrain.components.base.vector`).
    """
    p = params
    dev = p["load_device"]
    if dev == "none":
        return p["bc_max_loaded"]
    if dev == "proportional" and p["capacity"] > 0:
        f = clip(payload / p["capacity"], 0.0, 1.0)
        return p["bc_max_empty"] + f * (p["bc_max_loaded"] - p["bc_max_empty"])
    return if_ge(mass, p["empty_loaded_threshold"], p["bc_max_loaded"], p["bc_max_empty"])


# the empirical brake's command table, read by commanded_drop: each event's time at the
# source and the jump of the commanded reduction there (unused entries: no jump)
BRAKE_EVENTS = Table("brake", (
    Column("t", "s", "time of the event at the brake source"),
    Column("d_reduction", "Pa", "change of the commanded brake-pipe reduction")),
    overflow="{n} brake events, capacity {cap}")


def commanded_drop(law: Law, t, t_signal, brake, cap):
    """Brake-pipe reduction commanded at the source, as seen at the vehicle [Pa]:
    :math:`\\sum_j dp_j H(t - t_j - t_k)` (a step at each event, delayed by the arrival time);
    ``brake``: :data:`BRAKE_EVENTS` of capacity ``cap``."""
    c = BRAKE_EVENTS.split(brake, cap)
    t_ev, dp_ev = c["t"], c["d_reduction"]
    return ca.dot(dp_ev, law.step(t - t_ev - t_signal, 1e-3))


def distributor_target(law: Law, drop, q):
    """Target brake-cylinder pressure [Pa]: :math:`\\min(p_{max}, K_d \\Delta p_{bp})^+`."""
    return q["has_brake"] * law.ramp(law.fmin(q["K_d"] * drop, q["p_max"], 1e2), 1e2)


def two_lag_step(x, tau1, tau2, e2=None):
    """Response at ``x`` [s] after a unit step through two first-order lags in series
    (time constants ``tau1``, ``tau2`` [s]), zero before the step:

    .. math:: \\phi(x) = 1 - \\frac{\\tau_1 e^{-x/\\tau_1} - \\tau_2 e^{-x/\\tau_2}}{\\tau_1 - \\tau_2},
              \\quad x \\ge 0

    (starting with zero value and slope, so :math:`\\phi(\\max(x, 0))` is continuously
    differentiable).  The brake-pipe lag followed by the cylinder's filling, in the linear
    range of the distributor: the route plan's air brake (:mod:`symtrain.ocp.route`).  Equal
    time constants are separated by 0.2 % (the limit is :math:`1 - (1 + x/\\tau) e^{-x/\\tau}`).
    Elementwise on CasADi matrices or numbers; ``e2``: :math:`e^{-\\max(x, 0)/\\tau_2}` if the
    caller has it."""
    xp = ca.fmax(x, 0.0)
    sep = ca.fabs(tau1 - tau2) < 1e-3 * tau1
    if e2 is None:
        e2 = ca.exp(-xp / tau2)
    tau2 = ca.if_else(sep, 1.002 * tau2, tau2)
    e2 = ca.if_else(sep, ca.exp(-xp / tau2), e2)
    return 1.0 - (tau1 * ca.exp(-xp / tau1) - tau2 * e2) / (tau1 - tau2)


def signal_delays(positions: np.ndarray, sources: list[tuple[float, float]], c_p: float) -> np.ndarray:
    """Arrival delay of the brake command at each vehicle [s].

    Parameters
    ----------
    positions : (N,) array
        Pipe position of each vehicle's distributor [m] (distance from the train head).
    sources : list of (position [m], delay [s])
        Where the brake pipe is vented, and after which delay (radio for remotes).
    c_p : float
        Propagation speed [m/s].
    """
    d = np.full(len(positions), np.inf)
    for pos, delay in sources:
        d = np.minimum(d, delay + np.abs(positions - pos) / c_p)
    return d
