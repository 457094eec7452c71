"""Build stage: one train ODE from the structure, as CasADi Functions.

:class:`Model` depends on a :class:`~symtrain.options.Structure` only.  Every number of
a particular train is a runtime input packed by :meth:`Model.pack`, so a population of
trains with the same structure shares one model and one compiled kernel.

Composition.  Per-component SX Functions (vehicle body, coupler classes, locomotive creep
and slip update, driver) are built once and ``map``-ped over their instances inside an MX
graph, so the generated C holds one copy of each law and a loop, whatever the train
length.  Locomotive positions enter through a runtime 0/1 selection matrix ``sel``
(N x n_locos): creep forces are scattered with ``sel @ F`` and speeds gathered with
``sel.T @ v``.

State vector ``S = [x (N), v (N), p_bc (N), coupler states, slip (4 n_locos), I]``.

One step of size ``h`` (Lie splitting, :mod:`symtrain.components.locomotive`):

1. driver command ``u`` from the PID at the step start (zero-order hold); remote
   locomotives take the command of ``delay`` steps earlier (``u_del``, kept by the loop);
2. slips: linearly implicit Euler over ``h`` with the other body forces frozen;
3. everything else: the explicit scheme over ``h`` with the slips frozen;
4. PID integral update (anti-windup).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from . import schemes
from .components._law import Law
from .components.coupler import COUPLERS
from .components.locomotive import N_AXLES, Driver, Locomotive
from .components.vehicle import Vehicle
from .options import Structure


@dataclass(frozen=True)
class Block:
    name: str
    rows: int
    cols: int
    offset: int

    @property
    def size(self) -> int:
        return self.rows * self.cols

    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)


class Layout:
    """Named blocks of a flat vector; matrices are stored column-major (CasADi order)."""

    def __init__(self, blocks: list[tuple[str, int, int]]):
        self.blocks: dict[str, Block] = {}
        off = 0
        for name, r, c in blocks:
            self.blocks[name] = Block(name, r, c, off)
            off += r * c
        self.size = off

    def pack(self, values: dict) -> np.ndarray:
        out = np.zeros(self.size)
        for name, b in self.blocks.items():
            a = np.asarray(values[name], dtype=float)
            if a.size != b.size:
                raise ValueError(f"block {name}: expected {b.rows}x{b.cols}, got shape {a.shape}")
            out[b.slice()] = a.reshape(b.rows, b.cols).ravel(order="F")
        return out

    def unpack(self, vec: np.ndarray, name: str) -> np.ndarray:
        b = self.blocks[name]
        return np.asarray(vec)[..., b.slice()]

    def sym(self, P, name: str):
        b = self.blocks[name]
        return ca.reshape(P[b.offset:b.offset + b.size], b.rows, b.cols)


class Model:
    """Symbolic train model for one structure.

    Parameters
    ----------
    structure : Structure
    """

    def __init__(self, structure: Structure):
        self.structure = st = structure
        self.law = Law(st.smoothing)
        self.scheme = schemes.get(st.scheme)
        N, nL = st.n_vehicles, st.n_locos
        self.N, self.nL, self.nC = N, nL, N - 1
        self.kinds = tuple(sorted(set(st.couplers)))
        self.groups = {k: [i for i, c in enumerate(st.couplers) if c == k] for k in self.kinds}
        blocks = [("x", N, 1), ("v", N, 1), ("p_bc", N, 1)]
        for k in self.kinds:
            ns = len(COUPLERS[k].STATES)
            if ns:
                blocks.append((f"cs_{k}", ns, len(self.groups[k])))
        self.n_mech = sum(r * c for _, r, c in blocks)
        blocks += [("slip", N_AXLES, nL), ("I", 1, 1)]
        self.states = Layout(blocks)
        tc = st.tables
        pblocks = [("veh", len(Vehicle.RUNTIME), N), ("loco", len(Locomotive.RUNTIME), nL),
                   ("sel", N, nL), ("lead", N, 1)]
        pblocks += [(f"cp_{k}", len(COUPLERS[k].RUNTIME), len(self.groups[k])) for k in self.kinds]
        pblocks += [("track", 4 * tc.track, 1), ("brake", 2 * tc.brake_events, 1),
                    ("driver", len(Driver.RUNTIME), 1), ("profile", 3 * tc.profile, 1),
                    ("v_s", 1, 1)]
        self.params = Layout(pblocks)
        self.outputs = Layout([("x", N, 1), ("v", N, 1), ("delta", N - 1, 1), ("F", N - 1, 1),
                               ("p_bc", N, 1), ("F_B", N, 1), ("F_dem", nL, 1),
                               ("F_creep", nL, 1), ("slip", N_AXLES, nL), ("u", 1, 1),
                               ("v_ref", 1, 1)])

    # ---------------------------------------------------------------- components
    @cached_property
    def _fn(self):
        tc, law = self.structure.tables, self.law
        m = {"vehicle": Vehicle.function(law, tc.track, tc.brake_events).map(self.N, "serial"),
             "creep": Locomotive.creep_function(law).map(self.nL, "serial") if self.nL else None,
             "slip": Locomotive.slip_function(law).map(self.nL, "serial") if self.nL else None,
             "driver": Driver.function(law, tc.profile)}
        for k in self.kinds:
            m[k] = COUPLERS[k].function(law).map(len(self.groups[k]), "serial")
        return m

    def _couplers(self, x, v, S, P):
        """Coupler forces F (N-1), deflections and the coupler-state derivatives."""
        veh = self.params.sym(P, "veh")
        L = veh[Vehicle.RUNTIME.index("L"), :].T
        delta = x[:-1] - x[1:] - 0.5 * (L[:-1] + L[1:])
        ddelta = v[:-1] - v[1:]
        parts, sdots = [None] * self.nC, {}
        for k in self.kinds:
            idx = self.groups[k]
            whole = len(idx) == self.nC
            d = delta.T if whole else ca.horzcat(*[delta[i] for i in idx])
            dd = ddelta.T if whole else ca.horzcat(*[ddelta[i] for i in idx])
            ns = len(COUPLERS[k].STATES)
            s = self.states.sym(S, f"cs_{k}") if ns else ca.MX(0, len(idx))
            F, sd = self._fn[k](d, dd, s, self.params.sym(P, f"cp_{k}"))
            if whole:
                parts = [F.T]
            else:
                for j, i in enumerate(idx):
                    parts[i] = F[j]
            if ns:
                sdots[k] = sd
        F = parts[0] if len(parts) == 1 else ca.vertcat(*parts)
        return F, delta, sdots

    def _forces(self, t, S, P):
        """Coupler forces and per-vehicle body forces except creep (no slip dependence)."""
        x, v, pbc = (self.states.sym(S, n) for n in ("x", "v", "p_bc"))
        F, delta, sdots = self._couplers(x, v, S, P)
        z = ca.MX.zeros(1)
        Ff, Fr = ca.vertcat(z, F), ca.vertcat(F, z)
        return x, v, pbc, F, delta, sdots, Ff, Fr

    def _vehicle(self, t, S, P, F_ext):
        x, v, pbc, F, delta, sdots, Ff, Fr = self._forces(t, S, P)
        out = self._fn["vehicle"](x.T, v.T, pbc.T, Ff.T, Fr.T, F_ext.T, self.params.sym(P, "veh"),
                                  t, self.params.sym(P, "v_s"), self.params.sym(P, "track"),
                                  self.params.sym(P, "brake"))
        F_rest, a, pbc_dot, F_B = (o.T for o in out)
        return dict(x=x, v=v, F=F, delta=delta, sdots=sdots, F_rest=F_rest, a=a,
                    pbc_dot=pbc_dot, F_B=F_B)

    def _creep(self, S, P, v):
        if not self.nL:
            return ca.MX.zeros(self.N), ca.MX(0, 1)
        sel = self.params.sym(P, "sel")
        Fl = self._fn["creep"](self.states.sym(S, "slip"), (ca.mtimes(sel.T, v)).T,
                               self.params.sym(P, "loco")).T
        return ca.mtimes(sel, Fl), Fl

    def _mech_rhs(self, t, S, P):
        """Derivative of the mechanical block of S (slips frozen)."""
        v = self.states.sym(S, "v")
        F_ext, _ = self._creep(S, P, v)
        r = self._vehicle(t, S, P, F_ext)
        parts = [r["v"], r["a"], r["pbc_dot"]]
        for k in self.kinds:
            if k in r["sdots"]:
                parts.append(ca.vec(r["sdots"][k]))
        return ca.vertcat(*parts)

    # ---------------------------------------------------------------- Functions
    @cached_property
    def rhs(self) -> ca.Function:
        """``rhs(t, S, P) -> dS/dt`` of the mechanical block, slips frozen (for tests)."""
        t, S, P = self._syms()
        return ca.Function("rhs", [t, S, P], [self._mech_rhs(t, S, P)], ["t", "S", "P"], ["dS"])

    def _syms(self):
        return ca.MX.sym("t"), ca.MX.sym("S", self.states.size), ca.MX.sym("P", self.params.size)

    def _with_mech(self, S, mech):
        return ca.vertcat(mech, S[self.n_mech:])

    @cached_property
    def step(self) -> ca.Function:
        """``step(S, P, t, h, u_del) -> (S_next, u, F)``; F: coupler forces at the step start."""
        t, S, P = self._syms()
        h, u_del = ca.MX.sym("h"), ca.MX.sym("u_del")
        v = self.states.sym(S, "v")
        lead = self.params.sym(P, "lead")
        drv = self._fn["driver"]
        u, I_next, _ = drv(ca.dot(lead, v), t, self.states.sym(S, "I"), h,
                           self.params.sym(P, "driver"), self.params.sym(P, "profile"))
        r0 = self._vehicle(t, S, P, ca.MX.zeros(self.N))
        S1 = S
        if self.nL:
            sel = self.params.sym(P, "sel")
            lp = self.params.sym(P, "loco")
            remote = lp[Locomotive.RUNTIME.index("remote"), :]
            u_l = (1 - remote) * u + remote * u_del
            w_next, _ = self._fn["slip"](self.states.sym(S, "slip"), ca.mtimes(sel.T, v).T,
                                         ca.mtimes(sel.T, r0["F_rest"]).T, u_l, h, lp)
            b = self.states.blocks["slip"]
            S1 = ca.vertcat(S[:b.offset], ca.vec(w_next), S[b.offset + b.size:])
        mech = S1[:self.n_mech]
        f = lambda tt, y: self._mech_rhs(tt, self._with_mech(S1, y), P)  # noqa: E731
        if isinstance(self.scheme, schemes.ButcherTableau):
            mech_next = schemes.explicit_rk_step(self.scheme, f, t, mech, h)
        else:
            d = f(t, mech)
            N = self.N
            rest = mech[N:] + h * d[N:]             # velocities and internal states first
            mech_next = ca.vertcat(mech[:N] + h * rest[:N], rest)
        bI = self.states.blocks["I"]
        S_next = ca.vertcat(mech_next, S1[self.n_mech:bI.offset], I_next)
        return ca.Function("step", [S, P, t, h, u_del], [S_next, u, r0["F"]],
                           ["S", "P", "t", "h", "u_del"], ["S_next", "u", "F"])

    @cached_property
    def output(self) -> ca.Function:
        """``output(S, P, t, u_del) -> y`` (recorded every output stride)."""
        t, S, P = self._syms()
        u_del = ca.MX.sym("u_del")
        v = self.states.sym(S, "v")
        F_ext, Fl = self._creep(S, P, v)
        r = self._vehicle(t, S, P, F_ext)
        u, _, v_ref = self._fn["driver"](ca.dot(self.params.sym(P, "lead"), v), t,
                                         self.states.sym(S, "I"), 0,
                                         self.params.sym(P, "driver"), self.params.sym(P, "profile"))
        if self.nL:
            lp = self.params.sym(P, "loco")
            remote = lp[Locomotive.RUNTIME.index("remote"), :]
            u_l = (1 - remote) * u + remote * u_del
            sel = self.params.sym(P, "sel")
            _, F_dem = self._fn["slip"](self.states.sym(S, "slip"), ca.mtimes(sel.T, v).T,
                                        ca.mtimes(sel.T, r["F_rest"]).T, u_l, 0, lp)
            F_dem = F_dem.T
            slip = ca.vec(self.states.sym(S, "slip"))
        else:
            F_dem, slip = ca.MX(0, 1), ca.MX(0, 1)
        y = ca.vertcat(r["x"], v, r["delta"], r["F"], self.states.sym(S, "p_bc"), r["F_B"],
                       F_dem, Fl, slip, u, v_ref)
        return ca.Function("output", [S, P, t, u_del], [y], ["S", "P", "t", "u_del"], ["y"])
