"""Property tests: every reader, fed random bytes or a truncated / bit-flipped real
file, either returns a finite ``(N, 3)`` float64 cloud of at least 3 non-degenerate
points or raises :class:`bench.api.InputError`. No other exception, no hang (a
per-example deadline), no NaN through."""
from __future__ import annotations

import io
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from bench.api import InputError
from bench.io import PARSERS, parse_cloud

DATA = Path(__file__).parents[2] / "shared" / "data"
SEQ = DATA / "semantickitti" / "sequences" / "00"

FUZZ = settings(max_examples=100, deadline=2000, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

pytestmark = pytest.mark.timeout(300)


def _must_be_cloud_or_input_error(data: bytes, suffix: str) -> None:
    try:
        pts = parse_cloud(data, suffix, f"fuzz{suffix}")
    except InputError as e:
        assert f"fuzz{suffix}" in str(e)
        return
    assert isinstance(pts, np.ndarray) and pts.dtype == np.float64
    assert pts.ndim == 2 and pts.shape[1] == 3 and pts.shape[0] >= 3
    assert np.isfinite(pts).all()


# ----------------------------------------------------------------------------- seeds: small valid files


def _pts(n=40):
    return np.random.default_rng(0).normal(size=(n, 3))


def _seed_files() -> dict[str, bytes]:
    p = _pts()
    ply_bin = (b"ply\nformat binary_little_endian 1.0\nelement vertex 40\nproperty float x\n"
               b"property float y\nproperty float z\nproperty uchar r\nend_header\n"
               + b"".join(struct.pack("<fffB", *v, 1) for v in p))
    ply_ascii = (b"ply\nformat ascii 1.0\nelement vertex 40\nproperty double x\nproperty double y\n"
                 b"property double z\nend_header\n" + "".join(f"{a} {b} {c}\n" for a, b, c in p).encode())
    pcd_head = ("VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 40\nHEIGHT 1\n"
                "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 40\n")
    pcd_bin = (pcd_head + "DATA binary\n").encode() + p.astype("<f4").tobytes()
    pcd_ascii = (pcd_head + "DATA ascii\n").encode() + "".join(f"{a} {b} {c}\n" for a, b, c in p).encode()
    buf = io.BytesIO()
    np.save(buf, p)
    return {
        ".ply": ply_bin, ".ply_ascii": ply_ascii, ".pcd": pcd_bin, ".pcd_ascii": pcd_ascii,
        ".npy": buf.getvalue(), ".xyz": "".join(f"{a} {b} {c}\n" for a, b, c in p).encode(),
        ".bin": np.c_[p, np.ones(40)].astype("<f4").tobytes(),
    }


SEEDS = _seed_files()


def _real_files() -> dict[str, bytes]:
    """Real files, cut to their first few thousand points so each example is fast."""
    out: dict[str, bytes] = {}
    ply = DATA / "pairs" / "stanford_bunny" / "bun000_binary.ply"
    if ply.exists():
        blob = ply.read_bytes()
        end = blob.index(b"end_header\n") + len(b"end_header\n")
        out[".ply"] = blob[:end].replace(b"element vertex 40256", b"element vertex 3000") + blob[end:end + 3000 * 12]
    npy = DATA / "pairs" / "3dmatch_demo" / "src.npy"
    if npy.exists():
        buf = io.BytesIO()
        np.save(buf, np.load(npy)[:3000])
        out[".npy"] = buf.getvalue()
    scan = SEQ / "velodyne" / "000000.bin"
    if scan.exists():
        out[".bin"] = scan.read_bytes()[: 3000 * 16]
    try:
        import open3d as o3d

        if ".npy" in out:
            import tempfile

            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.load(npy)[:3000]))
            with tempfile.TemporaryDirectory() as d:
                o3d.io.write_point_cloud(f"{d}/c.pcd", pc, write_ascii=False, compressed=True)
                out[".pcd"] = Path(f"{d}/c.pcd").read_bytes()
    except ImportError:
        pass
    return out


REAL = _real_files()


def _mutate(data: bytes, cut: int, flips: list[tuple[int, int]]) -> bytes:
    b = bytearray(data[: max(0, len(data) - cut)] if cut else data)
    for pos, bit in flips:
        if b:
            b[pos % len(b)] ^= 1 << bit
    return bytes(b)


# position of a flip: mostly in the header (first 400 bytes), sometimes anywhere
_flip = st.tuples(st.one_of(st.integers(0, 400), st.integers(0, 1 << 20)), st.integers(0, 7))


# ----------------------------------------------------------------------------- properties


@pytest.mark.parametrize("suffix", sorted(PARSERS))
@FUZZ
@given(data=st.binary(max_size=2048))
def test_random_bytes(suffix, data):
    _must_be_cloud_or_input_error(data, suffix)


@pytest.mark.parametrize("suffix", sorted(PARSERS))
@FUZZ
@given(prefix_len=st.integers(0, 200), tail=st.binary(max_size=1024))
def test_valid_header_random_body(suffix, prefix_len, tail):
    """A file that starts right (magic, header) and then goes wrong."""
    seed = SEEDS[suffix]
    _must_be_cloud_or_input_error(seed[:prefix_len] + tail, suffix)


@pytest.mark.parametrize("name", sorted(SEEDS))
@FUZZ
@given(cut=st.integers(0, 2000), flips=st.lists(_flip, max_size=4))
def test_truncated_and_bit_flipped_seed_files(name, cut, flips):
    suffix = name.split("_")[0]
    _must_be_cloud_or_input_error(_mutate(SEEDS[name], cut, flips), suffix)


@pytest.mark.parametrize("suffix", sorted(REAL))
@FUZZ
@given(cut=st.one_of(st.just(0), st.integers(1, 50_000)), flips=st.lists(_flip, max_size=6))
def test_truncated_and_bit_flipped_real_files(suffix, cut, flips):
    assume(cut or flips)
    _must_be_cloud_or_input_error(_mutate(REAL[suffix], cut, flips), suffix)


@FUZZ
@given(values=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=0, max_size=64))
def test_kitti_values_never_let_nan_through(values):
    """Any float32 values (NaN, inf, subnormal, huge) in a well-sized KITTI scan."""
    arr = np.asarray(values + [0.0] * (-len(values) % 4), dtype="<f4")
    _must_be_cloud_or_input_error(arr.tobytes(), ".bin")


@FUZZ
@given(lines=st.lists(st.lists(st.one_of(st.floats(), st.text(max_size=4)), min_size=0, max_size=5),
                      max_size=20))
def test_xyz_text_of_numbers_and_junk(lines):
    text = "\n".join(" ".join(str(v) for v in row) for row in lines)
    _must_be_cloud_or_input_error(text.encode("utf-8", "surrogatepass"), ".xyz")


_ply_type = st.sampled_from(["float", "double", "uchar", "int", "short", "float32", "int8", "bogus"])
_ply_line = st.one_of(
    st.builds(lambda f: f"format {f} 1.0", st.sampled_from(["ascii", "binary_little_endian",
                                                             "binary_big_endian", "binary"])),
    st.builds(lambda e, n: f"element {e} {n}", st.sampled_from(["vertex", "face", "edge"]),
              st.one_of(st.integers(0, 50), st.just(10**11), st.just(-1))),
    st.builds(lambda t, p: f"property {t} {p}", _ply_type, st.sampled_from(["x", "y", "z", "nx", "red"])),
    st.builds(lambda c, t: f"property list {c} {t} vertex_indices", _ply_type, _ply_type),
    st.just("comment hello"), st.text(max_size=10),
)


@FUZZ
@given(lines=st.lists(_ply_line, max_size=12), body=st.binary(max_size=1500))
def test_ply_headers_from_a_grammar(lines, body):
    """Headers made of real PLY keywords in random orders and counts."""
    data = ("ply\n" + "\n".join(lines) + "\nend_header\n").encode("utf-8", "surrogatepass") + body
    _must_be_cloud_or_input_error(data, ".ply")


_pcd_line = st.one_of(
    st.builds(lambda f: "FIELDS " + " ".join(f), st.lists(st.sampled_from("xyzr"), max_size=5)),
    st.builds(lambda s: "SIZE " + " ".join(s), st.lists(st.sampled_from(["1", "2", "4", "8", "3", "0"]), max_size=5)),
    st.builds(lambda s: "TYPE " + " ".join(s), st.lists(st.sampled_from("FIUX"), max_size=5)),
    st.builds(lambda s: "COUNT " + " ".join(s), st.lists(st.sampled_from(["1", "2", "0"]), max_size=5)),
    st.builds(lambda n: f"POINTS {n}", st.one_of(st.integers(0, 60), st.just(10**11))),
    st.builds(lambda n: f"WIDTH {n}", st.integers(0, 60)),
    st.just("HEIGHT 1"), st.just("VERSION .7"),
)


@FUZZ
@given(lines=st.lists(_pcd_line, max_size=10),
       mode=st.sampled_from(["ascii", "binary", "binary_compressed"]), body=st.binary(max_size=1500))
def test_pcd_headers_from_a_grammar(lines, mode, body):
    data = ("\n".join(lines) + f"\nDATA {mode}\n").encode() + body
    _must_be_cloud_or_input_error(data, ".pcd")


# ----------------------------------------------------------------------------- KITTI .label, poses, calib

import tempfile  # noqa: E402

from bench.data import semantickitti as sk  # noqa: E402

_TMP = Path(tempfile.mkdtemp(prefix="bench-fuzz-kitti-"))


def _write(name: str, data: bytes) -> Path:
    p = _TMP / name
    p.write_bytes(data)
    return p


def _real(rel: str, limit: int | None = None) -> bytes:
    p = SEQ / rel
    if not p.exists():
        pytest.skip(f"{p} is absent")
    b = p.read_bytes()
    return b[:limit] if limit else b


def _check_poses(data: bytes) -> None:
    path = _write("poses.txt", data)
    try:
        P = sk.read_poses(path)
    except InputError as e:
        assert str(path) in str(e)
        return
    assert P.ndim == 3 and P.shape[1:] == (4, 4) and P.shape[0] >= 1 and P.dtype == np.float64
    assert np.isfinite(P).all()
    np.testing.assert_array_equal(P[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (P.shape[0], 4)))
    R = P[:, :3, :3]
    assert np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max() < 1e-2 and (np.linalg.det(R) > 0).all()


def _check_calib(data: bytes) -> None:
    path = _write("calib.txt", data)
    try:
        Tr = sk.read_calib(path)
    except InputError as e:
        assert str(path) in str(e)
        return
    assert Tr.shape == (4, 4) and np.isfinite(Tr).all()
    np.testing.assert_array_equal(Tr[3], [0.0, 0.0, 0.0, 1.0])
    assert np.abs(Tr[:3, :3] @ Tr[:3, :3].T - np.eye(3)).max() < 1e-2
    np.linalg.inv(Tr)  # the reader's promise: usable in inv(Tr) @ ... @ Tr


def _check_label(data: bytes, num_points: int | None) -> None:
    path = _write("x.label", data)
    try:
        sem, inst = sk.read_label(path, num_points)
    except InputError as e:
        assert str(path) in str(e)
        return
    assert sem.dtype == np.uint16 and inst.dtype == np.uint16 and sem.shape == inst.shape
    assert sem.shape[0] * 4 == len(data)
    if num_points is not None:
        assert sem.shape[0] == num_points


@FUZZ
@given(data=st.binary(max_size=1024), n=st.one_of(st.none(), st.integers(0, 300)))
def test_kitti_label_random_bytes(data, n):
    _check_label(data, n)


@FUZZ
@given(cut=st.integers(0, 4000), flips=st.lists(_flip, max_size=6))
def test_kitti_label_cut_and_flipped_real_file(cut, flips):
    real = _real("labels/000000.label", 4000)
    data = _mutate(real, cut, flips)
    _check_label(data, len(real) // 4)


@FUZZ
@given(data=st.binary(max_size=1024))
def test_kitti_poses_and_calib_random_bytes(data):
    _check_poses(data)
    _check_calib(data)


@FUZZ
@given(cut=st.integers(0, 3000), flips=st.lists(_flip, max_size=6))
def test_kitti_poses_cut_and_flipped_real_file(cut, flips):
    _check_poses(_mutate(_real("poses.txt"), cut, flips))


@FUZZ
@given(cut=st.integers(0, 1100), flips=st.lists(_flip, max_size=6))
def test_kitti_calib_cut_and_flipped_real_file(cut, flips):
    _check_calib(_mutate(_real("calib.txt"), cut, flips))


_num = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.sampled_from(["nan", "inf", "1e400",
                 "-0", "1,0", "0x10", ""]))


@FUZZ
@given(rows=st.lists(st.lists(_num, min_size=10, max_size=14), min_size=1, max_size=4),
       key=st.sampled_from(["", "Tr: ", "P0: ", "Tr:"]))
def test_kitti_text_of_odd_numbers(rows, key):
    text = "\n".join(key + " ".join(r) for r in rows).encode()
    _check_poses(text)
    _check_calib(text)


@FUZZ
@given(data=st.binary(max_size=1024))
def test_kitti_dataset_bin_reader_random_bytes(data):
    path = _write("scan.bin", data)
    try:
        scan = sk.read_bin(path)
    except InputError as e:
        assert str(path) in str(e)
        return
    assert scan.dtype == np.float32 and scan.shape == (len(data) // 16, 4)
    assert np.isfinite(scan[:, :3]).all()
