"""Grains from 3D volumes: label volumes, CT-like scans, and the lattice they give."""

import numpy as np
import pytest
import xarray as xr
from scipy import ndimage
from scipy.spatial import cKDTree

from lemsim import grains, resources, segment
from lemsim import lattice as llat
from lemsim import run as lrun
from lemsim.cli import main
from lemsim.packing import make_packing
from lemsim.params import LatticeParams, PackingParams, SegmentParams, SolveParams

#: Voxels per lattice spacing of the rendered packings: a/8, as the 2D image route's test.
OVERSAMPLE = 8


@pytest.fixture(scope="module")
def spheres_50():
    return make_packing(PackingParams(n_particles=50, seed=1, dimension=3))


def _voxelized(packing, voxel):
    """The packing's sample particles and their label volume at voxels of side ~``voxel``."""
    size = (packing.box,) * 3
    parts = llat.sample_particles(packing.x, packing.radius, packing.box, size)
    pixel = packing.box / int(round(packing.box / voxel))
    label, *_ = segment.remove_small(grains.render_particles(parts.x, parts.radius, size, pixel), 1)
    return parts, label, pixel


def _grain_lattice(label, pixel, params):
    ds = grains.to_dataset(label, pixel, "d_mean")
    centroid = np.column_stack([ds[f"grain_{a}"].values for a in "xyz"])
    return llat.build_grain_lattice(label, pixel, centroid, ds["grain_diameter"].values,
                                    params, ds["grain_on_edge"].values)  # fmt: skip


def test_volume_statistics_are_exact_on_boxes():
    label = np.zeros((30, 40, 50), dtype=np.int32)  # (planes, rows, cols): z, y (down), x
    label[2:12, 5:15, 5:45] = 1  # 10 x 10 x 40 voxels along z, y, x
    label[12:22, 5:15, 20:30] = 2  # 10^3 on top of grain 1: one face shared
    label[25:29, 30:34, 40:44] = 3  # 4^3 alone
    s = grains.grain_stats(label)
    assert s.area.tolist() == [4000, 1000, 64]
    np.testing.assert_allclose(s.diameter, (6 * s.area / np.pi) ** (1 / 3))
    # Unit voxels: the variance along a side of n voxels is n^2 / 12, so the ellipsoid's
    # axes are the sides' ratios exactly.
    np.testing.assert_allclose(s.aspect_ratio, [4.0, 1.0, 1.0])
    # x along the columns, y up the rows from the last, z up the planes from the first.
    np.testing.assert_allclose(s.centroid[0], [25.0, 40 - 10.0, 7.0])
    np.testing.assert_allclose(s.centroid[1], [25.0, 30.0, 17.0])
    assert s.n_contacts.tolist() == [1, 1, 0] and s.coordination == pytest.approx(2 / 3)
    assert s.on_edge.tolist() == [False, False, False]
    assert s.solid_fraction == pytest.approx(5064 / label.size)
    a, b, count = segment.border_lengths(label)
    assert count[(a == 1) & (b == 2)].tolist() == [100]  # the shared 10 x 10 face


def test_volume_route_reproduces_the_sphere_route(spheres_50):
    params = LatticeParams(nodes_per_diameter=8, rho_m=0.08, contact_gap=0.05)
    spacing = 1.0 / params.nodes_per_diameter
    geo = llat.build_lattice(spheres_50.x, spheres_50.radius, spheres_50.box, params)
    parts, label, pixel = _voxelized(spheres_50, spacing / OVERSAMPLE)
    img = _grain_lattice(label, pixel, params)
    assert img.grain_shape == "image" and img.dimension == 3
    assert img.shape == geo.shape
    n_matrix = int(round(0.08 * geo.node_x.size))
    assert (geo.node_phase == 2).sum() == (img.node_phase == 2).sum() == n_matrix
    # Grain membership differs only within one voxel of a sphere's surface or of a
    # contact zone's front (d1 + d2 = gap; d1 and d2 are each within a voxel of the
    # spheres'), or of the box's faces; matrix against void within two voxels of the
    # matrix front (the last matrix node's d2) or of a zone's front.
    pos = geo.positions
    dist, idx = cKDTree(parts.x).query(pos, k=8)
    surf = np.sort(dist - parts.radius[idx], axis=1)
    border = np.minimum(pos, np.array(geo.size) - pos).min(axis=1)
    zone = np.abs(surf[:, 0] + surf[:, 1] - params.contact_gap)
    cut = np.max(geo.node_d2[geo.node_phase == 2])
    front = np.minimum(np.abs(np.nan_to_num(geo.node_d2, nan=np.inf) - cut), zone)
    differ = geo.node_phase != img.node_phase
    assert differ.mean() < 0.03
    in_grain = (geo.node_phase == 1) != (img.node_phase == 1)
    grain_side = differ & in_grain & (np.minimum(np.abs(surf[:, 0]), zone / 2) > pixel)
    assert (grain_side & (border > pixel)).sum() == 0
    pore_side = differ & ~in_grain
    assert (pore_side & (front > 2 * pixel) & (border > pixel)).sum() == 0
    # The modulus within 1 % at the same resolution and contact zones, both contact laws.
    for law in ("bilateral", "unilateral"):
        solve = SolveParams(loading="compression", contact_law=law, kp_over_km=25)
        e_geo = lrun.run(geo, solve).effective_modulus
        e_img = lrun.run(img, solve).effective_modulus
        assert abs(e_img / e_geo - 1) < 0.01, law


def test_grain_stresses_obey_the_sum_rule_in_3d(spheres_50):
    parts, label, pixel = _voxelized(spheres_50, 1 / 32)
    lat = _grain_lattice(label, pixel, LatticeParams(nodes_per_diameter=6, rho_m=0.12,
                                                     contact_gap=0.05))  # fmt: skip
    volume = llat.cell_volume(3, lat.spacing)
    for loading in ("tension", "compression"):
        result = lrun.run(lat, SolveParams(loading=loading, kp_over_km=25))
        g, sol = result.grains, result.solution
        # The grain and matrix averages rebuild the virial, which equilibrium makes F L
        # along z; frictionless platens leave no lateral or shear load (xx yy zz yz xz xy).
        total = g.area @ g.sigma + g.matrix_area * np.asarray(g.matrix_sigma)
        load = sol.f_top * sol.platen_distance
        assert total[2] == pytest.approx(load, rel=1e-8)
        assert np.all(np.abs(total[[0, 1, 3, 4, 5]]) < 1e-8 * abs(load))
        own = lat.node_particle
        grain = lat.node_phase == 1
        np.testing.assert_allclose(g.area, volume * np.bincount(own[grain],
                                                                minlength=g.area.size))  # fmt: skip
        zz = np.bincount(own[grain], result.stress[grain, 2], minlength=g.area.size)
        np.testing.assert_allclose(g.load_share, zz * volume / load, rtol=1e-7, atol=1e-12)
        # Principal values: the eigenvalues of each grain's 3 x 3 mean stress tensor.
        xx, yy, zz_, yz, xz, xy = g.sigma.T
        tensor = np.stack([np.column_stack([xx, xy, xz]), np.column_stack([xy, yy, yz]),
                           np.column_stack([xz, yz, zz_])], axis=1)  # fmt: skip
        np.testing.assert_allclose(g.principal, np.linalg.eigvalsh(tensor)[:, ::-1],
                                   rtol=1e-10, atol=1e-12 * np.abs(g.sigma).max())  # fmt: skip


def _match(truth, found):
    """Each true grain's best intersection over union with a found grain."""
    a, b = truth.ravel(), found.ravel()
    na, nb = int(truth.max()) + 1, int(found.max()) + 1
    both = (a > 0) & (b > 0)
    inter = np.bincount(a[both] * nb + b[both], minlength=na * nb).reshape(na, nb)
    sa, sb = np.bincount(a, minlength=na), np.bincount(b, minlength=nb)
    iou = inter / (sa[:, None] + sb[None, :] - inter)[:, :]
    return iou[1:, 1:].max(axis=1), sa[1:]


def test_a_blurred_noisy_scan_segments_back_into_its_grains(spheres_50):
    parts, truth, pixel = _voxelized(spheres_50, 1 / 16)
    # A CT-like scan: the partial volume of a Gaussian point spread of one voxel, and
    # Gaussian noise of a tenth of the grain-pore contrast.
    scan = ndimage.gaussian_filter((truth > 0).astype(float), 1.0)
    scan += np.random.default_rng(0).normal(0.0, 0.1, scan.shape)
    min_voxels = 200  # a sphere of a fifth of the smallest grain's diameter is ~ 40
    seg = segment.segment(scan, SegmentParams(pixel_size=pixel, smoothing=1.0, min_distance=4,
                                              min_grain_area=min_voxels))  # fmt: skip
    best, volume = _match(truth, seg.label)
    whole = volume >= min_voxels
    # Every grain of the scan's minimum size is found but for a few of the 70.
    assert whole.sum() == 70
    assert np.mean(best[whole] > 0.5) > 0.95
    assert np.median(best[whole]) > 0.8
    assert abs(seg.label.max() - whole.sum()) <= 5


def _label_volume(tmp_path):
    """A 4-grain label volume with the user's own labels, as .npy and multi-page TIFF."""
    import tifffile

    label = np.zeros((40, 36, 36), dtype=np.uint16)
    for value, (p, r, c) in zip((40, 7, 300, 12), [(2, 2, 2), (2, 2, 19), (21, 2, 2),
                                                   (21, 19, 19)], strict=True):  # fmt: skip
        label[p : p + 16, r : r + 15, c : c + 15] = value
    np.save(tmp_path / "labels.npy", label)
    tifffile.imwrite(tmp_path / "labels.tif", label)
    return label


def test_cli_label_volume_to_grain_stresses(tmp_path, capsys):
    _label_volume(tmp_path)
    g, g_tif, lat, run = (str(tmp_path / n) for n in ("g.nc", "t.nc", "l.nc", "r.nc"))
    for path, out in (("labels.npy", g), ("labels.tif", g_tif)):
        assert main(["segment", "-q", str(tmp_path / path), "--input", "labels",
                     "--pixel-size", "0.1", "--unit", "mm", "--out", out]) == 0  # fmt: skip
    with xr.open_dataset(g) as ds, xr.open_dataset(g_tif) as dt:
        assert ds.attrs["dimension"] == 3 and ds["label"].dims == ("plane", "row", "col")
        np.testing.assert_array_equal(ds["label"].values, dt["label"].values)
        np.testing.assert_array_equal(ds["grain_source_label"], [7, 12, 40, 300])
        assert ds["grain_area"].attrs["units"] == "d_mean3"
        # (depth, height) are (rows, planes) times the pixel, in mean diameters.
        pixel = ds.attrs["pixel_size_d_mean"]
        assert ds.attrs["depth"] == pytest.approx(36 * pixel)
        assert ds.attrs["height"] == pytest.approx(40 * pixel)
        assert ds.attrs["mean_diameter"] == pytest.approx(0.1 * (6 * 3600 / np.pi) ** (1 / 3))
        vol = ds["label"].values
    assert main(["discretize", "-q", g, "--nodes-per-diameter", "6", "--rho-m", "0.1",
                 "--out", lat]) == 0  # fmt: skip
    assert main(["solve", "-q", lat, "--loading", "compression", "--out", run]) == 0
    with xr.open_dataset(lat) as ds:
        assert "node_z" in ds and ds.attrs["image_planes"] == 40
        # Every grain node maps back, through the recorded pixel size, to a voxel of its
        # own grain: (plane, row, col) = (z / s, rows - 1 - y / s, x / s).
        grain = ds["node_particle"].values >= 0
        x, y, z = (ds[f"node_{a}"].values[grain] / pixel for a in "xyz")
        idx = (np.floor(z).astype(int), 36 - 1 - np.floor(y).astype(int),
               np.floor(x).astype(int))  # fmt: skip
        np.testing.assert_array_equal(vol[idx], ds["node_particle"].values[grain] + 1)
    with xr.open_dataset(run) as ds:
        assert ds.attrs["grain_shape"] == "image" and ds.sizes["particle"] == 4
        assert "grain_sigma_yz" in ds and "sigma_zz" in ds
        assert float(ds["grain_load_share"].sum() + ds["matrix_load_share"]) == pytest.approx(1)
    figure = tmp_path / "seg.png"
    assert main(["figure", "-q", "segmentation", g, "--lattice", lat, "--out",
                 str(figure)]) == 0  # fmt: skip
    assert figure.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("volume", "params", "message"),
    [
        (np.zeros((8, 8, 8), dtype=np.int32), {"input": "labels"}, "no grain pixel"),
        (np.full((8, 8, 8), 0.5), {"input": "labels"}, "expected integer labels"),
        (np.zeros((2, 8, 8, 8), dtype=np.int32), {"input": "labels"}, "expected integer"),
        (np.full((8, 8, 8), 7.0), {}, "the image is uniform"),
    ],
)
def test_bad_volumes_are_refused_by_name(volume, params, message):
    with pytest.raises(ValueError, match=message) as err:
        segment.segment(volume, SegmentParams(pixel_size=1.0, **params), name="scan.npy")
    assert "scan.npy" in str(err.value)


def test_cli_refuses_truncated_and_too_large_volumes(tmp_path, capsys, monkeypatch):
    _label_volume(tmp_path)
    out = tmp_path / "g.nc"
    data = (tmp_path / "labels.tif").read_bytes()
    for name, content in (("cut.tif", data[: len(data) // 3]), ("cut.npy", b"\x93NUMPY")):
        (tmp_path / name).write_bytes(content)
        rc = main(["segment", "-q", str(tmp_path / name), "--input", "labels",
                   "--pixel-size", "1", "--out", str(out)])  # fmt: skip
        err = capsys.readouterr().err
        assert rc == 2 and f"{name}: not a" in err and "that can be read" in err, err
    float_labels = tmp_path / "float.npy"
    np.save(float_labels, np.full((6, 6, 6), 1.5))
    rc = main(["segment", "-q", str(float_labels), "--input", "labels", "--pixel-size", "1",
               "--out", str(out)])  # fmt: skip
    assert rc == 2 and "expected integer labels" in capsys.readouterr().err
    monkeypatch.setenv(resources.ENV_LIMIT, "100K")
    rc = main(["segment", "-q", str(tmp_path / "labels.npy"), "--input", "labels",
               "--pixel-size", "1", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "40 x 36 x 36 voxels" in err and "memory" in err
    assert not out.exists()


def test_grain_volume_contract_refuses_a_wrong_depth(tmp_path, capsys):
    _label_volume(tmp_path)
    g = tmp_path / "g.nc"
    assert main(["segment", "-q", str(tmp_path / "labels.npy"), "--input", "labels",
                 "--pixel-size", "1", "--out", str(g)]) == 0  # fmt: skip
    with xr.open_dataset(g) as ds:
        bad = ds.load()
    bad.attrs["depth"] = 2 * float(bad.attrs["depth"])
    bad.to_netcdf(tmp_path / "bad.nc")
    rc = main(["discretize", "-q", str(tmp_path / "bad.nc"), "--out", str(tmp_path / "l.nc")])
    err = capsys.readouterr().err
    assert rc == 2 and "attribute 'depth'" in err and "36 pixels" in err
    del bad.attrs["dimension"]  # a volume without the attribute is read as 2D, and refused
    bad.attrs["depth"] = float(ds.attrs["depth"])
    bad.to_netcdf(tmp_path / "bad2.nc")
    rc = main(["discretize", "-q", str(tmp_path / "bad2.nc"), "--out", str(tmp_path / "l.nc")])
    err = capsys.readouterr().err
    assert rc == 2 and "variable 'label'" in err and "dims ('row', 'col')" in err


def test_voxelize_renders_the_packing_and_refuses_a_wrong_suffix_before_rendering(
    tmp_path, capsys, monkeypatch
):
    from lemsim import scan

    packing = str(tmp_path / "p.nc")
    assert main(["pack", "-q", "--dimension", "3", "--n-particles", "50", "--seed", "4",
                 "--out", packing]) == 0  # fmt: skip
    out = tmp_path / "labels.npy"
    assert main(["voxelize", "-q", packing, "--voxels-per-diameter", "8", "--out",
                 str(out)]) == 0  # fmt: skip
    label = np.load(out)
    with xr.open_dataset(packing) as p:
        phi, box = float(p.attrs["solid_fraction"]), float(p.attrs["width"])
        centre = np.column_stack([p[a].values for a in "xyz"])
    # The solid fraction of the voxels is the packing's to the voxels' resolution, and a
    # voxel at each sphere's centre is a grain's: (plane, row, col) = (z, top-down y, x).
    assert abs(float(np.mean(label > 0)) - phi) < 0.03
    n = label.shape[0]
    ijk = np.floor(centre / box * n).astype(int) % n
    assert np.all(label[ijk[:, 2], n - 1 - ijk[:, 1], ijk[:, 0]] > 0)

    def render(*args):
        raise AssertionError("rendered before the output's suffix was checked")

    monkeypatch.setattr(scan, "render", render)
    rc = main(["voxelize", "-q", packing, "--out", str(tmp_path / "scan.png")])
    err = capsys.readouterr().err
    assert rc == 2 and "--out" in err and "scan.png" in err and ".npy, .tif" in err, err
    assert not (tmp_path / "scan.png").exists()
