"""Physics of the jammed packings (docs/model.md §1), checked independently of the DEM kernel."""

import numpy as np
import pytest
from scipy import stats
from scipy.spatial import cKDTree

from lemsim import dem_kernel as dk
from lemsim.packing import find_contacts, make_packing, normal_forces
from lemsim.params import PackingParams


def periodic_contacts(x: np.ndarray, radius: np.ndarray, box: float):
    """Overlapping pairs ``(i, j)``, ``i < j``, and their overlaps, found independently of
    lemsim's cell lists: a k-d tree over the periodic box, every pair closer than the
    largest diameter, kept where the disks overlap."""
    tree = cKDTree(np.mod(x, box), boxsize=box)
    pairs = tree.query_pairs(2.0 * radius.max(), output_type="ndarray")
    d = x[pairs[:, 1]] - x[pairs[:, 0]]
    d -= box * np.round(d / box)
    overlap = radius[pairs[:, 0]] + radius[pairs[:, 1]] - np.linalg.norm(d, axis=1)
    keep = overlap > 0
    return pairs[keep, 0], pairs[keep, 1], overlap[keep]


def strip_rattlers(n: int, i: np.ndarray, j: np.ndarray, least: int) -> np.ndarray:
    """Rattlers by brute force: drop every disk with fewer than ``least`` contacts among
    the disks kept, and repeat until none is dropped."""
    rattler = np.zeros(n, dtype=bool)
    while True:
        live = ~rattler[i] & ~rattler[j]
        count = np.bincount(np.concatenate([i[live], j[live]]), minlength=n)
        drop = ~rattler & (count < least)
        if not drop.any():
            return rattler
        rattler |= drop


def test_solid_fraction_in_random_close_packing_range(packing_500):
    pk = packing_500
    assert 0.82 <= pk.solid_fraction <= 0.85
    # The covered fraction of the periodic box, counted on a 1200 x 1200 grid of points
    # (overlaps are below 1e-3 d, so it is the solid fraction to the grid's sampling error).
    g = (np.arange(1200) + 0.5) * pk.box / 1200
    points = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    dist, idx = cKDTree(np.mod(pk.x, pk.box), boxsize=pk.box).query(points, k=6)
    covered = np.any(dist < pk.radius[idx], axis=1).mean()
    assert covered == pytest.approx(pk.solid_fraction, abs=5e-4)


def test_non_rattlers_are_isostatic(packing_500):
    pk = packing_500
    n = len(pk.radius)
    i, j, _ = periodic_contacts(pk.x, pk.radius, pk.box)
    rattler = strip_rattlers(n, i, j, 3)
    np.testing.assert_array_equal(rattler, pk.rattler)
    live = ~rattler[i] & ~rattler[j]
    n_live = int((~rattler).sum())
    z = 2.0 * live.sum() / n_live
    assert abs(z - 4.0) <= 0.2
    assert pk.coordination == pytest.approx(z, rel=1e-12)
    assert pk.n_rattlers == int(rattler.sum()) < 0.15 * n
    # Jammed and rigid: at least as many contacts as degrees of freedom (2 per
    # non-rattler, less the 2 global translations, plus the box under pressure control).
    assert live.sum() >= 2 * n_live - 1
    # Contacts per disk, all of them counted, rattlers included.
    np.testing.assert_array_equal(pk.n_contacts, np.bincount(np.concatenate([i, j]),
                                                             minlength=n))  # fmt: skip


def test_overlaps_are_small(packing_500):
    pk = packing_500
    i, j, overlap = periodic_contacts(pk.x, pk.radius, pk.box)
    contacts = find_contacts(pk.x, pk.radius, pk.box)
    assert contacts.i.size == i.size  # lemsim's search finds the same contacts
    assert overlap.max() <= 1e-3
    assert overlap.mean() <= 1e-4
    assert pk.max_overlap == pytest.approx(overlap.max(), rel=1e-9)
    assert pk.mean_overlap == pytest.approx(overlap.mean(), rel=1e-9)


def test_static_equilibrium_at_target_pressure(packing_500):
    pk = packing_500
    contacts = find_contacts(pk.x, pk.radius, pk.box)
    k_n = pk.params.contact_stiffness
    net = np.hypot(*normal_forces(contacts, k_n, len(pk.radius)).T)
    mean_force = (k_n * contacts.overlap).mean()
    assert net[~pk.rattler].max() <= 1e-6 * mean_force
    dist = np.hypot(*contacts.branch.T)
    pressure = np.sum(k_n * contacts.overlap * dist) / (2.0 * pk.box**2)
    assert pressure == pytest.approx(pk.params.pressure, rel=pk.params.pressure_tolerance)


def test_diameter_distribution_is_the_requested_uniform(packing_500):
    params = packing_500.params
    d = 2.0 * packing_500.radius
    assert d.mean() == pytest.approx(1.0, abs=0.02)
    requested = stats.uniform(loc=params.d_min, scale=params.d_max - params.d_min)
    assert stats.kstest(d, requested.cdf).pvalue > 0.01
    # The same test has the power to reject a distribution that is only slightly off.
    other = PackingParams(n_particles=500, diameter_ratio=2.6)
    wrong = stats.uniform(loc=other.d_min, scale=other.d_max - other.d_min)
    assert stats.kstest(d, wrong.cdf).pvalue < 0.01


def test_frictional_packing_is_looser_and_hypostatic():
    pk = make_packing(PackingParams(n_particles=300, seed=3, friction=0.5))
    frictionless = make_packing(PackingParams(n_particles=300, seed=3))
    assert pk.solid_fraction < frictionless.solid_fraction - 0.01
    # Frictional disks jam between the isostatic limits z = 3 (mu -> inf) and 4 (mu = 0).
    assert 3.0 <= pk.coordination < 3.8
    assert pk.max_unbalanced_force_ratio <= 1e-6
    assert pk.pressure == pytest.approx(5e-5, rel=1e-3)


@pytest.fixture(scope="module")
def spheres_400():
    return make_packing(PackingParams(n_particles=400, seed=5, dimension=3))


def test_spheres_jam_at_random_close_packing_isostatic_and_balanced(spheres_400):
    pk = spheres_400
    n = pk.radius.size
    assert pk.x.shape == (n, 3)
    # Frictionless spheres jam near random close packing, phi ~ 0.64, with z -> 6.
    assert 0.63 <= pk.solid_fraction <= 0.66
    # The covered fraction of the box counted at 4e5 random points (3 sigma ~ 2e-3).
    points = np.random.default_rng(0).uniform(0.0, pk.box, (400_000, 3))
    dist, idx = cKDTree(np.mod(pk.x, pk.box), boxsize=pk.box).query(points, k=8)
    covered = np.any(dist < pk.radius[idx], axis=1).mean()
    assert covered == pytest.approx(pk.solid_fraction, abs=3e-3)
    # Contacts found independently; rattlers (fewer than 4 contacts, the 3D stability
    # minimum for frictionless spheres, iterated) by brute force.
    i, j, overlap = periodic_contacts(pk.x, pk.radius, pk.box)
    rattler = strip_rattlers(n, i, j, 4)
    np.testing.assert_array_equal(rattler, pk.rattler)
    live = ~rattler[i] & ~rattler[j]
    z = 2.0 * live.sum() / int((~rattler).sum())
    assert z == pytest.approx(pk.coordination)
    assert 6.0 <= z <= 6.3
    assert overlap.max() <= 1e-3
    contacts = find_contacts(pk.x, pk.radius, pk.box)
    net = np.linalg.norm(normal_forces(contacts, 1.0, n), axis=1)
    assert net[~pk.rattler].max() <= 1e-6 * contacts.overlap.mean()
    dist = np.linalg.norm(contacts.branch, axis=1)
    pressure = np.sum(contacts.overlap * dist) / (3.0 * pk.box**3)
    assert pressure == pytest.approx(pk.params.pressure, rel=pk.params.pressure_tolerance)


def test_sphere_packing_refuses_friction_and_other_dimensions():
    with pytest.raises(ValueError, match="friction: expected 0 for spheres"):
        PackingParams(dimension=3, friction=0.3)
    with pytest.raises(ValueError, match="dimension: expected 2 .disks. or 3"):
        PackingParams(dimension=1)
    # The box must exceed twice the interaction range: more spheres than disks for it.
    assert PackingParams(dimension=3).min_particles() > PackingParams().min_particles()


@pytest.mark.parametrize(
    ("n", "box", "seed", "dim"),
    [(400, 20.0, 0, 2), (30, 4.0, 1, 2), (500, 9.0, 2, 3), (20, 3.0, 3, 3)],
)  # a cell list; fewer than 3 cells a side (all pairs); in 2D and 3D
def test_neighbour_list_matches_brute_force(n, box, seed, dim):
    rng = np.random.default_rng(seed)
    skin = 0.25
    x = rng.uniform(0, box, (n, dim))
    radius = rng.uniform(1 / 3, 2 / 3, n)
    pi, pj = dk.build_pairs(x, radius, box, skin)
    d = x[None, :, :] - x[:, None, :]
    d -= box * np.round(d / box)
    close = np.linalg.norm(d, axis=-1) < radius[:, None] + radius[None, :] + skin
    bi, bj = np.nonzero(np.triu(close, 1))
    np.testing.assert_array_equal(pi, bi)
    np.testing.assert_array_equal(pj, bj)


def test_tangential_history_follows_the_pairs_across_a_rebuild():
    old_i, old_j = np.array([0, 0, 1, 2]), np.array([1, 3, 2, 3])
    old_xi = np.array([0.1, 0.2, 0.3, 0.4])
    new_i, new_j = np.array([0, 1, 1, 2]), np.array([3, 2, 3, 3])
    xi = dk.carry_history(old_i, old_j, old_xi, new_i, new_j, 4)
    np.testing.assert_array_equal(xi, [0.2, 0.3, 0.0, 0.4])


def test_two_disks_contact_forces_and_coulomb_limit():
    # Two overlapping disks side by side, sliding tangentially: normal force k_n * overlap,
    # tangential spring k_t * v_t * dt until it saturates at mu * f_n.
    x = np.array([[1.0, 1.0], [1.9, 1.0]])
    radius = np.array([0.5, 0.5])
    v = np.array([[0.0, 0.0], [0.0, 1.0]])  # j moves along +t = +y
    w = np.zeros(2)
    pi, pj = np.array([0]), np.array([1])
    xi = np.zeros(1)
    force, torque = np.zeros((2, 2)), np.zeros(2)
    k_n, k_t, mu, dt = 2.0, 1.5, 0.4, 0.01
    virial, energy, nc, sum_fn, max_ov = dk.contact_forces(
        x, v, w, radius, 10.0, pi, pj, xi, k_n, k_t, mu, dt, force, torque
    )
    fn = k_n * 0.1
    assert nc == 1 and sum_fn == pytest.approx(fn) and max_ov == pytest.approx(0.1)
    assert virial == pytest.approx(fn * 0.9) and energy == pytest.approx(0.5 * k_n * 0.01)
    assert force[0] == pytest.approx([-fn, k_t * dt])  # friction drags i along +y
    np.testing.assert_allclose(force[0], -force[1])
    assert torque == pytest.approx([0.5 * k_t * dt, 0.5 * k_t * dt])
    for _ in range(100):
        dk.contact_forces(x, v, w, radius, 10.0, pi, pj, xi, k_n, k_t, mu, dt, force, torque)
    assert force[0, 1] == pytest.approx(mu * fn)


def test_non_convergence_raises_with_residual():
    from lemsim.packing import PackingError

    with pytest.raises(PackingError, match="residual force ratio"):
        make_packing(PackingParams(n_particles=100, seed=1, max_steps=50))
