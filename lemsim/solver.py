"""Elastic equilibrium of the central-force lattice with unilateral contact bonds.

docs/model.md §2–§4. Node displacements ``u`` (D per node in D dimensions, ordered ``u_x0,
u_y0, (u_z0,) u_x1, ...``) give each bond the elongation ``delta = (u_j - u_i) . e_ij`` and
the axial force ``N = k delta`` (tension positive), geometrically linear. One code serves
both dimensions: the lattice says which. Contact bonds (class ``pp``) are
unilateral by default: they carry compression only. The equilibrium minimises the convex
energy ``sum 1/2 k min(delta, 0)^2`` (contacts) ``+ sum 1/2 k delta^2`` (the others).

Boundary conditions (uniaxial, displacement controlled, along the last axis: y in 2D, z in
3D): the non-void nodes of the bottom lattice row (layer) have ``u_y = 0``, those of the
top row ``u_y = +-strain L`` (``L`` the distance between the two rows, ``+`` in tension);
the lateral displacements are free on both rows (frictionless platens) except those that
remove the rigid motions (the first bottom node's lateral ones and, in 3D, ``u_y`` of the
bottom node farthest from it along x), or zero on both (``platens: clamped``). Only the
nodes connected through bonds to both platens enter the system; the others carry no
stress.

The method (exact, to the tolerance on the out-of-balance force):

1. A damped semismooth Newton iteration (a primal-dual active-set method made globally
   convergent by an Armijo line search on the energy; ``line_search: none`` takes full
   steps, the plain method, which can cycle): each step solves
   ``(K_closed + eps I) p = -grad E(u)`` with the contacts that the iterate compresses
   closed, until the closed set reproduces itself and the residual is below tolerance.
   It starts from the bilateral problem and the homogeneous field ``u_y = strain y``,
   ``u_x = -0.3 strain x``. Contacts whose elongation lies within
   ``HYSTERESIS * strain * spacing`` of zero keep their state, so round-off cannot make
   them flip forever. A contact state sequence that turns periodic without reducing the
   residual (active-set cycling) raises.
2. ``eps`` (``regularization`` times the smallest bond stiffness) is a proximal term,
   centred on the current iterate: it makes every Newton matrix positive definite despite
   the floppy modes (nodes on one bond, collinear chains, grains left hanging when contacts
   open), along which the gradient vanishes so that nothing moves, and it biases no
   converged solution. The floppy dofs are reported (their displacement is not fixed by
   the bonds); the parts not connected to both platens by the final bonds carry no stress
   and are set to zero.

All matrices share one sparsity pattern (D x D node blocks; open contacts and broken bonds
are explicit zeros, imposed dofs identity rows), held as its upper triangle only, which the
factorizations take without a copy, so the factorization's ordering and symbolic analysis
are done once. A Newton step whose contact state differs from the
factorized one by fewer than ``reuse_iterations`` contacts is done by conjugate gradients
preconditioned with the held factorization (a rank-r change converges in at most r + 1
iterations); otherwise the matrix is refactorized (numeric phase only).
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from lemsim.lattice import BOND_PP, VOID, Lattice, bond_weight
from lemsim.linear import (
    Factorization,
    SolverError,
    choose_backend,
    full_matrix,
    pcg,
    upper_matrix,
)
from lemsim.newton import HYSTERESIS, iterate, step_length, step_tolerance
from lemsim.params import SolveParams

log = logging.getLogger(__name__)

#: Lateral contraction of the initial guess (a typical Poisson ratio of the lattice).
POISSON_GUESS = 0.3
#: Response to an eps-scaled unit random load above which a dof counts as floppy, and the
#: accuracy that probe needs (it separates order one from order 1e-5).
FLOPPY_THRESHOLD = 1e-3
PROBE_TOLERANCE = 1e-2
#: Relative residual of the linear solve of each Newton step.
NEWTON_TOLERANCE = 1e-7
#: CG iterations of the floppy-dof probe on the iterative path.
PROBE_ITERATIONS = 50


@dataclass(frozen=True)
class Solution:
    """An equilibrium of the lattice.

    Attributes
    ----------
    u
        Node displacements, shape ``(n_nodes, D)``, in mean diameters; zero on void nodes
        and on nodes not connected to both platens.
    bond_force
        Axial bond forces N (tension positive), in units of k_m times a mean diameter;
        zero on open contacts and on bonds that carry no load.
    bond_active
        True for the bonds that carry load: not an open contact, both ends connected to
        both platens.
    loaded
        Nodes connected to both platens through the active bonds.
    floppy
        Nodes whose displacement the bonds do not determine (mechanisms: a node on one
        bond, a fragment on a hinge): the regularization sets it, forces do not depend on it.
    bottom, top
        Node indices of the platens (the non-void nodes of the bottom and top layers).
    reaction
        Force of the platens on each node, shape ``(n_nodes, D)`` (zero off the platens).
    f_top
        Total force of the top platen on the sample along the loading axis (positive in
        tension).
    platen_distance
        Distance L between the platen layers.
    strain
        Imposed strain, signed (positive in tension).
    newton_iterations
        Semismooth Newton (active-set) iterations.
    contacts_changed
        Contacts whose state changed at each Newton iteration.
    cg_iterations, factorizations, linear_solves
        Work done: conjugate-gradient iterations, numeric factorizations (the first with
        the symbolic analysis), applications of a factorization.
    residual
        Out-of-balance force on the free dofs over the norm of the platen reactions.
    eps
        The regularizing stiffness used.
    backend
        Linear solver backend.
    cg_runs
        The iterative path's CG runs, one ``(iterations, relative residual)`` per Newton
        step (the floppy-mode probe excluded); empty on the direct path.
    """

    u: np.ndarray
    bond_force: np.ndarray
    bond_active: np.ndarray
    loaded: np.ndarray
    floppy: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    reaction: np.ndarray
    f_top: float
    platen_distance: float
    strain: float
    newton_iterations: int
    contacts_changed: tuple[int, ...]
    cg_iterations: int
    factorizations: int
    linear_solves: int
    residual: float
    eps: float
    backend: str
    cg_runs: tuple[tuple[int, float], ...] = ()


def bond_geometry(lattice: Lattice) -> tuple[np.ndarray, np.ndarray]:
    """Lengths and unit vectors ``e_ij`` (from ``i`` to ``j``) of the lattice bonds."""
    i, j = lattice.bond_i, lattice.bond_j
    cols = [lattice.node_x, lattice.node_y] + ([] if lattice.node_z is None else [lattice.node_z])
    d = np.column_stack([c[j] - c[i] for c in cols])
    length = functools.reduce(np.hypot, d.T)
    return length, d / length[:, None]


def elongation_operator(
    bond_i: np.ndarray, bond_j: np.ndarray, e: np.ndarray, n_nodes: int
) -> sp.csr_matrix:
    """The sparse ``B`` with ``delta = B u`` (``bond_i < bond_j``, so rows are sorted).

    ``e`` is ``(n_bonds, D)``; row b holds ``-e_b`` at the dofs of ``i`` and ``e_b`` at
    those of ``j``.
    """
    nb, dim = e.shape
    index = np.int32 if max(2 * dim * nb, dim * n_nodes) < 2**31 - 1 else np.int64
    cols = np.empty((nb, 2 * dim), dtype=index)
    cols[:, :dim] = dim * bond_i[:, None] + np.arange(dim)
    cols[:, dim:] = dim * bond_j[:, None] + np.arange(dim)
    vals = np.empty((nb, 2 * dim))
    vals[:, :dim] = -e
    vals[:, dim:] = e
    indptr = np.arange(0, 2 * dim * nb + 1, 2 * dim, dtype=index)
    return sp.csr_matrix((vals.ravel(), cols.ravel(), indptr), shape=(nb, dim * n_nodes))


def platen_rows(lattice: Lattice) -> tuple[np.ndarray, np.ndarray]:
    """Non-void nodes of the bottom and top layers (first and last along the loading axis)."""
    layer = math.prod(lattice.shape[:-1])
    phase = lattice.node_phase
    bottom = np.flatnonzero(phase[:layer] != VOID)
    top = phase.size - layer + np.flatnonzero(phase[phase.size - layer :] != VOID)
    return bottom, top


def connected_to_both(
    n_nodes: int,
    bond_i: np.ndarray,
    bond_j: np.ndarray,
    mask: np.ndarray,
    bottom: np.ndarray,
    top: np.ndarray,
) -> np.ndarray:
    """Nodes whose connected component through the bonds ``mask`` meets both platen rows."""
    graph = sp.coo_matrix(
        (np.ones(int(mask.sum()), dtype=np.int8), (bond_i[mask], bond_j[mask])),
        shape=(n_nodes, n_nodes),
    )
    _, label = connected_components(graph, directed=False)
    both = np.intersect1d(label[bottom], label[top])
    return np.isin(label, both)


class LatticeSystem:
    """The stiffness system of a lattice under the platen conditions.

    Built once per lattice and loading; the bond stiffnesses may change later (values only,
    never the pattern: the contact iteration opens and closes contacts, fracture breaks
    bonds). The unknowns are every dof of the lattice; the dofs that are not free (imposed
    by a platen, or on a node not connected to both platens through bonds with ``k > 0``,
    void nodes included) keep identity rows, so the matrix keeps its 2 x 2 node blocks and
    one pattern for good.

    Parameters
    ----------
    lattice
        The discretized sample.
    k
        Stiffness of every bond (0 for a bond that does not exist).
    strain
        Signed imposed strain (positive in tension).
    platens
        ``frictionless`` or ``clamped``.
    name
        Names the sample in error messages.

    Raises
    ------
    ValueError
        If no path of bonds joins the two platens.
    """

    def __init__(
        self, lattice: Lattice, k: np.ndarray, strain: float, platens: str, name: str
    ) -> None:
        n = lattice.node_x.size
        dim = lattice.dimension
        self.name = name
        self.n_nodes = n
        #: Dofs per node, the dimension D (the last is along the loading axis).
        self.dim = dim
        length, e = bond_geometry(lattice)
        #: Bond lengths (the positions' units).
        self.length = length
        self.k = np.asarray(k, dtype=float)
        self.bond_i, self.bond_j = lattice.bond_i, lattice.bond_j
        self.bottom, self.top = platen_rows(lattice)
        if self.bottom.size == 0 or self.top.size == 0:
            raise ValueError(f"{name}: no particle or matrix node on the bottom or top layer")
        present = self.k > 0
        loaded = connected_to_both(n, self.bond_i, self.bond_j, present, self.bottom, self.top)
        if not loaded.any():
            raise ValueError(f"{name}: no path of bonds joins the bottom and top platens")
        self.loaded = loaded
        self._pos = lattice.positions  # for the initial guess and the platen conditions
        axial = self._pos[:, -1]
        self.platen_distance = float(axial[self.top[0]] - axial[self.bottom[0]])
        self.strain = strain
        self.platens = platens
        bottom, top = self.bottom[loaded[self.bottom]], self.top[loaded[self.top]]
        fixed = np.zeros(dim * n, dtype=bool)
        fixed[dim * bottom + dim - 1] = True
        fixed[dim * top + dim - 1] = True
        #: The dofs imposed to a nonzero value (the axial dofs of the loaded top layer), and
        #: that value.
        self._lifted = dim * top + dim - 1
        self._lift = strain * self.platen_distance
        if platens == "clamped":
            for a in range(dim - 1):
                fixed[dim * bottom + a] = True
                fixed[dim * top + a] = True
        else:
            # Frictionless: the rigid lateral motions only are removed, with no reaction:
            # the lateral dofs of the first bottom node and, in 3D, the y of the bottom node
            # farthest from it along x (the rotation about the loading axis).
            fixed[dim * bottom[0] + np.arange(dim - 1)] = True
            if dim == 3:
                far = bottom[np.argmax(np.abs(self._pos[bottom, 0] - self._pos[bottom[0], 0]))]
                fixed[dim * far + 1] = True
        #: Free dofs (bool, D n_nodes) and the platen-constrained ones (indices).
        self.free = np.repeat(loaded, dim) & ~fixed
        self.constrained = np.flatnonzero(np.repeat(loaded, dim) & fixed)
        self.B = elongation_operator(self.bond_i, self.bond_j, e, n)
        del e
        #: Unit vectors e_ij, a view of B's entries (its row b is -e_b, e_b): no copy.
        self.e = self.B.data.reshape(-1, 2 * dim)[:, dim:]
        #: ``B^T`` (nodal forces of bond forces), a transposed view: no second copy.
        self.BT = self.B.T
        self._pattern()

    def _pattern(self) -> None:
        """The upper-triangle CSR pattern (D x D node blocks) and where each bond goes in it.

        Node ``r`` with ``m`` upper neighbours ``c_0 < c_1 < ...`` (bonds ``(r, c)``, ``r <
        c``) owns rows ``D r + a``, ``a = 0 .. D - 1``: row ``D r + a`` holds columns ``D r +
        a .. D r + D - 1`` (its part of the diagonal block, diagonal first) and then the
        ``D`` columns of each ``c_q``, so the q-th upper bond of ``r`` sits at ``(D - a) +
        D q`` in it. In 2D: rows ``2r`` (``2 + 2m`` entries) and ``2r+1`` (``1 + 2m``).
        Nothing of size nnz is built but the indices.
        """
        n, i, j, dim = self.n_nodes, self.bond_i, self.bond_j, self.dim
        nb = i.size
        up = np.bincount(i, minlength=n)
        first = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(up, out=first[1:])
        if nb and not np.all((np.diff(i) > 0) | ((np.diff(i) == 0) & (np.diff(j) > 0))):
            order = np.lexsort((j, i))  # bonds not sorted by (i, j): rank them
            q = np.empty(nb, dtype=np.int64)
            q[order] = np.arange(nb) - first[i[order]]
        else:
            q = np.arange(nb) - first[i]
        per_node = dim * (dim + 1) // 2 + dim * dim * up
        nnz = int(per_node.sum())
        index = np.int32 if max(nnz, dim * n) < 2**31 - 1 else np.int64
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(per_node, out=start[1:])
        #: Entries before row ``D r + a`` in node r's rows: the first ``a`` rows' diagonal
        #: parts (``D - a'`` each) and ``a D m`` of bonds.
        self._lead = np.cumsum([0] + [dim - a for a in range(dim - 1)])
        indptr = np.empty(dim * n + 1, dtype=index)
        for a in range(dim):
            indptr[a:-1:dim] = start[:-1] + self._lead[a] + a * dim * up
        indptr[-1] = nnz
        #: Position of each bond's (D i, D j) entry, and the step from one of its rows to
        #: the next beyond the diagonal part (``D m``); see :meth:`_offdiagonal`.
        self._bond_pos = (start[i] + dim + dim * q).astype(index)
        self._row_step = (dim * up[i]).astype(index)
        del q, first
        indices = np.empty(nnz, dtype=index)
        for a in range(dim):
            rows = indptr[a:-1:dim]
            for b in range(a, dim):
                indices[rows + (b - a)] = dim * np.arange(n, dtype=index) + b
        for a in range(dim):
            for b in range(dim):
                indices[self._offdiagonal(a, b)] = dim * j + b
        #: Upper triangle, diagonal first in every row (shared by every matrix of the solve).
        self.pattern = sp.csr_matrix(
            (np.ones(nnz, dtype=np.int8), indices, indptr), shape=(dim * n, dim * n)
        )
        self.pattern.has_sorted_indices = True
        #: Positions of the diagonal entries, by dof.
        self.diagonal = indptr[:-1]

    def _offdiagonal(self, a: int, b: int, bonds: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Positions of the bonds' ``(D i + a, D j + b)`` entries."""
        lead = self._lead[a] - a  # the diagonal part of row a minus that of row 0 (D)
        return self._bond_pos[bonds] + a * self._row_step[bonds] + lead + b

    def _bond_entries(self, k: np.ndarray, bonds: np.ndarray | slice) -> tuple:
        """The bonds' stiffness blocks ``k e e^T`` and the free flags of their ends.

        The blocks are keyed by ``(a, b)``, ``a <= b``; the flags are ``(len, D)``.
        """
        e = self.e[bonds]
        kb = k[bonds]
        dim = self.dim
        blk = {(a, b): kb * e[:, a] * e[:, b] for a in range(dim) for b in range(a, dim)}
        free = self.free.reshape(-1, dim)
        return blk, free[self.bond_i[bonds]], free[self.bond_j[bonds]]

    def values(self, k: np.ndarray, eps: float, bonds: np.ndarray | None = None):
        """Values, in :attr:`pattern` order, of ``B^T diag(k) B`` plus ``eps`` on the free diagonal.

        Entries in the row or column of a dof that is not free are zero, and its diagonal
        is one (identity rows for imposed dofs). With ``bonds`` (indices), only those
        bonds' contributions, as ``(positions, values)``, two ``(len(bonds), D (2 D + 1))``
        arrays (10 columns in 2D, 21 in 3D), without eps or the identity rows: the part of
        the matrix that changes when they open or close (zero in the rows and columns of
        dofs that are not free).
        """
        dim = self.dim
        upper = [(a, b) for a in range(dim) for b in range(a, dim)]
        if bonds is not None:
            blk, fi, fj = self._bond_entries(k, bonds)
            di, dj = dim * self.bond_i[bonds], dim * self.bond_j[bonds]
            where, what = [], []
            for a in range(dim):
                for b in range(dim):
                    where.append(self._offdiagonal(a, b, bonds))
                    what.append(-blk[min(a, b), max(a, b)] * (fi[:, a] & fj[:, b]))
            for d, f in ((di, fi), (dj, fj)):
                for a, b in upper:
                    where.append(self.diagonal[d + a] + (b - a))
                    what.append(blk[a, b] * (f[:, a] & f[:, b]))
            return np.stack(where, axis=1), np.stack(what, axis=1)
        blk, fi, fj = self._bond_entries(k, slice(None))
        data = np.zeros(self.pattern.nnz)
        for a in range(dim):
            for b in range(dim):
                data[self._offdiagonal(a, b)] = -blk[min(a, b), max(a, b)] * (fi[:, a] & fj[:, b])
        n, free = self.n_nodes, self.free.reshape(-1, dim)
        i, j, d = self.bond_i, self.bond_j, self.diagonal

        def node_sum(comp: np.ndarray) -> np.ndarray:
            return np.bincount(i, comp, minlength=n) + np.bincount(j, comp, minlength=n)

        for a, b in upper:
            if a == b:
                data[d[a::dim]] = np.where(free[:, a], node_sum(blk[a, a]) + eps, 1.0)
            else:
                data[d[a::dim] + (b - a)] = node_sum(blk[a, b]) * (free[:, a] & free[:, b])
        return data

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        """The whole symmetric matrix of the values ``data`` (for checks; solve never builds it)."""
        return full_matrix(upper_matrix(self.pattern, data))

    def elongation(self, u: np.ndarray) -> np.ndarray:
        """Bond elongations ``B u`` of a full displacement vector."""
        return self.B @ u

    def rhs(self, k: np.ndarray) -> np.ndarray:
        """Right-hand side of the linear problem ``values(k) u = rhs`` (bilateral bonds)."""
        fixed = self.fixed_value()
        return np.where(self.free, -(self.BT @ (k * (self.B @ fixed))), fixed)

    def initial(self) -> np.ndarray:
        """Imposed values on the constrained dofs, the homogeneous field on the free ones."""
        dim, pos = self.dim, self._pos
        u = np.empty(dim * self.n_nodes)
        i0 = self.bottom[0]
        for a in range(dim - 1):
            u[a::dim] = -POISSON_GUESS * self.strain * (pos[:, a] - pos[i0, a])
        u[dim - 1 :: dim] = self.strain * (pos[:, -1] - pos[i0, -1])
        u[~self.free] = 0.0
        u[self._lifted] = self._lift
        return u

    def fixed_value(self) -> np.ndarray:
        """Imposed values on the constrained dofs (the top layer's axial ones), zero elsewhere."""
        value = np.zeros(self.dim * self.n_nodes)
        value[self._lifted] = self._lift
        return value


def _stiffness(lattice: Lattice, params: SolveParams, bond_stiffness: np.ndarray | None):
    if bond_stiffness is not None:
        k = np.asarray(bond_stiffness, dtype=float)
        if k.shape != lattice.bond_i.shape or not np.all(np.isfinite(k)) or np.any(k < 0):
            raise ValueError(
                f"bond_stiffness: expected {lattice.bond_i.size} finite values >= 0, "
                f"got shape {k.shape}"
            )
        return k
    return bond_stiffness_of(lattice, params.class_stiffness())


def bond_stiffness_of(lattice: Lattice, class_stiffness: np.ndarray) -> np.ndarray:
    """Each bond's stiffness: its class's times the lattice's weight (:func:`bond_weight`)."""
    k = class_stiffness[lattice.bond_class]
    if lattice.dimension == 2:
        return k
    length, _ = bond_geometry(lattice)
    return k * bond_weight(length, lattice.spacing, lattice.dimension)


@dataclass(frozen=True)
class _Problem:
    """What one solve holds fixed (set-up phase).

    Attributes
    ----------
    system
        The lattice's system (bonds, dofs, platens, pattern).
    k
        Bond stiffnesses.
    unilateral
        Bonds under the unilateral law (contacts of nonzero stiffness).
    contacts
        Their indices.
    eps
        The proximal stiffness per free dof.
    band
        The hysteresis band of the contact state, an elongation.
    what
        Names the sample and loading in messages.
    """

    system: LatticeSystem
    k: np.ndarray
    unilateral: np.ndarray
    contacts: np.ndarray
    eps: float
    band: float
    what: str

    def forces(self, d: np.ndarray, closed: np.ndarray) -> np.ndarray:
        """Bond forces of elongations ``d`` in the contact state ``closed``.

        Of the contact state, not of min(d, 0): a contact kept closed inside the hysteresis
        band carries its (tiny) tension, as in the matrix, so that a settled state
        converges quadratically instead of linearly.
        """
        return self.k * np.where(self.unilateral & ~closed, 0.0, d)

    def state(self, d: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """The contact state of elongations ``d``: ``previous`` kept inside the band."""
        return np.where(np.abs(d) <= self.band, previous, d < 0.0) & self.unilateral


class _NewtonMatrices:
    """The Newton matrices of every contact state, and their solves (iterate phase).

    The matrix without the unilateral contacts is assembled once, in the one buffer of
    values that every contact state reuses (the factorizations read or copy it when they
    factorize): a state restores the few entries that contacts touch and adds its closed
    contacts'. A state close to the factorized one is solved by CG preconditioned with the
    held factorization; others are factorized anew (numeric phase only). An inexact
    backend (``amg``) takes :meth:`_iterate` instead.
    """

    def __init__(self, problem: _Problem, params: SolveParams, solver: Factorization) -> None:
        self.problem = problem
        self.params = params
        self.solver = solver
        system, k, eps = problem.system, problem.k, problem.eps
        self.data = system.values(np.where(problem.unilateral, 0.0, k), eps)
        self.where, self.what = system.values(k, eps, bonds=problem.contacts)
        self.touched = self.where.ravel()
        self.base = self.data[self.touched]
        self.cg_iterations = 0
        #: ``(iterations, relative residual)`` of every CG run of the iterative path.
        self.iterations: list[tuple[int, float]] = []
        self.held: np.ndarray | None = None  # the closed set the factorization holds
        self.last: np.ndarray | None = None  # the contact state the buffer holds

    def values(self, closed: np.ndarray) -> np.ndarray:
        """The matrix values of the contact state ``closed`` (in the shared buffer)."""
        if self.last is not None and np.array_equal(closed, self.last):
            return self.data
        on = closed[self.problem.contacts]
        self.data[self.touched] = self.base
        np.add.at(self.data, self.where[on].ravel(), self.what[on].ravel())
        self.last = closed.copy()
        return self.data

    def solve(
        self, closed: np.ndarray, rhs: np.ndarray, tol: float, step: int, residual: float
    ) -> np.ndarray:
        """Solve ``(K_closed + eps I) p = rhs`` to relative residual ``tol``.

        ``step`` and ``residual`` (the Newton step and its residual) name the state in a
        failed factorization's message.
        """
        params, solver = self.params, self.solver
        values = self.values(closed)
        if not solver.exact:
            return self._iterate(closed, values, rhs, tol, step, residual)
        a = solver.matvec(values)
        held = self.held
        same = held is not None and np.array_equal(closed, held)
        if held is not None and not same:
            # The held matrix differs by a rank-r change, so CG preconditioned by it takes
            # at most r + 1 iterations: worth it while that costs less than refactorizing
            # (a numeric refactorization costs 2-4 solves on these matrices). The choice is
            # by count, never by timing, so that the same inputs give the same bytes.
            if int(np.sum(closed != held)) < params.reuse_iterations:
                # A quick try: on failure the matrix is refactorized anyway.
                x, its, res = pcg(a, rhs, solver.solve, tol, params.reuse_iterations, aim=1.0)
                self.cg_iterations += its
                if res <= tol:
                    return x
        if not same:
            self._factor(values, step, residual)
            self.held = closed.copy()
        x = solver.solve(rhs)
        res = float(np.linalg.norm(rhs - a(x))) / max(float(np.linalg.norm(rhs)), 1e-300)
        if res <= tol:
            return x
        # Round-off left the factor's solution short of the tolerance: refine it by CG.
        x, its, res = pcg(a, rhs, solver.solve, tol, params.max_cg_iterations, x0=x)
        self.cg_iterations += its
        if res > tol:
            raise self._not_converged(its, res, tol)
        return x

    def _not_converged(self, its: int, res: float, tol: float, where: str = "") -> SolverError:
        """The error of a CG run that ended above its tolerance, with its figures."""
        return SolverError(
            f"{self.problem.what}: the linear solve did not converge ({self.solver.backend}, "
            f"{its} CG iterations, max_cg_iterations {self.params.max_cg_iterations}): "
            f"relative residual {res:.3e} > tolerance {tol:.1e}{where}"
        )

    def _iterate(
        self,
        closed: np.ndarray,
        values: np.ndarray,
        rhs: np.ndarray,
        tol: float,
        step: int,
        residual: float,
    ) -> np.ndarray:
        """The iterative path: CG preconditioned by an AMG hierarchy of this contact state.

        A hierarchy is built for each new contact state: its set-up costs a few CG
        iterations, where a stale one (built for a state some contacts away) costs
        hundreds. Every CG run's iteration count and residual are kept
        (:attr:`iterations`); a run that does not converge raises with them.
        """
        params, solver = self.params, self.solver
        if self.held is None or not np.array_equal(closed, self.held):
            self._factor(values, step, residual)
            self.held = closed.copy()
        # Taken after the hierarchy is built: it then serves CG's products with its own copy.
        a = solver.matvec(values)
        x, its, res = pcg(a, rhs, solver.solve, tol, params.max_cg_iterations)
        self.cg_iterations += its
        self.iterations.append((its, res))
        if res > tol:
            raise self._not_converged(its, res, tol, f" (Newton step {step})")
        return x

    def _factor(self, values: np.ndarray, step: int, residual: float) -> None:
        try:
            self.solver.factor(values)
        except SolverError as exc:
            raise SolverError(
                f"{self.problem.what}: {exc} (eps = {self.problem.eps:.1e}; Newton step "
                f"{step}, relative residual {residual:.3e})"
            ) from None


@dataclass(frozen=True)
class _Equilibrium:
    """The end of the contact iteration: displacements, elongations, contact state."""

    u: np.ndarray
    d: np.ndarray
    closed: np.ndarray
    iterations: int
    changed: tuple[int, ...]
    residual: float


def _set_up(
    lattice: Lattice,
    params: SolveParams,
    name: str,
    bond_stiffness: np.ndarray | None,
    system: LatticeSystem | None,
    factorization: Factorization | None,
) -> tuple[_Problem, Factorization]:
    """The system, the unilateral bonds, eps and the factorization (the caller's, or new)."""
    sign = 1.0 if params.loading == "tension" else -1.0
    k = _stiffness(lattice, params, bond_stiffness)
    if system is None:
        system = LatticeSystem(lattice, k, sign * params.strain, params.platens, name)
    elif (system.strain, system.platens) != (sign * params.strain, params.platens) or not (
        np.array_equal(system.k, k)
    ):
        raise ValueError(
            f"system: built for another loading, platen condition or stiffness than this "
            f"solve of {name}"
        )
    unilateral = (lattice.bond_class == BOND_PP) & (params.contact_law == "unilateral")
    unilateral &= k > 0
    problem = _Problem(
        system=system,
        k=k,
        unilateral=unilateral,
        contacts=np.flatnonzero(unilateral),
        eps=params.regularization * float(k[k > 0].min()),
        band=HYSTERESIS * params.strain * lattice.spacing,
        what=f"{name} ({params.loading})",
    )
    if factorization is not None:
        if factorization.pattern.shape != system.pattern.shape or not np.array_equal(
            factorization.pattern.indices, system.pattern.indices
        ):
            raise ValueError(f"factorization: made for another pattern than the system of {name}")
        return problem, factorization
    return problem, factorization_for(lattice, system, params.solver)


def factorization_for(lattice: Lattice, system: LatticeSystem, backend: str) -> Factorization:
    """A :class:`lemsim.linear.Factorization` of ``system``'s pattern by ``backend``.

    The backend is resolved here (``auto`` by the dofs and the dimension,
    :func:`lemsim.linear.choose_backend`), so that ``amg`` gets the rigid-body modes of
    ``lattice``'s nodes as its near-null space whichever way it was chosen.
    """
    chosen = choose_backend(backend, system.pattern.shape[0], system.dim)
    near_null = rigid_body_modes(lattice.positions) if chosen == "amg" else None
    return Factorization(system.pattern, chosen, near_null, block=system.dim)


def rigid_body_modes(pos: np.ndarray) -> np.ndarray:
    """The rigid-body displacements of nodes at ``pos`` ``(n, D)``, one column each.

    ``D`` translations, then the ``D (D - 1) / 2`` rotations in the planes ``(a, b)``, ``a <
    b`` (``u_a = -x_b``, ``u_b = x_a``): 3 modes in 2D, 6 in 3D, dofs node by node.
    """
    n, dim = pos.shape
    planes = [(a, b) for a in range(dim) for b in range(a + 1, dim)]
    modes = np.zeros((n, dim, dim + len(planes)))
    for a in range(dim):
        modes[:, a, a] = 1.0
    for m, (a, b) in enumerate(planes, start=dim):
        modes[:, a, m] = -pos[:, b]
        modes[:, b, m] = pos[:, a]
    return modes.reshape(n * dim, -1)


class _Contacts:
    """The contact iteration of one solve (an :class:`lemsim.newton.ActiveSet`).

    Each update recomputes the elongations from the displacements and the contact state
    from them; each step is solved by :class:`_NewtonMatrices`. It starts from the
    bilateral problem (every contact closed) and the system's initial displacements.
    """

    def __init__(self, problem: _Problem, newton: _NewtonMatrices) -> None:
        self.problem = problem
        self.newton = newton
        self.what = problem.what
        self.contacts = problem.contacts
        self.u = problem.system.initial()
        self.closed = problem.unilateral.copy()
        self.changed = 0
        self.history: list[int] = []

    def update(self, iteration: int) -> tuple[float, bool]:
        problem, system = self.problem, self.problem.system
        self.d = system.elongation(self.u)
        new = problem.state(self.d, self.closed)
        self.changed = int(np.sum(new != self.closed))
        self.history.append(self.changed)
        self.closed = new
        full = system.BT @ problem.forces(self.d, self.closed)
        self.g = np.where(system.free, full, 0.0)
        scale = float(np.linalg.norm(full[system.constrained])) or 1.0
        del full  # n-length vectors that outlive their use sit beside the factor
        self.residual = float(np.linalg.norm(self.g)) / scale
        return self.residual, self.changed == 0 and iteration > 1

    def direction(self, iteration: int, residual: float) -> np.ndarray:
        newton = self.newton
        tol = NEWTON_TOLERANCE
        if not newton.solver.exact:
            # CG stops once the step meets the tolerance, at NEWTON_TOLERANCE at the
            # tightest (a last step from a residual of 1e-7 asks for 1e-3 of its own, where
            # 1e-7 took 150 iterations: 3D, 8.2e5 dofs), and at CHANGING_RTOL while the
            # contacts change.
            tol = step_tolerance(newton.params.tolerance, residual, NEWTON_TOLERANCE,
                                 self.changed)  # fmt: skip
        return newton.solve(self.closed, -self.g, tol, iteration, residual)

    def advance(self, step: np.ndarray, damped: bool) -> float:
        t = 1.0
        if damped:
            t = step_length(self.d, self.problem.system.elongation(step), self.problem.k,
                            self.problem.unilateral, float(self.g @ step))  # fmt: skip
        self.u = self.u + t * step
        return t


def _iterate(problem: _Problem, params: SolveParams, newton: _NewtonMatrices) -> _Equilibrium:
    """Damped semismooth Newton on the true energy (:func:`lemsim.newton.iterate`).

    The eps term is a proximal one (centred on the current iterate), so it biases no
    converged solution; along floppy modes the gradient vanishes and nothing moves.
    Raises on a cycle of contact states, a stagnating residual or the iteration cap.
    """
    state = _Contacts(problem, newton)
    iterations, residual = iterate(state, params)
    return _Equilibrium(state.u, state.d, state.closed, iterations, tuple(state.history),
                        residual)  # fmt: skip


def _finish(problem: _Problem, newton: _NewtonMatrices, eq: _Equilibrium) -> Solution:
    """Floppy dofs, the loaded part, bond forces and platen reactions of the equilibrium."""
    system, k, free = problem.system, problem.k, problem.system.free
    # Floppy dofs: their displacement is not fixed by the bonds (mechanisms, hanging
    # parts). The response to a random load scaled by eps is of order one there and of
    # order eps / stiffness (below 1e-5) elsewhere.
    probe = np.where(free, np.random.default_rng(0).standard_normal(free.size), 0.0)
    if newton.solver.exact:
        response = newton.solve(eq.closed, problem.eps * probe, PROBE_TOLERANCE, eq.iterations,
                                eq.residual)  # fmt: skip
    else:
        # CG resolves the eps eigenvalues of the floppy modes slowly: a capped run flags
        # those it has resolved (a lower bound; the forces do not depend on it).
        response, its, _ = pcg(newton.solver.matvec(newton.values(eq.closed)),
                               problem.eps * probe, newton.solver.solve, PROBE_TOLERANCE,
                               PROBE_ITERATIONS)  # fmt: skip
        newton.cg_iterations += its
    dim = system.dim
    floppy = (np.abs(response) > FLOPPY_THRESHOLD).reshape(-1, dim).any(axis=1)

    u = eq.u
    active = (k > 0) & ~(problem.unilateral & ~eq.closed)
    still = connected_to_both(system.n_nodes, system.bond_i, system.bond_j, active,
                              system.bottom, system.top)  # fmt: skip
    active &= still[system.bond_i] & still[system.bond_j]
    force = np.where(active, k * eq.d, 0.0)  # the elongations of the final u
    u[~np.repeat(still, dim)] = 0.0
    nodal = (system.BT @ force).reshape(-1, dim)
    reaction = np.zeros_like(nodal)
    cons = system.constrained
    reaction.flat[cons] = nodal.flat[cons]
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(force))):
        raise SolverError(f"{problem.what}: non-finite displacements or forces")
    solver = newton.solver
    return Solution(
        u=u.reshape(-1, dim),
        bond_force=force,
        bond_active=active,
        loaded=still,
        floppy=floppy & still,
        bottom=system.bottom,
        top=system.top,
        reaction=reaction,
        f_top=float(reaction[system.top, dim - 1].sum()),
        platen_distance=system.platen_distance,
        strain=system.strain,
        newton_iterations=eq.iterations,
        contacts_changed=eq.changed,
        cg_iterations=newton.cg_iterations,
        factorizations=solver.factorizations,
        linear_solves=solver.solves,
        residual=eq.residual,
        eps=problem.eps,
        backend=solver.backend,
        cg_runs=tuple(newton.iterations),
    )


def solve(
    lattice: Lattice,
    params: SolveParams,
    name: str = "lattice",
    bond_stiffness: np.ndarray | None = None,
    system: LatticeSystem | None = None,
    factorization: Factorization | None = None,
) -> Solution:
    """Solve the elastic equilibrium of a lattice under uniaxial tension or compression.

    Three phases: :func:`_set_up` (the system, the unilateral bonds, eps, the backend),
    :func:`_iterate` (the damped semismooth Newton iteration on the contact state, its
    linear solves by :class:`_NewtonMatrices`), :func:`_finish` (floppy dofs, the loaded
    part, forces and reactions).

    Parameters
    ----------
    lattice
        The discretized sample.
    params
        Loading, stiffnesses, contact law, platens and solver settings.
    name
        Names the sample in error messages.
    bond_stiffness
        Per-bond stiffness overriding the class stiffnesses of ``params``.
    system
        The :class:`LatticeSystem` of this lattice, loading and stiffness, when the caller
        has built it already (it is read, not modified).
    factorization
        A :class:`lemsim.linear.Factorization` of the system's pattern to use (and leave
        holding the last matrix factorized) instead of a new one of ``params.solver``: a
        fracture run hands its own down, so that the intact solve and the event loop share
        one backend and one symbolic analysis.

    Returns
    -------
    Solution
        Displacements, bond forces, platen reactions and the solver's figures.

    Raises
    ------
    ValueError
        If no part of the sample joins the two platens.
    SolverError
        If a linear solve or the contact iteration does not converge, with the residual.
    """
    problem, solver = _set_up(lattice, params, name, bond_stiffness, system, factorization)
    newton = _NewtonMatrices(problem, params, solver)
    return _finish(problem, newton, _iterate(problem, params, newton))
