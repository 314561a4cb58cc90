"""The probes of NAR-*ICP, declared once (CLRS's ``clrs/_src/specs.py`` is the model).

Each :class:`Probe` says its stage (input, hint, output), where it lives (node, edge, graph), its type
(scalar, categorical, mask, pointer), its width, how it is normalised, which hint configurations
carry it and which :class:`~bench.icp.trajectory.Trajectory` fields store it. Everything else is
generated from :data:`SPECS`:

* the trajectory's fields, its per-step fields and the on-disk index fields (``bench.icp``);
* the teachers' recorder buffers (``batched.py``, ``_kernels.py``), keyed by :data:`RECORDED`;
* the model's hint state (``naricp/graph.HintState``), its encoders and decoders (``ModuleDict`` keyed
  by the probe names) and its losses (dispatched on the type);
* the README's probe table (:func:`markdown_table`).

One probe, one name: the correspondences are ``corr`` in the trajectory (indices), in the hint state
(a dense ``(B, N, M)`` distribution) and in the decoders (logits, probabilities).

Adding a probe: one line below, plus its teacher's recording (the value pushed at each step in
``batched.py``; the compiled kernel, ``_numba_kernels.py``, records P2/P12 runs of P2P and point-to-plane).
"""
from __future__ import annotations

from dataclasses import dataclass

from .hints import HINT_CONFIGS

STAGES = ("input", "hint", "output")
LOCATIONS = ("node", "edge", "graph")
TYPES = ("scalar", "categorical", "mask", "pointer")
#: how a probe's raw value becomes what the model reads
NORMS = {
    "coords": "min-max scaled with one isotropic factor per pair (rigid motions stay rigid)",
    "span": "divided by the pair's span (the coordinates' scale factor)",
    "pdist": "divided by the pair's span (pdist_unit: span) or its mean initial nearest-neighbour distance (nn)",
    "error_sigmoid": "the paper's f(e) = 1 / (1 + exp(-log e + c)), c = 5",
    "iterations": "divided by the teacher's max_iterations",
    "index/L": "node index over the larger cloud's size",
    "onehot": "one-hot (categorical)",
    "none": "as is",
}


@dataclass(frozen=True)
class Probe:
    name: str
    stage: str
    location: str
    type: str
    #: features one node / edge / graph carries (``"F"``: the dataset's node features; ``"k+1"``: the
    #: shape descriptor's)
    width: int | str
    norm: str
    doc: str
    #: the Trajectory fields that store it (``()``: computed by the model from other fields)
    fields: tuple[str, ...] = ()
    #: hint configurations whose trajectories carry it
    hints: tuple[str, ...] = HINT_CONFIGS
    #: integer-valued (stored narrow on disk, widened to long on load)
    index: bool = False
    #: recorded by the teachers at every step (hint probes that are not are derived, e.g. ``stop``)
    recorded: bool = False
    #: the NARConfig option that switches an optional probe on (None: always there)
    option: str | None = None
    #: Xavier-initialised encoder (the paper: the scalar hint encoders)
    xavier: bool = False
    #: encoded once per rollout (inputs) or at every step (hints, and inputs computed from the state)
    static: bool = True


# The order is the encoders' and the decoders' construction order: it fixes a seed's initial weights
# (tests/test_probe_specs.py holds the models to the outputs they had before this table).
SPECS: tuple[Probe, ...] = (
    Probe("descriptor", "input", "node", "scalar", "k+1", "span", "distance to the cloud's centroid and the k sorted "
          "nearest-neighbour distances (not in the paper)", option="descriptor_k"),
    Probe("descriptor_edges", "input", "edge", "scalar", "k+1", "span", "per-dimension |d_i - d_j| of the two ends' "
          "descriptors, over their mean (not in the paper)", option="descriptor_edges", xavier=True),
    Probe("x", "input", "node", "scalar", 3, "coords", "the input coordinates (left out with use_coords: false, "
          "where node features are the input nodes)", fields=("src", "tgt")),
    Probe("kind", "input", "node", "categorical", 2, "onehot", "source or target node", fields=("src_mask", "tgt_mask")),
    Probe("pos", "input", "node", "scalar", 1, "index/L", "node position (CLRS's pos)", option="use_pos"),
    Probe("feat", "input", "node", "scalar", "F", "none", "the dataset's node features (e.g. semantic class)",
          option="feat_dim"),
    Probe("src_h", "hint", "node", "scalar", 3, "coords", "the moved source (target nodes: the fixed target)",
          fields=("src_h",), recorded=True, xavier=True, static=False),
    Probe("corr", "hint", "edge", "pointer", 1, "none", "correspondences: each query's matched point "
          "(tgt_to_src: every target points at a source)", fields=("corr",), index=True, recorded=True, static=False),
    Probe("dist", "hint", "edge", "scalar", 1, "span", "Euclidean length of each correspondence", fields=("dist",),
          recorded=True, xavier=True, static=False),
    Probe("pdist", "input", "edge", "scalar", 1, "pdist", "distance of every source-target pair at the current "
          "moved source (computed from src_h each step; an input, no loss)", xavier=True, static=False),
    Probe("error", "hint", "graph", "scalar", 1, "error_sigmoid", "the algorithm's error", fields=("error",),
          recorded=True, xavier=True, static=False),
    Probe("iter", "hint", "graph", "scalar", 1, "iterations", "iteration counter", fields=("iter",), index=True,
          recorded=True, xavier=True, static=False),
    Probe("phase", "hint", "graph", "categorical", 2, "onehot", "0 correspondence finding, 1 transform and error",
          fields=("phase",), index=True, recorded=True, static=False),
    Probe("stop", "hint", "graph", "categorical", 2, "onehot", "1 at the last valid step (stop_loss: mask trains it "
          "as a mask probe)", fields=("stop",), index=True, static=False),
    Probe("src_final", "output", "node", "scalar", 3, "coords", "the final moved source",
          fields=("src_final", "tgt_final", "src_final_gt")),
    Probe("corr_final", "output", "edge", "pointer", 1, "none", "the final correspondences",
          fields=("corr_final", "corr_final_gt"), index=True),
)
BY_NAME = {p.name: p for p in SPECS}


def probes(stage: str | None = None, location: str | None = None, static: bool | None = None) -> tuple[Probe, ...]:
    """The probes of ``stage`` / ``location`` (each None: any), in table order."""
    return tuple(p for p in SPECS if (stage is None or p.stage == stage) and (location is None or p.location == location)
                 and (static is None or p.static == static))


HINTS = probes("hint")
OUTPUTS = probes("output")
#: the per-step fields the teachers record, in their recorders' order, then the two that are not probes
RECORDED = tuple(f for p in HINTS if p.recorded for f in p.fields) + ("T_h", "degenerate_h")
#: every per-step field of a trajectory (axis 1 is the step axis)
STEP_FIELDS = tuple(f for p in HINTS for f in p.fields) + ("T_h", "degenerate_h")
#: integer fields stored narrow on disk and widened to long on load
INDEX_FIELDS = tuple(f for p in SPECS if p.index for f in p.fields) + ("lengths", "iterations")


def _check() -> None:
    for p in SPECS:
        if p.stage not in STAGES or p.location not in LOCATIONS or p.type not in TYPES or p.norm not in NORMS:
            raise ValueError(f"probe spec {p.name!r}: unknown stage/location/type/norm "
                             f"({p.stage}, {p.location}, {p.type}, {p.norm})")
        if not set(p.hints) <= set(HINT_CONFIGS):
            raise ValueError(f"probe spec {p.name!r}: unknown hint configuration in {p.hints}")
    if len(BY_NAME) != len(SPECS):
        raise ValueError("probe spec names must be unique")


_check()


def markdown_table() -> str:
    """The README's probe table."""
    head = ("| probe | stage | location | type | width | normalisation | trajectory fields | what |\n"
            "|---|---|---|---|---|---|---|---|")
    rows = []
    for p in SPECS:
        stored = ", ".join(f"`{f}`" for f in p.fields) or "-"  # -: the model computes it, or the batch holds it
        when = f" (option `{p.option}`)" if p.option else ""
        doc = p.doc.replace("|", "\\|")  # a pipe in a cell ends it
        rows.append(f"| `{p.name}` | {p.stage} | {p.location} | {p.type} | {p.width} | {p.norm} | {stored} | "
                    f"{doc}{when} |")
    return "\n".join([head, *rows])


def recorder_layout(N: int, Q: int) -> dict[str, tuple[tuple[int, ...], str]]:
    """Per recorded step field (:data:`RECORDED`, in order): the shape after ``(B, H)`` and the kind
    (``float``, ``index`` or ``bool``), for ``N`` source points and ``Q`` query points (the side whose
    correspondences are recorded)."""
    out: dict[str, tuple[tuple[int, ...], str]] = {}
    for p in HINTS:
        if not p.recorded:
            continue
        shape = {"node": (N, int(p.width)), "edge": (Q,), "graph": ()}[p.location]
        out[p.fields[0]] = (shape, "index" if p.index else "float")
    out["T_h"] = ((4, 4), "float")
    out["degenerate_h"] = ((), "bool")
    return out
