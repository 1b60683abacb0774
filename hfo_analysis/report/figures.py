"""Matplotlib figures of hybrid arcs, of the bounds of Theorems 1 and 2 and of the design trade-off.

Every figure exists in two forms: ``<kind>_figure(...) -> Figure`` draws it from already computed
objects (an arc, :class:`~hfo_analysis.constants.HFOConstants`, a
:class:`~hfo_analysis.design.PreFeedbackDesign`) and returns the open figure, so that callers and
tests can inspect what is drawn (every data artist carries a ``gid``); ``plot_<kind>(..., path)
-> Path`` draws and saves it (PNG at :data:`DPI`, or PDF) and closes it. Figures compute
nothing: the curve r(rho') of the ``bound`` figure is :func:`~hfo_analysis.constants.rate_curve`,
held by the report's analysis.

Kinds:

* ``error``: ||x - x_tilde|| against t on a log axis with the bound of Theorem 1 and the radius
  r, as Figure 1 of the paper, one column per run (nominal H_FO, perturbed H_FO^iota); below it
  the bounds of Theorems 1 and 2 and their limits on a linear axis near r, where they differ.
* ``arc``: the hybrid arc HyEQ-style (flows solid, jumps dashed) against t or against j, over a
  window of at most :data:`ARC_JUMPS` jumps, with the bounds of U and the optimal input.
* ``bound``: r and M as functions of the rate rho' in (0, rho), with the chosen rho_used.
* ``tradeoff``: r and M against the closed-loop decay rate of the pre-feedback gains explored by
  :func:`~hfo_analysis.design.design_prefeedback` (Remark 5 of the paper).

Every figure is :data:`FIGURE_SIZE` (the 16 cm text width of the report, included at
``\\linewidth``) with text of at least :data:`SMALL_FONT` points; every label is plain words or
mathtext. The Agg backend is used: figures are written to files only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from ..arc import HybridArc  # noqa: E402
from ..constants import (  # noqa: E402
    HFOConstants,
    Radii,
    RateCurve,
    state_error_bound,
    theorem1_constant,
)
from ..errors import ProblemError  # noqa: E402
from ..sets import Box, InputSet  # noqa: E402
from .latex import math_number  # noqa: E402

if TYPE_CHECKING:
    from ..design import PreFeedbackDesign, TradeoffPoint

__all__ = [
    "DPI",
    "FIGURE_SIZE",
    "FIGURE_SUFFIXES",
    "check_figure_path",
    "save_figure",
    "arc_figure",
    "plot_arc",
    "error_figure",
    "plot_error",
    "bound_figure",
    "plot_bound",
    "tradeoff_figure",
    "plot_tradeoff",
]

#: Resolution of PNG files.
DPI = 150

#: Size (inches) of every figure: the 16 cm text width of the report (included at ``\linewidth``).
FIGURE_SIZE = (6.3, 4.4)

#: Font sizes (points) of legends and annotations, and of titles: readable at the printed size.
SMALL_FONT = 7.5
TITLE_FONT = 9.0

#: File suffixes :func:`save_figure` writes.
FIGURE_SUFFIXES = (".png", ".pdf")

#: Number of times at which the bound curves of the ``error`` figure are evaluated.
BOUND_POINTS = 801

#: At most this many jumps are drawn by the ``arc`` figure (more fill the panels solid): the arc
#: is cut to a window holding the first ``ARC_JUMPS`` jumps, and the title says so.
ARC_JUMPS = 80

#: Decades of r above the best design shown by the ``tradeoff`` figure (slow designs reach r ~ 1e20).
TRADEOFF_DECADES = 4

_COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def check_figure_path(path: str | Path) -> Path:
    """``path`` as a Path if a figure can be written there (call it before long computations).

    Raises
    ------
    ProblemError
        If the suffix is not .png or .pdf, or the directory does not exist.
    """
    path = Path(path)
    if path.suffix.lower() not in FIGURE_SUFFIXES:
        raise ProblemError(f"figure file: expected a name ending in .png or .pdf, found {str(path)!r}")
    if not path.parent.is_dir():
        raise ProblemError(f"figure file: directory {str(path.parent)!r} does not exist")
    return path


def save_figure(figure: Figure, path: str | Path, dpi: float = DPI) -> Path:
    """Save ``figure`` to ``path`` (.png at ``dpi``, or .pdf) and close it.

    Raises
    ------
    ProblemError
        As :func:`check_figure_path`.
    """
    try:
        path = check_figure_path(path)
        figure.savefig(path, dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(figure)
    return path


def _plain(text: str) -> str:
    """Plain text (a title) for matplotlib: a ``$`` is a dollar, not the start of mathtext."""
    return text.replace("$", r"\$")


def _color(index: int) -> str:
    return _COLORS[index % len(_COLORS)]


def radius_math(radii: Radii, key: str = "r") -> str:
    """The radius ``key`` as math source, 4 significant figures: its certified upper bound rounded up
    when the radii are certified, else the float rounded to nearest (the report's one policy for radii)."""
    if radii.certified:
        return math_number(radii.upper[key], 4, "up")
    return math_number(getattr(radii, key), 4)


def _radius_label(radii: Radii) -> str:
    """``$r \\leq 101.7$ (certified)`` with the certified upper bound rounded up, or the float r."""
    if radii.certified:
        return rf"$r \leq {radius_math(radii)}$ (certified)"
    return rf"$r = {radius_math(radii)}$ (NOT certified)"


def _hypotheses_note(constants: HFOConstants) -> str:
    """'' if Theorem 1's hypotheses hold, else which fail and that the bounds are then not proved."""
    if constants.theorem1_applies:
        return ""
    failing = []
    if constants.spectrum.defective:
        failing.append(r"$A$ defective")
    if not constants.steps.q_in_unit_interval:
        failing.append(
            f"$q = {math_number(constants.steps.q, 3)}" + (r" > 1$" if constants.steps.q >= 1 else r" \notin (0,1)$")
        )
    if constants.ell < 1:
        failing.append(r"$\ell = 0$")
    reasons = ", ".join(failing) if failing else "a hypothesis fails"
    return f"Theorem 1 does not apply ({reasons}): the bounds are not proved"


def _inequality_note(constants: HFOConstants) -> str:
    """A legend note when Theorem 1's inequality as stated is false for the problem (its constant term < 0)."""
    if constants.theorem1_applies and theorem1_constant(constants) < 0:
        return " (corrected: the paper's inequality is not a bound here)"
    return ""


def _rate_note(constants: HFOConstants) -> str:
    """Which rate the bounds use, and why it is below rho when it is."""
    certified = constants.bound.certified
    note = rf"$\rho' = {math_number(constants.rho_used, 4, 'down' if certified else 'nearest')}"
    if constants.rho_used < constants.rho:
        note += rf" < \rho = {math_number(constants.rho, 4)}$" + (
            " ($A$ defective)" if constants.spectrum.defective else ""
        )
    else:
        note += "$"
    M = math_number(constants.M, 4, "up" if certified else "nearest")
    return note + (f", $M = {M}$ (certified)" if certified else f", $M = {M}$ (NOT certified)")


def _log_ticks(axis: Axes) -> None:
    """Ticks at 1, 2, 5 x 10^k labelled in mathtext on a log y axis spanning less than two decades."""
    low, high = axis.get_ylim()
    if low > 0 and high / low < 100:
        axis.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        axis.yaxis.set_major_formatter(FuncFormatter(lambda value, _: f"${math_number(value, 2)}$"))
        axis.yaxis.set_minor_formatter(NullFormatter())


def _legend_above(axis: Axes, columns: int = 3) -> None:
    """The axis' legend in a row above it, outside the data (constrained layout makes room)."""
    axis.legend(
        loc="lower left",
        bbox_to_anchor=(0.0, 1.0),
        ncol=columns,
        fontsize=SMALL_FONT,
        frameon=False,
        borderaxespad=0.2,
        handlelength=1.6,
        columnspacing=1.0,
    )


# -- arc -----------------------------------------------------------------------------------------------


def _segments(
    x: NDArray[np.float64], values: NDArray[np.float64], rows: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Pairs (row, row + 1) as NaN-separated polylines (one draw call for all of them)."""
    gap = np.full(rows.size, np.nan)
    return (
        np.column_stack([x[rows], x[rows + 1], gap]).ravel(),
        np.column_stack([values[rows], values[rows + 1], gap]).ravel(),
    )


def _hybrid_lines(
    axis: Axes, arc: HybridArc, x: NDArray[np.float64], values: NDArray[np.float64], label: str, color: str, gid: str
) -> None:
    """Draw ``values`` (one per row) against ``x`` HyEQ-style: flows solid, jumps dashed."""
    same_j = np.diff(arc.j) == 0
    axis.plot(*_segments(x, values, np.flatnonzero(same_j)), color=color, lw=1.2, label=label, gid=gid)
    axis.plot(
        *_segments(x, values, np.flatnonzero(~same_j)), color=color, lw=0.6, ls="--", alpha=0.5, gid=f"{gid}_jumps"
    )


def _identical_columns(values: NDArray[np.float64], start: int = 0) -> list[list[int]]:
    """Column indices grouped by columns equal from row ``start`` on (one colour, one legend entry)."""
    groups: list[list[int]] = []
    rows = values[start:]
    for index in range(values.shape[1]):
        group = next((g for g in groups if np.array_equal(rows[:, g[0]], rows[:, index], equal_nan=True)), None)
        if group is None:
            groups.append([index])
        else:
            group.append(index)
    return groups


def _component_label(symbol: str, group: list[int], size: int, note: str = "") -> str:
    """``$u$``, ``$y_{s,2}$``, ``$y_{s,1} = y_{s,2}$`` or ``$y_{s,1}$ to $y_{s,4}$ (equal)`` for equal components."""
    if size == 1:
        return f"${symbol}$"
    base, _, sub = symbol.partition("_")
    names = [f"{base}_{{{sub.strip('{}') + ',' if sub else ''}{i + 1}}}" for i in group]
    if len(names) == 1:
        return f"${names[0]}$"
    if len(names) > 2:
        return f"${names[0]}$ to ${names[-1]}$ (equal{', ' + note if note else ''})"
    return "$" + " = ".join(names) + "$" + (f" ({note})" if note else "")


def _first_input_change(arc: HybridArc) -> int:
    """The row after the first G2 jump (y_s sampled), 0 if there is none: before it y_s is the initial value."""
    changes = [row for row, kind in zip(arc.jump_rows, arc.jump_kinds, strict=True) if kind == "G2"]
    return int(changes[0]) if changes else 0


def _arc_window(arc: HybridArc, versus: Literal["t", "j"]) -> tuple[HybridArc, str]:
    """The arc cut to its first :data:`ARC_JUMPS` jumps when it has more, and a note saying so."""
    if arc.jumps <= ARC_JUMPS:
        return arc, ""
    if versus == "j":
        return arc.restrict_j(ARC_JUMPS), f"first {ARC_JUMPS} of {arc.jumps} jumps"
    t_cut = float(arc.jump_times[ARC_JUMPS - 1])
    shown = arc.restrict_t(t_cut)
    return shown, f"first {t_cut:.3g} s of {arc.t_final:.3g} s, {shown.jumps} of {arc.jumps} jumps"


def _input_references(axis: Axes, input_set: InputSet | None, u_opt: NDArray[np.float64] | None) -> None:
    """The bounds of U (its bounding box when U is not a box) and the optimal input, as horizontal lines."""
    if input_set is not None:
        box = input_set.bounding_box()
        name = r"bounds of $\mathcal{U}$" if isinstance(input_set, Box) else r"bounding box of $\mathcal{U}$"
        for k, value in enumerate(np.unique(np.concatenate([box.lower, box.upper]))):
            axis.axhline(value, color="0.35", ls="-", lw=0.9, alpha=0.8, label=name if k == 0 else None, gid="U_bound")
    if u_opt is not None:
        for k, value in enumerate(np.unique(np.asarray(u_opt, dtype=float))):
            label = r"optimum $\tilde u$" if k == 0 else None
            axis.axhline(value, color="k", ls=":", lw=1.2, label=label, gid="u_opt")


def arc_figure(
    arc: HybridArc,
    x_opt: NDArray[np.float64],
    *,
    title: str = "",
    versus: Literal["t", "j"] = "t",
    u_opt: NDArray[np.float64] | None = None,
    input_set: InputSet | None = None,
) -> Figure:
    """The hybrid arc HyEQ-style: (u, z), y_s, the timers and ||x - x_tilde||, flows solid, jumps dashed.

    An arc with more than :data:`ARC_JUMPS` jumps is drawn over its first ``ARC_JUMPS`` jumps (the
    title says which window); equal components share one line and one legend entry.

    Parameters
    ----------
    arc
        The simulated arc.
    x_opt
        The optimal steady state x_tilde = -A^{-1} B u_tilde.
    title
        Figure title (plain text).
    versus
        Abscissa: ordinary time ``"t"``, or the jump counter ``"j"`` (flows are then vertical
        segments at constant j and jumps go from j to j + 1, as HyEQ's ``plotHybrid``).
    u_opt, input_set
        The optimal input u_tilde and the input set U, drawn as horizontal lines in the input panel.

    Returns
    -------
    Figure
        Data lines carry the gids ``u1``, ``z1``, ``ys1``, ..., ``tau_c``, ``tau_g``, ``error``
        (flows; one per group of equal components, named after its first) and the same names with
        ``_jumps`` (jumps); ``U_bound`` and ``u_opt`` are the reference lines.
    """
    if versus not in ("t", "j"):
        raise ProblemError(f"versus: expected 't' or 'j', found {versus!r}")
    shown, window = _arc_window(arc, versus)
    x = shown.t if versus == "t" else shown.j.astype(float)
    figure, axes = plt.subplots(2, 2, figsize=FIGURE_SIZE, sharex=True, layout="constrained")
    ax_input, ax_output, ax_timers, ax_error = axes.ravel()
    m = shown.u.shape[1]
    for k, group in enumerate(_identical_columns(shown.u)):
        label = _component_label("u", group, m)
        _hybrid_lines(ax_input, shown, x, shown.u[:, group[0]], label, _color(k), f"u{group[0] + 1}")
    for k, group in enumerate(_identical_columns(shown.z)):
        label = _component_label("z", group, m)
        _hybrid_lines(ax_input, shown, x, shown.z[:, group[0]], label, _color(k + m), f"z{group[0] + 1}")
    _input_references(ax_input, input_set, u_opt)
    ax_input.set_ylabel(r"input $u$, iterate $z$")
    p, sampled = shown.ys.shape[1], _first_input_change(shown)
    for k, group in enumerate(_identical_columns(shown.ys, sampled)):
        label = _component_label("y_s", group, p, "after the first sample" if sampled else "")
        for index in group:
            line_label = label if index == group[0] else None
            _hybrid_lines(ax_output, shown, x, shown.ys[:, index], line_label, _color(k), f"ys{index + 1}")
    ax_output.set_ylabel(r"sampled output $y_s$")
    _hybrid_lines(ax_timers, shown, x, shown.tau_c, r"$\tau_c$", _COLORS[0], "tau_c")
    _hybrid_lines(ax_timers, shown, x, shown.tau_g, r"$\tau_g$", _COLORS[1], "tau_g")
    ax_timers.set_ylabel("timers (s)")
    error = shown.error(x_opt)
    _hybrid_lines(ax_error, shown, x, np.where(error > 0, error, np.nan), r"$\|x-\tilde x\|$", "k", "error")
    ax_error.set_yscale("log")
    _log_ticks(ax_error)
    ax_error.set_ylabel(r"$\|x-\tilde x\|$")
    for axis in (ax_timers, ax_error):
        axis.set_xlabel("$t$ (s)" if versus == "t" else "$j$")
    for axis in axes.ravel():
        axis.grid(True, alpha=0.3)
        _legend_above(axis)
    heading = _plain(title) + (f" ({window})" if window and title else window)
    if heading:
        figure.suptitle(heading, fontsize=TITLE_FONT)
    return figure


def plot_arc(
    arc: HybridArc,
    x_opt: NDArray[np.float64],
    path: str | Path,
    title: str = "",
    *,
    versus: Literal["t", "j"] = "t",
    u_opt: NDArray[np.float64] | None = None,
    input_set: InputSet | None = None,
) -> Path:
    """Draw :func:`arc_figure` to ``path`` (.png or .pdf) and return the path."""
    figure = arc_figure(arc, x_opt, title=title, versus=versus, u_opt=u_opt, input_set=input_set)
    return save_figure(figure, path)


# -- error versus the bounds of Theorems 1 and 2 (Figure 1) ---------------------------------------------


def _bound_times(t_end: float, tau_min: float) -> NDArray[np.float64]:
    """Uniform times in [0, t_end] plus tau_min, where the settling term of the bound starts."""
    times = np.linspace(0.0, t_end, BOUND_POINTS)
    return np.union1d(times, [tau_min]) if tau_min < t_end else times


def _late_range(arc: HybridArc, x_opt: NDArray[np.float64], window: float) -> str:
    """``||x - x_tilde|| over the last W s: a to b`` in mathtext (a limit cycle is a range, not a number)."""
    low, high = arc.late_error(x_opt, window)
    if not (math.isfinite(low) and math.isfinite(high)):
        return f"last {window:g} s: not finite"
    if math_number(low, 3) == math_number(high, 3):
        return rf"last {window:g} s: ${math_number(low, 3)}$"
    return rf"last {window:g} s: ${math_number(low, 3)}$ to ${math_number(high, 3)}$"


def _error_panels(
    axes: tuple[Axes, Axes],
    arc: HybridArc,
    x_opt: NDArray[np.float64],
    constants: HFOConstants,
    contraction: Literal["paper", "sound"],
) -> tuple[float, float]:
    """One column of :func:`error_figure`; returns (smallest positive error, largest bound value)."""
    ax_log, ax_linear = axes
    error = arc.error(x_opt)
    positive = error > 0
    ax_log.semilogy(arc.t[positive], error[positive], color="k", lw=1.1, label=r"$\|x-\tilde x\|$", gid="error")
    times = _bound_times(arc.t_final, constants.timing.tau_min)
    radii, highest = constants.radii, 0.0
    limits = {1: ("r_proof", r"r_{\mathrm{proof}}"), 2: ("r_global", r"r_{\mathrm{global}}")}
    for theorem, color, style in ((1, _COLORS[0], "-"), (2, _COLORS[1], "--")):
        bound = state_error_bound(constants, times, float(error[0]), theorem=theorem, contraction=contraction)
        label = f"Theorem {theorem} bound{_inequality_note(constants) if theorem == 1 else ''}"
        if theorem == 1:
            ax_log.semilogy(times, bound, color=color, ls=style, lw=1.4, label=label, gid="theorem1")
        ax_linear.plot(times, bound, color=color, ls=style, lw=1.4, label=label, gid=f"theorem{theorem}")
        highest = max(highest, float(np.max(bound)))
        key, symbol = limits[theorem]
        ax_linear.axhline(
            getattr(radii, key),
            color=color,
            ls=":",
            lw=1.0,
            label=rf"${symbol} = {radius_math(radii, key)}$ (its limit)",
            gid=key,
        )
    r_label = rf"$r = {radius_math(radii)}$ (radius of Theorem 1)"
    ax_log.axhline(radii.r, color=_COLORS[3], ls="-.", lw=1.3, label=r_label, gid="r")
    ax_linear.axhline(radii.r, color=_COLORS[3], ls="-.", lw=1.3, gid="r_linear")
    values = [radii.r, radii.r_proof, radii.r_global]
    ax_linear.set_ylim(0.9 * min(values), max(values) + 0.1 * min(values))
    ax_linear.set_xlabel("$t$ (s)")
    for axis in axes:
        axis.set_xlim(0, arc.t_final)
        axis.grid(True, which="major", alpha=0.3)
    return (float(np.min(error[positive])) if np.any(positive) else math.inf), highest


def _error_grid(columns: int) -> tuple[Figure, NDArray[np.object_]]:
    """The 2 x ``columns`` axes of :func:`error_figure`: log panels on top, linear ones below."""
    return plt.subplots(
        2,
        columns,
        figsize=FIGURE_SIZE,
        sharex="col",
        sharey="row",
        layout="constrained",
        squeeze=False,
        gridspec_kw={"height_ratios": [2.2, 1]},
    )


def _unique_legend_entries(axes: Sequence[Axes]) -> tuple[list[Artist], list[str]]:
    """The legend handles and labels of ``axes``, in order, each label once."""
    handles: list[Artist] = []
    labels: list[str] = []
    for axis in axes:
        for handle, text in zip(*axis.get_legend_handles_labels(), strict=True):
            if text not in labels:
                handles.append(handle)
                labels.append(text)
    return handles, labels


def error_figure(
    runs: Mapping[str, HybridArc],
    x_opt: NDArray[np.float64],
    constants: HFOConstants,
    *,
    title: str = "",
    contraction: Literal["paper", "sound"] = "paper",
    reference: frozenset[str] = frozenset(),
    late_window: float | None = None,
) -> Figure:
    """||x - x_tilde|| against t (log axis) with the bounds of Theorems 1 and 2, as Figure 1 of the paper.

    One column per run (the paper shows H_FO left, H_FO^iota right). The top panel draws the
    simulated error at every row of the arc, the bound of Theorem 1 on ||x(t, j) - x_tilde|| from
    :func:`~hfo_analysis.constants.state_error_bound` with error0 = ||x(0, 0) - x_tilde|| and the
    radius r defined above Theorem 1. On the log axis the bounds and their limits lie on one
    line, so the bottom panel shows them on a linear axis near r: the bounds of Theorems 1 and 2
    and their limits r_proof (what the proof supports) and r_global, with r. The panel titles give
    the range of the error over the last ``late_window`` (a limit cycle has no final value). The
    bounds are drawn even when Theorem 1's hypotheses fail; the title then says so. They are
    bounds of the nominal H_FO: on a perturbed run they are a reference only (Theorem 2 gives
    (tau, epsilon)-closeness, Definition 5.23).

    Parameters
    ----------
    runs
        Column title (plain words or mathtext) -> arc, in column order.
    x_opt
        x_tilde of the nominal problem.
    constants
        :func:`~hfo_analysis.constants.compute_constants` of the nominal problem.
    title
        Figure title (plain text).
    contraction
        Per-iteration factor of the bounds: the paper's q^{ell/2} or the sound
        min(1, ||I - gamma Qu||)^ell.
    reference
        Titles of the runs (perturbed ones) for which the nominal bounds are a reference only;
        their panel title says so.
    late_window
        Length of the final window of the error range (default tau_max, as ``hfo report``).

    Returns
    -------
    Figure
        Axes ordered top row then bottom row; per column, lines with gids ``error``, ``theorem1``,
        ``r`` (top) and ``theorem1``, ``theorem2``, ``r_proof``, ``r_global``, ``r_linear`` (bottom).
    """
    if not runs:
        raise ProblemError("error figure: expected at least one run")
    window = late_window if late_window is not None else constants.timing.tau_max
    figure, axes = _error_grid(len(runs))
    lowest, highest = math.inf, 0.0
    for column, (label, arc) in enumerate(runs.items()):
        low, high = _error_panels((axes[0, column], axes[1, column]), arc, x_opt, constants, contraction)
        lowest, highest = min(lowest, low), max(highest, high)
        heading = f"{label}\n{_late_range(arc, x_opt, window)}"
        if label in reference:
            heading += "\n(nominal bounds: a reference only)"
        axes[0, column].set_title(heading, fontsize=SMALL_FONT + 0.5)
    axes[0, 0].set_ylabel(r"$\|x-\tilde x\|$")
    axes[1, 0].set_ylabel("bounds")
    if math.isfinite(lowest):
        axes[0, 0].set_ylim(lowest / 10, highest * 5)
    _log_ticks(axes[0, 0])
    handles, labels = _unique_legend_entries((axes[0, 0], axes[1, 0]))
    figure.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=SMALL_FONT, frameon=False)
    note = _hypotheses_note(constants)
    heading = (_plain(title) + "\n" if title else "") + "bounds with " + _rate_note(constants)
    figure.suptitle(heading + (f"\n{note}" if note else ""), fontsize=TITLE_FONT)
    return figure


def plot_error(
    runs: Mapping[str, HybridArc],
    x_opt: NDArray[np.float64],
    constants: HFOConstants,
    path: str | Path,
    *,
    title: str = "",
    contraction: Literal["paper", "sound"] = "paper",
    reference: frozenset[str] = frozenset(),
    late_window: float | None = None,
) -> Path:
    """Draw :func:`error_figure` to ``path`` (.png or .pdf) and return the path."""
    figure = error_figure(
        runs, x_opt, constants, title=title, contraction=contraction, reference=reference, late_window=late_window
    )
    return save_figure(figure, path)


# -- r and M against the rate rho' (computed by constants.rate_curve) ---------------------------------


def bound_figure(curve: RateCurve, constants: HFOConstants, *, title: str = "") -> Figure:
    """Why rho' was chosen: r(rho') (top) and M(rho') (bottom), log axes, with rho_used marked.

    r_proof(rho') differs from r(rho') by less than the line width on a log axis, so it is not
    drawn: the legend gives its largest relative excess over r on the grid.

    Parameters
    ----------
    curve
        From :func:`~hfo_analysis.constants.rate_curve`.
    constants
        The constants whose rho_used, certified M and r are marked.
    title
        Figure title (plain text).

    Returns
    -------
    Figure
        Lines with gids ``r`` (top), ``M`` (bottom) and markers ``r_chosen``, ``M_chosen``.
    """
    figure, (ax_r, ax_m) = plt.subplots(2, 1, figsize=FIGURE_SIZE, sharex=True, layout="constrained")
    rates = curve.rates
    finite = np.isfinite(curve.r) & np.isfinite(curve.r_proof)
    excess = float(np.max(curve.r_proof[finite] / curve.r[finite] - 1)) if np.any(finite) else math.nan
    proof = rf"; $r_{{\mathrm{{proof}}}}$ at most {100 * excess:.2g}% above" if math.isfinite(excess) else ""
    ax_r.semilogy(rates, curve.r, color=_COLORS[0], lw=1.5, label=rf"$r(\rho')$ with the sampled $M${proof}", gid="r")
    radii = constants.radii
    certified = constants.bound.certified
    rate_text = math_number(constants.rho_used, 4, "down" if certified else "nearest")
    chosen = rf"chosen $\rho' = {rate_text}$: {_radius_label(radii)}"
    ax_r.plot([constants.rho_used], [radii.r], "o", color=_COLORS[3], ms=6, label=chosen, gid="r_chosen")
    ax_m.semilogy(
        rates, curve.M, color=_COLORS[1], lw=1.5, label=r"$\sup_t\,\|e^{At}\|\,e^{\rho' t}$ (sampled)", gid="M"
    )
    M_label = rf"$M = {math_number(constants.M, 4, 'up' if certified else 'nearest')}$ " + (
        "(certified)" if certified else "(NOT certified)"
    )
    ax_m.plot([constants.rho_used], [constants.M], "o", color=_COLORS[3], ms=6, label=M_label, gid="M_chosen")
    rho_label = rf"$\rho = {math_number(constants.rho, 4)}$" + (
        r" ($M \to \infty$: $A$ defective)" if constants.spectrum.defective else ""
    )
    for axis in (ax_r, ax_m):
        axis.axvline(constants.rho_used, color=_COLORS[3], lw=0.8, alpha=0.6)
        axis.axvline(constants.rho, color="k", lw=0.8, ls="--", label=rho_label if axis is ax_m else None)
        axis.grid(True, which="major", alpha=0.3)
        _legend_above(axis, columns=2)
    finite_r = curve.r[np.isfinite(curve.r)]
    if finite_r.size:  # the minimum matters, not the blow-up as rho' -> rho: show two decades above it
        low = min(float(np.min(finite_r)), radii.r)
        ax_r.set_ylim(0.6 * low, min(100 * low, 3 * float(np.max(finite_r))))
    ax_r.set_ylabel(r"radius $r$")
    ax_m.set_ylabel("$M$")
    ax_m.set_xlabel(r"decay rate $\rho'$ (s$^{-1}$)")
    ax_m.set_xlim(0, constants.rho * 1.02)
    heading = (_plain(title) + ": " if title else "") + (
        r"$r(\rho') = M(\rho')\,\|B\|\,d_{\mathcal{U}}\,(2 - e^{-\rho'\tau_{c,\min}} + q^{\ell/2})/\rho'$,"
        r" minimised over $\rho'$"
    )
    figure.suptitle(heading, fontsize=TITLE_FONT)
    return figure


def plot_bound(curve: RateCurve, constants: HFOConstants, path: str | Path, *, title: str = "") -> Path:
    """Draw :func:`bound_figure` to ``path`` (.png or .pdf) and return the path."""
    return save_figure(bound_figure(curve, constants, title=title), path)


# -- the pre-feedback design trade-off (Remark 5) --------------------------------------------------


def _clip_radius_axis(axis: Axes, design: PreFeedbackDesign, points: Sequence[TradeoffPoint]) -> str:
    """Show r from below eta to :data:`TRADEOFF_DECADES` decades above the best r; say what is above."""
    best = min([design.constants.radii.r] + [p.r for p in points])
    low = 0.3 * min(design.eta, best)
    high = best * 10.0**TRADEOFF_DECADES
    if design.open_loop is not None:
        high = max(high, 10 * design.open_loop.radii.r)
    above = [p.r for p in points if p.r > high]
    axis.set_ylim(low, high)
    if not above:
        return ""
    return f"{len(above)} screened designs above the axis ($r$ up to ${math_number(max(above), 2)}$)"


def _log_limits(values: Sequence[float], pad: float = 1.6) -> tuple[float, float]:
    """Limits of a log axis holding every positive finite value with a margin of the factor ``pad``."""
    drawn = [v for v in values if math.isfinite(v) and v > 0]
    return min(drawn) / pad, max(drawn) * pad


def _tradeoff_groups(points: Sequence[TradeoffPoint]) -> list[tuple[str, list[TradeoffPoint], dict]]:
    """(gid, points, scatter style) of the trade-off figure: screening estimates per shape, the
    open loop, the certified designs."""
    shapes = sorted({p.shape for p in points if not p.certified})
    certified = [p for p in points if p.certified and p.shape != "open_loop"]
    groups = [
        (
            f"screen_{shape}",
            [p for p in points if not p.certified and p.shape == shape],
            {"s": 9, "color": _color(index), "alpha": 0.7, "label": f"screening estimate ({shape})", "zorder": 2},
        )
        for index, shape in enumerate(shapes)
    ]
    groups += [
        (
            "open_loop",
            [p for p in points if p.shape == "open_loop"],
            {"s": 80, "marker": "*", "color": _COLORS[4], "edgecolor": "k", "lw": 0.5, "label": "open loop $K = 0$"},
        ),
        (
            "certified",
            certified,
            {"s": 22, "marker": "s", "color": "k", "label": "certified", "zorder": 5},
        ),
    ]
    return groups


def _tradeoff_lines(axis: Axes, design: PreFeedbackDesign) -> None:
    """The target eta and the open-loop r as horizontal lines."""
    axis.axhline(
        design.eta, color=_COLORS[3], ls="--", lw=1.2, label=rf"target $\eta = {math_number(design.eta, 4)}$", gid="eta"
    )
    if design.open_loop is not None:
        r_open = design.open_loop.radii
        axis.axhline(
            r_open.r,
            color=_COLORS[4],
            ls=":",
            lw=1.2,
            label=f"open-loop $r = {radius_math(r_open)}$",
            gid="r_open_loop",
        )


def tradeoff_figure(design: PreFeedbackDesign, *, title: str = "") -> Figure:
    """r (top) and M (bottom) against the closed-loop decay rate rho(A + B K) of the gains explored.

    Screening estimates (sweep and refinement, not verified) are small markers, one colour per
    pole shape; certified points (:func:`~hfo_analysis.constants.compute_constants` of the pre-fed
    problem) are black squares drawn over the open-loop star (K = 0) and over the large ring
    marking the chosen design. The target eta and the open-loop r are horizontal lines. The
    bottom panel shows the peaking of M that gives r a positive minimum over the gains (Remark 5
    of the paper does not account for it). The legend counts the designs as ``hfo design`` does.

    Returns
    -------
    Figure
        Per panel, scatter collections with gids ``screen_<shape>``, ``certified``, ``open_loop``,
        ``chosen`` and lines ``eta``, ``r_open_loop`` (top).
    """
    points = [p for p in design.tradeoff if math.isfinite(p.r) and math.isfinite(p.M) and p.decay_rate > 0]
    figure, (ax_r, ax_m) = plt.subplots(2, 1, figsize=FIGURE_SIZE, sharex=True, layout="constrained")
    chosen = design.constants
    groups = _tradeoff_groups(points)
    decay_rates = [p.decay_rate for p in points] + [chosen.rho]
    for axis, key in ((ax_r, "r"), (ax_m, "M")):
        axis.scatter(
            [chosen.rho],
            [chosen.radii.r if key == "r" else chosen.M],
            s=170,
            marker="o",
            facecolor="none",
            edgecolor=_COLORS[3],
            lw=2,
            label="chosen: " + _radius_label(chosen.radii),
            gid="chosen",
            zorder=4,
        )
        for gid, group, style in groups:
            axis.scatter([p.decay_rate for p in group], [getattr(p, key) for p in group], gid=gid, **style)
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.grid(True, which="major", alpha=0.3)
    ax_m.set_xlim(*_log_limits(decay_rates, 1.3))
    ax_m.set_ylim(*_log_limits([p.M for p in points] + [chosen.M]))
    off_scale = _clip_radius_axis(ax_r, design, points)
    _tradeoff_lines(ax_r, design)
    ax_r.set_ylabel("radius $r$")
    ax_m.set_ylabel(r"$M$ (peaking)")
    ax_m.set_xlabel(r"closed-loop decay rate $\rho(A + BK)$ (s$^{-1}$)")
    handles, labels = ax_r.get_legend_handles_labels()
    if off_scale:
        handles.append(Line2D([], [], ls="none", gid="off_scale"))
        labels.append(off_scale)
    figure.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=SMALL_FONT, frameon=False)
    verdict = "reached" if design.achieved else "not reached"
    heading = (_plain(title) + ": " if title else "") + (
        f"{design.family}, {design.screen_evaluations} gains screened; target $r \\leq \\eta$ {verdict}"
    )
    figure.suptitle(heading, fontsize=TITLE_FONT)
    return figure


def plot_tradeoff(design: PreFeedbackDesign, path: str | Path, *, title: str = "") -> Path:
    """Draw :func:`tradeoff_figure` to ``path`` (.png or .pdf) and return the path."""
    return save_figure(tradeoff_figure(design, title=title), path)
