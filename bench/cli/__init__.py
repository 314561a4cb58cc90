"""``bench``: run | list | register | report | calibrate | data | sync.

A user's mistake (bad file, unknown method, bad config key) prints one clear line
and exits with code 2; nothing is left half-written in the tracking store.

The door, and nothing inside the package imports it. One module per subcommand and the
parser in front of them: :mod:`.run`, :mod:`.listing` (``bench list``), :mod:`.register`,
:mod:`.report`; :mod:`.entry` holds ``build_parser`` and ``main`` (the ``bench`` console
script, ``bench.cli:main``; ``python -m bench.cli`` runs :mod:`.__main__`). ``calibrate``,
``data`` and ``sync`` live in their own modules (``entry._HOOKS``).
"""
from __future__ import annotations

from .entry import build_parser, main
from .listing import cmd_list, describe
from .register import cmd_register, parse_settings, read_init
from .report import cmd_report
from .run import EXIT_USER, HYDRA_FLAGS, check_suite, cmd_run

__all__ = [
    "EXIT_USER", "HYDRA_FLAGS", "build_parser", "check_suite", "cmd_list", "cmd_register", "cmd_report", "cmd_run",
    "describe", "main", "parse_settings", "read_init",
]
