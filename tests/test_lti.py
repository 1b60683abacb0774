"""PBH controllability margins against closed forms (diagonal plants, the heat rod's sine modes), and
Assumption 1 decided alike by every entry point at Table I's boundary (A + 0.3 J singular)."""

from __future__ import annotations

import flint
import numpy as np
import pytest

from hfo_analysis import (
    FOProblem,
    Perturbation,
    ProblemError,
    Sampling,
    SolverError,
    complex_stability_radius,
    directional_margin,
    problem_from_dict,
    robustness_margin,
    run_sweep,
    sampled_exponential_peak,
    spectral_info,
    worstcase,
)
from hfo_analysis.hypotheses import check_hypotheses
from hfo_analysis.lti import (
    controllable_subspace,
    is_hurwitz,
    pbh_controllability,
    projected_fixed_point,
    steady_state,
)


def rod(n: int, nodes: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Dirichlet heat rod A = -(2I - N - N^T) with unit heaters at the 1-based ``nodes``."""
    A = -(2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1))
    B = np.zeros((n, len(nodes)))
    for column, node in enumerate(nodes):
        B[node - 1, column] = 1.0
    return A, B


def test_diagonal_plant_margins_are_the_input_gains() -> None:
    """A = diag(-1, -2, -3): at lambda = -2 the PBH matrix has the row [0, 0, 0, B_2], so sigma <= |B_2|;
    the other rows are at distance >= 1, so sigma >= |B_2| / sqrt(1 + ...) ~ |B_2| for tiny B_2."""
    A = np.diag([-1.0, -2.0, -3.0])
    B = np.array([[1.0], [1e-9], [1.0]])
    report = pbh_controllability(A, B)
    (weak,) = report.nearly_uncontrollable
    assert weak.eigenvalue == pytest.approx(-2.0)
    assert 0.5e-9 <= weak.singular_value <= 1e-9 * (1 + 1e-6)
    assert not report.controllable and report.stabilisable
    others = [mode for mode in report.modes if not mode.nearly_uncontrollable]
    assert len(others) == 2 and all(mode.relative > 1e-3 for mode in others)


def test_heat_rod_names_exactly_the_sine_modes_that_vanish_at_the_heaters() -> None:
    """24 nodes, heaters at nodes 5 and 20: the modes sin(k pi j / 25) with k = 5, 10, 15, 20 vanish at both
    (eigenvalues -(2 - 2 cos(k pi / 25))); the rank of the controllability matrix claims far more."""
    import control

    A, B = rod(24, (5, 20))
    report = pbh_controllability(A, B)
    expected = sorted(-(2 - 2 * np.cos(k * np.pi / 25)) for k in (5, 10, 15, 20))
    found = sorted(mode.eigenvalue.real for mode in report.nearly_uncontrollable)
    assert found == pytest.approx(expected, abs=1e-9)
    assert report.stabilisable
    singular = np.linalg.svd(control.ctrb(A, B), compute_uv=False)
    numerical_rank = int(np.sum(singular > singular[0] * 24 * np.finfo(float).eps))
    assert 24 - numerical_rank > 4  # the rank test would fix more modes than PBH finds
    T1, modes = controllable_subspace(A, B, report)
    assert T1.shape == (24, 20) and np.allclose(T1.T @ T1, np.eye(20), atol=1e-10)
    assert np.linalg.norm(report.basis.T @ B) < 1e-10  # W^T B = 0
    residual = A @ T1 - T1 @ (T1.T @ A @ T1)  # W^perp is A-invariant
    assert np.linalg.norm(residual) < 1e-8
    assert sorted(modes.real) == pytest.approx(expected, abs=1e-9)


def test_unstable_uncontrollable_mode_is_not_stabilisable() -> None:
    A = np.array([[-1.0, 0.0], [0.0, 0.5]])
    report = pbh_controllability(A, np.array([[1.0], [0.0]]))
    assert not report.stabilisable
    assert [mode.eigenvalue for mode in report.unstable_uncontrollable] == [0.5]
    assert "0.5 (sigma_min[A - lambda I, B] = 0" in report.describe()


def test_complex_pair_reported_once() -> None:
    A = np.array([[-1.0, 2.0, 0.0], [-2.0, -1.0, 0.0], [0.0, 0.0, -3.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    report = pbh_controllability(A, B)
    (pair,) = report.nearly_uncontrollable
    assert pair.eigenvalue == pytest.approx(-1 + 2j) and pair.uncontrollable_dimension == 1
    assert report.basis.shape == (3, 2)  # real and imaginary parts of the complex left direction
    _, modes = controllable_subspace(A, B, report)
    assert sorted(modes, key=lambda z: z.imag) == pytest.approx([-1 - 2j, -1 + 2j])


def test_controllable_check_names_the_modes() -> None:
    A, B = rod(24, (5, 20))
    data = {
        "plant": {"A": A.tolist(), "B": B.tolist(), "d": [0.0] * 24},
        "objective": {"Qu": np.eye(2).tolist(), "Qy": np.eye(24).tolist(), "yhat": [1.0] * 24},
        "input_set": {"kind": "ball", "center": [0.0, 0.0], "radius": 1.0},
        "timing": {"tau_comp": 0.05, "tau_min": 0.15, "tau_max": 0.2},
        "algorithm": {"gamma": 0.1},
    }
    check = check_hypotheses(problem_from_dict(data), ids=("controllable",))["controllable"]
    assert check.holds is False
    assert "4 nearly uncontrollable mode(s)" in check.detail and "stabilisable" in check.detail
    assert len(check.value["nearly_uncontrollable"]) == 4
    assert "-0.0394" not in check.detail  # the slowest mode (k = 1) is movable and not named


# -- Assumption 1 at the boundary of Table I ---------------------------------------------------------------------------

#: Table I's direction J reaches the boundary at mu* = -1 / (1^T A^-1 1) = 0.3 (A + 0.3 J singular); just inside it.
BOUNDARY, INSIDE = 0.3, 0.3 * (1 - 1e-6)


def _with_ones(problem: FOProblem, mu: float) -> FOProblem:
    return problem.replace(perturbation=Perturbation(A_hat="ones", B_hat="ones", H_hat="ones", scale=mu))


def test_table1_boundary_is_exactly_singular(section6: FOProblem) -> None:
    """Independent of every tolerance: det(A + 3/10 J) = 0 in rational arithmetic, det(A + mu J) != 0 inside,
    and the eigenvalue near 0 just inside is far from the rounding of the eigenvalue computation."""
    A = section6.plant.A
    exact = flint.fmpq_mat([[flint.fmpq(int(value) * 10 + 3, 10) for value in row] for row in A.tolist()])
    assert A.tolist() == np.round(A).tolist() and exact.det() == 0
    inside = np.linalg.eigvals(A + INSIDE * np.ones((4, 4))).real
    assert -1e-5 < np.max(inside) < -1e-8


@pytest.mark.parametrize(("mu", "hurwitz"), [(BOUNDARY, False), (INSIDE, True)])
def test_every_entry_point_agrees_at_the_table1_boundary(section6: FOProblem, mu: float, hurwitz: bool) -> None:
    """hypotheses, constants, margins, robustness, sweeps and the worst case all make is_hurwitz's decision."""
    A, J = section6.plant.A, np.ones((4, 4))
    test = is_hurwitz(A + mu * J)
    assert test.holds is hurwitz and abs(test.abscissa) < 1e-5
    perturbed = _with_ones(section6, mu)
    assert check_hypotheses(perturbed, ids=("perturbed_hurwitz",))["perturbed_hurwitz"].holds is hurwitz
    if hurwitz:
        assert spectral_info(A + mu * J).rho == pytest.approx(-test.abscissa)
    else:
        with pytest.raises(ProblemError, match="plant.A: not Hurwitz"):
            spectral_info(A + mu * J)
    assert (complex_stability_radius(A + mu * J).value > 0) is hurwitz
    assert (directional_margin(A, "ones").mu_star > mu) is hurwitz
    curve = robustness_margin(
        section6, 0.3, 1.0, "ones", deltas=[mu], refine=False, resets=("min",), random_solutions=0
    ).curve
    assert curve[-1].hurwitz is hurwitz
    assert run_sweep(perturbed, [f"perturbation.scale={mu!r}"], what="constants")[0]["hurwitz"] is hurwitz
    B_hat, H_hat = np.zeros((4, 1)), np.zeros((4, 1))
    _, _, worst_case_hurwitz = worstcase._verdict_for(section6, Sampling.PRE_JUMP, mu * J, B_hat, H_hat)
    assert worst_case_hurwitz is hurwitz


def test_matrix_arguments_are_validated() -> None:
    """A bare matrix of the wrong shape is a ProblemError naming the argument, never a numpy error."""
    bare = (complex_stability_radius, is_hurwitz, spectral_info, lambda A: sampled_exponential_peak(A, 1.0))
    for call in (*bare, lambda A: directional_margin(A, "ones")):
        with pytest.raises(ProblemError, match=r"^A: expected a square matrix, found shape \(3, 4\)"):
            call(np.ones((3, 4)))
    with pytest.raises(ProblemError, match="^B: expected 2 rows instead of 3"):
        pbh_controllability(-np.eye(2), np.ones((3, 1)))
    with pytest.raises(ProblemError, match="^A: singular"):
        steady_state(np.zeros((2, 2)), np.ones((2, 1)), np.ones(1))


def test_projected_fixed_point_satisfies_the_box_kkt_conditions() -> None:
    """A non-symmetric K with positive definite symmetric part: the fixed point of u = Pi_U[u - t (K u + c)] on a
    box is the u whose gradient g = K u + c vanishes on free coordinates and points outwards on active ones."""
    rng = np.random.default_rng(3)
    S = rng.normal(size=(5, 5))
    K = S @ S.T / 5 + np.eye(5) + 0.8 * (S - S.T)
    c = 3 * rng.normal(size=5)
    lower, upper = -np.ones(5), np.ones(5)
    u = projected_fixed_point(K, c, lambda v: np.clip(v, lower, upper), "test", "K")
    g = K @ u + c
    at_lower, at_upper = np.isclose(u, lower, atol=1e-12), np.isclose(u, upper, atol=1e-12)
    assert 0 < np.sum(at_lower | at_upper) < 5  # some, not all, bounds active: a real test of both cases
    assert np.all(np.abs(g[~(at_lower | at_upper)]) < 1e-10)
    assert np.all(g[at_lower] > 0) and np.all(g[at_upper] < 0)
    with pytest.raises(SolverError, match="^test: K is not positive definite"):
        projected_fixed_point(-K, c, lambda v: v, "test", "K")
