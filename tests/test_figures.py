"""Figures and ``hfo plot``: the drawn data against independent computations, files, exit codes."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from conftest import ROOT, SECTION6

import hfo_analysis.design
from hfo_analysis import load_problem, simulate
from hfo_analysis.cli import main
from hfo_analysis.constants import compute_constants, state_error_bound
from hfo_analysis.design import design_prefeedback
from hfo_analysis.errors import ProblemError
from hfo_analysis.report.figures import (
    arc_figure,
    bound_figure,
    error_figure,
    plot_arc,
    plot_bound,
    plot_error,
    plot_tradeoff,
    radius_versus_rate,
    tradeoff_figure,
)

PERTURBED = ROOT / "problems" / "paper_section6_perturbed.toml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def section6():
    return load_problem(SECTION6)


@pytest.fixture(scope="module")
def constants(section6):
    return compute_constants(section6)


@pytest.fixture(scope="module")
def arc(section6):
    return simulate(section6, 20.0, sampling="post_jump", reset="mid")


@pytest.fixture(scope="module")
def curve(section6, constants):
    return radius_versus_rate(section6.plant.A, constants)


@pytest.fixture(scope="module")
def design(section6):
    return design_prefeedback(section6, 1.0)


def lines(axis, gid: str):
    found = [line for line in axis.get_lines() if line.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def collection(axis, gid: str):
    found = [c for c in axis.collections if c.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def assert_figure_file(path, magic: bytes) -> None:
    data = path.read_bytes()
    assert len(data) > 10_000
    assert data.startswith(magic)


# -- error figure (Figure 1) ---------------------------------------------------------------------------


def test_error_line_is_the_simulated_error(section6, constants, arc) -> None:
    figure = error_figure({"nominal": arc}, section6.optimum.x, constants)
    line = lines(figure.axes[0], "error")
    error = arc.error(section6.optimum.x)
    np.testing.assert_array_equal(line.get_xdata(), arc.t[error > 0])
    np.testing.assert_array_equal(line.get_ydata(), error[error > 0])
    assert line.get_ydata()[-1] < 1e-13  # the paper's asymptotic error 3.26e-15 (post_jump, mid)
    assert figure.axes[0].get_yscale() == "log"


@pytest.mark.parametrize("contraction", ["paper", "sound"])
def test_bound_lines_are_the_state_error_bounds(section6, constants, arc, contraction) -> None:
    figure = error_figure({"nominal": arc}, section6.optimum.x, constants, contraction=contraction)
    axis = figure.axes[0]
    error0 = float(np.linalg.norm(arc.x[0] - section6.optimum.x))
    for theorem in (1, 2):
        line = lines(axis, f"theorem{theorem}")
        t = line.get_xdata()
        assert t[0] == 0 and t[-1] == pytest.approx(20.0) and constants.timing.tau_min in t
        expected = state_error_bound(constants, t, error0, theorem=theorem, contraction=contraction)
        np.testing.assert_allclose(line.get_ydata(), expected, rtol=1e-14)
        assert "hypotheses fail" in line.get_label() and "1.14" in line.get_label()
    # at t = 0 eq. (C1lastoneone) is M e0 + M ||B|| d_U / rho' (1 - e^{-rho' tau_max}), by hand
    M, rate = constants.M, constants.rho_used
    at_zero = M * error0 + M * 3.0 * 10.0 / rate * (1 - math.exp(-rate * 0.2))
    assert lines(axis, "theorem1").get_ydata()[0] == pytest.approx(at_zero, rel=1e-12)
    assert lines(axis, "r").get_ydata()[0] == pytest.approx(101.6665, rel=1e-6)
    assert lines(axis, "r_proof").get_ydata()[0] == pytest.approx(constants.radii.r_proof)


def test_both_runs_side_by_side_as_figure_1(tmp_path) -> None:
    problem = load_problem(PERTURBED)
    constants = compute_constants(problem)
    x_opt = problem.optimum.x
    arcs = {
        "nominal": simulate(problem, 5.0, sampling="post_jump", reset="mid"),
        "perturbed": simulate(problem, 5.0, sampling="post_jump", reset="mid", perturbed=True),
    }
    figure = error_figure(arcs, x_opt, constants, reference=frozenset({"perturbed"}))
    assert len(figure.axes) == 2
    for axis, arc in zip(figure.axes, arcs.values(), strict=True):
        np.testing.assert_array_equal(lines(axis, "error").get_ydata(), arc.error(x_opt))
    assert "reference only" in figure.axes[1].get_title() and "reference only" not in figure.axes[0].get_title()
    assert_figure_file(plot_error(arcs, x_opt, constants, tmp_path / "both.pdf"), b"%PDF")


# -- arc figure ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("versus", ["t", "j"])
def test_arc_is_drawn_versus_t_or_j(section6, arc, versus, tmp_path) -> None:
    short = arc.restrict_t(2.0)
    figure = arc_figure(short, section6.optimum.x, versus=versus)
    flows, jumps = lines(figure.axes[0], "u1"), lines(figure.axes[0], "u1_jumps")
    abscissa = short.t if versus == "t" else short.j
    same_j = np.flatnonzero(np.diff(short.j) == 0)
    np.testing.assert_array_equal(flows.get_xdata()[0::3], abscissa[same_j])
    np.testing.assert_array_equal(flows.get_ydata()[1::3], short.u[same_j + 1, 0])
    assert jumps.get_linestyle() == "--"
    assert_figure_file(plot_arc(short, section6.optimum.x, tmp_path / f"arc_{versus}.png", versus=versus), PNG_MAGIC)
    with pytest.raises(ProblemError, match="versus: expected 't' or 'j'"):
        arc_figure(short, section6.optimum.x, versus="k")


# -- r and M against rho' ------------------------------------------------------------------------------


def test_rate_curve_is_minimised_at_rho_used(constants, curve) -> None:
    rates = curve.rates
    best = int(np.argmin(curve.r))
    spacing = max(np.diff(rates)[max(best - 1, 0) : best + 1])
    assert abs(rates[best] - constants.rho_used) <= spacing
    assert curve.r[best] == pytest.approx(constants.radii.r, rel=1e-5)
    assert np.all(rates > 0) and np.all(rates < constants.rho)  # A is defective: rho itself is excluded
    # r = M ||B|| d_U / rho' (2 - e^{-rho' tau_min} + q^{ell/2}), Section VI data by hand
    q = 1 - 2 * 0.35 * 0.08 + 0.35**2 * constants.steps.L**2
    finite = np.isfinite(curve.M)
    expected = curve.M * 30.0 / rates * (2 - np.exp(-0.15 * rates) + q**1.5)
    np.testing.assert_allclose(curve.r[finite], expected[finite], rtol=1e-12)
    # the sampled peak is attained, so it never exceeds a valid M (SDP tolerance aside)
    assert np.all(curve.M_sampled[finite] <= curve.M[finite] * (1 + 1e-6))
    assert curve.M[0] == 1.0  # rho' <= -log_norm(A): P = I


def test_bound_figure_draws_the_curve_and_the_choice(constants, curve, tmp_path) -> None:
    figure = bound_figure(curve, constants)
    ax_r, ax_m = figure.axes
    np.testing.assert_array_equal(lines(ax_r, "r").get_ydata(), curve.r)
    np.testing.assert_array_equal(lines(ax_m, "M").get_ydata(), curve.M)
    assert lines(ax_r, "r_chosen").get_xydata().tolist() == [[constants.rho_used, constants.radii.r]]
    assert lines(ax_m, "M_chosen").get_xydata().tolist() == [[constants.rho_used, constants.M]]
    assert ax_r.get_yscale() == ax_m.get_yscale() == "log"
    assert_figure_file(plot_bound(curve, constants, tmp_path / "bound.png"), PNG_MAGIC)


# -- design trade-off ------------------------------------------------------------------------------


def test_tradeoff_marks_certified_points_apart(design, tmp_path) -> None:
    figure = tradeoff_figure(design)
    ax_r, ax_m = figure.axes
    certified = [p for p in design.tradeoff if p.certified and p.shape != "open_loop"]
    np.testing.assert_array_equal(collection(ax_r, "certified").get_offsets(), [[p.decay_rate, p.r] for p in certified])
    np.testing.assert_array_equal(collection(ax_m, "certified").get_offsets(), [[p.decay_rate, p.M] for p in certified])
    screened = sum(len(c.get_offsets()) for c in ax_r.collections if c.get_gid().startswith("screen_"))
    assert screened == sum(not p.certified and math.isfinite(p.r) for p in design.tradeoff)
    assert collection(ax_r, "chosen").get_offsets().tolist() == [[design.constants.rho, design.r]]
    assert collection(ax_r, "open_loop").get_offsets().tolist() == [[3.0, design.open_loop.radii.r]]
    assert lines(ax_r, "eta").get_ydata()[0] == 1.0
    assert lines(ax_r, "r_open_loop").get_ydata()[0] == pytest.approx(101.6665, rel=1e-6)
    assert_figure_file(plot_tradeoff(design, tmp_path / "tradeoff.pdf"), b"%PDF")


# -- hfo plot ------------------------------------------------------------------------------------------


def run_plot(capsys, *args: str) -> dict:
    assert main(["plot", *args, "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return json.loads(captured.out)


def test_cli_error_plot(capsys, tmp_path) -> None:
    out = tmp_path / "error.png"
    result = run_plot(capsys, str(PERTURBED), "--kind", "error", "--sampling", "post_jump", "--both", "-o", str(out))
    assert result["path"] == str(out) and result["size_bytes"] == out.stat().st_size
    assert_figure_file(out, PNG_MAGIC)
    nominal, perturbed = result["runs"]
    assert not nominal["perturbed"] and perturbed["perturbed"]
    assert nominal["error_final"] < 1e-13 and perturbed["error_final"] > 1e-3
    assert result["r"] == pytest.approx(101.6665, rel=1e-6) and result["theorem1_applies"] is False


def test_cli_arc_and_bound_plots(capsys, tmp_path) -> None:
    result = run_plot(
        capsys, str(SECTION6), "--kind", "arc", "--versus", "j", "--t-end", "2", "-o", str(tmp_path / "a.pdf")
    )
    assert result["versus"] == "j" and result["jumps"] > 0
    result = run_plot(capsys, str(SECTION6), "--kind", "bound", "-o", str(tmp_path / "b.png"))
    assert result["rho_used"] == pytest.approx(result["grid_best_rate"], rel=0.05)
    assert result["defective"] is True and result["M_certified"] is True


def test_cli_tradeoff_plot(capsys, tmp_path, design, monkeypatch) -> None:
    monkeypatch.setattr(hfo_analysis.design, "design_prefeedback", lambda problem, eta, method: design)
    result = run_plot(capsys, str(SECTION6), "--kind", "tradeoff", "-o", str(tmp_path / "t.png"))
    assert result["r"] == design.r and result["achieved"] is False
    assert result["certified_points"] == sum(p.certified for p in design.tradeoff)


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        ([str(SECTION6), "--kind", "error", "-o", "out.svg"], "expected a name ending in .png or .pdf"),
        ([str(SECTION6), "--kind", "error", "-o", "/nonexistent/dir/out.png"], "does not exist"),
        ([str(SECTION6), "--kind", "error", "--perturbed", "-o", "out.png"], "no [perturbation] section"),
        ([str(SECTION6), "--kind", "error", "--both", "-o", "out.png"], "--both: the problem file has no"),
        ([str(SECTION6), "--kind", "arc", "--t-end", "-1", "-o", "out.png"], "--t-end: expected a positive"),
        ([str(SECTION6), "--kind", "nope", "-o", "out.png"], "invalid choice"),
    ],
)
def test_cli_bad_input_is_one_line_with_exit_2(capsys, tmp_path, monkeypatch, args, fragment) -> None:
    monkeypatch.chdir(tmp_path)
    try:
        status = main(["plot", *args])
    except SystemExit as exit:  # argparse errors
        status = exit.code
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("hfo: error: ") and err.count("\n") == 1 and fragment in err
    assert not list(tmp_path.iterdir())


def test_labels_carry_the_certified_bound_and_titles_are_plain_text(section6, constants, arc, curve, tmp_path) -> None:
    figure = bound_figure(curve, constants, title="cost $x^$ of run_1")  # unescaped, mathtext would fail to parse
    upper = constants.radii.upper["r"]
    printed = float(re.search(r"r \\leq ([0-9.]+)\$ \(certified\)", lines(figure.axes[0], "r_chosen").get_label())[1])
    assert constants.radii.certified and upper <= printed <= upper + 0.1  # rounded up at 4 digits
    assert figure.get_suptitle().startswith(r"cost \$x^\$ of run_1")
    assert_figure_file(plot_bound(curve, constants, tmp_path / "title.png", title="cost $x^$"), PNG_MAGIC)
    # the r / final-error ratio is written with 3 significant figures in mathtext
    panel = error_figure({"nominal": arc}, section6.optimum.x, constants).axes[0]
    (gap,) = [text for text in panel.texts if text.get_gid() == "gap"]
    mantissa, exponent = re.search(r"= ([0-9.]+)\\times 10\^\{(\d+)\}\$$", gap.get_text()).groups()
    ratio = constants.radii.r / float(arc.error(section6.optimum.x)[-1])
    assert float(f"{mantissa}e{exponent}") == float(f"{ratio:.3g}")
