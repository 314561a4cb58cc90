"""A teacher run's settings (:class:`TeacherConfig`, hashed into the trajectory cache key) and
their validation; the algorithms themselves: :mod:`bench.icp.teacher`."""
from __future__ import annotations

from dataclasses import asdict, dataclass

from .hints import HINT_CONFIGS  # torch-free: a teacher's config is built without torch (bench register)

ALGORITHMS = ("p2p_icp", "p2l_icp", "g_icp")
#: the correspondence directions (re-exported by :mod:`bench.icp.trajectory`)
DIRECTIONS = ("tgt_to_src", "src_to_tgt")


@dataclass(frozen=True)
class TeacherConfig:
    """Settings of a teacher run (hashed into the trajectory cache key).

    Attributes:
        algorithm: one of :data:`ALGORITHMS`.
        max_iterations: ``T_max``, ICP iterations at most.
        tolerance: stop once ``error <= tolerance`` (the paper's maximum tolerance 1e-10).
        direction: ``"tgt_to_src"`` (paper) or ``"src_to_tgt"`` (Open3D), for the teacher's
            and the ground-truth correspondences alike.
        hints: ``"P2" | "P12" | "P1I" | "P1I2"`` (see ``bench.icp.hints``).
        gt_optimisation: require ``T_gt`` and record ``GetGT``'s outputs.
        k_normals: neighbours for normals (p2l) and covariances (g_icp).
        gicp_epsilon: the GICP covariance regulariser.
        p1i_chunks: phase-1 sub-steps per iteration under P1I / P1I2.
        max_correspondence_distance: metres; correspondences longer than this get zero
            weight in phase 2 and in the error (they stay in ``corr``). None: no cut-off
            (the paper's).
        relative_tolerance: also stop once the error changed by at most this fraction in
            an iteration (Open3D's relative criterion; the teachers use it for scans only).
            None: off (the paper's).
        p2l_stability: point-to-plane only: the largest condition number of the reference
            cloud's point-to-plane covariance (:func:`p2l_condition`) for which a pair runs
            as point-to-plane; less stable pairs run as point-to-point. None: off (every
            pair point-to-plane, as Open3D). 100 separates dense clouds (64 random points:
            <= 42) from object centroids (median ~1000).
    """

    algorithm: str = "p2p_icp"
    max_iterations: int = 30
    tolerance: float = 1e-10
    direction: str = "tgt_to_src"
    hints: str = "P12"
    gt_optimisation: bool = False
    k_normals: int = 20
    gicp_epsilon: float = 1e-3
    p1i_chunks: int = 4
    max_correspondence_distance: float | None = None
    relative_tolerance: float | None = None
    p2l_stability: float | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        for k in ("relative_tolerance", "p2l_stability"):
            if out[k] is None:  # off: the config (and its cache key) as before the option existed
                out.pop(k)
        return out

    def __post_init__(self) -> None:
        from ..api import BenchError

        if self.algorithm not in ALGORITHMS:
            raise BenchError(f"TeacherConfig.algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.direction not in DIRECTIONS:
            raise BenchError(f"TeacherConfig.direction must be one of {DIRECTIONS}, got {self.direction!r}")
        if self.hints not in HINT_CONFIGS:
            raise BenchError(f"TeacherConfig.hints must be one of {HINT_CONFIGS}, got {self.hints!r}")
        if int(self.max_iterations) < 1:
            raise BenchError(f"TeacherConfig.max_iterations must be >= 1, got {self.max_iterations}")
        if int(self.p1i_chunks) < 1 or int(self.k_normals) < 3:
            raise BenchError("TeacherConfig: p1i_chunks must be >= 1 and k_normals >= 3")
        if self.p2l_stability is not None and not (float(self.p2l_stability) >= 1.0):
            raise BenchError(f"TeacherConfig.p2l_stability must be null or a condition number >= 1, got {self.p2l_stability!r}")
