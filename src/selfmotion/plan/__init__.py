"""Path-wise choice of the self-motion coordinate p along a Cartesian path (:func:`plan_path`).

See :mod:`.planner` for the method, :mod:`.manifold` for the nodes on the self-motion
manifolds, :mod:`.search` for the dynamic program, :mod:`.refine` for the continuous
refinement, :mod:`.costs` for the objective's terms, :mod:`.edges` for the collision checks of
edges and :mod:`.timed` for the timing (PathPlan.timed, TOPP-RA); :mod:`.problem` loads the
TORM / CppFlow benchmark problems (:func:`load_problem`) and :mod:`.validity` checks a joint
path against one without the planner (:func:`check_path_validity`).
"""

from .manifold import Layers, newton_on_manifold, task_residual, trace_layers
from .planner import PathPlan, PlanOptions, ik_seeds, path_metrics, plan_path
from .problem import PathProblem, ValidityThresholds, load_problem
from .search import SearchResult, cheapest_path
from .timed import TimedPlan
from .validity import ValidityReport, check_path_validity

__all__ = [
    "Layers",
    "PathPlan",
    "PathProblem",
    "PlanOptions",
    "SearchResult",
    "TimedPlan",
    "ValidityReport",
    "ValidityThresholds",
    "cheapest_path",
    "check_path_validity",
    "ik_seeds",
    "load_problem",
    "newton_on_manifold",
    "path_metrics",
    "plan_path",
    "task_residual",
    "trace_layers",
]
