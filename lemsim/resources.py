"""Memory estimates made before any large allocation, and the guard that refuses a run.

Every command whose memory grows with a size the user chooses (the nodes per diameter and
the sample rectangle of a lattice, the particle count of a packing, the dofs of a solve and
of a fracture run, the nodes of a map figure, the size of an input file) estimates its peak
first and stops with a one-line :class:`ResourceError` when the estimate exceeds the memory
available, before allocating anything in proportion to that size.

The estimates are affine in the size, with the costs measured by
``benchmarks/bench_memory.py`` (peak resident memory above that of a process that only
imports the CLI; docs/benchmarks.md, "Memory guard"): they exceed the measured peaks by
1-40 % (2x for the small fixed cost of a packing).

The memory available is the smallest of the kernel's ``MemAvailable``, the cgroup limit of
the process (a container, a SLURM job) less its usage, the address-space limit
(``RLIMIT_AS``: ``ulimit -v``, SGE's ``h_vmem``, some SLURM sites) less the address space the
process maps already and :data:`ADDRESS_SPACE_RESERVE`, and ``LEMSIM_MEMORY_LIMIT`` (bytes,
or a number with a ``K``, ``M``, ``G`` or ``T`` suffix, powers of 1024) when set. Where none
can be read (not Linux, no override) the guard lets everything through.

A step that runs out of memory all the same (another process took it meanwhile, or the
estimate fell short) ends with a one-line message that says memory, beside the last
estimate the guard made and what was available then (:func:`last_check`).
"""

from __future__ import annotations

import os
from pathlib import Path

#: Peak bytes per lattice node of ``lemsim discretize`` (measured: 380-450).
LATTICE_BYTES_PER_NODE = 500
#: Segmentation and grain-map discretization: a few float64 and int64 copies of the image.
IMAGE_BYTES_PER_PIXEL = 200
#: Peak bytes per dof of ``lemsim solve`` by backend, above the imports (measured with
#: benchmarks/bench_scale.py: PARDISO 980-1450 from 1e5 to 8.9e6 dofs, CHOLMOD 1300-1900
#: from 1e5 to 4e6; SuperLU, whose ordering fills more, not re-measured since the lean
#: system: its old figure, a third above PARDISO's then, is kept; AMG, 2026-12-24, 1070 at
#: 4e5 dofs and 980 at 2e6 in 2D).
SOLVE_BYTES_PER_DOF = {"pardiso": 1600, "cholmod": 2100, "superlu": 3200, "amg": 1200}
#: The same on the 3D lattice at :data:`SIZE_3D` dofs (measured with benchmarks/bench_3d.py,
#: 2026-12-19: PARDISO 7800 at 1.7e5 dofs, 8300 at 4.0e5, 9700 at 8.2e5; AMG, 2026-12-24,
#: 2290 at 8.2e5 and 1995 at 1.0e7; CHOLMOD and SuperLU not measured in 3D: PARDISO's times
#: their 2D ratio to it).
SIZE_3D = 4.0e5
SOLVE_BYTES_PER_DOF_3D = {"pardiso": 8300, "cholmod": 10900, "superlu": 16600, "amg": 2600}
#: Peak bytes per dof of ``lemsim fracture`` besides its low-rank columns (measured: 3040
#: in all at refactor_period 64, 4e5 dofs).
FRACTURE_BYTES_PER_DOF = 2900
#: The same on the iterative path, by dimension: the hierarchy and the event loop's arrays
#: (measured in 2D, 2026-12-24: 1560 above the imports in the first events at 4e5 dofs,
#: where the solve alone takes 1070).
FRACTURE_BYTES_PER_DOF_AMG = {2: 2100, 3: 3300}
#: Fixed and per-particle peak bytes of ``lemsim pack`` and ``lemsim dem`` (measured: 63
#: and 64 MiB at 500 and 5000 particles: the compiled kernels, then well under 1 KB each).
PARTICLE_FIXED = 128 * 2**20
PARTICLE_BYTES = 1000
#: Fixed and per-node peak bytes of a map figure, its cells drawn as polygons (measured:
#: 224 MiB at 2.2e5 nodes, 576 MiB at 8.9e5, 1.2 GiB at 3.5e6).
FIGURE_FIXED = 200 * 2**20
FIGURE_BYTES_PER_NODE = 450
#: A loaded input file costs about its variables' bytes once more in intermediates.
READ_FACTOR = 2.0

#: Address space that a factorizing step maps beyond its resident memory, kept free under
#: an address-space limit: the allocator's and the solver threads' arenas (measured on a
#: 1.1e5-dof PARDISO solve: 510 MiB of address space above the imports at the peak, 250 of
#: them MKL's own, mapped when it loads, for 170 MiB resident; docs/faults.md).
ADDRESS_SPACE_RESERVE = 192 * 2**20
#: Address space that loading MKL PARDISO and its first call map (measured: 249 MiB, its
#: kernels and thread arenas).
MKL_ADDRESS_SPACE = 320 * 2**20

_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
ENV_LIMIT = "LEMSIM_MEMORY_LIMIT"


class ResourceError(ValueError):
    """A run would need more memory than the machine (or its job) has available."""


def _parse_size(text: str) -> int:
    value = text.strip().upper().removesuffix("B").removesuffix("I")
    unit = value[-1] if value and value[-1] in _UNITS else ""
    try:
        number = float(value[: len(value) - len(unit)])
    except ValueError:
        raise ResourceError(
            f"{ENV_LIMIT}: expected a size in bytes, optionally with K, M, G or T, got {text!r}"
        ) from None
    if not number > 0:
        raise ResourceError(f"{ENV_LIMIT}: expected a size > 0, got {text!r}")
    return int(number * _UNITS[unit])


def _proc_bytes(path: str, key: str) -> int | None:
    """The ``key:`` line of a ``/proc`` table in kB (``/proc/meminfo``, ``status``), bytes."""
    try:
        for line in Path(path).read_text().splitlines():
            if line.startswith(f"{key}:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _meminfo_available() -> int | None:
    return _proc_bytes("/proc/meminfo", "MemAvailable")


def _cgroup_available() -> int | None:
    """The cgroup (v2, else v1) memory limit of this process less its usage, if any."""
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        if parts[0] == "0":  # v2
            base = Path("/sys/fs/cgroup") / parts[2].lstrip("/")
            limit, usage = base / "memory.max", base / "memory.current"
        elif "memory" in parts[1].split(","):
            base = Path("/sys/fs/cgroup/memory") / parts[2].lstrip("/")
            limit, usage = base / "memory.limit_in_bytes", base / "memory.usage_in_bytes"
        else:
            continue
        try:
            text = limit.read_text().strip()
            if text == "max" or int(text) >= 2**60:
                return None
            return max(int(text) - int(usage.read_text().strip()), 0)
        except (OSError, ValueError):
            return None
    return None


def _mapped_bytes() -> int | None:
    """The address space this process maps now (``VmSize``), bytes."""
    return _proc_bytes("/proc/self/status", "VmSize")


def address_space_left() -> tuple[int, int, int] | None:
    """``(left, limit, mapped)``: bytes the address-space limit leaves, or None if unlimited."""
    try:
        import resource
    except ImportError:  # not a Unix
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    mapped = _mapped_bytes()
    if soft == resource.RLIM_INFINITY or mapped is None:
        return None
    return max(soft - mapped, 0), soft, mapped


def _address_space_available(reserve: int) -> tuple[int, str] | None:
    left = address_space_left()
    if left is None:
        return None
    free, limit, mapped = left
    kept = f" and {format_bytes(reserve)} kept for the solver libraries" if reserve else ""
    return max(free - reserve, 0), (
        f"the address-space limit RLIMIT_AS of {format_bytes(limit)}, less the "
        f"{format_bytes(mapped)} mapped{kept}"
    )


def available_memory(solver: bool = False) -> tuple[int | None, str]:
    """Bytes available to this process, and where that figure comes from.

    ``solver``: for a step that factorizes, under an address-space limit
    :data:`ADDRESS_SPACE_RESERVE` is kept for the solver libraries' own mappings.
    Returns ``(None, reason)`` where nothing can be read.
    """
    found = []
    address = _address_space_available(ADDRESS_SPACE_RESERVE if solver else 0)
    if address is not None:
        found.append(address)
    if os.environ.get(ENV_LIMIT):
        found.append((_parse_size(os.environ[ENV_LIMIT]), ENV_LIMIT))
    meminfo = _meminfo_available()
    if meminfo is not None:
        found.append((meminfo, "MemAvailable"))
    cgroup = _cgroup_available()
    if cgroup is not None:
        found.append((cgroup, "the cgroup limit"))
    if not found:
        return None, "unknown"
    return min(found)


def is_out_of_memory(exc: BaseException) -> bool:
    """Whether ``exc`` is a failure for want of memory.

    A ``MemoryError``, or a library's load that could not map its segments (``ImportError``,
    ``OSError``: netCDF and cvxopt load some of theirs at first use).
    """
    text = str(exc).lower()
    return (
        isinstance(exc, MemoryError)
        or "failed to map segment" in text
        or ("cannot allocate memory" in text)
    )


def format_bytes(n: float) -> str:
    """``n`` bytes in GiB, MiB or KiB."""
    if n >= 2**30:
        return f"{n / 2**30:.2f} GiB"
    if n >= 2**20:
        return f"{n / 2**20:.0f} MiB"
    return f"{n / 2**10:.0f} KiB"


#: The guard's last check: (what, estimate, available, source), empty before any.
_LAST: list = []


def require(estimate: float, what: str, hint: str, solver: bool = False) -> None:
    """Raise :class:`ResourceError` if ``estimate`` bytes exceed the memory available.

    Parameters
    ----------
    estimate
        The peak the step would need, in bytes.
    what
        The step and the size it comes from, e.g. ``"discretize: 4.1e9 lattice nodes"``.
    hint
        What to change, e.g. ``"lower --nodes-per-diameter"``.
    solver
        The step factorizes (:func:`available_memory`).
    """
    available, source = available_memory(solver)
    _LAST[:] = [what, estimate, available, source]
    if available is not None and estimate > available:
        raise ResourceError(
            f"{what} would need about {format_bytes(estimate)} of memory, more than the "
            f"{format_bytes(available)} available ({source}); {hint}"
        )


def last_check() -> str:
    """The guard's last estimate and the memory then available, as a clause of a message."""
    if not _LAST:
        return "no memory estimate was made for this step"
    what, estimate, available, source = _LAST
    there = "an unknown amount" if available is None else format_bytes(available)
    return (f"the guard estimated {format_bytes(estimate)} for {what}, with {there} "
            f"available ({source})")  # fmt: skip


def require_address_space(nbytes: float, what: str, hint: str) -> None:
    """Raise :class:`ResourceError` if the address-space limit leaves less than ``nbytes``.

    For libraries that map memory they may not get (MKL, whose loader ends the process
    when it cannot map its kernels): checked before they load.
    """
    left = address_space_left()
    if left is not None and left[0] < nbytes:
        free, limit, mapped = left
        raise ResourceError(
            f"{what} needs about {format_bytes(nbytes)} of address space, more than the "
            f"{format_bytes(free)} that the address-space limit RLIMIT_AS of "
            f"{format_bytes(limit)} leaves ({format_bytes(mapped)} mapped); {hint}"
        )


def image_estimate(n_pixels: int) -> float:
    """Peak bytes of segmenting, or discretizing, an image of ``n_pixels`` pixels."""
    return IMAGE_BYTES_PER_PIXEL * float(n_pixels)


def lattice_estimate(n_nodes: int) -> float:
    """Peak bytes of discretizing a lattice of ``n_nodes`` nodes."""
    return LATTICE_BYTES_PER_NODE * float(n_nodes)


def solve_estimate(n_dofs: int, backend: str = "pardiso", dimension: int = 2) -> float:
    """Peak bytes of one solve of ``n_dofs`` dofs with ``backend``, in 2D or 3D.

    All of it: the factorization, the stresses, the run file. A 3D direct factor fills
    more, and its bytes per dof grow as ``n^(1/3)`` (nested dissection's fill, ``n^(4/3)``):
    :data:`SOLVE_BYTES_PER_DOF_3D` at :data:`SIZE_3D` dofs, scaled so.
    """
    if dimension == 2:
        return SOLVE_BYTES_PER_DOF[backend] * float(n_dofs)
    growth = 1.0 if backend == "amg" else (float(n_dofs) / SIZE_3D) ** (1.0 / 3.0)
    return SOLVE_BYTES_PER_DOF_3D[backend] * growth * float(n_dofs)


def fracture_estimate(
    n_dofs: int, refactor_period: int, dimension: int = 2, backend: str = "pardiso"
) -> float:
    """Peak bytes of a fracture run: the solve's and the low-rank columns (8 bytes each).

    ``refactor_period`` columns held, as many cached, and a batch's right-hand sides. In
    3D the held factor is the 3D solve's (:func:`solve_estimate`), the rest as in 2D. On
    the iterative path (``amg``) no columns are held: :data:`FRACTURE_BYTES_PER_DOF_AMG`.
    """
    if backend == "amg":
        return FRACTURE_BYTES_PER_DOF_AMG[dimension] * float(n_dofs)
    columns = 8.0 * (2 * refactor_period + 2) * float(n_dofs)
    if dimension == 2:
        return FRACTURE_BYTES_PER_DOF * float(n_dofs) + columns
    return solve_estimate(n_dofs, "pardiso", 3) + columns


def particles_estimate(n_particles: int) -> float:
    """Peak bytes of the discrete-element steps on ``n_particles`` disks."""
    return PARTICLE_FIXED + PARTICLE_BYTES * float(n_particles)


def figure_estimate(n_nodes: int) -> float:
    """Peak bytes of a map figure over ``n_nodes`` lattice cells."""
    return FIGURE_FIXED + FIGURE_BYTES_PER_NODE * float(n_nodes)


def read_estimate(nbytes: int) -> float:
    """Peak bytes of loading a file whose variables hold ``nbytes``."""
    return READ_FACTOR * float(nbytes)
