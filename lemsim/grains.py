"""Grain maps: an integer label per pixel, the grains' statistics, and their surfaces.

A grain map is the sample of the image route (``lemsim segment``), as the packing is that of
the disk route. Lengths are in mean grain diameters ``d_mean`` (the pixel size
``pixel_size_d_mean`` converts pixels), the image's physical pixel size and unit kept as
attributes. Pixel conventions: :mod:`lemsim.segment` (row 0 at the top, y up).

For the lattice (:func:`lemsim.lattice.build_grain_lattice`), :func:`node_surfaces` gives
every node its grain (the label of the pixel holding it) and, for pore nodes, the distances
``d1 <= d2`` to the nearest and second-nearest grain surfaces and those grains, the
quantities the disk route computes from centres and radii. A grain's surface is the set of
midpoints of its pixels' edges with another label (pore or grain), the vertices of its
marching-squares contour at half height; ``d`` is the distance to the nearest such point of
the grain. Exact for that point set, which lies within half a pixel of the true outline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from lemsim.contract import GRAINS_VARS, layout
from lemsim.segment import border_lengths

#: Nearest boundary pixels queried at first per pore node; doubled where all are of one grain.
K_FIRST = 16


@dataclass(frozen=True)
class GrainStats:
    """Per-grain and whole-image statistics of a label image (lengths in pixels).

    Attributes
    ----------
    area
        Pixels per grain (grain ``g`` at index ``g - 1``).
    x, y
        Centroids in the image's frame (y up, module conventions), pixels.
    diameter
        Equivalent diameters ``sqrt(4 A / pi)``.
    aspect_ratio
        Major over minor axis of the grain's inertia ellipse, >= 1.
    on_edge
        Whether the grain touches the image border (cut by it).
    n_contacts
        Grains each grain shares a pixel edge with.
    solid_fraction
        Grain pixels over all pixels.
    coordination
        Mean contacts per grain, ``2 n_pairs / N``.
    """

    area: np.ndarray
    x: np.ndarray
    y: np.ndarray
    diameter: np.ndarray
    aspect_ratio: np.ndarray
    on_edge: np.ndarray
    n_contacts: np.ndarray
    solid_fraction: float
    coordination: float


def pixel_centres(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The x and y of every pixel centre, in pixels, y up (row 0 at the top)."""
    rows, cols = shape
    r, c = np.divmod(np.arange(rows * cols), cols)
    return (c + 0.5).reshape(shape), (rows - r - 0.5).reshape(shape)


def grain_stats(label: np.ndarray) -> GrainStats:
    """Statistics of the grains 1..N of ``label`` (see :class:`GrainStats`)."""
    n = int(label.max())
    flat = label.ravel()
    x, y = (v.ravel() for v in pixel_centres(label.shape))

    def per_grain(w: np.ndarray | None = None) -> np.ndarray:
        return np.bincount(flat, w, minlength=n + 1)[1:]

    area = per_grain()
    cx, cy = per_grain(x) / area, per_grain(y) / area
    dx, dy = x - np.r_[0.0, cx][flat], y - np.r_[0.0, cy][flat]
    # Inertia of unit pixels (each adds 1/12 to its own second moments).
    sxx, syy = per_grain(dx * dx) / area + 1 / 12, per_grain(dy * dy) / area + 1 / 12
    sxy = per_grain(dx * dy) / area
    mean, dev = 0.5 * (sxx + syy), np.hypot(0.5 * (sxx - syy), sxy)
    aspect = np.sqrt((mean + dev) / (mean - dev))
    border = np.concatenate([label[0], label[-1], label[:, 0], label[:, -1]])
    on_edge = np.bincount(border, minlength=n + 1)[1:] > 0
    a, b, _ = border_lengths(label)
    grain_pair = a > 0
    n_contacts = np.bincount(np.concatenate([a[grain_pair], b[grain_pair]]), minlength=n + 1)[1:]
    return GrainStats(
        area=area.astype(np.int64),
        x=cx,
        y=cy,
        diameter=np.sqrt(4.0 * area / math.pi),
        aspect_ratio=aspect,
        on_edge=on_edge,
        n_contacts=n_contacts,
        solid_fraction=float(np.mean(label > 0)),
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

    With ``unit == "d_mean"`` the pixel size is in mean diameters already; otherwise the
    mean diameter is :func:`mean_diameter_px` times the pixel size. ``source_label``
    (labels route): each grain's label in the user's image, written as
    ``grain_source_label``.
    """
    stats = grain_stats(label)
    measured = mean_diameter_px(stats)
    pixel_d = pixel_size if unit == "d_mean" else 1.0 / measured
    values = {
        "label": label,
        "grain_area": stats.area * pixel_d**2,
        "grain_x": stats.x * pixel_d,
        "grain_y": stats.y * pixel_d,
        "grain_diameter": stats.diameter * pixel_d,
        "grain_aspect_ratio": stats.aspect_ratio,
        "grain_on_edge": stats.on_edge,
        "grain_n_contacts": stats.n_contacts,
    }
    if source_label is not None:
        values["grain_source_label"] = source_label
    if image is not None:
        values["image"] = image
    data = layout(GRAINS_VARS, values)
    ds = xr.Dataset(data, coords={"grain": np.arange(1, stats.area.size + 1, dtype=np.int32)})
    ds.attrs.update(
        {
            "pixel_size": float(pixel_size),
            "unit": unit,
            "pixel_size_d_mean": float(pixel_d),
            "mean_diameter": float(pixel_size if unit == "d_mean" else measured * pixel_size),
            "measured_mean_diameter_px": measured,
            "width": label.shape[1] * pixel_d,
            "height": label.shape[0] * pixel_d,
            "n_grains": int(stats.area.size),
            "n_grains_on_edge": int(stats.on_edge.sum()),
            "solid_fraction": stats.solid_fraction,
            "coordination": stats.coordination,
            **(attrs or {}),
        }
    )
    return ds


def render_disks(
    x: np.ndarray, radius: np.ndarray, width: float, height: float, pixel: float
) -> np.ndarray:
    """Label image of disks (ids 1..n in the given order) on pixels of side ``pixel``.

    A pixel whose centre lies in a disk takes that disk's label (in an overlap, the disk
    with the nearest centre, the disk route's rule); the image covers ``[0, width] x
    [0, height]`` with row 0 at the top.
    """
    from scipy.spatial import cKDTree

    shape = (int(round(height / pixel)), int(round(width / pixel)))
    px, py = pixel_centres(shape)
    pts = np.column_stack([px.ravel(), py.ravel()]) * pixel
    k = min(8, radius.size)
    dist, idx = cKDTree(x).query(pts, k=k, workers=-1)
    dist, idx = dist.reshape(-1, k), idx.reshape(-1, k)
    inside = dist < radius[idx]
    first = np.argmax(inside, axis=1)  # neighbours come nearest first
    rows = np.arange(pts.shape[0])
    label = np.where(inside.any(axis=1), idx[rows, first] + 1, 0)
    return label.reshape(shape).astype(np.int32)


def boundary_points(label: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grains' surface points: midpoints of pixel edges between a grain and another label.

    Returns x and y in pixels (y up) and the grain label of each point. These are the
    vertices of the grain's marching-squares contour at half height (module docstring).
    """
    xs, ys, gs = [], [], []
    cx, cy = pixel_centres(label.shape)
    for axis, sign, step in ((1, 1, (0.5, 0.0)), (1, -1, (-0.5, 0.0)),
                             (0, 1, (0.0, -0.5)), (0, -1, (0.0, 0.5))):  # fmt: skip
        nb = np.roll(label, -sign, axis=axis)
        edge = (label > 0) & (nb != label)
        # No surface on the image border: np.roll wrapped the far side in.
        end = [slice(None)] * 2
        end[axis] = slice(-1, None) if sign == 1 else slice(0, 1)
        edge[tuple(end)] = False
        xs.append(cx[edge] + step[0])
        ys.append(cy[edge] + step[1])
        gs.append(label[edge])
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(gs).astype(np.int64)


def node_surfaces(
    label: np.ndarray, pixel: float, pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grain of every node, and the two nearest grain surfaces of the pore nodes.

    Parameters
    ----------
    label
        Grain map, 0 pore, grains 1..N (grain ``g`` is particle ``g - 1``).
    pixel
        Pixel side, in the units of ``pos``.
    pos
        Node positions ``(n, 2)`` inside the image's rectangle.

    Returns
    -------
    The tuple of :func:`lemsim.lattice._nearest_surfaces`:
    ``(inside, particle, d1, d2, pair, nearest)``, particle ids ``label - 1`` (module
    docstring for the distances).
    """
    from scipy.spatial import cKDTree

    rows, cols = label.shape
    n_grains = int(label.max())
    if n_grains < 2:
        raise ValueError(f"the grain map holds {n_grains} grain(s); expected at least 2")
    col = np.clip(np.floor(pos[:, 0] / pixel).astype(np.int64), 0, cols - 1)
    row = np.clip(rows - 1 - np.floor(pos[:, 1] / pixel).astype(np.int64), 0, rows - 1)
    owner = label[row, col].astype(np.int64) - 1
    inside = owner >= 0
    n = pos.shape[0]
    d1 = np.full(n, np.nan)
    d2 = np.full(n, np.nan)
    pair = np.full((n, 2), -1, dtype=np.int64)
    nearest = owner.copy()
    ex, ey, edge_grain = boundary_points(label)
    edge_grain -= 1
    n_points = edge_grain.size
    tree = cKDTree(np.column_stack([ex, ey]) * pixel)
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
