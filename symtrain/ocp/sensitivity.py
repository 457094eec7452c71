"""Sensitivities of a run's in-train force peaks, by the adjoint of the compiled step.

The quantity is a smooth maximum (log-sum-exp) of the coupler forces over all couplers
and all steps of the train file's manoeuvre,

.. math:: J = F_{max} + \\frac{F_{ref}}{\\rho} \\log \\sum_k \\sum_c e^{\\rho (s F_{kc} - F_{max}) / F_{ref}}

(s = +1 for tension, -1 for compression), which lies between the exact maximum and the
exact maximum plus :math:`F_{ref} \\log(n) / \\rho`; both are reported.  Its gradient with
respect to **every** runtime parameter (masses, resistances, brake data, coupler
stiffnesses and damping, tables, ...) and to the initial state comes from one forward run
and one reverse sweep in C (:mod:`symtrain.codegen.adjoint`), whatever their number; the
gradient with respect to each vehicle's payload follows by the chain rule through the
packing code (:func:`symtrain.model.pack.payload_map`).

Gradients need the smooth model: the train is rebuilt with every law smooth
(``simulation.smoothing``), as in optimal control.  The radio delay (a whole number of
steps) and the locomotive positions (a 0/1 selection) are not differentiable here.
"""
from __future__ import annotations

import dataclasses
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

QUANTITIES = {"max_tension": 1.0, "max_compression": -1.0}


@dataclass
class Sensitivity:
    """A smooth force peak and its gradients (SI: N, and N per unit of each parameter)."""

    quantity: str
    value: float                 # the smooth maximum J [N]
    exact: float                 # the exact maximum over the same steps [N]
    gap_bound: float             # J - exact <= gap_bound [N]
    dJ_dpayload: np.ndarray      # [N/kg] per vehicle (0 for locomotives)
    dJ_dP: np.ndarray            # [N per unit] per runtime parameter
    names: list                  # (block, entry, instance) per runtime parameter
    vehicles: list
    wall: float                  # seconds: forward run + reverse sweep + chain rule
    setup: float = 0.0           # seconds: building (or loading) the compiled sweep, the maps

    def largest(self, n: int = 10) -> list[tuple[str, float]]:
        """The ``n`` runtime parameters with the largest |dJ/dP * P| (relative effect)."""
        rows = [(f"{b}.{e}[{i}]", g) for (b, e, i), g in zip(self.names, self.dJ_dP) if g != 0.0]
        return sorted(rows, key=lambda r: -abs(r[1]))[:n]


def smooth_train(train):
    """``train`` with every law in its smooth variant (gradients: sensitivities and OCP)."""
    sim = dataclasses.replace(train.simulation, smoothing=Smoothing(enabled=True, width=1e-4))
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


def _setup(train, catalogue, duration, payload=None):
    """The smooth train, its model, (S0, P) (with ``payload`` if given), step, steps and the
    radio delay in steps — shared by the gradient and the plain peak."""
    if train.brake.model.fed:
        raise ValueError("sensitivities need the brake inside the step: use brake.model empirical or coupled")
    tr = smooth_train(train)
    model = model_for(tr.structure())
    S0, P = pack(model, tr, catalogue)
    if payload is not None:
        P = np.array(payload_map(tr, catalogue, model)(payload, P)).ravel()
    h = tr.simulation.step
    n = int(round((duration or tr.simulation.duration) / h))
    return tr, model, S0, P, h, n, delay_steps(tr, h)


class PayloadGradient:
    """The smooth peak ``quantity`` of ``train``'s manoeuvre and its gradients, for any
    payloads: one compiled adjoint and one packing map, set up once (the smooth model)."""

    def __init__(self, train, catalogue, quantity: str = "max_tension", rho: float = 200.0,
                 F_ref: float = 1e5, duration: float | None = None):
        if quantity not in QUANTITIES:
            raise ValueError(f"quantity must be one of {', '.join(QUANTITIES)}")
        if not train.couplers:
            raise ValueError(f"{train.source}: a train of one vehicle has no coupler force to differentiate")
        self.quantity, self.rho, self.F_ref = quantity, rho, F_ref
        self.train, self.model, self.S0, self.P0, self.h, self.n, self.delay = _setup(train, catalogue, duration)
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


def sensitivity(train, catalogue, quantity: str = "max_tension", rho: float = 200.0, F_ref: float = 1e5,
                duration: float | None = None) -> Sensitivity:
    """Gradient of the smooth max tension (or compression) of ``train``'s manoeuvre."""
    import time
    t_setup = time.perf_counter()
    pg = PayloadGradient(train, catalogue, quantity, rho, F_ref, duration)
    setup = time.perf_counter() - t_setup
    w0 = time.perf_counter()
    g, dP, dpay = pg()
    wall = time.perf_counter() - w0
    tr, model = pg.train, pg.model
    return Sensitivity(quantity, g.J, g.max, F_ref * np.log(pg.n * model.nC) / rho, dpay, dP,
                       parameter_names(model, tr), [veh.name for veh in tr.vehicles], wall, setup)


def smooth_peak(train, catalogue, quantity: str = "max_tension", rho: float = 200.0, F_ref: float = 1e5,
                payload=None, duration: float | None = None) -> float:
    """The same smooth maximum J for given payloads (for finite-difference checks)."""
    tr, model, S0, P, h, n, delay = _setup(train, catalogue, duration, payload)
    return Adjoint(AdjointSpec(model.step, link=model.links)).gradient(
        S0, P, 0.0, h, n, delay, QUANTITIES[quantity], rho, F_ref, backward=False).J


# the outputs of the tangent sweep: name -> (unit, what)
TANGENT_OUTPUTS = {
    "max_tension": ("N", "largest coupler tension over couplers and steps (derivative at the argmax)"),
    "max_compression": ("N", "largest coupler compression, as a magnitude (derivative at the argmax)"),
    "smooth_max_tension": ("N", "the log-sum-exp maximum of the adjoint"),
    "smooth_max_compression": ("N", "the same for the compression"),
    "final_speed": ("m/s", "speed of the head at the end of the run"),
    "distance": ("m", "distance run by the head; the stopping distance when the train stands at the end"),
}


@dataclass
class Tangents:
    """Run outputs of the smooth model and their derivatives with respect to a few
    parameters, by forward mode (:mod:`symtrain.codegen.tangent`)."""

    wrt: list                  # the parameters, as named ("payload:<vehicle>" or "<block>.<entry>[<instance>]")
    values: dict               # output -> value [SI, TANGENT_OUTPUTS]
    derivatives: dict          # output -> [d output / d parameter for each of wrt]; per kg for payloads,
                               # per SI unit of the runtime entry otherwise
    at_rest: bool              # every vehicle below STANDSTILL at the end ("distance" is the stopping distance)
    where: dict                # output -> (time [s], coupler name) of the exact peaks
    wall: float                # seconds of the sweep
    setup: float = 0.0         # seconds: building (or loading) the compiled sweep


def _directions(wrt, model, train, catalogue, names: list, P) -> np.ndarray:
    """The parameter directions of ``wrt`` (rows of dP): a unit runtime entry, or the
    packing code's derivative with respect to a vehicle's payload [per kg]."""
    import difflib
    vehicles = [v.name for v in train.vehicles]
    labels = [f"{b}.{e}[{k}]" for b, e, k in names]
    dP = np.zeros((len(wrt), model.params.size))
    payload_rows = {}
    for j, name in enumerate(wrt):
        if name.startswith("payload:"):
            veh = name.split(":", 1)[1]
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


def tangents(train, catalogue, wrt, rho: float = 200.0, F_ref: float = 1e5,
             duration: float | None = None) -> Tangents:
    """Every output of :data:`TANGENT_OUTPUTS` of ``train``'s manoeuvre (smooth model) and
    its derivatives with respect to each parameter of ``wrt``, in one forward-mode run
    (its cost grows with the number of parameters; for many, the adjoint)."""
    import time
    wrt = list(wrt)
    if not wrt:
        raise ValueError("name at least one parameter to differentiate with respect to")
    if len(wrt) > limits.MAX_TANGENT_DIRECTIONS:
        raise ValueError(f"{len(wrt)} parameters: forward mode takes at most {limits.MAX_TANGENT_DIRECTIONS} "
                         f"at once (its code grows with them); for many parameters of one output, the adjoint")
    if len(set(wrt)) != len(wrt):
        raise ValueError("a parameter is named twice")
    if not train.couplers:
        raise ValueError(f"{train.source}: a train of one vehicle has no coupler force to differentiate")
    t_setup = time.perf_counter()
    tr, model, S0, P, h, n, delay = _setup(train, catalogue, duration)
    names = parameter_names(model, tr)
    dP = _directions(wrt, model, tr, catalogue, names, P)
    sweep = TangentSweep(TangentSpec(model.step, len(wrt), link=model.links))
    setup = time.perf_counter() - t_setup
    r = sweep.run(S0, P, 0.0, dP, 0.0, h, n, delay, rho, F_ref)
    x, v = model.states.blocks["x"].slice(), model.states.blocks["v"].slice()
    values = {k: float(r.peaks[k]) for k in r.peaks}
    deriv = {k: np.array(r.d_peaks[k]) for k in r.peaks}
    values["final_speed"], deriv["final_speed"] = float(r.S[v][0]), r.dS[:, v][:, 0].copy()
    values["distance"], deriv["distance"] = float(r.S[x][0] - S0[x][0]), r.dS[:, x][:, 0].copy()
    where = {k: (step * h, tr.coupler_names[c]) for k, (step, c) in r.where.items()}   # F of step k: at its start
    return Tangents(wrt, values, deriv, bool(np.all(np.abs(r.S[v]) < STANDSTILL)), where, r.wall, setup)


__all__ = ["Sensitivity", "PayloadGradient", "Tangents", "sensitivity", "smooth_peak", "tangents", "QUANTITIES",
           "TANGENT_OUTPUTS"]
