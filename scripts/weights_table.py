"""The shipped weights as a Markdown table (reports/weights.md), read from weights/manifest.json:
each model's training seconds, size and the test metrics its cell logged.

    python scripts/weights_table.py [WEIGHTS_DIR] > reports/weights.md
"""
from __future__ import annotations

import sys
from pathlib import Path


def main(argv: list[str]) -> str:
    import tempfile

    from bench.runner import rescore, weights

    folder = Path(argv[0]) if argv else weights.weights_dir({})
    models = weights.read_manifest(folder)
    commits = sorted({e["commit"][:12] for e in models.values()})
    lines = [f"# Shipped weights ({len(models)} models, {sum(e['bytes'] for e in models.values()) / 2**20:.1f} MiB)", "",
             f"From `{folder.name}/manifest.json` (trained at {', '.join(commits)} by `bench run experiment=weights`; "
             "quick preset, the default datasets, seed 0). Metrics: the model's cell on its test split "
             "(`tests/test_shipped_weights.py` scores each again); the identity: the floor on the same test split, "
             "scored the same way; † where the model does not beat it; RR: registration recall, paper protocol. "
             "Training seconds: one thread, on the shared 2-core machine.", "",
             "| model | training s | MiB | RTE^GT m | RRE^GT deg | RR % | identity RTE / RRE |",
             "|---|---|---|---|---|---|---|"]
    floors: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as cache:
        for name, e in sorted(models.items()):
            m = e["metrics"]
            if e["dataset"] not in floors:
                floors[e["dataset"]] = rescore.identity_floor(e, Path(cache))
            f = floors[e["dataset"]]

            def cell(key: str, digits: int) -> str:
                v, floor = m.get(key, float("nan")), f.get(key, float("nan"))
                return f"{v:.{digits}f}" + ("" if v < floor else " †")

            lines.append(f"| `{name}` | {e['train_seconds']:.0f} | {e['bytes'] / 2**20:.2f} | {cell('gt/rte_m', 3)} "
                         f"| {cell('gt/rre_deg', 2)} | {m.get('gt/rr', float('nan')):.1f} "
                         f"| {f['gt/rte_m']:.3f} / {f['gt/rre_deg']:.2f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(main(sys.argv[1:]))
