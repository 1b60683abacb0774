"""The BFGS polish of a pre-feedback gain (design_local): its gradient, its samples, its result."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from hfo_analysis import compute_constants, problem_from_dict
from hfo_analysis.constants import RadiusScale
from hfo_analysis.design_local import LOCAL_RATIOS, _Objective, _variable, polish_gain, sampled_peaks, transient_samples


def cascade_problem():
    """A 5-state non-normal cascade with two inputs and a box U (Theorem 1 applies for K = 0)."""
    n = 5
    A = -np.eye(n) * np.linspace(1.0, 3.0, n) + np.diag(np.full(n - 1, 4.0), 1)
    B = np.zeros((n, 2))
    B[0, 0], B[n - 1, 1] = 1.0, 1.0
    data = {
        "plant": {"A": A.tolist(), "B": B.tolist(), "Psi": (0.05 * np.eye(n)[:2]).tolist(), "d": [0.0, 0.0]},
        "objective": {"Qu": np.eye(2).tolist(), "Qy": np.eye(2).tolist(), "yhat": [1.0, -1.0]},
        "input_set": {"kind": "box", "lower": [-1.0, -1.0], "upper": [1.0, 1.0]},
        "timing": {"tau_comp": 0.05, "tau_min": 0.1, "tau_max": 0.2},
        "algorithm": {"gamma": 0.01},
    }
    return problem_from_dict(data)


@pytest.fixture(scope="module")
def cascade():
    return cascade_problem()


def _point(K: np.ndarray, ratio: float) -> np.ndarray:
    return np.concatenate([K.ravel(), [_variable(ratio)]])


@pytest.mark.parametrize("ratio", [0.5, 0.95])
def test_gradient_matches_central_differences(cascade, ratio: float) -> None:
    """The analytic gradient (Danskin at the peak time, the Frechet derivative of expm, the
    derivatives of L and of rho(A_K)) against central differences of J in random directions."""
    objective = _Objective(cascade, RadiusScale.of(cascade))
    K = -0.3 * cascade.plant.B.T
    x = _point(K, ratio)
    point = objective(x)
    assert math.isfinite(point.value)
    rng = np.random.default_rng(1)
    for _ in range(4):
        direction = rng.standard_normal(x.size)
        direction /= np.linalg.norm(direction)
        h = 1e-6
        central = (objective(x + h * direction).value - objective(x - h * direction).value) / (2 * h)
        assert point.gradient @ direction == pytest.approx(central, rel=1e-3, abs=1e-7)


def test_objective_is_log_r_with_a_dense_peak(cascade) -> None:
    """exp(J) against r of Theorem 1 computed from numpy: q from H_K, M from a dense expm grid."""
    scale = RadiusScale.of(cascade)
    K = -0.3 * cascade.plant.B.T
    A_cl = cascade.plant.A + cascade.plant.B @ K
    rho = -np.max(np.linalg.eigvals(A_cl).real)
    rate = 0.8 * rho
    times = np.linspace(0.0, 40.0 / (rho - rate), 20001)
    step = scipy.linalg.expm((A_cl + rate * np.eye(5)) * times[1])
    power, peak = np.eye(5), 1.0
    for _ in times[1:]:
        power = step @ power
        peak = max(peak, np.linalg.norm(power, 2))
    H = -cascade.plant.Psi @ np.linalg.solve(A_cl, cascade.plant.B)
    L = np.max(np.linalg.eigvalsh(cascade.objective.Qu + H.T @ cascade.objective.Qy @ H))
    gamma = cascade.algorithm.gamma
    q = 1 - 2 * gamma * 1.0 + gamma**2 * L**2
    factor = q ** (scale.ell / 2)
    expected = peak * scale.norm_B * scale.d_U / rate * (2 - math.exp(-rate * scale.tau) + factor)
    value = _Objective(cascade, scale)(_point(K, 0.8)).value
    assert math.exp(value) == pytest.approx(expected, rel=2e-3)


def test_geometric_samples_reach_a_slow_tail_and_a_fast_peak() -> None:
    """A fast non-normal pair (peak near t = 0.02) beside a mode of decay 0.05: the geometric
    schedule finds the early peak and reaches the tail at rho' = 0.99 rho, which needs t ~ 1e3."""
    A = np.array([[-40.0, 400.0, 0.0], [0.0, -50.0, 0.0], [0.0, 0.0, -0.05]])
    samples = transient_samples(A, 0.05, float(np.linalg.eigvalsh((A + A.T) / 2)[-1]))
    dense = max(np.linalg.norm(scipy.linalg.expm(A * t), 2) for t in np.linspace(0.0, 0.1, 2001))
    peak = samples.peak(0.99 * 0.05)
    assert peak is not None
    assert peak[0] == pytest.approx(dense, rel=2e-3)
    assert samples.times[-1] > 100.0


def test_polish_lowers_the_certified_r_and_keeps_theorem1(cascade) -> None:
    """From -0.3 B^T the polished gain's r, certified by compute_constants (grid bound and ball
    arithmetic, independent of the sampled objective), is lower, at most 1 % above the polish's own
    estimate (compute_constants chooses its own rho'), and Theorem 1 still applies."""
    K = -0.3 * cascade.plant.B.T
    start = compute_constants(
        cascade.replace(
            plant=type(cascade.plant)(
                cascade.plant.A + cascade.plant.B @ K, cascade.plant.B, cascade.plant.Psi, cascade.plant.d
            )
        )
    )
    polish = polish_gain(cascade, K, start.rho_used, RadiusScale.of(cascade))
    assert polish is not None and polish.iterations > 0
    plant = cascade.plant
    polished = compute_constants(
        cascade.replace(plant=type(plant)(plant.A + plant.B @ polish.K, plant.B, plant.Psi, plant.d))
    )
    assert polished.theorem1_applies and polished.radii.certified
    assert polished.radii.upper["r"] < 0.97 * start.radii.upper["r"]
    assert polished.radii.upper["r"] <= 1.01 * polish.r  # the certificate follows the sampled objective


def test_capped_peaks_are_the_dense_peaks_below_the_cap() -> None:
    """sampled_peaks with a cap keeps exactly the rates whose peak (here from a dense expm grid, within the
    samples' resolution) lies below the cap, with the same values as without it."""
    rng = np.random.default_rng(3)
    T = np.eye(6) + 0.4 * rng.standard_normal((6, 6))
    A = T @ np.diag([-0.2, -0.3, -1.0, -2.0, -5.0, -9.0]) @ np.linalg.inv(T)
    rho, log_norm = 0.2, float(np.max(np.linalg.eigvalsh((A + A.T) / 2)))
    times = np.linspace(0.0, 200.0, 8001)
    step = scipy.linalg.expm(A * times[1])
    power, norms = np.eye(6), [1.0]
    for _ in times[1:]:
        power = step @ power
        norms.append(float(np.linalg.norm(power, 2)))
    dense = {
        ratio: max(n * math.exp(ratio * rho * t) for n, t in zip(norms, times, strict=True)) for ratio in LOCAL_RATIOS
    }
    free = dict(sampled_peaks(A, rho, log_norm))
    for (rate, value), ratio in zip(free.items(), LOCAL_RATIOS, strict=True):
        assert rate == pytest.approx(ratio * rho) and value == pytest.approx(dense[ratio], rel=0.01)
    middle = float(np.median(list(free.values())))
    capped = dict(sampled_peaks(A, rho, log_norm, lambda rate: middle))
    assert capped == {rate: value for rate, value in free.items() if value <= middle} and 0 < len(capped) < len(free)
