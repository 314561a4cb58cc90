"""Config files are data: ``bench/conf/``.

* ``config.yaml``: the suite (``methods``, ``datasets``, ``seed``, ``preset``, ...).
* ``preset/<quick|paper>.yaml``: global sizes (evaluation batch, ...).
* ``method/<name>.yaml``: the keyword arguments of method ``<name>``'s constructor,
  plus an optional ``presets:`` mapping ``{quick: {...}, paper: {...}}`` whose
  entry for the active preset is merged on top. A preset file (``preset/quick.yaml``,
  ``preset/paper.yaml``) is a selector: it names which ``presets:`` entry every
  method and data file applies, and holds the few suite-wide sizes (evaluation batch).
* ``data/<name>.yaml``: the builder config of dataset ``<name>``, same ``presets:``
  rule.
* ``include: <path>`` (relative to ``bench/conf``, e.g. ``base/naricp.yaml``): a file
  that shares most of its keys with others holds only what differs; the included file
  is merged first, ``presets:`` entries included, and the including file's keys win.
* A method registered by another package (entry point ``bench.methods``) needs no
  file here: ``<name>.yaml`` beside the module that defines its class is used, else
  the constructor's defaults.
* ``describe: {label, group, order}`` in a method file says how tables show the method
  (:class:`Description`, :func:`method_description`), plus ``extra: <name>`` where the method needs an
  optional extra of bench (``pip install -e '.[<name>]'``); it is never a constructor argument. The first
  sentence of a file's leading comment is what it is (:func:`summary`: ``bench list``, ``bench run --help``).

* ``experiment/<name>.yaml``: one suite (or, with ``tables:``, a list of suites); an experiment says only what
  differs from the experiment it names first in its defaults list (``defaults: [naricp_claim, ...]``).
* ``protocol/<role>/<paper|realistic>.yaml``: the paper regime, written once, placed by an experiment's defaults
  list where it applies: ``teacher`` (a teacher's or a NAR model's cut-off) and ``g_icp`` (that and G-ICP's
  regulariser) on a method, ``- /protocol/teacher@method_overrides.p2p_icp: paper``; ``centroids`` (street_sim,
  kitti_objects) and ``synthetic`` on a dataset, ``- /protocol/centroids@data_overrides.street_sim: paper``.
  ``realistic`` is what the method and data files do without a protocol (tests/test_protocols.py).
* ``bands/<kept>.yaml``: which distance bands a centroid dataset keeps,
  ``- /bands@data_overrides.street_sim.bands: "11.3"`` (a twin swaps it with ``override``).

User overrides on the command line: ``+method_overrides.<name>.<key>=value`` and
``+data_overrides.<name>.<key>=value``, merged last.

The suite itself is composed by hydra (:func:`compose`, what ``bench run`` does with its overrides);
:func:`experiment_tables` answers which table experiments a tables experiment (``experiment=paper``) lists.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

from . import registry
from .errors import BenchError
from .schema import validate

if TYPE_CHECKING:
    from omegaconf import DictConfig


def conf_dir() -> Path:
    return Path(__file__).resolve().parent / "conf"


def compose(overrides: Sequence[str]) -> DictConfig:
    """The suite config with hydra ``overrides`` applied (errors as BenchError)."""
    from hydra import compose as h_compose  # hydra is heavy: imported when a suite is composed
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from hydra.errors import MissingConfigException

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            return h_compose("config", overrides=list(overrides))
    except MissingConfigException as e:  # preset=fast, experiment=algoritms: say what there is
        raise BenchError(_no_such_option(e)) from None
    except Exception as e:  # hydra's override / composition errors
        raise BenchError(f"bad override: {str(e).splitlines()[0]}") from None


def _no_such_option(e) -> str:
    """The message of hydra's missing-option error: the override, the file it looked for, the close names and
    every option of the group."""
    import difflib

    group, _, option = str(e.missing_cfg_file or "").rpartition("/")
    options = sorted(e.options or [])
    if not group or not options:
        return f"bad override: {str(e).splitlines()[0]}"
    close = difflib.get_close_matches(option, options, n=3, cutoff=0.5)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    return (f"{group}={option}: no such {group} (no file bench/conf/{group}/{option}.yaml).{hint} "
            f"Valid {group} values: {', '.join(options)}")


def experiment_tables(name: str) -> list[str]:
    """The table experiments that experiment ``name`` (``bench/conf/experiment/<name>.yaml``) lists under
    ``tables:``, in order, each once; empty when it lists none (an ordinary experiment) or has no file."""
    if not (conf_dir() / "experiment" / f"{name}.yaml").exists():
        return []
    out: list[str] = []
    for entry in validate(compose([f"experiment={name}"])).get("tables") or []:
        t = entry if isinstance(entry, str) else entry.get("experiment")
        if t and t not in out:
            out.append(t)
    return out


def _chain(path: Path, load: Callable[[Path], Any], seen: tuple[Path, ...] = ()) -> list[Any]:
    """A config file and the files its ``include:`` names (one file or a list, each with its own chain, in its
    order), each read by ``load`` (its ``include`` key removed), included first."""
    if path in seen:
        raise BenchError(f"config {path}: include cycle through {', '.join(str(p) for p in seen)}")
    cfg = load(path)
    inc = cfg.pop("include", None) if "include" in cfg else None
    if inc is None:
        return [cfg]
    out: list[Any] = []
    for one in ([inc] if isinstance(inc, str) else list(inc)):
        base_path = conf_dir() / str(one)
        if not base_path.exists():
            raise BenchError(f"config {path}: include {one!r} not found (looked for {base_path})")
        out += _chain(base_path, load, (*seen, path))
    return [*out, cfg]


def _read(path: Path) -> Any:
    """A config file with its ``include:`` chain merged in (included first)."""
    from omegaconf import OmegaConf  # imported where a config is merged: describing a method reads YAML alone

    return OmegaConf.merge(*_chain(path, OmegaConf.load))


def _yaml(path: Path) -> dict:
    """A YAML file as plain data (libyaml's parser where it is built in: ``bench list`` reads every method file)."""
    import yaml

    return yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {}


def _plugin_config(name: str) -> Path | None:
    """``<name>.yaml`` beside the module of an outside method's class (None: built-in or none)."""
    import inspect

    table = registry.available()
    if name not in table or name in registry.BUILTIN:
        return None
    path = Path(inspect.getfile(registry.resolve(name))).with_name(f"{name}.yaml")
    return path if path.exists() else None


def method_file(name: str) -> Path | None:
    """Method ``name``'s config file: ``bench/conf/method/<name>.yaml``, else a plugin's own file
    (None: a plugin without one, or no such file)."""
    path = conf_dir() / "method" / f"{name}.yaml"
    if not path.exists() and name in registry.available() and name not in registry.BUILTIN:
        return _plugin_config(name)
    return path if path.exists() else None


def _load_group(group: str, name: str, preset: str, overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    path = conf_dir() / group / f"{name}.yaml"
    if group == "method" and not path.exists() and name in registry.available() and name not in registry.BUILTIN:
        found = _plugin_config(name)  # a plugin: its own file, or its constructor's defaults
        if found is None:
            return dict(overrides or {})
        path = found
    if not path.exists():
        known = sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))
        raise BenchError(f"no config {path} for {group} {name!r}; known: {', '.join(known)}")
    from omegaconf import OmegaConf

    cfg = _read(path)
    if group == "method" and DESCRIBE in cfg:  # how tables show it: not a constructor argument
        cfg.pop(DESCRIBE)
    presets = cfg.pop("presets", None) if "presets" in cfg else None
    if presets is not None and preset in presets:
        cfg = OmegaConf.merge(cfg, presets[preset])
    if overrides:
        cfg = OmegaConf.merge(cfg, OmegaConf.create(dict(overrides)))
    out = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(out, dict)
    return out


def method_config(name: str, preset: str = "quick", overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    return _load_group("method", name, preset, overrides)


def data_config(name: str, preset: str = "quick", overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    return _load_group("data", name, preset, overrides)


#: the key of a method file that says how tables show the method (never a constructor argument)
DESCRIBE = "describe"
#: what a method is to the tables: a floor (the references every method must beat, never marked best), a peer
#: (another implementation of a classical algorithm), a teacher (an algorithm NAR models imitate), a NAR model, a
#: learned baseline, or a reference learner
GROUPS = ("floor", "peer", "teacher", "nar", "learned", "reference")
#: a group's :attr:`bench.api.Method.kind` (what ``bench list`` shows without importing the method;
#: tests/test_configs.py checks it against every built-in class)
KINDS = {"floor": "floor", "peer": "classical", "teacher": "teacher", "nar": "learned", "learned": "learned",
         "reference": "learned"}


@dataclass(frozen=True)
class Description:
    """How tables show a method: its ``describe:`` block (``label``: as the paper writes it, empty: its name;
    ``group``: one of :data:`GROUPS`, empty: not said; ``order``: its place in a table, lower first, None:
    after every method that has one)."""

    label: str = ""
    group: str = ""
    order: float | None = None
    #: the optional extra of bench the method needs (``pip install -e '.[<extra>]'``), '' for none
    extra: str = ""

    @property
    def kind(self) -> str:
        """The method's kind (:data:`KINDS`), '' where no group is said."""
        return KINDS.get(self.group, "")


def method_description(name: str) -> Description:
    """The ``describe:`` block of method ``name``'s config file, its ``include:`` chain merged (an unknown
    name, or a file without the block, describes nothing: ``Description()``)."""
    path = method_file(name)
    return Description() if path is None else _describe_file(path, path.stat().st_mtime_ns)


@lru_cache(maxsize=None)
def _describe_file(path: Path, stamp: int) -> Description:
    """:func:`method_description` of one file (cached per file and modification time: a table asks
    for every row's method)."""
    blocks = [f.get(DESCRIBE) for f in _chain(path, _yaml)]
    if all(b is None for b in blocks):
        return Description()
    d = {}
    for b in blocks:  # the including file's keys win
        d = {**d, **b} if isinstance(d, dict) and isinstance(b, dict) else (d if b is None else b)
    if not isinstance(d, dict) or set(d) - {"label", "group", "order", "extra"}:
        raise BenchError(f"config {path}: {DESCRIBE}: expected a mapping of label, group, order and extra, got {d!r}")
    group = str(d.get("group") or "")
    if group and group not in GROUPS:
        raise BenchError(f"config {path}: {DESCRIBE}.group {group!r}: expected one of {', '.join(GROUPS)}")
    order = d.get("order")
    return Description(str(d.get("label") or ""), group, None if order is None else float(order),
                       str(d.get("extra") or ""))


def described(group: str | None = None) -> list[str]:
    """The registered methods (in ``group``: one of :data:`GROUPS`), in their described order (methods
    without an order last, by name)."""
    found = [(n, method_description(n)) for n in registry.list_methods()]
    found = [(n, d) for n, d in found if group is None or d.group == group]
    return [n for n, d in sorted(found, key=lambda nd: (nd[1].order is None, nd[1].order or 0.0, nd[0]))]


#: words whose full stop ends no sentence
_ABBREVIATIONS = ("e.g.", "i.e.", "et al.", "cf.", "vs.", "approx.", "Fig.", "Eq.", "No.")


def first_sentence(text: str) -> str:
    """The first whole sentence of ``text`` (whitespace joined): up to the first ``.``, ``!`` or ``?`` outside
    brackets and quotes that ends the text or is followed by a capital letter (abbreviations such as "e.g."
    end nothing); the whole text, with a full stop added, where no sentence ends."""
    text = " ".join(text.split())
    depth, quoted = 0, False
    for i, ch in enumerate(text):
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth = max(0, depth - 1)
        elif ch == '"':
            quoted = not quoted
        elif ch in ".!?" and depth == 0 and not quoted:
            head, rest = text[: i + 1], text[i + 1 :]
            if not rest or (rest[0] == " " and rest[1:2].isupper() and not head.endswith(_ABBREVIATIONS)):
                return head
    return text if not text or text.endswith((".", "!", "?")) else text + "."


def summary(path: Path) -> str:
    """What a config file is: the first sentence of the first paragraph of its leading comment block
    (``# @package`` lines skipped; a paragraph ends at an empty ``#`` line or an indented one, a command shown
    as an example; a colon that introduced it ends the sentence), '' where the file opens with no comment.
    Read as text: nothing is composed or imported."""
    lines = []
    for line in Path(path).read_text().splitlines():
        if line.startswith("# @package"):
            continue
        if not line.startswith("#") or not line.strip("# ") or line.startswith("#  "):
            break
        lines.append(line.lstrip("#").strip())
    text = " ".join(lines).strip()
    return first_sentence(text[:-1] + "." if text.endswith(":") else text)
