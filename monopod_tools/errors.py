"""Errors of the ``monopod`` command line and their exit codes."""
import argparse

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


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (argparse prints its whole usage first):
    ``monopod play: error: argument --rate: invalid float value: 'abc' (see monopod play
    --help)``, exit code 2. Subparsers inherit the class; the standalone console scripts
    (``monopod_record``, ``monopod_play``, ``bag_info``) use it too."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {' '.join(message.split())} "
                                  f"(see {self.prog} --help)\n")
