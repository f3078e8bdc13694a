"""Event-driven fracture: analytic first event, exactness against fresh solves, trends."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from test_solver import homogeneous_lattice

from lemsim import cli
from lemsim.fracture import LowRankSolver, fracture
from lemsim.lattice import BOND_M, BOND_P, BOND_PM, LatticeParams, build_lattice
from lemsim.linear import Factorization, SolverError
from lemsim.packing import make_packing
from lemsim.params import FractureParams, PackingParams, SolveParams
from lemsim.solver import LatticeSystem, bond_geometry, connected_to_both, solve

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
    cls = np.where(inner, BOND_M, BOND_P).astype(np.int8)
    lat = dataclasses.replace(lat, bond_class=cls)
    k, f = 2.0, 1e-3
    params = SolveParams(loading=loading, contact_law="bilateral", kp_over_km=1.0, k_m=k,
                         k_pm=k, k_pp=k)  # fmt: skip
    fp = FractureParams(tension_m=f, compression_m=f, tension_p=STRONG, compression_p=STRONG,
                        max_events=1)  # fmt: skip
    result = fracture(lat, params, fp)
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


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_every_tenth_event_equals_a_fresh_solve_of_the_damaged_lattice(lattice_05, loading):
    lat = lattice_05
    # Tight tolerances on both sides: bond forces of a damaged sample resolve soft parts (a
    # grain on a thin bridge) only as well as the out-of-balance force is reduced.
    params = SolveParams(loading=loading, tolerance=1e-10)
    k = params.class_stiffness()[lat.bond_class]
    checked: list[tuple[int, float, float]] = []

    def check(event: int, force: np.ndarray, broken: np.ndarray, elongation: np.ndarray) -> None:
        if event % 10 != 9:
            return
        fresh = solve(lat, params, bond_stiffness=np.where(broken, 0.0, k))
        scale = np.abs(fresh.bond_force).max()
        checked.append((event, float(np.abs(force - fresh.bond_force).max() / scale),
                        fresh.f_top / lat.width))  # fmt: skip

    fp = FractureParams(refactor_period=16, max_events=120)
    result = fracture(lat, params, fp, callback=check)
    assert result.bond.size >= 30 and len(checked) >= 3
    assert result.factorizations > 2  # the refactorizations and the low-rank path both ran
    for event, error, sigma in checked:
        assert error <= 1e-8, f"event {event}: bond forces off by {error:.2e}"
        after = result.stress_after[event] / result.load_factor[event]
        assert after == pytest.approx(sigma, rel=1e-8, abs=1e-12 * abs(result.stress[0]))
    assert np.all(result.residual <= params.tolerance)
    # The log: each bond breaks once, at its threshold, and the load factor is the smallest.
    assert np.unique(result.bond).size == result.bond.size
    assert np.array_equal(np.flatnonzero(result.break_event >= 0), np.sort(result.bond))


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


def test_low_rank_solver_matches_a_factorization_of_the_modified_matrix(lattice_05):
    lat = lattice_05
    params = SolveParams()
    k = params.class_stiffness()[lat.bond_class]
    system = LatticeSystem(lat, k, -1e-3, "frictionless", "x")
    free = system.free
    eps = 1e-6
    bf = (system.B @ sp.diags(free.astype(float))).tocsr()
    lr = LowRankSolver(Factorization(system.pattern, "superlu"), bf, capacity=40)
    lr.reset(system.values(k, eps))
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
    x = lr.solve(v)
    ref = spla.spsolve(a.tocsc(), v)
    assert np.linalg.norm(x - ref) <= 1e-8 * np.linalg.norm(ref)
    c = rng.standard_normal(again.size)
    y = lr.solve_columns(pos, c)
    ref = spla.spsolve(a.tocsc(), bf[again].T @ c)
    assert np.linalg.norm(y - ref) <= 1e-8 * np.linalg.norm(ref)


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
    result = fracture(lat, params, fparams, name="weak.nc")
    assert result.status in ("softened", "disconnected")
    assert result.load_factor.size > event
    assert np.all(result.residual <= params.tolerance)


def test_fracture_refuses_amg(lattice_05):
    with pytest.raises(ValueError, match="solver: fracture needs an exact"):
        fracture(lattice_05, SolveParams(solver="amg"), FractureParams(max_events=1))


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
