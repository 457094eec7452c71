"""Build stage: one train ODE from the structure, as CasADi Functions.

:class:`Model` depends on a :class:`~symtrain.core.options.Structure` only.  Every number of
a particular train is a runtime input packed by :func:`symtrain.model.pack.pack`, so a
population of trains with the same structure shares one model and one compiled kernel.

Composition.  Per-component SX Functions (vehicle body, coupler classes, locomotive creep
and slip update, driver) are built once and ``map``-ped over their instances inside an MX
graph, so the generated C holds one copy of each law and a loop, whatever the train
length.  Locomotive positions enter through a runtime 0/1 selection matrix ``sel``
(N x n_locos): creep forces are scattered with ``sel @ F`` and speeds gathered with
``sel.T @ v``.

State vector ``S = [x (N), v (N), coupler states, p_bc (N), bp_drop (N), slip (4 n_locos), I
(, pneumatic states)]``, built from the states each component declares; the first blocks
(vehicle ``STATES`` and coupler states) are the *mechanical* states integrated by the
scheme.  Every vector (states, parameters, outputs) is a :class:`~symtrain.core.layout.Layout`
and is assembled from it; every Function is called with named arguments.  With ``Structure.pneumatic`` set (coupled brake) the pipe, distributors and
cylinders of :mod:`symtrain.model.pneumatic` are advanced inside the step and drive the brake
force; otherwise the brake force follows the empirical cylinder model or, per vehicle with
``w_ext = 1``, the offline series the C loop writes into ``p_bc_ext`` at every step.

One step of size ``h`` (operator splitting):

1. driver command ``u`` from the PID at the step start (zero-order hold); remote
   locomotives take the command of ``delay`` steps earlier (``u_del``, kept by the loop);
2. slow per-vehicle quantities at the step start, held over the step (gradient, curve and
   brake forces) and the brake pneumatics advanced by one step
   (:meth:`~symtrain.components.vehicle.Vehicle.slow`);
3. slips: linearly implicit Euler over ``h`` with the other body forces frozen
   (:mod:`symtrain.components.locomotive`);
4. mechanical states: the explicit scheme over ``h`` with the slips frozen;
5. PID integral update (anti-windup).
"""
from __future__ import annotations

from functools import cached_property

import casadi as ca

from symtrain.components import COUPLERS
from symtrain.components.base import coupler_function
from symtrain.components._law import Law
from symtrain.components.brake import BRAKE_EVENTS
from symtrain.components.locomotive import Driver, Locomotive
from symtrain.components.pneumatic import P_ATM
from symtrain.components.vehicle import Vehicle
from symtrain.core import schemes
from symtrain.core.layout import Layout
from symtrain.core.options import COMPONENT_KINDS, Structure
from symtrain.core.outputs import OUTPUTS
from symtrain.model.pneumatic import PneumaticModel
from symtrain.model.tables import mapped, trimmed

BP_NOMINAL = 5e5  # [Pa] gauge: brake-pipe pressure of the empirical model (output only)
N_AXLES = len(Locomotive.STATES)
# the train's MX Functions: common subexpressions merged (the same product or slice built
# twice, e.g. the locomotives' speeds sel.T v read by the creep law before and after the
# slip update and by the slip law, is evaluated once: the same operations, the same bits)
MX_OPTIONS = {"cse": True}


class Model:
    """Symbolic train model for one structure.

    Parameters
    ----------
    structure : Structure
    """

    def __init__(self, structure: Structure):
        self.structure = st = structure
        self.laws = {k: Law(st.smoothing.law_for(k)) for k in COMPONENT_KINDS}
        self.scheme = schemes.get(st.scheme)
        N, nL = st.n_vehicles, st.n_locos
        self.N, self.nL, self.nC = N, nL, N - 1
        self.kinds = tuple(sorted(set(st.couplers)))
        missing = [k for k in self.kinds if k not in COUPLERS]
        if missing:
            raise ValueError(f"unknown coupler kinds {missing}; known: {', '.join(sorted(COUPLERS))}")
        self.groups = {k: [i for i, c in enumerate(st.couplers) if c == k] for k in self.kinds}
        # compiled libraries that black-box components call (linked into every kernel)
        self.links = tuple(sorted({lib for k in self.kinds for lib in COUPLERS[k].LINK}))
        # mechanical states (vehicle STATES as (N, 1) columns, coupler states per group)
        blocks = [(s.name, N, 1, {"per": "vehicle", "unit": s.unit, "scale": s.scale, "doc": s.doc})
                  for s in Vehicle.STATES]
        for k in self.kinds:
            cs = COUPLERS[k].STATES
            if cs:
                blocks.append((f"cs_{k}", len(cs), len(self.groups[k]),
                               {"per": f"coupler:{k}", "unit": cs[0].unit, "scale": max(s.scale for s in cs),
                                "doc": ", ".join(s.name for s in cs)}))
        self.mech = Layout(blocks)          # the head of the state vector, same order
        self.n_mech = self.mech.size
        blocks += [(s.name, N, 1, {"per": "vehicle", "unit": s.unit, "scale": s.scale, "doc": s.doc})
                   for s in Vehicle.SLOW_STATES]
        blocks.append(("slip", N_AXLES, nL, {"per": "locomotive", "unit": "m/s",
                                             "scale": Locomotive.STATES[0].scale, "doc": "wheelset slips"}))
        blocks += [(s.name, 1, 1, {"per": "", "unit": s.unit, "scale": s.scale, "doc": s.doc})
                   for s in Driver.STATES]
        self.pneu = (PneumaticModel(N, nL, st.pneumatic, st.tables.brake_events, st.smoothing)
                     if st.pneumatic is not None else None)
        if self.pneu is not None:
            blocks.append(("pneu", self.pneu.states.size, 1, {"unit": "Pa", "scale": 1e5,
                                                              "doc": "pneumatic brake states"}))
        self.states = Layout(blocks)
        tc = st.tables
        pblocks = [("veh", len(Vehicle.RUNTIME), N), ("loco", len(Locomotive.RUNTIME), nL),
                   ("sel", N, nL), ("selT", nL, N), ("lead", N, 1), ("gap0", N - 1, 1)]
        pblocks += [(f"cp_{k}", len(COUPLERS[k].RUNTIME), len(self.groups[k])) for k in self.kinds]
        # the runtime tables, each of its owner's columns at the structure's capacity
        pblocks += [("track", Vehicle.TRACK.size(tc.track), 1), ("brake", BRAKE_EVENTS.size(tc.brake_events), 1),
                    ("driver", len(Driver.RUNTIME), 1), ("profile", Driver.PROFILE.size(tc.profile), 1),
                    ("limits", Driver.LIMITS.size(tc.limits), 1),
                    # time-series inputs the C loop writes at every step: the cylinder and
                    # pipe gauge pressures of the offline pneumatic solution, per vehicle
                    ("series", N, 2, {"per": "vehicle", "unit": "Pa", "doc": "p_bc, p_bp (offline brake)"})]
        if self.pneu is not None:
            pblocks.append(("pneu", self.pneu.params.size, 1))
        self.params = Layout(pblocks)
        size = {"vehicle": (N, 1), "coupler": (N - 1, 1), "locomotive": (nL, 1),
                "wheelset": (N_AXLES, nL), "train": (1, 1)}
        self.outputs = Layout([(o.name, *size[o.per], {"per": o.per, "unit": o.unit, "doc": o.doc})
                               for o in OUTPUTS])

    # ---------------------------------------------------------------- components
    @property
    def _fn(self) -> dict:
        return self._components[0]

    @cached_property
    def _components(self) -> tuple[dict, dict]:
        """The mapped component Functions, and for each one that reads only some rows of its
        parameter block (:func:`trimmed`): the block's name and those rows."""
        tc, laws, N, nL = self.structure.tables, self.laws, self.N, self.nL
        reads = {}

        def trim(name, f, block):
            f, reads[name] = trimmed(f)
            reads[name] = (block, reads[name])
            return f

        veh, loco = laws["vehicle"], laws["locomotive"]
        m = {"vehicle": mapped(trim("vehicle", Vehicle.function(veh), "veh"), "vehicles", N, ("h",)),
             "slow": mapped(trim("slow", Vehicle.slow(veh, tc.track, tc.brake_events), "veh"),
                            "vehicles_slow", N, ("t", "h", "track", "brake")),
             "driver": Driver.function(laws["driver"], tc.profile, tc.limits)}
        if nL:
            m["creep"] = trim("creep", Locomotive.creep_function(loco), "loco").map(nL, "serial")
            m["slip"] = mapped(Locomotive.slip_function(loco), "locos_slip", nL, ("h",))
        for k in self.kinds:
            n = len(self.groups[k])
            m[k] = trim(k, coupler_function(COUPLERS[k], laws["coupler"]), f"cp_{k}").map(n, "serial")
            proj = COUPLERS[k].projection(laws["coupler"])
            if proj is not None:
                m[f"project_{k}"] = trim(f"project_{k}", proj, f"cp_{k}").map(n, "serial")
        return m, reads

    def _project(self, parts: dict, pb) -> None:
        """Per-step updates of coupler states (friction anchors) at the step's end deflections."""
        kinds = [k for k in self.kinds if f"project_{k}" in self._fn]
        if not kinds or not self.nC:
            return
        x = parts["x"]
        delta = x[:-1] - x[1:] - pb["gap0"]
        for k in kinds:
            idx = self.groups[k]
            d = delta.T if len(idx) == self.nC else ca.horzcat(*[delta[i] for i in idx])
            parts[f"cs_{k}"] = self._fn[f"project_{k}"](delta=d, s=parts[f"cs_{k}"], p=pb[f"project_{k}.p"])["s_next"]

    def _blocks(self, P) -> dict:
        """Every parameter block sliced once, so all stages share the same MX nodes
        (slicing anew per stage would copy the parameter vector at every stage)."""
        pb = {n: self.params.sym(P, n) for n in self.params.blocks}
        for fn, (block, rows) in self._components[1].items():   # the rows each stage reads
            pb[f"{fn}.p"] = pb[block] if len(rows) == pb[block].size1() else pb[block][rows, :]
        return pb

    def _slow(self, t, h, S, pb) -> dict:
        """Per-step zero-order-hold inputs and the brake update (each 1 x N), by name."""
        st = self.states
        return self._fn["slow"](x=st.sym(S, "x").T, v=st.sym(S, "v").T, p_bc=st.sym(S, "p_bc").T,
                                bp_drop=st.sym(S, "bp_drop").T, p_bc_ext=self._p_bc_ext(S, pb).T,
                                p=pb["slow.p"], t=t, h=h, track=pb["track"], brake=pb["brake"])

    def _p_bc_ext(self, S, pb):
        """Cylinder pressure of the pneumatic model: coupled states, else the offline series
        that the C loop writes into the parameter vector at every step."""
        if self.pneu is not None:
            return self.pneu.bc_gauge(self.states.sym(S, "pneu"))
        return pb["series"][:, 0]

    def _p_bp(self, S, pb):
        """Brake-pipe gauge pressure at each vehicle (output)."""
        if self.pneu is not None:
            p = self.pneu.states.sym(self.states.sym(S, "pneu"), "p")
            return p[::self.pneu.nc] - P_ATM
        w = pb["veh"][Vehicle.RUNTIME.index("w_ext"), :].T
        return w * pb["series"][:, 1] + (1 - w) * (BP_NOMINAL - self.states.sym(S, "bp_drop"))

    def _mech(self, S) -> dict:
        """The mechanical blocks (x, v, coupler states) of a state vector ``S``, by name:
        the laws and the integration scheme work on these blocks, so a stage never
        concatenates a state or a derivative (the step's C copies nothing per stage)."""
        return {n: self.states.sym(S, n) for n in self.mech.blocks}

    def _couplers(self, y, pb):
        """Coupler forces F (N-1), deflections and the coupler-state derivatives for the
        mechanical blocks ``y``."""
        x, v = y["x"], y["v"]
        delta = x[:-1] - x[1:] - pb["gap0"]
        ddelta = v[:-1] - v[1:]
        parts, sdots = [None] * self.nC, {}
        for k in self.kinds:
            idx = self.groups[k]
            whole = len(idx) == self.nC
            d = delta.T if whole else ca.horzcat(*[delta[i] for i in idx])
            dd = ddelta.T if whole else ca.horzcat(*[ddelta[i] for i in idx])
            ns = len(COUPLERS[k].STATES)
            s = y[f"cs_{k}"] if ns else ca.MX(0, len(idx))
            r = self._fn[k](delta=d, ddelta=dd, s=s, p=pb[f"{k}.p"])
            F = r["F"]
            if whole:
                parts = [F.T]
            else:
                for j, i in enumerate(idx):
                    parts[i] = F[j]
            if ns:
                sdots[k] = r["s_dot"]
        F = parts[0] if len(parts) == 1 else ca.vertcat(*parts)
        return F, delta, sdots

    def _vehicle(self, y, pb, F_ext, slow, h):
        """Coupler and body forces for the mechanical blocks ``y`` (:meth:`_mech`)."""
        x, v = y["x"], y["v"]
        if self.nC:
            F, delta, sdots = self._couplers(y, pb)
            z = ca.MX.zeros(1)
            Fpad = ca.vertcat(z, F, z)      # one copy; front/rear forces are views of it
            Ff, Fr = Fpad[:self.N], Fpad[1:]
        else:
            F, delta, sdots = ca.MX(0, 1), ca.MX(0, 1), {}
            Ff = Fr = ca.MX.zeros(1)
        r = dict(x=x, v=v, F=F, delta=delta, sdots=sdots, Ff=Ff, Fr=Fr)
        return self._body(r, pb, F_ext, slow, h)

    def _body(self, r, pb, F_ext, slow, h):
        """Body forces for given coupler forces ``r`` (so a new F_ext needs no coupler call)."""
        b = self._fn["vehicle"](v=r["v"].T, F_front=r["Ff"].T, F_rear=r["Fr"].T, F_ext=F_ext.T,
                                p=pb["vehicle.p"], h=h, F_grade=slow["F_grade"], F_coulomb=slow["F_coulomb"])
        return {**r, "F_rest": b["F_rest"].T, "a": b["a"].T}

    def _creep(self, w, pb, v):
        """Creep force per vehicle (N) and per locomotive, for slips ``w`` (4 x n_locos)."""
        if not self.nL:
            return ca.MX.zeros(self.N), ca.MX(0, 1)
        Fl = self._fn["creep"](w=w, v=ca.mtimes(pb["selT"], v).T, p=pb["creep.p"])["F"].T
        return ca.mtimes(pb["sel"], Fl), Fl

    def _derivative(self, r) -> dict:
        """d/dt of the mechanical blocks, by block name (stacked by ``self.mech``)."""
        return {"x": r["v"], "v": r["a"], **{f"cs_{k}": sd for k, sd in r["sdots"].items()}}

    def _mech_rhs(self, y, w, pb, slow, h, F_add=None) -> dict:
        """Derivative of the mechanical blocks ``y`` with slips ``w`` and slow inputs frozen;
        ``F_add``: external forces per vehicle (N) added to the creep forces."""
        F_ext, _ = self._creep(w, pb, y["v"])
        if F_add is not None:
            F_ext = F_ext + F_add
        return self._derivative(self._vehicle(y, pb, F_ext, slow, h))

    def _driver(self, t, S, pb, h) -> dict:
        v, x = self.states.sym(S, "v"), self.states.sym(S, "x")
        d = self._fn["driver"](v_lead=ca.dot(pb["lead"], v), x_lead=ca.dot(pb["lead"], x), t=t,
                               **{s.name: self.states.sym(S, s.name) for s in Driver.STATES},
                               h=h, p=pb["driver"], profile=pb["profile"], limits=pb["limits"])
        d["next"] = {s.name: d[f"{s.name}_next"] for s in Driver.STATES}
        return d

    def _driver_held(self, S) -> dict:
        """The driver's states unchanged (steps without the driver: commanded, HiL)."""
        return {s.name: self.states.sym(S, s.name) for s in Driver.STATES}

    def _loco_command(self, pb, u, u_del):
        remote = pb["loco"][Locomotive.RUNTIME.index("remote"), :]
        return (1 - remote) * u + remote * u_del

    def _slip(self, S, pb, v, F_rest, u_l, h) -> dict:
        return self._fn["slip"](w=self.states.sym(S, "slip"), v=ca.mtimes(pb["selT"], v).T,
                                F_rest=ca.mtimes(pb["selT"], F_rest).T, u=u_l, h=h, p=pb["loco"])

    # ---------------------------------------------------------------- Functions
    def _syms(self):
        return ca.MX.sym("t"), ca.MX.sym("S", self.states.size), ca.MX.sym("P", self.params.size)

    @cached_property
    def rhs(self) -> ca.Function:
        """``rhs(t, S, P, h) -> dS_mech/dt`` with slips frozen and slow inputs at (t, S);
        ``h`` is the step the implicit friction refers to."""
        t, S, P = self._syms()
        h = ca.MX.sym("h")
        pb = self._blocks(P)
        return ca.Function("rhs", [t, S, P, h], [self.mech.stack(self._mech_rhs(self._mech(S), self.states.sym(S, "slip"),
                                                                                pb, self._slow(t, 0, S, pb), h))],
                           ["t", "S", "P", "h"], ["dS"], MX_OPTIONS)

    @cached_property
    def step(self) -> ca.Function:
        """``step(S, P, t, h, u_del) -> (S_next, u, F)``; F: coupler forces at the step start.

        ``u`` is the driver's command (PID or schedule); remote locomotives take ``u_del``.
        """
        t, S, P = self._syms()
        h, u_del = ca.MX.sym("h"), ca.MX.sym("u_del")
        pb = self._blocks(P)
        d = self._driver(t, S, pb, h)
        ul = self._loco_command(pb, d["u"], u_del) if self.nL else None
        S_next, F = self._advance(t, S, pb, h, ul, d["next"])
        return ca.Function("step", [S, P, t, h, u_del], [S_next, d["u"], F],
                           ["S", "P", "t", "h", "u_del"], ["S_next", "u", "F"], MX_OPTIONS)

    @cached_property
    def step_plan(self) -> ca.Function:
        """``step_plan(S, P, t, h, u) -> (S_next, F, F_dem)``: the step of optimal control:
        each locomotive takes its command ``u`` (n_locos, in [-1, 1]) directly (no driver, no
        radio delay, no external force); ``F`` the coupler forces and ``F_dem`` the
        locomotives' demanded rim forces [N] at the step start (what :attr:`output_io`
        reports as ``F_dem``, without evaluating the other outputs)."""
        t, S, P = self._syms()
        h, u = ca.MX.sym("h"), ca.MX.sym("u", self.nL)
        pb = self._blocks(P)
        ul = self._loco_command(pb, u.T, u.T) if self.nL else None
        S_next, F, F_dem = self._advance(t, S, pb, h, ul, self._driver_held(S), demand=True)
        return ca.Function("step_plan", [S, P, t, h, u], [S_next, F, F_dem],
                           ["S", "P", "t", "h", "u"], ["S_next", "F", "F_dem"], MX_OPTIONS)

    @cached_property
    def step_io(self) -> ca.Function:
        """``step_io(S, P, t, h, u, u_del, F_ext) -> (S_next, F)``: the step of a real-time
        or HiL target.  ``u`` (n_locos) is the command of each locomotive now, ``u_del`` the
        same delayed by the radio (remote locomotives take it, the others ``u``); ``F_ext``
        (n_vehicles) [N] are external forces on the bodies (a HiL coupling).  No driver:
        the driver's states are held."""
        t, S, P = self._syms()
        h = ca.MX.sym("h")
        u, u_del, F_x = ca.MX.sym("u", self.nL), ca.MX.sym("u_del", self.nL), ca.MX.sym("F_ext", self.N)
        pb = self._blocks(P)
        ul = self._loco_command(pb, u.T, u_del.T) if self.nL else None
        S_next, F = self._advance(t, S, pb, h, ul, self._driver_held(S), F_add=F_x)
        return ca.Function("step_io", [S, P, t, h, u, u_del, F_x], [S_next, F],
                           ["S", "P", "t", "h", "u", "u_del", "F_ext"], ["S_next", "F"], MX_OPTIONS)

    @cached_property
    def output_io(self) -> ca.Function:
        """``output_io(S, P, t, u, u_del, F_ext) -> y``: the outputs for commanded
        locomotives (as :attr:`step_io`); ``u`` in ``y`` is the lead locomotive's command."""
        t, S, P = self._syms()
        u, u_del, F_x = ca.MX.sym("u", self.nL), ca.MX.sym("u_del", self.nL), ca.MX.sym("F_ext", self.N)
        pb = self._blocks(P)
        ul = self._loco_command(pb, u.T, u_del.T) if self.nL else None
        u_lead = ca.dot(ca.mtimes(pb["selT"], pb["lead"]), u) if self.nL else ca.MX(0)
        y = self._output_vector(t, S, pb, ul, u_lead, F_x)
        return ca.Function("output_io", [S, P, t, u, u_del, F_x], [y],
                           ["S", "P", "t", "u", "u_del", "F_ext"], ["y"], MX_OPTIONS)

    def _advance(self, t, S, pb, h, u_locos, driver_next: dict, F_add=None, demand: bool = False):
        """One step of the splitting (see the module docstring) for given loco commands;
        ``F_add``: external forces per vehicle (N), None for none.  Returns (S_next, F) and,
        with ``demand``, the locomotives' demanded rim forces at the step start."""
        st = self.states
        v = st.sym(S, "v")
        slow = self._slow(t, h, S, pb)
        # r0: coupler and body forces at the step start with the current slips; F_rest (all
        # but creep, friction resolved with the creep acting) drives the slip update, and
        # the coupler forces serve stage 1 too (they do not depend on the slips)
        w = st.sym(S, "slip")
        F_ext0, _ = self._creep(w, pb, v)
        if F_add is not None:
            F_ext0 = F_ext0 + F_add
        mech = self._mech(S)
        r0 = self._vehicle(mech, pb, F_ext0, slow, h)
        F_dem = ca.MX(0, 1)
        if self.nL:
            sl = self._slip(S, pb, v, r0["F_rest"], u_locos, h)
            w, F_dem = sl["w_next"], sl["F_dem"].T
        F_ext1, _ = self._creep(w, pb, v)
        if F_add is not None:
            F_ext1 = F_ext1 + F_add
        k1 = self._derivative(self._body(r0, pb, F_ext1, slow, h))

        def f(tt, y):
            return k1 if y is mech else self._mech_rhs(y, w, pb, slow, h, F_add)

        if isinstance(self.scheme, schemes.ButcherTableau):
            parts = schemes.explicit_rk_step(self.scheme, f, t, mech, h)
        else:  # semi-implicit Euler: velocities and internal states first, then positions
            parts = {n: mech[n] + h * k1[n] for n in mech if n != "x"}
            parts = {"x": mech["x"] + h * parts["v"], **parts}
        self._project(parts, pb)
        parts.update(p_bc=slow["p_bc_next"].T, bp_drop=slow["bp_drop_next"].T, slip=w, **driver_next)
        if self.pneu is not None:
            Sp = st.sym(S, "pneu")
            parts["pneu"] = self.pneu.step(Sp, self.pneu.blocks(pb["pneu"]), t, h)
        return (st.stack(parts), r0["F"], F_dem) if demand else (st.stack(parts), r0["F"])

    @cached_property
    def output(self) -> ca.Function:
        """``output(S, P, t, u_del) -> y`` (recorded every output stride), assembled from
        :attr:`outputs`."""
        t, S, P = self._syms()
        u_del = ca.MX.sym("u_del")
        pb = self._blocks(P)
        d = self._driver(t, S, pb, 0)
        ul = self._loco_command(pb, d["u"], u_del) if self.nL else None
        y = self._output_vector(t, S, pb, ul, d["u"])
        return ca.Function("output", [S, P, t, u_del], [y], ["S", "P", "t", "u_del"], ["y"], MX_OPTIONS)

    def _output_vector(self, t, S, pb, u_locos, u_out, F_add=None):
        """The recorded outputs at (t, S) for locomotive commands ``u_locos``."""
        st = self.states
        v = st.sym(S, "v")
        slow = self._slow(t, 0, S, pb)
        F_ext, Fl = self._creep(st.sym(S, "slip"), pb, v)
        if F_add is not None:
            F_ext = F_ext + F_add
        r = self._vehicle(self._mech(S), pb, F_ext, slow, 1.0)   # (h only scales the stick force: unused here)
        d = self._driver(t, S, pb, 0)
        if self.nL:
            F_dem = self._slip(S, pb, v, r["F_rest"], u_locos, 0)["F_dem"].T
        else:
            F_dem = ca.MX(0, 1)
        return self.outputs.stack(dict(x=r["x"], v=v, delta=r["delta"], F=r["F"], p_bc=slow["p_bc_used"].T,
                                       p_bp=self._p_bp(S, pb), F_B=slow["F_B"].T, F_dem=F_dem, F_creep=Fl,
                                       slip=st.sym(S, "slip"), u=u_out, v_ref=d["v_target"]))
