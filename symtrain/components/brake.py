"""Empirical UIC brake: signal propagation, brake-pipe drop, distributor target.

This is the fast model of the core engine (physics.md section 6.2).  The full pneumatic
brake (1D pipe flow, distributors) is a separate piece of work.

* Signal arrival at vehicle k: :math:`t_k = t_{radio}(source) + d_k / c_p`, with
  :math:`d_k` the pipe distance to the nearest active source (lead locomotive, or a
  radio-remote locomotive that vents locally after its delay).  Computed per vehicle as
  runtime data by :func:`signal_delays`.
* Brake-pipe reduction seen at k, for command events ``(t_j, dp_j)`` at the source:

  .. math:: \\Delta p_{bp,k}(t) = \\sum_j dp_j \\big(1 - e^{-(t - t_j - t_k)/\\tau_{bp,k}}\\big) H(t - t_j - t_k)

  (``dp_j`` is the change of the reduction, negative for a release step).
* Distributor target (linear law, capped by the load device):
  :math:`p^*_{bc} = \\min(p_{max}, K_d \\Delta p_{bp})^+`, K_d = 3.8 / 1.5.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ._law import Law


def brake_target(law: Law, t, q, brake, cap):
    """Target brake-cylinder pressure [Pa] at time ``t`` for one vehicle (symbolic)."""
    t_ev, dp_ev = brake[0:cap], brake[cap:2 * cap]
    tau = q["tau_bp"]
    dt = t - t_ev - q["t_signal"]
    arrived = law.step(dt, 1e-3)
    # the exponent is clipped so that events far in the future cannot overflow
    drop = ca.dot(dp_ev, arrived * (1 - ca.exp(-ca.fmax(dt, 0) / tau)))
    return law.ramp(law.fmin(q["K_d"] * drop, q["p_max"], 1e2), 1e2)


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
