"""Matplotlib figures of a :class:`~symtrain.simulation.results.Result` (Agg backend, files only)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    """matplotlib with the Agg backend, imported on first use (``import symtrain`` and
    study workers that never plot do not pay for it)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _finish(ax, xlabel, ylabel, fontsize=None, ncol=1):
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=fontsize, ncol=ncol)
    ax.grid(alpha=0.3)
    return ax


def plot_coupler_forces(res, ax=None, n=6):
    """Time histories of the couplers with the largest tension and compression."""
    plt = _pyplot()
    ax = ax or plt.figure(figsize=(9, 4.5)).gca()
    picks = list(dict.fromkeys(list(np.argsort(res.max_tension)[-n // 2:][::-1]) +
                               list(np.argsort(res.max_compression)[-n // 2:][::-1])))
    for i in picks:
        ax.plot(res.t, res["F"][:, i] / 1e3, label=res.couplers[i], lw=1)
    return _finish(ax, "time [s]", "coupler force [kN] (+ tension)", 7, ncol=2)


def plot_extremes(res, ax=None):
    """Max tension and max compression along the train."""
    plt = _pyplot()
    ax = ax or plt.figure(figsize=(9, 4.5)).gca()
    x = res.coupler_position_m
    ax.plot(x, res.max_tension / 1e3, "o-", ms=3, label="max tension")
    ax.plot(x, -res.max_compression / 1e3, "s-", ms=3, label="max compression (negative)")
    for k, (name, pos) in enumerate((n, p) for n, p in zip(res.vehicles, res.vehicle_position_m)
                                    if n in res.locomotives):
        ax.axvline(pos, color="0.5", lw=0.8, ls=":", label="locomotive" if k == 0 else None)
    return _finish(ax, "position of the coupling behind the head [m]", "force [kN] (+ tension)")


def plot_speed(res, ax=None):
    plt = _pyplot()
    ax = ax or plt.figure(figsize=(9, 4.5)).gca()
    ax.plot(res.t, res["v"][:, 0] * 3.6, label="head")
    ax.plot(res.t, res["v"][:, -1] * 3.6, label="tail")
    if res.meta.get("pid", True):       # a brake or command manoeuvre has no target speed
        ax.plot(res.t, res["v_ref"][:, 0] * 3.6, "k--", lw=1, label="target")
    return _finish(ax, "time [s]", "speed [km/h]")


def plot_pressure_along(res, ax=None, times=None):
    """Brake-pipe (dashed) and cylinder (solid) pressure along the train at chosen times
    (default: the file's ``simulation.pressure_plot_times``)."""
    plt = _pyplot()
    ax = ax or plt.figure(figsize=(9, 4.5)).gca()
    times = times or res.meta.get("pressure_plot_times") or (1.0, 2.0, 5.0, 10.0, 20.0)
    idx = np.arange(len(res.vehicles))
    for t in times:
        if t > res.t[-1]:
            continue
        k = int(np.searchsorted(res.t, t))
        line, = ax.plot(idx, res["p_bc"][k] / 1e5, "-", label=f"BC, t = {t:g} s")
        ax.plot(idx, res["p_bp"][k] / 1e5, "--", color=line.get_color(), lw=1)
    return _finish(ax, "vehicle (from the head)", "pressure [bar] (solid: cylinder, dashed: pipe)", 7)


def plot_pressure_time(res, ax=None):
    """Pipe and cylinder pressure of the head, middle and tail vehicles over time."""
    plt = _pyplot()
    ax = ax or plt.figure(figsize=(9, 4.5)).gca()
    n = len(res.vehicles)
    for k in sorted({1 if n > 1 else 0, n // 2, n - 1}):
        line, = ax.plot(res.t, res["p_bc"][:, k] / 1e5, "-", label=f"BC {res.vehicles[k]}")
        ax.plot(res.t, res["p_bp"][:, k] / 1e5, "--", color=line.get_color(), lw=1)
    return _finish(ax, "time [s]", "pressure [bar] (solid: cylinder, dashed: pipe)", 7)


def plot_all(res, folder: Path):
    plt = _pyplot()
    figs = [("coupler_forces", plot_coupler_forces), ("extremes", plot_extremes), ("speed", plot_speed)]
    if res.meta.get("braking"):
        figs += [("pressure_along_train", plot_pressure_along), ("pressure_time", plot_pressure_time)]
    for name, fn in figs:
        ax = fn(res)
        ax.set_title(f"{res.train_name}: {name.replace('_', ' ')}")
        ax.figure.tight_layout()
        ax.figure.savefig(Path(folder) / f"{name}.png", dpi=110)
        plt.close(ax.figure)
