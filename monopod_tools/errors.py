"""Errors of the ``monopod`` command line and their exit codes."""

EXIT_BAD_INPUT = 2
"""Bad input (a file, an option, an address): one line, refused before any work."""
EXIT_UNREACHABLE = 69
"""A service named on the command line did not answer (sysexits' ``EX_UNAVAILABLE``): a Dask
scheduler given to ``monopod sweep --scheduler``."""


class UsageError(Exception):
    """Bad command-line input; printed as one line, exit code :data:`EXIT_BAD_INPUT`."""


class UnreachableError(Exception):
    """A well-formed address where nothing answered in time; printed as one line, exit code
    :data:`EXIT_UNREACHABLE`."""
