"""Open3D's registration pipeline (point-to-point, point-to-plane, Generalised ICP)
as peer rows. Runs pair by pair on the CPU through Open3D's legacy API."""
from __future__ import annotations

import numpy as np

from ._prepare import PairwiseMethod, Prepare


class _Open3DICP(PairwiseMethod):
    kind = "classical"
    estimation = "p2p"
    #: exact on the conformance test's noise-free known pair
    tolerance_m = 1e-3

    def __init__(self, max_iterations: int = 30, relative_fitness: float = 1e-6, relative_rmse: float = 1e-6,
                 normal_neighbours: int = 20, voxel_size: float = 0.5, downsample_above: int = 5000,
                 max_correspondence_distance: float | None = None, large_max_correspondence_distance: float = 2.0,
                 gicp_epsilon: float = 1e-3):
        from ..._open3d import load  # imported only when the method is used (without Open3D's web viewer)

        self._o3d = load()
        self.max_iterations = int(max_iterations)
        self.relative_fitness = float(relative_fitness)
        self.relative_rmse = float(relative_rmse)
        self.normal_neighbours = int(normal_neighbours)
        self.gicp_epsilon = float(gicp_epsilon)
        self.prep = Prepare(voxel_size, downsample_above, max_correspondence_distance, large_max_correspondence_distance)
        self.prepares = self.prep.describe()

    def _cloud(self, pts: np.ndarray, large: bool):
        o3d = self._o3d
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        if large:
            pc = pc.voxel_down_sample(self.prep.voxel_size)
        if self.estimation == "p2l":
            pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(self.normal_neighbours))
        elif self.estimation == "gicp":
            # explicit k-NN covariances: Open3D's implicit default tilts the small_gicp outdoor pair by 0.5 deg
            pc.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(self.normal_neighbours))
        return pc

    def _estimator(self):
        reg = self._o3d.pipelines.registration
        if self.estimation == "p2p":
            return reg.TransformationEstimationPointToPoint()
        if self.estimation == "p2l":
            return reg.TransformationEstimationPointToPlane()
        return reg.TransformationEstimationForGeneralizedICP(self.gicp_epsilon)

    def register_one(self, src: np.ndarray, tgt: np.ndarray) -> np.ndarray:
        reg = self._o3d.pipelines.registration
        large = self.prep.is_large(len(src), len(tgt))
        s, t = self._cloud(src, large), self._cloud(tgt, large)
        crit = reg.ICPConvergenceCriteria(self.relative_fitness, self.relative_rmse, self.max_iterations)
        fn = reg.registration_generalized_icp if self.estimation == "gicp" else reg.registration_icp
        res = fn(s, t, self.prep.distance(large), np.eye(4), self._estimator(), crit)
        return np.asarray(res.transformation)


class Open3DPointToPoint(_Open3DICP):
    name = "o3d_p2p"
    estimation = "p2p"


class Open3DPointToPlane(_Open3DICP):
    name = "o3d_p2l"
    estimation = "p2l"


class Open3DGeneralized(_Open3DICP):
    name = "o3d_gicp"
    estimation = "gicp"
