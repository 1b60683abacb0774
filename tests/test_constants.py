"""The constants of Theorems 1 and 2 (hfo_analysis.constants) and ``hfo constants``."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from conftest import SECTION6

import hfo_analysis.constants as constants_module
from hfo_analysis import (
    Algorithm,
    Ball,
    Box,
    FOProblem,
    Objective,
    Plant,
    Polytope,
    ProblemError,
    Timing,
    simulate,
)
from hfo_analysis.certify import certify_exponential_bound
from hfo_analysis.cli import main
from hfo_analysis.constants import (
    HFOConstants,
    compute_constants,
    radius_formula,
    radius_function,
    sampled_exponential_peak,
    spectral_info,
    state_error_bound,
    theorem1_bound,
    theorem2_bound,
    timescale_ell,
)

CONTRACT_KEYS = {
    "H",
    "u_opt",
    "x_opt",
    "rho",
    "defective",
    "rho_used",
    "M",
    "M_certified",
    "L",
    "mu_u",
    "q",
    "q_in_unit_interval",
    "ell",
    "d_U",
    "r",
    "r_proof",
    "r_global",
    "provenance",
}


def _problem(A: np.ndarray, *, gamma: float = 0.2, input_set=None, timing: Timing | None = None) -> FOProblem:
    n = A.shape[0]
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    return FOProblem(
        Plant(A, B),
        Objective(np.array([[1.0]]), 0.5 * np.eye(n), np.ones(n)),
        input_set or Box([-1.0], [2.0]),
        timing or Timing(0.05, 0.15, 0.2),
        Algorithm(gamma),
    )


def _brute_force_sup(A: np.ndarray, rate: float, t_max: float, points: int = 3001) -> float:
    """max of ||expm(A t)|| e^{rate t} on a uniform grid, by powers of one scipy expm and SVD norms."""
    step = scipy.linalg.expm((A + rate * np.eye(A.shape[0])) * (t_max / (points - 1)))
    powers = [np.eye(A.shape[0])]
    for _ in range(points - 1):
        powers.append(step @ powers[-1])
    return float(np.max(np.linalg.norm(np.array(powers), 2, axis=(1, 2))))


# -- Section VI ------------------------------------------------------------------------------------


def test_section6_is_defective_and_uses_a_smaller_rate(section6_constants: HFOConstants) -> None:
    spectrum = section6_constants.spectrum
    assert spectrum.rho == pytest.approx(3.0, rel=1e-12)
    assert spectrum.defective
    assert (spectrum.algebraic_multiplicity, spectrum.geometric_multiplicity) == (4, 1)
    assert 0 < section6_constants.rho_used < 3.0
    assert section6_constants.bound.certified


def test_section6_closed_forms(section6_constants: HFOConstants) -> None:
    c = section6_constants
    np.testing.assert_allclose(c.H, np.ones((4, 1)), rtol=1e-12)
    steps = c.steps
    assert steps.L == pytest.approx(0.08 + 4 * 0.3, rel=1e-12)
    assert steps.mu_u == pytest.approx(0.08, rel=1e-12)
    assert steps.q == pytest.approx(1 - 2 * 0.35 * 0.08 + 0.35**2 * 1.28**2, rel=1e-12)
    assert steps.q == pytest.approx(1.144704, rel=1e-9)
    assert not steps.q_in_unit_interval
    assert steps.gamma_in_paper_interval  # the paper's interval holds, yet q > 1
    assert steps.gamma_max_paper == pytest.approx(2 / 1.36, rel=1e-12)
    assert steps.gamma_max_q == pytest.approx(2 * 0.08 / 1.28**2, rel=1e-12)
    assert steps.contraction == pytest.approx(1 - 0.35 * 0.08, rel=1e-12)
    assert steps.contraction <= steps.sqrt_q
    assert c.ell == 3
    assert c.diameter.value == 10.0 and c.diameter.exact
    assert not c.theorem1_applies
    np.testing.assert_allclose(c.u_opt, [3.5625], rtol=1e-9)


def test_section6_M_dominates_brute_force_sampling(section6_constants: HFOConstants) -> None:
    c = section6_constants
    A = np.array([[-3.0, 0, 0, 0], [3, -3, 0, 0], [0, 3, -3, 0], [0, 0, 3, -3]])
    brute = _brute_force_sup(A, c.rho_used, t_max=20.0)
    assert brute <= c.M
    assert brute <= c.peak.value * (1 + 1e-6)  # the sampled estimate is at least as good as our grid
    assert c.peak.value <= c.M


def test_rho_used_minimises_r(section6_constants: HFOConstants) -> None:
    c = section6_constants
    factor = c.steps.sqrt_q**c.ell
    A = np.array([[-3.0, 0, 0, 0], [3, -3, 0, 0], [0, 3, -3, 0], [0, 0, 3, -3]])

    def r_at(rate: float) -> float:
        bound = certify_exponential_bound(A, rate)
        return radius_formula(bound.M, c.norm_B, c.diameter.value, bound.rate, c.timing.tau_min, factor, math.exp)

    for rate in (0.5 * c.rho_used, 0.9 * c.rho_used, 1.1 * c.rho_used, 2.0 * c.rho_used):
        assert r_at(rate) >= c.radii.r * (1 - 1e-4)


def test_radii_recomputed_from_their_formulas(section6_constants: HFOConstants) -> None:
    d = section6_constants.to_dict()
    rate, K = d["rho_used"], d["M"] * d["norm_B"] * d["d_U"] / d["rho_used"]
    paper, sound = d["q"] ** (d["ell"] / 2), min(1.0, d["contraction_factor"]) ** d["ell"]
    assert d["r"] == pytest.approx(K * (2 - math.exp(-rate * d["tau_min"]) + paper), rel=1e-12)
    assert d["r_proof"] == pytest.approx(K * (2 - math.exp(-rate * d["tau_max"]) + paper), rel=1e-12)
    assert d["r_global"] == pytest.approx(K * (2 - math.exp(-2 * rate * d["tau_max"]) + paper), rel=1e-12)
    assert d["r_sound"] == pytest.approx(K * (2 - math.exp(-rate * d["tau_max"]) + sound), rel=1e-12)
    assert d["r_any_input"] == pytest.approx(K, rel=1e-12)
    assert "M_lyapunov" not in d, "M is the one key of the certified M"
    assert d["r_any_input"] < d["r_sound"] < d["r"] < d["r_proof"] < d["r_global"]


def test_certified_upper_bounds_dominate_the_float_radii(section6_constants: HFOConstants) -> None:
    radii = section6_constants.radii
    assert radii.certified
    for name in ("r", "r_proof", "r_global", "r_sound", "r_any_input"):
        value, upper = getattr(radii, name), radii.upper[name]
        # the float value is itself rounded (a few ulps); the upper bound is rigorous
        assert upper >= value * (1 - 1e-14)
        assert upper <= value * (1 + 1e-9)


def test_radius_function_matches_formula_and_finite_differences(section6_constants: HFOConstants) -> None:
    c = section6_constants
    x = np.array([c.rho_used, c.M, c.norm_B, c.diameter.value, 0.35, 0.08, 1.28, 3.0, 0.15])
    r, gradient = radius_function()(*x)
    q = 1 - 2 * 0.35 * 0.08 + 0.35**2 * 1.28**2
    assert float(r) == pytest.approx(c.radii.r, rel=1e-12)
    assert float(r) == pytest.approx(radius_formula(x[1], x[2], x[3], x[0], 0.15, q**1.5, math.exp), rel=1e-14)
    gradient = np.asarray(gradient, dtype=float).ravel()
    for i in range(x.size):
        step = 1e-6 * max(1.0, abs(x[i]))
        up, down = x.copy(), x.copy()
        up[i] += step
        down[i] -= step
        numeric = (float(radius_function()(*up)[0]) - float(radius_function()(*down)[0])) / (2 * step)
        assert gradient[i] == pytest.approx(numeric, rel=1e-5, abs=1e-6)


def test_notes_flag_the_paper_pitfalls(section6_constants: HFOConstants) -> None:
    notes = " ".join(section6_constants.notes)
    assert "defective" in notes and "not in (0, 1)" in notes and "r_proof" in notes


def test_bound_curves(section6_constants: HFOConstants) -> None:
    c = section6_constants
    t = np.linspace(0.0, 60.0, 601)
    late = t >= c.timing.tau_min
    d0 = 2.0
    # the end of the proof of Theorem 1 is its last bound rewritten for the set A of radius r_proof
    np.testing.assert_allclose(
        theorem1_bound(c, t[late], d0),
        state_error_bound(c, t[late], d0 + c.radii.r_proof) - c.radii.r_proof,
        rtol=1e-10,
        atol=1e-8,
    )
    np.testing.assert_allclose(
        theorem2_bound(c, t[late], d0),
        state_error_bound(c, t[late], d0 + c.radii.r_global, theorem=2) - c.radii.r_global,
        rtol=1e-10,
        atol=1e-8,
    )
    assert state_error_bound(c, 1e3, 5.0) == pytest.approx(c.radii.r_proof, rel=1e-12)
    assert state_error_bound(c, 1e3, 5.0, theorem=2) == pytest.approx(c.radii.r_global, rel=1e-12)
    assert state_error_bound(c, 1e3, 5.0, contraction="sound") == pytest.approx(c.radii.r_sound, rel=1e-12)
    assert abs(theorem1_bound(c, 1e3, d0)) < 1e-100
    assert state_error_bound(c, t, d0).shape == t.shape


def test_state_error_bound_holds_along_a_simulation(section6: FOProblem, section6_constants: HFOConstants) -> None:
    arc = simulate(section6, 4.0)
    error = arc.error(section6_constants.x_opt)
    bound = state_error_bound(section6_constants, arc.t, float(error[0]))
    assert np.all(error <= bound)


# -- other plants ----------------------------------------------------------------------------------


def test_symmetric_plant_gets_M_one_at_the_full_rate() -> None:
    Q, _ = np.linalg.qr(np.random.default_rng(2).normal(size=(3, 3)))
    A = Q @ np.diag([-1.0, -2.5, -4.0]) @ Q.T
    c = compute_constants(_problem((A + A.T) / 2))
    assert not c.spectrum.defective and not c.spectrum.strongly_nonnormal
    assert c.M == 1.0 and c.bound.certified
    assert c.rho_used == pytest.approx(c.rho, rel=1e-9) and c.rho_used <= c.rho
    assert c.rho == pytest.approx(1.0, rel=1e-12)
    assert c.peak.value == pytest.approx(1.0, abs=1e-12)


def test_normal_rotation_plant_gets_M_one() -> None:
    c = compute_constants(_problem(np.array([[-1.0, 2.0], [-2.0, -1.0]])))
    assert c.M == 1.0 and c.rho_used == 1.0 and not c.spectrum.defective


def test_semisimple_repeated_eigenvalue_is_not_defective() -> None:
    spectrum = spectral_info(-2.0 * np.eye(3))
    assert not spectrum.defective
    assert (spectrum.algebraic_multiplicity, spectrum.geometric_multiplicity) == (3, 3)


def test_similar_jordan_block_is_numerically_defective() -> None:
    J = np.array([[-3.0, 0, 0], [3, -3, 0], [0, 3, -3]])
    T = np.random.default_rng(0).normal(size=(3, 3))
    spectrum = spectral_info(T @ J @ np.linalg.inv(T))
    assert spectrum.defective and spectrum.slow_condition > 1e8


def test_complex_jordan_pair_is_defective() -> None:
    R = np.array([[-1.0, 2.0], [-2.0, -1.0]])
    spectrum = spectral_info(np.block([[R, np.eye(2)], [np.zeros((2, 2)), R]]))
    assert spectrum.defective and (spectrum.algebraic_multiplicity, spectrum.geometric_multiplicity) == (4, 2)
    spectrum = spectral_info(np.block([[R, np.zeros((2, 2))], [np.zeros((2, 2)), R]]))
    assert not spectrum.defective


def test_failed_certificate_is_never_reported_certified(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def unverified(A, rate, sdp=None, **options):
        bound = certify_exponential_bound(A, rate, sdp, **options)
        return replace(bound, certified=False, method="verification failed (test double)")

    monkeypatch.setattr(constants_module, "certify_exponential_bound", unverified)
    assert main(["constants", str(SECTION6), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["M_certified"] is False and result["r_certified"] is False
    assert result["provenance"]["M"]["certified"] is False
    assert result["provenance"]["r_certified_upper"]["certified"] is False
    assert any("M is NOT certified" in note for note in result["notes"])
    assert main(["constants", str(SECTION6)]) == 0
    out = capsys.readouterr().out
    assert "[certified]" not in out and "NOT certified" in out


def test_non_normal_plant_M_dominates_brute_force_sampling() -> None:
    A = np.array([[-1.0, 20.0], [0.0, -2.0]])
    c = compute_constants(_problem(A))
    assert c.spectrum.strongly_nonnormal or c.spectrum.eigenvector_condition > 10
    assert c.M > 1 and c.bound.certified
    assert _brute_force_sup(A, c.rho_used, t_max=60 / (1 - c.rho_used + 0.02)) <= c.M


def test_sampled_peak_at_t_zero_is_one() -> None:
    peak = sampled_exponential_peak(np.diag([-1.0, -3.0]), 0.5)
    assert peak.value == 1.0 and peak.t == 0.0


def test_q_below_one_makes_the_theorem_applicable() -> None:
    c = compute_constants(_problem(np.diag([-1.0, -2.0]), gamma=0.2))
    assert c.steps.q < 1 and c.steps.q_in_unit_interval and c.theorem1_applies


@pytest.mark.parametrize(
    ("tau_comp", "tau_min", "ell"),
    [(0.05, 0.15, 3), (0.05, 0.149, 2), (0.1, 0.7, 7), (0.3, 0.9, 3), (0.05, 0.2, 4), (0.1, 0.05, 0), (0.1, 0.1, 1)],
)
def test_ell(tau_comp: float, tau_min: float, ell: int) -> None:
    assert timescale_ell(Timing(tau_comp, tau_min, max(tau_min, 1.0))) == ell


def test_assumption2_failure_is_reported() -> None:
    c = compute_constants(_problem(np.diag([-1.0, -2.0]), timing=Timing(0.2, 0.1, 0.3)))
    assert c.ell == 0 and not c.theorem1_applies
    assert any("Assumption 2 fails" in note for note in c.notes)


@pytest.mark.parametrize(
    ("input_set", "diameter", "certified"),
    [
        (Box([-1.0, 0.0], [2.0, 4.0]), 5.0, True),
        (Ball([0.3, -0.2], 0.7), 1.4, True),
        (Polytope(np.vstack([np.eye(2), -np.eye(2)]), np.ones(4)), 2 * math.sqrt(2), True),
        (Polytope(np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]]), np.array([0.0, 0.0, 1.0])), math.sqrt(2), True),
    ],
)
def test_diameter(input_set, diameter: float, certified: bool) -> None:
    A = np.diag([-1.0, -2.0])
    problem = FOProblem(
        Plant(A, np.eye(2)),
        Objective(np.eye(2), np.eye(2), np.ones(2)),
        input_set,
        Timing(0.05, 0.15, 0.2),
        Algorithm(0.2),
    )
    c = compute_constants(problem)
    assert c.diameter.value == pytest.approx(diameter, rel=1e-12)
    assert c.diameter.exact
    assert c.radii.certified is certified
    assert c.radii.upper["r"] >= c.radii.r * (1 - 1e-14)


def test_non_hurwitz_plant_is_rejected() -> None:
    with pytest.raises(ProblemError, match="not Hurwitz.*Assumption 1 fails"):
        spectral_info(np.array([[0.5, 0.0], [1.0, -1.0]]))
    with pytest.raises(ProblemError, match="singular"):
        compute_constants(_problem(np.array([[0.0, 0.0], [1.0, -1.0]])))


# -- the command ------------------------------------------------------------------------------------


def test_cli_constants_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["constants", str(SECTION6), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert CONTRACT_KEYS <= result.keys()
    assert result["defective"] is True and result["M_certified"] is True
    assert result["rho_used"] < result["rho"] == pytest.approx(3.0)
    assert result["ell"] == 3 and result["q_in_unit_interval"] is False
    for key in ("rho", "M", "q", "L", "r", "d_U"):
        assert {"method", "certified"} <= result["provenance"][key].keys()


def test_cli_constants_human(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["constants", str(SECTION6)]) == 0
    out = capsys.readouterr().out
    assert "rho_used" in out and "[certified]" in out and "does NOT apply" in out


@pytest.mark.parametrize(("first_row", "message"), [("0.5, 0.0", "not Hurwitz"), ("0.0, 0.0", "singular")])
def test_cli_constants_rejects_bad_plants(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], first_row: str, message: str
) -> None:
    text = SECTION6.read_text().replace("A = [[-3.0, 0.0,", f"A = [[{first_row},", 1)
    assert text != SECTION6.read_text()
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["constants", str(path), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hfo: error:") and message in lines[0]


# -- large plants (no SDP, no exact rationals) ---------------------------------------------------


def _banded(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = -np.diag(rng.uniform(1.0, 3.0, size=n))
    for k in (1, 2, 3):
        A += np.diag(rng.normal(size=n - k), k)
    return A


@pytest.fixture(scope="module")
def banded_constants() -> HFOConstants:
    return compute_constants(_problem(_banded(24, seed=1)))


def test_large_plant_M_dominates_dense_sampling(banded_constants: HFOConstants) -> None:
    c = banded_constants
    A = _banded(24, seed=1)
    assert c.bound.certified and c.radii.certified and c.bound.P is None
    assert "grid bound" in c.bound.method and "sampled peak" in c.choice.method
    assert _brute_force_sup(A, c.rho_used, t_max=40.0, points=2001) <= c.M
    assert c.peak.value <= c.M <= 1.1 * c.peak.value


def test_large_plant_r_is_close_to_the_best_sampled_r(banded_constants: HFOConstants) -> None:
    # independent: ||e^(At)|| on a dense grid once; for each rate the sampled sup of ||e^(At)|| e^(rate t)
    c = banded_constants
    A = _banded(24, seed=1)
    times = np.linspace(0.0, 80.0, 4001)
    step = scipy.linalg.expm(A * (times[1] - times[0]))
    power, norms = np.eye(24), []
    for _ in times:
        norms.append(np.linalg.norm(power, 2))
        power = step @ power
    norms = np.array(norms)
    factor = c.steps.sqrt_q**c.ell

    def r_at(rate: float) -> float:
        M = float(np.max(norms * np.exp(rate * times)))
        return radius_formula(M, c.norm_B, c.diameter.value, rate, c.timing.tau_min, factor, math.exp)

    best = min(r_at(ratio * c.rho) for ratio in np.linspace(0.02, 0.9, 89))
    assert best <= c.radii.r <= 1.3 * best


def test_large_symmetric_plant_gets_M_one_without_an_sdp() -> None:
    n = 40
    A = (n / 4) * (np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1))
    c = compute_constants(_problem(A))
    assert c.M == 1.0 and c.bound.certified and c.radii.certified and c.peak.value == 1.0
    assert c.rho * (1 - 1e-4) <= c.rho_used <= c.rho


def test_a_loose_certificate_on_a_slow_tail_is_retried_at_a_smaller_rate() -> None:
    """Seven lightly damped non-normal oscillators (n = 14 > EXACT_STATES, rho = 0.01): at
    rho' = 0.995 rho the grid bound runs out of steps on the slow tail and only a loose Lyapunov bound
    certifies (the old result); the retry at a smaller rate certifies the grid bound, which lies above the
    exact norms of a dense grid and gives a smaller r."""
    from hfo_analysis.constants import RateChoice, _certify_choice, exponential_samples, radius_formula

    blocks = [np.array([[-0.01 * (1 + k / 7), 2.0 * (1 + k / 3)], [-0.4, -0.01 * (1 + k / 7)]]) for k in range(7)]
    T = np.eye(14) + 0.1 * np.random.default_rng(0).standard_normal((14, 14))
    A = T @ scipy.linalg.block_diag(*blocks) @ np.linalg.inv(T)
    spectrum = spectral_info(A)
    choice = RateChoice(0.995 * spectrum.rho, 0.995, 10.0, 0.0, 0, "test")
    tau, factor = 0.15, 0.5
    first = certify_exponential_bound(A, choice.rate)
    bound, attempts = _certify_choice(A, choice, exponential_samples(A, spectrum), tau, factor)
    assert bound.certified and "grid bound" in bound.method and attempts
    times = np.linspace(0.0, 200.0, 4001)
    step = scipy.linalg.expm((A + bound.rate * np.eye(14)) * times[1])
    power, dense = np.eye(14), 1.0
    for _ in times[1:]:
        power = step @ power
        dense = max(dense, float(np.linalg.norm(power, 2)))
    assert dense <= bound.M <= 1.05 * dense

    def r(M: float, rate: float) -> float:
        return radius_formula(M, 1.0, 1.0, rate, tau, factor, math.exp)

    assert r(bound.M, bound.rate) < 0.5 * r(first.M, first.rate)


def test_after_the_grid_bound_ran_out_the_next_rate_reaches_its_tail() -> None:
    """_next_rate after a grid bound that ran out at T: the largest rate whose settling time (found here
    by a dense scan of rates over the same samples) fits REACH_FRACTION T, and the grid bound at that rate
    is certified within 1 % of the dense sampled peak."""
    from dataclasses import replace

    from hfo_analysis.certify import ExponentialSamples, grid_exponential_bound
    from hfo_analysis.constants import LOOSE_STEP, REACH_FRACTION, _next_rate

    blocks = [np.array([[-0.01 * (1 + k / 4), 2.0 * (1 + k / 3)], [-0.4, -0.01 * (1 + k / 4)]]) for k in range(4)]
    T = np.eye(8) + 0.1 * np.random.default_rng(0).standard_normal((8, 8))
    A = T @ scipy.linalg.block_diag(*blocks) @ np.linalg.inv(T)
    rho = spectral_info(A).rho
    samples = ExponentialSamples(A, 0.05)
    failed = grid_exponential_bound(A, 0.99 * rho, max_steps=3000)
    assert not failed.certified and math.isfinite(failed.exhausted_at)
    following = _next_rate(0.99 * rho, 0.99 * rho, failed, samples, False)
    reach = REACH_FRACTION * failed.exhausted_at
    dense = [
        rate for rate in np.linspace(0.5 * rho, LOOSE_STEP * 0.99 * rho, 120) if samples.settling_time(rate) <= reach
    ]
    assert samples.settling_time(following) <= reach and following >= max(dense)
    bound = grid_exponential_bound(A, following, max_steps=3000)
    times = np.linspace(0.0, failed.exhausted_at, 8001)
    step = scipy.linalg.expm((A + following * np.eye(8)) * times[1])
    power, peak = np.eye(8), 1.0
    for _ in times[1:]:
        power = step @ power
        peak = max(peak, float(np.linalg.norm(power, 2)))
    assert bound.certified and peak <= bound.M <= 1.01 * peak
    # without a run-out time, the next of RATE_SHRINKS
    assert _next_rate(rho, rho, replace(failed, exhausted_at=math.nan), samples, False) == 0.99 * rho


@pytest.mark.parametrize(
    ("gamma", "mu", "L"), [(1e-18, 1.0, 1e9), (0.35, 0.08, 1.28), (0.09, 0.08, 1.28), (0.5, 2.0, 2.0)]
)
def test_q_in_unit_interval_agrees_with_exact_rationals(gamma: float, mu: float, L: float) -> None:
    """q = 1 - 2 gamma mu + gamma^2 L^2 in exact rationals against the float decision: a cascade's
    gamma = 1 / L^2 with L = 1e9 has q = 1 - 1e-18 < 1, which the float q rounds to 1."""
    from fractions import Fraction

    from hfo_analysis.constants import lemma3_q, lemma3_q_in_unit_interval, step_size_analysis

    g, m, ell = Fraction(gamma), Fraction(mu), Fraction(L)
    exact = 1 - 2 * g * m + g**2 * ell**2
    assert lemma3_q_in_unit_interval(gamma, mu, L) == (0 < exact < 1)
    assert lemma3_q(gamma, mu, L) == pytest.approx(float(exact), rel=1e-15, abs=0)
    steps = step_size_analysis(np.array([[mu]]), np.array([[1.0]]), np.array([[math.sqrt(L - mu)]]), gamma)
    assert steps.q_in_unit_interval == (0 < exact < 1)
    assert steps.one_minus_q == pytest.approx(float(1 - exact), rel=1e-9)
