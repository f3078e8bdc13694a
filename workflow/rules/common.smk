"""Grid, paths and config checks shared by the rules."""

from snakemake.exceptions import WorkflowError

from lemsim.params import LatticeParams, PackingParams

STUDIES = ("stress", "dem")


def fmt(value):
    """A grid value as it appears in file names: one spelling per value (0.1, never 0.10)."""
    return value if isinstance(value, str) else f"{value:g}"


def packing_params(n_particles, seed):
    """Validated packing parameters of one sample, from the config."""
    keys = ("diameter_ratio", "pressure", "contact_stiffness", "friction", "force_tolerance", "max_steps")
    given = {k: config["packing"][k] for k in keys if k in config["packing"]}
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


def packing_files():
    """Every packing the config asks for."""
    files = []
    for study in STUDIES:
        sample = config["packing"]["samples"][study]
        files += expand(
            "results/packings/n{n}_s{seed}.nc", n=sample["n_particles"], seed=sample["seeds"]
        )
    return sorted(set(files))


def lattice_files(pattern="results/lattices/n{n}_s{seed}/nd{nd}_rho_m{rho}.nc"):
    """Every lattice (or, with another pattern, every per-lattice output) of the grid."""
    files = []
    for study in STUDIES:
        sample = config["packing"]["samples"][study]
        grid = config["lattice"][study]
        files += expand(
            pattern,
            n=sample["n_particles"],
            seed=sample["seeds"],
            nd=grid["nodes_per_diameter"],
            rho=[fmt(r) for r in grid["rho_m"]],
        )
    return sorted(set(files))


check_config()
