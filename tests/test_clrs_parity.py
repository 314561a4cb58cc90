"""The NAR-*ICP processors against CLRS's own (dm-clrs 2.0.3, ``clrs/_src/processors.py``).

The CLRS tests run CLRS's processors under ``haiku.transform`` with every parameter
perturbed away from its initialisation (weights, biases, layer-norm scale and offset),
copy every haiku parameter into the torch processor, feed both the same node, edge,
graph and hidden inputs, and compare node outputs and triplet edge outputs on real
nodes within 1e-5. A padded torch batch is compared with CLRS run on the graph of each
pair's real nodes alone (CLRS has no padding): N != M, padding in both clouds, edge
inputs only on the source->target block, junk on padded nodes and pairs.

Departures tested as such: the bipartite graph is CLRS's PGN with the bipartite
adjacency and symmetric edges, not its MPNN (and differs from it); the GATs carry one
more linear layer ``o2`` on the aggregate (set to the identity to match CLRS); GATv2's
attention vector is dense over the heads (block-diagonal to match CLRS).

The remaining tests need no CLRS: the factorised full graph against the naive dense
twin (values and gradients), the max-plus product, and padding invariance of the model.
"""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch

from bench.methods.naricp.model import NARConfig, NARModel
from bench.methods.naricp.processors import GAT, GATv2, MPNN, PGN, PROCESSORS, TripletMPNN, make_processor
from bench.methods.naricp.processors.autograd import max_plus
from bench.perf.naive_processor import NaiveDenseTripletMPNN

torch.set_num_threads(1)
TOL = 1e-5
B, N, M, H, F = 3, 7, 5, 16, 8


def _load_clrs():
    """CLRS's processors module, loaded by path (clrs/__init__ pulls in tensorflow), or
    the reason it cannot be."""
    try:
        import haiku  # noqa: F401
        import jax  # noqa: F401

        spec = importlib.util.find_spec("clrs")
        if spec is None or not spec.submodule_search_locations:
            return None, "dm-clrs is not installed"
        path = f"{spec.submodule_search_locations[0]}/_src/processors.py"
        s = importlib.util.spec_from_file_location("_clrs_processors", path)
        mod = importlib.util.module_from_spec(s)
        s.loader.exec_module(mod)
        return mod, ""
    except Exception as e:  # ImportError, or a jax/haiku that cannot load
        return None, f"{type(e).__name__}: {e}"


CLRS, _WHY = _load_clrs()
needs_clrs = pytest.mark.skipif(
    CLRS is None, reason=f"CLRS parity needs dm-clrs, jax, jaxlib, dm-haiku, chex (pip install -e '.[clrs]'): {_WHY}")


# ----------------------------------------------------------------------------- inputs
def _inputs(seed=0, hard_adj=True):
    """A padded batch (N != M; pair 1 pads sources, pair 2 targets, one in the middle),
    junk on padded nodes and on pairs touching padding; edge inputs only on the
    source->target block (that is all the torch processors take)."""
    g = torch.Generator().manual_seed(seed)
    sm = torch.ones(B, N, dtype=torch.bool)
    tm = torch.ones(B, M, dtype=torch.bool)
    sm[1, 5:] = False
    sm[1, 2] = False
    tm[2, 3:] = False
    nodes = torch.randn(B, N + M, H, generator=g)
    edges = torch.randn(B, N, M, H, generator=g)
    graph = torch.randn(B, H, generator=g)
    hidden = torch.randn(B, N + M, H, generator=g)
    real = torch.cat([sm, tm], 1)
    junk = lambda x, m: torch.where(m, x, 50 * torch.randn(x.shape, generator=g))  # noqa: E731
    nodes, hidden = junk(nodes, real[..., None]), junk(hidden, real[..., None])
    edges = junk(edges, (sm[:, :, None] & tm[:, None, :])[..., None])
    # correspondences (PGN): every real node has at least one, plus random extra ones
    adj = (torch.rand(B, N, M, generator=g) < 0.3).float()
    for b in range(B):
        s, t = sm[b].nonzero()[:, 0], tm[b].nonzero()[:, 0]
        for i, a in enumerate(s):
            adj[b, a, t[i % len(t)]] = 1
        for i, c in enumerate(t):
            adj[b, s[i % len(s)], c] = 1
    return nodes, edges, graph, hidden, sm, tm, adj


def _real_graph(inp, b, graph):
    """CLRS's inputs for pair ``b``: its real nodes only, ``L x L`` edge features (the
    source->target block; also target->source for the bipartite graph, whose edges are
    symmetric), and the node indices into the torch batch."""
    nodes, edges, graph_fts, hidden, sm, tm, adj = inp
    s, t = sm[b].nonzero()[:, 0], tm[b].nonzero()[:, 0]
    n, m = len(s), len(t)
    idx = torch.cat([s, N + t])
    e = torch.zeros(n + m, n + m, H)
    cross = edges[b][s][:, t]
    e[:n, n:] = cross
    if graph == "bipartite":
        e[n:, :n] = cross.transpose(0, 1)
    a = adj[b][s][:, t]
    corr = torch.zeros(n + m, n + m)
    corr[:n, n:] = a
    corr = ((corr + corr.T) > 0).float()
    bip = torch.zeros(n + m, n + m)
    bip[:n, n:] = 1
    bip[n:, :n] = 1
    return dict(idx=idx, n=n, nodes=nodes[b, idx], edges=e, graph=graph_fts[b], hidden=hidden[b, idx],
                corr=corr, bip=bip, eye=torch.eye(n + m))


# ----------------------------------------------------------------------------- CLRS side
def _j(x):
    import jax.numpy as jnp

    return jnp.asarray(x.detach().numpy())[None]


def _clrs_fn(kind, heads=1):
    import haiku as hk

    def f(node_fts, edge_fts, graph_fts, adj_mat, hidden):
        proc = CLRS.get_processor_factory(kind, use_ln=True, nb_triplet_fts=F, nb_heads=heads)(H)
        return proc(node_fts, edge_fts, graph_fts, adj_mat, hidden)

    return hk.transform(f)


def _perturbed_params(fn, args, seed):
    """CLRS's initial parameters, every leaf moved by a random amount (weights ~ its
    init scale, biases and layer-norm scale/offset ~ 0.5)."""
    import jax

    params = fn.init(jax.random.PRNGKey(seed), *args)
    rng = np.random.default_rng(seed)
    out = {}
    for mod, leaves in params.items():
        out[mod] = {}
        for name, v in leaves.items():
            v = np.asarray(v)
            scale = 1.0 / np.sqrt(v.shape[0]) if name == "w" else 0.5
            new = v + rng.normal(0.0, scale, v.shape).astype(v.dtype)
            assert not np.allclose(new, v)
            out[mod][name] = new
    return out


def _run_clrs(kind, inp, graph, adj_kind, heads=1, seed=0, params=None):
    """Node outputs and edge outputs of CLRS's ``kind`` on every pair's real graph, and
    the (shared) perturbed parameters."""
    fn = _clrs_fn(kind, heads)
    res = []
    for b in range(B):
        r = _real_graph(inp, b, graph)
        adj = {"ones": torch.ones_like(r["eye"]), "bip": r["bip"], "corr": r["corr"] + r["eye"],
               "corr_bip": r["corr"]}[adj_kind].clamp(max=1)
        args = (_j(r["nodes"]), _j(r["edges"]), _j(r["graph"]), _j(adj), _j(r["hidden"]))
        if params is None:
            params = _perturbed_params(fn, args, seed)
        h, tri = fn.apply(params, None, *args)
        res.append((r, np.asarray(h)[0], None if tri is None else np.asarray(tri)[0]))
    return res, params


# ----------------------------------------------------------------------------- CLRS -> torch
def _lin(lin, p):
    with torch.no_grad():
        lin.weight.copy_(torch.from_numpy(np.asarray(p["w"]).T.copy()))
        lin.bias.copy_(torch.from_numpy(np.asarray(p["b"]).copy()))


def _ln(ln, p):
    with torch.no_grad():
        ln.weight.copy_(torch.from_numpy(np.asarray(p["scale"]).copy()))
        ln.bias.copy_(torch.from_numpy(np.asarray(p["offset"]).copy()))


def _map_mpnn(params, proc: MPNN) -> None:
    P = "mpnn_aggr_clrs_processor/"
    names = ["m_recv", "m_send", "m_e", "m_g", "o1", "o2"]  # CLRS's m_1 (receiver), m_2 (sender), ...
    if proc.use_triplets:
        names += ["t1", "t2", "t3", "te1", "te2", "te3", "tg", "o3"]
    used = set()
    for i, name in enumerate(names):
        key = P + ("linear" if i == 0 else f"linear_{i}")
        _lin(getattr(proc, name), params[key])
        used.add(key)
    for i, k in ((0, 0), (1, 2)):
        _lin(proc.msg_mlp[k], params[P + f"mlp/~/linear_{i}"])
        used.add(P + f"mlp/~/linear_{i}")
    _ln(proc.ln, params[P + "layer_norm"])
    used.add(P + "layer_norm")
    assert used == set(params), set(params) - used  # every haiku parameter is mapped


def _map_gat(params, proc: GAT) -> None:
    """CLRS GAT(v2) -> torch; ``o2`` (not in CLRS) set to the identity."""
    v2 = isinstance(proc, GATv2)
    P = ("gatv2" if v2 else "gat") + "_aggr_clrs_processor/"
    # CLRS: m (values), skip, a_1/w_2 (receiver row), a_2/w_1 (sender column), a_e, a_g
    order = ["value", "o1", "a_send" if v2 else "a_recv", "a_recv" if v2 else "a_send", "a_e", "a_g"]
    used = set()
    for i, name in enumerate(order):
        key = P + ("linear" if i == 0 else f"linear_{i}")
        _lin(getattr(proc, name), params[key])
        used.add(key)
    with torch.no_grad():
        proc.o2.weight.copy_(torch.eye(proc.hidden))
        proc.o2.bias.zero_()
        if v2:  # one Linear(H/heads -> 1) per head: a block-diagonal dense w
            proc.w.weight.zero_()
            d = proc.hidden // proc.heads
            for h in range(proc.heads):
                p = params[P + f"linear_{6 + h}"]
                proc.w.weight[h, h * d:(h + 1) * d] = torch.from_numpy(np.asarray(p["w"])[:, 0].copy())
                proc.w.bias[h] = float(np.asarray(p["b"])[0])
                used.add(P + f"linear_{6 + h}")
    _ln(proc.ln, params[P + "layer_norm"])
    used.add(P + "layer_norm")
    assert used == set(params), set(params) - used


def _diffs(proc, inp, clrs_res, edge_out):
    """Max abs differences (node outputs, edge outputs) on real nodes / real pairs."""
    nodes, edges, graph, hidden, sm, tm, adj = inp
    with torch.no_grad():
        h, tri = proc(nodes, edges, graph, hidden, sm, tm, adj, edge_out=edge_out)
    dn = de = 0.0
    for b, (r, hc, tc) in enumerate(clrs_res):
        idx, n = r["idx"], r["n"]
        dn = max(dn, float(np.abs(h[b, idx].numpy() - hc).max()))
        if tri is not None and tc is not None:
            if edge_out == "all":
                t = tri[b][idx][:, idx].numpy()
                de = max(de, float(np.abs(t - tc).max()))
            else:
                s, t_ = sm[b].nonzero()[:, 0], tm[b].nonzero()[:, 0]
                de = max(de, float(np.abs(tri[b][s][:, t_].numpy() - tc[:n, n:]).max()))
    return dn, de


# ----------------------------------------------------------------------------- the CLRS tests
@needs_clrs
@pytest.mark.parametrize("seed", [0, 1])
def test_full_triplet_mpnn_is_clrs_triplet_mpnn(seed):
    """graph=full == CLRS's triplet_mpnn (MPNN, use_triplets, 8 triplet features, max, layer
    norm): node outputs and the triplet edge outputs of every pair, and of the decoders' block."""
    inp = _inputs(seed)
    res, params = _run_clrs("triplet_mpnn", inp, "full", "ones", seed=seed)
    proc = TripletMPNN(H, triplet_fts=F, graph="full")
    _map_mpnn(params, proc)
    dn, de = _diffs(proc, inp, res, "all")
    assert dn < TOL and de < TOL, (dn, de)
    dn, de = _diffs(proc, inp, res, "cross")
    assert dn < TOL and de < TOL, (dn, de)
    print(f"triplet_mpnn full vs CLRS: node {dn:.2e}, edge {de:.2e}")


@needs_clrs
def test_naive_dense_twin_is_clrs_on_both_graphs():
    inp = _inputs(2)
    res, params = _run_clrs("triplet_mpnn", inp, "full", "ones", seed=2)
    core = TripletMPNN(H, triplet_fts=F, graph="full")
    _map_mpnn(params, core)
    dn, de = _diffs(NaiveDenseTripletMPNN(core), inp, res, "all")
    assert dn < TOL and de < TOL, (dn, de)
    # bipartite twin == CLRS's triplet_pgn with the bipartite adjacency, symmetric edges
    res, params = _run_clrs("triplet_pgn", inp, "bipartite", "bip", seed=2)
    core = TripletMPNN(H, triplet_fts=F, graph="bipartite")
    _map_mpnn(params, core)
    for proc in (NaiveDenseTripletMPNN(core), core):
        dn, de = _diffs(proc, inp, res, "cross")
        assert dn < TOL and de < TOL, (type(proc).__name__, dn, de)


@needs_clrs
def test_the_parity_test_fails_when_messages_are_masked_to_the_other_cloud():
    """The same comparison with graph=bipartite (today's departure) differs from CLRS's
    triplet_mpnn by far more than the tolerance: the parity test can fail."""
    inp = _inputs(0)
    res, params = _run_clrs("triplet_mpnn", inp, "full", "ones", seed=0)
    proc = TripletMPNN(H, triplet_fts=F, graph="bipartite")
    _map_mpnn(params, proc)
    dn, de = _diffs(proc, inp, res, "cross")
    assert dn > 1e-3 and de > 1e-3, (dn, de)
    naive = NaiveDenseTripletMPNN(proc)
    assert _diffs(naive, inp, res, "cross")[0] > 1e-3


@needs_clrs
def test_full_mpnn_is_clrs_mpnn():
    inp = _inputs(3)
    res, params = _run_clrs("mpnn", inp, "full", "ones", seed=3)
    proc = MPNN(H, graph="full")
    _map_mpnn(params, proc)
    dn, _ = _diffs(proc, inp, res, "cross")
    assert dn < TOL, dn
    proc_b = MPNN(H, graph="bipartite")
    _map_mpnn(params, proc_b)
    assert _diffs(proc_b, inp, res, "cross")[0] > 1e-3


@needs_clrs
@pytest.mark.parametrize("graph", ["full", "bipartite"])
def test_pgn_is_clrs_pgn(graph):
    """full: CLRS's PGN over its adjacency of a mask probe (self-loops + symmetrised
    correspondences); bipartite: CLRS's PGN with the bipartite correspondence adjacency
    (no self-loops) and symmetric edges, i.e. today's class."""
    inp = _inputs(4)
    res, params = _run_clrs("pgn", inp, graph, "corr" if graph == "full" else "corr_bip", seed=4)
    proc = PGN(H, graph=graph)
    _map_mpnn(params, proc)
    dn, _ = _diffs(proc, inp, res, "cross")
    assert dn < TOL, dn


@needs_clrs
@pytest.mark.parametrize("cls,kind,heads", [(GAT, "gat", 2), (GATv2, "gatv2", 1), (GATv2, "gatv2", 2)])
@pytest.mark.parametrize("graph", ["full", "bipartite"])
def test_gat_is_clrs_gat_with_o2_the_identity(cls, kind, heads, graph):
    """full: CLRS's gat_full / gatv2_full; bipartite: CLRS's gat / gatv2 with the bipartite
    adjacency and symmetric edges. Departure: torch's extra ``o2`` (identity here) and,
    for GATv2 with several heads, a dense ``w`` (block-diagonal here)."""
    inp = _inputs(5)
    res, params = _run_clrs(kind + ("_full" if graph == "full" else ""), inp, graph,
                            "ones" if graph == "full" else "bip", heads=heads, seed=5)
    proc = cls(H, heads=heads, graph=graph)
    _map_gat(params, proc)
    dn, _ = _diffs(proc, inp, res, "cross")
    assert dn < TOL, dn


# ----------------------------------------------------------------------------- no CLRS needed
def _args(seed=0):
    nodes, edges, graph, hidden, sm, tm, adj = _inputs(seed)
    return (nodes, edges, graph, hidden, sm, tm)


@pytest.mark.parametrize("graph", ["full", "bipartite"])
def test_factorised_equals_the_naive_dense_twin_values_and_gradients(graph):
    """Node outputs, edge outputs (every pair on the full graph) and the gradients of every
    input and parameter, on a padded batch with N != M."""
    torch.manual_seed(0)
    core = TripletMPNN(H, triplet_fts=F, graph=graph)
    naive = NaiveDenseTripletMPNN(core)
    nodes, edges, graph_fts, hidden, sm, tm = _args(6)
    real = torch.cat([sm, tm], 1)
    em = (sm[:, :, None] & tm[:, None, :])[..., None]
    pm = (real[:, :, None] & real[:, None, :])[..., None] if graph == "full" else em
    edge_out = "all" if graph == "full" else "cross"
    grads = []
    for proc in (core, naive):
        x = [t.clone().requires_grad_() for t in (nodes, edges, graph_fts, hidden)]
        core.zero_grad()
        h, tri = proc(*x, sm, tm, edge_out=edge_out)
        w = torch.randn(tri.shape, generator=torch.Generator().manual_seed(1))
        loss = (h * real[..., None]).square().sum() + (tri * pm * w).sum()
        loss.backward()
        grads.append((h, tri, [t.grad for t in x], [p.grad.clone() for p in core.parameters()]))
    (h1, t1, gx1, gp1), (h2, t2, gx2, gp2) = grads
    torch.testing.assert_close(h1[real], h2[real], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(t1 * pm, t2 * pm, atol=1e-5, rtol=1e-5)
    for a, b in zip(gx1 + gp1, gx2 + gp2):
        torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)
    if graph == "full":  # the decoders' block is the same with edge_out="cross"
        with torch.no_grad():
            _, tc = core(nodes, edges, graph_fts, hidden, sm, tm)
        torch.testing.assert_close(tc * em, t1.detach()[:, :N, N:] * em, atol=1e-6, rtol=1e-6)


def test_max_plus_product_in_chunks_and_its_gradient():
    g = torch.Generator().manual_seed(0)
    a = torch.randn(2, 6, 5, 3, dtype=torch.double, generator=g, requires_grad=True)
    c = torch.randn(2, 6, 4, 3, dtype=torch.double, generator=g, requires_grad=True)
    ref = (a[:, :, :, None] + c[:, :, None]).amax(1)
    for chunk in (1, 7, 10**9):
        assert torch.equal(max_plus(a, c, chunk), ref)
    assert torch.autograd.gradcheck(lambda a, c: max_plus(a, c, 50), (a, c))


def test_graph_option_reaches_every_processor():
    assert NARConfig().graph == "full" and TripletMPNN(8).graph == "full"  # CLRS's graph is the default
    for name in PROCESSORS:
        for graph in ("full", "bipartite"):
            assert make_processor(name, 8, graph=graph, heads=1).graph == graph
    assert NARModel(NARConfig(hidden=8, graph="full")).processor.graph == "full"
    with pytest.raises(ValueError, match="graph"):
        TripletMPNN(8, graph="dense")
    with pytest.raises(ValueError, match="edge_out"):  # the bipartite graph has source-target edges only
        TripletMPNN(H, graph="bipartite")(*_args(), edge_out="all")


@pytest.mark.parametrize("graph", ["full", "bipartite"])
@pytest.mark.parametrize("processor", sorted(PROCESSORS))
def test_padded_nodes_have_no_influence_on_either_graph(processor, graph):
    from bench.data.synthetic import DEFAULTS, make_split

    torch.manual_seed(0)
    ps = make_split(dict(DEFAULTS, num_points=10, rotation_max_deg=30.0, translation_max_m=5.0,
                         fixed_nodes={"mode": "mask"}, overlap=0.6), 3, 1, "t")
    b = ps.batch(slice(0, 3))
    assert (~b.src_mask).any() and (~b.tgt_mask).any()
    model = NARModel(NARConfig(hidden=16, processor=processor, plus=True, graph=graph, heads=2)).eval()
    g = torch.Generator().manual_seed(5)
    junk = lambda x, m: torch.where(m[..., None], x, 1e3 * torch.randn(x.shape, generator=g))  # noqa: E731
    b2 = b.replace(src=junk(b.src, b.src_mask), tgt=junk(b.tgt, b.tgt_mask))
    r1, r2 = model.rollout(b, 5), model.rollout(b2, 5)
    sm, tm = b.src_mask, b.tgt_mask
    em = sm[:, :, None] & tm[:, None, :]
    torch.testing.assert_close(r1["src_final"][sm], r2["src_final"][sm], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(r1["adj"][em], r2["adj"][em], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(r1["stop_prob"], r2["stop_prob"], atol=1e-5, rtol=1e-5)


# ----------------------------------------------------------------------------- the reference learner


@pytest.mark.slow  # about 2 minutes (CLRS compiles); .ci/run's clrs stage runs this file whole
@needs_clrs
def test_clrs_reference_learner_trains_on_our_trajectories_and_registers(tmp_path):
    """nar_clrs_reference: CLRS's own BaselineModel on the project's P2 trajectories (16 + 16 points, 24
    pairs, 30 steps): the spec and inputs are valid to CLRS, the loss is finite and falls, the outputs
    have the harness's shapes, and a saved state loads back to the same registrations."""
    from bench.api import FitContext
    from bench.data.synthetic import DEFAULTS, make_split
    from bench.factory import create
    from bench.methods.nar_clrs_reference.spec import SPEC

    assert {v[0] for v in SPEC.values()} == {"input", "hint", "output"}
    cfg = dict(DEFAULTS, num_points=16)
    train, test = make_split(cfg, 24, 1, "train"), make_split(cfg, 4, 2, "test")
    m = create("nar_clrs_reference", steps=30, log_every=1)
    assert m.teacher == "p2p_icp"  # the runner's ^T metrics and MSE^t curve need it
    losses = []
    m.fit(train, None, FitContext(seed=0, progress=False, cache_dir=str(tmp_path),
                                  log=lambda fig, step: losses.append(fig["loss"])))
    assert len(losses) == 30 and np.isfinite(losses).all()
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5]), losses
    b = test.batch(slice(0, 4))
    r = m.register(b)
    assert r.T_tgt_src.shape == (4, 4, 4) and torch.isfinite(r.T_tgt_src).all()
    assert r.adj.shape == (4, 16, 16) and (r.adj.sum(1) == 1).all()  # one source per target
    R = r.T_tgt_src[:, :3, :3]
    torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3).expand(4, 3, 3), atol=1e-4, rtol=0)
    # its predicted hints as the harness's traces, step for step beside the teacher's (MSE^t, issue 25)
    assert r.trace.shape[0] == 4 and r.trace.shape[2:] == (16, 3) and r.trace.shape[1] >= int(r.steps.max())
    assert r.corr_trace.shape == (4, r.trace.shape[1], 16) and int(r.corr_trace.max()) < 16
    assert torch.isfinite(r.trace).all() and (r.trace - b.src[:, None]).abs().max() < 10 * (b.src.abs().max() + 1)
    again = create("nar_clrs_reference", steps=30)
    again.load_state_dict(m.state_dict())
    torch.testing.assert_close(again.register(b).T_tgt_src, r.T_tgt_src)
