"""Sensitivities of a run's outputs (coupler-force peaks, final speed, distance) to its
parameters: of **the simulator the user runs**, at a stated scale.

Three methods (:class:`Method`), each answering a stated question:

* ``scale`` (the default) - the derivative of the simulator's response averaged over the
  parameter interval :math:`[p - h_-, p + h_+]` (``scale``: 100 kg for payloads):

  .. math:: D = \\frac{d}{dp} \\frac{1}{h_- + h_+} \\int_{p-h_-}^{p+h_+} f = \\frac{f(p + h_+) - f(p - h_-)}{h_- + h_+}

  exactly, whatever ``f`` does inside (jumps included), computed from runs of the same
  compiled simulator with the exact laws (:class:`~symtrain.simulation.simulator.Simulator`,
  what ``symtrain run`` runs): two runs per parameter.  The one-sided differences
  :math:`D_- = (f(p) - f(p-h_-))/h_-` and :math:`D_+ = (f(p+h_+) - f(p))/h_+` come with it,
  and runs at :math:`p \\pm h/2` too: where a half-interval slope departs from D by more
  than ``2 RUGGED |D|`` the response is *rugged at that scale* (:class:`Response`) and the
  report says so instead of printing a confident number (4 runs per parameter).
* ``local`` - the derivative of the exact discrete map at the point (the compiled adjoint or
  tangent sweep over the exact laws; CasADi differentiates the non-smooth laws almost
  everywhere), the peak seeded at its argmax.  Cheap (the adjoint: every runtime parameter
  in about 4 simulations) but it misses the response's jumps: the exact laws' Heaviside
  switches (draw-gear friction, contact) make the peak a piecewise-smooth function of the
  parameters with small jumps where an event moves by a time step (on the reference train
  about 1 N every few kg of payload), so it is rugged at the scale of a few kg and off by up
  to ~25 % against the simulator's response at 100 kg (``benchmarks/bench_sensitivity.py``).
* ``smooth`` - the derivative of the smooth variant of every law
  (``simulation.smoothing``) with the log-sum-exp maximum

  .. math:: J = F_{max} + \\frac{F_{ref}}{\\rho} \\log \\sum_k \\sum_c e^{\\rho (s F_{kc} - F_{max}) / F_{ref}}

  (s = +1 tension, -1 compression; :math:`F_{max} \\le J \\le F_{max} + F_{ref} \\log(n) / \\rho`):
  a *different model*, smooth for optimisation (:mod:`symtrain.ocp.payload`); its peak and its
  derivatives are not the simulator's (30-50 % off on some wagons of the reference train).

The adjoint (:mod:`symtrain.codegen.adjoint`) gives the ``local``/``smooth`` gradient with
respect to **every** runtime parameter (masses, resistances, brake data, coupler stiffnesses
and damping, tables, ...) in one forward run and one reverse sweep; the gradient with
respect to each vehicle's payload follows by the chain rule through the packing code
(:func:`symtrain.model.pack.payload_map`).  The radio delay (a whole number of steps) and
the locomotive positions (a 0/1 selection) are not differentiable here.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtrain.codegen.adjoint import Adjoint, AdjointSpec
from symtrain.codegen.tangent import TangentSpec, TangentSweep
from symtrain.core import limits
from symtrain.core.options import Smoothing
from symtrain.core.outputs import STANDSTILL
from symtrain.model import delay_steps, model_for, pack
from symtrain.model.pack import payload_map
from symtrain.ocp.sensitivity_result import (PAYLOAD, RUGGED, RUN_OUTPUTS, TANGENT_OUTPUTS,  # noqa: F401 (re-exported)
                                            Method, Response, Sensitivity, Tangents, payload_vehicle)

QUANTITIES = {"max_tension": 1.0, "max_compression": -1.0}


DEFAULT_SCALE = 100.0    # [kg] half-width of the payload interval of a scale derivative
DEFAULT_REL_SCALE = 0.01  # the same for a runtime entry, relative to its value
PEAK_RHO = 1e9           # log-sum-exp sharpness of the local (exact) peak: the argmax alone
                         # (weights exp(-1e4 per N) below the maximum)
SMOOTH_RHO = 200.0       # of the smooth maximum (on F / F_ref)


SMOOTH_WIDTH = 1e-4    # [m for gaps] the smooth variant of the sensitivities (outputs within 0.1 % of the exact)


def smooth_train(train, width: float = SMOOTH_WIDTH):
    """``train`` with every law in its smooth variant of transition ``width`` (the laws'
    own units: metres for a gap; see :class:`symtrain.core.options.Smoothing`)."""
    sim = dataclasses.replace(train.simulation, smoothing=Smoothing(enabled=True, width=width))
    return dataclasses.replace(train, simulation=sim)


def parameter_names(model, train) -> list:
    """(block, entry, instance) of every entry of the runtime vector, from the layouts and
    the components' RUNTIME names."""
    from symtrain.components import COUPLERS
    from symtrain.components.locomotive import Driver, Locomotive
    from symtrain.components.vehicle import Vehicle
    veh = [v.name for v in train.vehicles]
    locos = [veh[i] for i in train.locos]
    rows = {"veh": (Vehicle.RUNTIME, veh), "loco": (Locomotive.RUNTIME, locos), "driver": (Driver.RUNTIME, [""])}
    for k, idx in model.groups.items():
        rows[f"cp_{k}"] = (COUPLERS[k].RUNTIME, [train.coupler_names[i] for i in idx])
    out = []
    for name, b in model.params.blocks.items():
        for j in range(b.size):
            if name in rows:
                entries, inst = rows[name]
                out.append((name, entries[j % b.rows], inst[j // b.rows]))
            else:
                out.append((name, str(j % b.rows), str(j // b.rows)))
    return out


def _setup(train, catalogue, duration, payload=None, method: Method = Method.LOCAL):
    """The train (smooth for :attr:`Method.SMOOTH`), its model, (S0, P) (with ``payload``
    if given), step, steps and the radio delay in steps."""
    if train.brake.model.fed:
        raise ValueError("sensitivities need the brake inside the step: use brake.model empirical or coupled")
    tr = smooth_train(train) if Method(method) is Method.SMOOTH else train
    model = model_for(tr.structure())
    S0, P = pack(model, tr, catalogue)
    if payload is not None:
        P = np.array(payload_map(tr, catalogue, model)(payload, P)).ravel()
    h = tr.simulation.step
    n = int(round((duration or tr.simulation.duration) / h))
    return tr, model, S0, P, h, n, delay_steps(tr, h)


def _rho(method: Method, rho: float | None) -> float:
    return rho if rho is not None else (SMOOTH_RHO if Method(method) is Method.SMOOTH else PEAK_RHO)


class PayloadGradient:
    """The peak ``quantity`` of ``train``'s manoeuvre and its gradients for any payloads,
    by the adjoint: one compiled sweep and one packing map, set up once.  ``method``:
    :attr:`Method.LOCAL` (the exact laws, the peak at its argmax) or :attr:`Method.SMOOTH`
    (the smooth laws and the log-sum-exp maximum with ``rho``, for optimisation)."""

    def __init__(self, train, catalogue, quantity: str = "max_tension", rho: float | None = None,
                 F_ref: float = 1e5, duration: float | None = None, method: Method = Method.LOCAL):
        if quantity not in QUANTITIES:
            raise ValueError(f"quantity must be one of {', '.join(QUANTITIES)}")
        if Method(method) is Method.SCALE:
            raise ValueError("the adjoint gives the local or the smooth gradient; the scale derivative is sensitivity()")
        if not train.couplers:
            raise ValueError(f"{train.source}: a train of one vehicle has no coupler force to differentiate")
        self.method, self.quantity, self.rho, self.F_ref = Method(method), quantity, _rho(method, rho), F_ref
        self.train, self.model, self.S0, self.P0, self.h, self.n, self.delay = _setup(
            train, catalogue, duration, method=self.method)
        self.adj = Adjoint(AdjointSpec(self.model.step, link=self.model.links))
        self.pmap = payload_map(self.train, catalogue, self.model)
        pay, Pb, v = (ca.SX.sym("pay", self.model.N), ca.SX.sym("Pb", self.model.params.size),
                      ca.SX.sym("v", self.model.params.size))
        self.vjp = ca.Function("vjp", [pay, Pb, v], [ca.jtimes(self.pmap(pay, Pb), pay, v, True)])

    def __call__(self, payload=None):
        """(adjoint result, dJ/dP, dJ/dpayload) at ``payload`` [kg per vehicle] (default:
        the train's)."""
        if payload is None:
            payload, P = np.array([veh.payload for veh in self.train.vehicles]), self.P0
        else:
            P = np.array(self.pmap(payload, self.P0)).ravel()
        g = self.adj.gradient(self.S0, P, 0.0, self.h, self.n, self.delay, QUANTITIES[self.quantity],
                              self.rho, self.F_ref)
        dP = g.dJ_dP.copy()
        dP[self.model.params.blocks["series"].slice()] = 0.0     # written by the loop, not parameters
        # chain rule through the packing code: dJ/dpayload = (dP/dpayload)^T dJ/dP
        return g, dP, np.array(self.vjp(payload, P, dP)).ravel()


# ---------------------------------------------------------------------------------------
# scale derivatives: runs of the simulator the user runs

def run_outputs(res) -> dict:
    """:data:`RUN_OUTPUTS` of a simulator :class:`~symtrain.simulation.results.Result` [SI]."""
    x, v = res["x"], res["v"]
    return {"max_tension": float(res.max_tension.max()), "max_compression": float(res.max_compression.max()),
            "final_speed": float(v[-1, 0]), "distance": float(x[-1, 0] - x[0, 0])}


@dataclass(frozen=True)
class Probe:
    """One parameter's interval ``[value - lo, value + hi]`` for a scale derivative: the
    vehicle index of a payload (``vehicle``) or the index of a runtime entry (``entry``)."""
    name: str
    value: float
    lo: float
    hi: float
    vehicle: int | None = None
    entry: int | None = None


# a scale derivative's runs, as fractions of the interval's half-widths: the central
# difference uses the ends, the verdict every consecutive pair (four half-interval slopes)
PROBE_FRACTIONS = (-1.0, -0.5, 0.5, 1.0)


@dataclass
class ScaleDerivative:
    """The scale derivative of every run output along one parameter (SI per the
    parameter's unit), the runs it came from and the verdict per output."""
    probe: Probe
    offsets: tuple         # the parameter changes run, including 0 (sorted)
    values: dict           # output -> the outputs of those runs

    @property
    def central(self) -> dict:
        """output -> (f(p + hi) - f(p - lo)) / (lo + hi): the derivative of the response
        averaged over the interval."""
        d = self.offsets[-1] - self.offsets[0]
        return {k: (v[-1] - v[0]) / d for k, v in self.values.items()}

    def slopes(self, output: str) -> np.ndarray:
        """The secants between consecutive runs (half-interval slopes)."""
        return np.diff(self.values[output]) / np.diff(self.offsets)

    def response(self, output: str) -> Response:
        if self.probe.lo == 0 or self.probe.hi == 0:
            return Response.ONE_SIDED
        D = self.central[output]
        return Response.RUGGED if np.max(np.abs(self.slopes(output) - D)) > 2 * RUGGED * abs(D) else Response.SMOOTH

    def spread(self, output: str) -> float:
        """The largest departure of a half-interval slope from the central difference: an
        error estimate of the derivative as a local slope."""
        return float(np.max(np.abs(self.slopes(output) - self.central[output])))

    @property
    def minus(self) -> dict:
        """output -> (f(p) - f(p - lo)) / lo (nan when lo = 0)."""
        i = self.offsets.index(0.0)
        return {k: (v[i] - v[0]) / -self.offsets[0] if i > 0 else np.nan for k, v in self.values.items()}

    @property
    def plus(self) -> dict:
        """output -> (f(p + hi) - f(p)) / hi (nan when hi = 0)."""
        i = self.offsets.index(0.0)
        return {k: (v[-1] - v[i]) / self.offsets[-1] if i < len(self.offsets) - 1 else np.nan
                for k, v in self.values.items()}


CHUNK = 32      # probe runs per batched call (progress is reported after each)


def scale_derivatives(train, catalogue, probes, simulator=None, progress=None) -> tuple[dict, list]:
    """The run outputs of ``train`` (the simulator's: exact laws) and their scale
    derivatives along each :class:`Probe`: runs of the same compiled kernel at
    :data:`PROBE_FRACTIONS` of each side of the interval (a side of width 0 is left out),
    run together in the SIMD lanes of the batched kernel (each run bit-identical to a run
    alone).  ``progress(done, total)`` after every :data:`CHUNK` runs."""
    from symtrain.codegen.batch import BUILD_FROM
    from symtrain.simulation.simulator import Simulator
    sim = simulator or Simulator(train, catalogue)
    pay0 = [v.payload for v in train.vehicles]
    plans = [sorted({0.0} | {f * (pr.hi if f > 0 else pr.lo) for f in PROBE_FRACTIONS}) for pr in probes]
    total, done = 1 + sum(len(o) - 1 for o in plans), [0]

    runs = [(None, 0.0)] + [(pr, d) for pr, offs in zip(probes, plans) for d in offs if d != 0.0]
    results = []
    for first in range(0, len(runs), CHUNK):      # all of one structure: the batched kernel's lanes
        trains, dPs = [], []
        for pr, d in runs[first:first + CHUNK]:
            dP = None
            if pr is None:
                tr = train
            elif pr.vehicle is not None:
                pay = list(pay0)
                pay[pr.vehicle] = pr.value + d
                tr = train.with_payloads(pay)
            else:
                tr = train
                dP = np.zeros(sim.model.params.size)
                dP[pr.entry] = d
            trains.append(tr), dPs.append(dP)
        results += [run_outputs(r) for r in sim.run_many(trains, dPs=dPs, batch=True if len(runs) >= BUILD_FROM else None)]
        done[0] = len(results)
        if progress:
            progress(done[0], total)
    f0, at = results[0], {run: r for run, r in zip(runs[1:], results[1:])}
    out = []
    for pr, offs in zip(probes, plans):
        got = [f0 if d == 0.0 else at[(pr, d)] for d in offs]
        out.append(ScaleDerivative(pr, tuple(offs), {k: np.array([r[k] for r in got]) for k in f0}))
    return f0, out


def _with_duration(train, duration: float | None):
    """``train`` run for ``duration`` seconds (None: its own)."""
    if duration is None or duration == train.simulation.duration:
        return train
    return dataclasses.replace(train, simulation=dataclasses.replace(train.simulation, duration=duration))


def _timed_scale_derivatives(train, catalogue, probes, progress=None):
    """:func:`scale_derivatives` on a new simulator: (outputs, derivatives, set-up s, run s)."""
    from symtrain.simulation.simulator import Simulator
    t0 = time.perf_counter()
    sim = Simulator(train, catalogue)
    t1 = time.perf_counter()
    f0, ders = scale_derivatives(train, catalogue, probes, sim, progress)
    return f0, ders, t1 - t0, time.perf_counter() - t1


def payload_probe(train, i: int, scale: float) -> Probe:
    """Vehicle ``i``'s payload interval: +- ``scale`` [kg] within 0 .. capacity."""
    v = train.vehicles[i]
    cap = v.type.params["capacity"]
    return Probe(f"{PAYLOAD}{v.name}", v.payload, min(scale, v.payload), min(scale, max(cap - v.payload, 0.0)), vehicle=i)


def sensitivity(train, catalogue, quantity: str = "max_tension", method: Method = Method.SCALE,
                scale: float = DEFAULT_SCALE, rho: float | None = None, F_ref: float = 1e5,
                duration: float | None = None, progress=None) -> Sensitivity:
    """The peak ``quantity`` of ``train``'s manoeuvre and its derivative with respect to
    every payload by ``method`` (module docstring); ``scale`` [kg]: the payload intervals'
    half-width for :attr:`Method.SCALE`.  Every method also gives the adjoint's gradient
    with respect to every runtime parameter (the exact map's, or the smooth model's)."""
    method = Method(method)
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {', '.join(QUANTITIES)}")
    if method is Method.SCALE and not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale: need a payload interval > 0 kg, got {scale!r}")
    if method is Method.SCALE:
        train = _with_duration(train, duration)
    t_setup = time.perf_counter()
    pg = PayloadGradient(train, catalogue, quantity, rho, F_ref, duration,
                         Method.SMOOTH if method is Method.SMOOTH else Method.LOCAL)
    setup = time.perf_counter() - t_setup
    w0 = time.perf_counter()
    g, dP, dpay = pg()
    wall = time.perf_counter() - w0
    names, vehicles = parameter_names(pg.model, pg.train), [veh.name for veh in pg.train.vehicles]
    point = dict(P=np.asarray(pg.P0, dtype=float).ravel(), is_loco=tuple(v.is_loco for v in pg.train.vehicles),
                 train=train.name)
    if method is Method.SMOOTH:
        return Sensitivity(quantity, method, g.J, dpay, dP, names, vehicles, wall, setup, exact=g.max,
                           gap_bound=F_ref * np.log(pg.n * pg.model.nC) / pg.rho, **point)
    if method is Method.LOCAL:
        return Sensitivity(quantity, method, g.max, dpay, dP, names, vehicles, wall, setup, local_dpayload=dpay,
                           **point)
    wag = [i for i, v in enumerate(train.vehicles) if not v.is_loco]
    f0, ders, t_set, t_run = _timed_scale_derivatives(train, catalogue, [payload_probe(train, i, scale) for i in wag],
                                                      progress)
    setup, wall = setup + t_set, wall + t_run
    D, one, spread = np.zeros(len(vehicles)), np.full((len(vehicles), 2), np.nan), np.full(len(vehicles), np.nan)
    resp = [None] * len(vehicles)
    for i, d in zip(wag, ders):
        D[i], one[i], spread[i] = d.central[quantity], (d.minus[quantity], d.plus[quantity]), d.spread(quantity)
        resp[i] = d.response(quantity)
    runs = 1 + sum(len(d.offsets) - 1 for d in ders)
    return Sensitivity(quantity, method, f0[quantity], D, dP, names, vehicles, wall, setup, scale, one, resp, dpay,
                       simulations=runs, spread=spread, **point)


def smooth_peak(train, catalogue, quantity: str = "max_tension", rho: float = SMOOTH_RHO, F_ref: float = 1e5,
                payload=None, duration: float | None = None) -> float:
    """The smooth model's smooth maximum J for given payloads (finite-difference checks)."""
    tr, model, S0, P, h, n, delay = _setup(train, catalogue, duration, payload, Method.SMOOTH)
    return Adjoint(AdjointSpec(model.step, link=model.links)).gradient(
        S0, P, 0.0, h, n, delay, QUANTITIES[quantity], rho, F_ref, backward=False).J


def _directions(wrt, model, train, catalogue, names: list, P) -> np.ndarray:
    """The parameter directions of ``wrt`` (rows of dP): a unit runtime entry, or the
    packing code's derivative with respect to a vehicle's payload [per kg]."""
    import difflib
    vehicles = [v.name for v in train.vehicles]
    labels = [f"{b}.{e}[{k}]" for b, e, k in names]
    dP = np.zeros((len(wrt), model.params.size))
    payload_rows = {}
    for j, name in enumerate(wrt):
        veh = payload_vehicle(name)
        if veh is not None:
            if veh not in vehicles:
                close = difflib.get_close_matches(veh, vehicles, 3)
                raise ValueError(f"parameter {name!r}: no vehicle {veh!r}" + (
                    f"; did you mean {', '.join(close)}?" if close else f" (vehicles: {vehicles[0]} ... {vehicles[-1]})"))
            i = vehicles.index(veh)
            if train.vehicles[i].is_loco:
                raise ValueError(f"parameter {name!r}: {veh} is a locomotive, it carries no payload")
            payload_rows[j] = i
        elif name in labels:
            dP[j, labels.index(name)] = 1.0
        else:
            close = difflib.get_close_matches(name, labels, 3)
            raise ValueError(f"parameter {name!r}: not a runtime parameter"
                             + (f"; did you mean {', '.join(close)}?" if close else
                                " (payload:<vehicle> or <block>.<entry>[<instance>], e.g. " + labels[0] + ")"))
    if payload_rows:        # dP/dpayload of the packing code, once for all the payloads named
        pay = ca.SX.sym("pay", model.N)
        jac = ca.Function("dP_dpay", [pay], [ca.jacobian(payload_map(train, catalogue, model)(pay, P), pay)])
        J = np.array(jac([v.payload for v in train.vehicles]))
        for j, i in payload_rows.items():
            dP[j] = J[:, i]
    return dP


def _forward(train, catalogue, wrt, method: Method, rho, F_ref, duration):
    """Forward mode over the exact (LOCAL) or smooth laws: (values, derivatives, at_rest,
    where, wall, setup, P, names) with :data:`TANGENT_OUTPUTS`."""
    t_setup = time.perf_counter()
    tr, model, S0, P, h, n, delay = _setup(train, catalogue, duration, method=method)
    names = parameter_names(model, tr)
    dP = _directions(wrt, model, tr, catalogue, names, P)
    sweep = TangentSweep(TangentSpec(model.step, len(wrt), link=model.links))
    setup = time.perf_counter() - t_setup
    r = sweep.run(S0, P, 0.0, dP, 0.0, h, n, delay, _rho(method, rho), F_ref)
    x, v = model.states.blocks["x"].slice(), model.states.blocks["v"].slice()
    values = {k: float(r.peaks[k]) for k in r.peaks}
    deriv = {k: np.array(r.d_peaks[k]) for k in r.peaks}
    values["final_speed"], deriv["final_speed"] = float(r.S[v][0]), r.dS[:, v][:, 0].copy()
    values["distance"], deriv["distance"] = float(r.S[x][0] - S0[x][0]), r.dS[:, x][:, 0].copy()
    where = {k: (step * h, tr.coupler_names[c]) for k, (step, c) in r.where.items()}   # F of step k: at its start
    if method is not Method.SMOOTH:          # the seeds are the argmax: the "smooth" maxima are the peaks
        for k in ("smooth_max_tension", "smooth_max_compression"):
            values.pop(k), deriv.pop(k)
    return values, deriv, bool(np.all(np.abs(r.S[v]) < STANDSTILL)), where, r.wall, setup, P, names


def tangents(train, catalogue, wrt, method: Method = Method.SCALE, scale: float = DEFAULT_SCALE,
             rel_scale: float = DEFAULT_REL_SCALE, rho: float | None = None, F_ref: float = 1e5,
             duration: float | None = None) -> Tangents:
    """Every run output and its derivatives with respect to each parameter of ``wrt``
    (``payload:<vehicle>`` or a runtime entry ``<block>.<entry>[<instance>]``) by
    ``method``: :attr:`Method.SCALE` (default) over +- ``scale`` kg of payload or +-
    ``rel_scale`` of a runtime entry's value, from runs of the simulator, with the exact
    map's forward-mode derivatives beside it; :attr:`Method.LOCAL` / :attr:`Method.SMOOTH`
    forward mode alone (one run whose cost grows with the number of parameters)."""
    method = Method(method)
    wrt = list(wrt)
    if not wrt:
        raise ValueError("name at least one parameter to differentiate with respect to")
    if len(wrt) > limits.MAX_TANGENT_DIRECTIONS:
        raise ValueError(f"{len(wrt)} parameters: at most {limits.MAX_TANGENT_DIRECTIONS} at once (forward "
                         f"mode's code grows with them); for many parameters of one output, the adjoint")
    if len(set(wrt)) != len(wrt):
        raise ValueError("a parameter is named twice")
    if not train.couplers:
        raise ValueError(f"{train.source}: a train of one vehicle has no coupler force to differentiate")
    if method is Method.SCALE:
        for what, x in (("scale", scale), ("rel_scale", rel_scale)):
            if not (np.isfinite(x) and x > 0):
                raise ValueError(f"{what}: need an interval > 0, got {x!r}")
    values, deriv, at_rest, where, wall, setup, P, names = _forward(
        train, catalogue, wrt, Method.SMOOTH if method is Method.SMOOTH else Method.LOCAL, rho, F_ref, duration)
    labels = [f"{b}.{e}[{k}]" for b, e, k in names]
    vehicles = [v.name for v in train.vehicles]
    at = [float(train.vehicles[vehicles.index(payload_vehicle(w))].payload) if payload_vehicle(w) is not None
          else float(P[labels.index(w)]) for w in wrt]
    if method is not Method.SCALE:
        return Tangents(wrt, values, deriv, at_rest, where, wall, setup, method, train=train.name, at=at)
    train = _with_duration(train, duration)
    probes = []
    for name in wrt:
        veh = payload_vehicle(name)
        if veh is not None:
            probes.append(payload_probe(train, vehicles.index(veh), scale))
        else:
            j = labels.index(name)
            if P[j] == 0.0:
                raise ValueError(f"parameter {name!r} is 0: a relative interval is empty (method local "
                                 "differentiates it at the point)")
            d = rel_scale * abs(P[j])
            probes.append(Probe(name, float(P[j]), d, d, entry=j))
    f0, ders, t_set, t_run = _timed_scale_derivatives(train, catalogue, probes)
    setup, wall = setup + t_set, wall + t_run
    keys = list(RUN_OUTPUTS)
    return Tangents(wrt, f0, {k: np.array([d.central[k] for d in ders]) for k in keys}, at_rest, where, wall, setup,
                    method, [(p.lo, p.hi) for p in probes],
                    {k: [(d.minus[k], d.plus[k]) for d in ders] for k in keys},
                    {k: [d.response(k) for d in ders] for k in keys}, {k: deriv[k] for k in keys}, train.name, at)


__all__ = ["PAYLOAD", "payload_vehicle", "Method", "Response", "Probe", "ScaleDerivative", "Sensitivity", "PayloadGradient", "Tangents",
           "scale_derivatives", "sensitivity", "smooth_peak", "tangents", "QUANTITIES", "RUN_OUTPUTS", "TANGENT_OUTPUTS"]
