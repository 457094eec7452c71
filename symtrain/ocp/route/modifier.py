"""Modifier adaptation: the plan solved on the quasi-static train, played back through the
exact model and corrected by what the exact run adds to it, until they agree
(:func:`quasi_static`; leg by leg between stops, :func:`_timetable`); the train as the route
runs it, its exact playback, and the PID driver's reference run (the first guess)."""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from symtrain.input.config import table_capacity
from symtrain.model import model_for, pack
from symtrain.ocp.driving import play_commands
from symtrain.ocp.route.problem import STOP_SPEED, QuasiStaticCorrection, RouteProblem
from symtrain.ocp.route.quasistatic import route_data
from symtrain.ocp.route.track import held_until_rear, passing_times, speed_excess
from symtrain.ocp.route.transcription import _Transcription
from symtrain.ocp.route_result import RouteSolution
from symtrain.ocp.sensitivity import smooth_train

ARRIVED_SPEED = 0.2  # [m/s] the exact playback has arrived if its final speed is below this
STOP_DECEL = 0.05    # [m/s^2] least deceleration assumed when the exact run is still moving at the end
STOP_WINDOW = 0.25   # the plan's stop may move forward by at most this fraction of the run
W_PROX = 0.01        # weight of a correction round's distance from the previous round's commands


def route_train(prob: RouteProblem, t_events=(), levels=()):
    """The train as the route runs it: from rest with the brakes released, whatever the
    file's manoeuvre, and the plan's air-brake steps — service applications, brake-pipe
    reductions ``levels`` [Pa] from the times ``t_events`` [s] on — its only brake events."""
    tr = prob.train
    man = dataclasses.replace(tr.manoeuvre, name="route", initial_speed=0.0, settle=0.0, emergency=False,
                              brake_events=tuple((float(t), float(r)) for t, r in zip(t_events, levels)))
    return dataclasses.replace(tr, manoeuvre=man, tables=table_capacity(tr.track, man))


def playback_route(prob: RouteProblem, t_knots, U, G, air=None, S0=None, step: float | None = None) -> dict:
    """Commands linear between the knots (groups x knots) and, with ``air`` (one level per
    knot interval [x full service]), the air-brake steps at the knots, through the compiled
    stepping library with the exact laws (:func:`symtrain.ocp.driving.play_commands`) until
    the last knot, plus the times [s] and the group commands per step; ``energy`` counts
    ``prob.recovery`` of the ED brake's energy as returned; ``step`` [s]: the exact model's
    (default: :class:`QuasiStaticCorrection`'s)."""
    step = QuasiStaticCorrection.step if step is None else step
    n = int(round(t_knots[-1] / step))
    t = np.arange(n + 1) * step
    Ut = np.array([np.interp(t, t_knots, U[g]) for g in range(U.shape[0])])   # (groups, steps)
    if air is not None and len(air):
        train = route_train(prob, t_knots[:-1], np.asarray(air) * prob.catalogue.brake["full_service_reduction"])
    else:
        train = route_train(prob)
    out = play_commands(train, prob.catalogue, step, G @ Ut, prob.recovery,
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


def pid_reference(prob: RouteProblem, accel: float = 0.1, decel: float = 0.1, extra: float = 60.0,
                  rear_clears: bool = False, step: float | None = None):
    """The PID driver of the train file on the same route, following a timetable speed
    profile: accelerate at ``accel``, cruise, brake at ``decel`` to stand at the target at
    the arrival time (the cruising speed solves distance = area); the driver also holds the
    line speed limit at the head — with ``rear_clears`` each limit until the rear has passed
    it, as the route plan must (:func:`held_until_rear`).  Runs ``extra`` seconds past the
    arrival so the train can come to rest, at ``step`` [s] (default: :class:`QuasiStaticCorrection`'s).
    Returns the Result."""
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
    step = QuasiStaticCorrection.step if step is None else step
    sim = dataclasses.replace(tr.simulation, duration=T + extra, step=step, output_step=max(step, 0.05),
                              outputs=("x", "v", "u"))   # what the plan reads, whatever the file records
    return Simulator(dataclasses.replace(tr, manoeuvre=man, simulation=sim, tables=table_capacity(tr.track, man)),
                     prob.catalogue).run()


def _windows_kept(prob: RouteProblem, m: QuasiStaticCorrection, passed) -> bool:
    """Whether the exact run passed every window's position within its times, give or take
    ``tolerance`` x the arrival time."""
    slack = m.tolerance * prob.arrival
    return all(np.isfinite(t) and lo - slack <= t <= hi + slack for t, (_, lo, hi) in zip(passed, prob.windows))


def _stops_kept(prob: RouteProblem, m: QuasiStaticCorrection, legs, x_stop, v_stop) -> bool:
    """Each stop reached within ``tolerance`` x its leg's distance and at rest at its departure."""
    return all(abs(x - st[0]) <= m.tolerance * leg.distance and v <= ARRIVED_SPEED
               for st, (leg, _, _), x, v in zip(prob.stops, legs, x_stop, v_stop))


def _stop_ramp(prob: RouteProblem, u_end, dwell: float) -> float:
    """[s] the command's way to zero at a stop: at the rate limit, within half the dwell."""
    return min(float(np.max(np.abs(u_end))) / prob.rate_max, 0.5 * dwell)


def _timetable(prob: RouteProblem, m: QuasiStaticCorrection, log=None, interrupted=lambda: False) -> RouteSolution:
    """The route with intermediate stops: each leg planned by :func:`quasi_static`, then the
    whole timetable as one exact run (at each stop the command ramped to zero at
    ``rate_max`` and held), checked like one leg plus each stop's position and rest."""
    t_setup = time.perf_counter()
    legs = list(prob.legs())
    # each leg's knots and nodes by the defaults of its own arrival
    methods = [dataclasses.replace(m, knots=None, nodes=None).for_problem(leg) for leg, _, _ in legs]
    sols, G = [], prob.group_matrix()[0]
    for i, (leg, t0, x0) in enumerate(legs):
        if i:   # the leg starts as the exact run left the train: its last leg, then standing at the stop
            prev, dwell = sols[-1], t0 - (legs[i - 1][1] + sols[-1].t_knots[-1])
            ramp = _stop_ramp(prob, prev.u[-1], dwell)
            tk = np.array([0.0, ramp, dwell]) if ramp > 0 else np.array([0.0, dwell])
            Us = np.column_stack([prev.u[-1]] + [np.zeros(len(prev.u[-1]))] * (len(tk) - 1))
            stand = playback_route(leg, tk, Us, G, S0=prev.playback["S_end"], step=m.step)
            leg = dataclasses.replace(leg, start_state=stand["S_end"])
            legs[i] = (leg, t0, x0)
        try:
            sols.append(_plan(leg, methods[i], None if log is None else (lambda row, i=i: log(dict(row, leg=i + 1))),
                              interrupted))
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
    pb = playback_route(prob, t_knots, Uall, G, step=m.step)
    t_play = time.perf_counter() - t0
    trs = smooth_train(route_train(prob))
    model = model_for(trs.structure())
    S0, _ = pack(model, trs, prob.catalogue)
    x0 = np.asarray(S0[model.states.blocks["x"].slice()]).ravel()
    off = x0[int(trs.lead)] - x0
    x = pb["x_lead"] - pb["x_lead"][0]
    dep = [int(round(t / m.step)) for t in (legs[i + 1][1] for i in range(len(prob.stops)))]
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
    agree = (abs(row["exact_tension_N"] - row["plan_tension_N"]) <= m.tolerance * prob.tension_max
             and abs(row["exact_compression_N"] - row["plan_compression_N"]) <= m.tolerance * prob.compression_max
             and abs(row["exact_distance_m"] - prob.distance) <= m.tolerance * prob.distance
             and row["exact_final_speed"] <= ARRIVED_SPEED and row["exact_speed_excess"] <= m.tolerance
             and _windows_kept(prob, m, row["exact_window_pass_s"]) and _stops_kept(prob, m, legs, x_stop, v_stop))
    done = all(sol.success for sol in sols) and agree
    status = row["status"] if done else (
        "; ".join(f"leg {i + 1}: {sol.status}" for i, sol in enumerate(sols) if not sol.success)
        or f"the whole timetable's exact run differs from the legs' plans by more than {100 * m.tolerance:g} %")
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


def quasi_static(prob: RouteProblem, log=None, method: QuasiStaticCorrection | None = None) -> RouteSolution:
    """The plan of ``prob`` by ``method`` (:mod:`symtrain.ocp.route`; with stops leg by leg,
    :func:`_timetable`).  Ctrl-C ends it in KeyboardInterrupt, also when it comes during an
    IPOPT solve (which CasADi would turn into a failed round and go on)."""
    from symtrain.codegen.entry import remembered_interrupt, without_interrupt_report
    m = (method or QuasiStaticCorrection()).for_problem(prob)
    with without_interrupt_report(), remembered_interrupt() as interrupted:
        sol = _timetable(prob, m, log, interrupted) if prob.stops else _plan(prob, m, log, interrupted)
    # a timetable's legs take their knots and nodes by their own arrivals (_timetable)
    used = dataclasses.replace(m, knots=None, nodes=None) if prob.stops else m
    return dataclasses.replace(sol, problem=problem_record(prob, used))


def problem_record(prob: RouteProblem, method: QuasiStaticCorrection) -> dict:
    """The problem's figures a result keeps (plain data, SI), and the settings of the
    ``method`` that solved it: what its report, plot and saved folder say about the route
    without the train or catalogue objects."""
    return {"method": method.record(), "train": prob.train.name, "distance_m": float(prob.distance), "arrival_s": float(prob.arrival),
            "tension_max_N": float(prob.tension_max), "compression_max_N": float(prob.compression_max),
            "recovery": float(prob.recovery), "time_weight": float(prob.time_weight),
            "groups": prob.groups.value, "air_brake": bool(prob.air_brake),
            "windows": [list(w) for w in prob.windows], "stops": [list(w) for w in prob.stops],
            "full_service_reduction_Pa": float(prob.catalogue.brake["full_service_reduction"]),
            "speed_limits": [[float(a), float(v)] for a, v in sorted(prob.train.track.speed_limits)]}


def _plan(prob: RouteProblem, m: QuasiStaticCorrection, log=None, interrupted=lambda: False) -> RouteSolution:
    t_setup = time.perf_counter()
    # the plan's data from the train as the route runs it (its brake signal delays and time
    # constants those of a service application; the event levels do not enter the plan)
    M = m.knots
    trs = smooth_train(route_train(prob, *((prob.arrival * np.linspace(0, 1, M)[:-1], np.zeros(M - 1))
                                           if prob.air_brake else ())))
    model = model_for(trs.structure())
    S0, P0 = pack(model, trs, prob.catalogue)
    xb = model.states.blocks["x"]
    x0 = np.asarray(S0[xb.slice()]).ravel()
    lead = int(trs.lead)
    off = x0[lead] - x0
    v0 = 0.0
    tp = _Transcription(prob, m, model, trs, route_data(model, trs, P0, off))
    sh = tp.shapes
    K1, nC = sh["K"] + 1, sh["nC"]
    # the guess: the PID driver on a timetable profile of the same route
    res = pid_reference(prob, step=m.step)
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
    for rnd in range(m.corrections + 1):
        stop = np.zeros(K1)
        stop[K1 - n_stop:] = 1.0
        pd = dict(mods, s0=x0[lead], lim=[prob.tension_max, prob.compression_max, m.rho],
                  stop=stop, **tp.phi, **tp.window_data())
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
        pb = playback_route(prob, t_knots, U, tp.G, air=A, step=m.step)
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
        agree = (abs(row["exact_tension_N"] - row["plan_tension_N"]) <= m.tolerance * prob.tension_max
                 and abs(row["exact_compression_N"] - row["plan_compression_N"]) <= m.tolerance * prob.compression_max
                 and abs(row["exact_distance_m"] - prob.distance) <= m.tolerance * prob.distance
                 and row["exact_final_speed"] <= ARRIVED_SPEED
                 and row["exact_speed_excess"] <= m.tolerance
                 and _windows_kept(prob, m, row["exact_window_pass_s"]))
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
        status += f"; plan and exact playback still differ by more than {100 * m.tolerance:g} %"
    # success: IPOPT solved the last round *and* the exact playback reproduces it
    return RouteSolution(t_knots, U.T, tp.names, t_nodes, s, v, F_tens.T, F_comp.T, E, pb, hist, done,
                         status, iters, t_solve, t_play, setup,
                         (prob.tension_max, prob.compression_max), A if prob.air_brake else None)
