import pytest

from lemsim.packing import make_packing
from lemsim.params import PackingParams


@pytest.fixture(scope="session")
def packing_500():
    """A 500-disk frictionless packing at the default low pressure."""
    return make_packing(PackingParams(n_particles=500, seed=7))
