"""The errors every command raises and the exit codes they map to (``cli.main`` turns them into one line)."""

from __future__ import annotations

EXIT_USAGE = 2  # bad flags or settings (UsageError, ConfigError, SensorError)
EXIT_RUNTIME = 1  # a device that cannot be reached or does not recover (RuntimeFailure)
EXIT_INTERRUPTED = 130  # Ctrl-C, after a clean stop


class UsageError(Exception):
    """Bad command-line input: one line, exit 2."""


class RuntimeFailure(Exception):
    """A run that could not go on (device unreachable, not recovering): one line, exit 1."""
