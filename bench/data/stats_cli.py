"""``bench data stats``: build a centroid dataset (and those ``--against`` names), describe it, print the tables
(:mod:`bench.data.stats_page`) and one JSON line; ``--markdown PATH`` writes them as a page.

Real scans (``kitti_objects``) are described per sequence and pooled: pairs per band and sequence, the pairs'
statistics per band (a band or a sequence without pairs is a row that says so), and scan by scan every
labelled scan's objects by class. A simulator is described by its test pairs and their target scans; where a
real dataset is there too, each simulator's fit to it is a table of its own.
"""
from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..api import BenchError
from . import registry
from . import stats_page as page
from .objects import LABEL_NAMES
from .stats import _distinct, pairset_stats, scan_stats


PAIRS_LEGEND = ("Every object a node. Objects per scan, NN spacing (to the nearest other centroid) and height (z in the "
                "sensor frame): medians over the target scans; motion: the pairs' ground truth (the identity's RTE / RRE); "
                "correspondence floor: the fit to the ground-truth step's correspondences (robust: Geman-McClure, 1 m); "
                "shared objects: the mean fraction of a target scan's objects that are the mutual nearest neighbour of a "
                "source object of their class moved by the ground truth, within 1 m. A pooled row names the sequences it "
                "pools over; a band or a sequence without pairs is a row that says so, and no pooled number includes it.")
SCANS_LEGEND = ("Real: every labelled scan of each sequence (every stride-th at the preset's stride), pairs or not; "
                "geometry-only: ground removed, Euclidean clusters, one class. Simulated: the target scans of the test "
                "pairs of every band. Class columns: mean objects of the class per scan.")


@dataclass
class Described:
    """One dataset as ``bench data stats`` describes it."""

    label: str
    dataset: str
    cfg: dict[str, Any]
    bands: dict[str, Any] = field(default_factory=dict)      # row label -> pairset_stats, or why there are no pairs
    where: dict[str, str] = field(default_factory=dict)      # row label -> the sequences it pools over
    band_of: dict[str, str] = field(default_factory=dict)    # pooled row label -> band
    scans: dict[str, dict[str, Any]] = field(default_factory=dict)
    counts: dict[str, dict[str, int]] = field(default_factory=dict)   # band -> sequence -> pairs
    distances: dict[str, float | None] = field(default_factory=dict)

    @property
    def real(self) -> bool:
        return self.dataset == "kitti_objects"

    @property
    def semantic(self) -> bool:
        return self.real and not self.cfg.get("geometry_only")


def parse_against(spec: str) -> tuple[str | None, str, dict[str, Any]]:
    """``[LABEL=]NAME[:{yaml mapping}]`` -> (label, dataset, overrides), e.g.
    ``geometry-only=kitti_objects:{geometry_only: true, sequences: ["00"]}`` or ``street_sim:{profile: kitti00}``."""
    import yaml

    label = None
    head = spec.split(":", 1)[0]
    if "=" in head:
        label, spec = spec.split("=", 1)
    name, _, rest = spec.partition(":")
    over = yaml.safe_load(rest) if rest.strip() else {}
    if name not in ("kitti_objects", "street_sim") or not isinstance(over, dict):
        raise BenchError(f"--against {spec!r}: expected [LABEL=]kitti_objects|street_sim[:{{key: value, ...}}]")
    return label, name, over


def _short(over: dict[str, Any]) -> str:
    def v(x):
        return ",".join(map(str, x)) if isinstance(x, list) else str(x).lower() if isinstance(x, bool) else str(x)

    return ", ".join(f"{k}={v(x)}" for k, x in over.items())


def describe(label: str, dataset: str, cfg: dict[str, Any], seed: int, cache: Path, split: str,
             prefix: str = "") -> Described:
    """Build ``dataset`` with ``cfg`` (every variant, empty ones too) and describe its ``split``; ``prefix`` goes
    before its variants' names in the tables (to tell apart two builds of one dataset)."""
    d = Described(label, dataset, cfg)
    built = registry.build(dataset, cfg, seed, cache, progress=False, keep_empty=True)
    for v, sp in built.items():
        ps = getattr(sp, split)
        row = prefix + v
        band = v.partition("@")[2]
        d.band_of[row] = band
        d.bands[row] = pairset_stats(ps) if len(ps) else str(ps.meta.get("empty") or "no pairs")
        if not d.real:
            d.where[row] = "simulated"
            continue
        per = ps.meta.get("pairs_per_sequence", {})
        d.counts[band] = dict(per)
        d.distances[band] = ps.meta.get("mean_distance_m")
        none = [s for s, n in per.items() if not n]
        d.where[row] = (", ".join(s for s, n in per.items() if n) + (f" ({', '.join(none)}: none)" if none else "")
                        if len(ps) else f"none of {', '.join(per)}")
        if len(per) > 1:  # one row per sequence: the pooled pairs of that sequence
            for s, n in per.items():
                idx = [k for k, i in enumerate(ps.ids) if i.split("/", 1)[0] == s]
                d.bands[f"{row} seq {s}"] = pairset_stats(ps.subset(idx)) if n else f"none of sequence {s} in this band"
                d.where[f"{row} seq {s}"] = s
    if d.real:
        _real_scans(d, cache)
    else:
        _sim_scans(d, built, split)
    return d


def _real_scans(d: Described, cache: Path) -> None:
    from .kitti_scans import sequence_objects

    names = ["object"] if d.cfg.get("geometry_only") else list(d.cfg["classes"])
    col = {n: k for k, n in enumerate(names)}
    per = sequence_objects(d.cfg, cache)
    mode = "geometry-only" if d.cfg.get("geometry_only") else "semantic"
    pooled_c, pooled_k = [], []
    for s, objs in per.items():
        c = [o.centroids for o in objs]
        k = [np.array([col["object" if x == 0 else LABEL_NAMES[int(x)]] for x in o.classes], np.int64) for o in objs]
        d.scans[f"{d.label} {s} ({mode})"] = scan_stats(c, k, names)
        pooled_c += c
        pooled_k += k
    if len(per) > 1:
        d.scans[f"{d.label} {', '.join(per)} pooled ({mode})"] = scan_stats(pooled_c, pooled_k, names)


def _sim_scans(d: Described, built: dict, split: str) -> None:
    clouds, classes, names = [], [], None
    for sp in built.values():
        ps = getattr(sp, split)
        names = names or ps.meta.get("classes")
        for k in range(len(ps)):
            c, cl = _distinct(ps.tgt[k], ps.tgt_mask[k], ps.tgt_feat[k] if ps.tgt_feat is not None else None)
            clouds.append(c)
            classes.append(cl)
    d.scans[f"{d.label} (target scans of the {split} pairs, every band)"] = scan_stats(clouds, classes, names)


def _pooled_scans(d: Described) -> dict[str, Any]:
    return list(d.scans.values())[-1]


def _pooled_bands(d: Described) -> dict[str, dict[str, Any]]:
    return {d.band_of[r]: s for r, s in d.bands.items() if r in d.band_of and not isinstance(s, str)}


def _round(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _round(v) for k, v in x.items()}
    if isinstance(x, float):
        return round(x, 4) if math.isfinite(x) else None
    return x


def command(args: argparse.Namespace) -> str:
    """The command line that reproduces ``args``."""
    parts = ["bench", "data", "stats", args.dataset]
    for flag, v in (("--root", args.root), ("--preset", args.preset), ("--seed", args.seed), ("--split", args.split)):
        if v is not None:
            parts += [flag, str(v)]
    if args.geometry_only:
        parts.append("--geometry-only")
    if args.sequences:
        parts += ["--sequences", *args.sequences]
    for s in args.set:
        parts += ["--set", s]
    for a in args.against:
        parts += ["--against", a]
    if args.markdown:
        parts += ["--markdown", args.markdown]
    return " ".join(shlex.quote(p) for p in parts)


def overrides(items: list[str]) -> dict:
    """``--set KEY=YAML`` items as a mapping."""
    import yaml

    out = {}
    for it in items:
        if "=" not in it:
            raise BenchError(f"--set {it!r}: expected KEY=VALUE")
        k, v = it.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def stats_config(dataset: str, preset: str, root: str | None, geometry_only: bool, sequences, extra: dict) -> dict:
    """The data config ``bench data stats`` builds: every object a node (mask mode, 512 nodes)."""
    from ..config import data_config

    over: dict = {"fixed_nodes": {"n": 512, "mode": "mask"}}
    if dataset == "kitti_objects":
        over.update({"root": root, "geometry_only": bool(geometry_only), "split": "all"})
        if sequences:
            over["sequences"] = [f"{int(s):02d}" for s in sequences]
    over.update(extra)
    return data_config(dataset, preset, over)


def run_stats(args: argparse.Namespace) -> int:
    cache = Path(args.out)
    main = stats_config(args.dataset, args.preset, args.root, args.geometry_only, args.sequences, overrides(args.set))
    todo = [(args.dataset, args.dataset, main, "")]
    for spec in args.against:
        given, name, over = parse_against(spec)
        label = given or (f"{name}[{_short(over)}]" if over else name)
        # a simulator's variants name their profile; a second build of the real scans needs its label
        prefix = f"{label}: " if given or name == "kitti_objects" else ""
        preset = over.pop("preset", args.preset)
        if name == "street_sim" and "sizes" not in over:  # the test pairs only (each split has its own streets)
            from ..config import data_config

            over["sizes"] = {"train": 1, "val": 1, "test": data_config(name, preset)["sizes"]["test"]}
        cfg = stats_config(name, preset, over.pop("root", args.root), bool(over.pop("geometry_only", False)),
                           over.pop("sequences", None), over)
        todo.append((label, name, cfg, prefix))
    ds = [describe(label, name, cfg, args.seed, cache, args.split, prefix) for label, name, cfg, prefix in todo]
    real = next((d for d in ds if d.semantic), next((d for d in ds if d.real), None))
    sections = [("Pairs per band" + (" and sequence" if any(d.real for d in ds) else ""),
                 page.pairs_table({k: v for d in ds for k, v in d.bands.items()}, {k: v for d in ds for k, v in d.where.items()})
                 + "\n\n" + PAIRS_LEGEND)]
    for d in ds:
        if d.real:
            sections.append((f"Pairs per sequence: {d.label}", page.sequence_table(d.counts, d.distances)))
    sections.append(("Scans: objects per scan by class (mean), NN spacing and height (medians)",
                     page.scans_table({k: v for d in ds for k, v in d.scans.items()}) + "\n\n" + SCANS_LEGEND))
    fits = {}
    if real is not None:
        rb = _pooled_bands(real)
        fits = {d.label: page.fit(_pooled_scans(real), rb, _pooled_scans(d), _pooled_bands(d)) for d in ds if not d.real}
        if fits:
            missing = [b for b, s in real.counts.items() if not sum(s.values())]
            sections.append((f"Simulator fit to {real.label} (pooled)", page.fit_table(fits, "real", missing)))
    text = "\n\n".join(f"{body}" for _, body in sections)
    print(text)
    if args.markdown:
        title = f"`bench data stats`: {', '.join(d.label for d in ds)}"
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(page.page(title, command(args), sections))
        print(f"bench: wrote {args.markdown}", file=sys.stderr)
    rows = {k: (v if not isinstance(v, str) else {"pairs": 0, "empty": v}) for d in ds for k, v in d.bands.items()}
    print(json.dumps(_round({"variants": rows, "scans": {k: v for d in ds for k, v in d.scans.items()}, "fit": fits})))
    sys.stdout.flush()
    return 0
