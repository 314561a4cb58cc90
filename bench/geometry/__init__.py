"""Rigid geometry, batched, in torch, on the device of its inputs.

Every method and every metric calls these: one Procrustes, one nearest-neighbour
search, one normal and one covariance estimator for the whole benchmark, so that
no baseline wins or loses by carrying its own kernels.

Shapes: ``B`` pairs, ``N``/``M`` points, ``K`` neighbours. ``T`` is ``(B, 4, 4)``.

One module per concern; import from here (``from bench import geometry as G``):

* :mod:`.transforms`: SE(3) helpers (make, apply, compose, invert, angles, random rotations);
* :mod:`.alignment`: weighted, robust and regularised Procrustes;
* :mod:`.neighbours`: nearest neighbours, k-NN (and when a k-d tree runs), correspondences;
* :mod:`.spacing`: masked medians, nearest-neighbour spacing;
* :mod:`.local_shape`: k-NN covariances, normals, GICP covariances;
* :mod:`.checks`: a cloud that cannot be registered is refused.
"""
from __future__ import annotations

from .alignment import DEGENERATE_RATIO, ROBUST_KERNELS, procrustes, regularized_procrustes, robust_procrustes
from .checks import check_cloud
from .local_shape import local_covariances, normals, regularized_covariances
from .neighbours import KDTREE_ABOVE, correspondences, gather_points, knn, nearest_neighbor, use_kdtree
from .spacing import masked_median, nn_spacing
from .transforms import (
    Tensor,
    apply_transform,
    axis_angle_to_matrix,
    compose,
    dot3,
    identity,
    invert,
    is_proper_rotation,
    make_transform,
    random_rotation,
    rotation_angle_deg,
)

__all__ = [
    "DEGENERATE_RATIO", "KDTREE_ABOVE", "ROBUST_KERNELS", "Tensor", "apply_transform", "axis_angle_to_matrix",
    "check_cloud", "compose", "correspondences", "dot3", "gather_points", "identity", "invert", "is_proper_rotation",
    "knn", "local_covariances", "make_transform", "masked_median", "nearest_neighbor", "nn_spacing", "normals",
    "procrustes", "random_rotation", "regularized_covariances", "regularized_procrustes", "robust_procrustes",
    "rotation_angle_deg", "use_kdtree",
]
