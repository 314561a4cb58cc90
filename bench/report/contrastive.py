"""``bench contrastive``: the contrastive object encoder measured on real SemanticKITTI objects (issue 27), written
as a Markdown page and a figure.

It trains the encoder of the ``*_contrastive`` methods (their ``contrastive_*`` settings at ``--preset``) through
the shared training loop: once on the simulator's objects (``street_sim``, profile ``semantic4``: every real object
is held out from it) and once per real sequence on the other three sequences' objects (leave one sequence out).
Then :mod:`bench.methods.contrastive.study` measures the views' top-1 retrieval of held-out objects against the
untrained encoder's, and on the real pairs about 1.6 m apart of each sequence the same physical object's nearest
embedding, against random features and the one-hot class; the figure is a PCA of the real objects' embeddings
coloured by class.
"""
from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from ..config import data_config, method_config
from ..data.kitti_scans import sequence_objects
from ..data.objects import LABEL_NAMES
from ..data.registry import build
from ..data.street_world import CLASSES
from ..methods.contrastive.retrieval import embed
from ..methods.contrastive.study import pair_rows, pca_2d, view_rows
from ..methods.contrastive.training import PREFIX, ContrastiveConfig, distinct_objects, fit_encoder, make_simclr
from ..methods.learned import take

#: the method whose contrastive settings are used (all eight share base/contrastive.yaml)
METHOD = "naricp_gicp_plus_contrastive"
SEQUENCES = ("00", "02", "04", "06")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("contrastive", help="train the contrastive object encoder, measure it on real objects "
                                                  "(held-out view retrieval, the same object across real scan pairs)")
    p.add_argument("--root", required=True, help="SemanticKITTI root with labelled sequences 00 02 04 06 "
                                                 "(../shared/data/semantickitti_paper)")
    p.add_argument("--out", default="reports/contrastive.md", help="the Markdown page (the figure beside it)")
    p.add_argument("--cache", default=".bench/cache", help="dataset cache folder")
    p.add_argument("--preset", default="quick", choices=["quick", "paper"], help="the encoder's settings")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--points", type=int, default=32, help="object points a node")
    p.set_defaults(func=run)
    return p


def _say(msg: str) -> None:
    print(f"bench contrastive: {msg}", file=sys.stderr, flush=True)


def _fit(name: str, objects, val, cfg: ContrastiveConfig, seed: int, seconds: dict):
    _say(f"training the encoder on {name} ({len(objects)} objects, {cfg.steps} steps)")
    t0 = time.perf_counter()
    model, fig = fit_encoder(objects, val, cfg, seed)
    seconds[name] = (time.perf_counter() - t0, len(objects), fig)
    return model.encoder


def run(args) -> int:
    torch.set_num_threads(1)
    cache, seed, n = Path(args.cache), int(args.seed), int(args.points)
    cfg = take(ContrastiveConfig, method_config(METHOD, args.preset), PREFIX)
    # the real scans' objects, per sequence (every labelled frame), and the real pairs about 1.6 m apart
    scans = sequence_objects({"root": args.root, "sequences": list(SEQUENCES), "stride": 1, "object_points": n}, cache)
    real = {s: torch.as_tensor(np.concatenate([o.points for o in objs])) for s, objs in scans.items()}
    real_cls = {s: np.concatenate([o.classes for o in objs]) for s, objs in scans.items()}
    first = {s: torch.as_tensor(objs[0].points) for s, objs in scans.items()}  # one scan: distinct physical objects
    pairs = build("kitti_objects", data_config("kitti_objects", "paper", {
        "root": args.root, "split": "all", "per_sequence": True, "object_points": n, "bands": {"11.3": None, "24": None},
        "fixed_nodes": {"n": 128, "mode": "mask"}}), seed, cache, progress=False)
    groups = {s: pairs[f"kitti_objects-seq{s}@1.6"].test for s in SEQUENCES if f"kitti_objects-seq{s}@1.6" in pairs}
    sim = next(iter(build("street_sim", data_config("street_sim", "quick", {
        "profile": "semantic4", "object_points": n, "bands": {"11.3": None, "24": None}}), seed, cache,
        progress=False).values()))
    sim_train = torch.cat([distinct_objects(sim.train.src_points, sim.train.src_mask),
                           distinct_objects(sim.train.tgt_points, sim.train.tgt_mask)])
    sim_test = distinct_objects(sim.test.src_points, sim.test.src_mask)

    seconds: dict = {}
    untrained = make_simclr(cfg, seed).encoder
    on_sim = _fit("street_sim-semantic4 (train split)", sim_train, distinct_objects(sim.val.src_points, sim.val.src_mask),
                  cfg, seed, seconds)
    loso = {s: _fit(f"real sequences other than {s}", torch.cat([real[o] for o in SEQUENCES if o != s]), None, cfg, seed,
                    seconds) for s in SEQUENCES}
    encoders = {"untrained": untrained, "trained on the simulator": on_sim,
                "trained on the other sequences": lambda name: loso.get(name)}

    _say("measuring")
    held = {**{s: first[s] for s in SEQUENCES}, "street_sim-semantic4 test": sim_test}
    views = view_rows(held, encoders, cfg.views())
    matches = pair_rows(groups, encoders)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure = out.with_name(out.stem + "_pca.png")
    _figure(figure, {"untrained encoder": untrained, "encoder trained on the simulator": on_sim},
            torch.cat([real[s] for s in SEQUENCES]), np.concatenate([real_cls[s] for s in SEQUENCES]))
    command = "bench contrastive " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["contrastive"] \
        else f"bench contrastive --root {args.root} --out {args.out} --preset {args.preset} --seed {seed} --points {n}"
    out.write_text(_page(command, cfg, args.preset, n, seconds, views, matches, figure.name))
    _say(f"wrote {out} and {figure}")
    return 0


def _pct(v) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{100 * v:.1f} %"


def _page(command: str, cfg: ContrastiveConfig, preset: str, n: int, seconds: dict, views: list[dict],
          matches: list[dict], figure: str) -> str:
    enc_labels = ["untrained", "trained on the simulator", "trained on the other sequences"]
    lines = [
        "# Contrastive object embeddings (issue 27)", "",
        f"Written by `{command}` (run it again to reproduce this page; one CPU thread).", "",
        f"The encoder of the `*_contrastive` NAR-\\*ICP methods at the `{preset}` preset "
        f"(`bench/conf/base/contrastive.yaml`): EdgeConv over each object's {n} points (DCP's DGCNN layers, "
        f"widths {list(cfg.channels)}, k = {cfg.k}), embedding {cfg.dim}, projection {cfg.proj_dim}, NT-Xent at "
        f"temperature {cfg.temperature:g}; views: a turn about z, tilts up to {cfg.tilt_deg:g} deg, jitter "
        f"{cfg.jitter_m:g} m, point dropout {cfg.drop:g}, scale {cfg.scale_lo:g}-{cfg.scale_hi:g}; {cfg.steps} Adam "
        f"steps of {cfg.batch_size} objects, lr {cfg.lr:g}. Embeddings are compared by cosine.", "",
        "## Training", "", "| encoder trained on | objects | seconds (wall, one thread) | final NT-Xent |",
        "|---|---|---|---|"]
    for name, (sec, count, fig) in seconds.items():
        lines.append(f"| {name} | {count} | {sec:.0f} | {fig.get('loss', float('nan')):.3f} |")
    lines += ["", "## Held-out objects: the other view's top-1 retrieval", "",
              "Each held-out object's two augmented views (three seeded draws, averaged); a view is right when the most "
              "similar view of the other draw is its own object's (both directions). Real rows: the objects of the "
              "sequence's first scan (each a distinct physical object), held out from the simulator's encoder and "
              "from that sequence's leave-one-out encoder. Chance is one over the objects.", "",
              "| held-out set | objects | chance | " + " | ".join(enc_labels) + " |",
              "|---|---|---|" + "---|" * len(enc_labels)]
    for r in views:
        lines.append(f"| {r['set']} | {r['objects']} | {_pct(r['chance'])} | "
                     + " | ".join(_pct(r.get(k)) for k in enc_labels) + " |")
    cols = ["random features", "one-hot class"] + enc_labels + [f"{k}+class" for k in enc_labels[1:]]
    lines += ["", "## Real pairs about 1.6 m apart: the same object's nearest embedding", "",
              "`kitti_objects` (split: all, paper stride, band 1.0-2.2 m) per sequence. Matched objects: the objects "
              "both scans share, mutual nearest neighbours of their class under the ground truth within 1 m "
              "(`bench.data.stats.mutual_matches`). A matched source object is right when its nearest target "
              "embedding (among all the target scan's objects) is its match. Random features and the one-hot class are "
              "their expected values (one over the target's objects; one over the target's objects of that class: "
              "a tie broken at random). `+class`: the nearest embedding among the target's objects of the source's "
              "class. Pooled: over the matched objects of all four sequences.", "",
              "| sequence | pairs | matched objects | target objects (mean) | " + " | ".join(cols) + " |",
              "|---|---|---|---|" + "---|" * len(cols)]
    total = sum(r["matched"] for r in matches)
    pooled = {k: sum(r.get(k, 0.0) * r["matched"] for r in matches) / max(1, total) for k in cols}
    for r in matches + [{"set": "pooled", "pairs": sum(r["pairs"] for r in matches), "matched": total,
                         "targets": sum(r["targets"] * r["matched"] for r in matches) / max(1, total), **pooled}]:
        lines.append(f"| {r['set']} | {r['pairs']} | {r['matched']} | {r['targets']:.1f} | "
                     + " | ".join(_pct(r.get(k)) for k in cols) + " |")
    lines += ["", "## Embeddings of the real objects", "",
              f"![PCA of the real objects' embeddings]({figure})", "",
              "Every object of the 40 labelled scans (sequences 00, 02, 04, 06; none seen by the simulator's encoder) on "
              "the first two principal axes of its embedding, coloured by its SemanticKITTI class.", ""]
    return "\n".join(lines)


def _figure(path: Path, encoders: dict, points, classes: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(encoders), figsize=(6 * len(encoders), 5))
    colours = plt.get_cmap("tab10")
    for ax, (title, enc) in zip(np.atleast_1d(axes), encoders.items()):
        xy = pca_2d(embed(enc, points))
        for k, name in enumerate(CLASSES):
            sel = np.array([LABEL_NAMES[int(c)] == name for c in classes])
            if sel.any():
                ax.scatter(xy[sel, 0], xy[sel, 1], s=6, color=colours(k), label=f"{name} ({int(sel.sum())})", alpha=0.7)
        ax.set_title(title)
        ax.set_xlabel("PC 1")
        ax.set_ylabel("PC 2")
    np.atleast_1d(axes)[-1].legend(loc="best", fontsize=7, markerscale=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
