"""FT-CDDP: free-terminal, constrained, multi-phase DDP (paper Section V, Eq. 9-17, Algorithm 1).

Public API::

    from expert.solver import Phase, Problem, CasadiActionModel, ResetMap, FTCDDP, SolverOptions
    result = FTCDDP(SolverOptions()).solve(Problem(x0, [phase1, phase2], resets=[impact]))
"""

from .casadi_model import CasadiActionModel
from .derivcheck import check_action_model, check_reset_map
from .ftcddp import FTCDDP, SolverOptions
from .ipopt_reference import IpoptResult, IpoptTranscription, PhaseFunctions, transcribe_ipopt
from .problem import ActionModel, Phase, Problem, ResetMap
from .result import IterationRecord, SolverResult, SolverStatus

__all__ = [
    "ActionModel",
    "CasadiActionModel",
    "FTCDDP",
    "IpoptResult",
    "IpoptTranscription",
    "IterationRecord",
    "Phase",
    "PhaseFunctions",
    "Problem",
    "ResetMap",
    "SolverOptions",
    "SolverResult",
    "SolverStatus",
    "check_action_model",
    "check_reset_map",
    "transcribe_ipopt",
]
