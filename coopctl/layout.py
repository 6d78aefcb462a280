"""Named blocks of a flat vector: the state, parameter and output vectors of the closed loop.

One description serves both sides: symbolic (each block an SX slice, reshaped) for building
expressions, numeric (pack a dict of arrays, unpack a matrix of records) for running them.
Blocks are column-major like CasADi, so an n×m block packs as numpy's ``order="F"``.
"""
from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np


class Layout:
    def __init__(self, name: str):
        self.name = name
        self.blocks: dict[str, tuple[int, tuple[int, int]]] = {}
        self.size = 0

    def add(self, block: str, rows: int, cols: int = 1) -> Layout:
        self.blocks[block] = (self.size, (rows, cols))
        self.size += rows * cols
        return self

    def slice(self, block: str) -> slice:
        offset, (rows, cols) = self.blocks[block]
        return slice(offset, offset + rows * cols)

    def symbols(self) -> tuple[ca.SX, dict[str, ca.SX]]:
        """An SX vector of the whole layout and each block as an SX matrix of its shape."""
        vector = ca.SX.sym(self.name, self.size)
        return vector, self.split(vector)

    def split(self, vector: ca.SX) -> dict[str, ca.SX]:
        return {block: ca.reshape(vector[self.slice(block)], *shape)
                for block, (_, shape) in self.blocks.items()}

    def join(self, values: Mapping[str, ca.SX]) -> ca.SX:
        """The blocks (SX) stacked into one vector, in layout order."""
        missing = set(self.blocks) - set(values)
        if missing:
            raise KeyError(f"{self.name}: no value for {sorted(missing)}")
        return ca.densify(ca.vertcat(*(ca.vec(ca.SX(values[b])) for b in self.blocks)))

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        out = np.zeros(self.size)
        for block, (_, (rows, cols)) in self.blocks.items():
            value = np.asarray(values[block], dtype=float)
            if value.size != rows * cols:
                raise ValueError(f"{self.name}.{block}: expected {rows}×{cols} values, got {value.shape}")
            out[self.slice(block)] = value.reshape((rows, cols), order="F").ravel(order="F")
        return out

    def unpack(self, records: np.ndarray) -> dict[str, np.ndarray]:
        """Records (steps × size) → each block as (steps, rows) or (steps, rows, cols)."""
        records = np.atleast_2d(records)
        out = {}
        for block, (_, (rows, cols)) in self.blocks.items():
            data = records[:, self.slice(block)]
            out[block] = data if cols == 1 else data.reshape(len(records), cols, rows).transpose(0, 2, 1)
        return out
