"""Named blocks of a flat vector (states, parameters, outputs)."""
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

    @property
    def size(self) -> int:
        return self.rows * self.cols

    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)


class Layout:
    """Named blocks of a flat vector; matrices are stored column-major (CasADi order)."""

    def __init__(self, blocks: list[tuple[str, int, int]]):
        self.blocks: dict[str, Block] = {}
        off = 0
        for name, r, c in blocks:
            self.blocks[name] = Block(name, r, c, off)
            off += r * c
        self.size = off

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
