"""The pre/post-jump branch-and-bound over cells of u (hfo_analysis.worstcase_jump) against fixed points realised
by sampled perturbations, computed here without the toolkit's VI solver."""

from __future__ import annotations

import itertools

import cvxpy as cp
import numpy as np
import pytest
from conftest import polyhedral_vi

from hfo_analysis import Ball, FOProblem
from hfo_analysis.variational import polytope_faces
from hfo_analysis.worstcase_jump import JumpBranchAndBound

#: (seed of conftest's random problem, U): three inputs each, two sensors (p < m) for seeds 10 and 5.
CASES = [(4, "box"), (10, "box"), (5, "ball"), (13, "polytope")]


class _CvxpyCellProgram:
    """The cell's program of :mod:`hfo_analysis.worstcase_jump` written out in cvxpy (a second formulation, solved
    through cvxpy's own reduction to Clarabel): :meth:`t` is its optimum."""

    def __init__(self, problem: FOProblem, h: float, Q: np.ndarray) -> None:
        H, Qu, Qy = problem.H, problem.objective.Qu, problem.objective.Qy
        F = H.T @ Qy
        K0 = Qu + F @ H
        m, p = F.shape
        eigenvalues = np.linalg.eigvalsh((K0 + K0.T) / 2)
        D = (Q * eigenvalues**-0.5) @ Q.T
        self.problem, self.Q, self.K0, self.D, self.h = problem, Q, K0, D, h
        self.c = F @ (problem.plant.d - problem.objective.yhat)
        self.half = cp.Parameter(m, nonneg=True)
        self.u_c = cp.Parameter(m)
        faces = polytope_faces(problem.input_set)
        self.mask = cp.Parameter(1 if faces is None else faces[0].shape[0], nonneg=True)
        self.t = cp.Variable(nonneg=True)
        Y, V, tau, zeta = cp.Variable((p, m)), cp.Variable((p, m)), cp.Variable(m), cp.Variable(m)
        u = self.u_c + Q @ cp.multiply(self.half, zeta)
        bilinear = h * F @ (Y @ self.u_c + V @ self.half)
        columns = Y @ Q
        constraints = [
            cp.abs(zeta) <= 1,
            *(cp.norm(columns[:, i] + V[:, i]) + cp.norm(columns[:, i] - V[:, i]) <= 2 * tau[i] for i in range(m)),
            cp.norm(tau) <= 1 + self.t,
            h * D @ (F @ Y + (F @ Y).T) @ D / 2 + (1 + self.t) * np.eye(m) >> 0,
        ]
        if self._ball:
            ball = problem.input_set
            mu, w = cp.Variable(nonneg=True), cp.Variable(m)
            normal = self.mask[0] * (mu * (self.u_c - ball.center) + Q @ cp.multiply(self.half, w))
            constraints += [cp.abs(w) <= mu, cp.norm(u - ball.center) <= ball.radius * (1 + self.t)]
        else:
            G, h_U = polytope_faces(problem.input_set)
            multipliers = cp.Variable(G.shape[0], nonneg=True)
            normal = G.T @ cp.multiply(self.mask, multipliers)
            constraints.append(G @ u <= h_U + self.t * (1 + np.abs(h_U)))
        self.residual_scale = cp.Parameter(pos=True)
        residual = D @ (K0 @ u + self.c + bilinear + normal) / self.residual_scale
        constraints.append(cp.norm(residual) <= self.t)
        self.program = cp.Problem(cp.Minimize(self.t), constraints)

    @property
    def _ball(self) -> bool:
        return isinstance(self.problem.input_set, Ball)

    def value(self, center: np.ndarray, half: np.ndarray, scale: float) -> float:
        """The optimal t of the cell xi_c +- half, the residual divided by ``scale``."""
        u_c = self.Q @ center
        self.half.value, self.u_c.value, self.residual_scale.value = half, u_c, scale
        if self._ball:
            reaches = np.linalg.norm(u_c - self.problem.input_set.center) + np.linalg.norm(half)
            self.mask.value = np.array([float(reaches >= self.problem.input_set.radius)])
        else:
            G, h_U = polytope_faces(self.problem.input_set)
            self.mask.value = (h_U - G @ u_c - np.abs(G @ self.Q) @ half <= 0).astype(float)
        self.program.solve(solver=cp.CLARABEL)
        return float(self.t.value)


def _ball_vi(K: np.ndarray, c: np.ndarray, ball: Ball) -> np.ndarray:
    """The solution of VI(K u + c, {||u - u0|| <= R}), sym K > 0: -K^-1 c inside, else u0 - (K + mu I)^-1 (K u0 + c)
    at the root of ||(K + mu I)^-1 (K u0 + c)|| = R, by bisection on a bracket grown geometrically."""
    inside = -np.linalg.solve(K, c)
    if np.linalg.norm(inside - ball.center) <= ball.radius:
        return inside
    rhs = K @ ball.center + c

    def step(mu: float) -> np.ndarray:
        return np.linalg.solve(K + mu * np.eye(c.shape[0]), rhs)

    low, high = 0.0, 1.0
    while np.linalg.norm(step(high)) > ball.radius:
        low, high = high, 2 * high
    for _ in range(100):
        middle = (low + high) / 2
        low, high = (middle, high) if np.linalg.norm(step(middle)) > ball.radius else (low, middle)
    return ball.center - step(high)


def _realised(problem: FOProblem, h: float, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(H_hat, its fixed point u) for sampled H_hat with ||H_hat||_F <= h (uniform radius, on the sphere at a
    quarter of them) and sym K > 0, K = Qu + H^T Qy (H + H_hat)."""
    H, Qu, Qy = problem.H, problem.objective.Qu, problem.objective.Qy
    c = H.T @ Qy @ (problem.plant.d - problem.objective.yhat)
    rng = np.random.default_rng(seed)
    found = []
    for k in range(count):
        H_hat = rng.standard_normal(H.shape)
        H_hat *= h * (1.0 if k % 4 == 0 else rng.random()) / np.linalg.norm(H_hat)
        K = Qu + H.T @ Qy @ (H + H_hat)
        if np.linalg.eigvalsh((K + K.T) / 2)[0] <= 1e-9:
            continue
        if isinstance(problem.input_set, Ball):
            u = _ball_vi(K, c, problem.input_set)
        else:
            u = polyhedral_vi(K, c, *polytope_faces(problem.input_set))
        if u is not None:
            found.append((H_hat, u))
    return found


def _bounds(problem: FOProblem, scale: float) -> tuple[float, float, float]:
    """a = 0.3 sigma_min(A), b = 0.1 ||B||_F and h = ``scale`` lambda_min(K0) / ||H^T Qy||."""
    plant, objective, H = problem.plant, problem.objective, problem.H
    K0 = objective.Qu + H.T @ objective.Qy @ H
    a = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1])
    h = scale * float(np.linalg.eigvalsh(K0)[0]) / float(np.linalg.norm(H.T @ objective.Qy, 2))
    return a, 0.1 * float(np.linalg.norm(plant.B)), h


@pytest.mark.parametrize(("seed", "kind"), CASES)
def test_cells_holding_a_realised_fixed_point_are_kept(make_random_problem, seed: int, kind: str) -> None:
    """Every cell (large, small and tiny, the point off-centre) around the fixed point of a sampled H_hat with
    sym K > 0 passes the cell's semidefinite test, while some cells of U do not (the test prunes)."""
    problem = make_random_problem(seed, kind)
    a, b, h = _bounds(problem, 10.0)
    search = JumpBranchAndBound(problem, a, b, h)
    program, Q = search.program, search.Q
    rng = np.random.default_rng(seed)
    realised = _realised(problem, h, 300, seed)
    assert len(realised) > 50
    for _, u in realised[:60]:
        for size in (0.5, 0.05, 1e-4):
            half = size * rng.uniform(0.2, 1.0, u.shape[0])
            center = Q.T @ u + half * rng.uniform(-1.0, 1.0, u.shape[0])
            assert not program.empty(center, half)
    root = search.heap[0]
    pruned = 0
    for _ in range(100):
        half = root[3] * rng.uniform(0.02, 0.1, u.shape[0])
        pruned += program.empty(root[2] + root[3] * rng.uniform(-1.0, 1.0, u.shape[0]), half)
    assert pruned > 10


@pytest.mark.parametrize(("seed", "kind"), CASES)
def test_bound_is_above_the_errors_of_realised_fixed_points(make_random_problem, seed: int, kind: str) -> None:
    """After 300 cells the bound lies above the error of every sampled H_hat with sym K > 0 (B_hat on its bound
    along A's weakest left singular vector, A_hat zero or rank one on its bound along the weakest pair, both
    signs), with delta_H 30 times the uniqueness scale, where sym K > 0 binds."""
    problem = make_random_problem(seed, kind)
    a, b, h = _bounds(problem, 30.0)
    A, B = problem.plant.A, problem.plant.B
    left, _, right = np.linalg.svd(A)
    sampled = 0.0
    for _, u in _realised(problem, h, 400, seed + 1):
        for sign, A_hat in itertools.product((1.0, -1.0), (0.0, a, -a)):
            B_hat = sign * b * np.outer(left[:, -1], u / max(np.linalg.norm(u), 1e-300))
            x = -np.linalg.solve(A + A_hat * np.outer(left[:, -1], right[-1]), (B + B_hat) @ u)
            sampled = max(sampled, float(np.linalg.norm(x - problem.optimum.x)))
    bound = JumpBranchAndBound(problem, a, b, h).run(0.0, 300).value
    assert 0 < sampled <= bound


@pytest.mark.filterwarnings("ignore:You are solving a parameterized problem that is not DPP")
@pytest.mark.parametrize(("seed", "kind"), CASES)
def test_cell_program_against_its_cvxpy_formulation(make_random_problem, seed: int, kind: str) -> None:
    """The cell program's optimum t (Clarabel's form, written by hand) equals that of the same program written in
    cvxpy, on cells of every size across U, with the residual scaled alike."""
    problem = make_random_problem(seed, kind)
    _, _, h = _bounds(problem, 10.0)
    search = JumpBranchAndBound(problem, *_bounds(problem, 10.0))
    program, root = search.program, search.heap[0]
    reference = _CvxpyCellProgram(problem, h, search.Q)
    rng = np.random.default_rng(seed)
    for _ in range(40):
        half = root[3] * 10.0 ** rng.uniform(-3, 0, root[3].shape[0])
        center = root[2] + (root[3] - half) * rng.uniform(-1.0, 1.0, half.shape[0])
        program.empty(center, half)
        assert program.t == pytest.approx(reference.value(center, half, program.scale(center, half)), abs=1e-6)


def test_search_left_to_converge_stops_at_its_resolution_above_the_sampled_errors(make_random_problem) -> None:
    """Without a target the search halves the cells around the maximiser until they are resolved (it stops
    before its budget), and its bound ends above every sampled error (as in the test above) and within 5 % of
    the largest: halved on to widths of 1e-200, rounding dropped the cell holding the maximiser and the bound
    fell to 0 on a 14-state plant."""
    problem = make_random_problem(4, "box")
    a, b, h = _bounds(problem, 30.0)
    A, B = problem.plant.A, problem.plant.B
    left, _, right = np.linalg.svd(A)
    sampled = 0.0
    for _, u in _realised(problem, h, 400, 5):
        for sign, A_hat in itertools.product((1.0, -1.0), (a, -a)):
            B_hat = sign * b * np.outer(left[:, -1], u / max(np.linalg.norm(u), 1e-300))
            x = -np.linalg.solve(A + A_hat * np.outer(left[:, -1], right[-1]), (B + B_hat) @ u)
            sampled = max(sampled, float(np.linalg.norm(x - problem.optimum.x)))
    result = JumpBranchAndBound(problem, a, b, h).run(0.0, 20000)
    assert result.cells < 20000
    assert sampled <= result.value <= 1.05 * sampled
