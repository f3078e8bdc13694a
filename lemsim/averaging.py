"""Nonlocal averaging of bond forces over a critical distance (the fracture criterion).

A local bond criterion (a bond breaks when its own force reaches its threshold) is not
objective where stresses concentrate: at a bridge's edge, a contact zone's rim or a crack
tip the largest bond force grows without limit as the lattice is refined, so strength and
the strain at the peak fall with the spacing. lemsim's remedy is the criterion of the
theory of critical distances (Taylor, *The Theory of Critical Distances*, 2007; the
"area method"): a bond breaks when the force *averaged over a disk of radius* ``l`` (the
critical distance, a material length in mean diameters) reaches its threshold. The average
runs over the intact bonds of the same class (p, m, pm, pp) and the same one of the
lattice's three orientations, so that it is the phase's own directional stress, smoothed
over ``l``:

    n̄_b = Σ_c w(|x_b − x_c|) n_c / Σ_c w(|x_b − x_c|),   c intact, same class and orientation,

with the bell-shaped weight ``w(r) = (1 − r²/l²)²`` for ``r < l`` (Bažant & Jirásek 2002),
``x`` the bond midpoints. ``n̄`` is linear in the bond forces, so the event-driven loop of
:mod:`lemsim.fracture` stays exact. Bonds of one orientation have midpoints a spacing
``a`` apart at the closest, so ``l <= a`` leaves each bond alone: the local criterion.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from lemsim.lattice import Lattice


def bond_orientation(lattice: Lattice) -> np.ndarray:
    """Which of the triangular lattice's three bond directions (0°, 60°, 120°) each bond has."""
    dx = lattice.node_x[lattice.bond_j] - lattice.node_x[lattice.bond_i]
    dy = lattice.node_y[lattice.bond_j] - lattice.node_y[lattice.bond_i]
    angle = np.mod(np.arctan2(dy, dx), np.pi)
    return (np.rint(angle / (np.pi / 3)).astype(np.int64)) % 3


def averaging_weights(lattice: Lattice, radius: float) -> sp.csr_matrix:
    """The weights ``w(|x_b - x_c|)`` between bonds of one class and orientation.

    Parameters
    ----------
    lattice
        The discretized sample.
    radius
        The critical distance ``l``, in mean diameters, >= 0.

    Returns
    -------
    scipy.sparse.csr_matrix
        Symmetric ``(n_bonds, n_bonds)``, ones on the diagonal; the identity for
        ``radius <= spacing``.
    """
    n = lattice.bond_i.size
    if radius <= lattice.spacing:
        return sp.identity(n, format="csr")
    mid = np.column_stack([
        0.5 * (lattice.node_x[lattice.bond_i] + lattice.node_x[lattice.bond_j]),
        0.5 * (lattice.node_y[lattice.bond_i] + lattice.node_y[lattice.bond_j]),
    ])  # fmt: skip
    group = lattice.bond_class.astype(np.int64) * 3 + bond_orientation(lattice)
    rows, cols, vals = [np.arange(n)], [np.arange(n)], [np.ones(n)]
    for g in np.unique(group):
        members = np.flatnonzero(group == g)
        pairs = cKDTree(mid[members]).query_pairs(radius, output_type="ndarray")
        i, j = members[pairs[:, 0]], members[pairs[:, 1]]
        w = np.clip(1.0 - ((mid[i] - mid[j]) ** 2).sum(axis=1) / radius**2, 0.0, None) ** 2
        rows += [i, j]
        cols += [j, i]
        vals += [w, w]
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def averaged(weights: sp.csr_matrix, force: np.ndarray, intact: np.ndarray) -> np.ndarray:
    """Bond forces averaged over the intact bonds within the critical distance.

    Parameters
    ----------
    weights
        :func:`averaging_weights`.
    force
        Bond forces (tension positive).
    intact
        Bonds not broken; a broken bond's average is 0.

    Returns
    -------
    numpy.ndarray
        ``n̄``, in the units of ``force``.
    """
    alive = intact.astype(float)
    total = weights @ alive
    mean = weights @ (force * alive)
    return np.divide(mean, total, out=np.zeros_like(mean), where=intact & (total > 0))
