"""PCD (PCL's format, version 0.7 and older): DATA ascii, binary and binary_compressed (LZF,
decoded here); fields ``x, y, z``."""
from __future__ import annotations

import numpy as np

from .common import _count, _fail, _split_header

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
