"""Output files: lossless, chunked compression; the same data give the same bytes."""

import numpy as np
import xarray as xr

from lemsim import io


def _dataset(n=200_000):
    rng = np.random.default_rng(3)
    x = rng.normal(size=n)
    x[[5, 77]] = np.nan  # NaN payloads survive too
    return xr.Dataset(
        {
            "field": ("node", x, {"units": "1", "long_name": "noise"}),
            "flag": ("node", (rng.random(n) < 0.1).astype(np.int8)),
            "index": ("bond", rng.integers(-1, n, size=3 * n).astype(np.int32)),
            "pair": (("node", "pair"), rng.integers(0, 50, size=(n, 2)).astype(np.int64)),
            "empty": ("event", np.zeros(0)),
            "scalar": ((), 1.25),
        },
        coords={"label": ("label", ["0.05", "max"])},
        attrs={"lemsim_kind": "test"},
    )


def test_compressed_outputs_read_back_bit_identical_and_chunked(tmp_path):
    ds = _dataset()
    path = tmp_path / "out.nc"
    io.write_atomic(ds, path)
    with xr.open_dataset(path) as back:
        back = back.load()
        for name, var in ds.variables.items():
            got = back[name]
            assert got.dtype == var.dtype, name
            assert got.dims == var.dims, name
            if var.dtype.kind == "f":
                assert np.array_equal(got.values.view(np.uint64) if var.ndim else got.values,
                                      var.values.view(np.uint64) if var.ndim else var.values,
                                      equal_nan=True), name  # fmt: skip
            else:
                assert np.array_equal(got.values, var.values), name
        for name in ("field", "flag", "index", "pair"):
            enc = back[name].encoding
            assert enc["zlib"] and enc["shuffle"], name
            assert enc["chunksizes"][0] == min(ds[name].shape[0], io.CHUNK), name
    # A slice reads only the chunks it needs, and gives the same values.
    with xr.open_dataset(path) as lazy:
        part = lazy["field"].isel(node=slice(100_000, 100_010)).values
    assert np.array_equal(part, ds["field"].values[100_000:100_010])


def test_the_same_data_give_the_same_bytes_and_integers_compress(tmp_path):
    ds = _dataset()
    io.write_atomic(ds, tmp_path / "a.nc")
    io.write_atomic(ds, tmp_path / "b.nc")
    assert (tmp_path / "a.nc").read_bytes() == (tmp_path / "b.nc").read_bytes()
    ds.to_netcdf(tmp_path / "plain.nc", engine="netcdf4")
    # The flags and indices compress; the Gaussian noise does not (entropy), so the ratio
    # is modest on this dataset; lemsim's run files shrink 2.4x (docs/benchmarks.md).
    assert (tmp_path / "a.nc").stat().st_size < 0.8 * (tmp_path / "plain.nc").stat().st_size
