"""The track's speed limits: the plan's blended line speed (:func:`_speed_limit`), the line
speed and its excess along a train in the exact run, a limit held until the rear has passed
it, and when a run passes given positions."""
from __future__ import annotations

import casadi as ca
import numpy as np

from symtrain.components._law import Law
from symtrain.components.locomotive import Driver

LIMIT_BLEND = 5.0    # [m] width of the speed-limit steps in the plan
LIMIT_LEAD = 15.0    # [m] the plan sees a restriction this much earlier (and later at the rear)
LIMIT_SHARPNESS = 50.0  # [s/m] soft minimum of the line speed over the train: below the least by <= log(N+2)/50 m/s


def _speed_limit(law: Law, s, table, cap):
    """Line speed at the positions ``s`` (a column) from the pack's limit table, its steps
    blended over :data:`LIMIT_BLEND` metres by the (smooth) law's Heaviside."""
    col = Driver.LIMITS.split(table, cap)
    starts, changes = col["s_limit"], col["dv_limit"]
    n = s.shape[0]
    return ca.mtimes(law.step(ca.repmat(s.T, cap, 1) - ca.repmat(starts, 1, n), LIMIT_BLEND).T, changes)


def line_speed(track, x) -> np.ndarray:
    """The line speed limit [m/s] at the positions ``x`` [m] (numbers; the first section's
    limit holds before it, no limit on a track without any)."""
    sec = sorted(track.speed_limits)
    if not sec:
        return np.full(np.shape(x), np.inf)
    starts = np.array([a for a, _ in sec])
    vals = np.array([v for _, v in sec])
    return vals[np.clip(np.searchsorted(starts, x, side="right") - 1, 0, len(sec) - 1)]


def speed_excess(track, x_lead, v_lead, off) -> float:
    """Largest relative excess of the speed over the line speed anywhere along the train,
    max (v - v_lim) / v_lim (<= 0: kept), vehicle ``j`` at ``x_lead - off[j]`` [m]: a
    restriction holds while any vehicle is in it, also one shorter than the train."""
    lim = np.min(line_speed(track, np.subtract.outer(np.asarray(x_lead), np.asarray(off))), axis=1)
    v = np.asarray(v_lead, dtype=float)
    ratio = np.divide(v - lim, lim, out=np.full_like(v, -1.0), where=np.isfinite(lim) & (lim > 0))   # no limit: kept
    return float(np.max(ratio))


def held_until_rear(speed_limits, length: float) -> tuple:
    """Line speed sections ``((s_from, v_max), ...)`` [m, m/s] as the head must keep them
    for a train ``length`` [m] long: a section's limit holds until the rear has left it
    (from its start to its end + ``length``), the lowest where they overlap."""
    sec = sorted(speed_limits)
    if not sec:
        return ()
    ends = [b[0] for b in sec[1:]] + [np.inf]
    cuts = sorted({s0 for s0, _ in sec} | {e + length for e in ends if np.isfinite(e)})

    def at(x):
        return min(v for (s0, v), e in zip(sec, ends) if s0 <= x < e + length)
    out = []
    for x in cuts:
        v = at(x)
        if not out or out[-1][1] != v:
            out.append((float(x), float(v)))
    return tuple(out)


def passing_times(t, x, positions) -> np.ndarray:
    """When a run (times ``t`` [s], head positions ``x`` [m] from its start) first reaches each
    position [m] (linear between samples; nan if it never does)."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    out = np.full(len(positions), np.nan)
    for j, p in enumerate(positions):
        k = np.flatnonzero(x >= p)
        if k.size:
            k = int(k[0])
            out[j] = t[0] if k == 0 else t[k - 1] + (p - x[k - 1]) / (x[k] - x[k - 1]) * (t[k] - t[k - 1])
    return out
