"""Datasets: every builder returns :class:`PairSet` splits."""
from .pairset import PairSet, Splits

__all__ = ["PairSet", "Splits"]
