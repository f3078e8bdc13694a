"""netCDF files of the data contract: provenance, atomic writes, checked reads.

Writes go to a temporary file beside the output and are renamed into place only when
complete, so that a failed or interrupted command leaves nothing; a write that storage
refuses (a full disk, an exceeded quota, an I/O error) says so in one line
(:class:`OutputWriteError`).

Every file written by lemsim carries the global attributes ``Conventions``, ``title``,
``source`` (the lemsim version), ``history`` (the command, no timestamp, so that reruns are
byte-identical) and ``lemsim_kind`` (``packing``, ``lattice``, ...), which readers check.
"""

from __future__ import annotations

import errno
import glob
import hashlib
import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import xarray as xr

from lemsim import __version__, resources
from lemsim.contract import InputFileError, validate

__all__ = [
    "InputFileError", "OutputWriteError", "atomic_path", "check_output_path",
    "combined_sha256", "describe", "encoding", "input_attrs", "read", "sha256",
    "storage_fault", "with_provenance", "write_atomic", "write_output",
]  # fmt: skip

CONVENTIONS = "CF-1.10"


def check_output_path(path: str | os.PathLike) -> Path:
    """Fail early, before any work, if ``path`` cannot be written.

    Raises
    ------
    OSError
        Naming the path and what is wrong with its directory.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OSError(f"--out {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OSError(f"--out {path}: directory {parent} is not writable")
    if path.is_dir():
        raise OSError(f"--out {path}: is a directory, expected a file path")
    return path


def sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 checksum of a file (the input-file provenance of every output)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def input_attrs(path: str | os.PathLike) -> dict[str, str]:
    """Provenance of an output made from one file: its name and SHA-256."""
    return {"input_file": Path(path).name, "input_sha256": sha256(path)}


def combined_sha256(paths: list[str | os.PathLike]) -> tuple[str, str]:
    """Provenance of an output made from many files.

    Returns the paths as given (sorted, space-separated) and one SHA-256 over the lines
    ``path checksum`` of every file.
    """
    inputs = sorted((str(f), sha256(f)) for f in paths)
    digest = hashlib.sha256("".join(f"{n} {h}\n" for n, h in inputs).encode()).hexdigest()
    return " ".join(n for n, _ in inputs), digest


class OutputWriteError(OSError):
    """An output could not be written for want of storage (space, quota, the device)."""


#: The errors of a file system that cannot take more data: no space, quota, read-only, I/O.
STORAGE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EFBIG}
#: Bytes a probe writes beside a failed output to learn the file system's own error.
PROBE_BYTES = 1 << 16


def storage_fault(directory: Path) -> OSError | None:
    """The storage error writing into ``directory`` meets now, or None if it takes data.

    netCDF and HDF5 report a full disk or an exceeded quota as a bare "HDF error"; a probe
    of :data:`PROBE_BYTES`, written, flushed, synced and removed with Python's own I/O,
    gets the operating system's error number instead.
    """
    try:
        fd, probe = tempfile.mkstemp(prefix=".lemsim-probe.", dir=directory)
    except OSError as exc:  # no inode, or no block for the directory entry
        return exc if exc.errno in STORAGE_ERRNOS else None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(b"\0" * PROBE_BYTES)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        return exc if exc.errno in STORAGE_ERRNOS else None
    finally:
        os.unlink(probe)
    return None


def free_bytes(directory: Path) -> int | None:
    """Bytes an unprivileged writer may still put on the file system of ``directory``."""
    try:
        st = os.statvfs(directory)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _write_fault(
    path: Path, fault: OSError, need: int | None, free: int | None
) -> OutputWriteError:
    """The one-line error of an output that storage refused (see :func:`atomic_path`)."""
    code = fault.errno if fault.errno is not None else 0
    cause = f"{os.strerror(code)} ({errno.errorcode.get(code, code)})"
    needed = "" if need is None else f"it needed up to {resources.format_bytes(need)}, "
    free = ("the free space unknown" if free is None
            else f"{resources.format_bytes(free)} free there when it began")  # fmt: skip
    error = OutputWriteError(
        f"{path}: could not write the file: {cause} in {path.parent}; {needed}{free}; "
        "nothing was written"
    )
    error.errno = code
    return error


def stale_temporaries(path: Path) -> list[Path]:
    """The temporaries of ``path`` that :func:`atomic_path` made and a killed writer left.

    They are named as :func:`tempfile.mkstemp` names them: ``.NAME.`` then 8 characters
    of ``[a-z0-9_]`` then the suffix, in the same directory.
    """
    name = re.compile(re.escape(f".{path.name}.") + r"[a-z0-9_]{8}" + re.escape(path.suffix))
    return [p for p in path.parent.glob(f".{glob.escape(path.name)}.*") if name.fullmatch(p.name)]


@contextmanager
def atomic_path(path: str | os.PathLike, need: int | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` only on success.

    On any exception (an interrupt included) the temporary file is removed and ``path``
    is left as it was. A temporary that a writer of ``path`` killed outright (``kill -9``,
    a lost node) could not remove is removed by the next writer of ``path``
    (:func:`stale_temporaries`): the rerun of the killed job. A failure for want of storage
    (``STORAGE_ERRNOS``: raised as such, or found by :func:`storage_fault` behind a
    library's own error) becomes an :class:`OutputWriteError` naming the file, the cause,
    ``need`` (bytes, the most the file could take, where known) and the space left.
    """
    path = check_output_path(path)
    for stale in stale_temporaries(path):
        stale.unlink(missing_ok=True)
    free = free_bytes(path.parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    except OSError as exc:
        if exc.errno in STORAGE_ERRNOS:
            raise _write_fault(path, exc, need, free) from None
        raise
    os.close(fd)
    tmp = Path(tmp)
    # mkstemp creates the file for its owner only; outputs get the usual mode (umask).
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)
    try:
        yield tmp
        os.replace(tmp, path)
    except Exception as exc:
        fault = (exc if isinstance(exc, OSError) and exc.errno in STORAGE_ERRNOS
                 else storage_fault(path.parent))  # fmt: skip
        if fault is None:
            raise
        # HDF5 keeps a file it failed to close open until the process exits: the removed
        # temporary's space is freed then, right after the message.
        raise _write_fault(path, fault, need, free) from None
    finally:
        tmp.unlink(missing_ok=True)


def with_provenance(ds: xr.Dataset, kind: str, title: str, history: str) -> xr.Dataset:
    """A copy of ``ds`` with the global attributes of the data contract set first."""
    out = ds.copy()
    out.attrs = {
        "Conventions": CONVENTIONS,
        "title": title,
        "source": f"lemsim {__version__}",
        "history": history,
        "lemsim_kind": kind,
        **ds.attrs,
    }
    return out


#: zlib level of the outputs: level 1 with the shuffle filter gets 2.4x on a run file, and
#: higher levels gain 2 % more for 30 % more write time (docs/benchmarks.md).
COMPLEVEL = 1
#: Chunk length along a variable's first dimension, so that a slice reads a few chunks.
CHUNK = 1 << 16
#: Arrays with fewer entries stay contiguous: their chunk index would outweigh any gain
#: (a run summary grew 2.6x with every array chunked).
MIN_COMPRESSED = 4096


def encoding(ds: xr.Dataset) -> dict[str, dict]:
    """netCDF4 encoding of every numeric array of ``ds``: lossless zlib with shuffle, chunked.

    Scalars, small arrays (below ``MIN_COMPRESSED`` entries) and strings are written
    contiguous. Compression is lossless and deterministic, so the same data give the same
    bytes.
    """
    enc = {}
    for name, var in ds.variables.items():
        if var.size < MIN_COMPRESSED or var.dtype.kind not in "biuf":
            continue
        enc[name] = {
            "zlib": True,
            "complevel": COMPLEVEL,
            "shuffle": True,
            "contiguous": False,
            "chunksizes": (min(var.shape[0], CHUNK), *var.shape[1:]),
        }
    return enc


def write_atomic(ds: xr.Dataset, path: str | os.PathLike) -> None:
    """Write ``ds`` to netCDF4 at ``path``, compressed, through a temporary file and a rename.

    An interrupted or failed write leaves no file at ``path`` (nor the temporary one).
    """
    with atomic_path(path, need=int(ds.nbytes)) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=encoding(ds))


def write_output(
    ds: xr.Dataset, path: str | os.PathLike, kind: str, title: str, command: str
) -> None:
    """Write a lemsim output: provenance attributes for ``lemsim COMMAND``, then atomically."""
    history = f"lemsim {command} (lemsim {__version__})"
    write_atomic(with_provenance(ds, kind=kind, title=title, history=history), path)


def read(path: str | os.PathLike, kind: str | tuple[str, ...]) -> xr.Dataset:
    """Load a lemsim netCDF file of the given kind into memory and validate its contents.

    ``kind`` may be a tuple of the kinds accepted (``("packing", "grains")``: the sample of
    ``lemsim discretize``); the file is validated as the kind it says it is.

    Raises
    ------
    InputFileError
        If the file is missing or unreadable, was written for another kind, or breaks the
        data contract of that kind (:func:`lemsim.contract.validate`); the message names the
        file, the variable or attribute, what was expected and the first offending index.
    """
    path = Path(path)
    kinds = (kind,) if isinstance(kind, str) else kind
    wanted = " or ".join(kinds)
    if not path.is_file():
        raise InputFileError(f"{path}: no such file (expected a {wanted} netCDF file)")
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            nbytes = sum(v.nbytes for v in ds.variables.values())
            resources.require(
                resources.read_estimate(nbytes),
                f"reading {path} ({resources.format_bytes(nbytes)} of variables)",
                "use a machine or job with more memory",
            )
            ds = ds.load()
    except resources.ResourceError:
        raise
    except Exception as exc:  # netCDF4/HDF5 raise a variety of types for corrupt files
        if resources.is_out_of_memory(exc):  # the file is not to blame
            raise MemoryError(f"reading {path}: {exc}") from None
        raise InputFileError(f"{path}: not a readable netCDF file ({exc})") from exc
    found = ds.attrs.get("lemsim_kind")
    if found not in kinds:
        raise InputFileError(f"{path}: expected a {wanted} file, got lemsim_kind={found!r}")
    validate(ds, found, path)
    return ds


def describe(path: str | os.PathLike) -> str:
    """Human-readable provenance and parameters of any lemsim file (``lemsim info``)."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"{path}: no such file")
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            attrs = dict(ds.attrs)
            sizes = dict(ds.sizes)
    except Exception as exc:
        raise InputFileError(f"{path}: not a readable netCDF file ({exc})") from exc
    lines = [f"{path}"]
    lines.append("  dims: " + ", ".join(f"{k}={v}" for k, v in sizes.items()))
    width = max((len(k) for k in attrs), default=0)
    lines.extend(f"  {k:<{width}} : {v}" for k, v in attrs.items())
    return "\n".join(lines)
