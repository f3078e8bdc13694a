"""Discretization on the triangular lattice (docs/model.md §2), checked by brute force."""

import math

import numpy as np
import pytest

from lemsim.lattice import (
    BOND_M,
    BOND_P,
    BOND_PM,
    BOND_PP,
    MATRIX,
    PARTICLE,
    VOID,
    build_lattice,
    lattice_bonds,
)  # fmt: skip
from lemsim.packing import find_contacts, make_packing
from lemsim.params import LatticeParams, PackingParams


@pytest.fixture(scope="module")
def packing():
    return make_packing(PackingParams(n_particles=150, seed=11))


def lattice_of(pk, **kw):
    return build_lattice(pk.x, pk.radius, pk.box, LatticeParams(**kw))


def brute_surfaces(lat, nodes):
    """Surface distances of the given nodes to every sample particle."""
    p = lat.particles
    dx = lat.node_x[nodes, None] - p.x[None, :, 0]
    dy = lat.node_y[nodes, None] - p.x[None, :, 1]
    return np.hypot(dx, dy) - p.radius[None, :], np.hypot(dx, dy)


@pytest.mark.parametrize("rho_m", [0.0, 0.003, 0.05, 0.1])
def test_matrix_count_is_exact(packing, rho_m):
    lat = lattice_of(packing, nodes_per_diameter=12, rho_m=rho_m)
    n = lat.node_x.size
    assert int(np.sum(lat.node_phase == MATRIX)) == round(rho_m * n)


def test_phases_agree_with_the_disks(packing):
    lat = lattice_of(packing, nodes_per_diameter=12, rho_m=0.05)
    surf, dist = brute_surfaces(lat, np.arange(lat.node_x.size))
    inside = surf < 0
    is_p = lat.node_phase == PARTICLE
    np.testing.assert_array_equal(is_p, inside.any(axis=1))
    # The particle of a node is the containing disk with the nearest centre.
    masked = np.where(inside, dist, np.inf)
    np.testing.assert_array_equal(lat.node_particle[is_p], np.argmin(masked[is_p], axis=1))
    assert np.all(lat.node_particle[~is_p] == -1)
    # Matrix nodes: d1, d2 and the bridge are the two nearest surfaces.
    m = np.flatnonzero(lat.node_phase == MATRIX)
    order = np.argsort(surf[m], axis=1)[:, :2]
    d = np.take_along_axis(surf[m], order, axis=1)
    np.testing.assert_allclose(lat.node_d1[m], d[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lat.node_d2[m], d[:, 1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(lat.node_bridge[m], np.sort(order, axis=1))
    assert np.all(lat.node_bridge[lat.node_phase != MATRIX] == -1)


def test_matrix_takes_the_smallest_d2(packing):
    lat = lattice_of(packing, nodes_per_diameter=12, rho_m=0.05)
    m = lat.node_phase == MATRIX
    v = lat.node_phase == VOID
    assert lat.node_d2[m].max() <= lat.node_d2[v].min()


@pytest.mark.parametrize("rho_m", [0.05, "max"])
def test_contact_zones_join_the_nearest_grain_and_keep_rho_m_exact(packing, rho_m):
    g = 0.05
    lat = lattice_of(packing, nodes_per_diameter=24, rho_m=rho_m, contact_gap=g)
    surf, dist = brute_surfaces(lat, np.arange(lat.node_x.size))
    two = np.sort(surf, axis=1)[:, :2]
    inside = (surf < 0).any(axis=1)
    zone = ~inside & (two.sum(axis=1) < g)
    assert zone.sum() > 50 and lat.n_contact_zone_nodes == zone.sum()
    # Contact-zone nodes are particle nodes of their nearest surface's particle.
    np.testing.assert_array_equal(lat.node_phase == PARTICLE, inside | zone)
    np.testing.assert_array_equal(lat.node_particle[zone], np.argmin(surf[zone], axis=1))
    masked = np.where(surf < 0, dist, np.inf)
    np.testing.assert_array_equal(lat.node_particle[inside], np.argmin(masked[inside], axis=1))
    n = lat.node_x.size
    m, v = lat.node_phase == MATRIX, lat.node_phase == VOID
    assert lat.pore_fraction == pytest.approx(np.mean(~inside & ~zone), abs=1e-15)
    if rho_m == "max":
        np.testing.assert_array_equal(m, ~inside & ~zone)
    else:
        assert int(m.sum()) == round(rho_m * n)
        assert lat.node_d2[m].max() <= lat.node_d2[v].min()  # still the smallest d2 first
    # Grains closer than g touch: more contact bonds than the disks' overlaps make.
    plain = lattice_of(packing, nodes_per_diameter=24, rho_m=rho_m)
    assert (lat.bond_class == BOND_PP).sum() > (plain.bond_class == BOND_PP).sum()
    # With contact_gap 0 the lattice is the paper's, node for node.
    zero = lattice_of(packing, nodes_per_diameter=24, rho_m=rho_m, contact_gap=0.0)
    np.testing.assert_array_equal(zero.node_phase, plain.node_phase)
    assert zero.n_contact_zone_nodes == 0


def test_contact_gap_too_large_for_rho_m_is_refused_by_name(packing):
    with pytest.raises(ValueError, match=r"rho_m: expected at most .* contact_gap=0.3"):
        lattice_of(packing, nodes_per_diameter=12, rho_m=0.1, contact_gap=0.3)
    for bad in (-0.01, 1.0, float("nan"), "thin"):
        with pytest.raises(ValueError, match="contact_gap"):
            LatticeParams(contact_gap=bad)


def test_bonds_are_unique_neighbour_pairs_with_consistent_classes(packing):
    lat = lattice_of(packing, nodes_per_diameter=12, rho_m=0.08)
    bi, bj = lat.bond_i, lat.bond_j
    assert np.all(bi < bj)
    assert np.unique(np.column_stack([bi, bj]), axis=0).shape[0] == bi.size
    length = np.hypot(lat.node_x[bj] - lat.node_x[bi], lat.node_y[bj] - lat.node_y[bi])
    np.testing.assert_allclose(length, lat.spacing, rtol=1e-9)
    ph_i, ph_j = lat.node_phase[bi], lat.node_phase[bj]
    assert np.all((ph_i != VOID) & (ph_j != VOID))
    pa_i, pa_j = lat.node_particle[bi], lat.node_particle[bj]
    both_p = (ph_i == PARTICLE) & (ph_j == PARTICLE)
    expected = np.where(
        both_p, np.where(pa_i == pa_j, BOND_P, BOND_PP),
        np.where((ph_i == MATRIX) & (ph_j == MATRIX), BOND_M, BOND_PM),
    )  # fmt: skip
    np.testing.assert_array_equal(lat.bond_class, expected)
    # Every pair of non-void lattice neighbours is a bond.
    ai, aj = lattice_bonds(lat.shape)
    solid = (lat.node_phase[ai] != VOID) & (lat.node_phase[aj] != VOID)
    assert solid.sum() == bi.size


def test_interior_nodes_have_six_neighbours():
    bi, bj = lattice_bonds((9, 8))
    deg = np.bincount(np.concatenate([bi, bj]), minlength=72)
    j, i = np.divmod(np.arange(72), 9)
    interior = (i > 0) & (i < 8) & (j > 0) & (j < 7)
    assert np.all(deg[interior] == 6)


def test_thin_bridges_near_contacts_and_monotone_growth(packing):
    nd = 20
    rhos = [0.005, 0.02, 0.06, 0.12]
    sets = [
        set(np.flatnonzero(lattice_of(packing, nodes_per_diameter=nd, rho_m=r).node_phase
                           == MATRIX))
        for r in rhos
    ]  # fmt: skip
    for small, large in zip(sets, sets[1:], strict=False):
        assert small <= large
    thin = lattice_of(packing, nodes_per_diameter=nd, rho_m=rhos[0])
    m = thin.node_phase == MATRIX
    assert thin.node_d2[m].max() <= 3 * thin.spacing
    # Each thin bridge joins two particles that touch or nearly touch (gap below 2a).
    p, q = thin.node_bridge[m].T
    gap = np.hypot(*(thin.particles.x[p] - thin.particles.x[q]).T) - (
        thin.particles.radius[p] + thin.particles.radius[q]
    )
    assert gap.max() < 2 * thin.spacing


def lens_area(r1, r2, d):
    """Area of the intersection of two disks whose centres are d apart."""
    a1 = r1**2 * np.arccos((d**2 + r1**2 - r2**2) / (2 * d * r1))
    a2 = r2**2 * np.arccos((d**2 + r2**2 - r1**2) / (2 * d * r2))
    k = 0.5 * np.sqrt((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2))
    return a1 + a2 - k


def test_pore_fraction_matches_the_disks_and_converges(packing):
    pk = packing
    c = find_contacts(pk.x, pk.radius, pk.box)
    lens = lens_area(pk.radius[c.i], pk.radius[c.j], np.hypot(*c.branch.T)).sum()
    exact = 1.0 - (np.pi * np.sum(pk.radius**2) - lens) / pk.box**2
    errors = {}
    for nd in (10, 20, 40):
        lat = lattice_of(pk, nodes_per_diameter=nd, rho_m=0.0)
        errors[nd] = abs(lat.pore_fraction - exact) / exact
    assert errors[20] <= 0.01
    assert errors[40] < errors[10]
    assert errors[40] <= 0.005


def test_sample_particles_are_the_clipped_images(packing):
    pk = packing
    lat = lattice_of(pk, nodes_per_diameter=10, rho_m=0.0)
    p = lat.particles
    # Every packing particle appears, those crossing an edge more than once.
    assert set(p.source.tolist()) == set(range(len(pk.radius)))
    assert p.radius.size > len(pk.radius)
    gap_x = np.maximum(np.maximum(-p.x[:, 0], p.x[:, 0] - lat.width), 0)
    gap_y = np.maximum(np.maximum(-p.x[:, 1], p.x[:, 1] - lat.height), 0)
    assert np.all(np.hypot(gap_x, gap_y) < p.radius)


def test_rho_m_above_the_pore_fraction_names_the_maximum(packing):
    lat = lattice_of(packing, nodes_per_diameter=10, rho_m="max")
    assert np.sum(lat.node_phase == VOID) == 0
    with pytest.raises(ValueError, match=r"rho_m: expected at most 0\.\d+"):
        lattice_of(packing, nodes_per_diameter=10, rho_m=lat.pore_fraction + 0.01)


def test_node_positions_follow_the_model():
    from lemsim.lattice import lattice_shape, node_positions

    nx, ny = lattice_shape((3.0, 2.0), 0.5)
    pos = node_positions((nx, ny), 0.5)
    a = 0.5
    k = 1 + nx * 1  # i = 1, j = 1
    assert pos[k] == pytest.approx([(1 + 0.5) * a, a * math.sqrt(3) / 2])
    assert pos[:, 0].max() <= 3.0 and pos[:, 1].max() <= 2.0


def test_pair_counts_match_a_direct_count_and_grow_with_rho_m(packing):
    from lemsim.lattice import pair_counts

    previous = -1
    for rho in (0.003, 0.02, 0.08, "max"):
        lat = lattice_of(packing, nodes_per_diameter=12, rho_m=rho)
        contact, bridged, unbridged = pair_counts(lat)
        pp = lat.bond_class == BOND_PP
        pairs = {
            tuple(sorted((int(lat.node_particle[i]), int(lat.node_particle[j]))))
            for i, j in zip(lat.bond_i[pp], lat.bond_j[pp], strict=True)
        }
        bridges = {tuple(int(v) for v in b) for b in lat.node_bridge[lat.node_phase == MATRIX]}
        assert (contact, bridged, unbridged) == (len(pairs), len(bridges), len(pairs - bridges))
        assert bridged >= previous
        previous = bridged
