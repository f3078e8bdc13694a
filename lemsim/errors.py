"""Errors of a run that the CLI reports in one line (with ``ValueError`` and ``OSError``).

Kept apart from the modules that raise them so that the CLI catches them without importing
the packing's compiled kernels on every command.
"""


class PackingError(RuntimeError):
    """The compression did not reach static equilibrium at the target pressure."""
