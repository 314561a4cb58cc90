"""What the classical peers share: real points only, voxel-downsampled when large, and a
pair-by-pair loop in which one bad pair never stops the batch."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ...api import Method, PairBatch, Registration  # no torch: a pair of numpy arrays runs without it


@dataclass(frozen=True)
class Prepare:
    """Clouds with more than ``downsample_above`` points are voxel-downsampled at
    ``voxel_size`` metres and matched within ``large_max_correspondence_distance``;
    smaller (object-level) clouds are used as given and matched within
    ``max_correspondence_distance`` (None: no cut-off, as the paper runs ICP)."""

    voxel_size: float = 0.5
    downsample_above: int = 5000
    max_correspondence_distance: float | None = None
    large_max_correspondence_distance: float = 2.0

    def is_large(self, n_src: int, n_tgt: int) -> bool:
        return max(n_src, n_tgt) > self.downsample_above

    def distance(self, large: bool) -> float:
        if large:
            return float(self.large_max_correspondence_distance)
        return 1e9 if self.max_correspondence_distance is None else float(self.max_correspondence_distance)

    def describe(self) -> str:
        return (f"clouds over {self.downsample_above} points: {self.voxel_size} m voxels, "
                f"correspondences within {self.large_max_correspondence_distance} m; smaller clouds as given")


def real_points(x, mask) -> np.ndarray:
    """``x (N, 3)`` tensor and ``mask (N,)`` -> float64 numpy array of the real points."""
    return x[mask].detach().cpu().double().numpy()


class PairwiseMethod(Method):
    """A peer that registers one pair at a time (numpy, float64, CPU)."""

    kind = "classical"

    def register_one(self, src: np.ndarray, tgt: np.ndarray) -> np.ndarray:
        """``(N, 3)``, ``(M, 3)`` real points -> ``T_tgt_src (4, 4)``."""
        raise NotImplementedError

    def register_pair(self, src: np.ndarray, tgt: np.ndarray, name: str = "") -> tuple[np.ndarray, bool]:
        """One pair of numpy arrays straight to :meth:`register_one` (as :meth:`register` runs each pair)."""
        try:
            T = np.asarray(self.register_one(np.ascontiguousarray(src, dtype=np.float64),
                                             np.ascontiguousarray(tgt, dtype=np.float64)), dtype=np.float64)
        except Exception:  # noqa: BLE001 - as register: the pair is not registered
            return np.eye(4), False
        return T, bool(np.isfinite(T).all())

    def register(self, batch: PairBatch) -> Registration:
        import torch

        sm, tm = batch.masks()
        B = batch.batch_size
        T = np.tile(np.eye(4), (B, 1, 1))
        ok = np.ones(B, dtype=bool)
        each = np.zeros(B, dtype=np.float64)
        for b in range(B):
            t_b = time.perf_counter()
            try:
                T[b] = self.register_one(real_points(batch.src[b], sm[b]), real_points(batch.tgt[b], tm[b]))
                ok[b] = np.isfinite(T[b]).all()
            except Exception:  # noqa: BLE001 - one bad pair never stops the batch
                ok[b] = False
            each[b] = time.perf_counter() - t_b
        return Registration(T_tgt_src=torch.as_tensor(T, dtype=batch.src.dtype, device=batch.device),
                            ok=torch.as_tensor(ok, device=batch.device),
                            pair_seconds=torch.as_tensor(each))
