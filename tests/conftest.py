import pytest
from snakerun import CI_CONFIG, snakemake

from lemsim.packing import make_packing
from lemsim.params import PackingParams


@pytest.fixture(scope="session")
def packing_500():
    """A 500-disk frictionless packing at the default low pressure."""
    return make_packing(PackingParams(n_particles=500, seed=7))


@pytest.fixture(scope="session")
def ci_grid(tmp_path_factory):
    """A directory where the reduced grid (config/ci.yaml) ran to the end, on 2 cores.

    Shared by the pipeline, report and cluster tests, which only read its results.
    """
    workdir = tmp_path_factory.mktemp("ci_grid")
    proc = snakemake(workdir, "-c2", "--configfile", str(CI_CONFIG))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return workdir
