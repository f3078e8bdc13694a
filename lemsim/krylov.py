"""CG on a held AMG hierarchy for a matrix plus a rank-r change (fracture's iterative path).

Where no factor fits, every matrix of a fracture run (:mod:`lemsim.fracture`) is still
``A0 + G S G^T``: the matrix ``A0`` of the last hierarchy built, plus one column of ``G``
per bond whose stiffness changed since, ``S`` the stiffness changes (as in
:mod:`lemsim.lowrank`). :class:`KrylovSolver` applies that matrix exactly (``A0`` from its
values, the change from ``G``'s rows of the elongation operator) and solves it by conjugate
gradients preconditioned with one V-cycle of the smoothed-aggregation hierarchy of ``A0``
(:class:`lemsim.linear.Factorization`, backend ``amg``). A change of rank r adds at most r
eigenvalues out of the preconditioned cluster, so the hierarchy serves many events; it is
rebuilt when the held change reaches the capacity, as a factorization is refactorized, or
when a solve on it takes much longer than the last one did (:data:`STALE_FACTOR`).

Warm start: each solve is for a Newton step, the displacement increment from the last
equilibrium, so CG starts from that equilibrium, and it is asked for the increment only
to the accuracy the Newton iteration needs (``rtol``, set by the caller from the
out-of-balance force and the tolerance), not to a fixed relative residual of the whole
field.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from lemsim.linear import Factorization, SolverError, pcg
from lemsim.lowrank import Ahead, HeldChange

#: On a hierarchy that holds changes, CG is cut off at STALE_FACTOR times the iterations
#: per digit of the last converged run (at least STALE_MIN) and the hierarchy rebuilt: a
#: change that leaves a part held by the regularization alone (a node or grain whose last
#: bond broke) puts an eigenvalue some 1e-11 below the hierarchy's, where CG stagnates and
#: then breaks down (3D, 1.3e5 dofs: the residual stuck at 4e-2 for 2000 iterations).
STALE_FACTOR = 3.0
STALE_MIN = 100


class StaleHierarchy(SolverError):
    """CG on a hierarchy built for an earlier matrix did not converge: rebuild it."""


class KrylovSolver(HeldChange):
    """Solves of ``A0 + G S G^T`` by CG preconditioned with an AMG hierarchy of ``A0``.

    The same methods as :class:`lemsim.lowrank.LowRankSolver`, which the fracture loop calls.

    Parameters
    ----------
    factorization
        An inexact (``amg``) :class:`lemsim.linear.Factorization` of the system's pattern.
    elongation
        ``B`` with the columns of the dofs that are not free zeroed, CSR.
    capacity
        Columns held before :meth:`fits` asks for a new hierarchy.
    max_iterations
        CG iterations of one solve before it counts as not converged.

    Attributes
    ----------
    factorizations, pairs
        Hierarchies built, and solves (CG runs).
    cg_iterations, worst
        CG iterations in all (cut-off runs included), and the largest relative residual an
        accepted solve ended at.
    """

    carries = False

    def __init__(
        self,
        factorization: Factorization,
        elongation: sp.csr_matrix,
        capacity: int,
        max_iterations: int,
    ) -> None:
        if factorization.exact:
            raise ValueError("factorization: KrylovSolver takes an inexact (amg) backend")
        self._f = factorization
        self._b = elongation
        self.capacity = capacity
        self.max_iterations = max_iterations
        self._clear()
        self._a0: Callable[[np.ndarray], np.ndarray] | None = None
        self._g = elongation[:0]
        self.factorizations = 0
        self.pairs = 0
        self.cg_iterations = 0
        self.worst = 0.0
        self._per_digit: float | None = None

    def reset(self, data: np.ndarray) -> None:
        """Build the hierarchy of ``A0`` (CSR values of the pattern) and drop the change."""
        self._factor(data)
        self._a0 = self._f.matvec(data)
        self._clear()
        self._g = self._b[:0]

    def add(self, bonds: np.ndarray, dk: np.ndarray, ahead: Ahead | None = None) -> np.ndarray:
        """Add the stiffness changes ``dk`` of ``bonds``; returns their column positions.

        No solve is made (``ahead`` is not called).
        """
        pos, old = self._add_to_held(bonds, dk)
        if not old.all():
            pos[~old] = self._append(bonds[~old], dk[~old])
            self._g = self._b[self.bonds]
        return pos

    def _matvec(self, x: np.ndarray) -> np.ndarray:
        y = self._a0(x)
        if self.rank:
            y = y + self._g.T @ (self.s * (self._g @ x))
        return y

    def accuracy(self, rtol: float) -> float:
        """The relative residual a solve asked for ``rtol`` may leave: ``rtol``."""
        return rtol

    def solve(self, v: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
        """``(A0 + G S G^T)^-1 v`` to the relative residual ``rtol`` (one CG run).

        Raises
        ------
        StaleHierarchy
            If CG does not converge on a hierarchy that holds a change (rebuild it).
        SolverError
            If it does not converge on a hierarchy of the matrix itself, with the figures.
        """
        digits = max(1.0, -math.log10(rtol))
        cap = self.max_iterations
        if self.rank and self._per_digit is not None:
            cap = min(cap, max(STALE_MIN, math.ceil(STALE_FACTOR * self._per_digit * digits)))
        x, its, res = pcg(self._matvec, v, self._f.solve, rtol, cap)
        self.pairs += 1
        self.cg_iterations += its
        if res > rtol:
            if self.rank:
                raise StaleHierarchy(
                    f"CG on a hierarchy {self.rank} changed bonds old stopped at {its} "
                    f"iterations (cut off at {cap}), relative residual {res:.3e} > {rtol:.1e}"
                )
            raise SolverError(
                f"CG on the AMG hierarchy did not converge: {its} iterations "
                f"(max_cg_iterations {self.max_iterations}), relative residual {res:.3e} > "
                f"{rtol:.1e}"
            )
        self.worst = max(self.worst, res)
        self._per_digit = its / digits
        return x

    def solve_columns(self, pos: np.ndarray, c: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
        """``(A0 + G S G^T)^-1 G_J c`` for the held columns ``pos`` (one CG run)."""
        e = np.zeros(self.rank)
        np.add.at(e, pos, c)
        return self.solve(self._g.T @ e, rtol)
