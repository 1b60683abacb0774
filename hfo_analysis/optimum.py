"""The steady-state optimum of Section II: the QP in u of the objective over U, and its x_tilde.

min over u in U of Phi(u, H u + d) = 1/2 u^T Qu u + 1/2 (H u + d - yhat)^T Qy (H u + d - yhat), with
H = -Psi A^-1 B the DC gain; x_tilde = -A^-1 B u_tilde. Solved by cvxpy with Clarabel, then polished
by exact projected-gradient steps (the fixed-point form of its optimality conditions).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .errors import SolverError
from .lti import projected_iteration, steady_state
from .variational import exact_fixed_point

if TYPE_CHECKING:
    from .problem import Objective, Plant
    from .sets import InputSet

__all__ = ["SteadyStateOptimum", "steady_state_optimum"]


@dataclass(frozen=True, eq=False)
class SteadyStateOptimum:
    """The solution (u_tilde, y_tilde) of the steady-state problem of Section II and x_tilde = -A^{-1} B u_tilde."""

    u: NDArray[np.float64]
    y: NDArray[np.float64]
    x: NDArray[np.float64]
    value: float
    method: str


def steady_state_optimum(plant: Plant, objective: Objective, input_set: InputSet) -> SteadyStateOptimum:
    """Solve the steady-state problem of Section II over U: a QP in u (cvxpy + Clarabel), polished.

    Raises
    ------
    SolverError
        If Clarabel does not report an optimal solution.
    """
    import cvxpy as cp

    H, d = plant.H, plant.d
    Qu, Qy, yhat = objective.Qu, objective.Qy, objective.yhat
    hessian, linear = Qu + H.T @ Qy @ H, H.T @ Qy @ (d - yhat)
    # Phi(u, H u + d) = 1/2 u^T K u + c^T u + const; divided by its largest coefficient, so that
    # data of any magnitude reaches Clarabel with coefficients of order one.
    scale = max(float(np.max(np.abs(hessian))), float(np.max(np.abs(linear))))
    u = cp.Variable(plant.m)
    cost = 0.5 * cp.quad_form(u, cp.psd_wrap(hessian / scale)) + (linear / scale) @ u
    problem = cp.Problem(cp.Minimize(cost), input_set.cvxpy_constraints(u))
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as error:
        raise SolverError(f"steady-state optimum: the QP solver Clarabel failed ({error})") from None
    if problem.status != cp.OPTIMAL:
        raise SolverError(f"steady-state optimum: Clarabel returned status {problem.status!r}")
    u_opt = np.asarray(u.value, dtype=float)
    u_opt = _polish_optimum(u_opt, input_set, hessian, linear)
    x_opt = steady_state(plant.A, plant.B, u_opt, "plant.A")
    y_opt = H @ u_opt + d
    value = 0.5 * u_opt @ Qu @ u_opt + 0.5 * (y_opt - yhat) @ Qy @ (y_opt - yhat)
    return SteadyStateOptimum(
        u_opt,
        y_opt,
        x_opt,
        float(value),
        "QP (cvxpy + Clarabel), polished by its exact KKT solution (or projected-gradient steps)",
    )


#: Most active sets of U the exact polish of the optimum may enumerate (each a small linear solve).
POLISH_ACTIVE_SETS = 4096


def _polish_optimum(
    u: NDArray[np.float64], input_set: InputSet, hessian: NDArray[np.float64], linear: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Refine a QP solution: the exact solution of its KKT conditions where U allows it, else a few
    projected-gradient steps.

    The minimiser of 1/2 u^T K u + c^T u over U solves the VI (K u + c, U): for a ball, or a box or polytope
    (on Lemke's active set, or enumerating at most :data:`POLISH_ACTIVE_SETS` active sets),
    :func:`~hfo_analysis.variational.exact_fixed_point` solves its KKT conditions directly (the interior-point
    tolerance, amplified by cond(K) along K's weak directions, is gone). Otherwise it is the fixed point of
    u -> Pi_U[u - t (K u + c)] for t = 1/lambda_max(K); a few steps are kept only if they lower the fixed-point
    residual.
    """
    exact = exact_fixed_point(hessian, linear, input_set, POLISH_ACTIVE_SETS)
    if exact is not None:
        return exact
    step = 1.0 / float(np.linalg.eigvalsh(hessian)[-1])

    def residual(v: NDArray[np.float64]) -> float:
        return float(np.linalg.norm(v - input_set.project(v - step * (hessian @ v + linear))))

    candidate, _ = projected_iteration(
        hessian, linear, input_set.project, input_set.project(u), step, 50, tolerance=0.0
    )
    return candidate if residual(candidate) <= residual(u) else u
