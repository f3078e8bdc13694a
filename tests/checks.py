"""Independent checks that several test modules share: force balance, written figures, AMG.

Each recomputes what it checks from the raw arrays or pixels, by a route other than the
code under test takes, so that a wrong solver residual or a blank figure cannot pass.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg


def nodal_forces(pos: np.ndarray, bond_i: np.ndarray, bond_j: np.ndarray,
                 bond_force: np.ndarray) -> np.ndarray:  # fmt: skip
    """The bonds' net force on each node ``(n, D)``, summed bond by bond.

    A bond of force ``f`` (tension positive) pulls node ``i`` towards ``j`` by ``f e`` and
    ``j`` towards ``i`` by ``-f e``, ``e`` the unit vector from ``i`` to ``j``.
    """
    d = pos[bond_j] - pos[bond_i]
    e = d / np.linalg.norm(d, axis=1)[:, None]
    net = np.zeros_like(pos, dtype=float)
    np.add.at(net, bond_i, bond_force[:, None] * e)
    np.add.at(net, bond_j, -bond_force[:, None] * e)
    return net


def balance(
    pos: np.ndarray,
    bond_i: np.ndarray,
    bond_j: np.ndarray,
    bond_force: np.ndarray,
    nx: int,
    ny: int,
    platens: str = "frictionless",
) -> tuple[float, float, float]:
    """Out-of-balance force and platen loads, from the bond forces alone.

    The platens are the lattice's bottom (indices ``0 ... nx - 1``) and top rows of ``nx``
    nodes, ``ny`` rows in all (in 3D, pass the nodes per layer and the layers); they hold
    the axial displacement (the last axis; clamped, the lateral ones too) of their nodes;
    frictionless, the rigid lateral motions are removed as the solver does.
    Every other component of the nodal force must vanish in equilibrium.

    Returns
    -------
    relative, top, bottom
        The norm of the force on the free components over the norm of the platen
        reactions (the solver's relative residual, recomputed), and the axial force the
        top and the bottom platens carry (the reactions: minus the bonds' pull on them).
    """
    net = nodal_forces(pos, bond_i, bond_j, bond_force)
    axial = pos.shape[1] - 1
    row = np.arange(pos.shape[0]) // nx
    platen = (row == 0) | (row == ny - 1)
    held = np.zeros(net.shape, dtype=bool)
    held[platen, axial] = True
    if platens == "clamped":
        held[platen, :axial] = True
    if platens == "frictionless":  # the first loaded bottom node is held sideways too
        ends = np.concatenate([bond_i[bond_force != 0], bond_j[bond_force != 0]])
        base = ends[row[ends] == 0]
        held[base.min(), :axial] = True
        if axial == 2:  # and in 3D the y of the bottom node farthest from it along x
            held[base[np.argmax(np.abs(pos[base, 0] - pos[base.min(), 0]))], 1] = True
    reaction, free = -net[held], net[~held]
    relative = float(np.linalg.norm(free) / np.linalg.norm(reaction))
    return (relative, float(-net[row == ny - 1, axial].sum()),
            float(-net[row == 0, axial].sum()))  # fmt: skip


def run_file_balance(ds) -> tuple[float, float, float]:
    """:func:`balance` of a run file, its lattice rebuilt from the file's attributes."""
    from lemsim.lattice import geometry_of as geometry

    pos, bi, bj, _ = geometry(ds)
    return balance(pos, bi, bj, ds["bond_force"].values, int(ds.attrs["nx"]),
                   int(ds.attrs["ny"]), ds.attrs.get("platens", "frictionless"))  # fmt: skip


def check_png(path: str | Path, figsize: tuple[float, float | None], dpi: float,
              min_ink: float = 0.02) -> np.ndarray:  # fmt: skip
    """Check a written PNG: its size in pixels, and that it is not blank; return its pixels.

    ``figsize`` (inches) and ``dpi`` are the figure's, as its function sets them: the
    image must be ``round(figsize * dpi)`` pixels (a height of None, for a map whose
    height follows its sample's, is only checked to lie between 0.3 and 1.5 widths). At
    least ``min_ink`` of the pixels must differ from the background (the most common
    colour), and the image must hold more than a few colours (axes alone: black on white).
    """
    img = mpimg.imread(str(path))
    assert img.ndim == 3, f"{path}: not a colour image"
    height, width = img.shape[:2]
    assert abs(width - round(figsize[0] * dpi)) <= 1, (
        f"{path}: {width} px wide, expected {round(figsize[0] * dpi)}"
    )
    if figsize[1] is None:
        assert 0.3 * width <= height <= 1.5 * width, f"{path}: {width} x {height} px"
    else:
        assert abs(height - round(figsize[1] * dpi)) <= 1, (
            f"{path}: {height} px high, expected {round(figsize[1] * dpi)}"
        )
    rgb = np.round(img[..., :3] * 255).astype(np.int32)
    code = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    values, counts = np.unique(code, return_counts=True)
    background = values[counts.argmax()]
    ink = float(np.mean(code != background))
    assert ink >= min_ink, f"{path}: {ink:.3%} of the pixels drawn, expected >= {min_ink:.0%}"
    assert values.size > 16, f"{path}: only {values.size} colours"
    return img


def check_pdf(path: str | Path, width_in: float) -> None:
    """Check a written PDF: one page, ``width_in`` inches wide (72 points an inch)."""
    data = Path(path).read_bytes()
    assert data.startswith(b"%PDF-"), f"{path}: not a PDF"
    boxes = re.findall(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)\s*\]", data)
    assert len(boxes) == 1, f"{path}: {len(boxes)} pages"
    assert float(boxes[0][0]) == pytest.approx(72 * width_in, abs=0.5), (path, boxes[0])
    assert len(data) > 5000, f"{path}: {len(data)} bytes, nearly empty"


def shared_pair_ks(run_path: str | Path, dem_path: str | Path) -> tuple[dict, int]:
    """KS distances of the lattice-DEM comparison, recomputed from the two runs' files.

    The pairs both files hold are matched pair by pair (a dictionary, not lemsim's
    sorted-key intersection); each method's forces are normalized by its own mean f_n:
    f_n / <f_n>, f_t / <f_n>, and |f_t| / f_n over the pairs in compression. The distance
    is the largest gap between the two empirical cdfs, evaluated at every sample value.

    Returns
    -------
    ks, shared
        Per name ``(distance, (lattice sample, DEM sample))``, and the shared pair count.
    """
    import xarray as xr

    samples = []
    for path in (run_path, dem_path):
        with xr.open_dataset(path) as ds:
            pairs = zip(ds["contact_p"].values.tolist(), ds["contact_q"].values.tolist(),
                        strict=True)  # fmt: skip
            forces = zip(ds["f_n"].values, ds["f_t"].values, strict=True)
            samples.append(dict(zip(pairs, forces, strict=True)))
    shared = sorted(set(samples[0]) & set(samples[1]))
    forces = [np.array([s[pq] for pq in shared]) for s in samples]
    out = {}
    for name in ("f_n", "f_t", "f_t_over_f_n"):
        pair = []
        for f in forces:
            mean = f[:, 0].mean()
            push = f[:, 0] > 0
            pair.append({"f_n": f[:, 0] / mean, "f_t": f[:, 1] / mean,
                         "f_t_over_f_n": np.abs(f[push, 1]) / f[push, 0]}[name])  # fmt: skip
        grid = np.sort(np.concatenate(pair))
        cdf = [np.searchsorted(np.sort(x), grid, side="right") / x.size for x in pair]
        out[name] = (float(np.abs(cdf[0] - cdf[1]).max()), tuple(pair))
    return out, len(shared)


def compression_matrix(lat, eps: float = 1e-6):
    """The bilateral Newton matrix of a compression solve of ``lat`` (k_p = 25 k_m).

    Returns the :class:`lemsim.solver.LatticeSystem`, the pattern's values with the
    proximal term ``eps``, the whole symmetric CSR matrix and the rigid-body modes.
    """
    from lemsim.linear import full_matrix, upper_matrix
    from lemsim.params import SolveParams
    from lemsim.solver import LatticeSystem, bond_stiffness_of, rigid_body_modes

    params = SolveParams(loading="compression", kp_over_km=25.0)
    k = bond_stiffness_of(lat, params.class_stiffness())
    system = LatticeSystem(lat, k, -params.strain, params.platens, "x")
    data = system.values(k, eps)
    return (
        system,
        data,
        full_matrix(upper_matrix(system.pattern, data)),
        rigid_body_modes(lat.positions),
    )


def lean_hierarchy_matches_pyamg(lat) -> None:
    """The iterative path's finest level against pyamg's smoothed aggregation of node blocks.

    :func:`lemsim.linear._lean_hierarchy` builds it on the CSR matrix without pyamg's
    copies: it must give the same aggregates (pyamg's are order-sensitive), the same
    smoothed prolongator and the same first coarse matrix as pyamg's own set-up on the
    D x D node blocks, on the Newton matrix of a compression solve of ``lat``.
    """
    import pyamg

    from lemsim.linear import _lean_hierarchy

    _, _, a, modes = compression_matrix(lat)
    block = lat.dimension
    np.random.seed(0)  # noqa: NPY002 (pyamg's spectral-radius estimate)
    theirs = pyamg.smoothed_aggregation_solver(
        a.tobsr((block, block)), B=modes, symmetry="symmetric", strength="symmetric",
        max_coarse=10, improve_candidates=None, max_levels=2,
    )  # fmt: skip
    np.random.seed(0)  # noqa: NPY002
    ours = _lean_hierarchy(a, block, modes, max_coarse=10)
    p, q = theirs.levels[0].P.tocsr(), ours.levels[0].P.tocsr()
    assert p.shape == q.shape and p.shape[1] < a.shape[0] / 4
    assert abs(p - q).max() <= 1e-10 * abs(p).max()
    c, d = theirs.levels[1].A.tocsr(), ours.levels[1].A.tocsr()
    assert abs(c - d).max() <= 1e-10 * abs(c).max()
    assert ours.levels[0].A is a and abs(ours.levels[0].R - q.T).max() == 0


def v_cycle_matches_pyamg(lat) -> None:
    """The iterative path's V-cycle against pyamg's own cycle on the same hierarchy.

    :mod:`lemsim.multigrid` sweeps the CSR matrix of every level with its own compiled
    block Gauss-Seidel; pyamg's cycle, on the same levels held in node (finest, 2D) and
    aggregate blocks, with pyamg's ``block_gauss_seidel`` (its pointwise ``gauss_seidel``
    on the 3D finest level), forward before and backward after the coarse correction, must
    give the same vector. The cycle must also be symmetric and positive definite, as CG needs.
    """
    from pyamg.relaxation.smoothing import change_smoothers

    from lemsim.linear import Factorization, _lean_hierarchy

    system, data, a, modes = compression_matrix(lat)
    dim = lat.dimension
    ours = Factorization(system.pattern, "amg", modes, block=dim)
    ours.factor(data)
    np.random.seed(0)  # noqa: NPY002 (as the set-up seeds pyamg's spectral-radius estimate)
    ml = _lean_hierarchy(a, dim, modes, max_coarse=500 // modes.shape[1])
    assert len(ml.levels) >= 3  # a coarse level between the finest and the coarsest
    if dim == 2:
        ml.levels[0].A = a.tobsr((2, 2))
    finest = "gauss_seidel" if dim == 3 else "block_gauss_seidel"
    below = len(ml.levels) - 1
    sweeps = {side: [(finest, {"sweep": side})] + [("block_gauss_seidel", {"sweep": side})] * below
              for side in ("forward", "backward")}  # fmt: skip
    change_smoothers(ml, sweeps["forward"], sweeps["backward"])
    theirs = ml.aspreconditioner(cycle="V")
    rng = np.random.default_rng(1)
    u, v = rng.standard_normal((2, a.shape[0]))
    mu, mv = ours.solve(u), ours.solve(v)
    assert np.linalg.norm(mu - theirs.matvec(u)) <= 1e-10 * np.linalg.norm(mu)
    assert abs(u @ mv - v @ mu) <= 1e-10 * np.linalg.norm(u) * np.linalg.norm(mv)
    assert u @ mu > 0 and v @ mv > 0
