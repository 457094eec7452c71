"""Integration schemes as data: tableau properties and convergence order."""
import numpy as np
import pytest

from symtrain.core import schemes

RK = [s for s in schemes.SCHEMES.values() if isinstance(s, schemes.ButcherTableau)]


@pytest.mark.parametrize("tab", RK, ids=lambda t: t.name)
def test_tableau_order_conditions(tab):
    A, b, c = np.array(tab.A, float), np.array(tab.b, float), np.array(tab.c, float)
    assert np.allclose(A.sum(axis=1), c)          # row-sum condition
    conds = {1: [b.sum() - 1],
             2: [b @ c - 1 / 2],
             3: [b @ c ** 2 - 1 / 3, b @ A @ c - 1 / 6],
             4: [b @ c ** 3 - 1 / 4, b @ (c * (A @ c)) - 1 / 8, b @ A @ c ** 2 - 1 / 12, b @ A @ A @ c - 1 / 24]}
    for p in range(1, tab.order + 1):
        assert np.allclose(conds[p], 0, atol=1e-14), (tab.name, p)
    if tab.order < 4:  # the next order's conditions fail: the order is not understated
        assert not np.allclose(conds[tab.order + 1], 0, atol=1e-10)


@pytest.mark.parametrize("tab", RK, ids=lambda t: t.name)
def test_convergence_order_on_oscillator(tab):
    # y'' = -y as a first-order system; exact solution cos/sin
    f = lambda t, y: np.array([y[1], -y[0]])  # noqa: E731
    errs = []
    for n in (40, 80, 160):
        h, y = 2.0 / n, np.array([1.0, 0.0])
        for k in range(n):
            y = schemes.explicit_rk_step(tab, f, k * h, y, h)
        errs.append(abs(y[0] - np.cos(2.0)))
    p = np.log2(errs[1] / errs[2])
    assert p == pytest.approx(tab.order, abs=0.15)


def test_unknown_scheme_is_named():
    with pytest.raises(ValueError, match="unknown scheme 'rk9'"):
        schemes.get("rk9")


def test_bad_tableau_rejected():
    with pytest.raises(ValueError):
        schemes.ButcherTableau("implicit", ((0.5,),), (1.0,), (0.5,), 1)
