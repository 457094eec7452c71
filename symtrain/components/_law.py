"""Elementary non-smooth operations with an exact and a smooth variant.

Every component builds its force laws from these few operations, so that one switch
(:class:`symtrain.core.options.Smoothing`) turns the whole train model into a smooth one for
optimal control and sensitivities.  The switch changes the generated C, so it is part of
the kernel identity (see :mod:`symtrain.codegen.cache`).
"""
from __future__ import annotations

import casadi as ca

from symtrain.core.options import Smoothing


class Law:
    """Operations ``ramp``, ``step``, ``clip``, ``absv``, ``fmin`` bound to one smoothing choice.

    Parameters
    ----------
    smoothing : Smoothing
        ``smoothing.enabled`` selects the smooth variant; ``smoothing.width`` is the
        transition width in the argument's own unit (e.g. metres for a gap).
    """

    def __init__(self, smoothing: Smoothing):
        self.smooth = smoothing.enabled
        self.eps = smoothing.width

    def ramp(self, x, eps=None):
        """max(x, 0); smooth: 0.5 (x + sqrt(x^2 + eps^2)) (error <= eps/2 at x = 0)."""
        if self.smooth:
            e = self.eps if eps is None else eps
            return 0.5 * (x + ca.sqrt(x * x + e * e))
        # 0.5 (x + |x|) is exactly max(x, 0) in floating point and propagates NaN; unlike
        # fmax it compiles to two inline instructions instead of a libm call.
        return 0.5 * (x + ca.fabs(x))

    def step(self, x, eps=None):
        """Heaviside H(x); smooth: 0.5 (1 + tanh(x / eps))."""
        if self.smooth:
            e = self.eps if eps is None else eps
            return 0.5 * (1 + ca.tanh(x / e))
        return ca.if_else(x > 0, 1, 0)

    def clip01(self, x, eps=None):
        """min(max(x, 0), 1) as ramp(x) - ramp(x - 1)."""
        return self.ramp(x, eps) - self.ramp(x - 1, eps)

    def absv(self, x, eps=None):
        """|x|; smooth: sqrt(x^2 + eps^2)."""
        if self.smooth:
            e = self.eps if eps is None else eps
            return ca.sqrt(x * x + e * e)
        return ca.fabs(x)

    @staticmethod
    def sgn(x, width):
        """Regularised sign for Coulomb-type laws: x / sqrt(x^2 + width^2).

        Used in both variants (it is part of the physics: stiction band ``width``).  The
        algebraic form costs one sqrt where tanh costs an exp and a division, which
        matters: it is evaluated for every vehicle and coupler at every stage.
        """
        return x / ca.sqrt(x * x + width * width)

    def fmin(self, a, b, eps=None):
        """min(a, b) = a - ramp(a - b)."""
        return a - self.ramp(a - b, eps)
