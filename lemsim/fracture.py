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
   dissipate ``F_t crack_opening / 2`` (:mod:`lemsim.sawtooth`); its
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

Speed: every matrix of the run is the matrix of the last factorization plus a rank-r
change, one column per bond whose stiffness changed since (broken bonds, teeth, contacts
opened or closed), applied by :class:`lemsim.lowrank.LowRankSolver` with the held
factorization: a new modification costs one triangular-solve pair and the Newton step that
restores equilibrium after it none. Where a pair is needed, the same multi-right-hand-side
solve fetches ahead the columns of the bonds likeliest to change next (``AHEAD`` in all:
the bonds nearest their thresholds and the contacts nearest to opening or closing,
:func:`_runners_up`), at about half a single solve each. Between events, once fewer than
``refactor_period / HEADROOM`` columns are left, the matrix is refactorized (numeric phase
only: the pattern never changes), and the columns of the softening bonds with teeth left
are carried across from the held ones (:func:`_refactor_when_full`): a bond that steps down
its teeth over several periods pays one pair. None of this changes the equilibria, only
how they are reached: the event sequence is the same, the forces the same to the Newton
tolerance. The intact solve and the event loop share one
:class:`lemsim.linear.Factorization` (one backend, one symbolic analysis). The low-rank
update loses its accuracy where the changes leave a part held by the regularization alone
(met in 3D: a step off by O(1), no descent); a step the line search shrinks below
``SUSPECT_STEP`` is checked against its matrix and, if off, taken again from a fresh
factorization, which the log says.

Where no factor fits (backend ``amg``, which ``auto`` chooses in 3D by the memory), the
same loop runs on :class:`lemsim.krylov.KrylovSolver`: the matrices are the same
``A0 + G S G^T``, solved by CG preconditioned with an AMG hierarchy of ``A0``, rebuilt
every ``HIERARCHY_PERIOD`` changes. Each Newton step is solved from the last equilibrium
(CG's zero start on the increment) only to ``FORCING`` times the tolerance over the
out-of-balance force (:func:`lemsim.newton.step_tolerance`), so that one step meets the
tolerance; the residual that ends an equilibrium is the same exact out-of-balance force as
on the direct path, so the events are the same to that tolerance (a tie between two bonds
may go either way). Every event's CG iterations are logged.

The regularization ``eps`` of :mod:`lemsim.solver` is proximal here too: each Newton step
is ``(K + eps I) p = -grad E(u)``, so floppy fragments left by the breaks stay put and the
converged forces carry no bias; the out-of-balance force is checked after every event
against ``params.tolerance`` and one more step is taken where it is above.

Phases: :func:`_set_up` (intact solve, factorization, the fixed :class:`_Setup`),
:func:`_next_break` (the criterion), :func:`_break` and :func:`_settle` (the equilibrium
after a change: :func:`lemsim.newton.iterate` on :class:`_Settling`), :func:`_result`;
:func:`fracture` runs the loop and its stopping rules (:func:`_stop`). The saw-tooth law is
:mod:`lemsim.sawtooth`, the file :mod:`lemsim.fracture_file`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from lemsim.averaging import averaged, averaging_weights
from lemsim.krylov import KrylovSolver, StaleHierarchy
from lemsim.lattice import BOND_PP, Lattice, bond_span, bond_weight, cross_section
from lemsim.linear import SolverError
from lemsim.lowrank import LowRankSolver
from lemsim.newton import HYSTERESIS, iterate, step_length, step_tolerance
from lemsim.params import FractureParams, SolveParams
from lemsim.sawtooth import check_crack_opening, equivalent_end, teeth_of
from lemsim.solver import (
    LatticeSystem,
    Solution,
    bond_stiffness_of,
    connected_to_both,
    factorization_for,
    solve,
)

log = logging.getLogger(__name__)

#: What holds the change since the last factorization (or AMG hierarchy) and solves with it.
Held = LowRankSolver | KrylovSolver

#: Top-platen force, relative to the intact sample's, below which connectivity is checked.
DISCONNECTED = 1e-6
#: Bond forces, relative to the intact sample's largest, below which a bond carries nothing.
NOISE = 1e-9
#: Platen reactions, relative to the intact sample's, below which the residual is taken
#: relative to this fraction of the intact reactions instead.
RESIDUAL_FLOOR = 1e-3
#: Between events, the matrix is refactorized once fewer than capacity / HEADROOM columns
#: are left (an event adds one, and one per contact it opens or closes).
HEADROOM = 8
#: Columns computed in one multi-right-hand-side solve where one is needed: the others
#: are fetched ahead for the bonds nearest their thresholds and the contacts nearest to
#: opening or closing (a batch of 8 costs about 3.5 single solves).
AHEAD = 8
#: The runners-up are sought first among the bonds whose force over threshold is within
#: these fractions of the next break's, in turn (:func:`_runners_up`).
NEAR_FRACTIONS = (0.5, 0.1)
#: A damped Newton step shorter than this has its direction checked against the matrix it
#: solves; one off by more than STEP_ERROR (relative to the out-of-balance force), or ten
#: times what an inexact solve was allowed, is taken again from a fresh factorization
#: (:meth:`_Settling.advance`).
SUSPECT_STEP = 2.0**-20
STEP_ERROR = 1e-6
#: On the iterative path the AMG hierarchy is rebuilt once it holds this many changes (or
#: ``refactor_period``, if fewer): a build costs about 20 CG iterations, and CG on a
#: hierarchy holding 110-128 took 45 % more iterations than on one holding 0-10 (3D, 2.6e4
#: dofs).
HIERARCHY_PERIOD = 16
#: The tightest relative residual a Newton step asks of CG on the iterative path
#: (:func:`lemsim.newton.step_tolerance`): above what CG reaches in double precision
#: (about 1e-10 here).
MIN_RTOL = 1e-8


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
        event loop, the intact solve excluded; on the iterative path, AMG hierarchies
        built and CG runs.
    backend
        The linear solver's backend (``amg``: the iterative path, :mod:`lemsim.krylov`).
    cg_iterations, cg_residual
        Per event, the CG iterations of its equilibrium (0 on a direct path); the largest
        relative residual a CG run ended at (each within the accuracy it was asked for).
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
    backend: str
    cg_iterations: np.ndarray
    cg_residual: float

    @property
    def peak_event(self) -> int:
        """Index of the event at the largest ``|stress|`` (-1 without events)."""
        return int(np.argmax(np.abs(self.stress))) if self.stress.size else -1

    @property
    def peak_stress(self) -> float:
        """Strength: the stress of the peak event (signed), 0 without events."""
        return float(self.stress[self.peak_event]) if self.stress.size else 0.0

    @property
    def peak_strain(self) -> float:
        """Strain of the peak event (signed), 0 without events."""
        return float(self.strain[self.peak_event]) if self.stress.size else 0.0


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
    eps, band
        Proximal regularization, and the contact hysteresis band (length).
    f_t, f_c
        Tensile and compressive thresholds per bond (forces, magnitudes), intact.
    teeth
        The saw-tooth law's teeth (1 is elastic-brittle).
    tooth_threshold, tooth_secant
        Per tooth ``i`` (rows ``0 ... teeth - 1``) and bond, the tensile threshold and the
        secant stiffness at that tooth (:func:`teeth_of`; row 0 is ``f_t`` and ``k``).
    weights, average_over
        :func:`lemsim.averaging.averaging_weights`, or None for the local criterion; which
        bonds the average counts (``FractureParams.average_over``).
    floor
        Lower bound of the residual's scale (a fraction of the intact reactions).
    backend
        The linear solver's (:class:`lemsim.linear.Factorization`'s) backend.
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
    f_t: np.ndarray
    f_c: np.ndarray
    teeth: int
    tooth_threshold: np.ndarray
    tooth_secant: np.ndarray
    weights: sp.csr_matrix | None
    average_over: str
    floor: float
    backend: str


@dataclass(frozen=True)
class _State:
    """An equilibrium between events (forces at the unit strain).

    ``u`` displacements (flat), ``d = B u`` elongations, ``full = B^T (keff d)`` nodal
    forces and ``res`` their relative out-of-balance on the free dofs; ``closed`` the closed
    contacts, ``keff`` the bond stiffnesses in use (0 for broken bonds and open contacts),
    ``stiffness`` those of the bond law (``k``, a tooth's secant, 0 for broken bonds; open
    contacts keep ``k``), ``tooth`` the teeth stepped down, ``threshold`` the tensile threshold
    of the tooth each bond is on, ``broken`` the broken bonds.
    """

    u: np.ndarray
    d: np.ndarray
    full: np.ndarray
    res: float
    closed: np.ndarray
    keff: np.ndarray
    stiffness: np.ndarray
    tooth: np.ndarray
    threshold: np.ndarray
    broken: np.ndarray


def _set_up(
    lattice: Lattice, params: SolveParams, fparams: FractureParams, name: str
) -> tuple[_Setup, Solution, Held, _State]:
    """Solve the intact sample and factorize its matrix: the run's fixed part and start."""
    if lattice.dimension == 3 and fparams.critical_distance > lattice.spacing:
        raise ValueError("critical_distance: expected at most the lattice spacing (the local "
                         "criterion) in 3D, where the nonlocal average is not built, got "
                         f"{fparams.critical_distance}")  # fmt: skip
    sign = 1.0 if params.loading == "tension" else -1.0
    cls = lattice.bond_class
    k = bond_stiffness_of(lattice, params.class_stiffness())
    system = LatticeSystem(lattice, k, sign * params.strain, params.platens, name)
    factorization = factorization_for(lattice, system, params.solver)
    intact = solve(lattice, params, name=name, system=system, factorization=factorization)
    unilateral = (cls == BOND_PP) & (params.contact_law == "unilateral")
    t_cls, c_cls = fparams.thresholds()
    # Thresholds (k_m a) and the crack opening are stated for a bond of length a and unit
    # weight, every 2D bond; a 3D bond of weight w and length s a has its forces times
    # w s and its lengths times s: every bond of a class yields at one elongation strain.
    length = system.length
    span = np.broadcast_to(bond_span(length, lattice.spacing, lattice.dimension), k.shape)
    unit = params.k_m * lattice.spacing * bond_weight(length, lattice.spacing,
                                                      lattice.dimension) * span  # fmt: skip
    weights = (averaging_weights(lattice, fparams.critical_distance)
               if fparams.critical_distance > lattice.spacing else None)  # fmt: skip
    # Residuals are relative to the platen reactions, floored at a fraction of the intact
    # sample's: a sample that has (nearly) come apart has next to nothing left to balance,
    # and its fragments' round-off would otherwise never meet a relative tolerance.
    floor = RESIDUAL_FLOOR * float(np.linalg.norm(intact.reaction.ravel()[system.constrained]))
    f_t = t_cls[cls] * unit
    w_c = fparams.crack_opening_at(lattice.spacing)
    tooth_end = np.full(k.size, w_c) * span
    if fparams.teeth > 1:
        softens = ~unilateral
        limit = f_t / k / span  # the elastic limits of bonds of length a
        check_crack_opening(fparams, limit, softens, cls, lattice.spacing)
        tooth_end[softens] = span[softens] * equivalent_end(
            limit[softens], w_c, fparams.teeth, fparams.tooth_spacing
        )
    teeth = np.arange(fparams.teeth)[:, None]
    tooth_threshold, tooth_secant = teeth_of(k, f_t, teeth, fparams.teeth, tooth_end,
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
        f_t=f_t,
        f_c=c_cls[cls] * unit,
        teeth=fparams.teeth,
        tooth_threshold=tooth_threshold,
        tooth_secant=tooth_secant,
        weights=weights,
        average_over=fparams.average_over,
        floor=floor,
        backend=factorization.backend,
    )
    closed = unilateral & intact.bond_active
    keff = np.where(unilateral & ~closed, 0.0, k)
    free = system.free
    elongation = (system.B @ sp.diags(free.astype(float))).tocsr()
    if factorization.exact:
        lowrank = LowRankSolver(factorization, elongation, fparams.refactor_period, AHEAD)
    else:
        lowrank = KrylovSolver(factorization, elongation,
                               min(fparams.refactor_period, HIERARCHY_PERIOD),
                               params.max_cg_iterations)  # fmt: skip
    lowrank.reset(system.values(keff, setup.eps))
    u = intact.u.ravel().copy()
    d = system.B @ u
    full = system.BT @ (keff * d)
    state = _State(u=u, d=d, full=full, res=_out_of_balance(setup, full)[1], closed=closed,
                   keff=keff, stiffness=k.copy(), tooth=np.zeros(k.size, dtype=np.int16),
                   threshold=f_t, broken=np.zeros(k.size, dtype=bool))  # fmt: skip
    state, _, _ = _settle(setup, lowrank, state, np.zeros(0, dtype=np.int64), np.zeros(0), 0)
    return setup, intact, lowrank, state


def _out_of_balance(setup: _Setup, full: np.ndarray) -> tuple[np.ndarray, float]:
    """The force on the free dofs of the nodal forces ``full``, and its relative norm."""
    free, cons = setup.system.free, setup.system.constrained
    g = np.where(free, full, 0.0)
    scale = max(float(np.linalg.norm(full[cons])), setup.floor, 1e-300)
    return g, float(np.linalg.norm(g)) / scale


class _Settling:
    """The equilibrium after an event (an :class:`lemsim.newton.ActiveSet`).

    It starts from the state before the event's stiffness changes ``dk`` of ``bonds``
    (whose ``keff`` has them already): elongations, nodal forces and residual. Contacts
    open and close as Newton's method goes; each change joins the low-rank update, and the
    nodal forces follow the changes incrementally until a step is taken.
    """

    def __init__(self, setup: _Setup, lowrank: Held, state: _State,
                 bonds: np.ndarray, dk: np.ndarray, event: int,
                 ahead: np.ndarray | None = None) -> None:  # fmt: skip
        self.setup, self.lowrank, self.state = setup, lowrank, state
        self.what = f"{setup.what}: after event {event}"
        self.contacts = setup.contacts
        self.closed = state.closed.copy()
        self.bonds, self.dk, self.ahead = bonds, dk, ahead
        self.u, self.d, self.full, self.res = state.u, state.d, state.full, state.res
        self.g = np.where(setup.system.free, self.full, 0.0)
        self.keff = state.keff
        self.uni = setup.unilateral & ~state.broken
        self.live = setup.contacts[~state.broken[setup.contacts]]  # closed False off these
        self.changed = 0
        self.total = 0
        self.cheap = False
        self.rtol = 0.0

    def update(self, iteration: int) -> tuple[float, bool]:
        setup, lowrank, d, closed, keff = self.setup, self.lowrank, self.d, self.closed, self.keff
        live = self.live
        dc, cc = d[live], closed[live]
        flip = live[np.where(np.abs(dc) <= setup.band, cc, dc < 0.0) != cc]
        self.changed = flip.size
        self.total += flip.size
        closed[flip] = ~closed[flip]
        if flip.size:
            step_dk = np.where(closed[flip], setup.k[flip], -keff[flip])
            keff[flip] += step_dk
            self.bonds = np.concatenate([self.bonds, flip])
            self.dk = np.concatenate([self.dk, step_dk])
        self.cheap = False
        if not self.bonds.size:
            return self.res, True
        # The previous state's out-of-balance force g, plus the changed bonds' forces.
        self.c = self.dk * d[self.bonds]
        self.full = self.full + setup.system.B[self.bonds].T @ self.c
        res_before = self.res
        self.g, self.res = _out_of_balance(setup, self.full)
        if lowrank.fits(self.bonds):
            self.pos = lowrank.add(self.bonds, self.dk, self._ahead)
            self.cheap = res_before <= setup.params.tolerance
        else:
            lowrank.reset(setup.system.values(keff, setup.eps))
        return self.res, False

    def _ahead(self) -> np.ndarray:
        """The columns worth fetching with this step's, in turn from two lists.

        The criterion's runners-up, and the contacts nearest to opening or closing now.
        """
        near = _nearly_flipping(self.live, self.d)
        return near if self.ahead is None else _interleave(self.ahead, near)

    def direction(self, iteration: int, residual: float) -> np.ndarray:
        lowrank = self.lowrank
        self.rtol = step_tolerance(self.setup.params.tolerance, residual, MIN_RTOL)
        try:
            try:
                if self.cheap:
                    step = -lowrank.solve_columns(self.pos, self.c, self.rtol)
                else:
                    step = -lowrank.solve(self.g, self.rtol)
            except StaleHierarchy as exc:
                log.info("%s: %s; rebuilding it", self.what, exc)
                lowrank.reset(self.setup.system.values(self.keff, self.setup.eps))
                step = -lowrank.solve(self.g, self.rtol)
        except SolverError as exc:
            raise SolverError(f"{self.what}: {exc} (Newton step {iteration}, relative "
                              f"residual {residual:.3e})") from None  # fmt: skip
        self.bonds, self.dk = np.zeros(0, dtype=np.int64), np.zeros(0)
        return step

    def advance(self, step: np.ndarray, damped: bool) -> float:
        setup = self.setup
        # Armijo on the true energy; the elongations are linear in the step.
        dstep = setup.system.B @ step
        t = 1.0
        if damped:
            t = step_length(self.d, dstep, self.state.stiffness, self.uni, float(self.g @ step))
            error = self._step_error(step, dstep) if t < SUSPECT_STEP else 0.0
            if error > max(STEP_ERROR, 10 * self.lowrank.accuracy(self.rtol)):
                # The low-rank update loses its accuracy where the changes leave a part held
                # by eps alone (a grain whose bonds and contacts have all gone): the step
                # then is no descent. Refactorize with the current bonds and take it again.
                log.info("%s: low-rank step off by %.1e (relative), step length %.1e; "
                         "refactorizing", self.what, error, t)  # fmt: skip
                self.lowrank.reset(setup.system.values(self.keff, setup.eps))
                step = -self.lowrank.solve(self.g, self.rtol)
                dstep = setup.system.B @ step
                t = step_length(self.d, dstep, self.state.stiffness, self.uni,
                                float(self.g @ step))  # fmt: skip
        self.u = self.u + t * step
        self.d = self.d + t * dstep
        self.full = setup.system.BT @ (self.keff * self.d)
        self.g, self.res = _out_of_balance(setup, self.full)
        return t

    def _step_error(self, step: np.ndarray, dstep: np.ndarray) -> float:
        """``|(K + eps I) step + g|`` on the free dofs over ``|g|``: how far off a step is."""
        setup = self.setup
        free = setup.system.free
        r = setup.system.BT @ (self.keff * dstep) + setup.eps * step + self.g
        return float(np.linalg.norm(np.where(free, r, 0.0))) / max(
            float(np.linalg.norm(self.g)), 1e-300
        )


def _settle(
    setup: _Setup,
    lowrank: Held,
    state: _State,
    bonds: np.ndarray,
    dk: np.ndarray,
    event: int,
    ahead: np.ndarray | None = None,
) -> tuple[_State, int, int]:
    """Restore equilibrium after the stiffness changes ``dk`` of ``bonds`` (:class:`_Settling`).

    Returns the new state, the Newton steps and the contacts changed; ``event`` names the
    equilibrium in error messages, ``ahead`` the bonds likeliest to change next (columns
    worth fetching ahead).
    """
    s = _Settling(setup, lowrank, state, bonds, dk, event, ahead)
    iterations, _ = iterate(s, setup.params)
    new = replace(state, u=s.u, d=s.d, full=s.full, res=s.res, closed=s.closed)
    return new, iterations, s.total


def _refactor_when_full(setup: _Setup, lowrank: Held, state: _State) -> None:
    """Refactorize between events once the held columns near the capacity.

    Refactorizing here rather than when an event overflows the capacity lets the
    columns of the bonds likely to change again be carried across (no triangular solve
    when they do): the softening bonds with teeth left, nearest their next threshold first,
    then the contacts. A solver that carries no columns (the iterative path's) just starts
    afresh.
    """
    if lowrank.rank + max(1, lowrank.capacity // HEADROOM) <= lowrank.capacity:
        return
    if not lowrank.carries:
        lowrank.reset(setup.system.values(state.keff, setup.eps))
        return
    known = np.union1d(lowrank.bonds, lowrank.cached)
    known = known[~state.broken[known]]
    n = state.keff[known] * state.d[known]
    ratio = np.maximum(n / state.threshold[known], -n / setup.f_c[known])
    ratio[setup.unilateral[known]] = -1.0
    keep = known[np.argsort(-ratio, kind="stable")][: lowrank.capacity // 2]
    lowrank.reset(setup.system.values(state.keff, setup.eps), keep=keep)


def _next_break(setup: _Setup, state: _State) -> tuple[int, float, float, np.ndarray]:
    """The next bond to break: its index, the load factor, its criterion force, and the runners-up.

    The load factor is the smallest multiple of the unit strain at which an intact bond's
    force, as the criterion sees it (its own, or averaged over the critical distance:
    :mod:`lemsim.averaging`), reaches its threshold (the tensile one of its tooth);
    ``inf`` where no intact bond is loaded. The runners-up are the ``2 AHEAD`` bonds
    nearest their thresholds after it, nearest first.
    """
    n = state.keff * state.d
    f_t = state.threshold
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
    return b, lam, float(seen[b]), _runners_up(ratio, b)


def _runners_up(ratio: np.ndarray, b: int) -> np.ndarray:
    """The bonds likeliest to step down or break after ``b``.

    The ``2 AHEAD`` loaded bonds nearest their thresholds (``ratio``: force over threshold)
    after ``b``, nearest first (ties by index).

    The selection runs over the bonds within a factor of ``b``'s ratio first (a comparison
    costs a tenth of a selection over every bond) and over all of them only where too few
    are that near.
    """
    m = min(2 * AHEAD + 1, ratio.size)
    for fraction in NEAR_FRACTIONS:
        near = np.flatnonzero(ratio >= fraction * ratio[b])
        if near.size >= m:
            break
    else:
        near = np.arange(ratio.size)
    vals = ratio[near]
    kth = -np.partition(-vals, m - 1)[m - 1]
    above = near[vals > kth]
    top = np.concatenate([above, near[vals == kth][: m - above.size]])  # ties: lowest first
    top = top[np.lexsort((top, -ratio[top]))]
    return top[(top != b) & (ratio[top] > 0.0)]


def _nearly_flipping(live: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The contacts likeliest to open or close next.

    The ``AHEAD`` contacts of ``live`` of smallest ``|elongation|`` (``d``), nearest first.
    """
    if not live.size:
        return live
    m = min(AHEAD, live.size)
    gap = np.abs(d[live])
    near = np.argpartition(gap, m - 1)[:m]
    return live[near[np.argsort(gap[near], kind="stable")]]


def _interleave(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a[0], b[0], a[1], b[1], ...``, then the longer one's rest."""
    n = min(a.size, b.size)
    both = np.empty(2 * n, dtype=a.dtype)
    both[0::2], both[1::2] = a[:n], b[:n]
    return np.concatenate([both, a[n:], b[n:]])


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
    setup: _Setup,
    lowrank: Held,
    state: _State,
    b: int,
    compressive: bool,
    event: int,
    ahead: np.ndarray | None = None,
) -> tuple[_State, int, int]:
    """Step bond ``b`` down a tooth, or break it for good, and restore the equilibrium.

    A compressive break, or the last tooth's, is for good (see :func:`teeth_of` and
    :func:`_settle`). ``event`` counts the events so far, this one included (for error
    messages).
    """
    keff, closed, broken = state.keff, state.closed.copy(), state.broken.copy()
    stiffness, tooth, threshold = state.stiffness.copy(), state.tooth.copy(), state.threshold
    if compressive or tooth[b] + 1 >= setup.teeth:
        new_k = 0.0
        tooth[b] = setup.teeth
        closed[b] = False
        broken[b] = True
    else:
        tooth[b] += 1
        new_k = float(setup.tooth_secant[tooth[b], b])
        threshold = threshold.copy()
        threshold[b] = setup.tooth_threshold[tooth[b], b]
    dk_b = new_k - keff[b]
    keff[b] = new_k
    stiffness[b] = new_k
    state = replace(state, closed=closed, broken=broken, stiffness=stiffness, tooth=tooth,
                    threshold=threshold)  # fmt: skip
    return _settle(setup, lowrank, state, np.array([b]), np.array([dk_b]), event, ahead)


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
        tolerances, as for :func:`lemsim.solver.solve`: an exact backend holds a
        factorization, ``amg`` takes the iterative path (module).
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
        If no path of bonds joins the platens.
    SolverError
        If an equilibrium is not restored within ``max_active_set_iterations`` Newton
        steps, or a CG run of the iterative path does not converge within
        ``max_cg_iterations`` on a fresh hierarchy, with the residual.
    """
    setup, intact, lowrank, state = _set_up(lattice, params, fparams, name)
    lifted = setup.system.dim * setup.system.top + setup.system.dim - 1  # the top's axial dofs
    section = cross_section(lattice.shape, lattice.spacing, lattice.size)
    f0 = float(state.full[lifted].sum())
    watch = _Watch(fparams, f0, float(np.abs(state.keff * state.d).max()))
    events: list[_Event] = []
    break_event = np.full(setup.k.size, -1, dtype=np.int64)
    while True:
        f_top = float(state.full[lifted].sum())
        sigma = f_top / section
        if events:
            events[-1] = replace(events[-1], stress_after=events[-1].load_factor * sigma)
        status = watch.before_break(setup, state, f_top, sigma, len(events))
        if status:
            break
        b, lam, seen, ahead = _next_break(setup, state)
        status = watch.at_break(lam, sigma, len(events))
        if status:
            break
        event = len(events)
        _refactor_when_full(setup, lowrank, state)
        cg = lowrank.cg_iterations
        state, its, changed = _break(setup, lowrank, state, b, seen < 0.0, event + 1, ahead)
        if state.broken[b]:
            break_event[b] = event
        strain = lam * setup.sign * params.strain
        events.append(_Event(load_factor=lam, strain=strain, stress=lam * sigma,
                             criterion_force=seen, contacts_changed=changed,
                             newton_iterations=its, residual=state.res, bond=b,
                             tooth=int(state.tooth[b]),
                             cg_iterations=lowrank.cg_iterations - cg))  # fmt: skip
        if callback is not None:
            callback(event, state.keff * state.d, state.broken.copy(), state.d.copy(),
                     state.stiffness.copy())  # fmt: skip
        if event % 100 == 0:
            log.info("%s: event %d, strain %.4g, stress %.4g (peak %.4g), rank %d",
                     setup.what, event, strain, lam * sigma, watch.peak,
                     lowrank.rank)  # fmt: skip
    modulus = f0 / section / (setup.sign * params.strain)
    return _result(setup, lowrank, intact, state, events, break_event, modulus, status, lattice)


@dataclass(frozen=True)
class _Event:
    """One row of the event log (the state just before the break, forces signed).

    ``criterion_force`` is the force the criterion saw at the unit strain (its own or the
    averaged one); ``stress_after`` is filled in once the next equilibrium is known.
    """

    load_factor: float
    strain: float
    stress: float
    criterion_force: float
    contacts_changed: int
    newton_iterations: int
    residual: float
    bond: int
    tooth: int
    cg_iterations: int
    stress_after: float = np.nan


class _Watch:
    """The stopping rules of a fracture run, in the order they are checked (module).

    Before each break: ``disconnected`` when the top platen's force has (nearly) vanished
    and no path of load-carrying bonds joins the platens; with ``softening =
    "held_strain"``, ``softened`` when the stress held at the largest strain reached falls
    below ``stop_fraction`` of the peak. At the break: ``disconnected`` when no intact bond
    is loaded; with ``"next_break"``, ``softened`` when the next break's stress falls below
    ``stop_fraction`` of the peak; ``max_events`` when the log is full.
    """

    def __init__(self, fparams: FractureParams, f0: float, n0: float) -> None:
        self.fparams, self.f0, self.n0 = fparams, f0, n0
        self.held_strain = fparams.softening == "held_strain"
        self.peak = 0.0  # the largest |stress| at a break so far
        self.held = 0.0  # the largest load factor reached so far

    def before_break(
        self, setup: _Setup, state: _State, f_top: float, sigma: float, n: int
    ) -> str | None:
        """The rule that ends the run before the next break, if any (``n`` events so far)."""
        if abs(f_top) <= DISCONNECTED * abs(self.f0) and _disconnected(setup, state, self.n0):
            return "disconnected"
        stop = self.fparams.stop_fraction * self.peak
        if self.held_strain and n and abs(self.held * sigma) < stop:
            return "softened"
        return None

    def at_break(self, lam: float, sigma: float, n: int) -> str | None:
        """The rule that ends the run at the next break's load factor ``lam``, if any."""
        if not np.isfinite(lam):
            return "disconnected"
        stress = lam * sigma
        self.peak = max(self.peak, abs(stress))
        if not self.held_strain and abs(stress) < self.fparams.stop_fraction * self.peak:
            return "softened"
        self.held = max(self.held, lam)
        if n >= self.fparams.max_events:
            return "max_events"
        return None


def _result(
    setup: _Setup,
    lowrank: Held,
    intact: Solution,
    state: _State,
    events: list[_Event],
    break_event: np.ndarray,
    modulus: float,
    status: str,
    lattice: Lattice,
) -> FractureResult:
    """The run's log as a :class:`FractureResult`."""

    def column(name: str, dtype: type = float) -> np.ndarray:
        return np.array([getattr(e, name) for e in events], dtype=dtype)

    bonds = column("bond", np.int64)
    load_factor, seen = column("load_factor"), column("criterion_force")
    return FractureResult(
        load_factor=load_factor,
        strain=column("strain"),
        stress=column("stress"),
        stress_after=column("stress_after"),
        bond=bonds,
        bond_class=lattice.bond_class[bonds],
        compressive=seen < 0,
        tooth=column("tooth", np.int64),
        force=seen * load_factor,
        contacts_changed=column("contacts_changed", np.int64),
        newton_iterations=column("newton_iterations", np.int64),
        residual=column("residual"),
        broken=state.broken,
        break_event=break_event,
        bond_tooth=state.tooth.astype(np.int64),
        bond_force=state.keff * state.d,
        intact=intact,
        effective_modulus=modulus,
        status=status,
        factorizations=lowrank.factorizations,
        triangular_solves=lowrank.pairs,
        backend=setup.backend,
        cg_iterations=column("cg_iterations", np.int64),
        cg_residual=lowrank.worst,
    )
