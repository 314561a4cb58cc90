"""bench.io: real files read right (peer-checked against Open3D and numpy), every
malformed file refused with an InputError that names it and says what is wrong."""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from bench.api import InputError
from bench.io import lzf_decompress, parse_cloud, read_cloud

DATA = Path(__file__).parents[2] / "shared" / "data"
PAIRS = DATA / "pairs"
KITTI_SCAN = DATA / "semantickitti" / "sequences" / "00" / "velodyne" / "000000.bin"

needs_data = pytest.mark.skipif(not PAIRS.exists(), reason="shared/data is absent")


def _cloud(n: int = 200, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 3)) * np.array([3.0, 2.0, 1.0])


# ----------------------------------------------------------------------------- real files


@needs_data
@pytest.mark.parametrize("rel", ["small_gicp_outdoor/source.ply", "small_gicp_outdoor/target.ply",
                                 "stanford_bunny/bun000_binary.ply", "stanford_bunny/bun045_binary.ply"])
def test_real_ply_matches_open3d(rel):
    o3d = pytest.importorskip("open3d")
    path = PAIRS / rel
    got = read_cloud(path)
    ref = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    assert got.dtype == np.float64 and got.shape == ref.shape and got.shape[0] > 30000
    np.testing.assert_array_equal(got, ref)


@needs_data
def test_real_npy_and_kitti_bin():
    src = read_cloud(PAIRS / "3dmatch_demo" / "src.npy")
    np.testing.assert_array_equal(src, np.load(PAIRS / "3dmatch_demo" / "src.npy"))
    assert src.shape == (15953, 3)
    if KITTI_SCAN.exists():
        scan = read_cloud(KITTI_SCAN)
        raw = np.fromfile(KITTI_SCAN, dtype=np.float32).reshape(-1, 4)
        np.testing.assert_array_equal(scan, raw[:, :3].astype(np.float64))
        assert scan.shape == (124668, 3)


# ----------------------------------------------------------------------------- writers round trip


@pytest.mark.parametrize("ascii_", [True, False])
@pytest.mark.parametrize("ext", ["ply", "pcd"])
def test_open3d_written_files_round_trip(tmp_path, ext, ascii_):
    o3d = pytest.importorskip("open3d")
    pts = _cloud(500)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.colors = o3d.utility.Vector3dVector(np.random.default_rng(1).random((500, 3)))  # extra fields
    path = tmp_path / f"c.{ext}"
    assert o3d.io.write_point_cloud(str(path), pc, write_ascii=ascii_)
    tol = 1e-4 if ascii_ else 0.0  # Open3D writes ascii with limited digits
    want = pts.astype(np.float32) if (ext == "pcd" and not ascii_) else pts  # binary PCD: float32
    np.testing.assert_allclose(read_cloud(path), want.astype(np.float64), atol=tol, rtol=0)


def test_open3d_binary_compressed_pcd(tmp_path):
    o3d = pytest.importorskip("open3d")
    pts = _cloud(2000)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    path = tmp_path / "c.pcd"
    assert o3d.io.write_point_cloud(str(path), pc, write_ascii=False, compressed=True)
    assert b"DATA binary_compressed" in path.read_bytes()[:400]
    np.testing.assert_allclose(read_cloud(path), pts.astype(np.float32), rtol=0, atol=0)


def _ply_binary(pts: np.ndarray, order: str, xyz_type: str = "float", extra_face: bool = False) -> bytes:
    head = [f"ply", f"format binary_{order}_endian 1.0", "comment test"]
    if extra_face:  # an element with a list property BEFORE the vertices
        head += ["element face 2", "property list uchar int vertex_indices"]
    head += [f"element vertex {len(pts)}", f"property {xyz_type} x", "property uchar red",
             f"property {xyz_type} y", f"property {xyz_type} z", "end_header"]
    e = "<" if order == "little" else ">"
    c = "f" if xyz_type == "float" else "d"
    body = b""
    if extra_face:
        body += struct.pack(f"{e}B3i", 3, 0, 1, 2) + struct.pack(f"{e}B4i", 4, 0, 1, 2, 3)
    for x, y, z in pts:
        body += struct.pack(f"{e}{c}B{c}{c}", x, 7, y, z)
    return ("\n".join(head) + "\n").encode() + body


@pytest.mark.parametrize("order", ["little", "big"])
@pytest.mark.parametrize("xyz_type", ["float", "double"])
def test_binary_ply_endianness_types_and_skipped_properties(order, xyz_type):
    pts = _cloud(50)
    got = parse_cloud(_ply_binary(pts, order, xyz_type), ".ply", "t.ply")
    want = pts.astype(np.float32) if xyz_type == "float" else pts
    np.testing.assert_array_equal(got, want.astype(np.float64))


def test_binary_ply_with_list_element_before_vertices():
    pts = _cloud(20)
    got = parse_cloud(_ply_binary(pts, "big", "double", extra_face=True), ".ply", "t.ply")
    np.testing.assert_array_equal(got, pts)


def test_ascii_ply_with_crlf_and_comments():
    pts = _cloud(10)
    head = "ply\r\nformat ascii 1.0\r\ncomment hi\r\nelement vertex 10\r\nproperty float x\r\n" \
           "property float y\r\nproperty float z\r\nproperty int label\r\nend_header\r\n"
    body = "".join(f"{float(x)!r} {float(y)!r} {float(z)!r} 3\r\n" for x, y, z in pts)
    np.testing.assert_array_equal(parse_cloud((head + body).encode(), ".ply", "t.ply"), pts)


def test_npy_wide_and_integer_arrays(tmp_path):
    wide = np.c_[_cloud(30), np.arange(30.0)]
    np.save(tmp_path / "w.npy", wide)
    np.testing.assert_array_equal(read_cloud(tmp_path / "w.npy"), wide[:, :3])
    ints = (np.random.default_rng(0).integers(-100, 100, size=(30, 3))).astype(np.int16)
    np.save(tmp_path / "i.npy", ints)
    np.testing.assert_array_equal(read_cloud(tmp_path / "i.npy"), ints.astype(np.float64))


def test_xyz_text_with_comments_and_extra_columns(tmp_path):
    pts = _cloud(40)
    lines = ["# x y z r g b", ""] + [f"{float(x)!r} {float(y)!r}\t{float(z)!r} 1 2 3" for x, y, z in pts]
    (tmp_path / "c.xyz").write_text("\n".join(lines) + "\n")
    np.testing.assert_array_equal(read_cloud(tmp_path / "c.xyz"), pts)


def test_lzf_known_stream():
    # literal "abc" (ctrl 2) then back reference: length 3+2=5... ctrl=(3<<5)|0, offset byte 2 -> ref op-3
    stream = bytes([2]) + b"abc" + bytes([(3 << 5) | 0, 2])
    assert lzf_decompress(stream, 8) == b"abcabcab"
    with pytest.raises(InputError, match="out of bounds"):
        lzf_decompress(bytes([(1 << 5), 9]), 3)


# ----------------------------------------------------------------------------- bad inputs


def _good_ply() -> bytes:
    return _ply_binary(_cloud(50), "little")


def _bad_cases() -> list[tuple[str, bytes, str]]:
    good_ply = _good_ply()
    header_end = good_ply.index(b"end_header\n") + len(b"end_header\n")
    flat = np.c_[np.arange(10.0), 2 * np.arange(10.0), np.zeros(10)]
    nan_pts = _cloud(10)
    nan_pts[3, 1] = np.nan
    inf_pts = _cloud(10)
    inf_pts[0, 0] = np.inf
    import io

    def npy(a):
        b = io.BytesIO()
        np.save(b, a, allow_pickle=True)
        return b.getvalue()

    pcd_head = b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 10\nHEIGHT 1\nPOINTS 10\n"
    return [
        ("trunc.ply", good_ply[: header_end + 100], "truncated"),
        ("header_only.ply", good_ply[:header_end - 5], "truncated|no end of header"),
        ("magic.ply", b"plx\n" + good_ply[4:], "wrong header"),
        ("fmt.ply", good_ply.replace(b"binary_little_endian", b"binary_middle_endian"), "format"),
        ("noz.ply", good_ply.replace(b"property float z", b"property float w"), "no 'z'"),
        ("novertex.ply", b"ply\nformat ascii 1.0\nelement face 0\nend_header\n", "no 'vertex'"),
        ("count.ply", good_ply.replace(b"element vertex 50", b"element vertex -5"), "not a non-negative"),
        ("ascii_short.ply", b"ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                            b"property float z\nend_header\n1 2 3\n4 5 6\n", "truncated"),
        ("ascii_word.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                           b"property float z\nend_header\n1 2 3\n4 five 6\n7 8 1\n", "not a number"),
        ("empty.ply", b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                      b"property float z\nend_header\n", "no points"),
        ("nan.xyz", "\n".join(" ".join(repr(float(v)) for v in p) for p in nan_pts).encode(), "NaN or infinite"),
        ("inf.npy", npy(inf_pts), "NaN or infinite"),
        ("two.xyz", b"0 0 0\n1 1 1\n", "at least 3"),
        ("same.xyz", b"1 2 3\n1 2 3\n1 2 3\n1 2 3\n", "identical"),
        ("line.npy", npy(flat), "collinear"),
        ("cols.xyz", b"1 2 3\n4 5\n", "wrong shape"),
        ("words.xyz", b"a b c\n", "not three numbers"),
        ("binary.xyz", b"\xff\xfe\x00\x01", "not a text file"),
        ("empty.xyz", b"# nothing\n\n", "no points"),
        ("shape.npy", npy(np.zeros((10, 2))), "wrong shape"),
        ("1d.npy", npy(np.zeros(12)), "wrong shape"),
        ("obj.npy", npy(np.array([{"a": 1}], dtype=object)), "pickle"),
        ("cplx.npy", npy(np.zeros((5, 3), dtype=complex)), "wrong dtype"),
        ("trunc.npy", npy(_cloud(100))[:-40], "truncated"),
        ("notnpy.npy", b"hello world", "not a .npy"),
        ("scan.bin", np.zeros(10, dtype=np.float32).tobytes() + b"\x00\x00", "multiple of 16"),
        ("empty.bin", b"", "no points"),
        ("pcd_nodata.pcd", pcd_head, "no end of header|truncated"),
        ("pcd_trunc.pcd", pcd_head + b"DATA binary\n" + b"\x00" * 50, "truncated"),
        ("pcd_ascii_short.pcd", pcd_head + b"DATA ascii\n1 2 3\n", "truncated"),
        ("pcd_mode.pcd", pcd_head + b"DATA zip\n", "unknown DATA"),
        ("pcd_noy.pcd", pcd_head.replace(b"x y z", b"x q z") + b"DATA ascii\n", "no 'y'"),
        ("pcd_lens.pcd", pcd_head.replace(b"SIZE 4 4 4", b"SIZE 4 4") + b"DATA ascii\n", "differ in length"),
        ("pcd_type.pcd", pcd_head.replace(b"TYPE F F F", b"TYPE F F Q") + b"DATA ascii\n", "unknown type"),
        ("pcd_comp.pcd", pcd_head + b"DATA binary_compressed\n" + struct.pack("<II", 10, 120) + b"\x00" * 10,
         "corrupt compressed|out of bounds|truncated"),
    ]


@pytest.mark.parametrize("fname,data,why", _bad_cases(), ids=[c[0] for c in _bad_cases()])
def test_bad_files_raise_input_error_naming_file(tmp_path, fname, data, why):
    path = tmp_path / fname
    path.write_bytes(data)
    with pytest.raises(InputError, match=why) as info:
        read_cloud(path)
    assert str(path) in str(info.value)


def test_unknown_suffix_missing_file_and_directory(tmp_path):
    (tmp_path / "c.obj").write_text("v 1 2 3\n")
    with pytest.raises(InputError, match="unknown point-cloud suffix '.obj'"):
        read_cloud(tmp_path / "c.obj")
    with pytest.raises(InputError, match="no such file"):
        read_cloud(tmp_path / "missing.ply")
    (tmp_path / "d.ply").mkdir()
    with pytest.raises(InputError, match="directory"):
        read_cloud(tmp_path / "d.ply")


def test_cli_register_refuses_a_bad_file_with_exit_2(tmp_path, capsys):
    from bench.cli import main

    good = tmp_path / "good.xyz"
    good.write_text("\n".join(f"{x} {y} {z}" for x, y, z in _cloud(50)))
    bad = tmp_path / "bad.ply"
    bad.write_bytes(_good_ply()[:300])
    assert main(["register", str(bad), str(good), "--method", "identity"]) == 2
    err = capsys.readouterr().err
    assert f"bench: error: {bad}: truncated" in err and "Traceback" not in err
    assert main(["register", str(good), str(good), "--method", "identity", "--json"]) == 0
    assert '"T_tgt_src"' in capsys.readouterr().out
