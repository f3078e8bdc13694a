"""Grain maps: an integer label per pixel or voxel, the grains' statistics, their surfaces.

A grain map is the sample of the image route (``lemsim segment``), as the packing is that of
the disk route: an image ``(rows, cols)`` in 2D, a volume ``(planes, rows, cols)`` in 3D,
with the same functions for both. Lengths are in mean grain diameters ``d_mean`` (the pixel
size ``pixel_size_d_mean`` converts pixels), the image's physical pixel size and unit kept
as attributes. Pixel conventions: :mod:`lemsim.segment` (row 0 at the top, y up; plane 0
at the bottom, z up).

For the lattice (:func:`lemsim.lattice.build_grain_lattice`), :func:`node_surfaces` gives
every node its grain (the label of the pixel holding it) and, for pore nodes, the distances
``d1 <= d2`` to the nearest and second-nearest grain surfaces and those grains, the
quantities the disk route computes from centres and radii. A grain's surface is the set of
midpoints of its pixels' edges (voxels' faces) with another label (pore or grain), the
vertices of its marching-squares contour at half height in 2D; ``d`` is the distance to the
nearest such point of the grain. Exact for that point set, which lies within half a pixel
of the true outline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from lemsim.contract import GRAINS_VARS, layout
from lemsim.params import ball_volume
from lemsim.segment import border_lengths

#: Nearest boundary pixels queried at first per pore node; doubled where all are of one grain.
K_FIRST = 16
#: Pixels rendered per nearest-centre query in :func:`render_particles`.
RENDER_BLOCK = 1 << 20


@dataclass(frozen=True)
class GrainStats:
    """Per-grain and whole-image statistics of a label image or volume (lengths in pixels).

    Attributes
    ----------
    area
        Pixels (3D: voxels) per grain (grain ``g`` at index ``g - 1``).
    centroid
        Centroids ``(N, D)``, columns x, y (, z), in the image's frame (module conventions),
        pixels.
    diameter
        Equivalent diameters: of the disk of the grain's area, ``sqrt(4 A / pi)``, or the
        sphere of its volume, ``(6 V / pi)^(1/3)``.
    aspect_ratio
        Major over minor axis of the grain's inertia ellipse (3D: ellipsoid, largest over
        smallest), >= 1.
    on_edge
        Whether the grain touches the image border (cut by it).
    n_contacts
        Grains each grain shares a pixel edge (voxel face) with.
    solid_fraction
        Grain pixels over all pixels.
    coordination
        Mean contacts per grain, ``2 n_pairs / N``.
    """

    area: np.ndarray
    centroid: np.ndarray
    diameter: np.ndarray
    aspect_ratio: np.ndarray
    on_edge: np.ndarray
    n_contacts: np.ndarray
    solid_fraction: float
    coordination: float


def pixel_centres(shape: tuple[int, ...], which: np.ndarray | None = None) -> np.ndarray:
    """Pixel (voxel) centres ``(n, D)`` in pixels, columns x, y (, z), in C order of ``shape``.

    ``shape`` is ``(rows, cols)`` or ``(planes, rows, cols)`` (module conventions: x along
    the columns, y up the rows from the last row, z up the planes). ``which``: the flat (C
    order) indices of the pixels wanted, in that order; every pixel if None.
    """
    if which is None:
        which = np.arange(math.prod(shape))
    index = np.unravel_index(which, shape)
    x = index[-1] + 0.5
    y = shape[-2] - index[-2] - 0.5
    return np.column_stack([x, y] + ([index[0] + 0.5] if len(shape) == 3 else []))


def _physical_axes(ndim: int) -> list[tuple[int, int]]:
    """For each array axis, the position column it moves along and the sign of the move."""
    return [(2, 1), (1, -1), (0, 1)] if ndim == 3 else [(1, -1), (0, 1)]


def grain_stats(label: np.ndarray) -> GrainStats:
    """Statistics of the grains 1..N of ``label``, an image or volume (:class:`GrainStats`)."""
    n = int(label.max())
    dim = label.ndim
    flat = label.ravel()
    solid = np.flatnonzero(flat)
    g = flat[solid]
    pos = pixel_centres(label.shape, solid)

    def per_grain(w: np.ndarray | None = None) -> np.ndarray:
        return np.bincount(g, w, minlength=n + 1)[1:]

    area = per_grain()
    centroid = np.column_stack([per_grain(pos[:, a]) for a in range(dim)]) / area[:, None]
    d = pos - centroid[g - 1]
    # Inertia of unit pixels (each adds 1/12 to its own second moments).
    second = np.empty((n, dim, dim))
    for a in range(dim):
        for b in range(a, dim):
            second[:, a, b] = second[:, b, a] = per_grain(d[:, a] * d[:, b]) / area
        second[:, a, a] += 1 / 12
    axes = np.linalg.eigvalsh(second)
    aspect = np.sqrt(axes[:, -1] / axes[:, 0])
    faces = [np.take(label, end, axis=k).ravel() for k in range(dim) for end in (0, -1)]
    on_edge = np.bincount(np.concatenate(faces), minlength=n + 1)[1:] > 0
    a, b, _ = border_lengths(label)
    grain_pair = a > 0
    n_contacts = np.bincount(np.concatenate([a[grain_pair], b[grain_pair]]), minlength=n + 1)[1:]
    omega = float(ball_volume(np.float64(1.0), dim))
    return GrainStats(
        area=area.astype(np.int64),
        centroid=centroid,
        diameter=2.0 * (area / omega) ** (1.0 / dim),
        aspect_ratio=aspect,
        on_edge=on_edge,
        n_contacts=n_contacts,
        solid_fraction=float(solid.size / flat.size),
        coordination=2.0 * int(grain_pair.sum()) / n,
    )


def mean_diameter_px(stats: GrainStats) -> float:
    """Mean equivalent diameter, pixels, of the grains not cut by the border (all if none)."""
    whole = ~stats.on_edge
    return float(stats.diameter[whole].mean() if whole.any() else stats.diameter.mean())


def to_dataset(
    label: np.ndarray,
    pixel_size: float,
    unit: str,
    image: np.ndarray | None = None,
    attrs: dict | None = None,
    source_label: np.ndarray | None = None,
) -> xr.Dataset:
    """The ``grains`` file of the data contract: labels, grains, scale.

    ``label`` is an image ``(rows, cols)`` or a volume ``(planes, rows, cols)``; the file's
    ``dimension`` is its number of axes. With ``unit == "d_mean"`` the pixel size is in mean
    diameters already; otherwise the mean diameter is :func:`mean_diameter_px` times the
    pixel size. ``source_label`` (labels route): each grain's label in the user's image,
    written as ``grain_source_label``.
    """
    stats = grain_stats(label)
    dim = label.ndim
    measured = mean_diameter_px(stats)
    pixel_d = pixel_size if unit == "d_mean" else 1.0 / measured
    values = {
        "label": label,
        "grain_area": stats.area * pixel_d**dim,
        **{f"grain_{a}": stats.centroid[:, k] * pixel_d for k, a in enumerate("xyz"[:dim])},
        "grain_diameter": stats.diameter * pixel_d,
        "grain_aspect_ratio": stats.aspect_ratio,
        "grain_on_edge": stats.on_edge,
        "grain_n_contacts": stats.n_contacts,
    }
    if source_label is not None:
        values["grain_source_label"] = source_label
    if image is not None:
        values["image"] = image
    data = layout(GRAINS_VARS, values, dimension=dim)
    ds = xr.Dataset(data, coords={"grain": np.arange(1, stats.area.size + 1, dtype=np.int32)})
    sides = {"width": label.shape[-1], "height": label.shape[-2]}
    if dim == 3:
        sides = {"width": label.shape[2], "depth": label.shape[1], "height": label.shape[0]}
    ds.attrs.update(
        {
            "pixel_size": float(pixel_size),
            "unit": unit,
            "pixel_size_d_mean": float(pixel_d),
            "mean_diameter": float(pixel_size if unit == "d_mean" else measured * pixel_size),
            "measured_mean_diameter_px": measured,
            **{side: count * pixel_d for side, count in sides.items()},
            "dimension": dim,
            "n_grains": int(stats.area.size),
            "n_grains_on_edge": int(stats.on_edge.sum()),
            "solid_fraction": stats.solid_fraction,
            "coordination": stats.coordination,
            **(attrs or {}),
        }
    )
    return ds


def render_particles(
    x: np.ndarray, radius: np.ndarray, size: tuple[float, ...], pixel: float
) -> np.ndarray:
    """Label image of disks, or volume of spheres (ids 1..n in the given order).

    A pixel (voxel) of side ``pixel`` whose centre lies in a disk takes that disk's label
    (in an overlap, the disk with the nearest centre, the disk route's rule). ``x`` is
    ``(n, D)``; the image covers ``[0, W] x [0, H]`` for ``size = (W, H)``, with row 0 at
    the top; the volume ``[0, W] x [0, D] x [0, H]`` for ``size = (W, D, H)``, plane 0 at
    the bottom (module conventions).
    """
    from scipy.spatial import cKDTree

    counts = [int(round(side / pixel)) for side in size]
    shape = tuple(counts[::-1])  # (rows, cols) or (planes, rows, cols)
    tree = cKDTree(x)
    k = min(8, radius.size)
    label = np.empty(math.prod(shape), dtype=np.int32)
    for start in range(0, label.size, RENDER_BLOCK):  # blocks: the queries' memory is k n
        block = np.arange(start, min(start + RENDER_BLOCK, label.size))
        pts = pixel_centres(shape, block) * pixel
        dist, idx = tree.query(pts, k=k, workers=-1)
        dist, idx = dist.reshape(-1, k), idx.reshape(-1, k)
        inside = dist < radius[idx]
        first = np.argmax(inside, axis=1)  # neighbours come nearest first
        chosen = idx[np.arange(pts.shape[0]), first] + 1
        label[start : start + pts.shape[0]] = np.where(inside.any(axis=1), chosen, 0)
    return label.reshape(shape)


def boundary_points(label: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grains' surface points: midpoints of pixel edges (voxel faces) with another label.

    Returns their positions ``(m, D)`` in pixels (module conventions) and the grain label of
    each point. In 2D these are the vertices of the grain's marching-squares contour at half
    height (module docstring).
    """
    points, owners = [], []
    for axis, (column, direction) in enumerate(_physical_axes(label.ndim)):
        for sign in (1, -1):
            nb = np.roll(label, -sign, axis=axis)
            edge = (label > 0) & (nb != label)
            # No surface on the image border: np.roll wrapped the far side in.
            end = [slice(None)] * label.ndim
            end[axis] = slice(-1, None) if sign == 1 else slice(0, 1)
            edge[tuple(end)] = False
            p = pixel_centres(label.shape, np.flatnonzero(edge))
            p[:, column] += 0.5 * sign * direction
            points.append(p)
            owners.append(label[edge])
    return np.concatenate(points), np.concatenate(owners).astype(np.int64)


def node_surfaces(
    label: np.ndarray, pixel: float, pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grain of every node, and the two nearest grain surfaces of the pore nodes.

    Parameters
    ----------
    label
        Grain map, image or volume, 0 pore, grains 1..N (grain ``g`` is particle ``g - 1``).
    pixel
        Pixel side, in the units of ``pos``.
    pos
        Node positions ``(n, D)`` inside the image's rectangle (the volume's box).

    Returns
    -------
    The tuple of :func:`lemsim.lattice._nearest_surfaces`:
    ``(inside, particle, d1, d2, pair, nearest)``, particle ids ``label - 1`` (module
    docstring for the distances).
    """
    from scipy.spatial import cKDTree

    n_grains = int(label.max())
    if n_grains < 2:
        raise ValueError(f"the grain map holds {n_grains} grain(s); expected at least 2")
    index = [None] * label.ndim
    for axis, (column, direction) in enumerate(_physical_axes(label.ndim)):
        cell = np.floor(pos[:, column] / pixel).astype(np.int64)
        if direction < 0:
            cell = label.shape[axis] - 1 - cell
        index[axis] = np.clip(cell, 0, label.shape[axis] - 1)
    owner = label[tuple(index)].astype(np.int64) - 1
    inside = owner >= 0
    n = pos.shape[0]
    d1 = np.full(n, np.nan)
    d2 = np.full(n, np.nan)
    pair = np.full((n, 2), -1, dtype=np.int64)
    nearest = owner.copy()
    points, edge_grain = boundary_points(label)
    edge_grain -= 1
    n_points = edge_grain.size
    tree = cKDTree(points * pixel)
    todo = np.flatnonzero(~inside)
    k = min(K_FIRST, n_points)
    while todo.size:
        dist, idx = tree.query(pos[todo], k=k, workers=-1)
        g = edge_grain[idx]
        other = g != g[:, :1]
        found = other.any(axis=1) | (k == n_points)
        sel, rows_ = todo[found], np.flatnonzero(found)
        second = np.argmax(other[found], axis=1)
        p, q = g[rows_, 0], g[rows_, second]
        d1[sel] = dist[rows_, 0]
        d2[sel] = dist[rows_, second]
        nearest[sel] = p
        pair[sel, 0] = np.minimum(p, q)
        pair[sel, 1] = np.maximum(p, q)
        todo = todo[~found]
        k = min(2 * k, n_points)
    return inside, np.where(inside, owner, -1), d1, d2, pair, nearest
