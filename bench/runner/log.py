"""The runner's voice: progress and where things went, on stderr (stdout is for JSON)."""
from __future__ import annotations

import hashlib
import random
import sys

import numpy as np
import torch


def log(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def killed_reason(e: KeyboardInterrupt) -> str:
    """Why a run was KILLED (its ``bench.error`` tag): the signal the suite's handler turned into ``e``
    (``signal 15``: SIGTERM, a cluster pre-emption or ``kill``), else Ctrl-C."""
    import signal

    what = str(e)
    if what.startswith("signal "):
        try:
            what = f"{what} ({signal.Signals(int(what.split()[1])).name})"
        except (ValueError, IndexError):
            pass
    else:
        what = "Ctrl-C (KeyboardInterrupt)"
    return f"killed by {what} while it ran; `bench run resume=<suite_run_id>` redoes it"


def cell_seed(seed: int, key: str) -> int:
    """A per-cell seed independent of the order cells run in (so resumes match)."""
    h = int(hashlib.sha256(key.encode()).hexdigest()[:8], 16)
    return (int(seed) * 1_000_003 + h) % (2**31 - 1)
