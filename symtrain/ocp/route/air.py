"""The plan's air brake: the brake-cylinder pressure every vehicle has under the driver's
brake-valve levels (signal delay, pipe and cylinder lags, the distributor), as CasADi
expressions and as the Functions the transcription maps over the nodes."""
from __future__ import annotations

import casadi as ca

from symtrain.components._law import Law
from symtrain.components.brake import two_lag_step
from symtrain.components.vehicle import Vehicle
from symtrain.core.layout import Layout
from symtrain.core.options import Smoothing

AIR_SETTLED = 7.0   # the plan's air brake: a step has settled after this many of the largest time constants
AIR_ROUND = 5e3     # [Pa] the plan's rounding of the distributor cap and the return-spring threshold
AIR_SPLIT = 1e-3    # [x full service] smoothing of the split of a level change into application and release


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


def _air_response_function(lay: Layout, air: int) -> ca.Function:
    """``air_response(age[air], data) -> (phi_fill, phi_release)`` (:func:`air_responses`)
    with the vehicles' rows from the route data, laid out by ``lay``
    (:func:`~symtrain.ocp.route.quasistatic.data_layout`)."""
    data, age = ca.SX.sym("data", lay.size), ca.SX.sym("age", air)
    q = dict(zip(Vehicle.RUNTIME, ca.vertsplit(lay.sym(data, "veh"))))
    return ca.Function("air_response", [age, data], list(air_responses(age, q)), ["age", "data"],
                       ["phi_fill", "phi_release"])
