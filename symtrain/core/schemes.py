"""Fixed-step integration schemes as data.

An explicit Runge–Kutta scheme is its Butcher tableau; the step is built once from the
tableau (:func:`explicit_rk_step`) and never unrolled over time.  The semi-implicit
(symplectic) Euler scheme updates velocities and internal states first and then the
positions with the new velocities; it is first order and conserves a modified energy of
a lossless spring chain.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ButcherTableau:
    """Explicit RK tableau: ``A`` strictly lower triangular, weights ``b``, nodes ``c``."""

    name: str
    A: tuple
    b: tuple
    c: tuple
    order: int

    def __post_init__(self):
        A = np.array(self.A, dtype=float)
        s = len(self.b)
        if A.shape != (s, s) or len(self.c) != s:
            raise ValueError(f"{self.name}: inconsistent tableau sizes")
        if np.any(np.triu(A) != 0):
            raise ValueError(f"{self.name}: A must be strictly lower triangular (explicit)")

    @property
    def stages(self) -> int:
        return len(self.b)


@dataclass(frozen=True)
class SemiImplicitEuler:
    name: str = "semi_implicit_euler"
    order: int = 1
    stages: int = 1


class Scheme(str, enum.Enum):
    """The integration schemes (a closed choice: the names of :data:`SCHEMES`)."""
    EULER = "euler"
    HEUN = "heun"
    MIDPOINT = "midpoint"
    RK3 = "rk3"
    RK4 = "rk4"
    SEMI_IMPLICIT_EULER = "semi_implicit_euler"

    def __str__(self) -> str:
        return self.value


SCHEMES = {
    "euler": ButcherTableau("euler", ((0.0,),), (1.0,), (0.0,), 1),
    "heun": ButcherTableau("heun", ((0.0, 0.0), (1.0, 0.0)), (0.5, 0.5), (0.0, 1.0), 2),
    "midpoint": ButcherTableau("midpoint", ((0.0, 0.0), (0.5, 0.0)), (0.0, 1.0), (0.0, 0.5), 2),
    "rk3": ButcherTableau("rk3", ((0, 0, 0), (0.5, 0, 0), (-1.0, 2.0, 0)), (1 / 6, 2 / 3, 1 / 6),
                          (0.0, 0.5, 1.0), 3),
    "rk4": ButcherTableau("rk4", ((0, 0, 0, 0), (0.5, 0, 0, 0), (0, 0.5, 0, 0), (0, 0, 1.0, 0)),
                          (1 / 6, 1 / 3, 1 / 3, 1 / 6), (0.0, 0.5, 0.5, 1.0), 4),
    "semi_implicit_euler": SemiImplicitEuler(),
}


assert set(SCHEMES) == {m.value for m in Scheme}      # one name per scheme, both ways


def get(name: "Scheme | str"):
    try:
        return SCHEMES[Scheme(name).value]
    except ValueError:
        raise ValueError(f"unknown scheme {name!r}; expected one of {', '.join(SCHEMES)}") from None


def explicit_rk_step(tab: ButcherTableau, f, t, y, h):
    """One explicit RK step ``y + h sum b_i k_i`` for ``f(t, y)`` (symbolic or numeric).

    ``y`` is a vector, or a dict of blocks: then ``f`` takes and returns dicts with the
    same keys and every sum is formed block by block (the same operations per element, so
    the same numbers, without concatenating a stage's state or derivative)."""
    def axpy(a, c, b):          # a + c b, with c = h a_ij (or h b_i) formed once
        return {n: a[n] + c * b[n] for n in a} if isinstance(a, dict) else a + c * b
    k = []
    for i in range(tab.stages):
        yi = y
        for j in range(i):
            if tab.A[i][j] != 0:
                yi = axpy(yi, h * tab.A[i][j], k[j])
        k.append(f(t + tab.c[i] * h, yi))
    out = y
    for i in range(tab.stages):
        if tab.b[i] != 0:
            out = axpy(out, h * tab.b[i], k[i])
    return out
