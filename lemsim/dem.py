"""Cohesive discrete elements on the lattice's packing: the comparison model (docs/model.md §7).

The sample's disks are rigid, with two translations and one rotation each, and a bonded
contact joins exactly the particle pairs that the lattice connects (a ``pp`` bond or a
bridge), so that both methods see one contact network. The contact law and its sign
conventions are those of :func:`lemsim.dem_kernel.bonded_forces`: normal stiffness k_n,
bilateral while bonded (a bond breaks for good when its tension exceeds
``tensile_strength``), tangential stiffness k_t, Coulomb limit ``|f_t| <= mu f_n + c_t``.
The contact point of a pair is midway across its gap (or overlap) on the line of centres.

Loading is the lattice's: the particles owning a node of the bottom lattice row form the
bottom platen layer (u_y = 0), those owning a node of the top row the top layer
(u_y = +-strain L, L the distance between the rows); both layers keep their rotation and,
with frictionless platens, slide freely in x except one bottom particle (``clamped`` fixes
u_x). Two methods give the equilibrium:

``static``
    The bonded network is linear while nothing slides or breaks: one sparse SPD solve
    with 3 dofs per disk (:class:`lemsim.linear.Factorization`); it raises if the solution
    violates a Coulomb or strength limit (then only the dynamics is right).
``md``
    Explicit damped dynamics (FIRE on velocity Verlet-type steps, masses of unit-density
    disks) applying the platen displacement in ``increments`` steps, each relaxed to an
    unbalanced-force ratio of ``force_tolerance``: quasi-static, and exact for sliding
    and breaking contacts.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import xarray as xr

from lemsim import dem_kernel as dk
from lemsim.contract import DEM_VARS, REPORT_EVERY, layout
from lemsim.lattice import BOND_PM, BOND_PP, Lattice, contact_ends, interface_ends
from lemsim.linear import Factorization, SolverError
from lemsim.params import DemParams

log = logging.getLogger(__name__)

#: Regularizing stiffness of the static solve (times k_n) for floppy disks.
STATIC_EPS = 1e-10


@dataclass(frozen=True)
class Network:
    """The bonded contact network of a sample.

    Attributes
    ----------
    x, radius
        Centres ``(n, 2)`` and radii of the sample's particles (the lattice's).
    p, q
        Particle ids of each contact, ``p < q``.
    normal
        Unit vector from p to q.
    rp, rq
        Lever arms from each centre to the contact point.
    bottom, top
        Particle ids of the platen layers.
    platen_distance
        L, the distance between the lattice's platen rows.
    width
        W, the sample width.
    """

    x: np.ndarray
    radius: np.ndarray
    p: np.ndarray
    q: np.ndarray
    normal: np.ndarray
    rp: np.ndarray
    rq: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    platen_distance: float
    width: float


def lattice_pairs(lattice: Lattice) -> np.ndarray:
    """Particle pairs ``(p, q)``, ``p < q``, joined by a ``pp`` bond or a bridge, sorted."""
    n = lattice.particles.radius.size
    lat = lattice
    a, b = contact_ends(lat.node_particle, lat.bond_i, lat.bond_j, lat.bond_class == BOND_PP)
    keys = [np.minimum(a, b) * n + np.maximum(a, b)]
    # Bridges that touch both of their particles (a pm bond to each).
    _, owner, label = interface_ends(lat.node_phase, lat.node_particle, lat.node_bridge,
                                     lat.bond_i, lat.bond_j, lat.bond_class == BOND_PM)  # fmt: skip
    key = label[:, 0] * n + label[:, 1]
    touches_p = np.unique(key[owner == label[:, 0]])
    touches_q = np.unique(key[owner == label[:, 1]])
    keys.append(np.intersect1d(touches_p, touches_q))
    pairs = np.unique(np.concatenate(keys))
    return np.column_stack([pairs // n, pairs % n])


def network(lattice: Lattice) -> Network:
    """The bonded contact network of the lattice's sample (see the module docstring)."""
    pairs = lattice_pairs(lattice)
    x, radius = lattice.particles.x, lattice.particles.radius
    p, q = pairs[:, 0], pairs[:, 1]
    branch = x[q] - x[p]
    dist = np.hypot(branch[:, 0], branch[:, 1])
    normal = branch / dist[:, None]
    # Contact point midway across the gap (or overlap) between the two surfaces.
    s = radius[p] + 0.5 * (dist - radius[p] - radius[q])
    rp = s[:, None] * normal
    rq = rp - branch
    nx = lattice.nx
    row_b = lattice.node_particle[:nx]
    row_t = lattice.node_particle[(lattice.ny - 1) * nx :]
    bottom = np.unique(row_b[row_b >= 0])
    top = np.unique(row_t[row_t >= 0])
    both = np.intersect1d(bottom, top)
    if both.size:
        raise ValueError(
            f"particles {both[:5].tolist()} touch both platen rows: the DEM platen layers "
            "would be one rigid link; use a taller sample"
        )
    if bottom.size == 0 or top.size == 0:
        raise ValueError("no particle touches the bottom or top platen row")
    distance = float((lattice.ny - 1) * lattice.spacing * math.sqrt(3.0) / 2.0)
    return Network(x, radius, p, q, normal, rp, rq, bottom, top, distance, lattice.width)


@dataclass(frozen=True)
class DemResult:
    """Equilibrium of the bonded disks.

    Attributes
    ----------
    u, theta
        Displacements ``(n, 2)`` and rotations of the disks.
    f_n, f_t
        Contact forces (f_n compression positive; force of q on p is -f_n n + f_t t).
    bonded, sliding
        Contacts still bonded; contacts that slid at some point.
    f_top
        Total vertical force on the top layer (positive in tension).
    strain
        Signed imposed strain.
    ratio
        Final unbalanced-force ratio (max residual over mean ``|f_n|``).
    steps
        Dynamics steps (0 for the static solve).
    history
        Unbalanced-force ratio every ``REPORT_EVERY`` steps, per increment, concatenated.
    method
        ``md`` or ``static``.
    """

    u: np.ndarray
    theta: np.ndarray
    f_n: np.ndarray
    f_t: np.ndarray
    bonded: np.ndarray
    sliding: np.ndarray
    f_top: float
    strain: float
    ratio: float
    steps: int
    history: np.ndarray
    method: str


def _dofs(net: Network, params: DemParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = net.radius.size
    free_x = np.ones(n, dtype=bool)
    free_y = np.ones(n, dtype=bool)
    free_r = np.ones(n, dtype=bool)
    layers = np.concatenate([net.bottom, net.top])
    free_y[layers] = False
    free_r[layers] = False
    if params.platens == "clamped":
        free_x[layers] = False
    else:
        free_x[net.bottom[0]] = False
    return free_x, free_y, free_r


def _imposed(net: Network, params: DemParams, fraction: float = 1.0) -> tuple[np.ndarray, float]:
    sign = 1.0 if params.loading == "tension" else -1.0
    u = np.zeros((net.radius.size, 2))
    u[net.top, 1] = fraction * sign * params.strain * net.platen_distance
    return u, sign * params.strain


def _kinematics(net: Network) -> sp.csr_matrix:
    """``G`` (2 per contact x 3 per disk): ``(d_n, d_t)`` of each contact from (u, theta)."""
    m = net.p.size
    n = net.radius.size
    nrm = net.normal
    tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    rows, cols, vals = [], [], []
    for k, vec in enumerate((nrm, tan)):
        row = 2 * np.arange(m) + k
        for who, arm, sgn in ((net.q, net.rq, 1.0), (net.p, net.rp, -1.0)):
            # D = u + theta (-r_y, r_x); component along vec.
            rows += [row, row, row]
            cols += [3 * who, 3 * who + 1, 3 * who + 2]
            vals += [sgn * vec[:, 0], sgn * vec[:, 1],
                     sgn * (-arm[:, 1] * vec[:, 0] + arm[:, 0] * vec[:, 1])]  # fmt: skip
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(2 * m, 3 * n)
    )


def solve_static(net: Network, params: DemParams, name: str = "sample") -> DemResult:
    """Equilibrium of the linear bonded network by one sparse solve (nothing slides).

    Raises
    ------
    SolverError
        If the solve does not reach a relative residual of 1e-10, or the solution breaks a
        Coulomb or tensile-strength limit (use the dynamics then).
    """
    n = net.radius.size
    G = _kinematics(net)
    k = np.tile([params.k_n, params.k_t_value], net.p.size)
    K = (G.T @ sp.diags(k) @ G).tocsr()
    free_x, free_y, free_r = _dofs(net, params)
    free = np.column_stack([free_x, free_y, free_r]).ravel()
    imposed, strain = _imposed(net, params)
    z = np.zeros((n, 3))
    z[:, :2] = imposed
    z = z.ravel()
    fidx = np.flatnonzero(free)
    Kff = K[fidx][:, fidx].tocsr()
    Kff = Kff + STATIC_EPS * params.k_n * sp.identity(fidx.size, format="csr")
    Kff.sort_indices()
    b = -(K[fidx] @ z)
    upper = sp.triu(Kff, format="csr")  # the factorizations take the upper triangle
    solver = Factorization(upper, "direct")
    solver.factor(upper.data)
    x = solver.solve(b)
    for _ in range(3):  # refinement removes the regularization
        r = b - (K[fidx][:, fidx] @ x)
        x = x + solver.solve(r)
    residual = float(np.linalg.norm(b - K[fidx][:, fidx] @ x)) / (float(np.linalg.norm(b)) or 1)
    if residual > 1e-10 or not np.all(np.isfinite(x)):
        raise SolverError(f"{name}: static DEM solve residual {residual:.3e} > 1e-10")
    z[fidx] = x
    d = G @ z
    f_n = -params.k_n * d[0::2]
    f_t = params.k_t_value * d[1::2]
    limit = params.friction * f_n + params.cohesion_value
    if np.any(np.abs(f_t) > limit * (1 + 1e-12)) or np.any(-f_n > params.strength_value):
        worst = int(np.argmax(np.abs(f_t) - limit))
        raise SolverError(
            f"{name}: the static solution breaks the contact limits (contact {worst}: "
            f"|f_t| {abs(f_t[worst]):.3e} > mu f_n + c_t {limit[worst]:.3e}, or a bond "
            "beyond its tensile strength); run the dynamics (method md)"
        )
    zz = z.reshape(n, 3)
    reaction = (K @ z).reshape(n, 3)
    return DemResult(
        u=zz[:, :2].copy(),
        theta=zz[:, 2].copy(),
        f_n=f_n,
        f_t=f_t,
        bonded=np.ones(net.p.size, dtype=bool),
        sliding=np.zeros(net.p.size, dtype=bool),
        f_top=float(reaction[net.top, 1].sum()),
        strain=strain,
        ratio=residual,
        steps=0,
        history=np.zeros(0),
        method="static",
    )


def relax(
    net: Network,
    params: DemParams,
    name: str = "sample",
    progress: Callable[[int, int, float], None] | None = None,
) -> DemResult:
    """Quasi-static loading by damped explicit dynamics (see the module docstring).

    Raises
    ------
    SolverError
        If an increment does not reach ``force_tolerance`` within ``max_steps``.
    """
    n = net.radius.size
    m = net.p.size
    mass = math.pi * net.radius**2
    inertia = 0.5 * mass * net.radius**2
    free_x, free_y, free_r = _dofs(net, params)
    u = np.zeros((n, 2))
    theta = np.zeros(n)
    v = np.zeros((n, 2))
    w = np.zeros(n)
    bonded = np.ones(m, dtype=bool)
    slip = np.zeros(m)
    sliding = np.zeros(m, dtype=bool)
    f_n = np.zeros(m)
    f_t = np.zeros(m)
    # Stable step: the stiffest disk-spring pair, with a margin for several contacts.
    k_max = max(params.k_n, params.k_t_value)
    dt_max = 0.2 * math.sqrt(min(mass.min(), (inertia / net.radius**2).min()) / k_max)
    contacts = (net.p, net.q, net.normal, net.rp, net.rq)
    law = (params.k_n, params.k_t_value, params.friction, params.cohesion_value,
           params.strength_value)  # fmt: skip
    state = (bonded, slip, sliding, f_n, f_t)
    steps_total = 0
    histories = []
    ratio = math.inf
    held = ~np.column_stack([free_x, free_y])
    for inc in range(1, params.increments + 1):
        imposed, strain = _imposed(net, params, inc / params.increments)
        # Move the free disks affinely with the platens, then relax.
        if inc == 1:
            sign = 1.0 if params.loading == "tension" else -1.0
            y0 = net.x[:, 1] - net.x[net.bottom, 1].mean()
            u[:, 1] = sign * params.strain * y0 / params.increments
        u[held] = imposed[held]
        history = np.zeros(params.max_steps // REPORT_EVERY + 1)
        t0 = time.perf_counter()
        status, steps, ratio, _ = dk.bonded_relax(
            u, theta, v, w, free_x, free_y, free_r, mass, inertia, net.radius, contacts, law,
            state, dt_max, True, params.force_tolerance, params.max_steps, REPORT_EVERY,
            history,
        )  # fmt: skip
        steps_total += steps
        histories.append(history[: steps // REPORT_EVERY + 1])
        if progress is not None:
            progress(inc, steps, ratio)
        log.debug("%s: increment %d, %d steps, ratio %.2e, %.1f s", name, inc, steps, ratio,
                  time.perf_counter() - t0)  # fmt: skip
        if status != dk.STATUS_CONVERGED:
            raise SolverError(
                f"{name}: the dynamics did not reach equilibrium in {params.max_steps} steps "
                f"(max_steps) at increment {inc}: unbalanced-force ratio {ratio:.3e} > "
                f"force_tolerance {params.force_tolerance:.1e}"
            )
    force = np.zeros((n, 2))
    torque = np.zeros(n)
    dk.bonded_forces(u, theta, contacts, law, state, force, torque)
    # The platens hold the layers: their reaction is minus the contacts' net force.
    return DemResult(
        u=u,
        theta=theta,
        f_n=f_n,
        f_t=f_t,
        bonded=bonded,
        sliding=sliding,
        f_top=float(-force[net.top, 1].sum()),
        strain=strain,
        ratio=ratio,
        steps=steps_total,
        history=np.concatenate(histories),
        method="md",
    )


def run(lattice: Lattice, params: DemParams, name: str = "sample", progress=None) -> DemResult:
    """The DEM equilibrium of the lattice's sample by ``params.method``."""
    net = network(lattice)
    if params.method == "static":
        return solve_static(net, params, name)
    return relax(net, params, name, progress)


def contact_virial(net: Network, result: DemResult) -> np.ndarray:
    """``sum_c l_c (x) F_c`` over the contacts (``l = c_q - c_p``, F the force of p on q).

    Its yy part over the sample area is the macroscopic stress (tension positive) when the
    platen layers are counted through their reactions: the tests compare it with
    ``F_top L``.
    """
    nrm = net.normal
    tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    f_on_q = result.f_n[:, None] * nrm - result.f_t[:, None] * tan
    branch = net.x[net.q] - net.x[net.p]
    return -np.einsum("ci,cj->ij", branch, f_on_q)


def to_dataset(net: Network, result: DemResult, params: DemParams) -> xr.Dataset:
    """The ``dem`` file of the data contract: per-contact forces, per-disk motion, scalars."""
    branch = net.x[net.q] - net.x[net.p]
    macro = result.f_top / net.width
    ds = xr.Dataset(
        layout(
            DEM_VARS,
            {
                "contact_p": net.p,
                "contact_q": net.q,
                "branch_x": branch[:, 0],
                "branch_y": branch[:, 1],
                "f_n": result.f_n,
                "f_t": result.f_t,
                "contact_bonded": result.bonded,
                "contact_sliding": result.sliding,
                "particle_x": net.x[:, 0],
                "particle_y": net.x[:, 1],
                "particle_radius": net.radius,
                "u_x": result.u[:, 0],
                "u_y": result.u[:, 1],
                "theta": result.theta,
                "convergence": result.history,
                "macro_stress_yy": macro,
                "macro_strain_yy": result.strain,
                "effective_modulus": macro / result.strain,
                "unbalanced_force_ratio": result.ratio,
            },
        )
    )
    ds.attrs.update(
        {
            **params.as_attrs(),
            "n_steps": result.steps,
            "f_top": result.f_top,
            "platen_distance": net.platen_distance,
            "width": net.width,
            "n_bottom_layer": int(net.bottom.size),
            "n_top_layer": int(net.top.size),
            "n_broken": int(np.sum(~result.bonded)),
            "n_sliding": int(np.sum(result.sliding)),
        }
    )
    return ds
