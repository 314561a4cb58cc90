"""The numba kernels of ``bench._kernels`` (imported only where numba is available).

Module-level functions so that numba caches their machine code on disk (``cache=True``:
``__pycache__`` next to this file); see ``bench._kernels`` for the wrappers and contracts.
"""
# ruff: noqa
import numba
import numpy as np

nj = numba.njit(cache=True, nogil=True, boundscheck=False)


@nj
def nn(q, r, ref_mask, use_mask, out_v, out_i):  # pragma: no cover - compiled
    """``q (B, N, 3)``, ``r (B, M, 3)`` float64, ``ref_mask (B, M)`` bool (read when
    ``use_mask``) -> ``out_v (B, N)`` squared distance, ``out_i (B, N)`` int64 index.
    Scores ``|r|^2 - 2 q.r`` on clouds centred on the reference's mean (the torch
    twin's formula); the loop runs over reference points outside and queries inside,
    so the compare-and-select vectorises across queries. Strict ``<`` in index order:
    ties go to the lowest index. The distance is recomputed from the chosen pair."""
    B, N, M = q.shape[0], q.shape[1], r.shape[1]
    qx = np.empty(N)
    qy = np.empty(N)
    qz = np.empty(N)
    bv = np.empty(N)
    bi = np.empty(N, dtype=np.int64)
    for b in range(B):
        cx = 0.0
        cy = 0.0
        cz = 0.0
        for j in range(M):
            cx += r[b, j, 0]
            cy += r[b, j, 1]
            cz += r[b, j, 2]
        cx /= M
        cy /= M
        cz /= M
        for i in range(N):
            qx[i] = q[b, i, 0] - cx
            qy[i] = q[b, i, 1] - cy
            qz[i] = q[b, i, 2] - cz
            bv[i] = np.inf
            bi[i] = 0
        for j in range(M):
            if use_mask and not ref_mask[b, j]:
                continue
            x = r[b, j, 0] - cx
            y = r[b, j, 1] - cy
            z = r[b, j, 2] - cz
            rx = -2.0 * x
            ry = -2.0 * y
            rz = -2.0 * z
            rr = x * x + y * y + z * z
            for i in range(N):
                s = qx[i] * rx + qy[i] * ry + qz[i] * rz + rr
                m = s < bv[i]
                bv[i] = s if m else bv[i]
                bi[i] = j if m else bi[i]
        for i in range(N):
            k = bi[i]
            out_i[b, i] = k
            if bv[i] == np.inf:
                out_v[b, i] = np.inf
            else:
                dx = qx[i] - (r[b, k, 0] - cx)
                dy = qy[i] - (r[b, k, 1] - cy)
                dz = qz[i] - (r[b, k, 2] - cz)
                out_v[b, i] = dx * dx + dy * dy + dz * dz


@nj
def jacobi_sym(A, V):  # pragma: no cover
    """Cyclic Jacobi on a symmetric ``A (n, n)`` in place: ``A`` -> diagonal eigenvalues,
    ``V`` -> eigenvectors (columns)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            V[i, j] = 1.0 if i == j else 0.0
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale += A[i, j] * A[i, j]
    for _sweep in range(50):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += A[i, j] * A[i, j]
        if off <= 1e-34 * scale or off == 0.0:
            break
        for p in range(n):
            for q in range(p + 1, n):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp = A[k, p]
                    akq = A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(n):
                    apk = A[p, k]
                    aqk = A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp = V[k, p]
                    vkq = V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq


@nj
def nn_one(q, r, rmask, use_mask, qx, qy, qz, bv, bi, out_i, out_d2, rs):  # pragma: no cover
    """The nearest-neighbour kernel above for one pair: ``q (Q, 3)``, ``r (R, 3)``; the
    running best index is kept as a float64 (exact) so that the compare-and-select
    works on lanes of one width. ``rs (5, R)`` scratch: the real reference points
    (``-2 x``, ``-2 y``, ``-2 z``, ``|x|^2``, index) in index order, then the query loop
    takes them 4 at a time (register-blocked: each query's running best is loaded
    and stored once per block, the scores and strict ``<`` in index order unchanged)."""
    Q, R = q.shape[0], r.shape[0]
    cx = 0.0
    cy = 0.0
    cz = 0.0
    for j in range(R):
        cx += r[j, 0]
        cy += r[j, 1]
        cz += r[j, 2]
    cx /= R
    cy /= R
    cz /= R
    for i in range(Q):
        qx[i] = q[i, 0] - cx
        qy[i] = q[i, 1] - cy
        qz[i] = q[i, 2] - cz
        bv[i] = np.inf
        bi[i] = 0.0
    nr = 0
    for j in range(R):
        if use_mask and not rmask[j]:
            continue
        x = r[j, 0] - cx
        y = r[j, 1] - cy
        z = r[j, 2] - cz
        rs[0, nr] = -2.0 * x
        rs[1, nr] = -2.0 * y
        rs[2, nr] = -2.0 * z
        rs[3, nr] = x * x + y * y + z * z
        rs[4, nr] = float(j)
        nr += 1
    j = 0
    while j + 4 <= nr:
        x0, y0, z0, w0, f0 = rs[0, j + 0], rs[1, j + 0], rs[2, j + 0], rs[3, j + 0], rs[4, j + 0]
        x1, y1, z1, w1, f1 = rs[0, j + 1], rs[1, j + 1], rs[2, j + 1], rs[3, j + 1], rs[4, j + 1]
        x2, y2, z2, w2, f2 = rs[0, j + 2], rs[1, j + 2], rs[2, j + 2], rs[3, j + 2], rs[4, j + 2]
        x3, y3, z3, w3, f3 = rs[0, j + 3], rs[1, j + 3], rs[2, j + 3], rs[3, j + 3], rs[4, j + 3]
        for i in range(Q):
            a, b_, c = qx[i], qy[i], qz[i]
            v = bv[i]
            k = bi[i]
            s = a * x0 + b_ * y0 + c * z0 + w0
            m = s < v
            v = s if m else v
            k = f0 if m else k
            s = a * x1 + b_ * y1 + c * z1 + w1
            m = s < v
            v = s if m else v
            k = f1 if m else k
            s = a * x2 + b_ * y2 + c * z2 + w2
            m = s < v
            v = s if m else v
            k = f2 if m else k
            s = a * x3 + b_ * y3 + c * z3 + w3
            m = s < v
            v = s if m else v
            k = f3 if m else k
            bv[i] = v
            bi[i] = k
        j += 4
    while j < nr:
        rx, ry, rz, rr, fj = rs[0, j], rs[1, j], rs[2, j], rs[3, j], rs[4, j]
        for i in range(Q):
            s = qx[i] * rx + qy[i] * ry + qz[i] * rz + rr
            m = s < bv[i]
            bv[i] = s if m else bv[i]
            bi[i] = fj if m else bi[i]
        j += 1
    for i in range(Q):
        k = int(bi[i])
        out_i[i] = k
        if bv[i] == np.inf:
            out_d2[i] = np.inf
        else:
            dx = qx[i] - (r[k, 0] - cx)
            dy = qy[i] - (r[k, 1] - cy)
            dz = qz[i] - (r[k, 2] - cz)
            out_d2[i] = dx * dx + dy * dy + dz * dz


@numba.njit(cache=True, nogil=True, boundscheck=False, fastmath={"contract"})
def top2_f32(q32, r32, nr, Q):  # pragma: no cover - compiled
    """The float32 pass of ``nn_one32``: ``q32 (6, Q)`` rows x, y, z in, then the best
    score, the second-best score and the best's index (as float32) out, over the ``nr``
    references ``r32 (5, R)`` (-2x, -2y, -2z, |x|^2, index), 4 per query pass. The only
    function here allowed to fuse multiply-adds: its scores need only be within a bound."""
    qa = q32[0]
    qb = q32[1]
    qc = q32[2]
    b1 = q32[3]
    b2 = q32[4]
    bk = q32[5]
    for i in range(Q):
        b1[i] = np.float32(np.inf)
        b2[i] = np.float32(np.inf)
        bk[i] = np.float32(0.0)
    j = 0
    while j + 4 <= nr:
        x0, y0, z0, w0, f0 = r32[0, j + 0], r32[1, j + 0], r32[2, j + 0], r32[3, j + 0], r32[4, j + 0]
        x1, y1, z1, w1, f1 = r32[0, j + 1], r32[1, j + 1], r32[2, j + 1], r32[3, j + 1], r32[4, j + 1]
        x2, y2, z2, w2, f2 = r32[0, j + 2], r32[1, j + 2], r32[2, j + 2], r32[3, j + 2], r32[4, j + 2]
        x3, y3, z3, w3, f3 = r32[0, j + 3], r32[1, j + 3], r32[2, j + 3], r32[3, j + 3], r32[4, j + 3]
        for i in range(Q):
            a, b_, c = qa[i], qb[i], qc[i]
            v = b1[i]
            v2 = b2[i]
            k = bk[i]
            s = a * x0 + (b_ * y0 + (c * z0 + w0))
            t = s if s > v else v
            v2 = t if t < v2 else v2
            m = s < v
            v = s if m else v
            k = f0 if m else k
            s = a * x1 + (b_ * y1 + (c * z1 + w1))
            t = s if s > v else v
            v2 = t if t < v2 else v2
            m = s < v
            v = s if m else v
            k = f1 if m else k
            s = a * x2 + (b_ * y2 + (c * z2 + w2))
            t = s if s > v else v
            v2 = t if t < v2 else v2
            m = s < v
            v = s if m else v
            k = f2 if m else k
            s = a * x3 + (b_ * y3 + (c * z3 + w3))
            t = s if s > v else v
            v2 = t if t < v2 else v2
            m = s < v
            v = s if m else v
            k = f3 if m else k
            b1[i] = v
            b2[i] = v2
            bk[i] = k
        j += 4
    while j < nr:
        x0, y0, z0, w0, f0 = r32[0, j], r32[1, j], r32[2, j], r32[3, j], r32[4, j]
        for i in range(Q):
            v = b1[i]
            s = qa[i] * x0 + (qb[i] * y0 + (qc[i] * z0 + w0))
            t = s if s > v else v
            b2[i] = t if t < b2[i] else b2[i]
            m = s < v
            b1[i] = s if m else v
            bk[i] = f0 if m else bk[i]
        j += 1


@nj
def nn_one32(q, r, rmask, use_mask, qx, qy, qz, bv, bi, out_i, out_d2, rs, q32, r32,
             kp, lb, dl, warm):  # pragma: no cover
    """``nn_one`` (same arguments, same outputs bit for bit) with a float32 pre-pass
    (``top2_f32``; ``q32 (6, Q)``, ``r32 (5, R)`` float32 scratch) and a warm start
    (``kp (Q,)`` int64, ``lb (Q,)``, ``dl (Q,)`` float64 state, read when ``warm``).

    Float32 pass: the float32 scores (twice the SIMD lanes) give each query its best and
    second-best score; where their gap exceeds twice a bound on the error of either score
    (the float32 one, and the float64 one that ``nn_one`` compares) against the exact
    score of the float64 inputs, the float64 argmin is that same index and unique (so the
    tie rule cannot matter); else (ties, near ties) the query is scanned as ``nn_one``
    does, in float64, strict ``<`` in index order. The distance is recomputed in float64
    from the chosen pair. The bound: with ``u = 2^-24`` (float32 rounding), the score
    ``-2 q.r + |r|^2`` from rounded inputs in at most 3 products and 3 sums is within
    ``~6.01 u S`` of the exact one, and the float64 one within ``5 * 2^-53 S``, where ``S``
    bounds the sum of the terms' magnitudes: ``2 |q| max|r| + max|r|^2 <= |q|^2 + 2 max|r|^2``.
    Used: ``2^-20 S`` (16 u) plus ``2^-126`` (subnormal products).

    Warm start: on return ``kp`` holds the neighbours and ``lb`` a lower bound on each
    query's true distance to every other real reference (-1: none). The caller sets
    ``dl[i]`` to a bound on how far query ``i`` moved relative to the references since
    (a rigid step moves every point by at most its displacement); when ``warm``, a query
    whose old neighbour's squared distance (computed now, as reported) stays below
    ``(lb - dl)^2`` by more than ``2^-24 S`` (orders above every rounding involved) keeps
    it without a scan: it is still the unique float64 argmin. Non-finite or huge
    magnitudes take the float64 scan: all of it for the references (``|r|^2 > 1e30``),
    per query for the queries (``S > 1e30``)."""
    Q, R = q.shape[0], r.shape[0]
    if R >= 16777216:  # indices exact in float32
        nn_one(q, r, rmask, use_mask, qx, qy, qz, bv, bi, out_i, out_d2, rs)
        for i in range(Q):
            kp[i] = out_i[i]
            lb[i] = -1.0
        return
    cx = 0.0
    cy = 0.0
    cz = 0.0
    for j in range(R):
        cx += r[j, 0]
        cy += r[j, 1]
        cz += r[j, 2]
    cx /= R
    cy /= R
    cz /= R
    for i in range(Q):
        qx[i] = q[i, 0] - cx
        qy[i] = q[i, 1] - cy
        qz[i] = q[i, 2] - cz
    nr = 0
    rmax2 = 0.0
    bad = False
    for j in range(R):
        if use_mask and not rmask[j]:
            continue
        x = r[j, 0] - cx
        y = r[j, 1] - cy
        z = r[j, 2] - cz
        w = x * x + y * y + z * z
        r32[0, nr] = np.float32(-2.0 * x)
        r32[1, nr] = np.float32(-2.0 * y)
        r32[2, nr] = np.float32(-2.0 * z)
        r32[3, nr] = np.float32(w)
        r32[4, nr] = np.float32(j)
        rmax2 = w if w > rmax2 else rmax2
        bad = bad or not w <= 1e30
        nr += 1
    if bad or nr == 0:  # a NaN, inf or huge reference (or none): the float64 scan for everything
        nn_one(q, r, rmask, use_mask, qx, qy, qz, bv, bi, out_i, out_d2, rs)
        for i in range(Q):
            kp[i] = out_i[i]
            lb[i] = -1.0
        return
    r2 = 2.0 * rmax2
    # warm start: keep the old neighbour where the bound proves it; compact the rest
    nq = 0
    if not warm:  # every query scanned (a branch-free loop)
        for i in range(Q):
            q32[0, i] = np.float32(qx[i])
            q32[1, i] = np.float32(qy[i])
            q32[2, i] = np.float32(qz[i])
            bi[i] = float(i)
        nq = Q
    for i in range(Q if warm else 0):
        a, b_, c = qx[i], qy[i], qz[i]
        S = (a * a + b_ * b_ + c * c) + r2
        keep = False
        if S <= 1e30:
            k = kp[i]
            dx = a - (r[k, 0] - cx)
            dy = b_ - (r[k, 1] - cy)
            dz = c - (r[k, 2] - cz)
            d2 = dx * dx + dy * dy + dz * dz
            L = lb[i] - dl[i]
            if L > 0.0 and L * L - d2 > 5.9604644775390625e-08 * S + 1.1754943508222875e-38:
                keep = True
                out_i[i] = k
                out_d2[i] = d2
                lb[i] = L
        if not keep:
            q32[0, nq] = np.float32(a)
            q32[1, nq] = np.float32(b_)
            q32[2, nq] = np.float32(c)
            bi[nq] = float(i)
            nq += 1
    if nq == 0:
        return
    top2_f32(q32, r32, nr, nq)
    nbad = 0
    for t in range(nq):  # accept, or flag (bv[t] = 1) for the float64 scan
        i = int(bi[t])
        a, b_, c = qx[i], qy[i], qz[i]
        qq = a * a + b_ * b_ + c * c
        S = qq + r2
        e = 9.5367431640625e-07 * S + 1.1754943508222875e-38  # 2^-20 S + 2^-126
        s1 = float(q32[3, t])
        s2 = float(q32[4, t])
        ok = (S <= 1e30) & (s2 - s1 > 2.0 * e)
        k = int(q32[5, t])
        out_i[i] = k
        kp[i] = k
        # the second best's true squared distance >= s2 - e + |q|^2 (less a margin for |q|^2)
        l2 = s2 - e + qq - 9.094947017729282e-13 * S  # 2^-40 S
        lb[i] = np.sqrt(l2) if (ok and l2 > 0.0) else -1.0
        bv[t] = 0.0 if ok else 1.0
        nbad += 0 if ok else 1
        dx = a - (r[k, 0] - cx)
        dy = b_ - (r[k, 1] - cy)
        dz = c - (r[k, 2] - cz)
        out_d2[i] = dx * dx + dy * dy + dz * dz
    if nbad == 0:
        return
    for t in range(nq):
        if bv[t] == 0.0:
            continue
        # a near tie (or huge): nn_one's float64 scan for this query (the same scores)
        i = int(bi[t])
        a, b_, c = qx[i], qy[i], qz[i]
        v = np.inf
        k = 0
        for j in range(R):
            if use_mask and not rmask[j]:
                continue
            x = r[j, 0] - cx
            y = r[j, 1] - cy
            z = r[j, 2] - cz
            s = a * (-2.0 * x) + b_ * (-2.0 * y) + c * (-2.0 * z) + (x * x + y * y + z * z)
            m = s < v
            v = s if m else v
            k = j if m else k
        out_i[i] = k
        kp[i] = k
        lb[i] = -1.0
        if v == np.inf:
            out_d2[i] = np.inf
        else:
            dx = a - (r[k, 0] - cx)
            dy = b_ - (r[k, 1] - cy)
            dz = c - (r[k, 2] - cz)
            out_d2[i] = dx * dx + dy * dy + dz * dz

@nj
def procrustes_one(sp, tp, w, Nm, Vm, T, S, ms, mt, W, A2):  # pragma: no cover
    """``bench.geometry.procrustes`` for one pair, by Horn's quaternion (the same
    optimum as the reflection-fixed SVD): ``sp``, ``tp (K, 3)``, ``w (K,)`` -> ``T (4, 4)``
    in place (``S (3, 3)``, ``ms``, ``mt (3,)``, ``A2 (4, 4)`` scratch); returns ok.
    ``W (4, 4)``: the previous call's eigenvectors, a warm start (Jacobi runs on
    ``W^T N W``, nearly diagonal when ICP's cross-covariance changes little between
    iterations; the result is the same to rounding), updated in place. Singular values of the cross-covariance from the
    eigenvalues of Horn's matrix (``s1 = (l0 + l1) / 2``, ``s2 = (l0 + l2) / 2``)."""
    eps = 1e-12
    K = sp.shape[0]
    wsum = 0.0
    for k in range(K):
        wsum += max(w[k], 0.0)
    has_weight = wsum > eps
    ws = max(wsum, eps)
    for a in range(3):
        ms[a] = 0.0
        mt[a] = 0.0
        for c in range(3):
            S[a, c] = 0.0
    for k in range(K):
        wn = max(w[k], 0.0) / ws
        for a in range(3):
            ms[a] += wn * sp[k, a]
            mt[a] += wn * tp[k, a]
    for k in range(K):
        wn = max(w[k], 0.0) / ws
        if wn == 0.0:
            continue
        for a in range(3):
            xa = (sp[k, a] - ms[a]) * wn
            for b in range(3):
                S[a, b] += xa * (tp[k, b] - mt[b])
    for a in range(3):
        for b in range(3):
            if not np.isfinite(S[a, b]):
                S[a, b] = 0.0
    sxx, sxy, sxz = S[0, 0], S[0, 1], S[0, 2]
    syx, syy, syz = S[1, 0], S[1, 1], S[1, 2]
    szx, szy, szz = S[2, 0], S[2, 1], S[2, 2]
    Nm[0, 0] = sxx + syy + szz
    Nm[0, 1] = Nm[1, 0] = syz - szy
    Nm[0, 2] = Nm[2, 0] = szx - sxz
    Nm[0, 3] = Nm[3, 0] = sxy - syx
    Nm[1, 1] = sxx - syy - szz
    Nm[1, 2] = Nm[2, 1] = sxy + syx
    Nm[1, 3] = Nm[3, 1] = szx + sxz
    Nm[2, 2] = -sxx + syy - szz
    Nm[2, 3] = Nm[3, 2] = syz + szy
    Nm[3, 3] = -sxx - syy + szz
    for a in range(4):  # A2 = N W, then Nm = W^T A2
        for c in range(4):
            A2[a, c] = Nm[a, 0] * W[0, c] + Nm[a, 1] * W[1, c] + Nm[a, 2] * W[2, c] + Nm[a, 3] * W[3, c]
    for a in range(4):
        for c in range(4):
            Nm[a, c] = W[0, a] * A2[0, c] + W[1, a] * A2[1, c] + W[2, a] * A2[2, c] + W[3, a] * A2[3, c]
    for a in range(4):
        for c in range(a + 1, 4):
            v = 0.5 * (Nm[a, c] + Nm[c, a])
            Nm[a, c] = v
            Nm[c, a] = v
    jacobi_sym(Nm, Vm)
    for a in range(4):  # eigenvectors of N: W @ Vm, kept as the next warm start
        for c in range(4):
            A2[a, c] = W[a, 0] * Vm[0, c] + W[a, 1] * Vm[1, c] + W[a, 2] * Vm[2, c] + W[a, 3] * Vm[3, c]
    for a in range(4):
        for c in range(4):
            Vm[a, c] = A2[a, c]
            W[a, c] = A2[a, c]
    # the three largest eigenvalues l0 >= l1 >= l2 (the first index wins ties)
    i0 = 0
    for i in range(1, 4):
        if Nm[i, i] > Nm[i0, i0]:
            i0 = i
    l1 = -np.inf
    l2 = -np.inf
    for i in range(4):
        if i != i0:
            v = Nm[i, i]
            if v > l1:
                l2 = l1
                l1 = v
            elif v > l2:
                l2 = v
    l0 = Nm[i0, i0]
    s1 = 0.5 * (l0 + l1)
    s2 = 0.5 * (l0 + l2)
    qw = Vm[0, i0]
    qx = Vm[1, i0]
    qy = Vm[2, i0]
    qz = Vm[3, i0]
    nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw /= nq
    qx /= nq
    qy /= nq
    qz /= nq
    for a in range(4):
        for b in range(4):
            T[a, b] = 1.0 if a == b else 0.0
    if has_weight:
        T[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
        T[0, 1] = 2.0 * (qx * qy - qz * qw)
        T[0, 2] = 2.0 * (qx * qz + qy * qw)
        T[1, 0] = 2.0 * (qx * qy + qz * qw)
        T[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
        T[1, 2] = 2.0 * (qy * qz - qx * qw)
        T[2, 0] = 2.0 * (qx * qz - qy * qw)
        T[2, 1] = 2.0 * (qy * qz + qx * qw)
        T[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)
        for a in range(3):
            T[a, 3] = mt[a] - (T[a, 0] * ms[0] + T[a, 1] * ms[1] + T[a, 2] * ms[2])
    scale = max(s1, eps)
    return has_weight and (s2 > 1e-6 * scale) and (s1 > eps)

@nj
def solve6(JTJ, JTr, L, T):  # pragma: no cover
    """``bench.icp.steps.solve_normal_equations`` for one pair: Cholesky of the lower
    triangle of ``JTJ`` with the pivot guard, ``x = -JTJ^-1 JTr`` (``JTr`` overwritten), the
    Euler update ``R = Rz(g) Ry(b) Rx(a)`` into ``T``. Returns ok (False: ``T`` is the identity)."""
    ok = True
    top = 0.0
    low = np.inf
    for j in range(6):
        d = JTJ[j, j]
        for c in range(j):
            d -= L[j, c] * L[j, c]
        if not d > 0.0 or not np.isfinite(d):
            ok = False
            break
        top = max(top, d)
        low = min(low, d)
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, 6):
            v = JTJ[i, j]
            for c in range(j):
                v -= L[i, c] * L[j, c]
            L[i, j] = v / L[j, j]
    if ok:
        ok = low > 1e-12 * top and top > 0.0
    for a in range(4):
        for c in range(4):
            T[a, c] = 1.0 if a == c else 0.0
    if not ok:
        return False
    x = JTr  # solved in place (no allocation per call)
    for i in range(6):  # L y = JTr
        v = x[i]
        for c in range(i):
            v -= L[i, c] * x[c]
        x[i] = v / L[i, i]
    for i in range(5, -1, -1):  # L^T x = y
        v = x[i]
        for c in range(i + 1, 6):
            v -= L[c, i] * x[c]
        x[i] = v / L[i, i]
    al, be, ga = -x[0], -x[1], -x[2]
    ca, sa, cb, sb, cg, sg = np.cos(al), np.sin(al), np.cos(be), np.sin(be), np.cos(ga), np.sin(ga)
    T[0, 0] = cg * cb
    T[0, 1] = cg * sb * sa - sg * ca
    T[0, 2] = cg * sb * ca + sg * sa
    T[1, 0] = sg * cb
    T[1, 1] = sg * sb * sa + cg * ca
    T[1, 2] = sg * sb * ca - cg * sa
    T[2, 0] = -sb
    T[2, 1] = cb * sa
    T[2, 2] = cb * ca
    T[0, 3] = -x[3]
    T[1, 3] = -x[4]
    T[2, 3] = -x[5]
    return True

@nj
def p2l_one(qp, rp, nr, w, JTJ, JTr, L, T):  # pragma: no cover
    """``bench.icp.steps.p2l_transform`` for one pair: the query side's motion ``U``
    (in ``T``) minimising ``sum w (n_r . (U q - r))^2``, linearised, one Cholesky solve
    with the pivot guard of ``solve_normal_equations``; Euler update
    ``R = Rz(g) Ry(b) Rx(a)``. Returns ok (False: ``U`` is the identity)."""
    K = qp.shape[0]
    for a in range(6):
        JTr[a] = 0.0
        for c in range(6):
            JTJ[a, c] = 0.0
    # the sums on scalars (registers), in the same order as the array version
    r0 = 0.0
    r1 = 0.0
    r2 = 0.0
    r3 = 0.0
    r4 = 0.0
    r5 = 0.0
    h00 = 0.0
    h10 = 0.0
    h11 = 0.0
    h20 = 0.0
    h21 = 0.0
    h22 = 0.0
    h30 = 0.0
    h31 = 0.0
    h32 = 0.0
    h33 = 0.0
    h40 = 0.0
    h41 = 0.0
    h42 = 0.0
    h43 = 0.0
    h44 = 0.0
    h50 = 0.0
    h51 = 0.0
    h52 = 0.0
    h53 = 0.0
    h54 = 0.0
    h55 = 0.0
    for k in range(K):
        wk = w[k]
        if wk == 0.0:
            continue
        qx, qy, qz = qp[k, 0], qp[k, 1], qp[k, 2]
        nx, ny, nz = nr[k, 0], nr[k, 1], nr[k, 2]
        res = (qx - rp[k, 0]) * nx + (qy - rp[k, 1]) * ny + (qz - rp[k, 2]) * nz
        j0 = qy * nz - qz * ny
        j1 = qz * nx - qx * nz
        j2 = qx * ny - qy * nx
        j3 = nx
        j4 = ny
        j5 = nz
        ja = j0 * wk
        r0 += ja * res
        h00 += ja * j0
        ja = j1 * wk
        r1 += ja * res
        h10 += ja * j0
        h11 += ja * j1
        ja = j2 * wk
        r2 += ja * res
        h20 += ja * j0
        h21 += ja * j1
        h22 += ja * j2
        ja = j3 * wk
        r3 += ja * res
        h30 += ja * j0
        h31 += ja * j1
        h32 += ja * j2
        h33 += ja * j3
        ja = j4 * wk
        r4 += ja * res
        h40 += ja * j0
        h41 += ja * j1
        h42 += ja * j2
        h43 += ja * j3
        h44 += ja * j4
        ja = j5 * wk
        r5 += ja * res
        h50 += ja * j0
        h51 += ja * j1
        h52 += ja * j2
        h53 += ja * j3
        h54 += ja * j4
        h55 += ja * j5
    JTr[0] = r0
    JTJ[0, 0] = h00
    JTr[1] = r1
    JTJ[1, 0] = h10
    JTJ[1, 1] = h11
    JTr[2] = r2
    JTJ[2, 0] = h20
    JTJ[2, 1] = h21
    JTJ[2, 2] = h22
    JTr[3] = r3
    JTJ[3, 0] = h30
    JTJ[3, 1] = h31
    JTJ[3, 2] = h32
    JTJ[3, 3] = h33
    JTr[4] = r4
    JTJ[4, 0] = h40
    JTJ[4, 1] = h41
    JTJ[4, 2] = h42
    JTJ[4, 3] = h43
    JTJ[4, 4] = h44
    JTr[5] = r5
    JTJ[5, 0] = h50
    JTJ[5, 1] = h51
    JTJ[5, 2] = h52
    JTJ[5, 3] = h53
    JTJ[5, 4] = h54
    JTJ[5, 5] = h55
    return solve6(JTJ, JTr, L, T)

@nj
def gicp_one(qp, rp, S6, w, JTJ, JTr, L, T):  # pragma: no cover
    """``bench.icp.steps.gicp_transform`` for one pair: the query side's motion ``U`` (in
    ``T``), one Gauss-Newton step of ``sum (U q - r)^T M (U q - r)`` with
    ``M = w (C_q + C_r)^-1`` (``S6 (K, 6)``: the upper triangles ``00 01 02 11 12 22`` of
    ``C_q + C_r``; the inverse by cofactors as ``inv3_sym``, non-finite entries 0), Jacobian
    ``J = [-[q]_x, I]``, the 6x6 solve of ``solve6``. ``J^T M J`` in closed form, one pass,
    on scalars: with ``A = -M [q]_x`` (rows ``q x M_j``) it is ``[[q]_x A, A^T; A, M]``, and
    ``J^T M d = [q x M d; M d]``. Zero-weight correspondences are skipped. Returns ok."""
    K = qp.shape[0]
    r0 = r1 = r2 = r3 = r4 = r5 = 0.0
    h00 = h10 = h11 = h20 = h21 = h22 = 0.0
    h30 = h31 = h32 = h40 = h41 = h42 = h50 = h51 = h52 = 0.0
    h33 = h43 = h44 = h53 = h54 = h55 = 0.0
    for k in range(K):
        wk = w[k]
        if wk == 0.0:
            continue
        a, b, c, d, e, f = S6[k, 0], S6[k, 1], S6[k, 2], S6[k, 3], S6[k, 4], S6[k, 5]
        c00 = d * f - e * e
        c01 = c * e - b * f
        c02 = b * e - c * d
        c11 = a * f - c * c
        c12 = b * c - a * e
        c22 = a * d - b * b
        sc = wk / (a * c00 + b * c01 + c * c02)
        m00 = c00 * sc
        m01 = c01 * sc
        m02 = c02 * sc
        m11 = c11 * sc
        m12 = c12 * sc
        m22 = c22 * sc
        if not (abs(m00) < np.inf and abs(m01) < np.inf and abs(m02) < np.inf
                and abs(m11) < np.inf and abs(m12) < np.inf and abs(m22) < np.inf):
            m00 = m00 if abs(m00) < np.inf else 0.0
            m01 = m01 if abs(m01) < np.inf else 0.0
            m02 = m02 if abs(m02) < np.inf else 0.0
            m11 = m11 if abs(m11) < np.inf else 0.0
            m12 = m12 if abs(m12) < np.inf else 0.0
            m22 = m22 if abs(m22) < np.inf else 0.0
        qx, qy, qz = qp[k, 0], qp[k, 1], qp[k, 2]
        dx, dy, dz = qx - rp[k, 0], qy - rp[k, 1], qz - rp[k, 2]
        g0 = m00 * dx + m01 * dy + m02 * dz  # M d
        g1 = m01 * dx + m11 * dy + m12 * dz
        g2 = m02 * dx + m12 * dy + m22 * dz
        # A's rows q x M_j
        a00 = qy * m02 - qz * m01
        a01 = qz * m00 - qx * m02
        a02 = qx * m01 - qy * m00
        a10 = qy * m12 - qz * m11
        a11 = qz * m01 - qx * m12
        a12 = qx * m11 - qy * m01
        a20 = qy * m22 - qz * m12
        a21 = qz * m02 - qx * m22
        a22 = qx * m12 - qy * m02
        r0 += qy * g2 - qz * g1
        r1 += qz * g0 - qx * g2
        r2 += qx * g1 - qy * g0
        r3 += g0
        r4 += g1
        r5 += g2
        # [q]_x A, column c = q x A[:, c] (lower triangle)
        h00 += qy * a20 - qz * a10
        h10 += qz * a00 - qx * a20
        h11 += qz * a01 - qx * a21
        h20 += qx * a10 - qy * a00
        h21 += qx * a11 - qy * a01
        h22 += qx * a12 - qy * a02
        h30 += a00
        h31 += a01
        h32 += a02
        h40 += a10
        h41 += a11
        h42 += a12
        h50 += a20
        h51 += a21
        h52 += a22
        h33 += m00
        h43 += m01
        h44 += m11
        h53 += m02
        h54 += m12
        h55 += m22
    JTr[0] = r0
    JTr[1] = r1
    JTr[2] = r2
    JTr[3] = r3
    JTr[4] = r4
    JTr[5] = r5
    JTJ[0, 0] = h00
    JTJ[1, 0] = h10
    JTJ[1, 1] = h11
    JTJ[2, 0] = h20
    JTJ[2, 1] = h21
    JTJ[2, 2] = h22
    JTJ[3, 0] = h30
    JTJ[3, 1] = h31
    JTJ[3, 2] = h32
    JTJ[3, 3] = h33
    JTJ[4, 0] = h40
    JTJ[4, 1] = h41
    JTJ[4, 2] = h42
    JTJ[4, 3] = h43
    JTJ[4, 4] = h44
    JTJ[5, 0] = h50
    JTJ[5, 1] = h51
    JTJ[5, 2] = h52
    JTJ[5, 3] = h53
    JTJ[5, 4] = h54
    JTJ[5, 5] = h55
    return solve6(JTJ, JTr, L, T)


@nj
def mahalanobis3(a, b, c, d, e, f, x, y, z):  # pragma: no cover
    """``v^T S^-1 v`` for the symmetric ``S`` (upper triangle ``a b c / d e / f``), the inverse
    by cofactors with non-finite entries 0 (``bench.icp.steps.gicp_error``)."""
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    s = 1.0 / (a * c00 + b * c01 + c * c02)
    m00 = c00 * s
    m01 = c01 * s
    m02 = c02 * s
    m11 = c11 * s
    m12 = c12 * s
    m22 = c22 * s
    m00 = m00 if abs(m00) < np.inf else 0.0
    m01 = m01 if abs(m01) < np.inf else 0.0
    m02 = m02 if abs(m02) < np.inf else 0.0
    m11 = m11 if abs(m11) < np.inf else 0.0
    m12 = m12 if abs(m12) < np.inf else 0.0
    m22 = m22 if abs(m22) < np.inf else 0.0
    return (x * (m00 * x + m01 * y + m02 * z) + y * (m01 * x + m11 * y + m12 * z)
            + z * (m02 * x + m12 * y + m22 * z))


@nj
def rotate_cov6(R, C0, out):  # pragma: no cover
    """``R C R^T`` for every covariance ``C0 (K, 3, 3)`` (symmetric; its upper triangle read)
    -> the upper triangles ``out (K, 6)`` (``bench.icp.steps.rotate_covariances``: ``P = R C``,
    then ``P R^T``)."""
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    for k in range(C0.shape[0]):
        a, b, c = C0[k, 0, 0], C0[k, 0, 1], C0[k, 0, 2]
        d, e, f = C0[k, 1, 1], C0[k, 1, 2], C0[k, 2, 2]
        p00 = r00 * a + r01 * b + r02 * c
        p01 = r00 * b + r01 * d + r02 * e
        p02 = r00 * c + r01 * e + r02 * f
        p10 = r10 * a + r11 * b + r12 * c
        p11 = r10 * b + r11 * d + r12 * e
        p12 = r10 * c + r11 * e + r12 * f
        p20 = r20 * a + r21 * b + r22 * c
        p21 = r20 * b + r21 * d + r22 * e
        p22 = r20 * c + r21 * e + r22 * f
        out[k, 0] = p00 * r00 + p01 * r01 + p02 * r02
        out[k, 1] = p00 * r10 + p01 * r11 + p02 * r12
        out[k, 2] = p00 * r20 + p01 * r21 + p02 * r22
        out[k, 3] = p10 * r10 + p11 * r11 + p12 * r12
        out[k, 4] = p10 * r20 + p11 * r21 + p12 * r22
        out[k, 5] = p20 * r20 + p21 * r21 + p22 * r22


@nj
def run(src, tgt, sm, tm, t2s, max_it, tol, cut, with_p1, with_p2,
        rec_src, rec_corr, rec_dist, rec_err, rec_iter, rec_phase, rec_T, rec_deg,
        src_final, T_final, corr_final, iterations, degenerate, p2l, n0, gicp, Cs0, Ct0):  # pragma: no cover
    """``p2l``: point-to-plane with the reference normals ``n0 (B, R, 3)`` (of the
    unmoved reference cloud; the source's rotate with it under ``t2s``); ``gicp``:
    Generalised ICP with the source's and the target's covariances ``Cs0 (B, N, 3, 3)``,
    ``Ct0 (B, M, 3, 3)`` (the source's rotated with it: ``R_acc Cs0 R_acc^T``, once per
    iteration); else P2P."""
    B, N, M = src.shape[0], src.shape[1], tgt.shape[1]
    Q = M if t2s else N
    R = N if t2s else M
    H = rec_src.shape[1]
    qx = np.empty(Q)
    qy = np.empty(Q)
    qz = np.empty(Q)
    bv = np.empty(Q)
    bi = np.empty(Q)
    rs = np.empty((5, R))
    q32 = np.empty((6, Q), dtype=np.float32)
    r32 = np.empty((5, R), dtype=np.float32)
    kp = np.zeros(Q, dtype=np.int64)
    lb = np.empty(Q)
    dl = np.empty(Q)
    idx = np.empty(Q, dtype=np.int64)
    d2 = np.empty(Q)
    dist = np.empty(Q)
    dpost = np.empty(Q)
    w = np.empty(Q)
    sp = np.empty((Q, 3))
    tp = np.empty((Q, 3))
    src_h = np.empty((N, 3))
    src_new = np.empty((N, 3))
    T_acc = np.empty((4, 4))
    T_step = np.empty((4, 4))
    T_new = np.empty((4, 4))
    Nm = np.empty((4, 4))
    Vm = np.empty((4, 4))
    Sc = np.empty((3, 3))
    W = np.empty((4, 4))
    A2 = np.empty((4, 4))
    ms = np.empty(3)
    mt = np.empty(3)
    nr = np.empty((Q, 3))
    JTJ = np.empty((6, 6))
    JTr = np.empty(6)
    Lc = np.empty((6, 6))
    U = np.empty((4, 4))
    e2s = np.empty(Q)
    pes = np.empty(Q)
    Csh = np.empty((N if gicp else 1, 6))  # the source's covariances at its current pose
    Csn = np.empty((N if gicp else 1, 6))  # ... at the new pose
    S6 = np.empty((Q if gicp else 1, 6))
    for b in range(B):
        qm = tm[b] if t2s else sm[b]
        rm = sm[b] if t2s else tm[b]
        use_rm = not rm.all()
        for i in range(N):
            for a in range(3):
                src_h[i, a] = src[b, i, a]
        for a in range(4):
            for c in range(4):
                T_acc[a, c] = 1.0 if a == c else 0.0
                W[a, c] = 1.0 if a == c else 0.0
        if gicp:
            for i in range(N):
                Csh[i, 0] = Cs0[b, i, 0, 0]
                Csh[i, 1] = Cs0[b, i, 0, 1]
                Csh[i, 2] = Cs0[b, i, 0, 2]
                Csh[i, 3] = Cs0[b, i, 1, 1]
                Csh[i, 4] = Cs0[b, i, 1, 2]
                Csh[i, 5] = Cs0[b, i, 2, 2]
        # step 0: the initial state
        if t2s:
            nn_one32(tgt[b], src_h, rm, use_rm, qx, qy, qz, bv, bi, idx, d2, rs, q32, r32, kp, lb, dl, False)
        else:
            nn_one32(src_h, tgt[b], rm, use_rm, qx, qy, qz, bv, bi, idx, d2, rs, q32, r32, kp, lb, dl, False)
        for i in range(Q):
            if qm[i]:
                dist[i] = np.sqrt(max(d2[i], 0.0))
            else:
                idx[i] = 0
                dist[i] = 0.0
        h = 0
        for i in range(N):
            for a in range(3):
                rec_src[b, h, i, a] = src_h[i, a]
        for i in range(Q):
            rec_corr[b, h, i] = idx[i]
            rec_dist[b, h, i] = dist[i]
            corr_final[b, i] = idx[i]
        rec_err[b, h] = np.inf
        rec_iter[b, h] = 0
        rec_phase[b, h] = 1
        rec_T[b, h] = T_acc
        rec_deg[b, h] = False
        h += 1
        error = np.inf
        deg_any = False
        its = 0
        for k in range(max_it):
            if k > 0:
                if t2s:
                    nn_one32(tgt[b], src_h, rm, use_rm, qx, qy, qz, bv, bi, idx, d2, rs, q32, r32, kp, lb, dl, True)
                else:
                    nn_one32(src_h, tgt[b], rm, use_rm, qx, qy, qz, bv, bi, idx, d2, rs, q32, r32, kp, lb, dl, True)
                for i in range(Q):
                    if qm[i]:
                        dist[i] = np.sqrt(max(d2[i], 0.0))
                    else:
                        idx[i] = 0
                        dist[i] = 0.0
            for i in range(Q):
                w[i] = 1.0 if (qm[i] and not dist[i] > cut) else 0.0
            if t2s:
                for i in range(Q):
                    j = idx[i]
                    for a in range(3):
                        sp[i, a] = src_h[j, a]
                        tp[i, a] = tgt[b, i, a]
            else:
                for i in range(Q):
                    j = idx[i]
                    for a in range(3):
                        sp[i, a] = src_h[i, a]
                        tp[i, a] = tgt[b, j, a]
            if p2l:
                # reference normals (the source's turn with it), then the query side's step
                for i in range(Q):
                    j = idx[i]
                    for a in range(3):
                        if t2s:
                            nr[i, a] = (n0[b, j, 0] * T_acc[a, 0] + n0[b, j, 1] * T_acc[a, 1]
                                        + n0[b, j, 2] * T_acc[a, 2])
                        else:
                            nr[i, a] = n0[b, j, a]
                if t2s:
                    ok = p2l_one(tp, sp, nr, w, JTJ, JTr, Lc, U)
                    for a in range(3):  # T_step = U^-1
                        for c in range(3):
                            T_step[a, c] = U[c, a]
                        T_step[a, 3] = -(U[0, a] * U[0, 3] + U[1, a] * U[1, 3] + U[2, a] * U[2, 3])
                        T_step[3, a] = 0.0
                    T_step[3, 3] = 1.0
                else:
                    ok = p2l_one(sp, tp, nr, w, JTJ, JTr, Lc, T_step)
            elif gicp:
                # C_q + C_r per correspondence (the query side moves in the solve, as for p2l)
                for i in range(Q):
                    j = idx[i]
                    if t2s:
                        S6[i, 0] = Ct0[b, i, 0, 0] + Csh[j, 0]
                        S6[i, 1] = Ct0[b, i, 0, 1] + Csh[j, 1]
                        S6[i, 2] = Ct0[b, i, 0, 2] + Csh[j, 2]
                        S6[i, 3] = Ct0[b, i, 1, 1] + Csh[j, 3]
                        S6[i, 4] = Ct0[b, i, 1, 2] + Csh[j, 4]
                        S6[i, 5] = Ct0[b, i, 2, 2] + Csh[j, 5]
                    else:
                        S6[i, 0] = Csh[i, 0] + Ct0[b, j, 0, 0]
                        S6[i, 1] = Csh[i, 1] + Ct0[b, j, 0, 1]
                        S6[i, 2] = Csh[i, 2] + Ct0[b, j, 0, 2]
                        S6[i, 3] = Csh[i, 3] + Ct0[b, j, 1, 1]
                        S6[i, 4] = Csh[i, 4] + Ct0[b, j, 1, 2]
                        S6[i, 5] = Csh[i, 5] + Ct0[b, j, 2, 2]
                if t2s:
                    ok = gicp_one(tp, sp, S6, w, JTJ, JTr, Lc, U)
                    for a in range(3):  # T_step = U^-1
                        for c in range(3):
                            T_step[a, c] = U[c, a]
                        T_step[a, 3] = -(U[0, a] * U[0, 3] + U[1, a] * U[1, 3] + U[2, a] * U[2, 3])
                        T_step[3, a] = 0.0
                    T_step[3, 3] = 1.0
                else:
                    ok = gicp_one(sp, tp, S6, w, JTJ, JTr, Lc, T_step)
            else:
                ok = procrustes_one(sp, tp, w, Nm, Vm, T_step, Sc, ms, mt, W, A2)
            for i in range(N):
                for a in range(3):
                    src_new[i, a] = (src_h[i, 0] * T_step[a, 0] + src_h[i, 1] * T_step[a, 1]
                                     + src_h[i, 2] * T_step[a, 2]) + T_step[a, 3]
            for a in range(4):
                for c in range(4):
                    T_new[a, c] = (T_step[a, 0] * T_acc[0, c] + T_step[a, 1] * T_acc[1, c]
                                   + T_step[a, 2] * T_acc[2, c] + T_step[a, 3] * T_acc[3, c])
            if gicp:  # the source's covariances at the new pose (also the next iteration's)
                rotate_cov6(T_new, Cs0[b], Csn)
            # the step's error: the per-point terms in branch-free loops (they vectorise; the
            # same expressions as one loop over the axes), then their weighted sum in order
            t00, t01, t02, t03 = T_step[0, 0], T_step[0, 1], T_step[0, 2], T_step[0, 3]
            t10, t11, t12, t13 = T_step[1, 0], T_step[1, 1], T_step[1, 2], T_step[1, 3]
            t20, t21, t22, t23 = T_step[2, 0], T_step[2, 1], T_step[2, 2], T_step[2, 3]
            if t2s:
                for i in range(Q):
                    s0, s1, s2 = sp[i, 0], sp[i, 1], sp[i, 2]
                    e_x = ((s0 * t00 + s1 * t01 + s2 * t02) + t03) - tp[i, 0]
                    e_y = ((s0 * t10 + s1 * t11 + s2 * t12) + t13) - tp[i, 1]
                    e_z = ((s0 * t20 + s1 * t21 + s2 * t22) + t23) - tp[i, 2]
                    e2 = e_x * e_x + e_y * e_y + e_z * e_z
                    e2s[i] = e2
                    dpost[i] = np.sqrt(e2) if qm[i] else 0.0
                    if p2l:  # squared point-to-plane distance, the normal moved with the step
                        m0, m1, m2 = nr[i, 0], nr[i, 1], nr[i, 2]
                        pe = (e_x * (m0 * t00 + m1 * t01 + m2 * t02) + e_y * (m0 * t10 + m1 * t11 + m2 * t12)
                              + e_z * (m0 * t20 + m1 * t21 + m2 * t22))
                        pes[i] = pe * pe
                    elif gicp:  # Mahalanobis distance under C_j + R C_i R^T
                        j = idx[i]
                        pes[i] = mahalanobis3(Ct0[b, i, 0, 0] + Csn[j, 0], Ct0[b, i, 0, 1] + Csn[j, 1],
                                              Ct0[b, i, 0, 2] + Csn[j, 2], Ct0[b, i, 1, 1] + Csn[j, 3],
                                              Ct0[b, i, 1, 2] + Csn[j, 4], Ct0[b, i, 2, 2] + Csn[j, 5],
                                              e_x, e_y, e_z)
            else:
                for i in range(Q):
                    e_x = src_new[i, 0] - tp[i, 0]
                    e_y = src_new[i, 1] - tp[i, 1]
                    e_z = src_new[i, 2] - tp[i, 2]
                    e2 = e_x * e_x + e_y * e_y + e_z * e_z
                    e2s[i] = e2
                    dpost[i] = np.sqrt(e2) if qm[i] else 0.0
                    if p2l:
                        pe = e_x * nr[i, 0] + e_y * nr[i, 1] + e_z * nr[i, 2]
                        pes[i] = pe * pe
                    elif gicp:
                        j = idx[i]
                        pes[i] = mahalanobis3(Csn[i, 0] + Ct0[b, j, 0, 0], Csn[i, 1] + Ct0[b, j, 0, 1],
                                              Csn[i, 2] + Ct0[b, j, 0, 2], Csn[i, 3] + Ct0[b, j, 1, 1],
                                              Csn[i, 4] + Ct0[b, j, 1, 2], Csn[i, 5] + Ct0[b, j, 2, 2],
                                              e_x, e_y, e_z)
            err = 0.0
            if p2l or gicp:
                for i in range(Q):
                    err += w[i] * pes[i]
            else:
                for i in range(Q):
                    err += w[i] * e2s[i]
            if np.isnan(err):
                err = np.inf
            deg = not ok
            deg_any = deg_any or deg
            if with_p1:
                for i in range(N):
                    for a in range(3):
                        rec_src[b, h, i, a] = src_h[i, a]
                for i in range(Q):
                    rec_corr[b, h, i] = idx[i]
                    rec_dist[b, h, i] = dist[i]
                rec_err[b, h] = error
                rec_iter[b, h] = k
                rec_phase[b, h] = 0
                rec_T[b, h] = T_acc
                rec_deg[b, h] = deg
                h += 1
            if with_p2:
                for i in range(N):
                    for a in range(3):
                        rec_src[b, h, i, a] = src_new[i, a]
                for i in range(Q):
                    rec_corr[b, h, i] = idx[i]
                    rec_dist[b, h, i] = dpost[i]
                rec_err[b, h] = err
                rec_iter[b, h] = k + 1
                rec_phase[b, h] = 1
                rec_T[b, h] = T_new
                rec_deg[b, h] = deg
                h += 1
            its += 1
            error = err
            # how far each query moved relative to the references (the NN's warm start)
            if t2s:
                dmax = 0.0
                for i in range(N):
                    if rm[i]:
                        ex = src_new[i, 0] - src_h[i, 0]
                        ey = src_new[i, 1] - src_h[i, 1]
                        ez = src_new[i, 2] - src_h[i, 2]
                        e2 = ex * ex + ey * ey + ez * ez
                        dmax = e2 if (e2 > dmax or e2 != e2) else dmax  # a NaN sticks
                for i in range(Q):
                    dl[i] = np.sqrt(dmax) * (1.0 + 1e-12) + 1e-300
            else:
                for i in range(N):
                    ex = src_new[i, 0] - src_h[i, 0]
                    ey = src_new[i, 1] - src_h[i, 1]
                    ez = src_new[i, 2] - src_h[i, 2]
                    dl[i] = np.sqrt(ex * ex + ey * ey + ez * ez) * (1.0 + 1e-12) + 1e-300
            src_h[:, :] = src_new
            T_acc[:, :] = T_new
            if gicp:
                Csh[:, :] = Csn
            for i in range(Q):
                corr_final[b, i] = idx[i]
            if err <= tol:
                break
        # padding: repeat the last valid step
        for hh in range(h, H):
            rec_src[b, hh] = rec_src[b, h - 1]
            rec_corr[b, hh] = rec_corr[b, h - 1]
            rec_dist[b, hh] = rec_dist[b, h - 1]
            rec_err[b, hh] = rec_err[b, h - 1]
            rec_iter[b, hh] = rec_iter[b, h - 1]
            rec_phase[b, hh] = rec_phase[b, h - 1]
            rec_T[b, hh] = rec_T[b, h - 1]
            rec_deg[b, hh] = rec_deg[b, h - 1]
        for i in range(N):
            for a in range(3):
                src_final[b, i, a] = src_h[i, a]
        T_final[b] = T_acc
        iterations[b] = its
        degenerate[b] = deg_any


@nj
def kth_smallest(cur, lo, hi, n, kk):  # pragma: no cover - compiled
    """The ``kk``-th smallest (0-based) of ``cur[:n]`` (clobbered; ``lo``, ``hi`` scratch of
    length ``n``): quickselect with branch-free three-way partitions around a median of
    three, then ranks by counting once at most 8 are left. Always terminates (NaN too)."""
    while n > 8:
        x0, x1, x2 = cur[0], cur[n >> 1], cur[n - 1]
        mn = min(x0, x1)
        mx = max(x0, x1)
        p = max(mn, min(mx, x2))
        nl = 0
        nh = 0
        for j in range(n):
            v = cur[j]
            lo[nl] = v
            hi[nh] = v
            nl += v < p
            nh += v > p
        if kk < nl:
            for j in range(nl):
                cur[j] = lo[j]
            n = nl
        elif kk < n - nh:
            return p
        else:
            kk -= n - nh
            for j in range(nh):
                cur[j] = hi[j]
            n = nh
    for j in range(n):
        v = cur[j]
        lt = 0
        le = 0
        for l in range(n):
            lt += cur[l] < v
            le += cur[l] <= v
        if lt <= kk and kk < le:
            return v
    return cur[0]


@nj
def cov(x, k, mask, use_mask, out):
    """``bench.geometry.local_covariances``: for every point of ``x (B, N, 3)`` the
    covariance (divided by ``k``) of its ``k`` nearest real points (itself included;
    where fewer than ``k`` exist, the nearest one repeated) -> ``out (B, N, 3, 3)``.
    Neighbours: the ``k`` smallest squared distances, ties to the lower index (the set an
    index-ordered stable insertion keeps). Per point: its row of distances (coordinates
    copied to x/y/z arrays so the row vectorises; masked points at +inf), the ``k``-th
    smallest by quickselect, then one branch-free pass in index order collecting those
    below it and the first ties at it; mean and covariance over that index list."""
    B, N = x.shape[0], x.shape[1]
    ke = min(k, N)
    px = np.empty(N)
    py = np.empty(N)
    pz = np.empty(N)
    mk = np.zeros(N)
    row = np.empty(N)
    cur = np.empty(N)
    lo = np.empty(N)
    hi = np.empty(N)
    eq = np.empty(N, dtype=np.int64)
    sel = np.empty(max(k, N), dtype=np.int64)
    for b in range(B):
        for j in range(N):
            px[j] = x[b, j, 0]
            py[j] = x[b, j, 1]
            pz[j] = x[b, j, 2]
            if use_mask:
                mk[j] = 0.0 if mask[b, j] else np.inf
        for i in range(N):
            xi0, xi1, xi2 = px[i], py[i], pz[i]
            for j in range(N):
                e0 = px[j] - xi0
                e1 = py[j] - xi1
                e2 = pz[j] - xi2
                v = (e0 * e0 + e1 * e1 + e2 * e2) + mk[j]
                row[j] = v
                cur[j] = v
            t = kth_smallest(cur, lo, hi, N, ke - 1)
            n = 0
            ne = 0
            for j in range(N):
                v = row[j]
                sel[n] = j
                eq[ne] = j
                n += v < t
                ne += v == t
            if not t < np.inf:
                ne = 0
            for l in range(min(ne, ke - n)):
                sel[n + l] = eq[l]
            n += max(0, min(ne, ke - n))
            if n < k:
                best = np.inf
                jb = 0
                for j in range(N):
                    if row[j] < best:
                        best = row[j]
                        jb = j
                if n == 0:
                    sel[0] = jb
                    n = 1
                for t2 in range(n, k):
                    sel[t2] = jb
            m0 = 0.0
            m1 = 0.0
            m2 = 0.0
            for t2 in range(k):
                j = sel[t2]
                m0 += px[j]
                m1 += py[j]
                m2 += pz[j]
            m0 /= k
            m1 /= k
            m2 /= k
            c00 = c01 = c02 = c11 = c12 = c22 = 0.0
            for t2 in range(k):
                j = sel[t2]
                a0 = px[j] - m0
                a1 = py[j] - m1
                a2 = pz[j] - m2
                c00 += a0 * a0
                c01 += a0 * a1
                c02 += a0 * a2
                c11 += a1 * a1
                c12 += a1 * a2
                c22 += a2 * a2
            out[b, i, 0, 0] = c00 / k
            out[b, i, 0, 1] = out[b, i, 1, 0] = c01 / k
            out[b, i, 0, 2] = out[b, i, 2, 0] = c02 / k
            out[b, i, 1, 1] = c11 / k
            out[b, i, 1, 2] = out[b, i, 2, 1] = c12 / k
            out[b, i, 2, 2] = c22 / k


@nj
def _evec_of(a00, a01, a02, a11, a12, a22, ev):  # pragma: no cover - compiled
    """Unit eigenvector of the symmetric 3x3 for eigenvalue ``ev`` (taken as simple): the
    largest of the three cross products of the rows of ``A - ev I``."""
    r00 = a00 - ev
    r11 = a11 - ev
    r22 = a22 - ev
    # row0 = (r00, a01, a02), row1 = (a01, r11, a12), row2 = (a02, a12, r22)
    x0 = a01 * a12 - a02 * r11
    x1 = a02 * a01 - r00 * a12
    x2 = r00 * r11 - a01 * a01
    y0 = a01 * r22 - a02 * a12
    y1 = a02 * a02 - r00 * r22
    y2 = r00 * a12 - a01 * a02
    z0 = r11 * r22 - a12 * a12
    z1 = a12 * a02 - a01 * r22
    z2 = a01 * a12 - r11 * a02
    d0 = x0 * x0 + x1 * x1 + x2 * x2
    d1 = y0 * y0 + y1 * y1 + y2 * y2
    d2 = z0 * z0 + z1 * z1 + z2 * z2
    if d0 >= d1 and d0 >= d2:
        s = 1.0 / np.sqrt(d0)
        return x0 * s, x1 * s, x2 * s
    if d1 >= d2:
        s = 1.0 / np.sqrt(d1)
        return y0 * s, y1 * s, y2 * s
    s = 1.0 / np.sqrt(d2)
    return z0 * s, z1 * s, z2 * s


@nj
def _evec_in_complement(a00, a01, a02, a11, a12, a22, w0, w1, w2, ev):  # pragma: no cover
    """Unit eigenvector for ``ev`` orthogonal to the unit eigenvector ``w``: the 2x2 problem
    on an orthonormal basis ``U``, ``V`` of ``w``'s complement (Eberly, robust 3x3)."""
    if abs(w0) > abs(w1):
        il = 1.0 / np.sqrt(w0 * w0 + w2 * w2)
        u0, u1, u2 = -w2 * il, 0.0, w0 * il
    else:
        il = 1.0 / np.sqrt(w1 * w1 + w2 * w2)
        u0, u1, u2 = 0.0, w2 * il, -w1 * il
    v0 = w1 * u2 - w2 * u1
    v1 = w2 * u0 - w0 * u2
    v2 = w0 * u1 - w1 * u0
    au0 = a00 * u0 + a01 * u1 + a02 * u2
    au1 = a01 * u0 + a11 * u1 + a12 * u2
    au2 = a02 * u0 + a12 * u1 + a22 * u2
    av0 = a00 * v0 + a01 * v1 + a02 * v2
    av1 = a01 * v0 + a11 * v1 + a12 * v2
    av2 = a02 * v0 + a12 * v1 + a22 * v2
    m00 = u0 * au0 + u1 * au1 + u2 * au2 - ev
    m01 = u0 * av0 + u1 * av1 + u2 * av2
    m11 = v0 * av0 + v1 * av1 + v2 * av2 - ev
    b00, b01, b11 = abs(m00), abs(m01), abs(m11)
    if b00 >= b11:
        if max(b00, b01) > 0.0:
            if b00 >= b01:
                m01 /= m00
                m00 = 1.0 / np.sqrt(1.0 + m01 * m01)
                m01 *= m00
            else:
                m00 /= m01
                m01 = 1.0 / np.sqrt(1.0 + m00 * m00)
                m00 *= m01
            return m01 * u0 - m00 * v0, m01 * u1 - m00 * v1, m01 * u2 - m00 * v2
        return u0, u1, u2
    if max(b11, b01) > 0.0:
        if b11 >= b01:
            m01 /= m11
            m11 = 1.0 / np.sqrt(1.0 + m01 * m01)
            m01 *= m11
        else:
            m11 /= m01
            m01 = 1.0 / np.sqrt(1.0 + m11 * m11)
            m11 *= m01
        return m11 * u0 - m01 * v0, m11 * u1 - m01 * v1, m11 * u2 - m01 * v2
    return u0, u1, u2


@nj
def eig3_min(a00, a01, a02, a11, a12, a22):  # pragma: no cover
    """Closed form for a symmetric 3x3 (upper triangle given): the unit eigenvector of the
    smallest eigenvalue and the eigenvalues. The eigenvalues by the
    trigonometric formula on the matrix scaled by its largest |entry|; the eigenvector of the
    well-separated extreme one by cross products of the rows of ``A - l I``, the others in its
    orthogonal complement (Eberly, "A Robust Eigensolver for 3x3 Symmetric Matrices", the
    scheme of Open3D's ``FastEigen3x3`` for its normals). A diagonal matrix gives the axis of
    its smallest entry (first on ties), the zero matrix ``(1, 0, 0)`` with ``top = 0``, NaN or
    inf entries NaN. Returns ``(n0, n1, n2, e0, e1, e2)``: the eigenvector and the three
    eigenvalues, ascending (``min_eig3``: the eigenvector and the largest)."""
    sc = max(max(max(abs(a00), abs(a01)), max(abs(a02), abs(a11))), max(abs(a12), abs(a22)))
    if sc == 0.0:  # the zero matrix
        return 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if not sc < np.inf:  # NaN or inf entries: NaN out
        return np.nan, np.nan, np.nan, np.nan, np.nan, np.nan
    off = a01 * a01 + a02 * a02 + a12 * a12
    if off == 0.0:  # diagonal: the axis of the smallest entry, first on ties
        n0, n1, n2, lo = 1.0, 0.0, 0.0, a00
        if a11 < lo:
            n0, n1, n2, lo = 0.0, 1.0, 0.0, a11
        if a22 < lo:
            n0, n1, n2, lo = 0.0, 0.0, 1.0, a22
        top = max(max(a00, a11), a22)
        return n0, n1, n2, lo, max(min(a00, a11), min(max(a00, a11), a22)), top  # the median
    inv = 1.0 / sc
    a00 *= inv
    a01 *= inv
    a02 *= inv
    a11 *= inv
    a12 *= inv
    a22 *= inv
    off = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    b00 = a00 - q
    b11 = a11 - q
    b22 = a22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    c00 = b11 * b22 - a12 * a12
    c01 = a01 * b22 - a12 * a02
    c02 = a01 * a12 - b11 * a02
    hd = 0.5 * (b00 * c00 - a01 * c01 + a02 * c02) / (p * p * p)
    hd = min(max(hd, -1.0), 1.0)
    ang = np.arccos(hd) / 3.0
    beta2 = 2.0 * np.cos(ang)
    beta0 = 2.0 * np.cos(ang + 2.09439510239319549)
    beta1 = -(beta0 + beta2)
    e0 = q + p * beta0
    e1 = q + p * beta1
    e2 = q + p * beta2
    if hd < 0.0:  # the smallest is the well-separated one
        n0, n1, n2 = _evec_of(a00, a01, a02, a11, a12, a22, e0)
    else:  # the largest is: it first, then the middle in its complement, the smallest by cross product
        w0, w1, w2 = _evec_of(a00, a01, a02, a11, a12, a22, e2)
        v0, v1, v2 = _evec_in_complement(a00, a01, a02, a11, a12, a22, w0, w1, w2, e1)
        n0 = v1 * w2 - v2 * w1
        n1 = v2 * w0 - v0 * w2
        n2 = v0 * w1 - v1 * w0
    return n0, n1, n2, e0 * sc, e1 * sc, e2 * sc


@nj
def min_eig3(a00, a01, a02, a11, a12, a22):  # pragma: no cover
    """``(n0, n1, n2, top)``: the unit eigenvector of the smallest eigenvalue and the largest
    eigenvalue of a symmetric 3x3 (upper triangle given), by ``eig3_min``."""
    n0, n1, n2, _, _, e2 = eig3_min(a00, a01, a02, a11, a12, a22)
    return n0, n1, n2, e2


@nj
def gicp_cov(C, eps, tau, out, amb):  # pragma: no cover - compiled
    """``bench.geometry.regularized_covariances`` from covariances ``C (P, 3, 3)``: with ``n``
    the unit eigenvector of the smallest eigenvalue (``eig3_min``), ``V diag(eps, 1, 1) V^T =
    I - (1 - eps) n n^T`` -> ``out (P, 3, 3)``. ``amb (P,)`` flags where ``n`` is not
    well determined (the two smallest eigenvalues within ``tau`` of the largest's magnitude,
    the zero matrix, non-finite entries): there the caller takes LAPACK's eigenvectors."""
    w = 1.0 - eps
    for p in range(C.shape[0]):
        n0, n1, n2, e0, e1, e2 = eig3_min(C[p, 0, 0], C[p, 0, 1], C[p, 0, 2], C[p, 1, 1], C[p, 1, 2], C[p, 2, 2])
        amb[p] = not (e1 - e0 > tau * max(abs(e0), abs(e2)))
        out[p, 0, 0] = 1.0 - w * n0 * n0
        out[p, 1, 1] = 1.0 - w * n1 * n1
        out[p, 2, 2] = 1.0 - w * n2 * n2
        out[p, 0, 1] = out[p, 1, 0] = -w * n0 * n1
        out[p, 0, 2] = out[p, 2, 0] = -w * n0 * n2
        out[p, 1, 2] = out[p, 2, 1] = -w * n1 * n2


@nj
def nrm(C, out):  # pragma: no cover - compiled
    """``bench.geometry.normals`` from covariances ``C (P, 3, 3)``: the eigenvector of
    the smallest eigenvalue (closed form, ``min_eig3``), ``+z`` where the largest eigenvalue is
    <= 1e-12, flipped so that its largest-magnitude component (first on ties) is positive."""
    for p in range(C.shape[0]):
        n0, n1, n2, top = min_eig3(C[p, 0, 0], C[p, 0, 1], C[p, 0, 2], C[p, 1, 1], C[p, 1, 2], C[p, 2, 2])
        if top <= 1e-12:
            n0, n1, n2 = 0.0, 0.0, 1.0
        big = n0
        if abs(n1) > abs(big):
            big = n1
        if abs(n2) > abs(big) and abs(n2) > abs(n0):
            big = n2
        sg = -1.0 if big < 0 else 1.0
        out[p, 0] = n0 * sg
        out[p, 1] = n1 * sg
        out[p, 2] = n2 * sg


@nj
def cloud_stats(x, m, out):  # pragma: no cover - compiled
    """Per cloud of ``x (B, N, 3)`` with mask ``m (B, N)``: ``out (B, 5)`` = real points,
    real points with a NaN/inf coordinate, largest |coordinate| of the real points (NaN as
    0, inf as the largest float, as ``torch.nan_to_num``), and the two largest singular
    values of the centred real points from the eigenvalues of their 3x3 Gram matrix (an
    estimate: accurate to ~1e-8 of the largest; callers re-check small ones exactly)."""
    A = np.empty((3, 3))
    V = np.empty((3, 3))
    big = np.finfo(np.float64).max
    for b in range(x.shape[0]):
        cnt = 0
        bad = 0
        amax = 0.0
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for i in range(x.shape[1]):
            if not m[b, i]:
                continue
            cnt += 1
            fin = True
            for a in range(3):
                v = x[b, i, a]
                if not np.isfinite(v):
                    fin = False
                    v = 0.0 if np.isnan(v) else big
                amax = max(amax, abs(v))
            if not fin:
                bad += 1
            else:
                s0 += x[b, i, 0]
                s1 += x[b, i, 1]
                s2 += x[b, i, 2]
        out[b, 0] = cnt
        out[b, 1] = bad
        out[b, 2] = amax
        out[b, 3] = 0.0
        out[b, 4] = 0.0
        if bad > 0 or cnt == 0:
            continue
        s0 /= cnt
        s1 /= cnt
        s2 /= cnt
        for a in range(3):
            for c in range(3):
                A[a, c] = 0.0
        for i in range(x.shape[1]):
            if not m[b, i]:
                continue
            d0 = x[b, i, 0] - s0
            d1 = x[b, i, 1] - s1
            d2 = x[b, i, 2] - s2
            A[0, 0] += d0 * d0
            A[0, 1] += d0 * d1
            A[0, 2] += d0 * d2
            A[1, 1] += d1 * d1
            A[1, 2] += d1 * d2
            A[2, 2] += d2 * d2
        A[1, 0] = A[0, 1]
        A[2, 0] = A[0, 2]
        A[2, 1] = A[1, 2]
        jacobi_sym(A, V)
        l0 = max(A[0, 0], max(A[1, 1], A[2, 2]))
        l2 = min(A[0, 0], min(A[1, 1], A[2, 2]))
        l1 = A[0, 0] + A[1, 1] + A[2, 2] - l0 - l2
        out[b, 3] = np.sqrt(max(l0, 0.0))
        out[b, 4] = np.sqrt(max(l1, 0.0))
