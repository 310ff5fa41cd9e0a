"""Solver outcomes as a vocabulary: what a solve ended with, and which path produced the input.

Every back end of :class:`~mpccert.mpc.TrackingMPC` reports its solver's own
status word (Clarabel's ``SolverStatus``, cvxpy's ``problem.status``, DAQP's
exit flag, the screen's Newton iteration).  Those words are mapped here, in
one table per solver, onto the five :class:`SolveStatus` values; nothing in
the library parses or composes a status string.  Which of the solvers made
the applied input is a :class:`SolvePath`.

The tables follow the convention of cvxpy's ``STATUS_MAP`` (a solver word
maps to one library status; a word that is not in the table is a
``SOLVER_ERROR``, never an optimum) and the spirit of qpsolvers' ``Solution``
(an optimum is used only when the solver says it found one).  The mapping is
deliberately stricter than cvxpy's in one place: an *almost* solved problem is
``OPTIMAL_INACCURATE`` and the MPC does not apply its input (the fallback is
certified, an inaccurate optimum is not).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = [
    "SolveStatus", "SolvePath", "SolveAttempt", "CLARABEL_STATUS", "CVXPY_STATUS",
    "clarabel_status", "cvxpy_status",
]


class _Word(str, enum.Enum):
    """A ``str`` enum that prints as its value (``f"{status}"`` is ``"optimal"``)."""

    def __str__(self) -> str:
        return str(self.value)


class SolveStatus(_Word):
    """What a solve ended with (the value is the JSON word).

    A ``str`` enum: ``SolveStatus.OPTIMAL == "optimal"`` holds, and
    ``json.dumps`` writes the word.
    """

    OPTIMAL = "optimal"
    """The solver certified an optimum to its tolerances; the only status whose input is applied."""
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    """Close to an optimum but outside the solver's tolerances (Clarabel ``AlmostSolved``)."""
    INFEASIBLE = "infeasible"
    """The solver found (or almost found) a certificate of infeasibility or unboundedness."""
    MAX_ITERATIONS = "max_iterations"
    """An iteration or time limit stopped the solver (Clarabel ``MaxIterations``/``MaxTime``)."""
    SOLVER_ERROR = "solver_error"
    """Numerical trouble, an exception, or a status word not in the solver's table."""


class SolvePath(_Word):
    """Which path produced the input of an MPC step (the value of :attr:`MPCStep.path`)."""

    SCREEN = "screen"
    """The exact unconstrained Newton solve (no constraint active at the optimum)."""
    ACTIVE_SET = "active-set"
    """SQP on the condensed problem, QPs by DAQP, accepted by the KKT check."""
    INTERIOR_POINT = "interior-point"
    """Clarabel (the fast or cvxpy back end, or the active-set back end's hand-over)."""
    RETRY = "retry"
    """Clarabel's second attempt with shorter steps (``RETRY_MAX_STEP_FRACTION``)."""
    FALLBACK = "fallback"
    """:math:`\\mathrm{sat}(Kx_k)`: no path produced an optimal solution."""


@dataclass(frozen=True)
class SolveAttempt:
    """One solver call of an MPC step, in the order they were made.

    Attributes
    ----------
    path : SolvePath
        The path that made the call (never ``FALLBACK``).
    status : SolveStatus
        The call's outcome in the library's vocabulary.
    raw_status : str
        The solver's own word: Clarabel's ``SolverStatus`` name, cvxpy's
        ``problem.status``, ``"daqp_exit_<flag>"``, or for the screen and
        the SQP loop their own outcome word (``"solved"``,
        ``"constraint_active"``, ``"not_converged"``, ``"kkt_above_tol"``).
    iterations : int
        Iterations of the call (-1 if unknown).
    detail : str
        Free text for a human (an exception message, the residual reached);
        never parsed.
    warm_start : bool
        The active-set path started from the previous step's solution.
    """

    path: SolvePath
    status: SolveStatus
    raw_status: str
    iterations: int = -1
    detail: str = ""
    warm_start: bool = False


CLARABEL_STATUS: dict[str, SolveStatus] = {
    "Solved": SolveStatus.OPTIMAL,
    "AlmostSolved": SolveStatus.OPTIMAL_INACCURATE,
    "PrimalInfeasible": SolveStatus.INFEASIBLE,
    "DualInfeasible": SolveStatus.INFEASIBLE,
    "AlmostPrimalInfeasible": SolveStatus.INFEASIBLE,
    "AlmostDualInfeasible": SolveStatus.INFEASIBLE,
    "MaxIterations": SolveStatus.MAX_ITERATIONS,
    "MaxTime": SolveStatus.MAX_ITERATIONS,
    "NumericalError": SolveStatus.SOLVER_ERROR,
    "InsufficientProgress": SolveStatus.SOLVER_ERROR,
    "CallbackTerminated": SolveStatus.SOLVER_ERROR,
    "Unsolved": SolveStatus.SOLVER_ERROR,
}
"""Clarabel's ``SolverStatus`` names (``str(solution.status)``) -> :class:`SolveStatus`.

Dual infeasibility means the MPC's objective is unbounded below, impossible
for a positive definite stage cost; it is grouped with infeasibility as a
certificate that the problem has no optimum."""

CVXPY_STATUS: dict[str, SolveStatus] = {
    "optimal": SolveStatus.OPTIMAL,
    "optimal_inaccurate": SolveStatus.OPTIMAL_INACCURATE,
    "infeasible": SolveStatus.INFEASIBLE,
    "infeasible_inaccurate": SolveStatus.INFEASIBLE,
    "unbounded": SolveStatus.INFEASIBLE,
    "unbounded_inaccurate": SolveStatus.INFEASIBLE,
    "infeasible_or_unbounded": SolveStatus.INFEASIBLE,
    "user_limit": SolveStatus.MAX_ITERATIONS,
    "solver_error": SolveStatus.SOLVER_ERROR,
}
"""cvxpy's statuses (``cvxpy.settings``: ``OPTIMAL``, ``USER_LIMIT``, ...) -> :class:`SolveStatus`.

cvxpy reports Clarabel's ``MaxIterations`` and ``MaxTime`` as ``user_limit``."""


def clarabel_status(raw: str) -> SolveStatus:
    """:data:`CLARABEL_STATUS` of a Clarabel status name; an unknown name is ``SOLVER_ERROR``."""
    return CLARABEL_STATUS.get(raw, SolveStatus.SOLVER_ERROR)


def cvxpy_status(raw: str) -> SolveStatus:
    """:data:`CVXPY_STATUS` of a cvxpy status; an unknown status is ``SOLVER_ERROR``."""
    return CVXPY_STATUS.get(raw, SolveStatus.SOLVER_ERROR)
