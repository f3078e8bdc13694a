"""Nonlocal averaging of bond forces over a critical distance (the fracture criterion).

A local bond criterion (a bond breaks when its own force reaches its threshold) is not
objective where stresses concentrate: at a bridge's edge, a contact zone's rim or a crack
tip the largest bond force grows without limit as the lattice is refined, so strength and
the strain at the peak fall with the spacing. lemsim's remedy is a nonlocal criterion: a
bond breaks when the force *averaged over a disk of radius* ``l`` (the critical distance,
a material length in mean diameters) reaches its threshold. The average runs over the bonds
of the same class (p, m, pm, pp) and the same one of the lattice's three orientations, so
that it is the phase's own directional stress, smoothed over ``l``:

    n̄_b = Σ_c w(‖x_b − x_c‖) v_c / Σ_c w(‖x_b − x_c‖),   c of b's class and orientation,

with the bell-shaped weight ``w(r) = (1 − r²/l²)²`` for ``r < l`` (Bažant & Jirásek
2002), ``x`` the bond midpoints. Which bonds count, and with what, is
``FractureParams.average_over``:

``"intact"`` (the default)
    the intact bonds with their forces, ``v_c = n_c``: the theory of critical distances
    (Taylor, *The Theory of Critical Distances*, 2007; the "area method") on the material
    that is left;
``"all"``
    every bond, a broken one with the force it would carry intact at its current
    elongation, ``v_c = k_c d_c`` (``min(k_c d_c, 0)`` for a unilateral contact): within a
    class every bond has one stiffness, so ``n̄ = k ē``, the phase's strain averaged over
    ``l``, as in the nonlocal damage model (Pijaudier-Cabot & Bažant 1987). A crack's
    opening keeps loading the bonds around it, so damage gathers in a band about ``l``
    wide.

docs/model.md, "Objective fracture", has what each does under refinement. ``n̄`` is linear
in the elongations, so the event-driven loop of :mod:`lemsim.fracture` stays exact. Bonds
of one orientation have midpoints a spacing ``a`` apart at the closest, so ``l <= a``
leaves each bond alone: the local criterion.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from lemsim.lattice import Lattice
from lemsim.solver import bond_geometry


def bond_orientation(lattice: Lattice) -> np.ndarray:
    """Which of the triangular lattice's three bond directions (0°, 60°, 120°) each bond has."""
    _, e = bond_geometry(lattice)
    angle = np.mod(np.arctan2(e[:, 1], e[:, 0]), np.pi)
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


def averaged(
    weights: sp.csr_matrix, value: np.ndarray, counted: np.ndarray | None = None
) -> np.ndarray:
    """The weighted mean of ``value`` over each bond's neighbours within the distance.

    Parameters
    ----------
    weights
        :func:`averaging_weights`.
    value
        What each bond counts with (forces, tension positive).
    counted
        The bonds that enter the means (``"intact"``: the intact ones); None for all. A
        bond not counted gets 0.

    Returns
    -------
    numpy.ndarray
        ``n̄``, in the units of ``value``.
    """
    if counted is None:
        return (weights @ value) / (weights @ np.ones(value.size))
    alive = counted.astype(float)
    total = weights @ alive
    mean = weights @ (value * alive)
    return np.divide(mean, total, out=np.zeros_like(mean), where=counted & (total > 0))
