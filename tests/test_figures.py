"""Figures and ``hfo plot``: the drawn data against independent computations, files, exit codes."""

from __future__ import annotations

import json
import math
import re

import matplotlib.pyplot as plt
import numpy as np
import pytest
import scipy.linalg
from conftest import ROOT, SECTION6
from matplotlib.lines import Line2D
from matplotlib.text import Text

import hfo_analysis.design
from hfo_analysis import load_problem, simulate
from hfo_analysis.cli import main
from hfo_analysis.constants import compute_constants, rate_curve, state_error_bound
from hfo_analysis.design import design_prefeedback
from hfo_analysis.errors import ProblemError
from hfo_analysis.report.figures import (
    ARC_JUMPS,
    arc_figure,
    bound_figure,
    error_figure,
    plot_arc,
    plot_bound,
    plot_error,
    plot_tradeoff,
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
    return rate_curve(section6.plant.A, constants)


@pytest.fixture(scope="module")
def design(section6):
    return design_prefeedback(section6, 1.0)


def section6_radius(problem, M: float, rate: float) -> float:
    """Theorem 1's r = K (2 - e^{-rho' tau_min} + q^{ell/2}), K = M ||B|| d_U / rho', by hand from
    the Section VI data (||B|| = 3, d_U = 10, ell = tau_min / tau_comp = 3) at the given M and rate."""
    A, B, Qu, Qy = problem.plant.A, problem.plant.B, problem.objective.Qu, problem.objective.Qy
    H = -problem.plant.Psi @ np.linalg.solve(A, B)
    L = np.max(np.linalg.eigvalsh(Qu + H.T @ Qy @ H))
    gamma, mu = problem.algorithm.gamma, np.min(np.linalg.eigvalsh(Qu))
    q = 1 - 2 * gamma * mu + gamma**2 * L**2
    return M * 3.0 * 10.0 / rate * (2 - math.exp(-rate * 0.15) + q ** (3 / 2))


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
    axis = figure.axes[1]  # the bottom panel: both bounds and their limits on a linear axis
    error0 = float(np.linalg.norm(arc.x[0] - section6.optimum.x))
    for theorem in (1, 2):
        line = lines(axis, f"theorem{theorem}")
        t = line.get_xdata()
        assert t[0] == 0 and t[-1] == pytest.approx(20.0) and constants.timing.tau_min in t
        expected = state_error_bound(constants, t, error0, theorem=theorem, contraction=contraction)
        np.testing.assert_allclose(line.get_ydata(), expected, rtol=1e-14)
        assert line.get_label() == f"Theorem {theorem} bound"
    assert "Theorem 1 does not apply" in figure.get_suptitle() and "1.14" in figure.get_suptitle()
    # at t = 0 the bound of Theorem 1 is M e0 + M ||B|| d_U / rho' (1 - e^{-rho' tau_max}), by hand
    M, rate = constants.M, constants.rho_used
    at_zero = M * error0 + M * 3.0 * 10.0 / rate * (1 - math.exp(-rate * 0.2))
    assert lines(axis, "theorem1").get_ydata()[0] == pytest.approx(at_zero, rel=1e-12)
    assert lines(figure.axes[0], "r").get_ydata()[0] == pytest.approx(section6_radius(section6, M, rate), rel=1e-12)
    assert lines(figure.axes[0], "theorem1").get_ydata()[0] == pytest.approx(at_zero, rel=1e-12)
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
    assert len(figure.axes) == 4  # top row (log) then bottom row (linear)
    for axis, arc in zip(figure.axes[:2], arcs.values(), strict=True):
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


def test_rate_curve_is_minimised_at_rho_used(section6, constants, curve) -> None:
    rates = curve.rates
    best = int(np.argmin(curve.r))
    spacing = max(np.diff(rates)[max(best - 1, 0) : best + 1])
    assert abs(rates[best] - constants.rho_used) <= spacing
    assert curve.r[best] <= constants.radii.r <= 1.005 * curve.r[best]  # certified M: the grid bound, 0.5 % above
    assert np.all(rates > 0) and np.all(rates < constants.rho)  # A is defective: rho itself is excluded
    # r = M ||B|| d_U / rho' (2 - e^{-rho' tau_min} + q^{ell/2}), Section VI data by hand
    q = 1 - 2 * 0.35 * 0.08 + 0.35**2 * constants.steps.L**2
    finite = np.isfinite(curve.M)
    expected = curve.M * 30.0 / rates * (2 - np.exp(-0.15 * rates) + q**1.5)
    np.testing.assert_allclose(curve.r[finite], expected[finite], rtol=1e-12)
    # M(rho') is a sampled sup: at most the certified M at rho_used, and within 2 % of a dense
    # brute-force sampling (direct expm, SVD norms) at every rate
    chosen = int(np.argmin(np.abs(rates - constants.rho_used)))
    assert curve.M[chosen] <= constants.M * (1 + 1e-9)
    for index in [i for i in range(0, rates.size, 10) if np.isfinite(curve.M[i])]:  # inf: tail not sampled
        shifted = section6.plant.A + rates[index] * np.eye(4)
        horizon = 40.0 / (3.0 - rates[index])  # the polynomial factors of the Jordan block have decayed
        step, power, dense = scipy.linalg.expm(shifted * horizon / 4000), np.eye(4), 1.0
        for _ in range(4000):  # powers of one expm, SVD norms
            power = step @ power
            dense = max(dense, np.linalg.norm(power, 2))
        assert 0.98 * dense <= curve.M[index] <= 1.001 * dense
    assert curve.M[0] == 1.0  # rho' <= -log_norm(A): P = I
    assert np.sum(np.isfinite(curve.M)) >= 0.9 * rates.size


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


def test_tradeoff_marks_certified_points_apart(section6, design, tmp_path) -> None:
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
    open_loop = section6_radius(section6, design.open_loop.M, design.open_loop.rho_used)
    assert lines(ax_r, "r_open_loop").get_ydata()[0] == pytest.approx(open_loop, rel=1e-12)
    assert_figure_file(plot_tradeoff(design, tmp_path / "tradeoff.pdf"), b"%PDF")


# -- hfo plot ------------------------------------------------------------------------------------------


def run_plot(capsys, *args: str) -> dict:
    assert main(["plot", *args, "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return json.loads(captured.out)


def test_cli_error_plot(capsys, tmp_path, section6, constants) -> None:
    out = tmp_path / "error.png"
    result = run_plot(capsys, str(PERTURBED), "--kind", "error", "--sampling", "post_jump", "--both", "-o", str(out))
    assert result["path"] == str(out) and result["size_bytes"] == out.stat().st_size
    assert_figure_file(out, PNG_MAGIC)
    nominal, perturbed = result["runs"]
    assert not nominal["perturbed"] and perturbed["perturbed"]
    assert nominal["error_final"] < 1e-13 and perturbed["error_final"] > 1e-3
    radius = section6_radius(section6, constants.M, constants.rho_used)  # the perturbed file's nominal plant
    assert result["r"] == pytest.approx(radius, rel=1e-12) and result["theorem1_applies"] is False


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
    # a limit cycle has a range, not a final error: the panel title gives min and max over the last window
    pre_jump = simulate(section6, 10.0, sampling="pre_jump", reset="mid")
    panel = error_figure({"pre": pre_jump}, section6.optimum.x, constants, late_window=1.0).axes[0]
    low, high = (float(v) for v in re.search(r"last 1 s: \$([0-9.]+)\$ to \$([0-9.]+)\$", panel.get_title()).groups())
    late = pre_jump.error(section6.optimum.x)[pre_jump.t >= pre_jump.t_final - 1.0]
    assert low == float(f"{late.min():.3g}") and high == float(f"{late.max():.3g}") and low < high / 1.5


# -- what a reader sees: every figure rendered and inspected ------------------------------------------

#: The paper's LaTeX labels, which no reader of the compiled paper can look up.
PAPER_LABEL = re.compile(r"tunerho|C1lastoneone|th2Lastone|g2def|g1def|rhodef|initconds|quadOBJ|Crho|HFOR|fwmap")
#: ASCII mathematics outside $...$ (the figures write formulas in mathtext).
ASCII_MATH = re.compile(r"<=|>=|\^|_\{|\\|\b(eps|delta|tau|kappa|gamma|rho|mu|sqrt|lambda)\b")


def _texts(figure):
    """The texts drawn: tick labels only of the ticks inside the view limits."""
    ticks, drawn = set(), set()
    for axes in figure.axes:
        for axis in (axes.xaxis, axes.yaxis):
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                ticks |= {id(tick.label1), id(tick.label2)}
            for tick in axis._update_ticks():  # the ticks matplotlib draws
                drawn |= {id(tick.label1), id(tick.label2)}
    return [
        t
        for t in figure.findobj(Text)
        if t.get_visible() and t.get_text().strip() and (id(t) not in ticks or id(t) in drawn)
    ]


def _outside_math(text: str) -> str:
    return "".join(text.replace(r"\$", "").split("$")[0::2])


def assert_readable(figure) -> None:
    """No text outside the figure, no paper label, mathtext for formulas, legends clear of the data."""
    figure.set_dpi(40)
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    box = figure.bbox.padded(1.0)
    for text in _texts(figure):
        content = text.get_text()
        extent = text.get_window_extent(renderer)
        assert box.x0 <= extent.x0 and extent.x1 <= box.x1 and box.y0 <= extent.y0 and extent.y1 <= box.y1, content
        assert text.get_fontsize() >= 7, content
        assert not PAPER_LABEL.search(content), content
        assert not ASCII_MATH.search(_outside_math(content)), content
    legends = [a.get_legend() for a in figure.axes if a.get_legend()] + list(figure.legends)
    for legend in legends:
        area = legend.get_window_extent(renderer).padded(-1.0)
        for axis in figure.axes:
            artists = [*axis.get_lines(), *axis.collections]
            for artist in artists:
                if isinstance(artist, Line2D):
                    points = artist.get_transform().transform(artist.get_xydata())
                else:
                    offsets = artist.get_offsets()
                    points = artist.get_offset_transform().transform(offsets) if len(offsets) else np.empty((0, 2))
                points = points[np.all(np.isfinite(points), axis=1)]
                drawn = points[_within(points, axis.bbox.padded(1.0))]  # clipped points are not drawn
                assert not np.any(_within(drawn, area)), f"the legend covers {artist.get_gid()}"


def _within(points, box) -> np.ndarray:
    x, y = points[:, 0], points[:, 1]
    return (x > box.x0) & (x < box.x1) & (y > box.y0) & (y < box.y1)


@pytest.fixture(scope="module")
def robustness_result(section6):
    from hfo_analysis.robustness import robustness_margin

    return robustness_margin(
        section6, 10.0, 0.5, "ones", deltas=[1e-3, 1e-2, 0.1, 0.5], refine=False, random_solutions=1
    )


def test_every_figure_is_readable(section6, constants, arc, curve, design, robustness_result) -> None:
    from hfo_analysis.report.robustness_figure import robustness_figure

    x_opt, u_opt = section6.optimum.x, section6.optimum.u
    pre_jump = simulate(section6, 20.0, sampling="pre_jump", reset="mid")
    perturbed = load_problem(PERTURBED)
    runs = {
        r"$\mathcal{H}_{FO}$, pre_jump": pre_jump,
        r"$\mathcal{H}_{FO}^{\iota}$": simulate(perturbed, 20.0, sampling="pre_jump", perturbed=True),
    }
    figures = {
        "error": error_figure(runs, x_opt, constants, title="paper-section6", reference=frozenset(list(runs)[1:])),
        "arc t": arc_figure(pre_jump, x_opt, title="pre_jump", u_opt=u_opt, input_set=section6.input_set),
        "arc j": arc_figure(arc, x_opt, versus="j", u_opt=u_opt, input_set=section6.input_set),
        "bound": bound_figure(curve, constants, title="paper-section6"),
        "tradeoff": tradeoff_figure(design, title="paper-section6"),
        "robustness": robustness_figure(robustness_result, mu_star=0.3),
    }
    for name, figure in figures.items():
        try:
            assert_readable(figure)
        except AssertionError as error:
            raise AssertionError(f"{name}: {error}") from None
        finally:
            plt.close(figure)


def test_arc_figure_draws_a_readable_window_with_the_references(section6, arc) -> None:
    figure = arc_figure(arc, section6.optimum.x, u_opt=section6.optimum.u, input_set=section6.input_set)
    ax_input, ax_output = figure.axes[:2]
    assert arc.jumps > ARC_JUMPS and f"of {arc.jumps} jumps" in figure.get_suptitle()
    drawn = lines(ax_input, "u1").get_xdata()
    assert np.nanmax(drawn) < arc.t_final / 2  # a window, not the 20 s solid block
    bounds = sorted(line.get_ydata()[0] for line in ax_input.get_lines() if line.get_gid() == "U_bound")
    assert bounds == [-5.0, 5.0]
    (u_line,) = [line for line in ax_input.get_lines() if line.get_gid() == "u_opt"]
    assert u_line.get_ydata()[0] == pytest.approx(57 / 16, rel=1e-12)  # 4 Qy (yhat - d) / (Qu + 4 Qy) = 4.56 / 1.28
    # the four components of y_s are equal after the first sample: one legend entry
    labels = [text.get_text() for text in ax_output.get_legend().get_texts()]
    assert labels == ["$y_{s,1}$ to $y_{s,4}$ (equal, after the first sample)"]


def test_tradeoff_counts_as_hfo_design(design) -> None:
    figure = tradeoff_figure(design, title="x")
    assert f"{design.screen_evaluations} gains screened" in figure.get_suptitle()
    assert figure.get_suptitle().count("x:") == 1
    plt.close(figure)
