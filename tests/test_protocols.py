"""The protocol group (``bench/conf/protocol/``): ``paper`` is the calibrated regime, ``realistic`` is what the
method and data files do with no protocol at all, and an experiment that places the paper regime on a method builds
that method (and a NAR model's hints) with it."""
import pytest

from bench.config import compose, data_config, method_config
from bench.data.centroid_pairs import frame_protocol, variant_name
from bench.factory import create
from bench.runner.plan import method_spec
from bench.schema import validate


def _spec(cfg, name, preset="quick"):
    return method_spec(name, preset, cfg["method_variants"], cfg["method_overrides"].get(name))


def _teacher(name, **settings):
    """The ICP settings a method runs (a teacher) or trains on (a NAR model's hints)."""
    m = create(name, "quick", **settings)
    return m.teacher_config() if name.startswith("naricp") else m.cfg


@pytest.mark.parametrize("role, method", [("teacher", "p2p_icp"), ("teacher", "p2l_icp"), ("g_icp", "g_icp"),
                                          ("teacher", "naricp_p2pv2_plus"), ("g_icp", "naricp_gicp_plus")])
def test_the_realistic_teacher_is_the_method_files_own(role, method):
    cfg = validate(compose([f"+protocol/{role}@method_overrides.{method}=realistic"]))
    placed = cfg["method_overrides"][method]
    assert placed and set(placed) <= {"max_correspondence_distance", "gicp_epsilon"}
    plain, with_it = _teacher(method), _teacher(method, **placed)
    assert with_it == plain and with_it.max_correspondence_distance is None


def test_the_realistic_data_protocol_is_the_data_files_own():
    for name in ("street_sim", "kitti_objects"):
        cfg = validate(compose([f"+protocol/centroids@data_overrides.{name}=realistic"]))
        proto, plain = (frame_protocol(data_config(name, "quick", o), name)
                        for o in (cfg["data_overrides"][name], None))
        assert proto.is_realistic and plain.is_realistic
        assert variant_name(name, "11.3", proto) == variant_name(name, "11.3", plain) == f"{name}@11.3"
    cfg = validate(compose(["+protocol/synthetic@data_overrides.synthetic=realistic"]))
    assert data_config("synthetic", "quick", cfg["data_overrides"]["synthetic"]) == data_config("synthetic", "quick")


def test_a_paper_experiment_runs_its_teachers_and_the_hints_in_the_paper_regime():
    cfg = validate(compose(["experiment=sim_to_real_paper"]))
    for m in ("p2p_icp", "p2l_icp", "g_icp"):
        tc = _teacher(m, **_spec(cfg, m).cfg)
        assert (tc.max_correspondence_distance, tc.gicp_epsilon) == (6.0, 0.1 if m == "g_icp" else 1e-3)
    for m in ("naricp_p2pv2_plus", "naricp_p2pv2_plus_robust"):  # a variant gets it too (method_overrides do not reach it)
        s = _spec(cfg, m)
        assert _teacher(s.base, **s.cfg).max_correspondence_distance == 6.0
    data = {d: frame_protocol(data_config(d, "quick", cfg["data_overrides"][d]), d) for d in ("kitti_objects", "street_sim")}
    assert all(p.name == "paper" and p.frame == "aligned" for p in data.values())


def test_a_paper_experiment_switched_back_to_realistic_builds_its_realistic_twins_teachers():
    placed = ["protocol/teacher@method_overrides.p2p_icp", "protocol/teacher@method_overrides.p2l_icp",
              "protocol/g_icp@method_overrides.g_icp", "protocol/teacher@method_overrides.naricp_p2pv2_plus"]
    back = validate(compose(["experiment=sim_to_real_paper", *(f"{p}=realistic" for p in placed)]))
    twin = validate(compose(["experiment=sim_to_real"]))
    for m in ("p2p_icp", "p2l_icp", "g_icp", "naricp_p2pv2_plus"):
        a, b = _spec(back, m), _spec(twin, m)
        assert _teacher(m, **a.cfg) == _teacher(m, **b.cfg)
