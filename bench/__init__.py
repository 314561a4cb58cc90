"""bench: NAR-*ICP against learned and classical point cloud registration.

Importing this package is cheap: no open3d, mlflow or model is imported here.
"""
from .api import BenchError, InputError, Method, PairBatch, Registration, Trainable

__version__ = "0.1.0"
__all__ = ["BenchError", "InputError", "Method", "PairBatch", "Registration", "Trainable", "__version__"]
