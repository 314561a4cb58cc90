"""NAR-*ICP: an encode-process-decode Triplet-MPNN that learns to execute ICP
(``model.NARModel``), its processors, losses and the bench method (``method.NARICP``:
one class; the nine variants are config files)."""
from .method import NARICP

__all__ = ["NARICP"]
