"""The teachers: P2P, point-to-plane and Generalised ICP, batched, recording the hint
trajectory of the paper's Algorithm 2 (step layout: ``bench.icp.hints``).

``run_icp(batch, cfg)`` runs every pair of a padded batch in lock-step: one ICP
iteration is one nearest-neighbour search (phase 1) and one transform estimate plus
error (phase 2) for all pairs at once; a pair that has stopped is frozen (identity
steps) while the others go on. Internally float64; outputs in the input's dtype, on
its device. On CPU, all three teachers under the P2/P12 hints run instead as one
compiled loop per pair (``bench._numba_kernels.run``: the same steps, equal to this code
to rounding, several times faster than torch's many tiny batched ops). Deterministic (no random numbers; ties in the nearest-neighbour search go
to the lowest index).

Algorithms (phase 2), with the correspondences seen as query -> reference pairs
(``tgt_to_src``: each target point queries the moved source; ``src_to_tgt``: each
source point queries the target, as Open3D does):

* ``p2p_icp``: Procrustes (SVD, ``bench.geometry.procrustes``); error = sum of squared
  distances.
* ``p2l_icp``: linearised point-to-plane least squares (Open3D's estimator). The plane
  is the **reference** point's: with the paper's ``tgt_to_src`` the normals are the
  source's (the paper: "the tangent plane of the corresponding transformed point in
  P_m"), rotated with the source as it moves; with ``src_to_tgt`` they are the
  target's (Open3D). Normals: ``bench.geometry.normals`` with ``k_normals`` neighbours,
  computed once on the input clouds (fallback for a degenerate neighbourhood: +z).
  Error = sum of squared point-to-plane distances.
  *Stability fallback* (``p2l_stability``, ``TeacherConfig`` default None = Open3D's behaviour; the ``p2l_icp`` method and the NAR-P2L hints set 100): a pair
  whose reference cloud is geometrically unstable under point-to-plane (Gelfand et al.
  2003, "Geometrically stable sampling for the ICP algorithm": the condition number of
  the 6x6 point-to-plane covariance ``sum [p x n; n][p x n; n]^T`` of the reference points
  ``p`` (centred, scaled to unit RMS radius) and their normals ``n`` is over
  ``p2l_stability``) runs as point-to-point ICP instead (its steps are Procrustes steps,
  its error the point-to-point error; ``Trajectory.meta["p2p_fallback"]`` lists it).
  Object centroids of a street all lie near one plane, so their normals are nearly all
  vertical (99 % with |n_z| > 0.9 on street_sim): x, y and yaw are unconstrained, the
  normal equations are near-singular without being exactly singular, and the solve
  takes steps of tens of metres to 1e9 m (Open3D's estimator does the same). On those
  clouds the condition number (:func:`p2l_condition`) is 80-12,000 (median ~1000;
  street_sim and the real scans of sequence 00); on 64 points uniform in a cube 4-42
  (256 points: 4-7), so ``p2l_stability: 100`` leaves dense-cloud runs as they were
  (equal to Open3D) and takes the fallback on ~97 % of centroid pairs (the few under 100
  still diverge less often). Small or nearly flat clouds (32 random points: up to ~300)
  are less stable too, and fall back where they are.
* ``g_icp``: one Gauss-Newton step on SE(3) per iteration, exactly Open3D's
  ``TransformationEstimationForGeneralizedICP``; covariances
  ``bench.geometry.regularized_covariances`` (eigenvalues -> ``(eps, 1, 1)``, Segal et
  al., Open3D), the source's moved with the source. Error = sum of the Mahalanobis
  distances ``d^T (C_j + R C_i R^T)^-1 d``.

For the linearised solvers the query side is the one moved in the solve (Open3D's
source); with ``tgt_to_src`` that is the target, and the source's step is the inverse
of the solved motion. This is exactly Open3D run with source and target swapped.

Termination (Algorithm 2 line 3/9): stop after the iteration whose error is
``<= tolerance`` or the ``max_iterations``-th iteration. Degenerate steps (a
rank-deficient Procrustes or normal-equation system: all correspondences onto one
point, collinear sets, a flat set under point-to-plane) are guarded (Procrustes keeps
a proper rotation; the linear solvers take the identity, as Open3D does), never NaN,
and flagged in ``Trajectory.degenerate`` / ``degenerate_h``.

Layout: the settings :mod:`bench.icp.config`, the input checks :mod:`bench.icp.checks`, the
stability test :mod:`bench.icp.stability`, the batched torch run :mod:`bench.icp.batched`, the
compiled CPU path :mod:`bench.icp.compiled`; here, :func:`run_icp`, which picks among them.
"""
from __future__ import annotations

import torch

from ..api import InputError, PairBatch
from .batched import _run
from .checks import batch_problems
from .compiled import _compiled_ok, _run_compiled
from .config import TeacherConfig
from .stability import p2l_unstable
from .trajectory import Trajectory, concat

Tensor = torch.Tensor


#: pairs per internal block, per algorithm (results do not depend on it: pairs never
#: interact). Large blocks amortise the per-op cost of torch; GICP's per-point 3x3
#: matrices want smaller blocks that stay in cache. Measured with ``bench.perf.teachers``.
CHUNK_PAIRS = {"p2p_icp": 1024, "p2l_icp": 1024, "g_icp": 256}


def _run_with_fallback(batch: PairBatch, cfg: TeacherConfig, unstable: Tensor, chunk_pairs: int | None) -> Trajectory:
    """Point-to-plane on the stable pairs, point-to-point on the others, in the batch's order."""
    from dataclasses import replace

    bad = unstable.nonzero().flatten()
    good = (~unstable).nonzero().flatten()
    parts, order = [], []
    if len(good):
        parts.append(run_icp(batch.select(good), replace(cfg, p2l_stability=None), chunk_pairs))
        order.append(good)
    parts.append(run_icp(batch.select(bad), replace(cfg, algorithm="p2p_icp", p2l_stability=None), chunk_pairs))
    order.append(bad)
    tr = concat(parts) if len(parts) > 1 else parts[0]
    inv = torch.empty(batch.batch_size, dtype=torch.long)
    inv[torch.cat(order).cpu()] = torch.arange(batch.batch_size)
    tr = tr.subset(inv.to(tr.src_h.device))
    meta = dict(tr.meta, teacher=cfg.to_dict(), p2p_fallback=unstable.cpu().tolist())
    return replace(tr, meta=meta)


def run_icp(batch: PairBatch, cfg: TeacherConfig, chunk_pairs: int | None = None) -> Trajectory:
    """Run teacher ``cfg.algorithm`` on every pair of ``batch`` and record its trajectory.

    Args:
        batch: ``src (B, N, 3)``, ``tgt (B, M, 3)``, optional masks, optional ``T_gt``.
        cfg: the teacher's settings.
        chunk_pairs: pairs run together internally (speed only; 0 = all at once; None =
            :data:`CHUNK_PAIRS` of the algorithm).
    Returns:
        a :class:`Trajectory` of ``B`` pairs, ``H = 1 + S * (most iterations run)`` steps
        (``S`` from :func:`bench.icp.hints.steps_per_iteration`).
    Raises:
        InputError for a pair that cannot be registered (see :func:`batch_problems`), or
        when ``gt_optimisation`` is set and ``batch.T_gt`` is missing.
    """
    problems = batch_problems(batch)
    if problems:
        raise InputError(problems[0][1] + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
    if cfg.gt_optimisation and batch.T_gt is None:
        raise InputError("gt_optimisation needs the ground-truth transforms T_gt in the batch")
    if cfg.p2l_stability is not None:
        unstable = p2l_unstable(batch, cfg)
        if bool(unstable.any()):
            return _run_with_fallback(batch, cfg, unstable, chunk_pairs)
    if _compiled_ok(batch, cfg):
        return _run_compiled(batch, cfg)
    if chunk_pairs is None:
        chunk_pairs = CHUNK_PAIRS[cfg.algorithm]
    if 0 < chunk_pairs < batch.batch_size:

        return concat([_run(batch.select(torch.arange(s, min(batch.batch_size, s + chunk_pairs))), cfg)
                       for s in range(0, batch.batch_size, chunk_pairs)])
    return _run(batch, cfg)
