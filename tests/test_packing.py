"""Physics of the jammed packings (MODEL.md §1), checked independently of the DEM kernel."""

import numpy as np
import pytest
from scipy import stats

from lemsim import dem_kernel as dk
from lemsim.packing import find_contacts, find_rattlers, make_packing, normal_forces
from lemsim.params import PackingParams


def test_solid_fraction_in_random_close_packing_range(packing_500):
    assert 0.82 <= packing_500.solid_fraction <= 0.85
    # Recomputed from the raw arrays, not the stored figure.
    phi = np.pi * np.sum(packing_500.radius**2) / packing_500.box**2
    assert phi == pytest.approx(packing_500.solid_fraction, rel=1e-12)


def test_non_rattlers_are_isostatic(packing_500):
    pk = packing_500
    contacts = find_contacts(pk.x, pk.radius, pk.box)
    rattler = find_rattlers(len(pk.radius), contacts, 3)
    np.testing.assert_array_equal(rattler, pk.rattler)
    live = ~rattler[contacts.i] & ~rattler[contacts.j]
    n_live = int((~rattler).sum())
    z = 2.0 * live.sum() / n_live
    assert abs(z - 4.0) <= 0.2
    assert z == pytest.approx(pk.coordination)
    # Jammed and rigid: at least as many contacts as degrees of freedom (2 per
    # non-rattler, less the 2 global translations, plus the box under pressure control).
    assert live.sum() >= 2 * n_live - 1
    # Each non-rattler has at least 3 load-bearing contacts; rattlers are few.
    count = np.bincount(contacts.i[live], minlength=len(rattler)) + np.bincount(
        contacts.j[live], minlength=len(rattler)
    )
    assert count[~rattler].min() >= 3
    assert pk.n_rattlers < 0.15 * len(rattler)


def test_overlaps_are_small(packing_500):
    contacts = find_contacts(packing_500.x, packing_500.radius, packing_500.box)
    assert contacts.overlap.max() <= 1e-3
    assert contacts.overlap.mean() <= 1e-4
    assert contacts.overlap.max() == pytest.approx(packing_500.max_overlap)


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


@pytest.mark.parametrize(
    ("n", "box", "seed"),
    [(400, 20.0, 0), (30, 4.0, 1)],  # a cell list; fewer than 3 cells a side (all pairs)
)
def test_neighbour_list_matches_brute_force(n, box, seed):
    rng = np.random.default_rng(seed)
    skin = 0.25
    x = rng.uniform(0, box, (n, 2))
    radius = rng.uniform(1 / 3, 2 / 3, n)
    pi, pj = dk.build_pairs(x, radius, box, skin)
    d = x[None, :, :] - x[:, None, :]
    d -= box * np.round(d / box)
    close = np.hypot(d[..., 0], d[..., 1]) < radius[:, None] + radius[None, :] + skin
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
