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
level is also held in node blocks (a 2D finest level's 2 x 2 blocks hold 1.6 times its
entries) and the sweep runs at about three times pyamg's speed on these matrices
(docs/benchmarks.md, "2D solves on the iterative path").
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
) -> None:  # pragma: no cover - compiled
    blocks = x.size // block
    r = np.empty(block)
    for step in range(blocks):
        i = step if forward else blocks - 1 - step
        lo = i * block
        hi = lo + block
        for p in range(block):
            row = lo + p
            s = b[row]
            for k in range(indptr[row], indptr[row + 1]):
                j = indices[k]
                if j < lo or j >= hi:
                    s -= data[k] * x[j]
            r[p] = s
        for p in range(block):
            v = 0.0
            for q in range(block):
                v += d_inv[i, p, q] * r[q]
            x[lo + p] = v


def diagonal_inverses(a: sp.csr_matrix, block: int, pseudo: bool) -> np.ndarray:
    """The inverses of ``a``'s diagonal blocks, shape ``(n / block, block, block)``.

    ``pseudo``: pseudo-inverses (pyamg's choice), for the coarse levels, whose blocks are
    singular where an aggregate has fewer dofs than modes; otherwise inverses (8 times
    faster), for the finest level, whose blocks the proximal term makes positive definite.
    """
    n = a.shape[0]
    rows = np.repeat(np.arange(n), np.diff(a.indptr))
    inside = a.indices // block == rows // block
    d = np.zeros((n // block, block, block))
    d[rows[inside] // block, rows[inside] % block, a.indices[inside] % block] = a.data[inside]
    return np.linalg.pinv(d) if pseudo else np.linalg.inv(d)


def sweep(a: sp.csr_matrix, d_inv: np.ndarray, x: np.ndarray, b: np.ndarray, forward: bool) -> None:
    """One block Gauss-Seidel sweep on ``a x = b`` in place (the blocks of ``d_inv``)."""
    _sweep(a.indptr, a.indices, a.data, d_inv, x, b, d_inv.shape[1], forward)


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


def levels(
    matrices: Sequence[sp.spmatrix],
    blocks: Sequence[int],
    prolongators: Sequence[sp.spmatrix],
    restrictions: Sequence[sp.spmatrix],
) -> list[Level]:
    """The levels of a hierarchy from its matrices (CSR kept as given), blocks and transfers."""
    out = []
    for i, (a, block) in enumerate(zip(matrices, blocks, strict=True)):
        a = a if a.format == "csr" else a.tocsr()
        last = i == len(matrices) - 1
        d_inv = diagonal_inverses(a, block, pseudo=i > 0)
        out.append(Level(a, d_inv, None if last else prolongators[i],
                         None if last else restrictions[i]))  # fmt: skip
    return out


def v_cycle(
    hierarchy: Sequence[Level], coarse_solve: Callable[[np.ndarray], np.ndarray]
) -> Callable[[np.ndarray], np.ndarray]:
    """``b -> M b``, one V-cycle from zero over ``hierarchy`` (see the module's docstring).

    ``coarse_solve`` solves the coarsest level's system.
    """

    def cycle(b: np.ndarray, level: int = 0) -> np.ndarray:
        if level == len(hierarchy) - 1:
            return coarse_solve(b)
        lv = hierarchy[level]
        x = np.zeros_like(b)
        sweep(lv.a, lv.d_inv, x, b, forward=True)
        x += lv.p @ cycle(lv.r @ (b - lv.a @ x), level + 1)
        sweep(lv.a, lv.d_inv, x, b, forward=False)
        return x

    def apply(b: np.ndarray) -> np.ndarray:
        return cycle(np.ascontiguousarray(b, dtype=float).ravel())

    return apply
