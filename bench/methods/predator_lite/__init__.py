"""Predator (Huang et al. 2021) adapted to object-centroid clouds: ``PredatorLite``."""
from .method import PredatorLite

__all__ = ["PredatorLite"]
