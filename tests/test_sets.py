"""Input sets: projections, diameters, bounding boxes and vertices against brute force."""

from __future__ import annotations

import itertools

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from reference_simulator import polytope_projection
from scipy.optimize import minimize

from hfo_analysis import Ball, Box, Polytope, ProblemError
from hfo_analysis.sets import input_set_from_dict

#: A triangle, a pentagon-like 2-D polytope and a 3-D polytope with a degenerate apex.
TRIANGLE = Polytope([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]], [0.0, 0.0, 1.0])
PENTAGON = Polytope([[1.0, 0.2], [-0.3, 1.0], [-1.0, -0.1], [0.2, -1.0], [0.7, 0.7]], [1.0, 1.2, 0.8, 0.9, 1.1])
PYRAMID = Polytope(
    [[0.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, -1.0, 1.0]],
    [0.0, 1.0, 1.0, 1.0, 1.0],
)
POLYTOPES = {"triangle": TRIANGLE, "pentagon": PENTAGON, "pyramid": PYRAMID}

finite = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)


def brute_force_vertices(G: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Vertices of {G u <= h}: every feasible solution of m linearly independent active rows."""
    m = G.shape[1]
    points = []
    for rows in itertools.combinations(range(G.shape[0]), m):
        G_s = G[list(rows)]
        if abs(np.linalg.det(G_s)) < 1e-12:
            continue
        u = np.linalg.solve(G_s, h[list(rows)])
        if np.all(G @ u <= h + 1e-9):
            points.append(u)
    points = np.array(points)
    _, first = np.unique(np.round(points, 9), axis=0, return_index=True)
    return points[np.sort(first)]


def max_pairwise_distance(points: np.ndarray) -> float:
    """max ||p_i - p_j|| over all pairs of rows."""
    return max(float(np.linalg.norm(a - b)) for a, b in itertools.combinations(points, 2))


def numerical_projection(v: np.ndarray, constraints: list[dict], x0: np.ndarray) -> np.ndarray:
    """argmin ||u - v||^2 under ``constraints`` by SLSQP (a brute-force numerical optimiser)."""
    result = minimize(
        lambda u: float((u - v) @ (u - v)),
        x0,
        jac=lambda u: 2 * (u - v),
        constraints=constraints,
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 500},
    )
    return result.x


# -- box --------------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(arrays(float, 3, elements=finite))
def test_box_projection_against_slsqp_and_kkt_enumeration(v):
    box = Box([-1.0, 0.0, 2.0], [1.0, 0.5, 4.0])
    projected = box.project(v)
    bounds = [{"type": "ineq", "fun": lambda u: u - box.lower}, {"type": "ineq", "fun": lambda u: box.upper - u}]
    # SLSQP stops on a relative change of ||u - v||^2, so its error grows with ||v||
    slsqp_tolerance = 1e-6 * max(1.0, float(np.linalg.norm(v)))
    reference = numerical_projection(v, bounds, np.zeros(3) + [0, 0.2, 3])
    np.testing.assert_allclose(projected, reference, atol=slsqp_tolerance)
    polytope = box.as_polytope()
    np.testing.assert_allclose(projected, polytope_projection(polytope.G, polytope.h)(v), atol=1e-12)


def test_box_basic_properties():
    box = Box([-1.0, 0.0], [1.0, 3.0])
    assert box.dim == 2 and box.kind == "box"
    assert box.contains([1.0 + 1e-10, 3.0]) and not box.contains([1.0 + 1e-6, 3.0])
    assert box.diameter().value == pytest.approx(np.sqrt(4.0 + 9.0), abs=1e-15) and box.diameter().exact
    assert box.diameter().value == pytest.approx(max_pairwise_distance(box.vertices()), abs=1e-15)
    np.testing.assert_array_equal(box.vertices(), [[-1, 0], [-1, 3], [1, 0], [1, 3]])
    assert box.bounding_box() is box
    assert Box([2.0], [2.0]).diameter().value == 0.0
    assert box.as_polytope().chebyshev_radius() == pytest.approx(1.0, abs=1e-9)


def test_box_errors():
    with pytest.raises(ProblemError, match=r"input_set: empty box, lower\[1\] = 2 > upper\[1\] = 1"):
        Box([0.0, 2.0], [1.0, 1.0])
    with pytest.raises(ProblemError, match="input_set.upper: expected 2 entries instead of 3"):
        Box([0.0, 0.0], [1.0, 1.0, 1.0])
    with pytest.raises(ProblemError, match=r"input_set.lower\[0\]: expected a finite number, found nan"):
        Box([np.nan], [1.0])
    with pytest.raises(ProblemError, match="input_set: a 17-dimensional box has too many vertices"):
        Box(np.zeros(17), np.ones(17)).vertices()


# -- ball -------------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(arrays(float, 3, elements=finite))
def test_ball_projection_against_slsqp(v):
    ball = Ball([0.5, -1.0, 2.0], 1.5)
    projected = ball.project(v)
    constraint = [{"type": "ineq", "fun": lambda u: ball.radius**2 - (u - ball.center) @ (u - ball.center)}]
    np.testing.assert_allclose(projected, numerical_projection(v, constraint, ball.center), atol=1e-6)
    if np.linalg.norm(v - ball.center) > ball.radius:
        assert np.linalg.norm(projected - ball.center) == pytest.approx(ball.radius, rel=1e-12)
        # the projection lies on the segment from the centre to v
        direction = (v - ball.center) / np.linalg.norm(v - ball.center)
        np.testing.assert_allclose(projected, ball.center + ball.radius * direction, atol=1e-12)
    else:
        np.testing.assert_array_equal(projected, v)


def test_ball_diameter_and_bounding_box_by_sampling():
    ball = Ball([1.0, 2.0], 0.5)
    angles = np.linspace(0.0, 2 * np.pi, 721)
    boundary = ball.center + ball.radius * np.column_stack([np.cos(angles), np.sin(angles)])
    sampled = max(np.linalg.norm(boundary - point, axis=1).max() for point in boundary)
    assert ball.diameter().value == 1.0 and ball.diameter().exact
    assert sampled == pytest.approx(1.0, abs=1e-5)
    box = ball.bounding_box()
    np.testing.assert_allclose(box.lower, boundary.min(axis=0), atol=1e-12)
    np.testing.assert_allclose(box.upper, boundary.max(axis=0), atol=1e-12)
    np.testing.assert_array_equal(Ball([1.0], 2.0).vertices(), [[-1.0], [3.0]])


def test_ball_errors():
    with pytest.raises(ProblemError, match="input_set.radius: expected a non-negative number, found -1"):
        Ball([0.0], -1.0)
    with pytest.raises(ProblemError, match="input_set: a ball of dimension >= 2 has no vertices"):
        Ball([0.0, 0.0], 1.0).vertices()
    with pytest.raises(ProblemError, match="input_set.radius: expected a number, found the string 'one'"):
        Ball([0.0], "one")


# -- polytope ---------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(arrays(float, 2, elements=finite))
def test_polytope_projection_equals_box_closed_form(v):
    box = Box([-1.0, 0.5], [2.0, 3.0])
    np.testing.assert_allclose(box.as_polytope().project(v), box.project(v), rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", list(POLYTOPES))
def test_polytope_projection_satisfies_the_variational_inequality(name):
    polytope = POLYTOPES[name]
    rng = np.random.default_rng(1)
    vertices = brute_force_vertices(polytope.G, polytope.h)
    weights = rng.dirichlet(np.ones(len(vertices)), size=200)
    inside = weights @ vertices  # random points of U
    reference = polytope_projection(polytope.G, polytope.h)
    outside = 0
    for v in 4.0 * rng.normal(size=(60, polytope.dim)):
        p = polytope.project(v)
        outside += not polytope.contains(v, tol=0.0)
        assert np.all(polytope.G @ p <= polytope.h + 1e-9)
        # Pi_U[v] = p iff (v - p)^T (w - p) <= 0 for every w in U; vertices suffice (linear in w).
        assert np.max((inside - p) @ (v - p)) <= 1e-9
        assert np.max((vertices - p) @ (v - p)) <= 1e-9
        np.testing.assert_allclose(p, reference(v), rtol=0, atol=1e-8)
    assert outside > 40


def test_polytope_projection_of_an_interior_point_is_the_point():
    v = np.array([0.2, 0.3])
    p = TRIANGLE.project(v)
    np.testing.assert_array_equal(p, v)
    assert p is not v


def test_polytope_projection_against_a_fresh_cvxpy_problem():
    u = cp.Variable(2)
    for v in ([3.0, 3.0], [-2.0, 5.0], [0.5, -4.0]):
        problem = cp.Problem(cp.Minimize(cp.sum_squares(u - np.array(v))), PENTAGON.cvxpy_constraints(u))
        problem.solve(solver=cp.CLARABEL)
        np.testing.assert_allclose(PENTAGON.project(np.array(v)), u.value, atol=1e-7)


@pytest.mark.parametrize("name", list(POLYTOPES))
def test_polytope_vertices_diameter_and_bounding_box_by_brute_force(name):
    polytope = POLYTOPES[name]
    vertices = brute_force_vertices(polytope.G, polytope.h)
    order = np.lexsort(vertices.T[::-1])
    np.testing.assert_allclose(np.unique(np.round(polytope.vertices(), 9), axis=0), vertices[order], atol=1e-9)
    diameter = polytope.diameter()
    assert diameter.exact
    assert diameter.value == pytest.approx(max_pairwise_distance(vertices), abs=1e-9)
    box = polytope.bounding_box()
    u = cp.Variable(polytope.dim)
    for i in range(polytope.dim):
        low = cp.Problem(cp.Minimize(u[i]), polytope.cvxpy_constraints(u))
        high = cp.Problem(cp.Maximize(u[i]), polytope.cvxpy_constraints(u))
        assert box.lower[i] == pytest.approx(low.solve(solver=cp.CLARABEL), abs=1e-7)
        assert box.upper[i] == pytest.approx(high.solve(solver=cp.CLARABEL), abs=1e-7)
        assert box.lower[i] == pytest.approx(vertices[:, i].min(), abs=1e-9)
        assert box.upper[i] == pytest.approx(vertices[:, i].max(), abs=1e-9)


def test_triangle_vertices():
    np.testing.assert_allclose(np.abs(TRIANGLE.vertices()), [[0, 0], [0, 1], [1, 0]], atol=1e-12)
    assert TRIANGLE.diameter().value == pytest.approx(np.sqrt(2.0), abs=1e-12)
    assert TRIANGLE.chebyshev_radius() == pytest.approx(1.0 / (2.0 + np.sqrt(2.0)), abs=1e-9)


def test_one_dimensional_polytope():
    interval = Polytope([[2.0], [-1.0], [1.0]], [3.0, 1.0, 5.0])  # -1 <= u <= 1.5
    np.testing.assert_allclose(interval.vertices(), [[-1.0], [1.5]], atol=1e-12)
    assert interval.diameter().value == pytest.approx(2.5, abs=1e-12)
    np.testing.assert_allclose(interval.project(np.array([7.0])), [1.5], atol=1e-12)


def test_seven_dimensional_polytope_uses_an_upper_bound():
    cross = Polytope(np.array(list(itertools.product([-1.0, 1.0], repeat=7))), np.ones(128))  # l1 ball
    diameter = cross.diameter()
    assert not diameter.exact
    assert "upper bound" in diameter.method
    assert diameter.value == pytest.approx(2.0 * np.sqrt(7.0), abs=1e-9)  # bounding box [-1, 1]^7
    assert diameter.value >= 2.0  # the true diameter (between opposite vertices +-e_i)
    with pytest.raises(ProblemError, match="vertex enumeration is limited to dimension 6, found 7"):
        cross.vertices()


def test_flat_polytope_is_not_enumerated_and_bounds_its_diameter():
    segment = Polytope([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], [0.0, 0.0, 1.0, 1.0])
    with pytest.raises(ProblemError, match="not full-dimensional"):
        segment.vertices()
    diameter = segment.diameter()
    assert not diameter.exact and diameter.value == pytest.approx(2.0, abs=1e-9)


def test_polytope_errors():
    with pytest.raises(ProblemError, match="input_set: the polytope G u <= h is empty"):
        Polytope([[1.0], [-1.0]], [-1.0, -1.0])
    with pytest.raises(ProblemError, match=r"input_set: the polytope G u <= h is unbounded in direction \[1.0, 0.0\]"):
        Polytope([[0.0, 1.0], [0.0, -1.0], [-1.0, 0.0]], [1.0, 1.0, 1.0])
    with pytest.raises(ProblemError, match="unbounded"):
        Polytope([[1.0, 0.0], [0.0, 1.0]], [1.0, 1.0])
    with pytest.raises(ProblemError, match=r"input_set.G: row 1 is zero"):
        Polytope([[1.0, 0.0], [0.0, 0.0], [-1.0, 0.0]], [1.0, 1.0, 1.0])
    with pytest.raises(ProblemError, match="input_set.h: expected 2 entries instead of 3"):
        Polytope([[1.0], [-1.0]], [1.0, 1.0, 1.0])
    with pytest.raises(ProblemError, match=r"input_set.G: expected a matrix of numbers \(rows of equal length\)"):
        Polytope([[1.0, 0.0], [1.0]], [1.0, 1.0])


# -- the [input_set] table --------------------------------------------------------------------------


@pytest.mark.parametrize("input_set", [Box([-1.0, 0.0], [1.0, 2.0]), Ball([1.0], 0.5), PENTAGON])
def test_to_dict_round_trip(input_set):
    again = input_set_from_dict(input_set.to_dict())
    assert type(again) is type(input_set)
    for key, value in input_set.to_dict().items():
        assert again.to_dict()[key] == value


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"kind": "sphere"}, "input_set.kind: expected one of box, ball, polytope, found 'sphere'"),
        ({"lower": [0.0]}, "input_set.kind: expected one of box, ball, polytope, found None"),
        ({"kind": "box", "lower": [0.0]}, "input_set: a box needs the key 'upper'"),
        (
            {"kind": "ball", "center": [0.0], "radius": 1.0, "lower": [0.0]},
            "input_set: unknown key 'lower' for kind 'ball'",
        ),
        ({"kind": "polytope", "G": [[1.0]]}, "input_set: a polytope needs the key 'h'"),
    ],
)
def test_input_set_table_errors(table, message):
    with pytest.raises(ProblemError, match=message):
        input_set_from_dict(table)


@settings(max_examples=30, deadline=None)
@given(arrays(float, 2, elements=finite), arrays(float, 2, elements=finite))
def test_projections_are_idempotent_and_non_expansive(a, b):
    for input_set in (Box([-1.0, 0.0], [1.0, 2.0]), Ball([0.5, 0.5], 1.0), PENTAGON):
        pa, pb = input_set.project(a), input_set.project(b)
        assert input_set.contains(pa, tol=1e-9)
        np.testing.assert_allclose(input_set.project(pa), pa, atol=1e-9)
        assert np.linalg.norm(pa - pb) <= np.linalg.norm(a - b) + 1e-8


@pytest.mark.parametrize("v", [[0.5, 0.5], [1.0, 0.0], [0.0, 0.3], [3.0, 2.0], [0.0, 5.0]])
def test_degenerate_polytope_projections_are_exact(v):
    # Points on the boundary (projection with zero multiplier) and projections onto a vertex where
    # one multiplier vanishes are degenerate QPs, solved only to ~1e-6 by the interior-point method.
    v = np.array(v)
    expected = polytope_projection(TRIANGLE.G, TRIANGLE.h)(v)
    np.testing.assert_allclose(TRIANGLE.project(v), expected, rtol=0, atol=1e-12)
    square = Box([-1.0, -1.0], [1.0, 1.0])
    np.testing.assert_allclose(square.as_polytope().project(v), square.project(v), rtol=0, atol=1e-12)


def test_projection_of_a_projection_is_exact():
    for v in 5.0 * np.random.default_rng(3).normal(size=(20, 2)):
        p = PENTAGON.project(v)
        np.testing.assert_allclose(PENTAGON.project(p), p, rtol=0, atol=1e-12)


def test_polytope_projection_of_far_points_against_kkt_enumeration():
    """Points 1e5 away from U (once a spurious 'infeasible' of the compiled QP): feasible and as close
    to v as the exact KKT projection, to 1e-8 of the distance."""
    rng = np.random.default_rng(80)
    G = rng.normal(size=(8, 3))
    polytope = Polytope(G, rng.uniform(0.5, 1.5, size=8))
    reference = polytope_projection(polytope.G, polytope.h)
    for _ in range(10):
        v = 1e5 * rng.normal(size=3)
        projected, exact = polytope.project(v), reference(v)
        distance = np.linalg.norm(exact - v)
        assert np.max(polytope.G @ projected - polytope.h) <= 1e-10 * distance
        assert np.linalg.norm(projected - v) <= distance * (1 + 1e-8)
        assert np.linalg.norm(projected - exact) <= 1e-7 * distance


# -- the certified diameter of a polytope -----------------------------------------------------------


def _sampled_points(polytope: Polytope, count: int, seed: int) -> np.ndarray:
    """Points of U: random convex combinations of the brute-force vertices."""
    vertices = brute_force_vertices(polytope.G, polytope.h)
    weights = np.random.default_rng(seed).dirichlet(np.full(len(vertices), 0.2), size=count)
    return weights @ vertices


RANDOM_POLYTOPES = {
    f"random-{m}x{k}": Polytope(
        np.random.default_rng(m).standard_normal((k, m)), 1.0 + np.random.default_rng(k).random(k)
    )
    for m, k in ((2, 7), (3, 10), (4, 12))
}


@pytest.mark.parametrize("name", [*POLYTOPES, *RANDOM_POLYTOPES])
def test_certified_polytope_diameter_brackets_the_brute_force_diameter(name, monkeypatch):
    polytope = {**POLYTOPES, **RANDOM_POLYTOPES}[name]
    truth = max_pairwise_distance(brute_force_vertices(polytope.G, polytope.h))
    exact = polytope.certified_diameter()
    assert exact.certified and "exact" in exact.method
    assert exact.lower <= truth * (1 + 1e-12) and truth <= exact.upper * (1 + 1e-12)
    assert exact.upper - exact.lower <= 1e-12 * truth
    # the LP route (no vertex enumeration): still a certified bracket, and no looser than the bounding box
    monkeypatch.setattr("hfo_analysis.sets.EXACT_VERTEX_SUBSETS", 0)
    from hfo_analysis.sets import certified_polytope_diameter

    bracket = certified_polytope_diameter(polytope.G, polytope.h)
    assert bracket.certified and "dual certificates" in bracket.method
    assert bracket.lower <= truth * (1 + 1e-12) <= bracket.upper * (1 + 2e-12)
    assert bracket.upper <= polytope.bounding_box().diameter().value * (1 + 1e-9)
    points = _sampled_points(polytope, 200, seed=3)
    sampled = max(float(np.linalg.norm(a - b)) for a, b in itertools.combinations(points, 2))
    assert sampled <= bracket.upper


def test_certified_diameter_of_the_seven_dimensional_cross_polytope():
    cross = Polytope(np.array(list(itertools.product([-1.0, 1.0], repeat=7))), np.ones(128))  # l1 ball
    bracket = cross.certified_diameter()
    assert bracket.certified
    assert bracket.lower == pytest.approx(2.0, abs=1e-12)  # +-e_i, checked to lie in U exactly
    assert 2.0 <= bracket.upper <= 2.0 * np.sqrt(7.0) * (1 + 1e-12)  # the widths of [-1, 1]^7


def test_constants_certify_r_for_a_polytope_input_set(section6):
    from hfo_analysis import compute_constants

    assert section6.plant.m == 1
    interval = Polytope([[3.0], [-1.0], [1.0]], [0.3, 1.0, 5.0])  # -1 <= u <= 0.1, one redundant face
    constants = compute_constants(section6.replace(input_set=interval))
    truth = 1.1
    assert constants.diameter_upper.certified and constants.radii.certified
    assert truth <= constants.diameter_upper.value <= truth * (1 + 1e-12)


def test_support_function_against_the_vertices_and_sampled_points() -> None:
    """U.support(d) = max d^T u over U: at the vertices for a box and a polytope (the vertices by brute force
    over m-subsets of faces, written out here), and for a ball above 10,000 sampled points of its sphere by less
    than 1e-3 (relative) and never below them."""
    rng = np.random.default_rng(4)
    box = Box(np.array([-1.0, -0.5, 0.2]), np.array([0.5, 2.0, 0.9]))
    G = np.vstack([np.eye(3), -np.eye(3), rng.standard_normal((4, 3))])
    h = rng.uniform(0.5, 1.5, G.shape[0])
    polytope = Polytope(G, h)
    corners = []
    for rows in itertools.combinations(range(G.shape[0]), 3):
        if abs(np.linalg.det(G[list(rows)])) > 1e-9:
            v = np.linalg.solve(G[list(rows)], h[list(rows)])
            if np.all(G @ v <= h + 1e-9):
                corners.append(v)
    box_corners = np.array(list(itertools.product(*zip(box.lower, box.upper, strict=True))))
    ball = Ball(np.array([0.3, -0.2, 1.0]), 0.7)
    sphere = rng.standard_normal((10000, 3))
    sphere = ball.center + ball.radius * sphere / np.linalg.norm(sphere, axis=1, keepdims=True)
    for _ in range(20):
        d = rng.standard_normal(3)
        assert box.support(d) == pytest.approx(float(np.max(box_corners @ d)), rel=1e-12)
        assert polytope.support(d) == pytest.approx(float(np.max(np.array(corners) @ d)), rel=1e-7)
        sampled = float(np.max(sphere @ d))
        assert sampled <= ball.support(d) <= sampled + 1e-3 * abs(ball.support(d)) + 1e-3
