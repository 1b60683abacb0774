"""The worst case over the full perturbation matrices with the uniqueness of the fixed point imposed.

The reduced NLP of :mod:`hfo_analysis.worstcase` keeps only the vectors A_hat x, B_hat u and H_hat u,
which decide the fixed point but not its uniqueness: the gradient's matrix K = Qu + H^T Qy Psi T_p under the
``measured`` sampling (T_p = -(A + A_hat)^-1 (B + B_hat), the perturbed plant's gain), K = Qu + H^T Qy
(H + H_hat) under ``pre_jump`` and ``post_jump``, must keep sym K > 0, and the rank-one matrices rebuilt
from a reduced solution often break it where the worst case sits. This NLP (IPOPT through CasADi) works on
the matrices themselves (H_hat too, ||H_hat||_F <= h, with the pre/post-jump samplings):

    max ||T_p u - x_tilde||^2  s.t.  (A + A_hat) T_p + B + B_hat = 0, ||A_hat||_F <= a, ||B_hat||_F <= b,
    sym K - eps I = L L^T (L lower triangular: sym K >= eps I), u solves the VI (K u + c, U) by its KKT
    conditions (:func:`set_kkt`),

scaled (A_hat = a A_s, B_hat = b B_s, T_p = ||T|| T_s) and started from points with a unique fixed
point; its results are re-evaluated independently by the caller.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .errors import ProblemError
from .lti import steady_state
from .model import Sampling
from .problem import FOProblem
from .sets import Ball
from .variational import polytope_faces

__all__ = ["UniqueNLP", "set_kkt"]

#: sym K >= UNIQUENESS_MARGIN lambda_min(K0) I in the NLP (a margin, so its points stay well defined).
UNIQUENESS_MARGIN = 1e-6


#: Wall-time cap of one IPOPT solve (a safety cap: on the benchmark corpus a solve takes well under it; on a
#: 30-state cascade with cond(Qu + H^T Qy H) = 1e19 one took 11 s).
SOLVE_SECONDS = 2.0


def set_kkt(problem: FOProblem, u: ca.SX, g: ca.SX, relax: ca.SX) -> tuple[list, list[tuple[str, int]], ca.SX]:
    """The KKT conditions of the VI (g, U) at u: (constraints, their kinds, the multipliers).

    Polytope (a box is one): g + G^T lambda = 0, G u <= h, lambda >= 0, lambda^T (h - G u) <= relax;
    ball: g + mu (u - c) = 0, ||u - c|| <= R, mu >= 0, mu (R^2 - ||u - c||^2) <= relax.
    """
    m = u.shape[0]
    faces = polytope_faces(problem.input_set)
    if faces is not None:
        G, hU = faces
        multiplier = ca.SX.sym("lambda", G.shape[0])
        slack = hU - ca.mtimes(G, u)
        return (
            [g + ca.mtimes(G.T, multiplier), slack, ca.dot(multiplier, slack) - relax],
            [("eq", m), ("ge", G.shape[0]), ("le", 1)],
            multiplier,
        )
    ball = problem.input_set
    if not isinstance(ball, Ball):
        raise ProblemError(f"input_set: the worst case supports box, ball and polytope U, found {ball.kind!r}")
    multiplier = ca.SX.sym("mu", 1)
    gap = ball.radius**2 - ca.sumsqr(u - ball.center)
    return (
        [g + multiplier * (u - ball.center), gap, multiplier * gap - relax],
        [("eq", m), ("ge", 1), ("le", 1)],
        multiplier,
    )


def _limits(kinds: list[tuple[str, int]]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    big = 1e20
    lower = np.concatenate([np.zeros(k) if kind != "le" else -big * np.ones(k) for kind, k in kinds])
    upper = np.concatenate([np.zeros(k) if kind != "ge" else big * np.ones(k) for kind, k in kinds])
    return lower, upper


class UniqueNLP:
    """The full-matrix worst-case NLP with sym K >= eps I (module notes), built once; :meth:`solve` per start."""

    def __init__(
        self,
        problem: FOProblem,
        bounds: tuple[float, float, float],
        relaxation: float,
        sampling: Sampling = Sampling.MEASURED,
    ) -> None:
        plant, objective = problem.plant, problem.objective
        n, m, p = plant.n, plant.m, plant.p
        self.n, self.m, self.problem = n, m, problem
        self.measured = sampling is Sampling.MEASURED
        self.h_scale = bounds[2] or 1.0
        self.scales = (bounds[0] or 1.0, bounds[1] or 1.0, float(np.linalg.norm(steady_state(plant.A, plant.B))) or 1.0)
        A_s, B_s, T_s = ca.SX.sym("A_s", n, n), ca.SX.sym("B_s", n, m), ca.SX.sym("T_s", n, m)
        H_s = ca.SX.sym("H_s", 0 if self.measured else p, m)
        u, L, relax = ca.SX.sym("u", m), ca.SX.sym("L", m * (m + 1) // 2), ca.SX.sym("relax")
        Tp = self.scales[2] * T_s
        feed = problem.H.T @ objective.Qy
        if self.measured:
            K = objective.Qu + ca.mtimes(feed @ plant.Psi, Tp)
        else:
            K = objective.Qu + ca.mtimes(feed, problem.H + self.h_scale * H_s)
        self.margin = UNIQUENESS_MARGIN * float(np.linalg.eigvalsh(objective.Qu + feed @ problem.H)[0])
        lower = ca.SX.zeros(m, m)
        for index, (i, j) in enumerate(self._pairs()):
            lower[i, j] = L[index]
        cholesky = (K + K.T) / 2 - self.margin * np.eye(m) - ca.mtimes(lower, lower.T)
        set_constraints, set_kinds, multiplier = set_kkt(
            problem, u, ca.mtimes(K, u) + feed @ (plant.d - objective.yhat), relax
        )
        constraints = [
            ca.vec(ca.mtimes(plant.A + self.scales[0] * A_s, Tp) + plant.B + self.scales[1] * B_s),
            ca.sumsqr(A_s) - (1.0 if bounds[0] else 0.0),
            ca.sumsqr(B_s) - (1.0 if bounds[1] else 0.0),
            *([] if self.measured else [ca.sumsqr(H_s) - (1.0 if bounds[2] else 0.0)]),
            ca.vertcat(*[cholesky[i, j] for i, j in self._pairs()]),
            *set_constraints,
        ]
        norms = [("le", 1)] * (2 if self.measured else 3)
        kinds = [("eq", n * m), *norms, ("eq", len(self._pairs())), *set_kinds]
        self.lbg, self.ubg = _limits(kinds)
        self.k = multiplier.shape[0]
        variables = ca.vertcat(ca.vec(A_s), ca.vec(B_s), ca.vec(T_s), ca.vec(H_s), u, L, multiplier)
        self.lbx = np.full(variables.shape[0], -1e20)
        self.lbx[-self.k :] = 0.0
        scale_x = 1 + float(np.linalg.norm(problem.optimum.x))
        objective_value = -ca.sumsqr((ca.mtimes(Tp, u) - problem.optimum.x) / scale_x)
        options = {
            "ipopt.print_level": 0,
            "print_time": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": 300,
            "ipopt.max_wall_time": SOLVE_SECONDS,
            "ipopt.tol": 1e-9,
            "ipopt.mu_strategy": "adaptive",
        }
        nlp = {"x": variables, "p": relax, "f": objective_value, "g": ca.vertcat(*constraints)}
        self.solver = ca.nlpsol("worst_case_unique", "ipopt", nlp, options)
        self.relaxation = relaxation

    def _pairs(self) -> list[tuple[int, int]]:
        return [(i, j) for i in range(self.m) for j in range(i + 1)]

    def start(self, mats: tuple[NDArray[np.float64], ...], u: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The NLP point of (A_hat, B_hat, H_hat) with its fixed point u; None if sym K >= eps I fails there."""
        plant, objective = self.problem.plant, self.problem.objective
        A_hat, B_hat, H_hat = mats
        Tp = steady_state(plant.A + A_hat, plant.B + B_hat)
        feed = self.problem.H.T @ objective.Qy
        K = objective.Qu + feed @ (plant.Psi @ Tp if self.measured else self.problem.H + H_hat)
        try:
            lower = np.linalg.cholesky((K + K.T) / 2 - self.margin * np.eye(self.m))
        except np.linalg.LinAlgError:
            return None
        gradient = K @ u + feed @ (plant.d - objective.yhat)
        multiplier = self._multiplier(gradient, u)
        a, b, t = self.scales
        H_part = np.zeros(0) if self.measured else H_hat.ravel(order="F") / self.h_scale
        pieces = [A_hat.ravel(order="F") / a, B_hat.ravel(order="F") / b, Tp.ravel(order="F") / t, H_part, u]
        return np.concatenate([*pieces, [lower[i, j] for i, j in self._pairs()], multiplier])

    def _multiplier(self, gradient: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Least-squares multipliers of the active constraints (clipped at zero): a start, not a certificate."""
        faces = polytope_faces(self.problem.input_set)
        if faces is None:
            offset = u - self.problem.input_set.center
            scale = float(offset @ offset)
            return np.array([max(-float(gradient @ offset) / scale, 0.0) if scale > 0 else 0.0])
        G, hU = faces
        active = np.abs(G @ u - hU) <= 1e-8 * (1 + np.abs(hU))
        multiplier = np.zeros(G.shape[0])
        if np.any(active):
            multiplier[active] = np.maximum(np.linalg.lstsq(G[active].T, -gradient, rcond=None)[0], 0.0)
        return multiplier

    def solve(self, w0: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray | None] | None:
        """(A_hat, B_hat, H_hat or None under ``measured``) after the relaxed solve, and the tight one from there
        when the relaxed one did not converge (the caller re-evaluates the matrices exactly either way); None
        if not finite."""
        w = w0
        for relax in (self.relaxation, 0.0):
            w = np.asarray(
                self.solver(x0=w, p=relax, lbx=self.lbx, lbg=self.lbg, ubg=self.ubg)["x"], dtype=float
            ).ravel()
            if self.solver.stats()["success"]:
                break
        if not np.all(np.isfinite(w)):
            return None
        n, m, p = self.n, self.m, self.problem.plant.p
        a, b, _ = self.scales
        A_hat = a * w[: n * n].reshape((n, n), order="F")
        B_hat = b * w[n * n : n * n + n * m].reshape((n, m), order="F")
        start = n * n + 2 * n * m
        H_hat = None if self.measured else self.h_scale * w[start : start + p * m].reshape((p, m), order="F")
        return A_hat, B_hat, H_hat
