"""What a bench run records beside its results: config params flattened for MLflow, a suite's
identity (its config less the keys that change nothing measured), provenance tags, and a cell as
read back."""
from __future__ import annotations

import json
import math
import os
import platform
import socket
import subprocess
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping

SUITE_TAG = "bench.kind"
CELL_TAG = "bench.cell"
PARAM_MAX = 6000


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested config -> ``{"a.b": "value"}`` strings (MLflow params)."""
    out: dict[str, str] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flatten(v, key + "."))
        else:
            s = json.dumps(v, default=str) if not isinstance(v, str) else v
            out[key] = s[:PARAM_MAX]
    return out


#: suite params that say nothing about what was measured (left out of a suite's identity)
NOT_IDENTITY = ("seed", "sweep_id", "group_id", "jobs", "share_models", "workdir", "tracking_uri", "progress", "resume")


def identity(params: Mapping[str, str]) -> tuple:
    """A suite's config (its logged params, :func:`flatten`) less the keys that do not change what it measures."""
    return tuple(sorted((k, v) for k, v in params.items() if k.split(".")[0] not in NOT_IDENTITY))


def provenance(seed: int | None = None) -> dict[str, str]:
    """Git commit, package versions, seed and host: tags of every run."""
    tags: dict[str, str] = {"bench.host": socket.gethostname(), "bench.python": platform.python_version()}
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5)
        if commit.returncode == 0:
            tags["bench.git_commit"] = commit.stdout.strip()
            tags["mlflow.source.git.commit"] = commit.stdout.strip()
            tags["bench.git_dirty"] = str(bool(dirty.stdout.strip())).lower()
    except (OSError, subprocess.SubprocessError):
        pass
    for pkg in ("bench", "torch", "numpy", "scipy", "open3d", "kiss-icp", "mlflow", "hydra-core", "pandas"):
        try:
            tags[f"bench.version.{pkg}"] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            tags[f"bench.version.{pkg}"] = "missing"
    if seed is not None:
        tags["bench.seed"] = str(seed)
    # MLflow's own system tags, so its UI shows source, commit and user as for any MLflow run
    import getpass

    tags["mlflow.source.name"] = "bench run"
    tags["mlflow.source.type"] = "LOCAL"
    try:
        tags["mlflow.user"] = getpass.getuser()
    except (KeyError, OSError):  # no passwd entry (some containers)
        tags["mlflow.user"] = os.environ.get("USER", "unknown")
    return tags


@dataclass
class Cell:
    run_id: str
    key: str
    status: str
    metrics: dict[str, float]


def finite(metrics: Mapping[str, float]) -> dict[str, float]:
    """Drop NaN/inf values (kept out of MLflow; a missing metric reads as 'n/a')."""
    return {k: float(v) for k, v in metrics.items() if v is not None and math.isfinite(float(v))}
