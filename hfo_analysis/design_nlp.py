"""Local refinement of a pre-feedback gain over K itself (Remark 5): one CasADi NLP, IPOPT.

From a certified gain K0 (its Lyapunov matrix P0 and rate rho'_0) the NLP minimises Theorem 1's
radius of the pre-fed problem,

    r(K) = M ||B|| d_U / rho' (2 - e^{-rho' tau_min} + q^{ell/2}),   q = 1 - 2 gamma mu_u + gamma^2 L^2,

over (K, P, rho') with every nonsmooth quantity written as an equality with a Cholesky-type factor
(lower-triangular unknowns), so that the NLP is smooth:

* the Lyapunov inequality (A + B K)^T P + P (A + B K) + 2 rho' P <= 0 as
  -((A + B K)^T P + P (A + B K) + 2 rho' P) = W W^T (bilinear in K and P);
* P = I + S S^T and t I - P = R R^T, so that I <= P <= t I and M = sqrt(t) bounds
  ||e^{(A + B K) t}|| e^{rho' t} (the same certificate as :class:`~hfo_analysis.certify.LyapunovSDP`);
* the DC gain of the pre-fed plant H_K = -Psi X with (A + B K) X = B;
* L = lambda_max(Qu + H_K^T Qy H_K) as L I - (Qu + H_K^T Qy H_K) = V V^T;
* Theorem 1's step-size hypotheses q < 1 and gamma (mu_u + L) / 2 < 1 as inequalities, each
  capped halfway between its value at the start and 1 (structured gains often leave q within
  1e-8 of 1).

r itself is :func:`~hfo_analysis.constants.radius_function` (the one CasADi form of the radius).
The result is a candidate only: the caller re-certifies it with
:func:`~hfo_analysis.constants.compute_constants` and keeps it only if that certifies a smaller r.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .certify import EXACT_STATES, ExponentialBound
from .constants import RadiusScale, lemma3_q, radius_function
from .problem import FOProblem

__all__ = ["NLPRefinement", "refine_gain", "NLP_MAX_STATES"]

#: The refinement runs up to this many states: there compute_constants certifies M by a quadratic
#: Lyapunov certificate, the NLP's M = sqrt(t); above, M is a grid bound of the transient peak, which
#: sqrt(cond P) overestimates, and the NLP (3 n^2 / 2 unknowns) takes longer than the design's budget.
NLP_MAX_STATES = EXACT_STATES

#: log rho' stays within RATE_RANGE of log rho'_0, log t at most RATE_RANGE above log t_0 (no overflow).
RATE_RANGE = math.log(1e3)

#: The start's relative distance from the boundary of each factored inequality.
START_SLACK = 0.05

#: Relative jitter added before a Cholesky factorisation of the start's PSD matrices.
FACTOR_JITTER = 1e-9


#: IPOPT's caps: iterations and wall time in seconds (a solve takes < 2 s at n = 12).
MAX_ITERATIONS = 300
MAX_SECONDS = 5.0


@dataclass(frozen=True)
class NLPRefinement:
    """The outcome of :func:`refine_gain`.

    Attributes
    ----------
    K
        The NLP's last gain (``None`` if not finite); a candidate whatever the status, since
        compute_constants certifies any gain on its own.
    r
        The NLP's r at its last iterate (an estimate: M = sqrt(t) of an unverified P).
    feasible
        Whether the last iterate satisfies the NLP's equalities within 1e-6.
    r_start
        The NLP's r at the start (K0, P0, rho'_0).
    rate
        The NLP's rho'.
    status
        IPOPT's return status.
    iterations
        IPOPT iterations.
    seconds
        Wall time of building and solving.
    """

    K: NDArray[np.float64] | None
    r: float
    feasible: bool
    r_start: float
    rate: float
    status: str
    iterations: int
    seconds: float


def _lower(X: Any) -> Any:
    """The lower triangle (diagonal included) of a square CasADi matrix, as a column."""
    import casadi as ca

    n = X.shape[0]
    return ca.vertcat(*[X[i, j] for j in range(n) for i in range(j, n)])


def _triangular(v: Any, n: int) -> Any:
    """The n x n lower-triangular CasADi matrix whose lower triangle (column-major) is ``v``."""
    import casadi as ca

    T = ca.SX.zeros(n, n)
    k = 0
    for j in range(n):
        for i in range(j, n):
            T[i, j] = v[k]
            k += 1
    return T


def _factor(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """A lower-triangular F with F F^T ~ X for symmetric X >~ 0 (negative eigenvalues clipped)."""
    X = (X + X.T) / 2
    values, vectors = np.linalg.eigh(X)
    scale = max(float(np.max(np.abs(values))), 1e-300)
    clipped = (vectors * np.maximum(values, 0)) @ vectors.T + FACTOR_JITTER * scale * np.eye(X.shape[0])
    return np.linalg.cholesky((clipped + clipped.T) / 2)


def _tril(F: NDArray[np.float64]) -> NDArray[np.float64]:
    n = F.shape[0]
    return np.array([F[i, j] for j in range(n) for i in range(j, n)])


def _start_certificate(A_cl: NDArray[np.float64], bound: ExponentialBound) -> tuple[NDArray[np.float64], float]:
    """(P0 with lambda_min(P0) = 1, rho'_0): the certified P of ``bound``, else a Lyapunov equation's."""
    n = A_cl.shape[0]
    rate = bound.rate
    P = bound.P
    if P is None:
        P = scipy.linalg.solve_continuous_lyapunov((A_cl + rate * np.eye(n)).T, -np.eye(n))
    P = (P + P.T) / 2
    return P / float(np.linalg.eigvalsh(P)[0]), rate


@dataclass(frozen=True, eq=False)
class _Start:
    """The certified start of the NLP and the data of the pre-fed problem that do not depend on K."""

    K0: NDArray[np.float64]
    P0: NDArray[np.float64]
    rate0: float
    t0: float
    X0: NDArray[np.float64]
    G0: NDArray[np.float64]
    L0: float
    gain_scale: float
    fixed: tuple[float, float, float, float]  # ||B||, d_U, gamma, mu_u
    ell: int
    tau: float


def _start(problem: FOProblem, K0: NDArray[np.float64], bound: ExponentialBound, scale: RadiusScale) -> _Start:
    plant, objective = problem.plant, problem.objective
    A, B, Psi = plant.A, plant.B, plant.Psi
    Qu, Qy = objective.Qu, objective.Qy
    fixed = (scale.norm_B, scale.d_U, problem.algorithm.gamma, float(np.linalg.eigvalsh(Qu)[0]))
    A_cl0 = A + B @ K0
    P0, rate0 = _start_certificate(A_cl0, bound)
    X0 = np.linalg.solve(A_cl0, B)
    G0 = Qu + X0.T @ Psi.T @ Qy @ Psi @ X0
    return _Start(
        K0=K0,
        P0=P0,
        rate0=rate0,
        t0=float(np.linalg.eigvalsh(P0)[-1]),
        X0=X0,
        G0=G0,
        L0=float(np.linalg.eigvalsh(G0)[-1]),
        gain_scale=max(float(np.linalg.norm(K0, 2)), float(np.linalg.norm(A, 2)) / max(fixed[0], 1e-300), 1e-300),
        fixed=fixed,
        ell=scale.ell,
        tau=scale.tau,
    )


def _caps(start: _Start) -> NDArray[np.float64]:
    """Upper limits of q and gamma (mu_u + L) / 2: halfway between their start values and 1."""
    gamma, mu_u = start.fixed[2], start.fixed[3]
    return np.array([(1 + float(lemma3_q(gamma, mu_u, start.L0))) / 2, (1 + gamma * (mu_u + start.L0) / 2) / 2])


def _model(problem: FOProblem, start: _Start) -> tuple[Any, Any, Any, int, float]:
    """(x, f, g, number of equalities, r at the start) of the NLP (module notes), f = r / r_start."""
    import casadi as ca

    plant, objective = problem.plant, problem.objective
    A, B, Psi, Qu, Qy = plant.A, plant.B, plant.Psi, objective.Qu, objective.Qy
    n, m = B.shape
    gamma, mu_u = start.fixed[2], start.fixed[3]
    radius = radius_function()
    triangle = n * (n + 1) // 2
    dK, s, w, R, X = (
        ca.SX.sym("dK", m, n),
        ca.SX.sym("s", triangle),
        ca.SX.sym("w", triangle),
        ca.SX.sym("R", triangle),
        ca.SX.sym("X", n, m),
    )
    v, log_t, log_rate, L = ca.SX.sym("v", m * (m + 1) // 2), ca.SX.sym("log_t"), ca.SX.sym("log_rate"), ca.SX.sym("L")
    K = start.K0 + start.gain_scale * dK
    S, W, Rm, V = _triangular(s, n), _triangular(w, n), _triangular(R, n), _triangular(v, m)
    t, rate = ca.exp(log_t), start.rate0 * ca.exp(log_rate)
    P = ca.SX.eye(n) + S @ S.T
    A_cl = A + B @ K
    lyapunov = -(A_cl.T @ P + P @ A_cl + 2 * rate * P) / start.rate0 - W @ W.T
    ceiling = t * ca.SX.eye(n) - P - Rm @ Rm.T
    H = -Psi @ X
    lipschitz = L * ca.SX.eye(m) - (Qu + H.T @ Qy @ H) - V @ V.T
    q = lemma3_q(gamma, mu_u, L)
    r = radius(rate, ca.sqrt(t), *start.fixed, L, start.ell, start.tau)[0]
    r0 = float(radius(start.rate0, math.sqrt(start.t0), *start.fixed, start.L0, start.ell, start.tau)[0])
    x = ca.vertcat(ca.vec(dK), s, w, R, ca.vec(X), v, log_t, log_rate, L)
    equalities = ca.vertcat(
        _lower(lyapunov), _lower(ceiling) / start.t0, ca.vec(A_cl @ X - B), _lower(lipschitz) / start.L0
    )
    g = ca.vertcat(equalities, q, gamma * (mu_u + L) / 2)
    return x, r / r0, g, int(equalities.shape[0]), r0


def _initial_point(problem: FOProblem, start: _Start) -> NDArray[np.float64]:
    """The start strictly inside every factored inequality (a zero factor has a singular Jacobian):
    P = (1 + slack) P0, t = (1 + slack)^2 t0, rho' = (1 - slack) rho'_0, L between lambda_max and its caps."""
    A, B = problem.plant.A, problem.plant.B
    n, m = B.shape
    gamma, mu_u = start.fixed[2], start.fixed[3]
    slack, caps = START_SLACK, _caps(start)
    L_high = min(math.sqrt(max(caps[0] - 1 + 2 * gamma * mu_u, 0.0)) / gamma, 2 * caps[1] / gamma - mu_u)
    P_start, t_start = (1 + slack) * start.P0, (1 + slack) ** 2 * start.t0
    L_start = start.L0 + slack * max(L_high - start.L0, 0.0)
    A_cl0 = A + B @ start.K0
    residual0 = -(A_cl0.T @ P_start + P_start @ A_cl0 + 2 * (1 - slack) * start.rate0 * P_start) / start.rate0
    return np.concatenate(
        [
            np.zeros(m * n),
            _tril(_factor(P_start - np.eye(n))),
            _tril(_factor(residual0)),
            _tril(_factor(t_start * np.eye(n) - P_start)),
            start.X0.flatten(order="F"),
            _tril(_factor(L_start * np.eye(m) - start.G0)),
            [math.log(t_start), math.log(1 - slack), L_start],
        ]
    )


def refine_gain(
    problem: FOProblem,
    K0: NDArray[np.float64],
    bound: ExponentialBound,
    *,
    max_iterations: int = MAX_ITERATIONS,
    max_seconds: float = MAX_SECONDS,
    scale: RadiusScale | None = None,
) -> NLPRefinement:
    """Minimise Theorem 1's r of the pre-fed problem over (K, P, rho') from (K0, ``bound``) (module notes).

    Parameters
    ----------
    problem
        The original problem (the pre-fed plant is (A + B K, B, Psi, d)).
    K0
        The start gain, A + B K0 Hurwitz.
    bound
        The exponential bound of A + B K0 (its P, if any, and its rate start the NLP).
    max_iterations, max_seconds
        IPOPT's caps (``max_iter``, ``max_wall_time``).
    scale
        :class:`~hfo_analysis.constants.RadiusScale` of ``problem`` when the caller has it.
    """
    import casadi as ca

    started = time.perf_counter()
    start = _start(problem, K0, bound, scale or RadiusScale.of(problem))
    x, f, g, count, r0 = _model(problem, start)
    options = {"print_level": 0, "sb": "yes", "max_iter": max_iterations, "max_wall_time": max_seconds}
    options |= {"tol": 1e-8, "acceptable_tol": 1e-4, "acceptable_iter": 5}
    solver = ca.nlpsol("refine", "ipopt", {"x": x, "f": f, "g": g}, {"print_time": False, "ipopt": options})
    x0 = _initial_point(problem, start)
    upper = np.concatenate([np.zeros(count), _caps(start)])
    lower = np.concatenate([np.zeros(count), [-np.inf, -np.inf]])
    low_x, high_x = np.full(x0.size, -np.inf), np.full(x0.size, np.inf)
    low_x[-3:-1] = (0.0, -RATE_RANGE)
    high_x[-3:-1] = (math.log(start.t0) + RATE_RANGE, RATE_RANGE)
    solution = solver(x0=x0, lbg=lower, ubg=upper, lbx=low_x, ubx=high_x)
    stats = solver.stats()
    values = np.asarray(solution["x"]).ravel()
    feasible = float(np.max(np.abs(np.asarray(solution["g"]).ravel()[:count]))) <= 1e-6
    m, n = K0.shape
    K_new = K0 + start.gain_scale * values[: m * n].reshape((m, n), order="F")
    return NLPRefinement(
        K=K_new if np.all(np.isfinite(K_new)) else None,
        r=float(solution["f"]) * r0,
        feasible=feasible,
        r_start=r0,
        rate=start.rate0 * math.exp(float(values[-2])),
        status=str(stats.get("return_status", "")),
        iterations=int(stats.get("iter_count", 0)),
        seconds=time.perf_counter() - started,
    )
