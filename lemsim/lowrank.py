"""The inverse of a factorized matrix plus a rank-r change, by Woodbury's identity.

Every matrix of a fracture run (:mod:`lemsim.fracture`) is ``A0 + G S G^T``: the matrix
``A0`` of the last factorization plus one column of ``G`` per bond whose stiffness changed
since (broken bonds, teeth stepped down, contacts opened or closed), ``S`` the stiffness
changes. With the held factorization,
``K^-1 v = y - W (I + S H)^-1 S G^T y``, ``y = A0^-1 v``, ``W = A0^-1 G``, ``H = G^T W``:
a new column costs one triangular-solve pair (its column of ``W``), a solve one more, and
a right-hand side in the span of ``G`` none (``K^-1 G = W (I + S H)^-1``).

A refactorization folds the change into a new ``A0 = K`` and drops the columns; it can carry
some first (:meth:`LowRankSolver.reset`'s ``keep``): the columns ``K^-1 g`` of held or carried
bonds are already known, from ``W``, at the cost of one product with ``W`` instead of one
pair each. They wait in a cache and become columns of ``W`` again, with no triangular solve,
when their bond changes next (a bond that steps down its teeth over several periods). The
same cache takes the columns fetched ahead: where :meth:`LowRankSolver.add` needs a solve,
up to ``batch`` right-hand sides go into it, the extra ones for bonds likely to change next.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from lemsim.linear import Factorization

#: What fetches ahead: a function giving the bonds likeliest to change next.
Ahead = Callable[[], np.ndarray]


class HeldChange:
    """The change ``G S G^T`` held against ``A0``: the bonds changed since, and ``S``.

    The bookkeeping that :class:`LowRankSolver` and :class:`lemsim.krylov.KrylovSolver`
    share: ``bonds`` (distinct, in the order they joined), ``s`` their stiffness changes,
    ``capacity`` the bonds held before a new ``A0`` is needed.
    """

    capacity: int
    #: Whether columns are carried across a new ``A0``.
    carries: bool
    _f: Factorization
    factorizations: int

    def _clear(self) -> None:
        self.bonds = np.zeros(0, dtype=np.int64)
        self.s = np.zeros(0)

    def _factor(self, data: np.ndarray) -> None:
        """Factorize ``A0`` (CSR values) and count it."""
        self._f.factor(data)
        self.factorizations += 1

    @property
    def rank(self) -> int:
        """Columns held."""
        return self.bonds.size

    def fits(self, bonds: np.ndarray) -> bool:
        """Whether modifying ``bonds`` stays within the capacity."""
        return self.rank + np.setdiff1d(bonds, self.bonds).size <= self.capacity

    def _add_to_held(self, bonds: np.ndarray, dk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Add ``dk`` to the held ones of ``bonds``.

        Returns their positions (-1 for the others) and which of ``bonds`` were held.
        """
        pos = np.full(bonds.size, -1)
        old = np.isin(bonds, self.bonds)
        if old.any():
            pos[old] = held_positions(self.bonds, bonds[old])
            np.add.at(self.s, pos[old], dk[old])
        return pos, old

    def _append(self, new: np.ndarray, dk: np.ndarray) -> np.ndarray:
        """Hold the bonds ``new`` (none held) with the changes ``dk``; their positions."""
        r = self.rank
        self.bonds = np.concatenate([self.bonds, new])
        self.s = np.concatenate([self.s, dk])
        return np.arange(r, r + new.size)


class LowRankSolver(HeldChange):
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
        Columns held before :meth:`add` asks for a refactorization, and columns cached
        (carried across one, or fetched ahead).
    batch
        Right-hand sides of the solve :meth:`add` makes where a new column needs one.

    Attributes
    ----------
    factorizations, pairs
        Numeric factorizations, and triangular-solve pairs (one per right-hand side).
    carried, reused
        Columns carried across refactorizations, and cached columns (carried or fetched
        ahead) taken back into ``W``.
    cg_iterations, worst
        Always 0 (every solve is exact: kept for the fracture loop's record, as
        :class:`lemsim.krylov.KrylovSolver` has them).
    """

    carries = True

    def __init__(
        self,
        factorization: Factorization,
        elongation: sp.csr_matrix,
        capacity: int,
        batch: int = 1,
    ) -> None:
        self._f = factorization
        self._b = elongation
        self.capacity = capacity
        self.batch = batch
        n = elongation.shape[1]
        self._w = np.empty((n, capacity), order="F")
        self._h = np.zeros((capacity, capacity))
        # The cache: columns A0^-1 g of bonds not held, in slots filled oldest first.
        self._cache = np.empty((n, capacity), order="F")
        self._slot_bond = np.full(capacity, -1, dtype=np.int64)
        self._slot_of = np.full(elongation.shape[0], -1, dtype=np.int64)
        self._next = 0
        self._clear()
        self._lu = None
        self.factorizations = 0
        self.pairs = 0
        self.carried = 0
        self.reused = 0
        self.cg_iterations = 0
        self.worst = 0.0

    @property
    def cached(self) -> np.ndarray:
        """Bonds whose columns ``A0^-1 g`` are cached (carried or fetched ahead)."""
        return self._slot_bond[self._slot_bond >= 0]

    def reset(self, data: np.ndarray, keep: np.ndarray | None = None) -> None:
        """Factorize ``A0`` (CSR values) and drop every held column.

        With ``keep`` (bonds, in order of preference), the columns ``K^-1 g`` of those that
        are held or cached, up to ``capacity`` of them, are computed first and cached for
        the new ``A0``: ``data`` must then be the values of ``K`` itself (``A0 + G S G^T``).
        """
        bonds, cols = self._current(keep) if keep is not None else (self.bonds[:0], None)
        self._factor(data)
        self._clear()
        self._lu = None
        self._slot_of[self.cached] = -1
        self._slot_bond[:] = -1
        self._next = 0
        if bonds.size:
            self._store(bonds, cols)
            self.carried += bonds.size

    def _store(self, bonds: np.ndarray, cols: np.ndarray) -> None:
        """Cache the columns ``cols`` of ``bonds`` (not held, not cached), evicting the oldest."""
        slots = (self._next + np.arange(bonds.size)) % self.capacity
        gone = self._slot_bond[slots]
        self._slot_of[gone[gone >= 0]] = -1
        self._slot_bond[slots] = bonds
        self._slot_of[bonds] = slots
        self._cache[:, slots] = cols
        self._next = int(slots[-1] + 1) % self.capacity

    def _current(self, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The first ``capacity`` bonds of ``keep`` whose column ``K^-1 g`` is known, and those."""
        known = keep[np.isin(keep, self.bonds) | (self._slot_of[keep] >= 0)][: self.capacity]
        held = np.isin(known, self.bonds)
        bonds = np.concatenate([known[held], known[~held]])
        if not bonds.size:
            return bonds, None
        h = int(held.sum())
        start = np.zeros((self._w.shape[0], bonds.size), order="F")
        start[:, h:] = self._cache[:, self._slot_of[bonds[h:]]]
        r = self.rank
        if r == 0:
            return bonds, start
        # K^-1 G = W M^-1 (M = I + S H) for held bonds; K^-1 g = c - W M^-1 S G^T c for a
        # cached one (c = A0^-1 g): one product with W for all.
        x = np.zeros((r, bonds.size))
        x[self._positions(bonds[:h]), np.arange(h)] = 1.0
        x[:, h:] = -self.s[:, None] * (self._b[self.bonds] @ start[:, h:])
        return bonds, start + self._w[:, :r] @ sla.lu_solve(self._lu, x)

    def add(self, bonds: np.ndarray, dk: np.ndarray, ahead: Ahead | None = None) -> np.ndarray:
        """Add the stiffness changes ``dk`` of ``bonds``; returns their column positions.

        New columns come from the cache or from one multi-right-hand-side solve; where one
        is needed, it also fetches ahead the columns of the first bonds that ``ahead()``
        returns (held or cached ones skipped) into the cache, ``batch`` columns in all.
        """
        pos, old = self._add_to_held(bonds, dk)
        new = bonds[~old]
        r, m = self.rank, new.size
        if m:
            slot = self._slot_of[new]
            hit = slot >= 0
            solve = np.flatnonzero(~hit)
            if hit.any():
                self._w[:, r + np.flatnonzero(hit)] = self._cache[:, slot[hit]]
                self.reused += int(hit.sum())
            if solve.size:
                extra = self._ahead(ahead, new, self.batch - solve.size)
                g = self._b[np.concatenate([new[solve], extra])].T.toarray(order="F")
                w = self._f.solve(g if g.shape[1] > 1 else g[:, 0]).reshape(g.shape)
                self.pairs += g.shape[1]
                self._w[:, r + solve] = w[:, : solve.size]
                if extra.size:
                    self._store(extra, w[:, solve.size :])
            pos[~old] = self._append(new, dk[~old])
            rows = self._gtw(new, r + m)
            self._h[r : r + m, : r + m] = rows
            self._h[: r + m, r : r + m] = rows.T
        n = self.rank
        self._lu = sla.lu_factor(np.eye(n) + self.s[:, None] * self._h[:n, :n])
        return pos

    def _positions(self, bonds: np.ndarray) -> np.ndarray:
        """The columns of ``W`` that the held ``bonds`` occupy."""
        return held_positions(self.bonds, bonds)

    def _ahead(self, ahead: Ahead | None, new: np.ndarray, room: int) -> np.ndarray:
        """Up to ``room`` distinct bonds of ``ahead()`` neither held, cached nor in ``new``."""
        room = min(room, self.capacity)
        if ahead is None or room <= 0:
            return new[:0]
        ahead = ahead()
        ahead = ahead[np.sort(np.unique(ahead, return_index=True)[1])]
        free = (self._slot_of[ahead] < 0) & ~np.isin(ahead, self.bonds) & ~np.isin(ahead, new)
        return ahead[free][:room]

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

    def accuracy(self, rtol: float) -> float:
        """The relative residual a solve asked for ``rtol`` may leave: none (exact solves)."""
        return 0.0

    def solve(self, v: np.ndarray, rtol: float = 0.0) -> np.ndarray:
        """``(A0 + G S G^T)^-1 v`` (one triangular-solve pair; exact, whatever ``rtol``)."""
        y = self._f.solve(v)
        self.pairs += 1
        if self.rank == 0:
            return y
        t = sla.lu_solve(self._lu, self.s * (self._b[self.bonds] @ y))
        return y - self._w[:, : self.rank] @ t

    def solve_columns(self, pos: np.ndarray, c: np.ndarray, rtol: float = 0.0) -> np.ndarray:
        """``(A0 + G S G^T)^-1 G_J c`` for the held columns ``pos`` (no triangular solve)."""
        e = np.zeros(self.rank)
        np.add.at(e, pos, c)
        return self._w[:, : self.rank] @ sla.lu_solve(self._lu, e)


def held_positions(held: np.ndarray, bonds: np.ndarray) -> np.ndarray:
    """Where in ``held`` (distinct bond indices) each of ``bonds`` (all held) is."""
    order = np.argsort(held)
    return order[np.searchsorted(held[order], bonds)]
