"""The pack CLI: reproducible files, clear errors, no partial output."""

import argparse
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr
from checks import check_png, run_file_balance, shared_pair_ks
from scipy import stats

from lemsim.cli import main


def _commands():
    from lemsim.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("command", sorted(_commands()))
def test_every_command_s_help_renders_every_option(capsys, command):
    """argparse %-formats help strings: a stray % in a docstring breaks --help."""
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for action in _commands()[command]._actions:
        for flag in action.option_strings:
            assert flag in out, flag


def run_pack(tmp_path, name, *args):
    out = tmp_path / name
    rc = main(["pack", "-q", "--out", str(out), *args])
    return rc, out


def test_same_seed_gives_byte_identical_file_and_other_seeds_differ(tmp_path):
    rc1, a = run_pack(tmp_path, "a.nc", "--n-particles", "120", "--seed", "4")
    rc2, b = run_pack(tmp_path, "b.nc", "--n-particles", "120", "--seed", "4")
    rc3, c = run_pack(tmp_path, "c.nc", "--n-particles", "120", "--seed", "5")
    assert rc1 == rc2 == rc3 == 0
    assert a.read_bytes() == b.read_bytes()
    with xr.open_dataset(a) as da, xr.open_dataset(c) as dc:
        assert da.attrs["seed"] == 4 and dc.attrs["seed"] == 5
        assert not (da["x"].values == dc["x"].values).any()


def test_file_follows_the_data_contract(tmp_path):
    rc, out = run_pack(tmp_path, "p.nc", "--n-particles", "120", "--seed", "2")
    assert rc == 0
    with xr.open_dataset(out) as ds:
        assert ds.sizes["particle"] == 120
        for name in ("x", "y", "radius", "rattler"):
            assert "units" in ds[name].attrs and "long_name" in ds[name].attrs
        for name in (
            "width",
            "height",
            "solid_fraction",
            "coordination",
            "n_rattlers",
            "max_overlap",
            "mean_overlap",
            "pressure_measured",
            "unbalanced_force_ratio",
            "seed",
            "source",
            "Conventions",
        ):
            assert name in ds.attrs, name
        assert ds.attrs["lemsim_kind"] == "packing"
        assert (ds["x"] >= 0).all() and (ds["x"] < ds.attrs["width"]).all()


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--n-particles", "1"], "n_particles"),
        (["--n-particles", "5"], "n_particles"),
        (["--diameter-ratio", "0.5"], "diameter_ratio"),
        (["--pressure=-1e-4"], "pressure"),
        (["--pressure", "0"], "pressure"),
        (["--contact-stiffness", "0"], "contact_stiffness"),
        (["--friction=-0.1"], "friction"),
        (["--seed=-3"], "seed"),
        (["--pressure", "nan"], "pressure"),
    ],
)
def test_bad_parameters_name_the_parameter_and_leave_no_file(tmp_path, capsys, args, names):
    rc, out = run_pack(tmp_path, "bad.nc", *args)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert names in err and "expected" in err
    assert len(err.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("where", ["missing_dir/out.nc", "a_file/out.nc"])
def test_unwritable_output_path(tmp_path, capsys, where):
    (tmp_path / "a_file").write_text("not a directory")
    rc = main(["pack", "-q", "--n-particles", "50", "--out", str(tmp_path / where)])
    err = capsys.readouterr().err
    assert rc == 2 and "--out" in err and "does not exist" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_non_integer_option_is_rejected_by_name(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "lemsim",
            "pack",
            "--n-particles",
            "abc",
            "--out",
            str(tmp_path / "x.nc"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "--n-particles" in proc.stderr
    assert not (tmp_path / "x.nc").exists()


def test_info_prints_provenance(tmp_path, capsys):
    rc, out = run_pack(tmp_path, "p.nc", "--n-particles", "60", "--seed", "9")
    assert rc == 0
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "source" in text and "lemsim" in text and "seed" in text and ": 9" in text
    assert main(["info", str(tmp_path / "nope.nc")]) == 2


@pytest.fixture(scope="module")
def packing_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("pk") / "packing.nc"
    assert main(["pack", "-q", "--n-particles", "150", "--seed", "3", "--out", str(out)]) == 0
    return out


def test_discretize_is_byte_identical_and_carries_provenance(tmp_path, packing_file):
    outs = []
    for name in ("a.nc", "b.nc"):
        out = tmp_path / name
        argv = ["discretize", "-q", str(packing_file), "--rho-m", "0.03", "--out", str(out)]
        assert main(argv) == 0
        outs.append(out)
    assert outs[0].read_bytes() == outs[1].read_bytes()
    from lemsim.io import sha256

    with xr.open_dataset(outs[0]) as ds:
        assert ds.attrs["lemsim_kind"] == "lattice"
        assert ds.attrs["input_sha256"] == sha256(packing_file)
        assert ds.attrs["rho_m"] == pytest.approx(0.03, abs=1e-4)
        assert ds["node_bridge"].dtype.kind == "i" and ds["node_particle"].dtype.kind == "i"
        for flag in ("node_phase", "bond_class"):
            assert "flag_meanings" in ds[flag].attrs


def test_phases_figure(tmp_path, packing_file):
    lat = tmp_path / "l.nc"
    assert main(["discretize", "-q", str(packing_file), "--rho-m", "max", "--out", str(lat)]) == 0
    png = tmp_path / "phases.png"
    assert main(["figure", "phases", str(lat), "--out", str(png)]) == 0
    with xr.open_dataset(lat) as ds:
        w, h = ds.attrs["width"], ds.attrs["height"]
        phase = ds["node_phase"].values
    img = check_png(png, (7.0, 7.0 * h / w + 0.6), 150)
    # The map shows the file's phases: grain (tan) and matrix (blue) cells cover the
    # picture in the proportion of their nodes (each node's cell has the same area).
    rgb = np.round(img[..., :3] * 255).astype(int)
    grain = np.all(rgb == (0xB0, 0xA1, 0x8A), axis=-1).sum()
    matrix = np.all(rgb == (0x3B, 0x7D, 0xD8), axis=-1).sum()
    assert grain > 0 and matrix > 0
    expect = (phase == 2).sum() / (phase == 1).sum()
    assert matrix / grain == pytest.approx(expect, rel=0.1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l.nc", "phases.png"]


def _drop_radius(src, dst):
    with xr.open_dataset(src) as ds:
        ds.drop_vars("radius").to_netcdf(dst)


def _truncate(src, dst):
    dst.write_bytes(src.read_bytes()[:300])


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--rho-m=-0.01"], "rho_m"),
        (["--rho-m", "0.9"], "rho_m: expected at most"),
        (["--nodes-per-diameter", "1"], "nodes_per_diameter"),
        (["--width", "1e6"], "width"),
        ("missing-variable", "lacks the variable 'radius'"),
        ("truncated", "not a readable netCDF file"),
        ("wrong-kind", "expected a packing or grains file"),
        ("no-file", "no such file"),
    ],
)
def test_discretize_bad_inputs(tmp_path, capsys, packing_file, args, expect):
    src = packing_file
    if args == "missing-variable":
        src, args = tmp_path / "in.nc", []
        _drop_radius(packing_file, src)
    elif args == "truncated":
        src, args = tmp_path / "in.nc", []
        _truncate(packing_file, src)
    elif args == "wrong-kind":
        src, args = tmp_path / "in.nc", []
        main(["discretize", "-q", str(packing_file), "--rho-m", "0", "--out", str(src)])
    elif args == "no-file":
        src, args = tmp_path / "in.nc", []
    before = set(tmp_path.iterdir())
    rc = main(["discretize", "-q", str(src), *args, "--out", str(tmp_path / "out.nc")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert expect in err and len(err.splitlines()) == 1
    assert set(tmp_path.iterdir()) == before


@pytest.fixture(scope="module")
def lattice_file(tmp_path_factory, packing_file):
    out = tmp_path_factory.mktemp("lat") / "lattice.nc"
    argv = ["discretize", "-q", str(packing_file), "--nodes-per-diameter", "6", "--rho-m", "0.08"]
    assert main([*argv, "--out", str(out)]) == 0
    return out


def test_solve_writes_a_byte_identical_run_file_of_the_data_contract(tmp_path, lattice_file):
    from lemsim.io import sha256

    outs = []
    for name in ("a.nc", "b.nc"):
        out = tmp_path / name
        argv = ["solve", "-q", str(lattice_file), "--loading", "tension", "--kp-over-km", "10"]
        assert main([*argv, "--out", str(out)]) == 0
        outs.append(out)
    assert outs[0].read_bytes() == outs[1].read_bytes()
    with xr.open_dataset(outs[0]) as ds:
        assert ds.attrs["lemsim_kind"] == "run"
        assert ds.attrs["input_sha256"] == sha256(lattice_file)
        assert ds.attrs["loading"] == "tension" and ds.attrs["kp_over_km"] == 10.0
        assert ds.attrs["contact_law"] == "unilateral" and "packing_sha256" in ds.attrs
        for name in (
            "u_x",
            "sigma_yy",
            "bond_force",
            "f_n",
            "f_t",
            "macro_stress_yy",
            "effective_modulus",
            "solver_residual",
            "active_set_iterations",
        ):
            assert "units" in ds[name].attrs and "long_name" in ds[name].attrs, name
        # The recorded residual is the file's bond forces' out-of-balance, within tolerance.
        relative, top, bottom = run_file_balance(ds)
        assert relative <= ds.attrs["tolerance"]
        assert float(ds["solver_residual"]) == pytest.approx(relative, rel=1e-3)
        assert top == pytest.approx(ds.attrs["f_top"], rel=1e-8)
        assert bottom == pytest.approx(-ds.attrs["f_top"], rel=1e-8)
        assert int(ds["active_set_iterations"]) >= 1
        assert float(ds["macro_stress_yy"]) > 0 and float(ds["macro_strain_yy"]) > 0
        for name in ds.data_vars:
            if ds[name].dtype.kind == "f":
                assert np.isfinite(ds[name].values).all(), name
        assert ds.sizes["contact"] > 0 and ds.attrs["virial_mismatch"] <= 1e-8


@pytest.mark.parametrize("command", ["solve", "fracture"])
def test_a_run_file_holds_no_geometry_and_rebuilds_the_lattices_exactly(tmp_path, lattice_file,
                                                                        command):  # fmt: skip
    """Run and fracture files alike: the lattice's geometry is rebuilt, never stored."""
    from lemsim.lattice import geometry_of as geometry

    out = tmp_path / "run.nc"
    extra = ["--max-events", "12"] if command == "fracture" else []
    assert main([command, "-q", str(lattice_file), "--loading", "compression", *extra, "--out",
                 str(out)]) == 0  # fmt: skip
    with xr.open_dataset(out) as run, xr.open_dataset(lattice_file) as lat:
        for name in ("node_x", "node_y", "node_bridge", "node_d2", "bond_i", "bond_j",
                     "bond_class"):  # fmt: skip
            assert name not in run, name
        pos, bi, bj, cls = geometry(run)
        assert np.array_equal(pos[:, 0], lat["node_x"].values)
        assert np.array_equal(pos[:, 1], lat["node_y"].values)
        assert np.array_equal(bi, lat["bond_i"].values)
        assert np.array_equal(bj, lat["bond_j"].values)
        assert np.array_equal(cls, lat["bond_class"].values)
        assert run.sizes["bond"] == lat.sizes["bond"]


def test_solve_compression_gives_the_opposite_sign(tmp_path, lattice_file):
    out = tmp_path / "c.nc"
    assert main(["solve", "-q", str(lattice_file), "--loading", "compression",
                 "--out", str(out)]) == 0  # fmt: skip
    with xr.open_dataset(out) as ds:
        assert float(ds["macro_stress_yy"]) < 0 and float(ds["macro_strain_yy"]) < 0
        assert float(ds["effective_modulus"]) > 0
        # Compression positive for contact normal forces: most pairs push.
        assert (ds["f_n"] > 0).mean() > 0.5


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--kp-over-km", "-1"], "kp_over_km: expected a number > 0"),
        (["--kp-over-km", "0"], "kp_over_km: expected a number > 0"),
        (["--strain", "0"], "strain: expected a number > 0"),
        (["--k-pm", "-2"], "k_pm"),
        (["--max-active-set-iterations", "1"], "max_active_set_iterations"),
        ("packing-given", "expected a lattice file"),
        ("no-file", "no such file"),
        ("unwritable", "does not exist"),
    ],
)
def test_solve_bad_inputs(tmp_path, capsys, packing_file, lattice_file, args, expect):
    src, out = lattice_file, tmp_path / "out.nc"
    if args == "packing-given":
        src, args = packing_file, []
    elif args == "no-file":
        src, args = tmp_path / "none.nc", []
    elif args == "unwritable":
        out, args = tmp_path / "nodir" / "out.nc", []
    before = set(tmp_path.iterdir())
    rc = main(["solve", "-q", str(src), *args, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert expect in err and len(err.splitlines()) == 1
    assert set(tmp_path.iterdir()) == before


def test_solve_rejects_an_unknown_loading(lattice_file, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "lemsim", "solve", str(lattice_file), "--loading", "shear",
         "--out", str(tmp_path / "x.nc")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2 and "--loading" in proc.stderr and "shear" in proc.stderr
    assert not (tmp_path / "x.nc").exists()


def test_dem_and_compare_write_files_of_the_data_contract(tmp_path, packing_file, lattice_file):
    run_ = tmp_path / "run.nc"
    out = tmp_path / "dem.nc"
    cmp_ = tmp_path / "cmp.nc"
    png = tmp_path / "forces.png"
    assert main(["solve", "-q", str(lattice_file), "--out", str(run_)]) == 0
    argv = ["dem", "-q", str(packing_file), "--lattice", str(lattice_file), "--out", str(out)]
    assert main(argv) == 0
    again = tmp_path / "again.nc"
    assert main([*argv[:-1], str(again)]) == 0
    assert out.read_bytes() == again.read_bytes()
    with xr.open_dataset(out) as ds:
        assert ds.attrs["lemsim_kind"] == "dem" and ds.attrs["method"] == "md"
        assert float(ds["unbalanced_force_ratio"]) <= 1e-6
        assert ds.sizes["contact"] > 0 and ds.sizes["report"] >= 1
        for name in ("f_n", "f_t", "u_x", "theta", "macro_stress_yy", "effective_modulus"):
            assert "units" in ds[name].attrs and "long_name" in ds[name].attrs, name
    assert main(["compare", "-q", str(run_), str(out), "--out", str(cmp_)]) == 0
    expect, shared = shared_pair_ks(run_, out)
    with xr.open_dataset(cmp_) as ds:
        assert ds.attrs["n_shared_pairs"] == shared > 10
        for name in ("f_n", "f_t", "f_t_over_f_n"):
            pdf = ds[f"pdf_{name}"]
            width = np.diff(pdf[f"bin_{name}"].values).mean()
            total = pdf.sum(f"bin_{name}").values * width
            assert np.all((total > 0.9) & (total <= 1 + 1e-9)), (name, total)
            ks, pair = expect[name]
            assert float(ds[f"ks_{name}"]) == pytest.approx(ks, abs=1e-12)
            assert float(ds[f"ks_{name}"]) == pytest.approx(stats.ks_2samp(*pair).statistic,
                                                            abs=1e-12)  # fmt: skip
    assert main(["figure", "forces", str(cmp_), "--out", str(png)]) == 0
    check_png(png, (12, 3.8), 100)


@pytest.mark.parametrize(
    ("case", "expect"),
    [
        ("other-packing", "made from another packing"),
        ("lattice-as-packing", "expected a packing or grains file"),
        ("bad-k-n", "k_n: expected a number > 0"),
        ("bad-friction", "friction"),
        ("bad-increments", "increments"),
        ("compare-loadings", "differs from the run's"),
    ],
)
def test_dem_bad_inputs(tmp_path, capsys, packing_file, lattice_file, case, expect):
    out = tmp_path / "out.nc"
    base = ["dem", "-q", str(packing_file), "--lattice", str(lattice_file)]
    if case == "other-packing":
        other = tmp_path / "other.nc"
        assert main(["pack", "-q", "--n-particles", "60", "--seed", "9", "--out", str(other)]) == 0
        argv = ["dem", "-q", str(other), "--lattice", str(lattice_file)]
    elif case == "lattice-as-packing":
        argv = ["dem", "-q", str(lattice_file), "--lattice", str(lattice_file)]
    elif case == "bad-k-n":
        argv = [*base, "--k-n", "-1"]
    elif case == "bad-friction":
        argv = [*base, "--friction", "-0.1"]
    elif case == "bad-increments":
        argv = [*base, "--increments", "0"]
    else:
        run_, dem_ = tmp_path / "r.nc", tmp_path / "d.nc"
        assert main(["solve", "-q", str(lattice_file), "--loading", "tension",
                     "--out", str(run_)]) == 0  # fmt: skip
        assert main([*base, "--method", "static", "--out", str(dem_)]) == 0
        argv = ["compare", "-q", str(run_), str(dem_)]
    before = set(tmp_path.iterdir())
    rc = main([*argv, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert expect in err and len(err.splitlines()) == 1
    assert set(tmp_path.iterdir()) == before


def test_sample_without_a_path_between_the_platens_is_a_clear_error(tmp_path, capsys,
                                                                     packing_file):  # fmt: skip
    # Disks shrunk apart and no matrix: every grain floats, nothing joins the platens.
    loose = tmp_path / "loose.nc"
    with xr.open_dataset(packing_file) as ds:
        ds = ds.load()
    ds["radius"] = ds["radius"] * 0.4
    ds.attrs["solid_fraction"] *= 0.4**2  # the contract: the disks' area over the box's
    ds.to_netcdf(loose)
    lat = tmp_path / "lat.nc"
    argv = ["discretize", "-q", str(loose), "--nodes-per-diameter", "6", "--rho-m", "0"]
    assert main([*argv, "--out", str(lat)]) == 0
    out = tmp_path / "run.nc"
    assert main(["solve", "-q", str(lat), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "lat.nc" in err and "no path of bonds joins the bottom and top platens" in err
    assert not out.exists()


def test_active_set_cycling_is_a_one_line_error_naming_the_lattice(tmp_path, capsys):
    # The plain active-set method (--line-search none) cycles on this sparsely cemented
    # sample (see test_solver); the CLI reports it like any solver failure.
    pk, lat, out = tmp_path / "p.nc", tmp_path / "sparse.nc", tmp_path / "run.nc"
    assert main(["pack", "-q", "--n-particles", "80", "--seed", "1", "--out", str(pk)]) == 0
    argv = ["discretize", "-q", str(pk), "--nodes-per-diameter", "8", "--rho-m", "0.02"]
    assert main([*argv, "--out", str(lat)]) == 0
    argv = ["solve", "-q", str(lat), "--loading", "compression", "--kp-over-km", "1"]
    assert main([*argv, "--line-search", "none", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "sparse.nc (compression): active-set cycling" in err and "relative residual" in err
    assert not out.exists()
    assert main([*argv, "--out", str(out)]) == 0
    assert out.exists()


def test_fracture_summary_records_the_model_and_refuses_runs_of_two(tmp_path, capsys,
                                                                    lattice_file):  # fmt: skip
    """The study carries its runs' bond law and criterion; runs that differ in one would
    share a cell of its grid, so it refuses them, naming the attribute, and writes nothing."""
    import xarray as xr

    runs = {}
    for name, extra in (("brittle", []), ("saw", ["--teeth", "3", "--crack-opening", "2e-3"])):
        for loading in ("tension", "compression"):
            out = tmp_path / f"{name}_{loading}.nc"
            argv = ["fracture", "-q", str(lattice_file), "--loading", loading,
                    "--max-events", "12", *extra, "--out", str(out)]  # fmt: skip
            assert main(argv) == 0
            runs[name, loading] = str(out)
    study = tmp_path / "study.nc"
    argv = ["fracture-summary", runs["saw", "tension"], runs["saw", "compression"]]
    assert main([*argv, "--out", str(study)]) == 0
    with xr.open_dataset(study) as ds:
        assert ds.attrs["teeth"] == 3 and ds.attrs["crack_opening"] == 2e-3
        assert ds.attrs["critical_distance"] == 0.0 and ds.attrs["softening"] == "next_break"
        assert ds.attrs["nodes_per_diameter"] == 6
    mixed = tmp_path / "mixed.nc"
    argv = ["fracture-summary", runs["brittle", "tension"], runs["saw", "compression"]]
    assert main([*argv, "--out", str(mixed)]) == 2
    err = capsys.readouterr().err
    assert "'teeth' (1 against 3)" in err and "'crack_opening' (None against 0.002)" in err
    assert "one model" in err
    assert not mixed.exists()


def test_export_of_a_fracture_file_shows_its_broken_bonds(ci_grid, tmp_path):
    import meshio

    from lemsim.lattice import geometry_of

    path = ci_grid / "results/fracture/n100_s1/nd8_rho_m0.05/tension_kp25_pm0.001.nc"
    out = tmp_path / "cracks.vtu"
    assert main(["export", str(path), "--out", str(out)]) == 0
    mesh = meshio.read(out)
    with xr.open_dataset(path) as ds:
        pos, bi, bj, cls = geometry_of(ds)
        broken = ds["bond_broken"].values
        phase = ds["node_phase"].values
    solid = phase != 0
    assert mesh.points.shape == (int(solid.sum()), 3) and np.all(mesh.points[:, 2] == 0)
    lines = mesh.cells_dict["line"]
    np.testing.assert_allclose(mesh.points[lines[:, 0], :2], pos[bi])
    np.testing.assert_allclose(mesh.points[lines[:, 1], :2], pos[bj])
    np.testing.assert_array_equal(mesh.cell_data["bond_class"][0], cls)
    np.testing.assert_array_equal(mesh.cell_data["bond_broken"][0], broken)
    assert broken.sum() > 0


def test_verbose_is_lemsim_s_debug_log_not_the_libraries(tmp_path):
    # -v once set the root logger to DEBUG, and numba's compiler passes filled the log.
    code = ("import logging, sys; from lemsim.cli import main; "
            "rc = main(['pack', '-v', '--n-particles', '20', '--out', sys.argv[1]]); "
            "print(rc, *(logging.getLogger(n).getEffectiveLevel() "
            "for n in ('lemsim.packing', 'numba', 'matplotlib')))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "p.nc")],
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert out.split() == ["0", "10", "30", "30"]
