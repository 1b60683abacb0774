"""Problem files, validation messages, H and the steady-state optimum."""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Callable
from typing import Any

import control
import numpy as np
import pytest
import tomli_w
from conftest import SECTION6, SHARED_PROBLEMS
from reference_simulator import projection_of

from hfo_analysis import (
    Algorithm,
    Ball,
    Box,
    FOProblem,
    InitialCondition,
    Objective,
    Perturbation,
    Plant,
    Polytope,
    ProblemError,
    Timing,
    load_problem,
    problem_from_dict,
)

SECTION6_TABLES = tomllib.loads(SECTION6.read_text())


def assert_section6_data(problem: FOProblem) -> None:
    """The numbers of Section VI of the paper, the initial conditions of Section VI included."""
    A = -3.0 * np.eye(4) + 3.0 * np.eye(4, k=-1)
    np.testing.assert_array_equal(problem.plant.A, A)
    np.testing.assert_array_equal(problem.plant.B, [[3.0], [0.0], [0.0], [0.0]])
    np.testing.assert_array_equal(problem.plant.Psi, np.eye(4))
    np.testing.assert_array_equal(problem.plant.d, [0.2] * 4)
    np.testing.assert_array_equal(problem.objective.Qu, [[0.08]])
    np.testing.assert_array_equal(problem.objective.Qy, 0.3 * np.eye(4))
    np.testing.assert_array_equal(problem.objective.yhat, [4.0] * 4)
    assert isinstance(problem.input_set, Box)
    np.testing.assert_array_equal(problem.input_set.lower, [-5.0])
    np.testing.assert_array_equal(problem.input_set.upper, [5.0])
    assert problem.timing == Timing(0.05, 0.15, 0.20)
    assert problem.algorithm == Algorithm(0.35)
    np.testing.assert_array_equal(problem.initial.x, [0.0, 5.0, 10.0, 15.0])
    np.testing.assert_array_equal(problem.initial.ys, [0.2, 5.2, 10.2, 15.2])
    assert (problem.initial.tau_c, problem.initial.tau_g) == (0.175, 0.05)
    assert problem.perturbation is None and problem.name == "paper-section6"


def test_load_section6(section6):
    assert_section6_data(section6)


def test_load_the_shared_section6_file():
    path = SHARED_PROBLEMS / "paper_section6.toml"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    assert_section6_data(load_problem(path))


def assert_same_problem(first: FOProblem, second: FOProblem) -> None:
    """Two problems with equal tables (every number compared exactly)."""
    assert first.to_dict() == second.to_dict()


def full_problem(input_set) -> FOProblem:
    """A problem with every optional part: initial state, perturbation, ``input_set``."""
    rng = np.random.default_rng(0)
    return FOProblem(
        Plant(
            -2.0 * np.eye(3) + 0.1 * rng.normal(size=(3, 3)),
            rng.normal(size=(3, 2)),
            rng.normal(size=(2, 3)),
            [0.1, -0.2],
        ),
        Objective(np.diag([1.0, 2.0]), [[2.0, 0.5], [0.5, 1.0]], [1.0, -1.0]),
        input_set,
        Timing(0.1, 0.3, 0.45),
        Algorithm(0.2),
        InitialCondition(x=[1.0, 2.0, 3.0], u=[0.0, 0.0], tau_c=0.3),
        Perturbation(A_hat="ones", B_hat=[[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], scale=0.2, kappa_c=0.5, theta_max=0.1),
        "full",
    )


@pytest.mark.parametrize(
    "input_set",
    [
        Box([-1.0, -1.0], [1.0, 2.0]),
        Ball([0.0, 0.5], 1.5),
        Polytope([[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], [1.0, 1.0, 1.0]),
    ],
)
def test_round_trip_through_dumps_and_save(tmp_path, section6, input_set):
    for problem in (section6, full_problem(input_set)):
        assert_same_problem(problem_from_dict(tomllib.loads(problem.dumps())), problem)
        path = tmp_path / "problem.toml"
        problem.save(path)
        again = load_problem(path)
        assert_same_problem(again, problem)
        assert type(again.input_set) is type(problem.input_set)


def test_from_statespace():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(3, 3)) - 4.0 * np.eye(3)
    B, C = rng.normal(size=(3, 2)), rng.normal(size=(2, 3))
    parts = {
        "objective": Objective(np.eye(2), np.eye(2), [0.0, 1.0]),
        "input_set": Box([-1.0, -1.0], [1.0, 1.0]),
        "timing": Timing(0.1, 0.2, 0.3),
        "algorithm": Algorithm(0.1),
    }
    problem = FOProblem.from_statespace(control.ss(A, B, C, np.zeros((2, 2))), d=[0.5, 0.5], **parts)
    np.testing.assert_array_equal(problem.plant.A, A)
    np.testing.assert_array_equal(problem.plant.Psi, C)
    np.testing.assert_array_equal(problem.plant.d, [0.5, 0.5])
    np.testing.assert_allclose(problem.H, -C @ np.linalg.solve(A, B), rtol=1e-12, atol=1e-14)
    with pytest.raises(ProblemError, match="system.D: expected zero feedthrough"):
        FOProblem.from_statespace(control.ss(A, B, C, np.ones((2, 2))), **parts)
    with pytest.raises(ProblemError, match="system: expected a continuous-time system"):
        FOProblem.from_statespace(control.ss(A, B, C, np.zeros((2, 2)), 0.1), **parts)
    with pytest.raises(ProblemError, match="system: expected a control.StateSpace, found TransferFunction"):
        FOProblem.from_statespace(control.tf([1.0], [1.0, 1.0]), **parts)


def test_H_against_numpy(section6, make_random_problem):
    np.testing.assert_allclose(section6.H, np.ones((4, 1)), rtol=0, atol=1e-14)
    for seed in range(4):
        problem = make_random_problem(seed, "box")
        plant = problem.plant
        np.testing.assert_allclose(problem.H, -plant.Psi @ np.linalg.solve(plant.A, plant.B), rtol=1e-11, atol=1e-13)


def test_section6_optimum_closed_form(section6):
    # H = 1 (column of ones): Phi(u) = 0.04 u^2 + 0.15 * 4 (u - 3.8)^2, minimised at 4.56 / 1.28.
    optimum = section6.optimum
    u_tilde = 4 * 0.3 * (4.0 - 0.2) / (0.08 + 4 * 0.3)
    assert u_tilde == pytest.approx(3.5625, abs=1e-15)
    np.testing.assert_allclose(optimum.u, [u_tilde], rtol=0, atol=1e-13)
    np.testing.assert_allclose(optimum.x, [3.5625] * 4, rtol=0, atol=1e-12)
    np.testing.assert_allclose(optimum.y, [3.7625] * 4, rtol=0, atol=1e-12)
    assert optimum.value == pytest.approx(0.04 * 3.5625**2 + 0.6 * (3.5625 - 3.8) ** 2, rel=1e-13)


def test_section6_optimum_with_an_active_constraint(section6):
    problem = section6.replace(input_set=Box([-5.0], [2.0]))
    np.testing.assert_allclose(problem.optimum.u, [2.0], rtol=0, atol=1e-13)


@pytest.mark.parametrize("kind", ["box", "ball", "polytope"])
def test_optimum_is_a_projected_gradient_fixed_point(make_random_problem, kind):
    # u_tilde minimises 1/2 u^T K u + c^T u over U iff u = Pi_U[u - t (K u + c)] for any t > 0;
    # checked with the independent projections of the reference simulator.
    for seed in range(3):
        problem = make_random_problem(seed, kind)
        H, objective, plant = problem.H, problem.objective, problem.plant
        K = objective.Qu + H.T @ objective.Qy @ H
        c = H.T @ objective.Qy @ (plant.d - objective.yhat)
        u = problem.optimum.u
        project = projection_of(problem.input_set)
        for step in (0.1, 1.0 / np.linalg.eigvalsh(K)[-1]):
            np.testing.assert_allclose(project(u - step * (K @ u + c)), u, rtol=0, atol=1e-10)
        unconstrained = np.linalg.solve(K, -c)
        assert not problem.input_set.contains(unconstrained)  # the constraint is active
        np.testing.assert_allclose(problem.optimum.x, -np.linalg.solve(plant.A, plant.B @ u), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("input_set", [Ball(np.zeros(2), 1.0), Box(-np.ones(2), np.ones(2))])
def test_optimum_of_an_ill_conditioned_gain_is_exact(input_set):
    # A = -I, B = diag(g, 1), Psi = I: H = diag(g, 1) and Phi separates, u_i = g_i yhat_i / (1 + g_i^2) clipped
    # to the box (the ball's second coordinate stays inside it). cond(K0) = (1 + g^2) / 2 ~ 5e7 amplifies the
    # interior-point tolerance along the weak direction; the exact KKT solution removes it.
    g = 1e4
    yhat = np.array([0.3 * g, 3.0])
    timing = Timing(tau_comp=0.05, tau_min=0.15, tau_max=0.2)
    plant = Plant(-np.eye(2), np.diag([g, 1.0]), np.eye(2), np.zeros(2))
    problem = FOProblem(plant, Objective(np.eye(2), np.eye(2), yhat), input_set, timing, Algorithm(1e-9))
    free = np.array([g * yhat[0] / (1 + g**2), yhat[1] / 2])
    if isinstance(input_set, Box):
        expected = np.clip(free, -1.0, 1.0)
    else:  # the ball's KKT: u_i = g_i yhat_i / (1 + g_i^2 + mu) with ||u|| = 1, mu found by bisection
        low, high = 0.0, 10.0
        for _ in range(200):
            mu = (low + high) / 2
            low, high = (mu, high) if np.hypot(g * yhat[0] / (1 + g**2 + mu), yhat[1] / (2 + mu)) > 1 else (low, mu)
        expected = np.array([g * yhat[0] / (1 + g**2 + mu), yhat[1] / (2 + mu)])
    np.testing.assert_allclose(problem.optimum.u, expected, rtol=1e-12, atol=0)


def test_initial_state_defaults(make_random_problem):
    problem = make_random_problem(1, "ball")
    state = problem.initial_state()
    u0 = problem.input_set.project(np.zeros(problem.plant.m))
    np.testing.assert_array_equal(state["u"], u0)
    np.testing.assert_array_equal(state["z"], u0)
    np.testing.assert_allclose(state["ys"], problem.H @ u0 + problem.plant.d)
    assert (state["tau_c"], state["tau_g"]) == (0.2, 0.05)


def test_perturbation_matrices(section6):
    problem = section6.replace(perturbation=Perturbation(A_hat="ones", H_hat=[[1.0], [2.0], [3.0], [4.0]], scale=0.5))
    A_hat, B_hat, H_hat = problem.perturbation_matrices()
    np.testing.assert_array_equal(A_hat, 0.5 * np.ones((4, 4)))
    np.testing.assert_array_equal(B_hat, np.zeros((4, 1)))
    np.testing.assert_array_equal(H_hat, [[0.5], [1.0], [1.5], [2.0]])


# -- validation -------------------------------------------------------------------------------------


def edit(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """A mutation of the problem tables: set (or, with ``value=DELETE``, delete) ``section.key``."""

    def mutate(tables: dict[str, Any]) -> None:
        *sections, key = path.split(".")
        table = tables
        for section in sections:
            table = table.setdefault(section, {})
        if value is DELETE:
            del table[key]
        else:
            table[key] = value

    return mutate


DELETE = object()
A_SINGULAR = [[0.0, 0.0, 0.0, 0.0], [3.0, -3.0, 0.0, 0.0], [0.0, 3.0, -3.0, 0.0], [0.0, 0.0, 3.0, -3.0]]

BAD_TABLES = [
    (edit("plant.B", [[3.0], [0.0], [0.0]]), "plant.B: expected 4 rows instead of 3"),
    (edit("plant.A", [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]), r"plant.A: expected a square matrix, found shape \(3, 2\)"),
    (edit("plant.A", [[1.0, 2.0], [3.0]]), r"plant.A: expected a matrix of numbers \(rows of equal length\)"),
    (edit("plant.A", [["a"]]), r"plant.A\[0\]\[0\]: expected a number, found the string 'a'"),
    (edit("plant.Psi", np.eye(4)[:, :3].tolist()), "plant.Psi: expected 4 columns instead of 3"),
    (edit("plant.d", [0.2, 0.2]), "plant.d: expected 4 entries instead of 2"),
    (edit("plant.d", [0.2, float("nan"), 0.2, 0.2]), r"plant.d\[1\]: expected a finite number, found nan"),
    (edit("plant.B", [[float("inf")], [0.0], [0.0], [0.0]]), r"plant.B\[0\]\[0\]: expected a finite number, found inf"),
    (
        edit("objective.Qu", [[0.08, 0.01], [0.0, 0.08]]),
        r"objective.Qu: expected a symmetric matrix \(max \|M - M\^T\| = 0.01\)",
    ),
    (
        edit("objective.Qy", np.diag([0.3, 0.3, -0.1, 0.3]).tolist()),
        r"objective.Qy: expected a positive definite matrix \(smallest eigenvalue -0.1\)",
    ),
    (edit("objective.Qu", [[0.08, 0.0], [0.0, 0.08]]), r"objective.Qu: expected 1 rows \(inputs\) instead of 2"),
    (edit("objective.yhat", [4.0]), "objective.yhat: expected 4 entries instead of 1"),
    (edit("timing.tau_min", 0.3), "timing: expected tau_min <= tau_max, found tau_min = 0.3 > tau_max = 0.2"),
    (edit("timing.tau_comp", 0.0), "timing.tau_comp: expected a positive number, found 0"),
    (edit("algorithm.gamma", 0.0), "algorithm.gamma: expected a positive number, found 0"),
    (edit("algorithm.gamma", -0.35), "algorithm.gamma: expected a positive number, found -0.35"),
    (edit("algorithm.gamma", True), "algorithm.gamma: expected a number, found the boolean true"),
    (edit("algorithm.gamma", "fast"), "algorithm.gamma: expected a number, found the string 'fast'"),
    (edit("input_set.upper", [-6.0]), r"input_set: empty box, lower\[0\] = -5 > upper\[0\] = -6"),
    (
        edit("input_set", {"kind": "polytope", "G": [[1.0]], "h": [1.0]}),
        r"input_set: the polytope G u <= h is unbounded in direction \[-1.0\]",
    ),
    (
        edit("input_set", {"kind": "ball", "center": [0.0, 0.0], "radius": 1.0}),
        r"input_set: expected dimension 1 \(inputs\) instead of 2 \(from input_set.center\)",
    ),
    (edit("initial.x", [0.0, 5.0, 10.0]), "initial.x: expected 4 entries instead of 3"),
    (edit("initial.u", [0.0, 0.0]), "initial.u: expected 1 entries instead of 2"),
    (edit("initial.ys", [0.2]), "initial.ys: expected 4 entries instead of 1"),
    (edit("initial.tau_c", -0.1), "initial.tau_c: expected a non-negative number, found -0.1"),
    (edit("plant.C", [[1.0]]), "plant.C: unknown key"),
    (edit("initial.w", [0.0]), "initial.w: unknown key"),
    (edit("solver", {"name": "clarabel"}), "solver: unknown top-level key or section"),
    (edit("timing", DELETE), r"missing section \[timing\]"),
    (edit("plant.B", DELETE), "plant.B: missing"),
    (edit("plant", 3.0), r"plant: expected a table \[plant\]"),
    (edit("name", 7), "name: expected a string, found 7"),
    (edit("perturbation.kappa_c", 1.0), "perturbation.kappa_c: expected a number less than 1, found 1"),
    (edit("perturbation.kappa_g", 2.5), "perturbation.kappa_g: expected a number less than 1, found 2.5"),
    (edit("perturbation.A_hat", "twos"), "perturbation.A_hat: expected a matrix or \"ones\", found 'twos'"),
    (edit("perturbation.A_hat", [[1.0, 0.0], [0.0, 1.0]]), "perturbation.A_hat: expected 4 rows instead of 2"),
    (edit("perturbation.H_hat", [[1.0, 0.0]] * 4), "perturbation.H_hat: expected 1 columns instead of 2"),
    (
        edit("perturbation.theta_comp", -0.05),
        r"perturbation.theta_comp: expected a value greater than -tau_comp = -0.05",
    ),
    (edit("perturbation.theta_min", 0.1), r"perturbation: expected tau_min \+ theta_min <= tau_max \+ theta_max"),
    (edit("perturbation.speed", 0.1), "perturbation.speed: unknown key"),
]


@pytest.mark.parametrize(("mutate", "message"), BAD_TABLES)
def test_bad_tables_are_rejected_with_one_clear_message(tmp_path, mutate, message):
    tables = copy.deepcopy(SECTION6_TABLES)
    mutate(tables)
    with pytest.raises(ProblemError, match=message):
        problem_from_dict(tables)
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(tables))
    with pytest.raises(ProblemError, match=message) as caught:
        load_problem(path)
    assert "\n" not in str(caught.value)


def test_singular_A_has_no_H(section6):
    problem = problem_from_dict({**SECTION6_TABLES, "plant": {**SECTION6_TABLES["plant"], "A": A_SINGULAR}})
    with pytest.raises(ProblemError, match="plant.A: singular .*the steady-state map H = -Psi A\\^-1 B does not exist"):
        _ = problem.H


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ProblemError, match="missing.toml: cannot read the problem file"):
        load_problem(tmp_path / "missing.toml")
    path = tmp_path / "broken.toml"
    path.write_text("[plant\nA = 1\n")
    with pytest.raises(ProblemError, match="broken.toml: not valid TOML"):
        load_problem(path)
    path.write_text(SECTION6.read_text().replace("d = [0.2, 0.2, 0.2, 0.2]", "d = [0.2, nan, 0.2, 0.2]"))
    with pytest.raises(ProblemError, match=r"plant.d\[1\]: expected a finite number, found nan"):
        load_problem(path)


def test_objective_and_plant_defaults():
    plant = Plant([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]])
    np.testing.assert_array_equal(plant.Psi, np.eye(2))
    np.testing.assert_array_equal(plant.d, [0.0, 0.0])
    assert (plant.n, plant.m, plant.p) == (2, 1, 2)
    np.testing.assert_allclose(plant.H, [[1.0], [0.5]], rtol=0, atol=1e-15)
