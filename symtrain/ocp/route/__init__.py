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
the radio-remote locomotives: :func:`air_pressures`).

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

**The package**, a file a job: :mod:`.problem` (the problem, and the method's settings: :class:`QuasiStaticCorrection`), :mod:`.track`
(speed limits), :mod:`.air` (the plan's air brake), :mod:`.quasistatic` (the quasi-static
train), :mod:`.nlp` (CasADi rewriting, the compiled NLP functions), :mod:`.transcription`
(the NLP) and :mod:`.modifier` (the modifier-adaptation loop, the exact playback, the PID
reference).
"""
from symtrain.ocp.route.air import air_distributor, air_pressures, air_reduction, air_responses
from symtrain.ocp.route.modifier import (pid_reference, playback_route, problem_record, quasi_static,
                                         route_train)
from symtrain.ocp.route.nlp import folded, nlp_functions
from symtrain.ocp.route.problem import (AIR_STEP_WEIGHT, AIR_WEIGHT, E_REF, KNOT_SPACING, MAX_STOPS, MAX_WINDOWS,
                                        MIN_KNOTS, MIN_NODES, NODES_PER_KNOT, STOP_SPEED, W_DU, W_DU_AIR, Hessian,
                                        QuasiStaticCorrection, RouteProblem)
from symtrain.ocp.route.quasistatic import adhesion_limits, data_layout, quasi_static_forces, route_data
from symtrain.ocp.route.track import held_until_rear, line_speed, passing_times, speed_excess
from symtrain.ocp.route_result import RouteSolution

__all__ = ["RouteProblem", "QuasiStaticCorrection", "RouteSolution", "Hessian", "quasi_static", "passing_times", "playback_route",
           "pid_reference", "held_until_rear", "quasi_static_forces", "route_train", "problem_record",
           "line_speed", "speed_excess", "air_responses", "air_pressures", "air_reduction", "air_distributor",
           "adhesion_limits", "data_layout", "route_data", "folded", "nlp_functions",
           "E_REF", "STOP_SPEED", "AIR_WEIGHT", "AIR_STEP_WEIGHT", "KNOT_SPACING", "W_DU", "W_DU_AIR",
           "MAX_WINDOWS", "MAX_STOPS", "MIN_KNOTS", "NODES_PER_KNOT", "MIN_NODES"]
