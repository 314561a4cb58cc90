"""``bench list``: the registered methods, one a line: name, kind and what it is in one whole sentence.

Instant: a built-in method is described by its config file alone (its ``describe:`` block gives the kind, the
first sentence of its leading comment what it is; :func:`bench.config.summary`), and an optional extra it needs
is looked up in bench's installed metadata; nothing is imported (no torch, no open3d, no model). A plugin's own
module is imported (its kind and docstring live there). ``--prepares`` adds how each method prepares clouds,
which builds every method from its config (seconds: each method's module is imported).
"""
from __future__ import annotations

import argparse
import json
import re
from importlib import metadata

from .. import registry
from ..config import first_sentence, method_description, method_file, summary


def extra_missing(extra: str) -> str:
    """'' where every distribution that bench's optional extra ``extra`` requires is installed, else which are
    not and the install command. Read from bench's installed metadata (nothing is imported; where bench itself
    is not installed, nothing can be told: '')."""
    try:
        requires = metadata.requires("bench") or []
    except metadata.PackageNotFoundError:
        return ""
    wanted = [re.match(r"[A-Za-z0-9._-]+", r).group(0) for r in requires
              if re.search(rf"extra\s*==\s*['\"]{re.escape(extra)}['\"]", r)]
    gone = []
    for dist in wanted:
        try:
            metadata.version(dist)
        except metadata.PackageNotFoundError:
            gone.append(dist)
    return f"unavailable: {', '.join(gone)} not installed (pip install -e '.[{extra}]')" if gone else ""


def _docstring(cls: type) -> str:
    """The first sentence of a class's own docstring, else of its module's."""
    import inspect
    import sys

    for doc in (cls.__dict__.get("__doc__"), getattr(sys.modules.get(cls.__module__), "__doc__", None)):
        doc = inspect.cleandoc(doc or "")
        if doc:
            return first_sentence(doc.split("\n\n")[0])
    return ""


def _row(name: str, target: str) -> dict:
    """One method's row, from its config file (a built-in) or its class (a plugin)."""
    if name in registry.BUILTIN:
        d = method_description(name)
        path = method_file(name)
        kind, text, why = d.kind, summary(path) if path else "", extra_missing(d.extra) if d.extra else ""
    else:
        cls = registry.resolve(name)
        path = method_file(name)  # the YAML beside the plugin's module, where it has one
        kind, text = cls.kind, (summary(path) if path else "") or _docstring(cls)
        why = getattr(cls, "unavailable", lambda: "")()  # an optional dependency that is not installed
    return {"name": name, "kind": kind, "description": text + (f" ({why})" if why else ""), "target": target}


def _prepares(name: str) -> str:
    """How method ``name`` prepares clouds, as configured (a peer's preparation depends on its settings)."""
    from ..factory import create

    try:
        return create(name).prepares
    except Exception:  # noqa: BLE001 - listing never fails on one method's config
        return registry.resolve(name).prepares


def cmd_list(args: argparse.Namespace) -> int:
    rows = []
    for name, target in sorted(registry.available().items()):
        try:
            row = _row(name, target)
            if getattr(args, "prepares", False):
                row["prepares"] = _prepares(name)
        except Exception as e:  # noqa: BLE001 - a broken plugin is listed, not fatal
            row = {"name": name, "kind": "broken", "description": f"{type(e).__name__}: {e}", "target": target}
        rows.append(row)
    if getattr(args, "json", False):
        print(json.dumps(rows))
        return 0
    width = max(len(r["name"]) for r in rows) + 2
    for r in rows:
        print(f"{r['name']:{width}s}{r['kind']:10s}{r['description']}")
        if r.get("prepares"):
            print(f"{'':{width}s}{'':10s}prepares: {r['prepares']}")
    return 0
