"""Grains of any shape: segmentation, the image route's lattice, grain stresses, normals."""

import math

import numpy as np
import pytest
import xarray as xr
from scipy.spatial import cKDTree

from lemsim import forces, grains, resources, segment
from lemsim import lattice as llat
from lemsim import run as lrun
from lemsim.cli import main
from lemsim.packing import make_packing
from lemsim.params import LatticeParams, PackingParams, SegmentParams, SolveParams
from lemsim.solver import bond_geometry


@pytest.fixture(scope="module")
def packing_60():
    return make_packing(PackingParams(n_particles=60, seed=3))


def _image_route(packing, params, oversample=8):
    """The disks rendered into labels at a/oversample, then the image route's lattice."""
    spacing = 1.0 / params.nodes_per_diameter
    n_px = int(round(packing.box / (spacing / oversample)))
    pixel = packing.box / n_px
    parts = llat.sample_particles(packing.x, packing.radius, packing.box,
                                  (packing.box, packing.box))  # fmt: skip
    label, *_ = segment.remove_small(
        grains.render_particles(parts.x, parts.radius, (packing.box, packing.box), pixel), 1
    )
    ds = grains.to_dataset(label, pixel, "d_mean")
    lat = llat.build_grain_lattice(
        label, pixel, np.column_stack([ds["grain_x"], ds["grain_y"]]),
        ds["grain_diameter"].values, params, ds["grain_on_edge"].values,
    )  # fmt: skip
    return lat, parts, pixel


def _bilateral(lat):
    result = lrun.run(lat, SolveParams(loading="tension", contact_law="bilateral"))
    s = result.stress[:, 1]
    return result.effective_modulus, float(np.std(s[lat.node_phase != 0] / s.mean()))


@pytest.mark.parametrize("gap", [0.05, 0.0])
def test_image_route_reproduces_the_disk_route(packing_60, gap):
    params = LatticeParams(nodes_per_diameter=10, rho_m=0.08, contact_gap=gap)
    geo = llat.build_lattice(packing_60.x, packing_60.radius, packing_60.box, params)
    img, parts, pixel = _image_route(packing_60, params)
    assert img.grain_shape == "image" and geo.grain_shape == "disk"
    # rho_m is exact on both routes: the same node count, the same matrix node count.
    n_matrix = int(round(0.08 * geo.node_x.size))
    assert (geo.node_phase == 2).sum() == (img.node_phase == 2).sum() == n_matrix
    # Phases agree except near a boundary: grain membership within one pixel of a grain
    # surface (or of the image border, beyond which the disk route still sees the
    # periodic images); matrix against void within two pixels of the matrix front (the d2
    # of the last matrix node) or of a contact-zone front (d1 + d2 = gap): d2 and d1 + d2
    # are distances to a pixelated outline, each within about half a pixel of the disk's.
    pos = np.column_stack([geo.node_x, geo.node_y])
    dist, idx = cKDTree(parts.x).query(pos, k=8)
    surf = np.sort(dist - parts.radius[idx], axis=1)
    border = np.minimum(pos, [geo.width, geo.height] - pos).min(axis=1)
    cut = np.max(geo.node_d2[geo.node_phase == 2])
    zone = np.abs(surf[:, 0] + surf[:, 1] - gap) if gap else np.full(pos.shape[0], np.inf)
    front = np.minimum(np.abs(np.nan_to_num(geo.node_d2, nan=np.inf) - cut), zone)
    differ = geo.node_phase != img.node_phase
    assert differ.mean() < 0.02
    in_grain = (geo.node_phase == 1) != (img.node_phase == 1)
    grain_side = differ & in_grain & (np.minimum(np.abs(surf[:, 0]), zone) > pixel)
    assert (grain_side & (border > pixel)).sum() == 0
    pore_side = differ & ~in_grain
    assert (pore_side & (front > 2 * pixel) & (border > pixel)).sum() == 0
    if gap:  # the pipeline's contact zones: the bilateral response within 1 %
        (e_geo, w_geo), (e_img, w_img) = _bilateral(geo), _bilateral(img)
        assert abs(e_img / e_geo - 1) < 0.01
        assert abs(w_img / w_geo - 1) < 0.01


def test_grain_stresses_obey_the_sum_rule():
    image = segment.read_image("skimage:gravel")[:160, :160]
    seg = segment.segment(image, SegmentParams(pixel_size=1.0, unit="px", threshold=0.46,
                                               min_grain_area=30))  # fmt: skip
    ds = grains.to_dataset(seg.label, 1.0, "px")
    lat = llat.build_grain_lattice(
        seg.label, ds.attrs["pixel_size_d_mean"], np.column_stack([ds["grain_x"],
                                                                   ds["grain_y"]]),
        ds["grain_diameter"].values, LatticeParams(nodes_per_diameter=10, rho_m=0.12,
                                                   contact_gap=0.05),
        ds["grain_on_edge"].values,
    )  # fmt: skip
    for loading in ("tension", "compression"):
        result = lrun.run(lat, SolveParams(loading=loading))
        g = result.grains
        sol = result.solution
        total_yy = np.sum(g.area * g.sigma[:, 1]) + g.matrix_area * g.matrix_sigma[1]
        # The grain and matrix averages rebuild the virial, which equilibrium makes F L.
        assert total_yy == pytest.approx(sol.f_top * sol.platen_distance, rel=1e-8)
        total_xx = np.sum(g.area * g.sigma[:, 0]) + g.matrix_area * g.matrix_sigma[0]
        assert abs(total_xx) < 1e-8 * abs(total_yy)  # frictionless platens: no lateral load
        # Each grain's load share is its nodes' sum of sigma_yy times the node cell (a
        # rhombus of area sqrt(3) a^2 / 2), over F_top L; the matrix has the rest.
        cell = math.sqrt(3.0) / 2.0 * lat.spacing**2
        own = lat.node_particle
        yy = result.stress[:, 1]
        grain_yy = np.array([yy[(own == p) & (lat.node_phase == 1)].sum()
                             for p in range(g.area.size)])  # fmt: skip
        load = sol.f_top * sol.platen_distance
        np.testing.assert_allclose(g.load_share, grain_yy * cell / load, rtol=1e-7,
                                   atol=1e-12)  # fmt: skip
        matrix_yy = yy[lat.node_phase == 2].sum() * cell / load
        assert g.matrix_load_share == pytest.approx(matrix_yy, rel=1e-7)
        np.testing.assert_allclose(g.area, cell * np.bincount(own[lat.node_phase == 1],
                                                              minlength=g.area.size))  # fmt: skip
        # Principal values: the eigenvalues of each grain's 2 x 2 mean stress tensor.
        tensor = np.stack([np.column_stack([g.sigma[:, 0], g.sigma[:, 2]]),
                           np.column_stack([g.sigma[:, 2], g.sigma[:, 1]])], axis=1)  # fmt: skip
        np.testing.assert_allclose(g.principal, np.linalg.eigvalsh(tensor)[:, ::-1],
                                   rtol=1e-10, atol=1e-12 * np.abs(g.sigma).max())  # fmt: skip


def test_interface_normals_find_the_line_of_centres_of_disks(packing_60):
    medians = []
    for nd in (10, 20):
        lat = llat.build_lattice(packing_60.x, packing_60.radius, packing_60.box,
                                 LatticeParams(nodes_per_diameter=nd, rho_m=0.08,
                                               contact_gap=0.05))  # fmt: skip
        _, e = bond_geometry(lat)
        c = forces.contact_forces(
            lat.node_phase, lat.node_particle, lat.node_bridge, lat.bond_i, lat.bond_j,
            lat.bond_class, e, np.ones(lat.bond_i.size), lat.particles.x,
            np.column_stack([lat.node_x, lat.node_y]),
        )  # fmt: skip
        centres = c.branch / np.hypot(*c.branch.T)[:, None]
        angle = np.degrees(np.arccos(np.clip(np.sum(centres * c.normal, axis=1), -1, 1)))
        medians.append(np.median(angle))
        assert np.quantile(angle, 0.9) < 20 and np.allclose(np.hypot(*c.normal.T), 1)
    assert medians[1] < 3 and medians[1] < medians[0]


def test_label_statistics_are_exact_on_rectangles():
    label = np.zeros((60, 80), dtype=np.int32)
    label[10:20, 10:50] = 1  # 10 x 40 pixels
    label[20:50, 20:35] = 2  # 30 x 15, touching grain 1 along 15 pixel edges
    label[40:50, 60:70] = 3  # alone
    s = grains.grain_stats(label)
    assert s.area.tolist() == [400, 450, 100]
    assert np.allclose(s.diameter, np.sqrt(4 * s.area / np.pi))
    assert np.allclose(s.aspect_ratio, [4.0, 2.0, 1.0])
    assert s.n_contacts.tolist() == [1, 1, 0] and s.coordination == pytest.approx(2 / 3)
    assert np.allclose(s.centroid[0], [30.0, 45.0])  # y up: rows 10-19 of 60
    assert s.solid_fraction == pytest.approx(950 / 4800)


def test_small_grains_merge_into_a_neighbour_or_are_dropped():
    label = np.zeros((40, 40), dtype=np.int64)
    label[5:25, 5:25] = 7
    label[25:28, 10:13] = 9  # 9 pixels touching grain 7
    label[32:35, 32:35] = 4  # 9 pixels, isolated
    out, merged, dropped, _ = segment.remove_small(label, 20)
    assert (merged, dropped) == (1, 1)
    assert out.max() == 1 and (out == 1).sum() == 409
    # Through the labels route: the grain keeps the label it had (7), not the merged one's.
    seg = segment.segment(label, SegmentParams(pixel_size=1.0, input="labels",
                                               min_grain_area=20))  # fmt: skip
    np.testing.assert_array_equal(seg.label, out)
    np.testing.assert_array_equal(seg.source_label, [7])
    # min_grain_area 1 keeps every grain, renumbered in the order of the labels: 4, 7, 9.
    seg = segment.segment(label, SegmentParams(pixel_size=1.0, input="labels", min_grain_area=1))
    assert (seg.n_merged, seg.n_dropped) == (0, 0)
    np.testing.assert_array_equal(seg.source_label, [4, 7, 9])
    np.testing.assert_array_equal(seg.label, np.searchsorted([0, 4, 7, 9], label))


def test_mask_and_photo_routes_split_touching_disks():
    yy, xx = np.mgrid[0:120, 0:200]
    centres = [(60, 50), (60, 88), (60, 150)]  # the first two overlap
    mask = np.zeros((120, 200), dtype=bool)
    for cy, cx in centres:
        mask |= (yy - cy) ** 2 + (xx - cx) ** 2 < 22**2
    seg = segment.segment(mask.astype(np.uint8) * 255, SegmentParams(pixel_size=1.0,
                                                                     input="mask"))  # fmt: skip
    assert seg.label.max() == 3
    photo = np.where(mask, 180.0, 60.0) + np.random.default_rng(0).normal(0, 10, mask.shape)
    seg = segment.segment(photo, SegmentParams(pixel_size=1.0, smoothing=1.5))
    assert seg.label.max() == 3
    assert np.mean((seg.label > 0) == mask) > 0.99
    dark = segment.segment(400 - photo, SegmentParams(pixel_size=1.0, smoothing=1.5,
                                                      grains="dark"))  # fmt: skip
    assert dark.label.max() == 3  # Otsu's histogram bins shift a few pixels, no more
    assert np.mean((dark.label > 0) == (seg.label > 0)) > 0.999


@pytest.mark.parametrize(
    ("image", "params", "message"),
    [
        (np.full((20, 20), 3, dtype=np.int32), {"input": "labels"}, "no pore pixel"),
        (np.zeros((20, 20), dtype=np.int32), {"input": "labels"}, "no grain pixel"),
        (np.ones((20, 20)) * 0.5, {"input": "labels"}, "expected integer labels"),
        (np.full((20, 20), 7.0), {}, "the image is uniform"),
        (np.arange(400).reshape(20, 20), {"input": "mask"}, "a mask of two values"),
    ],
)
def test_bad_images_are_refused_by_name(image, params, message):
    with pytest.raises(ValueError, match=message) as err:
        segment.segment(image, SegmentParams(pixel_size=1.0, **params), name="sample.png")
    assert "sample.png" in str(err.value)


@pytest.mark.parametrize("size", [None, 0.0, -2.0])
def test_pixel_size_is_required_and_positive(size):
    with pytest.raises(ValueError, match="pixel_size: expected a number > 0"):
        SegmentParams(pixel_size=size)


def _label_png(tmp_path):
    import imageio.v3 as iio

    label = np.zeros((90, 90), dtype=np.uint16)
    for value, (r, c) in zip((40, 7, 300, 12), [(5, 5), (5, 47), (47, 5), (47, 47)],
                             strict=True):  # fmt: skip
        label[r : r + 38, c : c + 38] = value  # the user's own, not consecutive
    path = tmp_path / "labels.png"
    iio.imwrite(path, label)
    return path


def test_cli_label_image_to_grain_stresses(tmp_path, capsys):
    png = _label_png(tmp_path)
    g, lat, run = (str(tmp_path / n) for n in ("g.nc", "l.nc", "r.nc"))
    assert main(["segment", "-q", str(png), "--input", "labels", "--pixel-size", "0.5",
                 "--unit", "mm", "--out", g]) == 0  # fmt: skip
    with xr.open_dataset(g) as ds:
        # Four 38-pixel squares: the mean equivalent diameter is the length unit.
        assert ds.attrs["mean_diameter"] == pytest.approx(0.5 * 38 * 2 / np.sqrt(np.pi))
        assert ds.attrs["n_grains"] == 4 and "image" not in ds
        # Renumbered 1..4 in the order of the user's labels, each keeping its own.
        np.testing.assert_array_equal(ds["grain_source_label"], [7, 12, 40, 300])
        assert ds["label"].values[10, 10] == 3 and ds["label"].values[60, 60] == 2
        pixel, rows = ds.attrs["pixel_size_d_mean"], ds.sizes["row"]
        label = ds["label"].values
    assert main(["discretize", "-q", g, "--nodes-per-diameter", "8", "--rho-m", "0.1",
                 "--out", lat]) == 0  # fmt: skip
    assert main(["solve", "-q", lat, "--loading", "compression", "--out", run]) == 0
    for path in (lat, run):
        with xr.open_dataset(path) as ds:
            assert ds.attrs["pixel_size"] == 0.5 and ds.attrs["pixel_unit"] == "mm"
            assert ds.attrs["pixel_size_d_mean"] == pixel
            assert (ds.attrs["image_rows"], ds.attrs["image_cols"]) == label.shape
    with xr.open_dataset(lat) as ds:
        # Every grain node maps back, through the recorded pixel size, to a pixel of its
        # own grain.
        grain = ds["node_particle"].values >= 0
        col = np.floor(ds["node_x"].values[grain] / pixel).astype(int)
        row = rows - 1 - np.floor(ds["node_y"].values[grain] / pixel).astype(int)
        np.testing.assert_array_equal(label[row, col], ds["node_particle"].values[grain] + 1)
    with xr.open_dataset(run) as ds:
        assert ds.attrs["grain_shape"] == "image" and ds.sizes["particle"] == 4
        assert float(ds["grain_load_share"].sum() + ds["matrix_load_share"]) == pytest.approx(1)
    # The DEM comparison is for disk packings and says so.
    rc = main(["dem", "-q", g, "--lattice", lat, "--out", str(tmp_path / "d.nc")])
    assert rc == 2 and "disk packings" in capsys.readouterr().err
    # A lattice too coarse for the grains is refused, naming the parameter.
    rc = main(["discretize", "-q", g, "--nodes-per-diameter", "2", "--rho-m", "0.1",
               "--out", str(tmp_path / "coarse.nc")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "nodes_per_diameter" in err and "spacings" in err
    assert not (tmp_path / "coarse.nc").exists()


def test_cli_refuses_missing_pixel_size_and_too_large_images(tmp_path, capsys, monkeypatch):
    png = _label_png(tmp_path)
    out = tmp_path / "g.nc"
    rc = main(["segment", "-q", str(png), "--input", "labels", "--out", str(out)])
    assert rc == 2 and "pixel_size" in capsys.readouterr().err
    monkeypatch.setenv(resources.ENV_LIMIT, "100K")
    rc = main(["segment", "-q", str(png), "--input", "labels", "--pixel-size", "1",
               "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "90 x 90 pixels" in err and "memory" in err
    assert not out.exists()
    monkeypatch.delenv(resources.ENV_LIMIT)
    rc = main(["segment", "-q", str(tmp_path / "none.png"), "--pixel-size", "1",
               "--out", str(out)])  # fmt: skip
    assert rc == 2 and "none.png: no such image file" in capsys.readouterr().err


def test_grain_map_contract_refuses_corrupt_labels(tmp_path, capsys):
    png = _label_png(tmp_path)
    g = tmp_path / "g.nc"
    assert main(["segment", "-q", str(png), "--input", "labels", "--pixel-size", "1",
                 "--out", str(g)]) == 0  # fmt: skip
    with xr.open_dataset(g) as ds:
        bad = ds.load()
    bad["label"].values[0, 0] = 9  # a grain the file does not list
    bad.to_netcdf(tmp_path / "bad.nc")
    rc = main(["discretize", "-q", str(tmp_path / "bad.nc"), "--out", str(tmp_path / "l.nc")])
    err = capsys.readouterr().err
    assert rc == 2 and "variable 'label'" in err and "at most 4" in err
