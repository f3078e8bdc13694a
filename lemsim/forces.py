"""Inter-particle forces from the lattice: the stress carried by each bridge (docs/model.md §6).

The force that particle q exerts on particle p is the vector sum of the forces, on p's
nodes, of every bond from a node of p to a node of q (a ``pp`` contact bond) or to a matrix
node labelled (p, q) (their bridge). The pair's force is the mean of the (p, q) reading and
minus the (q, p) reading; their sum (zero for a bridge in equilibrium that touches no third
particle) is kept as a quality figure. With ``n`` the pair's normal and ``t`` the normal
turned by +90 degrees: ``f_n = -F . n`` (compression positive), ``f_t = F . t``. In 3D the
tangential force has no sign: ``f_t = |F - (F . n) n|``.

The normal of two disks is their line of centres, ``n = (c_q - c_p)/|c_q - c_p|``. Grains
of any shape (a grain map's) take it from the contact geometry instead: perpendicular to the
contact line (3D: plane) of p's and q's nodes on the pair's bonds (contact and bridge
bonds), the minor axis of their covariance, oriented from p to q, where it is within 45
degrees of the p-to-q direction of the two sides' mean nodes, and that direction otherwise
(a short or wrapped bridge) (:func:`_interface_normals`). On disks this reproduces the line
of centres to a median 1.8 degrees at 20 nodes per diameter (4.6 at 10;
tests/test_grains.py). A pair whose bonds touch one grain only falls back to the centres.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from lemsim.lattice import BOND_PM, BOND_PP, contact_ends, interface_ends

#: The contact line's normal is kept where it is within 45 degrees of the p-to-q direction.
MIN_COS_ACROSS = np.sqrt(0.5)


@dataclass(frozen=True)
class ContactForces:
    """Forces between the particle pairs joined by contact bonds or a bridge.

    Attributes
    ----------
    p, q
        Particle ids, ``p < q``.
    force
        Force of q on p, shape ``(n, D)``, mean of the two readings.
    normal
        Unit normal from p to q (module docstring).
    mismatch
        ``|F_(q on p) + F_(p on q)|``: the action-reaction difference of the readings.
    f_n, f_t
        Normal (compression positive) and tangential components.
    branch
        ``c_q - c_p``.
    """

    p: np.ndarray
    q: np.ndarray
    force: np.ndarray
    normal: np.ndarray
    mismatch: np.ndarray
    f_n: np.ndarray
    f_t: np.ndarray
    branch: np.ndarray


def contact_forces(
    node_phase: np.ndarray,
    node_particle: np.ndarray,
    node_bridge: np.ndarray,
    bond_i: np.ndarray,
    bond_j: np.ndarray,
    bond_class: np.ndarray,
    e: np.ndarray,
    force: np.ndarray,
    particle_xy: np.ndarray,
    node_xy: np.ndarray | None = None,
) -> ContactForces:
    """Inter-particle forces of a solved lattice (see the module docstring).

    ``particle_xy`` is ``(n_particles, D)``. ``node_xy`` (node positions ``(n_nodes, D)``)
    selects the normal from the contact geometry, for grains of any shape; None takes the
    line of centres (disks and spheres).
    """
    n_part, dim = particle_xy.shape
    f_on_i = force[:, None] * e  # force of the bond on its node i; on j it is -f_on_i
    keys, sides, vecs, nodes = [], [], [], []
    pp = bond_class == BOND_PP
    a, b = contact_ends(node_particle, bond_i, bond_j, pp)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * n_part + hi
    f = f_on_i[pp]
    # The i end belongs to a; the force on a is f, on b it is -f.
    keys += [key, key]
    sides += [np.where(a == lo, 0, 1), np.where(b == lo, 0, 1)]
    vecs += [f, -f]
    nodes += [bond_i[pp], bond_j[pp]]
    pm = bond_class == BOND_PM
    i_is_m, owner, label = interface_ends(node_phase, node_particle, node_bridge, bond_i,
                                          bond_j, pm)  # fmt: skip
    in_pair = (owner == label[:, 0]) | (owner == label[:, 1])
    f = np.where(i_is_m[:, None], -f_on_i[pm], f_on_i[pm])  # force on the particle node
    keys.append((label[:, 0] * n_part + label[:, 1])[in_pair])
    sides.append(np.where(owner == label[:, 0], 0, 1)[in_pair])
    vecs.append(f[in_pair])
    nodes.append(np.where(i_is_m, bond_j[pm], bond_i[pm])[in_pair])
    key = np.concatenate(keys)
    side = np.concatenate(sides)
    vec = np.concatenate(vecs)
    pairs, inverse = np.unique(key, return_inverse=True)
    m = pairs.size
    reading = np.zeros((2, m, dim))
    for s in (0, 1):
        sel = side == s
        for c in range(dim):
            reading[s, :, c] = np.bincount(inverse[sel], vec[sel, c], minlength=m)
    p, q = pairs // n_part, pairs % n_part
    on_p = 0.5 * (reading[0] - reading[1])
    mismatch = functools.reduce(np.hypot, (reading[0] + reading[1]).T)
    branch = particle_xy[q] - particle_xy[p]
    n = branch / functools.reduce(np.hypot, branch.T)[:, None]
    if node_xy is not None:
        n = _interface_normals(node_xy[np.concatenate(nodes)], inverse, side, m, n)
    f_n = -np.sum(on_p * n, axis=1)
    if dim == 2:
        f_t = np.sum(on_p * np.column_stack([-n[:, 1], n[:, 0]]), axis=1)
    else:
        f_t = functools.reduce(np.hypot, (on_p + f_n[:, None] * n).T)
    return ContactForces(p=p, q=q, force=on_p, normal=n, mismatch=mismatch, f_n=f_n, f_t=f_t,
                         branch=branch)  # fmt: skip


def _side_means(xy: np.ndarray, pair: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean position ``(m, D)`` of the entries of each pair, and their count."""
    count = np.bincount(pair, minlength=m).astype(float)
    total = np.column_stack([np.bincount(pair, xy[:, c], minlength=m)
                             for c in range(xy.shape[1])])  # fmt: skip
    return total / np.maximum(count, 1)[:, None], count


def _interface_normals(
    xy: np.ndarray, pair: np.ndarray, side: np.ndarray, m: int, fallback: np.ndarray
) -> np.ndarray:
    """Unit normals to each pair's contact line (module docstring).

    ``xy`` holds the particle node of each bond entry ``(k, D)``, ``pair`` its pair index
    and ``side`` 0 (the pair's p) or 1 (q). The contact line (3D: plane) is spanned by the
    major axes of the covariance of the pair's nodes (both sides: the two faces of a bridge,
    or the layers of a contact zone); the normal is its minor axis, oriented from p's mean
    node to q's, unless it lies more than 45 degrees off that direction, which then is the
    normal; so too where the minor axis is not unique (an isotropic covariance).
    """
    dim = xy.shape[1]
    mean, _ = _side_means(xy, pair, m)
    d = xy - mean[pair]
    cov = np.empty((m, dim, dim))
    for a in range(dim):
        for b in range(a, dim):
            cov[:, a, b] = cov[:, b, a] = np.bincount(pair, d[:, a] * d[:, b], minlength=m)
    spread, axes = np.linalg.eigh(cov)
    n = axes[:, :, 0]  # the eigenvector of the smallest eigenvalue: the minor axis
    mean_p, count_p = _side_means(xy[side == 0], pair[side == 0], m)
    mean_q, count_q = _side_means(xy[side == 1], pair[side == 1], m)
    across = mean_q - mean_p
    length = np.sqrt(np.sum(across**2, axis=1))
    unit = across / np.maximum(length, 1e-300)[:, None]
    cos = np.sum(n * unit, axis=1)
    n = n * np.where(cos < 0, -1.0, 1.0)[:, None]
    unique = spread[:, 1] - spread[:, 0] > 1e-12 * np.abs(spread[:, -1])
    line = unique & (np.abs(cos) >= MIN_COS_ACROSS)
    out = fallback.copy()
    has = (count_p > 0) & (count_q > 0) & (length > 0)
    out[has] = np.where(line[has, None], n[has], unit[has])
    return out
