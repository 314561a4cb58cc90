"""What the point-cloud parsers share: their error, the header reader and counts, and the final
check of a parsed cloud (:func:`check_spread`, the rule :func:`bench.geometry.check_cloud` applies too). No torch:
reading a cloud is numpy alone."""
from __future__ import annotations

import re

import numpy as np

from ..errors import InputError

#: most header bytes we look for ``end_header`` in before calling the file broken
_MAX_HEADER = 1 << 16


def _checked(points: np.ndarray, name: str) -> np.ndarray:
    """``points`` as a contiguous ``(N, 3)`` float64 array, after the checks of check_cloud."""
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
    check_spread(pts, name)
    return pts


def check_spread(p: np.ndarray, name: str, min_points: int = 3) -> None:
    """The checks of :func:`bench.geometry.check_cloud` after shape and finiteness, on a finite ``(N, 3)`` float64
    array: at least ``min_points`` points, not all identical, not all collinear (singular values of the centred
    cloud against ``1e-9`` of its scale)."""
    if p.shape[0] < min_points:
        raise InputError(f"{name}: {p.shape[0]} point(s); registration needs at least {min_points}")
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            c = p - p.mean(0)
            s = np.linalg.svd(c, compute_uv=False)
    except (np.linalg.LinAlgError, ValueError) as e:  # SVD failing on extreme magnitudes
        raise InputError(f"{name}: the coordinates cannot be used ({e})") from None
    if not np.isfinite(s).all():
        raise InputError(f"{name}: the coordinates cannot be used (their spread overflows)")
    scale = max(float(s[0]), 1e-300)
    if float(s[0]) <= 1e-9 * max(1.0, float(np.abs(p).max())):
        raise InputError(f"{name}: all {p.shape[0]} points are identical")
    if float(s[1]) <= 1e-9 * scale:
        raise InputError(f"{name}: all points are collinear; the rotation about that line is undetermined")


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
