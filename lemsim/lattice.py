"""Discretization of a sample on a lattice: grains, matrix and voids, in 2D or 3D.

Two kinds of sample: a packing's disks or spheres (:func:`build_lattice`) and a grain map's
grains of any shape (:func:`build_grain_lattice`; the surfaces come from
:mod:`lemsim.grains`); both then place the matrix by the one rule below (:func:`_place`).

docs/model.md §2. The sample is the rectangle ``[0, W] x [0, H]`` of the periodic box
(in 3D the box ``[0, W] x [0, D] x [0, H]``, loaded along z); every periodic image of a
particle that intersects it is a particle of the sample, with its own id, clipped by the
sample. In 2D the lattice is triangular: node ``(i, j)`` sits at ``x = (i + (j mod 2)/2)
a``, ``y = j a sqrt(3)/2`` (spacing ``a = 1 / nodes_per_diameter``) and owns a hexagonal
cell of area ``sqrt(3)/2 a^2``; its index is ``i + nx * j``. In 3D it is face-centred cubic
with second-neighbour bonds (:mod:`lemsim.fcc`). The lattice's ``shape`` is ``(nx, ny)`` or
``(nx, ny, nz)``; its last index counts the layers normal to the loading axis, the first
and last of which the platens hold.

A node inside a disk is a particle node (in an overlap, of the containing disk with the
nearest centre). The other nodes are void candidates, ranked by ``d2`` (their distance to
the second-nearest particle surface), then ``d1``, then node index; the first
``round(rho_m * n_nodes)`` become matrix, each labelled with its bridge, the pair of its two
nearest particles. With ``contact_gap`` g > 0, a pore node whose gap between its two
nearest surfaces, ``d1 + d2``, is below g first joins its nearest particle: two grains closer
than g meet in a contact zone of resolution-independent width (``pp`` bonds there), and the
matrix fills only gaps of at least g (docs/model.md, "Contact zones"). Bonds join each
node to its six neighbours (2D; in 3D its twelve nearest and six second neighbours), each
bond once, unless an end is void; their class is ``p``
(both ends in one particle), ``m`` (both matrix), ``pm`` (particle-matrix) or ``pp`` (two
different particles: a contact).

Run and fracture files do not repeat the geometry: :func:`lattice_base` is the part of a
lattice file they start from, and :func:`geometry_of` rebuilds node positions, bonds and
bond classes from it, exactly. The dimension is the file's: a 3D file holds ``node_z`` and
``particle_z`` and the attributes ``nz`` and ``depth``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import xarray as xr

from lemsim import fcc
from lemsim.params import LatticeParams

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

VOID, PARTICLE, MATRIX = 0, 1, 2
PHASE_NAMES = ("void", "particle", "matrix")
BOND_P, BOND_M, BOND_PM, BOND_PP = 0, 1, 2, 3
BOND_NAMES = ("p", "m", "pm", "pp")
#: The lattice variables run and fracture files keep (lemsim.run): what their readers use
#: (phases for the stress distributions and crack maps, particles for pair and grain
#: quantities), no geometry.
RUN_LATTICE_VARS = ("node_phase", "node_particle", "particle_x", "particle_y", "particle_z",
                    "particle_radius", "particle_source")  # fmt: skip

#: Nearest centres queried at first per node; refined where that cannot be exact.
K_FIRST = 8
#: The narrowest grain (equivalent diameter) a lattice resolves, in lattice spacings.
MIN_GRAIN_SPACINGS = 3.0
#: The lattice's ``grain_shape`` values: a packing's disks, or a grain map's grains.
GRAIN_SHAPES = ("disk", "image")


@dataclass(frozen=True)
class SampleParticles:
    """The particles of the sample, periodic images included.

    Attributes
    ----------
    x
        Centres, shape ``(n, D)`` (images may lie outside the sample).
    radius
        Radii.
    source
        Index of the packing particle each one is an image of.
    """

    x: np.ndarray
    radius: np.ndarray
    source: np.ndarray


@dataclass(frozen=True)
class Lattice:
    """A discretized sample (see the module docstring for the conventions).

    Attributes
    ----------
    nx, ny
        Nodes per row and number of rows (per layer, in 3D).
    spacing
        Lattice spacing ``a`` (the nearest-neighbour distance), in mean diameters.
    width, height
        The sample rectangle (height along the loading axis).
    node_x, node_y
        Node positions, every lattice node (void ones included).
    node_phase
        0 void, 1 particle, 2 matrix.
    node_particle
        Particle id of particle nodes (contact-zone nodes included), -1 otherwise.
    node_bridge
        ``(n_nodes, 2)``, the bridge ``(p, q)``, ``p < q``, of matrix nodes; -1 otherwise.
    node_d1, node_d2
        Distances of void candidates to the nearest and second-nearest particle surfaces;
        NaN for particle nodes.
    bond_i, bond_j
        Node indices of the bonds, ``bond_i < bond_j``.
    bond_class
        0 p, 1 m, 2 pm, 3 pp.
    particles
        The sample's particles.
    rho_m
        Matrix fraction obtained, ``n_matrix / n_nodes``.
    pore_fraction
        Void-candidate fraction, the largest possible ``rho_m``.
    n_contact_zone_nodes
        Pore nodes that joined their nearest particle in a contact zone (``contact_gap``).
    grain_shape
        ``"disk"`` (a packing's disks or spheres) or ``"image"`` (grains of any shape from
        a grain map: ``particles`` then holds their centroids and equivalent radii).
    nz, depth, node_z
        3D only: the number of layers, the depth of the box along y, and the node z (the
        loading axis); ``1``, ``0`` and None in 2D.
    """

    nx: int
    ny: int
    spacing: float
    width: float
    height: float
    node_x: np.ndarray
    node_y: np.ndarray
    node_phase: np.ndarray
    node_particle: np.ndarray
    node_bridge: np.ndarray
    node_d1: np.ndarray
    node_d2: np.ndarray
    bond_i: np.ndarray
    bond_j: np.ndarray
    bond_class: np.ndarray
    particles: SampleParticles
    rho_m: float
    pore_fraction: float
    n_contact_zone_nodes: int = 0
    grain_shape: str = "disk"
    nz: int = 1
    depth: float = 0.0
    node_z: np.ndarray | None = None

    @property
    def dimension(self) -> int:
        """2 or 3."""
        return 2 if self.node_z is None else 3

    @property
    def shape(self) -> tuple[int, ...]:
        """``(nx, ny)``, or ``(nx, ny, nz)`` in 3D."""
        return (self.nx, self.ny) if self.node_z is None else (self.nx, self.ny, self.nz)

    @property
    def size(self) -> tuple[float, ...]:
        """The sample's sides along x, y (and z): ``(W, H)`` or ``(W, D, H)``."""
        return ((self.width, self.height) if self.node_z is None
                else (self.width, self.depth, self.height))  # fmt: skip

    @property
    def positions(self) -> np.ndarray:
        """Node positions ``(n_nodes, D)``."""
        cols = (self.node_x, self.node_y) + (() if self.node_z is None else (self.node_z,))
        return np.column_stack(cols)


def sample_particles(
    x: np.ndarray, radius: np.ndarray, box: float, size: tuple[float, ...]
) -> SampleParticles:
    """Every periodic image of a particle that intersects the sample ``[0, size_a]``."""
    dim = x.shape[1]
    shifts = np.stack(np.meshgrid(*[(-1.0, 0.0, 1.0)] * dim, indexing="ij")[::-1], axis=-1)
    shifts = shifts.reshape(-1, dim) * box  # x fastest, as (sx, sy) for sy for sx
    centres = x[None, :, :] + shifts[:, None, :]  # (3^D, n, D)
    nearest = np.clip(centres, 0.0, np.asarray(size))
    gap = functools.reduce(np.hypot, np.moveaxis(centres - nearest, -1, 0))
    keep = gap < radius[None, :]
    image, src = np.nonzero(keep)
    order = np.lexsort((image, src))  # by source particle, then image
    image, src = image[order], src[order]
    return SampleParticles(x=centres[image, src], radius=radius[src], source=src)


def lattice_shape(size: tuple[float, ...], spacing: float) -> tuple[int, ...]:
    """The lattice's shape (module docstring) inside the sample of sides ``size``.

    ``size`` is ``(W, H)`` (triangular lattice) or ``(W, D, H)`` (FCC); no allocation.
    """
    if len(size) == 3:
        return fcc.shape(*size, spacing)
    width, height = size
    nx = int(math.floor(width / spacing - 0.5 + 1e-9)) + 1
    ny = int(math.floor(height / (spacing * math.sqrt(3.0) / 2.0) + 1e-9)) + 1
    return nx, ny


def node_positions(shape: tuple[int, ...], spacing: float) -> np.ndarray:
    """Positions ``(n, D)`` of the nodes of a lattice of ``shape``, in index order."""
    if len(shape) == 3:
        return fcc.positions(*shape, spacing)
    return _triangular_positions(*shape, spacing)


def cross_section(shape: tuple[int, ...], spacing: float, size: tuple[float, ...]) -> float:
    """The area across the loading axis that the platen force acts on (mean diameters²).

    2D: the sample width ``W`` (per unit thickness; a row of ``nx`` cells of width ``a``
    covers it to within ``a/2``). 3D: the cells' own cross-section ``nx ny 2 h^2`` (``h`` the
    FCC grid step ``a/sqrt(2)``), which the box's ``W D`` misses by up to a grid step on each
    side: 2-6 % at 6-8 nodes per diameter on a sample a few diameters wide.
    """
    if len(shape) == 2:
        return float(size[0])
    return shape[0] * shape[1] * 2.0 * fcc.grid_step(spacing) ** 2


def cell_volume(dimension: int, spacing: float) -> float:
    """Area (2D: ``sqrt(3)/2 a^2``) or volume (3D: ``a^3/sqrt(2)``) of a node's cell."""
    return math.sqrt(3.0) / 2.0 * spacing**2 if dimension == 2 else fcc.cell_volume(spacing)


def bond_weight(length: np.ndarray, spacing: float, dimension: int) -> np.ndarray | float:
    """Stiffness of each bond per unit class stiffness (1 in 2D; :func:`lemsim.fcc.bond_weight`)."""
    return 1.0 if dimension == 2 else fcc.bond_weight(length, spacing)


def bond_span(length: np.ndarray, spacing: float, dimension: int) -> np.ndarray | float:
    """Each bond's rest length in spacings: 1 in 2D; 1 or sqrt(2) exactly in 3D (FCC)."""
    return 1.0 if dimension == 2 else fcc.bond_span(length, spacing)


def _triangular_positions(nx: int, ny: int, spacing: float) -> np.ndarray:
    """Positions ``(nx ny, 2)`` of the lattice nodes, row by row (odd rows shifted by a/2)."""
    j, i = np.divmod(np.arange(nx * ny), nx)
    pos = np.empty((nx * ny, 2))
    pos[:, 0] = (i + 0.5 * (j % 2)) * spacing
    pos[:, 1] = j * spacing * math.sqrt(3.0) / 2.0
    return pos


def solid_bonds(shape: tuple[int, ...], phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bonds of a lattice: its neighbour pairs with no void end, sorted, ``i < j``."""
    bi, bj = lattice_bonds(shape)
    keep = (phase[bi] != VOID) & (phase[bj] != VOID)
    return bi[keep], bj[keep]


def bond_classes(
    phase: np.ndarray, particle: np.ndarray, bi: np.ndarray, bj: np.ndarray
) -> np.ndarray:
    """The class of each bond from its end nodes: p, m, pm or pp (docs/model.md §2)."""
    pi, pj = phase[bi], phase[bj]
    cls = np.full(bi.size, BOND_PM, dtype=np.int8)
    both_p = (pi == PARTICLE) & (pj == PARTICLE)
    cls[both_p & (particle[bi] == particle[bj])] = BOND_P
    cls[both_p & (particle[bi] != particle[bj])] = BOND_PP
    cls[(pi == MATRIX) & (pj == MATRIX)] = BOND_M
    return cls


def lattice_bonds(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """All neighbour pairs of the lattice of ``shape``, each once, ``i < j``, sorted."""
    if len(shape) == 3:
        return fcc.bonds(*shape)
    nx, ny = shape
    j, i = np.divmod(np.arange(nx * ny), nx)
    k = i + nx * j
    odd = (j % 2).astype(bool)
    up = j + 1 < ny
    pairs = [
        (k[i + 1 < nx], k[i + 1 < nx] + 1),  # right
        (k[up & (odd | (i >= 1))], (k + nx - 1 + odd)[up & (odd | (i >= 1))]),  # up-left
        (k[up & (~odd | (i + 1 < nx))], (k + nx + odd)[up & (~odd | (i + 1 < nx))]),  # up-right
    ]
    bi = np.concatenate([p[0] for p in pairs])
    bj = np.concatenate([p[1] for p in pairs])
    order = np.lexsort((bj, bi))
    return bi[order], bj[order]


def _nearest_surfaces(
    tree: cKDTree, radius: np.ndarray, pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Containing particle, and the two nearest surfaces, of every node.

    Returns ``(inside, particle, d1, d2, pair, nearest)``: ``particle`` is the containing
    disk with the nearest centre (-1 if none); ``d1 <= d2`` are the two smallest
    ``|x - c| - r``, ``pair`` their particles (sorted) and ``nearest`` the first. Queries
    ``K_FIRST`` centres, then doubles ``k`` for the nodes where a particle outside the
    queried set could still be nearer (exactness).
    """
    n = pos.shape[0]
    n_part = radius.shape[0]
    if n_part < 2:
        raise ValueError(f"the sample holds {n_part} particle(s); expected at least 2")
    r_max = float(radius.max())
    particle = np.full(n, -1, dtype=np.int64)
    d1 = np.empty(n)
    d2 = np.empty(n)
    pair = np.empty((n, 2), dtype=np.int64)
    nearest = np.empty(n, dtype=np.int64)
    todo = np.arange(n)
    k = min(K_FIRST, n_part)
    while todo.size:
        dist, idx = tree.query(pos[todo], k=k, workers=-1)
        surf = dist - radius[idx]
        inside = surf < 0.0
        has = inside.any(axis=1)
        rows = np.arange(todo.size)
        two = np.argsort(surf, axis=1, kind="stable")[:, :2]
        s2 = surf[rows, two[:, 1]]
        # A node inside a queried disk is settled (unqueried centres are farther); for
        # the others, every unqueried surface is at least dist[:, -1] - r_max away.
        exact = has | (s2 <= dist[:, -1] - r_max) | (k == n_part)
        sel = todo[exact]
        rows = rows[exact]
        particle[sel] = np.where(has[exact], idx[rows, np.argmax(inside[exact], axis=1)], -1)
        d1[sel] = surf[rows, two[exact, 0]]
        d2[sel] = s2[exact]
        p = idx[rows, two[exact, 0]]
        q = idx[rows, two[exact, 1]]
        nearest[sel] = p
        pair[sel, 0] = np.minimum(p, q)
        pair[sel, 1] = np.maximum(p, q)
        todo = todo[~exact]
        k = min(2 * k, n_part)
    return particle >= 0, particle, d1, d2, pair, nearest


def _sample_size(params: LatticeParams, full: tuple[float, ...], what: str) -> tuple[float, ...]:
    """The sample's sides: ``params.width``/(``depth``)/``height`` or the whole ``full``.

    ``full`` is ``(W, H)`` or ``(W, D, H)``. Raises ValueError naming the side that exceeds
    ``what`` (the box or the image).
    """
    names = ("width", "height") if len(full) == 2 else ("width", "depth", "height")
    size = tuple(side if getattr(params, name) is None else getattr(params, name)
                 for name, side in zip(names, full, strict=True))  # fmt: skip
    for name, value, side in zip(names, size, full, strict=True):
        if value > side * (1 + 1e-12):
            raise ValueError(f"{name}: expected at most {what} {side:g}, got {value}")
    return size


def build_lattice(x: np.ndarray, radius: np.ndarray, box: float, params: LatticeParams) -> Lattice:
    """Discretize a periodic packing's sample at matrix fraction ``rho_m``.

    Parameters
    ----------
    x, radius, box
        Packing centres ``(n, D)``, radii and periodic box side (mean diameters); disks
        (D = 2) give a triangular lattice, spheres (D = 3) an FCC one.
    params
        Resolution, matrix fraction and sample rectangle.

    Raises
    ------
    ValueError
        If ``rho_m`` exceeds the pore fraction of this sample at this resolution (the
        message gives the maximum), or the rectangle is larger than the box.
    """
    size = _sample_size(params, (box,) * x.shape[1], "the packing's box")
    spacing = 1.0 / params.nodes_per_diameter
    particles = sample_particles(x, radius, box, size)
    shape = lattice_shape(size, spacing)
    pos = node_positions(shape, spacing)
    from scipy.spatial import cKDTree  # not at import: the CLI's start-up would pay it

    tree = cKDTree(particles.x)
    surfaces = _nearest_surfaces(tree, particles.radius, pos)
    return _place(shape, spacing, size, pos, surfaces, particles, params)


def build_grain_lattice(
    label: np.ndarray,
    pixel: float,
    centroid: np.ndarray,
    diameter: np.ndarray,
    params: LatticeParams,
    on_edge: np.ndarray | None = None,
) -> Lattice:
    """Discretize a grain map (grains of any shape, :mod:`lemsim.grains`) at ``rho_m``.

    An image gives a triangular lattice, a volume an FCC one, as disks and spheres do.
    The same rule as :func:`build_lattice`: a node in a grain's pixel is a particle node,
    the pore nodes are ranked by their distance to the second-nearest grain surface
    (:func:`lemsim.grains.node_surfaces`), contact zones and bridges likewise. Particles are
    the grains (particle ``g - 1`` for label ``g``), with their centroids and equivalent
    radii as ``particles.x`` and ``particles.radius``; the lattice's ``grain_shape`` is
    ``"image"``.

    Parameters
    ----------
    label
        Grain map, 0 pore, grains 1..N: an image ``(rows, cols)`` or a volume ``(planes,
        rows, cols)`` (:mod:`lemsim.segment`'s conventions).
    pixel
        Pixel (voxel) side, mean diameters.
    centroid, diameter
        Grain centroids ``(N, D)`` and equivalent diameters, mean diameters.
    params
        Resolution, matrix fraction, contact zones; ``width``/``height`` (3D also
        ``depth``) cut the rectangle (box) from the image's bottom-left corner (None: the
        whole image).
    on_edge
        Grains cut by the image border, whose equivalent diameter does not measure their
        width; they are exempt from the narrow-grain check (None: none is).

    Raises
    ------
    ValueError
        If ``rho_m`` exceeds the pore fraction, the rectangle exceeds the image, or a grain
        is narrower than :data:`MIN_GRAIN_SPACINGS` lattice spacings.
    """
    from lemsim.grains import node_surfaces

    full = tuple(count * pixel for count in label.shape[::-1])  # (W, H) or (W, D, H)
    size = _sample_size(params, full, "the image's")
    spacing = 1.0 / params.nodes_per_diameter
    whole = np.ones(diameter.size, dtype=bool) if on_edge is None else ~on_edge.astype(bool)
    small = np.flatnonzero(whole & (diameter < MIN_GRAIN_SPACINGS * spacing))
    if small.size:
        g = small[np.argmin(diameter[small])]
        raise ValueError(
            f"nodes_per_diameter: {small.size} grain(s) narrower than {MIN_GRAIN_SPACINGS} "
            f"lattice spacings at nodes_per_diameter={params.nodes_per_diameter} (grain "
            f"{g + 1}: {diameter[g] / spacing:.2f} spacings); expected a lattice fine "
            f"enough (nodes_per_diameter >= "
            f"{math.ceil(MIN_GRAIN_SPACINGS / float(diameter[small].min()))}) or a larger "
            "min_grain_area in the segmentation"
        )
    shape = lattice_shape(size, spacing)
    pos = node_positions(shape, spacing)
    surfaces = node_surfaces(label, pixel, pos)
    particles = SampleParticles(x=centroid, radius=diameter / 2,
                                source=np.arange(diameter.size))  # fmt: skip
    return _place(shape, spacing, size, pos, surfaces, particles, params, grain_shape="image")


def _place(
    shape: tuple[int, ...],
    spacing: float,
    size: tuple[float, ...],
    pos: np.ndarray,
    surfaces: tuple,
    particles: SampleParticles,
    params: LatticeParams,
    grain_shape: str = "disk",
) -> Lattice:
    """Contact zones, matrix and bonds from the nodes' grains and surfaces (module)."""
    inside, particle, d1, d2, pair, nearest = surfaces
    n_nodes = pos.shape[0]
    # Contact zones: a pore node in a gap thinner than contact_gap joins its nearest grain.
    zone = ~inside & (d1 + d2 < params.contact_gap)
    inside = inside | zone
    particle = np.where(zone, nearest, particle)
    candidates = np.flatnonzero(~inside)
    pore_fraction = candidates.size / n_nodes
    if params.rho_m == "max":
        n_matrix = candidates.size
    else:
        n_matrix = int(round(params.rho_m * n_nodes))
        if n_matrix > candidates.size:
            zones = (f" outside the contact zones of contact_gap={params.contact_gap:g}"
                     if params.contact_gap else "")  # fmt: skip
            raise ValueError(
                f"rho_m: expected at most {pore_fraction:.6f} (the pore fraction{zones} of "
                f"this sample at nodes_per_diameter={params.nodes_per_diameter}; use 'max' "
                f"to fill every pore), got {params.rho_m}"
            )
    order = np.lexsort((candidates, d1[candidates], d2[candidates]))
    matrix = candidates[order[:n_matrix]]
    phase = np.full(n_nodes, VOID, dtype=np.int8)
    phase[inside] = PARTICLE
    phase[matrix] = MATRIX
    bridge = np.full((n_nodes, 2), -1, dtype=np.int64)
    bridge[matrix] = pair[matrix]
    d1 = np.where(inside, np.nan, d1)
    d2 = np.where(inside, np.nan, d2)

    bi, bj = solid_bonds(shape, phase)
    cls = bond_classes(phase, particle, bi, bj)
    three = len(shape) == 3
    return Lattice(
        nx=shape[0],
        ny=shape[1],
        spacing=spacing,
        width=size[0],
        height=size[-1],
        node_x=pos[:, 0],
        node_y=pos[:, 1],
        node_phase=phase,
        node_particle=particle,
        node_bridge=bridge,
        node_d1=d1,
        node_d2=d2,
        bond_i=bi,
        bond_j=bj,
        bond_class=cls,
        particles=particles,
        rho_m=n_matrix / n_nodes,
        pore_fraction=pore_fraction,
        n_contact_zone_nodes=int(zone.sum()),
        grain_shape=grain_shape,
        nz=shape[2] if three else 1,
        depth=size[1] if three else 0.0,
        node_z=pos[:, 2] if three else None,
    )


def contact_ends(
    node_particle: np.ndarray, bond_i: np.ndarray, bond_j: np.ndarray, pp: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The particles at the i and j ends of the contact (``pp``) bonds selected by ``pp``."""
    return node_particle[bond_i[pp]], node_particle[bond_j[pp]]


def interface_ends(
    node_phase: np.ndarray,
    node_particle: np.ndarray,
    node_bridge: np.ndarray,
    bond_i: np.ndarray,
    bond_j: np.ndarray,
    pm: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode the interface (``pm``) bonds selected by ``pm``.

    Returns
    -------
    i_is_matrix : numpy.ndarray of bool
        Whether the bond's i end is its matrix node (else the j end is).
    owner : numpy.ndarray of int
        The particle of the bond's particle node.
    label : numpy.ndarray of int, shape (m, 2)
        The bridge ``(p, q)``, ``p < q``, of the bond's matrix node.
    """
    i_is_matrix = node_phase[bond_i[pm]] == MATRIX
    m_node = np.where(i_is_matrix, bond_i[pm], bond_j[pm])
    owner = node_particle[np.where(i_is_matrix, bond_j[pm], bond_i[pm])]
    return i_is_matrix, owner, node_bridge[m_node]


def pair_counts(lattice: Lattice) -> tuple[int, int, int]:
    """Particle pairs joined by ``pp`` bonds, pairs with a bridge, and ``pp`` pairs without.

    A contact pair without a bridge carries no tension under the unilateral contact law;
    their count tells whether ``rho_m`` is large enough to cement every contact.
    """
    n = lattice.particles.radius.size
    pp = lattice.bond_class == BOND_PP
    a, b = contact_ends(lattice.node_particle, lattice.bond_i, lattice.bond_j, pp)
    contact = np.unique(np.minimum(a, b) * n + np.maximum(a, b))
    bridge = lattice.node_bridge[lattice.node_phase == MATRIX]
    bridged = np.unique(bridge[:, 0] * n + bridge[:, 1])
    return contact.size, bridged.size, int(np.setdiff1d(contact, bridged).size)


def to_dataset(lattice: Lattice, params: LatticeParams) -> xr.Dataset:
    """The lattice as the ``lattice`` file of the data contract (:mod:`lemsim.contract`)."""
    # The contract imports this module's names: its declarations are imported here.
    from lemsim.contract import LATTICE_VARS, layout

    ds = xr.Dataset(
        layout(
            LATTICE_VARS,
            {
                "node_x": lattice.node_x,
                "node_y": lattice.node_y,
                "node_phase": lattice.node_phase,
                "node_particle": lattice.node_particle,
                "node_bridge": lattice.node_bridge,
                "node_d2": lattice.node_d2,
                "bond_i": lattice.bond_i,
                "bond_j": lattice.bond_j,
                "bond_class": lattice.bond_class,
                "particle_x": lattice.particles.x[:, 0],
                "particle_y": lattice.particles.x[:, 1],
                "particle_radius": lattice.particles.radius,
                "particle_source": lattice.particles.source,
                **({} if lattice.node_z is None else {"node_z": lattice.node_z,
                                                      "particle_z": lattice.particles.x[:, 2]}),
            },
        )
    )  # fmt: skip
    ds.attrs.update(
        {
            "spacing": lattice.spacing,
            "nodes_per_diameter": params.nodes_per_diameter,
            "rho_m": lattice.rho_m,
            "rho_m_requested": str(params.rho_m),
            "contact_gap": float(params.contact_gap),
            "grain_shape": lattice.grain_shape,
            "n_contact_zone_nodes": int(lattice.n_contact_zone_nodes),
            "pore_fraction": lattice.pore_fraction,
            "width": lattice.width,
            "height": lattice.height,
            "nx": lattice.nx,
            "ny": lattice.ny,
            **({} if lattice.node_z is None else {"nz": lattice.nz, "depth": lattice.depth,
                                                  "dimension": 3}),
            "n_nodes": lattice.node_x.size,
            "n_particles": lattice.particles.radius.size,
            **{f"n_bonds_{name}": int(np.sum(lattice.bond_class == c))
               for c, name in enumerate(BOND_NAMES)},
            **dict(zip(("n_contact_pairs", "n_bridged_pairs", "n_contact_pairs_unbridged"),
                       pair_counts(lattice), strict=True)),
        }
    )  # fmt: skip
    return ds


def from_dataset(ds: xr.Dataset) -> Lattice:
    """The :class:`Lattice` held by a ``lattice`` dataset (the inverse of :func:`to_dataset`).

    ``node_d1`` is not stored in files; it comes back as NaN.
    """
    three = "node_z" in ds
    particles = SampleParticles(
        x=np.column_stack([ds[f"particle_{a}"].values for a in ("xyz" if three else "xy")]),
        radius=ds["particle_radius"].values,
        source=ds["particle_source"].values.astype(np.int64)
        if "particle_source" in ds
        else np.arange(ds.sizes["particle"]),
    )
    n = ds.sizes["node"]
    return Lattice(
        nx=int(ds.attrs["nx"]),
        ny=int(ds.attrs["ny"]),
        spacing=float(ds.attrs["spacing"]),
        width=float(ds.attrs["width"]),
        height=float(ds.attrs["height"]),
        node_x=ds["node_x"].values,
        node_y=ds["node_y"].values,
        node_phase=ds["node_phase"].values.astype(np.int8),
        node_particle=ds["node_particle"].values.astype(np.int64),
        node_bridge=ds["node_bridge"].values.astype(np.int64),
        # Read-only NaN views take no memory (nothing downstream of a file writes them).
        node_d1=np.broadcast_to(np.float64(np.nan), (n,)),
        node_d2=ds["node_d2"].values
        if "node_d2" in ds
        else np.broadcast_to(np.float64(np.nan), (n,)),
        # As stored (int32 in lemsim's files): indices only, never in products.
        bond_i=ds["bond_i"].values,
        bond_j=ds["bond_j"].values,
        bond_class=ds["bond_class"].values.astype(np.int8),
        particles=particles,
        rho_m=float(ds.attrs["rho_m"]),
        pore_fraction=float(ds.attrs.get("pore_fraction", np.nan)),
        n_contact_zone_nodes=int(ds.attrs.get("n_contact_zone_nodes", 0)),
        grain_shape=str(ds.attrs.get("grain_shape", "disk")),
        nz=int(ds.attrs["nz"]) if three else 1,
        depth=float(ds.attrs["depth"]) if three else 0.0,
        node_z=ds["node_z"].values if three else None,
    )


#: Global attributes of an input file that describe that file, not the run.
_PROVENANCE = ("Conventions", "title", "source", "history", "lemsim_kind")


def lattice_base(lattice_ds: xr.Dataset) -> xr.Dataset:
    """The lattice's variables and parameters that a run or fracture file starts from.

    Only :data:`RUN_LATTICE_VARS` (node phases and particles), no geometry: :func:`geometry_of`
    rebuilds it. The lattice file's own provenance is dropped and its
    input (the packing) kept as ``packing_file`` and ``packing_sha256``.
    """
    ds = lattice_ds[[name for name in RUN_LATTICE_VARS if name in lattice_ds]]
    ds.attrs = {k: v for k, v in lattice_ds.attrs.items() if k not in _PROVENANCE}
    for key in ("input_file", "input_sha256"):
        if key in ds.attrs:
            ds.attrs["packing_" + key.removeprefix("input_")] = ds.attrs.pop(key)
    return ds


def dimension_of(ds: xr.Dataset) -> int:
    """2 or 3: the ``dimension`` attribute of a packing, lattice, run or fracture file.

    2D files written before 3D existed lack it. The data contract checks it against the
    file's variables (a 3D file holds ``z``, or ``particle_z``, and ``nz``).
    """
    return int(ds.attrs.get("dimension", 2))


def shape_of(ds: xr.Dataset) -> tuple[int, ...]:
    """The lattice shape ``(nx, ny)`` or ``(nx, ny, nz)`` of a lattice, run or fracture file."""
    names = ("nx", "ny", "nz") if "nz" in ds.attrs else ("nx", "ny")
    return tuple(int(ds.attrs[name]) for name in names)


def geometry_of(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Node positions ``(n, D)``, bond ends ``i``, ``j`` and bond classes of a run or fracture file.

    Rebuilt from the attributes ``nx``, ``ny`` (``nz``), ``spacing`` and the node phases and
    particles, exactly as :func:`build_lattice` made them: the lattice's neighbour pairs with
    no void end (:func:`solid_bonds`), classed by their end nodes (:func:`bond_classes`).
    """
    shape, spacing = shape_of(ds), float(ds.attrs["spacing"])
    phase, particle = ds["node_phase"].values, ds["node_particle"].values
    bi, bj = solid_bonds(shape, phase)
    return node_positions(shape, spacing), bi, bj, bond_classes(phase, particle, bi, bj)
