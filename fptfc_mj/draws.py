"""A stage's per-step numbers (random draws, schedules) in tables of :data:`CHUNK` control
steps, which its numpy ``apply`` and its compiled kernel both read.

A random stream cannot be drawn inside compiled code bit for bit as numpy's ``Generator``
draws it, so the numbers are drawn in numpy, a block at a time: block j holds the rows of
steps [j CHUNK, (j + 1) CHUNK), filled in the stage's ``ready(k0, k1)`` (every block the range
touches, each once, in order: the stream is consumed as a per-step draw would consume it —
``rng.standard_normal((CHUNK,) + shape)`` row i is the i-th draw of ``shape``). A step run
twice (a compiled attempt, then the stages' ``apply``) reads the same row.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fptfc_mj.stage import CHUNK, LONG_CHUNK


class Blocks:
    """The rows of every control step, block by block: a tuple of arrays, each row of array
    i of shape ``shapes[i]`` and type ``dtypes[i]``.

    Args:
        shapes: one step's row of each array.
        dtypes: their types.
        fill: ``fill(k0, k1)`` -> the arrays of steps k0 .. k1-1 (one block, each
            ``(k1 - k0,) + shape``); called once per block, in block order.
    """

    KEPT = LONG_CHUNK // CHUNK + 1
    """Blocks kept: those a compiled call spans and the one before (nothing reads older
    rows)."""

    def __init__(self, shapes, dtypes, fill: Callable):
        self.shapes = [tuple(s) for s in shapes]
        self.dtypes = [np.dtype(d) for d in dtypes]
        self.fill = fill
        self.blocks: dict[int, tuple] = {}
        self.next = 0

    def ready(self, k0: int, k1: int) -> None:
        """Every block of steps k0 .. k1-1 filled (and the ones before them)."""
        if k1 <= k0:
            return
        while self.next <= (k1 - 1) // CHUNK:
            j = self.next
            arrays = tuple(np.ascontiguousarray(a, d) for a, d in
                           zip(self.fill(j * CHUNK, (j + 1) * CHUNK), self.dtypes))
            for a, shape in zip(arrays, self.shapes):
                if a.shape != (CHUNK,) + shape:
                    raise ValueError(f"a block of shape {a.shape}; expected {(CHUNK,) + shape}")
            self.blocks[j] = arrays
            self.blocks.pop(j - self.KEPT, None)
            self.next += 1

    def row(self, k: int) -> tuple:
        """The rows of step k."""
        self.ready(k, k + 1)
        return tuple(a[k % CHUNK] for a in self.blocks[k // CHUNK])

    def rows(self, k0: int, k1: int) -> tuple:
        """The rows of steps k0 .. k1-1 (row k - k0 is step k's); none where k1 <= k0."""
        if k1 <= k0:
            return tuple(np.zeros((0,) + s, d) for s, d in zip(self.shapes, self.dtypes))
        self.ready(k0, k1)
        j0, j1 = k0 // CHUNK, (k1 - 1) // CHUNK
        lo, hi = k0 - j0 * CHUNK, k1 - j0 * CHUNK
        if j0 == j1:
            return tuple(a[lo:hi] for a in self.blocks[j0])
        return tuple(np.concatenate([self.blocks[j][i] for j in range(j0, j1 + 1)])[lo:hi]
                     for i in range(len(self.shapes)))
