"""Runtime data of one train: the parameter vector P and the initial state S0.

This is the only place where catalogue parameters become the runtime vectors that the
kernel receives.  Nothing here changes the generated C.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from symtrain.components import COUPLERS
from symtrain.components.brake import BRAKE_EVENTS, load_device_pressure, signal_delays
from symtrain.components.locomotive import Driver, Locomotive
from symtrain.components.pneumatic import Distributor
from symtrain.components.vehicle import Vehicle
from symtrain.input.catalogue import Catalogue
from symtrain.model.assembly import Model
from symtrain.model.pneumatic import pack_pneumatics, pneumatic_data
from symtrain.model.tables import air_brake, loco_selection, step_table
from symtrain.core.memo import memo, value_key
from symtrain.core.options import BrakeModel
from symtrain.input.train import Train


def curve_resistance(radius: float, law: str) -> float:
    """Specific curve resistance [-] (N/kN / 1000): Röckl (default) or Italian 800/R."""
    if law == "fs800":
        return 0.8 / radius
    if radius >= 300.0:
        return 0.650 / (radius - 55.0)
    return 0.500 / (radius - 30.0)


# The columns of the runtime vector that belong to one vehicle, locomotive or coupling,
# kept per argument values: an optimiser's candidates rearrange the same vehicles, so most
# are packed before (the entries that depend on a vehicle's place are set per train).

@memo
def _vehicle_column(entry, payload, is_loco, brake, brake_mode, emergency, external, has_brake):
    # (the place's entries, Vehicle.SIGNAL, are those of the lead vehicle here: set per train)
    return Vehicle.pack(entry.params, payload, is_loco, dict(brake), brake_mode, emergency, 0.0, 0.0, external,
                        has_brake)


@memo
def _loco_column(entry, adhesion, contact, remote):
    return Locomotive.pack(entry.params, dict(adhesion), dict(contact), remote)


# (the coupler class is part of the key: the class registered for a kind may be replaced)
@memo
def _coupler_column(cls, entry):
    return cls.pack(dict(entry.params))


@memo
def _rest_deflection(cls, entry):
    return cls.rest_deflection(dict(entry.params))


@memo
def _coupler_states(cls, entry, delta0):
    return cls.initial_states(dict(entry.params), delta0)


_SIGNAL_ROWS = [Vehicle.RUNTIME.index(n) for n in Vehicle.SIGNAL]


def vehicle_vector(train: Train, cat: Catalogue, delays: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """:attr:`Vehicle.RUNTIME` x vehicles: :meth:`Vehicle.pack` of every vehicle."""
    external = train.brake.model is not BrakeModel.EMPIRICAL
    brake, emergency = value_key(cat.brake), train.manoeuvre.emergency
    veh = np.array([_vehicle_column(v.type, v.payload, v.is_loco, brake, v.brake_mode, emergency, external,
                                    air_brake(train, v))
                    for v in train.vehicles]).T
    signal = Vehicle.signal(cat.brake, emergency, np.asarray(delays, dtype=float),
                            np.asarray(dist, dtype=float))
    veh[_SIGNAL_ROWS] = [signal[n] for n in Vehicle.SIGNAL]
    return veh


def delay_steps(train: Train, step: float) -> int:
    """The remote locomotives' radio delay in whole steps of ``step`` (0 without remotes).
    The loop has one delay line, so all remotes must share one delay."""
    delays = {v.radio_delay for v in train.vehicles if v.role == "remote"}
    if len(delays) > 1:
        raise ValueError("all remote locomotives must share one radio delay (one delay line)")
    return int(round(delays.pop() / step)) if delays else 0


def delayed(veh, step: float) -> bool:
    """Does this locomotive take the radio-delayed command?  A remote whose delay rounds to
    zero steps takes the current one (the loop's delay line has no zero-length form)."""
    return veh.role == "remote" and round(veh.radio_delay / step) > 0


def loco_vector(train: Train, cat: Catalogue) -> np.ndarray:
    adhesion, contact = value_key(cat.adhesion[train.adhesion]), value_key(cat.contact)
    cols = [_loco_column(train.vehicles[i].type, adhesion, contact, delayed(train.vehicles[i], train.simulation.step))
            for i in train.locos]
    return np.array(cols).T.reshape(len(Locomotive.RUNTIME), len(train.locos))


def track_table(train: Train, cap: int) -> np.ndarray:
    """:attr:`Vehicle.TRACK`: gradient changes (the first from -1e9 m) and curve
    resistance steps (up at a curve's start, down at its end)."""
    tr = train.track
    sec = sorted(tr.gradient)
    s_i, d_i = [-1e9], [sec[0][1]]
    for (s0, g0), (s1, g1) in zip(sec, sec[1:]):
        s_i.append(s1)
        d_i.append(g1 - g0)
    s_c, d_c = [], []
    for a, b, R in tr.curves:
        w = curve_resistance(R, tr.curve_law)
        s_c += [a, b]
        d_c += [w, -w]
    return Vehicle.TRACK.pack(cap, s_grade=s_i, d_grade=d_i, s_curve=s_c, d_curve=d_c)


NO_LIMIT = 1e3  # [m/s]: no speed limit


def limit_table(train: Train, cap: int) -> np.ndarray:
    """:attr:`Driver.LIMITS`: section starts and changes of the line speed limit (first
    entry from -inf)."""
    sec = sorted(train.track.speed_limits) or [(0.0, NO_LIMIT)]
    s, d = [-1e9], [sec[0][1]]
    for (s0, v0), (s1, v1) in zip(sec, sec[1:]):
        s.append(s1)
        d.append(v1 - v0)
    return Driver.LIMITS.pack(cap, s_limit=s, dv_limit=d)


def brake_table(train: Train, cap: int) -> np.ndarray:
    ev = sorted(train.manoeuvre.brake_events)
    return step_table(BRAKE_EVENTS, cap, [t for t, _ in ev], d_reduction=[r for _, r in ev])


def profile_table(train: Train, cap: int, scale: float) -> np.ndarray:
    """:attr:`Driver.PROFILE` (t, v_ref, u_ff).  In speed-tracking mode each segment of
    v_ref gets the feed-forward ``scale * dv_ref/dt``, held constant over the segment
    (points doubled at the joints 1 ms apart so the interpolation does not blend slopes)."""
    pr = sorted(train.manoeuvre.profile)
    if train.manoeuvre.pid:
        out = []
        for (t0, v0, _), (t1, v1, _) in zip(pr, pr[1:]):
            ff = scale * (v1 - v0) / (t1 - t0) if t1 > t0 else 0.0
            out += [(t0, v0, ff), (max(t0, t1 - 1e-3), v0 + (v1 - v0) * max(0.0, 1 - 1e-3 / max(t1 - t0, 1e-3)), ff)]
        out.append((pr[-1][0], pr[-1][1], 0.0))
        pr = out
    t, v_ref, u_ff = zip(*pr)
    return Driver.PROFILE.pack(cap, t=t, v_ref=v_ref, u_ff=u_ff)


def initial_positions(train: Train) -> np.ndarray:
    """Vehicle centre positions at t = 0 [m]: couplings at rest deflection plus their
    ``initial_gaps``."""
    x = np.zeros(len(train.vehicles))
    x[0] = train.track.head_position - train.vehicles[0].length / 2
    gaps = train.initial_gaps or (0.0,) * len(train.couplers)
    for i, c in enumerate(train.couplers):
        d0 = _rest_deflection(COUPLERS[c.kind], c) + gaps[i]
        x[i + 1] = x[i] - 0.5 * (train.vehicles[i].length + train.vehicles[i + 1].length) - d0
    return x


def brake_signals(train: Train, cat: Catalogue) -> tuple[np.ndarray, np.ndarray]:
    """Per vehicle: the arrival delay of the brake command [s] and the pipe distance to the
    nearest brake source [m] (lead locomotive; radio-remote ones after their delay)."""
    off = train.centre_offsets()
    speed = "emergency" if train.manoeuvre.emergency else "service"
    sources = [(off[train.lead], 0.0)] + [(off[i], train.vehicles[i].radio_delay)
                                          for i in train.locos if train.vehicles[i].role == "remote"]
    delays = signal_delays(off, sources, cat.brake[f"signal_speed_{speed}"])
    dist = signal_delays(off, [(s, 0.0) for s, _ in sources], 1.0)
    return delays, dist


def pack(model: Model, train: Train, cat: Catalogue) -> tuple[np.ndarray, np.ndarray]:
    """(S0, P) for ``train`` on ``model`` (whose structure must match)."""
    if train.structure() != model.structure:
        raise ValueError("train structure does not match the model")
    N, nL = len(train.vehicles), len(train.locos)
    m = train.manoeuvre
    delays, dist = brake_signals(train, cat)
    sel = loco_selection(train)
    lead = np.zeros(N)
    lead[train.lead] = 1.0
    tc = train.tables
    veh = vehicle_vector(train, cat, delays, dist)
    locos = loco_vector(train, cat)
    F_tot = float(np.sum(locos[Locomotive.RUNTIME.index("F_max"), :])) if nL else 1.0
    scale = float(np.sum(1.0 / veh[Vehicle.RUNTIME.index("inv_m_eq"), :])) / F_tot
    L = np.array([v.length for v in train.vehicles])
    values = {"veh": veh, "loco": locos,
              "sel": sel, "selT": sel.T, "lead": lead, "gap0": 0.5 * (L[:-1] + L[1:]), "track": track_table(train, tc.track),
              "brake": brake_table(train, tc.brake_events),
              "driver": Driver.pack(m.pid, m.kp, m.ki, m.kd, m.tf, scale),
              "profile": profile_table(train, tc.profile, scale),
              "limits": limit_table(train, tc.limits),
              "series": np.zeros((N, 2))}
    S_pneu = None
    if model.pneu is not None:
        S_pneu, values["pneu"] = pack_pneumatics(model.pneu, train, cat)
    for k in model.kinds:
        idx = model.groups[k]
        values[f"cp_{k}"] = np.array([_coupler_column(COUPLERS[k], train.couplers[i]) for i in idx]).T
    P = model.params.pack(values)
    v0 = [m.initial_speed if v.initial_speed is None else v.initial_speed for v in train.vehicles]
    # every state starts at zero (brakes released, no slip, relaxed Maxwell elements, empty
    # PID integral) except positions, speeds, the driver's speed measurement, the pneumatics
    # and the couplers' friction anchors (unloaded at the initial deflection)
    S = {n: np.zeros((b.rows, b.cols)) for n, b in model.states.blocks.items()}
    x0 = initial_positions(train)
    S.update(x=x0, v=np.array(v0, dtype=float), v_m=v0[train.lead])
    delta0 = x0[:-1] - x0[1:] - values["gap0"]
    for k in model.kinds:
        if COUPLERS[k].STATES:
            S[f"cs_{k}"] = np.array([_coupler_states(COUPLERS[k], train.couplers[i], float(delta0[i]))
                                     for i in model.groups[k]]).T
    if S_pneu is not None:
        S["pneu"] = S_pneu
    return model.states.pack(S), P


def payload_map(train: Train, cat: Catalogue, model: Model):
    """``params(payload[N], P_base) -> P``: the runtime vector as a function of every
    vehicle's payload [kg], all else as in ``P_base``.

    The payload-dependent entries are recomputed by the same packing code as :func:`pack`
    (:meth:`Vehicle.pack` and, with the coupled brake, :meth:`Distributor.pack`, traced
    with a symbolic payload), plus the driver's mass scaling (its gain ``scale`` and, in
    speed-tracking mode, the feed-forward column of the profile, both proportional to the
    train's equivalent mass; with a command profile that column is the command, unscaled).
    Used for FMU parameters and for gradients with respect to the payloads.  Locomotive
    entries do not depend on the payload.
    """
    N, nR = model.N, len(Vehicle.RUNTIME)
    pay, Pb = ca.SX.sym("payload", N), ca.SX.sym("P_base", model.params.size)
    entries = [Pb[i] for i in range(model.params.size)]
    delays, dist = brake_signals(train, cat)
    blk = model.params.blocks
    external = train.brake.model is not BrakeModel.EMPIRICAL
    d = pneumatic_data() if model.pneu is not None else None
    i_inv = Vehicle.RUNTIME.index("inv_m_eq")
    m_eq = []
    for k, v in enumerate(train.vehicles):
        if v.is_loco:
            m_eq.append(1.0 / Pb[blk["veh"].offset + k * nR + i_inv])
            continue
        col = Vehicle.pack(v.type.params, pay[k], False, cat.brake, v.brake_mode, train.manoeuvre.emergency,
                           delays[k], dist[k], external)
        for j in range(nR):
            entries[blk["veh"].offset + k * nR + j] = col[j]
        m_eq.append(1.0 / col[i_inv])
        if model.pneu is not None:
            b = model.pneu.params.blocks["dist"]
            o = blk["pneu"].offset + b.offset
            t_ep = train.brake.ep_delay if train.brake.ep_delay is not None else d["ep_delay"]
            p_max = load_device_pressure(v.type.params, pay[k], v.type.params["tare"] + pay[k])
            dcol = Distributor.pack(d, v.brake_mode, p_max, train.manoeuvre.electro_pneumatic, t_ep)
            for j in range(b.rows):
                entries[o + k * b.rows + j] = dcol[j]
    # the driver's mass scaling: scale = sum(m_eq) / sum(F_max), and u_ff = scale * dv_ref/dt
    i_sc = blk["driver"].offset + Driver.RUNTIME.index("scale")
    scale_base = Pb[i_sc]
    F_max = sum(train.vehicles[i].type.params["max_tractive_effort"] for i in train.locos) if train.locos else 1.0
    scale = ca.sum1(ca.vertcat(*m_eq)) / F_max
    entries[i_sc] = scale
    cap = model.structure.tables.profile
    for j in range(cap if train.manoeuvre.pid else 0):   # else the column is the command itself (profile_table)
        i = blk["profile"].offset + Driver.PROFILE.index("u_ff", cap, j)
        entries[i] = ca.if_else(scale_base != 0, Pb[i] * scale / scale_base, Pb[i])
    return ca.Function("params", [pay, Pb], [ca.vertcat(*entries)], ["payload", "P_base"], ["P"])


__all__ = ["pack", "payload_map", "delay_steps", "brake_signals", "curve_resistance", "initial_positions", "loco_selection", "step_table"]
