"""Input sets U: box, Euclidean ball and general polytope {u : G u <= h}.

Every set offers ``contains``, ``project`` (the Euclidean projection Pi_U of the paper's
Notation section), ``diameter`` (d_U of Theorem 1), ``bounding_box``, ``vertices`` where they
exist, and ``cvxpy_constraints`` for the optimisation problems built on U.

Box and ball project in closed form. A polytope projects through a quadratic program that cvxpy
compiles **once** (a DPP problem in the point to project); each call only updates the compiled
parameter data and re-solves Clarabel, then polishes the result on its active set.
"""

from __future__ import annotations

import itertools
import math
import operator
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import clarabel
import cvxpy as cp
import flint
import numpy as np
import scipy.sparse as sparse
from numpy.typing import NDArray
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

from .certify import as_fmpq_mat, float_down, sqrt_upper
from .errors import ProblemError, SolverError
from .serialise import to_json
from .validation import as_choice, as_matrix, as_scalar, as_vector

__all__ = ["InputSet", "Box", "Ball", "Polytope", "Diameter", "DiameterBracket", "input_set_from_dict"]

#: Polytopes of at most this dimension have their vertices enumerated.
MAX_VERTEX_DIMENSION = 6

#: Largest number of m-subsets of the faces for which the certified diameter enumerates vertices exactly.
EXACT_VERTEX_SUBSETS = 5000

#: Up to this many coordinates, :meth:`Box.contains_all` compares Python floats.
_SMALL = 64


@dataclass(frozen=True)
class Diameter:
    """The diameter d_U = max ||u1 - u2|| over U, and how it was obtained.

    Attributes
    ----------
    value
        The diameter, or an upper bound of it when ``exact`` is false.
    exact
        True when ``value`` is the diameter itself (closed form or maximum over vertices).
    method
        One sentence saying how ``value`` was computed.
    """

    value: float
    exact: bool
    method: str

    def __post_init__(self) -> None:
        if not np.isfinite(self.value):
            raise ProblemError(f"input_set: the diameter d_U is not finite ({self.method} gives {self.value})")


@dataclass(frozen=True)
class DiameterBracket:
    """lower <= d_U <= upper for a polytope, both verified in exact rational arithmetic.

    Attributes
    ----------
    lower
        The distance of two points of U (checked to lie in U exactly), rounded down.
    upper
        A rigorous upper bound of d_U, rounded up; equals ``lower`` up to rounding when every vertex
        was enumerated exactly.
    certified
        True when ``upper`` is verified (always, unless no dual certificate could be repaired).
    method
        One sentence saying how the bounds were obtained.
    """

    lower: float
    upper: float
    certified: bool
    method: str


class InputSet(ABC):
    """A non-empty, compact, convex input set U in R^m."""

    kind: str

    @property
    @abstractmethod
    def dim(self) -> int:
        """Dimension m of the input space."""

    @abstractmethod
    def contains(self, u: NDArray[np.float64], tol: float = 1e-9) -> bool:
        """Whether ``u`` lies in U up to the absolute tolerance ``tol``."""

    @abstractmethod
    def contains_all(self, points: NDArray[np.float64]) -> bool:
        """Whether every row of ``points`` lies in U exactly (no tolerance): Pi_U leaves each row unchanged."""

    @abstractmethod
    def project(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Euclidean projection Pi_U[v] = argmin_{u in U} ||v - u||."""

    @abstractmethod
    def diameter(self) -> Diameter:
        """The diameter d_U (Theorem 1)."""

    @abstractmethod
    def bounding_box(self) -> Box:
        """The smallest axis-aligned box containing U."""

    @abstractmethod
    def support(self, direction: NDArray[np.float64]) -> float:
        """The support function max direction^T u over U."""

    @abstractmethod
    def vertices(self) -> NDArray[np.float64]:
        """The vertices of U, one per row."""

    @abstractmethod
    def cvxpy_constraints(self, u: cp.Expression) -> list[cp.Constraint]:
        """Constraints stating ``u in U`` for a cvxpy expression ``u``."""

    def to_dict(self) -> dict[str, Any]:
        """The ``[input_set]`` table of the problem file describing this set (``kind`` first)."""
        return {"kind": self.kind} | to_json(self)


@dataclass(frozen=True, eq=False)
class Box(InputSet):
    """The box {u : lower <= u <= upper}."""

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    kind: str = field(default="box", init=False)

    def __post_init__(self) -> None:
        lower = as_vector(self.lower, "input_set.lower")
        upper = as_vector(self.upper, "input_set.upper", lower.size)
        if np.any(lower > upper):
            i = int(np.argmax(lower > upper))
            raise ProblemError(f"input_set: empty box, lower[{i}] = {lower[i]:g} > upper[{i}] = {upper[i]:g}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @property
    def dim(self) -> int:
        return self.lower.size

    def contains(self, u: NDArray[np.float64], tol: float = 1e-9) -> bool:
        u = np.asarray(u, dtype=float)
        return bool(np.all(u >= self.lower - tol) and np.all(u <= self.upper + tol))

    def contains_all(self, points: NDArray[np.float64]) -> bool:
        if points.size > _SMALL:
            return bool(np.all(points >= self.lower) and np.all(points <= self.upper))
        # A few points (the simulator's iterates of one input period): comparing Python floats
        # is several times faster than numpy's reductions on such tiny arrays.
        values, lower, upper, rows = points.ravel().tolist(), *self._bound_lists, points.shape[0]
        return all(map(operator.le, lower * rows, values)) and all(map(operator.le, values, upper * rows))

    @cached_property
    def _bound_lists(self) -> tuple[list[float], list[float]]:
        return self.lower.tolist(), self.upper.tolist()

    def project(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.minimum(np.maximum(v, self.lower), self.upper)

    def diameter(self) -> Diameter:
        return Diameter(float(np.linalg.norm(self.upper - self.lower)), True, "closed form ||upper - lower||")

    def bounding_box(self) -> Box:
        return self

    def support(self, direction: NDArray[np.float64]) -> float:
        return float(np.sum(np.maximum(direction * self.lower, direction * self.upper)))

    def vertices(self) -> NDArray[np.float64]:
        if self.dim > 16:
            raise ProblemError(f"input_set: a {self.dim}-dimensional box has too many vertices to list")
        corners = itertools.product(*zip(self.lower, self.upper, strict=True))
        return np.unique(np.array(list(corners), dtype=float), axis=0)

    def cvxpy_constraints(self, u: cp.Expression) -> list[cp.Constraint]:
        return [u >= self.lower, u <= self.upper]

    def as_polytope(self) -> Polytope:
        """The same set written as {u : G u <= h}."""
        eye = np.eye(self.dim)
        return Polytope(np.vstack([eye, -eye]), np.concatenate([self.upper, -self.lower]))


@dataclass(frozen=True, eq=False)
class Ball(InputSet):
    """The closed Euclidean ball {u : ||u - center|| <= radius}."""

    center: NDArray[np.float64]
    radius: float
    kind: str = field(default="ball", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_vector(self.center, "input_set.center"))
        radius = as_scalar(self.radius, "input_set.radius")
        if radius < 0:
            raise ProblemError(f"input_set.radius: expected a non-negative number, found {radius:g}")
        object.__setattr__(self, "radius", radius)

    @property
    def dim(self) -> int:
        return self.center.size

    def contains(self, u: NDArray[np.float64], tol: float = 1e-9) -> bool:
        return bool(np.linalg.norm(np.asarray(u, dtype=float) - self.center) <= self.radius + tol)

    def contains_all(self, points: NDArray[np.float64]) -> bool:
        return bool(np.all(np.linalg.norm(points - self.center, axis=-1) <= self.radius))

    def project(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        offset = np.asarray(v, dtype=float) - self.center
        distance = float(np.linalg.norm(offset))
        if distance <= self.radius:
            return np.array(v, dtype=float)
        return self.center + offset * (self.radius / distance)

    def diameter(self) -> Diameter:
        return Diameter(2.0 * self.radius, True, "closed form 2 * radius")

    def bounding_box(self) -> Box:
        return Box(self.center - self.radius, self.center + self.radius)

    def support(self, direction: NDArray[np.float64]) -> float:
        return float(direction @ self.center) + self.radius * float(np.linalg.norm(direction))

    def vertices(self) -> NDArray[np.float64]:
        if self.dim == 1:
            return np.array([[self.center[0] - self.radius], [self.center[0] + self.radius]])
        raise ProblemError("input_set: a ball of dimension >= 2 has no vertices")

    def cvxpy_constraints(self, u: cp.Expression) -> list[cp.Constraint]:
        return [cp.norm(u - self.center, 2) <= self.radius]


def _lp_extent(G: NDArray[np.float64], h: NDArray[np.float64], direction: NDArray[np.float64]) -> float:
    """max direction^T u over {G u <= h}; raises if the LP is unbounded or infeasible."""
    result = linprog(-direction, A_ub=G, b_ub=h, bounds=[(None, None)] * G.shape[1], method="highs")
    if result.status == 2:
        raise ProblemError("input_set: the polytope G u <= h is empty (the LP is infeasible)")
    if result.status == 3:
        raise ProblemError(f"input_set: the polytope G u <= h is unbounded in direction {direction.tolist()}")
    if result.status != 0:
        raise SolverError(f"input_set: LP for the polytope's extent failed: {result.message}")
    return float(-result.fun)


class _CompiledProjection:
    """Projection onto {G u <= h}, compiled once by cvxpy and re-solved by Clarabel.

    cvxpy canonicalises ``minimize ||u - p||^2 s.t. G u <= h`` with ``p`` a DPP parameter;
    the parameter enters the conic data affinely, so each call only recomputes ``b`` and calls
    Clarabel's data update. The Clarabel answer is then polished exactly on its active set.
    """

    def __init__(self, G: NDArray[np.float64], h: NDArray[np.float64]) -> None:
        self.G, self.h = G, h
        m = G.shape[1]
        self.point = cp.Parameter(m, name="point")
        self.variable = cp.Variable(m, name="u")
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(self.variable - self.point)), [G @ self.variable <= h])
        if not self.problem.is_dpp():
            raise SolverError("input_set: the projection QP is not DPP, so it cannot be compiled once")
        data, _, _ = self.problem.get_problem_data(cp.CLARABEL)
        program = data[cp.settings.PARAM_PROB]
        self._program = program

        def conic_data(value: NDArray[np.float64]):
            P, q, _, A, b = program.apply_parameters({self.point.id: value}, quad_obj=True)
            return P, q, A, b

        P, q, A, b0 = conic_data(np.zeros(m))
        columns = [conic_data(unit)[3] - b0 for unit in np.eye(m)]
        self._b0 = np.asarray(b0, dtype=float)
        self._b_of_point = np.column_stack(columns)
        probe = np.linspace(-1.0, 2.0, m)
        if not np.allclose(conic_data(probe)[3], self._b0 + self._b_of_point @ probe, atol=1e-12):
            raise SolverError("input_set: cvxpy's compiled projection data is not affine in the point")
        dims = program.cone_dims
        if dims.exp or dims.soc or dims.psd or dims.p3d:
            raise SolverError("input_set: unexpected cones in the compiled projection QP")
        self._cones = [clarabel.ZeroConeT(dims.zero), clarabel.NonnegativeConeT(dims.nonneg)]
        self._column = program.var_id_to_col[self.variable.id]
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False
        settings.tol_gap_abs = settings.tol_gap_rel = 1e-10
        settings.tol_feas = 1e-10
        # cvxpy's cone programs read A x + b in K; Clarabel's read A x + s = b with s in K.
        self._solver = clarabel.DefaultSolver(
            sparse.csc_matrix(sparse.triu(P)),
            np.asarray(q, dtype=float),
            sparse.csc_matrix(-A),
            self._b0.copy(),
            self._cones,
            settings,
        )

    def __call__(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        self._solver.update(b=self._b0 + self._b_of_point @ v)
        solution = self._solver.solve()
        if str(solution.status) in ("Solved", "AlmostSolved"):
            u = np.array(solution.x[self._column : self._column + self.G.shape[1]], dtype=float)
        else:  # far from U the objective's scale defeats the tolerances (a spurious "infeasible")
            u = self._scaled_solve(v, str(solution.status))
        return self._polish(v, u)

    def _scaled_solve(self, v: NDArray[np.float64], status: str) -> NDArray[np.float64]:
        """The projection QP with its objective divided by max(1, ||v||^2), built for this ``v`` (rare).

        Only far from U, where the compiled QP's tolerances reject the unscaled objective; the answer
        is then accurate to about 1e-8 of the distance ||v - u|| (the polish may not tighten it).
        """
        u = cp.Variable(self.G.shape[1])
        objective = cp.Minimize(cp.sum_squares(u - v) / max(1.0, float(v @ v)))
        problem = cp.Problem(objective, [self.G @ u <= self.h])
        try:
            problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as error:
            raise SolverError(f"input_set: projection QP not solved by Clarabel ({error})") from None
        if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or u.value is None:
            raise SolverError(
                f"input_set: projection QP not solved by Clarabel (status {status}, then {problem.status} "
                "with the objective scaled)"
            )
        return np.asarray(u.value, dtype=float)

    def _polish(self, v: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        """The exact KKT point on the near-active set of ``u``; ``u`` itself if none is found.

        Starting from the constraints that ``u`` nearly meets, solve the equality-constrained
        projection, drop the constraint with the most negative multiplier until all are
        non-negative, and accept the point only if it passes the whole KKT test (feasible,
        multipliers >= 0, active constraints tight), which makes it the projection itself.
        The wide start tolerance covers interior-point answers to degenerate problems (a point
        on the boundary, a zero multiplier), which are only accurate to about 1e-6.
        """
        scale = 1.0 + np.abs(self.h)
        active = np.flatnonzero(self.G @ u >= self.h - 1e-5 * scale)
        while active.size:
            G_a, h_a = self.G[active], self.h[active]
            multipliers, *_ = np.linalg.lstsq(G_a @ G_a.T, G_a @ v - h_a, rcond=None)
            if np.any(multipliers < -1e-12):
                active = np.delete(active, np.argmin(multipliers))
                continue
            polished = v - G_a.T @ multipliers
            feasible = np.all(self.G @ polished <= self.h + 1e-12 * scale)
            tight = np.all(np.abs(G_a @ polished - h_a) <= 1e-10 * scale[active])
            return polished if feasible and tight else u
        return u


# -- the certified diameter of a polytope ------------------------------------------------------------

_Exact = list[flint.fmpq]


def _exact_rows(matrix: NDArray[np.float64]) -> list[_Exact]:
    exact = as_fmpq_mat(matrix)
    return [[exact[i, j] for j in range(exact.ncols())] for i in range(exact.nrows())]


def _exact_dot(a: _Exact, b: _Exact) -> flint.fmpq:
    return sum((x * y for x, y in zip(a, b, strict=True)), flint.fmpq(0))


def _squared_distance(a: _Exact, b: _Exact) -> flint.fmpq:
    return sum(((x - y) ** 2 for x, y in zip(a, b, strict=True)), flint.fmpq(0))


def _sqrt_lower(value: flint.fmpq) -> float:
    """A float <= sqrt(value) (math.sqrt rounds correctly, one step down covers it)."""
    return max(0.0, math.nextafter(math.sqrt(float_down(value)), 0.0))


class _ExactFaces:
    """{G u <= h} with its rows as exact rationals (binary floats are rationals)."""

    def __init__(self, G: NDArray[np.float64], h: NDArray[np.float64]) -> None:
        self.G, self.h = G, h
        self.rows = _exact_rows(G)
        self.rhs = [row[0] for row in _exact_rows(h[:, None])]

    def contains(self, u: _Exact) -> bool:
        return all(_exact_dot(row, u) <= bound for row, bound in zip(self.rows, self.rhs, strict=True))

    def basic_solution(self, subset: tuple[int, ...] | list[int]) -> _Exact | None:
        """The exact solution of G_S u = h_S (None if G_S is singular)."""
        system = flint.fmpq_mat([self.rows[i] for i in subset])
        try:
            solution = system.solve(flint.fmpq_mat([[self.rhs[i]] for i in subset]))
        except ZeroDivisionError:
            return None
        return [solution[i, 0] for i in range(solution.nrows())]

    def vertices(self) -> list[_Exact] | None:
        """Every vertex in exact rationals: the feasible basic solutions of the m-subsets of faces
        (a bounded polytope's vertices are exactly these); None above :data:`EXACT_VERTEX_SUBSETS`.

        A float solve discards a subset only when it is well conditioned (cond < 1e6, so its float
        error is below 1e-9 ||u||) and violates a face by far more than that error.
        """
        k, m = self.G.shape
        if math.comb(k, m) > EXACT_VERTEX_SUBSETS:
            return None
        row_norms = np.linalg.norm(self.G, axis=1)
        found: dict[tuple[flint.fmpq, ...], _Exact] = {}
        for subset in itertools.combinations(range(k), m):
            G_s = self.G[list(subset)]
            if np.linalg.cond(G_s) < 1e6:
                u = np.linalg.solve(G_s, self.h[list(subset)])
                margin = 1e-6 * (np.abs(self.h) + row_norms * float(np.linalg.norm(u)))
                if np.any(self.G @ u > self.h + margin):
                    continue
            vertex = self.basic_solution(subset)
            if vertex is not None and self.contains(vertex):
                found.setdefault(tuple(vertex), vertex)
        return list(found.values())

    def support_upper(
        self, direction: NDArray[np.float64], exact_direction: _Exact
    ) -> tuple[flint.fmpq | None, _Exact | None]:
        """(upper bound of max d^T u over U with an exact dual certificate, an exact point of U near the max).

        LP duality: any y >= 0 with G^T y = d exactly gives d^T u = y^T G u <= y^T h on U. The LP's
        duals name the rows; y is re-solved exactly on them (on its support alone when that spans d,
        else on a basis of m rows) and accepted only if non-negative. The point is the exact basic
        solution of the LP's active rows when it lies in U. Either may be None.
        """
        m = self.G.shape[1]
        result = linprog(-direction, A_ub=self.G, b_ub=self.h, bounds=[(None, None)] * m, method="highs")
        if result.status != 0:
            raise SolverError(f"input_set: LP for the polytope's support function failed: {result.message}")
        duals = -np.asarray(result.ineqlin.marginals, dtype=float)
        slack = self.h - self.G @ result.x
        order = sorted(range(self.G.shape[0]), key=lambda i: (-duals[i], slack[i]))
        support = [i for i in order if duals[i] > 1e-12 * max(1.0, float(duals.max()))]
        basis: list[int] = []
        for i in order:
            if np.linalg.matrix_rank(self.G[basis + [i]]) == len(basis) + 1:
                basis.append(i)
            if len(basis) == m:
                break
        upper = None
        for rows in (support, basis):
            y = self._exact_dual(rows, exact_direction)
            if y is not None:
                upper = sum((yi * self.rhs[i] for yi, i in zip(y, rows, strict=True)), flint.fmpq(0))
                break
        point = self.basic_solution(basis) if len(basis) == m else None
        return upper, point if point is not None and self.contains(point) else None

    def _exact_dual(self, rows: list[int], direction: _Exact) -> list[flint.fmpq] | None:
        """y >= 0 with sum_i y_i G_i = d exactly over ``rows`` (normal equations), or None."""
        if not rows:
            return None
        G_s = flint.fmpq_mat([self.rows[i] for i in rows])
        try:
            y = (G_s * G_s.transpose()).solve(G_s * flint.fmpq_mat([[v] for v in direction]))
        except ZeroDivisionError:
            return None
        values = [y[i, 0] for i in range(len(rows))]
        combined = G_s.transpose() * y
        if any(v < 0 for v in values) or [combined[j, 0] for j in range(len(direction))] != list(direction):
            return None
        return values


def _householder_rows(direction: NDArray[np.float64]) -> list[_Exact]:
    """The rows of the exactly orthogonal I - 2 v v^T / v^T v (v = e_1 - d / ||d||, rounded to rationals),
    whose first row is close to d / ||d||."""
    m = direction.size
    v = np.eye(m)[0] - direction / np.linalg.norm(direction)
    if np.linalg.norm(v) < 1e-8:
        return _exact_rows(np.eye(m))
    exact = _exact_rows(v[None, :])[0]
    norm2 = _exact_dot(exact, exact)
    return [[(1 if i == j else 0) - 2 * exact[i] * exact[j] / norm2 for j in range(m)] for i in range(m)]


def _width_bound(faces: _ExactFaces, basis: list[_Exact]) -> tuple[flint.fmpq | None, list[_Exact]]:
    """(sum_j w_j^2 with w_j a certified width of U along the orthonormal row q_j, the exact points found).

    ||u1 - u2||^2 = sum_j (q_j^T (u1 - u2))^2 <= sum_j w_j^2 for an exactly orthogonal basis."""
    total, points = flint.fmpq(0), []
    for row in basis:
        floats = np.array([float(x) for x in row])
        high, top = faces.support_upper(floats, row)
        low, bottom = faces.support_upper(-floats, [-x for x in row])
        points += [p for p in (top, bottom) if p is not None]
        if high is None or low is None:
            return None, points
        total += (high + low) ** 2
    return total, points


def _diameter_of_points(points: list[_Exact]) -> tuple[flint.fmpq, tuple[_Exact, _Exact] | None]:
    """The largest exact squared distance between the points (float screening, exact on the candidates)."""
    if len(points) < 2:
        return flint.fmpq(0), None
    floats = np.array([[float(x) for x in p] for p in points])
    gaps = np.sum((floats[:, None, :] - floats[None, :, :]) ** 2, axis=-1)
    margin = 1e-9 * (1.0 + 4.0 * float(np.max(np.sum(floats**2, axis=1))))
    best, pair = flint.fmpq(0), None
    for i, j in zip(*np.nonzero(gaps >= gaps.max() - margin), strict=True):
        if i < j:
            value = _squared_distance(points[i], points[j])
            if value > best:
                best, pair = value, (points[i], points[j])
    return best, pair


def _exact_near(faces: _ExactFaces, point: NDArray[np.float64]) -> _Exact | None:
    """The exact vertex whose active rows are those the float ``point`` nearly meets, if it lies in U."""
    slack = faces.h - faces.G @ point
    order = np.argsort(slack)
    basis: list[int] = []
    for i in order[slack[order] <= 1e-7 * (1.0 + np.abs(faces.h[order]))]:
        if np.linalg.matrix_rank(faces.G[basis + [int(i)]]) == len(basis) + 1:
            basis.append(int(i))
    if len(basis) < faces.G.shape[1]:
        return None
    vertex = faces.basic_solution(basis)
    return vertex if vertex is not None and faces.contains(vertex) else None


def certified_polytope_diameter(
    G: NDArray[np.float64], h: NDArray[np.float64], float_vertices: NDArray[np.float64] | None = None
) -> DiameterBracket:
    """A certified bracket lower <= d_U <= upper of the polytope {G u <= h} (non-empty, bounded).

    With at most :data:`EXACT_VERTEX_SUBSETS` m-subsets of faces, every vertex is enumerated in
    exact rationals and d_U (the largest vertex distance) is exact. Otherwise d_U^2 <= sum_j w_j^2
    over an exactly orthogonal basis, each width w_j from two LPs with exact dual certificates
    (:meth:`_ExactFaces.support_upper`), in the coordinate basis and in a Householder basis aligned
    with the longest pair found, whichever is smaller; the lower bound is the largest distance
    between the exact LP vertices and the exact vertices behind ``float_vertices`` (floating-point
    vertices, e.g. from a half-space intersection: only candidates, each checked exactly).
    """
    faces = _ExactFaces(np.asarray(G, dtype=float), np.asarray(h, dtype=float))
    vertices = faces.vertices()
    if vertices is not None:
        squared, _ = _diameter_of_points(vertices)
        return DiameterBracket(
            _sqrt_lower(squared),
            sqrt_upper(squared),
            True,
            f"exact: the largest distance between the {len(vertices)} vertices, enumerated in exact rationals",
        )
    m = faces.G.shape[1]
    axis, points = _width_bound(faces, _exact_rows(np.eye(m)))
    near = [] if float_vertices is None else [_exact_near(faces, v) for v in float_vertices]
    points += [v for v in near if v is not None]
    squared, pair = _diameter_of_points(points)
    candidates = [] if axis is None else [(axis, "coordinate axes")]
    if pair is not None:
        direction = np.array([float(x - y) for x, y in zip(*pair, strict=True)])
        aligned, more = _width_bound(faces, _householder_rows(direction))
        if aligned is not None:
            candidates.append((aligned, "a Householder basis along the longest pair found"))
        squared, _ = _diameter_of_points(points + more)
    lower = _sqrt_lower(squared)
    if not candidates:
        return DiameterBracket(lower, math.inf, False, "not certified: no LP dual certificate could be made exact")
    bound, basis = min(candidates, key=lambda item: item[0])
    return DiameterBracket(
        lower,
        sqrt_upper(bound),
        True,
        f"upper: sqrt of the sum of squared widths along {basis}, each width from LPs with dual certificates "
        "checked in exact rationals; lower: the largest distance between LP vertices checked to lie in U exactly",
    )


@dataclass(frozen=True, eq=False)
class Polytope(InputSet):
    """The polytope {u : G u <= h}; must be non-empty and bounded (checked by LPs)."""

    G: NDArray[np.float64]
    h: NDArray[np.float64]
    kind: str = field(default="polytope", init=False)

    def __post_init__(self) -> None:
        G = as_matrix(self.G, "input_set.G")
        h = as_vector(self.h, "input_set.h", G.shape[0])
        norms = np.linalg.norm(G, axis=1)
        if np.any(norms == 0):
            i = int(np.argmin(norms))
            raise ProblemError(f"input_set.G: row {i} is zero (a constraint 0 <= h[{i}] carries no information)")
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "h", h)
        self.bounding_box()  # its LPs raise now if the polytope is empty or unbounded

    @property
    def dim(self) -> int:
        return self.G.shape[1]

    @cached_property
    def _extents(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        eye = np.eye(self.dim)
        upper = np.array([self.support(e) for e in eye])
        lower = np.array([-self.support(-e) for e in eye])
        return lower, upper

    @cached_property
    def _projection(self) -> _CompiledProjection:
        return _CompiledProjection(self.G, self.h)

    def contains(self, u: NDArray[np.float64], tol: float = 1e-9) -> bool:
        return bool(np.all(self.G @ np.asarray(u, dtype=float) <= self.h + tol))

    def contains_all(self, points: NDArray[np.float64]) -> bool:
        return bool(np.all(points @ self.G.T <= self.h))

    def project(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        v = np.asarray(v, dtype=float)
        if np.all(self.G @ v <= self.h):
            return v.copy()
        return self._projection(v)

    def bounding_box(self) -> Box:
        lower, upper = self._extents
        return Box(lower, upper)

    def support(self, direction: NDArray[np.float64]) -> float:
        return _lp_extent(self.G, self.h, np.asarray(direction, dtype=float))

    @cached_property
    def _chebyshev(self) -> tuple[NDArray[np.float64], float]:
        norms = np.linalg.norm(self.G, axis=1)
        cost = np.zeros(self.dim + 1)
        cost[-1] = -1.0
        result = linprog(
            cost,
            A_ub=np.column_stack([self.G, norms]),
            b_ub=self.h,
            bounds=[(None, None)] * self.dim + [(0, None)],
            method="highs",
        )
        if result.status != 0:
            raise SolverError(f"input_set: Chebyshev-centre LP failed: {result.message}")
        return result.x[:-1], float(result.x[-1])

    def chebyshev_radius(self) -> float:
        """Radius of the largest ball inside the polytope (0 when it is not full-dimensional)."""
        return self._chebyshev[1]

    def vertices(self) -> NDArray[np.float64]:
        if self.dim == 1:
            lower, upper = self._extents
            return np.unique(np.array([[lower[0]], [upper[0]]]), axis=0)
        if self.dim > MAX_VERTEX_DIMENSION:
            raise ProblemError(
                f"input_set: vertex enumeration is limited to dimension {MAX_VERTEX_DIMENSION}, found {self.dim}"
            )
        center, radius = self._chebyshev
        if radius <= 1e-9:
            raise ProblemError("input_set: the polytope is not full-dimensional; its vertices are not enumerated")
        halfspaces = np.column_stack([self.G, -self.h])
        points = HalfspaceIntersection(halfspaces, center).intersections
        return np.unique(np.round(points, 12), axis=0)

    def exact_vertices(self) -> list[list[flint.fmpq]] | None:
        """Every vertex in exact rationals (the feasible basic solutions of the m-subsets of faces), or None
        above :data:`EXACT_VERTEX_SUBSETS` subsets."""
        return _ExactFaces(self.G, self.h).vertices()

    def certified_diameter(self) -> DiameterBracket:
        """lower <= d_U <= upper verified in exact rationals (:func:`certified_polytope_diameter`)."""
        return self._certified_diameter

    @cached_property
    def _certified_diameter(self) -> DiameterBracket:
        try:
            floats = self.vertices()
        except ProblemError:
            floats = None
        return certified_polytope_diameter(self.G, self.h, floats)

    def diameter(self) -> Diameter:
        try:
            vertices = self.vertices()
        except ProblemError:
            box = self.bounding_box().diameter().value
            return Diameter(box, False, "upper bound: diameter of the bounding box (vertices not enumerated)")
        gaps = vertices[:, None, :] - vertices[None, :, :]
        return Diameter(float(np.max(np.linalg.norm(gaps, axis=-1))), True, "maximum distance between vertices")

    def cvxpy_constraints(self, u: cp.Expression) -> list[cp.Constraint]:
        return [self.G @ u <= self.h]


def input_set_from_dict(table: dict[str, Any], dim: int | None = None) -> InputSet:
    """Build the input set described by an ``[input_set]`` table of a problem file.

    Parameters
    ----------
    table
        The ``[input_set]`` table.
    dim
        The expected dimension m (the number of inputs), checked before the set is built, so that
        a shape mismatch is reported as one (not as, say, an unbounded polytope).
    """
    table = dict(table)
    kind = table.pop("kind", None)
    expected = {"box": {"lower", "upper"}, "ball": {"center", "radius"}, "polytope": {"G", "h"}}
    kind = as_choice(kind, tuple(expected), "input_set.kind")
    missing = expected[kind] - table.keys()
    if missing:
        raise ProblemError(f"input_set: a {kind} needs the key {sorted(missing)[0]!r}")
    unknown = table.keys() - expected[kind]
    if unknown:
        raise ProblemError(f"input_set: unknown key {sorted(unknown)[0]!r} for kind {kind!r}")
    sizes = {"box": ("lower", as_vector, 0), "ball": ("center", as_vector, 0), "polytope": ("G", as_matrix, 1)}
    key, convert, axis = sizes[kind]
    found = np.shape(convert(table[key], f"input_set.{key}"))[axis]
    if dim is not None and found != dim:
        raise ProblemError(f"input_set: expected dimension {dim} (inputs) instead of {found} (from input_set.{key})")
    if kind == "box":
        return Box(table["lower"], table["upper"])
    if kind == "ball":
        return Ball(table["center"], table["radius"])
    return Polytope(table["G"], table["h"])
