"""CLRS's own learner on the project's probes: the reference NAR-*ICP's learner is checked against."""
from .method import NARCLRSReference

__all__ = ["NARCLRSReference"]
