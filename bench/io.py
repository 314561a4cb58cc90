"""Point-cloud readers for ``bench register SOURCE TARGET`` and for users' own scans.

:func:`read_cloud` reads a file, picks a parser by suffix and returns an ``(N, 3)``
float64 array that has passed :func:`bench.geometry.check_cloud`. The parsers
(:func:`parse_ply`, :func:`parse_pcd`, :func:`parse_npy`, :func:`parse_xyz`,
:func:`parse_kitti_bin`) take the file's bytes, so they are pure and can be fuzzed
without touching the disk. Every malformed input raises
:class:`bench.api.InputError` naming the file and what is wrong; no other exception
escapes and no NaN gets through.

Formats:

* ``.ply``: ascii, binary_little_endian, binary_big_endian; the ``vertex`` element's
  ``x, y, z`` (any numeric type); other properties and elements are skipped.
* ``.pcd``: DATA ascii, binary and binary_compressed (LZF, decoded here); fields
  ``x, y, z``.
* ``.npy``: ``(N, 3)`` or ``(N, >=3)`` numeric array (first three columns), loaded
  with ``allow_pickle=False``.
* ``.xyz``: whitespace- (or comma-) separated text, 3 or more columns per line,
  ``#`` comments and blank lines skipped.
* ``.bin``: KITTI Velodyne scans, float32 ``x y z intensity`` per point.
"""
from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Callable

import numpy as np

from .api import InputError

#: PLY scalar type names (both spellings) -> numpy dtype character codes
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}

#: most header bytes we look for ``end_header`` in before calling the file broken
_MAX_HEADER = 1 << 16


def read_cloud(path: str | Path) -> np.ndarray:
    """Read a point cloud file into an ``(N, 3)`` float64 array.

    Raises :class:`InputError` naming ``path`` for a missing, unreadable, malformed,
    non-finite, empty or degenerate (fewer than 3 points, identical, collinear) cloud,
    or for an unknown suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    parser = PARSERS.get(suffix)
    if parser is None:
        known = ", ".join(sorted(PARSERS))
        raise InputError(f"{path}: unknown point-cloud suffix {suffix or '(none)'!r}; known: {known}")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a point-cloud file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e})") from None
    return parse_cloud(data, suffix, str(path))


def parse_cloud(data: bytes, suffix: str, name: str = "cloud") -> np.ndarray:
    """Parse ``data`` as a ``suffix`` file (``".ply"``, ...) and check the cloud.
    Returns ``(N, 3)`` float64; raises :class:`InputError` mentioning ``name``."""
    parser = PARSERS.get(suffix.lower())
    if parser is None:
        raise InputError(f"{name}: unknown point-cloud suffix {suffix!r}")
    with np.errstate(all="ignore"):  # casts of garbage values; NaN/inf are refused by _checked
        points = parser(data, name)
    return _checked(points, name)


# ----------------------------------------------------------------------------- checks


def _checked(points: np.ndarray, name: str) -> np.ndarray:
    """``points`` as a contiguous ``(N, 3)`` float64 array, after check_cloud."""
    import torch

    from .geometry import check_cloud

    with np.errstate(over="ignore", invalid="ignore"):
        pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"{name}: expected (N, 3) points, got shape {pts.shape}")
    if pts.shape[0] == 0:
        raise InputError(f"{name}: the file holds no points")
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        raise InputError(
            f"{name}: {int((~finite).sum())} of {pts.shape[0]} point(s) have NaN or infinite coordinates"
        )
    try:
        check_cloud(torch.from_numpy(pts), name=name)
    except InputError:
        raise
    except (RuntimeError, ValueError) as e:  # SVD failing on extreme magnitudes
        raise InputError(f"{name}: the coordinates cannot be used ({e})") from None
    return pts


def _fail(name: str, what: str) -> InputError:
    return InputError(f"{name}: {what}")


def _split_header(data: bytes, name: str, fmt: str, end: bytes | None) -> tuple[list[str], int]:
    """Header lines (decoded, stripped) and the offset where the body starts.

    ``end`` is the line that closes the header (PLY ``end_header``); ``None`` means the
    header ends after the line starting with ``DATA`` (PCD)."""
    lines: list[str] = []
    pos = 0
    limit = min(len(data), _MAX_HEADER)
    while True:
        nl = data.find(b"\n", pos, limit)
        if nl < 0:
            raise _fail(name, f"truncated or not a {fmt} file: no end of header in the first {limit} bytes")
        raw = data[pos:nl]
        pos = nl + 1
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise _fail(name, f"wrong {fmt} header: non-ASCII bytes in header line {len(lines) + 1}") from None
        lines.append(line)
        if end is not None and line == end.decode():
            return lines, pos
        if end is None and line.split()[:1] == ["DATA"]:
            return lines, pos


def _count(token: str, name: str, what: str) -> int:
    if not re.fullmatch(r"\d{1,12}", token):
        raise _fail(name, f"wrong header: {what} {token!r} is not a non-negative integer")
    return int(token)


# ----------------------------------------------------------------------------- PLY


def parse_ply(data: bytes, name: str = "cloud.ply") -> np.ndarray:
    """``(N, 3)`` vertex positions of a PLY file (not yet checked)."""
    if not data.startswith(b"ply"):
        raise _fail(name, "wrong header: a PLY file starts with 'ply'")
    lines, body = _split_header(data, name, "PLY", b"end_header")
    if lines[0] != "ply":
        raise _fail(name, "wrong header: a PLY file starts with the line 'ply'")
    fmt = None
    elements: list[tuple[str, int, list[tuple[str, str, str | None]]]] = []  # name, count, props
    for i, line in enumerate(lines[1:-1], start=2):
        tok = line.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format":
            if len(tok) != 3 or tok[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise _fail(name, f"wrong PLY header: unknown format line {line!r}")
            fmt = tok[1]
        elif tok[0] == "element":
            if len(tok) != 3:
                raise _fail(name, f"wrong PLY header: bad element line {line!r}")
            elements.append((tok[1], _count(tok[2], name, "element count"), []))
        elif tok[0] == "property":
            if not elements:
                raise _fail(name, f"wrong PLY header: property before any element (line {i})")
            if len(tok) == 3 and tok[1] in _PLY_TYPES:
                elements[-1][2].append((tok[2], _PLY_TYPES[tok[1]], None))
            elif len(tok) == 5 and tok[1] == "list" and tok[2] in _PLY_TYPES and tok[3] in _PLY_TYPES:
                if _PLY_TYPES[tok[2]][0] == "f":
                    raise _fail(name, f"wrong PLY header: list count type must be an integer ({line!r})")
                elements[-1][2].append((tok[4], _PLY_TYPES[tok[3]], _PLY_TYPES[tok[2]]))
            else:
                raise _fail(name, f"wrong PLY header: bad property line {line!r}")
        else:
            raise _fail(name, f"wrong PLY header: unknown line {line!r}")
    if fmt is None:
        raise _fail(name, "wrong PLY header: no format line")
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise _fail(name, "wrong PLY header: no 'vertex' element")
    vi = names.index("vertex")
    vprops = elements[vi][2]
    pnames = [p[0] for p in vprops]
    for axis in "xyz":
        if axis not in pnames:
            raise _fail(name, f"wrong PLY header: the vertex element has no '{axis}' property")
    if any(p[2] is not None for p in vprops):
        raise _fail(name, "unsupported PLY: list properties inside the vertex element")
    if fmt == "ascii":
        return _ply_ascii(data[body:], elements, vi, name)
    order = "<" if fmt == "binary_little_endian" else ">"
    return _ply_binary(data, body, elements, vi, order, name)


def _ply_ascii(body: bytes, elements, vi: int, name: str) -> np.ndarray:
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError:
        raise _fail(name, "corrupt ASCII PLY body: non-ASCII bytes") from None
    rows = [ln for ln in text.splitlines() if ln.strip()]
    skip = 0
    for ename, count, _ in elements[:vi]:  # every element line is one row in ASCII PLY
        skip += count
    vcount, vprops = elements[vi][1], elements[vi][2]
    if len(rows) < skip + vcount:
        raise _fail(name, f"truncated: the header promises {skip + vcount} data line(s) up to the vertices, "
                          f"the file has {len(rows)}")
    cols = [[p[0] for p in vprops].index(a) for a in "xyz"]
    out = np.empty((vcount, 3), dtype=np.float64)
    nprop = len(vprops)
    for k in range(vcount):
        tok = rows[skip + k].split()
        if len(tok) < nprop:
            raise _fail(name, f"corrupt ASCII PLY: vertex {k} has {len(tok)} value(s), expected {nprop}")
        try:
            out[k] = [float(tok[c]) for c in cols]
        except ValueError:
            raise _fail(name, f"corrupt ASCII PLY: vertex {k} has a value that is not a number") from None
    return out


def _ply_binary(data: bytes, pos: int, elements, vi: int, order: str, name: str) -> np.ndarray:
    for ename, count, props in elements[:vi]:
        pos = _skip_binary_element(data, pos, ename, count, props, order, name)
    vcount, vprops = elements[vi][1], elements[vi][2]
    dtype = np.dtype([(f"p{i}", order + p[1]) for i, p in enumerate(vprops)])
    need = vcount * dtype.itemsize
    if len(data) - pos < need:
        raise _fail(name, f"truncated: {vcount} vertices need {need} bytes, the file has {len(data) - pos} left")
    rec = np.frombuffer(data, dtype=dtype, count=vcount, offset=pos)
    pnames = [p[0] for p in vprops]
    return np.stack([rec[f"p{pnames.index(a)}"].astype(np.float64) for a in "xyz"], axis=1)


def _skip_binary_element(data: bytes, pos: int, ename: str, count: int, props, order: str, name: str) -> int:
    """Offset after ``count`` binary records of an element that precedes the vertices."""
    if all(p[2] is None for p in props):
        size = sum(np.dtype(p[1]).itemsize for p in props) * count
        if len(data) - pos < size:
            raise _fail(name, f"truncated inside element {ename!r}")
        return pos + size
    for _ in range(count):  # list properties: walk record by record
        for _pname, vtype, ctype in props:
            if ctype is None:
                pos += np.dtype(vtype).itemsize
            else:
                csize = np.dtype(ctype).itemsize
                if len(data) - pos < csize:
                    raise _fail(name, f"truncated inside element {ename!r}")
                n = int(np.frombuffer(data, dtype=order + ctype, count=1, offset=pos)[0])
                if n < 0:
                    raise _fail(name, f"corrupt PLY: negative list length in element {ename!r}")
                pos += csize + n * np.dtype(vtype).itemsize
            if pos > len(data):
                raise _fail(name, f"truncated inside element {ename!r}")
    return pos


# ----------------------------------------------------------------------------- PCD

_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4",
              ("I", 8): "i8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}


def parse_pcd(data: bytes, name: str = "cloud.pcd") -> np.ndarray:
    """``(N, 3)`` x, y, z of a PCD file (PCL's format, version 0.7 and older)."""
    lines, body = _split_header(data, name, "PCD", None)
    head: dict[str, list[str]] = {}
    for line in lines:
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        if tok[0] not in ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT",
                          "POINTS", "DATA"):
            raise _fail(name, f"wrong PCD header: unknown line {line!r}")
        head[tok[0]] = tok[1:]
    for key in ("FIELDS", "SIZE", "TYPE", "DATA"):
        if key not in head:
            raise _fail(name, f"wrong PCD header: no {key} line")
    fields, types = head["FIELDS"], head["TYPE"]
    sizes = [_count(s, name, "SIZE") for s in head["SIZE"]]
    counts = [_count(c, name, "COUNT") for c in head.get("COUNT", ["1"] * len(fields))]
    if not (len(fields) == len(sizes) == len(types) == len(counts)) or not fields:
        raise _fail(name, "wrong PCD header: FIELDS, SIZE, TYPE and COUNT differ in length")
    for axis in "xyz":
        if axis not in fields:
            raise _fail(name, f"wrong PCD header: no '{axis}' field")
    dtypes = []
    for f, t, s, c in zip(fields, types, sizes, counts):
        if (t, s) not in _PCD_TYPES:
            raise _fail(name, f"wrong PCD header: field {f!r} has unknown type {t}{s}")
        if c < 1:
            raise _fail(name, f"wrong PCD header: field {f!r} has COUNT {c}")
        dtypes.append(_PCD_TYPES[(t, s)])
    for axis in "xyz":
        if counts[fields.index(axis)] != 1:
            raise _fail(name, f"unsupported PCD: field {axis!r} has COUNT > 1")
    if "POINTS" in head:
        if len(head["POINTS"]) != 1:
            raise _fail(name, "wrong PCD header: bad POINTS line")
        n = _count(head["POINTS"][0], name, "POINTS")
    elif "WIDTH" in head and "HEIGHT" in head and len(head["WIDTH"]) == len(head["HEIGHT"]) == 1:
        n = _count(head["WIDTH"][0], name, "WIDTH") * _count(head["HEIGHT"][0], name, "HEIGHT")
    else:
        raise _fail(name, "wrong PCD header: no POINTS (nor WIDTH and HEIGHT) line")
    mode = head["DATA"][0] if len(head["DATA"]) == 1 else ""
    # column offsets: field k starts at sum of the previous sizes*counts
    offsets = np.cumsum([0] + [s * c for s, c in zip(sizes, counts)])
    cols = [fields.index(a) for a in "xyz"]
    if mode == "ascii":
        return _pcd_ascii(data[body:], n, counts, cols, name)
    if mode == "binary":
        rec_size = int(offsets[-1])
        if len(data) - body < n * rec_size:
            raise _fail(name, f"truncated: {n} points need {n * rec_size} bytes, the file has {len(data) - body}")
        dt = np.dtype({"names": [f"f{k}" for k in cols],
                       "formats": ["<" + dtypes[k] for k in cols],
                       "offsets": [int(offsets[k]) for k in cols],
                       "itemsize": rec_size})
        rec = np.frombuffer(data, dtype=dt, count=n, offset=body)
        return np.stack([rec[f"f{k}"].astype(np.float64) for k in cols], axis=1)
    if mode == "binary_compressed":
        if len(data) - body < 8:
            raise _fail(name, "truncated: binary_compressed PCD without its size words")
        csize, usize = (int(v) for v in np.frombuffer(data, dtype="<u4", count=2, offset=body))
        rec_size = int(offsets[-1])
        if usize != n * rec_size:
            raise _fail(name, f"corrupt PCD: uncompressed size {usize} != {n} points x {rec_size} bytes")
        if len(data) - body - 8 < csize:
            raise _fail(name, f"truncated: compressed block of {csize} bytes, the file has {len(data) - body - 8}")
        if usize > 132 * csize + 64:  # LZF expands at most ~132x (a 264-byte run from 2 bytes)
            raise _fail(name, f"corrupt PCD: {csize} compressed bytes cannot hold {usize} bytes")
        raw = lzf_decompress(data[body + 8: body + 8 + csize], usize, name)
        # binary_compressed stores each field as its own column block (structure of arrays)
        out = []
        for k in cols:
            start = int(offsets[k]) * n
            out.append(np.frombuffer(raw, dtype="<" + dtypes[k], count=n, offset=start).astype(np.float64))
        return np.stack(out, axis=1) if n else np.empty((0, 3))
    raise _fail(name, f"wrong PCD header: unknown DATA type {' '.join(head['DATA'])!r}")


def _pcd_ascii(body: bytes, n: int, counts, cols, name: str) -> np.ndarray:
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError:
        raise _fail(name, "corrupt ASCII PCD body: non-ASCII bytes") from None
    rows = [ln for ln in text.splitlines() if ln.strip()]
    if len(rows) < n:
        raise _fail(name, f"truncated: the header promises {n} points, the file has {len(rows)} line(s)")
    start = np.cumsum([0] + counts)  # token index of each field
    need = int(start[-1])
    out = np.empty((n, 3), dtype=np.float64)
    for k in range(n):
        tok = rows[k].split()
        if len(tok) < need:
            raise _fail(name, f"corrupt ASCII PCD: point {k} has {len(tok)} value(s), expected {need}")
        try:
            out[k] = [float(tok[int(start[c])]) for c in cols]
        except ValueError:
            raise _fail(name, f"corrupt ASCII PCD: point {k} has a value that is not a number") from None
    return out


def lzf_decompress(src: bytes, out_size: int, name: str = "data") -> bytes:
    """Decode LZF (liblzf's format, used by PCD binary_compressed) into exactly
    ``out_size`` bytes; raise :class:`InputError` on a corrupt or short stream."""
    out = bytearray(out_size)
    ip = op = 0
    n = len(src)
    while ip < n:
        ctrl = src[ip]
        ip += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            length = ctrl + 1
            if ip + length > n or op + length > out_size:
                raise _fail(name, "corrupt compressed PCD data (literal run out of bounds)")
            out[op:op + length] = src[ip:ip + length]
            ip += length
            op += length
        else:  # back reference
            length = ctrl >> 5
            if length == 7:
                if ip >= n:
                    raise _fail(name, "corrupt compressed PCD data (cut inside a back reference)")
                length += src[ip]
                ip += 1
            if ip >= n:
                raise _fail(name, "corrupt compressed PCD data (cut inside a back reference)")
            ref = op - ((ctrl & 0x1F) << 8) - src[ip] - 1
            ip += 1
            length += 2
            if ref < 0 or op + length > out_size:
                raise _fail(name, "corrupt compressed PCD data (back reference out of bounds)")
            if ref + length <= op:
                out[op:op + length] = out[ref:ref + length]
            else:  # overlapping copy repeats the pattern
                for k in range(length):
                    out[op + k] = out[ref + k]
            op += length
    if op != out_size:
        raise _fail(name, f"truncated compressed PCD data ({op} of {out_size} bytes decoded)")
    return bytes(out)


# ----------------------------------------------------------------------------- NPY, XYZ, KITTI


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


def parse_xyz(data: bytes, name: str = "cloud.xyz") -> np.ndarray:
    """``(N, 3)`` points from whitespace-separated text with 3+ columns per line."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise _fail(name, "not a text file (invalid UTF-8)") from None
    rows = []
    for k, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        tok = line.replace(",", " ").split()
        if len(tok) < 3:
            raise _fail(name, f"wrong shape: line {k} has {len(tok)} column(s), expected 3 or more")
        try:
            rows.append((float(tok[0]), float(tok[1]), float(tok[2])))
        except ValueError:
            raise _fail(name, f"line {k}: {' '.join(tok[:3])[:60]!r} is not three numbers") from None
    if not rows:
        raise _fail(name, "the file holds no points")
    return np.asarray(rows, dtype=np.float64)


def parse_kitti_scan(data: bytes, name: str = "scan.bin") -> np.ndarray:
    """``(N, 4)`` float32 x, y, z, intensity of a KITTI Velodyne scan (the one ``.bin`` reader:
    ``bench register`` and the SemanticKITTI dataset both read scans through it)."""
    if len(data) % 16:
        raise _fail(name, f"truncated or not a KITTI scan: {len(data)} bytes is not a multiple of 16 "
                          f"(4 float32 per point: x, y, z, intensity)")
    return np.frombuffer(data, dtype="<f4").reshape(-1, 4)


def parse_kitti_bin(data: bytes, name: str = "scan.bin") -> np.ndarray:
    """``(N, 3)`` x, y, z of a KITTI Velodyne scan."""
    return parse_kitti_scan(data, name)[:, :3]


#: suffix -> parser(bytes, name) -> (N, 3) unchecked points
PARSERS: dict[str, Callable[[bytes, str], np.ndarray]] = {
    ".ply": parse_ply,
    ".pcd": parse_pcd,
    ".npy": parse_npy,
    ".xyz": parse_xyz,
    ".bin": parse_kitti_bin,
}
