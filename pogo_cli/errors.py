"""Domain errors. The CLI turns each into one line on stderr and an exit code."""

from __future__ import annotations


class PogoError(Exception):
    """Base class. ``exit_code`` is what the CLI exits with."""

    exit_code = 1


class UsageError(PogoError):
    """Bad usage or bad input (exit 2): nothing was run or stored."""

    exit_code = 2


class RuntimeFault(PogoError):
    """A failure while doing valid work (exit 1)."""

    exit_code = 1
