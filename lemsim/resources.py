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
the process (a container, a SLURM job) less its usage, and ``LEMSIM_MEMORY_LIMIT`` (bytes,
or a number with a ``K``, ``M``, ``G`` or ``T`` suffix, powers of 1024) when set. Where none
can be read (not Linux, no override) the guard lets everything through.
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
#: system: its old figure, a third above PARDISO's then, is kept).
SOLVE_BYTES_PER_DOF = {"pardiso": 1600, "cholmod": 2100, "superlu": 3200, "amg": 2100}
#: Peak bytes per dof of ``lemsim fracture`` besides its low-rank columns (measured: 3040
#: in all at refactor_period 64, 4e5 dofs).
FRACTURE_BYTES_PER_DOF = 2900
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


def _meminfo_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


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


def available_memory() -> tuple[int | None, str]:
    """Bytes available to this process, and where that figure comes from.

    Returns ``(None, reason)`` where nothing can be read.
    """
    found = []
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


def format_bytes(n: float) -> str:
    """``n`` bytes in GiB, MiB or KiB."""
    if n >= 2**30:
        return f"{n / 2**30:.2f} GiB"
    if n >= 2**20:
        return f"{n / 2**20:.0f} MiB"
    return f"{n / 2**10:.0f} KiB"


def require(estimate: float, what: str, hint: str) -> None:
    """Raise :class:`ResourceError` if ``estimate`` bytes exceed the memory available.

    Parameters
    ----------
    estimate
        The peak the step would need, in bytes.
    what
        The step and the size it comes from, e.g. ``"discretize: 4.1e9 lattice nodes"``.
    hint
        What to change, e.g. ``"lower --nodes-per-diameter"``.
    """
    available, source = available_memory()
    if available is not None and estimate > available:
        raise ResourceError(
            f"{what} would need about {format_bytes(estimate)} of memory, more than the "
            f"{format_bytes(available)} available ({source}); {hint}"
        )


def image_estimate(n_pixels: int) -> float:
    """Peak bytes of segmenting, or discretizing, an image of ``n_pixels`` pixels."""
    return IMAGE_BYTES_PER_PIXEL * float(n_pixels)


def lattice_estimate(n_nodes: int) -> float:
    """Peak bytes of discretizing a lattice of ``n_nodes`` nodes."""
    return LATTICE_BYTES_PER_NODE * float(n_nodes)


def solve_estimate(n_dofs: int, backend: str = "pardiso") -> float:
    """Peak bytes of one solve of ``n_dofs`` dofs with ``backend``.

    All of it: the factorization, the stresses, the run file.
    """
    return SOLVE_BYTES_PER_DOF[backend] * float(n_dofs)


def fracture_estimate(n_dofs: int, refactor_period: int) -> float:
    """Peak bytes of a fracture run: the solve's and the held low-rank columns (8 bytes each)."""
    return (FRACTURE_BYTES_PER_DOF + 8.0 * (refactor_period + 2)) * float(n_dofs)


def particles_estimate(n_particles: int) -> float:
    """Peak bytes of the discrete-element steps on ``n_particles`` disks."""
    return PARTICLE_FIXED + PARTICLE_BYTES * float(n_particles)


def figure_estimate(n_nodes: int) -> float:
    """Peak bytes of a map figure over ``n_nodes`` lattice cells."""
    return FIGURE_FIXED + FIGURE_BYTES_PER_NODE * float(n_nodes)


def read_estimate(nbytes: int) -> float:
    """Peak bytes of loading a file whose variables hold ``nbytes``."""
    return READ_FACTOR * float(nbytes)
