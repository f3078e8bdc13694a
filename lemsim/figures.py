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

from lemsim import fcc  # noqa: E402
from lemsim import io as lio  # noqa: E402
from lemsim.lattice import (  # noqa: E402
    BOND_NAMES,
    geometry_of,  # noqa: E402
    node_positions,
    shape_of,  # noqa: E402
)
from lemsim.study import axis_of  # noqa: E402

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

    Grain outlines are the disks' circles (the cell edges between grains of any shape).
    Each bridge (a pair of particles joined by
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
    _outlines(ax, ds, "#5a4d3a")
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

    Three log-linear panels: (a) pdf of f_n / <f_n>, (b) f_t / <f_n>, (c) ``|f_t| / f_n``, each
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
    title = f"{ds.attrs.get('loading', '')}, {ds.attrs.get('n_shared_pairs', '')} pairs"
    if "rho_m" in ds.attrs:
        title += f", rho_m = {float(ds.attrs['rho_m']):.3f}, k_p/k_m = {ds.attrs['kp_over_km']}"
    fig.suptitle(title, fontsize=10)
    return fig


def save(fig: plt.Figure, *paths: str | os.PathLike) -> None:
    """Save a figure atomically to each path (format from the suffix), then close it.

    PDFs carry no creation date, so that the same inputs give the same bytes.
    """
    for path in paths:
        fmt = os.path.splitext(str(path))[1].lstrip(".") or "png"
        meta = {"CreationDate": None} if fmt == "pdf" else None
        with lio.atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, metadata=meta)
    plt.close(fig)


# ---------------------------------------------------------------------------------------
# The paper's figures (docs/model.md §8), from results/study.nc and, for the maps, one run.
# Pdfs are the means over the seeds, with the seeds' standard deviation as error bars.
# ---------------------------------------------------------------------------------------

#: Weak / intermediate / strong bounds of sigma_yy / sigma_bar in the three-colour map.
WEAK_BELOW, STRONG_ABOVE = 0.5, 2.0
SIGMA_LABEL = r"$\sigma_{yy}/\bar\sigma_{yy}$"


def _axial_pdf(study: xr.Dataset) -> xr.DataArray:
    """The study's node-stress pdfs along the loading axis (``pdf_sigma_yy``, 3D ``_zz``)."""
    return study[f"pdf_sigma_{axis_of(study)}"]


def _rho_key(rho: str) -> float:
    """Sort key of a rho_m label: its value, 'max' (filled pores) last."""
    return float("inf") if rho == "max" else float(rho)


def _rho_choices(study: xr.Dataset, count: int = 3) -> list[str]:
    """Up to ``count`` matrix fractions: the thinnest, the one nearest 0.12, filled pores."""
    labels = list(study["rho_m"].values)
    numeric = [float(r) for r in labels if r != "max"]
    picks = [labels[0]]
    if numeric:
        mid = min((r for r in labels if r != "max"), key=lambda r: abs(float(r) - 0.12))
        picks.append(mid)
    if "max" in labels:
        picks.append("max")
    out = list(dict.fromkeys(picks))
    for r in labels:  # fill up when the grid has few values
        if len(out) >= count:
            break
        if r not in out:
            out.append(r)
    return sorted(out[:count], key=_rho_key)


def _map_kp(study: xr.Dataset) -> float:
    kps = study["kp_over_km"].values
    return 25.0 if 25.0 in kps else float(kps.max())


def _pdf_curve(ax: plt.Axes, da: xr.DataArray, label: str, style: str, colour: str) -> None:
    mean = da.mean("seed")
    err = da.std("seed") if da.sizes["seed"] > 1 else None
    bins = next(d for d in mean.dims if d.startswith("bin_"))
    x = mean[bins].values
    y = mean.values
    ok = y > 0
    ax.errorbar(x[ok], y[ok], yerr=None if err is None else err.values[ok], fmt=style,
                color=colour, ms=2.5, lw=1, elinewidth=0.5, capsize=0, label=label)  # fmt: skip
    ax.set_yscale("log")
    ax.set_xlabel(SIGMA_LABEL.replace("yy", "zz" if bins.endswith("_zz") else "yy"))
    ax.set_ylabel("pdf")


def _sigma_map(run: xr.Dataset) -> tuple[np.ndarray, tuple, np.ndarray]:
    sigma = run["sigma_yy"].values
    ratio = sigma / sigma.mean()
    ratio = np.where(run["node_phase"].values == 0, np.nan, ratio)
    pos = node_positions(shape_of(run), float(run.attrs["spacing"]))
    image, extent = cell_image(pos[:, 0], pos[:, 1], ratio, float(run.attrs["spacing"]))
    return image, extent, ratio


def _outlines(ax: plt.Axes, run: xr.Dataset, colour: str = "#555555") -> None:
    """Grain outlines: the disks' circles, or the cell edges between grains of any shape."""
    if run.attrs.get("grain_shape", "disk") != "disk":
        pos = node_positions(shape_of(run), float(run.attrs["spacing"]))
        _grain_edges(ax, pos, run["node_particle"].values, float(run.attrs["spacing"]), colour)
        return
    circles = [
        Circle((cx, cy), r)
        for cx, cy, r in zip(
            run["particle_x"].values,
            run["particle_y"].values,
            run["particle_radius"].values,
            strict=True,
        )  # fmt: skip
    ]
    ax.add_collection(PatchCollection(circles, facecolor="none", edgecolor=colour,
                                      linewidth=0.25))  # fmt: skip


def _grain_edges(
    ax: plt.Axes, pos: np.ndarray, particle: np.ndarray, spacing: float, colour: str
) -> None:
    """Pixels of the cell image of nodes ``pos`` ``(n, 2)`` where the grain changes, drawn."""
    owner, extent = cell_image(pos[:, 0], pos[:, 1], particle, spacing)
    edge = np.zeros(owner.shape, dtype=bool)
    for axis in (0, 1):
        d = np.diff(owner, axis=axis) != 0
        lo = [slice(None)] * 2
        lo[axis] = slice(None, -1)
        edge[tuple(lo)] |= d
    edge &= owner >= 0
    ax.imshow(np.where(edge, 1.0, np.nan), origin="lower", extent=extent,
              cmap=ListedColormap([colour]), interpolation="nearest")  # fmt: skip


def _frame(ax: plt.Axes, run: xr.Dataset) -> None:
    ax.set_xlim(0, float(run.attrs["width"]))
    ax.set_ylim(0, float(run.attrs["height"]))
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x/\bar d$")
    ax.set_ylabel(r"$y/\bar d$")


def _run_title(run: xr.Dataset) -> str:
    return (f"{run.attrs['loading']}, $\\rho^m$ = {float(run.attrs['rho_m']):.3f}, "
            f"$k^p/k^m$ = {float(run.attrs['kp_over_km']):g}")  # fmt: skip


def fig1(study: xr.Dataset, run: xr.Dataset) -> plt.Figure:
    """Fig. 1: map of sigma_yy / sigma_bar on the hexagonal cells (voids white)."""
    image, extent, _ = _sigma_map(run)
    w, h = float(run.attrs["width"]), float(run.attrs["height"])
    fig, ax = plt.subplots(figsize=(7.0, 6.2 * h / w + 0.6), dpi=150, layout="constrained")
    _stress_map(fig, ax, image, extent, SIGMA_LABEL)
    _frame(ax, run)
    ax.set_title(f"Vertical node stress, {_run_title(run)}", fontsize=9)
    return fig


def _stress_map(fig: plt.Figure, ax: plt.Axes, image: np.ndarray, extent: tuple,
                label: str) -> None:  # fmt: skip
    """Draw a cell image of sigma / sigma_bar on 0..3 (voids, NaN, white), with its colour bar."""
    cmap = plt.get_cmap("inferno_r").with_extremes(bad="white")
    im = ax.imshow(image, origin="lower", extent=extent, cmap=cmap, vmin=0.0, vmax=3.0,
                   interpolation="nearest")  # fmt: skip
    fig.colorbar(im, ax=ax, shrink=0.8, label=label)


def mid_section(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray, float]:
    """The nodes of a 3D lattice, run or fracture file on its layer of constant y nearest y = D/2.

    Returns their indices, their ``(x, z)`` positions and the layer's ``y``. The layer's
    nodes form a square lattice of side ``a`` (rotated by 45 degrees), so that a cell map
    of them is their Voronoi cells, as the 2D maps.
    """
    nx, ny, nz = shape_of(ds)
    j = ny // 2
    index = ((np.arange(nz)[:, None] * ny + j) * nx + np.arange(nx)).ravel()
    site = fcc.sites(nx, ny, nz)[index]
    h = fcc.grid_step(float(ds.attrs["spacing"]))
    return index, site[:, [0, 2]] * h, j * h


def section_figure(ds: xr.Dataset) -> plt.Figure:
    """A 3D sample cut by its mid-plane in y: sigma_zz / sigma_bar (run files) or the phases.

    The x-z section through the layer of nodes nearest y = D/2 (:func:`mid_section`), the
    loading axis up; ``sigma_bar`` is the mean of sigma_zz over every node of the sample, as
    in Fig. 1; the spheres' outlines are their circles in the plane (grains of any shape,
    from a volume: the cell edges where the grain changes).
    """
    index, xz, y0 = mid_section(ds)
    spacing = float(ds.attrs["spacing"])
    phase = ds["node_phase"].values[index]
    w, h = float(ds.attrs["width"]), float(ds.attrs["height"])
    fig, ax = plt.subplots(figsize=(7.0, 6.2 * h / w + 0.6), dpi=150, layout="constrained")
    if "sigma_zz" in ds:
        sigma = ds["sigma_zz"].values
        ratio = np.where(phase == 0, np.nan, sigma[index] / sigma.mean())
        image, extent = cell_image(xz[:, 0], xz[:, 1], ratio, spacing)
        _stress_map(fig, ax, image, extent, r"$\sigma_{zz}/\bar\sigma_{zz}$")
        title = f"Vertical node stress on the plane y = {y0:.2f}, {_run_title(ds)}"
    else:
        image, extent = cell_image(xz[:, 0], xz[:, 1], phase.astype(int), spacing)
        ax.imshow(image, origin="lower", extent=extent, cmap=ListedColormap(PHASE_COLOURS),
                  vmin=-0.5, vmax=2.5, interpolation="nearest")  # fmt: skip
        title = f"Phases on the plane y = {y0:.2f}, $\\rho^m$ = {float(ds.attrs['rho_m']):.3f}"
    if ds.attrs.get("grain_shape", "disk") != "disk":
        _grain_edges(ax, xz, ds["node_particle"].values[index], spacing, "#555555")
        return _section_frame(ax, title, w, h)
    cy, r = ds["particle_y"].values, ds["particle_radius"].values
    cut = np.abs(cy - y0) < r
    radius = np.sqrt(r[cut] ** 2 - (cy[cut] - y0) ** 2)
    circles = [Circle((cx, cz), rc) for cx, cz, rc in zip(ds["particle_x"].values[cut],
               ds["particle_z"].values[cut], radius, strict=True)]  # fmt: skip
    ax.add_collection(PatchCollection(circles, facecolor="none", edgecolor="#555555",
                                      linewidth=0.25))  # fmt: skip
    return _section_frame(ax, title, w, h)


def _section_frame(ax: plt.Axes, title: str, w: float, h: float) -> plt.Figure:
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x/\bar d$")
    ax.set_ylabel(r"$z/\bar d$")
    ax.set_title(title, fontsize=9)
    return ax.figure


def fig2(study: xr.Dataset, run: xr.Dataset) -> plt.Figure:
    """Fig. 2: inter-particle force network from the bridges, widths proportional to ``|f_n|``."""
    px, py = run["particle_x"].values, run["particle_y"].values
    p, q = run["contact_p"].values, run["contact_q"].values
    fn = run["f_n"].values
    w, h = float(run.attrs["width"]), float(run.attrs["height"])
    fig, ax = plt.subplots(figsize=(7.0, 7.0 * h / w), dpi=150, layout="constrained")
    _outlines(ax, run, "#bbbbbb")
    segs = np.stack([np.column_stack([px[p], py[p]]), np.column_stack([px[q], py[q]])], axis=1)
    width = 3.0 * np.abs(fn) / np.abs(fn).max()
    for sel, colour, label in ((fn > 0, "black", "compression"), (fn <= 0, "#c0392b", "tension")):
        ax.add_collection(LineCollection(segs[sel], colors=colour, linewidths=width[sel],
                                         label=label))  # fmt: skip
    _frame(ax, run)
    ax.legend(loc="upper right", fontsize=8, frameon=True)
    ax.set_title(f"Normal forces $f_n$ between particles, {_run_title(run)}", fontsize=9)
    return fig


def fig3(study: xr.Dataset, run: xr.Dataset) -> plt.Figure:
    """Fig. 3: (a) pdfs in tension and compression; (b) three-colour stress map.

    (a) is at the thinnest bridges; (b) shows the map run's weak, intermediate and strong
    stresses.
    """
    rho = _rho_choices(study)[0]
    kp = _map_kp(study)
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5), dpi=150, layout="constrained")
    for loading, style, colour in (("tension", "o-", "C0"), ("compression", "s-", "C3")):
        da = _axial_pdf(study).sel(rho_m=rho, kp_over_km=kp, loading=loading,
                                       node_class="all")  # fmt: skip
        _pdf_curve(a, da, loading, style, colour)
    a.legend(frameon=False)
    a.set_title(f"(a) $\\rho^m$ = {rho}, $k^p/k^m$ = {kp:g}", loc="left", fontsize=10)
    image, extent, _ = _sigma_map(run)
    classes = np.where(np.isnan(image), np.nan,
                       np.digitize(image, [WEAK_BELOW, STRONG_ABOVE]).astype(float))  # fmt: skip
    cmap = ListedColormap(["#3b7dd8", "#f2c14e", "#c0392b"])
    cmap.set_bad("white")
    b.imshow(classes, origin="lower", extent=extent, cmap=cmap, vmin=-0.5, vmax=2.5,
             interpolation="nearest")  # fmt: skip
    _frame(b, run)
    b.set_title(f"(b) weak (< {WEAK_BELOW}), intermediate, strong (> {STRONG_ABOVE}) "
                f"{SIGMA_LABEL}; {run.attrs['loading']}", loc="left", fontsize=9)  # fmt: skip
    return fig


def _two_loadings(study: xr.Dataset, key: str, values: list, fixed: dict, fmt) -> plt.Figure:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), dpi=150, layout="constrained")
    for ax, loading, tag in zip(axes, ("tension", "compression"), ("(a)", "(b)"), strict=True):
        for k, value in enumerate(values):
            da = _axial_pdf(study).sel({key: value, "loading": loading, "node_class": "all",
                                            **fixed})  # fmt: skip
            _pdf_curve(ax, da, fmt(value), "os^v"[k % 4] + "-", f"C{k}")
        ax.legend(frameon=False)
        ax.set_title(f"{tag} {loading}", loc="left", fontsize=10)
    return fig


def fig4(study: xr.Dataset, run: xr.Dataset | None = None) -> plt.Figure:
    """Fig. 4: pdfs for three matrix fractions at k_p = 25 k_m, (a) tension, (b) compression."""
    kp = _map_kp(study)
    fig = _two_loadings(study, "rho_m", _rho_choices(study), {"kp_over_km": kp},
                        lambda r: f"$\\rho^m$ = {r}")  # fmt: skip
    fig.suptitle(f"$k^p/k^m$ = {kp:g}", fontsize=10)
    return fig


def fig5(study: xr.Dataset, run: xr.Dataset | None = None) -> plt.Figure:
    """Fig. 5: pdfs for three k_p / k_m at rho_m = 0.12, (a) tension, (b) compression."""
    labels = list(study["rho_m"].values)
    numeric = [r for r in labels if r != "max"] or labels
    rho = min(numeric, key=lambda r: abs(float(r) - 0.12)) if numeric != labels else labels[0]
    kps = sorted(float(k) for k in study["kp_over_km"].values)[-3:]
    fig = _two_loadings(study, "kp_over_km", kps, {"rho_m": rho},
                        lambda k: f"$k^p/k^m$ = {k:g}")  # fmt: skip
    fig.suptitle(f"$\\rho^m$ = {rho}", fontsize=10)
    return fig


def fig6(study: xr.Dataset, run: xr.Dataset | None = None) -> plt.Figure:
    """Fig. 6: lattice against DEM pair forces, (a) f_n, (b) f_t, (c) ``|f_t| / f_n``."""
    loadings = list(study["comparison_loading"].values)
    loading = "compression" if "compression" in loadings else loadings[0]
    ds = study.sel(comparison_loading=loading)
    cmp = xr.Dataset(
        {k.removeprefix("comparison_"): ds[k] for k in ds.data_vars if k.startswith("comparison_")}
    )
    cmp.attrs.update(loading=loading, n_shared_pairs=int(cmp["n_shared_pairs"]))
    return force_comparison_figure(cmp)


FIGURES = {"fig1": fig1, "fig2": fig2, "fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6}
#: Figures that draw one run file as well as study.nc.
NEEDS_RUN = ("fig1", "fig2", "fig3")


#: Colours of the broken bonds of each class (p, m, pm, pp) on crack maps.
CLASS_COLOURS = ("#8e44ad", "#c0392b", "#e67e22", "#111111")


def crack_figure(ds: xr.Dataset) -> plt.Figure:
    """Final crack map of a fracture run: broken bonds coloured by class over the phases.

    A 3D run's broken bonds are projected along y onto the x-z plane, over the phases of
    its mid-plane section (:func:`mid_section`).
    """
    phase = ds["node_phase"].values.astype(int)
    pos, bond_i, bond_j, bond_class = geometry_of(ds)
    spacing = float(ds.attrs["spacing"])
    three = pos.shape[1] == 3
    if three:
        index, xz, y0 = mid_section(ds)
        image, extent = cell_image(xz[:, 0], xz[:, 1], phase[index], spacing)
        x, y = pos[:, 0], pos[:, 2]
    else:
        x, y = pos[:, 0], pos[:, 1]
        image, extent = cell_image(x, y, phase, spacing)
    w, h = float(ds.attrs["width"]), float(ds.attrs["height"])
    fig, ax = plt.subplots(figsize=(7.0, 7.0 * h / w + 0.6), dpi=150, layout="constrained")
    pale = [PHASE_COLOURS[0], "#e3dccf", "#bcd3f2"]
    ax.imshow(image, origin="lower", extent=extent, cmap=ListedColormap(pale), vmin=-0.5,
              vmax=2.5, interpolation="nearest")  # fmt: skip
    if not three:
        _outlines(ax, ds, colour="#8a7d6a")
    broken = ds["bond_broken"].values.astype(bool)
    i, j, cls = bond_i[broken], bond_j[broken], bond_class[broken]
    for c, (name, colour) in enumerate(zip(BOND_NAMES, CLASS_COLOURS, strict=True)):
        on = cls == c
        if not on.any():
            continue
        segs = np.stack([np.column_stack([x[i[on]], y[i[on]]]),
                         np.column_stack([x[j[on]], y[j[on]]])], axis=1)  # fmt: skip
        frac = float(ds["broken_fraction"].values[c])
        label = f"{name}: {on.sum()} ({100 * frac:.2g} %)"
        ax.add_collection(LineCollection(segs, colors=colour, linewidths=0.8 if three else 1.2,
                                         label=label))  # fmt: skip
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x$ / $\bar d$")
    ax.set_ylabel(r"$z$ / $\bar d$" if three else r"$y$ / $\bar d$")
    ax.legend(loc="upper right", fontsize=7, title="broken bonds", title_fontsize=7)
    ax.set_title(
        (f"Broken bonds projected along y, phases on y = {y0:.2f}\n" if three else "")
        + f"{ds.attrs['loading']}, $\\rho^m$ = {float(ds.attrs['rho_m']):.3f}, interface threshold "
        f"{float(ds.attrs['tension_pm']):g}; {ds.attrs['n_events']} events, "
        f"{ds.attrs['status']}",
        fontsize=9,
    )
    return fig


def response_figure(runs: list[xr.Dataset]) -> plt.Figure:
    """Response curves ``|stress|`` against ``|strain|`` of fracture runs, one panel per loading.

    Each curve joins the events' (strain, stress) points: the stress at which each bond
    breaks. Colour: rho_m; line style: interface threshold.
    """
    loadings = [ld for ld in ("tension", "compression") if any(r.attrs["loading"] == ld
                                                              for r in runs)]  # fmt: skip
    fig, axes = plt.subplots(1, len(loadings), figsize=(5.5 * len(loadings), 4.2),
                             layout="constrained", squeeze=False)  # fmt: skip
    rhos = sorted({str(r.attrs["rho_m_requested"]) for r in runs}, key=_rho_key)
    pms = sorted({float(r.attrs["tension_pm"]) for r in runs})
    styles = ("-", "--", ":", "-.")
    for ax, loading in zip(axes[0], loadings, strict=True):
        for r in runs:
            if r.attrs["loading"] != loading:
                continue
            rho, pm = str(r.attrs["rho_m_requested"]), float(r.attrs["tension_pm"])
            strain = np.concatenate([[0.0], np.abs(r["event_strain"].values)])
            stress = np.concatenate([[0.0], np.abs(r["event_stress"].values)])
            ax.plot(1e3 * strain, 1e3 * stress, styles[pms.index(pm) % len(styles)],
                    color=f"C{rhos.index(rho)}", lw=1,
                    label=f"$\\rho^m$ {rho}, interface {pm:g}")  # fmt: skip
        ax.set_xlabel(r"$|\varepsilon_{yy}|$ ($10^{-3}$)")
        ax.set_ylabel(r"$|\sigma_{yy}|$ ($10^{-3}\,k_m/\bar d$)")
        ax.set_title(loading)
        ax.legend(fontsize=7)
    return fig


def strength_figure(study: xr.Dataset) -> plt.Figure:
    """Strength (``|peak stress|``) against rho_m and against the interface threshold.

    Seed means with the seeds' standard deviation as error bars; one curve per loading and
    per value of the other parameter.
    """
    peak = np.abs(study["peak_stress"])
    mean, std = peak.mean("seed"), peak.std("seed")
    rhos = sorted(study["rho_m"].values.tolist(), key=_rho_key)
    obtained = study["rho_m_obtained"].mean(["seed", "tension_pm", "loading"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    for li, loading in enumerate(study["loading"].values.tolist()):
        for pi, pm in enumerate(study["tension_pm"].values.tolist()):
            sel = {"loading": loading, "tension_pm": pm}
            xs = [float(obtained.sel(rho_m=r)) for r in rhos]
            axes[0].errorbar(xs, 1e3 * mean.sel(sel).sel(rho_m=rhos).values,
                             yerr=1e3 * std.sel(sel).sel(rho_m=rhos).values,
                             fmt="os"[li] + "-", color=f"C{pi}", ms=4, capsize=2,
                             mfc="none" if li else None,
                             label=f"{loading}, interface {pm:g}")  # fmt: skip
        for ri, rho in enumerate(rhos):
            sel = {"loading": loading, "rho_m": rho}
            pms = study["tension_pm"].values
            axes[1].errorbar(pms, 1e3 * mean.sel(sel).values, yerr=1e3 * std.sel(sel).values,
                             fmt="os"[li] + "-", color=f"C{ri}", ms=4, capsize=2,
                             mfc="none" if li else None,
                             label=f"{loading}, $\\rho^m$ {rho}")  # fmt: skip
    axes[0].set_xlabel(r"$\rho^m$ (obtained)")
    axes[1].set_xlabel(r"interface tensile threshold ($k_m a$)")
    axes[1].set_xscale("log")
    for ax, tag in zip(axes, "ab", strict=True):
        ax.set_ylabel(r"strength $|\sigma_{peak}|$ ($10^{-3}\,k_m/\bar d$)")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
        ax.set_title(f"({tag})", loc="left")
    return fig


def _reference_modulus(study: xr.Dataset) -> float | None:
    """Seed-mean modulus of the study's homogeneous solid: k_p = k_m, filled pores (tension).

    ``None`` where the grid lacks that run.
    """
    try:
        e = study["effective_modulus"].sel(rho_m="max", kp_over_km=1.0, loading="tension")
    except KeyError:
        return None
    value = float(e.mean("seed"))
    return value if np.isfinite(value) and value > 0 else None


def dimensions_figure(two: xr.Dataset, three: xr.Dataset) -> plt.Figure:
    """The 2D and the 3D study side by side against rho_m (obtained), k_p / k_m = 25.

    (a) width (standard deviation) of the axial node stress over its mean, sigma_yy in 2D and
    sigma_zz in 3D, over the non-void nodes; (b) its tail, the fraction above 3; (c) the
    effective modulus over that of the same lattice's homogeneous solid (k_p = k_m, filled
    pores), or in k_m / d_mean where a study lacks that run. Seed means, the seeds' standard
    deviation as error bars; circles tension, squares compression, filled 2D, open 3D.
    """
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), layout="constrained")
    ref_label = r"$E_{eff}/E_0$ ($E_0$: $k_p = k_m$, filled pores)"
    labels = []
    for di, (name, study) in enumerate((("2D", two), ("3D", three))):
        axis, expected = axis_of(study), ("yy", "zz")[di]
        if axis != expected:
            raise ValueError(f"figure dimensions: expected a {name} study (sigma_{expected}) "
                             f"as input {di + 1}, got one of sigma_{axis}")  # fmt: skip
        kp = _map_kp(study)
        ref = _reference_modulus(study)
        labels.append(ref is not None)
        rhos = sorted(study["rho_m"].values.tolist(), key=_rho_key)
        moment = study[f"moment_sigma_{axis}"].sel(node_class="all", kp_over_km=kp)
        for li, loading in enumerate(("tension", "compression")):
            if loading not in study["loading"].values:
                continue
            xs = study["rho_m_obtained"].sel(kp_over_km=kp, loading=loading).mean("seed")
            xs = [float(xs.sel(rho_m=r)) for r in rhos]
            series = (
                moment.sel(moment="std", loading=loading),
                moment.sel(moment="fraction_above_3", loading=loading),
                study["effective_modulus"].sel(kp_over_km=kp, loading=loading) / (ref or 1.0),
            )
            for ax, values in zip(axes, series, strict=True):
                values = values.sel(rho_m=rhos)
                ax.errorbar(xs, abs(values.mean("seed")).values, yerr=values.std("seed").values,
                            fmt="os"[li] + ("-", "--")[di], color=f"C{li}", ms=5, capsize=2,
                            mfc="none" if di else f"C{li}",
                            label=f"{name}, {loading}, $k_p/k_m$ = {kp:g}")  # fmt: skip
    ylabels = (r"width of $\sigma_{axial}/\bar\sigma$", r"fraction above 3 $\bar\sigma$",
               ref_label if all(labels) else r"$|E_{eff}|$ ($k_m/\bar d$)")  # fmt: skip
    for ax, tag, ylabel in zip(axes, "abc", ylabels, strict=True):
        ax.set_xlabel(r"$\rho^m$ (obtained)")
        ax.set_ylabel(ylabel)
        ax.set_title(f"({tag})", loc="left")
    axes[0].legend(fontsize=7)
    return fig


def _series_label(coords: dict) -> str:
    names = {"rho_m": r"$\rho^m$", "kp_over_km": r"$k_p/k_m$", "tension_pm": "interface",
             "bond_class": "class", "method": "", "critical_distance": r"$\ell$",
             "teeth": "teeth"}  # fmt: skip
    parts = []
    for k, v in coords.items():
        if k == "bond_class" and not isinstance(v, str):
            v = BOND_NAMES[int(v)]
        text = f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)
        parts.append(f"{names.get(k, k)} {text}".strip())
    return ", ".join(parts)


def _series(da: xr.DataArray | None, sel: dict, dims: list[str]) -> xr.DataArray | None:
    """``da`` at ``sel``, its remaining ``dims`` stacked into one ``series`` dim."""
    if da is None:
        return None
    da = da.sel(sel)
    return da.stack(series=dims) if dims else da.expand_dims(series=[0])


def _convergence_panel(ax: plt.Axes, conv: xr.Dataset, observable: str, sel: dict,
                       dims: list[str]) -> None:  # fmt: skip
    ladder = "nodes_per_diameter"
    nd = conv[ladder].values
    mean = _series(conv[f"{observable}_seed_mean"], sel, dims)
    std = _series(conv.get(f"{observable}_seed_std"), sel, dims)
    change = _series(conv[f"{observable}_last_change"], sel, dims)
    limit = _series(conv[f"{observable}_limit"], sel, dims)
    shown: set = set()
    for k in range(mean.sizes["series"]):
        y = mean.isel(series=k).transpose(ladder).values
        ok = np.isfinite(y)
        if not ok.any():
            continue
        key = mean["series"].values[k] if dims else ()
        coords = dict(zip(dims, key if isinstance(key, tuple) else (key,), strict=True))
        dc = float(change.isel(series=k))
        label = _series_label(coords) + (f"  ({100 * dc:+.1f} %)" if np.isfinite(dc) else "")
        yerr = std.isel(series=k).transpose(ladder).values[ok] if std is not None else None
        line = ax.errorbar(nd[ok], y[ok], yerr=yerr, fmt="o-", ms=3, capsize=2, label=label)
        shown.update(nd[ok].tolist())
        lk = float(limit.isel(series=k))
        if np.isfinite(lk):
            last = nd[ok][-1]
            ax.plot([last * 1.08, last * 1.25], [lk, lk], "--", color=line[0].get_color(), lw=1.2)
    ax.set_xscale("log")
    ticks = sorted(shown)
    ax.set_xticks(ticks, [f"{v:g}" for v in ticks])
    ax.minorticks_off()
    ax.set_xlabel("nodes per diameter")
    units = conv[f"{observable}_seed_mean"].attrs.get("units", "1")
    ax.set_ylabel(f"{observable} ({units})")
    if shown:
        ax.legend(fontsize=6)


def convergence_figure(conv: xr.Dataset, observable: str) -> plt.Figure:
    """One observable of ``convergence.nc`` against the nodes per diameter (log axis).

    Panels: one per loading (rows) and contact-zone gap ``contact_gap`` (columns). One
    curve per value of the other grid coordinates: the seed mean with the seeds' standard
    deviation as error bars, its relative change at the last refinement in the legend, and
    its extrapolated limit (``<observable>_limit``, where the trend is monotone with
    shrinking steps) as a dashed tick right of the last point.
    """
    if observable not in conv.data_vars or f"{observable}_seed_mean" not in conv:
        names = sorted(v.removesuffix("_seed_mean") for v in conv.data_vars
                       if v.endswith("_seed_mean"))  # fmt: skip
        raise ValueError(f"--observable: expected one of {', '.join(names)}, got {observable!r}")
    mean = conv[f"{observable}_seed_mean"]
    loading_dim = next((d for d in ("loading", "comparison_loading") if d in mean.dims), None)
    loadings = [None]
    if loading_dim:
        values = mean[loading_dim].values.tolist()
        loadings = [v for v in values if np.isfinite(mean.sel({loading_dim: v})).any()]
    gaps = mean["contact_gap"].values.tolist()
    dims = [d for d in mean.dims if d not in ("nodes_per_diameter", "contact_gap", loading_dim)]
    fig, axes = plt.subplots(len(loadings), len(gaps), figsize=(4.6 * len(gaps),
                             3.6 * len(loadings)), layout="constrained", squeeze=False)  # fmt: skip
    for ri, loading in enumerate(loadings):
        for ci, gap in enumerate(gaps):
            sel = {"contact_gap": gap, **({loading_dim: loading} if loading_dim else {})}
            _convergence_panel(axes[ri, ci], conv, observable, sel, dims)
            title = (f"{loading}, " if loading else "") + f"contact_gap {gap:g}"
            axes[ri, ci].set_title(title, fontsize=9)
    # Two lines: one panel wide (a single contact gap) holds neither half of it alone.
    fig.suptitle(f"{observable} against resolution: seed mean ± std\n(relative change at the "
                 "last refinement); dashes: extrapolated limit", fontsize=9)  # fmt: skip
    return fig


def segmentation_figure(grains: xr.Dataset, lattice: xr.Dataset) -> plt.Figure:
    """The segmented image with the grain outlines and the lattice's matrix overlaid.

    The photograph (or, for a label or mask input, the grain map itself) in gray, each
    grain's boundary pixels in red, and the matrix cells of ``lattice`` in translucent blue.
    A volume is cut by the x-z plane of the lattice's section (:func:`mid_section`): the
    voxels of the row holding it, and the matrix nodes on it.
    """
    from skimage.segmentation import find_boundaries

    label = grains["label"].values
    base = grains["image"].values if "image" in grains else np.where(label > 0, 200, 40)
    spacing = float(lattice.attrs["spacing"])
    phase = lattice["node_phase"].values
    three = label.ndim == 3
    if three:
        index, pos, y0 = mid_section(lattice)
        row = label.shape[1] - 1 - int(np.floor(y0 / float(grains.attrs["pixel_size_d_mean"])))
        label, base, phase = label[::-1, row, :], base[::-1, row, :], phase[index]
        axes = ("x", "z")
    else:
        pos = np.column_stack([lattice["node_x"].values, lattice["node_y"].values])
        axes = ("x", "y")
    w, h = float(grains.attrs["width"]), float(grains.attrs["height"])
    fig, ax = plt.subplots(figsize=(7.0, 7.0 * h / w + 0.6), dpi=150, layout="constrained")
    ax.imshow(base, cmap="gray", vmin=0, vmax=255, extent=(0, w, 0, h), origin="upper",
              interpolation="nearest")  # fmt: skip
    edge = find_boundaries(label, mode="inner") & (label > 0)
    ax.imshow(np.where(edge, 1.0, np.nan), cmap=ListedColormap(["#e03c31"]),
              extent=(0, w, 0, h), origin="upper", interpolation="nearest")  # fmt: skip
    matrix, extent = cell_image(pos[:, 0], pos[:, 1], (phase == 2).astype(float), spacing)
    ax.imshow(np.where(matrix > 0, 1.0, np.nan), cmap=ListedColormap(["#2f6fdf"]), alpha=0.55,
              extent=extent, origin="lower", interpolation="nearest")  # fmt: skip
    ax.set_xlim(0, float(lattice.attrs["width"]))
    ax.set_ylim(0, float(lattice.attrs["height"]))
    ax.set_xlabel(f"${axes[0]}$ / $\\bar d$")
    ax.set_ylabel(f"${axes[1]}$ / $\\bar d$")
    ax.set_title(
        (f"Section y = {y0:.2f}: " if three else "")
        + f"{grains.attrs['n_grains']} grains (red outlines), solid fraction "
        f"{float(grains.attrs['solid_fraction']):.3f}; matrix (blue) $\\rho^m$ = "
        f"{float(lattice.attrs['rho_m']):.3f}, $n_d$ = {lattice.attrs['nodes_per_diameter']}",
        fontsize=9,
    )
    return fig


def grain_stress_figure(study: xr.Dataset | None, run: xr.Dataset) -> plt.Figure:
    """Map of the grain-averaged stress sigma^p_yy / <sigma^p_yy> (matrix grey, voids white)."""
    if "grain_sigma_yy" not in run:
        raise ValueError("figure grains: the run file lacks grain_sigma_yy (re-run lemsim "
                         "solve with this version)")  # fmt: skip
    g = run["grain_sigma_yy"].values
    has = run["grain_area"].values > 0
    ratio = g / g[has].mean()
    part = run["node_particle"].values
    phase = run["node_phase"].values
    value = np.where(part >= 0, ratio[np.maximum(part, 0)], np.nan)
    pos = node_positions(shape_of(run), float(run.attrs["spacing"]))
    image, extent = cell_image(pos[:, 0], pos[:, 1], value, float(run.attrs["spacing"]))
    matrix, _ = cell_image(pos[:, 0], pos[:, 1], (phase == 2).astype(float),
                           float(run.attrs["spacing"]))  # fmt: skip
    w, h = float(run.attrs["width"]), float(run.attrs["height"])
    fig, ax = plt.subplots(figsize=(7.0, 6.2 * h / w + 0.6), dpi=150, layout="constrained")
    ax.imshow(np.where(matrix > 0, 1.0, np.nan), cmap=ListedColormap(["#b0b0b0"]),
              extent=extent, origin="lower", interpolation="nearest")  # fmt: skip
    cmap = plt.get_cmap("inferno_r").copy()
    cmap.set_bad((1, 1, 1, 0))
    im = ax.imshow(image, origin="lower", extent=extent, cmap=cmap, vmin=0.0, vmax=3.0,
                   interpolation="nearest")  # fmt: skip
    _outlines(ax, run, "#444444")
    fig.colorbar(im, ax=ax, shrink=0.8,
                 label=r"$\sigma^p_{yy}/\langle\sigma^p_{yy}\rangle$")  # fmt: skip
    _frame(ax, run)
    ax.set_title(f"Grain-averaged vertical stress, {_run_title(run)} (matrix grey)", fontsize=9)
    return fig


def pdfs_figure(study: xr.Dataset, run: xr.Dataset | None = None) -> plt.Figure:
    """(a) pdfs of sigma_yy / sigma_bar (3D: zz) over the nodes and (b) of the grain stresses.

    Both loadings at every rho_m of the study and its first k_p/k_m, the first seed (an image
    sample has one).
    """
    kp = float(study["kp_over_km"].values[0])
    axis = axis_of(study)
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.6), dpi=150, layout="constrained")
    rhos = sorted(study["rho_m"].values.tolist(), key=_rho_key)
    for k, rho in enumerate(rhos):
        for loading, style in (("tension", "o-"), ("compression", "s--")):
            sel = {"rho_m": rho, "kp_over_km": kp, "loading": loading}
            label = f"{loading}, $\\rho^m$ = {rho}"
            da = _axial_pdf(study).sel(sel, drop=True).sel(node_class="all")
            _pdf_curve(a, da, label, style, f"C{k}")
            if f"pdf_grain_sigma_{axis}" in study:
                _pdf_curve(b, study[f"pdf_grain_sigma_{axis}"].sel(sel, drop=True), label, style,
                           f"C{k}")  # fmt: skip
    a.set_title(f"(a) node stresses, $k^p/k^m$ = {kp:g}", loc="left", fontsize=10)
    b.set_xlabel(rf"$\sigma^p_{{{axis}}}/\langle\sigma^p_{{{axis}}}\rangle$")
    b.set_title("(b) grain-averaged stresses", loc="left", fontsize=10)
    a.legend(frameon=False, fontsize=7)
    return fig
