"""The Snakemake workflow on the reduced grid, run from a clean directory."""

import ast
import re
import shutil
import subprocess

import numpy as np
import pytest
import xarray as xr
import yaml
from checks import check_pdf, check_png, run_file_balance, shared_pair_ks
from snakerun import ENV, ROOT, SNAKEMAKE, snakemake

from lemsim.convergence import OBSERVABLES
from lemsim.params import DemParams, FractureParams, LatticeParams, PackingParams, SolveParams


def test_ci_grid_makes_the_packings_and_lattices_and_a_rerun_does_nothing(ci_grid):
    tmp_path = ci_grid
    cfg = yaml.safe_load((ROOT / "config/ci.yaml").read_text())
    for study, sample in cfg["packing"]["samples"].items():
        for seed in sample["seeds"]:
            stem = f"n{sample['n_particles']}_s{seed}"
            with xr.open_dataset(tmp_path / f"results/packings/{stem}.nc") as ds:
                assert ds.sizes["particle"] == sample["n_particles"]
                assert ds.attrs["seed"] == seed
                assert 0.82 <= ds.attrs["solid_fraction"] <= 0.85
            assert (tmp_path / f"logs/pack/{stem}.log").exists()
            grid = cfg["lattice"][study]
            for rho in grid["rho_m"]:
                name = f"{stem}/nd{grid['nodes_per_diameter']}_rho_m{rho}"
                with xr.open_dataset(tmp_path / f"results/lattices/{name}.nc") as ds:
                    assert ds.attrs["nodes_per_diameter"] == grid["nodes_per_diameter"]
                    if rho == "max":
                        assert ds.attrs["rho_m"] == ds.attrs["pore_fraction"]
                    else:
                        assert abs(ds.attrs["rho_m"] - rho) <= 1.0 / ds.sizes["node"]
                    aspect = ds.attrs["height"] / ds.attrs["width"]
                check_png(tmp_path / f"results/figures/phases/{name}.png",
                          (7.0, 7.0 * aspect + 0.6), 150)  # fmt: skip
                if study == "fracture":
                    continue
                for loading in cfg["solve"]["loadings"]:
                    for kp in cfg["solve"][study]["kp_over_km"]:
                        run = tmp_path / f"results/runs/{name}/{loading}_kp{kp:g}.nc"
                        with xr.open_dataset(run) as ds:
                            assert ds.attrs["lemsim_kind"] == "run"
                            assert ds.attrs["loading"] == loading
                            assert ds.attrs["kp_over_km"] == kp
                            relative, top, _ = run_file_balance(ds)
                            assert relative <= ds.attrs["tolerance"]
                            assert top == pytest.approx(ds.attrs["f_top"], rel=1e-8)
                            sign = 1 if loading == "tension" else -1
                            assert sign * float(ds["macro_stress_yy"]) > 0
    dem_sample = cfg["packing"]["samples"]["dem"]
    grid = cfg["lattice"]["dem"]
    for seed in dem_sample["seeds"]:
        for rho in grid["rho_m"]:
            stem = f"n{dem_sample['n_particles']}_s{seed}/nd{grid['nodes_per_diameter']}_rho_m{rho}"
            for loading in cfg["solve"]["loadings"]:
                with xr.open_dataset(tmp_path / f"results/dem/{stem}/{loading}.nc") as ds:
                    assert ds.attrs["lemsim_kind"] == "dem" and ds.attrs["loading"] == loading
                    assert float(ds["unbalanced_force_ratio"]) <= cfg["dem"]["force_tolerance"]
                for kp in cfg["solve"]["dem"]["kp_over_km"]:
                    name = f"{stem}/{loading}_kp{kp:g}"
                    with xr.open_dataset(tmp_path / f"results/dem/{name}_comparison.nc") as ds:
                        assert ds.attrs["n_shared_pairs"] > 100
                        run = tmp_path / f"results/runs/{name}.nc"
                        ks, shared = shared_pair_ks(run, tmp_path / f"results/dem/{stem}/"
                                                    f"{loading}.nc")  # fmt: skip
                        assert ds.attrs["n_shared_pairs"] == shared
                        for key, (value, _) in ks.items():
                            assert float(ds[f"ks_{key}"]) == pytest.approx(value, abs=1e-12)
                        # Compression as test_dem's bound on its sample; tension, softer at
                        # this coarse grid (8 nodes per diameter: 0.19 here), below 0.25.
                        bound = 0.15 if loading == "compression" else 0.25
                        assert float(ds["ks_f_n"]) < bound
                    check_png(tmp_path / f"results/figures/forces/{name}.png", (12, 3.8), 100)
    # The paper's figures at the sizes their functions set (maps 7 inches wide, their
    # height the sample's; pdf panels 12 inches).
    sizes = {"fig1": ((7, None), 150), "fig2": ((7, None), 150), "fig3": ((12, 5), 150),
             "fig4": ((12, 4.5), 150), "fig5": ((12, 4.5), 150), "fig6": ((12, 3.8), 100),
             "grains": ((7, None), 150)}  # fmt: skip
    for fig, (size, dpi) in sizes.items():
        check_png(tmp_path / f"results/figures/{fig}.png", size, dpi)
        check_pdf(tmp_path / f"results/figures/{fig}.pdf", size[0])
    _check_study(tmp_path, cfg)
    _check_fracture(tmp_path, cfg)
    _check_gravel(tmp_path, cfg)
    again = snakemake(tmp_path, "-c2", "--configfile", str(ROOT / "config/ci.yaml"))
    assert again.returncode == 0
    assert "Nothing to be done" in again.stdout + again.stderr
    # One more k_p / k_m: only the new solves and what reads them are planned.
    more = yaml.safe_load((ROOT / "config/ci.yaml").read_text())
    more["solve"]["stress"]["kp_over_km"].append(5)
    (tmp_path / "more.yaml").write_text(yaml.safe_dump(more))
    plan = snakemake(tmp_path, "-n", "--configfile", str(tmp_path / "more.yaml"))
    (tmp_path / "more.yaml").unlink()
    assert plan.returncode == 0, plan.stderr[-2000:]
    text = " ".join((plan.stdout + plan.stderr).split())
    stress = cfg["packing"]["samples"]["stress"]
    new = (
        len(stress["seeds"])
        * len(cfg["lattice"]["stress"]["rho_m"])
        * len(cfg["solve"]["loadings"])
    )
    assert f"solve {new}" in text and f"summarize {new}" in text
    assert "aggregate 1" in text and "figure 6" in text
    for rule in ("pack ", "discretize ", "dem ", "compare_forces "):
        assert f" {rule}" not in text.split("Job stats:")[-1].split("Reasons:")[0], rule


def _check_study(workdir, cfg):
    """study.nc holds the grid and agrees with the run files it summarizes."""
    with xr.open_dataset(workdir / "results/study.nc") as st:
        stress = cfg["packing"]["samples"]["stress"]
        grid = cfg["lattice"]["stress"]
        assert st.attrs["lemsim_kind"] == "study"
        assert list(st["rho_m"].values) == sorted(str(r) for r in grid["rho_m"])
        assert sorted(st["kp_over_km"].values) == sorted(cfg["solve"]["stress"]["kp_over_km"])
        assert sorted(st["loading"].values) == sorted(cfg["solve"]["loadings"])
        assert list(st["seed"].values) == stress["seeds"]
        width = np.diff(st["bin_sigma_yy"].values).mean()
        integral = st["pdf_sigma_yy"].sel(node_class="all").sum("bin_sigma_yy") * width
        assert np.all(np.abs(integral.values - 1) < 5e-3)  # a few nodes beyond the bins
        for name in ("f_n", "f_t"):
            w = np.diff(st[f"bin_{name}"].values).mean()
            total = (st[f"pdf_{name}"].sum(f"bin_{name}") * w).values
            assert np.all((total > 0.9) & (total <= 1 + 1e-9))
        seed, rho = stress["seeds"][0], grid["rho_m"][0]
        run = f"results/runs/n{stress['n_particles']}_s{seed}/"
        run += f"nd{grid['nodes_per_diameter']}_rho_m{rho}/compression_kp25.nc"
        with xr.open_dataset(workdir / run) as ds:
            sigma = ds["sigma_yy"].values
            solid = ds["node_phase"].values != 0
            # The mean of sigma_yy / sigma_bar over all cells is 1, so over the solid ones:
            expected = sigma.size / solid.sum()
            modulus = float(ds["effective_modulus"])
        cell = st.sel(rho_m=str(rho), kp_over_km=25.0, loading="compression", seed=seed)
        mean = float(cell["moment_sigma_yy"].sel(node_class="all", moment="mean"))
        assert mean == pytest.approx(expected, rel=1e-10)
        assert float(cell["effective_modulus"]) == modulus
        assert st["comparison_pdf_f_n"].sizes["method"] == 2


def _check_fracture(workdir, cfg):
    """Every fracture run, its crack map, fracture_study.nc and the two fracture figures."""
    sample, grid, fr = (cfg["packing"]["samples"]["fracture"], cfg["lattice"]["fracture"],
                        cfg["fracture"])  # fmt: skip
    peaks = {}
    for seed in sample["seeds"]:
        for rho in grid["rho_m"]:
            stem = f"n{sample['n_particles']}_s{seed}/nd{grid['nodes_per_diameter']}_rho_m{rho}"
            for loading in fr["loadings"]:
                for pm in fr["tension_pm"]:
                    name = f"{stem}/{loading}_kp{fr['kp_over_km']:g}_pm{pm:g}"
                    with xr.open_dataset(workdir / f"results/fracture/{name}.nc") as ds:
                        assert ds.attrs["lemsim_kind"] == "fracture"
                        assert ds.attrs["status"] in ("softened", "disconnected", "max_events")
                        assert ds.attrs["tension_pm"] == pm
                        _check_final_state(workdir / f"results/lattices/{stem}.nc", ds)
                        sign = 1 if loading == "tension" else -1
                        assert sign * float(ds["peak_stress"]) > 0
                        # One event per tooth; a bond breaks at its last (teeth = 1: at once),
                        # after teeth - 1 of its own in tension, or crushed at any tooth.
                        teeth = ds.attrs["teeth"]
                        assert teeth == fr.get("teeth", 1)
                        final = ds["event_tooth"].values == teeth
                        assert int(final.sum()) == int(ds["bond_broken"].sum())
                        crushed = final & (ds["event_mode"].values == 1)
                        pulled = final & ~crushed
                        assert ds.sizes["event"] >= teeth * pulled.sum() + crushed.sum()
                        peaks[seed, rho, loading, pm] = float(ds["peak_stress"])
                        aspect = ds.attrs["height"] / ds.attrs["width"]
                    check_png(workdir / f"results/figures/cracks/{name}.png",
                              (7.0, 7.0 * aspect + 0.6), 150)  # fmt: skip
    with xr.open_dataset(workdir / "results/fracture_study.nc") as st:
        assert st.attrs["lemsim_kind"] == "fracture_study"
        for (seed, rho, loading, pm), peak in peaks.items():
            cell = st["peak_stress"].sel(seed=seed, rho_m=str(rho), loading=loading,
                                         tension_pm=pm)  # fmt: skip
            assert float(cell) == peak
    loadings = len(fr["loadings"])
    for fig, size in (("strength", (11, 4.2)), ("response", (5.5 * loadings, 4.2))):
        check_png(workdir / f"results/figures/{fig}.png", size, 100)
        check_pdf(workdir / f"results/figures/{fig}.pdf", size[0])


def _check_final_state(lattice_path, ds):
    """The fracture file's last state against a fresh solve of its damaged lattice.

    The file records no forces, but what it records of its end (each bond's tooth and
    whether it broke, the last event's load factor and the stress after it) fixes the
    damaged lattice's stiffnesses and the stress it must carry: a fresh solve of that
    lattice, with its own factorization, must give the same stress. A wrong tooth or
    break record, or an equilibrium left off balance by the low-rank updates, fails it.
    """
    import dataclasses

    from lemsim.contract import plain
    from lemsim.lattice import BOND_PP, from_dataset
    from lemsim.sawtooth import equivalent_end, teeth_of
    from lemsim.solver import solve

    with xr.open_dataset(lattice_path) as lat_ds:
        lat = from_dataset(lat_ds.load())
    attrs = {k: plain(v) for k, v in ds.attrs.items()}
    params = SolveParams(**{f.name: None if attrs[f.name] == "default" else attrs[f.name]
                            for f in dataclasses.fields(SolveParams)})  # fmt: skip
    fp = FractureParams(**{f.name: attrs[f.name] for f in dataclasses.fields(FractureParams)})
    cls = lat.bond_class
    k = params.class_stiffness()[cls]
    f_t = fp.thresholds()[0][cls] * params.k_m * lat.spacing
    w_c = fp.crack_opening_at(lat.spacing)
    softens = cls != BOND_PP
    end = np.full(k.size, w_c)
    end[softens] = equivalent_end((f_t / k)[softens], w_c, fp.teeth, fp.tooth_spacing)
    tooth = np.minimum(ds["bond_tooth"].values, fp.teeth - 1)
    _, secant = teeth_of(k, f_t, tooth, fp.teeth, end, fp.tooth_spacing)
    stiffness = np.where(ds["bond_broken"].values == 1, 0.0, secant)
    fresh = solve(lat, params, bond_stiffness=stiffness)
    expect = fresh.f_top / lat.width * float(ds["event_load_factor"][-1])
    assert float(ds["event_stress_after"][-1]) == pytest.approx(expect, rel=1e-6, abs=1e-12)


def _check_gravel(workdir, cfg):
    """The photograph's pipeline: grain map, runs with grain stresses, study, figures."""
    base = workdir / "results/gravel"
    gcfg = cfg["gravel"]
    with xr.open_dataset(base / "grains.nc") as g:
        assert g.attrs["lemsim_kind"] == "grains" and g.attrs["n_grains"] > 100
        assert g.attrs["threshold"] == gcfg["segment"]["threshold"]
        assert {"n_merged", "n_dropped", "solid_fraction", "coordination"} <= set(g.attrs)
        assert "image" in g and g["label"].shape == (512, 512)
    nd, kp = gcfg["lattice"]["nodes_per_diameter"], gcfg["solve"]["kp_over_km"]
    for rho in gcfg["lattice"]["rho_m"]:
        for loading in ("tension", "compression"):
            with xr.open_dataset(base / f"runs/nd{nd}_rho_m{rho}/{loading}_kp{kp:g}.nc") as r:
                assert r.attrs["grain_shape"] == "image"
                assert r.attrs["width"] == pytest.approx(gcfg["lattice"]["width"], abs=1e-12)
                total = float((r["grain_area"] * r["grain_sigma_yy"]).sum()
                              + r["matrix_area"] * r["matrix_sigma_yy"])  # fmt: skip
                expect = r.attrs["f_top"] * r.attrs["platen_distance"]
                assert total == pytest.approx(expect, rel=1e-8)
                assert np.allclose(np.hypot(r["normal_x"], r["normal_y"]), 1.0)
    with xr.open_dataset(base / "study.nc") as st:
        assert sorted(st["loading"].values) == ["compression", "tension"]
        width = np.diff(st["bin_grain_sigma_yy"].values).mean()
        total = (st["pdf_grain_sigma_yy"].sum("bin_grain_sigma_yy") * width).values
        assert np.all((total > 0.95) & (total <= 1 + 1e-9))
    for name in (
        "segmentation",
        "pdfs",
        *(f"{k}_{lo}" for k in ("stress", "grains", "cracks") for lo in ("tension", "compression")),
    ):
        size = ((12, 4.6), 150) if name == "pdfs" else ((7, None), 150)
        check_png(base / f"figures/{name}.png", *size)


def test_ci_grid_runs_the_3d_corner(ci_grid):
    # The 3D study's corner (config/ci.yaml, spheres): sphere packings, runs loaded along z,
    # the study and ladder on sigma_zz, their figures and the 2D-3D figure.
    cfg = yaml.safe_load((ROOT / "config/ci.yaml").read_text())
    sp = cfg["spheres"]
    base = ci_grid / "results/3d"
    n, nd = sp["n_particles"], sp["nodes_per_diameter"]
    for seed in sp["seeds"]:
        with xr.open_dataset(base / f"packings/n{n}_s{seed}.nc") as pk:
            assert pk.attrs["dimension"] == 3 and pk.sizes["particle"] == n
            assert 0.60 <= pk.attrs["solid_fraction"] <= 0.67  # random close packing
    with xr.open_dataset(base / "study.nc") as st:
        assert st.attrs["dimension"] == 3
        assert "pdf_sigma_zz" in st and "pdf_sigma_yy" not in st
        assert list(st["rho_m"].values) == sorted(str(r) for r in sp["rho_m"])
        assert sorted(st["kp_over_km"].values) == sorted(sp["kp_over_km"])
        modulus = st["effective_modulus"]
        # Stiffer grains and more matrix make a stiffer sample, in every cell of the grid.
        assert (modulus.sel(kp_over_km=25) > modulus.sel(kp_over_km=1)).all()
        assert (modulus.sel(rho_m="max") > modulus.sel(rho_m=str(sp["rho_m"][0]))).all()
        for seed in sp["seeds"]:
            for rho in sp["rho_m"]:
                for loading in cfg["solve"]["loadings"]:
                    for kp in sp["kp_over_km"]:
                        path = base / f"runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
                        cell = st.sel(rho_m=str(rho), kp_over_km=kp, loading=loading, seed=seed)
                        with xr.open_dataset(path) as r:
                            assert r.attrs["dimension"] == 3 and "u_z" in r
                            sign = 1 if loading == "tension" else -1
                            assert sign * float(r["macro_stress_zz"]) > 0
                            assert float(cell["effective_modulus"]) == float(r["effective_modulus"])
                            # sigma_bar is the mean over every cell, voids (stress 0)
                            # included: the mean of sigma_zz / sigma_bar over the solid nodes
                            # is exactly the node count over the solid count.
                            m = cell["moment_sigma_zz"].sel(node_class="all")
                            count = float(cell["count_sigma_zz"].sel(node_class="all"))
                            assert count == int((r["node_phase"] != 0).sum())
                            assert float(m.sel(moment="mean")) * count == pytest.approx(
                                r.sizes["node"], rel=1e-9
                            )
        width = np.diff(st["bin_sigma_zz"].values).mean()
        total = (st["pdf_sigma_zz"].sel(node_class="all").sum("bin_sigma_zz") * width).values
        assert np.all((total > 0.95) & (total <= 1 + 1e-9))
    ladder = sp["ladder"]
    with xr.open_dataset(base / "convergence.nc") as conv:
        assert list(conv["nodes_per_diameter"].values) == ladder["nodes_per_diameter"]
        assert {"sigma_zz_width", "sigma_zz_tail", "effective_modulus"} <= set(conv.data_vars)
        with xr.open_dataset(base / "study.nc") as st:  # the grid's resolution: its own runs
            at = {"rho_m": str(ladder["rho_m"][0]), "kp_over_km": ladder["kp_over_km"][0],
                  "seed": ladder["seeds"][0]}  # fmt: skip
            assert np.array_equal(
                conv["effective_modulus"].sel(nodes_per_diameter=nd, **at).squeeze().values,
                st["effective_modulus"].sel(**at).sel(loading=conv["loading"]).values,
            )
    for name in ("section", "fig4", "fig5"):
        size = ((7, None), 150) if name == "section" else ((12, 4.5), 150)
        check_png(base / f"figures/{name}.png", *size)
        check_pdf(base / f"figures/{name}.pdf", size[0][0])
    for obs in ("effective_modulus", "sigma_zz_width", "sigma_zz_tail"):
        assert (base / f"figures/convergence/{obs}.png").stat().st_size > 0
    check_png(ci_grid / "results/figures/dimensions.png", (14, 4.2), 100)


def test_ci_grid_runs_the_3d_fracture_corner(ci_grid):
    # The 3D fracture corner (config/ci.yaml, spheres.fracture): fracture runs on FCC
    # lattices in both loadings, their study, ladder and figures.
    cfg = yaml.safe_load((ROOT / "config/ci.yaml").read_text())
    fr = cfg["spheres"]["fracture"]
    base = ci_grid / "results/3d"
    n, nd, rho, pm = (
        fr["n_particles"],
        fr["nodes_per_diameter"],
        fr["rho_m"][0],
        fr["tension_pm"][0],
    )
    kp = cfg["fracture"]["kp_over_km"]
    with xr.open_dataset(base / "fracture_study.nc") as st:
        assert st.attrs["dimension"] == 3 and st.attrs["nodes_per_diameter"] == nd
        peak = {}
        for loading in cfg["fracture"]["loadings"]:
            path = base / f"fracture/n{n}_s1/nd{nd}_rho_m{rho}/{loading}_kp{kp}_pm{pm:g}.nc"
            cell = st.sel(rho_m=str(rho), tension_pm=pm, loading=loading, seed=1)
            with xr.open_dataset(path) as f:
                assert f.attrs["dimension"] == 3 and "event_z" in f
                assert f.attrs["status"] == "softened"
                assert float(cell["peak_stress"]) == float(f["peak_stress"])
                assert int(cell["n_events"]) == f.sizes["event"] > 100
                # The peak is the largest |stress| at a break, and its sign the loading's.
                stress = f["event_stress"].values
                assert float(f["peak_stress"]) == stress[np.argmax(np.abs(stress))]
                peak[loading] = abs(float(f["peak_stress"]))
                # Tension breaks the weak interface first: pm is the most broken class.
                if loading == "tension":
                    fraction = f["broken_fraction"].values
                    assert int(np.argmax(fraction)) == 2  # p, m, pm, pp
        assert peak["compression"] > 5 * peak["tension"]  # the thresholds' 10x, blunted
    with xr.open_dataset(base / "fracture_convergence.nc") as conv:
        rungs = {lo: _rungs(fr["ladder"], lo) for lo in cfg["fracture"]["loadings"]}
        assert conv["nodes_per_diameter"].values.tolist() == sorted(set().union(*rungs.values()))
        grid = conv["fracture_peak_stress"].sel(nodes_per_diameter=nd).squeeze()
        assert sorted(np.abs(grid.values).ravel()) == sorted(peak.values())
        # Each loading holds its own rungs, and the resolutions it was not run at are NaN.
        for loading, nds in rungs.items():
            series = conv["fracture_peak_stress"].sel(loading=loading).squeeze()
            ran = np.isfinite(series.values)
            assert series["nodes_per_diameter"].values[ran].tolist() == nds
            last = series.sel(nodes_per_diameter=nds[-2:]).values
            change = conv["fracture_peak_stress_last_change"].sel(loading=loading).squeeze()
            assert float(change) == pytest.approx((last[1] - last[0]) / abs(last[0]), rel=1e-12)
    for name in ("strength", "response"):
        assert (base / f"figures/{name}.png").stat().st_size > 10_000
    crack = base / f"figures/cracks/n{n}_s1/nd{nd}_rho_m{rho}/tension_kp{kp}_pm{pm:g}.png"
    check_png(crack, (7, None), 150)


def test_ci_grid_runs_the_ct_corner(ci_grid):
    # The CT corner (config/ci.yaml, ct): each 3D packing rendered into a scan, segmented
    # back into grains with no knowledge of them, its lattice solved along z, and the
    # first scan's grains broken in tension and compression.
    import tifffile

    cfg = yaml.safe_load((ROOT / "config/ci.yaml").read_text())
    ct = cfg["ct"]
    base = ci_grid / "results/ct"
    n, nd, vpd = ct["n_particles"], ct["lattice"]["nodes_per_diameter"], 12
    assert ct["voxelize"]["voxels_per_diameter"] == vpd
    for seed in ct["seeds"]:
        scan = tifffile.imread(base / f"scans/n{n}_s{seed}.tif")
        with xr.open_dataset(ci_grid / f"results/3d/packings/n{n}_s{seed}.nc") as pk:
            side = round(float(pk.attrs["width"]) * vpd)
        assert scan.shape == (side,) * 3 and scan.dtype == np.uint8
        # Two gray levels blurred and noised: the grains' mean well above the pores'.
        lo, hi = np.percentile(scan, [2, 98])
        assert 40 < lo < 90 < 170 < hi < 230
        with xr.open_dataset(base / f"grains/n{n}_s{seed}.nc") as g:
            assert g.attrs["dimension"] == 3 and g["label"].shape == scan.shape
            # Grown spheres: a denser solid than the packing's, its grains found again at
            # about the packing's mean diameter (measured: the scan's pixel size is 1 px).
            assert 0.68 < g.attrs["solid_fraction"] < 0.82
            assert 0.9 * vpd < g.attrs["measured_mean_diameter_px"] < 1.25 * vpd
            assert 0.7 * n < g.sizes["grain"] < 1.8 * n
            assert (g["grain_area"] >= ct["segment"]["min_grain_area"]
                    * g.attrs["pixel_size_d_mean"] ** 3 * (1 - 1e-9)).all()  # fmt: skip
    with xr.open_dataset(base / "study.nc") as st:
        assert st.attrs["dimension"] == 3 and "pdf_sigma_zz" in st
        assert sorted(st["seed"].values) == sorted(ct["seeds"])
        for seed in ct["seeds"]:
            for loading in cfg["solve"]["loadings"]:
                rho = ct["lattice"]["rho_m"][0]
                path = base / f"runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp25.nc"
                with xr.open_dataset(path) as r:
                    assert r.attrs["grain_shape"] == "image" and "u_z" in r
                    assert r.attrs["image_planes"] > 0 and r.attrs["dimension"] == 3
                    cell = st.sel(seed=seed, loading=loading, rho_m=str(rho), kp_over_km=25)
                    assert float(cell["effective_modulus"]) == float(r["effective_modulus"]) > 0
                    share = float(r["grain_load_share"].sum() + r["matrix_load_share"])
                    assert share == pytest.approx(1, rel=1e-9)
    check_png(base / "figures/segmentation.png", (7, None), 150)
    for loading in cfg["solve"]["loadings"]:
        check_png(base / f"figures/section_{loading}.png", (7, None), 150)
    check_png(base / "figures/pdfs.png", (12, 4.6), 150)
    # The segmented grains broken along z, in both loadings, with the fracture section's law.
    fr, peak = ct["fracture"], {}
    for loading in cfg["fracture"]["loadings"]:
        path = base / (f"fracture/n{n}_s{fr['seeds'][0]}/nd{fr['nodes_per_diameter']}_rho_m"
                       f"{fr['rho_m']}/{loading}_kp25_pm{fr['tension_pm']:g}.nc")  # fmt: skip
        with xr.open_dataset(path) as f:
            assert f.attrs["dimension"] == 3 and f.attrs["grain_shape"] == "image"
            assert f.attrs["teeth"] == cfg["fracture"]["teeth"] and "event_z" in f
            assert f.attrs["status"] in ("softened", "disconnected") and f.sizes["event"] > 20
            stress = f["event_stress"].values
            assert float(f["peak_stress"]) == stress[np.argmax(np.abs(stress))]
            assert np.sign(stress).max() == (1 if loading == "tension" else -1)
            peak[loading] = abs(float(f["peak_stress"]))
        check_png(base / f"figures/cracks_{loading}.png", (7, None), 150)
    assert peak["compression"] > 3 * peak["tension"]


def test_fig4_draws_the_pdfs_of_the_runs_summaries(ci_grid):
    # Fig. 4's curves, read off the figure, are the seed means of the pdfs in the runs'
    # own summary files (the study file aggregates them; the figure draws the study).
    from lemsim.figures import fig4

    cfg = yaml.safe_load((ROOT / "config/ci.yaml").read_text())
    sample, grid = cfg["packing"]["samples"]["stress"], cfg["lattice"]["stress"]
    with xr.open_dataset(ci_grid / "results/study.nc") as study:
        fig = fig4(study.load())
    drawn = 0
    for ax, loading in zip(fig.axes, ("tension", "compression"), strict=True):
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        for container, label in zip(ax.containers, labels, strict=True):
            rho = label.split("= ")[1].rstrip("$").strip()
            pdfs = []
            for seed in sample["seeds"]:
                path = (f"results/summaries/n{sample['n_particles']}_s{seed}/"
                        f"nd{grid['nodes_per_diameter']}_rho_m{rho}/{loading}_kp25.nc")  # fmt: skip
                with xr.open_dataset(ci_grid / path) as summary:
                    pdf = summary["pdf_sigma_yy"].sel(node_class="all").squeeze()
                    pdfs.append(pdf.values)
                    centres = pdf["bin_sigma_yy"].values
            mean = np.mean(pdfs, axis=0)
            x, y = container.lines[0].get_data()
            np.testing.assert_allclose(x, centres[mean > 0], rtol=1e-12)
            np.testing.assert_allclose(y, mean[mean > 0], rtol=1e-12)
            drawn += 1
    assert drawn == 2 * len(grid["rho_m"])


def test_full_grid_plans(tmp_path):
    proc = snakemake(tmp_path, "-n", "--configfile", str(ROOT / "config/config.yaml"),
                     str(ROOT / "config/gravel.yaml"), str(ROOT / "config/3d.yaml"),
                     str(ROOT / "config/ct.yaml"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    cfg = yaml.safe_load((ROOT / "config/config.yaml").read_text())
    samples = cfg["packing"]["samples"]
    conv_samples = [cfg["convergence"][part] for part in ("stress", "fracture", "dem")]
    n_pack = len({(s["n_particles"], seed) for s in [*samples.values(), *conv_samples]
                  for seed in s["seeds"]})  # fmt: skip
    n_lat = sum(
        len(s["seeds"]) * len(cfg["lattice"][study]["rho_m"]) for study, s in samples.items()
    )
    n_run = sum(
        len(s["seeds"])
        * len(cfg["lattice"][study]["rho_m"])
        * len(cfg["solve"][study]["kp_over_km"])
        * len(cfg["solve"]["loadings"])
        for study, s in samples.items()
        if study != "fracture"
    )
    n_frac = (
        len(samples["fracture"]["seeds"])
        * len(cfg["lattice"]["fracture"]["rho_m"])
        * len(cfg["fracture"]["loadings"])
        * len(cfg["fracture"]["tension_pm"])
    )
    out = " ".join((proc.stdout + proc.stderr).split())
    assert f"pack {n_pack}" in out
    assert f"discretize {n_lat}" in out and f"phases_figure {n_lat}" in out
    assert f"solve {n_run}" in out
    dem = samples["dem"]
    n_dem = len(dem["seeds"]) * len(cfg["lattice"]["dem"]["rho_m"]) * len(cfg["solve"]["loadings"])
    n_cmp = n_dem * len(cfg["solve"]["dem"]["kp_over_km"])
    assert f"dem {n_dem}" in out and f"compare_forces {n_cmp}" in out
    assert f"force_figure {n_cmp}" in out
    n_stress = n_run - n_dem * len(cfg["solve"]["dem"]["kp_over_km"])
    assert f"summarize {n_stress}" in out and "aggregate 1" in out and "figure 6" in out
    assert f"fracture {n_frac}" in out and f"crack_figure {n_frac}" in out
    assert "fracture_summary 1" in out and "strength_figure 1" in out
    gravel = yaml.safe_load((ROOT / "config/gravel.yaml").read_text())["gravel"]
    n_g = len(gravel["lattice"]["rho_m"])
    for rule, n in (
        ("segment", 1),
        ("discretize", n_g),
        ("solve", 2 * n_g),
        ("summarize", 2 * n_g),
        ("aggregate", 1),
        ("fracture_discretize", 1),
        ("fracture", 2),
        ("stress_figure", 2),
        ("grains_figure", 2),
        ("crack_figure", 2),
        ("pdfs_figure", 1),
        ("segmentation_figure", 1),
    ):
        assert f"gravel_{rule} {n}" in out, rule
    conv = cfg["convergence"]
    gaps = len(conv["contact_gap"])
    counts = {}
    for part in ("stress", "fracture", "dem"):
        g = conv[part]
        kps = g["kp_over_km"] if isinstance(g["kp_over_km"], list) else [g["kp_over_km"]]
        counts[part] = (gaps * len(g["seeds"]) * len(g["nodes_per_diameter"]) * len(g["rho_m"])
                        * len(g.get("loadings", conv["loadings"])))  # fmt: skip
        laws = len(g.get("laws", [{}]))
        counts[part + "_runs"] = counts[part] * len(kps) * len(g.get("tension_pm", [0])) * laws
    assert f"convergence_summarize {counts['stress_runs']}" in out
    assert f"convergence_solve {counts['stress_runs'] + counts['dem_runs']}" in out
    assert f"convergence_fracture {counts['fracture_runs']}" in out
    assert f"convergence_dem {counts['dem']}" in out
    assert f"convergence_compare_forces {counts['dem_runs']}" in out
    n_obs = sum(len(v) for v in OBSERVABLES.values())
    assert "convergence_table 1" in out and f"convergence_figure {n_obs}" in out
    sp = yaml.safe_load((ROOT / "config/3d.yaml").read_text())["spheres"]
    lad = sp["ladder"]
    grid = {(seed, sp["nodes_per_diameter"], str(rho)) for seed in sp["seeds"]
            for rho in sp["rho_m"]}  # fmt: skip
    rungs = {(seed, nd, str(rho)) for seed in lad["seeds"] for nd in lad["nodes_per_diameter"]
             for rho in lad["rho_m"]}  # fmt: skip
    runs = {(*lat, kp, lo) for lat in grid for kp in sp["kp_over_km"]
            for lo in cfg["solve"]["loadings"]}  # fmt: skip
    runs |= {(*lat, kp, lo) for lat in rungs for kp in lad["kp_over_km"]
             for lo in cfg["solve"]["loadings"]}  # fmt: skip
    # The 3D fracture grid's packings and lattices join the 3D study's (their own n).
    fr = sp["fracture"]
    f_lattices = {(seed, fr["nodes_per_diameter"], str(rho)) for seed in fr["seeds"]
                  for rho in fr["rho_m"]}  # fmt: skip
    f_ladder = fr["ladder"]
    loadings = cfg["fracture"]["loadings"]
    f_rungs = {lo: _rungs(f_ladder, lo) for lo in loadings}
    f_lattices |= {(seed, nd, str(rho)) for seed in f_ladder["seeds"]
                   for lo in loadings for nd in f_rungs[lo]
                   for rho in f_ladder["rho_m"]}  # fmt: skip
    packs = len({*sp["seeds"], *lad["seeds"]}) + len({*fr["seeds"], *fr["ladder"]["seeds"]})
    for rule, count in (("pack", packs),
                        ("discretize", len(grid | rungs) + len(f_lattices)), ("solve", len(runs)),
                        ("summarize", len(runs)), ("aggregate", 1), ("convergence", 1),
                        ("section_figure", 1), ("pdf_figure", 2),
                        ("convergence_figure", 3)):  # fmt: skip
        assert f"spheres_{rule} {count}" in out, rule
    assert "dimensions_figure 1" in out
    grid3 = {(seed, fr["nodes_per_diameter"], str(rho), pm, lo) for seed in fr["seeds"]
             for rho in fr["rho_m"] for pm in fr["tension_pm"] for lo in loadings}  # fmt: skip
    grid3 |= {(seed, nd, str(rho), pm, lo) for seed in f_ladder["seeds"] for lo in loadings
              for nd in f_rungs[lo] for rho in f_ladder["rho_m"]
              for pm in f_ladder["tension_pm"]}  # fmt: skip
    n_f3 = len(grid3)
    for rule, count in (("fracture", n_f3), ("fracture_summary", 1), ("strength_figure", 1),
                        ("response_figure", 1), ("fracture_convergence", 1),
                        ("fracture_convergence_figure", 3),
                        ("crack_figure", len(fr["rho_m"]) * len(fr["tension_pm"])
                         * len(cfg["fracture"]["loadings"]))):  # fmt: skip
        assert f"spheres_{rule} {count}" in out, rule
    ct = yaml.safe_load((ROOT / "config/ct.yaml").read_text())["ct"]
    scans, n_ct = len(ct["seeds"]), len(ct["seeds"]) * len(ct["lattice"]["rho_m"])
    n_ct_fracture = len(ct["fracture"]["seeds"]) * len(cfg["fracture"]["loadings"])
    for rule, count in (("voxelize", scans), ("segment", scans), ("discretize", n_ct),
                        ("solve", 2 * n_ct), ("summarize", 2 * n_ct), ("aggregate", 1),
                        ("segmentation_figure", 1), ("section_figure", 2),
                        ("pdfs_figure", 1), ("fracture_discretize", len(ct["fracture"]["seeds"])),
                        ("fracture", n_ct_fracture),
                        ("crack_figure", len(cfg["fracture"]["loadings"]))):  # fmt: skip
        assert f"ct_{rule} {count}" in out, rule
    listed = re.search(
        r"CONVERGENCE_OBSERVABLES = (\{.*?\n\})",
        (ROOT / "workflow/rules/common.smk").read_text(),
        flags=re.S,
    ).group(1)
    assert ast.literal_eval(listed) == OBSERVABLES  # the workflow's copy of the names


def _rungs(ladder, loading):
    """A 3D fracture ladder's resolutions in ``loading`` (one list, or one per loading)."""
    rungs = ladder["nodes_per_diameter"]
    return rungs[loading] if isinstance(rungs, dict) else rungs


def _is_the_files(cell, path, name, transform=float):
    """A convergence cell equals the value ``name`` its run's own file holds."""
    with xr.open_dataset(path) as f:
        assert float(cell) == transform(float(f[name])), (path, name)


def test_ci_grid_runs_the_convergence_ladder(ci_grid):
    cfg = yaml.safe_load((ROOT / "config/ci.yaml").read_text())["convergence"]
    with xr.open_dataset(ci_grid / "results/convergence.nc") as ds:
        assert ds.attrs["lemsim_kind"] == "convergence"
        ladder = sorted({nd for part in ("stress", "fracture", "dem")
                         for nd in cfg[part]["nodes_per_diameter"]})  # fmt: skip
        assert ds["nodes_per_diameter"].values.tolist() == ladder
        assert ds["contact_gap"].values.tolist() == cfg["contact_gap"]
        stress = cfg["stress"]
        grid = {
            "nodes_per_diameter": stress["nodes_per_diameter"],
            "rho_m": [f"{r:g}" for r in stress["rho_m"]],
            "kp_over_km": stress["kp_over_km"],
        }
        e = ds["effective_modulus"].sel(grid)
        assert np.isfinite(e).all()
        # Tension positive and compression negative moduli are both F_top / (W eps) > 0.
        assert (e > 0).all()
        fr = cfg["fracture"]
        laws = [(law["critical_distance"], law["teeth"]) for law in fr["laws"]]
        assert ds["critical_distance"].values.tolist() == sorted({cd for cd, _ in laws})
        assert ds["teeth"].values.tolist() == sorted({t for _, t in laws})
        peak = ds["fracture_peak_stress"].sel(
            nodes_per_diameter=fr["nodes_per_diameter"], rho_m=[f"{r:g}" for r in fr["rho_m"]],
            tension_pm=fr["tension_pm"], loading=fr["loadings"],
        )  # fmt: skip
        for cd, teeth in laws:  # the laws listed, and no other pair of the two
            assert np.isfinite(peak.sel(critical_distance=cd, teeth=teeth)).all()
            assert (peak.sel(critical_distance=cd, teeth=teeth) > 0).all()  # magnitudes
        assert int(np.isfinite(peak).sum()) == len(laws) * peak[{"critical_distance": 0,
                                                                 "teeth": 0}].size  # fmt: skip
        # Each cell is its run's value, read back from the run's own file.
        n, seed, rho = stress["n_particles"], stress["seeds"][0], stress["rho_m"][0]
        conv = ci_grid / "results/convergence"
        for gap in cfg["contact_gap"]:
            for loading in cfg["loadings"]:
                for kp in stress["kp_over_km"]:
                    moduli = []
                    for nd in stress["nodes_per_diameter"]:
                        run = conv / (f"g{gap:g}/runs/n{n}_s{seed}/nd{nd}_rho_m{rho:g}/"
                                      f"{loading}_kp{kp:g}.nc")  # fmt: skip
                        with xr.open_dataset(run) as r:
                            moduli.append(float(r["effective_modulus"]))
                        cell = e.sel(contact_gap=gap, nodes_per_diameter=nd, rho_m=f"{rho:g}",
                                     kp_over_km=kp, loading=loading, seed=seed)  # fmt: skip
                        assert float(cell) == moduli[-1]
                    # The last refinement's relative change of the (one-seed) mean.
                    change = ds["effective_modulus_last_change"].sel(
                        contact_gap=gap, rho_m=f"{rho:g}", kp_over_km=kp, loading=loading
                    )
                    assert float(change) == pytest.approx(
                        (moduli[-1] - moduli[-2]) / abs(moduli[-2]), rel=1e-12
                    )
            for cd, teeth in laws:
                for nd in fr["nodes_per_diameter"]:
                    for loading in fr["loadings"]:
                        name = (f"g{gap:g}/fracture/n{fr['n_particles']}_s{fr['seeds'][0]}/"
                                f"nd{nd}_rho_m{fr['rho_m'][0]:g}/{loading}_kp{fr['kp_over_km']:g}"
                                f"_pm{fr['tension_pm'][0]:g}_l{cd:g}_t{teeth}.nc")  # fmt: skip
                        cell = ds["fracture_peak_stress"].sel(
                            contact_gap=gap, nodes_per_diameter=nd, critical_distance=cd,
                            teeth=teeth, rho_m=f"{fr['rho_m'][0]:g}",
                            tension_pm=fr["tension_pm"][0], loading=loading,
                            seed=fr["seeds"][0])  # fmt: skip
                        _is_the_files(cell, conv / name, "peak_stress", abs)  # magnitudes
            dem = cfg["dem"]
            for nd in dem["nodes_per_diameter"]:
                for loading in dem["loadings"]:
                    name = (f"g{gap:g}/dem/n{dem['n_particles']}_s{dem['seeds'][0]}/"
                            f"nd{nd}_rho_m{dem['rho_m'][0]:g}/{loading}_kp"
                            f"{dem['kp_over_km'][0]:g}_comparison.nc")  # fmt: skip
                    cell = ds["dem_ks_f_n"].sel(contact_gap=gap, nodes_per_diameter=nd,
                                                comparison_loading=loading)  # fmt: skip
                    _is_the_files(cell, conv / name, "ks_f_n")
    for gap in cfg["contact_gap"]:
        for nd in stress["nodes_per_diameter"]:
            name = (f"results/convergence/g{gap:g}/lattices/n{stress['n_particles']}_"
                    f"s{stress['seeds'][0]}/nd{nd}_rho_m{stress['rho_m'][0]:g}.nc")  # fmt: skip
            with xr.open_dataset(ci_grid / name) as lat:
                assert lat.attrs["contact_gap"] == gap
                assert abs(lat.attrs["rho_m"] - stress["rho_m"][0]) <= 1.0 / lat.sizes["node"]
    gaps = len(cfg["contact_gap"])
    for obs, loadings in (("effective_modulus", 2), ("sigma_yy_tail", 2),
                          ("fracture_peak_stress", len(fr["loadings"])),
                          ("dem_ks_f_n", len(cfg["dem"]["loadings"]))):  # fmt: skip
        check_png(ci_grid / f"results/figures/convergence/{obs}.png",
                  (4.6 * gaps, 3.6 * loadings), 100)  # fmt: skip


def test_lint_is_clean(tmp_path):
    proc = subprocess.run(
        [*SNAKEMAKE, "--lint", "--configfile", str(ROOT / "config/ci.yaml")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=ENV,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Congratulations" in proc.stdout + proc.stderr


def _convergence_fracture(**extra: object) -> dict:
    """A config of a small convergence fracture part, with ``extra`` keys in that part."""
    part = {"n_particles": 50, "seeds": [1], "nodes_per_diameter": [10, 20], "rho_m": [0.05],
            "kp_over_km": 25, "tension_pm": [1e-3], **extra}  # fmt: skip
    return {"convergence": {"contact_gap": [0.0], "loadings": ["tension"], "fracture": part}}


def _fracture_ladder(rungs):
    """config/3d.yaml's spheres section with its fracture ladder at the resolutions ``rungs``."""
    sp = yaml.safe_load((ROOT / "config/3d.yaml").read_text())["spheres"]
    sp["fracture"]["ladder"]["nodes_per_diameter"] = rungs
    return {"spheres": sp}


def _ct_fracture(**fracture):
    """The CI config's ct section with its fracture part's entries replaced."""
    ct = yaml.safe_load((ROOT / "config/ci.yaml").read_text())["ct"]
    ct["fracture"].update(fracture)
    return {"ct": ct}


@pytest.mark.parametrize(
    ("config", "key"),
    [
        ({"packing": {"presure": 1e-4}}, "presure"),
        ({"pakcing": {}}, "pakcing"),
        ({"packing": {"pressure": "high"}}, "pressure"),
        ({"packing": {"pressure": -1.0}}, "pressure"),
        ({"packing": {"friction": -0.2}}, "friction"),
        ({"packing": {"diameter_ratio": 0.5}}, "diameter_ratio"),
        ({"packing": {"samples": {"stress": {"n_particles": 3, "seeds": [1]}}}}, "n_particles"),
        ({"packing": {"samples": {"stress": {"n_particles": 200, "seeds": []}}}}, "seeds"),
        ({"packing": {"samples": {"stress": {"n_particles": 200.5, "seeds": [1]}}}}, "n_particles"),
        ({"lattice": {"stress": {"nodes_per_diameter": 1, "rho_m": [0.01]}}}, "nodes_per_diameter"),
        ({"lattice": {"stress": {"nodes_per_diameter": 10, "rho_m": [-0.1]}}}, "rho_m"),
        ({"lattice": {"stress": {"nodes_per_diameter": 10, "rho_m": ["full"]}}}, "rho_m"),
        ({"lattice": {"stress": {"nodes_per_diameter": 10, "rho_m": []}}}, "rho_m"),
        ({"lattice": {"stres": {"nodes_per_diameter": 10, "rho_m": [0.1]}}}, "stres"),
        ({"solve": {"loadings": ["shear"]}}, "loadings"),
        ({"solve": {"loadings": []}}, "loadings"),
        ({"solve": {"stress": {"kp_over_km": [0]}}}, "kp_over_km"),
        ({"solve": {"stress": {"kp_over_km": ["stiff"]}}}, "kp_over_km"),
        ({"solve": {"strain": -1e-3}}, "strain"),
        ({"solve": {"contact_law": "sticky"}}, "contact_law"),
        ({"solve": {"solver": "mumps"}}, "solver"),
        ({"solve": {"k_pp": 0}}, "k_pp"),
        ({"dem": {"k_n": 0}}, "k_n"),
        ({"dem": {"friction": -1}}, "friction"),
        ({"dem": {"method": "implicit"}}, "method"),
        ({"dem": {"increments": 0}}, "increments"),
        ({"dem": {"kn": 1.0}}, "kn"),
        ({"fracture": {"tension_pm": [0]}}, "tension_pm"),
        ({"fracture": {"tension_pm": []}}, "tension_pm"),
        ({"fracture": {"stop_fraction": 1.0}}, "stop_fraction"),
        ({"fracture": {"loadings": ["shear"]}}, "loadings"),
        ({"fracture": {"tension_mm": 1e-3}}, "tension_mm"),
        ({"fracture": {"refactor_period": 0}}, "refactor_period"),
        ({"fracture": {"critical_distance": -0.1}}, "critical_distance"),
        ({"lattice": {"contact_gap": -0.1}}, "contact_gap"),
        (
            {
                "convergence": {
                    "contact_gap": [0.0],
                    "loadings": ["tension"],
                    "stress": {
                        "n_particles": 50,
                        "seeds": [1],
                        "nodes_per_diameter": [10],
                        "rho_m": [0.05],
                        "kp_over_km": [25],
                    },
                }
            },
            "nodes_per_diameter",
        ),
        (
            {
                "convergence": {
                    "contact_gap": [0.0],
                    "loadings": ["tension"],
                    "stress": {
                        "n_particles": 50,
                        "seeds": [1],
                        "nodes_per_diameter": [10, 20],
                        "rho_m": [0.05],
                        "kp_over_km": ["stiff"],
                    },
                }
            },
            "kp_over_km",
        ),
        ({"convergence": {"contact_gap": [1.5], "loadings": ["tension"]}}, "contact_gap"),
        (_ct_fracture(seeds=[7]), "ct.fracture.seeds"),
        (_fracture_ladder({"tension": [4, 5, 6]}), "nodes_per_diameter.compression"),
        (_fracture_ladder({"tension": [6, 5], "compression": [4, 5]}), "increasing"),
        (_fracture_ladder({"tension": [4, 6], "compression": [4, 5]}), "holding the grid's 5"),
        (_fracture_ladder({"tension": [4, 5], "shear": [4, 5]}), "shear"),
        (_fracture_ladder({"tension": [5], "compression": [4, 5]}), "nodes_per_diameter"),
        (_ct_fracture(nodes_per_diameter=1), "nodes_per_diameter"),
        (_convergence_fracture(loadings=["shear"]), "loadings"),
        (
            _convergence_fracture(laws=[{"teeth": 1}, {"critical_distance": 0.0, "teeth": 1}]),
            "distinct",
        ),
    ],
)
def test_bad_config_stops_before_any_job(tmp_path, config, key):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    proc = snakemake(tmp_path, "-c1", "--configfile", str(path))
    assert proc.returncode != 0
    assert key in proc.stdout + proc.stderr
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize(
    ("section", "cls", "grid_keys"),
    [
        ("packing", PackingParams, {"samples"}),
        ("lattice", LatticeParams, {"stress", "dem", "fracture"}),
        ("solve", SolveParams, {"loadings", "stress", "dem"}),
        ("dem", DemParams, set()),
        ("fracture", FractureParams, {"loadings", "kp_over_km", "tension_pm"}),
    ],
)
def test_schema_defaults_agree_with_the_parameter_dataclass(section, cls, grid_keys):
    schema = yaml.safe_load((ROOT / "workflow/schemas/config.schema.yaml").read_text())
    props = schema["properties"][section]["properties"]
    fields = cls.__dataclass_fields__
    for key, spec in props.items():
        assert "description" in spec
        if key in grid_keys:
            continue
        assert key in fields, key
        assert spec["default"] == fields[key].default, key


@pytest.fixture(autouse=True)
def _no_leftover_snakemake_lock(tmp_path):
    yield
    shutil.rmtree(tmp_path / ".snakemake", ignore_errors=True)
