"""Deep Closest Point (DCP-v2), adapted to padded clouds of tens of points (see ``method.py``)."""
from .method import DCP

__all__ = ["DCP"]
