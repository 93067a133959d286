"""Errors of the ``monopod`` command line."""


class UsageError(Exception):
    """Bad command-line input; printed as one line, exit code 2."""
