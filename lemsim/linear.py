"""Sparse symmetric positive definite solvers behind one interface.

A :class:`Factorization` holds the sparsity pattern of one matrix for its whole life and
takes new values as often as needed (the contact iteration and the fracture loop change
values only, never the pattern), so the ordering and symbolic analysis are done once. The
pattern is the upper triangle only, in CSR with the diagonal present: it is what PARDISO
takes, and, read as CSC, the lower triangle CHOLMOD takes, so the exact fast backends see the
caller's arrays without a copy; products with the whole matrix use it twice
(:func:`symmetric_matvec`).

Backends:

``pardiso``
    MKL PARDISO (through the loader of ``pypardiso``; optional extra ``lemsim[fast]``),
    Cholesky factorization (matrix type 2) of the upper triangle: one symbolic analysis
    (METIS ordering), then a numeric factorization per set of values.
``cholmod``
    CHOLMOD (SuiteSparse's supernodal Cholesky) as bundled in ``cvxopt``, a base
    dependency whose wheels carry their own SuiteSparse and OpenBLAS for Linux x86-64 and
    aarch64, macOS and Windows: the fast exact path wherever MKL is missing. One symbolic
    analysis (AMD ordering), then a numeric factorization per set of values.
``superlu``
    ``scipy.sparse.linalg.splu`` with a symmetric ordering, on the whole matrix; always
    available.
``amg``
    pyamg smoothed aggregation with the rigid-body modes as near-null space, applied as one
    V-cycle: not exact, so it is only ever used as a conjugate-gradient preconditioner.

``auto`` and ``direct`` pick the best exact backend that loads: ``pardiso``, else ``cholmod``,
else ``superlu`` (``benchmarks/bench_solver.py`` measures the choice). Neither ever picks
``amg``: on these lattices the regularized floppy modes leave CG on AMG V-cycles with an
eigenvalue of order ``eps`` to resolve, and it can take thousands of iterations; ``amg`` is
there for memory-bound problems, by name only, and raises with its residual when
``max_cg_iterations`` is reached.

The environment variable ``LEMSIM_DISABLE_BACKENDS`` (comma-separated names, e.g.
``pardiso`` or ``pardiso,cholmod``) makes backends unavailable, as on a platform without
them: the tests use it to keep the fallbacks exercised.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import hashlib
import logging
import math
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from lemsim import resources

if TYPE_CHECKING:
    import pyamg

log = logging.getLogger(__name__)

BACKENDS = ("pardiso", "cholmod", "superlu", "amg")
#: The exact backends in the order ``auto`` and ``direct`` try them.
EXACT_ORDER = ("pardiso", "cholmod", "superlu")


class SolverError(RuntimeError):
    """A linear or contact solve failed; the message names the sample and the residual."""


class SolverMemoryError(MemoryError):
    """A factorization ran out of memory (not a property of the matrix)."""


@functools.cache
def _mkl():
    """The MKL PARDISO entry point found by pypardiso, or None."""
    # MKL's loader ends the process when it cannot map its libraries: ask first.
    resources.require_address_space(
        resources.MKL_ADDRESS_SPACE, "loading MKL PARDISO",
        "raise the limit (ulimit -v, the job's h_vmem) or choose --solver cholmod",
    )  # fmt: skip
    if "PYPARDISO_MKL_RT" not in os.environ:
        # pypardiso's own search, run at import, globs the whole prefix (a second).
        found = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")))
        if found:
            os.environ["PYPARDISO_MKL_RT"] = found[0]
    try:
        import pypardiso

        fn = pypardiso.PyPardisoSolver()._mkl_pardiso
    except (ImportError, OSError) as exc:
        _unless_memory("MKL PARDISO", exc)
        return None
    # MKL maps its processor's kernels and starts its threads at the first call: made here,
    # on a 1 x 1 system, while the address space asked for above is there.
    pt, iparm = np.zeros(64, dtype=np.int64), np.zeros(64, dtype=np.int32)
    one = (np.array([2.0]), np.array([1, 2], dtype=np.int32), np.array([1], dtype=np.int32))
    for phase in (13, -1):
        _pardiso_call(fn, pt, iparm, phase, *one, np.ones(1))
    return fn


def _pardiso_call(
    fn: Callable,
    pt: np.ndarray,
    iparm: np.ndarray,
    phase: int,
    a: np.ndarray,
    ia: np.ndarray,
    ja: np.ndarray,
    b: np.ndarray,
) -> tuple[np.ndarray, int]:
    """One call of MKL's ``pardiso`` on a real SPD matrix (type 2): ``(x, error)``.

    ``pt`` (PARDISO's handle, 64 int64) and ``iparm`` (64 int32) are read and written in
    place; ``a``, ``ia``, ``ja`` the matrix in CSR (the indexing ``iparm[34]`` says), ``b``
    the right-hand sides (one per column).
    """
    i32 = ctypes.POINTER(ctypes.c_int32)
    f64 = ctypes.POINTER(ctypes.c_double)
    b = np.asfortranarray(b, dtype=float)
    x = np.empty_like(b)
    error = ctypes.c_int32(0)
    nrhs = 1 if b.ndim == 1 else b.shape[1]
    fn(
        pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
        ctypes.byref(ctypes.c_int32(1)),
        ctypes.byref(ctypes.c_int32(1)),
        ctypes.byref(ctypes.c_int32(2)),
        ctypes.byref(ctypes.c_int32(phase)),
        ctypes.byref(ctypes.c_int32(ia.size - 1)),
        a.ctypes.data_as(f64),
        ia.ctypes.data_as(i32),
        ja.ctypes.data_as(i32),
        np.zeros(0, dtype=np.int32).ctypes.data_as(i32),
        ctypes.byref(ctypes.c_int32(nrhs)),
        iparm.ctypes.data_as(i32),
        ctypes.byref(ctypes.c_int32(0)),
        b.ctypes.data_as(f64),
        x.ctypes.data_as(f64),
        ctypes.byref(error),
    )
    return x, error.value


def _mkl_threads() -> int:
    """MKL's thread count (1 when MKL is absent)."""
    if _mkl() is None:
        return 1
    import pypardiso

    return int(pypardiso.PyPardisoSolver().libmkl.MKL_Get_Max_Threads())


def disabled_backends() -> set[str]:
    """The backends named in ``LEMSIM_DISABLE_BACKENDS`` (checked against BACKENDS)."""
    text = os.environ.get("LEMSIM_DISABLE_BACKENDS", "")
    names = {part.strip() for part in text.split(",") if part.strip()}
    unknown = names - set(BACKENDS)
    if unknown:
        raise ValueError(
            f"LEMSIM_DISABLE_BACKENDS: expected names among {', '.join(BACKENDS)}, got "
            f"{', '.join(sorted(unknown))}"
        )
    return names


@functools.cache
def _cvxopt_cholmod():
    """The CHOLMOD module of cvxopt, or None."""
    try:
        from cvxopt import cholmod

        return cholmod
    except (ImportError, OSError) as exc:
        _unless_memory("CHOLMOD (cvxopt)", exc)
        return None


def _unless_memory(what: str, exc: BaseException) -> None:
    """Raise :class:`SolverMemoryError` if loading ``what`` failed for want of memory."""
    if resources.is_out_of_memory(exc):
        raise SolverMemoryError(f"loading {what} ran out of memory ({exc})") from None


#: The loaders of the backends that may be missing (the others come with scipy and pyamg).
_LOADERS = {"pardiso": _mkl, "cholmod": _cvxopt_cholmod}


def available(name: str) -> bool:
    """Whether backend ``name`` can be used here (installed and not disabled)."""
    loader = _LOADERS.get(name)
    return name not in disabled_backends() and (loader is None or loader() is not None)


def pardiso_available() -> bool:
    """Whether MKL PARDISO can be loaded (``pip install 'lemsim[fast]'``)."""
    return available("pardiso")


_INSTALL = {
    "pardiso": "pypardiso and mkl (pip install 'lemsim[fast]'; x86-64 only)",
    "cholmod": "cvxopt (pip install cvxopt)",
    "superlu": "scipy",
    "amg": "pyamg",
}


def choose_backend(name: str, n: int, dimension: int = 2) -> str:
    """The backend that ``name`` (``auto``, ``direct`` or a backend) resolves to for n dofs.

    In 2D ``n`` (the unknowns) does not change the choice: the exact backends are ranked
    by speed at every size measured (1e4 to 1e7 dofs, docs/benchmarks.md). In 3D ``auto``
    takes the best exact backend where its factor's estimated peak
    (:func:`lemsim.resources.solve_estimate`) fits in the memory available, and ``amg``
    otherwise. One bilateral solve of 4e5 dofs or more is faster on ``amg``
    (docs/benchmarks.md, "3D solves"), but the fracture loop reuses one factorization for
    thousands of solves, where ``amg`` pays CG iterations for each; the factor's fill grows
    as ``n^(4/3)``.
    """
    if name == "auto" and dimension == 3:
        exact = choose_backend("direct", n)
        available_bytes, _ = resources.available_memory(solver=True)
        fits = available_bytes is None or resources.solve_estimate(n, exact, 3) <= available_bytes
        return exact if fits else "amg"
    if name in BACKENDS:
        if not available(name):
            why = (
                "disabled by LEMSIM_DISABLE_BACKENDS"
                if name in disabled_backends()
                else (f"needs {_INSTALL[name]}")
            )
            raise ValueError(f"solver: {name} is not available here ({why})")
        return name
    if name in ("auto", "direct"):
        for candidate in EXACT_ORDER:
            if available(candidate):
                return candidate
        raise ValueError(
            "solver: no exact backend is available (LEMSIM_DISABLE_BACKENDS disables every one)"
        )
    raise ValueError(
        f"solver: expected auto, direct, amg, pardiso, cholmod or superlu, got {name!r}"
    )


class _Pardiso:
    """MKL PARDISO on the upper triangle of a fixed pattern (phases 11, 22, 33)."""

    exact = True

    def __init__(self, pattern: sp.csr_matrix) -> None:
        # First, so that a failure below leaves the finalizer nothing to release.
        self._pt = np.zeros(64, dtype=np.int64)
        self._analysed = False
        self._ia = np.ascontiguousarray(pattern.indptr, dtype=np.int32)
        self._ja = np.ascontiguousarray(pattern.indices, dtype=np.int32)
        self._iparm = np.zeros(64, dtype=np.int32)
        self._iparm[0] = 1  # the values below, not MKL's defaults
        self._iparm[1] = 2  # METIS nested dissection
        self._iparm[7] = 0  # no iterative refinement inside PARDISO (CG does it)
        self._iparm[17] = -1
        # Several threads need conditional numerical reproducibility for the same bytes on
        # every run; one thread is reproducible without it. With the classic factorization
        # it makes every solve 3x slower (1.1e6 dofs, 2 threads: 0.35 s against 0.13 s,
        # benchmarks/bench_pardiso.py); with the two-level one (iparm[23] = 1), nothing.
        self._iparm[23] = 1
        self._iparm[33] = 1 if _mkl_threads() > 1 else 0
        self._iparm[34] = 1  # zero-based ia and ja: the pattern's own arrays
        self._a = np.zeros(self._ja.size)

    def _call(self, phase: int, b: np.ndarray | None = None) -> np.ndarray:
        if b is None:  # phases without a right-hand side: PARDISO reads neither array
            b = np.zeros(1)
        x, error = _pardiso_call(_mkl(), self._pt, self._iparm, phase, self._a, self._ia,
                                self._ja, b)  # fmt: skip
        if error == -2 and phase > 0:
            self.release()  # what it holds, at once: the message needs memory too
            self._analysed = False
            raise SolverMemoryError(
                f"PARDISO ran out of memory in phase {phase} (error -2, not enough memory)"
            )
        if error != 0:
            what = {-4: "zero pivot", -3: "reordering problem"}
            raise SolverError(
                f"PARDISO failed in phase {phase}: error {error} "
                f"({what.get(error, 'see the MKL documentation')}); the matrix is not "
                "positive definite or is singular"
            )
        return x

    def factor(self, data: np.ndarray) -> None:
        # PARDISO reads the values in phases 11 and 22 only (no iterative refinement).
        self._a = np.ascontiguousarray(data, dtype=float)
        if not self._analysed:
            self._call(11)
            self._analysed = True
        self._call(22)

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._call(33, b)

    def release(self) -> None:
        """Free what PARDISO allocated for this pattern (phase -1), once; then nothing."""
        if self._pt.any():  # PARDISO's handle: zero until it allocates
            try:
                self._call(-1)
            except Exception:  # noqa: S110 - a failed release leaves nothing to retry
                pass
            self._pt[:] = 0

    def __del__(self) -> None:
        # At interpreter exit the process frees MKL's memory anyway; never raise here.
        if hasattr(self, "_pt"):
            self.release()


class _Cholmod:
    """CHOLMOD (cvxopt) on the lower triangle of a fixed pattern: symbolic once, numeric often."""

    exact = True

    def __init__(self, pattern: sp.csr_matrix) -> None:
        from cvxopt import matrix, spmatrix

        n = pattern.shape[0]
        # The upper triangle's CSR entries, in order, are the lower triangle's CSC ones:
        # spmatrix stores CSC, so later values are assigned in this order (M.V).
        col = np.repeat(np.arange(n, dtype=np.int64), np.diff(pattern.indptr))
        self._m = spmatrix(0.0, matrix(pattern.indices.astype(np.int64)), matrix(col), (n, n))
        del col
        self._matrix = matrix
        self._f = None

    def factor(self, data: np.ndarray) -> None:
        cholmod = _cvxopt_cholmod()
        self._m.V = self._matrix(np.ascontiguousarray(data, dtype=float))
        try:
            if self._f is None:
                self._f = cholmod.symbolic(self._m)
            cholmod.numeric(self._m, self._f)
        except ArithmeticError as exc:  # CHOLMOD: the matrix is not positive definite
            raise SolverError(f"CHOLMOD failed: {exc}; the matrix is not positive definite "
                              "or is singular") from None  # fmt: skip
        except MemoryError as exc:  # CHOLMOD_OUT_OF_MEMORY, as cvxopt raises it
            self._f = None
            raise SolverMemoryError(f"CHOLMOD ran out of memory ({exc})") from None

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = self._matrix(np.asarray(b, dtype=float))
        _cvxopt_cholmod().solve(self._f, x)
        out = np.array(x)
        return out.ravel() if np.ndim(b) == 1 else out


class _SuperLU:
    exact = True

    def __init__(self, pattern: sp.csr_matrix) -> None:
        self._pattern = pattern
        self._lu = None

    def factor(self, data: np.ndarray) -> None:
        a = full_matrix(upper_matrix(self._pattern, data)).tocsc()
        try:
            self._lu = spla.splu(a, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
        except RuntimeError as exc:  # "Factor is exactly singular"
            raise SolverError(f"SuperLU failed: {exc}; the matrix is singular") from None

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._lu.solve(b)


#: Rows of the coarsest AMG matrix, which pyamg inverts densely (a pseudo-inverse: the
#: coarse Galerkin matrix can be singular where aggregates have fewer modes than dofs).
COARSE_DOFS = 500
#: Row blocks in which the 3D set-up forms the first coarse matrix.
_COARSE_PIECES = 8


class _AMG:
    """Smoothed aggregation of nodes (the pattern's D x D blocks), applied as one V-cycle.

    The hierarchy is :func:`_lean_hierarchy`'s (pyamg's smoothed aggregation, its finest
    level built on the CSR matrix, in less memory). The rigid-body modes are exact
    near-null vectors of a lattice of central springs, so they are not smoothed first
    (pyamg's ``improve_candidates``, half of the set-up). The cycle is
    :class:`lemsim.multigrid.VCycle`: each level is relaxed by one forward Gauss-Seidel
    sweep before the coarse correction and one backward after (the cycle stays symmetric,
    as CG needs; pyamg's default is a symmetric sweep on each side, twice the work for
    fewer iterations than it costs), compiled, on CSR matrices. In 3D the finest level is relaxed
    dof by dof on the CSR matrix: a central bond couples the dofs along its direction only,
    so the 3 x 3 blocks a block sweep visits hold 2.8 times the matrix's entries. In 2D it
    is relaxed node by node (2 x 2 blocks): the floppy modes of nodes hung on one bond are
    common there, and only a block sweep resolves them (dof by dof, CG took 1.7 times the
    iterations on a 100-disk lattice). Against pyamg's defaults: 2.9-3.8 times faster at
    8.2e5 dofs in 3D (with the step tolerances of :func:`lemsim.newton.step_tolerance`);
    in 2D see docs/benchmarks.md, "2D solves on the iterative path".
    """

    exact = False

    def __init__(self, pattern: sp.csr_matrix, near_null: np.ndarray | None, block: int) -> None:
        self._pattern = pattern
        self._near_null = near_null
        self._block = block
        self._m = None
        self._finest = None  # the hierarchy's finest matrix, and a digest of its values
        self._digest = b""

    def factor(self, data: np.ndarray) -> None:
        from lemsim import multigrid

        self._m, self._finest, self._digest = None, None, b""  # not held beside the new one
        a = full_matrix(upper_matrix(self._pattern, data))
        # pyamg's spectral-radius estimates start from numpy's global random state: seeded
        # here (and restored) so that the same inputs give the same bytes.
        state = np.random.get_state()  # noqa: NPY002 (pyamg's, the legacy global)
        np.random.seed(0)  # noqa: NPY002
        try:
            # pyamg counts max_coarse in block rows, a block being one node's dofs on the
            # finest level and one aggregate's near-null modes below: the bound is set so
            # that the coarsest matrix, which it inverts densely, has about COARSE_DOFS rows.
            modes = 1 if self._near_null is None else self._near_null.shape[1]
            max_coarse = max(1, COARSE_DOFS // modes)
            ml = _lean_hierarchy(a, self._block, self._near_null, max_coarse)
        finally:
            np.random.set_state(state)  # noqa: NPY002
        # The finest level is relaxed node by node in 2D, dof by dof in 3D (the class's
        # docstring); the coarser ones by aggregate (their modes).
        blocks = [1 if self._block == 3 else self._block] + [modes] * (len(ml.levels) - 1)
        del a  # the finest level's matrix: the hierarchy holds it
        hierarchy = multigrid.levels(ml.levels, blocks)
        coarsest, coarse_solver = hierarchy[-1].a, ml.coarse_solver
        del ml
        self._m = multigrid.VCycle(hierarchy, functools.partial(coarse_solver, coarsest))
        self._finest, self._digest = hierarchy[0].a, _digest(data)

    def product(self, data: np.ndarray) -> Callable[[np.ndarray], np.ndarray] | None:
        """The product with the hierarchy's own matrix if it has the values ``data``."""
        if self._finest is None or _digest(data) != self._digest:
            return None
        return self._finest.dot

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._m(b)


def _lean_hierarchy(
    a: sp.csr_matrix, block: int, near_null: np.ndarray, max_coarse: int
) -> pyamg.MultilevelSolver:
    """Smoothed aggregation (pyamg's) of ``a``, its finest level built in less memory.

    The finest level is pyamg's (the strength of connection at ``theta = 0``, i.e. the node
    graph; standard aggregation; the tentative prolongator ``T`` of the near-null modes; one
    Jacobi smoothing step ``P = T - omega / rho(D^-1 A) D^-1 A T`` with ``omega = 4/3``;
    ``R = P^T``; ``A_1 = R A P``), built on the CSR matrix rather than on its node blocks
    (a central bond couples the dofs along its direction only, so the 3 x 3 blocks hold
    2.8 times the entries in 3D), and without forming ``D^-1 A`` (pyamg's smoother holds
    two scaled copies of the matrix beside it): the spectral radius is estimated with the
    product ``x -> D^-1 (A x)``, and ``D^-1`` scales the rows of ``A T`` in place. ``R``
    is ``P``'s transposed view, not a copy. The coarser levels are pyamg's, from ``A_1``
    in blocks of the modes, without candidate smoothing.

    ``a`` is the whole matrix (dofs node by node, ``block`` per node); ``near_null`` the
    modes, one column each; ``max_coarse`` the block rows below which no level is
    coarsened further.
    """
    import pyamg
    from pyamg.aggregation import fit_candidates, standard_aggregation
    from pyamg.multilevel import MultilevelSolver
    from pyamg.util.linalg import approximate_spectral_radius
    from pyamg.util.utils import scale_rows

    n = a.shape[0]
    options = {"symmetry": "symmetric", "strength": "symmetric", "max_coarse": max_coarse,
               "improve_candidates": None}  # fmt: skip
    if n // block <= max_coarse:
        ml = pyamg.smoothed_aggregation_solver(a.tobsr((block, block)), B=near_null, **options)
        ml.levels[0].A = a
        return ml
    # The node graph, each node's neighbours in the order of their first entry in its
    # rows, as in pyamg's node blocks of ``a``: its standard aggregation depends on that
    # order, and this one gives pyamg's own aggregates (sorted, CG took 91 iterations
    # against 89 on a 60-sphere lattice: docs/benchmarks.md, "3D solves").
    nodes = n // block
    node_of = np.repeat(np.arange(nodes), np.diff(a.indptr[::block]))
    first = np.unique(node_of * nodes + a.indices // block, return_index=True)[1]
    first.sort()
    graph = sp.csr_matrix(
        (np.ones(first.size), a.indices[first] // block,
         np.concatenate(([0], np.cumsum(np.bincount(node_of[first], minlength=nodes))))),
        shape=(nodes, nodes),
    )  # fmt: skip
    del node_of, first
    t, coarse_modes = fit_candidates(standard_aggregation(graph)[0], near_null)
    del graph
    t = t.tocsr()
    diagonal = a.diagonal()
    d_inv = np.divide(1.0, diagonal, out=np.zeros_like(diagonal), where=diagonal != 0)
    del diagonal
    jacobi = spla.LinearOperator((n, n), matvec=lambda x, d=d_inv: d * (a @ x.ravel()), dtype=float)
    rho = approximate_spectral_radius(jacobi)
    del jacobi
    p = a @ t
    scale_rows(p, (-4.0 / 3.0 / rho) * d_inv, copy=False)
    del d_inv
    p = p + t
    del t
    modes = coarse_modes.shape[1]
    # A_1 = P^T A P by blocks of its rows, (P^T)[rows] A P, so that no product the size of
    # A P is ever held (it was the set-up's peak).
    pt = p.T.tocsr()
    step = -(-pt.shape[0] // _COARSE_PIECES)
    coarse = sp.vstack([(pt[lo : lo + step] @ a) @ p for lo in range(0, pt.shape[0], step)],
                       format="csr")  # fmt: skip
    del pt
    coarse = coarse.tobsr((modes, modes))
    coarse.symmetry = "symmetric"
    below = pyamg.smoothed_aggregation_solver(coarse, B=coarse_modes, **options)
    finest = MultilevelSolver.Level()
    finest.A, finest.B, finest.P, finest.R = a, near_null, p, p.T
    return MultilevelSolver([finest, *below.levels], coarse_solver="pinv")


def _digest(data: np.ndarray) -> bytes:
    """A digest of an array's values (equal values, equal digests)."""
    return hashlib.blake2b(np.ascontiguousarray(data).view(np.uint8), digest_size=16).digest()


class Factorization:
    """A solver for SPD matrices sharing one sparsity pattern.

    Parameters
    ----------
    pattern
        Upper triangle, diagonal included, as a CSR matrix with sorted indices: the pattern
        every later :meth:`factor` call fills; only its structure is used.
    backend
        ``auto``, ``direct``, ``pardiso``, ``cholmod``, ``superlu`` or ``amg``.
    near_null
        Near-null space (rigid-body modes, one column each) for ``amg``.
    block
        Dofs per node, the dimension D: ``amg`` aggregates nodes (the pattern's D x D
        blocks) and ``auto`` chooses by it (:func:`choose_backend`).
    """

    def __init__(
        self,
        pattern: sp.csr_matrix,
        backend: str = "auto",
        near_null: np.ndarray | None = None,
        block: int = 1,
    ) -> None:
        pattern = sp.csr_matrix(pattern)
        if not pattern.has_sorted_indices:
            pattern.sort_indices()
        # Sorted rows: a row lies in the upper triangle, diagonal included, when its first
        # column is its own index.
        n = pattern.shape[0]
        lead = pattern.indices[pattern.indptr[:-1].clip(max=max(pattern.nnz - 1, 0))]
        if pattern.shape != (n, n) or np.any(
            (np.diff(pattern.indptr) == 0) | (lead != np.arange(n))
        ):
            raise ValueError(
                "pattern: expected a square upper triangle with every diagonal entry present "
                "(scipy.sparse.triu of the symmetric matrix)"
            )
        self.pattern = pattern
        self.backend = choose_backend(backend, pattern.shape[0], block)
        self.factorizations = 0
        self.solves = 0
        if self.backend == "pardiso":
            self._impl = _Pardiso(pattern)
        elif self.backend == "cholmod":
            self._impl = _Cholmod(pattern)
        elif self.backend == "superlu":
            self._impl = _SuperLU(pattern)
        else:
            self._impl = _AMG(pattern, near_null, block)
        self.exact: bool = self._impl.exact

    def factor(self, data: np.ndarray) -> None:
        """Factorize (or coarsen, for ``amg``) the matrix with values ``data`` (CSR order)."""
        self._impl.factor(data)
        self.factorizations += 1

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Apply the inverse of the factorized matrix (one V-cycle for ``amg``)."""
        self.solves += 1
        return self._impl.solve(b)

    def matvec(self, data: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """The product with the whole symmetric matrix of values ``data``.

        On the iterative path, where CG makes hundreds of products with the matrix it last
        coarsened, the hierarchy's own copy of the whole matrix serves when it has these
        values (one pass over it takes a third of the time of two over the upper triangle).
        """
        held = None if self.exact else self._impl.product(data)
        return held or symmetric_matvec(upper_matrix(self.pattern, data))


def upper_matrix(pattern: sp.csr_matrix, data: np.ndarray) -> sp.csr_matrix:
    """The CSR matrix of ``pattern``'s structure and the values ``data`` (no copy)."""
    return sp.csr_matrix((data, pattern.indices, pattern.indptr), shape=pattern.shape)


def full_matrix(upper: sp.csr_matrix) -> sp.csr_matrix:
    """The symmetric matrix whose upper triangle, diagonal included, is ``upper``."""
    strict = sp.triu(upper, k=1, format="csr")
    return (upper + strict.T).tocsr()


def symmetric_matvec(upper: sp.csr_matrix) -> Callable[[np.ndarray], np.ndarray]:
    """``x -> A x`` for the symmetric ``A`` of upper triangle ``upper`` (two passes over it).

    ``upper`` has its diagonal first in every row (the pattern :class:`Factorization`
    checks), so the diagonal is read where it is, with no n-length copy held.
    """

    def matvec(x: np.ndarray) -> np.ndarray:
        return upper @ x + upper.T @ x - upper.data[upper.indptr[:-1]] * x

    return matvec


class _Breakdown(ArithmeticError):
    """CG met a zero or non-finite curvature (the iterate is no longer finite)."""


def pcg(
    a: sp.csr_matrix | Callable[[np.ndarray], np.ndarray],
    b: np.ndarray,
    precondition: Callable[[np.ndarray], np.ndarray],
    tolerance: float,
    max_iterations: int,
    x0: np.ndarray | None = None,
    aim: float = 0.1,
) -> tuple[np.ndarray, int, float]:
    """Preconditioned conjugate gradients on ``a x = b``.

    CG stops on its recursive residual, which drifts from the true one, at ``aim *
    tolerance``. Returns ``(x, iterations, relative residual |b - a x| / |b|)``; the caller
    decides what an unconverged result means (nothing is raised here). A breakdown (the
    iterate turns non-finite) ends the run at once with an infinite residual.
    """
    matvec = a if callable(a) else a.dot
    n = b.size
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        return np.zeros(n), 0, 0.0
    op = spla.LinearOperator((n, n), matvec=matvec, dtype=float)
    m = spla.LinearOperator((n, n), matvec=precondition, dtype=float)
    count = [0]

    def step(x: np.ndarray) -> None:
        count[0] += 1
        if not math.isfinite(float(x.sum())):
            raise _Breakdown

    # Solved for b / |b|: CG's inner products are squares of the residual, which underflow
    # for a right-hand side as small as the forces of a fragment that carries nothing.
    start = None if x0 is None else x0 / bnorm
    try:
        with np.errstate(invalid="ignore", divide="ignore"):
            x, _ = spla.cg(
                op, b / bnorm, x0=start, rtol=aim * tolerance, atol=0.0,
                maxiter=max_iterations, M=m, callback=step,
            )  # fmt: skip
    except _Breakdown:
        return np.zeros(n), count[0], math.inf
    x *= bnorm
    residual = float(np.linalg.norm(b - matvec(x))) / bnorm
    # A breakdown (a preconditioner that is not positive definite) leaves NaNs: no result.
    return x, count[0], residual if math.isfinite(residual) else math.inf
