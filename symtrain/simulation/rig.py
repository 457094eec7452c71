"""Coupler test rig: one coupling driven by a prescribed deflection, or an impact test.

The rig evaluates the same coupler law the train model maps over its couplings
(:meth:`Coupler.function`: ``f(delta, ddelta, s, p) -> (F, s_dot)``, sign convention of
:mod:`symtrain.components.coupler`: ``delta < 0`` buffer compression, ``F > 0`` tension),
with the catalogue (or train-file) parameters of one coupler type, exact or smooth.

* **Prescribed deflection** (:func:`drive`): ``delta(t)`` piecewise linear through the
  points of a history (:func:`cycle`, :func:`sine`, :func:`ramp`), the coupler's states
  (Maxwell elements) advanced by RK4 with ``delta`` linear within each step.  Reported: the
  force–deflection loop, the work put in (``F d(delta) > 0``), the work returned, their
  difference (dissipated over a closed cycle) and ratio; for couplers whose catalogue data
  define a loop by a friction ratio (draw gear hysteresis ``beta``: loading ``(1 + beta)``,
  unloading ``(1 - beta)`` times the mean curve) the same figures of that specified loop.
* **Impact** (:func:`impact`): a wagon of mass ``m`` at ``speed`` striking a fixed wall or a
  free wagon of mass ``m2`` at rest through the coupling, starting with the buffers just
  touching (``delta = 0``): the relative motion :math:`\\ddot\\delta = -F / m_{red}`,
  :math:`m_{red} = m m_2 / (m + m_2)` (``m`` for a wall), by RK4.  Reported: peak force,
  contact time, restitution (relative separation over approach speed), energy absorbed.

All in SI.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtrain.components._law import Law
from symtrain.components.base import COUPLERS
from symtrain.core import schemes
from symtrain.core.options import Smoothing
from symtrain.core.saved import SavedResult, finish_figure, labelled
from symtrain.simulation.plots import _pyplot

MAX_RIG_STEPS = 20_000_000    # one rig run (memory: a few doubles per step)
MAX_RIG_CYCLES = 100_000      # cycles of one prescribed history
MAX_RIG_DEFLECTION = 1.0      # [m] |amplitude|, |start|: far beyond any coupler's travel
MAX_RIG_RATE = 100.0          # [m/s] deflection rate (impacts are below 10 m/s)
MAX_RIG_FREQUENCY = 1e3       # [Hz]
MAX_IMPACT_SPEED = 10.0       # [m/s] 36 km/h: shunting impacts are below 15 km/h
RIG_MASS_RANGE = (1e3, 1e6)   # [kg] 1 t .. 1000 t: a striking or struck wagon (or a rake)
MAX_LOOP_BYTES = 256 * 2 ** 20  # a measured loop file (CSV text)
CHUNK = 50_000                # rig steps per call of the compiled loop: Ctrl-C is seen between calls
RK4 = schemes.get("rk4")      # the coupler states and the impact's relative motion


def _law(exact: bool) -> Law:
    return Law(Smoothing(enabled=not exact))


def _check_history(amplitude, start, cycles, rate=None, frequency=None):
    """Every number of a prescribed history finite and in range, before anything is allocated."""
    if not (np.isfinite(amplitude) and 0 < abs(amplitude) <= MAX_RIG_DEFLECTION):
        raise ValueError(f"amplitude {amplitude!r} m: expected a finite deflection, not 0, at most "
                         f"{MAX_RIG_DEFLECTION:g} m in size")
    if not (np.isfinite(start) and abs(start) <= MAX_RIG_DEFLECTION):
        raise ValueError(f"start {start!r} m: expected a finite deflection of at most {MAX_RIG_DEFLECTION:g} m")
    if not (isinstance(cycles, (int, np.integer)) and 1 <= cycles <= MAX_RIG_CYCLES):
        raise ValueError(f"cycles {cycles!r}: expected a whole number from 1 to {MAX_RIG_CYCLES}")
    if rate is not None and not (np.isfinite(rate) and 0 < rate <= MAX_RIG_RATE):
        raise ValueError(f"rate {rate!r} m/s: expected a finite rate > 0, at most {MAX_RIG_RATE:g} m/s")
    if frequency is not None and not (np.isfinite(frequency) and 0 < frequency <= MAX_RIG_FREQUENCY):
        raise ValueError(f"frequency {frequency!r} Hz: expected a finite frequency > 0, at most "
                         f"{MAX_RIG_FREQUENCY:g} Hz")


def cycle(amplitude: float, rate: float, cycles: int = 1, start: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Quasi-static triangle: ``start -> start + amplitude -> start``, ``cycles`` times, at
    ``rate`` [m/s].  Returns (t [s], delta [m]) knots."""
    _check_history(amplitude, start, cycles, rate=rate)
    T = abs(amplitude) / rate
    t = np.arange(2 * cycles + 1) * T
    d = start + amplitude * (np.arange(2 * cycles + 1) % 2)
    return t, d


def sine(amplitude: float, frequency: float, cycles: int = 1, start: float = 0.0,
         points_per_cycle: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """``start + amplitude sin(2 pi f t)`` over ``cycles`` periods, as knots."""
    _check_history(amplitude, start, cycles, frequency=frequency)
    if cycles * points_per_cycle > MAX_RIG_STEPS:
        raise ValueError(f"cycles {cycles}: {cycles * points_per_cycle:.3g} knots; at most {MAX_RIG_STEPS} "
                         f"({MAX_RIG_STEPS // points_per_cycle} cycles)")
    t = np.linspace(0.0, cycles / frequency, cycles * points_per_cycle + 1)
    return t, start + amplitude * np.sin(2 * np.pi * frequency * t)


def ramp(to: float, rate: float, start: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``start -> to`` at ``rate`` [m/s]."""
    _check_history(to - start, start, 1, rate=rate)
    return np.array([0.0, abs(to - start) / rate]), np.array([start, to])


@dataclass(frozen=True, repr=False)
class RigResult(SavedResult):
    """A rig run: time [s], deflection [m], deflection rate [m/s], force [N].  Saved as
    ``history.csv`` (at most 20 000 rows), ``trajectory.npz`` (every step), ``summary.json``
    and ``loop.png``."""

    FIGURE = "loop.png"
    SCALARS = ("coupler", "kind", "exact", "specified")

    coupler: str
    kind: str
    exact: bool
    t: np.ndarray
    delta: np.ndarray
    ddelta: np.ndarray
    F: np.ndarray
    specified: dict | None = None      # the catalogue loop's figures (J), where defined
    mean: np.ndarray | None = None     # [N] the catalogue's mean curve along delta, where defined

    @property
    def work(self) -> np.ndarray:
        """Work put into the coupling per step [J] (trapezoidal in delta)."""
        return 0.5 * (self.F[1:] + self.F[:-1]) * np.diff(self.delta)

    @property
    def input_energy(self) -> float:
        """[J] work put in (loading)."""
        w = self.work
        return float(w[w > 0].sum())

    @property
    def returned_energy(self) -> float:
        """[J] work given back (unloading)."""
        w = self.work
        return float(-w[w < 0].sum())

    @property
    def dissipated(self) -> float:
        """[J] put in minus given back (over a closed cycle: the loop area)."""
        return self.input_energy - self.returned_energy

    @property
    def ratio(self) -> float:
        """Dissipated over input energy [-]."""
        return self.dissipated / self.input_energy if self.input_energy > 0 else float("nan")

    def summary(self) -> dict:
        out = {"coupler": self.coupler, "kind": self.kind, "exact": self.exact, "steps": len(self.t) - 1,
               "max_tension_N": float(self.F.max()), "max_compression_N": float(-self.F.min()),
               "input_J": self.input_energy, "returned_J": self.returned_energy,
               "dissipated_J": self.dissipated, "ratio": self.ratio}
        if self.specified:
            out["specified"] = self.specified
        return out

    def report(self) -> str:
        r = self.summary()
        text = (f"{self.coupler} ({'exact' if self.exact else 'smooth'} law), {r['steps']} steps: "
                f"input {r['input_J'] / 1e3:.3f} kJ, returned {r['returned_J'] / 1e3:.3f} kJ, dissipated "
                f"{r['dissipated_J'] / 1e3:.3f} kJ ({100 * r['ratio']:.1f} %)")
        sp = r.get("specified")
        if sp and sp["input_J"] > 0:
            text += (f"\n  catalogue loop (beta {sp['beta']:.3f}): input {sp['input_J'] / 1e3:.3f} kJ, dissipated "
                     f"{sp['dissipated_J'] / 1e3:.3f} kJ; rig / catalogue: input {r['input_J'] / sp['input_J']:.3f}, "
                     f"dissipated {r['dissipated_J'] / sp['dissipated_J']:.3f}")
        return text

    def plot(self, path):
        return plot_loop(self, path)

    def _files(self, tmp) -> None:
        _history_files(self, tmp, {"mean": self.mean} if self.mean is not None else {})

    @classmethod
    def _from_saved(cls, folder, rec: dict, a: dict) -> "RigResult":
        return cls(rec["coupler"], rec["kind"], rec["exact"], a["t"], a["delta"], a["ddelta"], a["F"],
                   rec["specified"], a.get("mean"))


def _coupler(entry):
    cls = COUPLERS[entry.kind]
    return cls, np.asarray(cls.pack(dict(entry.params)), dtype=float)


def run_chunks(step: ca.Function, x0, n: int, per_step=(), fixed=(), loops: dict | None = None) -> np.ndarray:
    """``step(x, *columns, *fixed) -> x_next`` accumulated over ``n`` steps (the columns of
    each ``per_step`` array (rows, n) one per step), in calls of :data:`CHUNK` steps: the
    states after every step, (rows of x, n).  Ctrl-C stops it between two calls.  ``loops``
    keeps the accumulated Functions (by length) for the next call with the same ``step``
    (building one takes longer than running it)."""
    from symtrain.codegen.entry import interruptible
    loops = {} if loops is None else loops
    out, x = [], np.asarray(x0, dtype=float)
    with interruptible() as interrupted:
        for a in range(0, n, CHUNK):
            k = min(CHUNK, n - a)
            if k not in loops:
                loops[k] = step.mapaccum(f"{step.name()}_{k}", k)
            y = np.array(loops[k](x, *[np.asarray(c)[:, a:a + k] for c in per_step], *fixed))
            out.append(y)
            x = y[:, -1]
            if interrupted():
                break
    return np.hstack(out) if out else np.zeros((len(x), 0))


def _step_function(cls, law: Law) -> ca.Function:
    """RK4 of the coupler states over one step with delta linear in time."""
    f = cls.function(law)
    ns = len(cls.STATES)
    X, d0, dd, h = ca.SX.sym("X", ns + 1), ca.SX.sym("d0"), ca.SX.sym("dd"), ca.SX.sym("h")
    s = X[:ns] if ns else ca.SX(0, 1)            # states, then the force at the step's end
    p = ca.SX.sym("p", len(cls.RUNTIME))

    def rate(tau, x):
        return f(d0 + dd * tau, dd, x, p)[1]
    s1 = schemes.explicit_rk_step(RK4, rate, 0, s, h) if ns else s
    proj = cls.projection(law)
    if proj is not None:        # per-step state updates, as in the train model
        s1 = proj(d0 + dd * h, s1, p)
    F1 = f(d0 + dd * h, dd, s1, p)[0]
    return ca.Function("rig_step", [X, d0, dd, h, p], [ca.vertcat(s1, F1)])


def _tangent_step(cls, law: Law, k: int) -> ca.Function:
    """:func:`_step_function` with the forward tangents of its states and force along ``k``
    directions of the runtime vector: ``(Z, d0, dd, h, p, dP) -> Z_next`` with
    ``Z = [X; vec(dX/ds)]`` and ``dP`` the directions (nP x k, flattened by column)."""
    step = _step_function(cls, law)
    n1, nP = len(cls.STATES) + 1, len(cls.RUNTIME)
    Z, d0, dd, h = ca.SX.sym("Z", n1 * (1 + k)), ca.SX.sym("d0"), ca.SX.sym("dd"), ca.SX.sym("h")
    p, dP = ca.SX.sym("p", nP), ca.SX.sym("dP", nP * k)
    X, dX = Z[:n1], ca.reshape(Z[n1:], n1, k)
    Xn = step(X, d0, dd, h, p)
    dXn = ca.jacobian(Xn, X) @ dX + ca.jacobian(Xn, p) @ ca.reshape(dP, nP, k)
    return ca.Function("rig_tangent", [Z, d0, dd, h, p, dP], [ca.vertcat(Xn, ca.vec(dXn))])


def drive(entry, history, step: float = 1e-3, exact: bool = True) -> RigResult:
    """Drive coupler type ``entry`` (a catalogue :class:`Entry`) through ``history``
    (t, delta knots, e.g. :func:`cycle`) at a fixed ``step`` [s]."""
    t_k, d_k = (np.asarray(a, dtype=float) for a in history)
    if t_k.ndim != 1 or t_k.shape != d_k.shape or len(t_k) < 2 or np.any(np.diff(t_k) <= 0):
        raise ValueError("history: increasing times and one deflection per time")
    if not np.all(np.isfinite(d_k)) or not (0 < step <= 1.0):
        raise ValueError("history: finite deflections; step in (0, 1] s")
    n = int(np.ceil((t_k[-1] - t_k[0]) / step))
    if n > MAX_RIG_STEPS:
        raise ValueError(f"{n} steps; at most {MAX_RIG_STEPS} (raise the step)")
    t = t_k[0] + np.arange(n + 1) * step
    t[-1] = min(t[-1], t_k[-1])
    d = np.interp(t, t_k, d_k)
    h = np.diff(t)
    dd = np.diff(d) / h
    cls, p = _coupler(entry)
    law = _law(exact)
    step_fn = _step_function(cls, law)
    ns = len(cls.STATES)
    s0 = np.array(cls.initial_states(dict(entry.params), float(d[0])), dtype=float)
    out = run_chunks(step_fn, np.concatenate([s0, [0.0]]), n, (d[:-1][None, :], dd[None, :], h[None, :]), (p,))
    f = cls.function(law)
    F0 = float(f(d[0], dd[0], s0, p)[0])
    F = np.concatenate([[F0], out[ns, :]])
    rate = np.concatenate([[dd[0]], dd])
    spec, mean = _specified(cls, dict(entry.params), p, t, d)
    return RigResult(entry.name, entry.kind, exact, t, d, rate, F, spec, mean)


def _specified(cls, phys: dict, p, t, d) -> tuple[dict | None, np.ndarray | None]:
    """The catalogue loop along the same deflections: loading (1 + beta) x the mean curve,
    unloading (1 - beta) x, plus the viscous term c_v x rate where engaged, for couplers whose friction is a ratio ``beta`` of a mean curve
    (the draw gear of the UIC couplings on the tension side with the buffers apart, the
    DAC's draft gears both ways)."""
    if "beta" not in cls.RUNTIME:
        return None, None
    q = dict(zip(cls.RUNTIME, p))
    if "e" in q and (np.min(d) < 0.0):        # UIC: buffers in contact: not the draw gear's loop
        return None, None
    f = cls.function(_law(True))
    # the mean curve: no rate, the friction element unloaded (its anchor at the deflection)
    mean = np.array([float(f(x, 0.0, np.array(cls.initial_states(phys, float(x)), dtype=float), p)[0]) for x in d])
    beta = q["beta"]
    dm = 0.5 * (mean[1:] + mean[:-1])
    dx = np.diff(d)
    load = dm * dx > 0
    # the catalogue's small viscous term c_v acts where the gear is engaged (and is part of
    # the specification): + c_v |rate| |d delta| on both branches
    visc = q.get("c_v", 0.0) * dx * dx / np.maximum(np.diff(t), 1e-300) * (dm != 0)
    w_in = float(((1 + beta) * np.abs(dm * dx) + visc)[load].sum())
    w_out = float(((1 - beta) * np.abs(dm * dx) - visc)[~load].sum())
    return ({"input_J": w_in, "returned_J": w_out, "dissipated_J": w_in - w_out,
             "ratio": (w_in - w_out) / w_in if w_in > 0 else float("nan"), "beta": beta}, mean)


@dataclass(frozen=True, repr=False)
class ImpactResult(SavedResult):
    """An impact on the rig; saved like :class:`RigResult` (the figure: ``impact.png``)."""

    FIGURE = "impact.png"
    SCALARS = ("coupler", "mass", "other_mass", "speed")
    coupler: str
    mass: float                 # [kg] striking wagon
    other_mass: float | None    # [kg] struck wagon (None: a fixed wall)
    speed: float                # [m/s] approach speed
    t: np.ndarray
    delta: np.ndarray
    ddelta: np.ndarray
    F: np.ndarray

    @property
    def reduced_mass(self) -> float:
        m, m2 = self.mass, self.other_mass
        return m if m2 is None else m * m2 / (m + m2)

    @property
    def peak_force(self) -> float:
        """[N] largest compression force (positive)."""
        return float(-self.F.min())

    def _contact(self) -> tuple[int, int]:
        """Indices where the first compression phase (F < 0) starts and ends."""
        on = np.flatnonzero(self.F < 0)
        if not len(on):
            return 0, 0
        i0 = int(on[0])
        off = np.flatnonzero(self.F[i0:] >= 0)
        return i0, (i0 + int(off[0])) if len(off) else len(self.F) - 1

    @property
    def contact_time(self) -> float:
        """[s] duration of the first compression phase."""
        i0, i1 = self._contact()
        return float(self.t[i1] - self.t[i0])

    @property
    def restitution(self) -> float:
        """Relative separation speed when that phase ends, over the approach speed [-]."""
        return float(self.ddelta[self._contact()[1]] / self.speed)

    @property
    def absorbed(self) -> float:
        """[J] relative kinetic energy lost in that phase: (1 - e^2) m_red v^2 / 2."""
        return float(0.5 * self.reduced_mass * (self.speed ** 2 - self.ddelta[self._contact()[1]] ** 2))

    def summary(self) -> dict:
        return {"coupler": self.coupler, "mass_kg": self.mass, "other_mass_kg": self.other_mass,
                "speed_m_s": self.speed, "peak_force_N": self.peak_force, "contact_time_s": self.contact_time,
                "restitution": self.restitution, "absorbed_J": self.absorbed}

    def report(self) -> str:
        other = "a wall" if self.other_mass is None else f"{self.other_mass / 1e3:g} t at rest"
        return (f"{self.coupler}: impact of {self.mass / 1e3:g} t at {self.speed * 3.6:.2f} km/h on {other}: "
                f"peak {self.peak_force / 1e3:.1f} kN, contact {self.contact_time * 1e3:.1f} ms, "
                f"restitution {self.restitution:.3f}, absorbed {self.absorbed / 1e3:.2f} kJ")

    def plot(self, path):
        """Force against deflection and against time (the compression phase shaded)."""
        plt = _pyplot()
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        ax[0].plot(self.delta * 1e3, self.F / 1e3)
        ax[0].set_xlabel("deflection [mm] (< 0: buffers compressed)")
        ax[0].set_ylabel("coupler force [kN]")
        i0, i1 = self._contact()
        ax[1].plot(self.t * 1e3, self.F / 1e3)
        ax[1].axvspan(self.t[i0] * 1e3, self.t[i1] * 1e3, alpha=0.15, label="contact")
        ax[1].set_xlabel("time [ms]")
        ax[1].legend(fontsize=8)
        for a in ax:
            a.grid(alpha=0.3)
        fig.suptitle(self.report().split(": ", 1)[1], fontsize=9)
        return finish_figure(plt, fig, path)

    def _files(self, tmp) -> None:
        _history_files(self, tmp, {})

    @classmethod
    def _from_saved(cls, folder, rec: dict, a: dict) -> "ImpactResult":
        return cls(rec["coupler"], rec["mass"], rec["other_mass"], rec["speed"], a["t"], a["delta"], a["ddelta"],
                   a["F"])


HISTORY_ROWS = 20_000     # rows of a rig's history.csv at most (trajectory.npz keeps every step)


def _history_files(res, tmp, extra: dict) -> None:
    """A rig run's ``history.csv`` (every k-th step, at most :data:`HISTORY_ROWS` rows) and
    ``trajectory.npz`` (every step, SI)."""
    import csv
    with open(tmp / "history.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "deflection_m", "rate_m_s", "force_N"])
        stride = max(1, len(res.t) // HISTORY_ROWS)
        for k in range(0, len(res.t), stride):
            w.writerow([f"{res.t[k]:.9g}", f"{res.delta[k]:.9g}", f"{res.ddelta[k]:.9g}", f"{res.F[k]:.9g}"])
    np.savez_compressed(tmp / "trajectory.npz", t=res.t, delta=res.delta, ddelta=res.ddelta, F=res.F, **extra)


def impact(entry, mass: float, speed: float, other_mass: float | None = None, step: float = 1e-4,
           duration: float = 2.0, exact: bool = True) -> ImpactResult:
    """A wagon of ``mass`` [kg] at ``speed`` [m/s] strikes a wall (``other_mass=None``) or a
    free wagon at rest through coupler type ``entry``; buffers touching at t = 0."""
    lo, hi = RIG_MASS_RANGE
    for flag, m in (("--mass", mass), ("--other-mass", other_mass)):
        if m is not None and not (np.isfinite(m) and lo <= m <= hi):
            raise ValueError(f"{flag} {m / 1e3:g} t: expected a wagon's mass from {lo / 1e3:g} t to {hi / 1e3:g} t")
    if not (np.isfinite(speed) and 0 < speed <= MAX_IMPACT_SPEED):
        raise ValueError(f"--speed {speed * 3.6:g} km/h: expected an approach speed > 0, at most "
                         f"{MAX_IMPACT_SPEED * 3.6:g} km/h")
    if not (0 < step <= 1e-2) or not (0 < duration <= 600):
        raise ValueError(f"impact: --step {step * 1e3:g} ms, --duration {duration:g} s: expected a step in "
                         "(0, 10 ms] and a duration in (0, 600 s]")
    n = int(np.ceil(duration / step))
    if n > MAX_RIG_STEPS:
        raise ValueError(f"{n} steps; at most {MAX_RIG_STEPS}")
    cls, p = _coupler(entry)
    f = cls.function(_law(exact))
    ns = len(cls.STATES)
    m_red = mass if other_mass is None else mass * other_mass / (mass + other_mass)
    X, h, P = ca.SX.sym("X", 2 + ns + 1), ca.SX.sym("h"), ca.SX.sym("p", len(cls.RUNTIME))

    def rhs(x):
        F, sd = f(x[0], x[1], x[2:2 + ns], P)
        return ca.vertcat(x[1], -F / m_red, sd if ns else ca.SX(0, 1)), F
    x = X[:2 + ns]                       # delta, ddelta, coupler states; then the force
    x1 = schemes.explicit_rk_step(RK4, lambda _t, y: rhs(y)[0], 0, x, h)
    proj = cls.projection(_law(exact))
    if proj is not None and ns:
        x1 = ca.vertcat(x1[:2], proj(x1[0], x1[2:2 + ns], P))
    _, F1 = rhs(x1)
    step_fn = ca.Function("rig_impact_step", [X, h, P], [ca.vertcat(x1, F1)])
    s0 = np.array(cls.initial_states(dict(entry.params), 0.0), dtype=float)
    x0 = np.concatenate([[0.0, -speed], s0, [0.0]])
    out = run_chunks(step_fn, x0, n, (), (step, p))
    t = np.arange(n + 1) * step
    d = np.concatenate([[0.0], out[0]])
    dd = np.concatenate([[-speed], out[1]])
    F = np.concatenate([[float(f(0.0, -speed, s0, p)[0])], out[2 + ns]])
    res = ImpactResult(entry.name, mass, other_mass, speed, t, d, dd, F)
    if F[res._contact()[1]] < 0:
        raise ValueError(f"impact: the buffers are still in contact at the end of the {duration:g} s simulated "
                         "(duration): the restitution and the energy absorbed are not known yet; raise the duration")
    return res


def plot_loop(res: RigResult, path) -> None:
    """The force–deflection loop (and the specified one, where defined) to ``path``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(res.delta * 1e3, res.F / 1e3, label=f"{res.coupler} ({'exact' if res.exact else 'smooth'} law)")
    if res.mean is not None:
        beta = res.specified["beta"]
        for sgn, lab in ((1, "catalogue loading (1 + beta) x mean"), (-1, "catalogue unloading (1 - beta) x mean")):
            ax.plot(res.delta * 1e3, (1 + sgn * beta) * res.mean / 1e3, "--", lw=0.8, label=lab)
    ax.set_xlabel("deflection [mm] (< 0: buffers compressed)")
    ax.set_ylabel("coupler force [kN] (> 0: tension)")
    r = res.summary()
    ax.set_title(f"input {r['input_J'] / 1e3:.2f} kJ, dissipated {r['dissipated_J'] / 1e3:.2f} kJ "
                 f"({100 * r['ratio']:.1f} %)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish_figure(plt, fig, path)


@dataclass(frozen=True, repr=False)
class FitResult(SavedResult):
    """Catalogue parameters fitted to a measured force–deflection history, with the history
    itself (``t`` [s], ``delta`` [m], ``F_meas`` [N]).  Saved as ``coupler_types.yaml`` (the
    fitted type, ready to paste under ``coupler_types:``), ``trajectory.npz`` (the measured
    history and the fitted law driven through it), ``summary.json`` and ``fit.png``."""

    FIGURE = "fit.png"
    SCALARS = ("coupler", "kind", "names", "start", "values", "params", "rms", "rms_start", "peak",
               "evaluations", "status")

    coupler: str
    names: tuple            # the fitted physical parameters
    start: dict             # their starting values (SI)
    values: dict            # the fitted values (SI)
    rms: float              # [N] residual RMS at the fit
    rms_start: float        # [N] at the start
    peak: float             # [N] largest |measured force|
    evaluations: int
    status: str
    entry: object           # the coupler type with the fitted values
    t: np.ndarray | None = None        # [s] the measured history
    delta: np.ndarray | None = None    # [m]
    F_meas: np.ndarray | None = None   # [N]
    source: str = ""        # the measured loop's file, as named
    F_fitted: np.ndarray | None = None  # [N] the fitted type's EXACT law driven through the measured deflections

    @property
    def rms_exact(self) -> float:
        """[N] residual RMS of the exact law with the fitted values (what the simulator will do
        with them; the fit itself minimises the smooth law's residual by default)."""
        return float(np.sqrt(np.mean((self.F_fitted[1:] - self.F_meas[1:]) ** 2)))

    @property
    def kind(self) -> str:
        return self.entry.kind

    @property
    def params(self) -> dict:
        """Every parameter of the fitted type (SI)."""
        return {k: float(v) for k, v in self.entry.params.items()}

    def summary(self) -> dict:
        return {"coupler": self.coupler, "fitted": self.values, "start": self.start, "rms_N": self.rms,
                "rms_exact_N": self.rms_exact, "rms_start_N": self.rms_start, "rms_relative": self.rms / self.peak if self.peak else float("nan"),
                "evaluations": self.evaluations, "status": self.status}

    def report(self) -> str:
        n = "" if self.t is None else f"{len(self.t)} samples, "
        src = f" to {self.source}" if self.source else ""
        lines = [f"{self.coupler}: fitted{src} ({n}{self.evaluations} evaluations): residual RMS "
                 f"{self.rms / 1e3:.2f} kN ({100 * self.rms / self.peak:.2f} % of the peak; "
                 f"{self.rms_start / 1e3:.2f} kN with the catalogue values); the exact law with the fitted "
                 f"values: {self.rms_exact / 1e3:.2f} kN"]
        return "\n".join(lines + [f"  {k}: {self.start[k]:.6g} -> {v:.6g}" for k, v in self.values.items()])

    def coupler_types(self) -> str:
        """The fitted type as a ``coupler_types:`` entry of a train file (YAML text, units as
        the catalogue writes them), named ``<coupler>_fitted`` on the base ``<coupler>``."""
        import yaml

        from symtrain.input.units import in_unit
        dims = {p.name: p.dimension for p in COUPLERS[self.kind].PARAMS}
        text = {k: in_unit(v, None, dims[k]) for k, v in self.values.items()}
        fitted = {f"{self.coupler}_fitted": {"base": self.coupler, "params": {
            k: (float(t) if dims[k] == "ratio" else t) for k, t in text.items()}}}
        return ("# fitted by symtrain rig --fit; paste under coupler_types: in a train file\n"
                + yaml.safe_dump(fitted, sort_keys=False))

    def plot(self, path):
        return plot_fit(self.t, self.delta, self.F_meas, self, path)

    def _files(self, tmp) -> None:
        (tmp / "coupler_types.yaml").write_text(self.coupler_types())
        np.savez_compressed(tmp / "trajectory.npz", t=self.t, delta=self.delta, F_meas=self.F_meas,
                            F_fitted=self.F_fitted)

    def _record(self) -> dict:
        return {**super()._record(), "source": self.source}

    @classmethod
    def _from_saved(cls, folder, rec: dict, a: dict) -> "FitResult":
        from types import MappingProxyType

        from symtrain.input.catalogue import Entry
        entry = Entry(rec["coupler"], rec["kind"], MappingProxyType(dict(rec["params"])))
        own = ("coupler", "start", "values", "rms", "rms_start", "peak", "evaluations", "status", "source")
        return cls(names=tuple(rec["names"]), entry=entry, t=a["t"], delta=a["delta"], F_meas=a["F_meas"],
                   F_fitted=a["F_fitted"], **{k: rec[k] for k in own})


DEFAULT_FIT = {"uic_screw": ("drawgear_preload", "drawgear_stiffness", "drawgear_hysteresis"),
               "uic_static_buffers": ("drawgear_preload", "drawgear_stiffness", "drawgear_hysteresis"),
               "dac": ("draftgear_preload", "draftgear_stiffness_initial", "draftgear_stiffness_final",
                       "unloading_ratio"),
               "linear": ("stiffness", "damping")}


def read_loop(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A measured loop from CSV: columns ``t_s`` (optional), ``deflection_m``, ``force_N``
    (header required; the rig's own ``history.csv`` qualifies).  Without times the points
    are taken 1 mm/s apart (quasi-static)."""
    import os
    import stat
    try:
        st = os.stat(path)
    except OSError as err:
        raise ValueError(f"{path}: {err.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path}: not a regular file")
    if st.st_size > MAX_LOOP_BYTES:
        raise ValueError(f"{path}: {st.st_size / 2 ** 20:.1f} MiB; a measured loop is at most "
                         f"{MAX_LOOP_BYTES / 2 ** 20:g} MiB of CSV")
    from symtrain.core.files import csv_rows
    try:
        rows = csv_rows(path, MAX_RIG_STEPS + 1)
    except ValueError as err:
        raise ValueError(f"{path}: not a CSV table of numbers: {err}") from None
    if len(rows) < 3:
        raise ValueError(f"{path}: expected a header and at least two rows")
    head = [h.strip() for h in rows[0]]
    dup = sorted({h for h in head if head.count(h) > 1})
    if dup:
        raise ValueError(f"{path}: column {', '.join(map(repr, dup))} given more than once")
    for col in ("deflection_m", "force_N"):
        if col not in head:
            raise ValueError(f"{path}: no column {col!r} (header: {', '.join(head)})")
    try:
        data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    if data.ndim != 2 or data.shape[1] != len(head) or not np.all(np.isfinite(data)):
        raise ValueError(f"{path}: every row needs {len(head)} finite numbers")
    d, F = data[:, head.index("deflection_m")], data[:, head.index("force_N")]
    if "t_s" in head:
        t = data[:, head.index("t_s")]
    else:
        t = np.concatenate([[0.0], np.cumsum(np.maximum(np.abs(np.diff(d)), 1e-9) / 1e-3)])
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{path}: times must increase")
    return t, d, F


def fit(entry, t, delta, F_meas, names=None, exact: bool = False, source: str = "") -> FitResult:
    """Least-squares fit of the physical parameters ``names`` of coupler type ``entry`` to
    a measured history (``t``, ``delta``, ``F_meas``): the rig drives the same law through
    the measured deflections (one step per sample), the residual is F_model - F_meas at
    the samples, its Jacobian with respect to the runtime vector comes from CasADi (the smooth
    variant by default: the exact clips have zero or no derivative at the switches) and is
    chained with the packing's (central differences of ``pack``)."""
    from dataclasses import replace
    from types import MappingProxyType

    from scipy.optimize import least_squares
    cls = COUPLERS[entry.kind]
    names = tuple(names or DEFAULT_FIT.get(entry.kind, ()))
    known = {p.name for p in cls.PARAMS}
    bad = [n for n in names if n not in known]
    if not names or bad:
        raise ValueError(f"fit: parameters {bad or '(none)'} not of a {entry.kind} coupler; it has "
                         f"{', '.join(sorted(known))}")
    t, delta, F_meas = (np.asarray(a, dtype=float) for a in (t, delta, F_meas))
    n = len(t) - 1
    if n < len(names) or n > MAX_RIG_STEPS:
        raise ValueError(f"fit: {n + 1} samples for {len(names)} parameters")
    h = np.diff(t)
    dd = np.diff(delta) / h
    law = _law(exact)
    ns, k = len(cls.STATES), len(names)
    step, tangent = _step_function(cls, law), _tangent_step(cls, law, k)
    loops, tangent_loops = {}, {}
    columns = (delta[:-1][None, :], dd[None, :], h[None, :])
    base = dict(entry.params)
    x0 = np.array([float(base[k]) for k in names])
    scale = np.where(np.abs(x0) > 0, np.abs(x0), 1.0)

    def phys(x):
        return {**base, **{k: float(v) for k, v in zip(names, x * scale)}}

    def packed(x):
        """The runtime vector and the initial states (with the rig's force slot) at ``x``."""
        ph = phys(x)
        return (np.asarray(cls.pack(ph), dtype=float),
                np.concatenate([np.asarray(cls.initial_states(ph, float(delta[0])), dtype=float), [0.0]]))
    count = [0]

    def residual(x):
        count[0] += 1
        p, s0 = packed(x)
        return (run_chunks(step, s0, n, columns, (p,), loops)[ns] - F_meas[1:]) / peak

    def jacobian(x):
        # the packing's (and the initial states') derivative by central differences, the
        # law's by forward tangents along those k directions only, in Ctrl-C-able chunks
        p, s0 = packed(x)
        dP, dS = np.zeros((len(p), k)), np.zeros((len(s0), k))
        for j in range(k):
            e = 1e-6 * max(abs(x[j]), 1.0)
            xp, xm = x.copy(), x.copy()
            xp[j] += e
            xm[j] -= e
            (pp, sp), (pm, sm) = packed(xp), packed(xm)
            dP[:, j], dS[:, j] = (pp - pm) / (2 * e), (sp - sm) / (2 * e)
        z = run_chunks(tangent, np.concatenate([s0, dS.ravel(order="F")]), n, columns,
                       (p, dP.ravel(order="F")), tangent_loops)
        n1 = ns + 1
        return np.column_stack([z[n1 * (1 + j) + ns] for j in range(k)]) / peak
    peak = float(np.max(np.abs(F_meas)))
    if not (peak > 0 and np.ptp(delta) > 0):
        raise ValueError("the loop has no force or no deflection: nothing to fit")
    spec = {p.name: p for p in cls.PARAMS}
    lo_n = np.array([spec[k].minimum for k in names]) / scale
    hi_n = np.array([spec[k].maximum for k in names]) / scale
    r0 = residual(np.ones(len(names)))
    from symtrain.codegen.entry import interruptible
    with interruptible() as interrupted:
        def checked(f):
            def g(x):
                if interrupted():
                    raise KeyboardInterrupt
                return f(x)
            return g
        sol = least_squares(checked(residual), np.ones(len(names)), jac=checked(jacobian), bounds=(lo_n, hi_n),
                            x_scale="jac")
    values = {k: float(v) for k, v in zip(names, sol.x * scale)}
    fitted = replace(entry, params=MappingProxyType({**base, **values}))
    rms = float(np.sqrt(np.mean((sol.fun * peak) ** 2)))
    return FitResult(coupler=entry.name, names=names, start={k: float(base[k]) for k in names}, values=values,
                     rms=rms, rms_start=float(np.sqrt(np.mean((r0 * peak) ** 2))), peak=peak, evaluations=count[0],
                     status=sol.message, entry=fitted, t=t, delta=delta, F_meas=F_meas, source=str(source),
                     F_fitted=exact_at_samples(fitted, t, delta))


def exact_at_samples(entry, t, delta) -> np.ndarray:
    """[N] coupler type ``entry``'s exact law driven through the deflections ``delta`` at
    times ``t``, at those times."""
    run = drive(entry, (t, delta), step=float(np.min(np.diff(t))))
    return np.interp(t, run.t, run.F)


def plot_fit(t, delta, F_meas, res: FitResult, path) -> None:
    """Measured and fitted loops (the fitted type driven through the measured deflections)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(np.asarray(delta) * 1e3, np.asarray(F_meas) / 1e3, ".", ms=2, label="measured")
    ax.plot(np.asarray(delta) * 1e3, res.F_fitted / 1e3, lw=1, label="fitted (exact law)")
    labelled(ax, "deflection [mm]", "coupler force [kN]",
             f"{res.coupler}: residual RMS {res.rms / 1e3:.2f} kN (exact law {res.rms_exact / 1e3:.2f} kN)", fontsize=10)
    return finish_figure(plt, fig, path)


__all__ = ["cycle", "sine", "ramp", "drive", "impact", "fit", "read_loop", "RigResult", "ImpactResult",
           "FitResult", "plot_loop", "plot_fit"]
