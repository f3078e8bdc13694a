"""The 3D lattice: face-centred cubic nodes, nearest and second-neighbour bonds.

docs/model.md, "Three dimensions". The nodes are the sites ``(i, j, k)`` of a simple cubic
grid of step ``h = a / sqrt(2)`` with ``i + j + k`` even, at ``(i h, j h, k h)``: an FCC
lattice of nearest-neighbour distance ``a`` (cube edge ``2 h``), each node owning a Voronoi
cell (a rhombic dodecahedron) of volume ``a^3 / sqrt(2)``. The box is ``[0, W] x [0, D] x
[0, H]`` (x width, y depth, z height: the loading axis is z). A row ``(j, k)`` holds the
``nx`` nodes ``i = 2 m + (j + k) mod 2``, ``m = 0 .. nx - 1``, so that node ``(m, j, k)``
has index ``m + nx (j + ny k)`` and the layers ``k`` of ``nx ny`` nodes are planes of
constant z, the first and last of which the platens hold.

Bonds join each node to its 12 nearest neighbours (length ``a``, along the ``<110>``
directions) and to its 6 second neighbours (length ``sqrt(2) a``, along the cube axes),
each bond once. Nearest neighbours alone are not isotropic (``C11 = 2 C12``); second
neighbours at a quarter of the stiffness make the lattice isotropic with Poisson's ratio
1/4 (:func:`affine_moduli`).
"""

from __future__ import annotations

import math

import numpy as np

#: Sites offsets ``(di, dj, dk)`` on the simple cubic grid of the bonds that lead to a
#: higher node index: six nearest neighbours, then three second neighbours.
NEAREST = ((-1, 0, 1), (1, 0, 1), (0, -1, 1), (0, 1, 1), (-1, 1, 0), (1, 1, 0))
SECOND = ((0, 0, 2), (0, 2, 0), (2, 0, 0))
#: Stiffness of a second-neighbour bond over a nearest-neighbour one of the same class.
SECOND_STIFFNESS = 0.25


def grid_step(spacing: float) -> float:
    """The simple cubic step ``h = a / sqrt(2)`` of the FCC sites."""
    return spacing / math.sqrt(2.0)


def cell_volume(spacing: float) -> float:
    """Volume of a node's Voronoi cell, ``a^3 / sqrt(2)``."""
    return spacing**3 / math.sqrt(2.0)


def shape(width: float, depth: float, height: float, spacing: float) -> tuple[int, int, int]:
    """Nodes per row ``nx``, rows per layer ``ny`` and layers ``nz`` inside the box."""
    h = grid_step(spacing)
    nx = int(math.floor(width / (2.0 * h) - 0.5 + 1e-9)) + 1
    return nx, int(math.floor(depth / h + 1e-9)) + 1, int(math.floor(height / h + 1e-9)) + 1


def sites(nx: int, ny: int, nz: int) -> np.ndarray:
    """Integer sites ``(i, j, k)`` of the nodes, shape ``(nx ny nz, 3)``, in index order."""
    k, rest = np.divmod(np.arange(nx * ny * nz), nx * ny)
    j, m = np.divmod(rest, nx)
    return np.column_stack([2 * m + (j + k) % 2, j, k])


def positions(nx: int, ny: int, nz: int, spacing: float) -> np.ndarray:
    """Node positions ``(nx ny nz, 3)`` (module docstring)."""
    return sites(nx, ny, nz) * grid_step(spacing)


def bonds(nx: int, ny: int, nz: int) -> tuple[np.ndarray, np.ndarray]:
    """Nearest and second-neighbour pairs, each once, ``i < j``, sorted by ``(i, j)``."""
    site = sites(nx, ny, nz)
    index = np.arange(site.shape[0])
    bi, bj = [], []
    for di, dj, dk in NEAREST + SECOND:
        i, j, k = site[:, 0] + di, site[:, 1] + dj, site[:, 2] + dk
        m = (i - (j + k) % 2) // 2
        ok = (j >= 0) & (j < ny) & (k < nz) & (m >= 0) & (m < nx) & (i >= 0)
        bi.append(index[ok])
        bj.append((m + nx * (j + ny * k))[ok])
    bi, bj = np.concatenate(bi), np.concatenate(bj)
    order = np.lexsort((bj, bi))
    return bi[order], bj[order]


def bond_weight(length: np.ndarray, spacing: float) -> np.ndarray:
    """Stiffness of each bond per unit class stiffness: ``a`` (nearest), ``a / 4`` (second).

    The factor ``a`` (in mean diameters) keeps the lattice's moduli independent of the
    resolution: a bond's stiffness is its class stiffness times the length of lattice it
    stands for, as the 2D lattice's is per unit thickness.
    """
    second = length > 1.2 * spacing
    return np.where(second, SECOND_STIFFNESS * spacing, spacing)


def bond_span(length: np.ndarray, spacing: float) -> np.ndarray:
    """Each bond's rest length in spacings, exactly: 1 (nearest) or sqrt(2) (second)."""
    return np.where(length > 1.2 * spacing, math.sqrt(2.0), 1.0)


def affine_moduli(spacing: float, second: float = SECOND_STIFFNESS) -> np.ndarray:
    """Voigt elastic constants ``(6, 6)`` of the infinite lattice under an affine strain.

    ``C_abcd = (1 / V) sum_b k_b l_b^2 n_a n_b n_c n_d`` over the bonds of one node (each
    once), with ``k = a`` for nearest and ``second * a`` for second neighbours (unit class
    stiffness) and ``V`` the cell volume: a central-force lattice with every node a centre
    of symmetry deforms affinely, so these are its exact moduli. Voigt order xx, yy, zz,
    yz, xz, xy.
    """
    h = grid_step(spacing)
    offsets = np.array(NEAREST + SECOND, dtype=float) * h
    length = np.linalg.norm(offsets, axis=1)
    n = offsets / length[:, None]
    k = np.where(length > 1.2 * spacing, second * spacing, spacing)
    voigt = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
    c = np.empty((6, 6))
    for p, (a, b) in enumerate(voigt):
        for q, (cc, d) in enumerate(voigt):
            c[p, q] = np.sum(k * length**2 * n[:, a] * n[:, b] * n[:, cc] * n[:, d])
    return c / cell_volume(spacing)
