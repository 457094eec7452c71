"""Named blocks of a flat vector (states, parameters, outputs), defined once.

A :class:`Layout` is the one definition of a vector's order: numeric vectors are packed
from it (:meth:`Layout.pack`), symbolic vectors are sliced (:meth:`Layout.sym`) and
assembled (:meth:`Layout.stack`) from it, so no second list of the same order exists.
Each block can say what its entries belong to (``per``: vehicle, coupler, locomotive,
...), its unit and a typical magnitude (``scale``, used to scale optimisation variables).
"""
from __future__ import annotations

from dataclasses import dataclass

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
