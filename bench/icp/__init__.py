"""The teachers of NAR-*ICP: P2P, point-to-plane and Generalised ICP that record the
paper's hint trajectory (Algorithm 2), batched. Step layout and normalisation:
:mod:`bench.icp.hints`; the recorded format: :class:`bench.icp.trajectory.Trajectory`.

The settings (:class:`TeacherConfig`) import no torch; the torch runs (:func:`run_icp`, :class:`Trajectory`,
:func:`batch_problems`) are imported on first use, so a teacher registering one scan pair
on numpy arrays (:mod:`bench.icp.scan`, ``bench register``) never loads torch."""
from .config import ALGORITHMS, TeacherConfig
from .hints import HINT_CONFIGS, error_sigmoid

__all__ = [
    "ALGORITHMS", "HINT_CONFIGS", "TeacherConfig", "Trajectory", "batch_problems", "error_sigmoid", "run_icp",
    "trajectories_for",
]

def __getattr__(name: str):
    """The torch side, imported on first use (plain ``from`` imports, so the import graph still sees them)."""
    if name == "run_icp":
        from .teacher import run_icp

        return run_icp
    if name == "Trajectory":
        from .trajectory import Trajectory

        return Trajectory
    if name == "batch_problems":
        from .checks import batch_problems

        return batch_problems
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def trajectories_for(*args, **kwargs):
    """See :func:`bench.icp.store.trajectories_for` (imported lazily)."""
    from .store import trajectories_for as f

    return f(*args, **kwargs)
