"""The UIC pneumatic brake of a whole train: layout, runtime data, offline solver.

Built from the components of :mod:`symtrain.components.pneumatic`, mapped over cells,
faces, vehicles and brake valves, like the train model.  Two uses:

* **offline** (as the paper): :func:`solve_offline` integrates the pneumatics alone, in a
  compiled, cached kernel, and returns the brake-cylinder pressure series that the train
  kernel then reads as a runtime input (:class:`BrakeSeries`);
* **coupled**: :class:`PneumaticModel` ``substep`` is called inside the train kernel's step
  (``Structure.pneumatic``), so pipe, distributors and cylinders are states of the same
  generated C.

The pneumatics do not depend on the train's motion (no speed-dependent terms), so both
give the same cylinder pressures up to the sampling of the offline series; the test suite
compares them on a braking manoeuvre.
"""
from __future__ import annotations

import functools
import math
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np
import yaml

from symtrain.components._law import Law
from symtrain.components.brake import load_device_pressure
from symtrain.model.tables import air_brake
from symtrain.components.pneumatic import COMMANDS, P_ATM, PARAMS, R_AIR, BrakeValve, Distributor, Pipe
from symtrain.core.layout import Layout
from symtrain.core.options import PneumaticOptions, Smoothing
from symtrain.input.catalogue import BUNDLED, read_values
from symtrain.model.tables import loco_selection, mapped, step_table



def pneumatic_data(file: Path = BUNDLED / "pneumatic.yaml") -> dict:
    """The pneumatic brake's catalogue values (SI), read once per process and file version
    (a composition search packs the pneumatics of every candidate: reading and checking the
    YAML was a third of an off-line brake's set-up)."""
    st = Path(file).stat()
    return dict(_pneumatic_data(str(file), st.st_mtime_ns, st.st_size))


@functools.lru_cache(maxsize=8)
def _pneumatic_data(file: str, mtime_ns: int, size: int) -> dict:
    path = Path(file)
    return read_values(yaml.safe_load(path.read_text()), PARAMS, path, "")[0]


class PneumaticModel:
    """Symbolic pneumatics of a train with ``n_vehicles`` and ``n_locos``.

    Parameters
    ----------
    n_vehicles, n_locos : int
    options : PneumaticOptions
        ``cells_per_vehicle`` (grid) and ``substeps`` per train step (structure).
    events : int
        Capacity of the command table.
    smoothing : Smoothing
    """

    def __init__(self, n_vehicles: int, n_locos: int, options: PneumaticOptions, events: int,
                 smoothing: Smoothing = Smoothing()):
        self.N, self.nL, self.opts, self.cap = n_vehicles, n_locos, options, events
        self.law = Law(smoothing.law_for("pneumatic"))
        self.nc = options.cells_per_vehicle
        self.M = self.N * self.nc
        N, M, nL = self.N, self.M, n_locos
        self.states = Layout([("p", M, 1, {"unit": "Pa", "scale": 1e5, "doc": "pipe cell pressure (absolute)"}),
                              ("q", M - 1, 1, {"unit": "kg/s", "scale": 1e-2, "doc": "mass flow between cells"})]
                             + [(x.name, N, 1, {"per": "vehicle", "unit": x.unit, "scale": x.scale, "doc": x.doc})
                                for x in Distributor.STATES]
                             + [(x.name, nL, 1, {"per": "locomotive", "unit": x.unit, "scale": x.scale, "doc": x.doc})
                                for x in BrakeValve.STATES])
        self.params = Layout([("face", len(Pipe.FACE), M - 1), ("cell", M, 1),
                              ("dist", len(Distributor.RUNTIME), N),
                              ("valve", len(BrakeValve.RUNTIME), nL),
                              ("sel", N, nL), ("selT", nL, N), ("g", 4, 1), ("cmd", COMMANDS.size(events), 1)])

    @cached_property
    def _fn(self):
        law, N, M, nL, cap = self.law, self.N, self.M, self.nL, self.cap
        fns = {"face": mapped(Pipe.face_function(law), "bp_faces", M - 1, ("g", "h")),
               "dist": mapped(Distributor.function(law, cap), "distributors", N, ("t", "h", "g", "cmd"))}
        if nL:
            fns["valve"] = mapped(BrakeValve.function(law, cap), "valves", nL, ("t", "h", "g", "cmd"))
        return fns

    def substep(self, Sp, pb, t, h):
        """One explicit pneumatic step of size h (MX): faces, cells, distributors, valves."""
        st = self.states
        p, q = st.sym(Sp, "p"), st.sym(Sp, "q")
        g = pb["g"]
        A, RT, sRT = g[0], g[1], g[2]
        first = p[::self.nc] if self.nc > 1 else p          # distributor and valve cells
        dist = self._fn["dist"](
            p_bp=first.T, CR=st.sym(Sp, "CR").T, AR=st.sym(Sp, "AR").T, BC=st.sym(Sp, "BC").T,
            ACC=st.sym(Sp, "ACC").T, p=pb["dist"], t=t, h=h, g=ca.vertcat(sRT, RT), cmd=pb["cmd"])
        src = -dist["m_out"].T
        ER_n = st.sym(Sp, "ER")
        if self.nL:
            valve = self._fn["valve"](p_bp=ca.mtimes(pb["selT"], first).T, ER=st.sym(Sp, "ER").T,
                                      p=pb["valve"], t=t, h=h, g=ca.vertcat(sRT, RT), cmd=pb["cmd"])
            src = src + ca.mtimes(pb["sel"], valve["m_in"].T)
            ER_n = valve["ER_next"].T
        if self.M > 1:
            q_n = self._fn["face"](q=q.T, p_left=p[:-1].T, p_right=p[1:].T, p=pb["face"], g=ca.vertcat(A, RT),
                                   h=h)["q_next"].T
            z = ca.MX.zeros(1)
            net = ca.vertcat(z, q_n) - ca.vertcat(q_n, z)
        else:
            q_n, net = q, ca.MX.zeros(1)
        if self.nc > 1:
            srcM = ca.vec(ca.vertcat(src.T, ca.MX.zeros(self.nc - 1, self.N)))
        else:
            srcM = src
        p_n = p + h * pb["cell"] * (net + srcM)
        return st.stack(dict(p=p_n, q=q_n, CR=dist["CR_next"].T, AR=dist["AR_next"].T,
                             BC=dist["BC_next"].T, ACC=dist["ACC_next"].T, ER=ER_n))

    def step(self, Sp, pb, t, h):
        """``substeps`` substeps of h / substeps (a short loop of calls, not an unrolled train)."""
        n = self.opts.substeps
        for k in range(n):
            Sp = self.substep(Sp, pb, t + k * h / n, h / n)
        return Sp

    def blocks(self, Pp) -> dict:
        return {n: self.params.sym(Pp, n) for n in self.params.blocks}

    def bc_gauge(self, Sp):
        return self.states.sym(Sp, "BC") - P_ATM

    @cached_property
    def step_function(self) -> ca.Function:
        """``pneu_step(X, Pp, h) -> X_next`` for X = [Sp; t]: one step of the off-line solve."""
        X = ca.MX.sym("X", self.states.size + 1)
        Pp, h = ca.MX.sym("Pp", self.params.size), ca.MX.sym("h")
        Sp, t = X[:-1], X[-1]
        return ca.Function("pneu_step", [X, Pp, h], [ca.vertcat(self.step(Sp, self.blocks(Pp), t, h), t + h)],
                           ["X", "Pp", "h"], ["X_next"])

    @cached_property
    def chunk(self) -> ca.Function:
        """``chunk(X, Pp, h) -> X_end`` for X = [Sp; t]: ``chunk_steps`` steps (mapaccum)."""
        X = ca.MX.sym("X", self.states.size + 1)
        Pp, h = ca.MX.sym("Pp", self.params.size), ca.MX.sym("h")
        f = self.step_function
        acc = f.mapaccum("pneu_acc", self.opts.chunk_steps)
        out = acc(X, Pp, h)
        return ca.Function("pneu_chunk", [X, Pp, h], [out[:, -1]], ["X", "Pp", "h"], ["X_end"])


def pack_pneumatics(pm: PneumaticModel, train, cat, data: dict | None = None):
    """(S0, Pp) of the pneumatics of ``train``: pipe charged to nominal pressure, brakes released."""
    d = data or pneumatic_data()
    N, nL = pm.N, pm.nL
    T = d["temperature"]
    RT = R_AIR * T
    D = d["pipe_diameter"]
    A = math.pi * D * D / 4
    L = np.array([v.length for v in train.vehicles])
    dx = np.repeat(L / pm.nc, pm.nc)
    faces = []
    for j in range(pm.M - 1):
        boundary = (j + 1) % pm.nc == 0
        dxf = 0.5 * (dx[j] + dx[j + 1])
        faces.append([1.0 / dxf, d["pipe_friction"] * dxf / D + (d["hose_loss"] if boundary else 0.0)])
    t_ep = train.brake.ep_delay if train.brake.ep_delay is not None else d["ep_delay"]
    dist = [Distributor.pack(d, veh.brake_mode, load_device_pressure(veh.type.params, veh.payload, veh.mass),
                             train.manoeuvre.electro_pneumatic, t_ep, air_brake(train, veh))
            for veh in train.vehicles]
    valves = [BrakeValve.pack(d, train.vehicles[i].role, train.vehicles[i].radio_delay) for i in train.locos]
    sel = loco_selection(train)
    ev = sorted(train.manoeuvre.brake_events)
    em_level = cat.brake["emergency_reduction"] - 1.0
    cmd = step_table(COMMANDS, pm.cap, [t for t, _ in ev], d_reduction=[r for _, r in ev],
                     d_emergency=[1.0 if r >= em_level else 0.0 for _, r in ev])
    Pp = pm.params.pack({"face": np.array(faces).T.reshape(2, pm.M - 1), "cell": RT / (A * dx),
                         "dist": np.array(dist).T, "valve": np.array(valves).T.reshape(len(BrakeValve.RUNTIME), nL),
                         "sel": sel, "selT": sel.T, "g": [A, RT, math.sqrt(RT), 0.0], "cmd": cmd})
    p0 = P_ATM + d["bp_nominal"]
    S0 = pm.states.pack({"p": np.full(pm.M, p0), "q": np.zeros(pm.M - 1), "CR": np.full(N, p0),
                         "AR": np.full(N, p0), "BC": np.full(N, P_ATM), "ACC": np.full(N, p0),
                         "ER": np.full(nL, p0)})
    return S0, Pp
