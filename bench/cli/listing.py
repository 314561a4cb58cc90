"""``bench list``: the registered methods, each with its kind, a one-line description and how it
prepares clouds.
"""
from __future__ import annotations

import argparse
import json

from .. import registry
from ..config import conf_dir
from ..factory import create


def describe(name: str, cls: type) -> str:
    """A method's one-line description: the first comment line of its config file, else the
    first line of its own class docstring, else of its module's docstring."""
    import inspect
    import sys as _sys

    path = conf_dir() / "method" / f"{name}.yaml"
    if path.exists():
        first = path.read_text().splitlines()[:1]
        if first and first[0].startswith("#"):
            return first[0].lstrip("# ").strip()
    for doc in (cls.__dict__.get("__doc__"), getattr(_sys.modules.get(cls.__module__), "__doc__", None)):
        doc = inspect.cleandoc(doc or "")
        if doc:
            return " ".join(doc.split("\n\n")[0].split())[:160]
    return ""


def cmd_list(args: argparse.Namespace) -> int:
    rows = []
    for name in registry.list_methods():
        try:
            cls = registry.resolve(name)
            try:  # as configured (a peer's preparation depends on its settings); no model is built
                prepares = create(name).prepares
            except Exception:  # noqa: BLE001 - listing never fails on one method's config
                prepares = cls.prepares
            why = getattr(cls, "unavailable", lambda: "")()  # an optional extra that is not installed
            desc = describe(name, cls) + (f" ({why})" if why else "")
            rows.append({"name": name, "kind": cls.kind, "prepares": prepares, "description": desc,
                         "target": registry.available()[name]})
        except Exception as e:  # a broken plugin is listed, not fatal
            rows.append({"name": name, "kind": "broken", "prepares": "", "description": f"{type(e).__name__}: {e}",
                         "target": registry.available()[name]})
    if getattr(args, "json", False):
        print(json.dumps(rows))
        return 0
    for r in rows:
        print(f"{r['name']:20s} {r['kind']:9s} {r['description']}")
        if r["prepares"]:
            print(f"{'':20s} {'':9s} prepares: {r['prepares']}")
    return 0
