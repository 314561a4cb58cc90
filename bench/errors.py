"""The two errors a user sees (no traceback, exit code 2). Kept apart from :mod:`bench.api` so that what
only reports a mistake (the CLI's parser, the registry, the config readers) imports no torch."""
from __future__ import annotations


class BenchError(Exception):
    """A user's mistake (bad input, bad config, unknown name). The CLI prints the
    message and exits with code 2, without a traceback."""


class InputError(BenchError, ValueError):
    """A point cloud, file or tensor that cannot be registered as given."""

#: the exit code of a user's mistake (the message is one line on stderr)
EXIT_USER = 2
