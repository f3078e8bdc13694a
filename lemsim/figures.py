"""Figures: one function per figure, each from the netCDF files of the data contract.

Matplotlib with the Agg backend; lengths in mean particle diameters. The hexagonal cell of
a triangular-lattice node is exactly its Voronoi cell, so cell maps are drawn as images
whose every pixel takes the value of its nearest node.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from lemsim import io as lio  # noqa: E402

#: Colours of void, particle and matrix cells.
PHASE_COLOURS = ("#ffffff", "#b0a18a", "#3b7dd8")
#: Pixels per lattice spacing, and the cap on the image side.
PIXELS_PER_SPACING = 3
MAX_PIXELS = 4000


def cell_image(
    node_x: np.ndarray, node_y: np.ndarray, values: np.ndarray, spacing: float
) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Rasterize per-node values on the hexagonal (Voronoi) cells of the nodes.

    Returns the image (rows from the bottom) and its ``extent`` for ``imshow``.
    """
    x0, x1 = node_x.min() - spacing / 2, node_x.max() + spacing / 2
    y0, y1 = node_y.min() - spacing / 2, node_y.max() + spacing / 2
    scale = min(PIXELS_PER_SPACING / spacing, MAX_PIXELS / max(x1 - x0, y1 - y0))
    nx = max(int((x1 - x0) * scale), 1)
    ny = max(int((y1 - y0) * scale), 1)
    px = x0 + (np.arange(nx) + 0.5) / scale
    py = y0 + (np.arange(ny) + 0.5) / scale
    grid = np.stack(np.meshgrid(px, py), axis=-1).reshape(-1, 2)
    _, nearest = cKDTree(np.column_stack([node_x, node_y])).query(grid, workers=-1)
    return values[nearest].reshape(ny, nx), (x0, x1, y0, y1)


def phases_figure(ds: xr.Dataset) -> plt.Figure:
    """Quick look at a lattice: particle, matrix and void cells, and the bridges.

    Grain outlines are the disks' circles. Each bridge (a pair of particles joined by
    matrix nodes) is drawn as a red segment between the two centres; pairs joined only by
    ``pp`` bonds are not drawn.
    """
    phase = ds["node_phase"].values.astype(int)
    image, extent = cell_image(
        ds["node_x"].values, ds["node_y"].values, phase, float(ds.attrs["spacing"])
    )
    w, h = float(ds.attrs["width"]), float(ds.attrs["height"])
    fig, ax = plt.subplots(figsize=(7.0, 7.0 * h / w + 0.6), dpi=150, layout="constrained")
    ax.imshow(
        image, origin="lower", extent=extent, cmap=ListedColormap(PHASE_COLOURS),
        vmin=-0.5, vmax=2.5, interpolation="nearest",
    )  # fmt: skip
    px, py = ds["particle_x"].values, ds["particle_y"].values
    outlines = [
        Circle((cx, cy), r) for cx, cy, r in zip(px, py, ds["particle_radius"].values, strict=True)
    ]
    ax.add_collection(
        PatchCollection(outlines, facecolor="none", edgecolor="#5a4d3a", linewidth=0.3)
    )  # fmt: skip
    bridges = ds["node_bridge"].values[phase == 2]
    if bridges.size:
        pairs = np.unique(bridges, axis=0)
        segs = np.stack(
            [np.column_stack([px[pairs[:, 0]], py[pairs[:, 0]]]),
             np.column_stack([px[pairs[:, 1]], py[pairs[:, 1]]])], axis=1,
        )  # fmt: skip
        ax.add_collection(LineCollection(segs, colors="#c0392b", linewidths=0.4, alpha=0.7))
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x$ / $\bar d$")
    ax.set_ylabel(r"$y$ / $\bar d$")
    counts = np.bincount(phase, minlength=3) / phase.size
    ax.set_title(
        f"particles {counts[1]:.3f}, matrix {counts[2]:.3f} (ρm), voids {counts[0]:.3f}; "
        f"{ds.sizes['particle']} grains, n_d = {ds.attrs['nodes_per_diameter']}",
        fontsize=9,
    )
    return fig


def force_comparison_figure(ds: xr.Dataset) -> plt.Figure:
    """Lattice against DEM contact forces in the style of the paper's Fig. 6.

    Three log-linear panels: (a) pdf of f_n / <f_n>, (b) f_t / <f_n>, (c) |f_t| / f_n, each
    with both methods and the Kolmogorov-Smirnov distance between them.
    """
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), constrained_layout=True)
    panels = (
        ("f_n", r"$f_n/\langle f_n\rangle$", "(a)"),
        ("f_t", r"$f_t/\langle f_n\rangle$", "(b)"),
        ("f_t_over_f_n", r"$|f_t|/f_n$", "(c)"),
    )
    style = {"lattice": ("o-", "C0", "lattice (LEM)"), "dem": ("s--", "C3", "discrete elements")}
    for ax, (name, label, tag) in zip(axes, panels, strict=True):
        da = ds[f"pdf_{name}"]
        x = da[f"bin_{name}"].values
        for method in ("lattice", "dem"):
            y = da.sel({"method": method}).values  # not sel(method=...): a keyword of sel
            mark, colour, text = style[method]
            ok = y > 0
            ax.semilogy(x[ok], y[ok], mark, color=colour, ms=3, lw=1, label=text)
        ax.set_xlabel(label)
        ax.set_ylabel("pdf")
        ax.set_title(f"{tag}  KS = {float(ds[f'ks_{name}']):.3f}", loc="left", fontsize=10)
    axes[0].legend(frameon=False, fontsize=9)
    fig.suptitle(
        f"{ds.attrs.get('loading', '')}, {ds.attrs.get('n_shared_pairs', '')} pairs, "
        f"rho_m = {float(ds.attrs.get('rho_m', np.nan)):.3f}, "
        f"k_p/k_m = {ds.attrs.get('kp_over_km', '')}",
        fontsize=10,
    )
    return fig


def save(fig: plt.Figure, path: str | os.PathLike) -> None:
    """Save a figure atomically (format from the suffix) and close it."""
    with lio.atomic_path(path) as tmp:
        fig.savefig(tmp, format=os.path.splitext(str(path))[1].lstrip(".") or "png")
    plt.close(fig)
