"""Brake pressures computed by another program, as a time series per vehicle.

``brake: {model: series, file: pressures.csv}`` feeds the cylinder (and pipe) pressures of
every vehicle to the train instead of solving the brake — the paper's "separate code".

* CSV: a header ``t [s], p_bc.<vehicle> [bar], ..., p_bp.<vehicle> [bar], ...`` with one
  ``p_bc`` column per vehicle (the train's vehicle names: ``loco1``, ``wagon001``, ...) and
  optionally one ``p_bp`` column per vehicle; every column states its unit in brackets
  (any pressure unit; time in s, ms or min); gauge pressures.
* npz: arrays ``t`` [s], ``p_bc`` (K x N) [Pa gauge] and optionally ``p_bp`` (K x N),
  columns in the train's vehicle order.

Times must increase; a non-uniform grid is resampled linearly onto a uniform one (its
smallest spacing).  The series must cover the run; before its first time and after its
last the first and last values hold.  Without ``p_bp`` the pipe pressure is recorded as
zero gauge (it does not act on the train).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from symtrain.core.errors import InputError
from symtrain.core.limits import MAX_FILE_BYTES
from symtrain.input.units import UnitError, parse_quantity

MAX_SERIES_SAMPLES = 2_000_000      # rows of an external series (x 2 N values in memory)
# [Pa] gauge: a cylinder is at or above the atmosphere (to 0.01 bar), a pipe above vacuum; neither above 20 bar
GAUGE_RANGE = {"p_bc": (-1e3, 20e5), "p_bp": (-1.01325e5, 20e5)}


@dataclass(frozen=True, eq=False)
class PressureSeries:
    """Gauge pressures [Pa] on a uniform grid: ``t0 + k dt``; ``values`` (K, 2N) holds the
    cylinder pressures of every vehicle, then the pipe pressures (the kernel's layout)."""

    t0: float
    dt: float
    values: np.ndarray
    source: str

    @property
    def t_end(self) -> float:
        return self.t0 + self.dt * (len(self.values) - 1)


_HEAD = re.compile(r"^\s*([A-Za-z_][\w.\-]*)\s*\[\s*([^\]]+?)\s*\]\s*$")


def read_series(path: Path, vehicles: list[str], file, where: str) -> PressureSeries:
    """Read and check an external pressure series for a train with ``vehicles`` (names)."""
    if not path.is_file():
        raise InputError(file, where, f"pressure series {path} not found")
    if path.stat().st_size > 64 * MAX_FILE_BYTES:
        raise InputError(file, where, f"pressure series {path} is larger than {64 * MAX_FILE_BYTES / 2 ** 20:g} MiB")
    N = len(vehicles)
    if path.suffix == ".npz":
        t, bc, bp = _npz(path, N, file, where)
    else:
        t, bc, bp = _csv(path, vehicles, file, where)
    if len(t) < 2 or len(t) > MAX_SERIES_SAMPLES:
        raise InputError(file, where, f"{path.name}: expected 2 to {MAX_SERIES_SAMPLES} samples, got {len(t)}")
    for name, a in (("t", t), ("p_bc", bc), ("p_bp", bp)):
        if not np.all(np.isfinite(a)):
            raise InputError(file, where, f"{path.name}: {name} has a value that is not a finite number")
    dt_all = np.diff(t)
    if np.any(dt_all <= 0):
        k = int(np.argmax(dt_all <= 0)) + 1
        raise InputError(file, where, f"{path.name}: times must increase (sample {k}: {t[k]:g} s after {t[k - 1]:g} s)")
    for name, a in (("p_bc", bc), ("p_bp", bp)):
        lo, hi = GAUGE_RANGE[name]
        bad = (a < lo) | (a > hi)
        if np.any(bad):
            k, j = (int(x[0]) for x in np.nonzero(bad))
            raise InputError(file, where, f"{path.name}: {name} of vehicle {j + 1} at sample {k + 1} is "
                                          f"{a[k, j] / 1e5:g} bar gauge; expected {lo / 1e5:g} to {hi / 1e5:g} bar")
    vals = np.hstack([bc, bp])
    dt = float(dt_all[0])            # a uniform grid is read as the offline route writes it
    if dt_all.max() - dt_all.min() > 1e-9 * max(1.0, abs(t[-1])):      # resample onto a uniform grid
        dt = float(dt_all.min())
        n = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
        if n > MAX_SERIES_SAMPLES:
            raise InputError(file, where, f"{path.name}: resampling its grid at its smallest spacing "
                                          f"({dt:g} s) would need {n} samples")
        grid = t[0] + dt * np.arange(n)
        vals = np.column_stack([np.interp(grid, t, vals[:, j]) for j in range(vals.shape[1])])
    return PressureSeries(float(t[0]), dt, np.ascontiguousarray(vals, dtype=float), str(path))


def _npz_headers(path, N, file, where) -> None:
    """Every member's shape and dtype from its .npy header, before any array is read: numeric
    (no structured, object or string arrays) and at most the samples a series may have (an
    npz is compressed: its size on disk says nothing about what it unpacks to)."""
    import zipfile
    budget = MAX_SERIES_SAMPLES * max(N, 1)
    try:
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():
                with z.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    shape, _, dtype = (np.lib.format.read_array_header_1_0(fh) if version == (1, 0)
                                       else np.lib.format.read_array_header_2_0(fh))
                if dtype.fields is not None or dtype.kind not in "fiu":
                    raise InputError(file, where, f"{path.name}: array {info.filename!r} holds {dtype}; expected numbers")
                if int(np.prod(shape, dtype=float)) > budget:
                    raise InputError(file, where, f"{path.name}: array {info.filename!r} of shape {shape} is larger "
                                                  f"than a series ({MAX_SERIES_SAMPLES} samples x {N} vehicles)")
    except InputError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError) as err:
        raise InputError(file, where, f"{path.name}: not a readable npz archive ({err})") from None


def _npz(path, N, file, where):
    _npz_headers(path, N, file, where)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k], dtype=float) for k in z.files}
    except (OSError, ValueError, EOFError, AttributeError, TypeError) as err:
        raise InputError(file, where, f"{path.name}: not a readable npz file ({err})") from None
    if "t" not in arrays or "p_bc" not in arrays:
        raise InputError(file, where, f"{path.name}: expected arrays t and p_bc (and optionally p_bp)")
    unknown = sorted(set(arrays) - {"t", "p_bc", "p_bp"})
    if unknown:
        raise InputError(file, where, f"{path.name}: unknown array {unknown[0]!r}; expected t, p_bc and p_bp")
    if arrays["t"].ndim != 1:
        raise InputError(file, where, f"{path.name}: t has shape {arrays['t'].shape}; expected one time per sample")
    t, bc = arrays["t"], arrays["p_bc"]
    bp = arrays.get("p_bp", np.zeros_like(bc))
    for name, a in (("p_bc", bc), ("p_bp", bp)):
        if a.shape != (len(t), N):
            raise InputError(file, where, f"{path.name}: {name} has shape {a.shape}, expected ({len(t)}, {N}) "
                                          "(samples x vehicles)")
    return t, bc, bp


def _csv(path, vehicles, file, where):
    from symtrain.core.files import csv_rows
    try:
        rows = csv_rows(path, MAX_SERIES_SAMPLES + 1)
    except OSError as err:
        raise InputError(file, where, f"{path.name}: cannot read it as UTF-8 CSV ({err})") from None
    except ValueError as err:
        raise InputError(file, where, f"{path.name}: cannot read it as UTF-8 CSV: {err}") from None
    if not rows:
        raise InputError(file, where, f"{path.name}: empty")
    cols = {}
    for j, h in enumerate(rows[0]):
        m = _HEAD.match(h)
        if not m:
            raise InputError(file, where, f"{path.name}: column {j + 1} header {h!r}: expected 'name [unit]'")
        if m.group(1) in cols:
            raise InputError(file, where, f"{path.name}: column {m.group(1)!r} given twice (columns "
                                          f"{cols[m.group(1)][0] + 1} and {j + 1})")
        cols[m.group(1)] = (j, m.group(2))
    if "t" not in cols:
        raise InputError(file, where, f"{path.name}: no 't [s]' column")
    known = {"t"} | {f"{q}.{v}" for q in ("p_bc", "p_bp") for v in vehicles}
    unknown = [c for c in cols if c not in known]
    if unknown:
        raise InputError(file, where, f"{path.name}: column {unknown[0]!r} is not t, p_bc.<vehicle> or "
                                      f"p_bp.<vehicle> of this train (its vehicles: {', '.join(vehicles[:4])}"
                                      f"{' ...' if len(vehicles) > 4 else ''})")
    missing = [f"p_bc.{v}" for v in vehicles if f"p_bc.{v}" not in cols]
    if missing:
        raise InputError(file, where, f"{path.name}: no column for {', '.join(missing[:3])}"
                                      f"{' ...' if len(missing) > 3 else ''} (one p_bc.<vehicle> per vehicle)")
    has_bp = any(f"p_bp.{v}" in cols for v in vehicles)
    if has_bp:
        absent = [f"p_bp.{v}" for v in vehicles if f"p_bp.{v}" not in cols]
        if absent:
            raise InputError(file, where, f"{path.name}: p_bp columns for some vehicles only; missing {absent[0]}")
    try:
        data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    except ValueError as err:
        raise InputError(file, where, f"{path.name}: {err}") from None
    if data.ndim != 2 or data.shape[1] != len(rows[0]):
        raise InputError(file, where, f"{path.name}: every row needs {len(rows[0])} numbers")

    def column(name, dim):
        j, unit = cols[name]
        try:
            factor = parse_quantity(f"1 {unit}", dim)
        except UnitError:
            raise InputError(file, where, f"{path.name}: column {name!r}: {unit!r} is not a {dim} unit") from None
        return data[:, j] * factor
    t = column("t", "time")
    bc = np.column_stack([column(f"p_bc.{v}", "pressure") for v in vehicles])
    bp = (np.column_stack([column(f"p_bp.{v}", "pressure") for v in vehicles]) if has_bp
          else np.zeros_like(bc))
    return t, bc, bp
