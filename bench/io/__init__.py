"""Point-cloud readers for ``bench register SOURCE TARGET`` and for users' own scans.

:func:`read_cloud` reads a file, picks a parser by suffix and returns an ``(N, 3)``
float64 array that has passed :func:`bench.geometry.check_cloud`. The parsers
(:func:`parse_ply`, :func:`parse_pcd`, :func:`parse_npy`, :func:`parse_xyz`,
:func:`parse_kitti_bin`) take the file's bytes, so they are pure and can be fuzzed
without touching the disk. Every malformed input raises
:class:`bench.api.InputError` naming the file and what is wrong; no other exception
escapes and no NaN gets through.

Formats:

* ``.ply``: ascii, binary_little_endian, binary_big_endian; the ``vertex`` element's
  ``x, y, z`` (any numeric type); other properties and elements are skipped.
* ``.pcd``: DATA ascii, binary and binary_compressed (LZF, decoded here); fields
  ``x, y, z``.
* ``.npy``: ``(N, 3)`` or ``(N, >=3)`` numeric array (first three columns), loaded
  with ``allow_pickle=False``.
* ``.xyz``: whitespace- (or comma-) separated text, 3 or more columns per line,
  ``#`` comments and blank lines skipped.
* ``.bin``: KITTI Velodyne scans, float32 ``x y z intensity`` per point.

Layout: one module per format (:mod:`.ply`, :mod:`.pcd`, :mod:`.npy`, :mod:`.xyz`,
:mod:`.kitti`), what they share and the final check :mod:`.common`; here, the readers and
the suffix table :data:`PARSERS`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import InputError
from .common import _checked
from .kitti import parse_kitti_bin, parse_kitti_scan
from .npy import parse_npy
from .pcd import lzf_decompress, parse_pcd
from .ply import parse_ply
from .xyz import parse_xyz

__all__ = [
    "PARSERS", "lzf_decompress", "parse_cloud", "parse_kitti_bin", "parse_kitti_scan", "parse_npy", "parse_pcd",
    "parse_ply", "parse_xyz", "read_cloud",
]


def read_cloud(path: str | Path) -> np.ndarray:
    """Read a point cloud file into an ``(N, 3)`` float64 array.

    Raises :class:`InputError` naming ``path`` for a missing, unreadable, malformed,
    non-finite, empty or degenerate (fewer than 3 points, identical, collinear) cloud,
    or for an unknown suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    parser = PARSERS.get(suffix)
    if parser is None:
        known = ", ".join(sorted(PARSERS))
        raise InputError(f"{path}: unknown point-cloud suffix {suffix or '(none)'!r}; known: {known}")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a point-cloud file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e})") from None
    return parse_cloud(data, suffix, str(path))


def parse_cloud(data: bytes, suffix: str, name: str = "cloud") -> np.ndarray:
    """Parse ``data`` as a ``suffix`` file (``".ply"``, ...) and check the cloud.
    Returns ``(N, 3)`` float64; raises :class:`InputError` mentioning ``name``."""
    parser = PARSERS.get(suffix.lower())
    if parser is None:
        raise InputError(f"{name}: unknown point-cloud suffix {suffix!r}")
    with np.errstate(all="ignore"):  # casts of garbage values; NaN/inf are refused by _checked
        points = parser(data, name)
    return _checked(points, name)


#: suffix -> parser(bytes, name) -> (N, 3) unchecked points
PARSERS: dict[str, Callable[[bytes, str], np.ndarray]] = {
    ".ply": parse_ply,
    ".pcd": parse_pcd,
    ".npy": parse_npy,
    ".xyz": parse_xyz,
    ".bin": parse_kitti_bin,
}
