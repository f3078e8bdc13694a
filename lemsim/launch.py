"""The ``lemsim`` command's entry point: the CLI, loaded so that a failed load says why.

Loading the CLI maps numpy, scipy, xarray and netCDF's libraries, some 350 MiB of address
space. Under an address-space limit below that (``ulimit -v``, SGE's ``h_vmem``) the load
itself fails, before any lemsim code can check the limit: that ends with one line naming
memory and the limit, not an import traceback.
"""

from __future__ import annotations

import sys


def main() -> int:
    """Load the CLI and run it (:func:`lemsim.cli.main`); returns the exit status."""
    try:
        from lemsim.cli import main as cli_main
    except (MemoryError, ImportError, OSError) as exc:
        from lemsim import resources  # os and pathlib only: it loads where the CLI did not

        if not resources.is_out_of_memory(exc):
            raise
        left = resources.address_space_left()
        limit = ""
        if left is not None:
            limit = f" under the address-space limit RLIMIT_AS of {resources.format_bytes(left[1])}"
        print(f"lemsim: error: out of memory while loading its libraries{limit} "
              f"({type(exc).__name__}: {str(exc) or 'an allocation failed'}); raise the limit "
              "(ulimit -v, the job's h_vmem or mem)", file=sys.stderr)  # fmt: skip
        return 2
    return cli_main()
