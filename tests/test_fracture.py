"""Event-driven fracture: analytic first event, exactness against fresh solves, trends."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from checks import balance
from test_solver import homogeneous_lattice

from lemsim import cli
from lemsim.fracture import fracture
from lemsim.krylov import KrylovSolver
from lemsim.lattice import (
    BOND_M,
    BOND_P,
    BOND_PM,
    MATRIX,
    Lattice,
    LatticeParams,
    SampleParticles,
    build_lattice,
)
from lemsim.linear import Factorization, SolverError
from lemsim.lowrank import LowRankSolver
from lemsim.packing import make_packing
from lemsim.params import FractureParams, PackingParams, SolveParams
from lemsim.sawtooth import equivalent_end, sawtooth_dissipation
from lemsim.solver import (
    LatticeSystem,
    bond_geometry,
    connected_to_both,
    factorization_for,
    solve,
)

STRONG = 1.0  # a threshold no bond of these samples reaches


@pytest.fixture(scope="module")
def packing_100():
    return make_packing(PackingParams(n_particles=100, seed=1))


def lattice_of(packing, rho_m, nd=8):
    p = packing
    return build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=nd, rho_m=rho_m))


@pytest.fixture(scope="module")
def lattice_05(packing_100):
    return lattice_of(packing_100, 0.05)


@pytest.fixture(scope="module")
def lattice_12(packing_100):
    return lattice_of(packing_100, 0.12)


def first_break(lat: Lattice, inner: np.ndarray, loading: str, k: float, f: float):
    """The first event of ``lat`` with one threshold ``f`` (tension and compression) on the
    bonds ``inner`` (class m) and one no bond reaches elsewhere (class p), every class of
    stiffness ``k``, bilateral contacts; returns the lattice, the solve's parameters and it."""
    lat = dataclasses.replace(lat, bond_class=np.where(inner, BOND_M, BOND_P).astype(np.int8))
    params = SolveParams(loading=loading, contact_law="bilateral", kp_over_km=1.0, k_m=k,
                         k_pm=k, k_pp=k)  # fmt: skip
    fp = FractureParams(tension_m=f, compression_m=f, tension_p=STRONG, compression_p=STRONG,
                        max_events=1)  # fmt: skip
    return lat, params, fracture(lat, params, fp)


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_first_event_of_a_homogeneous_lattice_is_the_analytic_one(loading):
    # Uniaxial stress in a triangular lattice with nu = 1/3: the +-60 degree bonds are
    # strained by 2/3 of the imposed strain (the horizontal ones by -1/3), so with one
    # threshold f for tension and compression the first bond breaks at
    # lambda = f / (k a 2/3 strain), in tension under tension and in compression under
    # compression. The free edges perturb the field within a few spacings, so the bonds
    # there get a threshold no bond reaches (class p, same stiffness).
    lat = homogeneous_lattice(16.0, 16.0, 0.25)
    a = lat.spacing
    xm = 0.5 * (lat.node_x[lat.bond_i] + lat.node_x[lat.bond_j])
    ym = 0.5 * (lat.node_y[lat.bond_i] + lat.node_y[lat.bond_j])
    margin = 16 * a
    inner = (xm > margin) & (xm < 16 - margin) & (ym > margin) & (ym < lat.node_y.max() - margin)
    k, f = 2.0, 1e-3
    lat, params, result = first_break(lat, inner, loading, k, f)
    expected = f / (2.0 / 3.0 * params.strain)  # thresholds are in units of k_m a
    assert result.load_factor[0] == pytest.approx(expected, rel=0.01)
    b = result.bond[0]
    _, e = bond_geometry(lat)
    assert abs(e[b, 1]) == pytest.approx(math.sqrt(3) / 2)  # a +-60 degree bond
    assert bool(result.compressive[0]) == (loading == "compression")
    # Linear up to the first event, with the solver's effective modulus (2 k / sqrt 3).
    sol = solve(lat, params)
    modulus = sol.f_top / lat.width / sol.strain
    assert result.stress[0] / result.strain[0] == pytest.approx(modulus, rel=1e-9)
    assert result.effective_modulus == pytest.approx(modulus, rel=1e-9)
    assert modulus == pytest.approx(2 * k / math.sqrt(3), rel=0.01)


@pytest.mark.parametrize("teeth", [1, 4])
@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_every_tenth_event_equals_a_fresh_solve_of_the_damaged_lattice(lattice_05, loading,
                                                                       teeth):  # fmt: skip
    lat = lattice_05
    # Tight tolerances on both sides: bond forces of a damaged sample resolve soft parts (a
    # grain on a thin bridge) only as well as the out-of-balance force is reduced.
    params = SolveParams(loading=loading, tolerance=1e-10)
    k = params.class_stiffness()[lat.bond_class]
    checked: list[tuple[int, float, float]] = []
    pos = np.column_stack([lat.node_x, lat.node_y])
    out_of_balance: list[float] = []

    def check(event, force, broken, elongation, stiffness) -> None:
        assert np.array_equal(stiffness == 0.0, broken)
        assert np.all(stiffness <= k)
        # Every event's equilibrium, recomputed from its bond forces alone.
        out_of_balance.append(balance(pos, lat.bond_i, lat.bond_j, force, lat.nx, lat.ny)[0])
        if event % 10 != 9:
            return
        fresh = solve(lat, params, bond_stiffness=stiffness)
        scale = np.abs(fresh.bond_force).max()
        checked.append((event, float(np.abs(force - fresh.bond_force).max() / scale),
                        fresh.f_top / lat.width))  # fmt: skip

    fp = FractureParams(refactor_period=16, max_events=120, teeth=teeth, crack_opening=5e-4)
    result = fracture(lat, params, fp, callback=check)
    assert result.bond.size >= 30 and len(checked) >= 3
    assert result.factorizations > 2  # the refactorizations and the low-rank path both ran
    # Softened bonds widen the stiffness contrasts, and the forces' round-off with them.
    bound = 1e-8 if teeth == 1 else 3e-8
    for event, error, sigma in checked:
        assert error <= bound, f"event {event}: bond forces off by {error:.2e}"
        after = result.stress_after[event] / result.load_factor[event]
        assert after == pytest.approx(sigma, rel=bound, abs=1e-12 * abs(result.stress[0]))
    assert len(out_of_balance) == result.bond.size
    assert max(out_of_balance) <= params.tolerance
    # The log's residuals are those of the forces it was left with (to round-off).
    np.testing.assert_allclose(result.residual, out_of_balance, rtol=1e-3, atol=1e-15)
    # The log: each event meets a threshold, a tensile one that of the bond's tooth; a bond
    # steps down its teeth in order and breaks at most once, for good at its last tooth or
    # at a compressive break.
    t_cls, c_cls = fp.thresholds()
    unit = params.k_m * lat.spacing
    tensile = ~result.compressive
    step = np.ones(result.bond.size, dtype=bool)
    for b in np.unique(result.bond):
        mine = np.flatnonzero(result.bond == b)
        teeth_seen = result.tooth[mine]
        last_final = teeth_seen[-1] == teeth
        expected = np.arange(1, mine.size + 1)
        if last_final and result.compressive[mine[-1]]:
            expected[-1] = teeth  # a compressive break is for good from any tooth
        assert np.array_equal(teeth_seen, expected), (b, teeth_seen)
        step[mine[-1]] = not last_final
        assert bool(result.broken[b]) == last_final
    before = np.array([np.sum(result.bond[:e] == b) for e, b in enumerate(result.bond)])
    cls = result.bond_class
    threshold = np.where(tensile, t_cls[cls] * unit * (1.0 - before / teeth),
                         -c_cls[cls] * unit)  # fmt: skip
    np.testing.assert_allclose(result.force, threshold, rtol=1e-9)
    assert np.array_equal(np.flatnonzero(result.broken), np.flatnonzero(result.break_event >= 0))
    assert np.array_equal(result.bond[result.break_event[result.broken]],
                          np.flatnonzero(result.broken))  # fmt: skip
    if teeth == 1:
        assert np.unique(result.bond).size == result.bond.size
    else:
        assert step.any()  # some bonds stepped down a tooth and carried on


def chain(spacing: float) -> Lattice:
    """Three nodes on a vertical line: a matrix bond (bottom) in series with a grain bond."""
    n = 3
    return Lattice(
        nx=1, ny=n, spacing=spacing, width=1.0, height=2 * spacing, node_x=np.zeros(n),
        node_y=spacing * np.arange(n), node_phase=np.full(n, MATRIX, dtype=np.int8),
        node_particle=np.full(n, -1), node_bridge=np.full((n, 2), -1),
        node_d1=np.full(n, np.nan), node_d2=np.full(n, np.nan), bond_i=np.array([0, 1]),
        bond_j=np.array([1, 2]), bond_class=np.array([BOND_M, BOND_P], dtype=np.int8),
        particles=SampleParticles(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int)),
        rho_m=1.0, pore_fraction=1.0,
    )  # fmt: skip


def corners(limit: float, end: float, teeth: int, spacing: str) -> tuple[np.ndarray, np.ndarray]:
    """The teeth's corners ``(delta_i, F_i / F_t)``, i = 0 ... teeth - 1, as the law states
    them: on the straight line from ``(limit, 1)`` to ``(end, 0)``, at elongations evenly
    spaced (uniform) or in geometric progression from ``limit`` to ``end``."""
    x = np.arange(teeth) / teeth
    delta = limit + x * (end - limit) if spacing == "uniform" else limit * (end / limit) ** x
    return delta, (end - delta) / (end - limit)


def dissipated_area(limit: float, end: float, teeth: int, spacing: str) -> float:
    """Energy one bond dissipates down its teeth (per F_t): the area its path encloses.

    The path, drawn point by point: up the intact line to the first corner, down at fixed
    elongation to the next tooth's secant line, up that line to its corner, ..., down to
    zero force at the last, back to the origin along the axis. Shoelace formula.
    """
    delta, force = corners(limit, end, teeth, spacing)
    secant = np.append(force / delta, 0.0)
    path = [(0.0, 0.0)]
    for i in range(teeth):
        path += [(delta[i], force[i]), (delta[i], secant[i + 1] * delta[i])]
    x, y = np.array(path).T
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def end_by_area(limit: float, w_c: float, teeth: int, spacing: str) -> float:
    """The end of the teeth's line at which they dissipate ``w_c / 2``, by bisection."""
    lo, hi = w_c, 64.0 * w_c
    assert dissipated_area(limit, lo, teeth, spacing) < 0.5 * w_c
    assert dissipated_area(limit, hi, teeth, spacing) > 0.5 * w_c
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if dissipated_area(limit, mid, teeth, spacing) < 0.5 * w_c else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize(("teeth", "spacing"), [(2, "uniform"), (5, "uniform"), (5, "geometric")])
def test_a_sawtooth_bond_follows_its_teeth_and_dissipates_the_softening_energy(teeth, spacing):
    # A matrix bond (stiffness k_m = 1, threshold F_t) in series with a grain bond of
    # stiffness k_p that never breaks, clamped between the platens. The matrix bond steps
    # down its teeth one event each, at the corners (delta_i, F_i) of corners(): the chain
    # then carries F_i and is stretched by delta_i + F_i / k_p. The line's end is the one
    # that makes the teeth dissipate F_t w_c / 2 (end_by_area, from the enclosed area: an
    # independent route to equivalent_end's). The log's released energy (each event's drop
    # of F L / 2 at the lift L) is the work the platens put in along the chain's own
    # saw-tooth (stiffness K_i = 1 / (1 / k_i + 1 / k_p) at tooth i), at any k_p; with a
    # grain bond 1e4 times stiffer it is the linear-softening area F_t w_c / 2.
    a, w_c, t_m = 0.1, 1e-3, 1e-3
    f_t, limit = t_m * a, t_m * a  # k_m = 1
    end = end_by_area(limit, w_c, teeth, spacing)
    assert float(equivalent_end(np.array([limit]), w_c, teeth, spacing)[0]) == pytest.approx(
        end, rel=1e-10
    )
    assert sawtooth_dissipation(limit, end, teeth, spacing) == pytest.approx(0.5 * w_c, rel=1e-10)
    assert end > w_c  # the teeth cut corners: their line must reach past w_c
    lat = chain(a)
    fp = FractureParams(tension_m=t_m, tension_p=5e-3, stop_fraction=0.0, teeth=teeth,
                        crack_opening=w_c, tooth_spacing=spacing)  # fmt: skip
    delta, share = corners(limit, end, teeth, spacing)
    force = f_t * share
    for kp in (1.0, 1e4):
        params = SolveParams(loading="tension", contact_law="bilateral", kp_over_km=kp,
                             platens="clamped", tolerance=1e-9)  # fmt: skip
        r = fracture(lat, params, fp)
        assert r.status == "disconnected"
        assert np.array_equal(r.bond, np.zeros(teeth)) and np.array_equal(
            r.tooth, np.arange(1, teeth + 1)
        )
        assert np.array_equal(r.broken, [True, False]) and np.array_equal(r.bond_tooth, [teeth, 0])
        np.testing.assert_allclose(r.stress, force / lat.width, rtol=1e-7)
        lift = delta + force / kp
        np.testing.assert_allclose(r.strain, lift / (2 * a), rtol=1e-7)
        chain_k = 1.0 / (delta / force + 1.0 / kp)  # K_i, then 0 once broken
        work = 0.5 * np.sum(chain_k * (lift**2 - np.append(0.0, lift[:-1]) ** 2))
        released = float(np.sum(0.5 * r.strain * 2 * a * (r.stress - r.stress_after) * lat.width))
        assert released == pytest.approx(work, rel=1e-6)
        if kp == 1e4:  # (a soft grain bond stretches the matrix bond at each drop: more)
            assert released == pytest.approx(0.5 * f_t * w_c, rel=3e-4)
    # The brittle law on the same stiff chain releases only the elastic energy.
    r = fracture(lat, params, dataclasses.replace(fp, teeth=1))
    assert r.bond.size == 1 and r.tooth[0] == 1
    released = float(0.5 * r.strain[0] * 2 * a * (r.stress[0] - r.stress_after[0]))
    assert released == pytest.approx(0.5 * f_t * limit, rel=3e-4)


def test_geometric_teeth_keep_a_ductile_bond_from_a_brittle_first_step():
    # At fixed lift, the chain of test_a_sawtooth_bond... keeps the share K_{i+1} / K_i of
    # its force at a step, K_i = 1 / (delta_i / F_i + 1 / k_p) its stiffness at tooth i.
    # With k_p -> inf that is F_{i+1} delta_i / (delta_{i+1} F_i): for 5 uniform teeth at
    # the ductility w_c / (F_t / k) = 23 of the pipeline's interface bonds, whose line ends
    # at e = end / limit, 0.8 / (1 + (e - 1) / 5) = 0.091 at the first step (nearly
    # brittle: the bond must then stretch 5x to take the force back); geometric teeth keep
    # 40-45 % at each of their first three. The energy each bond dissipates is the same.
    a, t_m = 0.1, 1e-3
    limit, w_c, kp = t_m * a, 23 * t_m * a, 1e4
    params = SolveParams(loading="tension", contact_law="bilateral", kp_over_km=kp,
                         platens="clamped", tolerance=1e-9)  # fmt: skip
    shares = {}
    for spacing in ("uniform", "geometric"):
        fp = FractureParams(tension_m=t_m, tension_p=5e-3, stop_fraction=0.0, teeth=5,
                            crack_strain=23 * t_m, tooth_spacing=spacing)  # fmt: skip
        r = fracture(chain(a), params, fp)
        assert r.bond.size == 5 and r.status == "disconnected"
        shares[spacing] = r.stress_after / r.stress
        end = end_by_area(limit, w_c, 5, spacing)
        delta, share = corners(limit, end, 5, spacing)
        force = t_m * a * share  # F_t = t_m k_m a
        chain_k = np.append(1.0 / (delta / force + 1.0 / kp), 0.0)
        np.testing.assert_allclose(shares[spacing], chain_k[1:] / chain_k[:-1], rtol=1e-6,
                                   atol=1e-9)  # fmt: skip
        stiff = np.append(force / delta, 0.0)  # the rigid-grain limit
        np.testing.assert_allclose(shares[spacing], stiff[1:] / stiff[:-1], rtol=2e-3,
                                   atol=1e-9)  # fmt: skip
        released = float(np.sum(0.5 * r.strain * 2 * a * (r.stress - r.stress_after)))
        assert released == pytest.approx(0.5 * t_m * a * w_c, rel=3e-4)
    e = end_by_area(limit, w_c, 5, "uniform") / limit
    assert 0.8 / (1 + (e - 1) / 5) == pytest.approx(0.0913, abs=5e-5)
    assert shares["uniform"][0] == pytest.approx(0.8 / (1 + (e - 1) / 5), rel=2e-3)
    assert np.all((shares["geometric"][:3] > 0.38) & (shares["geometric"][:3] < 0.47))


def test_a_crack_strain_gives_every_spacing_the_same_bond_response():
    # crack_strain sets w_c = crack_strain * a. On the chain of one matrix bond (length a,
    # threshold F_t = t_m k_m a) the teeth's elongations are then all proportional to a:
    # the strain at each event and the bond force over the spacing are the same at a and
    # a / 2, and each run dissipates F_t w_c / 2 (proportional to a^2). With a fixed
    # crack_opening instead, the strains at the teeth differ between the two spacings.
    teeth, eps, t_m = 4, 8e-3, 1e-3
    fp = FractureParams(tension_m=t_m, tension_p=5e-3, stop_fraction=0.0, teeth=teeth,
                        crack_strain=eps)  # fmt: skip
    params = SolveParams(loading="tension", contact_law="bilateral", kp_over_km=1e4,
                         platens="clamped", tolerance=1e-9)  # fmt: skip
    runs = {a: fracture(chain(a), params, fp) for a in (0.1, 0.05)}
    for a, r in runs.items():
        assert fp.crack_opening_at(a) == eps * a
        lift = r.strain * 2 * a
        released = float(np.sum(0.5 * lift * (r.stress - r.stress_after)))  # width 1
        assert released == pytest.approx(0.5 * t_m * a * eps * a, rel=3e-4)
    coarse, fine = runs[0.1], runs[0.05]
    assert np.array_equal(coarse.tooth, fine.tooth)
    np.testing.assert_allclose(fine.strain, coarse.strain, rtol=1e-9)
    np.testing.assert_allclose(fine.stress / 0.05, coarse.stress / 0.1, rtol=1e-9)
    fixed = dataclasses.replace(fp, crack_strain=0.0, crack_opening=eps * 0.1)
    other = fracture(chain(0.05), params, fixed)
    assert np.all(np.abs(other.strain[1:] / coarse.strain[1:] - 1.0) > 0.5)
    # The crack_strain run and a crack_opening of eps * a on the same lattice are one run.
    same = fracture(chain(0.1), params, fixed)
    assert np.array_equal(same.strain, coarse.strain)


@pytest.mark.slow
def test_with_the_sawtooth_law_the_tensile_strength_holds_under_refinement():
    # 40-disk samples (seeds 1-3), rho_m 0.12, k_p 25 k_m, contact zones of 0.05 d,
    # tension to half the peak, from 12 to 16 nodes per diameter. The local elastic-brittle
    # criterion sees the bridges' edge singularities at the scale of a spacing, and the
    # seed-mean strength falls by 13 % here (7 %, 10 % a step on the 100-disk convergence
    # samples); five teeth with a crack opening of 3e-4 d give every bond the same
    # fracture energy per unit crack length, and the strength moves by 3 %.
    def mean_strength(nd: int, teeth: int) -> float:
        peaks = []
        for seed in (1, 2, 3):
            p = make_packing(PackingParams(n_particles=40, seed=seed))
            lat = build_lattice(p.x, p.radius, p.box, LatticeParams(
                nodes_per_diameter=nd, rho_m=0.12, contact_gap=0.05))  # fmt: skip
            fp = FractureParams(tension_pm=5e-4, stop_fraction=0.5, teeth=teeth,
                                crack_opening=3e-4 if teeth > 1 else 0.0)  # fmt: skip
            peaks.append(fracture(lat, SolveParams(loading="tension"), fp).peak_stress)
        return float(np.mean(peaks))

    brittle = mean_strength(16, 1) / mean_strength(12, 1) - 1.0
    sawtooth = mean_strength(16, 5) / mean_strength(12, 5) - 1.0
    assert abs(sawtooth) < 0.05, sawtooth
    assert abs(brittle) > 0.08, brittle


def test_a_crack_opening_below_a_bonds_elastic_limit_is_refused(lattice_05):
    # At 8 nodes per diameter a matrix bond with tension_m = 1e-3 gives up at an
    # elongation of 1e-3 a = 1.25e-4 mean diameters: a softening line cannot end before.
    fp = FractureParams(teeth=3, crack_opening=1e-4, max_events=1)
    with pytest.raises(ValueError, match=r"crack_opening: .*up to 0\.000125 .*\(m bonds"):
        fracture(lattice_05, SolveParams(), fp)


def test_a_crack_strain_below_a_bonds_elastic_strain_is_refused(lattice_05):
    # The matrix bonds' elastic strain is tension_m / k_m = 1e-3 at every spacing.
    fp = FractureParams(teeth=3, crack_strain=8e-4, max_events=1)
    with pytest.raises(ValueError, match=r"crack_strain: .*up to 0\.001 .*\(m bonds.*got 0\.0008"):
        fracture(lattice_05, SolveParams(), fp)


def test_breaking_stops_with_a_clear_status_when_the_sample_disconnects(lattice_05):
    params = SolveParams(loading="tension")
    result = fracture(lattice_05, params, FractureParams(stop_fraction=0.0))
    assert result.status == "disconnected"
    # No path of load-carrying bonds (forces above round-off) joins the platens.
    lat = lattice_05
    noise = 1e-9 * np.abs(result.intact.bond_force).max()
    carrying = ~result.broken & (np.abs(result.bond_force) > noise)
    system = LatticeSystem(lat, params.class_stiffness()[lat.bond_class], params.strain,
                           params.platens, "x")  # fmt: skip
    both = connected_to_both(lat.node_x.size, lat.bond_i, lat.bond_j, carrying, system.bottom,
                             system.top)  # fmt: skip
    assert not (both[lat.bond_i] & both[lat.bond_j] & carrying).any()
    assert abs(result.stress_after[-1]) <= 1e-8 * np.abs(result.stress).max()
    assert np.all(np.isfinite(result.stress)) and np.all(np.isfinite(result.bond_force))


def test_fracture_trends_on_a_small_seeded_grid(lattice_05, lattice_12):
    fp = FractureParams(stop_fraction=0.5)
    weak = FractureParams(stop_fraction=0.5, tension_pm=1e-4, tension_m=1e-3)
    strong = FractureParams(stop_fraction=0.5, tension_pm=1e-2, tension_m=1e-3)
    tension, compression = SolveParams(loading="tension"), SolveParams(loading="compression")
    # The tensile strength grows with the matrix fraction.
    t05, t12 = fracture(lattice_05, tension, fp), fracture(lattice_12, tension, fp)
    assert t12.peak_stress > 1.5 * t05.peak_stress > 0
    # Compression strength exceeds tension strength.
    c12 = fracture(lattice_12, compression, fp)
    assert -c12.peak_stress > 2.0 * t12.peak_stress
    # A weak interface: the pm bonds make most of the breaks; a strong one: the matrix.
    w, s = fracture(lattice_12, tension, weak), fracture(lattice_12, tension, strong)
    assert np.mean(w.bond_class == BOND_PM) > 0.8
    assert np.mean(s.bond_class == BOND_PM) < 0.5
    assert np.mean(s.bond_class == BOND_M) > np.mean(w.bond_class == BOND_M)


def test_held_strain_softening_ends_where_the_held_stress_falls_not_at_a_dip():
    # The events do not depend on the stopping rule, only where the log ends, so a
    # next_break run is a prefix of a held_strain one. In compression next_break ends at a
    # dip of the saw-tooth (a cascade at falling load) while the sample keeps nearly all
    # its stiffness; held_strain ends at the first event after which the stress carried at
    # the largest strain reached, lambda_max times the unit strain's with the bonds left,
    # is below stop_fraction of the peak.
    lat = lattice_of(make_packing(PackingParams(n_particles=40, seed=1)), 0.12)
    compression = SolveParams(loading="compression")
    fp = FractureParams(stop_fraction=0.3, critical_distance=0.25, average_over="all")
    dip = fracture(lat, compression, fp)
    held = fracture(lat, compression, dataclasses.replace(fp, softening="held_strain"))
    n = dip.bond.size
    assert dip.status == held.status == "softened"
    assert held.bond.size > 2 * n and np.array_equal(held.bond[:n], dip.bond)
    assert held.stress[:n].tobytes() == dip.stress.tobytes()
    secant = dip.stress_after[-1] / dip.strain[-1] / dip.effective_modulus
    assert secant > 0.6
    lam_max = np.maximum.accumulate(held.load_factor)
    carried = np.abs(lam_max * held.stress_after / held.load_factor)
    peak = np.maximum.accumulate(np.abs(held.stress))
    above = carried >= 0.3 * peak
    assert above[:-1].all() and not above[-1]
    assert -held.peak_stress > -dip.peak_stress  # the envelope went on rising


def low_rank_system(lat, capacity, batch=1):
    """A lattice's system, its stiffnesses, ``B`` on the free dofs, and a factorized
    LowRankSolver (SuperLU, regularization 1e-6)."""
    k = SolveParams().class_stiffness()[lat.bond_class]
    system = LatticeSystem(lat, k, -1e-3, "frictionless", "x")
    bf = (system.B @ sp.diags(system.free.astype(float))).tocsr()
    lr = LowRankSolver(Factorization(system.pattern, "superlu"), bf, capacity, batch)
    lr.reset(system.values(k, 1e-6))
    return system, k, bf, lr


@pytest.mark.parametrize("path", ["low-rank", "krylov"])
def test_low_rank_solver_matches_a_factorization_of_the_modified_matrix(lattice_05, path):
    # The Woodbury update of a factorization and CG on an AMG hierarchy of the unmodified
    # matrix both solve the modified one: against SuperLU of that matrix, assembled.
    system, k, bf, lr = low_rank_system(lattice_05, capacity=40)
    if path == "krylov":
        lr = KrylovSolver(factorization_for(lattice_05, system, "amg"), bf, 40, 500)
        lr.reset(system.values(k, 1e-6))
    free, eps = system.free, 1e-6
    rng = np.random.default_rng(5)
    kk = k.copy()
    bonds = rng.choice(np.flatnonzero(k > 0), 30, replace=False)
    for chunk in np.array_split(bonds, 6):  # breaks, then some restored or stiffened
        dk = np.where(rng.random(chunk.size) < 0.7, -kk[chunk], 0.5 * kk[chunk])
        kk[chunk] += dk
        lr.add(chunk, dk)
    again = bonds[:5]  # modify held columns a second time (one back to its stiffness)
    dk = k[again] - kk[again]
    kk[again] += dk
    pos = lr.add(again, dk)
    a = system.matrix(system.values(kk, eps))
    v = np.where(free, rng.standard_normal(free.size), 0.0)
    tol = 1e-8 if path == "low-rank" else 1e-6  # CG asked for a residual of 1e-9
    x = lr.solve(v, 1e-9)
    ref = spla.spsolve(a.tocsc(), v)
    assert np.linalg.norm(x - ref) <= tol * np.linalg.norm(ref)
    c = rng.standard_normal(again.size)
    y = lr.solve_columns(pos, c, 1e-9)
    ref = spla.spsolve(a.tocsc(), bf[again].T @ c)
    assert np.linalg.norm(y - ref) <= tol * np.linalg.norm(ref)
    if path == "krylov":  # asked for less, it does less, and says so
        coarse = lr.solve(v, 1e-3)
        assert 1e-8 < np.linalg.norm(a @ coarse - v) <= 1e-3 * np.linalg.norm(v)
        assert lr.pairs == 3 and lr.cg_iterations > 0 and lr.worst <= 1e-3


def test_cached_low_rank_columns_are_exact_and_cost_no_solve(lattice_05):
    # Columns fetched ahead are A0^-1 g; carried across a refactorization they are K^-1 g
    # of the new base K; taken back into W they give the same solves as fresh ones.
    system, k, bf, lr = low_rank_system(lattice_05, capacity=24, batch=6)
    free, eps = system.free, 1e-6
    rng = np.random.default_rng(7)
    pool = rng.choice(np.flatnonzero(k > 0), 40, replace=False)
    first, ahead = pool[:4], pool[4:20]
    kk = k.copy()
    dk = -0.5 * kk[first]
    kk[first] += dk
    lr.add(first, dk, lambda: ahead)  # 4 columns solved, 2 fetched ahead
    assert lr.pairs == 6 and set(lr.cached) == set(ahead[:2])

    def exact(values, bonds):
        return spla.spsolve(system.matrix(values).tocsc(), bf[bonds].T.toarray())

    cols = lr._cache[:, lr._slot_of[ahead[:2]]]
    ref = exact(system.values(k, eps), ahead[:2])
    assert np.abs(cols - ref).max() <= 1e-9 * np.abs(ref).max()
    keep = np.concatenate([first[:2], ahead[:2], pool[30:]])  # the last ones: not known
    lr.reset(system.values(kk, eps), keep=keep)
    assert set(lr.cached) == set(keep[:4]) and lr.rank == 0
    cols = lr._cache[:, lr._slot_of[keep[:4]]]
    ref = exact(system.values(kk, eps), keep[:4])
    assert np.abs(cols - ref).max() <= 1e-9 * np.abs(ref).max()
    pairs = lr.pairs
    again = keep[:3]
    dk = -0.3 * kk[again]
    kk[again] += dk
    pos = lr.add(again, dk)
    assert lr.pairs == pairs and lr.reused == 3
    a = system.matrix(system.values(kk, eps)).tocsc()
    v = np.where(free, rng.standard_normal(free.size), 0.0)
    ref = spla.spsolve(a, v)
    assert np.linalg.norm(lr.solve(v) - ref) <= 1e-8 * np.linalg.norm(ref)
    c = rng.standard_normal(again.size)
    ref = spla.spsolve(a, bf[again].T @ c)
    assert np.linalg.norm(lr.solve_columns(pos, c) - ref) <= 1e-8 * np.linalg.norm(ref)


@pytest.mark.parametrize("period", [3, 12])  # fewer columns held than a batch fetches, more
def test_fetching_ahead_and_carrying_columns_leave_the_event_log_unchanged(lattice_12, period,
                                                                          monkeypatch):  # fmt: skip
    # Today's loop with and without the column cache: refactorized only when an event
    # overflows the capacity, one column per solve, nothing carried. The same bonds at the
    # same teeth, the same load factors to the Newton tolerance.
    from lemsim import fracture as fr
    from lemsim import lowrank

    params = SolveParams(loading="compression", tolerance=1e-12)
    fp = FractureParams(max_events=150, refactor_period=period, teeth=5, crack_strain=6e-3,
                        tooth_spacing="geometric", stop_fraction=0.0)  # fmt: skip
    used = []
    reset = lowrank.LowRankSolver.reset

    def counting(self, data, keep=None):
        reset(self, data, keep)
        used.append((self.carried, self.reused))

    monkeypatch.setattr(lowrank.LowRankSolver, "reset", counting)
    fast = fracture(lattice_12, params, fp)
    carried, reused = used[-1]
    used.clear()
    with monkeypatch.context() as m:
        m.setattr(fr, "AHEAD", 1)
        m.setattr(fr, "_refactor_when_full", lambda *args: None)
        plain = fracture(lattice_12, params, fp)
    assert carried > 0 and reused > 0 and used[-1] == (0, 0)
    assert fast.bond.size == plain.bond.size == 150
    assert np.array_equal(fast.bond, plain.bond) and np.array_equal(fast.tooth, plain.tooth)
    assert (fast.tooth > 1).sum() > 20  # bonds stepping down again: the carried columns
    np.testing.assert_allclose(fast.load_factor, plain.load_factor, rtol=1e-8)
    np.testing.assert_allclose(fast.bond_force, plain.bond_force, rtol=0,
                               atol=1e-8 * np.abs(plain.bond_force).max())  # fmt: skip


def test_fracture_is_deterministic(lattice_05):
    params, fp = SolveParams(loading="tension"), FractureParams(max_events=20)
    a, b = fracture(lattice_05, params, fp), fracture(lattice_05, params, fp)
    assert np.array_equal(a.bond, b.bond)
    assert a.stress.tobytes() == b.stress.tobytes()
    assert a.bond_force.tobytes() == b.bond_force.tobytes()


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"tension_pm": 0.0}, "tension_pm"),
        ({"compression_m": -1e-3}, "compression_m"),
        ({"stop_fraction": 1.0}, "stop_fraction"),
        ({"max_events": 0}, "max_events"),
        ({"refactor_period": 2.5}, "refactor_period"),
        ({"softening": "peak"}, "softening"),
        ({"average_over": "broken"}, "average_over"),
        ({"teeth": 0}, "teeth"),
        ({"teeth": 2.0}, "teeth"),
        ({"crack_opening": -1e-3}, "crack_opening"),
        ({"teeth": 3}, "crack_opening"),
        ({"crack_strain": -1e-3}, "crack_strain"),
        ({"crack_strain": float("nan")}, "crack_strain"),
        ({"teeth": 3, "crack_opening": 3e-4, "crack_strain": 6e-3}, "crack_strain"),
        ({"tooth_spacing": "log"}, "tooth_spacing"),
    ],
)
def test_bad_fracture_parameters_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        FractureParams(**kwargs)


def test_active_set_cycling_after_an_event_raises_with_the_event_and_the_residual():
    # Full Newton steps (line_search none) cycle while restoring equilibrium after the 15th
    # break of this sparsely cemented sample; the default damped steps do not.
    p = make_packing(PackingParams(n_particles=40, seed=2))
    lat = build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=8, rho_m=0.03))
    fparams = FractureParams(max_events=300)
    params = SolveParams(loading="compression")
    plain = dataclasses.replace(params, line_search="none")
    with pytest.raises(SolverError) as err:
        fracture(lat, plain, fparams, name="weak.nc")
    message = str(err.value)
    assert message.startswith("weak.nc (compression, fracture): after event ")
    assert "active-set cycling: the contact state repeats every " in message
    residual = float(message.split("relative residual stays at ")[1].split(";")[0])
    assert residual > params.tolerance
    event = int(message.split("after event ")[1].split(":")[0])
    pos = np.column_stack([lat.node_x, lat.node_y])
    out_of_balance: list[float] = []

    def check(event, force, broken, elongation, stiffness) -> None:
        out_of_balance.append(balance(pos, lat.bond_i, lat.bond_j, force, lat.nx, lat.ny)[0])

    result = fracture(lat, params, fparams, name="weak.nc", callback=check)
    assert result.status in ("softened", "disconnected")
    assert result.load_factor.size > event
    assert len(out_of_balance) == result.load_factor.size
    assert max(out_of_balance) <= params.tolerance


@pytest.mark.parametrize(
    ("dimension", "loading", "events"), [(2, "compression", 60), (3, "compression", 30)]
)
def test_the_iterative_path_breaks_the_same_bonds_as_the_direct_one(lattice_05, lattice_3d,
                                                                   dimension, loading,
                                                                   events):  # fmt: skip
    # CG on an AMG hierarchy (rebuilt every 16 changes, so several times here), each step
    # solved only as far as the Newton tolerance needs, against the held factorization:
    # the same bonds at the same teeth, the load factors and forces to 1e-6. (In tension
    # this 2D sample has two bonds that reach their threshold together at event 7, which
    # either path may take first.)
    lat = lattice_05 if dimension == 2 else lattice_3d
    fp = FractureParams(max_events=events, teeth=5, crack_strain=6e-3,
                        tooth_spacing="geometric", stop_fraction=0.0)  # fmt: skip
    direct = fracture(lat, SolveParams(loading=loading, solver="superlu"), fp)
    krylov = fracture(lat, SolveParams(loading=loading, solver="amg"), fp)
    assert direct.backend == "superlu" and krylov.backend == "amg"
    assert krylov.bond.size == direct.bond.size == events
    assert np.array_equal(krylov.bond, direct.bond)
    assert np.array_equal(krylov.tooth, direct.tooth) and (direct.tooth > 1).any()
    assert direct.contacts_changed.sum() > 0  # contacts opened or closed on the way
    np.testing.assert_allclose(krylov.load_factor, direct.load_factor, rtol=1e-6)
    np.testing.assert_allclose(krylov.bond_force, direct.bond_force, rtol=0,
                               atol=1e-6 * np.abs(direct.bond_force).max())  # fmt: skip
    assert np.all(krylov.residual <= 1e-9) and np.all(krylov.cg_iterations > 0)
    assert not direct.cg_iterations.any() and krylov.cg_residual < 0.1
    assert krylov.factorizations > 2  # hierarchies rebuilt on the way


def test_a_stalling_iterative_fracture_solve_raises_with_its_figures(lattice_05, monkeypatch,
                                                                    caplog):  # fmt: skip
    # The intact solve converges; the events' CG runs are then capped at 3 iterations. A
    # run on a hierarchy holding changes rebuilds it first, then the error names the run,
    # the event, the cap and the residual.
    from lemsim import fracture as fr

    class Capped(KrylovSolver):
        def __init__(self, *args):
            super().__init__(*args[:-1], 3)

    monkeypatch.setattr(fr, "KrylovSolver", Capped)
    with caplog.at_level("INFO", logger="lemsim.fracture"), pytest.raises(SolverError) as err:
        fracture(lattice_05, SolveParams(loading="tension", solver="amg"),
                 FractureParams(max_events=5), name="s.nc")  # fmt: skip
    message = str(err.value)
    assert message.startswith("s.nc (tension, fracture): after event 1: CG on the AMG")
    assert "3 iterations (max_cg_iterations 3)" in message and "Newton step 1" in message
    assert float(message.split("relative residual ")[1].split(" ")[0]) > 1e-3
    rebuilt = [r.message for r in caplog.records if "rebuilding it" in r.message]
    assert len(rebuilt) == 1 and "1 changed bonds old stopped at 3 iterations" in rebuilt[0]


def test_fracture_cli_rejects_a_packing_and_leaves_no_output(tmp_path, capsys):
    from lemsim import io as lio
    from lemsim.packing import to_dataset

    packing = make_packing(PackingParams(n_particles=20, seed=2))
    path = tmp_path / "p.nc"
    lio.write_output(to_dataset(packing), path, kind="packing", title="t", command="pack")
    out = tmp_path / "f.nc"
    assert cli.main(["fracture", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "expected a lattice file" in err and str(path) in err
    assert not out.exists() and list(tmp_path.iterdir()) == [path]
    assert cli.main(["fracture", str(path), "--tension-pm", "-1", "--out", str(out)]) == 2
    assert "tension_pm" in capsys.readouterr().err


# --- three dimensions --------------------------------------------------------------------


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_first_event_of_a_homogeneous_3d_lattice_is_the_analytic_one(loading):
    # Uniaxial stress along z in the isotropic FCC lattice (nu = 1/4): a bond along the
    # unit vector n is strained by n.eps.n, so the second neighbours along z by the whole
    # imposed strain, the <101> nearest neighbours by (1 - nu) / 2 = 3/8 of it and the
    # bonds normal to z by -nu = -1/4. Every bond of a class yields at one elongation
    # strain, f k_m / k_c (thresholds in k_m a for a bond of length a; docs/model.md), so
    # with one threshold f in tension and compression the first to go is a z second
    # neighbour at lambda = f / strain, in tension under tension, in compression under
    # compression. The faces' bonds get a threshold none reaches (class p, same stiffness).
    from test_fcc import block

    from lemsim.lattice import cross_section

    size = (4.0, 4.0, 4.0)
    lat = block(size, 0.25)
    mid = 0.5 * (lat.positions[lat.bond_i] + lat.positions[lat.bond_j])
    margin = 4 * lat.spacing  # a core of 2 x 2 x 2 mean diameters
    inner = np.all((mid > margin) & (mid < np.array(size) - margin), axis=1)
    k, f = 2.0, 1e-3
    lat, params, result = first_break(lat, inner, loading, k, f)
    length, e = bond_geometry(lat)
    b = result.bond[0]
    assert length[b] == pytest.approx(math.sqrt(2) * lat.spacing) and abs(e[b, 2]) == 1.0
    assert bool(result.compressive[0]) == (loading == "compression")
    # The bond's own elongation strain at the unit strain sets lambda exactly; the core's
    # strains are the analytic ones to 2 % (the layers at the platens, with fewer second
    # neighbours, take a little more: 1.3 % on this 4 d block).
    sol = solve(lat, params)
    strain = (
        sol.bond_force
        / (
            params.class_stiffness()[lat.bond_class]
            * lat.spacing
            * np.where(length > 1.2 * lat.spacing, 0.25, 1.0)
        )
        / length
    )
    assert result.load_factor[0] * abs(strain[b]) == pytest.approx(f, rel=1e-9)
    assert result.load_factor[0] == pytest.approx(f / params.strain, rel=0.02)
    core_z = inner & (np.abs(e[:, 2]) == 1.0)
    core_101 = inner & np.isclose(np.abs(e[:, 2]), math.sqrt(0.5))
    sign = 1.0 if loading == "tension" else -1.0
    along_z = sign * strain[core_z]
    np.testing.assert_allclose(along_z / params.strain, 1.0, rtol=0.02)
    # Poisson's 1/4: the <101> bonds at (1 - nu) / 2 of the core's axial strain.
    ratio = sign * strain[core_101] / along_z.mean()
    assert ratio.mean() == pytest.approx(3 / 8, rel=0.01)
    np.testing.assert_allclose(ratio, 3 / 8, rtol=0.03)
    # Its force is the threshold: f k_m a times the bond's weight (a / 4) and length (sqrt 2).
    assert abs(result.force[0]) == pytest.approx(f * k * lat.spacing**2 / 4 * math.sqrt(2))
    # Linear up to the first event, with the solver's modulus: below the bulk's 5 k / (2
    # sqrt 2), whose core it has, by the softer skin at the free faces and platens (-5 %).
    modulus = sol.f_top / cross_section(lat.shape, lat.spacing, lat.size) / sol.strain
    assert result.stress[0] / result.strain[0] == pytest.approx(modulus, rel=1e-9)
    assert result.effective_modulus == pytest.approx(modulus, rel=1e-9)
    assert 0.9 < modulus / (5 * k / (2 * math.sqrt(2))) < 1.0


@pytest.fixture(scope="module")
def lattice_3d():
    p = make_packing(PackingParams(n_particles=50, seed=2, dimension=3))
    return build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=5, rho_m=0.08,
                                                             contact_gap=0.05))  # fmt: skip


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_every_tenth_3d_event_equals_a_fresh_solve_of_the_damaged_lattice(lattice_3d, loading):
    from lemsim.solver import bond_stiffness_of

    lat = lattice_3d
    params = SolveParams(loading=loading, tolerance=1e-10)
    k = bond_stiffness_of(lat, params.class_stiffness())
    checked: list[tuple[int, float, float]] = []

    def check(event, force, broken, elongation, stiffness) -> None:
        assert np.array_equal(stiffness == 0.0, broken)
        assert np.all(stiffness <= k)
        if event % 10 != 9:
            return
        fresh = solve(lat, params, bond_stiffness=stiffness)
        scale = np.abs(fresh.bond_force).max()
        checked.append((event, float(np.abs(force - fresh.bond_force).max() / scale),
                        fresh.f_top))  # fmt: skip

    fp = FractureParams(refactor_period=16, max_events=80, teeth=4, crack_strain=6e-3)
    result = fracture(lat, params, fp, callback=check)
    assert result.bond.size >= 40 and len(checked) >= 4
    assert result.factorizations > 2
    from lemsim.lattice import cross_section

    section = cross_section(lat.shape, lat.spacing, lat.size)
    for event, error, f_top in checked:
        assert error <= 3e-8, f"event {event}: bond forces off by {error:.2e}"
        after = result.stress_after[event] / result.load_factor[event]
        assert after == pytest.approx(f_top / section, rel=3e-8)
    assert max(result.residual) <= params.tolerance
    # Each tensile event meets its tooth's threshold: f k_m a w s (1 - i / teeth) for a
    # bond of weight w and span s (a: 1 and sqrt 2), k_m a for 2D's bonds.
    length, _ = bond_geometry(lat)
    second = length > 1.2 * lat.spacing
    w = np.where(second, lat.spacing / 4 * math.sqrt(2), lat.spacing)
    t_cls, c_cls = fp.thresholds()
    b, cls = result.bond, result.bond_class
    tensile = ~result.compressive
    before = np.array([np.sum(b[:e] == bb) for e, bb in enumerate(b)])
    assert tensile.any() and second[b].any()
    limit = t_cls[cls] * params.k_m * lat.spacing * w[b]
    np.testing.assert_allclose(result.force[tensile], (limit * (1.0 - before / 4))[tensile],
                               rtol=1e-9)  # fmt: skip
    comp = result.compressive
    np.testing.assert_allclose(result.force[comp], -c_cls[cls[comp]] * params.k_m
                               * lat.spacing * w[b[comp]], rtol=1e-9)  # fmt: skip


def test_3d_fracture_cli_writes_the_event_positions_and_its_crack_map(tmp_path, capsys):
    pk, lat, out = (str(tmp_path / n) for n in ("p.nc", "l.nc", "f.nc"))
    assert cli.main(["pack", "-q", "--n-particles", "50", "--seed", "2", "--dimension", "3",
                     "--out", pk]) == 0  # fmt: skip
    assert cli.main(["discretize", "-q", pk, "--nodes-per-diameter", "5", "--rho-m", "0.08",
                     "--contact-gap", "0.05", "--out", lat]) == 0  # fmt: skip
    assert cli.main(["fracture", "-q", lat, "--loading", "tension", "--max-events", "30",
                     "--out", out]) == 0  # fmt: skip
    import xarray as xr

    from lemsim.lattice import geometry_of

    with xr.open_dataset(out) as ds:
        assert ds.attrs["dimension"] == 3 and ds.sizes["event"] == 30
        pos, bi, bj, _ = geometry_of(ds)
        bonds = ds["event_bond"].values
        for a, name in enumerate("xyz"):
            np.testing.assert_allclose(ds[f"event_{name}"].values,
                                       0.5 * (pos[bi[bonds], a] + pos[bj[bonds], a]))  # fmt: skip
    # A fracture study records its runs' dimension and holds one.
    study = str(tmp_path / "fs.nc")
    assert cli.main(["fracture-summary", "-q", out, "--out", study]) == 0
    with xr.open_dataset(study) as fs:
        assert fs.attrs["dimension"] == 3
    from lemsim import fracture_file

    with xr.open_dataset(out) as ds:
        three = fracture_file.summarize(ds.load(), 2, "0.08")
        flat = ds.copy()
        del flat.attrs["dimension"]
        two = fracture_file.summarize(flat, 3, "0.08")
    with pytest.raises(ValueError, match="differ in 'dimension'"):
        fracture_file.aggregate([three, two])
    png = tmp_path / "cracks.png"
    assert cli.main(["figure", "-q", "cracks", out, "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    vtu = tmp_path / "f.vtu"
    assert cli.main(["export", "-q", out, "--out", str(vtu)]) == 0
    import meshio

    mesh = meshio.read(vtu)
    broken = mesh.cell_data["bond_broken"][0]
    with xr.open_dataset(out) as ds:
        np.testing.assert_array_equal(broken, ds["bond_broken"].values)
        direct = ds.load()
    # The iterative path's file: the same first events, each with its CG iterations.
    krylov = str(tmp_path / "k.nc")
    assert cli.main(["fracture", "-q", lat, "--loading", "tension", "--max-events", "8",
                     "--solver", "amg", "--out", krylov]) == 0  # fmt: skip
    with xr.open_dataset(krylov) as ds:
        assert ds.attrs["solver_backend"] == "amg" and direct.attrs["solver_backend"] != "amg"
        assert "event_cg_iterations" not in direct and "cg_iterations" not in direct.attrs
        its = ds["event_cg_iterations"].values
        assert its.size == 8 and its.min() > 0 and ds.attrs["cg_iterations"] == its.sum()
        assert 0 < ds.attrs["max_cg_residual"] < 0.1
        np.testing.assert_array_equal(ds["event_bond"].values, direct["event_bond"][:8])
        np.testing.assert_allclose(ds["event_load_factor"].values,
                                   direct["event_load_factor"][:8], rtol=1e-6)  # fmt: skip


def test_a_lost_low_rank_step_is_taken_again_from_a_fresh_factorization(lattice_3d, caplog,
                                                                          monkeypatch):  # fmt: skip
    # The Woodbury update can lose its accuracy (a part left held by the regularization
    # alone): its Newton step is then off by O(1), no descent, and the iteration stalled.
    # Once the line search shrinks a step below SUSPECT_STEP it is checked against the
    # matrix and, if off, taken again from a fresh factorization. Here the low-rank path is
    # given the wrong sign from the 30th Newton step until a fresh factorization: without
    # the check that settling stalls; with it the run logs the same events.
    import logging

    from lemsim import fracture as lfracture

    params = SolveParams(loading="tension")
    fp = FractureParams(max_events=40, teeth=4, crack_strain=6e-3)
    clean = fracture(lattice_3d, params, fp)
    direction = lfracture._Settling.direction
    calls = {"n": 0, "settling": None}

    def once_wrong(self, iteration, residual):
        calls["n"] += 1
        if calls["n"] == 30:
            calls["settling"] = self
        step = direction(self, iteration, residual)
        wrong = calls["settling"] is self and self.lowrank.rank > 0
        return -step if wrong else step

    monkeypatch.setattr(lfracture._Settling, "direction", once_wrong)
    with caplog.at_level(logging.INFO, logger="lemsim.fracture"):
        caught = fracture(lattice_3d, params, fp)
    redone = [r.getMessage() for r in caplog.records if "refactorizing" in r.getMessage()]
    assert redone and all("low-rank step off by" in m for m in redone), redone
    np.testing.assert_array_equal(caught.bond, clean.bond)
    np.testing.assert_array_equal(caught.tooth, clean.tooth)
    np.testing.assert_allclose(caught.load_factor, clean.load_factor, rtol=1e-7)


@pytest.mark.parametrize("spread", [0.01, 1.0, 30.0])
def test_runners_up_are_a_full_sorts_nearest_after_the_break(spread):
    # The selection over the bonds near the next break (and over all where too few are
    # near) against a stable sort of every bond: the same bonds in the same order, ties
    # by index, unloaded ones left out.
    from lemsim import fracture as fr

    rng = np.random.default_rng(3)
    for n in (5, 40, 5000):
        ratio = rng.lognormal(0.0, spread, n) * rng.choice([-1.0, 0.0, 1.0], n)
        ratio[rng.integers(n, size=n // 5)] = ratio.max() / 3  # ties, some near the top
        b = int(np.argmax(ratio))
        m = min(2 * fr.AHEAD + 1, n)
        full = np.argsort(-ratio, kind="stable")[:m]
        expected = full[(full != b) & (ratio[full] > 0.0)]
        np.testing.assert_array_equal(fr._runners_up(ratio, b), expected)
