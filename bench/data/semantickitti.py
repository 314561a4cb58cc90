"""SemanticKITTI reader: the real on-disk layout, read scan by scan, validated.

Layout (``root/sequences/XX/``)::

    velodyne/NNNNNN.bin   float32 x, y, z, intensity per point (16 bytes a point)
    labels/NNNNNN.label   uint32 per point: class in the lower 16 bits, instance upper 16
    poses.txt             one 3x4 row-major camera-frame pose per scan, line = frame id
    calib.txt             ``Tr:`` 3x4, maps Velodyne into the camera frame

The Velodyne-frame transform mapping scan ``j`` into scan ``i`` is
``T_i_j = inv(Tr) @ inv(P_i) @ P_j @ Tr``. Every reader names the file it refuses.
Nothing is loaded eagerly: a full copy (22 sequences, ~43k scans, ~80 GB) is
streamed, and ``Sequence`` only lists file names until a scan is asked for.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..api import InputError


def read_bin(path: str | os.PathLike) -> np.ndarray:
    """A Velodyne scan ``(P, 4)`` float32 (x, y, z in metres, intensity), read by
    :func:`bench.io.parse_kitti_scan`; non-finite coordinates are refused."""
    from ..io import parse_kitti_scan

    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: scan file not found") from None
    scan = parse_kitti_scan(data, str(path)).copy()  # writable, as np.fromfile's
    if not np.isfinite(scan[:, :3]).all():
        raise InputError(f"{path}: {int((~np.isfinite(scan[:, :3])).any(1).sum())} point(s) are NaN or infinite")
    return scan


def read_label(path: str | os.PathLike, num_points: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Semantic class ``(P,)`` uint16 and instance id ``(P,)`` uint16 of a ``.label`` file.

    ``num_points``: the scan's point count; a different label count is refused.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise InputError(f"{path}: label file not found") from None
    if size % 4:
        raise InputError(f"{path}: {size} bytes is not a multiple of 4 (uint32 labels): truncated")
    raw = np.fromfile(path, dtype=np.uint32)
    if num_points is not None and raw.shape[0] != num_points:
        raise InputError(f"{path}: {raw.shape[0]} labels for a scan of {num_points} points")
    return (raw & 0xFFFF).astype(np.uint16), (raw >> 16).astype(np.uint16)


def _rows(path: Path, what: str) -> list[str]:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(f"{path}: {what} file not found") from None
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not a {what} text file (byte {e.start} is not UTF-8)") from None
    except OSError as e:  # a folder, no permission
        raise InputError(f"{path}: cannot read the {what} file ({e.strerror or e})") from None
    return [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]


def _pad34(vals: list[float], path: Path, where: str) -> np.ndarray:
    if len(vals) != 12:
        raise InputError(f"{path}: {where} has {len(vals)} numbers, a 3x4 matrix needs 12")
    T = np.eye(4)
    T[:3, :4] = np.asarray(vals, dtype=np.float64).reshape(3, 4)
    _check_rigid(T, path, where)
    return T


def _check_rigid(T: np.ndarray, path: Path, where: str) -> None:
    """A pose must be finite with a rotation block (orthonormal, det +1; 1e-3
    tolerates the 6-7 printed digits of KITTI files)."""
    if not np.isfinite(T).all():
        raise InputError(f"{path}: {where} has NaN or infinite values")
    R = T[:3, :3]
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-3 or np.linalg.det(R) <= 0:
        raise InputError(f"{path}: {where} is not a rigid transform (its 3x3 block is not a rotation)")


def read_poses(path: str | os.PathLike) -> np.ndarray:
    """Camera-frame poses ``(F, 4, 4)`` float64, one per line of ``poses.txt``."""
    path = Path(path)
    out = []
    for k, ln in enumerate(_rows(path, "poses")):
        try:
            vals = [float(v) for v in ln.split()]
        except ValueError:
            raise InputError(f"{path}: line {k + 1} is not 12 numbers") from None
        out.append(_pad34(vals, path, f"line {k + 1}"))
    if not out:
        raise InputError(f"{path}: no poses")
    return np.stack(out)


def read_calib(path: str | os.PathLike) -> np.ndarray:
    """``Tr`` ``(4, 4)`` float64 (Velodyne -> camera) from ``calib.txt``."""
    path = Path(path)
    for ln in _rows(path, "calibration"):
        key, _, rest = ln.partition(":")
        if key.strip() == "Tr":
            try:
                return _pad34([float(v) for v in rest.split()], path, "Tr")
            except ValueError:
                raise InputError(f"{path}: the Tr line is not 12 numbers") from None
    raise InputError(f"{path}: no 'Tr:' calibration line")


def read_transform(path: str | os.PathLike) -> np.ndarray:
    """A 4x4 (or 3x4) matrix from a text file, ``#`` comments skipped ``(4, 4)``."""
    path = Path(path)
    try:
        vals = [float(v) for ln in _rows(path, "transform") for v in ln.split()]
    except ValueError:
        raise InputError(f"{path}: the matrix is not 12 or 16 numbers") from None
    if len(vals) == 16:
        T = np.asarray(vals).reshape(4, 4)
        if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
            raise InputError(f"{path}: the last row of the 4x4 matrix is not 0 0 0 1")
        _check_rigid(T, path, "the matrix")
        return T
    return _pad34(vals, path, "the matrix")


def relative_transform(P_i: np.ndarray, P_j: np.ndarray, Tr: np.ndarray) -> np.ndarray:
    """``T_i_j (4, 4)``: maps Velodyne scan ``j`` into Velodyne scan ``i``."""
    return np.linalg.inv(Tr) @ np.linalg.inv(P_i) @ P_j @ Tr


@dataclass(frozen=True)
class Scan:
    """One scan: ``points (P, 4)`` float32, ``labels (P,)`` uint16 class or None."""

    sequence: str
    frame: int
    points: np.ndarray
    labels: np.ndarray | None
    instances: np.ndarray | None


class Sequence:
    """One ``sequences/XX`` folder, streamed.

    ``frames`` lists the scan ids found in ``velodyne/``; poses and calibration are
    read on first use (so a folder without them still yields scans).
    """

    def __init__(self, root: str | os.PathLike, sequence: str | int,
                 poses_file: str | os.PathLike | None = None, calib_file: str | os.PathLike | None = None):
        self.sequence = f"{int(sequence):02d}" if str(sequence).isdigit() else str(sequence)
        self.dir = Path(root) / "sequences" / self.sequence
        vdir = self.dir / "velodyne"
        if not vdir.is_dir():
            raise InputError(f"{vdir}: no such folder (expected a SemanticKITTI root with sequences/XX/velodyne)")
        self.frames: list[int] = sorted(int(p.name[:-4]) for p in os.scandir(vdir) if p.name.endswith(".bin") and p.name[:-4].isdigit())
        self.poses_file = Path(poses_file) if poses_file else self.dir / "poses.txt"
        self.calib_file = Path(calib_file) if calib_file else self.dir / "calib.txt"
        self._poses: np.ndarray | None = None
        self._Tr: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.frames)

    def bin_path(self, frame: int) -> Path:
        return self.dir / "velodyne" / f"{frame:06d}.bin"

    def label_path(self, frame: int) -> Path:
        return self.dir / "labels" / f"{frame:06d}.label"

    def has_labels(self, frame: int) -> bool:
        return self.label_path(frame).exists()

    @property
    def poses(self) -> np.ndarray:
        """``(F, 4, 4)`` camera poses (line k = frame k)."""
        if self._poses is None:
            self._poses = read_poses(self.poses_file)
        return self._poses

    @property
    def Tr(self) -> np.ndarray:
        if self._Tr is None:
            self._Tr = read_calib(self.calib_file)
        return self._Tr

    def pose(self, frame: int) -> np.ndarray:
        """Camera pose of ``frame`` ``(4, 4)``; a missing line is refused naming poses.txt."""
        if not 0 <= frame < self.poses.shape[0]:
            raise InputError(f"{self.poses_file}: no pose for frame {frame} (the file has {self.poses.shape[0]} lines)")
        return self.poses[frame]

    def positions(self, frames: list[int] | None = None) -> np.ndarray:
        """Camera centres ``(F, 3)`` of ``frames`` (default: every scan found)."""
        frames = self.frames if frames is None else frames
        return np.stack([self.pose(f)[:3, 3] for f in frames]) if frames else np.zeros((0, 3))

    def T(self, i: int, j: int) -> np.ndarray:
        """``T_i_j (4, 4)`` float64: maps Velodyne scan ``j`` into scan ``i``."""
        return relative_transform(self.pose(i), self.pose(j), self.Tr)

    def read(self, frame: int, labels: bool = True) -> Scan:
        pts = read_bin(self.bin_path(frame))
        sem = inst = None
        if labels and self.has_labels(frame):
            sem, inst = read_label(self.label_path(frame), pts.shape[0])
        return Scan(self.sequence, frame, pts, sem, inst)

    def __iter__(self) -> Iterator[Scan]:
        for f in self.frames:
            yield self.read(f)
