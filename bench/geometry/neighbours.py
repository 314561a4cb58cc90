"""Nearest neighbours: the brute-force scan, the compiled kernel or a k-d tree (which one is
chosen here, by size), k nearest neighbours, gathering by index, and the correspondences an ICP
step matches. ``query (B, N, 3)``, ``ref (B, M, 3)``, masks ``(B, N)``/``(B, M)`` bool.
"""
from __future__ import annotations

import torch

from .transforms import dot3

Tensor = torch.Tensor


#: query x reference points per pair above which CPU searches use a k-d tree (scipy's
#: ``cKDTree``) instead of the exact brute-force scan (1024 x 1024 points); object-level
#: clouds (tens to hundreds of points) never reach it, so their results stay bit-identical
KDTREE_ABOVE = 1 << 20


def use_kdtree(query: Tensor, ref: Tensor) -> bool:
    return (query.device.type == "cpu" and int(query.shape[1]) * int(ref.shape[1]) > KDTREE_ABOVE
            and not (torch.is_grad_enabled() and (query.requires_grad or ref.requires_grad)))


_TREES: dict[tuple, object] = {}


def _tree(pts_t: Tensor, key: tuple):
    """A k-d tree of ``pts_t (R, 3)``, reused while the same unchanged reference is queried
    again (an ICP's fixed target: built once, not once per iteration)."""
    from scipy.spatial import cKDTree

    tree = _TREES.get(key)
    if tree is None:
        _TREES.clear()  # one live reference at a time: the memory of one tree
        tree = _TREES[key] = cKDTree(pts_t.detach().cpu().double().numpy())
    return tree


def _kdtree_knn(query: Tensor, ref: Tensor, ref_mask: Tensor | None, k: int) -> tuple[Tensor, Tensor]:
    """k nearest real reference points per query by a k-d tree: squared distances and
    indices into ``ref``, ``(B, N, k)``; ``inf`` and index 0 where a pair has no real
    reference point. Ties may go to either candidate."""
    B, N = query.shape[:2]
    d_out = torch.full((B, N, k), float("inf"), dtype=torch.float64)
    i_out = torch.zeros((B, N, k), dtype=torch.long)
    for b in range(B):
        full = ref_mask is None or bool(ref_mask[b].all())
        real = None if full else torch.nonzero(ref_mask[b].cpu(), as_tuple=False)[:, 0]
        n_real = ref.shape[1] if real is None else len(real)
        if n_real == 0:
            continue
        kk = min(k, n_real)
        probe = ref[b, :: max(1, ref.shape[1] // 16)].detach().double().sum().item()  # guards a reused buffer
        key = (ref.data_ptr(), ref._version, tuple(ref.shape), b, probe,
               None if ref_mask is None else (ref_mask.data_ptr(), ref_mask._version))
        pts = ref[b] if real is None else ref[b, real]
        d, j = _tree(pts, key).query(query[b].detach().cpu().double().numpy(), k=kk)
        j = torch.as_tensor(j, dtype=torch.long).reshape(N, kk)
        d_out[b, :, :kk] = torch.as_tensor(d, dtype=torch.float64).reshape(N, kk).square()
        i_out[b, :, :kk] = j if real is None else real[j]
    return d_out.to(query.dtype).to(query.device), i_out.to(query.device)


def _masked_sqdist(query: Tensor, ref: Tensor, ref_mask: Tensor | None) -> Tensor:
    d = torch.cdist(query, ref).square()
    if ref_mask is not None:
        d = d.masked_fill(~ref_mask[:, None, :], float("inf"))
    return d


def nearest_neighbor(
    query: Tensor,
    ref: Tensor,
    ref_mask: Tensor | None = None,
    chunk: int = 4096,
) -> tuple[Tensor, Tensor]:
    """For each query point its nearest reference point.

    Args:
        query: ``(B, N, 3)``; ref: ``(B, M, 3)``; ref_mask: ``(B, M)`` bool.
        chunk: query points per block, bounding memory to ``B * chunk * M`` (torch path;
            on CPU in float64 a compiled kernel runs instead, with no score matrix).
    Returns:
        squared distances ``(B, N)`` and indices ``(B, N)`` into ``ref``.
        Ties go to the lowest index (as a k-d tree scanning in order would); candidates
        within rounding of ``|q|^2 + |r|^2`` of each other count as tied. Distances are exact.
    """
    if query.shape[1] == 0 or ref.shape[1] == 0:
        empty = query.new_zeros(query.shape[0], 0)
        return empty, empty.long()
    if use_kdtree(query, ref):  # a scan, not an object cloud: a k-d tree (KDTREE_ABOVE)
        d, i = _kdtree_knn(query, ref, ref_mask, 1)
        return d[..., 0], i[..., 0]
    if (query.device.type == "cpu" and query.dtype == torch.float64 and ref.dtype == torch.float64
            and not (torch.is_grad_enabled() and (query.requires_grad or ref.requires_grad))):
        from .. import _kernels

        if _kernels.available():  # the same search as below, compiled: no score matrix in memory
            m = None if ref_mask is None else ref_mask.to(torch.bool).contiguous().numpy()
            v, i = _kernels.nearest_neighbor_f64(query.detach().contiguous().numpy(),
                                                 ref.detach().contiguous().numpy(), m)
            return torch.from_numpy(v), torch.from_numpy(i)
    # arg-min of |r|^2 - 2 q.r (one batched matmul, no square roots), on clouds centred
    # on a common point to limit cancellation; the returned distance is then recomputed
    # exactly from the coordinates of the chosen pair.
    centre = ref.mean(1, keepdim=True)
    q = query - centre
    r = ref - centre
    rr = dot3(r, r)[..., None]
    if ref_mask is not None:
        rr = rr.masked_fill(~ref_mask[..., None], float("inf"))
    # score = [q, 1] . [-2 r, |r|^2]: one matmul writes the whole score matrix
    r_aug = torch.cat([-2.0 * r, rr], -1).transpose(-1, -2)  # (B, 4, M)
    q_aug = torch.cat([q, torch.ones_like(q[..., :1])], -1)  # (B, N, 4)
    # blocks of pairs x queries small enough for the score matrix to stay in cache
    B, M = q.shape[0], r.shape[1]
    chunk = max(1, min(chunk, (1 << 18) // M))
    b_step = max(1, (1 << 18) // (min(chunk, q.shape[1]) * M))
    v = torch.empty(q.shape[:2], dtype=q.dtype, device=q.device)
    idx = torch.empty(q.shape[:2], dtype=torch.long, device=q.device)
    for b in range(0, B, b_step):
        for s in range(0, q.shape[1], chunk):
            score = torch.bmm(q_aug[b : b + b_step, s : s + chunk], r_aug[b : b + b_step])
            torch.min(score, -1, out=(v[b : b + b_step, s : s + chunk], idx[b : b + b_step, s : s + chunk]))
    diff = q - gather_points(r, idx)
    return torch.where(torch.isinf(v), v, dot3(diff, diff)), idx


def knn(
    x: Tensor,
    k: int,
    mask: Tensor | None = None,
    ref: Tensor | None = None,
    ref_mask: Tensor | None = None,
    chunk: int = 2048,
) -> tuple[Tensor, Tensor]:
    """k nearest neighbours of every point of ``x (B, N, D)`` in ``ref`` (default: ``x``
    itself, the point included). Returns squared distances and indices ``(B, N, k)``;
    where fewer than ``k`` real neighbours exist, the nearest one is repeated.
    ``mask`` is accepted for symmetry and is the default ``ref_mask``."""
    if ref is None:
        ref, ref_mask = x, (ref_mask if ref_mask is not None else mask)
    k_eff = min(k, ref.shape[1])
    if use_kdtree(x, ref):  # a scan: a k-d tree (KDTREE_ABOVE); the padding rule below as for the scan
        d, i = _kdtree_knn(x, ref, ref_mask, k_eff)
        if k_eff < k:
            i = torch.cat([i, i[..., :1].expand(*i.shape[:-1], k - k_eff)], -1)
            d = torch.cat([d, d[..., :1].expand(*d.shape[:-1], k - k_eff)], -1)
        return d, i
    dists, idxs = [], []
    for s in range(0, x.shape[1], chunk):
        d = _masked_sqdist(x[:, s : s + chunk], ref, ref_mask)
        v, i = d.topk(k_eff, dim=-1, largest=False)
        dists.append(v)
        idxs.append(i)
    d, i = torch.cat(dists, 1), torch.cat(idxs, 1)
    bad = ~torch.isfinite(d)
    if bad.any():
        i = torch.where(bad, i[..., :1].expand_as(i), i)
        d = torch.where(bad, d[..., :1].expand_as(d), d)
    if k_eff < k:
        pad = k - k_eff
        i = torch.cat([i, i[..., :1].expand(*i.shape[:-1], pad)], -1)
        d = torch.cat([d, d[..., :1].expand(*d.shape[:-1], pad)], -1)
    return d, i


def gather_points(x: Tensor, idx: Tensor) -> Tensor:
    """``x (B, N, C)``, ``idx (B, ...)`` -> ``(B, ..., C)``."""
    B = x.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


def correspondences(
    src: Tensor,
    tgt: Tensor,
    src_mask: Tensor | None = None,
    tgt_mask: Tensor | None = None,
    direction: str = "tgt_to_src",
) -> tuple[Tensor, Tensor, Tensor]:
    """Nearest-neighbour correspondences between a (moved) source and a target.

    ``direction="tgt_to_src"`` (the paper's): each real target point takes its nearest
    real source point; ``"src_to_tgt"``: each real source point takes its nearest
    target point.

    Args: src ``(B, N, 3)``, tgt ``(B, M, 3)``, masks ``(B, N)`` / ``(B, M)``.
    Returns:
        ``idx (B, K)`` long (K = M or N: the query side), ``dist (B, K)`` Euclidean
        distances, and the dense ``adj (B, N, M)`` bool (padding never matched).
    """
    if direction == "tgt_to_src":
        query, ref, qmask, rmask = tgt, src, tgt_mask, src_mask
    elif direction == "src_to_tgt":
        query, ref, qmask, rmask = src, tgt, src_mask, tgt_mask
    else:
        raise ValueError(f"direction must be 'tgt_to_src' or 'src_to_tgt', got {direction!r}")
    d2, idx = nearest_neighbor(query, ref, ref_mask=rmask)
    adj = torch.zeros(query.shape[0], query.shape[1], ref.shape[1], dtype=torch.bool, device=src.device)
    adj.scatter_(-1, idx[..., None], True)  # (B, query, ref)
    if qmask is not None:
        adj &= qmask[..., None]
    if direction == "tgt_to_src":
        adj = adj.transpose(-1, -2)
    dist = d2.clamp_min(0).sqrt()
    if qmask is not None:
        idx = idx.masked_fill(~qmask, 0)
        dist = dist.masked_fill(~qmask, 0.0)
    return idx, dist, adj
