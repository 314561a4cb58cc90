"""How the classical peers prepare a pair: real points only, voxel-downsampled when large."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
