"""A live flight's recent samples: a ring of rows, one column per output, so that appending
and reading a window or the trail cost the same however long the flight."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


class History:
    """The flight's samples as columns in a ring of `size` rows: appending is one row
    write, a window or the trail one slice, whatever the flight's length."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.names: tuple[str, ...] = ()
        self._rows: np.ndarray | None = None
        self._count = 0  # samples appended since the last clear

    def append(self, sample: Mapping[str, float]) -> None:
        if self._rows is None:
            self.names = tuple(sample)
            self._rows = np.empty((self.size, len(self.names)))
            self._xyz = [self.names.index(n) for n in ("X", "Y", "Z")]
        self._rows[self._count % self.size] = [sample[n] for n in self.names]
        self._count += 1

    def clear(self) -> None:
        self._count = 0

    def __len__(self) -> int:
        return min(self._count, self.size)

    def _ordered(self, n: int | None = None) -> np.ndarray:
        """The last n rows (all kept if None), oldest first."""
        kept = len(self)
        n = kept if n is None else min(n, kept)
        end = self._count % self.size
        if self._count <= self.size or end >= n:
            start = (end - n) % self.size if self._count > self.size else self._count - n
            return self._rows[start:start + n]
        return np.concatenate([self._rows[self.size - (n - end):], self._rows[:end]])

    def last(self) -> dict[str, float]:
        row = self._rows[(self._count - 1) % self.size]
        return dict(zip(self.names, row.tolist(), strict=True))

    def columns(self, n: int | None = None) -> dict[str, np.ndarray]:
        rows = self._ordered(n)
        return {name: rows[:, j].copy() for j, name in enumerate(self.names)}

    def positions(self, n: int | None = None) -> np.ndarray:
        """The last n positions (all kept if None), oldest first."""
        return self._ordered(n)[:, self._xyz]

    @property
    def count(self) -> int:
        """Samples appended since the last clear (more than are kept, once it wraps)."""
        return self._count
