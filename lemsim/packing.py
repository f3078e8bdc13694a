"""Jammed packings of polydisperse disks or spheres by discrete-element isotropic compression.

docs/model.md §1: N disks (or, with ``dimension`` 3, spheres) with diameters uniform in
``[d_min, d_max]`` (mean 1) start from a random dilute state in a periodic square (cubic)
box; the box shrinks under a target pressure while FIRE relaxes the particles (an enthalpy
minimisation, the isotropic compression of a damped DEM), until the packing is in static
equilibrium at that pressure. Spheres are packed frictionless.

Lengths are in mean diameters. Contact forces are ``k_n * overlap``; the pressure is the
virial pressure ``sum_c f_c |r_c| / (D L^D)`` in D dimensions (force per length in 2D, per
area in 3D; compression positive).
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy.spatial import cKDTree

from lemsim import dem_kernel as dk
from lemsim.contract import PACKING_VARS, layout
from lemsim.errors import PackingError
from lemsim.params import PACKING_SKIN as SKIN
from lemsim.params import PackingParams, ball_volume

log = logging.getLogger(__name__)

#: FIRE steps per compiled call, between progress reports.
CHUNK_STEPS = 20_000
#: Largest FIRE time step, in units of sqrt(mass / k_n).
DT_MAX = 0.6
#: Pressure (over k_n) at which the over-compression starts.
PRESSURE_START = 1e-2
#: Relative force and pressure tolerances of the intermediate stages.
STAGE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Contacts:
    """Contacts (pairs with positive overlap) of a packing, minimum-image branch vectors.

    Attributes
    ----------
    i, j
        Particle indices, ``i < j``.
    branch
        ``x_j - x_i`` (minimum image), shape ``(n_contacts, D)``.
    overlap
        ``r_i + r_j - |branch|`` > 0.
    """

    i: np.ndarray
    j: np.ndarray
    branch: np.ndarray
    overlap: np.ndarray


@dataclass(frozen=True)
class Packing:
    """A jammed periodic packing and its quality figures.

    Attributes
    ----------
    x
        Centres, shape ``(n, D)``, in ``[0, box)``.
    radius
        Radii.
    box
        Side of the periodic square (cubic) box.
    params
        The parameters that made it.
    n_steps
        FIRE steps taken.
    rattler
        True for particles with fewer than the stabilising number of contacts (D + 1
        without friction, 2 with), found by iterated removal.
    n_contacts
        Contacts per particle (all contacts, rattlers' included).
    solid_fraction, coordination, n_rattlers, max_overlap, mean_overlap, pressure,
    unbalanced_force_ratio, max_unbalanced_force_ratio
        Quality figures. ``coordination`` counts contacts between non-rattlers only;
        overlaps are over all contacts; the force ratios are the mean and largest net force
        on a non-rattler over the mean normal contact force.
    """

    x: np.ndarray
    radius: np.ndarray
    box: float
    params: PackingParams
    n_steps: int
    rattler: np.ndarray
    n_contacts: np.ndarray
    solid_fraction: float
    coordination: float
    n_rattlers: int
    max_overlap: float
    mean_overlap: float
    pressure: float
    unbalanced_force_ratio: float
    max_unbalanced_force_ratio: float


def _length(v: np.ndarray) -> np.ndarray:
    """Euclidean lengths of the rows of ``v`` (``numpy.hypot`` folded over the columns)."""
    return functools.reduce(np.hypot, v.T)


def draw_diameters(params: PackingParams, rng: np.random.Generator) -> np.ndarray:
    """Diameters uniform in ``[d_min, d_max]``, mean 1."""
    return rng.uniform(params.d_min, params.d_max, params.n_particles)


def find_contacts(x: np.ndarray, radius: np.ndarray, box: float) -> Contacts:
    """All pairs of overlapping particles in the periodic box (k-d tree, minimum image)."""
    xw = np.mod(x, box)
    xw[xw >= box] = 0.0
    tree = cKDTree(xw, boxsize=box)
    pairs = tree.query_pairs(2.0 * float(radius.max()), output_type="ndarray")
    if pairs.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Contacts(empty, empty, np.zeros((0, x.shape[1])), np.zeros(0))
    i, j = pairs[:, 0], pairs[:, 1]
    swap = i > j
    i, j = np.where(swap, j, i), np.where(swap, i, j)
    branch = xw[j] - xw[i]
    branch -= box * np.round(branch / box)
    overlap = radius[i] + radius[j] - _length(branch)
    keep = overlap > 0.0
    order = np.lexsort((j[keep], i[keep]))
    return Contacts(i[keep][order], j[keep][order], branch[keep][order], overlap[keep][order])


def find_rattlers(n: int, contacts: Contacts, min_contacts: int) -> np.ndarray:
    """Particles left with fewer than ``min_contacts`` contacts by iterated removal."""
    rattler = np.zeros(n, dtype=bool)
    while True:
        live = ~rattler[contacts.i] & ~rattler[contacts.j]
        count = np.bincount(contacts.i[live], minlength=n) + np.bincount(
            contacts.j[live], minlength=n
        )
        new = ~rattler & (count < min_contacts)
        if not new.any():
            return rattler
        rattler |= new


def normal_forces(contacts: Contacts, k_n: float, n: int) -> np.ndarray:
    """Net normal contact force on every particle, shape ``(n, D)``."""
    dist = _length(contacts.branch)
    f = (k_n * contacts.overlap / dist)[:, None] * contacts.branch  # on j, along +branch
    dim = contacts.branch.shape[1]
    net = np.zeros((n, dim))
    for a in range(dim):
        net[:, a] = np.bincount(contacts.j, f[:, a], minlength=n) - np.bincount(
            contacts.i, f[:, a], minlength=n
        )
    return net


def pressure_ladder(params: PackingParams) -> list[tuple[float, float, float]]:
    """Stages ``(pressure, force tolerance, pressure tolerance)`` of the compression.

    The dilute assembly is first compressed to the target times the largest power of
    10 that stays at most ``PRESSURE_START * k_n`` (the target itself if that is
    higher), then relaxed at pressures falling by factors of 10 to the target, loosely
    converged on the way and to the requested tolerances at the end. A direct quench to
    a low pressure spends most of its steps creeping through near-jammed, fragile states;
    stepping down from a stiffer jammed state gives the same kind of packing (solid
    fraction in the random-close-packing range) several times faster.
    """
    target = params.pressure
    stages = []
    m = math.floor(math.log10(PRESSURE_START * params.contact_stiffness / target) + 1e-12)
    for k in range(m, 0, -1):
        stages.append((target * 10.0**k, STAGE_TOLERANCE, STAGE_TOLERANCE))
    stages.append((target, params.force_tolerance, params.pressure_tolerance))
    return stages


def make_packing(
    params: PackingParams,
    progress: Callable[[int, int, float, float, float], None] | None = None,
) -> Packing:
    """Compress a random dilute assembly isotropically to a jammed packing.

    Parameters
    ----------
    params
        Packing parameters.
    progress
        Called after every chunk of FIRE steps with ``(stage, steps, residual,
        pressure / stage pressure, solid fraction)``; see :func:`pressure_ladder`.

    Returns
    -------
    Packing
        Centres, radii, box and quality figures.

    Raises
    ------
    PackingError
        If static equilibrium is not reached within ``params.max_steps``; the message
        gives the residual.
    """
    n, dim = params.n_particles, params.dimension
    rng = np.random.default_rng(params.seed)
    radius = 0.5 * draw_diameters(params, rng)
    area = ball_volume(radius, dim)
    # Fictitious uniform masses: the relaxation only needs the minimum, and equal masses
    # give every particle the same contact frequency (the best-conditioned dynamics).
    mass = np.full(n, area.mean())
    inertia = 0.5 * mass * radius**2
    box0 = (math.sqrt if dim == 2 else np.cbrt)(area.sum() / params.initial_solid_fraction)
    x = rng.uniform(0.0, box0, size=(n, dim))
    v = np.zeros((n, dim))
    w = np.zeros(n)
    k_n = params.contact_stiffness
    time_unit = math.sqrt(mass[0] / k_n)
    state = np.zeros(dk.STATE_SIZE)
    state[dk.ST_DT] = 0.05 * time_unit
    state[dk.ST_ALPHA] = dk.FIRE_ALPHA0
    state[dk.ST_BOX] = box0
    state[dk.ST_BOX_BUILD] = box0
    pair_i, pair_j = dk.build_pairs(x, radius, box0, SKIN)
    xi = np.zeros(pair_i.shape[0])
    x_build = x / box0
    steps = 0
    for stage, (p_stage, f_tol, p_tol) in enumerate(pressure_ladder(params)):
        status = dk.STATUS_RUNNING
        residual = math.inf
        pressure = 0.0
        while steps < params.max_steps and status != dk.STATUS_CONVERGED:
            budget = min(CHUNK_STEPS, params.max_steps - steps)
            status, taken, residual, pressure, pair_i, pair_j, xi = dk.fire_relax(
                x, v, w, radius, mass, inertia, state, x_build, pair_i, pair_j, xi,
                k_n, k_n, params.friction, p_stage, mass.sum(), SKIN,
                DT_MAX * time_unit, f_tol, p_tol, budget,
            )  # fmt: skip
            steps += taken
            if progress is not None:
                phi = area.sum() / state[dk.ST_BOX] ** dim
                progress(stage, steps, residual, pressure / p_stage, phi)
        if status != dk.STATUS_CONVERGED:
            raise PackingError(
                f"packing n_particles={n} seed={params.seed}: no static equilibrium after "
                f"{steps} steps (max_steps) at pressure {p_stage:.3e}: residual force "
                f"ratio {residual:.3e} > {f_tol:.1e}, pressure/target "
                f"{pressure / p_stage:.6f}"
            )
    box = float(state[dk.ST_BOX])
    dk.wrap_positions(x, box)
    return _assess(x, radius, box, params, steps, pair_i, pair_j, xi)


def _assess(
    x: np.ndarray,
    radius: np.ndarray,
    box: float,
    params: PackingParams,
    steps: int,
    pair_i: np.ndarray,
    pair_j: np.ndarray,
    xi: np.ndarray,
) -> Packing:
    n, dim = x.shape
    contacts = find_contacts(x, radius, box)
    rattler = find_rattlers(n, contacts, 2 if params.friction > 0 else dim + 1)
    n_contacts = np.bincount(contacts.i, minlength=n) + np.bincount(contacts.j, minlength=n)
    live = ~rattler[contacts.i] & ~rattler[contacts.j]
    n_live = int((~rattler).sum())
    k_n = params.contact_stiffness
    fn = k_n * contacts.overlap
    dist = _length(contacts.branch)
    # Net forces and torques from the kernel itself: they include the tangential springs.
    force = np.zeros((n, dim))
    torque = np.zeros(n)
    dk.contact_forces(
        x, np.zeros((n, dim)), np.zeros(n), radius, box, pair_i, pair_j, xi.copy(),
        k_n, k_n, params.friction, 0.0, force, torque,
    )  # fmt: skip
    net = np.maximum(_length(force), np.abs(torque) / radius)
    fmean = float(fn.mean()) if fn.size else 0.0
    ratio = net[~rattler] / fmean if fmean > 0 else np.full(n_live, np.inf)
    return Packing(
        x=x,
        radius=radius,
        box=box,
        params=params,
        n_steps=steps,
        rattler=rattler,
        n_contacts=n_contacts,
        solid_fraction=float(np.sum(ball_volume(radius, dim)) / box**dim),
        coordination=float(2.0 * live.sum() / n_live) if n_live else 0.0,
        n_rattlers=int(rattler.sum()),
        max_overlap=float(contacts.overlap.max()) if fn.size else 0.0,
        mean_overlap=float(contacts.overlap.mean()) if fn.size else 0.0,
        pressure=float(np.sum(fn * dist) / (dim * box * box * (box if dim == 3 else 1.0))),
        unbalanced_force_ratio=float(ratio.mean()) if ratio.size else 0.0,
        max_unbalanced_force_ratio=float(ratio.max()) if ratio.size else 0.0,
    )


_QUALITY = (
    "solid_fraction",
    "coordination",
    "n_rattlers",
    "max_overlap",
    "mean_overlap",
    "unbalanced_force_ratio",
    "max_unbalanced_force_ratio",
    "n_steps",
)


def to_dataset(packing: Packing) -> xr.Dataset:
    """The packing as the ``packing`` file of the data contract (:mod:`lemsim.contract`)."""
    values = {**dict(zip("xyz", packing.x.T, strict=False)), "radius": packing.radius,
              "rattler": packing.rattler, "n_contacts": packing.n_contacts}  # fmt: skip
    ds = xr.Dataset(
        layout(PACKING_VARS, values),
        coords={"particle": np.arange(packing.x.shape[0], dtype=np.int64)},
    )
    ds["particle"].attrs.update(units="1", long_name="particle index")
    ds.attrs.update(packing.params.as_attrs())
    ds.attrs.update(
        {
            "width": packing.box,
            "height": packing.box,
            **({"depth": packing.box} if packing.x.shape[1] == 3 else {}),
            "pressure_measured": packing.pressure,
            **{name: getattr(packing, name) for name in _QUALITY},
        }
    )
    return ds
