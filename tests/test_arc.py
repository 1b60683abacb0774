"""Hybrid arcs: dense evaluation, truncation, export and (tau, epsilon)-closeness."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from reference_simulator import simulate_reference

from hfo_analysis import (
    HybridArc,
    InitialCondition,
    Perturbation,
    ProblemError,
    closeness,
    load_problem,
    simulate,
)

T_END = 1.013
SECTION6_PERTURBED = Path(__file__).resolve().parents[1] / "problems" / "paper_section6_perturbed.toml"


@pytest.fixture(scope="module")
def arc(section6) -> HybridArc:
    """The Section VI arc up to t = 1.013 with the mid reset (Case (iii) every other input change)."""
    return simulate(section6, T_END, reset="mid")


def test_x_at_inside_flows_against_the_reference(section6, arc):
    reference = simulate_reference(section6, T_END, reset="mid")
    checked = 0
    for segment in reference.segments:
        for t in np.linspace(segment.t0, segment.t1, 7):
            np.testing.assert_allclose(arc.x_at(t, segment.j), reference.x_at(t, segment.j), rtol=0, atol=1e-9)
            checked += 1
    assert checked > 100


def test_state_at_timers_and_held_components(arc):
    j = 5
    start = int(np.flatnonzero(arc.j == j)[0])
    t0 = arc.t[start]
    state = arc.state_at(t0 + 0.01, j)
    n = 4
    np.testing.assert_array_equal(state[n : n + 1], arc.u[start])
    np.testing.assert_array_equal(state[n + 1 : n + 5], arc.ys[start])
    assert state[-2] == pytest.approx(arc.tau_c[start] - 0.01, abs=1e-15)
    assert state[-1] == pytest.approx(arc.tau_g[start] - 0.01, abs=1e-15)


def test_x_at_outside_the_domain(arc):
    with pytest.raises(ProblemError, match=r"\(t, j\) = \(0.5, 0\) is not in dom phi: I\^0 = \[0, 0.05\]"):
        arc.x_at(0.5, 0)
    with pytest.raises(ProblemError, match=r"j = 999: the arc has intervals j = 0 .. "):
        arc.x_at(0.5, 999)


def test_restrict_t_matches_a_shorter_simulation(section6, arc):
    t_max = 0.5123
    cut = arc.restrict_t(t_max)
    short = simulate(section6, t_max, reset="mid")
    assert cut.t_final == t_max and cut.jump_kinds == short.jump_kinds
    np.testing.assert_allclose(cut.state_matrix()[-1], short.state_matrix()[-1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(cut.state_matrix()[:-1], arc.state_matrix()[: cut.t.size - 1])


def test_restrict_t_at_a_jump_time_keeps_the_jumps_there(arc):
    t_jump = float(arc.jump_times[3])
    cut = arc.restrict_t(t_jump)
    assert cut.t_final == t_jump
    assert cut.jumps == int(np.sum(arc.jump_times <= t_jump))


@pytest.mark.parametrize("t_max", [-0.1, float("nan")])
def test_restrict_t_before_the_start_is_rejected(arc, t_max):
    with pytest.raises(ProblemError, match=r"t_max: expected a time >= 0 \(the start of the arc\), found"):
        arc.restrict_t(t_max)


def test_restrict_t_at_the_start_keeps_the_first_row(arc):
    cut = arc.restrict_t(0.0)
    assert cut.t.size == 1 and cut.jumps == 0
    np.testing.assert_array_equal(cut.state_matrix(), arc.state_matrix()[:1])


def test_restrict_j_matches_j_max(section6, arc):
    cut = arc.restrict_j(6)
    limited = simulate(section6, T_END, j_max=6, reset="mid")
    assert cut.jumps == 6 and cut.termination == "j_max" and cut.jump_kinds == arc.jump_kinds[:6]
    np.testing.assert_array_equal(cut.state_matrix(), limited.state_matrix())
    np.testing.assert_array_equal(cut.t, limited.t)


def test_flow_lengths_and_jump_times(arc):
    assert arc.flow_lengths.size == arc.jumps + 1
    assert arc.flow_lengths.sum() == pytest.approx(T_END, abs=1e-12)
    np.testing.assert_allclose(arc.jump_times[:4], [0.05, 0.10, 0.15, 0.175], atol=1e-15)
    assert arc.jump_kinds[:4] == ("G1", "G1", "G1", "G2")


def test_csv_header_and_values(tmp_path, arc):
    path = tmp_path / "arc.csv"
    arc.to_csv(path)
    with path.open() as handle:
        rows = list(csv.reader(line for line in handle if not line.startswith("#")))
    assert rows[0] == ["t", "j", "x1", "x2", "x3", "x4", "u1", "ys1", "ys2", "ys3", "ys4", "z1", "tau_c", "tau_g"]
    assert all(row[1].isdigit() for row in rows[1:])  # j is written as an integer
    values = np.array(rows[1:], dtype=float)
    assert values.shape == (arc.t.size, 14)
    np.testing.assert_array_equal(values[:, 0], arc.t)
    np.testing.assert_array_equal(values[:, 1], arc.j)
    np.testing.assert_array_equal(values[:, 2:6], arc.x)
    np.testing.assert_array_equal(values[:, 11], arc.z[:, 0])
    np.testing.assert_array_equal(values[:, 12], arc.tau_c)


def test_mat_file_loads_with_scipy(tmp_path, arc):
    path = tmp_path / "arc.mat"
    arc.to_mat(path)
    data = scipy.io.loadmat(path)
    np.testing.assert_array_equal(data["t"], arc.t[:, None])
    np.testing.assert_array_equal(data["j"], arc.j[:, None])
    assert np.issubdtype(data["j"].dtype, np.integer)
    np.testing.assert_array_equal(data["x"], arc.x)  # the plant state, as in .npz and .csv
    assert data["zeta"].shape == (arc.t.size, 4 + 1 + 4 + 1 + 2)  # the hybrid state, HyEQ's x
    np.testing.assert_array_equal(data["zeta"][:, :4], arc.x)
    np.testing.assert_array_equal(data["zeta"][:, -2], arc.tau_c)


@pytest.mark.parametrize("suffix", ["npz", "csv", "mat"])
def test_every_export_round_trips_with_one_layout(tmp_path, section6, suffix):
    perturbation = Perturbation(A_hat="ones", scale=0.1, kappa_c=0.2, kappa_g=-0.5)
    original = simulate(section6.replace(perturbation=perturbation), 2.0, perturbed=True, reset="random")
    path = tmp_path / f"arc.{suffix}"
    getattr(original, f"to_{suffix}")(path)
    loaded = getattr(HybridArc, f"from_{suffix}")(path)
    for name in ("t", "j", "x", "u", "ys", "z", "tau_c", "tau_g", "A_flow", "B_flow"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(original, name), err_msg=name)
    assert loaded.j.dtype == np.int64
    assert loaded.jump_kinds == original.jump_kinds and loaded.termination == original.termination
    assert (loaded.rate_c, loaded.rate_g) == (0.8, 1.5)
    np.testing.assert_array_equal(loaded.x_at(0.03, 0), original.x_at(0.03, 0))


def test_to_dict_is_json(arc):
    data = json.loads(json.dumps(arc.to_dict(), allow_nan=False))
    assert data["j"] == arc.j.tolist() and data["x"] == arc.x.tolist() and data["non_finite"] == 0
    diverging = replace(arc, x=np.where(arc.t[:, None] > 1.0, np.inf, arc.x))
    data = json.loads(json.dumps(diverging.to_dict(), allow_nan=False))
    assert data["non_finite"] == 4 * int(np.count_nonzero(arc.t > 1.0)) and data["x"][-1] == [None] * 4


# -- closeness -----------------------------------------------------------------------------------


def test_closeness_with_itself_is_zero(arc):
    result = closeness(arc, arc, 30.0)
    assert result.epsilon == 0.0 and result.tau == 30.0 and "grid" in result.method


def test_closeness_of_different_reset_policies(section6, arc):
    other = simulate(section6, T_END, reset="max")
    short = closeness(arc, other, 5.0)
    # For t + j <= 5 (j <= 4) the arcs differ only after the first input change, where tau_c is
    # reset to 0.175 or 0.2: comparing at equal times gives epsilon <= 0.025.
    assert 0.0 < short.epsilon <= 0.025 + 1e-12
    assert short.epsilon == closeness(other, arc, 5.0).epsilon
    long = closeness(arc, other, 30.0)
    assert long.epsilon == closeness(other, arc, 30.0).epsilon >= short.epsilon


@pytest.mark.parametrize("shift", [1e-6, 1e-4])
def test_closeness_of_a_small_initial_shift_is_of_its_order(section6, arc, shift):
    initial = section6.initial
    moved = InitialCondition(
        x=initial.x + np.array([0.0, 0.0, 0.0, shift]),
        u=initial.u,
        z=initial.z,
        ys=initial.ys,
        tau_c=initial.tau_c,
        tau_g=initial.tau_g,
    )
    other = simulate(section6.replace(initial=moved), T_END, reset="mid")
    epsilon = closeness(arc, other, 30.0).epsilon
    # pre_jump sampling: u, z, y_s do not depend on x; the x gap is e^{At} shift e_4 = e^{-3t} shift e_4.
    assert 0.5 * shift <= epsilon <= shift * (1 + 1e-6)


def test_closeness_is_infinite_when_a_jump_index_is_missing(section6, arc):
    shorter = simulate(section6, 0.5, reset="mid")
    assert closeness(arc, shorter, 100.0).epsilon == float("inf")
    assert closeness(shorter, arc, 100.0).epsilon == float("inf")
    assert closeness(arc, shorter, 0.3).epsilon == 0.0


def test_closeness_rejects_different_dimensions(section6, make_random_problem, arc):
    other = simulate(make_random_problem(0, "box"), 0.5)
    with pytest.raises(ProblemError, match="closeness: the two arcs have states of different dimensions"):
        closeness(arc, other, 1.0)


def reference_closeness(first: HybridArc, second: HybridArc, tau: float, points: int) -> float:
    """The grid closeness one sampled point at a time: ``np.linspace`` over the rows of each j,
    :meth:`HybridArc.state_at` at every time, a NaN distance counted as infinite."""

    def samples(arc: HybridArc, j: int) -> tuple[np.ndarray, np.ndarray]:
        rows = np.flatnonzero(arc.j == j)
        times = np.linspace(arc.t[rows[0]], arc.t[rows[-1]], max(points, 2) if rows.size > 1 else 1)
        return times, np.array([arc.state_at(time, j) for time in times])

    def one_sided(one: HybridArc, other: HybridArc) -> float:
        worst = 0.0
        for j in range(one.jumps + 1):
            times, states = samples(one, j)
            if times[0] + j > tau:
                break
            if j > other.jumps:
                return float("inf")
            other_times, other_states = samples(other, j)
            for time, state in zip(times, states, strict=True):
                if time + j <= tau:
                    distances = np.linalg.norm(other_states - state, axis=1)
                    distances[np.isnan(distances)] = np.inf
                    worst = max(worst, float(np.min(np.maximum(np.abs(other_times - time), distances))))
        return worst

    return max(one_sided(first, second), one_sided(second, first))


def assert_same_closeness(first: HybridArc, second: HybridArc, tau: float, points: int) -> float:
    expected, found = reference_closeness(first, second, tau, points), closeness(first, second, tau, points).epsilon
    if np.isfinite(expected):
        assert found == pytest.approx(expected, rel=1e-12, abs=1e-12)
    else:
        assert found == expected
    return expected


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("kind", ["box", "ball", "polytope"])
def test_closeness_equals_the_pointwise_reference_on_random_problems(make_random_problem, seed, kind):
    perturbation = Perturbation(A_hat="ones", scale=0.05, kappa_c=0.1 * seed, kappa_g=-0.1 * seed)
    problem = make_random_problem(seed, kind, perturbation=perturbation)
    nominal = simulate(problem, 1.3, reset="min")
    others = (
        simulate(problem, 1.3, perturbed=True, reset="max"),
        simulate(problem, 1.3, perturbed=True, reset="random", seed=seed),
        simulate(problem, 0.4, reset="mid"),
    )
    finite = 0
    for other in others:
        for tau in (0.02, 0.7, 4.0, 12.0, 1e3):
            for points in (1, 3, 8):
                finite += np.isfinite(assert_same_closeness(nominal, other, tau, points))
    assert finite >= 15
    assert len({other.jumps for other in (nominal, *others)}) >= 2


@pytest.mark.parametrize("tau", [0.3, 5.0, 37.5, 200.0])
@pytest.mark.parametrize("points", [2, 5, 20])
def test_closeness_equals_the_pointwise_reference_on_section6(section6, tau, points):
    nominal = simulate(section6, 3.0, sampling="post_jump", reset="mid")
    other = simulate(section6, 3.0, sampling="post_jump", reset="max")
    perturbed = simulate(load_problem(SECTION6_PERTURBED), 3.0, sampling="post_jump", reset="mid", perturbed=True)
    assert perturbed.jumps < other.jumps < nominal.jumps
    assert np.any(np.diff(nominal._intervals, axis=0) == 0)  # intervals of one row (two jumps at one t)
    assert_same_closeness(nominal, other, tau, points)
    assert_same_closeness(perturbed, nominal, tau, points)


def test_closeness_counts_a_nan_state_as_infinitely_far(arc):
    x = arc.x.copy()
    x[arc.j == 3] = np.nan
    broken = replace(arc, x=x)
    assert closeness(arc, broken, 2.9).epsilon == 0.0  # I^3 starts at t = 0.15 > 2.9 - 3
    assert closeness(arc, broken, 3.5).epsilon == reference_closeness(arc, broken, 3.5, 20) == float("inf")
    assert closeness(broken, arc, 3.5).epsilon == float("inf")


def test_closeness_rejects_a_nan_horizon(arc):
    with pytest.raises(ProblemError, match="closeness: tau: expected a number, found nan"):
        closeness(arc, arc, float("nan"))


def test_dense_interval_matches_state_at(arc):
    single = int(np.flatnonzero(np.diff(arc._intervals, axis=0)[0] == 0)[0])
    for j, points in ((0, 7), (5, 2), (single, 9)):
        times, states = arc.dense_interval(j, points)
        rows = np.flatnonzero(arc.j == j)
        np.testing.assert_array_equal(times, np.linspace(arc.t[rows[0]], arc.t[rows[-1]], points if j != single else 1))
        expected = np.array([arc.state_at(time, j) for time in times])
        np.testing.assert_allclose(states, expected, rtol=0, atol=1e-13)
