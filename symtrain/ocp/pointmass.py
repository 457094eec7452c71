"""Energy-optimal control of a point-mass train: an independent reference solver.

The route planner (:mod:`symtrain.ocp.route`) plans on the quasi-static train model and is
corrected by the exact simulator; this module is a separate, deliberately small check of
its optimum.  It uses none of the planner's code (numpy, scipy and CasADi + IPOPT only);
:func:`fit_from_train` reads a symtrain train only through the simulator's output and the
locomotive component's laws.

**Model** (SI throughout: m, s, kg, N, J; the independent variable is the distance ``s``
the train has run, ``0 <= s <= D``):

.. math::

    m\\, \\frac{d}{ds}\\Big(\\frac{v^2}{2}\\Big) = F_{tr} - F_{ed} - F_{fb} - R(v) - G(s),
    \\qquad \\frac{dt}{ds} = \\frac{1}{v},
    \\qquad R(v) = a + b v + c v^2

* ``m`` [kg]: effective mass (rotating masses included);
* ``R`` [N]: Davis resistance; ``G(s)`` [N]: the grade (and curve) force, a piecewise-linear
  table over distance (steps as two knots at one position), held beyond its ends;
* ``0 <= F_tr <= F_max(v)`` traction, ``0 <= F_ed <= B_max(v)`` electrodynamic brake,
  ``0 <= F_fb <= B_free`` (default unbounded) a mechanical brake that returns nothing;
* ``v <= v_max(s)`` (piecewise constant), ``v(0) = v(D) = 0``, ``t(D) = T``.

**Objective**: the energy at the rims, traction minus the share ``eta`` (``recovery``) of the
ED brake's energy that counts as returned,

.. math::

    E = \\int_0^T F_{tr} v\\, dt - \\eta \\int_0^T F_{ed} v\\, dt
      = \\int_0^D F_{tr}\\, ds - \\eta \\int_0^D F_{ed}\\, ds

(linear in the controls: in distance the power integral is a force integral).

**Transcription** (:func:`solve`): ``n`` intervals in distance (:func:`grid`: equal in the
middle, refined geometrically by 1.1 per interval towards both ends down to ``h_min`` = 1 mm);
the speed ``v_k`` and the time ``t_k`` at the nodes; per interval, constant forces (a
bang-bang switch then falls between nodes as one interval with an intermediate value): the
locomotives' net rim force ``u_k`` (traction ``u^+``, ED brake ``u^-``), the epigraph
``w_k >= max(0, -u_k)`` of the ED brake, and the free brake ``F_fb,k``.  The kinetic
energy per unit mass ``e = v^2/2`` changes by the trapezoidal rule,

.. math::

    m \\frac{v_{k+1}^2 - v_k^2}{2} = h_k \\Big(u_k - F_{fb,k}
        - \\frac{R(v_k) + R(v_{k+1})}{2} - \\bar G_k\\Big)

(:math:`\\bar G_k`: the exact mean of the grade table over the interval), and the time by
the exact time of a constant-acceleration interval (``e`` linear in ``s``), written without
a division:

.. math:: (t_{k+1} - t_k)\\,(v_k + v_{k+1}) = 2 h_k
          \\qquad \\Big(= \\int_{s_k}^{s_{k+1}} \\frac{ds}{\\sqrt{2 e(s)}}\\,(v_k + v_{k+1})\\Big),
          \\qquad t_0 = 0,\\; t_n = T.

The objective :math:`\\sum_k h_k (u_k + (1 - \\eta) w_k)` is the energy
(:math:`u^+ - \\eta u^- = u + (1 - \\eta) u^-`): one force variable for traction and ED
brake, so the two at once is no flat direction of the objective at :math:`\\eta = 1` (with
separate traction and ED variables IPOPT cycled there).  ``-B_max <= u_k <= F_max`` with
each curve's mean over the interval's two nodes, ``v_k <=`` the least speed limit on the
intervals next to node ``k`` (``v`` is monotone within a constant-acceleration interval, so
its maximum is at a node).  In the NLP the curves' corners (the power limit, the ED fade,
the starting resistance) are rounded over at most 0.01 m/s (a node on a corner made IPOPT
cycle); results are evaluated on the exact curves.

**The singular ends.**  ``dt/ds = 1/v`` is infinite at ``v = 0``.  The speed ``v`` (not
``e``) is the decision variable and the clock constraint above has no division: the first
and the last interval (``v_0 = 0`` resp. ``v_n = 0``) take ``2 h / v_1`` resp.
``2 h / v_{n-1}``, which is *exact* for constant acceleration from (to) rest,
``v = sqrt(2 a s)`` — no speed offset, no analytic end segment.  What is not exact is a
switch inside an end interval: with equal 5 m intervals the closed form's braking at
0.16 m/s in its last 7 cm (a hold case of ``tests/test_pointmass.py``) took 805.6 s on the
grid instead of 800 s (an error ~ sqrt(h): the time per metre near rest) and the optimum
came out 0.017 % high with a different structure; the refined ends (1 mm) remove that:
against the closed form the energy is within 0.001 % at ``n = 1000``
(``tests/test_pointmass.py``), and n = 750 / 1500 / 3000 agree to 1e-5 on the fitted trains.
Elsewhere the scheme is second order in ``h`` on smooth arcs and first order at a switch.

Solved by IPOPT with the exact Hessian (CasADi SX, adaptive barrier).  A small price
``eps`` (1e-6 of the objective's scale) per newton-metre of ED brake ``w`` and twice that
of free brake breaks the remaining tie (ED against free brake at ``eta = 0``); the reported
energies leave it out.

**Closed form** (:func:`closed_form_level`, the check of the solver): level track,
``R = a + b v``, constant ``F_max = F`` and brake ``B``, ``eta = 0``, no speed limit.  The
minimum principle in time with :math:`H = u^+ v + p_s v + p_v (u - R(v))/m` and
:math:`\\theta = -p_v/(m v)` gives: full traction if :math:`\\theta > 1`, speed hold if
:math:`\\theta = 1`, coast if :math:`0 < \\theta < 1`, full brake if :math:`\\theta < 0`.
``H`` is constant (autonomous, fixed ``T``), :math:`p_s = -\\alpha` is constant, so on a
coast :math:`\\theta(v) = (h_0 + \\alpha v) / (v R(v))`.  On a hold at ``V``,
:math:`\\dot p_v = 0` gives :math:`\\alpha = R(V) + V R'(V)`, and ``H`` there gives
:math:`h_0 = -V^2 R'(V)`; the coast ends (``theta = 0``) at the braking speed

.. math:: W = \\frac{V^2 R'(V)}{R(V) + V R'(V)} = \\frac{b V^2}{a + 2 b V}.

With constant applied force ``u`` (``F``, 0 or ``-B``), :math:`m \\dot v = b (w - v)`,
:math:`w = (u - a)/b`, from ``v0`` to ``v1``:

.. math:: t = \\frac{m}{b} \\ln\\frac{w - v_0}{w - v_1}, \\qquad
          s = \\frac{m}{b}\\Big(w \\ln\\frac{w - v_0}{w - v_1} - (v_1 - v_0)\\Big)

(``b = 0``: the constant-acceleration limits).  If time allows, full traction to ``V``, hold
``V`` for ``L_h``, coast to ``W(V)``, full brake to rest: ``L_h = D - s_{MA} - s_C - s_{MB} >= 0``
and ``T(V) = t_{MA} + L_h/V + t_C + t_{MB}`` (one equation in ``V``, brentq).  If the hold
would be negative (``T`` shorter than ``T(V*)``, ``L_h(V*) = 0``), no hold: full traction to
``V_1``, coast to ``W``, brake; ``h_0`` and ``alpha`` then follow from ``theta(V_1) = 1``,
``theta(W) = 0`` for any ``W``, and ``V_1``, ``W`` solve the distance and the time equations
(nested brentq).  Energy: ``F s_MA + (a + b V) L_h``.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.optimize import brentq

G_STD = 9.80665          # [m/s^2]
REGIMES = ("max_traction", "cruise", "coast", "ed_brake", "free_brake")


# ------------------------------------------------------------------------------ tables
def _soft_ramp(x, d):
    """max(x, 0) rounded over ``d``: 0.5 (x + sqrt(x^2 + d^2)), d/2 at x = 0, within
    d^2 / (4 |x|) of max(x, 0) away from it."""
    return 0.5 * (x + ca.sqrt(x * x + d * d))


class Curve:
    """A force curve of speed, ``F(v)`` [N] for ``v`` [m/s]: linear between the knots
    ``(speeds[i], forces[i])`` (increasing speeds), held beyond the first and the last.
    Called with numbers (numpy) or a CasADi expression alike."""

    ROUND = 0.25      # the corners' rounding in the NLP, per the least knot spacing

    def __init__(self, speeds, forces):
        v = np.asarray(speeds, dtype=float).ravel()
        f = np.asarray(forces, dtype=float).ravel()
        if v.size != f.size or v.size == 0 or np.any(np.diff(v) <= 0):
            raise ValueError("a curve needs increasing speeds, one force each")
        # the knots where the slope changes (collinear ones add nothing to the expression)
        keep = [0]
        for i in range(1, v.size - 1):
            s0 = (f[i] - f[keep[-1]]) / (v[i] - v[keep[-1]])
            s1 = (f[i + 1] - f[i]) / (v[i + 1] - v[i])
            if abs(s1 - s0) > 1e-9 * max(1.0, abs(s0), abs(s1)):
                keep.append(i)
        if v.size > 1:
            keep.append(v.size - 1)
        self.v, self.F = v[keep], f[keep]

    @classmethod
    def constant(cls, force: float) -> "Curve":
        return cls([0.0], [force])

    @classmethod
    def power_limited(cls, F0: float, P: float, v_top: float = 40.0, ratio: float = 1.03) -> "Curve":
        """``min(F0, P/v)``, the hyperbola tabulated at speeds a factor ``ratio`` apart
        (relative interpolation error about (ratio - 1)^2 / 4) up to ``v_top``."""
        vc = P / F0
        if vc >= v_top:
            return cls.constant(F0)
        vs = [0.0, vc]
        while vs[-1] < v_top:
            vs.append(min(vs[-1] * ratio, v_top))
        vs = np.array(vs)
        return cls(vs, np.minimum(F0, P / np.maximum(vs, 1e-9)))

    @classmethod
    def sampled(cls, speeds, forces, tol: float = 50.0) -> "Curve":
        """The fewest of the samples whose linear interpolation stays within ``tol`` [N]
        of every sample (Douglas-Peucker on the force)."""
        v, f = np.asarray(speeds, dtype=float), np.asarray(forces, dtype=float)
        keep, stack = {0, v.size - 1}, [(0, v.size - 1)]
        while stack:
            i, j = stack.pop()
            if j - i < 2:
                continue
            mid = np.arange(i + 1, j)
            err = np.abs(f[mid] - (f[i] + (f[j] - f[i]) * (v[mid] - v[i]) / (v[j] - v[i])))
            k = int(np.argmax(err))
            if err[k] > tol:
                keep.add(int(mid[k]))
                stack += [(i, int(mid[k])), (int(mid[k]), j)]
        idx = sorted(keep)
        return cls(v[idx], f[idx])

    @property
    def peak(self) -> float:
        return float(np.max(self.F))

    def upto(self, v_top: float) -> "Curve":
        """The same curve on ``[0, v_top]`` (its value at ``v_top`` held beyond): fewer
        knots in the NLP where the speed is bounded."""
        if not np.isfinite(v_top) or v_top >= self.v[-1]:
            return self
        keep = self.v < v_top
        return Curve(np.append(self.v[keep], v_top), np.append(self.F[keep], self(v_top)))

    def __call__(self, v):
        """``F(v)``; for a CasADi ``v`` with every corner rounded over :attr:`ROUND` of the
        knot spacing (at most 0.01 m/s), so that IPOPT sees a smooth constraint (a node
        sitting on a corner made it cycle)."""
        if isinstance(v, (ca.SX, ca.MX, ca.DM)):
            out = 0 * v + self.F[0]
            if self.v.size < 2:
                return out
            dv = np.diff(self.v)
            d = min(0.01, self.ROUND * float(dv.min()))
            for i in range(self.v.size - 1):
                clip = _soft_ramp(v - self.v[i], d) - _soft_ramp(v - self.v[i + 1], d)
                out = out + (self.F[i + 1] - self.F[i]) / dv[i] * clip
            return out
        return np.interp(v, self.v, self.F)


def as_curve(x) -> Curve:
    """A number (constant force), a :class:`Curve`, or ``((v, F), ...)`` knots."""
    if isinstance(x, Curve):
        return x
    if np.ndim(x) == 0:
        return Curve.constant(float(x))
    a = np.asarray(x, dtype=float)
    return Curve(a[:, 0], a[:, 1])


def steps(sections) -> tuple:
    """Piecewise-constant ``((s_from, value), ...)`` as the knots of a piecewise-linear
    table (a step: two knots at one position)."""
    sec = sorted(sections)
    out = []
    for k, (s0, val) in enumerate(sec):
        if k:
            out.append((s0, sec[k - 1][1]))
        out.append((s0, val))
    return tuple((float(a), float(b)) for a, b in out)


def _pwl_cumulative(xs, ys, x):
    """``int_{xs[0]}^x`` of the piecewise-linear table (duplicate knots: a jump), held
    beyond its ends; ``x`` an array."""
    xs, ys, x = np.asarray(xs, float), np.asarray(ys, float), np.asarray(x, float)
    seg = np.diff(xs) * 0.5 * (ys[1:] + ys[:-1])
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    j = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, xs.size - 1)
    x0, y0 = xs[j], ys[j]
    nxt = np.minimum(j + 1, xs.size - 1)
    dx = xs[nxt] - x0
    slope = np.where(dx > 0, (ys[nxt] - y0) / np.where(dx > 0, dx, 1.0), 0.0)
    d = x - x0
    inside = (x >= xs[0]) & (j < xs.size - 1)
    part = np.where(inside, y0 * d + 0.5 * slope * d * d, y0 * d)   # before the first / after the last: held
    return cum[j] + part


def _interval_means(table, s):
    """Mean of the piecewise-linear ``table`` ((s, G), ...) over each interval of ``s``."""
    if not table:
        return np.zeros(len(s) - 1)
    a = np.asarray(table, dtype=float)
    I = _pwl_cumulative(a[:, 0], a[:, 1], s)
    return np.diff(I) / np.diff(s)


def _interval_limits(sections, s):
    """Least speed limit of the piecewise-constant ``sections`` on each open interval of ``s``."""
    n = len(s) - 1
    if not sections:
        return np.full(n, np.inf)
    sec = sorted(sections)
    starts = np.array([a for a, _ in sec])
    vals = np.array([v for _, v in sec])
    ends = np.concatenate([starts[1:], [np.inf]])
    starts = starts.copy()
    starts[0] = -np.inf
    out = np.full(n, np.inf)
    for a, b, v in zip(starts, ends, vals):
        hit = (s[:-1] < b) & (s[1:] > a)
        out[hit] = np.minimum(out[hit], v)
    return out


# ------------------------------------------------------------------------------ problem
@dataclass(frozen=True)
class PointMassProblem:
    """Least rim energy from rest to rest over ``distance`` [m] in ``time`` [s] (module
    docstring).  ``mass`` [kg] effective; ``davis`` (a [N], b [N s/m], c [N s^2/m^2]);
    ``traction``, ``ed_brake``: the largest forces F_max(v), B_max(v) [N] (a number, a
    :class:`Curve` or ``((v, F), ...)``); ``recovery``: eta in [0, 1]; ``free_brake``: bound
    of the mechanical brake [N] (inf: unbounded; 0: none); ``grade``: ((s, G [N]), ...)
    piecewise linear, + uphill (:func:`steps` for a piecewise-constant one; empty: level);
    ``speed_limit``: ((s_from, v_max [m/s]), ...), the first also before its start;
    ``start_resistance``: (R0 [N], v_s [m/s]), an extra ``R0 (1 - v/v_s)^+`` in ``R`` (off by
    default: the model of the module docstring is Davis alone); ``windows``: ((s [m], t_earliest
    [s], t_latest [s]), ...): the train passes ``s`` between the two times (a node of the grid
    is put at ``s`` and its time bounded)."""

    mass: float
    distance: float
    time: float
    davis: tuple = (0.0, 0.0, 0.0)
    traction: object = 0.0
    ed_brake: object = 0.0
    recovery: float = 0.0
    free_brake: float = math.inf
    grade: tuple = ()
    speed_limit: tuple = ()
    start_resistance: tuple = (0.0, 1.0)
    windows: tuple = ()

    def __post_init__(self):
        if not (self.mass > 0 and self.distance > 0 and self.time > 0):
            raise ValueError("mass, distance and time must be positive")
        if not 0.0 <= self.recovery <= 1.0:
            raise ValueError("recovery must be in [0, 1]")
        if self.free_brake < 0:
            raise ValueError("free_brake must be >= 0")
        object.__setattr__(self, "traction", as_curve(self.traction))
        object.__setattr__(self, "ed_brake", as_curve(self.ed_brake))
        object.__setattr__(self, "davis", tuple(float(x) for x in self.davis))
        object.__setattr__(self, "grade", tuple(tuple(map(float, p)) for p in self.grade))
        object.__setattr__(self, "speed_limit", tuple(tuple(map(float, p)) for p in self.speed_limit))
        object.__setattr__(self, "windows", tuple(tuple(map(float, w)) for w in self.windows))
        for x, lo, hi in self.windows:
            if not (0 < x < self.distance and 0 <= lo <= hi <= self.time):
                raise ValueError("a window needs 0 < position < distance and 0 <= earliest <= latest <= time")

    def resistance(self, v):
        """``R(v)`` [N]: Davis, plus the starting resistance if one is given."""
        a, b, c = self.davis
        R0, vs = self.start_resistance
        if R0 == 0.0:
            return a + b * v + c * v * v
        if isinstance(v, (ca.SX, ca.MX, ca.DM)):       # its corner rounded over 0.01 m/s
            return a + b * v + c * v * v + R0 / vs * _soft_ramp(vs - v, 0.01)
        return a + b * v + c * v * v + R0 * np.maximum(1.0 - v / vs, 0.0)


@dataclass
class PointMassSolution:
    problem: PointMassProblem
    s: np.ndarray            # (n + 1,) [m] nodes
    v: np.ndarray            # (n + 1,) [m/s]
    t: np.ndarray            # (n + 1,) [s]
    traction: np.ndarray     # (n,) [N] per interval
    ed_brake: np.ndarray     # (n,) [N]
    free_brake: np.ndarray   # (n,) [N]
    regime: np.ndarray       # (n,) index into REGIMES
    energy: float            # [J] traction - recovery x ED
    energy_traction: float   # [J]
    energy_ed: float         # [J] the ED brake's, positive
    energy_free: float       # [J] the free brake's, positive
    energy_resistance: float  # [J] work of R and G (traction - ED - free, the run being rest to rest)
    success: bool
    status: str
    iterations: int
    solve_seconds: float
    build_seconds: float
    fractions_distance: dict = field(default_factory=dict)
    fractions_time: dict = field(default_factory=dict)

    @property
    def speed_kmh(self) -> np.ndarray:
        return 3.6 * self.v

    def segments(self) -> list:
        """Runs of one regime: dicts with regime, s0, s1 [m], t0, t1 [s], v0, v1 [m/s]."""
        out, r = [], self.regime
        k0 = 0
        for k in range(1, len(r) + 1):
            if k == len(r) or r[k] != r[k0]:
                out.append({"regime": REGIMES[r[k0]], "s0": self.s[k0], "s1": self.s[k], "t0": self.t[k0],
                            "t1": self.t[k], "v0": self.v[k0], "v1": self.v[k]})
                k0 = k
        return out

    def structure(self, min_fraction: float = 0.005) -> str:
        """The sequence of regimes (runs shorter than ``min_fraction`` of the distance
        and of the time left out), e.g. ``max_traction > coast > ed_brake``."""
        D, T = self.s[-1], self.t[-1]
        seq = []
        for g in self.segments():
            if (g["s1"] - g["s0"]) / D < min_fraction and (g["t1"] - g["t0"]) / T < min_fraction:
                continue
            if not seq or seq[-1] != g["regime"]:
                seq.append(g["regime"])
        return " > ".join(seq)

    def summary(self) -> dict:
        return {"energy_MJ": self.energy / 1e6, "traction_MJ": self.energy_traction / 1e6,
                "ed_MJ": self.energy_ed / 1e6, "free_MJ": self.energy_free / 1e6,
                "v_max_kmh": float(self.v.max() * 3.6), "time_s": float(self.t[-1]),
                "structure": self.structure(),
                "distance_fractions": {k: round(v, 4) for k, v in self.fractions_distance.items()},
                "time_fractions": {k: round(v, 4) for k, v in self.fractions_time.items()},
                "status": self.status, "iterations": self.iterations, "solve_s": round(self.solve_seconds, 3)}


def _guess(p: PointMassProblem, s, v_lim_node):
    """A trapezoid: accelerate and brake at ``acc``, cruise at the speed that makes the
    time, below the speed limits."""
    D, T, m = p.distance, p.time, p.mass
    acc = min(0.5 * max(p.traction(0.0), 1.0) / m, 0.3)
    disc = (acc * T) ** 2 - 4 * acc * D
    V = (acc * T - math.sqrt(disc)) / 2 if disc > 0 else 0.5 * acc * T
    v = np.minimum.reduce([np.full_like(s, V), np.sqrt(2 * acc * s), np.sqrt(2 * acc * (D - s)),
                           0.98 * v_lim_node])
    return np.maximum(v, 0.0)


def grid(D: float, n: int, h_min: float = 1e-3, ratio: float = 1.1) -> np.ndarray:
    """``n + 1`` nodes on ``[0, D]``: equal intervals in the middle, refined geometrically
    (by ``ratio`` per interval) towards both ends down to ``h_min`` [m] (``h_min <= 0``:
    equal intervals throughout)."""
    if h_min <= 0 or h_min * n >= D:
        return np.linspace(0.0, D, n + 1)
    hu = D / n
    for _ in range(50):
        g = []
        while h_min * ratio ** len(g) < hu and 2 * (len(g) + 1) < n:
            g.append(h_min * ratio ** len(g))
        rest = D - 2 * sum(g)
        hu_new = rest / (n - 2 * len(g))
        if abs(hu_new - hu) < 1e-12 * D:
            break
        hu = hu_new
    h = np.concatenate([g, np.full(n - 2 * len(g), hu_new), g[::-1]])
    s = np.concatenate([[0.0], np.cumsum(h)])
    s[-1] = D
    return s


def solve(problem: PointMassProblem, n: int = 1500, eps: float = 1e-6, tol: float = 1e-9,
          max_iter: int = 3000, print_level: int = 0, guess=None, h_min: float = 1e-3,
          mu_strategy: str = "adaptive") -> PointMassSolution:
    """The direct transcription of the module docstring on ``n`` intervals (:func:`grid`:
    refined towards both ends down to ``h_min`` m), IPOPT.  ``guess``: a speed profile
    ``v(s)`` (a callable of the node positions [m] -> [m/s]); default a trapezoid."""
    t_build = time.perf_counter()
    p = problem
    D, T, m, eta = p.distance, p.time, p.mass, p.recovery
    s = grid(D, n, h_min)
    if p.windows:       # a node at each window's position (neighbours closer than 1 m dropped)
        at = np.array([w[0] for w in p.windows])
        keep = np.min(np.abs(s[:, None] - at[None, :]), axis=1) >= 1.0
        keep[0] = keep[-1] = True
        s = np.union1d(s[keep], at)
        n = len(s) - 1
    h = np.diff(s)
    Gbar = _interval_means(p.grade, s)
    lim_int = _interval_limits(p.speed_limit, s)
    lim_node = np.minimum(np.concatenate([[np.inf], lim_int]), np.concatenate([lim_int, [np.inf]]))
    Fs = max(p.traction.peak, p.ed_brake.peak, 0.05 * m, 1.0)      # [N] force scale
    # no speed above what the largest traction could give over the whole distance (v^2 / 2 <=
    # F_peak D / m): a bound that never binds, and the curves are needed only up to it
    v_top = min(float(np.max(lim_node[np.isfinite(lim_node)], initial=0.0)) or np.inf,
                math.sqrt(2 * p.traction.peak * D / m))
    lim_node = np.minimum(lim_node, v_top)
    trac_c, ed_c = p.traction.upto(v_top), p.ed_brake.upto(v_top)
    Vs = max(2 * D / T, 1.0)                                       # [m/s] speed scale
    V = ca.SX.sym("v", n + 1)
    Tn = ca.SX.sym("t", n + 1)           # time at the nodes, per T
    # per interval, per Fs: the locomotives' net rim force u (traction > 0, ED brake < 0),
    # w >= max(0, -u) (the ED brake's force, the epigraph of u^-) and the free brake
    U = ca.SX.sym("u", 3, n)
    v = Vs * V
    fm, fw, ffb = Fs * U[0, :].T, Fs * U[1, :].T, Fs * U[2, :].T
    R = p.resistance(v)
    Fmax_n, Bmax_n = trac_c(v), ed_c(v)
    va, vb = v[:-1], v[1:]
    hd = ca.DM(h)
    dyn = (0.5 * m * (vb * vb - va * va) - hd * (fm - ffb - 0.5 * (R[:-1] + R[1:]) - ca.DM(Gbar))) / (
        ca.DM(np.maximum(h, D / n)) * Fs)
    # the time of each interval, written without a division (v = 0 at both ends)
    clock = (T * (Tn[1:] - Tn[:-1]) * (va + vb) - 2 * hd) / (2 * hd)
    g_tr = (fm - 0.5 * (Fmax_n[:-1] + Fmax_n[1:])) / Fs
    g_ed = (-fm - 0.5 * (Bmax_n[:-1] + Bmax_n[1:])) / Fs
    g_w = (-fm - fw) / Fs
    # u^+ - eta u^- = u + (1 - eta) u^-: one force variable, so traction and ED brake at once
    # is not a flat direction of the objective at eta = 1
    f = ca.sum1(hd * (fm + (1 - eta) * fw + eps * (fw + 2 * ffb))) / (Fs * D)
    x = ca.vertcat(V, Tn, ca.vec(U))
    g = ca.vertcat(dyn, clock, g_tr, g_ed, g_w)
    lbg = np.concatenate([np.zeros(2 * n), np.full(3 * n, -np.inf)])
    ubg = np.zeros(5 * n)
    v_lo = np.full(n + 1, 1e-4)
    v_hi = np.where(np.isfinite(lim_node), lim_node, 1e3) / Vs
    v_lo[0] = v_lo[-1] = v_hi[0] = v_hi[-1] = 0.0
    fb_hi = p.free_brake / Fs if math.isfinite(p.free_brake) else np.inf
    u_lo = np.vstack([np.full(n, -np.inf), np.zeros(n), np.zeros(n)])
    u_hi = np.vstack([np.full(n, np.inf), np.full(n, np.inf), np.full(n, fb_hi)])
    t_lo, t_hi = np.zeros(n + 1), np.ones(n + 1)
    t_hi[0] = 0.0
    t_lo[-1] = 1.0
    for x_w, lo, hi in p.windows:
        k = int(np.argmin(np.abs(s - x_w)))
        t_lo[k], t_hi[k] = lo / T, hi / T
    lbx = np.concatenate([v_lo, t_lo, u_lo.ravel(order="F")])
    ubx = np.concatenate([v_hi, t_hi, u_hi.ravel(order="F")])
    # the guess: a trapezoid (or the given profile), the forces that make it
    vg = _guess(p, s, lim_node) if guess is None else np.minimum(np.maximum(guess(s), 0.0), lim_node)
    vg[0] = vg[-1] = 0.0
    net = 0.5 * m * (vg[1:] ** 2 - vg[:-1] ** 2) / h + 0.5 * (p.resistance(vg[:-1]) + p.resistance(vg[1:])) + Gbar
    ug = np.vstack([np.maximum(net, 0.0), np.full(n, 1e-3 * Fs), np.maximum(-net, 0.0)]) / Fs
    dtg = 2 * h / np.maximum(vg[:-1] + vg[1:], 1e-3)
    tg = np.concatenate([[0.0], np.cumsum(dtg)])
    x0 = np.concatenate([vg / Vs, tg / tg[-1], ug.ravel(order="F")])
    solver = ca.nlpsol("pointmass", "ipopt", {"x": x, "f": f, "g": g},
                       {"print_time": False,
                        "ipopt": {"print_level": print_level, "sb": "yes", "tol": tol, "max_iter": max_iter,
                                  "mu_strategy": mu_strategy, "acceptable_tol": 1e-7}})
    build = time.perf_counter() - t_build
    t0 = time.perf_counter()
    r = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t0
    st = solver.stats()
    xo = np.array(r["x"]).ravel()
    vo = Vs * xo[:n + 1]
    uo = Fs * xo[2 * n + 2:].reshape(3, n, order="F")
    uo = np.vstack([np.maximum(uo[0], 0.0), np.maximum(-uo[0], 0.0), np.maximum(uo[2], 0.0)])
    vo = np.maximum(vo, 0.0)
    vo[0] = vo[-1] = 0.0
    dt = 2 * h / np.maximum(vo[:-1] + vo[1:], 1e-12)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    E_tr, E_ed, E_fb = (float(np.sum(h * uo[i])) for i in range(3))
    # the regimes, per interval
    Fm = 0.5 * (p.traction(vo[:-1]) + p.traction(vo[1:]))
    tiny = 1e-3 * Fs
    reg = np.full(n, REGIMES.index("coast"))
    tr = uo[0] > tiny
    reg[tr & (uo[0] >= 0.99 * Fm)] = REGIMES.index("max_traction")
    reg[tr & (uo[0] < 0.99 * Fm)] = REGIMES.index("cruise")
    ed = (uo[1] > tiny) & ~tr
    reg[ed] = REGIMES.index("ed_brake")
    fb = (uo[2] > tiny) & ~tr & (uo[2] >= uo[1])
    reg[fb] = REGIMES.index("free_brake")
    frac_s = {k: float(np.sum(h[reg == i])) / D for i, k in enumerate(REGIMES)}
    frac_t = {k: float(np.sum(dt[reg == i])) / t[-1] for i, k in enumerate(REGIMES)}
    return PointMassSolution(p, s, vo, t, uo[0], uo[1], uo[2], reg, E_tr - eta * E_ed, E_tr, E_ed, E_fb,
                             E_tr - E_ed - E_fb, bool(st.get("success", False)), str(st.get("return_status")),
                             int(st.get("iter_count", -1)), wall, build, frac_s, frac_t)


# ------------------------------------------------------------------------------ closed form
def _log_ratio(v0, v1, w):
    """ln((w - v0) / (w - v1)) without cancellation."""
    return math.log1p((v1 - v0) / (w - v1))


def _log1p_minus_x(x):
    """ln(1 + x) - x, also for small x."""
    if abs(x) < 1e-4:
        return -x * x / 2 + x ** 3 / 3 - x ** 4 / 4
    return math.log1p(x) - x


def level_segment(m, a, b, u, v0, v1):
    """(time [s], distance [m]) from ``v0`` to ``v1`` under the constant applied force ``u``
    [N] against ``a + b v``: :math:`m \\dot v = u - a - b v` (module docstring)."""
    if v0 == v1:
        return 0.0, 0.0
    if b == 0.0:
        acc = (u - a) / m
        return (v1 - v0) / acc, (v1 * v1 - v0 * v0) / (2 * acc)
    w = (u - a) / b
    x = (v1 - v0) / (w - v1)
    if not x > -1:
        raise ValueError(f"{v1:g} m/s is not reached from {v0:g} m/s with {u:g} N")
    L = math.log1p(x)
    # w ln(1 + x) - (v1 - v0) = w (ln(1 + x) - x) + x v1
    return m / b * L, m / b * (w * _log1p_minus_x(x) + x * v1)


def closed_form_level(m: float, a: float, b: float, F: float, B: float, D: float, T: float) -> dict:
    """The energy-optimal run of the point mass on level track, ``R = a + b v``, traction
    ``F`` and brake ``B`` [N] constant, no recovery, no speed limit (module docstring):
    ``structure`` ("MA-H-C-MB" or "MA-C-MB"), the peak or holding speed ``V`` and the
    braking speed ``W`` [m/s], the switching points ``s_ma`` (end of full traction),
    ``s_hold`` (end of the hold), ``s_brake`` (start of full braking) [m] with their times,
    and ``energy`` [J]."""
    if B <= 0 or F <= a:
        raise ValueError("need F > a and B > 0")
    seg = lambda u, v0, v1: level_segment(m, a, b, u, v0, v1)  # noqa: E731
    v_inf = (F - a) / b if b > 0 else math.inf

    def W_of(V):
        return b * V * V / (a + 2 * b * V)

    def hold_parts(V):
        t1, s1 = seg(F, 0.0, V)
        W = W_of(V)
        t3, s3 = seg(0.0, V, W)
        t4, s4 = seg(-B, W, 0.0)
        return t1, s1, W, t3, s3, t4, s4

    def hold_length(V):
        _, s1, _, _, s3, _, s4 = hold_parts(V)
        return D - s1 - s3 - s4

    def mamb_excess(V):                     # full traction to V then full brake: distance - D
        return seg(F, 0.0, V)[1] + seg(-B, V, 0.0)[1] - D

    V_top = min(0.999999 * v_inf, 1e3)
    if mamb_excess(V_top) < 0:
        raise ValueError("the distance is beyond the speeds full traction reaches")
    V_mamb = brentq(mamb_excess, 1e-9, V_top, xtol=1e-13, rtol=1e-14)
    t_min = seg(F, 0.0, V_mamb)[0] + seg(-B, V_mamb, 0.0)[0]
    if T < t_min:
        raise ValueError(f"T = {T:g} s is below the least time {t_min:g} s")
    V_star = brentq(hold_length, 1e-9, V_mamb, xtol=1e-13, rtol=1e-14)

    def T_hold(V):
        t1, s1, W, t3, s3, t4, s4 = hold_parts(V)
        return t1 + (D - s1 - s3 - s4) / V + t3 + t4

    if T >= T_hold(V_star):
        V = brentq(lambda V: T_hold(V) - T, 1e-6, V_star, xtol=1e-13, rtol=1e-14)
        t1, s1, W, t3, s3, t4, s4 = hold_parts(V)
        Lh = D - s1 - s3 - s4
        th = Lh / V
        return {"structure": "MA-H-C-MB", "V": V, "W": W, "hold_length": Lh,
                "s_ma": s1, "s_hold": s1 + Lh, "s_brake": s1 + Lh + s3,
                "t_ma": t1, "t_hold": t1 + th, "t_brake": t1 + th + t3, "T": t1 + th + t3 + t4,
                "energy": F * s1 + (a + b * V) * Lh}

    def W_for(V1):                            # the braking speed that makes the distance
        s1 = seg(F, 0.0, V1)[1]

        def excess(W):
            return s1 + seg(0.0, V1, W)[1] + seg(-B, W, 0.0)[1] - D
        if excess(V1) >= 0:                   # (rounding at V1 = V_mamb)
            return V1
        if excess(0.0) <= 0:
            return 0.0
        return brentq(excess, 0.0, V1, xtol=1e-13, rtol=1e-14)

    def T_nohold(V1):
        W = W_for(V1)
        return seg(F, 0.0, V1)[0] + seg(0.0, V1, W)[0] + seg(-B, W, 0.0)[0]

    if abs(T - t_min) < 1e-9 * T:
        V1 = V_mamb
    else:
        V1 = brentq(lambda V1: T_nohold(V1) - T, V_star, V_mamb, xtol=1e-13, rtol=1e-14)
    W = W_for(V1)
    t1, s1 = seg(F, 0.0, V1)
    t3, s3 = seg(0.0, V1, W)
    t4, _ = seg(-B, W, 0.0)
    return {"structure": "MA-C-MB", "V": V1, "W": W, "hold_length": 0.0,
            "s_ma": s1, "s_hold": s1, "s_brake": s1 + s3, "t_ma": t1, "t_hold": t1, "t_brake": t1 + t3,
            "T": t1 + t3 + t4, "energy": F * s1}


# ------------------------------------------------------------------------------ symtrain trains
@dataclass(frozen=True)
class FittedTrain:
    """A symtrain train as a point mass, measured on the simulator (:func:`fit_from_train`).

    ``mass`` [kg] effective; ``davis`` (a, b, c) [N, N s/m, N s^2/m^2]; ``traction``: the
    locomotives' summed tractive-effort curve capped by their adhesion limit, ``demand``
    the curve alone, ``adhesion`` the limit (the Polach peak); ``ed_brake`` the summed ED
    curve (its fade included) [N]; ``length`` [m]; ``vehicles``: (mass [kg], length [m],
    head-to-centre offset [m]) per vehicle (the grade force); ``diagnostics``: the fit's
    residuals, the runs, the mass from the train data."""

    mass: float
    davis: tuple
    traction: Curve
    ed_brake: Curve
    demand: Curve
    adhesion: Curve
    length: float
    vehicles: tuple
    diagnostics: dict
    start_resistance: tuple = (0.0, 1.0)

    def problem(self, distance: float, time: float, recovery: float = 0.0, free_brake: float = math.inf,
                grade=(), speed_limit=(), start_resistance: bool = False, windows=()) -> PointMassProblem:
        """The point-mass problem of this train; ``start_resistance``: with the fitted
        starting resistance in ``R`` (off: Davis alone)."""
        return PointMassProblem(mass=self.mass, distance=distance, time=time, davis=self.davis,
                                traction=self.traction, ed_brake=self.ed_brake, recovery=recovery,
                                free_brake=free_brake, grade=grade, speed_limit=speed_limit,
                                start_resistance=self.start_resistance if start_resistance else (0.0, 1.0),
                                windows=windows)


def _level(train, speed: float, command: float, duration: float, output_step: float):
    """The train on level straight track without speed limits, from ``speed`` [m/s], under
    the constant command ``command`` (no driver), for ``duration`` s."""
    from symtrain.input.config import table_capacity
    from symtrain.input.train import Track
    track = Track(head_position=train.track.head_position)
    man = dataclasses.replace(train.manoeuvre, name="fit", initial_speed=float(speed), pid=False, settle=0.0,
                              profile=((0.0, 0.0, float(command)),), brake_events=(), emergency=False)
    sim = dataclasses.replace(train.simulation, duration=float(duration), output_step=output_step,
                              stop_when_stopped=False, outputs=())
    return dataclasses.replace(train, track=track, manoeuvre=man, simulation=sim, tables=table_capacity(track, man))


def fit_from_train(train, catalogue, v_low: float = 2.0, v_high: float = 30.0, settle: float = 10.0,
                   output_step: float = 0.5) -> FittedTrain:
    """The point mass of a symtrain ``train`` from three runs of its compiled simulator on
    level straight track without a driver (constant command): a **coast-down** from
    ``v_high``, **full traction** from rest to ``v_high`` and **full ED braking** from
    ``v_high``.  From every record with ``v_low <= v <= v_high`` (after ``settle`` s of
    each run: the couplers' slack and oscillations), the train's speed ``v`` (the mean over
    the vehicles), its acceleration ``dv/dt`` (central differences of the records) and the
    locomotives' summed demanded rim force ``F`` (the simulator's ``F_dem``; 0 coasting),
    the linear least squares

    .. math:: m\\, \\dot v_i + a + b v_i + c v_i^2 = F_i

    give ``m`` (the effective mass: the coast-down alone gives only ``R/m``), ``a``, ``b``,
    ``c``.  ``v_low`` keeps out the starting resistance (it vanishes at 1.5 m/s on the
    catalogue's vehicles) and the ED brake's fade; below ``v_low`` the coast-down's excess
    over the fit, ``-m dv/dt - R(v)``, is fitted by a line ``R0 (1 - v/v_s)`` where it is
    positive (``start_resistance``, used only on request).  The force curves are sampled from the
    locomotive component: :meth:`Locomotive.demand` at ``u = +1`` and ``-1`` with the exact
    laws, and the adhesion limit as the peak over the slip of four
    :meth:`Locomotive.axle_force` (Polach, the train's adhesion set), each summed over the
    locomotives at their packed data; the traction is capped by the adhesion limit.  The
    traction run's ``F_dem`` is checked against the sampled curve (``diagnostics``)."""
    from symtrain.components._law import Law
    from symtrain.components.locomotive import N_AXLES, Locomotive
    from symtrain.core.options import Smoothing
    from symtrain.model.pack import loco_vector
    from symtrain.simulation.simulator import Simulator
    if not train.locos:
        raise ValueError("the train has no locomotive")
    t_wall = time.perf_counter()
    runs = {}
    mv = {}
    coast = _level(train, v_high, 0.0, 3000.0, output_step)
    sim = Simulator(coast, catalogue)
    # how long each run needs: coasting until about v_low; traction and braking at >= 0.1 m/s^2
    runs["coast"] = sim.run(train=coast)
    runs["traction"] = sim.run(train=_level(train, 0.0, 1.0, 1.5 * v_high / 0.1, output_step))
    runs["ed_brake"] = sim.run(train=_level(train, v_high, -1.0, 1.5 * v_high / 0.1, output_step))
    rows, rhs, tags = [], [], []
    for name, res in runs.items():
        v = res["v"].mean(axis=1)
        F = res["F_dem"].sum(axis=1)
        acc = np.gradient(v, res.t)
        ok = (res.t >= settle) & (v >= v_low) & (v <= v_high)
        ok[0] = ok[-1] = False
        if name == "traction":              # up to where it first reaches v_high
            above = np.nonzero(v > v_high)[0]
            if above.size:
                ok[above[0]:] = False
        mv[name] = (res.t[ok], v[ok], acc[ok], F[ok])
        rows.append(np.column_stack([acc[ok], np.ones(ok.sum()), v[ok], v[ok] ** 2]))
        rhs.append(F[ok])
        tags += [name] * int(ok.sum())
    A, y = np.vstack(rows), np.concatenate(rhs)
    sol, *_ = np.linalg.lstsq(A, y, rcond=None)
    m, a, b, c = (float(x) for x in sol)
    resid = y - A @ sol
    tags = np.array(tags)
    # the same fit from the coast-down alone: R / m
    tc, vc, ac, _ = mv["coast"]
    per_m, *_ = np.linalg.lstsq(np.column_stack([np.ones_like(vc), vc, vc ** 2]), -ac, rcond=None)
    # the force curves from the locomotive component
    law = Law(Smoothing())
    vsym, usym = ca.SX.sym("v"), ca.SX.sym("u")
    q = ca.SX.sym("q", len(Locomotive.RUNTIME))
    qd = dict(zip(Locomotive.RUNTIME, ca.vertsplit(q)))
    dem = ca.Function("demand", [usym, vsym, q], [Locomotive.demand(law, usym, vsym, qd)])
    wsym = ca.SX.sym("w")
    axle = ca.Function("axle", [wsym, vsym, q], [N_AXLES * Locomotive.axle_force(law, wsym, vsym, qd)])
    L = loco_vector(train, catalogue)             # (runtime, locomotives)
    speeds = np.linspace(0.0, 40.0, 1601)            # 25 mm/s apart
    coarse = np.linspace(0.0, 40.0, 81)              # the adhesion peak (smooth) 0.5 m/s apart
    slips = np.geomspace(1e-4, 5.0, 400)
    trac, edb, adh_c = np.zeros_like(speeds), np.zeros_like(speeds), np.zeros_like(coarse)
    dem_map = dem.map(speeds.size)
    W, Vg = np.meshgrid(slips, coarse)
    axle_map = axle.map(W.size)
    for l in range(L.shape[1]):
        ql = np.tile(L[:, l:l + 1], (1, speeds.size))
        trac += np.array(dem_map(np.ones(speeds.size), speeds, ql)).ravel()
        edb += -np.array(dem_map(-np.ones(speeds.size), speeds, ql)).ravel()
        Fa = np.array(axle_map(W.ravel(), Vg.ravel(), np.tile(L[:, l:l + 1], (1, W.size)))).reshape(W.shape)
        adh_c += Fa.max(axis=1)
    adh = np.interp(speeds, coarse, adh_c)
    traction = Curve.sampled(speeds, np.minimum(trac, adh))
    ed_curve = Curve.sampled(speeds, np.minimum(edb, adh))
    tt, vt, at, Ft = mv["traction"]
    check_tr = float(np.max(np.abs(Ft - traction(vt)))) if vt.size else float("nan")
    te, ve, ae, Fe = mv["ed_brake"]
    check_ed = float(np.max(np.abs(-Fe - ed_curve(ve)))) if ve.size else float("nan")
    # below v_low (not fitted): the coast-down's resistance beyond the fit, the starting
    # resistance of the catalogue's vehicles, with the fitted mass
    cr = runs["coast"]
    v_c = cr["v"].mean(axis=1)
    a_c = np.gradient(v_c, cr.t)
    low = (v_c > 0.05) & (v_c < v_low) & (cr.t >= settle)
    extra = -(m * a_c[low]) - (a + b * v_c[low] + c * v_c[low] ** 2)
    low_speed = {"speeds": v_c[low], "extra_resistance_N": extra}
    sig = extra > 0.02 * max(float(extra.max(initial=0.0)), 1.0)
    if sig.sum() >= 3:          # R0 (1 - v / v_s): a line through the records where it acts
        k, R0 = np.polyfit(v_c[low][sig], extra[sig], 1)
        start = (float(R0), float(-R0 / k)) if k < 0 and R0 > 0 else (0.0, 1.0)
    else:
        start = (0.0, 1.0)
    # the effective mass from the train data, for comparison (m (1 + lambda), and a locomotive's
    # four wheelsets with their motors through the gear: 4 (J_ws + i_g^2 J_rotor) / r^2)
    m_data = 0.0
    for veh in train.vehicles:
        pr = veh.type.params
        if veh.is_loco:
            r = pr["wheel_diameter"] / 2
            J = pr["wheelset_inertia"] + pr["gear_ratio"] ** 2 * pr["rotor_inertia"]
            m_data += pr["mass"] * (1 + pr["rotating_mass_factor"]) + pr["axles"] * J / r ** 2
        else:
            phi = veh.payload / pr["capacity"] if pr["capacity"] > 0 else 0.0
            lam = pr["rotating_mass_factor_empty"] + phi * (pr["rotating_mass_factor_loaded"]
                                                            - pr["rotating_mass_factor_empty"])
            m_data += veh.mass * (1 + lam)
    off = train.centre_offsets()
    vehicles = tuple((float(veh.mass), float(veh.length), float(o)) for veh, o in zip(train.vehicles, off))
    diag = {"rms_residual_N": {k: float(np.sqrt(np.mean(resid[tags == k] ** 2))) for k in runs},
            "max_residual_N": {k: float(np.max(np.abs(resid[tags == k]))) for k in runs},
            "records": {k: int(np.sum(tags == k)) for k in runs},
            "coast_only_per_mass": tuple(float(x) for x in per_m),
            "coast_only_davis_at_fitted_mass": tuple(float(m * x) for x in per_m),
            "mass_from_train_data": m_data, "static_mass": float(train.mass),
            "traction_run_vs_curve_max_N": check_tr, "ed_run_vs_curve_max_N": check_ed,
            "adhesion_binds_traction_at": (float(speeds[trac > adh].min()), float(speeds[trac > adh].max()))
            if np.any(trac > adh) else None,
            "measured": mv, "wall_s": time.perf_counter() - t_wall}
    diag["low_speed"] = low_speed
    return FittedTrain(m, (a, b, c), traction, ed_curve, Curve.sampled(speeds, trac), Curve(coarse, adh_c),
                       float(train.length), vehicles, diag, start)


def curve_resistance(radius: float, law: str = "rockl") -> float:
    """Specific curve resistance [-]: Röckl (0.65/(R - 55) from 300 m, 0.5/(R - 30) below)
    or 800/R (``fs800``), the laws the track description names."""
    if law == "fs800":
        return 0.8 / radius
    return 0.650 / (radius - 55.0) if radius >= 300.0 else 0.500 / (radius - 30.0)


def _step_cumulative(sections, x):
    """``int_0^x`` of the piecewise-constant ((s_from, value), ...) (the first value also
    before its start)."""
    sec = sorted(sections)
    xs = np.array([a for a, _ in sec])
    ys = np.array([b for _, b in sec])
    x = np.asarray(x, dtype=float)
    # antiderivative F(x) = F(x_j) + y_j (x - x_j), F(x_0) = x_0 y_0 so that F(0) = 0 before x_0 ...
    Fk = np.concatenate([[xs[0] * ys[0]], xs[0] * ys[0] + np.cumsum(np.diff(xs) * ys[:-1])])
    j = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, xs.size - 1)
    return np.where(x < xs[0], x * ys[0], Fk[j] + ys[j] * (x - xs[j]))


def track_tables(track, fitted: FittedTrain, start: float | None = None, distance: float = 0.0,
                 curves: bool = True, rear_clears: bool = True) -> tuple:
    """The grade-force table ((s, G [N]), ...) and the speed-limit sections ((s, v_max),
    ...) of a symtrain ``track`` for the point mass ``fitted`` whose head starts at ``start``
    (default: the track's head position) and runs ``distance`` m; ``s`` from the start.
    ``G(s) = sum_j m_j g (i_j + w_j)``: each vehicle's gradient and curve resistance averaged
    over its length at its own place behind the head (exact: piecewise linear between the
    positions where a vehicle end passes a section change).  With ``rear_clears`` a speed
    limit holds until the rear has left it."""
    s0 = track.head_position if start is None else start
    grade = [(a, i) for a, i in track.gradient]
    curve = [(-1e9, 0.0)]
    if curves:
        ev = sorted([(a, curve_resistance(R, track.curve_law)) for a, b, R in track.curves]
                    + [(b, -curve_resistance(R, track.curve_law)) for a, b, R in track.curves])
        level = 0.0
        for x, dw in ev:
            level += dw
            curve.append((x, level))
    specific = [(x, 0.0) for x in sorted({a for a, _ in grade} | {a for a, _ in curve})]

    def spec_at(x):               # the specific resistance i + w as sections
        gi = sorted(grade)
        ci = sorted(curve)
        gv = [b for a, b in gi if a <= x]
        cv = [b for a, b in ci if a <= x]
        return (gv[-1] if gv else gi[0][1]) + (cv[-1] if cv else 0.0)
    sections = [(x, spec_at(x)) for x, _ in specific]
    knots = {s0, s0 + distance}
    for m_j, L_j, o_j in fitted.vehicles:
        for x, _ in sections:
            knots |= {x + o_j - L_j / 2, x + o_j + L_j / 2}
    knots = np.array(sorted(k for k in knots if s0 - 1.0 <= k <= s0 + distance + 1.0))
    G = np.zeros_like(knots)
    for m_j, L_j, o_j in fitted.vehicles:
        c = knots - o_j
        avg = (_step_cumulative(sections, c + L_j / 2) - _step_cumulative(sections, c - L_j / 2)) / L_j
        G += m_j * G_STD * avg
    grade_table = tuple(zip((knots - s0).tolist(), G.tolist()))
    lim = sorted(track.speed_limits)
    if not lim:
        return grade_table, ()
    ext = fitted.length if rear_clears else 0.0
    ends = [b for b, _ in lim[1:]] + [np.inf]
    cuts = sorted({a for a, _ in lim} | {e + ext for e in ends if np.isfinite(e)})

    def lim_at(x):
        return min(v for (a, v), e in zip(lim, ends) if (a <= x or a == lim[0][0]) and x < e + ext)
    out = []
    for x in cuts:
        val = lim_at(x)
        if not out or out[-1][1] != val:
            out.append((x - s0, val))
    return grade_table, tuple(out)


__all__ = ["PointMassProblem", "PointMassSolution", "Curve", "solve", "closed_form_level", "level_segment",
           "fit_from_train", "FittedTrain", "track_tables", "steps", "curve_resistance", "REGIMES"]
