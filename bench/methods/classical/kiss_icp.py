"""KISS-ICP as a pairwise peer.

Adaptation (KISS-ICP is a LiDAR odometry pipeline, not a pairwise registrar): the
target is inserted as the local map at the identity pose (KISS-ICP's voxel hash
map, ``voxel_size`` voxels, ``max_points_per_voxel``); the source is voxelised as
KISS-ICP does (``1.5 * voxel_size``) and aligned to that map from the identity with
KISS-ICP's own robust point-to-point ICP (Geman-McClure kernel ``sigma``,
correspondences within ``3 * sigma``). With no motion history the adaptive
threshold has no deviation to learn from, so ``sigma`` is its initial threshold.
No deskewing (a pair has no timestamps); ranges cropped to [min_range, max_range].
"""
from __future__ import annotations

import numpy as np

from ._prepare import PairwiseMethod


class KissICP(PairwiseMethod):
    name = "kiss_icp"
    kind = "classical"
    #: no accuracy claim on sparse clouds: its default kernel (sigma 2 m) is for dense LiDAR
    #: (tests/test_conformance.py checks it with a sparse-cloud kernel instead)
    tolerance_m = None

    def __init__(self, voxel_size: float | None = None, max_range: float = 100.0, min_range: float = 0.0,
                 initial_threshold: float = 2.0, max_points_per_voxel: int = 20,
                 max_num_iterations: int = 500, convergence_criterion: float = 1e-4):
        from kiss_icp.config import KISSConfig

        cfg = KISSConfig()
        cfg.data.max_range = float(max_range)
        cfg.data.min_range = float(min_range)
        cfg.data.deskew = False
        cfg.mapping.voxel_size = float(voxel_size) if voxel_size else float(max_range) / 100.0
        cfg.mapping.max_points_per_voxel = int(max_points_per_voxel)
        cfg.registration.max_num_iterations = int(max_num_iterations)
        cfg.registration.convergence_criterion = float(convergence_criterion)
        cfg.registration.max_num_threads = 1
        cfg.adaptive_threshold.initial_threshold = float(initial_threshold)
        self.cfg = cfg
        self.sigma = float(initial_threshold)
        self.prepares = (f"KISS-ICP voxelisation: map at {cfg.mapping.voxel_size * 0.5:.3g} m, "
                         f"source at {cfg.mapping.voxel_size * 1.5:.3g} m; range [{min_range}, {max_range}] m")

    def register_one(self, src: np.ndarray, tgt: np.ndarray) -> np.ndarray:
        from kiss_icp.mapping import get_voxel_hash_map
        from kiss_icp.preprocess import get_preprocessor
        from kiss_icp.registration import get_registration
        from kiss_icp.voxelization import voxel_down_sample

        vs = self.cfg.mapping.voxel_size
        pre = get_preprocessor(self.cfg)
        stamps = np.zeros(0)
        tgt = pre.preprocess(tgt, stamps, np.eye(4))
        src = pre.preprocess(src, stamps, np.eye(4))
        vmap = get_voxel_hash_map(self.cfg)
        vmap.update(voxel_down_sample(tgt, vs * 0.5), np.eye(4))
        source = voxel_down_sample(voxel_down_sample(src, vs * 0.5), vs * 1.5)
        reg = get_registration(self.cfg)
        return np.asarray(reg.align_points_to_map(
            points=source, voxel_map=vmap, initial_guess=np.eye(4),
            max_correspondance_distance=3 * self.sigma, kernel=self.sigma,
        ))

