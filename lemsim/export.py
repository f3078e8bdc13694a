"""Lattice, run and fracture files as meshes for ParaView (VTK XML and the other meshio formats).

The mesh's points are the lattice's solid (non-void) nodes, at their positions (z = 0 in 2D)
and its cells the bonds, one line each, in the file's bond order. What each kind of file
adds:

- point data: ``node_phase``, ``node_particle`` (every file); ``displacement`` (a 3-vector),
  ``stress`` (the 3 x 3 Moreau tensor, nine components, ParaView's tensor layout) and
  ``node_class`` (run files);
- cell data: ``bond_class`` (every file); ``bond_force`` and ``bond_active`` (run files);
  ``bond_broken`` and ``bond_break_event`` (fracture files; ``-1`` for an intact bond), so
  that a threshold on ``bond_broken`` shows the crack surfaces.

Units are lemsim's (lengths in mean diameters, stresses in k_m per mean diameter). The
format comes from the output's extension (``.vtu`` is VTK's unstructured grid; meshio
knows the others); the file is written through a temporary and a rename, as every output.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import xarray as xr

from lemsim import io as lio
from lemsim.lattice import VOID, geometry_of
from lemsim.stress import component_names, tensor


def mesh_data(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    """Points ``(n, 3)``, line cells ``(n_bonds, 2)``, point data and cell data of a file.

    ``ds`` is a lattice, run or fracture dataset (2D or 3D). Void nodes are left out;
    the cells index the points kept.
    """
    pos, bi, bj, bond_class = geometry_of(ds)
    phase = ds["node_phase"].values
    keep = phase != VOID
    index = np.full(phase.size, -1, dtype=np.int64)
    index[keep] = np.arange(int(keep.sum()))
    points = np.zeros((int(keep.sum()), 3))
    points[:, : pos.shape[1]] = pos[keep]
    cells = np.column_stack([index[bi], index[bj]])
    point = {"node_phase": phase[keep].astype(np.int32),
             "node_particle": ds["node_particle"].values[keep].astype(np.int32)}  # fmt: skip
    cell = {"bond_class": bond_class.astype(np.int32)}
    dim = pos.shape[1]
    if "u_x" in ds:
        u = np.zeros((points.shape[0], 3))
        for a, name in enumerate("xyz"[:dim]):
            u[:, a] = ds[f"u_{name}"].values[keep]
        sigma = np.zeros((points.shape[0], 3, 3))
        sigma[:, :dim, :dim] = tensor(np.column_stack([ds[f"sigma_{c}"].values[keep]
                                                       for c in component_names(dim)]))  # fmt: skip
        point.update(displacement=u, stress=sigma.reshape(-1, 9),
                     node_class=ds["node_class"].values[keep].astype(np.int32))  # fmt: skip
        cell.update(bond_force=ds["bond_force"].values.astype(float),
                    bond_active=ds["bond_active"].values.astype(np.int32))  # fmt: skip
    if "bond_broken" in ds:
        cell["bond_broken"] = ds["bond_broken"].values.astype(np.int32)
        if "bond_break_event" in ds:
            cell["bond_break_event"] = ds["bond_break_event"].values.astype(np.int32)
    return points, cells, point, cell


def export(ds: xr.Dataset, path: str | os.PathLike) -> None:
    """Write the mesh of ``ds`` (:func:`mesh_data`) to ``path``, format by extension.

    Raises
    ------
    ValueError
        If meshio knows no format for the extension of ``path``.
    """
    import meshio

    path = Path(path)
    points, cells, point, cell = mesh_data(ds)
    mesh = meshio.Mesh(points, [("line", cells)], point_data=point,
                       cell_data={name: [values] for name, values in cell.items()})  # fmt: skip
    with lio.atomic_path(path, need=int(points.nbytes * 4 + cells.nbytes * 2)) as tmp:
        try:  # the temporary keeps the output's extension, from which meshio takes the format
            meshio.write(tmp, mesh)
        except (meshio.ReadError, meshio.WriteError):
            raise ValueError(f"--out {path}: expected an extension meshio writes (.vtu, "
                             ".vtk, .xdmf, ...)") from None  # fmt: skip
