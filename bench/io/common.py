"""What the point-cloud parsers share: their error, the header reader and counts, and the final
check of a parsed cloud (:func:`bench.geometry.check_cloud`)."""
from __future__ import annotations

import re

import numpy as np

from ..api import InputError

#: most header bytes we look for ``end_header`` in before calling the file broken
_MAX_HEADER = 1 << 16


def _checked(points: np.ndarray, name: str) -> np.ndarray:
    """``points`` as a contiguous ``(N, 3)`` float64 array, after check_cloud."""
    import torch

    from ..geometry import check_cloud

    with np.errstate(over="ignore", invalid="ignore"):
        pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"{name}: expected (N, 3) points, got shape {pts.shape}")
    if pts.shape[0] == 0:
        raise InputError(f"{name}: the file holds no points")
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        raise InputError(
            f"{name}: {int((~finite).sum())} of {pts.shape[0]} point(s) have NaN or infinite coordinates"
        )
    try:
        check_cloud(torch.from_numpy(pts), name=name)
    except InputError:
        raise
    except (RuntimeError, ValueError) as e:  # SVD failing on extreme magnitudes
        raise InputError(f"{name}: the coordinates cannot be used ({e})") from None
    return pts


def _fail(name: str, what: str) -> InputError:
    return InputError(f"{name}: {what}")


def _split_header(data: bytes, name: str, fmt: str, end: bytes | None) -> tuple[list[str], int]:
    """Header lines (decoded, stripped) and the offset where the body starts.

    ``end`` is the line that closes the header (PLY ``end_header``); ``None`` means the
    header ends after the line starting with ``DATA`` (PCD)."""
    lines: list[str] = []
    pos = 0
    limit = min(len(data), _MAX_HEADER)
    while True:
        nl = data.find(b"\n", pos, limit)
        if nl < 0:
            raise _fail(name, f"truncated or not a {fmt} file: no end of header in the first {limit} bytes")
        raw = data[pos:nl]
        pos = nl + 1
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise _fail(name, f"wrong {fmt} header: non-ASCII bytes in header line {len(lines) + 1}") from None
        lines.append(line)
        if end is not None and line == end.decode():
            return lines, pos
        if end is None and line.split()[:1] == ["DATA"]:
            return lines, pos


def _count(token: str, name: str, what: str) -> int:
    if not re.fullmatch(r"\d{1,12}", token):
        raise _fail(name, f"wrong header: {what} {token!r} is not a non-negative integer")
    return int(token)
