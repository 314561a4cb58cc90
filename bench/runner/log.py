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


def cell_seed(seed: int, key: str) -> int:
    """A per-cell seed independent of the order cells run in (so resumes match)."""
    h = int(hashlib.sha256(key.encode()).hexdigest()[:8], 16)
    return (int(seed) * 1_000_003 + h) % (2**31 - 1)
