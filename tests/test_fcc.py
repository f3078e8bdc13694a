"""The 3D lattice (docs/model.md, "Three dimensions"): FCC geometry, isotropic elasticity,
and the solver, stresses and forces of the 2D code serving it unchanged."""

import dataclasses
import math

import numpy as np
import pytest
from checks import balance, lean_hierarchy_matches_pyamg, v_cycle_matches_pyamg

from lemsim import fcc
from lemsim import io as lio
from lemsim.lattice import (
    BOND_P,
    MATRIX,
    PARTICLE,
    Lattice,
    LatticeParams,
    SampleParticles,
    bond_classes,
    build_lattice,
    cell_volume,
    cross_section,
    lattice_shape,
    node_positions,
    solid_bonds,
    to_dataset,
)
from lemsim.newton import CHANGING_RTOL, MAX_RTOL
from lemsim.packing import make_packing
from lemsim.params import PackingParams, SolveParams
from lemsim.run import run
from lemsim.run import to_dataset as run_dataset
from lemsim.solver import (
    NEWTON_TOLERANCE,
    LatticeSystem,
    bond_geometry,
    bond_stiffness_of,
    factorization_for,
    solve,
)
from lemsim.stress import component_names, components, node_stress

#: Young's modulus and Poisson's ratio of the isotropic FCC lattice, unit class stiffness
#: (docs/model.md): lambda = mu = k / a0 with the bond stiffness k = a and a0 = sqrt(2) a.
E_3D = 5.0 / (2.0 * math.sqrt(2.0))
NU_3D = 0.25


def block(size: tuple[float, float, float], spacing: float) -> Lattice:
    """A box of particle nodes of one grain, every bond of class p: the homogeneous lattice."""
    shape = lattice_shape(size, spacing)
    pos = node_positions(shape, spacing)
    bi, bj = solid_bonds(shape, np.full(pos.shape[0], PARTICLE, dtype=np.int8))
    return one_grain(pos, bi, bj, shape, size, spacing)


def one_grain(pos: np.ndarray, bi: np.ndarray, bj: np.ndarray, shape: tuple[int, int, int],
              size: tuple[float, float, float], spacing: float) -> Lattice:  # fmt: skip
    """The 3D lattice of nodes ``pos`` and bonds ``(bi, bj)``, all of one grain (class p)."""
    n = pos.shape[0]
    phase = np.full(n, PARTICLE, dtype=np.int8)
    part = np.zeros(n, dtype=np.int64)
    return Lattice(
        nx=shape[0], ny=shape[1], nz=shape[2], spacing=spacing, width=size[0],
        depth=size[1], height=size[2], node_x=pos[:, 0], node_y=pos[:, 1], node_z=pos[:, 2],
        node_phase=phase, node_particle=part, node_bridge=np.full((n, 2), -1),
        node_d1=np.full(n, np.nan), node_d2=np.full(n, np.nan), bond_i=bi, bond_j=bj,
        bond_class=bond_classes(phase, part, bi, bj),
        particles=SampleParticles(np.zeros((1, 3)), np.ones(1), np.zeros(1, dtype=int)),
        rho_m=0.0, pore_fraction=0.0,
    )  # fmt: skip


def test_fcc_nodes_and_bonds_are_the_model():
    a = 0.25
    shape = fcc.shape(2.0, 1.5, 1.75, a)
    pos = fcc.positions(*shape, a)
    bi, bj = fcc.bonds(*shape)
    assert np.all(bi < bj) and np.all(np.diff(bi * pos.shape[0] + bj) > 0)  # sorted, once
    length = np.linalg.norm(pos[bj] - pos[bi], axis=1)
    near = np.isclose(length, a)
    second = np.isclose(length, math.sqrt(2.0) * a)
    assert np.all(near | second)
    # Every pair of nodes at a or sqrt(2) a is a bond (brute force over all pairs).
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    ii, jj = np.nonzero(np.triu(np.isclose(d, a) | np.isclose(d, math.sqrt(2.0) * a), 1))
    np.testing.assert_array_equal(bi, ii)
    np.testing.assert_array_equal(bj, jj)
    # Interior nodes have the 12 nearest and 6 second neighbours of FCC.
    inner = np.all((pos > pos.min(0) + 1.5 * a) & (pos < pos.max(0) - 1.5 * a), axis=1)
    assert inner.sum() > 10
    for kind, count in ((near, 12), (second, 6)):
        deg = np.bincount(bi[kind], minlength=pos.shape[0]) + np.bincount(
            bj[kind], minlength=pos.shape[0]
        )
        assert np.all(deg[inner] == count)
    # Layers of constant z, nx * ny nodes each; the cells fill the box to its surface layer.
    layer = shape[0] * shape[1]
    assert np.all(pos[:layer, 2] == 0) and np.all(pos[-layer:, 2] == pos[:, 2].max())
    assert np.all(pos <= np.array([2.0, 1.5, 1.75]) + 1e-12)
    # FCC node density sqrt(2) / a^3: the Voronoi cell a^3 / sqrt(2).
    assert cell_volume(3, a) == pytest.approx(a**3 / math.sqrt(2.0))


def test_fcc_with_second_neighbours_at_a_quarter_is_isotropic():
    c = fcc.affine_moduli(0.1)
    # C11 = 3 k / a0, C12 = C44 = k / a0 with k = a, a0 = sqrt(2) a (docs/model.md).
    assert c[0, 0] == pytest.approx(3.0 / math.sqrt(2.0))
    assert c[0, 1] == pytest.approx(1.0 / math.sqrt(2.0))
    assert c[3, 3] == pytest.approx(1.0 / math.sqrt(2.0))
    assert 2.0 * c[3, 3] / (c[0, 0] - c[0, 1]) == pytest.approx(1.0)  # Zener ratio
    lam, mu = c[0, 1], c[3, 3]
    assert mu * (3 * lam + 2 * mu) / (lam + mu) == pytest.approx(E_3D)
    assert lam / (2 * (lam + mu)) == pytest.approx(NU_3D)
    # Nearest neighbours alone are not isotropic: C11 = 2 C12.
    bare = fcc.affine_moduli(0.1, second=0.0)
    assert bare[0, 0] == pytest.approx(2.0 * bare[0, 1])
    assert 2.0 * bare[3, 3] / (bare[0, 0] - bare[0, 1]) == pytest.approx(2.0)


def test_affine_strain_balances_every_interior_node_and_gives_the_moduli():
    lat = block((1.5, 1.5, 1.5), 0.125)
    pos = lat.positions
    eps = np.array([[1.0, 0.3, -0.2], [0.3, -0.5, 0.4], [-0.2, 0.4, 0.7]]) * 1e-3
    u = pos @ eps.T
    length, e = bond_geometry(lat)
    k = bond_stiffness_of(lat, SolveParams(kp_over_km=1.0).class_stiffness())
    force = k * np.sum((u[lat.bond_j] - u[lat.bond_i]) * e, axis=1)
    net = np.zeros_like(pos)
    np.add.at(net, lat.bond_i, force[:, None] * e)
    np.add.at(net, lat.bond_j, -force[:, None] * e)
    deg = np.bincount(lat.bond_i, minlength=pos.shape[0]) + np.bincount(
        lat.bond_j, minlength=pos.shape[0]
    )
    inner = deg == 18
    assert inner.sum() > 100
    assert np.abs(net[inner]).max() <= 1e-12 * np.abs(force).max()
    sigma = node_stress(pos.shape[0], lat.bond_i, lat.bond_j, length, e, force, lat.spacing)
    voigt = np.array([eps[a, b] * (1 if a == b else 2) for a, b in components(3)])
    expected = fcc.affine_moduli(lat.spacing) @ voigt  # components(3) is in Voigt order
    np.testing.assert_allclose(sigma[inner], np.broadcast_to(expected, sigma[inner].shape),
                               rtol=0, atol=1e-12 * np.abs(expected).max())  # fmt: skip


def test_uniaxial_block_has_the_isotropic_modulus_and_poisson_ratio():
    lat = block((3.0, 3.0, 3.0), 0.125)
    params = SolveParams(kp_over_km=1.0, loading="tension", contact_law="bilateral")
    sol = solve(lat, params)
    pos = lat.positions
    relative, top, bottom = balance(pos, lat.bond_i, lat.bond_j, sol.bond_force,
                                    lat.nx * lat.ny, lat.nz)  # fmt: skip
    assert relative <= params.tolerance
    assert top == pytest.approx(sol.f_top, rel=1e-8) and bottom == pytest.approx(-sol.f_top)
    length, e = bond_geometry(lat)
    sigma = node_stress(pos.shape[0], lat.bond_i, lat.bond_j, length, e, sol.bond_force,
                        lat.spacing)  # fmt: skip
    # The core, a third of the block from every face: free surfaces perturb only a skin.
    lo, hi = pos.min(0), pos.max(0)
    core = np.all((pos > lo + 1.0) & (pos < hi - 1.0), axis=1)
    strain = [np.polyfit(pos[core, a], sol.u[core, a], 1)[0] for a in range(3)]
    assert sigma[core, 2].mean() / strain[2] == pytest.approx(E_3D, rel=5e-3)
    assert -strain[0] / strain[2] == pytest.approx(NU_3D, rel=1e-2)
    assert -strain[1] / strain[2] == pytest.approx(NU_3D, rel=1e-2)
    # Uniaxial: the lateral stresses vanish to 1 % of the axial one.
    assert np.abs(sigma[core, :2].mean(axis=0)).max() <= 1e-2 * sigma[core, 2].mean()
    # The block's own modulus (its free surfaces included) is within 5 %.
    assert sol.f_top / (lat.width * lat.depth) / sol.strain == pytest.approx(E_3D, rel=5e-2)


@pytest.fixture(scope="module")
def sphere_lattice():
    pk = make_packing(PackingParams(n_particles=100, seed=2, dimension=3))
    return build_lattice(pk.x, pk.radius, pk.box, LatticeParams(nodes_per_diameter=6,
                         rho_m=0.04, contact_gap=0.05))  # fmt: skip


def test_sphere_lattice_has_the_three_phases_at_exact_rho_m(sphere_lattice):
    lat = sphere_lattice
    assert lat.dimension == 3
    assert lat.rho_m == pytest.approx(0.04, abs=0.5 / lat.node_x.size)
    # Particle nodes lie in their sphere or its contact zone (within contact_gap).
    part = lat.node_particle >= 0
    c = lat.particles.x[lat.node_particle[part]]
    r = lat.particles.radius[lat.node_particle[part]]
    assert np.all(np.linalg.norm(lat.positions[part] - c, axis=1) < r + 0.05)
    assert {int(v) for v in np.unique(lat.bond_class)} == {0, 1, 2, 3}
    assert np.mean(lat.bond_class == BOND_P) > 0.5


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_sphere_sample_solves_unilaterally_with_the_sum_rules(sphere_lattice, loading):
    lat = sphere_lattice
    params = SolveParams(loading=loading, kp_over_km=25.0)
    result = run(lat, params)
    sol = result.solution
    relative, top, _ = balance(lat.positions, lat.bond_i, lat.bond_j, sol.bond_force,
                               lat.nx * lat.ny, lat.nz)  # fmt: skip
    assert relative <= params.tolerance
    assert top == pytest.approx(sol.f_top, rel=1e-8)
    # Unilateral: no active contact bond in tension.
    pp = lat.bond_class == 3
    assert np.all(sol.bond_force[pp & sol.bond_active] <= 1e-12 * np.abs(sol.bond_force).max())
    assert (sol.f_top > 0) == (loading == "tension")
    # The virial and grain sum rules, exact to round-off, on the zz component.
    assert result.virial_mismatch <= 1e-8
    g = result.grains
    total = float(np.sum(g.area * g.sigma[:, 2]) + g.matrix_area * g.matrix_sigma[2])
    assert total == pytest.approx(sol.f_top * sol.platen_distance, rel=1e-8)
    assert np.sum(g.load_share) + g.matrix_load_share == pytest.approx(1.0, abs=1e-10)
    # Principal values: the eigenvalues of each grain's 3 x 3 stress, largest first.
    k = int(np.argmax(g.area))
    full = np.empty((3, 3))
    for cmp, (a, b) in zip(g.sigma[k], components(3), strict=True):
        full[a, b] = full[b, a] = cmp
    np.testing.assert_allclose(g.principal[k], np.linalg.eigvalsh(full)[::-1], atol=1e-12)
    # Pair forces: the two readings agree to within the bridges' third-particle leakage,
    # and the normal force carries the compression between grains in compression.
    c = result.contacts
    assert c.normal.shape[1] == 3 and np.all(c.f_t >= 0)
    if loading == "compression":
        assert np.sum(c.f_n) > 0


def test_iterative_path_agrees_with_the_direct_solve(sphere_lattice):
    lat = sphere_lattice
    direct = solve(lat, SolveParams(loading="compression", kp_over_km=5.0))
    amg = solve(lat, SolveParams(loading="compression", kp_over_km=5.0, solver="amg",
                                 tolerance=1e-12))  # fmt: skip
    assert amg.backend == "amg" and amg.cg_iterations > 0
    scale = np.abs(direct.bond_force).max()
    np.testing.assert_allclose(amg.bond_force, direct.bond_force, rtol=0, atol=1e-6 * scale)
    assert amg.f_top == pytest.approx(direct.f_top, rel=1e-6)


def test_the_3d_v_cycle_is_symmetric_positive_definite_and_reproducible(sphere_lattice):
    # CG needs a symmetric positive definite preconditioner: the 3D cycle relaxes the finest
    # level forward before the coarse correction and backward after (forward on both sides
    # would not be symmetric), and gives the same bytes from the same matrix.
    lat = sphere_lattice
    params = SolveParams(loading="compression", kp_over_km=5.0)
    k = bond_stiffness_of(lat, params.class_stiffness())
    system = LatticeSystem(lat, k, -params.strain, params.platens, "x")
    rng = np.random.default_rng(3)
    x, y = (np.where(system.free, rng.standard_normal(system.free.size), 0.0) for _ in "xy")
    cycles = []
    for _ in range(2):
        f = factorization_for(lat, system, "amg")
        f.factor(system.values(k, 1e-6))
        cycles.append((f.solve(x), f.solve(y)))
    mx, my = cycles[0]
    assert x @ my == pytest.approx(y @ mx, rel=1e-10)
    assert x @ mx > 0 and y @ my > 0
    assert np.array_equal(cycles[1][0], mx) and np.array_equal(cycles[1][1], my)


def test_the_lean_3d_set_up_builds_pyamgs_own_finest_level(sphere_lattice):
    lean_hierarchy_matches_pyamg(sphere_lattice)


def test_three_d_files_round_trip_through_the_contract(sphere_lattice, tmp_path):
    lat = sphere_lattice
    params = LatticeParams(nodes_per_diameter=6, rho_m=0.04, contact_gap=0.05)
    ds = to_dataset(lat, params)
    assert ds.attrs["dimension"] == 3 and "node_z" in ds and "particle_z" in ds
    path = tmp_path / "lattice.nc"
    lio.write_output(ds, path, kind="lattice", title="t", command="test")
    back = lio.read(path, "lattice")
    assert back.sizes["node"] == lat.node_x.size
    result = run(lat, SolveParams(kp_over_km=5.0))
    out = run_dataset(back, result, SolveParams(kp_over_km=5.0))
    for name in component_names(3):
        assert f"sigma_{name}" in out
    assert "u_z" in out and "branch_z" in out and "grain_sigma_3" in out
    lio.write_output(out, tmp_path / "run.nc", kind="run", title="t", command="test")
    lio.read(tmp_path / "run.nc", "run")
    # A 3D lattice without its third coordinate, or with a wrong layer count, is refused.
    broken = back.drop_vars("node_z")
    lio.write_output(broken, tmp_path / "bad.nc", kind="lattice", title="t", command="test")
    with pytest.raises(lio.InputFileError, match="node_z"):
        lio.read(tmp_path / "bad.nc", "lattice")
    wrong = back.copy()
    wrong.attrs["nz"] = int(back.attrs["nz"]) + 1
    lio.write_output(wrong, tmp_path / "bad2.nc", kind="lattice", title="t", command="test")
    with pytest.raises(lio.InputFileError, match="nz"):
        lio.read(tmp_path / "bad2.nc", "lattice")


def test_export_writes_the_mesh_paraview_reads(sphere_lattice, tmp_path):
    import meshio

    from lemsim.export import export

    lat = sphere_lattice
    params = SolveParams(kp_over_km=5.0, loading="compression")
    result = run(lat, params)
    ds = run_dataset(to_dataset(lat, LatticeParams(nodes_per_diameter=6, rho_m=0.04,
                                                   contact_gap=0.05)), result, params)  # fmt: skip
    export(ds, tmp_path / "run.vtu")
    mesh = meshio.read(tmp_path / "run.vtu")
    solid = lat.node_phase != 0
    np.testing.assert_allclose(mesh.points, lat.positions[solid])
    # The cells are the bonds: their end points, read back, are the bonds' end nodes.
    lines = mesh.cells_dict["line"]
    np.testing.assert_allclose(mesh.points[lines[:, 0]], lat.positions[lat.bond_i])
    np.testing.assert_allclose(mesh.points[lines[:, 1]], lat.positions[lat.bond_j])
    np.testing.assert_array_equal(mesh.cell_data["bond_force"][0], result.solution.bond_force)
    np.testing.assert_allclose(mesh.point_data["displacement"], result.solution.u[solid])
    sigma = mesh.point_data["stress"].reshape(-1, 3, 3)
    np.testing.assert_array_equal(sigma, np.swapaxes(sigma, 1, 2))  # symmetric
    for c, (a, b) in enumerate(components(3)):
        np.testing.assert_array_equal(sigma[:, a, b], result.stress[solid, c])
    with pytest.raises(ValueError, match="--out .*expected an extension meshio writes"):
        export(ds, tmp_path / "run.unknown")
    assert not (tmp_path / "run.unknown").exists()


def test_auto_takes_the_direct_factor_where_it_fits_and_amg_beyond(monkeypatch):
    from lemsim import linear, resources

    n = 400_000
    need = resources.solve_estimate(n, linear.choose_backend("direct", n), 3)
    # The 3D factor's estimate grows as n^(4/3), the fill of nested dissection.
    ratio = resources.solve_estimate(8 * n, "pardiso", 3) / resources.solve_estimate(
        n, "pardiso", 3
    )
    assert ratio == pytest.approx(16.0)
    monkeypatch.setenv(resources.ENV_LIMIT, str(int(2 * need)))
    assert linear.choose_backend("auto", n, 3) != "amg"
    monkeypatch.setenv(resources.ENV_LIMIT, str(int(0.5 * need)))
    assert linear.choose_backend("auto", n, 3) == "amg"
    assert linear.choose_backend("auto", n, 2) != "amg"  # never in 2D (floppy modes)
    assert linear.choose_backend("direct", n, 3) != "amg"


def test_the_iterative_path_records_each_cg_run(sphere_lattice):
    sol = solve(sphere_lattice, SolveParams(loading="tension", kp_over_km=5.0, solver="amg"))
    assert len(sol.cg_runs) == sol.newton_iterations - 1  # the last iteration only checks
    # Steps far from equilibrium are solved to NEWTON_TOLERANCE, or to CHANGING_RTOL where
    # contacts have just changed (the update before each run); the last, from a residual
    # near the tolerance, only as far as the tolerance needs (step_tolerance), and the
    # solve still ends below it.
    (*early, last) = sol.cg_runs
    changed = sol.contacts_changed[: len(early)]
    assert changed[0] > 0 and all(its > 0 for its, _ in early)
    for (_, res), c in zip(early, changed, strict=True):
        assert NEWTON_TOLERANCE < res <= CHANGING_RTOL if c else res <= NEWTON_TOLERANCE
    assert NEWTON_TOLERANCE < last[1] <= MAX_RTOL and sol.residual <= SolveParams().tolerance
    assert sum(its for its, _ in sol.cg_runs) < sol.cg_iterations  # the probe comes on top
    with pytest.raises(Exception, match=r"did not converge \(amg, 5 CG iterations"):
        solve(sphere_lattice, SolveParams(loading="tension", kp_over_km=5.0, solver="amg",
                                          max_cg_iterations=5))  # fmt: skip


def test_section_figure_draws_the_mid_plane(sphere_lattice, tmp_path):
    from checks import check_png

    from lemsim.cli import main
    from lemsim.figures import mid_section

    lat = sphere_lattice
    params = LatticeParams(nodes_per_diameter=6, rho_m=0.04, contact_gap=0.05)
    ds = to_dataset(lat, params)
    index, xz, y0 = mid_section(ds)
    # One layer of constant y near the middle, every node of it, at its (x, z).
    assert index.size == lat.nx * lat.nz
    np.testing.assert_allclose(lat.node_y[index], y0)
    assert abs(y0 - lat.depth / 2) <= lat.spacing
    np.testing.assert_allclose(xz, lat.positions[index][:, [0, 2]])
    # Its nearest neighbours in the plane are a apart: the map's cells are theirs.
    from scipy.spatial import cKDTree

    d, _ = cKDTree(xz).query(xz, k=2)
    np.testing.assert_allclose(d[:, 1], lat.spacing)
    lattice_path = tmp_path / "lattice.nc"
    lio.write_output(ds, lattice_path, kind="lattice", title="t", command="test")
    result = run(lat, SolveParams(kp_over_km=5.0))
    run_path = tmp_path / "run.nc"
    lio.write_output(run_dataset(ds, result, SolveParams(kp_over_km=5.0)), run_path,
                     kind="run", title="t", command="test")  # fmt: skip
    for path in (lattice_path, run_path):
        out = tmp_path / f"{path.stem}.png"
        assert main(["figure", "section", str(path), "--out", str(out)]) == 0
        check_png(out, (7.0, None), 150)
    # The 2D maps refuse a 3D file, and the section a 2D one, with one line each.
    assert main(["figure", "phases", str(lattice_path), "--out", str(tmp_path / "x.png")]) == 2
    assert not (tmp_path / "x.png").exists()


def block_111(n_side: int, n_layers: int, spacing: float) -> Lattice:
    """The FCC lattice with [111] along z: triangular layers of ``n_side`` x ``n_side`` nodes
    stacked ABC, every bond of class p (nearest and second neighbours found by distance);
    its width and depth are placeholders (the tests measure the core)."""
    from scipy.spatial import cKDTree

    a = spacing
    j, i = np.divmod(np.arange(n_side * n_side), n_side)
    layer = np.column_stack([(i + 0.5 * j) * a, j * a * math.sqrt(3.0) / 2.0])
    shift = np.array([[0.0, 0.0], [a / 2, a / (2 * math.sqrt(3.0))], [a, a / math.sqrt(3.0)]])
    dz = a * math.sqrt(2.0 / 3.0)
    pos = np.concatenate([np.column_stack([layer + shift[k % 3], np.full(layer.shape[0], k * dz)])
                          for k in range(n_layers)])  # fmt: skip
    pairs = cKDTree(pos).query_pairs(1.01 * math.sqrt(2.0) * a, output_type="ndarray")
    d = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1)
    keep = np.isclose(d, a) | np.isclose(d, math.sqrt(2.0) * a)
    bi, bj = np.sort(pairs[keep], axis=1).T
    order = np.lexsort((bj, bi))
    return one_grain(pos, bi[order], bj[order], (n_side, n_side, n_layers),
                     (1.0, 1.0, float(pos[:, 2].max())), a)  # fmt: skip


def _core_modulus(lat: Lattice, core: np.ndarray) -> float:
    """sigma_zz / epsilon_zz of the core nodes of a block in uniaxial tension."""
    sol = solve(lat, SolveParams(kp_over_km=1.0, loading="tension", contact_law="bilateral"))
    pos = lat.positions
    length, e = bond_geometry(lat)
    sigma = node_stress(pos.shape[0], lat.bond_i, lat.bond_j, length, e, sol.bond_force,
                        lat.spacing)  # fmt: skip
    strain = np.polyfit(pos[core, 2], sol.u[core, 2], 1)[0]
    return float(sigma[core, 2].mean() / strain)


def test_the_modulus_is_the_same_along_a_cube_axis_and_along_111():
    cube = block((3.0, 3.0, 3.0), 0.125)
    pos = cube.positions
    e_100 = _core_modulus(cube, np.all((pos > pos.min(0) + 1.0) & (pos < pos.max(0) - 1.0),
                                       axis=1))  # fmt: skip
    tilted = block_111(28, 28, 0.125)
    pos = tilted.positions
    centre = pos.mean(axis=0)
    core = (np.abs(pos[:, 2] - centre[2]) < (pos[:, 2].max() - pos[:, 2].min()) / 6) & (
        np.linalg.norm(pos[:, :2] - centre[:2], axis=1) < 0.8
    )
    e_111 = _core_modulus(tilted, core)
    # Nearest neighbours alone would give E_111 / E_100 = 1.8 (C11 = 2 C12 = 2 C44).
    assert e_111 == pytest.approx(e_100, rel=1e-2)
    assert e_111 == pytest.approx(E_3D, rel=1e-2)


def laminate(spacing: float, normal: int) -> tuple[Lattice, float]:
    """A 2 d̄ cube of two layers, grain (z or x below 1) and matrix, cut normal to axis
    ``normal``; and the particle share that the exact laminate modulus weighs: the platen
    gaps in the grain (the gap across the interface half-half) for layers normal to z, the
    nodes for layers along it."""
    size = (2.0, 2.0, 2.0)
    lat = block(size, spacing)
    pos = lat.positions
    phase = np.where(pos[:, normal] < 1.0, PARTICLE, MATRIX).astype(np.int8)
    part = np.where(phase == PARTICLE, 0, -1)
    cls = bond_classes(phase, part, lat.bond_i, lat.bond_j)
    lat = dataclasses.replace(lat, node_phase=phase, node_particle=part, bond_class=cls)
    if normal == 2:
        layers = np.unique(pos[:, 2])
        share = (np.sum(layers < 1.0) - 0.5) / (layers.size - 1)
    else:
        share = float(np.mean(phase == PARTICLE))
    return lat, share


@pytest.mark.parametrize("normal", [2, 0], ids=["series", "parallel"])
def test_laminate_modulus_converges_to_the_exact_series_and_parallel_values(normal):
    # Two layers of the same Poisson ratio, k_p = 2 k_m: loaded across the layers (normal
    # z) the exact modulus is the series 1 / (f / E_p + (1 - f) / E_m), along them the
    # parallel f E_p + (1 - f) E_m (no lateral mismatch either way). The lattice is softer
    # where the interface meets the free lateral faces, over about a spacing, so that the
    # deficit goes as the spacing over the width: first order (measured: -6.5 % / -2.9 % in
    # series, -7.0 % / -3.4 % in parallel at 6 / 12 nodes per diameter; in series at 8,
    # -7.8 / -4.6 / -2.3 % on blocks 1 / 2 / 4 d̄ wide).
    kp = 2.0
    deviation = []
    for spacing in (1.0 / 6.0, 1.0 / 12.0):
        lat, f = laminate(spacing, normal)
        sol = solve(lat, SolveParams(kp_over_km=kp, loading="tension", contact_law="bilateral"))
        modulus = sol.f_top / cross_section(lat.shape, spacing, lat.size) / sol.strain
        exact = (1.0 / (f / (kp * E_3D) + (1.0 - f) / E_3D) if normal == 2
                 else f * kp * E_3D + (1.0 - f) * E_3D)  # fmt: skip
        deviation.append(modulus / exact - 1.0)
    assert abs(deviation[1]) < 0.04
    assert abs(deviation[1]) <= max(0.65 * abs(deviation[0]), 0.005)


def test_the_3d_v_cycle_is_pyamgs_cycle(sphere_lattice):
    v_cycle_matches_pyamg(sphere_lattice)
