"""A whole learned method in 30 lines, through the learned-method base: per-point MLP features
of centred clouds, a softmax match over the target, weighted Procrustes (tests/test_learned_base.py)."""
import torch
from torch import nn

from bench import geometry as G
from bench.api import Registration
from bench.methods.learned import LearnedMethod


class SoftMatch(LearnedMethod):
    name = "soft_match"

    def __init__(self, hidden: int = 32, temperature: float = 0.1, **train):
        super().__init__(**train)
        self.hparams = {"hidden": int(hidden)}
        self.temperature = float(temperature)

    def make_model(self, args):
        return nn.Sequential(nn.Linear(3, args["hidden"]), nn.ReLU(), nn.Linear(args["hidden"], args["hidden"]))

    def _match(self, model, b):
        sm, tm = b.masks()
        def norm(x, m):  # each cloud centred and scaled on its own
            x = x - (x * m[..., None]).sum(1, keepdim=True) / m.sum(1)[:, None, None]
            return x / ((x.square().sum(-1) * m).sum(1) / m.sum(1)).sqrt()[:, None, None]

        f_s, f_t = model(norm(b.src, sm)), model(norm(b.tgt, tm))
        logits = (f_s @ f_t.transpose(1, 2)) / self.temperature
        p = logits.masked_fill(~tm[:, None], float("-inf")).softmax(-1)
        return G.procrustes(b.src, p @ b.tgt, sm.to(b.src.dtype))

    def loss(self, model, b, gen):
        T, _ = self._match(model, b)
        loss = (G.apply_transform(T, b.src) - G.apply_transform(b.T_gt, b.src)).square().sum(-1).mean()
        return loss, {"loss": float(loss.detach())}

    @torch.no_grad()
    def register(self, batch):
        T, ok = self._match(self.require_model(), self.prepare_batch(batch))
        return Registration(T_tgt_src=T, ok=ok)
