"""The V-cycle that preconditions CG on the iterative path (``--solver amg``).

The hierarchy is pyamg's smoothed aggregation (:func:`lemsim.linear._lean_hierarchy`):
each level ``l`` holds its matrix ``A_l``, and the prolongator ``P_l`` and restriction
``R_l = P_l^T`` to the next. One cycle from ``x = 0``, level by level: a forward
Gauss-Seidel sweep over the level's blocks, the residual restricted to the next level, the
cycle there (the coarsest level solved by its pseudo-inverse), the correction prolongated,
and a backward sweep. The two sweeps are each other's transposes, so the cycle is a
symmetric positive definite operator, as CG needs.

A block sweep visits the unknowns ``block`` at a time, in order (forward) or in reverse
(backward): block ``i`` takes ``x_i = D_i^-1 (b_i - sum_{j != i} A_ij x_j)``, with
``D_i`` its diagonal block; ``block`` is one node's dofs on the finest level (2 in 2D,
where the floppy modes of nodes hung on one bond need it; 1 in 3D: dof by dof) and one
aggregate's near-null modes below. It is pyamg's ``block_gauss_seidel`` (the test suite
checks that they agree), compiled by numba for the CSR matrices of every level, so that no
level is also held in blocks (a 2D finest level's 2 x 2 node blocks hold 1.4 times its
entries). On a 2D lattice of 4.4e5 dofs a sweep takes a fifth of the time of pyamg's on the
finest level and a quarter on the next, and a V-cycle 36 against 90 ms; in 3D (5.8e5 dofs)
the sweeps run at pyamg's speed (docs/benchmarks.md, "2D solves on the iterative path").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit


@njit(cache=True)
def _sweep(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    d_inv: np.ndarray,
    x: np.ndarray,
    b: np.ndarray,
    block: int,
    forward: bool,
    r: np.ndarray,
) -> None:  # pragma: no cover - compiled
    # Unsigned indices: numba then drops the check for negative ones (wraparound), a third
    # of the sweep's time.
    if block == 1:  # the 3D finest level: no block to gather
        for step in range(x.size):
            i = np.uint64(step if forward else x.size - 1 - step)
            s = b[i]
            for k in range(np.uint64(indptr[i]), np.uint64(indptr[i + np.uint64(1)])):
                j = np.uint64(indices[k])
                if j != i:
                    s -= data[k] * x[j]
            x[i] = s * d_inv[i, 0, 0]
        return
    size = np.uint64(block)
    for step in range(x.size // block):
        i = np.uint64(step if forward else x.size // block - 1 - step)
        lo = i * size
        hi = lo + size
        for p in range(block):
            row = lo + np.uint64(p)
            s = b[row]
            for k in range(np.uint64(indptr[row]), np.uint64(indptr[row + np.uint64(1)])):
                j = np.uint64(indices[k])
                if j < lo or j >= hi:
                    s -= data[k] * x[j]
            r[p] = s
        for p in range(block):
            v = 0.0
            for q in range(block):
                v += d_inv[i, p, q] * r[q]
            x[lo + np.uint64(p)] = v


@njit(cache=True)
def _diagonal_blocks(
    indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, block: int
) -> np.ndarray:  # pragma: no cover - compiled
    d = np.zeros(((indptr.size - 1) // block, block, block))
    for row in range(indptr.size - 1):
        i = row // block
        for k in range(indptr[row], indptr[row + 1]):
            if indices[k] // block == i:
                d[i, row % block, indices[k] % block] += data[k]
    return d


def diagonal_inverses(a: sp.csr_matrix, block: int, pseudo: bool) -> np.ndarray:
    """The inverses of ``a``'s diagonal blocks, shape ``(n / block, block, block)``.

    ``pseudo``: pseudo-inverses (pyamg's choice), for the coarse levels, whose blocks are
    singular where an aggregate has fewer dofs than modes; otherwise inverses (8 times
    faster), for the finest level, whose blocks the proximal term makes positive definite.
    """
    d = _diagonal_blocks(a.indptr, a.indices, a.data, block)
    return np.linalg.pinv(d) if pseudo else np.linalg.inv(d)


def sweep(a: sp.csr_matrix, d_inv: np.ndarray, x: np.ndarray, b: np.ndarray, forward: bool) -> None:
    """One block Gauss-Seidel sweep on ``a x = b`` in place (the blocks of ``d_inv``)."""
    unsigned = np.dtype(f"u{a.indices.dtype.itemsize}")
    _sweep(a.indptr.view(unsigned), a.indices.view(unsigned), a.data, d_inv, x, b,
           d_inv.shape[1], forward, np.empty(d_inv.shape[1]))  # fmt: skip


@dataclass(frozen=True)
class Level:
    """One level of the hierarchy: its CSR matrix, diagonal-block inverses and transfers.

    ``p`` (to this level from the next) and ``r`` (from this level to the next) are None on
    the coarsest level.
    """

    a: sp.csr_matrix
    d_inv: np.ndarray
    p: sp.spmatrix | None
    r: sp.spmatrix | None


def levels(pyamg_levels: Sequence, blocks: Sequence[int]) -> list[Level]:
    """The levels of a pyamg hierarchy (its ``levels``), each relaxed by ``blocks[l]``.

    The matrices are taken over: each pyamg level's is converted to CSR and dropped from it
    before the next one is converted, so that no level is held twice at any moment.
    """
    out = []
    last = len(pyamg_levels) - 1
    for i, (lv, block) in enumerate(zip(pyamg_levels, blocks, strict=True)):
        a, lv.A = lv.A, None
        a = a if a.format == "csr" else a.tocsr()
        d_inv = diagonal_inverses(a, block, pseudo=i > 0)
        out.append(Level(a, d_inv, None if i == last else lv.P, None if i == last else lv.R))
    return out


class VCycle:
    """``b -> M b``, one V-cycle from zero over ``hierarchy`` (see the module's docstring).

    ``coarse_solve`` solves the coarsest level's system. (A class, not a recursive
    closure: a closure that calls itself is a reference cycle, which would keep each
    hierarchy alive until Python's cyclic collector happens to run.)
    """

    def __init__(
        self, hierarchy: Sequence[Level], coarse_solve: Callable[[np.ndarray], np.ndarray]
    ) -> None:
        self.hierarchy = list(hierarchy)
        self.coarse_solve = coarse_solve

    def __call__(self, b: np.ndarray) -> np.ndarray:
        """``M b`` (a new vector)."""
        return self._cycle(np.ascontiguousarray(b, dtype=float).ravel(), 0)

    def _cycle(self, b: np.ndarray, level: int) -> np.ndarray:
        if level == len(self.hierarchy) - 1:
            return self.coarse_solve(b)
        lv = self.hierarchy[level]
        x = np.zeros_like(b)
        sweep(lv.a, lv.d_inv, x, b, forward=True)
        x += lv.p @ self._cycle(lv.r @ (b - lv.a @ x), level + 1)
        sweep(lv.a, lv.d_inv, x, b, forward=False)
        return x
