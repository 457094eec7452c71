"""Build stage: one train ODE from the structure, as CasADi Functions.

:class:`Model` depends on a :class:`~symtrain.options.Structure` only.  Every number of
a particular train is a runtime input packed by :func:`symtrain.pack.pack`, so a
population of trains with the same structure shares one model and one compiled kernel.

Composition.  Per-component SX Functions (vehicle body, coupler classes, locomotive creep
and slip update, driver) are built once and ``map``-ped over their instances inside an MX
graph, so the generated C holds one copy of each law and a loop, whatever the train
length.  Locomotive positions enter through a runtime 0/1 selection matrix ``sel``
(N x n_locos): creep forces are scattered with ``sel @ F`` and speeds gathered with
``sel.T @ v``.

State vector ``S = [x (N), v (N), coupler states, p_bc (N), bp_drop (N), slip (4 n_locos), I
(, pneumatic states)]``; the first three blocks are the *mechanical* states integrated by the
scheme.  With ``Structure.pneumatic`` set (coupled brake) the pipe, distributors and
cylinders of :mod:`symtrain.pneumatic` are advanced inside the step and drive the brake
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

from . import schemes
from .components._law import Law
from .components.coupler import COUPLERS
from .components.locomotive import N_AXLES, Driver, Locomotive
from .components.pneumatic import P_ATM
from .components.vehicle import Vehicle

BP_NOMINAL = 5e5  # [Pa] gauge: brake-pipe pressure of the empirical model (output only)
from .layout import Layout
from .options import COMPONENT_KINDS, Structure
from .pneumatic import PneumaticModel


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
        self.groups = {k: [i for i, c in enumerate(st.couplers) if c == k] for k in self.kinds}
        blocks = [("x", N, 1), ("v", N, 1)]
        for k in self.kinds:
            ns = len(COUPLERS[k].STATES)
            if ns:
                blocks.append((f"cs_{k}", ns, len(self.groups[k])))
        self.n_mech = sum(r * c for _, r, c in blocks)
        blocks += [("p_bc", N, 1), ("bp_drop", N, 1), ("slip", N_AXLES, nL), ("I", 1, 1)]
        self.pneu = (PneumaticModel(N, nL, st.pneumatic, st.tables.brake_events, st.smoothing)
                     if st.pneumatic is not None else None)
        if self.pneu is not None:
            blocks.append(("pneu", self.pneu.states.size, 1))
        self.states = Layout(blocks)
        tc = st.tables
        pblocks = [("veh", len(Vehicle.RUNTIME), N), ("loco", len(Locomotive.RUNTIME), nL),
                   ("sel", N, nL), ("selT", nL, N), ("lead", N, 1), ("gap0", N - 1, 1)]
        pblocks += [(f"cp_{k}", len(COUPLERS[k].RUNTIME), len(self.groups[k])) for k in self.kinds]
        pblocks += [("track", 4 * tc.track, 1), ("brake", 2 * tc.brake_events, 1),
                    ("driver", len(Driver.RUNTIME), 1), ("profile", 3 * tc.profile, 1),
                    ("limits", 2 * tc.limits, 1),
                    ("p_bc_ext", N, 1), ("p_bp_ext", N, 1)]
        if self.pneu is not None:
            pblocks.append(("pneu", self.pneu.params.size, 1))
        self.params = Layout(pblocks)
        self.outputs = Layout([("x", N, 1), ("v", N, 1), ("delta", N - 1, 1), ("F", N - 1, 1),
                               ("p_bc", N, 1), ("p_bp", N, 1), ("F_B", N, 1),
                               ("F_dem", nL, 1), ("F_creep", nL, 1), ("slip", N_AXLES, nL),
                               ("u", 1, 1), ("v_ref", 1, 1)])

    # ---------------------------------------------------------------- components
    @cached_property
    def _fn(self):
        tc, laws, N, nL = self.structure.tables, self.laws, self.N, self.nL
        veh, loco = laws["vehicle"], laws["locomotive"]
        # shared inputs (listed) are passed once instead of being copied N times
        m = {"vehicle": Vehicle.function(veh).map("vehicles", "serial", N, [5], []),  # h shared
             "slow": Vehicle.slow(veh, tc.track, tc.brake_events).map(
                 "vehicles_slow", "serial", N, [6, 7, 8, 9], []),
             "driver": Driver.function(laws["driver"], tc.profile, tc.limits)}
        if nL:
            m["creep"] = Locomotive.creep_function(loco).map(nL, "serial")
            m["slip"] = Locomotive.slip_function(loco).map("locos_slip", "serial", nL, [4], [])
        for k in self.kinds:
            m[k] = COUPLERS[k].function(laws["coupler"]).map(len(self.groups[k]), "serial")
        return m

    def _blocks(self, P) -> dict:
        """Every parameter block sliced once, so all stages share the same MX nodes
        (slicing anew per stage would copy the parameter vector at every stage)."""
        return {n: self.params.sym(P, n) for n in self.params.blocks}

    def _slow(self, t, h, S, pb):
        """Per-step zero-order-hold inputs and the brake update (each 1 x N)."""
        st = self.states
        return self._fn["slow"](st.sym(S, "x").T, st.sym(S, "v").T, st.sym(S, "p_bc").T,
                                st.sym(S, "bp_drop").T, self._p_bc_ext(S, pb).T, pb["veh"], t, h,
                                pb["track"], pb["brake"])

    def _p_bc_ext(self, S, pb):
        """Cylinder pressure of the pneumatic model: coupled states, else the offline series
        that the C loop writes into the parameter vector at every step."""
        if self.pneu is not None:
            return self.pneu.bc_gauge(self.states.sym(S, "pneu"))
        return pb["p_bc_ext"]

    def _p_bp(self, S, pb):
        """Brake-pipe gauge pressure at each vehicle (output)."""
        if self.pneu is not None:
            p = self.pneu.states.sym(self.states.sym(S, "pneu"), "p")
            return p[::self.pneu.nc] - P_ATM
        w = pb["veh"][Vehicle.RUNTIME.index("w_ext"), :].T
        return w * pb["p_bp_ext"] + (1 - w) * (BP_NOMINAL - self.states.sym(S, "bp_drop"))

    def _couplers(self, x, v, S, pb):
        """Coupler forces F (N-1), deflections and the coupler-state derivatives."""
        delta = x[:-1] - x[1:] - pb["gap0"]
        ddelta = v[:-1] - v[1:]
        parts, sdots = [None] * self.nC, {}
        for k in self.kinds:
            idx = self.groups[k]
            whole = len(idx) == self.nC
            d = delta.T if whole else ca.horzcat(*[delta[i] for i in idx])
            dd = ddelta.T if whole else ca.horzcat(*[ddelta[i] for i in idx])
            ns = len(COUPLERS[k].STATES)
            s = self.states.sym(S, f"cs_{k}") if ns else ca.MX(0, len(idx))
            F, sd = self._fn[k](d, dd, s, pb[f"cp_{k}"])
            if whole:
                parts = [F.T]
            else:
                for j, i in enumerate(idx):
                    parts[i] = F[j]
            if ns:
                sdots[k] = sd
        F = parts[0] if len(parts) == 1 else ca.vertcat(*parts)
        return F, delta, sdots

    def _vehicle(self, S, pb, F_ext, slow, h):
        """Coupler and body forces; ``S`` needs only the mechanical block (x, v, coupler states)."""
        x, v = self.states.sym(S, "x"), self.states.sym(S, "v")
        if self.nC:
            F, delta, sdots = self._couplers(x, v, S, pb)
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
        F_rest, a = self._fn["vehicle"](r["v"].T, r["Ff"].T, r["Fr"].T, F_ext.T, pb["veh"], h,
                                        slow[0], slow[1])
        return {**r, "F_rest": F_rest.T, "a": a.T}

    def _creep(self, w, pb, v):
        """Creep force per vehicle (N) and per locomotive, for slips ``w`` (4 x n_locos)."""
        if not self.nL:
            return ca.MX.zeros(self.N), ca.MX(0, 1)
        Fl = self._fn["creep"](w, ca.mtimes(pb["selT"], v).T, pb["loco"]).T
        return ca.mtimes(pb["sel"], Fl), Fl

    def _derivative(self, r):
        parts = [r["v"], r["a"]] + [ca.vec(r["sdots"][k]) for k in self.kinds if k in r["sdots"]]
        return ca.vertcat(*parts)

    def _mech_rhs(self, y, w, pb, slow, h):
        """Derivative of the mechanical block ``y`` with slips ``w`` and slow inputs frozen."""
        F_ext, _ = self._creep(w, pb, self.states.sym(y, "v"))
        return self._derivative(self._vehicle(y, pb, F_ext, slow, h))

    def _driver(self, t, S, pb, h):
        v, x = self.states.sym(S, "v"), self.states.sym(S, "x")
        return self._fn["driver"](ca.dot(pb["lead"], v), ca.dot(pb["lead"], x), t,
                                  self.states.sym(S, "I"), h, pb["driver"], pb["profile"],
                                  pb["limits"])

    def _loco_command(self, pb, u, u_del):
        remote = pb["loco"][Locomotive.RUNTIME.index("remote"), :]
        return (1 - remote) * u + remote * u_del

    def _slip(self, S, pb, v, F_rest, u_l, h):
        return self._fn["slip"](self.states.sym(S, "slip"), ca.mtimes(pb["selT"], v).T,
                                ca.mtimes(pb["selT"], F_rest).T, u_l, h, pb["loco"])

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
        return ca.Function("rhs", [t, S, P, h], [self._mech_rhs(S, self.states.sym(S, "slip"), pb,
                                                                 self._slow(t, 0, S, pb), h)],
                           ["t", "S", "P", "h"], ["dS"])

    @cached_property
    def step(self) -> ca.Function:
        """``step(S, P, t, h, u_del) -> (S_next, u, F)``; F: coupler forces at the step start.

        ``u`` is the driver's command (PID or schedule); remote locomotives take ``u_del``.
        """
        t, S, P = self._syms()
        h, u_del = ca.MX.sym("h"), ca.MX.sym("u_del")
        pb = self._blocks(P)
        u, I_next, _ = self._driver(t, S, pb, h)
        S_next, F = self._advance(t, S, pb, h, self._loco_command(pb, u, u_del) if self.nL else None, I_next)
        return ca.Function("step", [S, P, t, h, u_del], [S_next, u, F],
                           ["S", "P", "t", "h", "u_del"], ["S_next", "u", "F"])

    @cached_property
    def step_commanded(self) -> ca.Function:
        """``step_commanded(S, P, t, h, u) -> (S_next, F)``: every locomotive takes the command
        ``u`` in [-1, 1] directly (no driver, no radio delay): the step of optimal control."""
        t, S, P = self._syms()
        h, u = ca.MX.sym("h"), ca.MX.sym("u")
        pb = self._blocks(P)
        ul = ca.MX.ones(1, self.nL) * u if self.nL else None
        S_next, F = self._advance(t, S, pb, h, ul, self.states.sym(S, "I"))
        return ca.Function("step_commanded", [S, P, t, h, u], [S_next, F],
                           ["S", "P", "t", "h", "u"], ["S_next", "F"])

    def _advance(self, t, S, pb, h, u_locos, I_next):
        """One step of the splitting (see the module docstring) for given loco commands."""
        st = self.states
        v = st.sym(S, "v")
        slow = self._slow(t, h, S, pb)
        # r0: coupler and body forces at the step start with the current slips; F_rest (all
        # but creep, friction resolved with the creep acting) drives the slip update, and
        # the coupler forces serve stage 1 too (they do not depend on the slips)
        w = st.sym(S, "slip")
        F_ext0, _ = self._creep(w, pb, v)
        r0 = self._vehicle(S, pb, F_ext0, slow, h)
        if self.nL:
            w, _ = self._slip(S, pb, v, r0["F_rest"], u_locos, h)
        mech = S[:self.n_mech]
        F_ext1, _ = self._creep(w, pb, v)
        k1 = self._derivative(self._body(r0, pb, F_ext1, slow, h))

        def f(tt, y):
            return k1 if y is mech else self._mech_rhs(y, w, pb, slow, h)

        if isinstance(self.scheme, schemes.ButcherTableau):
            mech_next = schemes.explicit_rk_step(self.scheme, f, t, mech, h)
        else:  # semi-implicit Euler: velocities and internal states first, then positions
            N = self.N
            rest = mech[N:] + h * k1[N:]
            mech_next = ca.vertcat(mech[:N] + h * rest[:N], rest)
        parts = [mech_next, slow[3].T, slow[4].T, ca.vec(w), I_next]
        if self.pneu is not None:
            Sp = st.sym(S, "pneu")
            parts.append(self.pneu.step(Sp, self.pneu.blocks(pb["pneu"]), t, h))
        return ca.vertcat(*parts), r0["F"]

    @cached_property
    def output(self) -> ca.Function:
        """``output(S, P, t, u_del) -> y`` (recorded every output stride)."""
        t, S, P = self._syms()
        u_del = ca.MX.sym("u_del")
        pb = self._blocks(P)
        st = self.states
        v = st.sym(S, "v")
        slow = self._slow(t, 0, S, pb)
        F_ext, Fl = self._creep(st.sym(S, "slip"), pb, v)
        r = self._vehicle(S, pb, F_ext, slow, 1.0)   # (h only scales the stick force: unused here)
        u, _, v_ref = self._driver(t, S, pb, 0)
        if self.nL:
            _, F_dem = self._slip(S, pb, v, r["F_rest"], self._loco_command(pb, u, u_del), 0)
            F_dem, slip = F_dem.T, ca.vec(st.sym(S, "slip"))
        else:
            F_dem, slip = ca.MX(0, 1), ca.MX(0, 1)
        y = ca.vertcat(r["x"], v, r["delta"], r["F"], slow[5].T, self._p_bp(S, pb),
                       slow[2].T, F_dem, Fl, slip, u, v_ref)
        return ca.Function("output", [S, P, t, u_del], [y], ["S", "P", "t", "u_del"], ["y"])
