"""PLY: ascii, binary_little_endian, binary_big_endian; the ``vertex`` element's ``x, y, z``."""
from __future__ import annotations

import numpy as np

from .common import _count, _fail, _split_header

#: PLY scalar type names (both spellings) -> numpy dtype character codes
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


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
