"""Node stresses (Moreau), grain stresses and a lattice's macroscopic stress (docs/model.md §5).

``sigma^i_ab = (1/V) sum_j r^ij_a f^ij_b`` with ``r^ij = (x_j - x_i)/2`` and
``f^ij = N_ij e_ij`` the force of bond ij on node i, ``V`` the node's cell (the hexagon
``sqrt(3)/2 a^2`` in 2D, the rhombic dodecahedron ``a^3/sqrt(2)`` in 3D:
:func:`lemsim.lattice.cell_volume`). Tension positive. Each bond adds ``(l/2) N e (x) e /
V`` to both of its nodes, so ``sigma^i`` is symmetric and ``sum_i V sigma^i`` is the bond
virial ``sum l N e (x) e``.

Components are stored in the order of :func:`components`: ``xx, yy, xy`` in 2D and ``xx,
yy, zz, yz, xz, xy`` (Voigt) in 3D. The axial component (along the loading axis: ``yy`` in
2D, ``zz`` in 3D) is component ``D - 1`` in both.

A grain's stress is the volume average of its nodes', ``sigma^p = sum_{i in p} V sigma^i /
A_p`` with ``A_p = n_p V``; the matrix's likewise. Since every solid node is in one grain or
the matrix, ``sum_p A_p sigma^p + A_m sigma^m`` is the sample's bond virial, which
equilibrium makes ``F_top L`` for the axial component (the sum rule the tests check).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lemsim.lattice import BOND_P, BOND_PM, BOND_PP, MATRIX, PARTICLE, cell_volume


@dataclass(frozen=True)
class GrainStress:
    """Area-averaged stresses of the grains and of the matrix (module docstring).

    Attributes
    ----------
    area
        ``A_p = n_p V`` per grain, mean diameters squared (cubed in 3D; 0 for a grain with
        no node: a sliver of a periodic image at the sample's edge).
    sigma
        ``(n_grains, C)``: the components of :func:`components`, tension positive, k_m per
        mean diameter (0 where the area is 0).
    principal
        ``(n_grains, D)``: the principal values, largest first.
    load_share
        ``A_p sigma^p_axial / sum_i V sigma^i_axial``: the grain's part of the sample's
        axial virial (with the matrix's, they sum to 1).
    matrix_area, matrix_sigma, matrix_load_share
        The same for the matrix as one phase.
    """

    area: np.ndarray
    sigma: np.ndarray
    principal: np.ndarray
    load_share: np.ndarray
    matrix_area: float
    matrix_sigma: np.ndarray
    matrix_load_share: float


#: Node classes for the stress distributions.
NODE_CLASSES = ("void", "particle_interior", "particle_contact_zone", "matrix")


def components(dimension: int) -> tuple[tuple[int, int], ...]:
    """The stored stress components ``(a, b)``: xx, yy, xy (2D); xx, yy, zz, yz, xz, xy (3D)."""
    if dimension == 2:
        return ((0, 0), (1, 1), (0, 1))
    return ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))


def component_names(dimension: int) -> tuple[str, ...]:
    """``("xx", "yy", "xy")`` or ``("xx", "yy", "zz", "yz", "xz", "xy")``."""
    return tuple("xyz"[a] + "xyz"[b] for a, b in components(dimension))


def axial(dimension: int) -> str:
    """The stress component along the loading axis, the last: ``"yy"`` (2D), ``"zz"`` (3D).

    The files name the axial quantities after it (``macro_stress_yy``, ``pdf_sigma_zz``).
    """
    return ("yy", "zz")[dimension - 2]


def on_axis(name: str, axis: str) -> str:
    """A file name declared on the 2D axis (``"sigma_yy_width"``) named on ``axis`` instead."""
    return name.replace("_yy", f"_{axis}")


def node_stress(
    n_nodes: int,
    bond_i: np.ndarray,
    bond_j: np.ndarray,
    length: np.ndarray,
    e: np.ndarray,
    force: np.ndarray,
    spacing: float,
) -> np.ndarray:
    """Moreau stress of every node, shape ``(n_nodes, C)`` (:func:`components`)."""
    dim = e.shape[1]
    w = 0.5 * length * force / cell_volume(dim, spacing)
    comps = components(dim)
    out = np.empty((n_nodes, len(comps)))
    for c, (a, b) in enumerate(comps):
        ee = e[:, a] * e[:, b]
        out[:, c] = np.bincount(bond_i, w * ee, minlength=n_nodes) + np.bincount(
            bond_j, w * ee, minlength=n_nodes
        )
    return out


def bond_virial(length: np.ndarray, e: np.ndarray, force: np.ndarray) -> np.ndarray:
    """``sum_bonds l N e (x) e``, the components of :func:`components`."""
    return np.array([np.sum(length * force * e[:, a] * e[:, b])
                     for a, b in components(e.shape[1])])  # fmt: skip


def node_classes(
    node_phase: np.ndarray, bond_i: np.ndarray, bond_j: np.ndarray, bond_class: np.ndarray
) -> np.ndarray:
    """0 void, 1 particle interior, 2 particle contact zone, 3 matrix.

    The contact zone is the particle nodes on a ``pp`` or ``pm`` bond and their particle
    neighbours (within one spacing of such a bond).
    """
    n = node_phase.size
    cls = np.zeros(n, dtype=np.int8)
    cls[node_phase == PARTICLE] = 1
    cls[node_phase == MATRIX] = 3
    edge = np.zeros(n, dtype=bool)
    inter = (bond_class == BOND_PP) | (bond_class == BOND_PM)
    edge[bond_i[inter]] = True
    edge[bond_j[inter]] = True
    zone = edge.copy()
    p = bond_class == BOND_P
    zone[bond_i[p][edge[bond_j[p]]]] = True
    zone[bond_j[p][edge[bond_i[p]]]] = True
    cls[zone & (node_phase == PARTICLE)] = 2
    return cls


def principal_values(sigma: np.ndarray) -> np.ndarray:
    """Principal values ``(n, D)``, largest first, of stresses ``(n, C)`` (:func:`components`)."""
    if sigma.shape[1] == 3:
        mean = 0.5 * (sigma[:, 0] + sigma[:, 1])
        radius = np.hypot(0.5 * (sigma[:, 0] - sigma[:, 1]), sigma[:, 2])
        return np.column_stack([mean + radius, mean - radius])
    return np.linalg.eigvalsh(tensor(sigma))[:, ::-1]


def tensor(sigma: np.ndarray) -> np.ndarray:
    """The symmetric tensors ``(n, D, D)`` of stresses stored as ``(n, C)`` (:func:`components`)."""
    dim = {3: 2, 6: 3}[sigma.shape[1]]
    full = np.empty((sigma.shape[0], dim, dim))
    for c, (a, b) in enumerate(components(dim)):
        full[:, a, b] = full[:, b, a] = sigma[:, c]
    return full


def grain_stress(
    node_phase: np.ndarray,
    node_particle: np.ndarray,
    sigma: np.ndarray,
    n_grains: int,
    spacing: float,
) -> GrainStress:
    """Grain and matrix stresses from the node stresses (module docstring)."""
    n_comp = sigma.shape[1]
    dim = {3: 2, 6: 3}[n_comp]
    axial = dim - 1
    v = cell_volume(dim, spacing)
    is_p = node_phase == PARTICLE
    owner = node_particle[is_p]
    count = np.bincount(owner, minlength=n_grains).astype(float)
    total = np.column_stack([np.bincount(owner, sigma[is_p, c], minlength=n_grains)
                             for c in range(n_comp)])  # fmt: skip
    mean = np.divide(total, count[:, None], out=np.zeros_like(total), where=count[:, None] > 0)
    is_m = node_phase == MATRIX
    n_m = int(is_m.sum())
    m_sigma = sigma[is_m].mean(axis=0) if n_m else np.zeros(n_comp)
    virial = float(sigma[:, axial].sum()) * v
    share = total[:, axial] * v / virial if virial != 0 else np.zeros(n_grains)
    m_share = float(sigma[is_m, axial].sum()) * v / virial if virial != 0 else 0.0
    return GrainStress(
        area=count * v,
        sigma=mean,
        principal=principal_values(mean),
        load_share=share,
        matrix_area=n_m * v,
        matrix_sigma=m_sigma,
        matrix_load_share=m_share,
    )
