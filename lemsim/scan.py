"""Synthetic scans of packings: label volumes and CT-like gray volumes of known grains.

A packing's sample (every periodic image that meets the box, clipped by it) is rendered on
voxels of side ``1 / voxels_per_diameter`` mean diameters (:func:`lemsim.grains.render_particles`:
a voxel whose centre lies in a particle takes its label; in an overlap, the particle with
the nearest centre's). Grown particles (radii times ``grow``) overlap their neighbours and
are cut there by the nearest-centre rule: faceted grains pressed together along flat faces,
as in a sintered or pressure-solved rock, rather than spheres touching at points.

A scan turns the labels into gray levels as a CT scanner would: pore 64 and grain 192
(8-bit), a Gaussian point spread of ``blur`` voxels (the partial volume at the surfaces),
Gaussian noise of ``noise`` times the contrast, rounded and clipped to 0..255. Two grains
that touch have no contrast between them: the segmentation's watershed must split them,
as it must in a real scan. Disks give images by the same functions.

The volume's axes are :mod:`lemsim.segment`'s: ``(plane, row, col)``, plane 0 at the
bottom (z up), row 0 at the top of each plane (y up), so that ``lemsim segment`` reads the
file back into the packing's frame.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from lemsim.grains import render_particles
from lemsim.lattice import sample_particles
from lemsim.params import ScanParams

#: Gray levels of the pores and the grains before blur and noise.
PORE_LEVEL, GRAIN_LEVEL = 64.0, 192.0


def render(x: np.ndarray, radius: np.ndarray, box: float, params: ScanParams) -> np.ndarray:
    """The label volume (image) of a periodic packing's sample, grains 1..N (module).

    ``x`` ``(n, D)`` and ``radius`` in mean diameters, ``box`` the periodic box's side. The
    labels number the sample's particles (:func:`lemsim.lattice.sample_particles`) in
    order; a particle that holds no voxel centre leaves its number unused.
    """
    size = (box,) * x.shape[1]
    parts = sample_particles(x, radius, box, size)
    pixel = box / round(box * params.voxels_per_diameter)
    return render_particles(parts.x, parts.radius * params.grow, size, pixel)


def gray_levels(label: np.ndarray, params: ScanParams) -> np.ndarray:
    """The 8-bit scan of a label volume (image): levels, blur and noise (module)."""
    level = np.where(label > 0, GRAIN_LEVEL, PORE_LEVEL)
    if params.blur > 0:
        level = ndimage.gaussian_filter(level, params.blur, mode="nearest")
    if params.noise > 0:
        rng = np.random.default_rng(params.seed)
        level = level + rng.normal(0.0, params.noise * (GRAIN_LEVEL - PORE_LEVEL), label.shape)
    return np.clip(np.round(level), 0, 255).astype(np.uint8)


def volume_suffix(path: str) -> str:
    """The volume format of ``path`` by its suffix (``.npy``, ``.tif`` or ``.tiff``).

    Raises
    ------
    ValueError
        Naming ``--out`` where the suffix is none of them.
    """
    from pathlib import Path

    from lemsim.segment import VOLUME_SUFFIXES

    suffix = Path(path).suffix.lower()
    if suffix not in VOLUME_SUFFIXES:
        raise ValueError(f"--out {path}: expected a file ending in "
                         f"{', '.join(VOLUME_SUFFIXES)}")  # fmt: skip
    return suffix


def write_volume(volume: np.ndarray, path: str) -> None:
    """Write a volume (image) atomically as ``.npy`` (numpy) or ``.tif``/``.tiff`` (a stack).

    Raises
    ------
    ValueError
        Naming ``--out`` where the suffix is neither (:func:`volume_suffix`).
    """
    from lemsim import io as lio

    suffix = volume_suffix(path)
    with lio.atomic_path(path, need=volume.nbytes + 4096) as tmp:
        if suffix == ".npy":
            np.save(tmp, volume, allow_pickle=False)
        else:
            import tifffile

            tifffile.imwrite(tmp, volume)
