"""How well the volume route recovers known grains, and how far their moduli move.

Two tables, printed as Markdown (docs/images.md, "Volumes"):

1. **Labels against spheres.** Sphere packings rendered into label volumes at a/8 voxels
   (``--oversample``) and taken through the volume route, against the sphere route at the
   same lattice: the share of nodes whose phase differs, the modulus in compression with
   bilateral and unilateral contacts.
2. **A scan against its labels.** The packings' grains (grown by ``--grow``) rendered as a
   CT-like scan (:mod:`lemsim.scan`: blur, noise) and segmented back by the photo route,
   against the exact label volume of the same grains: grains recovered (intersection over
   union above 0.5, among those of at least the segmentation's minimum size), the median
   IoU, the solid fractions, the moduli in both loadings.

    python benchmarks/scan_recovery.py [--seeds 1 2 3] [--n 50] [--nd 8]
"""

from __future__ import annotations

import argparse

import numpy as np

from lemsim import grains, scan, segment
from lemsim import lattice as llat
from lemsim import run as lrun
from lemsim.packing import make_packing
from lemsim.params import LatticeParams, PackingParams, ScanParams, SegmentParams, SolveParams


def grain_lattice(label: np.ndarray, pixel: float, params: LatticeParams) -> llat.Lattice:
    """The volume route's lattice of a label volume of pixel side ``pixel`` (mean diameters)."""
    ds = grains.to_dataset(label, pixel, "d_mean")
    centroid = np.column_stack([ds[f"grain_{a}"].values for a in "xyz"])
    return llat.build_grain_lattice(label, pixel, centroid, ds["grain_diameter"].values,
                                    params, ds["grain_on_edge"].values)  # fmt: skip


def modulus(lattice: llat.Lattice, loading: str, law: str = "unilateral") -> float:
    """The effective modulus at k_p = 25 k_m."""
    params = SolveParams(loading=loading, contact_law=law, kp_over_km=25)
    return lrun.run(lattice, params).effective_modulus


def best_iou(truth: np.ndarray, found: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each true grain's best intersection over union with a found grain, and its voxels."""
    a, b = truth.ravel().astype(np.int64), found.ravel().astype(np.int64)
    na, nb = int(a.max()) + 1, int(b.max()) + 1
    both = (a > 0) & (b > 0)
    inter = np.bincount(a[both] * nb + b[both], minlength=na * nb).reshape(na, nb)
    sa, sb = np.bincount(a, minlength=na), np.bincount(b, minlength=nb)
    union = sa[:, None] + sb[None, :] - inter
    iou = np.divide(inter, union, out=np.zeros(inter.shape), where=union > 0)
    return iou[1:, 1:].max(axis=1), sa[1:]


def labels_against_spheres(args: argparse.Namespace) -> None:
    print(f"\n{args.n} spheres, {args.nd} nodes per diameter, voxels a/{args.oversample}, "
          f"rho_m {args.rho_m}, contact zones {args.gap}, k_p 25 k_m, compression\n")  # fmt: skip
    print("| seed | phases differ | modulus, bilateral: spheres / labels | unilateral |")
    print("|---|---|---|---|")
    params = LatticeParams(nodes_per_diameter=args.nd, rho_m=args.rho_m, contact_gap=args.gap)
    for seed in args.seeds:
        pk = make_packing(PackingParams(n_particles=args.n, seed=seed, dimension=3))
        voxels = args.nd * args.oversample
        label, *_ = segment.remove_small(
            scan.render(pk.x, pk.radius, pk.box, ScanParams(voxels_per_diameter=voxels)), 1
        )
        pixel = pk.box / label.shape[0]
        geo = llat.build_lattice(pk.x, pk.radius, pk.box, params)
        img = grain_lattice(label, pixel, params)
        cells = [f"{np.mean(geo.node_phase != img.node_phase):.2%}"]
        for law in ("bilateral", "unilateral"):
            e_geo, e_img = (modulus(lat, "compression", law) for lat in (geo, img))
            cells.append(f"{e_geo:.3f} / {e_img:.3f} ({e_img / e_geo - 1:+.2%})")
        print(f"| {seed} | " + " | ".join(cells) + " |")


def scan_against_labels(args: argparse.Namespace) -> None:
    shot = ScanParams(voxels_per_diameter=args.voxels, grow=args.grow, output="scan")
    seg_params = SegmentParams(pixel_size=1.0, unit="px", smoothing=1.0,
                               min_distance=args.min_distance,
                               min_grain_area=args.min_voxels)  # fmt: skip
    print(
        f"\n{args.n} spheres grown by {args.grow}, {args.voxels} voxels per diameter, "
        f"blur {shot.blur} voxel, noise {shot.noise}; lattices at {args.nd} nodes per "
        f"measured diameter, rho_m {args.rho_m}, contact zones {args.gap}, k_p 25 k_m\n"
    )
    print(
        "| seed | grains (>= min size) | recovered (IoU > 0.5) | median IoU | solid fraction: "
        "labels / scan | modulus, tension: labels / scan | compression |"
    )
    print("|---|---|---|---|---|---|---|")
    params = LatticeParams(nodes_per_diameter=args.nd, rho_m=args.rho_m, contact_gap=args.gap)
    for seed in args.seeds:
        pk = make_packing(PackingParams(n_particles=args.n, seed=seed, dimension=3))
        truth, *_ = segment.remove_small(scan.render(pk.x, pk.radius, pk.box, shot),
                                         args.min_voxels)  # fmt: skip
        found = segment.segment(scan.gray_levels(truth, shot), seg_params).label
        best, volume = best_iou(truth, found)
        big = volume >= args.min_voxels
        cells = [f"{int(big.sum())}", f"{int((best[big] > 0.5).sum())} ({found.max()} found)",
                 f"{np.median(best[big]):.3f}",
                 f"{np.mean(truth > 0):.3f} / {np.mean(found > 0):.3f}"]  # fmt: skip
        # Both in the same frame: the mean diameter measured on the found grains.
        pixel = grains.to_dataset(found, 1.0, "px").attrs["pixel_size_d_mean"]
        lattices = [grain_lattice(lab, pixel, params) for lab in (truth, found)]
        for loading in ("tension", "compression"):
            e_true, e_scan = (modulus(lat, loading) for lat in lattices)
            cells.append(f"{e_true:.3f} / {e_scan:.3f} ({e_scan / e_true - 1:+.1%})")
        print(f"| {seed} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--n", type=int, default=50, help="spheres of the label comparison")
    parser.add_argument("--n-scan", type=int, default=100, help="spheres of the scans")
    parser.add_argument("--nd", type=int, default=8, help="nodes per diameter")
    parser.add_argument("--oversample", type=int, default=8, help="voxels per spacing")
    parser.add_argument("--rho-m", type=float, default=0.08)
    parser.add_argument("--gap", type=float, default=0.05)
    parser.add_argument("--voxels", type=int, default=16, help="scan voxels per diameter")
    parser.add_argument("--grow", type=float, default=1.08)
    parser.add_argument("--min-distance", type=int, default=4)
    parser.add_argument("--min-voxels", type=int, default=200)
    parser.add_argument("--part", choices=("labels", "scan", "both"), default="both")
    args = parser.parse_args()
    if args.part in ("labels", "both"):
        labels_against_spheres(args)
    if args.part in ("scan", "both"):
        args.n = args.n_scan
        scan_against_labels(args)


if __name__ == "__main__":
    main()
