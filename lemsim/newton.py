"""The active-set Newton iteration that :mod:`lemsim.solver` and :mod:`lemsim.fracture` share.

Both restore the equilibrium of a lattice whose contact bonds carry compression only
(docs/model.md §3): a damped semismooth Newton iteration on the true energy, each step
``p = -(K_closed + eps I)^-1 grad E(u)`` with the contacts that the iterate compresses
closed, until the closed set reproduces itself and the relative out-of-balance force is
below the tolerance. What differs between a solve and an event of a fracture run is how the
state is held and how a step is solved (a factorization per contact state, or a low-rank
update of one held factorization); :class:`ActiveSet` is that part, and
:func:`iterate` the loop with its guards:

- a contact-state sequence that turns periodic without reducing the residual (active-set
  cycling, :func:`active_set_cycle`) raises, with a hint to damp the steps where they are
  full;
- a settled contact set whose residual stops falling at full steps (round-off floor:
  ``STALL_STEPS`` steps reducing it by less than ``STALL_FACTOR``) raises;
- so does the cap ``max_active_set_iterations``.

Every message starts with the state's ``what`` and gives the relative residual.
"""

from __future__ import annotations

import logging
import math
from typing import Protocol

import numpy as np

from lemsim.linear import SolverError
from lemsim.params import SolveParams

log = logging.getLogger(__name__)

#: Settled iterations that reduce the residual by less than STALL_FACTOR after which the
#: iteration gives up (at a degenerate contact, touching with zero force, Newton converges
#: only linearly, with ratios up to about 0.9).
STALL_FACTOR = 0.95
STALL_STEPS = 4
#: Contacts with ``|elongation|`` below this times strain x spacing keep their state.
HYSTERESIS = 1e-7
#: On the iterative path a Newton step is solved to the relative residual FORCING times
#: the tolerance over the out-of-balance force, within [floor, MAX_RTOL]
#: (:func:`step_tolerance`): one step then meets the tolerance where the contacts do not
#: change, unless that asks for more than the floor, where the next step does the rest.
FORCING = 0.1
MAX_RTOL = 0.1
#: A step taken while contacts still change only has to find the next contact state: it is
#: solved to this relative residual at the tightest (2D, 5000 disks at 10 nodes per
#: diameter: 283 CG iterations in 10 Newton steps against 473 in 7 at the floor 1e-7).
CHANGING_RTOL = 1e-2


def step_tolerance(tolerance: float, residual: float, floor: float, changed: int = 0) -> float:
    """The relative residual an inexact (CG) solve of a Newton step must reach.

    ``tolerance`` is the iteration's (relative out-of-balance force), ``residual`` the
    current one; ``floor`` is the tightest the caller asks of one step, raised to
    ``CHANGING_RTOL`` where ``changed`` contacts changed state in the last update.
    """
    wanted = FORCING * tolerance / max(residual, 1e-300)
    return min(max(wanted, CHANGING_RTOL if changed else floor), MAX_RTOL)


class ActiveSet(Protocol):
    """The state of one equilibrium iteration, as :func:`iterate` drives it.

    Attributes
    ----------
    what
        Names the sample, loading (and event) in messages.
    contacts
        Indices of the unilateral bonds.
    closed
        Per bond: the contact is closed (False off the contacts), as of the last
        :meth:`update`.
    changed
        Contacts opened or closed by the last :meth:`update`.
    """

    what: str
    contacts: np.ndarray
    closed: np.ndarray
    changed: int

    def update(self, iteration: int) -> tuple[float, bool]:
        """Bring the contact state up to the displacements; the residual, and whether settled.

        Settled: no contact changed and nothing else is pending (the first step of a
        solve never is).
        """
        ...

    def direction(self, iteration: int, residual: float) -> np.ndarray:
        """The Newton step ``-(K_closed + eps I)^-1 grad E(u)`` of the current state."""
        ...

    def advance(self, step: np.ndarray, damped: bool) -> float:
        """Move by the step, shortened by :func:`step_length` where ``damped``; its length."""
        ...


def iterate(state: ActiveSet, params: SolveParams) -> tuple[int, float]:
    """Run the damped semismooth Newton iteration on ``state`` until it settles.

    Parameters
    ----------
    state
        The equilibrium being restored (modified in place).
    params
        ``tolerance`` (relative out-of-balance force), ``max_active_set_iterations`` and
        ``line_search`` (``armijo``: damped steps, ``none``: full steps).

    Returns
    -------
    tuple[int, float]
        The Newton iterations and the final relative residual.

    Raises
    ------
    SolverError
        On active-set cycling, a stagnating residual or the iteration cap, with the
        residual.
    """
    states: list[bytes] = []
    residuals: list[float] = []
    residual = previous = math.inf
    stalled = 0
    t = 1.0
    damped = params.line_search == "armijo"
    for iteration in range(1, params.max_active_set_iterations + 1):
        residual, settled = state.update(iteration)
        if residual <= params.tolerance and settled:
            return iteration, residual
        states.append(np.packbits(state.closed[state.contacts]).tobytes())
        residuals.append(residual)
        period = active_set_cycle(states, residuals)
        if period:
            raise cycling_error(state.what, period, states, residual, damped)
        # Only full steps stagnate at round-off; a shortened one is still on its way.
        stuck = settled and t == 1.0 and residual > STALL_FACTOR * previous
        stalled = stalled + 1 if stuck else 0
        previous = residual
        if stalled >= STALL_STEPS:
            raise SolverError(
                f"{state.what}: the contact set has settled but the residual stagnates at "
                f"{residual:.3e} > tolerance {params.tolerance:.1e} (round-off floor; "
                "raise the tolerance)"
            )
        t = state.advance(state.direction(iteration, residual), damped)
        log.debug("%s: Newton %d, %d contacts changed, residual %.2e, step %.3g", state.what,
                  iteration, state.changed, residual, t)  # fmt: skip
    raise SolverError(
        f"{state.what}: the contact iteration did not settle in "
        f"{params.max_active_set_iterations} Newton steps (max_active_set_iterations); "
        f"{state.changed} contacts changed in the last one, relative residual {residual:.3e}"
    )


def active_set_cycle(states: list[bytes], residuals: list[float], repeats: int = 2) -> int:
    """The period of a contact iteration that has begun to cycle, 0 if it has not.

    Parameters
    ----------
    states
        The contact state of each Newton step so far (any byte encoding, one per step).
    residuals
        The relative residual of each step.
    repeats
        How many times a period must have run in a row.

    Returns
    -------
    int
        The smallest ``p >= 2`` such that the last ``repeats * p`` states are ``repeats``
        copies of one sequence of ``p`` states, not all the same, over which the residual
        has not halved; 0 if there is none. A settled state (period 1) is not a cycle.
    """
    n = len(states)
    for p in range(2, n // repeats + 1):
        tail = states[n - repeats * p :]
        if (
            all(tail[i] == tail[i + p] for i in range(len(tail) - p))
            and len(set(tail[-p:])) > 1
            and residuals[-1] > 0.5 * residuals[-1 - p]
        ):
            return p
    return 0


def cycling_error(
    what: str, period: int, states: list[bytes], residual: float, damped: bool
) -> SolverError:
    """The error of a contact iteration caught cycling with ``period`` (see active_set_cycle)."""
    bits = np.unpackbits(np.frombuffer(b"".join(states[-period:]), dtype=np.uint8))
    alternate = int(np.any(bits.reshape(period, -1) != bits.reshape(period, -1)[0], axis=0).sum())
    hint = "the line search did not break it" if damped else "damp the steps (line_search: armijo)"
    return SolverError(
        f"{what}: active-set cycling: the contact state repeats every {period} Newton steps "
        f"({alternate} contacts alternate) and the relative residual stays at "
        f"{residual:.3e}; {hint}"
    )


def bond_energy(delta: np.ndarray, k: np.ndarray, unilateral: np.ndarray) -> float:
    """Elastic energy ``sum 1/2 k d^2``, with ``d = min(delta, 0)`` on the unilateral bonds."""
    d = np.where(unilateral, np.minimum(delta, 0.0), delta)
    return float(0.5 * np.sum(k * d * d))


def step_length(
    delta: np.ndarray, step: np.ndarray, k: np.ndarray, unilateral: np.ndarray, slope: float
) -> float:
    """The damping of a Newton step by Armijo backtracking on the bond energy.

    Parameters
    ----------
    delta, step
        Bond elongations and their change per unit step length (length units).
    k
        Bond stiffness (force per length; 0 for broken bonds).
    unilateral
        The bonds that carry compression only.
    slope
        The energy's directional derivative at ``t = 0`` (negative for a descent step).

    Returns
    -------
    float
        The largest ``t = 2^-j <= 1`` (down to 1e-10) whose energy decrease is at least
        1e-4 of the linear prediction ``t slope``.
    """
    # E(t) = Q(t) - sum over the unilateral bonds of 1/2 k max(delta + t step, 0)^2, with Q
    # the quadratic energy of every bond taken as bilateral: Q(t) - Q(0) = b t + c t^2 / 2
    # from two sums over all bonds, and only the unilateral bonds (a few percent) per trial.
    kd, ks = k * delta, k * step
    b, c = float(kd @ step), float(ks @ step)
    uni = np.flatnonzero(unilateral)
    du, su, ku = delta[uni], step[uni], k[uni]
    open0 = np.maximum(du, 0.0)
    w0 = 0.5 * (float(kd @ delta) - float(ku @ (open0 * open0)))
    slack = 1e-13 * abs(w0)  # energy differences below round-off decide nothing
    t = 1.0
    while t > 1e-10:
        open_t = np.maximum(du + t * su, 0.0)
        change = b * t + 0.5 * c * t * t - 0.5 * float(ku @ (open_t * open_t - open0 * open0))
        if change <= 1e-4 * t * slope + slack:
            break
        t *= 0.5
    return t
