"""Event-driven elastic-brittle fracture of the lattice (docs/model.md §3, §4).

From an unstressed, undamaged reference the equilibrium is positively homogeneous in the
imposed strain (the energy is quadratic on each cone of contact states), so with the bonds
that are left the forces at a load factor ``lambda`` are ``lambda`` times those at the unit
strain ``params.strain``. Each event therefore:

1. takes the equilibrium at unit strain with the current bonds (contacts unilateral),
2. finds the smallest ``lambda`` at which one bond reaches its threshold (tension or
   compression, per class) with its own force or, with a ``critical_distance``, the force
   averaged over that distance (:mod:`lemsim.averaging`: linear in the forces, so still
   ``lambda`` times the unit strain's), records ``(lambda strain, lambda sigma)`` on the
   response curve,
3. breaks that bond for good and restores the equilibrium (contacts may open or close).
   With the saw-tooth law (``teeth > 1``) a bond that reaches its tensile threshold steps
   down one tooth instead: its secant stiffness and its threshold fall along a straight
   softening line from ``(F_t / k, F_t)`` to zero force, placed so that the teeth
   dissipate ``F_t crack_opening / 2`` (:func:`teeth_of`, :func:`equivalent_end`); its
   last tooth breaks it. One event per tooth, each a stiffness change of the same kind as
   a break, so everything below holds for both laws.

The run stops when a stress falls below ``stop_fraction`` of the peak (``softened``): with
``softening = "next_break"`` the stress at which the next bond breaks, with
``"held_strain"`` the stress the sample carries at the largest strain reached so far
(``lambda_max`` times the unit strain's, with the bonds left: what a displacement-controlled
test would hold; a cascade of breaks at falling load that the sample survives, such as one
grain's interface unzipping in compression, does not end the run). It also stops when no
path of load-carrying bonds joins the platens any more (``disconnected``), or after
``max_events`` (``max_events``). The events do not depend on the rule, only where the log
ends.

Speed: every matrix of the run is ``A0 + G S G^T``, the matrix ``A0`` of the last
factorization plus a rank-r change (one column of ``G`` per bond whose stiffness changed
since: broken bonds, contacts opened or closed). Woodbury's identity applies its inverse
with the held factorization: ``K^-1 v = y - W (I + S H)^-1 S G^T y`` with ``y = A0^-1 v``,
``W = A0^-1 G`` and ``H = G^T W``, so a new modification costs one triangular-solve pair
(its column of ``W``) and the Newton step that restores equilibrium after it costs none:
the new out-of-balance force lies in the span of ``G``, and ``K^-1 G = W (I + S H)^-1``.
After ``refactor_period`` modifications the matrix is refactorized (numeric phase only: the
pattern never changes). The regularization ``eps`` of :mod:`lemsim.solver` is proximal here
too: each Newton step is ``(K + eps I) p = -grad E(u)``, so floppy fragments left by the
breaks stay put and the converged forces carry no bias; the out-of-balance force is checked
after every event against ``params.tolerance`` and one more step is taken where it is above.

Phases: :func:`_set_up` (intact solve, factorization, the fixed :class:`_Setup`),
:func:`_next_break` (the criterion), :func:`_break` and :func:`_settle` (the equilibrium
after a change), :func:`_result`; :func:`fracture` runs the loop and its stopping rules.
:func:`teeth_of` is the saw-tooth law on plain arrays.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import xarray as xr
from scipy.optimize import brentq

from lemsim.averaging import averaged, averaging_weights
from lemsim.contract import plain
from lemsim.lattice import BOND_NAMES, BOND_PP, Lattice
from lemsim.linear import EXACT_ORDER, Factorization, SolverError
from lemsim.params import FractureParams, SolveParams
from lemsim.run import FORCE_UNITS, STRESS_UNITS, lattice_base
from lemsim.solver import (
    HYSTERESIS,
    STALL_FACTOR,
    STALL_STEPS,
    LatticeSystem,
    Solution,
    active_set_cycle,
    connected_to_both,
    cycling_error,
    solve,
    step_length,
)

log = logging.getLogger(__name__)

#: Top-platen force, relative to the intact sample's, below which connectivity is checked.
DISCONNECTED = 1e-6
#: Bond forces, relative to the intact sample's largest, below which a bond carries nothing.
NOISE = 1e-9
#: Platen reactions, relative to the intact sample's, below which the residual is taken
#: relative to this fraction of the intact reactions instead.
RESIDUAL_FLOOR = 1e-3


@dataclass(frozen=True)
class FractureResult:
    """The log of an event-driven fracture run.

    Per-event arrays (one entry per break or tooth, in order) are the state just before the
    break unless said otherwise. Strains and stresses are signed (tension positive),
    stresses in units of k_m per mean diameter, forces in k_m mean diameters.

    Attributes
    ----------
    load_factor
        ``lambda``: the multiple of the unit strain at which the bond breaks.
    strain, stress
        The response curve: ``lambda strain`` and ``lambda F_top / W``.
    stress_after
        ``lambda F_top / W`` with the bond broken and equilibrium restored (same strain).
    bond, bond_class, compressive
        The bond of the event, its class, and whether it broke in compression.
    tooth
        The bond's teeth stepped down after the event (1 ... ``teeth``); ``teeth`` where it
        broke for good (always, with ``teeth = 1`` or a compressive break).
    force
        Its force at the break as the criterion sees it (signed): its own force, or with a
        ``critical_distance`` the average of :mod:`lemsim.averaging`; the threshold.
    contacts_changed, newton_iterations, residual
        Contacts opened or closed, Newton steps and the relative out-of-balance force of
        the equilibrium after the break.
    broken
        Per bond: broken (for good) by the end of the run.
    break_event
        Per bond: the event that broke it for good, -1 for the others.
    bond_tooth
        Per bond: the teeth stepped down by the end (0 intact, ``teeth`` broken).
    bond_force
        Bond forces of the final state at the unit strain.
    intact
        The solve of the intact sample at the unit strain.
    effective_modulus
        Initial slope ``F_top / (W strain)`` of the intact sample.
    status
        ``softened``, ``disconnected`` or ``max_events``.
    factorizations, triangular_solves
        Numeric factorizations and triangular-solve pairs (one per right-hand side) of the
        event loop, the intact solve excluded.
    """

    load_factor: np.ndarray
    strain: np.ndarray
    stress: np.ndarray
    stress_after: np.ndarray
    bond: np.ndarray
    bond_class: np.ndarray
    compressive: np.ndarray
    tooth: np.ndarray
    force: np.ndarray
    contacts_changed: np.ndarray
    newton_iterations: np.ndarray
    residual: np.ndarray
    broken: np.ndarray
    break_event: np.ndarray
    bond_tooth: np.ndarray
    bond_force: np.ndarray
    intact: Solution
    effective_modulus: float
    status: str
    factorizations: int
    triangular_solves: int

    @property
    def peak_event(self) -> int:
        """Index of the event at the largest |stress| (-1 without events)."""
        return int(np.argmax(np.abs(self.stress))) if self.stress.size else -1

    @property
    def peak_stress(self) -> float:
        """Strength: the stress of the peak event (signed), 0 without events."""
        return float(self.stress[self.peak_event]) if self.stress.size else 0.0

    @property
    def peak_strain(self) -> float:
        """Strain of the peak event (signed), 0 without events."""
        return float(self.strain[self.peak_event]) if self.stress.size else 0.0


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


def tooth_corner(
    limit: np.ndarray | float, end: np.ndarray | float, x: np.ndarray | float, spacing: str
) -> tuple[np.ndarray, np.ndarray]:
    """Elongation of a tooth's corner on the softening line, and its share of ``F_t``.

    The line runs from ``(limit, 1)`` to ``(end, 0)`` (forces per ``F_t``); ``x = i /
    teeth`` for tooth ``i``. The corner's elongation is ``limit + x (end - limit)`` for
    ``"uniform"`` teeth and ``limit (end / limit)^x`` for ``"geometric"`` ones
    (:attr:`lemsim.params.FractureParams.tooth_spacing`): both ``limit`` at ``x = 0`` and
    ``end`` at ``x = 1``, lengths in the unit of ``limit`` and ``end``. Its share is
    ``(end - delta) / (end - limit)``: ``1 - x`` for uniform teeth, and 1 at tooth 0
    (also for bonds that never soften, whose ``end`` may equal ``limit``).
    """
    if spacing == "uniform":
        return end - (1.0 - x) * (end - limit), 1.0 - x
    if spacing != "geometric":
        allowed = " or ".join(FractureParams.CHOICES["tooth_spacing"])
        raise ValueError(f"tooth_spacing: expected {allowed}, got {spacing!r}")
    delta = limit * (end / limit) ** x
    span = end - limit
    return delta, np.where(x == 0, 1.0, (end - delta) / np.where(span == 0, 1.0, span))


def teeth_of(
    k: np.ndarray,
    f_t: np.ndarray,
    tooth: np.ndarray,
    teeth: int,
    end: np.ndarray | float,
    spacing: str = "uniform",
) -> tuple[np.ndarray, np.ndarray]:
    """Tensile threshold and secant stiffness of bonds at a tooth of the saw-tooth law.

    Tooth ``i`` (``0 ... teeth - 1``) of a bond of stiffness ``k`` and tensile threshold
    ``F_t`` has its corner ``(delta_i, F_i)`` on the teeth's line, from the elastic limit
    ``(F_t / k, F_t)`` to ``(end, 0)``: ``delta_i`` is :func:`tooth_corner`'s at
    ``x = i / teeth``, the threshold ``F_i = F_t (end - delta_i) / (end - F_t / k)``
    (``F_t (1 - i / teeth)`` for uniform teeth) and the secant stiffness ``F_i / delta_i``.
    Tooth 0 is the intact bond (stiffness ``k`` exactly). ``end`` is :func:`equivalent_end`
    of the crack opening.

    Parameters
    ----------
    k, f_t
        Intact stiffnesses (k_m) and tensile thresholds (forces, k_m mean diameters).
    tooth
        Teeth stepped down so far, each below ``teeth``.
    teeth, end
        The number of teeth, and the elongation where the teeth's line reaches zero force
        (mean diameters, above every ``F_t / k``).
    spacing
        :attr:`lemsim.params.FractureParams.tooth_spacing`.

    Returns
    -------
    threshold, secant
        Per bond, the force at which it steps down next, and its stiffness now.
    """
    reach, left = tooth_corner(f_t / k, end, tooth / teeth, spacing)
    threshold = f_t * left
    secant = np.where(tooth == 0, k, threshold / np.where(tooth == 0, 1.0, reach))
    return threshold, secant


def sawtooth_dissipation(limit: float, end: float, teeth: int, spacing: str = "uniform") -> float:
    """Energy one bond dissipates down its teeth at fixed elongation, per unit threshold.

    With the teeth of :func:`teeth_of` between ``(limit, 1)`` and ``(end, 0)`` (limit
    ``F_t / k``; forces per ``F_t``), each step down at ``delta_i`` releases
    ``delta_i^2 (k_i - k_{i+1}) / 2``, the last to ``k_teeth = 0``. In units of ``F_t``
    times the length unit of ``limit`` and ``end``. ``teeth = 1``: ``limit / 2``.
    """
    x = np.arange(teeth + 1) / teeth
    delta, left = tooth_corner(limit, end, x, spacing)
    secant = left / delta
    return float(0.5 * np.sum(delta[:-1] ** 2 * (secant[:-1] - secant[1:])))


def equivalent_end(
    limit: np.ndarray, crack_opening: float, teeth: int, spacing: str = "uniform"
) -> np.ndarray:
    """Where the teeth's line must end for each bond to dissipate ``F_t crack_opening / 2``.

    The teeth of a line ending at the crack opening ``w_c`` dissipate less than the area
    ``F_t w_c / 2`` under it (the saw-tooth cuts corners), and by a fraction that depends
    on ``w_c / limit``, so on the spacing. The end is stretched until
    :func:`sawtooth_dissipation` equals that area: each bond dissipates exactly the
    linear-softening energy at every resolution and for any number of teeth (the energy
    equivalence of sequentially linear analysis). One root per distinct ``limit``.

    Parameters
    ----------
    limit
        Elastic limits ``F_t / k`` (mean diameters), each below ``crack_opening``.
    crack_opening, teeth, spacing
        :class:`lemsim.params.FractureParams` ``crack_opening`` (mean diameters),
        ``teeth`` (>= 2) and ``tooth_spacing``.
    """
    values, where = np.unique(limit, return_inverse=True)
    ends = np.empty(values.size)
    target = 0.5 * crack_opening

    def gap(e: float, lim: float) -> float:
        return sawtooth_dissipation(lim, e, teeth, spacing) - target

    for n, lim in enumerate(values):
        hi = 2.0 * crack_opening
        while gap(hi, lim) < 0.0:
            hi *= 2.0
        ends[n] = brentq(gap, crack_opening, hi, args=(lim,), xtol=1e-15 * hi, rtol=1e-14)
    return ends[where.reshape(np.shape(limit))]


@dataclass(frozen=True)
class _Setup:
    """What a fracture run holds fixed.

    Attributes
    ----------
    system
        The intact lattice's linear system (elongation operator ``B``, free dofs, platens).
    params, what, sign
        The solve parameters (exact backend), the run's name in messages, and the
        loading's sign (+1 tension, -1 compression).
    k, unilateral, contacts
        Bond stiffnesses; which bonds are unilateral contacts, and their indices.
    eps, band, damped
        Proximal regularization, contact hysteresis band (length), Armijo line search.
    f_t, f_c
        Tensile and compressive thresholds per bond (forces, magnitudes), intact.
    teeth, tooth_spacing, tooth_end
        The saw-tooth law (:func:`teeth_of`; 1 is elastic-brittle), where its teeth lie,
        and, per bond, the end of its teeth's line (:func:`equivalent_end`; the crack
        opening where unused).
    weights, average_over
        :func:`lemsim.averaging.averaging_weights`, or None for the local criterion; which
        bonds the average counts (``FractureParams.average_over``).
    floor
        Lower bound of the residual's scale (a fraction of the intact reactions).
    """

    system: LatticeSystem
    params: SolveParams
    what: str
    sign: float
    k: np.ndarray
    unilateral: np.ndarray
    contacts: np.ndarray
    eps: float
    band: float
    damped: bool
    f_t: np.ndarray
    f_c: np.ndarray
    teeth: int
    tooth_spacing: str
    tooth_end: np.ndarray
    weights: sp.csr_matrix | None
    average_over: str
    floor: float


@dataclass(frozen=True)
class _State:
    """An equilibrium between events (forces at the unit strain).

    ``u`` displacements (flat), ``d = B u`` elongations, ``full = B^T (keff d)`` nodal
    forces and ``res`` their relative out-of-balance on the free dofs; ``closed`` the closed
    contacts, ``keff`` the bond stiffnesses in use (0 for broken bonds and open contacts),
    ``stiffness`` those of the bond law (``k``, a tooth's secant, 0 for broken bonds; open
    contacts keep ``k``), ``tooth`` the teeth stepped down, ``broken`` the broken bonds.
    """

    u: np.ndarray
    d: np.ndarray
    full: np.ndarray
    res: float
    closed: np.ndarray
    keff: np.ndarray
    stiffness: np.ndarray
    tooth: np.ndarray
    broken: np.ndarray


def _set_up(
    lattice: Lattice, params: SolveParams, fparams: FractureParams, name: str
) -> tuple[_Setup, Solution, LowRankSolver, _State]:
    """Solve the intact sample and factorize its matrix: the run's fixed part and start."""
    if params.solver == "amg":
        raise ValueError("solver: fracture needs an exact factorization (auto, direct, "
                         "pardiso, cholmod or superlu), got 'amg'")  # fmt: skip
    backend = params.solver if params.solver in EXACT_ORDER else "direct"
    params = replace(params, solver=backend)
    sign = 1.0 if params.loading == "tension" else -1.0
    cls = lattice.bond_class
    k = params.class_stiffness()[cls]
    system = LatticeSystem(lattice, k, sign * params.strain, params.platens, name)
    intact = solve(lattice, params, name=name, system=system)
    unilateral = (cls == BOND_PP) & (params.contact_law == "unilateral")
    t_cls, c_cls = fparams.thresholds()
    unit = params.k_m * lattice.spacing
    weights = (averaging_weights(lattice, fparams.critical_distance)
               if fparams.critical_distance > lattice.spacing else None)  # fmt: skip
    # Residuals are relative to the platen reactions, floored at a fraction of the intact
    # sample's: a sample that has (nearly) come apart has next to nothing left to balance,
    # and its fragments' round-off would otherwise never meet a relative tolerance.
    floor = RESIDUAL_FLOOR * float(np.linalg.norm(intact.reaction.ravel()[system.constrained]))
    f_t = t_cls[cls] * unit
    w_c = fparams.crack_opening_at(lattice.spacing)
    tooth_end = np.full(k.size, w_c)
    if fparams.teeth > 1:
        softens = ~unilateral
        _check_crack_opening(fparams, f_t / k, softens, cls, lattice.spacing)
        tooth_end[softens] = equivalent_end((f_t / k)[softens], w_c, fparams.teeth,
                                          fparams.tooth_spacing)  # fmt: skip
    setup = _Setup(
        system=system,
        params=params,
        what=f"{name} ({params.loading}, fracture)",
        sign=sign,
        k=k,
        unilateral=unilateral,
        contacts=np.flatnonzero(unilateral),
        eps=params.regularization * float(k.min()),
        band=HYSTERESIS * params.strain * lattice.spacing,
        damped=params.line_search == "armijo",
        f_t=f_t,
        f_c=c_cls[cls] * unit,
        teeth=fparams.teeth,
        tooth_spacing=fparams.tooth_spacing,
        tooth_end=tooth_end,
        weights=weights,
        average_over=fparams.average_over,
        floor=floor,
    )
    closed = unilateral & intact.bond_active
    keff = np.where(unilateral & ~closed, 0.0, k)
    free = system.free
    lowrank = LowRankSolver(Factorization(system.pattern, backend),
                            (system.B @ sp.diags(free.astype(float))).tocsr(),
                            fparams.refactor_period)  # fmt: skip
    lowrank.reset(system.values(keff, setup.eps))
    u = intact.u.ravel().copy()
    d = system.B @ u
    full = system.BT @ (keff * d)
    state = _State(u=u, d=d, full=full, res=_out_of_balance(setup, full)[1], closed=closed,
                   keff=keff, stiffness=k.copy(), tooth=np.zeros(k.size, dtype=np.int16),
                   broken=np.zeros(k.size, dtype=bool))  # fmt: skip
    state, _, _ = _settle(setup, lowrank, state, np.zeros(0, dtype=np.int64), np.zeros(0), 0)
    return setup, intact, lowrank, state


def _check_crack_opening(
    fparams: FractureParams,
    limit: np.ndarray,
    softens: np.ndarray,
    cls: np.ndarray,
    spacing: float,
) -> None:
    """Refuse a crack opening ``w_c`` at or below a softening bond's elastic limit ``F_t / k``.

    The message names the parameter that set ``w_c``: ``crack_opening`` or ``crack_strain``.
    """
    w_c = fparams.crack_opening_at(spacing)
    worst = int(np.argmax(np.where(softens, limit, -np.inf)))
    if not (softens[worst] and limit[worst] >= w_c):
        return
    where = f"{BOND_NAMES[cls[worst]]} bonds at the spacing {spacing:.4g}"
    if fparams.crack_opening > 0.0:
        raise ValueError(
            f"crack_opening: expected a length above the elastic limit F_t / k of every bond "
            f"that softens, up to {limit[worst]:.4g} mean diameters here ({where}), got "
            f"{fparams.crack_opening!r} (raise it, or refine the lattice)"
        )
    raise ValueError(
        f"crack_strain: expected a multiple of the spacing above the elastic strain "
        f"F_t / (k a) of every bond that softens, up to {limit[worst] / spacing:.4g} here "
        f"({where}), got {fparams.crack_strain!r} (raise it: the elastic strain does not "
        f"change with the spacing)"
    )


def _out_of_balance(setup: _Setup, full: np.ndarray) -> tuple[np.ndarray, float]:
    """The force on the free dofs of the nodal forces ``full``, and its relative norm."""
    free, cons = setup.system.free, setup.system.constrained
    g = np.where(free, full, 0.0)
    scale = max(float(np.linalg.norm(full[cons])), setup.floor, 1e-300)
    return g, float(np.linalg.norm(g)) / scale


def _settle(
    setup: _Setup,
    lowrank: LowRankSolver,
    state: _State,
    bonds: np.ndarray,
    dk: np.ndarray,
    event: int,
) -> tuple[_State, int, int]:
    """Restore equilibrium after the stiffness changes ``dk`` of ``bonds``.

    ``state`` holds the elongations, nodal forces and residual from before the changes (its
    ``keff`` already has them). Contacts open and close as Newton's method goes; each change
    joins the low-rank update. Returns the new state, the Newton steps and the contacts
    changed; ``event`` names the equilibrium in error messages.
    """
    params, B, BT = setup.params, setup.system.B, setup.system.BT
    k, keff, broken = setup.k, state.keff, state.broken
    u, d, full, res = state.u, state.d, state.full, state.res
    changed = 0
    alive = state.stiffness
    uni = setup.unilateral & ~broken
    live = setup.contacts[~broken[setup.contacts]]  # closed is False off these (invariant)
    closed = state.closed.copy()
    g = np.where(setup.system.free, full, 0.0)
    previous, stalled, t = np.inf, 0, 1.0
    states: list[bytes] = []
    residuals: list[float] = []
    for iteration in range(1, params.max_active_set_iterations + 1):
        dc, cc = d[live], closed[live]
        flip = live[np.where(np.abs(dc) <= setup.band, cc, dc < 0.0) != cc]
        changed += flip.size
        closed[flip] = ~closed[flip]
        if flip.size:
            step_dk = np.where(closed[flip], k[flip], -keff[flip])
            keff[flip] += step_dk
            bonds = np.concatenate([bonds, flip])
            dk = np.concatenate([dk, step_dk])
        if bonds.size:
            # The previous state's out-of-balance force g, plus the changed bonds' forces.
            c = dk * d[bonds]
            full = full + B[bonds].T @ c
            res_before = res
            g, res = _out_of_balance(setup, full)
            if lowrank.fits(bonds):
                pos = lowrank.add(bonds, dk)
                cheap = res_before <= params.tolerance
            else:
                lowrank.reset(setup.system.values(keff, setup.eps))
                cheap = False
        elif res <= params.tolerance:
            new = replace(state, u=u, d=d, full=full, res=res, closed=closed)
            return new, iteration, changed
        else:
            cheap = False
            stuck = t == 1.0 and res > STALL_FACTOR * previous  # round-off, see solve
            stalled = stalled + 1 if stuck else 0
            if stalled >= STALL_STEPS:
                raise SolverError(
                    f"{setup.what}: after event {event} the contact set has settled but "
                    f"the residual stagnates at {res:.3e} > tolerance "
                    f"{params.tolerance:.1e} (round-off floor; raise the tolerance)"
                )
        states.append(np.packbits(closed[setup.contacts]).tobytes())
        residuals.append(res)
        period = active_set_cycle(states, residuals)
        if period:
            raise cycling_error(
                f"{setup.what}: after event {event}", period, states, res, setup.damped
            )
        previous = res
        step = -lowrank.solve_columns(pos, c) if cheap else -lowrank.solve(g)
        bonds, dk = np.zeros(0, dtype=np.int64), np.zeros(0)
        # Armijo on the true energy; the elongations are linear in the step.
        dstep = B @ step
        if setup.damped:
            t = step_length(d, dstep, alive, uni, float(g @ step))
        u = u + t * step
        d = d + t * dstep
        log.debug("%s: Newton %d, %d contacts changed, residual %.2e, step %.3g, rank %d",
                  setup.what, iteration, flip.size, res, t, lowrank.rank)  # fmt: skip
        full = BT @ (keff * d)
        g, res = _out_of_balance(setup, full)
    raise SolverError(
        f"{setup.what}: the equilibrium after event {event} did not settle in "
        f"{params.max_active_set_iterations} Newton steps (max_active_set_iterations): "
        f"relative residual {res:.3e}"
    )


def _next_break(setup: _Setup, state: _State) -> tuple[int, float, float]:
    """The next bond to break: its index, the load factor, and its criterion force.

    The load factor is the smallest multiple of the unit strain at which an intact bond's
    force, as the criterion sees it (its own, or averaged over the critical distance:
    :mod:`lemsim.averaging`), reaches its threshold (the tensile one of its tooth);
    ``inf`` where no intact bond is loaded.
    """
    n = state.keff * state.d
    f_t = setup.f_t
    if setup.teeth > 1:
        live = np.minimum(state.tooth, setup.teeth - 1)  # broken bonds are skipped below
        f_t, _ = teeth_of(setup.k, setup.f_t, live, setup.teeth, setup.tooth_end,
                          setup.tooth_spacing)  # fmt: skip
    if setup.weights is None:
        seen = n
    elif setup.average_over == "intact":
        seen = averaged(setup.weights, n, ~state.broken)
    else:
        would = setup.k * state.d
        would = np.where(setup.unilateral, np.minimum(would, 0.0), would)
        seen = averaged(setup.weights, np.where(state.broken, would, n))
    ratio = np.maximum(seen / f_t, -seen / setup.f_c)
    ratio[state.broken] = 0.0
    b = int(np.argmax(ratio))
    lam = 1.0 / ratio[b] if ratio[b] > 0.0 else np.inf
    return b, lam, float(seen[b])


def _disconnected(setup: _Setup, state: _State, n0: float) -> bool:
    """Whether no path of load-carrying bonds joins the platens any more.

    Load-carrying: forces above round-off (fragments that came apart keep touching contacts
    closed at zero force, which join them in the graph but carry nothing).
    """
    system = setup.system
    n = state.keff * state.d
    carrying = (state.keff > 0) & (np.abs(n) > NOISE * n0)
    both = connected_to_both(system.n_nodes, system.bond_i, system.bond_j, carrying,
                             system.bottom, system.top)  # fmt: skip
    return not (both[system.bond_i] & both[system.bond_j] & carrying).any()


def _break(
    setup: _Setup, lowrank: LowRankSolver, state: _State, b: int, compressive: bool, event: int
) -> tuple[_State, int, int]:
    """Step bond ``b`` down a tooth, or break it for good, and restore the equilibrium.

    A compressive break, or the last tooth's, is for good (see :func:`teeth_of` and
    :func:`_settle`). ``event`` counts the events so far, this one included (for error
    messages).
    """
    keff, closed, broken = state.keff, state.closed.copy(), state.broken.copy()
    stiffness, tooth = state.stiffness.copy(), state.tooth.copy()
    if compressive or tooth[b] + 1 >= setup.teeth:
        new_k = 0.0
        tooth[b] = setup.teeth
        closed[b] = False
        broken[b] = True
    else:
        tooth[b] += 1
        new_k = float(teeth_of(setup.k[b], setup.f_t[b], tooth[b], setup.teeth,
                               setup.tooth_end[b], setup.tooth_spacing)[1])  # fmt: skip
    dk_b = new_k - keff[b]
    keff[b] = new_k
    stiffness[b] = new_k
    state = replace(state, closed=closed, broken=broken, stiffness=stiffness, tooth=tooth)
    return _settle(setup, lowrank, state, np.array([b]), np.array([dk_b]), event)


def fracture(
    lattice: Lattice,
    params: SolveParams,
    fparams: FractureParams,
    name: str = "lattice",
    callback: Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None] | None = None,
) -> FractureResult:
    """Break the bonds of ``lattice`` one at a time under a monotonic load (see module).

    Parameters
    ----------
    lattice
        The discretized sample.
    params
        Loading (its sign), unit strain, stiffnesses, contact law, platens, solver and
        tolerances, as for :func:`lemsim.solver.solve`; the solver must be exact.
    fparams
        Thresholds, the critical distance of the criterion and the stopping rules.
    name
        Names the sample in error messages.
    callback
        Called after each event's equilibrium as ``callback(event, bond_force, broken,
        elongation, stiffness)`` (forces and elongations at the unit strain; ``stiffness``
        the bond law's: ``k``, a tooth's secant stiffness, 0 for broken bonds).

    Returns
    -------
    FractureResult

    Raises
    ------
    ValueError
        If the solver is ``amg`` or no path of bonds joins the platens.
    SolverError
        If an equilibrium is not restored within ``max_active_set_iterations`` Newton
        steps, with the residual.
    """
    setup, intact, lowrank, state = _set_up(lattice, params, fparams, name)
    sign = setup.sign
    top = setup.system.top
    f0 = float(state.full[2 * top + 1].sum())
    n0 = float(np.abs(state.keff * state.d).max())
    rows: list[tuple] = []
    break_event = np.full(setup.k.size, -1, dtype=np.int64)
    held_strain = fparams.softening == "held_strain"
    peak, held, status = 0.0, 0.0, "max_events"
    while True:
        f_top = float(state.full[2 * top + 1].sum())
        sigma = f_top / lattice.width
        if rows:
            rows[-1] = (*rows[-1][:3], rows[-1][0] * sigma, *rows[-1][4:])
        if abs(f_top) <= DISCONNECTED * abs(f0) and _disconnected(setup, state, n0):
            status = "disconnected"
            break
        if held_strain and rows and abs(held * sigma) < fparams.stop_fraction * peak:
            status = "softened"
            break
        b, lam, seen = _next_break(setup, state)
        if not np.isfinite(lam):
            status = "disconnected"
            break
        stress = lam * sigma
        peak = max(peak, abs(stress))
        if not held_strain and abs(stress) < fparams.stop_fraction * peak:
            status = "softened"
            break
        held = max(held, lam)
        if len(rows) >= fparams.max_events:
            status = "max_events"
            break
        event = len(rows)
        state, its, changed = _break(setup, lowrank, state, b, seen < 0.0, event + 1)
        if state.broken[b]:
            break_event[b] = event
        rows.append((lam, lam * sign * params.strain, stress, np.nan, seen, changed, its,
                     state.res, b, state.tooth[b]))  # fmt: skip
        if callback is not None:
            callback(event, state.keff * state.d, state.broken.copy(), state.d.copy(),
                     state.stiffness.copy())  # fmt: skip
        if event % 100 == 0:
            log.info("%s: event %d, strain %.4g, stress %.4g (peak %.4g), rank %d",
                     setup.what, event, lam * sign * params.strain, stress, peak,
                     lowrank.rank)  # fmt: skip
    return _result(setup, lowrank, intact, state, rows, break_event, f0, status, lattice)


def _result(
    setup: _Setup,
    lowrank: LowRankSolver,
    intact: Solution,
    state: _State,
    rows: list[tuple],
    break_event: np.ndarray,
    f0: float,
    status: str,
    lattice: Lattice,
) -> FractureResult:
    """The run's log as a :class:`FractureResult`."""
    table = np.array(rows, dtype=float).reshape(-1, 10)
    bonds = table[:, 8].astype(np.int64)
    return FractureResult(
        load_factor=table[:, 0],
        strain=table[:, 1],
        stress=table[:, 2],
        stress_after=table[:, 3],
        bond=bonds,
        bond_class=lattice.bond_class[bonds],
        compressive=table[:, 4] < 0,
        tooth=table[:, 9].astype(np.int64),
        force=table[:, 4] * table[:, 0],
        contacts_changed=table[:, 5].astype(np.int64),
        newton_iterations=table[:, 6].astype(np.int64),
        residual=table[:, 7],
        broken=state.broken,
        break_event=break_event,
        bond_tooth=state.tooth.astype(np.int64),
        bond_force=state.keff * state.d,
        intact=intact,
        effective_modulus=f0 / lattice.width / (setup.sign * setup.params.strain),
        status=status,
        factorizations=lowrank.factorizations,
        triangular_solves=lowrank.pairs,
    )


def to_dataset(
    lattice_ds: xr.Dataset, result: FractureResult, params: SolveParams, fparams: FractureParams
) -> xr.Dataset:
    """The ``fracture`` file: the lattice's phases and particles, the event log, the summary.

    Like a run file it holds no geometry (:func:`lemsim.run.lattice_base`): node positions,
    bond ends and bond classes, in the order of the ``bond`` dimension, are rebuilt by
    :func:`lemsim.run.geometry`. Dims ``event`` (one per break or tooth, in order) and
    ``bond_class`` (p, m, pm, pp) join the lattice's ``node``, ``bond`` and ``particle``.
    """
    ds = lattice_base(lattice_ds)
    cls = lattice_ds["bond_class"].values
    total = np.bincount(cls, minlength=len(BOND_NAMES))
    broken = np.bincount(cls[result.broken], minlength=len(BOND_NAMES))
    fraction = np.divide(broken, total, out=np.zeros(len(BOND_NAMES)), where=total > 0)
    stress = {"units": STRESS_UNITS}
    force = {"units": FORCE_UNITS}
    one = {"units": "1"}
    x, y = lattice_ds["node_x"].values, lattice_ds["node_y"].values
    i, j = lattice_ds["bond_i"].values[result.bond], lattice_ds["bond_j"].values[result.bond]
    ev, mode_flags = "event", {"flag_values": np.array([0, 1], dtype=np.int8),
                               "flag_meanings": "tension compression"}  # fmt: skip
    ds = ds.assign_coords(bond_class_name=("bond_class", list(BOND_NAMES)))
    ds = ds.assign(
        {
            "event_load_factor": (ev, result.load_factor, {**one, "long_name":
                                  "load factor lambda: multiple of the unit strain at the break"}),
            "event_strain": (ev, result.strain, {**one, "long_name":
                             "macroscopic strain at the break, tension positive"}),
            "event_stress": (ev, result.stress, {**stress, "long_name":
                             "macroscopic stress F_top / W at the break, tension positive"}),
            "event_stress_after": (ev, result.stress_after, {**stress, "long_name":
                                   "macroscopic stress at the same strain once the bond broke"}),
            "event_bond": (ev, result.bond.astype(np.int32), {**one, "long_name":
                           "index of the bond that broke or stepped down a tooth"}),
            "event_tooth": (ev, result.tooth.astype(np.int16), {**one, "long_name":
                            "teeth the bond has stepped down after the event (teeth: broken)"}),
            "event_class": (ev, result.bond_class.astype(np.int8), {
                **one, "flag_values": np.arange(len(BOND_NAMES), dtype=np.int8),
                "flag_meanings": " ".join(BOND_NAMES), "long_name": "class of the broken bond"}),
            "event_mode": (ev, result.compressive.astype(np.int8), {**one, **mode_flags,
                           "long_name": "threshold reached: tension or compression"}),
            "event_force": (ev, result.force, {**force, "long_name":
                            "axial force of the bond at the break, tension positive"}),
            "event_x": (ev, 0.5 * (x[i] + x[j]), {"units": "d_mean",
                        "long_name": "bond midpoint x"}),
            "event_y": (ev, 0.5 * (y[i] + y[j]), {"units": "d_mean",
                        "long_name": "bond midpoint y"}),
            "event_contacts_changed": (ev, result.contacts_changed.astype(np.int32), {**one,
                                       "long_name": "contacts opened or closed by the break"}),
            "event_residual": (ev, result.residual, {**one, "long_name": "out-of-balance "
                               "force over the norm of the platen reactions after the break"}),
            "bond_broken": ("bond", result.broken.astype(np.int8), {
                **one, "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "intact broken", "long_name": "bond broken by the end"}),
            "bond_break_event": ("bond", result.break_event.astype(np.int32), {
                **one, "long_name": "event that broke the bond, -1 if intact"}),
            "bond_tooth": ("bond", result.bond_tooth.astype(np.int16), {**one, "long_name":
                           "teeth the bond has stepped down by the end (teeth: broken)"}),
            "broken_fraction": ("bond_class", fraction, {**one, "long_name":
                                "fraction of the bonds of each class broken by the end"}),
            "broken_count": ("bond_class", broken.astype(np.int32), {**one, "long_name":
                             "broken bonds of each class"}),
            "peak_stress": ((), result.peak_stress, {**stress, "long_name":
                            "strength: stress at the peak of the response, signed"}),
            "peak_strain": ((), result.peak_strain, {**one, "long_name":
                            "strain at the peak of the response, signed"}),
            "effective_modulus": ((), result.effective_modulus, {**stress, "long_name":
                                  "initial modulus F_top / (W strain) of the intact sample"}),
        }
    )  # fmt: skip
    ds.attrs.update(
        {
            **params.as_attrs(),
            **fparams.as_attrs(),
            "crack_opening_used": fparams.crack_opening_at(float(lattice_ds.attrs["spacing"])),
            "status": result.status,
            "n_events": int(result.bond.size),
            "peak_event": result.peak_event,
            "factorizations": result.factorizations,
            "triangular_solves": result.triangular_solves,
            "max_event_residual": float(result.residual.max()) if result.residual.size else 0.0,
        }
    )
    return ds


#: Attributes a fracture study's runs share (the model and the criterion, not a grid dim):
#: the study records them, and refuses runs that differ in one.
STUDY_MODEL_ATTRS = ("nodes_per_diameter", "contact_gap", "kp_over_km", "contact_law",
                     "critical_distance", "average_over", "softening", "stop_fraction",
                     "teeth", "crack_opening", "crack_strain", "tooth_spacing")  # fmt: skip


def summarize(ds: xr.Dataset, seed: int, rho_m: str) -> xr.Dataset:
    """One fracture run's scalars with length-1 grid dims, for :func:`aggregate`.

    Grid dims: ``rho_m`` (as requested, a string like the stress study's), ``tension_pm``
    (the interface strength), ``loading`` and ``seed``. The attributes are the run's
    :data:`STUDY_MODEL_ATTRS` that it records.
    """
    keep = ["broken_fraction", "broken_count", "peak_stress", "peak_strain",
            "effective_modulus"]  # fmt: skip
    out = ds[keep].reset_coords(drop=False)
    out["n_events"] = ((), np.int32(ds.attrs["n_events"]), {"units": "1",
                       "long_name": "events: breaks and teeth"})  # fmt: skip
    out["rho_m_obtained"] = ((), float(ds.attrs["rho_m"]), {"units": "1",
                             "long_name": "matrix fraction of the lattice"})  # fmt: skip
    out["strength_over_modulus"] = ((), float(ds["peak_stress"]) / float(
        ds["effective_modulus"]), {"units": "1", "long_name": "peak stress over the "
                                   "initial modulus (an equivalent peak strain)"})  # fmt: skip
    grid = {"rho_m": [rho_m], "tension_pm": [float(ds.attrs["tension_pm"])],
            "loading": [str(ds.attrs["loading"])], "seed": [int(seed)]}  # fmt: skip
    out = out.expand_dims(grid)
    out.attrs = {k: plain(ds.attrs[k]) for k in STUDY_MODEL_ATTRS if k in ds.attrs}
    if out.attrs.get("teeth", 1) == 1:  # no softening line: the crack opening is unused
        out.attrs.pop("crack_opening", None)
        out.attrs.pop("crack_strain", None)
        out.attrs.pop("tooth_spacing", None)
    if out.attrs.get("critical_distance", 0.0) == 0.0:  # no average: nothing to average over
        out.attrs.pop("average_over", None)
    return out


def aggregate(summaries: list[xr.Dataset]) -> xr.Dataset:
    """The fracture study: the summaries combined over their grid dims.

    Its attributes are the model attributes the summaries share.

    Raises
    ------
    ValueError
        If two summaries differ in one of :data:`STUDY_MODEL_ATTRS` (runs of different
        models or criteria would be mixed in one cell of the grid's dims).
    """
    attrs = dict(summaries[0].attrs) if summaries else {}
    for i, s in enumerate(summaries[1:], start=2):
        differ = [k for k in sorted(set(attrs) | set(s.attrs)) if attrs.get(k) != s.attrs.get(k)]
        if differ:
            what = ", ".join(f"{k!r} ({attrs.get(k)!r} against {s.attrs.get(k)!r})" for k in differ)
            raise ValueError(f"fracture runs 1 and {i} differ in {what}; a fracture study "
                             "holds the runs of one model")  # fmt: skip
    ds = xr.combine_by_coords(summaries, combine_attrs="drop")
    ds.attrs.update(attrs)
    ds["rho_m"].attrs.update(long_name="matrix fraction as requested", units="1")
    ds["tension_pm"].attrs.update(long_name="interface tensile threshold", units="k_m a")
    return ds
