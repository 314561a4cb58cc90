"""GeoTransformer-lite: GeoTransformer (Qin et al. 2022) adapted to tens of object centroids
(every point a superpoint, direct point-to-point matching). See :mod:`.method`."""
from .method import GeoTransformerLite

__all__ = ["GeoTransformerLite"]
