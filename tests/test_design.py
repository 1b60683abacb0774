"""Pre-feedback design (Remark 5): every design checked against independent computations."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg
from conftest import SECTION6

from hfo_analysis import (
    Algorithm,
    FOProblem,
    InitialCondition,
    ProblemError,
    Timing,
    compute_constants,
    problem_from_dict,
    simulate,
)
from hfo_analysis.cli import main
from hfo_analysis.convergence import closed_loop_verdict
from hfo_analysis.design import PreFeedbackDesign, design_prefeedback
from hfo_analysis.tuning import tune_gamma, tune_timing

BINDING_KEYS = {
    "K",
    "poles",
    "r",
    "rho_used",
    "M",
    "M_certified",
    "achieved",
    "H",
    "u_opt",
    "x_opt",
    "u_opt_open_loop",
    "x_opt_open_loop",
    "tradeoff",
    "theorem1_applies",
}


def scalar_data(A: float = -1.0, B: float = 1.0) -> dict:
    """n = m = p = 1: x' = A x + B u, y = x, U = [-1, 1], Qu = Qy = 1, gamma = 0.2."""
    return {
        "plant": {"A": [[A]], "B": [[B]], "Psi": [[1.0]], "d": [0.0]},
        "objective": {"Qu": [[1.0]], "Qy": [[1.0]], "yhat": [1.0]},
        "input_set": {"kind": "box", "lower": [-1.0], "upper": [1.0]},
        "timing": {"tau_comp": 0.05, "tau_min": 0.15, "tau_max": 0.2},
        "algorithm": {"gamma": 0.2},
    }


def independent_radius(problem: FOProblem, K: np.ndarray, M: float, rate: float) -> float:
    """r of Theorem 1 for (A + B K, B, Psi) from numpy alone, at the given (M, rho')."""
    plant, objective, timing = problem.plant, problem.objective, problem.timing
    A_cl = plant.A + plant.B @ K
    H = -plant.Psi @ np.linalg.inv(A_cl) @ plant.B
    L = np.max(np.linalg.eigvalsh(objective.Qu + H.T @ objective.Qy @ H))
    gamma, mu = problem.algorithm.gamma, np.min(np.linalg.eigvalsh(objective.Qu))
    q = 1 - 2 * gamma * mu + gamma**2 * L**2
    ell = int(math.floor(timing.tau_min / timing.tau_comp + 1e-9))
    norm_B = np.linalg.svd(plant.B, compute_uv=False)[0]
    U = problem.input_set
    d_U = 2 * U.radius if hasattr(U, "radius") else float(np.sqrt(np.sum((U.upper - U.lower) ** 2)))
    return M * norm_B * d_U / rate * (2 - math.exp(-rate * timing.tau_min) + q ** (ell / 2))


def dense_transient_peak(A_cl: np.ndarray, rate: float, t_end: float, points: int = 4000) -> float:
    """max over a dense uniform grid of ||expm(A_cl t)||_2 e^{rate t} = ||e^{(A_cl + rate I) t}||_2
    (powers of one scipy expm step, batched SVD norms)."""
    shifted = A_cl + rate * np.eye(A_cl.shape[0])
    step = scipy.linalg.expm(shifted * (t_end / (points - 1)))
    powers = [np.eye(A_cl.shape[0])]
    for _ in range(points - 1):
        powers.append(step @ powers[-1])
    return float(np.max(np.linalg.norm(np.array(powers), 2, axis=(1, 2))))


def check_design(problem: FOProblem, design: PreFeedbackDesign) -> None:
    """The independent checks every design must pass: poles, M, r, H, x_opt."""
    plant = problem.plant
    A_cl = plant.A + plant.B @ design.K
    assert design.K.shape == (plant.m, plant.n)
    expected = np.sort_complex(np.linalg.eigvals(A_cl))
    assert np.allclose(np.sort_complex(design.poles), expected, rtol=1e-9, atol=1e-9)
    constants = design.constants
    rate, M = constants.rho_used, constants.M
    assert constants.bound.certified and constants.radii.certified
    decay = -np.max(expected.real)
    assert rate <= decay
    horizon = 30.0 / max(decay - rate, 1e-3 * decay) if decay > rate else 30.0 / decay
    assert dense_transient_peak(A_cl, rate, min(horizon, 50.0 / rate)) <= M * (1 + 1e-12)
    again = compute_constants(problem.replace(plant=type(plant)(A_cl, plant.B, plant.Psi, plant.d)))
    assert again.radii.r == pytest.approx(design.r, rel=1e-9)
    assert independent_radius(problem, design.K, M, rate) == pytest.approx(design.r, rel=1e-9)
    assert design.r_certified_upper >= design.r * (1 - 1e-12)  # the float r may round above the ball
    H = -plant.Psi @ np.linalg.solve(A_cl, plant.B)
    assert np.allclose(constants.H, H, rtol=1e-10, atol=1e-12)
    assert np.allclose(constants.x_opt, -np.linalg.solve(A_cl, plant.B @ constants.u_opt), rtol=1e-9, atol=1e-12)
    assert design.achieved == (design.r_certified_upper <= design.eta and design.theorem1_holds)


def scalar_box_optimum(H: float, problem: FOProblem) -> float:
    """Closed-form minimiser of 0.5 Qu u^2 + 0.5 Qy (H u + d - yhat)^2 over the box (m = p = 1)."""
    Qu, Qy = problem.objective.Qu[0, 0], problem.objective.Qy[0, 0]
    residual = problem.plant.d[0] - problem.objective.yhat[0]
    free = -H * Qy * residual / (Qu + H * Qy * H)
    return float(np.clip(free, problem.input_set.lower[0], problem.input_set.upper[0]))


# -- Section VI: eta = 1 is out of reach -------------------------------------------------------------


@pytest.fixture(scope="session")
def section6_design(section6: FOProblem) -> PreFeedbackDesign:
    """The one Section VI design of the suite (every family, eta = 1)."""
    return design_prefeedback(section6, 1.0)


def test_section6_eta_one_is_not_reached(section6: FOProblem, section6_design: PreFeedbackDesign) -> None:
    design = section6_design
    check_design(section6, design)
    assert design.achieved is False and design.theorem1_holds
    open_loop = compute_constants(section6)
    assert design.r_certified_upper <= open_loop.radii.upper["r"]
    # the design halves the open-loop radius (101.67 -> about 54; the pole-placement design of issue 4: 54.02)
    assert design.r < 0.55 * open_loop.radii.r
    assert any("peaking" in sentence for sentence in design.limits)
    certified = [p for p in design.tradeoff if p.certified]
    assert any(p.shape == "open_loop" for p in certified)
    assert min(p.r for p in certified if p.shape != "open_loop") == pytest.approx(design.r)


def test_section6_optimum_moves_with_the_gain(section6: FOProblem, section6_design: PreFeedbackDesign) -> None:
    result = section6_design.to_dict()
    H = np.asarray(result["H"])
    assert result["u_opt"][0] == pytest.approx(_section6_box_optimum(section6, H), rel=1e-6)
    assert result["u_opt_open_loop"][0] == pytest.approx(_section6_box_optimum(section6, section6.H), rel=1e-6)
    assert not np.allclose(result["x_opt"], result["x_opt_open_loop"])
    assert result["theorem1_applies"] is True and result["failing_hypotheses"] == []


def _section6_box_optimum(problem: FOProblem, H: np.ndarray) -> float:
    """Minimiser of 0.5 Qu u^2 + 0.5 ||H u + d - yhat||^2_Qy over the box (m = 1, p = 4)."""
    Qu, Qy = problem.objective.Qu[0, 0], problem.objective.Qy
    h = H.ravel()
    residual = problem.plant.d - problem.objective.yhat
    free = -(h @ Qy @ residual) / (Qu + h @ Qy @ h)
    return float(np.clip(free, problem.input_set.lower[0], problem.input_set.upper[0]))


# -- scalar plant: every eta is reachable ------------------------------------------------------------


@pytest.mark.parametrize(("eta", "method"), [(0.01, "auto"), (1e-3, "lyapunov")])
def test_scalar_plant_reaches_any_eta(eta: float, method: str) -> None:
    """n = m = 1: A + B K = -a is normal, so M = 1 for every rho' <= a, and rho' = a can be used.

    H_K = -Psi B / (A + B K) = 1/a -> 0, so L -> Qu and q -> (1 - gamma Qu)^2 = 0.64 < 1: q stays
    bounded and r = |B| d_U / a (2 - e^{-a tau_min} + q^{ell/2}) <= 3 |B| d_U / a -> 0 as the pole
    moves left. Remark 5's claim holds for scalar plants.
    """
    problem = problem_from_dict(scalar_data())
    design = design_prefeedback(problem, eta, method=method)
    check_design(problem, design)
    assert design.achieved and design.r_certified_upper <= eta
    constants = design.constants
    a = -design.poles[0].real
    assert constants.M == pytest.approx(1.0)
    assert constants.rho_used == pytest.approx(a, rel=1e-3)
    assert design.r <= 3 * 1.0 * 2.0 / constants.rho_used
    assert constants.H[0, 0] == pytest.approx(1 / a)
    assert constants.steps.q == pytest.approx((1 - 0.2) ** 2, abs=1e-3)
    assert constants.u_opt[0] == pytest.approx(scalar_box_optimum(1 / a, problem))
    assert design.open_loop is not None and design.open_loop.radii.r > eta


def test_above_max_sdp_states_auto_designs_without_the_sdp_and_lyapunov_refuses(
    section6: FOProblem, section6_design: PreFeedbackDesign
) -> None:
    from hfo_analysis.budget import Limits, limits

    with limits(Limits(max_sdp_states=3)):
        design = design_prefeedback(section6, 1.0)  # auto: the structured families only
        with pytest.raises(ProblemError, match="max.sdp.states"):
            design_prefeedback(section6, 1.0, method="lyapunov")
    check_design(section6, design)
    assert "no Lyapunov-gain SDP" in design.method
    assert design.open_loop is not None and design.r_certified_upper < design.open_loop.radii.upper["r"]
    # with or without the SDP family, the NLP and the local search end within the 1.05 of each other
    assert section6_design.r_certified_upper <= design.r_certified_upper * 1.05
    assert design.r_certified_upper <= section6_design.r_certified_upper * 1.05


def test_scalar_unstable_plant_is_stabilised() -> None:
    problem = problem_from_dict(scalar_data(A=2.0))
    design = design_prefeedback(problem, 0.1, method="lyapunov")
    check_design(problem, design)
    assert design.achieved and design.open_loop is None
    assert design.to_dict()["u_opt_open_loop"] is None


def test_never_achieved_where_theorem1_does_not_apply() -> None:
    """gamma = 2.5, Qu = 1: q = 1 - 5 + 6.25 L^2 / ... >= (1 - 2.5)^2 = 2.25 for every gain (L >= lambda_max(Qu)),
    so Theorem 1 never applies, however large eta is."""
    data = scalar_data()
    data["algorithm"] = {"gamma": 2.5}
    problem = problem_from_dict(data)
    design = design_prefeedback(problem, 1e6, method="lqr")
    assert design.r_certified_upper <= 1e6 and design.constants.radii.certified
    assert design.achieved is False and "q_unit_interval" in design.failing_hypotheses
    assert design.constants.steps.q >= 2.25
    assert any("Theorem 1 does not apply" in sentence for sentence in design.limits)


# -- independent searches over K ---------------------------------------------------------------------


def symmetric_rod_data(n: int = 6) -> dict:
    """A symmetric heat rod (n nodes), heaters at the two ends, four-node output, ball U."""
    A = -(2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)) - 0.05 * np.eye(n)
    B = np.zeros((n, 2))
    B[0, 0] = B[-1, 1] = 1.0
    return {
        "plant": {"A": A.tolist(), "B": B.tolist(), "Psi": np.eye(n)[1:5].tolist(), "d": [0.0] * 4},
        "objective": {"Qu": np.eye(2).tolist(), "Qy": np.eye(4).tolist(), "yhat": [1.0, -1.0, 1.0, -1.0]},
        "input_set": {"kind": "ball", "center": [0.0, 0.0], "radius": 1.0},
        "timing": {"tau_comp": 0.05, "tau_min": 0.15, "tau_max": 0.2},
        "algorithm": {"gamma": 0.3},
    }


def test_symmetric_plant_beats_the_closed_form_of_every_gradient_gain() -> None:
    """K = -kappa B^T keeps A + B K symmetric: M = 1 at rho' = rho(A - kappa B B^T), so its certified r is the
    closed form ||B|| d_U / rho (2 - e^{-rho tau_min} + q^{ell/2}) (numpy alone); the design must do at least
    as well as the best kappa of a dense scan."""
    problem = problem_from_dict(symmetric_rod_data())
    design = design_prefeedback(problem, 1e-3)
    check_design(problem, design)
    A, B = problem.plant.A, problem.plant.B
    closed_forms = []
    for kappa in np.geomspace(0.01, 100, 200):
        K = -kappa * B.T
        rho = -np.max(np.linalg.eigvalsh(A + B @ K))
        closed_forms.append(independent_radius(problem, K, 1.0, rho))
    assert design.r <= min(closed_forms) * (1 + 1e-6)
    assert design.theorem1_holds and not design.achieved


def test_random_search_over_K_does_not_beat_the_design() -> None:
    """n = 2, m = 1: 40 random gains (around 0 and around the design), each certified by compute_constants."""
    data = two_state_data([[-0.5, 2.0], [0.0, -1.0]])
    data["plant"]["B"] = [[0.0], [1.0]]
    problem = problem_from_dict(data)
    design = design_prefeedback(problem, 1e-3)
    check_design(problem, design)
    rng = np.random.default_rng(0)
    best = math.inf
    for index in range(40):
        K = rng.normal(scale=3.0, size=(1, 2)) if index < 20 else design.K * (1 + 0.3 * rng.normal(size=(1, 2)))
        A_cl = problem.plant.A + problem.plant.B @ K
        if np.max(np.linalg.eigvals(A_cl).real) >= -1e-6:
            continue
        constants = compute_constants(problem.replace(plant=type(problem.plant)(A_cl, problem.plant.B)))
        if constants.radii.certified and constants.theorem1_applies:
            best = min(best, constants.radii.upper["r"])
    assert math.isfinite(best)
    assert design.r_certified_upper <= 1.05 * best


def test_random_multi_input_design_passes_the_independent_checks(make_random_problem) -> None:
    problem = make_random_problem(1)
    design = design_prefeedback(problem, 1e-3)
    check_design(problem, design)
    assert design.r <= compute_constants(problem).radii.r


# -- controllability ---------------------------------------------------------------------------------


def two_state_data(A: list[list[float]]) -> dict:
    data = scalar_data()
    data["plant"] = {"A": A, "B": [[1.0], [0.0]], "Psi": [[1.0, 0.0], [0.0, 1.0]], "d": [0.0, 0.0]}
    data["objective"] = {"Qu": [[1.0]], "Qy": [[1.0, 0.0], [0.0, 1.0]], "yhat": [1.0, 1.0]}
    return data


def test_unstable_uncontrollable_mode_is_an_error() -> None:
    problem = problem_from_dict(two_state_data([[-1.0, 0.0], [0.0, 1.0]]))
    with pytest.raises(ProblemError, match=r"not stabilisable: the nearly uncontrollable mode\(s\) 1 \(sigma_min"):
        design_prefeedback(problem, 1.0)


def test_stable_uncontrollable_mode_designs_the_controllable_part() -> None:
    problem = problem_from_dict(two_state_data([[1.0, 0.5], [0.0, -2.0]]))
    design = design_prefeedback(problem, 1.0)
    check_design(problem, design)
    assert np.min(np.abs(design.poles + 2.0)) < 1e-9
    assert np.allclose(design.uncontrollable_modes, [-2.0])
    assert design.constants.rho_used <= 2.0
    assert design.to_dict()["controllability"]["nearly_uncontrollable"][0]["eigenvalue"] == [-2.0, 0.0]


@pytest.mark.parametrize("eta", [0.0, -1.0, math.inf, math.nan])
def test_bad_eta_is_an_error(eta: float) -> None:
    with pytest.raises(ProblemError, match="eta: expected a finite target radius > 0"):
        design_prefeedback(problem_from_dict(scalar_data()), eta)


def test_bad_method_is_an_error() -> None:
    with pytest.raises(ProblemError, match="method: expected one of 'auto', 'lyapunov', 'place', 'lqr'"):
        design_prefeedback(problem_from_dict(scalar_data()), 1.0, method="bogus")


# -- CLI ---------------------------------------------------------------------------------------------


def write_problem(tmp_path, data: dict, name: str = "problem.toml") -> str:
    path = tmp_path / name
    problem_from_dict(data).save(path)
    return str(path)


def test_cli_design_json(tmp_path, capsys) -> None:
    path = write_problem(tmp_path, scalar_data())
    assert main(["design", path, "--eta", "0.5", "--method", "lqr", "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    result = json.loads(captured.out)
    assert BINDING_KEYS <= set(result)
    assert result["achieved"] is True and result["r"] <= 0.5 and result["M_certified"] is True
    assert np.asarray(result["K"]).shape == (1, 1)
    assert result["poles"][0][0] == pytest.approx(-1.0 + result["K"][0][0])
    assert {"decay_rate", "r", "M", "certified"} <= set(result["tradeoff"][0])


def test_cli_design_human(tmp_path, capsys) -> None:
    path = write_problem(tmp_path, scalar_data())
    assert main(["design", path, "--eta", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "ACHIEVED" in out and "K       =" in out and "poles" in out


@pytest.mark.parametrize(
    ("data", "eta", "fragment"),
    [
        (scalar_data(), "0", "eta: expected a finite target radius > 0"),
        (scalar_data(), "-2", "eta: expected a finite target radius > 0"),
        (two_state_data([[-1.0, 0.0], [0.0, 1.0]]), "1", "is not stabilisable"),
    ],
)
def test_cli_design_errors(tmp_path, capsys, data: dict, eta: str, fragment: str) -> None:
    path = write_problem(tmp_path, data)
    assert main(["design", path, "--eta", eta]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hfo: error:") and fragment in lines[0]
    assert captured.out == ""


def test_cli_design_section6_is_not_achieved(capsys) -> None:
    assert main(["design", str(SECTION6), "--eta", "1", "--method", "lyapunov"]) == 0
    out = capsys.readouterr().out
    assert "NOT achieved" in out and "peaking of M" in out and "all hold" in out


# -- tuning of gamma -------------------------------------------------------------------------------


def test_tune_gamma_scalar_post_jump_is_certified_and_contracts_in_simulation() -> None:
    """post_jump: the verdict certifies global convergence; the simulated inputs contract as claimed."""
    problem = problem_from_dict(scalar_data())
    tuning = tune_gamma(problem, "post_jump")
    assert tuning.holds is True and tuning.certified and 0 < tuning.contraction < 1
    tuned = problem.replace(algorithm=Algorithm(tuning.gamma))
    verdict = closed_loop_verdict(tuned, "post_jump")
    assert verdict.holds is True and verdict.global_contraction == pytest.approx(tuning.contraction)
    for factor in (0.8, 1.25):
        other = closed_loop_verdict(problem.replace(algorithm=Algorithm(factor * tuning.gamma)), "post_jump")
        assert other.holds is not True or other.global_contraction >= tuning.contraction
    arc = simulate(tuned, 3.0, sampling="post_jump", reset="random", seed=1)
    u_star = tuned.optimum.u[0]
    inputs = [arc.u[0, 0]] + [arc.u[i, 0] for i in range(1, len(arc.u)) if arc.u[i, 0] != arc.u[i - 1, 0]]
    errors = np.abs(np.array(inputs) - u_star)
    assert errors.size > 5 and errors[0] > 0.1
    for before, after in zip(errors[:-1], errors[1:], strict=True):
        assert after <= tuning.contraction * before + 1e-12
    assert tuning.r == pytest.approx(compute_constants(tuned).radii.r)


def test_tune_gamma_section6_avoids_the_divergent_paper_gamma(section6: FOProblem) -> None:
    """gamma = 0.35 of the paper diverges under pre_jump; the tuned gamma gives a certified global contraction."""
    assert closed_loop_verdict(section6, "pre_jump").holds is False
    tuning = tune_gamma(section6, "pre_jump")
    assert tuning.holds is True and 0 < tuning.contraction < 1 and tuning.certified
    verdict = closed_loop_verdict(section6.replace(algorithm=Algorithm(tuning.gamma)), "pre_jump")
    assert verdict.holds is True and verdict.rate_upper == pytest.approx(tuning.contraction)
    assert {p.holds for p in tuning.curve} >= {False, True}


def test_cli_design_tune_gamma(tmp_path, capsys) -> None:
    path = write_problem(tmp_path, scalar_data())
    assert main(["design", path, "--eta", "0.1", "--tune", "gamma", "--sampling", "post_jump", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    tuning = result["tuning"]
    assert {"gamma", "holds", "contraction", "certified", "curve", "r", "q"} <= set(tuning)
    assert tuning["holds"] is True and tuning["contraction"] < 1


def test_tune_timing_on_section6_post_jump_against_closed_forms_and_a_simulation(section6: FOProblem) -> None:
    problem = section6
    tuning = tune_timing(problem, "post_jump")
    best = tuning.best
    # scalar post_jump period map with k iterations: a^k - (1 - a^k) beta (a = 1 - gamma Qu, beta = H'QyH / Qu)
    a, beta = 1 - 0.35 * 0.08, 1.2 / 0.08
    factors = {k: abs(a**k - (1 - a**k) * beta) for k in range(1, 9)}
    assert best.holds is True and best.k_min == best.k_max == min(factors, key=factors.get) == 2
    assert best.contraction == pytest.approx(factors[2], rel=1e-9)
    assert best.rate == pytest.approx(-math.log(factors[2]) / best.tau_max)
    # k = 5 diverges (|a^5 - (1 - a^5) beta| = 1.118 > 1): no convergent interval reaches 5 iterations
    assert factors[5] > 1 and all(p.holds is False for p in tuning.curve if p.k_max >= 5 and p.k_min <= 5)
    assert tuning.widest is not None and (tuning.widest.k_min, tuning.widest.k_max) == (1, 4)
    # the simulated inputs at the tuned timing contract by the reported factor at every input change
    tuned = problem.replace(timing=Timing(0.05, best.tau_min, best.tau_max), initial=InitialCondition())
    arc = simulate(tuned, 3.0, sampling="post_jump")
    inputs = arc.u[np.flatnonzero(np.diff(arc.u[:, 0]) != 0) + 1, 0]
    errors = np.abs(inputs - problem.optimum.u[0])
    errors = errors[errors > 1e-12]
    assert len(errors) > 5 and np.all(errors[1:] <= best.contraction * errors[:-1] * (1 + 1e-9) + 1e-14)


def test_design_cli_tune_timing(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_problem(tmp_path, scalar_data())
    args = ["design", path, "--eta", "0.5", "--tune", "timing", "--sampling", "post_jump", "--json"]
    assert main(args) == 0
    tuning = json.loads(capsys.readouterr().out)["tuning"]
    assert tuning["parameter"] == "timing" and tuning["holds"] is True
    assert {"tau_min", "tau_max", "contraction", "rate", "widest", "curve"} <= tuning.keys()


# -- the NLP refinement over (K, P, rho') ------------------------------------------------------------


def test_nlp_refinement_lowers_the_certified_r_of_a_structured_gain(make_random_problem) -> None:
    """From K0 = -B^T the NLP's gain certifies a smaller r, and its certified M bounds the dense
    sampled sup ||e^{(A + B K) t}|| e^{rho' t} (direct expm, independent of the certificate)."""
    from hfo_analysis.design_nlp import refine_gain

    problem = make_random_problem(2)
    plant = problem.plant
    K0 = -plant.B.T
    start = compute_constants(problem.replace(plant=type(plant)(plant.A + plant.B @ K0, plant.B, plant.Psi, plant.d)))
    refinement = refine_gain(problem, K0, start.bound)
    assert refinement.K is not None and refinement.r < refinement.r_start
    A_cl = plant.A + plant.B @ refinement.K
    refined = compute_constants(problem.replace(plant=type(plant)(A_cl, plant.B, plant.Psi, plant.d)))
    assert refined.radii.certified and refined.bound.certified and refined.theorem1_applies
    assert refined.radii.upper["r"] < start.radii.upper["r"]
    rate, decay = refined.rho_used, -np.max(np.linalg.eigvals(A_cl).real)
    assert dense_transient_peak(A_cl, rate, 30.0 / max(decay - rate, 0.02 * decay)) <= refined.M * (1 + 1e-12)
    assert independent_radius(problem, refinement.K, refined.M, rate) == pytest.approx(refined.radii.r, rel=1e-9)


def test_section6_design_is_refined_and_passes_the_independent_checks(section6: FOProblem) -> None:
    """The NLP refinement runs on Section VI (n = 4) and its certified design passes check_design."""
    design = design_prefeedback(section6, 1.0, method="lyapunov")
    assert "NLP refinement over (K, P, rho')" in design.method
    assert design.family.startswith("lyapunov+")
    check_design(section6, design)
    lyapunov = min(p.r for p in design.tradeoff if p.certified and p.shape == "lyapunov")
    assert design.r <= lyapunov


@pytest.mark.parametrize(
    "A",
    [
        [[-40.0, 30.0, 0.0], [0.0, -0.05, 1.0], [0.0, 0.0, -0.06]],  # a slow non-normal chain
        [[-40.0, 400.0, 0.0], [0.0, -50.0, 0.0], [0.0, 0.0, -0.05]],  # a fast non-normal pair: early peak
    ],
    ids=["slow-chain", "fast-early-peak"],
)
def test_sampled_radius_of_a_stiff_non_normal_loop_matches_a_dense_grid(A: list[list[float]]) -> None:
    """The local search's r (sampled peak as M, min over its rates) of a loop with decay 0.05 against
    ||A|| >= 40 matches dense grids over the early transient and the slow tail: the samples must reach
    the slow peak of a non-normal chain and resolve a fast pair's peak near t = 0.02."""
    from hfo_analysis.design import _sampled_radius, _Screener
    from hfo_analysis.design_local import LOCAL_RATIOS

    data = {
        "plant": {"A": A, "B": [[1.0], [0.0], [0.1]], "Psi": [[0.0, 0.0, 0.01]], "d": [0.0]},
        "objective": {"Qu": [[1.0]], "Qy": [[1.0]], "yhat": [1.0]},
        "input_set": {"kind": "box", "lower": [-1.0], "upper": [1.0]},
        "timing": {"tau_comp": 0.05, "tau_min": 0.15, "tau_max": 0.2},
        "algorithm": {"gamma": 0.5},
    }
    problem = problem_from_dict(data)
    K = np.zeros((1, 3))
    rates = [ratio * 0.05 for ratio in LOCAL_RATIOS]  # rho(A) = 0.05
    peaks = [
        max(
            dense_transient_peak(problem.plant.A, rate, 0.5),
            dense_transient_peak(problem.plant.A, rate, 40.0 / (0.05 - rate)),
        )
        for rate in rates
    ]
    expected = min(independent_radius(problem, K, peak, rate) for peak, rate in zip(peaks, rates, strict=True))
    assert _sampled_radius(problem, _Screener(problem), K) == pytest.approx(expected, rel=0.02)
