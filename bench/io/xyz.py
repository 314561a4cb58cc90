"""``.xyz``: whitespace- (or comma-) separated text, 3 or more columns per line."""
from __future__ import annotations

import numpy as np

from .common import _fail


def parse_xyz(data: bytes, name: str = "cloud.xyz") -> np.ndarray:
    """``(N, 3)`` points from whitespace-separated text with 3+ columns per line."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise _fail(name, "not a text file (invalid UTF-8)") from None
    rows = []
    for k, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        tok = line.replace(",", " ").split()
        if len(tok) < 3:
            raise _fail(name, f"wrong shape: line {k} has {len(tok)} column(s), expected 3 or more")
        try:
            rows.append((float(tok[0]), float(tok[1]), float(tok[2])))
        except ValueError:
            raise _fail(name, f"line {k}: {' '.join(tok[:3])[:60]!r} is not three numbers") from None
    if not rows:
        raise _fail(name, "the file holds no points")
    return np.asarray(rows, dtype=np.float64)
