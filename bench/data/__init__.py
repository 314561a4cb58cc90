"""Datasets: every builder returns :class:`PairSet` splits."""
from .pairset import PairSet

__all__ = ["PairSet"]
