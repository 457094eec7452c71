"""A bounded cache for pure functions of values.

Packing a train's runtime vectors runs once per candidate in an optimisation (hundreds per
train, two manoeuvres each) and recomputes the same per-vehicle and per-coupler columns
every time: the candidates are rearrangements of the same vehicles.  :func:`memo` keeps
those results, keyed on the **values** of the arguments (never on object identity), so a
changed input can never meet a stale result.
"""
from __future__ import annotations

import functools

import numpy as np

MEMO_SIZE = 4096     # results kept per function (then it starts afresh): a few MB at most


def frozen(x):
    """``x`` read-only: numpy arrays become non-writeable views, lists tuples (a cached
    result is shared by every caller)."""
    if isinstance(x, np.ndarray):
        x = x.view()
        x.flags.writeable = False
        return x
    if isinstance(x, (list, tuple)):
        return tuple(frozen(e) for e in x)
    return x


def memo(fn):
    """``fn`` (a pure function of its positional arguments) with its results kept per
    argument values.  An unhashable argument (e.g. a list a user put into a parameter)
    calls ``fn`` through, uncached.  Results are returned read-only (:func:`frozen`).

    Keys compare as Python values compare: 0.0 and -0.0 are one key, so a result computed
    for one may carry the other zero's sign where it passes a zero through (numerically
    equal); a NaN matches only the same NaN object.
    """
    store: dict = {}

    @functools.wraps(fn)
    def cached(*args):
        try:
            return store[args]
        except KeyError:
            pass
        except TypeError:                 # an unhashable argument
            return fn(*args)
        out = frozen(fn(*args))
        if len(store) >= MEMO_SIZE:
            store.clear()
        store[args] = out
        return out

    cached.cache_clear = store.clear
    cached.cache_size = lambda: len(store)
    return cached


class _Items(tuple):
    """Sorted items of a mapping, hashed once (a key made once per train, looked up per
    vehicle)."""

    def __hash__(self):
        try:
            return self._hash
        except AttributeError:
            self._hash = tuple.__hash__(self)
            return self._hash


def value_key(mapping) -> tuple:
    """A hashable value of a flat mapping of numbers and strings (its sorted items)."""
    return _Items(sorted(mapping.items()))
