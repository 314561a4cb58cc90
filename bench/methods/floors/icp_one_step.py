"""``icp_one_step``: one point-to-point ICP iteration from the identity, the floor under every
NAR-*ICP row. It fits the rigid transform to the initial nearest-neighbour correspondences
(each target point to its nearest unmoved source point, the paper's direction) and stops:
what a model knows that has learned nothing beyond the first correspondences. A NAR-*ICP model
that does not beat it has not learned to iterate.

It is the teacher ``p2p_icp`` with ``max_iterations: 1`` (:class:`bench.icp.TeacherConfig`),
so the step is exactly the first step of the teachers' hint trajectories.
"""
from __future__ import annotations

from ..teachers.methods import TeacherMethod


class ICPOneStep(TeacherMethod):
    name = "icp_one_step"
    kind = "floor"
    algorithm = "p2p_icp"
    prepares = "object clouds as given (every real point is a node); one P2P-ICP iteration"
    #: one step does not converge: no accuracy is declared for the conformance test's known pair
    tolerance_m = None

    def __init__(self, max_iterations: int = 1, **kw):
        if int(max_iterations) != 1:
            raise ValueError(f"icp_one_step: max_iterations is 1 by definition, got {max_iterations!r}")
        super().__init__(max_iterations=1, **kw)
