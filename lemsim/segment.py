"""Grains from an image or a volume: labels, a grain/pore mask, or gray levels.

Three routes give one integer label per pixel, or per voxel of a 3D volume (0 = pore,
grains 1..N, consecutive):

- **labels**: the user's own label image or volume (integer dtype required, 0 = pore),
  renumbered 1..N in the order of its label values; each grain keeps its label as
  ``source_label`` (the grains file's ``grain_source_label``);
- **mask**: a two-valued grain/pore image or volume (grain = the higher value), split into
  grains by the watershed below;
- **photo**: a grayscale (or colour, turned gray) photograph or micrograph, or a grayscale
  volume (a CT scan). It is smoothed by a Gaussian of ``smoothing`` pixels, thresholded
  (Otsu's threshold, or a given fraction of the intensity range; grains ``bright`` or
  ``dark``), holes in grains smaller than ``min_grain_area`` filled, and split into grains:
  markers at the maxima of the distance transform at least ``min_distance`` pixels apart,
  then a watershed of the negated distance transform inside the mask (scikit-image; the
  same functions in 2D and 3D).

Then, on every route, grains of fewer than ``min_grain_area`` pixels merge into the grain
they share the longest border with (face-neighbour pixel edges, voxel faces in 3D), or
become pore where they touch no grain; the counts come out with the labels.
``min_grain_area = 1`` keeps every grain as it is (labels renumbered only).

Pixel ``(row, col)`` covers ``x in [col s, (col + 1) s]``, ``y in [(R - 1 - row) s,
(R - row) s]`` for an image of ``R`` rows and a pixel size ``s``: row 0 is the top of the
image, y points up. A volume is a stack of such images, ``(plane, row, col)``: plane ``k``
covers ``z in [k s, (k + 1) s]``, so plane 0 is the bottom and z, the loading axis of 3D
samples, runs along the stack. Volumes are read from ``.npy`` files (numpy) or multi-page
TIFF stacks (tifffile); a 2D array is an image, a 3D one a volume (an ``(R, C, 3)`` or
``(R, C, 4)`` array from an image file is a colour image).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from lemsim.params import SegmentParams


@dataclass(frozen=True)
class Segmentation:
    """Labels of an image and what the small-grain pass did to them.

    Attributes
    ----------
    label
        ``(rows, cols)`` (3D: ``(planes, rows, cols)``) int32, 0 pore, grains 1..N.
    threshold
        The intensity threshold used (photo route; NaN otherwise), image units.
    n_merged, n_dropped
        Grains below ``min_grain_area`` merged into a neighbour, and turned into pore.
    gray
        The gray levels the photo and mask routes segmented (:func:`gray`); None for labels.
    source_label
        Labels route: grain ``g``'s label in the user's image (index ``g - 1``), that of
        the grain a small one merged into; None on the other routes.
    """

    label: np.ndarray
    threshold: float
    n_merged: int
    n_dropped: int
    gray: np.ndarray | None = None
    source_label: np.ndarray | None = None


#: Example photographs shipped with scikit-image, named ``skimage:NAME`` on the CLI.
EXAMPLES = ("gravel", "coins")


#: File endings read as volumes or stacks: numpy arrays, and TIFF (every page).
VOLUME_SUFFIXES = (".npy", ".tif", ".tiff")


def read_image(path: str) -> np.ndarray:
    """The pixels of an image file, or the voxels of a volume, or ``skimage:NAME``.

    ``.npy``: the array as saved (numpy, no pickles). ``.tif``/``.tiff``: every page, a
    multi-page stack as ``(planes, rows, cols)`` (tifffile). Other images (PNG, JPEG, ...)
    by imageio.

    Raises
    ------
    OSError
        Naming the file, if it is missing, truncated or not an image or array the readers
        can decode.
    ValueError
        For an unknown ``skimage:`` example.
    """
    if path.startswith("skimage:"):
        name = path.removeprefix("skimage:")
        if name not in EXAMPLES:
            raise ValueError(f"{path}: expected one of the examples "
                             f"{', '.join('skimage:' + e for e in EXAMPLES)}")  # fmt: skip
        import skimage.data

        return np.asarray(getattr(skimage.data, name)())
    if not Path(path).is_file():
        raise OSError(f"{path}: no such image file")
    suffix = Path(path).suffix.lower()
    try:
        if suffix == ".npy":
            return np.load(path, allow_pickle=False)
        if suffix in (".tif", ".tiff"):
            import tifffile

            return np.asarray(tifffile.imread(path))
        import imageio.v3 as iio

        return np.asarray(iio.imread(path))
    except Exception as exc:  # the readers raise many types for a file they cannot decode
        what = {".npy": "a numpy array file", ".tif": "a TIFF", ".tiff": "a TIFF"}
        raise OSError(
            f"{path}: not {what.get(suffix, 'an image')} that can be read "
            f"({type(exc).__name__}: {exc})"
        ) from None


def is_colour(image: np.ndarray) -> bool:
    """Whether an array holds RGB(A) values on its last axis (module docstring)."""
    return image.ndim in (3, 4) and image.shape[-1] in (3, 4)


def is_volume(image: np.ndarray) -> bool:
    """Whether an array is a 3D volume (gray, labels or RGB(A) voxels), not an image."""
    return image.ndim - is_colour(image) == 3


def gray(image: np.ndarray, name: str = "image") -> np.ndarray:
    """A float image or volume from a gray, RGB or RGBA array (alpha dropped; Rec. 709 luma).

    A 2D array is a gray image, a 3D one a gray volume unless its last axis has 3 or 4
    entries (an RGB(A) image); a 4D one with 3 or 4 on its last axis an RGB(A) volume.
    """
    if is_colour(image):
        from skimage.color import rgb2gray

        return rgb2gray(image[..., :3])
    if image.ndim not in (2, 3) or image.dtype.kind not in "uifb":
        raise ValueError(f"{name}: expected a gray image or volume (2D or 3D array of "
                         f"numbers) or an RGB(A) one, got {image.dtype} of shape "
                         f"{image.shape}")  # fmt: skip
    return image.astype(float)


def _require_grains_and_pores(mask: np.ndarray, name: str, how: str) -> None:
    if not mask.any():
        raise ValueError(f"{name}: no grain pixel {how}; expected grains and pores")
    if mask.all():
        raise ValueError(f"{name}: no pore pixel {how}; expected grains and pores (the "
                         "matrix and voids fill the pores)")  # fmt: skip


def split_mask(mask: np.ndarray, min_distance: int) -> np.ndarray:
    """Grains of a boolean grain mask: watershed of the distance transform (module)."""
    from skimage.feature import peak_local_max
    from skimage.segmentation import watershed

    distance = ndimage.distance_transform_edt(mask)
    components, _ = ndimage.label(mask)
    peaks = peak_local_max(distance, min_distance=min_distance, labels=components,
                           exclude_border=False)  # fmt: skip
    markers = np.zeros(mask.shape, dtype=np.int32)
    markers[tuple(peaks.T)] = np.arange(1, len(peaks) + 1)
    # A component with no maximum found (a plateau) still gets a marker of its own.
    missing = np.setdiff1d(np.arange(1, components.max() + 1), components[markers > 0])
    if missing.size:
        first = ndimage.labeled_comprehension(
            np.arange(mask.size).reshape(mask.shape), components, missing,
            lambda v: v[0], np.int64, -1)  # fmt: skip
        markers.flat[first] = len(peaks) + 1 + np.arange(missing.size)
    return watershed(-distance, markers, mask=mask).astype(np.int32)


def photo_mask(image: np.ndarray, params: SegmentParams, name: str) -> tuple[np.ndarray, float]:
    """Grain mask of a grayscale photograph, and the threshold (module docstring)."""
    from skimage.filters import threshold_otsu
    from skimage.morphology import remove_small_holes

    smooth = ndimage.gaussian_filter(image, params.smoothing) if params.smoothing > 0 else image
    lo, hi = float(smooth.min()), float(smooth.max())
    if hi <= lo:
        raise ValueError(f"{name}: the image is uniform (every pixel {lo:g}); expected grains "
                         "and pores of different intensity")  # fmt: skip
    if params.threshold == "otsu":
        t = float(threshold_otsu(smooth))
    else:
        t = lo + float(params.threshold) * (hi - lo)
    mask = smooth > t if params.grains == "bright" else smooth < t
    _require_grains_and_pores(mask, name, f"after the threshold {t:.4g} (grains "
                              f"{params.grains})")  # fmt: skip
    mask = remove_small_holes(mask, max_size=params.min_grain_area)
    return mask, t


def border_lengths(label: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(a, b)``, ``a < b``, of different labels sharing pixel edges, and the count.

    Label 0 (pore) is included as a label. Face-neighbour edges (4 neighbours in 2D, 6 in
    3D: voxel faces), each counted once.
    """
    pairs = []
    for axis in range(label.ndim):
        lo = tuple(slice(None, -1) if k == axis else slice(None) for k in range(label.ndim))
        hi = tuple(slice(1, None) if k == axis else slice(None) for k in range(label.ndim))
        a, b = label[lo], label[hi]
        diff = a != b
        pairs.append(np.column_stack([np.minimum(a[diff], b[diff]), np.maximum(a[diff], b[diff])]))
    edge = np.concatenate(pairs).astype(np.int64)
    n = int(label.max()) + 1
    keys, counts = np.unique(edge[:, 0] * n + edge[:, 1], return_counts=True)
    return keys // n, keys % n, counts


def remove_small(label: np.ndarray, min_area: int) -> tuple[np.ndarray, int, int, np.ndarray]:
    """Merge or drop the grains under ``min_area`` pixels; relabel 1..N (module docstring).

    Returns the new labels, the number merged, the number dropped, and each new grain's
    label in ``label`` (index ``g - 1``; a grain that others merged into keeps its own).
    """
    from skimage.segmentation import relabel_sequential

    label, _, first_source = relabel_sequential(label)
    area = np.bincount(label.ravel())
    small = np.flatnonzero(area < min_area)
    small = small[small > 0]
    target = np.arange(area.size)
    n_merged = 0
    if small.size:
        a, b, count = border_lengths(label)
        is_small = np.zeros(area.size, dtype=bool)
        is_small[small] = True
        # Each small grain's candidates: neighbours that are grains and not small.
        own = np.concatenate([a, b])
        other = np.concatenate([b, a])
        length = np.concatenate([count, count])
        ok = is_small[own] & (other > 0) & ~is_small[other]
        own, other, length = own[ok], other[ok], length[ok]
        order = np.lexsort((other, -length, own))  # longest border first, then lowest id
        own, other = own[order], other[order]
        first = np.r_[own.size > 0, own[1:] != own[:-1]][: own.size]
        target[small] = 0
        target[own[first]] = other[first]
        n_merged = int(first.sum())
    merged = target[label]
    out, _, second_source = relabel_sequential(merged)
    source = first_source(second_source(np.arange(1, int(out.max()) + 1)))
    return out.astype(np.int32), n_merged, int(small.size) - n_merged, source.astype(np.int64)


def segment(image: np.ndarray, params: SegmentParams, name: str = "image") -> Segmentation:
    """Labels of ``image`` by the route ``params.input`` (module docstring).

    Raises
    ------
    ValueError
        Naming ``name``: a non-integer or negative label image, an image with no grain or
        no pore, a uniform photograph, or nothing left after the small-grain pass.
    """
    threshold = float("nan")
    values = None
    if params.input == "labels":
        if image.ndim not in (2, 3) or not np.issubdtype(image.dtype, np.integer):
            raise ValueError(f"{name}: expected integer labels (a 2D image or a 3D volume of "
                             f"an integer dtype, 0 = pore) for input=labels, got "
                             f"{image.dtype} of shape {image.shape}")  # fmt: skip
        if image.min() < 0:
            raise ValueError(f"{name}: expected labels >= 0 (0 = pore), got {image.min()}")
        label = image.astype(np.int64)
        _require_grains_and_pores(label > 0, name, "(label 0 is pore)")
    else:
        values = gray(image, name)
        if params.input == "mask":
            levels = np.unique(values)
            if levels.size != 2:
                raise ValueError(f"{name}: expected a mask of two values (grain = the higher) "
                                 f"for input=mask, got {levels.size} distinct values")  # fmt: skip
            mask = values == levels[1]
        else:
            mask, threshold = photo_mask(values, params, name)
        label = split_mask(mask, params.min_distance)
    out, n_merged, n_dropped, source = remove_small(label, params.min_grain_area)
    if out.max() == 0:
        raise ValueError(f"{name}: no grain of at least min_grain_area={params.min_grain_area} "
                         "pixels; lower min_grain_area or check the threshold")  # fmt: skip
    _require_grains_and_pores(out > 0, name, "after the small-grain pass")
    return Segmentation(label=out, threshold=threshold, n_merged=n_merged, n_dropped=n_dropped,
                        gray=values,
                        source_label=source if params.input == "labels" else None)  # fmt: skip
