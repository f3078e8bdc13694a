"""Cohesive discrete elements: contact law, dynamics against the static solve, sum rules,
and the lattice-versus-DEM force comparison (docs/model.md §7, §8 item 6)."""

import math

import numpy as np
import pytest
from scipy import stats as sps

from lemsim import dem, stats
from lemsim import dem_kernel as dk
from lemsim.lattice import LatticeParams, build_lattice
from lemsim.linear import SolverError
from lemsim.packing import make_packing
from lemsim.params import DemParams, PackingParams, SolveParams
from lemsim.run import run


@pytest.fixture(scope="module")
def lattice_80():
    p = make_packing(PackingParams(n_particles=80, seed=3))
    return build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=8, rho_m=0.06))


def _two_disks(dx, dy, th_p, th_q, k_n=2.0, k_t=1.5, mu=0.4, cohesion=np.inf,
               strength=np.inf):  # fmt: skip
    u = np.array([[0.0, 0.0], [dx, dy]])
    theta = np.array([th_p, th_q])
    p, q = np.array([0]), np.array([1])
    n = np.array([[1.0, 0.0]])
    rp, rq = np.array([[0.5, 0.0]]), np.array([[-0.5, 0.0]])
    bonded = np.ones(1, dtype=bool)
    slip, sliding = np.zeros(1), np.zeros(1, dtype=bool)
    f_n, f_t = np.zeros(1), np.zeros(1)
    force, torque = np.zeros((2, 2)), np.zeros(2)
    energy = dk.bonded_forces(u, theta, (p, q, n, rp, rq), (k_n, k_t, mu, cohesion, strength),
                              (bonded, slip, sliding, f_n, f_t), force, torque)  # fmt: skip
    return f_n[0], f_t[0], force, torque, energy, bonded[0], sliding[0]


def test_two_bonded_disks_have_the_analytic_response():
    dx, dy, th_p, th_q = -1e-3, 4e-4, 2e-4, -6e-4
    f_n, f_t, force, torque, energy, bonded, sliding = _two_disks(dx, dy, th_p, th_q)
    assert f_n == pytest.approx(-2.0 * dx)  # compression positive
    d_t = dy - 0.5 * (th_p + th_q)  # contact points at the mid-point, lever arms 1/2
    assert f_t == pytest.approx(1.5 * d_t)
    np.testing.assert_allclose(force[0], [-f_n, f_t])  # force of q on p: -f_n n + f_t t
    np.testing.assert_allclose(force[1], -force[0])
    np.testing.assert_allclose(torque, [0.5 * f_t, 0.5 * f_t])
    assert energy == pytest.approx(0.5 * 2.0 * dx**2 + 0.5 * 1.5 * d_t**2)
    assert bonded and not sliding
    # A bond is bilateral: pulling gives a tensile (negative) f_n of the same stiffness.
    assert _two_disks(-dx, 0, 0, 0)[0] == pytest.approx(2.0 * dx)


def test_coulomb_limit_and_tensile_strength():
    # Compressed by 1e-3 (f_n = 2e-3), sheared far: |f_t| capped at mu f_n + c_t.
    f_n, f_t, *_, sliding = _two_disks(-1e-3, 5e-3, 0, 0, cohesion=1e-4)
    assert sliding and f_t == pytest.approx(0.4 * f_n + 1e-4)
    # Pulled beyond its strength, the bond breaks and carries nothing in tension.
    f_n, f_t, force, *_, bonded, _ = _two_disks(1e-3, 0, 0, 0, strength=1e-3)
    assert not bonded and f_n == 0.0 and np.all(force == 0.0)


def test_energy_is_conserved_without_damping(lattice_80):
    net = dem.network(lattice_80)
    n, m = net.radius.size, net.p.size
    rng = np.random.default_rng(2)
    u = rng.normal(0, 1e-4, (n, 2))
    theta = rng.normal(0, 1e-4, n)
    v = np.zeros((n, 2))
    w = np.zeros(n)
    free = np.ones(n, dtype=bool)
    mass = math.pi * net.radius**2
    inertia = 0.5 * mass * net.radius**2
    dt = 5e-4 * math.sqrt(mass.min() / 1.0)  # (omega dt)^2 ~ 1e-6: Verlet error below it
    args = (free, free, free, mass, inertia, net.radius, (net.p, net.q, net.normal, net.rp,
            net.rq), (1.0, 1.0, 0.4, np.inf, np.inf))  # fmt: skip
    state = (np.ones(m, dtype=bool), np.zeros(m), np.zeros(m, dtype=bool), np.zeros(m),
             np.zeros(m))  # fmt: skip
    _, _, _, e0 = dk.bonded_relax(u, theta, v, w, *args, state, dt, False, 1e-6, 0, 0,
                                  np.zeros(1))  # fmt: skip
    _, steps, _, e1 = dk.bonded_relax(u, theta, v, w, *args, state, dt, False, 1e-6,
                                      10_000, 0, np.zeros(1))  # fmt: skip
    assert steps == 10_000
    assert abs(e1 - e0) <= 1e-6 * e0
    assert np.abs(v).max() > 0  # it moved


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_dynamics_matches_the_static_solve_contact_by_contact(lattice_80, loading):
    md = dem.run(lattice_80, DemParams(loading=loading, method="md"))
    st = dem.run(lattice_80, DemParams(loading=loading, method="static"))
    assert md.ratio <= 1e-6 and md.steps > 0
    scale = np.abs(st.f_n).mean()
    assert np.abs(md.f_n - st.f_n).max() <= 1e-4 * scale
    assert np.abs(md.f_t - st.f_t).max() <= 1e-4 * scale
    assert md.f_top == pytest.approx(st.f_top, rel=1e-4)
    assert np.sign(st.f_top) == (1 if loading == "tension" else -1)


def test_platens_balance_and_the_contact_virial_is_the_platen_work(lattice_80):
    net = dem.network(lattice_80)
    params = DemParams(method="static")
    st = dem.solve_static(net, params)
    # Net force of the contacts on each disk; the layers' reactions are minus it.
    force, torque = np.zeros((net.radius.size, 2)), np.zeros(net.radius.size)
    m = net.p.size
    dk.bonded_forces(st.u, st.theta, (net.p, net.q, net.normal, net.rp, net.rq),
                     (1.0, 1.0, 0.4, np.inf, np.inf), (np.ones(m, dtype=bool), np.zeros(m),
                     np.zeros(m, dtype=bool), np.zeros(m), np.zeros(m)), force,
                     torque)  # fmt: skip
    layers = np.concatenate([net.bottom, net.top])
    inner = np.setdiff1d(np.arange(net.radius.size), layers)
    scale = np.abs(st.f_n).mean()
    assert np.abs(force[inner]).max() <= 1e-8 * scale
    assert np.abs(torque[inner] / net.radius[inner]).max() <= 1e-8 * scale
    reaction = -force
    assert reaction[net.top, 1].sum() == pytest.approx(st.f_top, rel=1e-10)
    assert reaction[net.bottom, 1].sum() == pytest.approx(-st.f_top, rel=1e-8)
    # Sum over contacts of branch (x) force equals the platens' x (x) R: exact.
    virial = dem.contact_virial(net, st)
    boundary = np.einsum("ci,cj->ij", net.x[layers], reaction[layers])
    np.testing.assert_allclose(virial, boundary, atol=1e-9 * abs(boundary).max())
    # So the stress from the virial over the sample is F_top / W with the reactions' lever.
    lever = boundary[1, 1] / st.f_top
    assert 0.9 * net.platen_distance < lever < 1.1 * net.platen_distance
    assert virial[1, 1] / (net.width * lever) == pytest.approx(st.f_top / net.width, rel=1e-9)


def test_sliding_contacts_respect_the_coulomb_limit_and_static_refuses(lattice_80):
    params = DemParams(loading="compression", cohesion=2e-4, method="md")
    md = dem.run(lattice_80, params)
    assert md.sliding.any() and md.ratio <= 1e-6
    limit = 0.4 * md.f_n + np.where(md.bonded, 2e-4, 0.0)
    assert np.all(np.abs(md.f_t) <= limit * (1 + 1e-9) + 1e-15)
    with pytest.raises(SolverError, match="breaks the contact limits"):
        dem.run(lattice_80, DemParams(loading="compression", cohesion=2e-4, method="static"))


def test_broken_bonds_carry_no_tension(lattice_80):
    # In compression the bonds stretched by the lateral expansion fail; the contact network
    # still carries the load. (In tension this sample fails altogether: fracture runs.)
    intact = dem.run(lattice_80, DemParams(loading="compression", method="static"))
    strength = 0.9 * float(-intact.f_n.min())  # the most stretched bonds fail
    md = dem.run(lattice_80, DemParams(loading="compression", tensile_strength=strength,
                                       increments=4))  # fmt: skip
    assert md.ratio <= 1e-6
    assert 0 < np.sum(~md.bonded) < 0.1 * md.bonded.size
    assert np.all(md.f_n[~md.bonded] >= 0.0)
    assert np.all(md.f_n >= -strength * (1 + 1e-9))
    assert intact.f_top < md.f_top < 0  # softer once bonds broke


@pytest.fixture(scope="module")
def comparison_1000():
    p = make_packing(PackingParams(n_particles=1000, seed=1))
    lat = build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=10, rho_m=0.05))
    net = dem.network(lat)
    st = dem.solve_static(net, DemParams(loading="compression"))
    c = run(lat, SolveParams(loading="compression", kp_over_km=25.0)).contacts
    pairs = np.column_stack([net.p, net.q])
    ds = stats.compare_forces(np.column_stack([c.p, c.q]), c.f_n, c.f_t, pairs, st.f_n, st.f_t)
    return ds, c, st, net


def test_lattice_and_dem_normal_forces_agree(comparison_1000):
    ds, c, st, net = comparison_1000
    assert ds.attrs["n_shared_pairs"] > 2000 and ds.attrs["n_dem_only"] == 0
    ks = float(ds["ks_f_n"])
    assert ks < 0.15
    # The test has teeth: an exponential law of the same mean, or a distorted DEM set,
    # sits much farther away.
    lat = c.f_n / c.f_n.mean()
    expo = np.random.default_rng(0).exponential(1.0, lat.size)
    assert sps.ks_2samp(lat, expo).statistic > 1.5 * ks
    # Pair by pair the two methods agree; a shuffled pairing does not.
    assert float(ds["correlation_f_n"]) > 0.8
    shuffled = np.random.default_rng(1).permutation(st.f_n)
    key = {(a, b): i for i, (a, b) in enumerate(zip(net.p, net.q, strict=True))}
    idx = np.array([key[(a, b)] for a, b in zip(c.p, c.q, strict=True) if (a, b) in key])
    mask = np.array([(a, b) in key for a, b in zip(c.p, c.q, strict=True)])
    assert abs(np.corrcoef(c.f_n[mask], shuffled[idx])[0, 1]) < 0.1


def test_force_pdf_shape_and_lower_tangential_ratio_in_the_lattice(comparison_1000):
    ds, *_ = comparison_1000
    # Exponential above the mean with the 2D-packing decay rate (pairs in compression).
    beta, r2 = ds["tail_beta"].values, ds["tail_r2"].values
    assert np.all((beta > 1.0) & (beta < 2.5)) and np.all(r2 > 0.75)
    # Far flatter below the mean than the tail: the pdf varies by less than 2.5x on
    # [0.1, 1] <f_n> against the tail's e^(beta * 2) over [1, 3].
    pdf = ds["pdf_f_n"]
    x = pdf["bin_f_n"].values
    below = pdf.sel(bin_f_n=x[(x > 0.1) & (x < 1.0)]).values
    assert np.all(below.max(axis=1) / below.min(axis=1) < 2.5)
    # |f_t|/f_n is lower in the lattice, as the paper reports: the median (the mean of a
    # ratio over pairs with f_n near zero is ruled by a few of them).
    median = ds["median_ft_over_fn"].values
    assert median[0] < 0.85 * median[1]
