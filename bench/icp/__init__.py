"""The teachers of NAR-*ICP: P2P, point-to-plane and Generalised ICP that record the
paper's hint trajectory (Algorithm 2), batched. Step layout and normalisation:
:mod:`bench.icp.hints`; the recorded format: :class:`bench.icp.trajectory.Trajectory`."""
from .checks import batch_problems
from .config import ALGORITHMS, TeacherConfig
from .hints import HINT_CONFIGS, error_sigmoid
from .teacher import run_icp
from .trajectory import Trajectory

__all__ = [
    "ALGORITHMS", "HINT_CONFIGS", "TeacherConfig", "Trajectory", "batch_problems", "error_sigmoid", "run_icp",
    "trajectories_for",
]


def trajectories_for(*args, **kwargs):
    """See :func:`bench.icp.store.trajectories_for` (imported lazily)."""
    from .store import trajectories_for as f

    return f(*args, **kwargs)
