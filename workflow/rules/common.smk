"""Grid, paths and config checks shared by the rules."""

from snakemake.exceptions import WorkflowError

from lemsim.params import PackingParams


def packing_params(n_particles, seed):
    """Validated packing parameters of one sample, from the config."""
    keys = ("diameter_ratio", "pressure", "contact_stiffness", "friction", "force_tolerance", "max_steps")
    given = {k: config["packing"][k] for k in keys if k in config["packing"]}
    return PackingParams(n_particles=int(n_particles), seed=int(seed), **given)


def check_config():
    """Stop before any job if the config values make no valid parameter set."""
    for study, sample in config["packing"]["samples"].items():
        for seed in sample["seeds"]:
            try:
                packing_params(sample["n_particles"], seed)
            except ValueError as exc:
                raise WorkflowError(f"config packing.samples.{study}: {exc}") from None


def packing_files():
    """Every packing the config asks for."""
    files = []
    for sample in config["packing"]["samples"].values():
        files += expand(
            "results/packings/n{n}_s{seed}.nc", n=sample["n_particles"], seed=sample["seeds"]
        )
    return sorted(set(files))


check_config()
