"""A batch of symmetric matrices kept as their lower triangles: the per-sample LMI data S = 2JᵀD_dJ.

A 6×6 symmetric matrix has 21 distinct entries of 36; at 10⁶ samples the lower triangles take 168 MB where the full
matrices took 288 MB. The compiled per-sample kernels (:mod:`flexcert.verify.spectra`) read the packed rows directly;
everything else indexes the batch and gets full (exactly symmetric) matrices back.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SymmetricBatch", "packed_size"]


def packed_size(n: int) -> int:
    """Entries of the lower triangle of an n×n matrix, ``n(n + 1)/2``."""
    return n * (n + 1) // 2


class SymmetricBatch:
    """N symmetric n×n matrices stored as their lower triangles, row by row (``packed[s, i(i+1)/2 + j]`` is the
    entry (i, j), i ≥ j, of matrix s).

    Indexing the leading axis gives full matrices: ``batch[i]`` is (n, n), ``batch[a:b]`` and ``batch[indices]``
    are (k, n, n), ``batch[:, i, j]`` indexes them further; :meth:`take` gives a batch, and so does scaling by a
    number (``2 * batch``, ``batch / 1.2``). ``np.asarray(batch)`` is the full (N, n, n) array (use it on small
    batches only).
    """

    __array_priority__ = 1.0

    def __init__(self, packed: np.ndarray, n: int):
        packed = np.asarray(packed, dtype=float)
        if packed.ndim != 2 or packed.shape[1] != packed_size(n):
            raise ValueError(f"expected packed lower triangles of shape (N, {packed_size(n)}), got {packed.shape}")
        self.packed = packed
        self.n = int(n)
        self._rows, self._cols = np.tril_indices(self.n)

    @classmethod
    def from_full(cls, A) -> "SymmetricBatch":
        """The lower triangles of a batch ``A`` (N, n, n) or one matrix (n, n) (the upper triangle is not read)."""
        if isinstance(A, SymmetricBatch):
            return A
        A = np.asarray(A, dtype=float)
        if A.ndim == 2:
            A = A[None]
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ValueError(f"expected a batch of square matrices (N, n, n), got shape {A.shape}")
        rows, cols = np.tril_indices(A.shape[1])
        return cls(np.ascontiguousarray(A[:, rows, cols]), A.shape[1])

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.packed.shape[0], self.n, self.n)

    @property
    def ndim(self) -> int:
        return 3

    @property
    def nbytes(self) -> int:
        return self.packed.nbytes

    def __len__(self) -> int:
        return self.packed.shape[0]

    def _unpack(self, rows: np.ndarray) -> np.ndarray:
        out = np.empty(rows.shape[:-1] + (self.n, self.n))
        out[..., self._rows, self._cols] = rows
        out[..., self._cols, self._rows] = rows
        return out

    def __getitem__(self, index) -> np.ndarray:
        if isinstance(index, tuple):                   # batch[i, j, k], batch[:, 0, 0]: the leading axis first
            first, rest = index[0], index[1:]
            full = self._unpack(self.packed[first])
            scalar = not isinstance(first, slice) and np.ndim(first) == 0
            return full[rest] if scalar else full[(slice(None),) + rest]
        return self._unpack(self.packed[index])

    def take(self, index) -> "SymmetricBatch":
        """The batch of the matrices ``index`` (an index array, a slice or a boolean mask)."""
        rows = self.packed[index]
        return SymmetricBatch(rows if rows.ndim == 2 else rows[None], self.n)

    def __mul__(self, scale) -> "SymmetricBatch":
        if not np.isscalar(scale):
            return NotImplemented
        return SymmetricBatch(self.packed * float(scale), self.n)

    __rmul__ = __mul__

    def __truediv__(self, scale) -> "SymmetricBatch":
        if not np.isscalar(scale):
            return NotImplemented
        return SymmetricBatch(self.packed / float(scale), self.n)

    def __array__(self, dtype=None, copy=None):
        full = self._unpack(self.packed)
        return full if dtype is None else full.astype(dtype)

    def __iter__(self):
        for row in self.packed:
            yield self._unpack(row)

    def __repr__(self) -> str:
        return f"SymmetricBatch({len(self)} matrices of {self.n}×{self.n}, lower triangles)"
