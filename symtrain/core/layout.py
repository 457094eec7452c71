"""Named blocks of a flat vector (states, parameters, outputs), defined once.

A :class:`Layout` is the one definition of a vector's order: numeric vectors are packed
from it (:meth:`Layout.pack`), symbolic vectors are sliced (:meth:`Layout.sym`) and
assembled (:meth:`Layout.stack`) from it, so no second list of the same order exists.
Each block can say what its entries belong to (``per``: vehicle, coupler, locomotive,
...), its unit and a typical magnitude (``scale``, used to scale optimisation variables).

A :class:`Table` is the one definition of a runtime table's columns (the track, the brake
events, the driver's profile and speed limits, the pneumatic commands): declared once by
the component whose law reads it, for any capacity.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Block:
    name: str
    rows: int
    cols: int
    offset: int
    per: str = ""        # what the entries (rows, or columns for a matrix) belong to
    unit: str = ""
    scale: float = 1.0   # typical magnitude in SI
    doc: str = ""

    @property
    def size(self) -> int:
        return self.rows * self.cols

    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)


class Layout:
    """Named blocks of a flat vector; matrices are stored column-major (CasADi order).

    ``blocks``: ``(name, rows, cols)`` or ``(name, rows, cols, {per, unit, scale, doc})``.
    """

    def __init__(self, blocks):
        self.blocks: dict[str, Block] = {}
        off = 0
        for spec in blocks:
            name, r, c = spec[:3]
            meta = spec[3] if len(spec) > 3 else {}
            if name in self.blocks:
                raise ValueError(f"block {name!r} defined twice")
            self.blocks[name] = Block(name, int(r), int(c), off, **meta)
            off += int(r) * int(c)
        self.size = off

    def __contains__(self, name) -> bool:
        return name in self.blocks

    def pack(self, values: dict) -> np.ndarray:
        out = np.zeros(self.size)
        for name, b in self.blocks.items():
            a = np.asarray(values[name], dtype=float)
            if a.size != b.size:
                raise ValueError(f"block {name}: expected {b.rows}x{b.cols}, got shape {a.shape}")
            out[b.slice()] = a.reshape(b.rows, b.cols).ravel(order="F")
        return out

    def unpack(self, vec: np.ndarray, name: str) -> np.ndarray:
        b = self.blocks[name]
        return np.asarray(vec)[..., b.slice()]

    def sym(self, P, name: str):
        b = self.blocks[name]
        return ca.reshape(P[b.offset:b.offset + b.size], b.rows, b.cols)

    def stack(self, parts: dict):
        """The symbolic vector of ``parts`` (one entry per block, of the block's shape) in
        the layout's order; a missing, extra or misshapen part is an error."""
        extra = set(parts) - set(self.blocks)
        if extra:
            raise KeyError(f"not blocks of this layout: {', '.join(sorted(extra))}")
        out = []
        for name, b in self.blocks.items():
            if name not in parts:
                raise KeyError(f"block {name!r} missing")
            x = parts[name]
            if (x.size1(), x.size2()) != (b.rows, b.cols):
                raise ValueError(f"block {name}: expected {b.rows}x{b.cols}, got {x.size1()}x{x.size2()}")
            out.append(ca.vec(x))
        return ca.vertcat(*out)

    def owner(self, i: int) -> tuple[Block, int, int]:
        """(block, row, column) of entry ``i``."""
        for b in self.blocks.values():
            if b.offset <= i < b.offset + b.size:
                j = i - b.offset
                return b, j % b.rows, j // b.rows
        raise IndexError(f"entry {i} outside the layout ({self.size})")


PADS = ("zero", "last")


@dataclass(frozen=True)
class Column:
    """One column of a :class:`Table`.

    ``pad``: what fills the entries after the packed ones, ``"zero"`` (zeros: a change of
    nothing) or ``"last"`` (the column's last entry repeated: a zero-length segment);
    ``group``: what the column's entries are, for the overflow message (the track's
    gradient and curve columns are packed from lists of different lengths)."""

    name: str
    unit: str = ""
    doc: str = ""
    pad: str = "zero"
    group: str = ""

    def __post_init__(self):
        if self.pad not in PADS:
            raise ValueError(f"column {self.name}: pad must be one of {', '.join(PADS)}, got {self.pad!r}")


@dataclass(frozen=True)
class Table:
    """A runtime table: ``columns`` of ``cap`` entries each, stored one column after the
    other in one flat vector (a parameter block of ``len(columns) * cap`` entries).

    The capacity is a setting of the structure (``Structure.tables``), so one declaration
    serves every capacity: :meth:`layout` is the :class:`Layout` of the table for ``cap``
    (one ``(column, cap, 1)`` block per column), and the table is packed
    (:meth:`pack`), sliced (:meth:`split`), declared as a symbol (:meth:`sym`), sized
    (:meth:`size`) and indexed (:meth:`index`) through it alone; nothing else computes
    where a column starts.  ``name`` names the symbol, ``overflow`` is the message of a
    column longer than the capacity (fields ``n``, ``cap`` and the column's ``group``).
    """

    name: str
    columns: tuple[Column, ...]
    overflow: str = "{n} entries, capacity {cap}"
    doc: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)

    def layout(self, cap: int) -> Layout:
        return _table_layout(self, int(cap))

    def size(self, cap: int) -> int:
        return len(self.columns) * int(cap)

    def index(self, column: str, cap: int, j: int) -> int:
        """Position of entry ``j`` of ``column`` in the table's vector."""
        b = self.layout(cap).blocks[column]
        if not 0 <= j < b.rows:
            raise IndexError(f"{self.name}.{column}: entry {j} outside the capacity {b.rows}")
        return b.offset + j

    def sym(self, cap: int) -> ca.SX:
        """The table as one SX symbol (named :attr:`name`), the input of a component law."""
        return ca.SX.sym(self.name, self.size(cap))

    def split(self, vec, cap: int) -> dict:
        """Every column of ``vec`` (the table's vector: SX, MX, DM or numpy), by name."""
        lay = self.layout(cap)
        if vec.shape[0] != lay.size:
            raise ValueError(f"{self.name}: expected {lay.size} entries, got {vec.shape[0]}")
        return {n: vec[b.offset:b.offset + b.size] for n, b in lay.blocks.items()}

    def pack(self, cap: int, **columns) -> np.ndarray:
        """The table's vector from each column's entries (a sequence of at most ``cap``
        numbers), each padded to ``cap`` by its column's rule; columns are checked in
        their declared order, so the first one too long names the error."""
        missing = [n for n in self.names if n not in columns]
        extra = sorted(set(columns) - set(self.names))
        if missing or extra:
            raise KeyError(f"{self.name}: columns missing {missing}, not columns {extra}")
        out = []
        for c in self.columns:
            a = np.asarray(columns[c.name], dtype=float).ravel()
            if a.size > cap:
                raise ValueError(self.overflow.format(n=a.size, cap=cap, group=c.group))
            if a.size < cap:
                if c.pad == "last" and not a.size:
                    raise ValueError(f"{self.name}.{c.name}: no entry to repeat")
                fill = a[-1] if c.pad == "last" else 0.0
                a = np.concatenate([a, np.full(cap - a.size, fill)])
            out.append(a)
        return np.concatenate(out)


@lru_cache(maxsize=None)
def _table_layout(table: Table, cap: int) -> Layout:
    return Layout([(c.name, cap, 1, {"unit": c.unit, "doc": c.doc}) for c in table.columns])
