"""Node stresses (Moreau) and the macroscopic stress of a solved lattice (MODEL.md §5).

``sigma^i_ab = (1/V) sum_j r^ij_a f^ij_b`` with ``r^ij = (x_j - x_i)/2`` and
``f^ij = N_ij e_ij`` the force of bond ij on node i, ``V = sqrt(3)/2 a^2`` the hexagonal
cell area. Tension positive. Each bond adds ``(l/2) N e (x) e / V`` to both of its nodes, so
``sigma^i`` is symmetric and ``sum_i V sigma^i`` is the bond virial ``sum l N e (x) e``.
"""

from __future__ import annotations

import math

import numpy as np

from lemsim.lattice import BOND_P, BOND_PM, BOND_PP, MATRIX, PARTICLE

#: Node classes for the stress distributions.
NODE_CLASSES = ("void", "particle_interior", "particle_contact_zone", "matrix")


def cell_area(spacing: float) -> float:
    """Area of a node's hexagonal cell, ``sqrt(3)/2 a^2``."""
    return math.sqrt(3.0) / 2.0 * spacing**2


def node_stress(
    n_nodes: int,
    bond_i: np.ndarray,
    bond_j: np.ndarray,
    length: np.ndarray,
    e: np.ndarray,
    force: np.ndarray,
    spacing: float,
) -> np.ndarray:
    """Moreau stress of every node, shape ``(n_nodes, 3)``: ``xx, yy, xy``."""
    w = 0.5 * length * force / cell_area(spacing)
    comps = (e[:, 0] * e[:, 0], e[:, 1] * e[:, 1], e[:, 0] * e[:, 1])
    out = np.empty((n_nodes, 3))
    for c, ee in enumerate(comps):
        out[:, c] = np.bincount(bond_i, w * ee, minlength=n_nodes) + np.bincount(
            bond_j, w * ee, minlength=n_nodes
        )
    return out


def bond_virial(length: np.ndarray, e: np.ndarray, force: np.ndarray) -> np.ndarray:
    """``sum_bonds l N e (x) e`` as ``(xx, yy, xy)``."""
    return np.array(
        [
            np.sum(length * force * e[:, 0] ** 2),
            np.sum(length * force * e[:, 1] ** 2),
            np.sum(length * force * e[:, 0] * e[:, 1]),
        ]
    )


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
