"""bench: NAR-*ICP against learned and classical point cloud registration.

Importing this package is cheap: no torch, open3d, mlflow or model is imported here. The contract's
classes (:mod:`bench.api`, which needs torch) load when first asked for.
"""
from .errors import BenchError, InputError

__version__ = "0.1.0"
__all__ = ["BenchError", "InputError", "Method", "PairBatch", "Registration", "Trainable", "__version__"]

#: the names :mod:`bench.api` gives (imported with torch on first use)
_API = ("Method", "PairBatch", "Registration", "Trainable")


def __getattr__(name: str):
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'bench' has no attribute {name!r}")
