"""bench.cache: truncated or stale files are detected with their path and rebuilt;
a write that fails midway leaves neither a half file nor a temp file."""
from __future__ import annotations

import os

import pytest
import torch

from bench import cache


def _build_counter():
    calls = []

    def build():
        calls.append(1)
        return {"x": torch.arange(1000.0), "n": len(calls)}

    return build, calls


def test_truncated_cache_is_reported_with_path_and_rebuilt(tmp_path):
    path = tmp_path / "d" / "pairs.pt"
    build, calls = _build_counter()
    first = cache.cached(path, "k1", build)
    assert len(calls) == 1 and cache.cached(path, "k1", build)["n"] == 1 and len(calls) == 1
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) // 3])  # a kill by a tool that does not write atomically
    warnings = []
    again = cache.cached(path, "k1", build, warn=warnings.append)
    assert len(calls) == 2 and again["n"] == 2
    assert torch.equal(again["x"], first["x"])
    assert len(warnings) == 1 and str(path) in warnings[0] and "unreadable" in warnings[0]
    assert cache.load(path, "k1")["n"] == 2  # the rebuilt file is whole


def test_garbage_and_foreign_files_are_rebuilt(tmp_path):
    build, calls = _build_counter()
    path = tmp_path / "c.pt"
    path.write_bytes(os.urandom(300))
    warnings = []
    cache.cached(path, "k", build, warn=warnings.append)
    torch.save([1, 2, 3], path)  # a torch file that is not ours
    cache.cached(path, "k", build, warn=warnings.append)
    assert len(calls) == 2
    assert "unreadable" in warnings[0] and "not a bench cache file" in warnings[1]


def test_mismatched_key_is_rebuilt(tmp_path):
    build, calls = _build_counter()
    path = tmp_path / "c.pt"
    cache.cached(path, "old", build)
    warnings = []
    out = cache.cached(path, "new", build, warn=warnings.append)
    assert len(calls) == 2 and out["n"] == 2
    assert "another config" in warnings[0] and "'old'" in warnings[0] and str(path) in warnings[0]
    with pytest.raises(cache.CacheError, match="another config"):
        cache.load(path, "old")


def test_exception_mid_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "c.pt"
    cache.save(path, {"v": 1}, "k")
    real_fsync = os.fsync

    def boom(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError, match="No space"):
        cache.save(path, {"v": 2}, "k")
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert cache.load(path, "k") == {"v": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pt"]


def test_build_failure_leaves_nothing(tmp_path):
    path = tmp_path / "sub" / "c.pt"

    def build():
        raise KeyboardInterrupt  # Ctrl-C during a long build

    with pytest.raises(KeyboardInterrupt):
        cache.cached(path, "k", build)
    assert not path.exists()
    assert not path.parent.exists() or not any(path.parent.iterdir())


def test_kill_mid_write_in_subprocess_leaves_old_file(tmp_path):
    """SIGKILL a process while it rewrites a large cache file: the file on disk is
    the old one or the new one, whole, and loads."""
    import signal
    import subprocess
    import sys
    import time

    path = tmp_path / "big.pt"
    cache.save(path, {"v": torch.zeros(10)}, "k")
    code = (
        "import torch, sys\n"
        "from bench import cache\n"
        "print('go', flush=True)\n"
        "for i in range(1000):\n"
        f"    cache.save({str(path)!r}, {{'v': torch.full((2_000_000,), float(i))}}, 'k')\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"go"
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    v = cache.load(path, "k")["v"]
    assert v.numel() in (10, 2_000_000) and torch.all(v == v[0])


def test_temp_files_of_killed_writers_are_swept(tmp_path):
    """A SIGKILL mid-write leaves `.name.XXXX.tmp`; the next write of that file
    removes it once it is old (a young one may be a concurrent writer's)."""
    import time

    path = tmp_path / "c.pt"
    stale = tmp_path / ".c.pt.abc123.tmp"
    young = tmp_path / ".c.pt.def456.tmp"
    other = tmp_path / ".d.pt.abc123.tmp"
    for p in (stale, young, other):
        p.write_bytes(b"half a file")
    old = time.time() - 2 * cache.STALE_TEMP_S
    os.utime(stale, (old, old))
    os.utime(other, (old, old))
    cache.save(path, {"v": 1}, "k")
    assert not stale.exists() and young.exists() and other.exists()
    assert cache.load(path, "k") == {"v": 1}
