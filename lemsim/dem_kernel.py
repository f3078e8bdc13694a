"""Compiled discrete-element kernels for disks or spheres in a periodic square or cubic box.

These numba-compiled functions are the inner loops shared by the packing generator
(:mod:`lemsim.packing`) and the cohesive discrete-element model: a Verlet neighbour list
built from a cell list, linear spring contact forces (normal, and tangential with a Coulomb
limit), and a FIRE relaxation loop that can also move the box under a target pressure.

Conventions
-----------
Positions ``x`` have shape ``(n, D)``, D = 2 (disks) or 3 (spheres), and live in the periodic
box ``[0, L)^D``; the minimum image is used for every pair, so the interaction range
``max(r_i + r_j) + skin`` must stay below ``L / 2``. A contact's overlap is ``delta = r_i +
r_j - |x_j - x_i|`` (positive when the particles interpenetrate) and its normal force ``f_n =
k_n * delta`` is repulsive (compression positive). Friction is for disks only: the
tangential spring ``xi`` of a pair is the accumulated relative tangential displacement of
the contact points, ``f_t = k_t * xi`` acts on ``i`` along ``t = (-n_y, n_x)`` with ``n`` the
unit vector from ``i`` to ``j``, and ``|f_t| <= mu f_n``; spheres are packed frictionless.

All loops are serial and free of ``fastmath``: the same inputs give bit-identical results.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# FIRE 2.0 parameters (Guenole et al., Comput. Mater. Sci. 175, 109584, 2020).
FIRE_N_DELAY = 5
FIRE_F_INC = 1.1
FIRE_F_DEC = 0.5
FIRE_ALPHA0 = 0.1
FIRE_F_ALPHA = 0.99

# Indices into the float state vector carried between calls of ``fire_relax``.
ST_DT, ST_ALPHA, ST_NPOS, ST_BOX, ST_BOX_V, ST_BOX_BUILD = range(6)
STATE_SIZE = 6

# Status codes returned by ``fire_relax``.
STATUS_RUNNING = 0
STATUS_CONVERGED = 1


@njit(cache=True)
def wrap_positions(x: np.ndarray, box: float) -> None:
    """Fold positions back into ``[0, box)`` in place."""
    for i in range(x.shape[0]):
        for a in range(x.shape[1]):
            x[i, a] -= box * np.floor(x[i, a] / box)


@njit(cache=True)
def build_pairs(
    x: np.ndarray, radius: np.ndarray, box: float, skin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Half neighbour list: every pair ``i < j`` closer than ``r_i + r_j + skin``.

    Parameters
    ----------
    x
        Positions, shape ``(n, D)``, folded into ``[0, box)``.
    radius
        Disk radii, length ``n``.
    box
        Side of the periodic square box.
    skin
        Extra distance kept in the list so that it stays valid while particles move.

    Returns
    -------
    pair_i, pair_j
        Particle indices, sorted by ``i`` then ``j``.
    """
    n, dim = x.shape
    cutoff = 2.0 * radius.max() + skin
    ncell = int(box // cutoff)
    # With fewer than 3 cells a side the 3^dim neighbourhood would visit cells twice: use
    # one cell holding every particle (all pairs) instead.
    reach = 1 if ncell >= 3 else 0
    ncell = max(ncell, 1) if reach else 1
    cs = box / ncell
    cap = 8 * n + 16
    pi = np.empty(cap, dtype=np.int64)
    pj = np.empty(cap, dtype=np.int64)
    count = 0
    head = -np.ones(ncell**dim, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    cell = np.empty((n, dim), dtype=np.int64)
    for i in range(n - 1, -1, -1):
        c = 0
        stride = 1
        for a in range(dim):
            cell[i, a] = int(x[i, a] / cs) % ncell
            c += stride * cell[i, a]
            stride *= ncell
        nxt[i] = head[c]
        head[c] = i
    width = 2 * reach + 1
    for i in range(n):
        for o in range(width**dim):
            c = 0
            stride = 1
            rest = o
            for a in range(dim):
                c += stride * ((cell[i, a] + rest % width - reach) % ncell)
                rest //= width
                stride *= ncell
            j = head[c]
            while j >= 0:
                if j > i:
                    rc = radius[i] + radius[j] + skin
                    if _distance2(x, i, j, box) < rc * rc:
                        if count == cap:
                            cap *= 2
                            pi = _grow(pi, cap)
                            pj = _grow(pj, cap)
                        pi[count] = i
                        pj[count] = j
                        count += 1
                j = nxt[j]
    key = pi[:count] * n + pj[:count]
    order = np.argsort(key, kind="mergesort")
    return pi[:count][order].copy(), pj[:count][order].copy()


@njit(cache=True)
def _distance2(x: np.ndarray, i: int, j: int, box: float) -> float:
    """Squared minimum-image distance between particles ``i`` and ``j``."""
    d2 = 0.0
    for a in range(x.shape[1]):
        da = x[j, a] - x[i, a]
        da -= box * np.round(da / box)
        d2 += da * da
    return d2


@njit(cache=True)
def _grow(a: np.ndarray, cap: int) -> np.ndarray:
    b = np.empty(cap, dtype=a.dtype)
    b[: a.shape[0]] = a
    return b


@njit(cache=True)
def carry_history(
    old_i: np.ndarray,
    old_j: np.ndarray,
    old_xi: np.ndarray,
    new_i: np.ndarray,
    new_j: np.ndarray,
    n: int,
) -> np.ndarray:
    """Tangential springs of the pairs kept from an old sorted list into a new one."""
    xi = np.zeros(new_i.shape[0])
    a = 0
    for b in range(new_i.shape[0]):
        kb = new_i[b] * n + new_j[b]
        while a < old_i.shape[0] and old_i[a] * n + old_j[a] < kb:
            a += 1
        if a < old_i.shape[0] and old_i[a] * n + old_j[a] == kb:
            xi[b] = old_xi[a]
    return xi


@njit(cache=True)
def contact_forces(
    x: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    radius: np.ndarray,
    box: float,
    pair_i: np.ndarray,
    pair_j: np.ndarray,
    xi: np.ndarray,
    k_n: float,
    k_t: float,
    mu: float,
    dt: float,
    force: np.ndarray,
    torque: np.ndarray,
) -> tuple[float, float, int, float, float]:
    """Contact forces and torques of a soft disk (frictional) or sphere assembly.

    With ``mu > 0`` (disks only) the tangential springs ``xi`` are first advanced by the relative
    tangential velocity times ``dt``, then capped by the Coulomb limit; springs of open
    pairs are reset to zero. ``force`` and ``torque`` are overwritten.

    Returns
    -------
    virial
        ``sum f_n |r_ij|`` over contacts (the trace of ``sum f (x) r``), so the pressure
        is ``virial / (D L^D)``.
    energy
        Elastic energy ``sum k_n delta^2 / 2`` (normal springs only).
    n_contacts
        Number of pairs with positive overlap.
    sum_fn
        Sum of the normal forces.
    max_overlap
        Largest overlap.
    """
    force[:] = 0.0
    torque[:] = 0.0
    virial = 0.0
    energy = 0.0
    nc = 0
    sum_fn = 0.0
    max_ov = 0.0
    dim = x.shape[1]
    normal = np.empty(dim)
    f = np.empty(dim)
    for p in range(pair_i.shape[0]):
        i = pair_i[p]
        j = pair_j[p]
        d2 = 0.0
        for a in range(dim):
            da = x[j, a] - x[i, a]
            da -= box * np.round(da / box)
            normal[a] = da
            d2 += da * da
        rs = radius[i] + radius[j]
        if d2 >= rs * rs:
            xi[p] = 0.0
            continue
        d = np.sqrt(d2)
        ov = rs - d
        fn = k_n * ov
        for a in range(dim):
            normal[a] = normal[a] / d
            f[a] = -fn * normal[a]
        if mu > 0.0:  # disks only (the tangential spring is a scalar)
            nx = normal[0]
            ny = normal[1]
            vt = (
                (v[j, 0] - v[i, 0]) * (-ny)
                + (v[j, 1] - v[i, 1]) * nx
                - w[i] * radius[i]
                - w[j] * radius[j]
            )
            s = xi[p] + vt * dt
            fmax = mu * fn
            if k_t * abs(s) > fmax:
                s = np.sign(s) * fmax / k_t
            xi[p] = s
            ft = k_t * s
            f[0] += ft * (-ny)
            f[1] += ft * nx
            torque[i] += radius[i] * ft
            torque[j] += radius[j] * ft
        for a in range(dim):
            force[i, a] += f[a]
            force[j, a] -= f[a]
        virial += fn * d
        energy += 0.5 * k_n * ov * ov
        nc += 1
        sum_fn += fn
        if ov > max_ov:
            max_ov = ov
    return virial, energy, nc, sum_fn, max_ov


@njit(cache=True)
def _volume(box: float, dim: int) -> float:
    """``box ** dim``, the periodic box's area or volume."""
    v = 1.0
    for _ in range(dim):
        v *= box
    return v


@njit(cache=True)
def _max_residual(force: np.ndarray, torque: np.ndarray, radius: np.ndarray) -> float:
    worst = 0.0
    for i in range(force.shape[0]):
        f2 = 0.0
        for a in range(force.shape[1]):
            f2 += force[i, a] ** 2
        f = np.sqrt(f2)
        t = abs(torque[i]) / radius[i]
        if f > worst:
            worst = f
        if t > worst:
            worst = t
    return worst


@njit(cache=True)
def fire_adapt(
    power: float, npos: int, dt: float, alpha: float, dt_max: float
) -> tuple[int, float, float, bool]:
    """FIRE 2.0's adaptation of the time step and the mixing to the power ``F . v``.

    After ``FIRE_N_DELAY`` steps of positive power in a row the step grows by
    ``FIRE_F_INC`` (up to ``dt_max``) and the mixing ``alpha`` shrinks by ``FIRE_F_ALPHA``;
    at a step of non-positive power the step shrinks by ``FIRE_F_DEC``, ``alpha`` restarts
    at ``FIRE_ALPHA0`` and the caller takes half a step back and stops every dof
    (``restart``). Returns ``npos, dt, alpha, restart``.
    """
    if power > 0.0:
        npos += 1
        if npos > FIRE_N_DELAY:
            dt = min(dt * FIRE_F_INC, dt_max)
            alpha *= FIRE_F_ALPHA
        return npos, dt, alpha, False
    return 0, dt * FIRE_F_DEC, FIRE_ALPHA0, True


@njit(cache=True)
def fire_relax(
    x: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    radius: np.ndarray,
    mass: np.ndarray,
    inertia: np.ndarray,
    state: np.ndarray,
    x_build: np.ndarray,
    pair_i: np.ndarray,
    pair_j: np.ndarray,
    xi: np.ndarray,
    k_n: float,
    k_t: float,
    mu: float,
    p_target: float,
    box_mass: float,
    skin: float,
    dt_max: float,
    force_tol: float,
    pressure_tol: float,
    max_steps: int,
) -> tuple[int, int, float, float, np.ndarray, np.ndarray, np.ndarray]:
    """Relax the assembly to static equilibrium with FIRE, optionally at a set pressure.

    With ``p_target > 0`` the box is an extra degree of freedom (its log-strain, with
    inertia ``box_mass``) driven by ``2 L^2 (P - p_target)``, so the relaxation minimises
    the enthalpy ``U + p_target L^2`` (isotropic compression); with ``p_target <= 0`` the
    box is fixed. FIRE mixes velocities in mass-weighted coordinates, with the semi-implicit
    Euler step and the backtracking of FIRE 2.0.

    Converged when every particle's residual force (and torque over radius) is at most
    ``force_tol`` times the mean normal contact force and, under pressure control,
    ``|P / p_target - 1| <= pressure_tol``.

    ``x``, ``v``, ``w``, ``state`` and ``x_build`` (scaled positions at the last list
    build) are updated in place; the neighbour list may be rebuilt and is returned.

    Returns
    -------
    status, steps, residual, pressure, pair_i, pair_j, xi
        ``status`` is ``STATUS_CONVERGED`` or ``STATUS_RUNNING`` (step budget spent);
        ``residual`` is the largest residual force over the mean contact force.
    """
    n, dim = x.shape
    force = np.zeros((n, dim))
    torque = np.zeros(n)
    box = state[ST_BOX]
    dt = state[ST_DT]
    alpha = state[ST_ALPHA]
    npos = int(state[ST_NPOS])
    ve = state[ST_BOX_V]
    box_build = state[ST_BOX_BUILD]
    control = p_target > 0.0
    rmin = radius.min()
    rmax = radius.max()
    virial, energy, nc, sum_fn, max_ov = contact_forces(
        x, v, w, radius, box, pair_i, pair_j, xi, k_n, k_t, mu, 0.0, force, torque
    )
    pressure = virial / (dim * _volume(box, dim))
    residual = np.inf
    status = STATUS_RUNNING
    steps = 0
    for step in range(max_steps + 1):
        fmean = sum_fn / nc if nc > 0 else 0.0
        fe = dim * _volume(box, dim) * (pressure - p_target) if control else 0.0
        if fmean > 0.0:
            residual = _max_residual(force, torque, radius) / fmean
            ok = residual <= force_tol
            if control:
                ok = ok and abs(pressure / p_target - 1.0) <= pressure_tol
            if ok:
                status = STATUS_CONVERGED
                break
        if step == max_steps:
            break
        steps += 1
        power = fe * ve
        for i in range(n):
            pi = 0.0
            for a in range(dim):
                pi += force[i, a] * v[i, a]
            power += pi + torque[i] * w[i]
        npos, dt, alpha, restart = fire_adapt(power, npos, dt, alpha, dt_max)
        if restart:
            for i in range(n):
                for a in range(dim):
                    x[i, a] -= 0.5 * dt * v[i, a]
                    v[i, a] = 0.0
                w[i] = 0.0
            ve = 0.0
        # Semi-implicit Euler velocities, then FIRE mixing in mass-weighted coordinates.
        u2 = 0.0
        g2 = 0.0
        for i in range(n):
            v2 = 0.0
            f2 = 0.0
            for a in range(dim):
                v[i, a] += dt * force[i, a] / mass[i]
                v2 += v[i, a] ** 2
                f2 += force[i, a] ** 2
            w[i] += dt * torque[i] / inertia[i]
            u2 += mass[i] * v2 + inertia[i] * w[i] ** 2
            g2 += f2 / mass[i] + torque[i] ** 2 / inertia[i]
        if control:
            ve += dt * fe / box_mass
            u2 += box_mass * ve * ve
            g2 += fe * fe / box_mass
        if g2 > 0.0:
            c = alpha * np.sqrt(u2 / g2)
            for i in range(n):
                for a in range(dim):
                    v[i, a] = (1.0 - alpha) * v[i, a] + c * force[i, a] / mass[i]
                w[i] = (1.0 - alpha) * w[i] + c * torque[i] / inertia[i]
            if control:
                ve = (1.0 - alpha) * ve + c * fe / box_mass
        scale = np.exp(dt * ve) if control else 1.0
        dmax = 0.0
        for i in range(n):
            dd = 0.0
            for a in range(dim):
                x[i, a] = (x[i, a] + dt * v[i, a]) * scale
                da = x[i, a] / (box * scale) - x_build[i, a]
                dd += da * da
            if dd > dmax:
                dmax = dd
        box *= scale
        # The list stays valid while no pair outside it can have come into contact.
        ratio = box / box_build
        ds = 2.0 * box * np.sqrt(dmax)
        if (
            ratio * (2.0 * rmax + skin) - ds < 2.0 * rmax
            or ratio * (2.0 * rmin + skin) - ds < 2.0 * rmin
        ):
            wrap_positions(x, box)
            if 2.0 * rmax + skin >= 0.5 * box:
                raise ValueError("periodic box too small for the interaction range")
            new_i, new_j = build_pairs(x, radius, box, skin)
            xi = carry_history(pair_i, pair_j, xi, new_i, new_j, n)
            pair_i = new_i
            pair_j = new_j
            for i in range(n):
                for a in range(dim):
                    x_build[i, a] = x[i, a] / box
            box_build = box
        virial, energy, nc, sum_fn, max_ov = contact_forces(
            x, v, w, radius, box, pair_i, pair_j, xi, k_n, k_t, mu, dt, force, torque
        )
        pressure = virial / (dim * _volume(box, dim))
    state[ST_BOX] = box
    state[ST_DT] = dt
    state[ST_ALPHA] = alpha
    state[ST_NPOS] = npos
    state[ST_BOX_V] = ve
    state[ST_BOX_BUILD] = box_build
    return status, steps, residual, pressure, pair_i, pair_j, xi


# ---------------------------------------------------------------------------------------
# Bonded (cohesive) contacts between rigid disks: the discrete-element model compared with
# the lattice (docs/model.md §7). Displacements ``u`` and rotations ``theta`` are measured from
# the unstressed reference; each contact c joins p[c] and q[c] with the unit normal n[c]
# (from p to q), t[c] = n[c] turned by +90 degrees, and the lever arms rp[c], rq[c] from
# each centre to the contact point. The relative displacement of the contact points is
# D = (u_q + theta_q x rq) - (u_p + theta_p x rp), d_n = D.n (opening positive),
# d_t = D.t. Forces (docs/model.md §6 convention, force of q on p: F = -f_n n + f_t t):
# f_n = -k_n d_n (compression positive), bilateral while bonded; a bond whose tension
# -f_n exceeds ``strength`` breaks for good and the contact is then unilateral;
# f_t = k_t (d_t - slip), with |f_t| <= mu f_n + cohesion (cohesion only while bonded),
# beyond which the contact slides and ``slip`` takes up the excess.
# ---------------------------------------------------------------------------------------


@njit(cache=True)
def bonded_forces(
    u: np.ndarray,
    theta: np.ndarray,
    net: tuple,
    law: tuple,
    state: tuple,
    force: np.ndarray,
    torque: np.ndarray,
) -> float:
    """Contact forces, and the net force and torque on every disk (in ``force``, ``torque``).

    ``net`` is the contact network ``(p, q, n, rp, rq)``, ``law`` the contact law
    ``(k_n, k_t, mu, cohesion, strength)`` and ``state`` the contacts' state
    ``(bonded, slip, sliding, f_n, f_t)`` (see above): updates ``bonded``, ``slip`` and
    ``sliding`` and fills ``f_n``, ``f_t``. Returns the elastic energy of the contacts.
    """
    p, q, n, rp, rq = net
    k_n, k_t, mu, cohesion, strength = law
    bonded, slip, sliding, f_n, f_t = state
    force[:] = 0.0
    torque[:] = 0.0
    energy = 0.0
    for c in range(p.size):
        i = p[c]
        j = q[c]
        nx = n[c, 0]
        ny = n[c, 1]
        # theta x r = theta (-r_y, r_x)
        dx = (u[j, 0] - theta[j] * rq[c, 1]) - (u[i, 0] - theta[i] * rp[c, 1])
        dy = (u[j, 1] + theta[j] * rq[c, 0]) - (u[i, 1] + theta[i] * rp[c, 0])
        dn = dx * nx + dy * ny
        dt_ = -dx * ny + dy * nx
        fn = -k_n * dn
        if bonded[c] and -fn > strength:
            bonded[c] = False
        if not bonded[c] and fn < 0.0:
            fn = 0.0
        limit = mu * fn + (cohesion if bonded[c] else 0.0)
        if limit < 0.0:
            limit = 0.0
        ft = k_t * (dt_ - slip[c])
        if abs(ft) > limit:
            s = 1.0 if ft > 0.0 else -1.0
            slip[c] = dt_ - s * limit / k_t
            ft = s * limit
            sliding[c] = True
        f_n[c] = fn
        f_t[c] = ft
        energy += 0.5 * fn * fn / k_n + 0.5 * ft * ft / k_t
        # Force of q on p, and its reaction on q.
        fx = -fn * nx - ft * ny
        fy = -fn * ny + ft * nx
        force[i, 0] += fx
        force[i, 1] += fy
        force[j, 0] -= fx
        force[j, 1] -= fy
        torque[i] += rp[c, 0] * fy - rp[c, 1] * fx
        torque[j] -= rq[c, 0] * fy - rq[c, 1] * fx
    return energy


@njit(cache=True)
def bonded_relax(
    u: np.ndarray,
    theta: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    free_x: np.ndarray,
    free_y: np.ndarray,
    free_r: np.ndarray,
    mass: np.ndarray,
    inertia: np.ndarray,
    radius: np.ndarray,
    net: tuple,
    law: tuple,
    state: tuple,
    dt_max: float,
    damped: bool,
    force_tol: float,
    max_steps: int,
    report_every: int,
    history: np.ndarray,
) -> tuple[int, int, float, float]:
    """Explicit dynamics of the bonded disks from the current state, to static equilibrium.

    With ``damped``, FIRE 2.0 (velocity Verlet-type steps whose velocities are mixed toward
    the forces, reset when the power turns negative) until the unbalanced-force ratio,
    the largest net force (or torque over radius) on a free dof over the mean ``|f_n|``,
    is at most ``force_tol``. Without, plain velocity Verlet at ``dt_max`` for
    ``max_steps`` steps (energy-conserving). Dofs not free keep their values (velocities
    zero). Every ``report_every`` steps the ratio is written to ``history`` (a progress
    record, length ``max_steps // report_every + 1``).

    Returns
    -------
    status, steps, ratio, energy
        ``STATUS_CONVERGED`` or ``STATUS_RUNNING``; steps done; the final unbalanced-force
        ratio; the final kinetic plus elastic energy.
    """
    nd = u.shape[0]
    p = net[0]
    f_n = state[3]
    force = np.zeros((nd, 2))
    torque = np.zeros(nd)
    elastic = bonded_forces(u, theta, net, law, state, force, torque)
    dt = dt_max if not damped else 0.1 * dt_max
    alpha = FIRE_ALPHA0
    npos = 0
    status = STATUS_RUNNING
    ratio = np.inf
    steps = 0
    for step in range(max_steps + 1):
        mean = 0.0
        for c in range(p.size):
            mean += abs(f_n[c])
        mean = mean / p.size if p.size > 0 else 0.0
        worst = 0.0
        for i in range(nd):
            if free_x[i] and abs(force[i, 0]) > worst:
                worst = abs(force[i, 0])
            if free_y[i] and abs(force[i, 1]) > worst:
                worst = abs(force[i, 1])
            if free_r[i] and abs(torque[i]) / radius[i] > worst:
                worst = abs(torque[i]) / radius[i]
        ratio = worst / mean if mean > 0.0 else (0.0 if worst == 0.0 else np.inf)
        if report_every > 0 and step % report_every == 0:
            history[step // report_every] = ratio
        if damped and ratio <= force_tol:
            status = STATUS_CONVERGED
            break
        if step == max_steps:
            break
        steps += 1
        if damped:
            power = 0.0
            for i in range(nd):
                power += force[i, 0] * v[i, 0] + force[i, 1] * v[i, 1] + torque[i] * w[i]
            npos, dt, alpha, restart = fire_adapt(power, npos, dt, alpha, dt_max)
            if restart:
                for i in range(nd):
                    u[i, 0] -= 0.5 * dt * v[i, 0]
                    u[i, 1] -= 0.5 * dt * v[i, 1]
                    theta[i] -= 0.5 * dt * w[i]
                    v[i, 0] = 0.0
                    v[i, 1] = 0.0
                    w[i] = 0.0
            u2 = 0.0
            g2 = 0.0
            for i in range(nd):
                if free_x[i]:
                    v[i, 0] += dt * force[i, 0] / mass[i]
                    u2 += mass[i] * v[i, 0] ** 2
                    g2 += force[i, 0] ** 2 / mass[i]
                if free_y[i]:
                    v[i, 1] += dt * force[i, 1] / mass[i]
                    u2 += mass[i] * v[i, 1] ** 2
                    g2 += force[i, 1] ** 2 / mass[i]
                if free_r[i]:
                    w[i] += dt * torque[i] / inertia[i]
                    u2 += inertia[i] * w[i] ** 2
                    g2 += torque[i] ** 2 / inertia[i]
            if g2 > 0.0:
                cmix = alpha * np.sqrt(u2 / g2)
                for i in range(nd):
                    if free_x[i]:
                        v[i, 0] = (1.0 - alpha) * v[i, 0] + cmix * force[i, 0] / mass[i]
                    if free_y[i]:
                        v[i, 1] = (1.0 - alpha) * v[i, 1] + cmix * force[i, 1] / mass[i]
                    if free_r[i]:
                        w[i] = (1.0 - alpha) * w[i] + cmix * torque[i] / inertia[i]
        else:
            # Velocity Verlet: half kick and drift here, forces, then the second half kick.
            for i in range(nd):
                if free_x[i]:
                    v[i, 0] += 0.5 * dt * force[i, 0] / mass[i]
                if free_y[i]:
                    v[i, 1] += 0.5 * dt * force[i, 1] / mass[i]
                if free_r[i]:
                    w[i] += 0.5 * dt * torque[i] / inertia[i]
        for i in range(nd):
            u[i, 0] += dt * v[i, 0]
            u[i, 1] += dt * v[i, 1]
            theta[i] += dt * w[i]
        elastic = bonded_forces(u, theta, net, law, state, force, torque)
        if not damped:
            for i in range(nd):
                if free_x[i]:
                    v[i, 0] += 0.5 * dt * force[i, 0] / mass[i]
                if free_y[i]:
                    v[i, 1] += 0.5 * dt * force[i, 1] / mass[i]
                if free_r[i]:
                    w[i] += 0.5 * dt * torque[i] / inertia[i]
    kinetic = 0.0
    for i in range(nd):
        kinetic += 0.5 * mass[i] * (v[i, 0] ** 2 + v[i, 1] ** 2) + 0.5 * inertia[i] * w[i] ** 2
    return status, steps, ratio, kinetic + elastic
