"""``.npy``: an ``(N, >=3)`` numeric array, loaded with ``allow_pickle=False``."""
from __future__ import annotations

import io

import numpy as np

from .common import _fail


def parse_npy(data: bytes, name: str = "cloud.npy") -> np.ndarray:
    """``(N, 3)`` points from a ``.npy`` array of shape ``(N, >=3)``; pickles are refused."""
    if not data.startswith(b"\x93NUMPY"):
        raise _fail(name, "wrong header: not a .npy file (no \\x93NUMPY magic)")
    _npy_check_size(data, name)
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except ValueError as e:
        msg = str(e)
        if "pickle" in msg.lower():
            raise _fail(name, "the array holds Python objects (a pickle); refused") from None
        raise _fail(name, f"corrupt or truncated .npy file ({msg[:160]})") from None
    except (EOFError, OSError, SyntaxError, TypeError, KeyError, MemoryError, OverflowError) as e:
        raise _fail(name, f"corrupt or truncated .npy file ({type(e).__name__}: {str(e)[:160]})") from None
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "fiu":
        kind = getattr(arr, "dtype", type(arr))
        raise _fail(name, f"wrong dtype {kind}: expected a real numeric array")
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise _fail(name, f"wrong shape {arr.shape}: expected (N, 3) or (N, >=3)")
    return arr[:, :3]


def _npy_check_size(data: bytes, name: str) -> None:
    """Refuse a .npy whose header promises more bytes than the file holds, before
    numpy allocates the array."""
    from numpy.lib import format as npformat

    f = io.BytesIO(data)
    try:
        version = npformat.read_magic(f)
        if version == (1, 0):
            shape, _fortran, dtype = npformat.read_array_header_1_0(f)
        elif version in ((2, 0), (3, 0)):
            shape, _fortran, dtype = npformat.read_array_header_2_0(f)
        else:
            raise ValueError(f"unknown .npy version {version}")
    except Exception as e:  # numpy parses the header with tokenize + literal_eval: any error is a bad header
        raise _fail(name, f"wrong .npy header ({type(e).__name__}: {str(e)[:160]})") from None
    if dtype.hasobject:
        raise _fail(name, "the array holds Python objects (a pickle); refused")
    need = int(np.prod(shape, dtype=object) or 0) * dtype.itemsize
    have = len(data) - f.tell()
    if have < need:
        raise _fail(name, f"truncated: the header promises {shape} {dtype} ({need} bytes), the file has {have}")
