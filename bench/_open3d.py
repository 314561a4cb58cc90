"""``import open3d`` without its web viewer: Open3D 0.20's ``open3d/__init__.py`` imports
``open3d.visualization``, whose ``__init__`` imports ``draw_plotly`` and with it plotly and dash (a
third of Open3D's import time, 0.3-1 s on a loaded 2-core machine) that registration never uses.

:func:`load` puts a stand-in for ``open3d.visualization.draw_plotly`` in ``sys.modules`` before the first
``import open3d``: every name Open3D takes from it is a function that imports the real module on its first
call (then the real functions are put back on ``open3d.visualization``). Where Open3D is already imported, or
a build does not import that module, nothing changes. Nothing else about Open3D is touched.
"""
from __future__ import annotations

import importlib
import sys
import types

#: the module Open3D imports at start-up for its plotly/dash viewer alone
VIEWER = "open3d.visualization.draw_plotly"


class _LazyViewer(types.ModuleType):
    """The stand-in: each attribute a function that runs the real module's function of that name."""

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)

        def call(*args, **kwargs):
            return getattr(real_viewer(), name)(*args, **kwargs)

        call.__name__ = call.__qualname__ = name
        call.__doc__ = f"open3d.visualization.{name}, imported on first use (bench._open3d)"
        self.__dict__.setdefault("_handed_out", set()).add(name)
        return call


def real_viewer() -> types.ModuleType:
    """The real ``draw_plotly`` module (imported now if the stand-in is still in place); the names Open3D took
    from the stand-in are set to the real functions on ``open3d.visualization``."""
    mod = sys.modules.get(VIEWER)
    if not isinstance(mod, _LazyViewer):
        return mod if mod is not None else importlib.import_module(VIEWER)
    handed = mod.__dict__.get("_handed_out", set())
    del sys.modules[VIEWER]
    real = importlib.import_module(VIEWER)
    vis = sys.modules.get("open3d.visualization")
    if vis is not None:
        for name in handed:
            if hasattr(real, name):
                setattr(vis, name, getattr(real, name))
    return real


def load() -> types.ModuleType:
    """``open3d``, imported without plotly and dash where it is not imported yet."""
    if "open3d" in sys.modules:
        return sys.modules["open3d"]
    placed = VIEWER not in sys.modules
    if placed:
        sys.modules[VIEWER] = _LazyViewer(VIEWER)
    try:
        import open3d
    except BaseException:
        if placed and isinstance(sys.modules.get(VIEWER), _LazyViewer):
            del sys.modules[VIEWER]
        raise
    return open3d
