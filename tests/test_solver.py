"""The lattice solver: analytic moduli, exact sum rules, contact complementarity, backends."""

import math
import platform

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from checks import balance

from lemsim import linear
from lemsim.lattice import (
    BOND_M,
    BOND_PP,
    MATRIX,
    Lattice,
    LatticeParams,
    SampleParticles,
    build_lattice,
    cell_volume,
    lattice_bonds,
    lattice_shape,
    node_positions,
)
from lemsim.linear import SolverError
from lemsim.newton import active_set_cycle, bond_energy, step_length
from lemsim.packing import make_packing
from lemsim.params import PackingParams, SolveParams
from lemsim.run import run
from lemsim.solver import LatticeSystem, bond_geometry, elongation_operator, solve

# Every exact backend the machine has; x86-64 CI installs lemsim[fast], so PARDISO is
# required there rather than silently left out. CHOLMOD (cvxopt) is a base dependency.
EXACT = ["superlu", "cholmod"] + (["pardiso"] if platform.machine() == "x86_64" else [])


def assert_balanced(lat: Lattice, sol, params: SolveParams) -> None:
    """The solution is in equilibrium to the tolerance, recomputed from its bond forces."""
    pos = np.column_stack([lat.node_x, lat.node_y])
    relative, top, bottom = balance(pos, lat.bond_i, lat.bond_j, sol.bond_force, lat.nx,
                                    lat.ny, params.platens)  # fmt: skip
    assert relative <= params.tolerance, f"out of balance by {relative:.3e}"
    assert top == pytest.approx(sol.f_top, rel=1e-8)
    assert bottom == pytest.approx(-sol.f_top, rel=1e-8)


def homogeneous_lattice(width: float, height: float, spacing: float) -> Lattice:
    """A rectangle of matrix nodes, every bond of class m: the homogeneous lattice."""
    nx, ny = lattice_shape((width, height), spacing)
    pos = node_positions((nx, ny), spacing)
    bi, bj = lattice_bonds((nx, ny))
    n = nx * ny
    return Lattice(
        nx=nx, ny=ny, spacing=spacing, width=width, height=height,
        node_x=pos[:, 0], node_y=pos[:, 1], node_phase=np.full(n, MATRIX, dtype=np.int8),
        node_particle=np.full(n, -1), node_bridge=np.full((n, 2), -1),
        node_d1=np.full(n, np.nan), node_d2=np.full(n, np.nan), bond_i=bi, bond_j=bj,
        bond_class=np.full(bi.size, BOND_M, dtype=np.int8),
        particles=SampleParticles(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int)),
        rho_m=1.0, pore_fraction=1.0,
    )  # fmt: skip


@pytest.fixture(scope="module")
def packing_80():
    return make_packing(PackingParams(n_particles=80, seed=3))


@pytest.fixture(scope="module")
def lattice_80(packing_80):
    p = packing_80
    return build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=8, rho_m=0.06))


@pytest.fixture(scope="module")
def lattice_80_cemented(packing_80):
    """Bridges thick enough that no grain floats in tension."""
    p = packing_80
    return build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=8, rho_m=0.12))


@pytest.mark.parametrize("backend", [*EXACT, "amg"])
def test_homogeneous_lattice_has_the_analytic_modulus_and_poisson_ratio(backend):
    k = 2.5
    lat = homogeneous_lattice(24.0, 24.0, 0.25)
    params = SolveParams(loading="tension", contact_law="bilateral", solver=backend, k_m=k,
                         kp_over_km=1.0)  # fmt: skip
    sol = solve(lat, params)
    modulus = sol.f_top / lat.width / sol.strain
    assert modulus == pytest.approx(2 * k / math.sqrt(3), rel=0.01)
    # Lateral strain from the interior: the slope of u_x across the middle rows.
    y = lat.node_y
    mid = (y > 0.3 * y.max()) & (y < 0.7 * y.max()) & (lat.node_x > 4) & (lat.node_x < 20)
    slope = np.polyfit(lat.node_x[mid], sol.u[mid, 0], 1)[0]
    assert -slope / sol.strain == pytest.approx(1 / 3, rel=0.01)


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_virial_sum_rules_and_symmetric_node_stress(lattice_80, loading):
    lat = lattice_80
    result = run(lat, SolveParams(loading=loading))
    sol = result.solution
    assert_balanced(lat, sol, SolveParams(loading=loading))
    v = cell_volume(2, lat.spacing)
    # Moreau's sum over (r_alpha, f_beta) written out independently, all four components.
    length, e = bond_geometry(lat)
    r = 0.5 * length[:, None] * e  # from node i to the bond midpoint; from j it is -r
    f = sol.bond_force[:, None] * e  # force of the bond on i; on j it is -f
    full = np.zeros((lat.node_x.size, 2, 2))
    for a in range(2):
        for b in range(2):
            w = r[:, a] * f[:, b]
            full[:, a, b] = np.bincount(lat.bond_i, w, minlength=lat.node_x.size) + np.bincount(
                lat.bond_j, w, minlength=lat.node_x.size
            )
    full /= v
    np.testing.assert_allclose(full[:, 0, 1], full[:, 1, 0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(result.stress[:, 0], full[:, 0, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(result.stress[:, 1], full[:, 1, 1], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(result.stress[:, 2], full[:, 0, 1], rtol=1e-12, atol=1e-15)
    total = v * full.sum(axis=0)
    virial = np.einsum("b,b,bi,bj->ij", length, sol.bond_force, e, e)
    np.testing.assert_allclose(total, virial, rtol=1e-10, atol=1e-12 * abs(virial).max())
    # ... equals sum over the platen nodes of x (x) R, and its yy part is F_top L.
    xy = np.column_stack([lat.node_x, lat.node_y])
    boundary = np.einsum("ni,nj->ij", xy, sol.reaction)
    np.testing.assert_allclose(total, boundary, rtol=1e-8, atol=1e-8 * abs(virial).max())
    assert total[1, 1] == pytest.approx(sol.f_top * sol.platen_distance, rel=1e-8)
    assert result.virial_mismatch <= 1e-8
    # The platens balance: the bottom carries minus the top.
    assert sol.reaction[sol.bottom, 1].sum() == pytest.approx(-sol.f_top, rel=1e-8)
    assert abs(sol.reaction[:, 0].sum()) <= 1e-8 * abs(sol.f_top)


def test_bilateral_tension_is_exactly_minus_compression(lattice_80):
    tension = solve(lattice_80, SolveParams(loading="tension", contact_law="bilateral"))
    compression = solve(lattice_80, SolveParams(loading="compression", contact_law="bilateral"))
    scale = np.abs(tension.bond_force).max()
    np.testing.assert_allclose(tension.bond_force, -compression.bond_force, atol=1e-9 * scale)
    np.testing.assert_allclose(tension.u, -compression.u, atol=1e-9 * np.abs(tension.u).max())


def test_unilateral_tension_differs_from_compression(lattice_80):
    tension = solve(lattice_80, SolveParams(loading="tension"))
    compression = solve(lattice_80, SolveParams(loading="compression"))
    # Contacts open in tension: the sample is softer than in compression.
    assert abs(tension.f_top) < 0.8 * abs(compression.f_top)


def _energy(lat, k, unilateral, u):
    _, e = bond_geometry(lat)
    delta = elongation_operator(lat.bond_i, lat.bond_j, e, lat.node_x.size) @ u.ravel()
    return bond_energy(delta, k, unilateral)


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_unilateral_complementarity_and_no_single_flip_lowers_the_energy(
    lattice_80_cemented, loading
):
    lat = lattice_80_cemented
    params = SolveParams(loading=loading, kp_over_km=10.0)
    sol = solve(lat, params)
    assert sol.loaded[lat.node_phase != 0].all()  # no floating part: the energy is global
    k = params.class_stiffness()[lat.bond_class]
    contact = lat.bond_class == BOND_PP
    _, e = bond_geometry(lat)
    delta = elongation_operator(lat.bond_i, lat.bond_j, e, lat.node_x.size) @ sol.u.ravel()
    scale = params.strain * lat.spacing
    closed = contact & sol.bond_active
    opened = contact & ~sol.bond_active
    assert closed.any() and opened.any()
    # Closed contacts are in compression, open ones have a non-negative gap.
    assert np.all(sol.bond_force[closed] <= 1e-6 * k[closed] * scale)
    assert np.all(delta[opened] >= -1e-6 * scale)
    assert np.all(sol.bond_force[opened] == 0.0)
    best = _energy(lat, k, contact, sol.u)
    # Flip every contact bond in turn (close an open one, open a closed one) and take the
    # exact minimiser of the quadratic energy of that contact set, by a rank-one
    # (Sherman-Morrison) update of the final matrix: its unilateral energy is never lower.
    system = LatticeSystem(lat, k, sol.strain, "frictionless", "flip")
    k_act = np.where(opened, 0.0, k)
    a = system.matrix(system.values(k_act, 1e-12 * k.min()))
    lu = spla.splu(a.tocsc())
    u_star = sol.u.ravel()
    held = np.where(system.free, 0.0, u_star)
    flips = np.flatnonzero(contact)
    lowered = 0
    for b in flips:
        row = system.B[b].toarray().ravel()
        g = np.where(system.free, row, 0.0)
        c = row @ held  # the bond's elongation from the imposed displacements
        kb = k[b] if opened[b] else -k[b]
        y = lu.solve(g)
        z = u_star - kb * c * y
        u = z - kb * y * (g @ z) / (1.0 + kb * (g @ y))
        lowered += _energy(lat, k, contact, u) < best * (1 - 1e-9)
    assert lowered == 0
    assert flips.size > 50


def test_solution_does_not_depend_on_the_regularization(lattice_80):
    for loading in ("tension", "compression"):
        a = solve(lattice_80, SolveParams(loading=loading, regularization=1e-9))
        b = solve(lattice_80, SolveParams(loading=loading, regularization=1e-10))
        assert np.array_equal(a.bond_active, b.bond_active)
        scale = np.linalg.norm(a.bond_force)
        assert np.linalg.norm(a.bond_force - b.bond_force) <= 1e-8 * scale
        # Displacements along mechanisms are set by the regularization and carry no force.
        assert np.array_equal(a.floppy, b.floppy)
        fixed = a.loaded & ~a.floppy
        assert np.linalg.norm(a.u[fixed] - b.u[fixed]) <= 1e-8 * np.linalg.norm(a.u[fixed])
        assert a.floppy.sum() < 0.01 * a.loaded.sum()


@pytest.mark.parametrize("backend", [b for b in EXACT if b != "superlu"] + ["amg"])
def test_backends_agree(lattice_80, backend):
    ref = solve(lattice_80, SolveParams(loading="tension", solver="superlu"))
    other = solve(lattice_80, SolveParams(loading="tension", solver=backend))
    assert other.backend == backend
    # Contacts of floppy fragments may sit closed at zero force or open: both are exact.
    lat = lattice_80
    floppy = ref.floppy | other.floppy
    firm = ~(floppy[lat.bond_i] | floppy[lat.bond_j])
    assert np.array_equal(ref.bond_active[firm], other.bond_active[firm])
    scale = np.linalg.norm(ref.bond_force)
    assert np.linalg.norm(ref.bond_force - other.bond_force) <= 1e-8 * scale


def test_auto_prefers_pardiso_where_lemsim_fast_installs_it():
    # x86-64 installs lemsim[fast] (MKL); CHOLMOD, a base dependency, elsewhere.
    expected = "pardiso" if platform.machine() == "x86_64" else "cholmod"
    assert linear.choose_backend("auto", 10_000) == expected
    assert linear.choose_backend("direct", 10_000_000) == expected


def test_floating_grain_carries_no_stress_and_nothing_is_nan(lattice_80):
    lat = lattice_80
    params = SolveParams(loading="compression")
    k = params.class_stiffness()[lat.bond_class]
    # Cut one grain free: every bond from its nodes to other nodes removed.
    grain = np.bincount(lat.node_particle[lat.node_particle >= 0]).argmax()
    mine = lat.node_particle == grain
    cut = mine[lat.bond_i] != mine[lat.bond_j]
    sol = solve(lat, params, bond_stiffness=np.where(cut, 0.0, k))
    assert not sol.loaded[mine].any()
    assert np.all(sol.u[mine] == 0.0)
    inside = mine[lat.bond_i] & mine[lat.bond_j]
    assert np.all(sol.bond_force[inside] == 0.0)
    assert np.all(np.isfinite(sol.u)) and np.all(np.isfinite(sol.bond_force))
    assert_balanced(lat, sol, params)


def test_lattice_cut_between_the_platens_is_a_clear_error(lattice_80):
    lat = lattice_80
    k = SolveParams().class_stiffness()[lat.bond_class]
    h = 0.5 * lat.node_y.max()
    cut = (lat.node_y[lat.bond_i] < h) != (lat.node_y[lat.bond_j] < h)
    with pytest.raises(ValueError, match="no path of bonds joins the bottom and top platens"):
        solve(lat, SolveParams(), name="cut.nc", bond_stiffness=np.where(cut, 0.0, k))


def test_non_convergence_raises_with_the_residual(lattice_80):
    with pytest.raises(SolverError, match=r"max_active_set_iterations.*relative residual"):
        solve(lattice_80, SolveParams(loading="tension", max_active_set_iterations=2))
    with pytest.raises(SolverError, match=r"amg.*relative residual"):
        solve(lattice_80, SolveParams(solver="amg", max_cg_iterations=1))
    # A tolerance below round-off: the settled iteration stagnates, and says so.
    with pytest.raises(SolverError, match=r"lattice \(compression\).*stagnates at"):
        solve(lattice_80, SolveParams(loading="compression", tolerance=1e-18))


def test_a_prebuilt_system_gives_the_same_solution_and_must_match(lattice_80):
    params = SolveParams(loading="tension")
    k = params.class_stiffness()[lattice_80.bond_class]
    system = LatticeSystem(lattice_80, k, params.strain, params.platens, "l80")
    a = solve(lattice_80, params)
    b = solve(lattice_80, params, system=system)
    c = solve(lattice_80, params, system=system)  # the system is not modified by a solve
    assert np.array_equal(a.u, b.u) and np.array_equal(b.u, c.u)
    for other in (SolveParams(loading="compression"), SolveParams(loading="tension",
                  platens="clamped"), SolveParams(loading="tension", kp_over_km=5.0)):  # fmt: skip
        with pytest.raises(ValueError, match="system: built for another loading"):
            solve(lattice_80, other, system=system)


def test_cycle_detector_flags_periodic_contact_states_only():
    a, b, c = b"a", b"b", b"c"
    flat = [1.0] * 12
    assert active_set_cycle([a, b, c, a, b, c], flat) == 3
    assert active_set_cycle([c, a, b, a, b], flat[:5]) == 2
    # Settled (period 1), a single recurrence, or a repetition while the residual halves
    # over each period: not cycling.
    assert active_set_cycle([a, a, a, a, a], flat[:5]) == 0
    assert active_set_cycle([a, b, a, c], flat[:4]) == 0
    assert active_set_cycle([a, b, c, a, b, c], [2.0**-i for i in range(6)]) == 0


def test_active_set_cycling_raises_with_the_sample_and_the_residual():
    # A sparsely cemented sample on which full Newton steps (the plain primal-dual
    # active-set method) cycle between contact states: the Armijo line search is what
    # makes the contact iteration converge.
    p = make_packing(PackingParams(n_particles=80, seed=1))
    lat = build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=8, rho_m=0.02))
    params = SolveParams(loading="compression", kp_over_km=1.0)
    plain = SolveParams(loading="compression", kp_over_km=1.0, line_search="none")
    with pytest.raises(SolverError) as err:
        solve(lat, plain, name="sparse.nc")
    message = str(err.value)
    assert message.startswith("sparse.nc (compression): active-set cycling: the contact state")
    period = int(message.split("repeats every ")[1].split()[0])
    residual = float(message.split("relative residual stays at ")[1].split(";")[0])
    assert 2 <= period < plain.max_active_set_iterations // 2
    assert residual > plain.tolerance
    sol = solve(lat, params, name="sparse.nc")
    assert_balanced(lat, sol, params)
    assert sol.newton_iterations < params.max_active_set_iterations


def test_pair_forces_match_a_direct_sum_over_the_bonds_of_each_pair(lattice_80):
    lat = lattice_80
    result = run(lat, SolveParams(loading="compression"))
    c = result.contacts
    _, e = bond_geometry(lat)
    force = result.solution.bond_force
    pp = lat.node_particle
    bridge = lat.node_bridge
    checked = 0
    for m in range(0, c.p.size, 7):  # a sample of pairs, summed bond by bond
        p, q = c.p[m], c.q[m]
        on = {p: np.zeros(2), q: np.zeros(2)}
        for b in range(lat.bond_i.size):
            i, j = lat.bond_i[b], lat.bond_j[b]
            for a_, b_, sgn in ((i, j, 1.0), (j, i, -1.0)):  # force on a_ from the bond
                if pp[a_] not in (p, q):
                    continue
                other = q if pp[a_] == p else p
                if pp[b_] == other or (pp[b_] < 0 and sorted(bridge[b_]) == [p, q]):
                    on[pp[a_]] += sgn * force[b] * e[b]
        mean = 0.5 * (on[p] - on[q])
        np.testing.assert_allclose(c.force[m], mean, atol=1e-12)
        assert c.mismatch[m] == pytest.approx(np.linalg.norm(on[p] + on[q]), abs=1e-12)
        n = c.branch[m] / np.linalg.norm(c.branch[m])
        assert c.f_n[m] == pytest.approx(-mean @ n, abs=1e-12)
        assert c.f_t[m] == pytest.approx(mean @ np.array([-n[1], n[0]]), abs=1e-12)
        checked += 1
    assert checked > 20
    # Pairs joined only by contact bonds obey action-reaction exactly.
    bridged = {tuple(x) for x in bridge[bridge[:, 0] >= 0]}
    lone = np.array([(p, q) not in bridged for p, q in zip(c.p, c.q, strict=True)])
    assert lone.any() and np.all(c.mismatch[lone] <= 1e-12 * np.abs(c.f_n).max())
    assert np.mean(c.f_n > 0) > 0.5  # compression positive


def test_grain_on_one_platen_only_carries_no_stress(lattice_80):
    lat = lattice_80
    params = SolveParams(loading="tension")
    k = params.class_stiffness()[lat.bond_class]
    bottom_row = lat.node_particle[: lat.nx]
    grain = np.bincount(bottom_row[bottom_row >= 0]).argmax()  # the widest on the platen
    mine = lat.node_particle == grain
    cut = mine[lat.bond_i] != mine[lat.bond_j]  # held by the bottom platen alone
    sol = solve(lat, params, bond_stiffness=np.where(cut, 0.0, k))
    assert mine[: lat.nx].any() and not sol.loaded[mine].any()
    assert np.all(sol.bond_force[mine[lat.bond_i] | mine[lat.bond_j]] == 0.0)
    assert np.all(sol.reaction[mine] == 0.0)
    assert np.all(np.isfinite(sol.u))
    assert_balanced(lat, sol, params)


@pytest.mark.parametrize("backend", EXACT)
def test_singular_matrix_is_a_solver_error(backend):
    import scipy.sparse as sp

    full = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 2.0]])
    a = sp.csr_matrix(np.triu(full))  # the factorizations take the upper triangle
    f = linear.Factorization(a, backend)
    with pytest.raises(SolverError, match="singular"):
        f.factor(a.data)


@pytest.mark.parametrize("backend", EXACT)
def test_singular_system_of_a_sample_raises_or_balances_never_returns_out_of_balance(
    lattice_80, backend
):
    # A proximal stiffness far below round-off leaves the floppy modes (nodes on one bond,
    # hinged chains) of this sample singular. The system stays consistent (K positive
    # semidefinite, so K_fi u_i lies in the range of K_ff: the imposed displacements never
    # load a floppy mode), so a solver may raise or return a true equilibrium; never a
    # solution out of balance. Cholesky (PARDISO, CHOLMOD) meets a zero pivot and raises;
    # SuperLU's pivoting may raise (round-off in the tiny pivots blows the residual up) or
    # balance (scipy 1.17's does).
    params = SolveParams(loading="tension", solver=backend, regularization=1e-20)
    try:
        sol = solve(lattice_80, params, name="l80.nc")
    except SolverError as err:
        message = str(err)
        assert message.startswith("l80.nc (tension): ")
        assert "singular" in message or "did not converge" in message
        assert float(message.split("relative residual ")[1].split()[0].rstrip(")")) > 1e-9
        return
    assert backend == "superlu", f"{backend} returned from a zero pivot"
    # Balance checked independently: bond forces along the bonds plus the platen
    # reactions, summed at every node.
    _, e = bond_geometry(lattice_80)
    net = sol.reaction.copy()
    np.add.at(net, lattice_80.bond_i, sol.bond_force[:, None] * e)
    np.add.at(net, lattice_80.bond_j, -sol.bond_force[:, None] * e)
    scale = np.linalg.norm(sol.reaction)
    assert np.linalg.norm(net) <= params.tolerance * scale
    # No floppy node thrown off: nothing moves more than twice the top platen.
    assert np.abs(sol.u).max() < 2 * params.strain * lattice_80.height


def test_fixed_pattern_assembly_equals_the_sparse_product(lattice_80):
    import scipy.sparse as sp

    lat = lattice_80
    k = np.random.default_rng(0).uniform(0.0, 2.0, lat.bond_i.size)
    system = LatticeSystem(lat, k, 1e-3, "frictionless", "assembly")
    a = system.matrix(system.values(k, 0.3))
    full = (system.BT @ sp.diags(k) @ system.B).toarray()
    f = system.free
    expected = np.where(np.outer(f, f), full, 0.0)  # imposed dofs: identity rows
    expected[np.diag_indices_from(expected)] = np.where(f, np.diag(full) + 0.3, 1.0)
    np.testing.assert_allclose(a.toarray(), expected, atol=1e-13)
    # The contact bonds' part alone, added to the rest, gives the same values.
    c = np.flatnonzero(lat.bond_class == BOND_PP)
    where, what = system.values(k, 0.3, bonds=c)
    data = system.values(np.where(lat.bond_class == BOND_PP, 0.0, k), 0.3)
    np.add.at(data, where.ravel(), what.ravel())
    np.testing.assert_allclose(data, system.values(k, 0.3), atol=1e-13)
    # The pattern is the upper triangle, the diagonal first in every row.
    upper = system.pattern.tocoo()
    assert np.all(upper.col >= upper.row)
    assert np.array_equal(system.pattern.indices[system.diagonal], np.arange(2 * lat.node_x.size))


@pytest.mark.parametrize("seed", range(6))
def test_line_search_meets_armijo_on_the_directly_summed_energy(seed):
    # The step length works from sums that split off the unilateral bonds; checked here
    # against the energy summed bond by bond, on steps long enough to be shortened.
    rng = np.random.default_rng(seed)
    m = 400
    delta, k = rng.standard_normal(m), rng.uniform(0.5, 2.0, m)
    unilateral = rng.random(m) < 0.5
    k[rng.random(m) < 0.05] = 0.0  # broken bonds
    grad = k * np.where(unilateral, np.minimum(delta, 0.0), delta)
    # Three to ten times the gradient: past the minimum along the step (bond stiffnesses
    # of 0.5-2 put it within 2 / k of the start), so the full step must be cut.
    step = -(3.0 + 7.0 * rng.random()) * grad + 0.3 * rng.standard_normal(m)
    slope = float(grad @ step)
    assert slope < 0.0

    def armijo(t):
        return bond_energy(delta + t * step, k, unilateral) <= (
            bond_energy(delta, k, unilateral) + 1e-4 * t * slope + 1e-12
        )

    assert not armijo(1.0)  # the full step overshoots
    t = step_length(delta, step, k, unilateral, slope)
    assert 1e-10 < t < 1.0
    assert armijo(t)
    assert not armijo(2.0 * t)  # the longer trial was rightly refused
