"""DGR (Choy et al. 2020) for tens of points; point-based k-NN features stand in for FCGF (no MinkowskiEngine)."""
from .method import DGR

__all__ = ["DGR"]
