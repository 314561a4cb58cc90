"""bench.checkpoint: atomic, key-checked checkpoints; pickled code is refused before it runs."""
from __future__ import annotations

import os
import pickle

import pytest
import torch

from bench.checkpoint import CheckpointError, load_checkpoint, save_checkpoint


def _state():
    g = torch.Generator().manual_seed(3)
    lin = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(lin.parameters(), lr=1e-3)
    lin(torch.randn(4, 3, generator=g)).sum().backward()
    opt.step()
    return {"step": 7, "model": lin.state_dict(), "optim": opt.state_dict(),
            "rng": torch.get_rng_state(), "best": 0.25, "history": [1.0, 0.5]}


def test_round_trip_model_optimizer_rng(tmp_path):
    state = _state()
    path = save_checkpoint(tmp_path / "ck" / "last.pt", state, key="abc")
    got = load_checkpoint(path, key="abc")
    assert got["step"] == 7 and got["history"] == [1.0, 0.5]
    for k, v in state["model"].items():
        assert torch.equal(got["model"][k], v)
    assert torch.equal(got["rng"], state["rng"])
    assert got["optim"]["state"][0]["exp_avg"].shape == (2, 3)
    assert [p.name for p in path.parent.iterdir()] == ["last.pt"]  # no temp file left


def test_wrong_key_truncated_missing_and_foreign(tmp_path):
    path = save_checkpoint(tmp_path / "a.pt", _state(), key="abc")
    with pytest.raises(CheckpointError, match=rf"{path}.*another config"):
        load_checkpoint(path, key="xyz")
    blob = path.read_bytes()
    (tmp_path / "t.pt").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(CheckpointError, match=r"t\.pt is truncated or corrupt"):
        load_checkpoint(tmp_path / "t.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "none.pt")
    torch.save({"w": torch.ones(2)}, tmp_path / "plain.pt")  # someone else's state dict
    with pytest.raises(CheckpointError, match="not a bench checkpoint"):
        load_checkpoint(tmp_path / "plain.pt")


class _Payload:
    """Unpickling this calls os.system: it would create ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("container", ["torch_zip", "raw_pickle"])
def test_pickled_code_is_refused_and_never_runs(tmp_path, container):
    marker = tmp_path / "PAYLOAD_RAN"
    evil = tmp_path / "evil.pt"
    blob = {"format": 1, "key": "abc", "payload": {"model": _Payload(marker)}}
    if container == "torch_zip":
        torch.save(blob, evil)
    else:
        evil.write_bytes(pickle.dumps(blob, protocol=2))
    # the crafted file really is armed: a plain unpickle would run it
    pickle.loads(pickle.dumps(_Payload(tmp_path / "control")))
    assert (tmp_path / "control").exists()

    with pytest.raises(CheckpointError, match=rf"{evil} holds pickled code.*refused.*system"):
        load_checkpoint(evil)
    assert not marker.exists()
