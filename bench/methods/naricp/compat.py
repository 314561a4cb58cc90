"""Loading NAR-*ICP models saved before the probe spec table, whose modules had one name per probe
of their own."""
from __future__ import annotations

import torch

Tensor = torch.Tensor


#: parameter prefixes of models written before the probe spec table (one module per probe, each its own name)
_OLD_PREFIXES = {
    **{f"encoders.{old}.": f"encoders.probes.{new}." for old, new in (
        ("descriptor", "descriptor"), ("desc_edge", "descriptor_edges"), ("coords_in", "x"), ("node_type", "kind"),
        ("pos", "pos"), ("feat", "feat"), ("coords_h", "src_h"), ("adj", "corr"), ("dist", "dist"), ("pdist", "pdist"),
        ("error", "error"), ("iter", "iter"), ("phase", "phase"), ("stop", "stop"))},
    **{f"decoders.{old}.": f"decoders.heads.{new}." for old, new in (
        ("src", "src_h"), ("adj", "corr"), ("dist", "dist"), ("error", "error"), ("iter", "iter"), ("phase", "phase"),
        ("stop", "stop"), ("out_src", "src_final"), ("out_adj", "corr_final"))},
}


def upgrade_state_dict(state: dict[str, Tensor]) -> dict[str, Tensor]:
    """A model state dict written before the probe spec table, with today's parameter names (others as they are)."""
    out = {}
    for k, v in state.items():
        for old, new in _OLD_PREFIXES.items():
            if k.startswith(old):
                k = new + k[len(old):]
                break
        out[k] = v
    return out
