"""Exact verification primitives and the Lyapunov certificate of Theorem 1's exponential bound."""

from __future__ import annotations

import math
from fractions import Fraction

import flint
import numpy as np
import pytest
import scipy.linalg

from hfo_analysis import certify
from hfo_analysis.certify import (
    ExponentialSamples,
    LyapunovSDP,
    RealModalForm,
    _shift_square,
    arb_eigenvalue_lower,
    arb_matrix,
    arb_norm_upper,
    arb_upper,
    as_fmpq_mat,
    certify_exponential_bound,
    certify_lyapunov_bound,
    dc_gain_enclosure,
    exact_dc_gain,
    exponential_enclosure,
    float_down,
    float_up,
    fmpq_to_float,
    generalized_eigenvalue_upper,
    grid_exponential_bound,
    identity_fmpq_mat,
    is_positive_definite_exact,
    is_positive_definite_float,
    is_positive_semidefinite_exact,
    log_norm_upper,
    lyapunov_equation_bound,
    norm_estimate,
    spectral_norm_bound,
    spectral_norm_upper,
    sqrt_upper,
    symmetric_bounds_float,
    symmetric_eigenvalue_bounds,
    verify_lyapunov_certificate,
)
from hfo_analysis.errors import CertificationError

#: The Section VI matrix: one 4 x 4 Jordan block at -3.
JORDAN = np.array([[-3.0, 0, 0, 0], [3, -3, 0, 0], [0, 3, -3, 0], [0, 0, 3, -3]])


def _random_symmetric(rng: np.random.Generator, n: int, negative: int) -> np.ndarray:
    """A symmetric matrix with ``negative`` eigenvalues in [-2, -0.1] and the rest in [0.1, 2]."""
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    magnitudes = rng.uniform(0.1, 2.0, size=n)
    signs = np.array([-1.0] * negative + [1.0] * (n - negative))
    S = Q @ np.diag(signs * magnitudes) @ Q.T
    return (S + S.T) / 2


def _sampled_sup(A: np.ndarray, rate: float, t_max: float, points: int = 4001) -> float:
    """Brute force: max of ||expm(A t)|| e^{rate t} over a uniform grid, by powers of one scipy expm
    and SVD norms (independent of the module)."""
    step = scipy.linalg.expm((A + rate * np.eye(A.shape[0])) * (t_max / (points - 1)))
    powers = [np.eye(A.shape[0])]
    for _ in range(points - 1):
        powers.append(step @ powers[-1])
    return float(np.max(np.linalg.norm(np.array(powers), 2, axis=(1, 2))))


# -- exact definiteness ----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(12))
def test_exact_definiteness_agrees_with_numpy_eigenvalues(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 7))
    negative = int(rng.integers(0, 2)) * int(rng.integers(1, n + 1))
    S = _random_symmetric(rng, n, negative)
    expected = bool(np.linalg.eigvalsh(S)[0] > 0)
    assert expected == (negative == 0)
    assert is_positive_definite_exact(as_fmpq_mat(S)) is expected
    assert is_positive_semidefinite_exact(as_fmpq_mat(S)) is expected


def test_semidefinite_test_accepts_exactly_singular_matrices() -> None:
    v = np.array([[1.0], [2.0], [-3.0]])
    rank_one = as_fmpq_mat(v @ v.T)
    assert is_positive_semidefinite_exact(rank_one)
    assert not is_positive_definite_exact(rank_one)
    assert not is_positive_semidefinite_exact(-rank_one)
    assert is_positive_semidefinite_exact(as_fmpq_mat(np.zeros((3, 3))))
    # zero diagonal entry with a non-zero off-diagonal entry: indefinite
    assert not is_positive_semidefinite_exact(as_fmpq_mat(np.array([[1.0, 1.0, 0], [1.0, 1.0, 1.0], [0, 1.0, 0]])))


def test_definiteness_tests_reject_non_symmetric_matrices() -> None:
    M = as_fmpq_mat(np.array([[2.0, 1.0], [0.0, 2.0]]))
    assert not is_positive_definite_exact(M)
    assert not is_positive_semidefinite_exact(M)


def test_exactness_decides_what_floats_cannot() -> None:
    # 1 + 2^-60 is not a float, but the rational test sees the tiny positive pivot.
    tiny = flint.fmpq(1, 2**60)
    S = flint.fmpq_mat([[1, 1], [1, 1 + tiny]])
    assert is_positive_definite_exact(S)
    assert not is_positive_definite_exact(flint.fmpq_mat([[1, 1], [1, 1 - tiny]]))


# -- outward rounding ------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [Fraction(1, 3), Fraction(2), Fraction(10**20 + 1, 7), Fraction(0)])
def test_float_rounding_is_outward(value: Fraction) -> None:
    assert Fraction(float_up(value)) >= value
    assert Fraction(float_down(value)) <= value
    assert float_up(value) - float_down(value) <= 2 * math.ulp(float(value)) + 1e-300


@pytest.mark.parametrize("value", [Fraction(2), Fraction(1, 3), Fraction(9), Fraction(10**30 + 7, 3)])
def test_sqrt_upper_is_a_tight_upper_bound(value: Fraction) -> None:
    bound = sqrt_upper(value)
    assert Fraction(bound) ** 2 >= value
    assert bound <= math.sqrt(float(value)) * (1 + 1e-15)


def test_arb_upper_bounds_every_point_of_the_ball() -> None:
    with flint.ctx.workprec(53):
        ball = flint.arb(1).exp()
    upper = arb_upper(ball)
    assert upper >= math.e
    assert arb_upper(flint.arb("inf")) == math.inf


def test_symmetric_eigenvalue_bounds_bracket_the_spectrum() -> None:
    S = _random_symmetric(np.random.default_rng(3), 5, 2)
    low, high = symmetric_eigenvalue_bounds(as_fmpq_mat(S))
    eigenvalues = np.linalg.eigvalsh(S)
    assert fmpq_to_float(low) <= eigenvalues[0] and fmpq_to_float(high) >= eigenvalues[-1]
    assert abs(fmpq_to_float(low) - eigenvalues[0]) < 1e-9 and abs(fmpq_to_float(high) - eigenvalues[-1]) < 1e-9
    with pytest.raises(CertificationError, match="not symmetric"):
        symmetric_eigenvalue_bounds(as_fmpq_mat(np.array([[1.0, 2.0], [0.0, 1.0]])))


def test_spectral_norm_upper_bound() -> None:
    rng = np.random.default_rng(5)
    for shape in ((4, 1), (3, 2), (2, 5)):
        B = rng.normal(size=shape)
        bound = spectral_norm_upper(B)
        assert bound.certified
        assert np.linalg.norm(B, 2) <= bound.value <= np.linalg.norm(B, 2) * (1 + 1e-9)
    assert spectral_norm_upper(np.array([[3.0], [0.0], [0.0], [0.0]])).value == 3.0


def test_exact_dc_gain_matches_numpy() -> None:
    rng = np.random.default_rng(7)
    A = rng.normal(size=(4, 4)) - 4 * np.eye(4)
    B, Psi = rng.normal(size=(4, 2)), rng.normal(size=(3, 4))
    H = exact_dc_gain(A, B, Psi)
    H_float = np.array([[fmpq_to_float(H[i, k]) for k in range(2)] for i in range(3)])
    np.testing.assert_allclose(H_float, -Psi @ np.linalg.solve(A, B), rtol=1e-12, atol=1e-14)
    with pytest.raises(CertificationError, match="singular"):
        exact_dc_gain(np.zeros((2, 2)), np.ones((2, 1)), np.eye(2))


def test_exact_dc_gain_of_a_plant_asked_again_is_a_fresh_exact_copy() -> None:
    """The second call returns the same exact H (A (A^-1 B) = B checked in rationals) as a copy that the caller
    may change; a Fortran-ordered A and a changed entry are keyed by their values."""
    rng = np.random.default_rng(8)
    A = rng.normal(size=(5, 5)) - 5 * np.eye(5)
    B, Psi = rng.normal(size=(5, 2)), np.eye(5)
    first = exact_dc_gain(A, B, Psi)
    first[0, 0] = 12345
    again = exact_dc_gain(np.asfortranarray(A), B, Psi)
    assert as_fmpq_mat(A) * (-again) == as_fmpq_mat(B)
    changed = A.copy()
    changed[0, 1] += 1.0
    assert as_fmpq_mat(changed) * (-exact_dc_gain(changed, B, Psi)) == as_fmpq_mat(B)


# -- the Lyapunov certificate ----------------------------------------------------------------------


def test_lyapunov_sdp_is_dpp_and_kappa_grows_with_the_rate() -> None:
    sdp = LyapunovSDP(JORDAN)
    assert sdp.problem.is_dpp()
    kappas = [sdp.solve(rate).kappa for rate in (0.9, 1.5, 2.1)]
    assert kappas[0] < kappas[1] < kappas[2]
    assert not sdp.solve(3.5).solved  # beyond rho = 3: infeasible


def test_gain_sdp_beats_the_open_loop_and_its_ray_keeps_the_bound() -> None:
    """With B, the SDP minimises cond(Q) over all gains: its kappa is at most that of K = 0 (the
    SDP without B), and K = -sigma_min B^T Q^-1 has a sampled sup ||e^{(A + B K) t}|| e^{rate t}
    (brute force, independent of the SDP) at most sqrt(kappa)."""
    from hfo_analysis.design import RATE_MARGIN, sigma_min

    B = np.array([[1.0], [0.0], [0.0], [0.0]])
    gains, analysis = LyapunovSDP(JORDAN, B), LyapunovSDP(JORDAN)
    assert gains.problem.is_dpp()
    for rate in (1.0, 2.5, 4.0):
        solution = gains.solve((1 + RATE_MARGIN) * rate)  # as the design: a finite sigma certifies the rate
        assert solution.solved
        assert solution.kappa <= analysis.solve((1 + RATE_MARGIN) * rate).kappa * (1 + 1e-6)  # inf beyond rho = 3
        sigma = sigma_min(JORDAN, B, solution.P, rate)
        assert math.isfinite(sigma)
        K = -sigma * B.T @ np.linalg.inv(solution.P)
        sampled = _sampled_sup(JORDAN + B @ K, rate, t_max=20.0 / rate, points=2001)
        assert sampled <= math.sqrt(solution.kappa) * (1 + 1e-4)


@pytest.mark.parametrize("rate", [0.5, 1.2, 2.0, 2.5])
def test_lyapunov_bound_dominates_brute_force_sampling(rate: float) -> None:
    bound = certify_lyapunov_bound(JORDAN, rate)
    assert bound.certified
    assert rate * (1 - 1e-3) <= bound.rate <= rate
    assert _sampled_sup(JORDAN, bound.rate, t_max=40 / (3 - bound.rate)) <= bound.M
    check = verify_lyapunov_certificate(JORDAN, bound.P, bound.rate, bound.kappa, bound.lower)
    assert check.holds, check.detail
    assert bound.M**2 >= bound.kappa / bound.lower


@pytest.mark.parametrize("seed", range(4))
def test_certified_bound_on_random_non_normal_matrices(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = 4
    T = rng.normal(size=(n, n))
    A = T @ np.diag(-rng.uniform(0.5, 3.0, size=n)) @ np.linalg.inv(T)
    rho = float(-np.max(np.linalg.eigvals(A).real))
    bound = certify_exponential_bound(A, 0.8 * rho)
    assert bound.certified
    assert _sampled_sup(A, bound.rate, t_max=60 / (rho - bound.rate)) <= bound.M


@pytest.mark.parametrize("rate", [1.2, 2.0, 2.5])
def test_certified_bound_is_the_smaller_of_grid_and_lyapunov(rate: float) -> None:
    """Small plants: the certified M is at most the exactly verified Lyapunov M and at least the
    brute-force sampled supremum; on the non-normal Jordan chain the grid bound wins, within 1 %."""
    sampled = _sampled_sup(JORDAN, rate, t_max=40 / (3 - rate))
    bound = certify_exponential_bound(JORDAN, rate, estimate=sampled)  # the estimate sizes the grid steps
    lyapunov = certify_lyapunov_bound(JORDAN, rate)
    assert bound.certified and lyapunov.certified
    assert sampled <= bound.M <= lyapunov.M
    assert bound.M <= 1.01 * sampled < lyapunov.M


def test_tampered_certificates_are_rejected() -> None:
    bound = certify_lyapunov_bound(JORDAN, 1.5)
    P, rate, kappa, lower = bound.P, bound.rate, bound.kappa, bound.lower
    assert verify_lyapunov_certificate(JORDAN, P, rate, kappa, lower).holds
    scaled = verify_lyapunov_certificate(JORDAN, 0.5 * P, rate, kappa, 1)
    assert not scaled.lower and not scaled.holds and "P >= lower I" in scaled.detail
    too_fast = verify_lyapunov_certificate(JORDAN, P, 3.5, kappa, lower)
    assert not too_fast.decay and not too_fast.holds
    too_small = verify_lyapunov_certificate(JORDAN, P, rate, 0.5 * kappa, lower)
    assert not too_small.upper and not too_small.holds
    asymmetric = P.copy()
    asymmetric[0, 1] += 1e-3
    assert not verify_lyapunov_certificate(JORDAN, asymmetric, rate, kappa, lower).holds


def test_identity_certificate_for_a_symmetric_matrix() -> None:
    A = np.diag([-1.0, -2.0, -5.0])
    bound = certify_exponential_bound(A, 1.0)
    assert bound.certified and bound.M == 1.0 and bound.rate == 1.0
    Q, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))
    rotated = Q @ A @ Q.T
    rotated = (rotated + rotated.T) / 2
    rho = float(-np.max(np.linalg.eigvalsh(rotated)))
    bound = certify_exponential_bound(rotated, rho)
    assert bound.certified and bound.M == 1.0 and bound.rate >= rho * (1 - 1e-9)


def test_uncertifiable_rate_is_reported_not_certified() -> None:
    bound = certify_exponential_bound(JORDAN, 3.0)  # defective: no finite M at rho = 3
    assert not bound.certified
    assert "not" in bound.method.lower()


# -- rigorous floating-point checks and the grid bound (large plants) ----------------------------


def _banded(n: int, seed: int = 0) -> np.ndarray:
    """-diag(U(1, 3)) plus three random super-diagonals: non-normal, transient peaking."""
    rng = np.random.default_rng(seed)
    A = -np.diag(rng.uniform(1.0, 3.0, size=n))
    for k in (1, 2, 3):
        A += np.diag(rng.normal(size=n - k), k)
    return A


@pytest.mark.parametrize("seed", range(6))
def test_float_definiteness_agrees_with_numpy_eigenvalues(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    negative = int(rng.integers(0, 2))
    S = _random_symmetric(rng, n, negative)
    assert is_positive_definite_float(S) is (negative == 0)


def test_float_definiteness_rejects_a_tiny_negative_eigenvalue() -> None:
    rng = np.random.default_rng(11)
    Q, _ = np.linalg.qr(rng.normal(size=(30, 30)))
    for smallest in (-1e-12, -1e-15, 0.0):
        S = Q @ np.diag(np.r_[smallest, rng.uniform(0.5, 2.0, size=29)]) @ Q.T
        S = (S + S.T) / 2
        assert not is_positive_definite_float(S)
    S = Q @ np.diag(np.r_[1e-6, rng.uniform(0.5, 2.0, size=29)]) @ Q.T
    S = (S + S.T) / 2
    assert is_positive_definite_float(S)
    assert not is_positive_definite_float(S, radius=2e-6)  # a perturbation of norm 2e-6 can break it
    assert not is_positive_definite_float(S + np.triu(np.full(S.shape, 1e-3), 1))  # not symmetric


def test_float_definiteness_matches_the_exact_test_near_the_boundary() -> None:
    rng = np.random.default_rng(5)
    S = _random_symmetric(rng, 6, 0)
    lowest = float(np.linalg.eigvalsh(S)[0])
    for shift in (lowest * (1 - 1e-6), lowest * (1 + 1e-6)):
        shifted = S - shift * np.eye(6)
        exact = is_positive_definite_exact(as_fmpq_mat(shifted))
        assert (not is_positive_definite_float(shifted)) or exact  # never a false positive


def test_symmetric_bounds_and_spectral_norm_bound_enclose_numpy() -> None:
    rng = np.random.default_rng(8)
    S = _random_symmetric(rng, 25, 3)
    low, high = symmetric_bounds_float(S)
    eigenvalues = np.linalg.eigvalsh(S)
    assert low <= eigenvalues[0] <= low + 1e-9 and high - 1e-9 <= eigenvalues[-1] <= high
    X = rng.normal(size=(40, 30))
    norm = np.linalg.norm(X, 2)
    assert norm <= spectral_norm_bound(X, norm) <= norm * (1 + 1e-6)
    assert norm <= spectral_norm_bound(X, 0.9 * norm) <= norm * (1 + 1e-6)  # a bad estimate: SVD retry
    assert spectral_norm_bound(X) >= np.linalg.norm(X, "fro")


def test_log_norm_upper_and_exponential_enclosure() -> None:
    A = _banded(20)
    mu = float(np.linalg.eigvalsh((A + A.T) / 2)[-1])
    assert mu <= log_norm_upper(A) <= mu + 1e-9
    E, error = exponential_enclosure(A, 0.05)
    assert np.linalg.norm(E - scipy.linalg.expm(A * 0.05), 2) <= max(error, 1e-15) * 10 and error < 1e-13


@pytest.mark.parametrize(("n", "ratio"), [(20, 0.3), (20, 0.6), (30, 0.45)])
def test_grid_bound_dominates_dense_sampling_and_is_close_to_it(n: int, ratio: float) -> None:
    A = _banded(n, seed=n)
    rho = float(-np.max(np.linalg.eigvals(A).real))
    rate = ratio * rho
    bound = grid_exponential_bound(A, rate)
    assert bound.certified and bound.rate == rate
    times = np.linspace(0.0, 60.0, 3001)
    step = scipy.linalg.expm((A + rate * np.eye(n)) * (times[1] - times[0]))
    power, sampled = np.eye(n), []
    for _ in times:
        sampled.append(np.linalg.norm(power, 2))
        power = step @ power
    assert max(sampled) <= bound.M <= 1.01 * max(sampled)


def test_grid_bound_of_a_stiff_non_normal_loop_is_sound_and_tight() -> None:
    """Section VI pre-fed by a gain with a pole at -131 (a long plateau of the weighted norm, where
    the chord bound between grid points matters): above a dense brute-force sampling, within 1 %."""
    B = np.array([[3.0], [0.0], [0.0], [0.0]])
    A = JORDAN + B @ np.array([[-43.628, -38.1658, -18.7482, -6.4736]])
    rate = 2.23
    sampled = _sampled_sup(A, rate, t_max=6.0, points=6001)
    bound = grid_exponential_bound(A, rate, estimate=sampled)
    assert bound.certified and sampled <= bound.M <= 1.01 * sampled


def test_grid_bound_of_a_stiff_loop_with_a_slow_tail() -> None:
    """||A|| ~ 6e3 (a fast non-normal pair at -900, -1100) beside a slow non-normal pair at -0.4: h ~ 1 / ||A||
    while the tail needs t ~ 20. The long steps (bounded by what is proved on [0, t], enclosed directly)
    certify it within 1 % of a dense brute-force sampling (the 16 squared levels alone ran out of 5000 products)."""
    A = np.zeros((6, 6))
    A[:2, :2] = [[-0.4, 3.0], [0.0, -0.5]]
    A[2:4, 2:4] = [[-900.0, 6000.0], [0.0, -1100.0]]
    A[4:, 4:] = [[-2.0, 10.0], [-10.0, -2.0]]
    A[1, 2], A[3, 4], A[0, 5] = 50.0, 20.0, 1.0
    T = np.eye(6) + 0.05 * np.random.default_rng(1).standard_normal((6, 6))
    A = T @ A @ np.linalg.inv(T)
    rate = 0.6 * float(-np.max(np.linalg.eigvals(A).real))
    times = np.concatenate([np.linspace(0.0, 0.05, 2001), np.linspace(0.05, 40.0, 8001)[1:]])
    dense = max(float(np.linalg.norm(scipy.linalg.expm(A * t), 2)) * math.exp(rate * t) for t in times)
    bound = grid_exponential_bound(A, rate, estimate=dense)
    assert bound.certified and dense <= bound.M <= 1.01 * dense


def test_grid_bound_of_a_normal_matrix_is_one() -> None:
    Q, _ = np.linalg.qr(np.random.default_rng(4).normal(size=(20, 20)))
    A = Q @ np.diag(-np.linspace(1.0, 5.0, 20)) @ Q.T
    bound = certify_exponential_bound((A + A.T) / 2, 0.999)
    assert bound.certified and bound.M == 1.0 and bound.rate >= 0.999 * (1 - 1e-4)
    grid = grid_exponential_bound((A + A.T) / 2, 0.5)
    assert grid.certified and grid.M == 1.0


def test_large_plant_certificate_takes_no_sdp_and_is_sound() -> None:
    A = _banded(16, seed=2)
    rho = float(-np.max(np.linalg.eigvals(A).real))
    with pytest.raises(CertificationError, match="EXACT_STATES"):
        LyapunovSDP(A)
    bound = certify_exponential_bound(A, 0.4 * rho)
    assert bound.certified and bound.P is None
    assert _sampled_sup(A, bound.rate, t_max=40.0, points=801) <= bound.M


@pytest.mark.parametrize("n", [5, 30, 41])
def test_norm_estimate_matches_the_svd(n: int) -> None:
    """Exact (Gram eigenvalues) up to SAMPLE_BATCH_STATES = 40 states, power iteration above: against
    numpy's SVD, on a matrix whose two top singular values nearly coincide (power iteration stalls)."""
    rng = np.random.default_rng(n)
    U, _ = np.linalg.qr(rng.normal(size=(n, n)))
    V, _ = np.linalg.qr(rng.normal(size=(n, n)))
    X = U @ np.diag(np.r_[3.0, 3.0 - 1e-6, rng.uniform(0.1, 2.0, n - 2)]) @ V.T
    value, _ = norm_estimate(X, rng.normal(size=n), tolerance=1e-8)
    exact = float(np.linalg.svd(X, compute_uv=False)[0])
    assert value == pytest.approx(exact, rel=1e-12 if n <= 40 else 1e-6)
    assert norm_estimate(np.full((3, 3), np.inf), np.ones(3))[0] == math.inf


def _oscillators(count: int, damping: float, seed: int = 0) -> np.ndarray:
    """``count`` lightly damped 2 x 2 oscillators (frequencies 1-3), mixed by a non-orthogonal basis."""
    blocks = [
        np.array([[-damping * (1 + k / count), 2.0 * (1 + k / 3)], [-0.4, -damping * (1 + k / count)]])
        for k in range(count)
    ]
    T = np.eye(2 * count) + 0.1 * np.random.default_rng(seed).standard_normal((2 * count, 2 * count))
    return T @ scipy.linalg.block_diag(*blocks) @ np.linalg.inv(T)


def test_settling_time_is_the_first_sample_time_at_or_below_one() -> None:
    """Against a direct evaluation of ||expm(A t_k)|| e^{rate t_k} (SVD) at the samples' own times."""
    A = _oscillators(3, 0.05)
    rho = float(-np.max(np.linalg.eigvals(A).real))
    samples = ExponentialSamples(A, 0.05)
    for ratio in (0.5, 0.9):
        rate = ratio * rho
        settling = samples.settling_time(rate)
        times = np.array(samples.times)
        index = int(np.flatnonzero(times == settling)[0])
        weighted = [
            float(np.linalg.norm(scipy.linalg.expm(A * t), 2)) * math.exp(rate * t) for t in times[1 : index + 1]
        ]
        assert weighted[-1] <= 1.0 + 1e-9 and all(value > 1.0 - 1e-9 for value in weighted[:-1])
    assert samples.settling_time(0.9 * rho) > samples.settling_time(0.5 * rho)


def test_grid_bound_gives_up_early_on_a_tail_out_of_reach() -> None:
    """At rho' = 0.997 rho of lightly damped oscillators the tail needs far more than 3000 products: with
    the sampled settling time the bound stops at its second pace check, and the time it predicts to
    reach lies within a factor 2 of where the full run of its 3000 products does end."""
    A = _oscillators(4, 0.01)
    rho = float(-np.max(np.linalg.eigvals(A).real))
    rate = 0.997 * rho
    samples = ExponentialSamples(A, 0.05)
    settling = samples.settling_time(rate)
    times, weighted = samples.weighted(rate)
    estimate = float(np.max(weighted[times <= settling]))
    full = grid_exponential_bound(A, rate, estimate=estimate, max_steps=3000)
    early = grid_exponential_bound(A, rate, estimate=estimate, max_steps=3000, settling=settling)
    assert not full.certified and not early.certified and "out of reach" in early.method
    assert math.isfinite(full.exhausted_at) and settling > full.exhausted_at
    assert 0.5 * full.exhausted_at <= early.exhausted_at <= 2.0 * full.exhausted_at


def test_grid_steps_grow_with_the_headroom_on_a_slow_oscillating_tail() -> None:
    """At rho' = 0.99 rho of four lightly damped oscillators the weighted norm oscillates for t ~ 2000 below its
    early peak: the chord bound's steps take a share of the headroom, so the bound certifies within the
    default 5000 products (the fixed slack alone needs more), and lies above the exact norms of a dense grid
    (SVD, 50,000 points), within 1 %."""
    A = _oscillators(4, 0.01)
    rate = 0.99 * float(-np.max(np.linalg.eigvals(A).real))
    samples = ExponentialSamples(A, 0.05)
    times, weighted = samples.weighted(rate)
    bound = grid_exponential_bound(A, rate, estimate=float(np.max(weighted[times <= samples.settling_time(rate)])))
    assert bound.certified
    dense = _sampled_sup(A, rate, t_max=2500.0, points=50001)
    assert dense <= bound.M <= 1.01 * dense


def test_real_modal_form_reproduces_the_matrix_exponential() -> None:
    """e^{At} v and e^{At}^T v of the real modal form against scipy's expm, for a random A with real
    eigenvalues and complex pairs (50 states), at times from 0 to 20."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(50, 50)) / 7 - 1.5 * np.eye(50)
    eigenvalues = np.linalg.eigvals(A)
    assert np.any(eigenvalues.imag != 0) and np.any(eigenvalues.imag == 0)
    modal = RealModalForm.of(A)
    assert modal is not None
    v = rng.normal(size=50)
    for t in (0.0, 0.3, 2.0, 20.0):
        E = scipy.linalg.expm(A * t)
        operator = modal.exponential(t)
        assert np.linalg.norm(operator @ v - E @ v) <= 1e-11 * np.linalg.norm(E) * np.linalg.norm(v)
        assert np.linalg.norm(operator.T @ v - E.T @ v) <= 1e-11 * np.linalg.norm(E) * np.linalg.norm(v)


def test_real_modal_form_declines_a_defective_matrix() -> None:
    """A Jordan block has no eigenvector basis: the samples keep their matrix products."""
    A = -np.eye(45) + np.diag(np.ones(44), 1)
    assert RealModalForm.of(A) is None


def test_modal_samples_agree_with_exact_norms(monkeypatch: pytest.MonkeyPatch) -> None:
    """Above MODAL_STATES (lowered here to 40) the samples of ||e^{At}|| of a diagonalisable A come from its modal
    form; against exact norms of powers of one scipy expm (SVD) at the same times: lower bounds up to rounding
    (power iteration), with the same peak within 1e-4."""
    monkeypatch.setattr(certify, "MODAL_STATES", 40)
    A = _oscillators(25, 0.05)
    assert RealModalForm.of(A) is not None
    samples = ExponentialSamples(A, 0.05)
    assert samples.modal is not None
    samples.peak(0.5 * float(-np.max(np.linalg.eigvals(A).real)))
    step, power = scipy.linalg.expm(A * 0.05), np.eye(50)
    exact = [1.0]
    for _ in samples.times[1:]:
        power = step @ power
        exact.append(float(np.linalg.norm(power, 2)))
    sampled, exact = np.array(samples.norms), np.array(exact)
    assert sampled.size > 100 and np.all(sampled <= exact * (1 + 1e-9))
    assert sampled.max() >= (1 - 1e-4) * exact.max()


def test_shift_square_error_bound_holds_for_a_large_diagonal() -> None:
    """fl((A + rate I)^2) against the exact square in rationals, where the diagonal entries are large next to
    the rate (the rounding of a_ii + rate is then far above u rate)."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 6)) - 1e3 * np.diag(rng.uniform(1, 2, size=6))
    rate = 0.0470075
    norm_shift = (np.linalg.norm(A, 2) + rate) * (1 + 1e-12)
    square, error = _shift_square(A, rate, norm_shift)
    shift = [[Fraction(A[i, j]) + (Fraction(rate) if i == j else 0) for j in range(6)] for i in range(6)]
    exact = [[sum(shift[i][k] * shift[k][j] for k in range(6)) for j in range(6)] for i in range(6)]
    difference = np.array([[float(Fraction(square[i, j]) - exact[i][j]) for j in range(6)] for i in range(6)])
    assert 0 < np.linalg.norm(difference, 2) <= error


def test_lyapunov_equation_bound_is_sound() -> None:
    A = _banded(20, seed=3)
    rho = float(-np.max(np.linalg.eigvals(A).real))
    bound = lyapunov_equation_bound(A, 0.3 * rho)
    assert bound.certified
    assert _sampled_sup(A, 0.3 * rho, t_max=40.0, points=801) <= bound.value
    assert not lyapunov_equation_bound(A, 1.5 * rho).certified  # A + rate I is not Hurwitz


def test_dc_gain_enclosure_contains_the_exact_gain() -> None:
    rng = np.random.default_rng(9)
    A = _banded(15, seed=9)
    B, Psi = rng.normal(size=(15, 2)), rng.normal(size=(3, 15))
    H, error = dc_gain_enclosure(A, B, Psi)
    exact = exact_dc_gain(A, B, Psi)
    exact_float = np.array([[fmpq_to_float(exact[i, k]) for k in range(2)] for i in range(3)])
    assert np.linalg.norm(exact_float - H, 2) <= error + 1e-15 * np.linalg.norm(H, 2)
    assert error < 1e-10
    with pytest.raises(CertificationError, match="singular"):
        dc_gain_enclosure(np.zeros((3, 3)), np.ones((3, 1)), np.eye(3))


# -- ball-arithmetic matrices ------------------------------------------------------------------------


def _psd_after_shift(S: np.ndarray, shift: float) -> bool:
    """S - shift I >= 0 decided exactly."""
    return is_positive_semidefinite_exact(as_fmpq_mat(S) - identity_fmpq_mat(S.shape[0]) * as_fmpq_mat([[shift]])[0, 0])


@pytest.mark.parametrize("condition", [10.0, 1e16])
def test_ball_eigenvalue_bounds_are_verified_and_tight(condition: float) -> None:
    """lambda_min(K) and lambda_max(K^-1 S) of exact float matrices (K = Q diag(1, ..., condition) Q^T, up to
    cond 1e16 where float Cholesky checks fail): the bounds pass the exact checks K - low I >= 0 and
    t K - S >= 0, and 1e-6 tighter bounds fail them (exact rationals)."""
    rng = np.random.default_rng(int(math.log10(condition)))
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    K = Q @ np.diag([1.0, math.sqrt(condition), condition]) @ Q.T
    K = (K + K.T) / 2
    F = rng.normal(size=(3, 4))
    S = F @ F.T
    low = arb_eigenvalue_lower(arb_matrix(K))
    assert _psd_after_shift(K, low) and not _psd_after_shift(K, low * (1 + 1e-6))
    t = generalized_eigenvalue_upper(arb_matrix(S), arb_matrix(K))
    K_q, S_q = as_fmpq_mat(K), as_fmpq_mat(S)
    assert is_positive_semidefinite_exact(K_q * as_fmpq_mat([[t]])[0, 0] - S_q)
    assert not is_positive_semidefinite_exact(K_q * as_fmpq_mat([[t * (1 - 1e-6)]])[0, 0] - S_q)
    if condition < 1e3:
        assert t == pytest.approx(scipy.linalg.eigh(S, K, eigvals_only=True)[-1], rel=1e-6)


def test_ball_norm_covers_every_matrix_in_the_ball() -> None:
    """||x|| over the ball X +/- 1e-3 (entrywise): above ||X + E|| for sign patterns E (the extremes of the
    radius) and within ||X|| + 1e-3 sqrt(rows cols) (the Frobenius radius); a column's Euclidean norm."""
    rng = np.random.default_rng(1)
    X = rng.normal(size=(6, 3))
    with flint.ctx.workprec(128):
        ball = arb_matrix(X) + flint.arb_mat(6, 3, [flint.arb(0, 1e-3)] * 18)
    bound = arb_norm_upper(ball)
    signs = rng.choice([-1.0, 1.0], size=(200, 6, 3))
    assert np.max(np.linalg.norm(X[None] + 1e-3 * signs, 2, axis=(1, 2))) <= bound
    assert bound <= (np.linalg.norm(X, 2) + 1e-3 * math.sqrt(18)) * (1 + 1e-6)
    column = arb_norm_upper(arb_matrix(X[:, 0]))
    assert Fraction(column) ** 2 >= sum(Fraction(v) ** 2 for v in X[:, 0])
    assert column == pytest.approx(np.linalg.norm(X[:, 0]), rel=1e-7)
