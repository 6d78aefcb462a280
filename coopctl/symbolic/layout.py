"""Named blocks of a flat vector: the state, parameter and output vectors of the closed loop.

One description serves both sides: symbolic (each block an SX slice, reshaped) for building
expressions, numeric (pack a dict of arrays, unpack a matrix of records) for running them.
Blocks are column-major like CasADi, so an n×m block packs as numpy's ``order="F"``. A block
may have a sparsity pattern: then only its nonzeros are stored (in CasADi's column-major
nonzero order), its symbol is a sparse SX matrix (products with it cost its nonzeros), and
packing refuses values outside the pattern.

A per-robot block holds one vector per robot, robot after robot, of each robot's own size
(robots of different models may differ): its symbol is the list of the robots' vectors, its
value a sequence of them (or a robots × rows array when they are of one size), and it
unpacks robots first, (records, robots, rows), the rows of a shorter robot padded with NaN.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import casadi as ca
import numpy as np


class Layout:
    def __init__(self, name: str):
        self.name = name
        self.blocks: dict[str, tuple[int, tuple[int, int]]] = {}
        self.sparsity: dict[str, ca.Sparsity] = {}
        self.robot_sizes: dict[str, tuple[int, ...]] = {}
        self.size = 0

    def copy(self, name: str) -> Layout:
        """A layout of its own with this one's blocks, to add more to."""
        layout = Layout(name)
        layout.blocks, layout.sparsity, layout.size = dict(self.blocks), dict(self.sparsity), self.size
        layout.robot_sizes = dict(self.robot_sizes)
        return layout

    def add(self, block: str, rows: int, cols: int = 1, sparsity: ca.Sparsity | None = None) -> Layout:
        """A rows × cols block, dense or with the pattern ``sparsity``."""
        self.blocks[block] = (self.size, (rows, cols))
        if sparsity is not None:
            if sparsity.shape != (rows, cols):
                raise ValueError(f"{self.name}.{block}: sparsity {sparsity.shape} is not {rows}×{cols}")
            self.sparsity[block] = sparsity
        self.size += self._stored(block)
        return self

    def add_per_robot(self, block: str, sizes: Sequence[int]) -> Layout:
        """A per-robot block: robot i's vector of ``sizes[i]`` entries (module docstring)."""
        sizes = tuple(int(n) for n in sizes)
        self.blocks[block] = (self.size, (max(sizes), len(sizes)))
        self.robot_sizes[block] = sizes
        self.size += sum(sizes)
        return self

    def _stored(self, block: str) -> int:
        if block in self.robot_sizes:
            return sum(self.robot_sizes[block])
        rows, cols = self.blocks[block][1]
        return self.sparsity[block].nnz() if block in self.sparsity else rows * cols

    def slice(self, block: str) -> slice:
        offset = self.blocks[block][0]
        return slice(offset, offset + self._stored(block))

    def robot_slice(self, block: str, robot: int) -> slice:
        """Where robot ``robot``'s vector of a per-robot block sits."""
        sizes = self.robot_sizes[block]
        start = self.blocks[block][0] + sum(sizes[:robot])
        return slice(start, start + sizes[robot])

    def symbols(self) -> tuple[ca.SX, dict[str, ca.SX | list[ca.SX]]]:
        """An SX vector of the whole layout and each block as an SX matrix of its shape (a
        per-robot block as the list of the robots' vectors)."""
        vector = ca.SX.sym(self.name, self.size)
        return vector, self.split(vector)

    def split(self, vector: ca.SX) -> dict[str, ca.SX | list[ca.SX]]:
        out: dict[str, ca.SX | list[ca.SX]] = {}
        for block, (_, shape) in self.blocks.items():
            if block in self.robot_sizes:
                out[block] = [vector[self.robot_slice(block, i)] for i in range(len(self.robot_sizes[block]))]
            elif block in self.sparsity:
                out[block] = ca.SX(self.sparsity[block], vector[self.slice(block)])
            else:
                out[block] = ca.reshape(vector[self.slice(block)], *shape)
        return out

    def join(self, values: Mapping[str, ca.SX | Sequence[ca.SX]]) -> ca.SX:
        """The blocks (SX; a per-robot block as the robots' vectors) stacked into one vector,
        in layout order."""
        missing = set(self.blocks) - set(values)
        if missing:
            raise KeyError(f"{self.name}: no value for {sorted(missing)}")
        parts = []
        for b in self.blocks:
            if b in self.robot_sizes:
                parts += [ca.vec(ca.SX(v)) for v in values[b]]
            elif b in self.sparsity:
                parts.append(ca.project(ca.SX(values[b]), self.sparsity[b]).nz[:])
            else:
                parts.append(ca.vec(ca.SX(values[b])))
        return ca.densify(ca.vertcat(*parts))

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        """The blocks' values (a block of one column may be a flat vector; a per-robot block
        a sequence of the robots' vectors) stacked into one vector; a value of another shape
        is refused, never reshaped."""
        out = np.zeros(self.size)
        for block, (_, (rows, cols)) in self.blocks.items():
            if block in self.robot_sizes:
                robots = list(values[block])
                sizes = self.robot_sizes[block]
                if len(robots) != len(sizes):
                    raise ValueError(f"{self.name}.{block}: expected {len(sizes)} robots, got {len(robots)}")
                for i, (value, size) in enumerate(zip(robots, sizes)):
                    value = np.asarray(value, dtype=float)
                    if value.shape != (size,):
                        raise ValueError(f"{self.name}.{block}: robot {i} expected shape ({size},), "
                                         f"got {value.shape}")
                    out[self.robot_slice(block, i)] = value
                continue
            value = np.asarray(values[block], dtype=float)
            if value.shape != (rows, cols) and not (cols == 1 and value.shape == (rows,)) \
                    and not (rows * cols == 1 and value.size == 1):
                raise ValueError(f"{self.name}.{block}: expected shape {(rows, cols)}, got {value.shape}")
            value = value.reshape((rows, cols))
            if block in self.sparsity:
                r, c = self._pattern(block)
                outside = value.copy()
                outside[r, c] = 0.0
                if np.any(outside):
                    raise ValueError(f"{self.name}.{block}: nonzero entries outside the block's sparsity")
                out[self.slice(block)] = value[r, c]
            else:
                out[self.slice(block)] = value.ravel(order="F")
        return out

    def unpack(self, records: np.ndarray) -> dict[str, np.ndarray]:
        """Records (steps × size) → each block as (steps, rows), (steps, rows, cols), or for a
        per-robot block (steps, robots, rows), NaN-padded rows for shorter robots."""
        records = np.atleast_2d(records)
        out = {}
        for block, (_, (rows, cols)) in self.blocks.items():
            if block in self.robot_sizes:
                sizes = self.robot_sizes[block]
                data = np.full((len(records), len(sizes), rows), np.nan)
                for i, size in enumerate(sizes):
                    data[:, i, :size] = records[:, self.robot_slice(block, i)]
                out[block] = data
                continue
            data = records[:, self.slice(block)]
            if block in self.sparsity:
                r, c = self._pattern(block)
                dense = np.zeros((len(records), rows, cols))
                dense[:, r, c] = data
                data = dense.transpose(0, 2, 1).reshape(len(records), rows * cols)
            out[block] = data if cols == 1 else data.reshape(len(records), cols, rows).transpose(0, 2, 1)
        return out

    def unpacked_copies(self) -> int:
        """Numbers per record that :meth:`unpack` allocates anew (the rest are views of the
        records): each per-robot block padded to robots × its longest rows, each sparse block
        dense — twice (its transposed copy)."""
        return sum(rows * cols * (2 if block in self.sparsity else 1)
                   for block, (_, (rows, cols)) in self.blocks.items()
                   if block in self.robot_sizes or block in self.sparsity)

    def _pattern(self, block: str) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of a sparse block's nonzeros, in their stored order."""
        rows, cols = self.sparsity[block].get_triplet()
        return np.array(rows, dtype=int), np.array(cols, dtype=int)
