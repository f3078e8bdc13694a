"""Grid, paths and config checks shared by the rules."""

import dataclasses
import itertools

from snakemake.exceptions import WorkflowError

from lemsim.params import (
    DemParams,
    FractureParams,
    LatticeParams,
    PackingParams,
    ScanParams,
    SegmentParams,
    SolveParams,
)

STUDIES = ("stress", "dem", "fracture")


def fmt(value):
    """A grid value as it appears in file names: one spelling per value (0.1, never 0.10)."""
    return value if isinstance(value, str) else f"{value:g}"


def packing_params(n_particles, seed):
    """Validated packing parameters of one sample, from the config."""
    given = {k: config["packing"][k] for k in PACK_KEYS if k in config["packing"]}
    return PackingParams(n_particles=int(n_particles), seed=int(seed), **given)


def check_config():
    """Stop before any job if the config values make no valid parameter set."""
    for study in STUDIES:
        sample = config["packing"]["samples"][study]
        for seed in sample["seeds"]:
            try:
                packing_params(sample["n_particles"], seed)
            except ValueError as exc:
                raise WorkflowError(f"config packing.samples.{study}: {exc}") from None
        grid = config["lattice"][study]
        for rho_m in grid["rho_m"]:
            try:
                LatticeParams(nodes_per_diameter=grid["nodes_per_diameter"], rho_m=rho_m)
            except ValueError as exc:
                raise WorkflowError(f"config lattice.{study}: {exc}") from None
        kps = (config["solve"][study]["kp_over_km"] if study != "fracture"
               else [config["fracture"]["kp_over_km"]])  # fmt: skip
        for kp in kps:
            for loading in config["solve"]["loadings"]:
                try:
                    solve_params(loading, kp)
                except ValueError as exc:
                    raise WorkflowError(f"config solve: {exc}") from None
    for pm in config["fracture"]["tension_pm"]:
        try:
            fracture_params(pm)
        except ValueError as exc:
            raise WorkflowError(f"config fracture: {exc}") from None
    bins = config["study"]["sigma_yy_bins"]
    if not bins["hi"] > bins["lo"]:
        raise WorkflowError(f"config study.sigma_yy_bins: expected lo < hi, got {bins}")
    for loading in config["solve"]["loadings"]:
        try:
            dem_params(loading)
        except ValueError as exc:
            raise WorkflowError(f"config dem: {exc}") from None


SOLVE_KEYS = (
    "strain", "contact_law", "platens", "solver", "tolerance", "regularization", "k_pm", "k_pp",
)
DEM_KEYS = (
    "k_n", "k_t", "friction", "cohesion", "tensile_strength", "method", "force_tolerance",
    "max_steps", "increments",
)


def dem_params(loading):
    """Validated DEM parameters of one run, from the config (strain and platens: solve's)."""
    given = {k: config["dem"][k] for k in DEM_KEYS if config["dem"].get(k) is not None}
    for k in ("strain", "platens"):
        if config["solve"].get(k) is not None:
            given[k] = config["solve"][k]
    return DemParams(loading=loading, **given)


def options(values):
    """Settings as lemsim options: ``--key-name value`` for each (None left out: the CLI's
    default). Every rule's options from the config go through it."""
    return " ".join(f"--{k.replace('_', '-')} {v}" for k, v in values.items() if v is not None)


PACK_KEYS = ("diameter_ratio", "pressure", "contact_stiffness", "friction", "force_tolerance",
             "max_steps")  # fmt: skip


def pack_options(wildcards):
    """The config's packing settings as lemsim pack options (size and seed: wildcards)."""
    return options({k: config["packing"].get(k) for k in PACK_KEYS})


def dem_options(wildcards):
    """The config's DEM settings as lemsim dem options."""
    values = dataclasses.asdict(dem_params(wildcards.loading))
    return options({k: v for k, v in values.items() if k != "loading"})


def solve_params(loading, kp_over_km):
    """Validated solve parameters of one run, from the config."""
    given = {k: config["solve"][k] for k in SOLVE_KEYS if config["solve"].get(k) is not None}
    return SolveParams(loading=loading, kp_over_km=float(kp_over_km), **given)


def solve_options(wildcards):
    """The config's solve settings as lemsim solve options (the grid values are wildcards)."""
    return options({k: config["solve"].get(k) for k in SOLVE_KEYS})


FRACTURE_KEYS = tuple(
    f.name for f in dataclasses.fields(FractureParams) if f.name != "tension_pm"
)


def fracture_params(tension_pm, **override):
    """Validated fracture parameters of one run, from the config (``override`` replaces
    config values)."""
    given = {k: config["fracture"][k] for k in FRACTURE_KEYS if k in config["fracture"]}
    return FractureParams(tension_pm=float(tension_pm), **{**given, **override})


def fracture_option_string(wildcards, override):
    """The config's fracture and solve settings as lemsim fracture options, the values in
    the dict ``override`` replacing the config's."""
    values = {k: config["fracture"][k] for k in FRACTURE_KEYS if k in config["fracture"]}
    values.update(override)
    return f"{solve_options(wildcards)} {options(values)}"


def fracture_options(wildcards):
    """The config's fracture and solve settings as lemsim fracture options (a params
    function: Snakemake passes what its signature names, so it names only wildcards)."""
    return fracture_option_string(wildcards, {})


def convergence_laws():
    """The (critical distance, teeth) pairs of the convergence study's fracture part (its
    list laws; each value, and the list, defaulting to the fracture section's)."""
    part = config.get("convergence", {}).get("fracture", {})
    own = (config["fracture"].get("critical_distance", 0.0), config["fracture"].get("teeth", 1))
    return [(law.get("critical_distance", own[0]), law.get("teeth", own[1]))
            for law in part.get("laws", [{}])]  # fmt: skip


def convergence_fracture_options(wildcards):
    """lemsim fracture options of a convergence run: its critical distance and teeth from
    the path."""
    return fracture_option_string(wildcards, {"critical_distance": wildcards.cd,
                                              "teeth": wildcards.teeth})  # fmt: skip


def grid_files(pattern, *studies, seeds=None):
    """``pattern`` over the grid of the config's ``studies`` (stress, dem, fracture), sorted.

    Each study's samples (n, seed: ``seeds`` replaces the config's) and lattices (nd, rho),
    and its runs: loading and kp (the fracture study's own loadings and k_p / k_m, and its
    interface thresholds pm). Wildcards the pattern does not name are left out.
    """
    files = set()
    for study in studies:
        sample = config["packing"]["samples"][study]
        lattice = config["lattice"][study]
        values = dict(
            n=sample["n_particles"],
            seed=sample["seeds"] if seeds is None else seeds,
            nd=lattice["nodes_per_diameter"],
            rho=[fmt(r) for r in lattice["rho_m"]],
        )
        if study == "fracture":
            frac = config["fracture"]
            values.update(loading=frac["loadings"], kp=fmt(frac["kp_over_km"]),
                          pm=[fmt(p) for p in frac["tension_pm"]])  # fmt: skip
        else:
            values.update(loading=config["solve"]["loadings"],
                          kp=[fmt(k) for k in config["solve"][study]["kp_over_km"]])  # fmt: skip
        files.update(expand(pattern, **values))
    return sorted(files)


def fracture_outputs():
    """Every fracture run, crack map, the fracture study and its two figures."""
    return [
        *grid_files(FRACTURE_RUN, "fracture"),
        *grid_files(CRACK_MAP, "fracture"),
        "results/fracture_study.nc",
        *[f"results/figures/{f}.{e}" for f in ("strength", "response") for e in ("png", "pdf")],
    ]


FRACTURE_RUN = "results/fracture/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_pm{pm}.nc"
CRACK_MAP = "results/figures/cracks/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_pm{pm}.png"


PACKING = "results/packings/n{n}_s{seed}.nc"
LATTICE = "results/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc"
PHASES = "results/figures/phases/n{n}_s{seed}/nd{nd}_rho_m{rho}.png"
RUN = "results/runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
SUMMARY = "results/summaries/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
COMPARISON = "results/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_comparison.nc"
FORCES = "results/figures/forces/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.png"


def map_run():
    """The run the maps draw: first seed, thinnest bridges, compression, k_p/k_m = 25."""
    sample = config["packing"]["samples"]["stress"]
    grid = config["lattice"]["stress"]
    rhos = sorted(grid["rho_m"], key=lambda r: float("inf") if r == "max" else float(r))
    kps = config["solve"]["stress"]["kp_over_km"]
    kp = 25 if 25 in kps else max(kps)
    loading = "compression" if "compression" in config["solve"]["loadings"] else "tension"
    return (
        f"results/runs/n{sample['n_particles']}_s{sample['seeds'][0]}/"
        f"nd{grid['nodes_per_diameter']}_rho_m{fmt(rhos[0])}/{loading}_kp{fmt(kp)}.nc"
    )


def sigma_bins_option(wildcards):
    """The config's sigma_yy bins as the summarize option's three values."""
    return "{lo} {hi} {count}".format(**config["study"]["sigma_yy_bins"])


def convergence_files(kind):
    """The convergence study's inputs of results/convergence.nc: run summaries ("stress"),
    fracture runs ("fracture") or force comparisons ("dem"), every contact_gap x resolution."""
    conv = config.get("convergence")
    if not conv or kind not in conv:
        return []
    part = conv[kind]
    grid = dict(
        gap=[fmt(g) for g in conv["contact_gap"]],
        n=part["n_particles"],
        seed=part["seeds"],
        nd=part["nodes_per_diameter"],
        rho=[fmt(r) for r in part["rho_m"]],
        loading=part.get("loadings", conv["loadings"]),
    )
    kps = part["kp_over_km"] if isinstance(part["kp_over_km"], list) else [part["kp_over_km"]]
    kps = [fmt(k) for k in kps]
    if kind == "fracture":
        laws = [f"l{fmt(cd)}_t{teeth}" for cd, teeth in convergence_laws()]
        return sorted(expand("results/convergence/g{gap}/fracture/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_pm{pm}_{law}.nc",
                             kp=kps, pm=[fmt(p) for p in part["tension_pm"]], law=laws,
                             **grid))  # fmt: skip
    if kind == "dem":
        return sorted(expand("results/convergence/g{gap}/dem/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_comparison.nc",
                             kp=kps, **grid))  # fmt: skip
    return sorted(expand("results/convergence/g{gap}/summaries/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc",
                         kp=kps, **grid))  # fmt: skip


#: lemsim.convergence.OBSERVABLES, the figures drawn per part of the study; a copy, checked
#: by tests/test_pipeline.py, since importing it (xarray) adds 0.5 s to every plan.
CONVERGENCE_OBSERVABLES = {
    "stress": ("effective_modulus", "sigma_yy_width", "sigma_yy_tail"),
    "fracture": ("fracture_peak_stress", "fracture_peak_strain", "fracture_n_events",
                 "fracture_broken_fraction", "fracture_debonded_grains"),
    "dem": ("dem_ks_f_n", "dem_ks_f_t", "dem_ks_f_t_over_f_n", "dem_tail_beta",
            "dem_tension_fraction"),
}


def convergence_outputs():
    """results/convergence.nc and its figures (nothing without a convergence section)."""
    conv = config.get("convergence")
    if not conv:
        return []
    names = [o for part, obs in CONVERGENCE_OBSERVABLES.items() if part in conv for o in obs]
    return ["results/convergence.nc", *[f"results/figures/convergence/{o}.{e}" for o in names
                                        for e in ("png", "pdf")]]  # fmt: skip


def check_convergence():
    """Stop before any job if the convergence section makes no valid parameter set."""
    conv = config.get("convergence")
    if not conv:
        return
    for part in ("stress", "fracture", "dem"):
        if part not in conv:
            continue
        grid = conv[part]
        for seed in grid["seeds"]:
            try:
                packing_params(grid["n_particles"], seed)
            except ValueError as exc:
                raise WorkflowError(f"config convergence.{part}: {exc}") from None
        for nd, rho, gap in itertools.product(grid["nodes_per_diameter"], grid["rho_m"],
                                              conv["contact_gap"]):  # fmt: skip
            try:
                LatticeParams(nodes_per_diameter=nd, rho_m=rho, contact_gap=float(gap))
            except ValueError as exc:
                raise WorkflowError(f"config convergence.{part}: {exc}") from None
        if part == "fracture":
            laws = convergence_laws()
            if len(set(laws)) < len(laws):
                raise WorkflowError(f"config convergence.fracture.laws: expected distinct "
                                    f"(critical_distance, teeth) pairs, got {laws}")  # fmt: skip
            for pm, (cd, teeth) in itertools.product(grid["tension_pm"], laws):
                try:
                    fracture_params(pm, critical_distance=float(cd), teeth=teeth)
                except ValueError as exc:
                    raise WorkflowError(f"config convergence.fracture: {exc}") from None


def paper_outputs():
    """Every output of the paper's grid and the fracture study (all but the convergence)."""
    return [
        *grid_files(PACKING, *STUDIES),
        *grid_files(LATTICE, *STUDIES),
        *grid_files(PHASES, *STUDIES),
        *grid_files(RUN, "stress", "dem"),
        *grid_files(COMPARISON, "dem"),
        *grid_files(FORCES, "dem"),
        "results/study.nc",
        *figure_files(),
        "results/figures/grains.png",
        *fracture_outputs(),
    ]


FIGS = ("fig1", "fig2", "fig3", "fig4", "fig5", "fig6")


def figure_files():
    """The six paper figures, PNG and PDF."""
    return [f"results/figures/{fig}.{ext}" for fig in FIGS for ext in ("png", "pdf")]


# --- the gravel photograph (config/gravel.yaml, workflow/rules/gravel.smk) ---------------

GRAVEL_LATTICE = "results/gravel/lattices/nd{nd}_rho_m{rho}.nc"
GRAVEL_RUN = "results/gravel/runs/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
GRAVEL_SUMMARY = "results/gravel/summaries/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
GRAVEL_FRACTURE_LATTICE = "results/gravel/fracture/lattice_nd{nd}_rho_m{rho}.nc"
GRAVEL_FRACTURE = "results/gravel/fracture/nd{nd}_rho_m{rho}/{loading}_kp{kp}_pm{pm}.nc"


def gravel_section(part):
    """One part of the config's gravel section (config/gravel.yaml)."""
    if "gravel" not in config:
        raise WorkflowError("config: no 'gravel' section (config/gravel.yaml, loaded by the "
                            "Snakefile when no --configfile is given; add it to yours)")
    return config["gravel"][part]


def gravel_segment_options(wildcards):
    """lemsim segment options of the gravel section."""
    return options(gravel_section("segment"))


def gravel_lattice_options(wildcards):
    """lemsim discretize options of the gravel stress lattices."""
    lat = gravel_section("lattice")
    return options({k: lat.get(k) for k in ("contact_gap", "width", "height")})


def gravel_fracture_lattice_options(wildcards):
    """lemsim discretize options of the gravel fracture lattice (its corner)."""
    frac = gravel_section("fracture")
    gap = gravel_section("lattice").get("contact_gap")
    return options({"contact_gap": gap, "width": frac.get("width"),
                           "height": frac.get("height")})


def gravel_fracture_options(wildcards):
    """lemsim fracture options: the fracture and solve sections', the gravel overrides."""
    frac = gravel_section("fracture")
    return fracture_option_string(wildcards, {k: frac[k] for k in
                                              ("stop_fraction", "critical_distance") if k in frac})


def gravel_runs(pattern):
    """``pattern`` over the gravel stress runs (every rho_m, both loadings)."""
    lat = gravel_section("lattice")
    return expand(pattern, nd=lat["nodes_per_diameter"], rho=[fmt(r) for r in lat["rho_m"]],
                  loading=["tension", "compression"], kp=fmt(gravel_section("solve")["kp_over_km"]))


def gravel_map(pattern, loading):
    """``pattern`` for the map run (rho_m_map) of ``loading``."""
    lat = gravel_section("lattice")
    return pattern.format(nd=lat["nodes_per_diameter"], rho=fmt(lat["rho_m_map"]),
                          loading=loading, kp=fmt(gravel_section("solve")["kp_over_km"]))


def gravel_fracture_run(wildcards):
    """The fracture run of the loading in the wildcards (a crack map's input)."""
    frac = gravel_section("fracture")
    return GRAVEL_FRACTURE.format(nd=frac["nodes_per_diameter"], rho=fmt(frac["rho_m"]),
                                  loading=wildcards.loading, pm=fmt(frac["tension_pm"]),
                                  kp=fmt(gravel_section("solve")["kp_over_km"]))


def gravel_outputs():
    """The gravel target's files; none when the config has no gravel section."""
    if "gravel" not in config:
        return []
    return [
        "results/gravel/study.nc",
        "results/gravel/figures/segmentation.png",
        "results/gravel/figures/pdfs.png",
        *expand("results/gravel/figures/{kind}_{loading}.png", kind=["stress", "grains", "cracks"],
                loading=["tension", "compression"]),
    ]


# --- the 3D study (config/3d.yaml, workflow/rules/spheres.smk) ---------------------------

SPHERE_PACKING = "results/3d/packings/n{n}_s{seed}.nc"
SPHERE_LATTICE = "results/3d/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc"
SPHERE_RUN = "results/3d/runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
SPHERE_SUMMARY = "results/3d/summaries/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
#: The 3D ladder's observables: the stress part's, on the z axis.
SPHERE_OBSERVABLES = tuple(o.replace("_yy", "_zz") for o in CONVERGENCE_OBSERVABLES["stress"])


def spheres_section(key):
    """One entry of the config's spheres section (config/3d.yaml)."""
    if "spheres" not in config:
        raise WorkflowError("config: no 'spheres' section (config/3d.yaml, loaded by the "
                            "Snakefile when no --configfile is given; add it to yours)")
    return config["spheres"][key]


def sphere_pack_options(wildcards):
    """lemsim pack options of a sphere packing: the packing section's, in 3D."""
    return f"{pack_options(wildcards)} --dimension 3"


def sphere_files(pattern, ladder=False):
    """``pattern`` over the 3D grid, or over its ladder (``ladder``), sorted."""
    sp = spheres_section("ladder") if ladder else config["spheres"]
    return sorted(set(expand(pattern, n=config["spheres"]["n_particles"], seed=sp["seeds"],
                             nd=sp["nodes_per_diameter"], rho=[fmt(r) for r in sp["rho_m"]],
                             loading=config["solve"]["loadings"],
                             kp=[fmt(k) for k in sp["kp_over_km"]])))  # fmt: skip


def sphere_map_run():
    """The run the section figure draws: first seed, thinnest bridges, compression, k_p/k_m =
    25 (or the largest)."""
    sp = config["spheres"]
    rho = min(sp["rho_m"], key=lambda r: float("inf") if r == "max" else float(r))
    kp = 25 if 25 in sp["kp_over_km"] else max(sp["kp_over_km"])
    loading = "compression" if "compression" in config["solve"]["loadings"] else "tension"
    return SPHERE_RUN.format(n=sp["n_particles"], seed=sp["seeds"][0],
                             nd=sp["nodes_per_diameter"], rho=fmt(rho), loading=loading,
                             kp=fmt(kp))  # fmt: skip


def spheres_outputs():
    """The 3D target's files; none when the config has no spheres section."""
    if "spheres" not in config:
        return []
    figs = [f"results/3d/figures/{f}.{e}" for f in ("section", "fig4", "fig5")
            for e in ("png", "pdf")]  # fmt: skip
    ladder = [f"results/3d/figures/convergence/{o}.{e}" for o in SPHERE_OBSERVABLES
              for e in ("png", "pdf")]  # fmt: skip
    return ["results/3d/study.nc", "results/3d/convergence.nc", *figs, *ladder]


SPHERE_FRACTURE = "results/3d/fracture/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_pm{pm}.nc"
SPHERE_CRACK_MAP = ("results/3d/figures/cracks/n{n}_s{seed}/nd{nd}_rho_m{rho}/"
                    "{loading}_kp{kp}_pm{pm}.png")
#: The 3D fracture ladder's observables, as the 2D convergence file names them.
SPHERE_FRACTURE_OBSERVABLES = ("fracture_peak_stress", "fracture_peak_strain",
                               "fracture_broken_fraction")


def fracture_ladder_rungs(loading):
    """The 3D fracture ladder's resolutions in ``loading``: its list, or the loading's entry
    where the config gives one list per loading."""
    rungs = spheres_section("fracture")["ladder"]["nodes_per_diameter"]
    return rungs[loading] if isinstance(rungs, dict) else rungs


def sphere_fracture_files(pattern, ladder=False, first_seed=False):
    """``pattern`` over the 3D fracture grid, or its ladder (``ladder``: each loading at its
    rungs), or the grid's first seed (``first_seed``), in the fracture section's loadings and
    k_p / k_m, sorted."""
    fr = spheres_section("fracture")
    part = fr["ladder"] if ladder else fr
    seeds = part["seeds"][:1] if first_seed else part["seeds"]
    files = set()
    for loading in config["fracture"]["loadings"]:
        nds = fracture_ladder_rungs(loading) if ladder else part["nodes_per_diameter"]
        files.update(expand(pattern, n=fr["n_particles"], seed=seeds, nd=nds,
                            rho=[fmt(r) for r in part["rho_m"]], loading=loading,
                            kp=fmt(config["fracture"]["kp_over_km"]),
                            pm=[fmt(p) for p in part["tension_pm"]]))  # fmt: skip
    return sorted(files)


def fracture3d_outputs():
    """The 3D fracture target's files; none without a spheres.fracture section."""
    if "fracture" not in config.get("spheres", {}):
        return []
    figs = [f"results/3d/figures/{f}.{e}" for f in ("strength", "response")
            for e in ("png", "pdf")]  # fmt: skip
    ladder = [f"results/3d/figures/fracture_convergence/{o}.{e}"
              for o in SPHERE_FRACTURE_OBSERVABLES for e in ("png", "pdf")]  # fmt: skip
    cracks = sphere_fracture_files(SPHERE_CRACK_MAP, first_seed=True)
    return ["results/3d/fracture_study.nc", "results/3d/fracture_convergence.nc", *figs,
            *ladder, *cracks]


def dimensions_outputs():
    """The 2D-against-3D figure (needs both studies); none without a spheres section."""
    if "spheres" not in config:
        return []
    return [f"results/figures/dimensions.{e}" for e in ("png", "pdf")]


def check_spheres():
    """Stop before any job if the spheres section makes no valid parameter set."""
    if "spheres" not in config:
        return
    sp = config["spheres"]
    for seed in {*sp["seeds"], *sp["ladder"]["seeds"]}:
        try:
            dataclasses.replace(packing_params(sp["n_particles"], seed), dimension=3)
        except ValueError as exc:
            raise WorkflowError(f"config spheres (with the packing section): {exc}") from None
    nds = [sp["nodes_per_diameter"], *sp["ladder"]["nodes_per_diameter"]]
    for nd, rho in itertools.product(nds, [*sp["rho_m"], *sp["ladder"]["rho_m"]]):
        try:
            LatticeParams(nodes_per_diameter=nd, rho_m=rho, contact_gap=float(sp["contact_gap"]))
        except ValueError as exc:
            raise WorkflowError(f"config spheres: {exc}") from None
    ladder = sp["ladder"]["nodes_per_diameter"]
    if ladder != sorted(ladder):
        raise WorkflowError(f"config spheres.ladder.nodes_per_diameter: expected increasing "
                            f"values, got {ladder}")  # fmt: skip
    fr = sp.get("fracture")
    if fr is None:
        return
    given = fr["ladder"]["nodes_per_diameter"]
    for loading in config["fracture"]["loadings"]:
        where = "spheres.fracture.ladder.nodes_per_diameter"
        if isinstance(given, dict):
            where = f"{where}.{loading}"
            if loading not in given:
                raise WorkflowError(f"config {where}: expected the rungs of every loading of "
                                    f"the fracture section, {config['fracture']['loadings']}, "
                                    f"got {sorted(given)}")  # fmt: skip
        rungs = fracture_ladder_rungs(loading)
        if rungs != sorted(rungs) or fr["nodes_per_diameter"] not in rungs:
            raise WorkflowError(f"config {where}: expected increasing values holding the "
                                f"grid's {fr['nodes_per_diameter']}, got {rungs}")  # fmt: skip
    rungs = sorted({nd for loading in config["fracture"]["loadings"]
                    for nd in fracture_ladder_rungs(loading)})  # fmt: skip
    for seed in {*fr["seeds"], *fr["ladder"]["seeds"]}:
        try:
            dataclasses.replace(packing_params(fr["n_particles"], seed), dimension=3)
        except ValueError as exc:
            raise WorkflowError(f"config spheres.fracture: {exc}") from None
    for nd, rho in itertools.product(rungs, [*fr["rho_m"], *fr["ladder"]["rho_m"]]):
        try:
            LatticeParams(nodes_per_diameter=nd, rho_m=rho, contact_gap=float(sp["contact_gap"]))
        except ValueError as exc:
            raise WorkflowError(f"config spheres.fracture: {exc}") from None


# --- a CT volume (config/ct.yaml, workflow/rules/ct.smk) ---------------------------------

CT_PACKING = SPHERE_PACKING
CT_SCAN = "results/ct/scans/n{n}_s{seed}.tif"
CT_GRAINS = "results/ct/grains/n{n}_s{seed}.nc"
CT_LATTICE = "results/ct/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc"
CT_RUN = "results/ct/runs/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
CT_SUMMARY = "results/ct/summaries/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}.nc"
CT_FRACTURE_LATTICE = "results/ct/fracture/n{n}_s{seed}/lattice_nd{nd}_rho_m{rho}.nc"
CT_FRACTURE = "results/ct/fracture/n{n}_s{seed}/nd{nd}_rho_m{rho}/{loading}_kp{kp}_pm{pm}.nc"


def ct_section(key):
    """One entry of the config's ct section (config/ct.yaml)."""
    if "ct" not in config:
        raise WorkflowError("config: no 'ct' section (config/ct.yaml, loaded by the "
                            "Snakefile when no --configfile is given; add it to yours)")
    return config["ct"][key]


def ct_lattice_options(wildcards):
    """lemsim discretize options of the scans' lattices."""
    return options({"contact_gap": ct_section("lattice").get("contact_gap")})


def ct_files(pattern):
    """``pattern`` over the scans' runs (every seed and rho_m, the solve section's loadings)."""
    lat = ct_section("lattice")
    return sorted(expand(pattern, n=ct_section("n_particles"), seed=ct_section("seeds"),
                         nd=lat["nodes_per_diameter"], rho=[fmt(r) for r in lat["rho_m"]],
                         loading=config["solve"]["loadings"],
                         kp=fmt(ct_section("solve")["kp_over_km"])))  # fmt: skip


def ct_map(pattern, loading="compression"):
    """``pattern`` for the figures' sample: the first seed at rho_m_map, in ``loading``."""
    lat = ct_section("lattice")
    return pattern.format(n=ct_section("n_particles"), seed=ct_section("seeds")[0],
                          nd=lat["nodes_per_diameter"], rho=fmt(lat["rho_m_map"]),
                          loading=loading, kp=fmt(ct_section("solve")["kp_over_km"]))  # fmt: skip


def ct_fracture_files(pattern, loading=None, seed=None):
    """``pattern`` over the scans' fracture runs (their seeds, the fracture section's
    loadings), or for one ``loading`` and ``seed``; none without a ct fracture part."""
    frac = config.get("ct", {}).get("fracture")
    if frac is None:
        return []
    return sorted(expand(pattern, n=ct_section("n_particles"),
                         seed=frac["seeds"] if seed is None else [seed],
                         nd=frac["nodes_per_diameter"], rho=fmt(frac["rho_m"]),
                         loading=config["fracture"]["loadings"] if loading is None else [loading],
                         kp=fmt(config["fracture"]["kp_over_km"]),
                         pm=fmt(frac["tension_pm"])))  # fmt: skip


def ct_fracture_run(wildcards):
    """The first fractured scan's run in the wildcards' loading (a crack map's input)."""
    seed = ct_section("fracture")["seeds"][0]
    return ct_fracture_files(CT_FRACTURE, wildcards.loading, seed)[0]


def ct_outputs():
    """The CT target's files; none when the config has no ct section."""
    if "ct" not in config:
        return []
    sections = [f"results/ct/figures/section_{loading}.{e}"
                for loading in config["solve"]["loadings"] for e in ("png", "pdf")]  # fmt: skip
    cracks = []
    if "fracture" in config["ct"]:
        cracks = [f"results/ct/figures/cracks_{loading}.png"
                  for loading in config["fracture"]["loadings"]]  # fmt: skip
    return ["results/ct/study.nc", "results/ct/figures/segmentation.png",
            "results/ct/figures/pdfs.png", *sections, *ct_fracture_files(CT_FRACTURE), *cracks]


def check_ct():
    """Stop before any job if the ct section makes no valid parameter set."""
    if "ct" not in config:
        return
    ct = config["ct"]
    try:
        for seed in ct["seeds"]:
            dataclasses.replace(packing_params(ct["n_particles"], seed), dimension=3)
        ScanParams(**ct["voxelize"])
        SegmentParams(**ct["segment"])
        lat = ct["lattice"]
        for rho in lat["rho_m"]:
            LatticeParams(nodes_per_diameter=lat["nodes_per_diameter"], rho_m=rho,
                          contact_gap=float(lat.get("contact_gap", 0.0)))  # fmt: skip
    except ValueError as exc:
        raise WorkflowError(f"config ct: {exc}") from None
    if lat["rho_m_map"] not in lat["rho_m"]:
        raise WorkflowError(f"config ct.lattice.rho_m_map: expected one of rho_m "
                            f"{lat['rho_m']}, got {lat['rho_m_map']}")  # fmt: skip
    frac = ct.get("fracture")
    if frac is not None:
        unknown = sorted(set(frac["seeds"]) - set(ct["seeds"]))
        if unknown:
            raise WorkflowError(f"config ct.fracture.seeds: expected seeds of ct.seeds "
                                f"{ct['seeds']}, got {unknown}")  # fmt: skip
        try:
            LatticeParams(nodes_per_diameter=frac["nodes_per_diameter"], rho_m=frac["rho_m"],
                          contact_gap=float(lat.get("contact_gap", 0.0)))  # fmt: skip
        except ValueError as exc:
            raise WorkflowError(f"config ct.fracture: {exc}") from None


check_config()
check_convergence()
check_spheres()
check_ct()
