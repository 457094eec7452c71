"""Couplings between two vehicles: buffers + draw gear (UIC screw), simple, DAC.

Sign convention (whole package): the coupling deflection is

.. math:: \\delta = (x_i - x_{i+1}) - (L_i + L_{i+1})/2  \\quad [m]

with :math:`x` the vehicle centre and :math:`L` the length over (uncompressed) buffers,
so :math:`\\delta = 0` when the buffer heads just touch, :math:`\\delta < 0` is buffer
compression and the coupler force :math:`F` is **positive in tension**.

Every coupler class has the same symbolic signature::

    f(delta [m], ddelta [m/s], s [states], p [runtime]) -> (F [N], s_dot)

so that the train model can map one Function per class over all its interfaces.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from symtrain.components._law import Law
from symtrain.components.base import COUPLERS, Coupler, Param, State, positive, register_coupler, vector


def series_drawgear_table(F_dg0, k_dg, s_dg, k_dg_end, k_sc):
    """Piecewise-linear tension law of draw gear A + screw coupling + draw gear B in series.

    Each draw gear is preloaded to ``F_dg0`` and stiffens to ``k_dg_end`` beyond its
    travel ``s_dg``; the screw coupling is a linear link ``k_sc``.  In series the
    deflections add at equal force, giving three segments of the total extension y:

    * ``0 <= F <= F_dg0``: only the screw stretches, slope ``k_sc``;
    * then both gears compress: slope ``k2 = 1 / (2/k_dg + 1/k_sc)`` until they reach
      ``s_dg`` at force ``F_dg0 + k_dg s_dg``;
    * then ``k3 = 1 / (2/k_dg_end + 1/k_sc)``.

    Returns
    -------
    (k1, k2, k3, y1, y2) : floats
        Slopes [N/m] and knee extensions [m].
    """
    k1 = k_sc
    k2 = 1.0 / (2.0 / k_dg + 1.0 / k_sc)
    k3 = 1.0 / (2.0 / k_dg_end + 1.0 / k_sc)
    y1 = F_dg0 / k_sc
    F2 = F_dg0 + k_dg * s_dg
    y2 = F2 / k_sc + 2.0 * s_dg
    return k1, k2, k3, y1, y2


def pwl3(law: Law, y, k1, k2, k3, y1, y2):
    """F(y) = k1 r(y) - (k1-k2) r(y-y1) - (k2-k3) r(y-y2), r = ramp: 0 for y <= 0."""
    return k1 * law.ramp(y) - (k1 - k2) * law.ramp(y - y1) - (k2 - k3) * law.ramp(y - y2)


def pwl3_inverse(F, k1, k2, k3, y1, y2):
    """Extension y at which :func:`pwl3` reaches force ``F`` (numpy, for pre-tension)."""
    F1 = k1 * y1
    F2 = F1 + k2 * (y2 - y1)
    if F <= F1:
        return F / k1
    if F <= F2:
        return y1 + (F - F1) / k2
    return y2 + (F - F2) / k3


_BUFFER = (
    Param("buffer_preload", "force", "F_p: buffer preload, per buffer"),
    positive("buffer_preload_onset", "length", "x_p: stroke over which the preload builds up"),
    positive("buffer_stiffness", "stiffness", "k_s: linear spring, per buffer"),
    positive("buffer_k1", "stiffness", "k_1: spring of the fast Maxwell element"),
    positive("buffer_c1", "damping", "c_1: damper of the fast Maxwell element"),
    positive("buffer_k2", "stiffness", "k_2: spring of the slow Maxwell element"),
    positive("buffer_c2", "damping", "c_2: damper of the slow Maxwell element"),
    Param("buffer_friction", "ratio", "mu_f: plunger friction coefficient"),
    Param("buffer_misalignment", "angle", "phi: load misalignment angle (0 on straight track)",
          minimum=-math.pi / 2, strict=True, maximum=math.pi / 2),
    positive("buffer_friction_speed", "speed", "v_f: friction regularisation speed"),
    positive("buffer_stroke", "length", "s_max: buffer stroke before the end stop"),
    positive("buffer_end_stiffness", "stiffness", "k_end: end-stop (solid) stiffness"),
)
_DRAW = (
    Param("drawgear_preload", "force", "F_dg0: draw-gear preload of the MEAN curve (loading curve: "
          "(1 + beta) F_dg0, unloading (1 - beta) F_dg0)"),
    positive("drawgear_stiffness", "stiffness", "k_dg: draw-gear stiffness of the MEAN curve (loading curve: "
             "(1 + beta) k_dg, unloading (1 - beta) k_dg)"),
    positive("drawgear_travel", "length", "s_dg: draw-gear travel before going solid"),
    positive("drawgear_end_stiffness", "stiffness", "k_dg,end: draw gear solid"),
    positive("screw_stiffness", "stiffness", "k_sc: screw coupling and links"),
    Param("drawgear_hysteresis", "ratio", "beta: friction limit per unit of the mean curve F_el of the other "
          "draw-gear values: loading (1 + beta) F_el, unloading (1 - beta) F_el, sticking in between "
          "(at most 1: above it the unloading branch would push)", maximum=1.0),
    positive("drawgear_lock_stiffness", "stiffness", "k_t: stick stiffness of the friction element (exact "
             "variant): the friction force reverses over 2 beta F / k_t"),
    Param("drawgear_damping", "damping", "c_v: small viscous damping of the draw path"),
)
_COUPLING = (   # how a UIC coupling is made up, whatever its draw-path law
    Param("pretension", "force", "F_0: screw pre-tension (0 for a loose coupling)"),
    Param("slack", "length", "g: free gap of a loose coupling (used when F_0 = 0)"),
    Param("breaking_load", "force", "minimum breaking load of the screw coupling (flag only)"),
)
_DRAW = _DRAW + _COUPLING


def _engagement(phys: dict, draw_inverse=None) -> tuple[float, float]:
    """Draw-path engagement offset ``e`` [m] and static deflection ``delta_eq`` [m].
    ``draw_inverse(F)``: travel of the draw path at static force F (default: the UIC
    draw gear and screw in series).

    The draw path carries force for ``delta > e``.  A loose coupling (``F_0 = 0``) has
    ``e = g``.  A tightened screw coupling has the buffers pressed and the draw gear
    stretched at rest: the buffers compress to ``x0`` with ``2 (F_p + k_s x0) = F_0`` and
    the draw path stretches to ``y0`` with ``F_draw(y0) = F_0``, so ``delta_eq = -2 x0``
    and ``e = delta_eq - y0``.  (Buffer law: ``F_p clip(x/x_p, 0, 1) + k_s x``.)
    """
    F0 = phys["pretension"]
    if F0 <= 0.0:
        return phys["slack"], 0.0
    Fp, xp, ks = phys["buffer_preload"], phys["buffer_preload_onset"], phys["buffer_stiffness"]
    half = F0 / 2.0
    x0 = half / (Fp / xp + ks) if half <= Fp + ks * xp else (half - Fp) / ks
    if draw_inverse is None:
        table = series_drawgear_table(phys["drawgear_preload"], phys["drawgear_stiffness"],
                                      phys["drawgear_travel"], phys["drawgear_end_stiffness"],
                                      phys["screw_stiffness"])
        y0 = pwl3_inverse(F0, *table)
    else:
        y0 = draw_inverse(F0)
    delta_eq = -2.0 * x0
    return delta_eq - y0, delta_eq


def _static_runtime(phys: dict) -> dict:
    """Runtime entries shared by the UIC and the simple coupler: buffer static law,
    draw-path table and engagement offset."""
    k1, k2, k3, y1, y2 = series_drawgear_table(
        phys["drawgear_preload"], phys["drawgear_stiffness"], phys["drawgear_travel"],
        phys["drawgear_end_stiffness"], phys["screw_stiffness"])
    return dict(F_p=phys["buffer_preload"], inv_x_p=1.0 / phys["buffer_preload_onset"],
                k_s=phys["buffer_stiffness"], s_max=phys["buffer_stroke"],
                k_end=phys["buffer_end_stiffness"], dk1=k1, dk2=k2, dk3=k3, dy1=y1, dy2=y2,
                c_v=phys["drawgear_damping"], e=_engagement(phys)[0])


def _maxwell_runtime(phys: dict) -> dict:
    """Runtime entries of the Maxwell buffers (:func:`_maxwell_buffers`)."""
    return dict(F_p=phys["buffer_preload"], inv_x_p=1.0 / phys["buffer_preload_onset"],
                k_s=phys["buffer_stiffness"], s_max=phys["buffer_stroke"], k_end=phys["buffer_end_stiffness"],
                k1=phys["buffer_k1"], inv_tau1=phys["buffer_k1"] / phys["buffer_c1"],
                k2=phys["buffer_k2"], inv_tau2=phys["buffer_k2"] / phys["buffer_c2"],
                mu_tan=phys["buffer_friction"] * math.tan(phys["buffer_misalignment"]),
                v_f=phys["buffer_friction_speed"])


FRICTION_ANCHOR = State("friction_anchor", "m", 1e-2, "deflection at which the draw/draft-gear friction "
                        "element is unloaded (Jenkins element; exact variant)")


FRICTION_SMOOTHING = 1e3    # [N] width of the smooth variant's clips of the friction force


def _clip(law: Law, x, lim):
    """clip(x, -lim, lim) (``lim >= 0``) from the law's ramps: exact, or smooth over
    :data:`FRICTION_SMOOTHING` newtons (a width relative to the limit, 1 %, made the
    optimal-control NLP stall: the low-load clips are then too sharp)."""
    if not law.smooth:
        return ca.fmin(ca.fmax(x, -lim), lim)
    return x - law.ramp(x - lim, FRICTION_SMOOTHING) + law.ramp(-lim - x, FRICTION_SMOOTHING)


def gear_friction(law: Law, delta, z, F_mean, beta, k_t):
    """Friction force of a draw/draft gear [N] whose limit is ``beta F_mean`` (``F_mean >= 0``:
    the magnitude of the gear's mean curve): a Jenkins element (stick spring ``k_t`` in
    series with a Coulomb slider),

    .. math:: F_f = \\mathrm{clip}(k_t (\\delta - z), -\\beta F_{mean}, \\beta F_{mean})

    with the anchor ``z`` held over the step and moved after it by the return mapping
    :func:`friction_anchor_next`.  So the element sticks exactly (no creep, no viscous band)
    while the force it must carry is below the limit and slides at the limit otherwise, at
    any rate; the force reverses over a travel of :math:`2 \\beta F_{mean} / k_t`.  The
    smooth variant (gradients) has the same element with the clips smoothed over 1 kN
    (it slides about 0.5 kN below the limit: the UIC loop at 1 mm/s is 6 % smaller)."""
    return _clip(law, k_t * (delta - z), beta * F_mean)


def friction_anchor_next(law: Law, delta, z, F_mean, beta, k_t):
    """Return mapping of the Jenkins element at the end of a step: the anchor moves so that
    the stick spring carries exactly the (clipped) friction force (backward Euler of the
    slider: exact and unconditionally stable)."""
    return delta - gear_friction(law, delta, z, F_mean, beta, k_t) / k_t


def _anchor_projection(law: Law, kind: str, runtime: tuple, n_states: int, mean) -> ca.Function:
    """``project(delta, s, p) -> s_next``: the last state (the friction anchor) by the return
    mapping with the mean curve ``mean(delta, q)``, the others unchanged."""
    delta, s, p = ca.SX.sym("delta"), ca.SX.sym("s", n_states), ca.SX.sym("p", len(runtime))
    q = dict(zip(runtime, ca.vertsplit(p)))
    z = friction_anchor_next(law, delta, s[n_states - 1], mean(delta, q), q["beta"], q["k_t"])
    kept = [s[i] for i in range(n_states - 1)]
    return ca.Function(f"{kind}_project", [delta, s, p], [ca.vertcat(*kept, z)],
                       ["delta", "s", "p"], ["s_next"])


def _maxwell_buffers(law: Law, delta, ddelta, s, q):
    """Force of one side buffer [N] (spring, preload, two Maxwell elements, plunger
    friction, end stop) and the Maxwell states' rates; see :class:`BufferScrewCoupler`."""
    x = law.ramp(-delta) / 2           # per-buffer stroke, two buffers in series
    xd = -ddelta / 2
    contact = law.step(-delta)
    F_pre = q["F_p"] * law.clip01(x * q["inv_x_p"])
    F_el = F_pre + q["k_s"] * x + q["k_end"] * law.ramp(x - q["s_max"])
    F_m = s[0] + s[1]
    F_f = q["mu_tan"] * (F_pre + q["k_s"] * x + F_m) * law.sgn(xd, q["v_f"])
    F_buf = contact * law.ramp(F_el + F_m + F_f)
    s_dot = ca.vertcat(contact * q["k1"] * xd - s[0] * q["inv_tau1"],
                       contact * q["k2"] * xd - s[1] * q["inv_tau2"])
    return F_buf, s_dot


@register_coupler
class BufferScrewCoupler(Coupler):
    """UIC coupling: two side buffers (Cheli–Melzi) + draw gear/screw coupling.

    Per buffer, with compression stroke :math:`x = \\max(0, -\\delta)/2` (two buffers in
    series per side) and heads in contact (:math:`H(x)`):

    .. math::

        F_{buf} = H(x) \\max\\big(0, F_p\\,\\mathrm{clip}(x/x_p, 0, 1) + k_s x + F_{m1} + F_{m2} + F_f
                  + k_{end}(x - s_{max})^+\\big)

        \\dot F_{mj} = H(x) k_j \\dot x - F_{mj} k_j / c_j, \\quad j = 1, 2

        F_f = \\mu_f \\tan\\varphi (F_p\\,\\mathrm{clip}(x/x_p, 0, 1) + k_s x + F_{m1} + F_{m2}) \\sigma(\\dot x / v_f)

    :math:`\\sigma(z) = z/\\sqrt{1+z^2}` is the regularised sign (:meth:`Law.sgn`).  The
    preload builds up over a small stroke :math:`x_p` (seat compliance of the plunger), so
    the force is continuous at first contact: a jump of 2 F_p at touching would make the
    result depend on the step size at every slack closure.
    The Maxwell forces relax with their own time constant when the heads separate.
    The two sides act in parallel, so compression force is :math:`2 F_{buf}`.

    Tension (draw gear A + screw + draw gear B in series, :func:`series_drawgear_table`),
    engaged for :math:`y = \\delta - e > 0`:

    .. math::

        F_{draw} = F_{pwl}(y) + F_f + c_v \\dot y H(y)

    with the friction :math:`F_f` of a Jenkins element limited to :math:`\\beta F_{pwl}(y)`
    (:func:`gear_friction`: sticks exactly below the limit, slides at it).  Coupler force
    :math:`F = F_{draw} - 2 F_{buf}` [N], positive in tension.  With a
    screw pre-tension :math:`F_0` the engagement offset :math:`e < 0` makes buffers and
    draw gear pre-loaded against each other at rest; when the vehicles separate far enough
    to offset the pre-tension the buffer force vanishes (paper, "Couplers").
    """

    KIND = "uic_screw"
    PARAMS = _BUFFER + _DRAW
    STATES = (State("buffer_maxwell1", "N", 1e4, "force of the fast Maxwell element, per buffer"),
              State("buffer_maxwell2", "N", 1e4, "force of the slow Maxwell element, per buffer"),
              FRICTION_ANCHOR)
    RUNTIME = ("F_p", "inv_x_p", "k_s", "k1", "inv_tau1", "k2", "inv_tau2", "mu_tan", "v_f", "s_max", "k_end",
               "dk1", "dk2", "dk3", "dy1", "dy2", "beta", "c_v", "e", "k_t")

    @classmethod
    def pack(cls, phys: dict) -> np.ndarray:
        d = dict(_static_runtime(phys), **_maxwell_runtime(phys), beta=phys["drawgear_hysteresis"],
                 k_t=phys["drawgear_lock_stiffness"])
        return vector(cls.RUNTIME, d)

    @staticmethod
    def _draw_mean(law: Law, delta, q):
        """The draw gear's mean curve F_pwl(delta - e) [N] (>= 0)."""
        return pwl3(law, delta - q["e"], q["dk1"], q["dk2"], q["dk3"], q["dy1"], q["dy2"])

    @classmethod
    def projection(cls, law: Law):
        return _anchor_projection(law, cls.KIND, cls.RUNTIME, len(cls.STATES), lambda d, q: cls._draw_mean(law, d, q))

    @classmethod
    def rest_deflection(cls, phys: dict) -> float:
        """Static deflection at rest [m] (0 for a loose coupling, buffers touching)."""
        return _engagement(phys)[1]

    @classmethod
    def function(cls, law: Law) -> ca.Function:
        delta, ddelta = ca.SX.sym("delta"), ca.SX.sym("ddelta")
        s = ca.SX.sym("s", len(cls.STATES))
        p = ca.SX.sym("p", len(cls.RUNTIME))
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))
        F_buf, s_dot = _maxwell_buffers(law, delta, ddelta, s, q)
        y = delta - q["e"]
        F_pwl = cls._draw_mean(law, delta, q)
        F_draw = (F_pwl + gear_friction(law, delta, s[2], F_pwl, q["beta"], q["k_t"])
                  + q["c_v"] * ddelta * law.step(y))
        F = F_draw - 2 * F_buf
        return ca.Function(cls.KIND, [delta, ddelta, s, p], [F, ca.vertcat(s_dot, 0)],
                           ["delta", "ddelta", "s", "p"], ["F", "s_dot"])


_STATIC_BUFFER = tuple(p for p in _BUFFER if p.name in (
    "buffer_preload", "buffer_preload_onset", "buffer_stiffness", "buffer_stroke", "buffer_end_stiffness"))


def _static_buffers(law: Law, delta, q):
    """Both buffers' force without rate dependence (preload, linear spring, end stop) [N]
    and the contact indicator."""
    x = law.ramp(-delta) / 2
    contact = law.step(-delta)
    F_buf = contact * (q["F_p"] * law.clip01(x * q["inv_x_p"]) + q["k_s"] * x
                       + q["k_end"] * law.ramp(x - q["s_max"]))
    return 2 * F_buf, contact


@register_coupler
class StaticBufferCoupler(Coupler):
    """UIC coupling with velocity-independent buffers and the full draw gear: the paper's
    comparison model ("TSDYN uses a simpler coupler model, neglecting any velocity-varying
    stiffness and damping" of the buffers).

    Buffers without rate dependence (no Maxwell elements, no friction, a small viscous
    term ``c_v`` while in contact); draw gear exactly as :class:`BufferScrewCoupler`
    (piecewise-linear series law with friction hysteresis :math:`\\beta`):

    .. math::

        F = F_{pwl}(y) + F_f + c_v \\dot y H(y)
            - 2 F_{buf,static}(\\delta) + c_v \\dot\\delta H(-\\delta), \\quad y = \\delta - e

    (:math:`F_f`: the draw gear's friction, :func:`gear_friction`, limit :math:`\\beta F_{pwl}`).
    """

    KIND = "uic_static_buffers"
    PARAMS = _STATIC_BUFFER + _DRAW
    STATES = (FRICTION_ANCHOR,)
    RUNTIME = ("F_p", "inv_x_p", "k_s", "s_max", "k_end", "dk1", "dk2", "dk3", "dy1", "dy2", "c_v", "e",
               "beta", "k_t")

    @classmethod
    def pack(cls, phys: dict) -> np.ndarray:
        return vector(cls.RUNTIME, dict(_static_runtime(phys), beta=phys["drawgear_hysteresis"],
                                        k_t=phys["drawgear_lock_stiffness"]))

    rest_deflection = BufferScrewCoupler.rest_deflection
    _draw_mean = BufferScrewCoupler._draw_mean
    projection = classmethod(BufferScrewCoupler.projection.__func__)   # same draw gear, own layout

    @classmethod
    def function(cls, law: Law) -> ca.Function:
        delta, ddelta = ca.SX.sym("delta"), ca.SX.sym("ddelta")
        s = ca.SX.sym("s", len(cls.STATES))
        p = ca.SX.sym("p", len(cls.RUNTIME))
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))
        F_buf2, contact = _static_buffers(law, delta, q)
        y = delta - q["e"]
        F_pwl = cls._draw_mean(law, delta, q)
        F_draw = (F_pwl + gear_friction(law, delta, s[0], F_pwl, q["beta"], q["k_t"])
                  + q["c_v"] * ddelta * law.step(y))
        F = F_draw - F_buf2 + q["c_v"] * ddelta * contact
        return ca.Function(cls.KIND, [delta, ddelta, s, p], [F, ca.SX.zeros(1)],
                           ["delta", "ddelta", "s", "p"], ["F", "s_dot"])


_HOOK = (
    Param("hook_preload", "force", "F_h0: draw-path preload at first engagement"),
    positive("hook_preload_onset", "length", "y_p: travel over which the preload builds up"),
    positive("hook_stiffness", "stiffness", "k_h: initial stiffness of the elastomer draw path"),
    positive("hook_knee", "length", "y_c: travel at which the cubic term equals the linear one"),
    Param("hook_damper", "damping", "c_h: damper coefficient at the reference speed"),
    positive("hook_damper_speed", "speed", "v_c: reference speed of the damper law"),
    Param("hook_damper_exponent", "ratio", "alpha: F_d ~ |v|^alpha (alpha < 1: degressive)",
          maximum=1.0),
    positive("hook_damper_regularisation", "speed", "v_eps: speed below which the damper is linear"),
    positive("hook_travel", "length", "s_h: travel before the hook goes solid"),
    positive("hook_end_stiffness", "stiffness", "k_h,end: solid stiffness"),
) + _COUPLING


@register_coupler
class StaticCoupler(StaticBufferCoupler):
    """UIC coupling reduced to its static characteristics (TSDYN-like): drops the buffers'
    Maxwell elements and friction *and* the draw gear's hysteresis.

    The law of :class:`StaticBufferCoupler` with :math:`\\beta = 0`: the same static curves
    as :class:`BufferScrewCoupler` (buffer preload, linear spring, end stop; draw gear and
    screw in series; pre-tension or slack) and only a small viscous term ``c_v`` on both
    paths so that oscillations decay:

    .. math::

        F = F_{pwl}(\\delta - e) - 2 F_{buf,static}(\\delta) + c_v \\dot\\delta (H(y) + H(-\\delta))
    """

    KIND = "uic_static"

    @classmethod
    def pack(cls, phys: dict) -> np.ndarray:
        return vector(cls.RUNTIME, dict(_static_runtime(phys), beta=0.0, k_t=phys["drawgear_lock_stiffness"]))


@register_coupler
class ElastomerHookCoupler(Coupler):
    r"""UIC coupling whose draw path is the paper's hook model: an elastomer, "a nonlinear
    spring in parallel with a nonlinear damper"; buffers as :class:`BufferScrewCoupler`.

    Draw path (gear, hook and screw together, as measured at the coupling), engaged for
    :math:`y = \delta - e > 0`:

    .. math::

        F_{hook} = H(y) \max\big(0,\; F_{h0}\,\mathrm{clip}(y/y_p, 0, 1)
                   + k_h y (1 + (y/y_c)^2) + k_{h,end} (y - s_h)^+ + F_d(\dot y)\big)

        F_d = c_h v_c \frac{\dot y / v_c}{\big((\dot y / v_c)^2 + (v_\epsilon / v_c)^2\big)^{(1-\alpha)/2}}

    The spring stiffens progressively (tangent :math:`k_h (1 + 3 y^2/y_c^2)`); the damper is
    degressive for :math:`\alpha < 1` (force :math:`\approx c_h v_c |\dot y/v_c|^\alpha`,
    linear below :math:`v_\epsilon`); the elastomer cannot push, hence the ``max``.
    Coupler force :math:`F = F_{hook} - 2 F_{buf}` [N], positive in tension; pre-tension
    and slack as in the UIC coupling.
    """

    KIND = "uic_elastomer_hook"
    PARAMS = _BUFFER + _HOOK
    STATES = BufferScrewCoupler.STATES[:2]       # the buffers' Maxwell elements (no gear friction)
    RUNTIME = ("F_p", "inv_x_p", "k_s", "k1", "inv_tau1", "k2", "inv_tau2", "mu_tan", "v_f", "s_max", "k_end",
               "F_h0", "inv_y_p", "k_h", "inv_y_c2", "cv_h", "inv_v_c", "eps2", "half_1ma", "s_h", "k_h_end", "e")

    @classmethod
    def _draw_inverse(cls, phys: dict, F: float) -> float:
        """Travel at which the static hook force reaches ``F`` (bisection; monotone law)."""
        lo, hi = 0.0, 1.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if cls._static_draw(phys, mid) < F:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    @staticmethod
    def _static_draw(phys: dict, y: float) -> float:
        F = phys["hook_preload"] * min(y / phys["hook_preload_onset"], 1.0)
        F += phys["hook_stiffness"] * y * (1 + (y / phys["hook_knee"]) ** 2)
        return F + phys["hook_end_stiffness"] * max(y - phys["hook_travel"], 0.0)

    @classmethod
    def _engagement(cls, phys: dict) -> tuple[float, float]:
        return _engagement(phys, lambda F: cls._draw_inverse(phys, F))

    @classmethod
    def rest_deflection(cls, phys: dict) -> float:
        return cls._engagement(phys)[1]

    @classmethod
    def pack(cls, phys: dict) -> np.ndarray:
        a = phys["hook_damper_exponent"]
        vc = phys["hook_damper_speed"]
        d = dict(_maxwell_runtime(phys),
                 F_h0=phys["hook_preload"], inv_y_p=1.0 / phys["hook_preload_onset"], k_h=phys["hook_stiffness"],
                 inv_y_c2=1.0 / phys["hook_knee"] ** 2, cv_h=phys["hook_damper"] * vc, inv_v_c=1.0 / vc,
                 eps2=(phys["hook_damper_regularisation"] / vc) ** 2, half_1ma=(1.0 - a) / 2.0,
                 s_h=phys["hook_travel"], k_h_end=phys["hook_end_stiffness"], e=cls._engagement(phys)[0])
        return vector(cls.RUNTIME, d)

    @classmethod
    def function(cls, law: Law) -> ca.Function:
        delta, ddelta = ca.SX.sym("delta"), ca.SX.sym("ddelta")
        s = ca.SX.sym("s", len(cls.STATES))
        p = ca.SX.sym("p", len(cls.RUNTIME))
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))
        F_buf, s_dot = _maxwell_buffers(law, delta, ddelta, s, q)
        y = delta - q["e"]
        yp = law.ramp(y)
        z = ddelta * q["inv_v_c"]
        F_d = q["cv_h"] * z / (z * z + q["eps2"]) ** q["half_1ma"]
        F_el = (q["F_h0"] * law.clip01(yp * q["inv_y_p"]) + q["k_h"] * yp * (1 + yp * yp * q["inv_y_c2"])
                + q["k_h_end"] * law.ramp(y - q["s_h"]))
        F_hook = law.step(y) * law.ramp(F_el + F_d)
        F = F_hook - 2 * F_buf
        return ca.Function(cls.KIND, [delta, ddelta, s, p], [F, s_dot],
                           ["delta", "ddelta", "s", "p"], ["F", "s_dot"])


@register_coupler
class LinearCoupler(Coupler):
    r"""A textbook coupling for verification: a linear spring and a linear damper acting
    outside a free slack, the same in tension and compression.

    With total slack :math:`g` (free play, centred on the rest position) and
    :math:`y = |\delta| - g/2`:

    .. math::

        F = \mathrm{sign}(\delta)\,H(y)\,(k\,y) + c\,\dot\delta\,H(y)

    :math:`k` [N/m] and :math:`c` [N s/m] are the whole coupling's (both vehicles' gear in
    series).  With :math:`g = 0` two wagons of equivalent masses :math:`m_1, m_2` oscillate at
    :math:`\omega = \sqrt{k (1/m_1 + 1/m_2)}`.
    """

    KIND = "linear"
    PARAMS = (positive("stiffness", "stiffness", "k: spring of the whole coupling"),
              Param("damping", "damping", "c: viscous damper of the whole coupling"),
              Param("slack", "length", "g: total free play (g/2 each way from rest)"),
              Param("breaking_load", "force", "breaking load (flag only)"))
    STATES = ()
    RUNTIME = ("k", "c", "half_g")

    @classmethod
    def pack(cls, phys: dict) -> np.ndarray:
        return vector(cls.RUNTIME, dict(k=phys["stiffness"], c=phys["damping"], half_g=phys["slack"] / 2))

    @classmethod
    def rest_deflection(cls, phys: dict) -> float:
        return 0.0

    @classmethod
    def function(cls, law: Law) -> ca.Function:
        delta, ddelta = ca.SX.sym("delta"), ca.SX.sym("ddelta")
        s = ca.SX.sym("s", 0)
        p = ca.SX.sym("p", len(cls.RUNTIME))
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))
        ext = law.ramp(delta - q["half_g"])          # beyond the slack in tension
        com = law.ramp(-delta - q["half_g"])         # ... in compression
        engaged = law.step(delta - q["half_g"]) + law.step(-delta - q["half_g"])
        F = q["k"] * (ext - com) + q["c"] * ddelta * engaged
        return ca.Function(cls.KIND, [delta, ddelta, s, p], [F, ca.SX(0, 1)],
                           ["delta", "ddelta", "s", "p"], ["F", "s_dot"])


@register_coupler
class DigitalAutomaticCoupler(Coupler):
    """Digital Automatic Coupler: central coupler, elastomer draft gear both ways, no buffers.

    With free play :math:`g` (total, both heads) and :math:`y = |\\delta| - g`:

    .. math::

        F = \\operatorname{sign}(\\delta)\\, F_{mag} + F_f, \\quad
        F_{mag} = F_{pre}\\,\\mathrm{clip}(y/y_p, 0, 1) + k_a y^+ + (k_b - k_a)(y - y_k)^+
            + (k_{end} - k_b)(y - s)^+

    with the friction :math:`F_f` limited to :math:`\\beta F_{mag}` (:func:`gear_friction`: a
    Jenkins element that sticks exactly below the limit and slides at it).

    :math:`\\beta = (1 - r)/(1 + r)` from the unloading/loading force ratio r of the elastomer.
    The same law acts in tension and compression (symmetric draft gears).
    """

    KIND = "dac"
    PARAMS = (
        Param("slack", "length", "total free play of the coupler heads"),
        Param("draftgear_preload", "force", "initial preload of the draft gears, MEAN curve (loading "
              "(1 + beta) x, unloading (1 - beta) x, beta = (1 - r)/(1 + r))"),
        positive("draftgear_preload_onset", "length", "stroke over which the preload builds up"),
        positive("draftgear_stiffness_initial", "stiffness", "k_a: initial stiffness of the MEAN curve "
                 "(loading curve (1 + beta) k_a)"),
        positive("draftgear_stiffness_final", "stiffness", "k_b: stiffness beyond the knee, MEAN curve "
                 "(loading curve (1 + beta) k_b)"),
        Param("draftgear_knee", "length", "y_k: stroke where the stiffness rises"),
        positive("draftgear_stroke", "length", "s: stroke before the end stop"),
        positive("draftgear_end_stiffness", "stiffness", "k_end: end stop"),
        Param("unloading_ratio", "ratio", "r: unloading/loading force ratio", maximum=1.0),
        positive("lock_stiffness", "stiffness", "k_t: stick stiffness of the friction element (exact variant)"),
        Param("damping", "damping", "c_v: small viscous term"),
        Param("breaking_load", "force", "tension strength (flag only)"),
    )
    STATES = (FRICTION_ANCHOR,)
    RUNTIME = ("g", "F_pre", "inv_y_p", "ka", "kb", "yk", "s", "k_end", "beta", "c_v", "k_t")

    @classmethod
    def pack(cls, phys: dict) -> np.ndarray:
        r = phys["unloading_ratio"]
        d = dict(g=phys["slack"], F_pre=phys["draftgear_preload"], inv_y_p=1.0 / phys["draftgear_preload_onset"],
                 ka=phys["draftgear_stiffness_initial"], kb=phys["draftgear_stiffness_final"],
                 yk=phys["draftgear_knee"], s=phys["draftgear_stroke"],
                 k_end=phys["draftgear_end_stiffness"], beta=(1 - r) / (1 + r),
                 c_v=phys["damping"], k_t=phys["lock_stiffness"])
        return vector(cls.RUNTIME, d)

    @staticmethod
    def _magnitude(law: Law, delta, q):
        """(sign, magnitude of the mean curve, travel y beyond the play) at ``delta``."""
        sgn = ca.tanh(delta / law.eps) if law.smooth else ca.sign(delta)
        y = law.absv(delta) - q["g"]
        return sgn, (q["F_pre"] * law.clip01(y * q["inv_y_p"]) + q["ka"] * law.ramp(y)
                     + (q["kb"] - q["ka"]) * law.ramp(y - q["yk"]) + (q["k_end"] - q["kb"]) * law.ramp(y - q["s"])), y

    @classmethod
    def projection(cls, law: Law):
        return _anchor_projection(law, cls.KIND, cls.RUNTIME, len(cls.STATES), lambda d, q: cls._magnitude(law, d, q)[1])

    @classmethod
    def function(cls, law: Law) -> ca.Function:
        delta, ddelta = ca.SX.sym("delta"), ca.SX.sym("ddelta")
        s = ca.SX.sym("s", len(cls.STATES))
        p = ca.SX.sym("p", len(cls.RUNTIME))
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))
        sgn, F_mag, y = cls._magnitude(law, delta, q)
        F = (sgn * F_mag + gear_friction(law, delta, s[0], F_mag, q["beta"], q["k_t"])
             + q["c_v"] * ddelta * law.step(y))
        return ca.Function(cls.KIND, [delta, ddelta, s, p], [F, ca.SX.zeros(1)],
                           ["delta", "ddelta", "s", "p"], ["F", "s_dot"])


__all__ = ["COUPLERS", "BufferScrewCoupler", "StaticCoupler", "StaticBufferCoupler", "ElastomerHookCoupler",
           "LinearCoupler", "DigitalAutomaticCoupler"]
