"""The ``lemsim`` command line: one subcommand per pipeline step.

Each subcommand reads and writes netCDF files of the data contract; options are the config
keys with ``-`` for ``_``. Errors print one line naming the parameter or file and exit 2,
leaving no output file behind.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import logging
import math
import re
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lemsim import __version__, resources
from lemsim import io as lio
from lemsim import lattice as llat
from lemsim.errors import PackingError
from lemsim.linear import SolverError, choose_backend
from lemsim.params import (
    DemParams,
    FractureParams,
    LatticeParams,
    PackingParams,
    ScanParams,
    SegmentParams,
    SolveParams,
)

if TYPE_CHECKING:
    import xarray as xr

log = logging.getLogger("lemsim")


def _param_help(cls: type) -> dict[str, str]:
    """Descriptions of the fields from the numpydoc Parameters section of ``cls``.

    They are argparse help strings, which argparse %-formats: a docstring's ``%`` is
    escaped (``5 % of`` would read as a ``% o`` conversion and break ``--help``).
    """
    doc = inspect.getdoc(cls) or ""
    section = doc.split("Parameters\n----------\n", 1)[-1]
    helps: dict[str, str] = {}
    for match in re.finditer(r"^(\w+)\n((?:    .*\n?)+)", section, flags=re.M):
        text = " ".join(line.strip() for line in match.group(2).splitlines())
        helps[match.group(1)] = text.replace("%", "%%")
    return helps


def _add_dataclass_options(
    parser: argparse.ArgumentParser,
    cls: type,
    choices: dict[str, tuple[str, ...]] | None = None,
    types: dict[str, Callable[[str], object]] | None = None,
) -> None:
    helps = _param_help(cls)
    choices = choices or {}
    for field in dataclasses.fields(cls):
        default = field.default
        kind = (types or {}).get(field.name, float if default is None else type(default))
        parser.add_argument(
            "--" + field.name.replace("_", "-"),
            dest=field.name,
            type=kind,
            default=default,
            choices=choices.get(field.name),
            metavar=None
            if field.name in choices
            else getattr(kind, "metavar", kind.__name__.upper()),
            help=f"{helps.get(field.name, '')} (default: {default})",
        )


def _dataclass_from_args(cls: type, args: argparse.Namespace):
    return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls)})


def _cmd_pack(args: argparse.Namespace) -> None:
    from lemsim.packing import make_packing, to_dataset

    params = _dataclass_from_args(PackingParams, args)
    out = lio.check_output_path(args.out)
    resources.require(resources.particles_estimate(params.n_particles),
                      f"{params.n_particles} particles", "lower --n-particles")  # fmt: skip
    start = time.perf_counter()

    def progress(stage: int, steps: int, residual: float, p_ratio: float, phi: float) -> None:
        log.info(
            "pack: stage %d, %d steps, residual %.2e, P/P_stage %.4f, phi %.4f, %.1f s",
            stage, steps, residual, p_ratio, phi, time.perf_counter() - start,
        )  # fmt: skip

    packing = make_packing(params, progress=progress)
    lio.write_output(
        to_dataset(packing),
        out,
        kind="packing",
        title=f"Jammed {('disk', 'sphere')[params.dimension - 2]} packing by discrete-element "
        "isotropic compression",
        command="pack",
    )
    log.info(
        "pack: wrote %s: phi %.4f, z %.3f, %d rattlers, max overlap %.2e, %.1f s",
        out, packing.solid_fraction, packing.coordination, packing.n_rattlers,
        packing.max_overlap, time.perf_counter() - start,
    )  # fmt: skip


def _cmd_segment(args: argparse.Namespace) -> None:
    from lemsim import grains, segment

    params = _dataclass_from_args(SegmentParams, args)
    out = lio.check_output_path(args.out)
    start = time.perf_counter()
    image = segment.read_image(args.image)
    resources.require(resources.image_estimate(image.size),
                      f"{args.image}: {' x '.join(map(str, image.shape))} "
                      f"{('pixels', 'voxels')[segment.is_volume(image)]}",
                      "crop or downsample the image")  # fmt: skip
    result = segment.segment(image, params, name=args.image)
    shown = None
    if params.input == "photo":
        g = result.gray
        shown = np.round(255 * (g - g.min()) / (g.max() - g.min())).astype(np.uint8)
    ds = grains.to_dataset(result.label, params.pixel_size, params.unit, image=shown,
                           source_label=result.source_label, attrs={
        **params.as_attrs(), "threshold_value": result.threshold,
        "n_merged": result.n_merged, "n_dropped": result.n_dropped,
        **(lio.input_attrs(args.image) if not args.image.startswith("skimage:")
           else {"input_file": args.image}),
    })  # fmt: skip
    source = ("an image", "a volume")[result.label.ndim - 2]
    lio.write_output(ds, out, kind="grains", title=f"Grain map segmented from {source}",
                     command="segment")  # fmt: skip
    log.info(
        "segment: wrote %s: %d grains (%d merged, %d dropped under %d pixels), solid "
        "fraction %.4f, mean diameter %.4g %s (%.2f pixels), %.1f s",
        out, ds.attrs["n_grains"], result.n_merged, result.n_dropped, params.min_grain_area,
        ds.attrs["solid_fraction"], ds.attrs["mean_diameter"], params.unit,
        ds.attrs["measured_mean_diameter_px"], time.perf_counter() - start,
    )  # fmt: skip


def _cmd_voxelize(args: argparse.Namespace) -> None:
    from lemsim import scan

    params = _dataclass_from_args(ScanParams, args)
    lio.check_output_path(args.out)
    scan.volume_suffix(args.out)
    packing = lio.read(args.packing, "packing")
    x = np.column_stack([packing[a].values for a in "xyz" if a in packing])
    box = float(packing.attrs["width"])
    voxels = round(box * params.voxels_per_diameter) ** x.shape[1]
    resources.require(resources.image_estimate(voxels), f"{voxels:.3g} voxels at "
                      f"voxels_per_diameter={params.voxels_per_diameter}",
                      "lower --voxels-per-diameter")  # fmt: skip
    start = time.perf_counter()
    label = scan.render(x, packing["radius"].values, box, params)
    if params.output == "scan":
        volume = scan.gray_levels(label, params)
    else:
        volume = label.astype(np.uint16 if label.max() < 2**16 else np.uint32)
    scan.write_volume(volume, args.out)
    log.info("voxelize: wrote %s: %s %s of %s, %d grains, solid fraction %.4f, %.1f s",
             args.out, params.output, "x".join(map(str, volume.shape)), volume.dtype,
             np.unique(label[label > 0]).size, float(np.mean(label > 0)),
             time.perf_counter() - start)  # fmt: skip


def _number_or(word: str) -> Callable[[str], float | str]:
    """An argparse type taking a number or the literal ``word``."""

    def parse(text: str) -> float | str:
        if text == word:
            return text
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a number or {word!r}, got {text!r}"
            ) from None

    parse.metavar = f"{{{word},NUMBER}}"
    return parse


_rho_m = _number_or("max")
_threshold = _number_or("otsu")


def _cmd_discretize(args: argparse.Namespace) -> None:
    params = LatticeParams(
        nodes_per_diameter=args.nodes_per_diameter,
        rho_m=args.rho_m,
        width=args.width,
        height=args.height,
        depth=args.depth,
        contact_gap=args.contact_gap,
    )
    out = lio.check_output_path(args.out)
    start = time.perf_counter()
    sample = lio.read(args.packing, ("packing", "grains"))
    image = sample.attrs["lemsim_kind"] == "grains"
    sides = ("width", "depth", "height") if "depth" in sample.attrs else ("width", "height")
    n_nodes = math.prod(llat.lattice_shape(
        tuple(getattr(params, side) or float(sample.attrs[side]) for side in sides),
        1.0 / params.nodes_per_diameter))  # fmt: skip
    pixels = sample["label"].size if image else 0
    resources.require(
        resources.lattice_estimate(n_nodes) + resources.image_estimate(pixels),
        f"{n_nodes:.3g} lattice nodes at nodes_per_diameter={params.nodes_per_diameter}",
        "lower --nodes-per-diameter or cut a smaller --width/--height",
    )
    if image:
        lattice = llat.build_grain_lattice(
            sample["label"].values, float(sample.attrs["pixel_size_d_mean"]),
            np.column_stack([sample[f"grain_{a}"].values for a in "xyz"
                             if f"grain_{a}" in sample]),
            sample["grain_diameter"].values, params,
            sample["grain_on_edge"].values if "grain_on_edge" in sample else None,
        )  # fmt: skip
        # What maps a node back to its pixel: col = x / pixel_size_d_mean, row =
        # image_rows - 1 - y / pixel_size_d_mean (3D: plane = z / pixel_size_d_mean; the
        # lattice starts at the image's bottom-left corner).
        origin = {"packing_seed": 0, "packing_n_particles": sample.sizes["grain"],
                  "pixel_size": float(sample.attrs["pixel_size"]),
                  "pixel_unit": str(sample.attrs["unit"]),
                  "pixel_size_d_mean": float(sample.attrs["pixel_size_d_mean"]),
                  "image_rows": int(sample.sizes["row"]),
                  "image_cols": int(sample.sizes["col"]),
                  **({"image_planes": int(sample.sizes["plane"])} if "plane" in sample.dims
                     else {})}  # fmt: skip
    else:
        x = np.column_stack([sample[a].values for a in "xyz" if a in sample])
        lattice = llat.build_lattice(x, sample["radius"].values, float(sample.attrs["width"]),
                                     params)  # fmt: skip
        origin = {"packing_seed": sample.attrs["seed"],
                  "packing_n_particles": sample.sizes["particle"]}  # fmt: skip
    ds = llat.to_dataset(lattice, params)
    ds.attrs.update(**origin, **lio.input_attrs(args.packing))
    lio.write_output(
        ds,
        out,
        kind="lattice",
        title=f"Packing discretized on {('a triangular', 'an FCC')[lattice.dimension - 2]} "
        "lattice: particles, matrix, voids",
        command="discretize",
    )
    log.info(
        "discretize: wrote %s: %d nodes, rho_m %.4f (pore fraction %.4f), %d bonds, %.1f s",
        out, lattice.node_x.size, lattice.rho_m, lattice.pore_fraction,
        lattice.bond_i.size, time.perf_counter() - start,
    )  # fmt: skip


def _read_lattice(
    path: str, params: SolveParams, refactor_period: int | None = None
) -> tuple[xr.Dataset, llat.Lattice, str, SolveParams]:
    """A lattice file, its lattice and name, and ``params`` with the backend resolved.

    The backend that ``params.solver`` resolves to for the lattice's dofs is chosen here,
    once for the command: the solve (or the fracture run, with ``refactor_period``) gets
    the resolved name, and the file records the requested one. The file's name names the
    sample. Refuses a lattice whose solve would not fit in the memory available.
    """
    ds = lio.read(path, "lattice")
    dim = llat.dimension_of(ds)
    dofs = dim * int(np.count_nonzero(ds["node_phase"].values))
    backend = choose_backend(params.solver, dofs, dim)
    if params.solver == "auto":
        log.info("solver: auto chose %s for %.3g dofs in %dD", backend, dofs, dim)
    estimate = (resources.solve_estimate(dofs, backend, dim) if refactor_period is None
                else resources.fracture_estimate(dofs, refactor_period, dim, backend))  # fmt: skip
    hint = "coarsen the lattice (lemsim discretize --nodes-per-diameter)"
    if refactor_period is None and backend != "amg":
        iterative = resources.solve_estimate(dofs, "amg", dim)
        if iterative < estimate:
            hint += (f", or solve it on the iterative path in less memory (--solver amg: about "
                     f"{resources.format_bytes(iterative)})")  # fmt: skip
    resources.require(estimate, f"{path}: its {dofs:.3g} dofs", hint, solver=True)
    ds = ds.drop_vars("node_d2", errors="ignore")  # the matrix placement: no output keeps it
    return ds, llat.from_dataset(ds), Path(path).name, dataclasses.replace(params, solver=backend)


def _cmd_solve(args: argparse.Namespace) -> None:
    from lemsim import run as lrun

    params = _dataclass_from_args(SolveParams, args)
    out = lio.check_output_path(args.out)
    start = time.perf_counter()
    ds, lattice, name, resolved = _read_lattice(args.lattice, params)
    result = lrun.run(lattice, resolved, name=name)
    run_ds = lrun.to_dataset(ds, result, params)
    run_ds.attrs.update(lio.input_attrs(args.lattice))
    lio.write_output(
        run_ds,
        out,
        kind="run",
        title=f"Lattice equilibrium under uniaxial {params.loading}",
        command="solve",
    )
    sol = result.solution
    log.info(
        "solve: wrote %s: %s, E_eff %.5g, %d Newton steps, %d factorizations, %d solves "
        "(%s), residual %.1e, %.1f s",
        out, params.loading, result.effective_modulus, sol.newton_iterations,
        sol.factorizations, sol.linear_solves, sol.backend, sol.residual,
        time.perf_counter() - start,
    )  # fmt: skip


def _two_dimensional(path: str, dimension: int, what: str) -> None:
    """Refuse a 3D file where ``what`` (a sentence's subject) takes 2D ones only."""
    if dimension != 2:
        raise ValueError(f"{path}: a 3D file; {what} on 2D files only (docs/model.md, "
                         "\"Three dimensions\")")  # fmt: skip


def _cmd_fracture(args: argparse.Namespace) -> None:
    from lemsim import fracture, fracture_file

    params = _dataclass_from_args(SolveParams, args)
    fparams = _dataclass_from_args(FractureParams, args)
    out = lio.check_output_path(args.out)
    start = time.perf_counter()
    ds, lattice, name, resolved = _read_lattice(args.lattice, params, fparams.refactor_period)
    result = fracture.fracture(lattice, resolved, fparams, name=name)
    frac_ds = fracture_file.to_dataset(ds, result, params, fparams)
    frac_ds.attrs.update(lio.input_attrs(args.lattice))
    lio.write_output(
        frac_ds,
        out,
        kind="fracture",
        title=f"Event-driven fracture under uniaxial {params.loading}",
        command="fracture",
    )
    work = (f"{result.factorizations} factorizations, {result.triangular_solves} triangular "
            "solves" if result.backend != "amg" else f"{result.factorizations} AMG "
            f"hierarchies, {result.triangular_solves} CG runs, "
            f"{int(result.cg_iterations.sum())} iterations")  # fmt: skip
    log.info(
        "fracture: wrote %s: %s, %d events (%s), peak stress %.5g at strain %.5g, %s (%s), "
        "%.1f s",
        out, params.loading, result.bond.size, result.status, result.peak_stress,
        result.peak_strain, work, result.backend, time.perf_counter() - start,
    )  # fmt: skip


def _cmd_fracture_summary(args: argparse.Namespace) -> None:
    from lemsim import fracture_file

    out = lio.check_output_path(args.out)
    summaries = []
    for path in args.runs:
        ds = lio.read(path, "fracture")
        for key in ("packing_seed", "rho_m_requested"):
            if key not in ds.attrs:
                raise lio.InputFileError(f"{path}: fracture file lacks the attribute {key!r}")
        summaries.append(fracture_file.summarize(ds, int(ds.attrs["packing_seed"]),
                                            str(ds.attrs["rho_m_requested"])))  # fmt: skip
    study = fracture_file.aggregate(summaries)
    files, digest = lio.combined_sha256(args.runs)
    study.attrs.update(n_runs=len(summaries), input_files=files, input_sha256=digest)
    lio.write_output(study, out, kind="fracture_study",
                     title="Fracture study: strength over the parameter grid",
                     command="fracture-summary")  # fmt: skip
    log.info("fracture-summary: wrote %s: %s", out, dict(study.sizes))


def _cmd_dem(args: argparse.Namespace) -> None:
    from lemsim import dem

    params = _dataclass_from_args(DemParams, args)
    out = lio.check_output_path(args.out)
    start = time.perf_counter()
    sample = lio.read(args.packing, ("packing", "grains"))
    _two_dimensional(args.packing, llat.dimension_of(sample), "the cohesive DEM twin runs")
    if sample.attrs["lemsim_kind"] == "grains":
        raise ValueError(
            f"{args.packing}: the DEM comparison is for disk packings (lemsim "
            "pack); a grain map's grains of any shape have no disk DEM twin"
        )
    packing_sha = lio.sha256(args.packing)
    ds = lio.read(args.lattice, "lattice")
    if ds.attrs.get("input_sha256") not in (None, packing_sha):
        raise lio.InputFileError(
            f"--lattice {args.lattice}: made from another packing than {args.packing} "
            "(its input_sha256 differs)"
        )
    resources.require(resources.particles_estimate(ds.sizes["particle"]),
                      f"{ds.sizes['particle']} particles", "use a smaller sample",
                      solver=True)  # fmt: skip
    lattice = llat.from_dataset(ds)
    net = dem.network(lattice)

    def progress(increment: int, steps: int, ratio: float) -> None:
        elapsed = time.perf_counter() - start
        log.info("dem: increment %d/%d, %d steps, unbalanced-force ratio %.2e, %.1f s",
                 increment, params.increments, steps, ratio, elapsed)  # fmt: skip

    name = Path(args.lattice).name
    result = (
        dem.relax(net, params, name, progress)
        if params.method == "md"
        else (dem.solve_static(net, params, name))
    )
    out_ds = dem.to_dataset(net, result, params)
    out_ds.attrs.update(
        input_file=Path(args.packing).name,
        input_sha256=packing_sha,
        lattice_file=name,
        lattice_sha256=lio.sha256(args.lattice),
        rho_m=ds.attrs["rho_m"],
        nodes_per_diameter=ds.attrs.get("nodes_per_diameter", -1),
    )
    lio.write_output(out_ds, out, kind="dem",
                     title=f"Cohesive discrete elements under uniaxial {params.loading}",
                     command="dem")  # fmt: skip
    log.info("dem: wrote %s: %s, %d contacts, E_eff %.5g, %d steps, ratio %.1e, %.1f s",
             out, params.method, net.p.size, float(out_ds["effective_modulus"]), result.steps,
             result.ratio, time.perf_counter() - start)  # fmt: skip


def _resolution(run: xr.Dataset) -> dict:
    """The run's resolution and contact-zone gap, which lemsim convergence reads back.

    Files made before contact_gap existed are of the paper's model: 0.
    """
    return {"nodes_per_diameter": int(run.attrs.get("nodes_per_diameter", -1)),
            "contact_gap": float(run.attrs.get("contact_gap", 0.0))}  # fmt: skip


def _cmd_compare(args: argparse.Namespace) -> None:
    from lemsim import stats

    out = lio.check_output_path(args.out)
    run = lio.read(args.run, "run")
    dem = lio.read(args.dem, "dem")
    if run.attrs["loading"] != dem.attrs["loading"]:
        raise ValueError(
            f"{args.dem}: loading {dem.attrs['loading']!r} differs from the run's "
            f"{run.attrs['loading']!r}"
        )
    ds = stats.compare_forces(
        np.column_stack([run["contact_p"].values, run["contact_q"].values]),
        run["f_n"].values, run["f_t"].values,
        np.column_stack([dem["contact_p"].values, dem["contact_q"].values]),
        dem["f_n"].values, dem["f_t"].values,
    )  # fmt: skip
    ds.attrs.update(
        loading=run.attrs["loading"],
        kp_over_km=run.attrs["kp_over_km"],
        rho_m=run.attrs["rho_m"],
        **_resolution(run),
        run_file=Path(args.run).name,
        run_sha256=lio.sha256(args.run),
        **lio.input_attrs(args.dem),
    )
    lio.write_output(ds, out, kind="comparison", title="Lattice against DEM contact forces",
                     command="compare")  # fmt: skip
    log.info("compare: wrote %s: %d pairs, KS f_n %.3f, f_t %.3f, f_t/f_n %.3f", out,
             ds.attrs["n_shared_pairs"], float(ds["ks_f_n"]), float(ds["ks_f_t"]),
             float(ds["ks_f_t_over_f_n"]))  # fmt: skip


def _cmd_summarize(args: argparse.Namespace) -> None:
    from lemsim import study

    out = lio.check_output_path(args.out)
    run = lio.read(args.run, "run")
    edges = study.sigma_bins(*args.sigma_yy_bins[:2], int(args.sigma_yy_bins[2]))
    for key in ("packing_seed", "rho_m_requested"):
        if key not in run.attrs:
            raise lio.InputFileError(f"{args.run}: run file lacks the attribute {key!r}")
    seed = int(run.attrs["packing_seed"]) if args.seed is None else args.seed
    if seed < 0:
        raise ValueError(f"--seed: expected an integer >= 0, got {seed}")
    ds = study.summarize(run, seed, str(run.attrs["rho_m_requested"]), edges)
    ds.attrs.update(**_resolution(run), **lio.input_attrs(args.run))
    lio.write_output(ds, out, kind="summary", title="Summary of one lattice run",
                     command="summarize")  # fmt: skip


def _cmd_aggregate(args: argparse.Namespace) -> None:
    from lemsim import study

    out = lio.check_output_path(args.out)
    summaries = [lio.read(f, "summary") for f in args.summaries]
    comparisons = [lio.read(f, "comparison") for f in args.comparison]
    ds = study.aggregate(summaries, comparisons)
    # One checksum over every input (path as given and SHA-256 of each, sorted by path).
    files, digest = lio.combined_sha256([*args.summaries, *args.comparison])
    ds.attrs.update(n_runs=len(summaries), n_comparisons=len(comparisons), input_files=files,
                    input_sha256=digest)  # fmt: skip
    lio.write_output(ds, out, kind="study",
                     title="Study: stress and force distributions over the parameter grid",
                     command="aggregate")  # fmt: skip
    log.info("aggregate: wrote %s: %s", out, dict(ds.sizes))


def _cmd_convergence(args: argparse.Namespace) -> None:
    from lemsim import convergence

    out = lio.check_output_path(args.out)
    stress = [convergence.stress_entry(lio.read(f, "summary"), f) for f in args.summaries]
    fracture = [convergence.fracture_entry(lio.read(f, "fracture"), f) for f in args.fracture]
    dem = [convergence.dem_entry(lio.read(f, "comparison"), f) for f in args.comparison]
    ds = convergence.assemble(stress, fracture, dem)
    files, digest = lio.combined_sha256([*args.summaries, *args.fracture, *args.comparison])
    ds.attrs.update(n_runs=len(stress), n_fracture_runs=len(fracture),
                    n_comparisons=len(dem), input_files=files, input_sha256=digest)  # fmt: skip
    lio.write_output(ds, out, kind="convergence",
                     title="Resolution convergence: observables against nodes per diameter",
                     command="convergence")  # fmt: skip
    log.info("convergence: wrote %s: %s", out, dict(ds.sizes))


def _cmd_figure(args: argparse.Namespace) -> None:
    from lemsim import figures

    outs = [lio.check_output_path(o) for o in args.out]
    if args.kind == "dimensions":
        if len(args.file) != 2:
            raise ValueError(f"figure dimensions: expected two study files, the 2D one then the "
                             f"3D one, got {len(args.file)}")  # fmt: skip
        fig = figures.dimensions_figure(*(lio.read(f, "study") for f in args.file))
        figures.save(fig, *outs)
        return
    if args.kind != "response" and len(args.file) != 1:
        raise ValueError(f"figure {args.kind}: expected one input file, got {len(args.file)}")
    if args.kind == "response":
        fig = figures.response_figure([lio.read(f, "fracture") for f in args.file])
        figures.save(fig, *outs)
        return
    args.file = args.file[0]
    maps = {"phases": args.file, "cracks": args.file, "fig1": args.run, "fig3": args.run,
            "grains": args.file, "segmentation": args.lattice, "section": args.file}  # fmt: skip
    if maps.get(args.kind):
        _guard_map(maps[args.kind])
    planar = {**maps, "fig2": args.run}
    # The section, the segmentation and the crack map draw 3D samples too (on a section).
    if (args.kind not in ("section", "segmentation", "cracks") and planar.get(args.kind)
            and _is_3d(planar[args.kind])):  # fmt: skip
        raise ValueError(
            f"figure {args.kind}: {planar[args.kind]} is a 3D file; the 2D maps "
            "take 2D files (figure section draws a 3D sample's mid-plane)"
        )
    if args.kind == "section":
        ds = lio.read(args.file, ("lattice", "run"))
        if not _is_3d(args.file):
            raise ValueError(f"figure section: {args.file} is a 2D file; expected a 3D lattice "
                             "or run (figure phases and fig1 draw 2D ones)")  # fmt: skip
        figures.save(figures.section_figure(ds), *outs)
        return
    if args.kind == "segmentation":
        if args.lattice is None:
            raise ValueError("figure segmentation: --lattice LATTICE (a lattice of the grain "
                             "map, for the matrix) is required")  # fmt: skip
        fig = figures.segmentation_figure(lio.read(args.file, "grains"),
                                          lio.read(args.lattice, "lattice"))  # fmt: skip
    elif args.kind == "grains":
        fig = figures.grain_stress_figure(None, lio.read(args.file, "run"))
    elif args.kind == "pdfs":
        fig = figures.pdfs_figure(lio.read(args.file, "study"))
    elif args.kind == "phases":
        fig = figures.phases_figure(lio.read(args.file, "lattice"))
    elif args.kind == "cracks":
        fig = figures.crack_figure(lio.read(args.file, "fracture"))
    elif args.kind == "strength":
        fig = figures.strength_figure(lio.read(args.file, "fracture_study"))
    elif args.kind == "forces":
        fig = figures.force_comparison_figure(lio.read(args.file, "comparison"))
    elif args.kind == "convergence":
        if args.observable is None:
            raise ValueError("figure convergence: --observable NAME is required")
        fig = figures.convergence_figure(lio.read(args.file, "convergence"), args.observable)
    else:
        study = lio.read(args.file, "study")
        if args.kind in figures.NEEDS_RUN and args.run is None:
            raise ValueError(f"figure {args.kind}: --run RUN (the run file to map) is required")
        run = lio.read(args.run, "run") if args.run else None
        fig = figures.FIGURES[args.kind](study, run)
    figures.save(fig, *outs)


def _is_3d(path: str) -> bool:
    """Whether a lemsim file holds a 3D sample (:func:`lemsim.lattice.dimension_of`), unloaded."""
    import netCDF4

    try:
        with netCDF4.Dataset(path) as nc:
            return "dimension" in nc.ncattrs() and int(nc.getncattr("dimension")) == 3
    except OSError:
        return False  # the reader names the unreadable file


def _guard_map(path: str) -> None:
    """Refuse a map figure whose cells would not fit in memory (before reading the file)."""
    import netCDF4

    try:
        with netCDF4.Dataset(path) as nc:
            nodes = len(nc.dimensions["node"]) if "node" in nc.dimensions else 0
    except OSError:
        return  # the reader names the unreadable file
    resources.require(resources.figure_estimate(nodes), f"{nodes:.3g} cells "
                      f"of {path}", "draw a coarser lattice")  # fmt: skip


def _cmd_export(args: argparse.Namespace) -> None:
    from lemsim import export

    out = lio.check_output_path(args.out)
    ds = lio.read(args.file, ("lattice", "run", "fracture"))
    export.export(ds, out)
    log.info("export: wrote %s: %d nodes, %d bonds", out, int((ds["node_phase"] > 0).sum()),
             ds.sizes["bond"])  # fmt: skip


def _cmd_info(args: argparse.Namespace) -> None:
    print(lio.describe(args.file))


@dataclass(frozen=True)
class _Command:
    """One subcommand: its name, handler and help, and its arguments in the order shown.

    ``before`` are the arguments before the parameter options (inputs), ``params`` the
    frozen parameter dataclasses whose fields become options (:func:`_add_dataclass_options`,
    with the class's ``CHOICES`` and the parsers ``types``); ``out`` is the help of the
    required ``--out``.
    """

    name: str
    func: Callable[[argparse.Namespace], None]
    help: str
    description: str | None = None
    before: tuple[tuple[tuple[str, ...], dict], ...] = ()
    params: tuple[type, ...] = ()
    types: dict[str, Callable[[str], object]] = dataclasses.field(default_factory=dict)
    out: str | None = None


def _arg(*flags: str, **kwargs: object) -> tuple[tuple[str, ...], dict]:
    return flags, kwargs


_LATTICE_HELP = _param_help(LatticeParams)
_FIGURES = ("phases", "forces", "fig1", "fig2", "fig3", "fig4", "fig5", "fig6", "cracks",
            "response", "strength", "convergence", "segmentation", "grains", "pdfs",
            "section", "dimensions")  # fmt: skip

#: Every subcommand, in the order ``lemsim --help`` lists them.
COMMANDS: tuple[_Command, ...] = (
    _Command(
        "pack", _cmd_pack, "jammed disk or sphere packing by DEM isotropic compression",
        "Make a jammed periodic packing of polydisperse disks, or spheres with --dimension 3 "
        "(docs/model.md §1).",
        params=(PackingParams,), out="output packing netCDF file",
    ),
    _Command(
        "discretize", _cmd_discretize,
        "discretize a packing or grain map on a lattice (triangular, or FCC in 3D)",
        "Grains, matrix and voids on a triangular lattice, or an FCC one for spheres and "
        "volumes (docs/model.md §2).",
        before=(
            _arg("packing", help="packing netCDF file (lemsim pack) or grain map (lemsim "
                 "segment)"),
            _arg("--rho-m", type=_rho_m, default=LatticeParams.rho_m,
                 help=_LATTICE_HELP["rho_m"]),
            _arg("--nodes-per-diameter", type=int, default=LatticeParams.nodes_per_diameter,
                 help=_LATTICE_HELP["nodes_per_diameter"]),
            _arg("--width", type=float, default=None, help=_LATTICE_HELP["width"]),
            _arg("--height", type=float, default=None, help=_LATTICE_HELP["height"]),
            _arg("--depth", type=float, default=None, help=_LATTICE_HELP["depth"]),
            _arg("--contact-gap", type=float, default=LatticeParams.contact_gap,
                 help=_LATTICE_HELP["contact_gap"]),
        ),
        out="output lattice netCDF file",
    ),
    _Command(
        "segment", _cmd_segment,
        "grain map from an image or a volume: a photograph or CT scan, a grain/pore mask or "
        "labels",
        "Integer grain labels of an image or a 3D volume (lemsim.segment): a photograph or "
        "scan thresholded and split by a distance-transform watershed, a mask split the same "
        "way, or the user's labels; small grains merged or dropped; grain statistics.",
        before=(_arg("image", help="image file (PNG, TIFF, ...), volume (.npy, multi-page "
                     ".tif/.tiff: planes bottom to top) or skimage:gravel, skimage:coins "
                     "(scikit-image's example photographs)"),),
        params=(SegmentParams,), types={"threshold": _threshold},
        out="output grain map netCDF file",
    ),
    _Command(
        "voxelize", _cmd_voxelize,
        "label volume or synthetic CT scan of a packing (.npy or .tif)",
        "Render a packing's sample on voxels (lemsim.scan): its grains' labels, or a CT-like "
        "scan of them (gray levels, partial-volume blur, noise) for lemsim segment; grown "
        "particles give faceted grains. A 2D packing gives an image.",
        before=(_arg("packing", help="packing netCDF file (lemsim pack)"),),
        params=(ScanParams,), out="output volume: a .npy or .tif/.tiff file",
    ),
    _Command(
        "solve", _cmd_solve,
        "elastic equilibrium of a lattice in uniaxial tension or compression",
        "Unilateral contacts solved exactly, node stresses and inter-particle forces "
        "(docs/model.md §3-§6).",
        before=(_arg("lattice", help="lattice netCDF file (lemsim discretize)"),),
        params=(SolveParams,), out="output run netCDF file",
    ),
    _Command(
        "fracture", _cmd_fracture, "event-driven elastic-brittle fracture of a lattice",
        "Break the bonds one at a time at the load factor where each reaches its threshold "
        "(docs/model.md §3-§4): response curve, broken-bond log, strength.",
        before=(_arg("lattice", help="lattice netCDF file (lemsim discretize)"),),
        params=(SolveParams, FractureParams), out="output fracture netCDF file",
    ),
    _Command(
        "fracture-summary", _cmd_fracture_summary,
        "combine fracture runs into fracture_study.nc (strength over the grid)",
        before=(_arg("runs", nargs="+", help="fracture files (lemsim fracture)"),),
        out="output fracture study netCDF file",
    ),
    _Command(
        "dem", _cmd_dem, "cohesive discrete elements on the lattice's contact network",
        "Rigid bonded disks on exactly the pairs the lattice connects, loaded like the "
        "lattice (docs/model.md §7).",
        before=(
            _arg("packing", help="packing netCDF file the lattice was made from"),
            _arg("--lattice", required=True, help="lattice netCDF file of that packing"),
        ),
        params=(DemParams,), out="output dem netCDF file",
    ),
    _Command(
        "compare", _cmd_compare, "lattice against DEM contact forces: pdfs and KS distances",
        before=(
            _arg("run", help="run netCDF file (lemsim solve)"),
            _arg("dem", help="dem netCDF file (lemsim dem) of the same sample and loading"),
        ),
        out="output comparison netCDF file",
    ),
    _Command(
        "summarize", _cmd_summarize, "pdfs, moments and moduli of one run, for the study",
        before=(
            _arg("run", help="run netCDF file (lemsim solve)"),
            _arg("--sigma-yy-bins", nargs=3, type=float, default=[-2.0, 8.0, 100],
                 metavar=("LO", "HI", "N"),
                 help="bins of the axial stress over its mean, sigma_yy / sigma_bar "
                 "(3D: sigma_zz) (default: -2 8 100)"),
            _arg("--seed", type=int, default=None,
                 help="the sample's seed coordinate in the study (default: the run's "
                 "packing_seed; a grain map's is 0, so several scans need their own)"),
        ),
        out="output summary netCDF file",
    ),
    _Command(
        "aggregate", _cmd_aggregate, "combine run summaries and comparisons into study.nc",
        before=(
            _arg("summaries", nargs="+", help="summary files (lemsim summarize)"),
            _arg("--comparison", nargs="*", default=[],
                 help="force comparison files (lemsim compare)"),
        ),
        out="output study netCDF file",
    ),
    _Command(
        "convergence", _cmd_convergence,
        "collect runs at several resolutions into convergence.nc",
        "Observables against the nodes per diameter, with the last relative change and an "
        "extrapolated limit per series (lemsim.convergence).",
        before=(
            _arg("--summaries", nargs="*", default=[],
                 help="run summary files (lemsim summarize)"),
            _arg("--fracture", nargs="*", default=[], help="fracture run files (lemsim fracture)"),
            _arg("--comparison", nargs="*", default=[],
                 help="force comparison files (lemsim compare)"),
        ),
        out="output convergence netCDF file",
    ),
    _Command(
        "figure", _cmd_figure, "draw a figure",
        before=(
            _arg("kind", choices=_FIGURES,
                 help="phases: quick look at a lattice; forces: lattice against DEM; "
                 "fig1-fig6: the paper's figures from study.nc; cracks: crack map of a "
                 "fracture run; response: response curves of fracture runs; strength: "
                 "strength against rho_m and the interface threshold from "
                 "fracture_study.nc; convergence: one observable of convergence.nc against "
                 "the nodes per diameter; segmentation: a grain map's image with its grains "
                 "and a lattice's matrix; grains: grain-stress map of a run; pdfs: node and "
                 "grain stress pdfs of a study in both loadings; section: a 3D lattice's "
                 "phases or a 3D run's sigma_zz on its mid-plane in y; dimensions: a 2D and "
                 "a 3D study's widths, tails and moduli against rho_m"),
            _arg("file", nargs="+",
                 help="input netCDF file (a lattice for phases, a comparison for forces, "
                 "study.nc for fig1-fig6 and pdfs, a fracture run for cracks, fracture runs "
                 "for response, fracture_study.nc for strength, convergence.nc for "
                 "convergence, a grain map for segmentation, a run for grains, a 3D lattice "
                 "or run for section, a 2D then a 3D study.nc for dimensions)"),
            _arg("--lattice", help="lattice file drawn by segmentation (its matrix)"),
            _arg("--run", help="run file drawn by the maps (fig1, fig2, fig3)"),
            _arg("--observable",
                 help="the convergence.nc variable drawn by convergence (for example "
                 "effective_modulus, sigma_yy_tail, fracture_peak_stress, dem_ks_f_n)"),
            _arg("--out", required=True, nargs="+",
                 help="output images (.png, .pdf: one per format)"),
        ),
    ),
    _Command(
        "export", _cmd_export, "a lattice, run or fracture file as a mesh for ParaView",
        "The solid nodes as points and the bonds as line cells, with the phases, "
        "displacements, stress tensors, bond forces and broken bonds as point and cell "
        "data; the format from the extension of --out (.vtu: VTK; meshio's others).",
        before=(_arg("file", help="lattice, run or fracture netCDF file, 2D or 3D"),),
        out="output mesh file (.vtu for ParaView)",
    ),
    _Command(
        "info", _cmd_info, "provenance and parameters of a lemsim file",
        before=(_arg("file", help="any netCDF file written by lemsim"),),
    ),
)  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``lemsim`` command, one subparser per :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="lemsim",
        description="Lattice element method for cemented granular solids.",
    )
    parser.add_argument("--version", action="version", version=f"lemsim {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "-v", "--verbose", action="store_true", help="debug logging (default: progress lines)"
    )
    common.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        cmd = sub.add_parser(command.name, parents=[common], help=command.help,
                             description=command.description)  # fmt: skip
        for flags, kwargs in command.before:
            cmd.add_argument(*flags, **kwargs)
        for cls in command.params:
            _add_dataclass_options(cmd, cls, getattr(cls, "CHOICES", None), command.types)
        if command.out is not None:
            cmd.add_argument("--out", required=True, help=command.out)
        cmd.set_defaults(func=command.func)
    return parser


def _terminate(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``lemsim`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    # The level is lemsim's: -v must not turn on the libraries' own debug logs (numba's
    # compiler passes, matplotlib's font search).
    logging.basicConfig(level=logging.WARNING, format="%(message)s", stream=sys.stderr)
    log.setLevel(level)
    # A terminated run (Snakemake, a cluster scheduler) unwinds like an interrupt, so that
    # no temporary output file is left behind.
    signal.signal(signal.SIGTERM, _terminate)
    try:
        args.func(args)
    except (ValueError, OSError, PackingError, SolverError) as exc:
        print(f"lemsim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # numpy's allocation failures, PARDISO's and CHOLMOD's
        detail = str(exc) or "an allocation failed"
        print(f"lemsim {args.command}: error: out of memory: {detail}; "
              f"{resources.last_check()}", file=sys.stderr)  # fmt: skip
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
