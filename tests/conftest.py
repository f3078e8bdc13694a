import shutil

import pytest
from filelock import FileLock
from snakerun import CI_CONFIG, snakemake, unavailable

from lemsim.packing import make_packing
from lemsim.params import PackingParams

#: The tests that take longest, each group run on one xdist worker (``--dist loadgroup``,
#: pyproject.toml) and handed out first: the shared CI grid's readers, then the cluster
#: and kill-and-resume runs, which ask for the grid only once their own runs are done, so
#: that the other worker builds it meanwhile.
FIRST = ("ci_grid", "cluster")
_GROUP = pytest.StashKey[str | None]()


def pytest_collection_modifyitems(items):
    """Group the CI grid's readers on one worker and hand out the long groups first.

    xdist gives each worker its first two work units in collection order and the rest as
    workers free up, so putting the long units first keeps the two workers busy to the end.
    """
    for item in items:
        named = {m.kwargs.get("name", m.args[0] if m.args else None)
                 for m in item.iter_markers("xdist_group")}  # fmt: skip
        if not named and "ci_grid" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("ci_grid"))
            named = {"ci_grid"}
        item.stash[_GROUP] = next(iter(named), None)
    rank = {name: k for k, name in enumerate(FIRST)}
    items.sort(key=lambda item: rank.get(item.stash[_GROUP], len(FIRST)))


@pytest.fixture(scope="session")
def packing_500():
    """A 500-disk frictionless packing at the default low pressure."""
    return make_packing(PackingParams(n_particles=500, seed=7))


@pytest.fixture(scope="session")
def ci_grid(tmp_path_factory, worker_id):
    """A directory where the reduced grid (config/ci.yaml) ran to the end, on 2 cores.

    Shared by the pipeline, report and cluster tests, which only read its results. Under
    xdist it is built once for all workers, in their common temporary directory, by the
    first worker that asks (the others wait on a lock); a failed build fails every asker
    with its log.
    """
    if worker_id == "master":
        workdir = tmp_path_factory.mktemp("ci_grid")
        proc = snakemake(workdir, "-c2", "--configfile", str(CI_CONFIG))
        assert proc.returncode == 0, proc.stderr[-3000:]
        return workdir
    shared = tmp_path_factory.getbasetemp().parent
    workdir, done, failed = shared / "ci_grid", shared / "ci_grid.done", shared / "ci_grid.failed"
    with FileLock(str(shared / "ci_grid.lock")):
        if not done.exists() and not failed.exists():
            workdir.mkdir()
            proc = snakemake(workdir, "-c2", "--configfile", str(CI_CONFIG))
            (done if proc.returncode == 0 else failed).write_text(proc.stderr[-3000:])
    assert not failed.exists(), failed.read_text()
    return workdir


#: Chromium flags for a root, offline, headless machine (no sandbox, no background traffic).
CHROMIUM_FLAGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip


@pytest.fixture(scope="session")
def browser():
    """Headless Chromium (Debian's) driven by playwright: the report and the docs site."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        unavailable("no chromium on this machine (Debian package chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        unavailable("playwright is not installed (the test extra)")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_FLAGS)
        yield b
        b.close()
