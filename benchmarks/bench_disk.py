"""A results tree's size as written today against the earlier format (geometry in each run).

For every netCDF file under ``RESULTS`` (a tree the pipeline wrote), side by side in one
run and by kind of file (the ``lemsim_kind`` attribute):

- **after**: the file's contents written as lemsim writes them today
  (``lemsim.io.write_atomic``: numeric arrays of 4096 entries or more in zlib level 1 +
  shuffle chunks; run and fracture files without the lattice's geometry, dropped where an
  older file still has it), its size and the time to write it;
- **before**: the same contents as the format before item 4 wrote them: every array
  contiguous and uncompressed, and run and fracture files carrying the lattice's geometry
  again (``node_x``, ``node_y``, ``node_bridge``, ``bond_i``, ``bond_j``, ``bond_class``,
  read from the lattice file of the tree whose SHA-256 is their ``input_sha256``), and the
  time to write that.

The "before" file is a reconstruction (today's contents, the old layout), not an output of
the old code, whose run files also held fewer fields. Other files (figures, logs,
benchmarks) count the same in both. The contents read back from the "after" file are
checked equal to the original's, variable by variable; "as found" is the tree's own size,
equal to "after" where today's code wrote every file.

    python benchmarks/bench_disk.py RESULTS

Results in docs/benchmarks.md ("The full grid's results/ before and after").
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import xarray as xr

from lemsim import io

#: The lattice variables that run and fracture files held before item 4.
GEOMETRY = ("node_x", "node_y", "node_bridge", "bond_i", "bond_j", "bond_class")


def plain(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with the encodings read from its file dropped (written contiguous)."""
    ds = ds.copy()
    for var in ds.variables.values():
        var.encoding = {}
    return ds


def with_geometry(ds: xr.Dataset, lattices: dict[str, Path]) -> xr.Dataset:
    """A run or fracture dataset with its lattice's geometry put back, as before item 4."""
    with xr.open_dataset(lattices[ds.attrs["input_sha256"]]) as lat:
        geo = lat[[name for name in GEOMETRY if name in lat]].load()
    return ds.assign({name: geo[name].variable for name in geo.data_vars})


def timed_write(ds: xr.Dataset, path: Path, compressed: bool) -> float:
    t0 = time.perf_counter()
    if compressed:
        io.write_atomic(ds, path)
    else:
        ds.to_netcdf(path, engine="netcdf4", format="NETCDF4")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("results", type=Path)
    args = ap.parse_args()
    files = sorted(p for p in args.results.rglob("*") if p.is_file())
    lattices = {}
    for path in files:
        if path.suffix == ".nc":
            with xr.open_dataset(path) as ds:
                if ds.attrs.get("lemsim_kind") == "lattice":
                    lattices[io.sha256(path)] = path
    rows: dict[str, list[float]] = defaultdict(lambda: [0, 0, 0, 0.0, 0.0, 0])
    other = 0
    with tempfile.TemporaryDirectory() as tmp:
        after_path, before_path = Path(tmp) / "after.nc", Path(tmp) / "before.nc"
        for path in files:
            if path.suffix != ".nc":
                other += path.stat().st_size
                continue
            ds = xr.load_dataset(path)
            kind = str(ds.attrs.get("lemsim_kind", "other"))
            if kind in ("run", "fracture"):
                ds = ds.drop_vars(GEOMETRY, errors="ignore")
            t_after = timed_write(plain(ds), after_path, compressed=True)
            back = xr.load_dataset(after_path)
            for name, var in ds.variables.items():
                assert np.array_equal(var.values, back[name].values, equal_nan=var.dtype.kind
                                      == "f"), (path, name)  # fmt: skip
            old = with_geometry(ds, lattices) if kind in ("run", "fracture") else ds
            t_before = timed_write(plain(old), before_path, compressed=False)
            row = rows[kind]
            row[0] += 1
            row[1] += after_path.stat().st_size
            row[5] += path.stat().st_size
            row[2] += before_path.stat().st_size
            row[3] += t_after
            row[4] += t_before
    print(f"{platform.node()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}: "
          f"{args.results}\n")  # fmt: skip
    print("| files | count | before (MB) | after (MB) | after / before | write before (s) "
          "| write after (s) |\n|---|---|---|---|---|---|---|")  # fmt: skip
    total = [0, 0, 0, 0.0, 0.0, 0]
    for kind, row in sorted(rows.items(), key=lambda kv: -kv[1][2]):
        total = [a + b for a, b in zip(total, row, strict=True)]
        print(f"| {kind} | {row[0]} | {row[2] / 1e6:.1f} | {row[1] / 1e6:.1f} | "
              f"{row[1] / row[2]:.2f} | {row[4]:.1f} | {row[3]:.1f} |")  # fmt: skip
    print(f"| other files (figures, logs, job benchmarks) | | {other / 1e6:.1f} | "
          f"{other / 1e6:.1f} | | | |")  # fmt: skip
    before, after = total[2] + other, total[1] + other
    print(f"| **all of results/** | {total[0]} netCDF | **{before / 1e6:.0f}** | "
          f"**{after / 1e6:.0f}** | **{after / before:.2f}** | {total[4]:.1f} | "
          f"{total[3]:.1f} |")  # fmt: skip
    print(f"\nas found: {(total[5] + other) / 1e6:.0f} MB")


if __name__ == "__main__":
    main()
