"""``.bin``: KITTI Velodyne scans, float32 ``x y z intensity`` per point."""
from __future__ import annotations

import numpy as np

from .common import _fail


def parse_kitti_scan(data: bytes, name: str = "scan.bin") -> np.ndarray:
    """``(N, 4)`` float32 x, y, z, intensity of a KITTI Velodyne scan (the one ``.bin`` reader:
    ``bench register`` and the SemanticKITTI dataset both read scans through it)."""
    if len(data) % 16:
        raise _fail(name, f"truncated or not a KITTI scan: {len(data)} bytes is not a multiple of 16 "
                          f"(4 float32 per point: x, y, z, intensity)")
    return np.frombuffer(data, dtype="<f4").reshape(-1, 4)


def parse_kitti_bin(data: bytes, name: str = "scan.bin") -> np.ndarray:
    """``(N, 3)`` x, y, z of a KITTI Velodyne scan."""
    return parse_kitti_scan(data, name)[:, :3]
