"""``bench``: run | list | register | report | calibrate | data | sync.

A user's mistake (bad file, unknown method, bad config key) prints one clear line
and exits with code 2; nothing is left half-written in the tracking store.

The door, and nothing inside the package imports it. One module per subcommand and the
parser in front of them: :mod:`.run`, :mod:`.listing` (``bench list``), :mod:`.register`,
:mod:`.report`; :mod:`.entry` holds ``build_parser`` and ``main`` (the ``bench`` console
script, ``bench.cli:main``; ``python -m bench.cli`` runs :mod:`.__main__`) and imports a
subcommand's module only when it runs. ``calibrate``, ``data`` and ``sync`` live in their own
modules (``entry._HOOKS``).
"""
from __future__ import annotations

from .entry import build_parser, main

__all__ = ["build_parser", "main"]
