"""Sampled robustness margins (Theorem 3): eps(delta), delta_max, the figure and ``hfo robustness``."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest
from conftest import ROOT, SECTION6

from hfo_analysis import (
    Algorithm,
    Box,
    FOProblem,
    InitialCondition,
    Objective,
    Perturbation,
    Plant,
    ProblemError,
    Timing,
    load_problem,
)
from hfo_analysis.cli import main
from hfo_analysis.report.robustness_figure import plot_robustness, robustness_figure
from hfo_analysis.robustness import _Nominal, perturbation_direction, robustness_margin
from hfo_analysis.simulate import simulate

PERTURBED = ROOT / "problems" / "paper_section6_perturbed.toml"


@pytest.fixture(scope="module")
def perturbed6() -> FOProblem:
    return load_problem(PERTURBED)


def scalar_problem() -> FOProblem:
    """x' = -x + u, y = x, Phi = u^2/2 + (y - 2)^2/2, started at the nominal optimum u = x = y_s = 1.

    The perturbation A_hat = -1, B_hat = 1/2 leaves the controller blind (y_s = H u, nominal H):
    u stays 1, and x goes monotonically from 1 to (1 + delta/2) / (1 + delta).
    """
    return FOProblem(
        Plant([[-1.0]], [[1.0]], [[1.0]], [0.0]),
        Objective([[1.0]], [[1.0]], [2.0]),
        Box([-10.0], [10.0]),
        Timing(0.5, 1.0, 1.4),
        Algorithm(0.1),
        InitialCondition(x=[1.0], u=[1.0], z=[1.0], ys=[1.0], tau_c=1.4, tau_g=0.5),
        Perturbation(A_hat=[[-1.0]], B_hat=[[0.5]]),
        "scalar",
    )


def test_delta_zero_gives_identical_solutions(perturbed6):
    result = robustness_margin(perturbed6, 20.0, 0.1, deltas=[0.0], refine=False)
    (point,) = result.curve
    assert point.delta == 0.0
    assert max(point.per_solution) < 1e-9
    assert all(point.patterns_match)
    assert result.delta_max == 0.0 and result.delta_fail is None
    assert result.certified is False
    assert "neither a lower nor an upper bound" in result.notes[0]


def test_eps_grows_linearly_with_delta_on_section6(section6):
    deltas = [1e-4, 1e-3, 1e-2, 1e-1]
    result = robustness_margin(section6, 20.0, 1e3, "ones", deltas=deltas, refine=False, random_solutions=1)
    eps = np.array([point.epsilon for point in result.curve])
    assert np.all(np.diff(eps) > 0) and result.monotone
    # small delta: first order in delta (ratio 10 per decade)
    assert eps[1] / eps[0] == pytest.approx(10.0, rel=0.05)
    assert eps[2] / eps[1] == pytest.approx(10.0, rel=0.1)


@pytest.mark.parametrize("delta", [0.01, 0.1, 0.5])
def test_scalar_closed_form(delta):
    problem = scalar_problem()
    result = robustness_margin(problem, 100.0, 1.0, "model", deltas=[delta], refine=False)
    expected = abs((1 + 0.5 * delta) / (1 + delta) - 1.0)  # |x_inf(delta) - x_tilde|, u and timers unchanged
    for value in result.curve[0].per_solution:
        assert value == pytest.approx(expected, rel=1e-8)


def test_delta_max_brackets_the_threshold(section6):
    target = 0.1
    result = robustness_margin(section6, 20.0, target, "ones", random_solutions=1)
    by_delta = {point.delta: point.epsilon for point in result.curve}
    assert 0 < result.delta_max < result.delta_fail
    assert by_delta[result.delta_max] <= target < by_delta[result.delta_fail]
    assert result.delta_fail / result.delta_max <= 1.02 + 1e-12
    assert all(point.epsilon <= target for point in result.curve if point.delta <= result.delta_max)
    assert not any(result.delta_max < point.delta < result.delta_fail for point in result.curve)
    # eps is ~ linear in delta here: delta_max ~ target / slope of the smallest point
    slope = result.curve[0].epsilon / result.curve[0].delta
    assert result.delta_max == pytest.approx(target / slope, rel=0.1)


def test_timer_direction_keeps_jump_patterns_for_small_delta(perturbed6):
    result = robustness_margin(perturbed6, 20.0, 0.5, "timers", deltas=[1e-4, 1e-3], refine=False)
    assert all(all(point.patterns_match) for point in result.curve)
    assert result.curve[-1].epsilon < 0.2


@pytest.mark.parametrize("reset", ["min", "max", "mid", "random"])
def test_matched_resets_are_nominal_and_track_the_perturbed_input_changes(perturbed6, reset):
    nominal = _Nominal(perturbed6, "pre_jump", "g1_first", 21.0, 21)
    timers = perturbation_direction(perturbed6, "timers")
    # delta = 1: the perturbed resets lie in [0.65, 0.7], outside the nominal [tau_min, tau_max] = [0.15, 0.2]
    perturbed = simulate(perturbed6, 21.0, 21, reset=reset, perturbed=True)
    resets = nominal.matched(perturbed)
    assert len(resets) == perturbed.jump_kinds.count("G2")
    assert all(0.15 <= value <= 0.2 for value in resets)
    # delta = 1e-3: the first input change is fixed by tau_c(0,0) = 0.175 (rate 1 against 1 - delta kappa_c =
    # 1.002); the later ones catch up on the perturbed ones, exactly unless the reset needed leaves [0.15, 0.2]
    perturbed = simulate(perturbed6.replace(perturbation=timers.at(1e-3)), 21.0, 21, reset=reset, perturbed=True)
    arc = nominal.arc(nominal.matched(perturbed))
    assert arc.jump_kinds == perturbed.jump_kinds
    changes, own = (a.jump_times[np.array(a.jump_kinds) == "G2"] for a in (perturbed, arc))
    lag = 0.175 - 0.175 / 1.002
    assert own[0] - changes[0] == pytest.approx(lag, rel=1e-9)
    assert np.all(np.abs(own[1:] - changes[1:]) <= (1e-12 if reset == "random" else lag))


def test_directions(perturbed6, section6):
    ones = perturbation_direction(section6)
    assert ones.name == "ones" and np.all(ones.A_hat == 1) and not ones.has_timers
    full = perturbation_direction(perturbed6)
    assert full.name == "problem" and full.kappa_c == -2.0 and np.all(full.A_hat == 0.1)
    at = full.at(0.5)
    assert at.theta_min == 0.25 and at.matrix("A_hat", 4, 4)[0, 0] == pytest.approx(0.05)
    assert not perturbation_direction(perturbed6, "model").has_timers
    assert not perturbation_direction(perturbed6, "timers").has_model


def test_bad_input(perturbed6, section6):
    with pytest.raises(ProblemError, match="tau: expected a positive"):
        robustness_margin(perturbed6, 0.0, 0.1)
    with pytest.raises(ProblemError, match="eps: expected a positive"):
        robustness_margin(perturbed6, 10.0, -1.0)
    with pytest.raises(ProblemError, match="direction: expected one of"):
        robustness_margin(perturbed6, 10.0, 0.1, "bogus")
    with pytest.raises(ProblemError, match="no \\[perturbation\\] section"):
        robustness_margin(section6, 10.0, 0.1, "model")
    with pytest.raises(ProblemError, match="deltas: expected non-negative"):
        robustness_margin(perturbed6, 10.0, 0.1, deltas=[-1.0])
    shrinking = perturbed6.replace(perturbation=Perturbation(theta_min=0.01, theta_max=0.0))  # empty at delta > 5
    assert perturbation_direction(shrinking).admissible_limit(shrinking)[0] == pytest.approx(5.0)
    with pytest.raises(ProblemError, match="delta = 10: inadmissible.*non-empty reset interval"):
        robustness_margin(shrinking, 10.0, 0.1, deltas=[1.0, 10.0])
    for kwargs, fragment in [
        ({"points": 1}, "points: expected an integer >= 2"),
        ({"random_solutions": -1}, "random_solutions: expected a non-negative integer"),
        ({"resets": ("low",)}, "resets: expected min, max or mid"),
        ({"resets": (), "random_solutions": 0}, "solutions: expected at least one"),
        ({"grid": 1}, "grid: expected an integer >= 2"),
        ({"delta_range": (1.0, 0.1)}, "delta_range: expected low <= high"),
        ({"delta_range": (0.0, 0.1)}, "delta_range: expected a positive number"),
        ({"sampling": "sometimes"}, "sampling: expected one of pre_jump, post_jump, measured"),
        ({"deltas": []}, "deltas: expected at least one value"),
        ({"deltas": [float("nan")]}, "deltas: expected a finite number"),
    ]:
        with pytest.raises(ProblemError, match=fragment):
            robustness_margin(perturbed6, 10.0, 0.1, **kwargs)
    pinned = perturbed6.replace(perturbation=Perturbation(theta_max=-0.01), initial=InitialCondition(tau_c=0.2))
    with pytest.raises(ProblemError, match="every delta > 0 violates initial.tau_c"):
        robustness_margin(pinned, 10.0, 0.1)


def test_plot(tmp_path, section6):
    result = robustness_margin(section6, 10.0, 0.05, "ones", deltas=[1e-3, 1e-2, 0.5], random_solutions=0)
    figure = robustness_figure(result)
    (line,) = [artist for artist in figure.axes[0].lines if artist.get_gid() == "eps"]
    np.testing.assert_array_equal(line.get_xdata(), [point.delta for point in result.curve])
    np.testing.assert_array_equal(line.get_ydata(), [point.epsilon for point in result.curve])
    gids = {artist.get_gid() for artist in figure.axes[0].get_children()}
    assert {"solution:min", "solution:max", "solution:mid", "target"} <= gids
    assert ("unstable" in gids) == (not result.curve[-1].hurwitz)
    plt.close(figure)
    path = plot_robustness(result, tmp_path / "robust.png")
    assert path.stat().st_size > 10_000
    with pytest.raises(ProblemError, match="expected a name ending in .png or .pdf"):
        plot_robustness(result, tmp_path / "robust.txt")


def test_cli_json(capsys, tmp_path):
    plot = tmp_path / "robust.pdf"
    args = ["robustness", str(PERTURBED), "--tau", "10", "--eps", "0.1", "--deltas", "1e-4,1e-3,1e-2"]
    assert main([*args, "--plot", str(plot), "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    result = json.loads(captured.out)
    keys = {"delta_max", "curve", "tau", "eps", "solutions", "method", "notes", "certified", "direction"}
    assert keys <= result.keys()
    assert result["certified"] is False and result["tau"] == 10.0 and result["eps"] == 0.1
    assert {1e-4, 1e-3, 1e-2} <= {point["delta"] for point in result["curve"]}
    assert len(result["solutions"]) == 6 and plot.stat().st_size > 0
    assert main(args[:-2] + ["--deltas", "1e-3", "--no-refine"]) == 0
    assert "SAMPLED ESTIMATE" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--tau", "0", "--eps", "0.1"], "tau: expected a positive"),
        (["--tau", "5", "--eps", "0"], "eps: expected a positive"),
        (["--tau", "5", "--eps", "0.1", "--direction", "sideways"], "direction: expected one of"),
        (["--tau", "5", "--eps", "0.1", "--deltas", "a,b"], "--deltas: expected comma-separated"),
        (["--tau", "5", "--eps", "0.1", "--plot", "robust.svg"], "expected a name ending in .png or .pdf"),
        (["--tau", "5", "--eps", "0.1", "--delta-range", "1e-3"], "--delta-range: expected LOW,HIGH"),
    ],
)
def test_cli_errors(capsys, extra, fragment):
    assert main(["robustness", str(SECTION6), *extra]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hfo: error: ") and fragment in lines[0]
