"""``reports/README.md``'s index: every rendered report under a folder, with the commit and
preset that made it, read from the ``report.json`` each render writes beside its files.

``bench report --index reports`` rewrites the part of ``reports/README.md`` between the
``<!-- index:start -->`` and ``<!-- index:end -->`` markers (appended when absent); the rest of
the file (what each report is about) stays as written.
"""
from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path
from typing import Any, Iterable

from ..api import BenchError
from ..cache import atomic_write_text

START, END = "<!-- index:start -->", "<!-- index:end -->"


def manifest(out: Path, title: str, runs: Iterable, paths: Iterable[Path], command: str) -> Path:
    """Write ``<out>/report.json``: what this render is, its suites, commits, presets and files."""
    runs = list(runs)
    data: dict[str, Any] = {
        "title": title,
        "command": command,
        "rendered": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "commits": sorted({r.data.tags.get("bench.git_commit", "")[:12] for r in runs} - {""}),
        "dirty": any(r.data.tags.get("bench.git_dirty") == "true" for r in runs),
        "presets": sorted({r.data.params.get("preset.name", "") for r in runs} - {""}),
        "suites": [r.info.run_id for r in runs],
        "files": sorted(Path(p).name for p in paths),
    }
    return atomic_write_text(Path(out) / "report.json", json.dumps(data, indent=1) + "\n")


def index_lines(root: Path) -> list[str]:
    """The index table of every ``report.json`` under ``root``."""
    rows = []
    for path in sorted(Path(root).rglob("report.json")):
        try:
            m = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise BenchError(f"{path}: not a report manifest ({e})") from None
        folder = path.parent.relative_to(root).as_posix() or "."
        rows.append(f"| `{folder}/` | {m.get('title', '')} | {', '.join(m.get('presets', [])) or '?'} | "
                    f"{', '.join(m.get('commits', [])) or '?'}{' (dirty)' if m.get('dirty') else ''} | "
                    f"{m.get('rendered', '')} | `{m.get('command', '')}` |")
    head = ["Rendered reports (from each folder's `report.json`; rebuilt by `bench report --index reports`):", "",
            "| folder | what | preset | commit | rendered | command |", "|---|---|---|---|---|---|"]
    return head + (rows or ["| (none) | | | | | |"])


def update_readme(root: str | Path) -> Path:
    """Rewrite the index section of ``<root>/README.md`` (created when absent)."""
    root = Path(root)
    if not root.is_dir():
        raise BenchError(f"bench report --index {root}: not a folder")
    readme = root / "README.md"
    text = readme.read_text() if readme.exists() else f"# {root.name}/\n"
    block = "\n".join([START, *index_lines(root), END])
    if START in text and END in text:
        before, rest = text.split(START, 1)
        text = before + block + rest.split(END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    return atomic_write_text(readme, text)
