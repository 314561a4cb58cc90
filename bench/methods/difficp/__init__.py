"""DiffICP: the paper's small one-shot differentiable ICP baseline (``method.DiffICP``):
per-point MLP features (``model``), softmax similarity matching with per-point confidence,
weighted Procrustes; inputs and masks in ``inputs``."""
from .method import DiffICP

__all__ = ["DiffICP"]
