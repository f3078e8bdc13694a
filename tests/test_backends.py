"""The linear backends on every platform: the no-MKL path, the choice of ``auto``, AMG's cap.

``LEMSIM_DISABLE_BACKENDS`` makes a backend unavailable as on a machine without it, so that
the fallbacks (CHOLMOD where MKL does not install, SuperLU where neither does) are run here
on every CI run instead of rotting.
"""

import os
import platform
import subprocess
import sys

import numpy as np
import pytest
from checks import compression_matrix, lean_hierarchy_matches_pyamg, v_cycle_matches_pyamg
from snakerun import unavailable

from lemsim import io, linear
from lemsim.fracture import fracture
from lemsim.lattice import LatticeParams, build_lattice
from lemsim.lattice import to_dataset as lattice_dataset
from lemsim.packing import make_packing
from lemsim.params import FractureParams, PackingParams, SolveParams
from lemsim.solver import solve


@pytest.fixture(scope="module")
def pardiso():
    """PARDISO, required on x86-64 (CI installs lemsim[fast]) and skipped elsewhere."""
    if not linear.pardiso_available():
        if platform.machine() == "x86_64":
            unavailable("MKL PARDISO (pip install '.[fast]')")
        pytest.skip("no MKL on this platform")
    return "pardiso"


@pytest.fixture(scope="module")
def packing_60():
    return make_packing(PackingParams(n_particles=60, seed=4))


@pytest.fixture(scope="module")
def lattice_60(packing_60):
    p = packing_60
    return build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=8, rho_m=0.05))


@pytest.fixture(scope="module")
def lattice_60_12(packing_60):
    p = packing_60
    return build_lattice(p.x, p.radius, p.box, LatticeParams(nodes_per_diameter=8, rho_m=0.12))


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


#: What ``auto`` must pick with these backends disabled: on x86-64, where lemsim[fast]
#: installs MKL (and CI requires it), PARDISO first; elsewhere CHOLMOD, then SuperLU.
X86 = platform.machine() == "x86_64"
AUTO = {"": "pardiso" if X86 else "cholmod", "pardiso": "cholmod",
        "pardiso,cholmod": "superlu", "cholmod": "pardiso" if X86 else "superlu"}  # fmt: skip


@pytest.mark.parametrize(("disabled", "expected"), list(AUTO.items()))
def test_auto_takes_the_fastest_exact_backend_and_never_amg(monkeypatch, disabled, expected):
    monkeypatch.setenv("LEMSIM_DISABLE_BACKENDS", disabled)
    for n in (10, 300_001, 10**8):
        assert linear.choose_backend("auto", n) == expected
        assert linear.choose_backend("direct", n) == expected
    assert linear.choose_backend("amg", 10) == "amg"


def test_the_pardiso_probe_says_whether_pypardiso_solves():
    # In a fresh interpreter, without lemsim: PARDISO is there if pypardiso imports and
    # solves a 2 x 2 system.
    code = (
        "import numpy as np, scipy.sparse as sp\n"
        "try:\n"
        "    import pypardiso\n"
        "    x = pypardiso.spsolve(sp.csr_matrix([[2.0, 1.0], [1.0, 3.0]]), np.array([3.0, 4.0]))\n"
        "    print(bool(np.allclose(x, [1.0, 1.0])))\n"
        "except (ImportError, OSError):\n"
        "    print(False)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)  # fmt: skip
    assert linear.pardiso_available() == (proc.stdout.strip() == "True")


def test_a_disabled_or_unknown_backend_is_refused_by_name(monkeypatch):
    monkeypatch.setenv("LEMSIM_DISABLE_BACKENDS", "pardiso")
    with pytest.raises(ValueError, match="pardiso is not available here .disabled"):
        linear.choose_backend("pardiso", 10)
    monkeypatch.setenv("LEMSIM_DISABLE_BACKENDS", "mumps")
    with pytest.raises(ValueError, match="LEMSIM_DISABLE_BACKENDS: expected names among"):
        linear.choose_backend("auto", 10)
    monkeypatch.setenv("LEMSIM_DISABLE_BACKENDS", ",".join(linear.EXACT_ORDER))
    with pytest.raises(ValueError, match="no exact backend"):
        linear.choose_backend("auto", 10)


@pytest.mark.parametrize("loading", ["tension", "compression"])
def test_cholmod_gives_pardisos_bond_forces(lattice_60, pardiso, loading):
    a = solve(lattice_60, SolveParams(loading=loading, solver="cholmod"))
    b = solve(lattice_60, SolveParams(loading=loading, solver=pardiso))
    assert (a.backend, b.backend) == ("cholmod", "pardiso")
    assert np.array_equal(a.bond_active, b.bond_active)
    assert relative(a.bond_force, b.bond_force) <= 1e-10
    assert a.f_top == pytest.approx(b.f_top, rel=1e-10)


# Not rho_m 0.05 in tension: its first event is a tie between two bonds of equal load,
# which round-off breaks either way (the stress curves still agree to 2e-12).
@pytest.mark.parametrize(("sample", "loading"), [("lattice_60", "compression"),
                                                 ("lattice_60_12", "tension")])  # fmt: skip
def test_cholmod_fracture_matches_pardisos_event_by_event(request, sample, loading, pardiso):
    lattice = request.getfixturevalue(sample)
    fp = FractureParams(max_events=25, refactor_period=8)
    a = fracture(lattice, SolveParams(loading=loading, solver="cholmod"), fp)
    b = fracture(lattice, SolveParams(loading=loading, solver=pardiso), fp)
    assert (a.intact.backend, b.intact.backend) == ("cholmod", "pardiso")
    assert a.bond.size == b.bond.size == 25
    assert np.array_equal(a.bond, b.bond)
    assert relative(a.stress, b.stress) <= 1e-10
    assert relative(a.bond_force, b.bond_force) <= 1e-10


def test_cholmod_is_deterministic(lattice_60):
    params = SolveParams(loading="compression", solver="cholmod")
    a, b = solve(lattice_60, params), solve(lattice_60, params)
    assert a.bond_force.tobytes() == b.bond_force.tobytes()
    assert a.u.tobytes() == b.u.tobytes()


def test_amg_on_a_floppy_sample_raises_at_its_iteration_cap_with_the_residual(lattice_60):
    sol = solve(lattice_60, SolveParams(loading="tension", solver="direct"))
    assert sol.floppy.any()  # the sample has mechanisms: hanging grains in tension
    with pytest.raises(linear.SolverError, match=r"did not converge \(amg, \d+ CG iterations, "
                       r"max_cg_iterations 3\): relative residual \d"):  # fmt: skip
        solve(lattice_60, SolveParams(loading="tension", solver="amg", max_cg_iterations=3))


def test_amg_gives_the_same_bytes_twice_and_leaves_numpy_global_state_alone(lattice_60):
    # pyamg's spectral-radius estimates draw from numpy's global random state.
    params = SolveParams(loading="tension", solver="amg", max_cg_iterations=400)
    np.random.seed(123)  # noqa: NPY002 (the legacy global state pyamg draws from)
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a, b = solve(lattice_60, params), solve(lattice_60, params)
    assert np.array_equal(a.bond_force, b.bond_force) and a.cg_iterations == b.cg_iterations
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_amg_within_its_cap_gives_the_direct_bond_forces(lattice_60):
    direct = solve(lattice_60, SolveParams(loading="tension", solver="direct"))
    amg = solve(lattice_60, SolveParams(loading="tension", solver="amg", max_cg_iterations=400))
    assert amg.cg_iterations <= 400 * amg.linear_solves
    assert relative(amg.bond_force, direct.bond_force) <= 1e-6


def test_the_lean_2d_set_up_builds_pyamgs_own_finest_level(lattice_60):
    lean_hierarchy_matches_pyamg(lattice_60)


def test_the_cli_without_mkl_solves_with_cholmod(tmp_path, lattice_60, pardiso):
    lat = tmp_path / "lat.nc"
    io.write_output(lattice_dataset(lattice_60, LatticeParams(nodes_per_diameter=8, rho_m=0.05)),
                    lat, kind="lattice", title="t", command="discretize")  # fmt: skip
    out = {}
    for name, disabled in (("mkl", ""), ("nomkl", "pardiso")):
        env = {**os.environ, "LEMSIM_DISABLE_BACKENDS": disabled}
        path = tmp_path / f"{name}.nc"
        subprocess.run([sys.executable, "-m", "lemsim", "solve", "-q", str(lat), "--loading",
                        "compression", "--out", str(path)], check=True, env=env)  # fmt: skip
        out[name] = io.read(path, "run")
    assert out["mkl"].attrs["solver_backend"] == "pardiso"
    assert out["nomkl"].attrs["solver_backend"] == "cholmod"
    assert relative(out["nomkl"]["bond_force"].values, out["mkl"]["bond_force"].values) <= 1e-10


def test_a_whole_symmetric_matrix_is_refused_as_a_pattern():
    import scipy.sparse as sp

    full = sp.csr_matrix(np.array([[2.0, 1.0], [1.0, 2.0]]))
    with pytest.raises(ValueError, match="upper triangle with every diagonal entry"):
        linear.Factorization(full, "direct")
    no_diagonal = sp.csr_matrix(np.array([[2.0, 1.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="upper triangle"):
        linear.Factorization(no_diagonal, "direct")
    linear.Factorization(sp.triu(full, format="csr"), "direct").factor(np.array([2.0, 1.0, 2.0]))


def test_the_2d_v_cycle_is_pyamgs_cycle(lattice_60):
    v_cycle_matches_pyamg(lattice_60)


def test_a_new_hierarchy_frees_the_old_one_without_the_cyclic_collector(lattice_60):
    # Each Newton step of the iterative path builds a hierarchy: one kept alive by a
    # reference cycle until Python's collector runs held several at once at 1.6e7 dofs.
    import gc
    import weakref

    from lemsim.linear import Factorization

    system, data, _, modes = compression_matrix(lattice_60)
    f = Factorization(system.pattern, "amg", modes, block=2)
    gc.disable()
    try:
        f.factor(data)
        old = weakref.ref(f._impl._m)
        f.factor(compression_matrix(lattice_60, eps=2e-6)[1])
        assert old() is None and f._impl._m is not None
    finally:
        gc.enable()
