"""The inverse of a factorized matrix plus a rank-r change, by Woodbury's identity.

Every matrix of a fracture run (:mod:`lemsim.fracture`) is ``A0 + G S G^T``: the matrix
``A0`` of the last factorization plus one column of ``G`` per bond whose stiffness changed
since (broken bonds, teeth stepped down, contacts opened or closed), ``S`` the stiffness
changes. With the held factorization,
``K^-1 v = y - W (I + S H)^-1 S G^T y``, ``y = A0^-1 v``, ``W = A0^-1 G``, ``H = G^T W``:
a new column costs one triangular-solve pair (its column of ``W``), a solve one more, and
a right-hand side in the span of ``G`` none (``K^-1 G = W (I + S H)^-1``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from lemsim.linear import Factorization


class LowRankSolver:
    """Inverse of ``A0 + G S G^T`` from a factorization of ``A0`` and r held columns.

    ``G`` has one column per modified bond: its row of the elongation operator restricted
    to the free dofs; ``S`` holds the stiffness changes (any sign, zero allowed).

    Parameters
    ----------
    factorization
        Exact factorization whose pattern is the system's.
    elongation
        ``B`` with the columns of the dofs that are not free zeroed, CSR.
    capacity
        Columns held before :meth:`add` asks for a refactorization.
    """

    def __init__(self, factorization: Factorization, elongation: sp.csr_matrix, capacity: int):
        self._f = factorization
        self._b = elongation
        self.capacity = capacity
        self._w = np.empty((elongation.shape[1], capacity), order="F")
        self._h = np.zeros((capacity, capacity))
        self.bonds = np.zeros(0, dtype=np.int64)
        self.s = np.zeros(0)
        self._lu = None
        self.factorizations = 0
        self.pairs = 0

    @property
    def rank(self) -> int:
        """Columns held."""
        return self.bonds.size

    def reset(self, data: np.ndarray) -> None:
        """Factorize ``A0`` (CSR values) and drop every held column."""
        self._f.factor(data)
        self.factorizations += 1
        self.bonds = np.zeros(0, dtype=np.int64)
        self.s = np.zeros(0)
        self._lu = None

    def fits(self, bonds: np.ndarray) -> bool:
        """Whether modifying ``bonds`` stays within the capacity."""
        return self.rank + np.setdiff1d(bonds, self.bonds).size <= self.capacity

    def add(self, bonds: np.ndarray, dk: np.ndarray) -> np.ndarray:
        """Add the stiffness changes ``dk`` of ``bonds``; returns their column positions."""
        pos = np.full(bonds.size, -1)
        old = np.isin(bonds, self.bonds)
        if old.any():
            order = np.argsort(self.bonds)
            where = order[np.searchsorted(self.bonds[order], bonds[old])]
            np.add.at(self.s, where, dk[old])
            pos[old] = where
        new = bonds[~old]
        r, m = self.rank, new.size
        if m:
            g = self._b[new].T.toarray(order="F")
            w = self._f.solve(g if m > 1 else g[:, 0])
            self.pairs += m
            self._w[:, r : r + m] = w.reshape(-1, m)
            self.bonds = np.concatenate([self.bonds, new])
            self.s = np.concatenate([self.s, dk[~old]])
            rows = self._gtw(new, r + m)
            self._h[r : r + m, : r + m] = rows
            self._h[: r + m, r : r + m] = rows.T
            pos[~old] = np.arange(r, r + m)
        n = self.rank
        self._lu = sla.lu_factor(np.eye(n) + self.s[:, None] * self._h[:n, :n])
        return pos

    def _gtw(self, bonds: np.ndarray, r: int) -> np.ndarray:
        """``G_bonds^T W[:, :r]`` from the four entries of each row of ``B`` (no copy of W)."""
        b = self._b
        start = b.indptr[bonds]
        nnz = b.indptr[bonds + 1] - start
        where = start[:, None] + np.arange(nnz.max(initial=0))[None, :]
        valid = np.arange(where.shape[1])[None, :] < nnz[:, None]
        where = np.where(valid, where, 0)
        cols, vals = b.indices[where], np.where(valid, b.data[where], 0.0)
        return np.einsum("bk,bkr->br", vals, self._w[cols, :r])

    def solve(self, v: np.ndarray) -> np.ndarray:
        """``(A0 + G S G^T)^-1 v`` (one triangular-solve pair)."""
        y = self._f.solve(v)
        self.pairs += 1
        if self.rank == 0:
            return y
        t = sla.lu_solve(self._lu, self.s * (self._b[self.bonds] @ y))
        return y - self._w[:, : self.rank] @ t

    def solve_columns(self, pos: np.ndarray, c: np.ndarray) -> np.ndarray:
        """``(A0 + G S G^T)^-1 G_J c`` for the held columns ``pos`` (no triangular solve)."""
        e = np.zeros(self.rank)
        np.add.at(e, pos, c)
        return self._w[:, : self.rank] @ sla.lu_solve(self._lu, e)
