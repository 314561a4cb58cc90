"""Our own teachers as benchmark rows P2P-ICP, P2L-ICP and G-ICP (the paper's tables),
run with exactly the settings that generate the NAR models' hints (``bench.icp``)."""
from .methods import GICP, P2LICP, P2PICP, TeacherMethod

__all__ = ["GICP", "P2LICP", "P2PICP", "TeacherMethod"]
