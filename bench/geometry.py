"""Rigid geometry, batched, in torch, on the device of its inputs.

Every method and every metric calls these: one Procrustes, one nearest-neighbour
search, one normal and one covariance estimator for the whole benchmark, so that
no baseline wins or loses by carrying its own kernels.

Shapes: ``B`` pairs, ``N``/``M`` points, ``K`` neighbours. ``T`` is ``(B, 4, 4)``.
"""
from __future__ import annotations

import math

import torch

Tensor = torch.Tensor

#: relative singular-value ratio under which a Procrustes problem is flagged degenerate
DEGENERATE_RATIO = 1e-6


# ----------------------------------------------------------------------------- transforms


def make_transform(R: Tensor, t: Tensor) -> Tensor:
    """``(B, 3, 3)``, ``(B, 3)`` -> ``(B, 4, 4)``."""
    T = torch.zeros(*R.shape[:-2], 4, 4, dtype=R.dtype, device=R.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def identity(B: int, dtype: torch.dtype = torch.float32, device: torch.device | str | None = None) -> Tensor:
    """``(B, 4, 4)`` identities."""
    return torch.eye(4, dtype=dtype, device=device).expand(B, 4, 4).clone()


def apply_transform(T: Tensor, x: Tensor) -> Tensor:
    """Move points: ``T (B, 4, 4)``, ``x (B, N, 3)`` -> ``(B, N, 3)``."""
    return x @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


def compose(A: Tensor, B: Tensor) -> Tensor:
    """``A @ B``: first ``B``, then ``A``. ``(B, 4, 4)`` each."""
    return A @ B


def invert(T: Tensor) -> Tensor:
    """Inverse of rigid transforms ``(B, 4, 4)`` without a general matrix inverse."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = R.transpose(-1, -2)
    return make_transform(Rt, -(Rt @ t[..., None])[..., 0])


def rotation_angle_deg(R: Tensor) -> Tensor:
    """Angle of rotations ``(B, 3, 3)`` in degrees, ``(B,)``.

    ``atan2(|sin|, cos)`` from the skew and trace parts: the same angle as
    ``arccos((tr R - 1) / 2)`` but accurate near 0 deg and 180 deg, where the arccos
    form loses all precision in float32."""
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos = (tr - 1.0) / 2.0
    skew = torch.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin = skew.norm(dim=-1) / 2.0
    return torch.rad2deg(torch.atan2(sin, cos))


def axis_angle_to_matrix(axis: Tensor, angle: Tensor) -> Tensor:
    """Rodrigues: unit ``axis (B, 3)``, ``angle (B,)`` in radians -> ``(B, 3, 3)``."""
    axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*axis.shape[:-1], 3, 3)
    s = torch.sin(angle)[..., None, None]
    c = torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device).expand_as(K)
    return eye + s * K + (1 - c) * (K @ K)


def random_rotation(
    B: int,
    max_angle_deg: float | None = None,
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> Tensor:
    """Random rotations ``(B, 3, 3)``.

    ``max_angle_deg=None``: uniform (Haar) on SO(3), from normalised Gaussian
    quaternions. Otherwise a uniformly random axis and an angle uniform in
    ``[0, max_angle_deg]``.
    """
    if max_angle_deg is None:
        q = torch.randn(B, 4, generator=generator, dtype=torch.float64)
        q = q / q.norm(dim=-1, keepdim=True)
        w, x, y, z = q.unbind(-1)
        R = torch.stack(
            [
                1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
            ],
            dim=-1,
        ).reshape(B, 3, 3)
    else:
        axis = torch.randn(B, 3, generator=generator, dtype=torch.float64)
        angle = torch.rand(B, generator=generator, dtype=torch.float64) * math.radians(max_angle_deg)
        R = axis_angle_to_matrix(axis, angle)
    return R.to(dtype=dtype, device=device)


def dot3(a: Tensor, b: Tensor) -> Tensor:
    """Row-wise dot product of 3-vectors: ``(…, 3)``, ``(…, 3)`` -> ``(…)``. Spelled out
    because torch's reduction over a last axis of length 3 is several times slower."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


# ----------------------------------------------------------------------------- Procrustes


def procrustes(
    src: Tensor,
    tgt: Tensor,
    weights: Tensor | None = None,
    eps: float = 1e-12,
) -> tuple[Tensor, Tensor]:
    """Weighted Kabsch/Umeyama (no scale): the ``T`` minimising
    ``sum_i w_i |R src_i + t - tgt_i|^2``.

    Args:
        src: ``(B, K, 3)`` points to move.
        tgt: ``(B, K, 3)`` corresponding points.
        weights: ``(B, K)`` non-negative weights (0 for padding / no match);
            None means all ones.
    Returns:
        ``T (B, 4, 4)`` and ``ok (B,)`` bool. ``ok`` is False where the problem is
        degenerate (total weight ~0, or all weighted points on a line or a point);
        there ``T`` is still a proper rotation (det +1, never NaN): the identity
        when the weights vanish, otherwise the SVD's answer with the reflection fixed.
    """
    if weights is None:
        weights = torch.ones(src.shape[:-1], dtype=src.dtype, device=src.device)
    w = weights.to(src.dtype).clamp_min(0)
    wsum = w.sum(-1, keepdim=True)  # (B, 1)
    has_weight = wsum[..., 0] > eps
    wn = w / wsum.clamp_min(eps)
    mu_s = (wn[..., None] * src).sum(-2)  # (B, 3)
    mu_t = (wn[..., None] * tgt).sum(-2)
    xs = src - mu_s[..., None, :]
    xt = tgt - mu_t[..., None, :]
    H = (xs * wn[..., None]).transpose(-1, -2) @ xt  # (B, 3, 3)
    H = torch.nan_to_num(H)
    U, S, Vh = torch.linalg.svd(H)
    V = Vh.transpose(-1, -2)
    d = torch.sign(torch.det(V @ U.transpose(-1, -2)))
    d = torch.where(d == 0, torch.ones_like(d), d)
    D = torch.ones_like(S)
    D[..., 2] = d
    R = V @ (D[..., None] * U.transpose(-1, -2))
    scale = S[..., 0].clamp_min(eps)
    # a line (or a point) leaves the rotation about it undetermined: rank < 2
    nondegenerate = S[..., 1] > DEGENERATE_RATIO * scale
    ok = has_weight & nondegenerate & (S[..., 0] > eps)
    eye = torch.eye(3, dtype=src.dtype, device=src.device).expand_as(R)
    R = torch.where(has_weight[..., None, None], R, eye)
    t = mu_t - (R @ mu_s[..., None])[..., 0]
    t = torch.where(has_weight[..., None], t, torch.zeros_like(t))
    return make_transform(R, t), ok


#: the robust kernels of :func:`robust_procrustes`
ROBUST_KERNELS = ("geman_mcclure", "cauchy")


def robust_procrustes(
    src: Tensor,
    tgt: Tensor,
    weights: Tensor | None = None,
    sigma: float = 1.0,
    kernel: str = "geman_mcclure",
    iterations: int = 20,
) -> tuple[Tensor, Tensor]:
    """:func:`procrustes` with a robust kernel on the residuals, by iteratively reweighted
    least squares: start from the weighted fit, then refit ``iterations`` times with
    ``weights * rho'(r) / r`` of each pair's residual ``r = |R src + t - tgt|``.

    ``geman_mcclure``: ``(sigma^2 / (sigma^2 + r^2))^2`` (KISS-ICP's kernel; a pair ``3 sigma``
    off weighs 1 %); ``cauchy``: ``1 / (1 + (r / sigma)^2)``. ``sigma`` is in the points' units.
    A fit whose robust weights vanish (every pair far off) keeps the last fit that had weight.

    Returns ``T (B, 4, 4)`` and ``ok (B,)``: ``ok`` of the starting (weighted, unkernelled) fit, as
    :func:`procrustes`; a reweighted fit that is degenerate is not taken.
    """
    if kernel not in ROBUST_KERNELS:
        raise ValueError(f"robust_procrustes: kernel must be one of {', '.join(ROBUST_KERNELS)}, got {kernel!r}")
    if not (sigma > 0 and math.isfinite(sigma)):
        raise ValueError(f"robust_procrustes: sigma must be a positive number, got {sigma!r}")
    if weights is None:
        weights = torch.ones(src.shape[:-1], dtype=src.dtype, device=src.device)
    w0 = weights.to(src.dtype).clamp_min(0)
    T, ok = procrustes(src, tgt, w0)
    s2 = float(sigma) ** 2
    for _ in range(int(iterations)):
        r2 = (apply_transform(T, src) - tgt).pow(2).sum(-1)
        k = (s2 / (s2 + r2)).pow(2) if kernel == "geman_mcclure" else 1.0 / (1.0 + r2 / s2)
        T_new, ok_new = procrustes(src, tgt, w0 * k)
        keep = ok_new[:, None, None]
        T = torch.where(keep, T_new, T)
    return T, ok


def regularized_procrustes(src: Tensor, tgt: Tensor, weights: Tensor, reg: float) -> tuple[Tensor, Tensor]:
    """:func:`procrustes` of ``src``/``tgt (B, K, 3)`` with weights ``weights (B, K)`` and a Tikhonov term
    ``reg * (weighted mean squared radius of src / 3) * I`` added to the weighted cross-covariance ``H``,
    through six virtual pairs ``mu_s +- a e_k -> mu_t +- a e_k`` of total weight ``3 reg`` times the
    weight sum (the weighted centroids stay where they are). Near-degenerate matches (a line) then
    still give a proper, finite rotation."""
    wsum = weights.sum(1, keepdim=True)
    wn = weights / wsum.clamp_min(1e-12)
    mu_s = (wn[..., None] * src).sum(1, keepdim=True)  # (B, 1, 3)
    mu_t = (wn[..., None] * tgt).sum(1, keepdim=True)
    a = ((wn * (src - mu_s).square().sum(-1)).sum(1) / 3).sqrt()[:, None, None]  # (B, 1, 1)
    eye = torch.eye(3, dtype=src.dtype, device=src.device)
    offs = torch.cat([eye, -eye])[None] * a  # (B, 6, 3)
    vs, vt = mu_s + offs, mu_t + offs
    wv = (reg * wsum / 2).expand(-1, 6)
    return procrustes(torch.cat([src, vs], 1), torch.cat([tgt, vt], 1), torch.cat([weights, wv], 1))


def is_proper_rotation(T: Tensor, tol: float = 1e-3) -> Tensor:
    """``(B,)`` True where ``T (B, 4, 4)`` is finite and its rotation block orthonormal with det +1
    (both to ``tol``)."""
    R = T[:, :3, :3]
    finite = torch.isfinite(T).flatten(1).all(1)
    Rs = torch.nan_to_num(R)
    ortho = (Rs @ Rs.transpose(1, 2) - torch.eye(3, dtype=R.dtype, device=R.device)).abs().flatten(1).amax(1) < tol
    return finite & ortho & ((torch.det(Rs) - 1).abs() < tol)


# ----------------------------------------------------------------------------- neighbours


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
        from . import _kernels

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


def masked_median(v: Tensor, valid: Tensor) -> Tensor:
    """Median over the last axis of ``v (B, N)`` where ``valid``; NaN where none is valid."""
    big = torch.where(valid, v, torch.full_like(v, float("inf")))
    s = big.sort(-1).values
    n = valid.sum(-1)
    idx = ((n - 1).clamp_min(0) // 2)[:, None]
    med = s.gather(-1, idx)[:, 0]
    return torch.where(n > 0, med, torch.full_like(med, float("nan")))


def nn_spacing(x: Tensor, mask: Tensor) -> Tensor:
    """Median distance of each real point of ``x (B, N, 3)`` to its nearest *distinct* real
    point (repeated points do not count as neighbours): ``(B,)``, NaN if none."""
    d = torch.cdist(x, x)
    scale = d.amax(dim=(1, 2), keepdim=True).clamp_min(1e-12)
    pair = mask[:, :, None] & mask[:, None, :] & (d > 1e-6 * scale)
    d = torch.where(pair, d, torch.full_like(d, float("inf")))
    nn_d = d.min(-1).values
    return masked_median(nn_d, torch.isfinite(nn_d) & mask)


def gather_points(x: Tensor, idx: Tensor) -> Tensor:
    """``x (B, N, C)``, ``idx (B, ...)`` -> ``(B, ..., C)``."""
    B = x.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


# ----------------------------------------------------------------------------- local shape


def local_covariances(x: Tensor, k: int = 20, mask: Tensor | None = None) -> Tensor:
    """Covariance of each point's ``k`` nearest neighbours (itself included),
    normalised by the neighbour count as Open3D does: ``(B, N, 3)`` -> ``(B, N, 3, 3)``."""
    if (x.device.type == "cpu" and x.dtype == torch.float64 and x.shape[1] > 0 and not use_kdtree(x, x)
            and not (torch.is_grad_enabled() and x.requires_grad)):
        from . import _kernels

        if _kernels.available():  # the same neighbours and sums, compiled (no N x N matrix)
            m = None if mask is None else mask.to(torch.bool).contiguous().numpy()
            return torch.from_numpy(_kernels.local_covariances_f64(x.detach().contiguous().numpy(), k, m))
    _, idx = knn(x, k, mask=mask)
    nb = gather_points(x, idx)  # (B, N, k, 3)
    mu = nb.mean(-2, keepdim=True)
    d = nb - mu
    return d.transpose(-1, -2) @ d / nb.shape[-2]


def normals(x: Tensor, k: int = 20, mask: Tensor | None = None) -> Tensor:
    """Unit normals ``(B, N, 3)`` as the eigenvector of the smallest eigenvalue of the
    k-NN covariance. Sign: oriented towards the origin-facing side is not defined;
    we flip each normal so that its largest-magnitude component is positive, which
    makes the result deterministic (point-to-plane costs are sign-free).

    Fallback: where the neighbourhood is degenerate (all neighbours identical,
    covariance ~0) the normal is ``(0, 0, 1)``."""
    C = local_covariances(x, k, mask)
    if C.device.type == "cpu" and C.dtype == torch.float64 and not (torch.is_grad_enabled() and C.requires_grad):
        from . import _kernels

        if _kernels.available():  # the same rule with a compiled closed-form 3x3 eigensolver instead of LAPACK
            flat = C.detach().reshape(-1, 3, 3).contiguous().numpy()
            return torch.from_numpy(_kernels.normals_from_cov_f64(flat)).reshape(*C.shape[:-2], 3)
    evals, evecs = torch.linalg.eigh(C.double())
    n = evecs[..., :, 0].to(x.dtype)  # smallest eigenvalue's eigenvector
    degenerate = evals[..., 2] <= 1e-12 * evals[..., 2].new_ones(()).clamp_min(1.0)
    up = torch.zeros_like(n)
    up[..., 2] = 1.0
    n = torch.where(degenerate[..., None], up, n)
    big = n.abs().argmax(-1, keepdim=True)
    sign = torch.sign(torch.gather(n, -1, big))
    sign = torch.where(sign == 0, torch.ones_like(sign), sign)
    return n * sign


def regularized_covariances(
    x: Tensor, k: int = 20, mask: Tensor | None = None, epsilon: float = 1e-3
) -> Tensor:
    """Generalised-ICP covariances (Segal et al.; Open3D): the k-NN covariance with
    its eigenvalues replaced by ``(1, 1, epsilon)`` so every point is modelled as a
    small plane patch. ``(B, N, 3)`` -> ``(B, N, 3, 3)``.

    Fallback: a degenerate neighbourhood (zero covariance) keeps the eigenvectors of
    the zero matrix (the axes), i.e. a plane patch in the x-y plane; flat and
    collinear neighbourhoods are well defined by construction of the regulariser."""
    C = local_covariances(x, k, mask)
    evals, evecs = torch.linalg.eigh(C.double())
    vals = torch.tensor([epsilon, 1.0, 1.0], dtype=torch.float64, device=x.device)
    out = evecs @ torch.diag_embed(vals.expand_as(evals)) @ evecs.transpose(-1, -2)
    return out.to(x.dtype)


# ----------------------------------------------------------------------------- checks


def check_cloud(points: Tensor, name: str = "cloud", min_points: int = 3) -> None:
    """Raise :class:`bench.api.InputError` for a cloud that cannot be registered:
    wrong shape, NaN/inf, fewer than ``min_points`` points, all points identical or
    collinear. ``points`` is ``(N, 3)``."""
    from .api import InputError

    if points.dim() != 2 or points.shape[-1] != 3:
        raise InputError(f"{name}: expected an (N, 3) array of points, got shape {tuple(points.shape)}")
    if points.shape[0] == 0:
        raise InputError(f"{name}: the cloud is empty")
    if not torch.isfinite(points).all():
        bad = int((~torch.isfinite(points)).any(-1).sum())
        raise InputError(f"{name}: {bad} point(s) have NaN or infinite coordinates")
    if points.shape[0] < min_points:
        raise InputError(f"{name}: {points.shape[0]} point(s); registration needs at least {min_points}")
    p = points.double()
    c = p - p.mean(0)
    s = torch.linalg.svdvals(c)
    scale = max(float(s[0]), 1e-300)
    if float(s[0]) <= 1e-9 * max(1.0, float(p.abs().max())):
        raise InputError(f"{name}: all {points.shape[0]} points are identical")
    if float(s[1]) <= 1e-9 * scale:
        raise InputError(f"{name}: all points are collinear; the rotation about that line is undetermined")


# ----------------------------------------------------------------------------- correspondences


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
