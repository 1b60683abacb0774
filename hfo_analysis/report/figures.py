"""Matplotlib figures of hybrid arcs, of the bounds of Theorems 1 and 2 and of the design trade-off.

Every figure exists in two forms: ``<kind>_figure(...) -> Figure`` draws it from already computed
objects (an arc, :class:`~hfo_analysis.constants.HFOConstants`, a
:class:`~hfo_analysis.design.PreFeedbackDesign`) and returns the open figure, so that callers and
tests can inspect what is drawn (every data artist carries a ``gid``); ``plot_<kind>(..., path)
-> Path`` draws and saves it (PNG at :data:`DPI`, or PDF) and closes it. Only
:func:`radius_versus_rate` computes something: the curve r(rho') of the ``bound`` figure, from
the same Lyapunov SDP and radius formula as :func:`~hfo_analysis.constants.choose_rate`.

Kinds:

* ``error``: ||x - x_tilde|| against t on a log axis with the bounds of eq. (C1lastoneone)
  (Theorem 1) and eq. (th2Lastone) (Theorem 2) and the radii r and r_proof, as Figure 1
  ("LSE-Combined") of the paper, one panel per run (nominal H_FO, perturbed H_FO^iota).
* ``arc``: the hybrid arc HyEQ-style (flows solid, jumps dashed) against t or against j.
* ``bound``: r and M as functions of the rate rho' in (0, rho), with the chosen rho_used.
* ``tradeoff``: r and M against the closed-loop decay rate of the pre-feedback gains explored by
  :func:`~hfo_analysis.design.design_prefeedback` (Remark tunerho).

The Agg backend is used: figures are written to files only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

from ..arc import HybridArc  # noqa: E402
from ..certify import LyapunovSDP  # noqa: E402
from ..constants import (  # noqa: E402
    HFOConstants,
    Radii,
    radius_formula,
    sampled_exponential_peak,
    state_error_bound,
    theorem1_constant,
)
from ..errors import ProblemError  # noqa: E402
from .latex import math_number  # noqa: E402

if TYPE_CHECKING:
    from ..design import PreFeedbackDesign, TradeoffPoint

__all__ = [
    "DPI",
    "FIGURE_SIZE",
    "FIGURE_SUFFIXES",
    "RateCurve",
    "radius_versus_rate",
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

#: Size (inches) of every figure: readable as a full-width figure of a paper or a report.
FIGURE_SIZE = (8.0, 4.5)

#: File suffixes :func:`save_figure` writes.
FIGURE_SUFFIXES = (".png", ".pdf")

#: Number of times at which the bound curves of the ``error`` figure are evaluated.
BOUND_POINTS = 801

#: Decades of r above the best design shown by the ``tradeoff`` figure (slow designs reach r ~ 1e20).
TRADEOFF_DECADES = 4

#: Default grid of rho'/rho of :func:`radius_versus_rate` (M(rho') blows up as rho' -> rho).
RATE_RATIOS = tuple(float(s) for s in np.concatenate([np.linspace(0.01, 0.97, 49), [0.98, 0.99, 0.995]]))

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


def save_figure(figure: Figure, path: str | Path) -> Path:
    """Save ``figure`` to ``path`` (.png at :data:`DPI`, or .pdf) and close it.

    Raises
    ------
    ProblemError
        As :func:`check_figure_path`.
    """
    try:
        path = check_figure_path(path)
        figure.savefig(path, dpi=DPI, bbox_inches="tight")
    finally:
        plt.close(figure)
    return path


def _plain(text: str) -> str:
    """Plain text (a title) for matplotlib: a ``$`` is a dollar, not the start of mathtext."""
    return text.replace("$", r"\$")


def _color(index: int) -> str:
    return _COLORS[index % len(_COLORS)]


def _radius_label(radii: Radii) -> str:
    """``$r \\leq 101.7$ (certified)`` with the certified upper bound rounded up, or the float r."""
    if radii.certified:
        return rf"$r \leq {math_number(radii.upper['r'], 4, 'up')}$ (certified)"
    return rf"$r = {math_number(radii.r, 4)}$ (NOT certified)"


def _hypotheses_note(constants: HFOConstants) -> str:
    """'' if Theorem 1's hypotheses hold, else which fail (for legend labels)."""
    if constants.theorem1_applies:
        return ""
    failing = []
    if not constants.steps.q_in_unit_interval:
        failing.append(f"$q = {constants.steps.q:.3g}" + (r" > 1$" if constants.steps.q >= 1 else r" \notin (0,1)$"))
    if constants.ell < 1:
        failing.append(r"$\ell = 0$")
    return " (hypotheses fail: " + ", ".join(failing) + ")"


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
            " (A defective)" if constants.spectrum.defective else ""
        )
    else:
        note += "$"
    M = math_number(constants.M, 4, "up" if certified else "nearest")
    return note + (f", $M = {M}$ (certified)" if certified else f", $M = {M}$ (NOT certified)")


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
        *_segments(x, values, np.flatnonzero(~same_j)), color=color, lw=0.8, ls="--", alpha=0.7, gid=f"{gid}_jumps"
    )


def arc_figure(
    arc: HybridArc, x_opt: NDArray[np.float64], *, title: str = "", versus: Literal["t", "j"] = "t"
) -> Figure:
    """The hybrid arc HyEQ-style: (u, z), y_s, the timers and ||x - x_tilde||, flows solid, jumps dashed.

    Parameters
    ----------
    arc
        The simulated arc.
    x_opt
        The optimal steady state x_tilde = -A^{-1} B u_tilde.
    title
        Figure title.
    versus
        Abscissa: ordinary time ``"t"``, or the jump counter ``"j"`` (flows are then vertical
        segments at constant j and jumps go from j to j + 1, as HyEQ's ``plotHybrid``).

    Returns
    -------
    Figure
        Data lines carry the gids ``u1``, ``z1``, ``ys1``, ..., ``tau_c``, ``tau_g``, ``error``
        (flows) and the same names with ``_jumps`` (jumps).
    """
    if versus not in ("t", "j"):
        raise ProblemError(f"versus: expected 't' or 'j', found {versus!r}")
    x = arc.t if versus == "t" else arc.j.astype(float)
    figure, axes = plt.subplots(2, 2, figsize=FIGURE_SIZE, sharex=True, layout="constrained")
    ax_input, ax_output, ax_timers, ax_error = axes.ravel()
    m = arc.u.shape[1]
    for i in range(m):
        sub = f"_{{{i + 1}}}" if m > 1 else ""
        _hybrid_lines(ax_input, arc, x, arc.u[:, i], f"$u{sub}$", _color(i), f"u{i + 1}")
        _hybrid_lines(ax_input, arc, x, arc.z[:, i], f"$z{sub}$", _color(i + m), f"z{i + 1}")
    ax_input.set_ylabel(r"input $u$, iterate $z$")
    for i in range(arc.ys.shape[1]):
        _hybrid_lines(ax_output, arc, x, arc.ys[:, i], f"$y_{{s,{i + 1}}}$", _color(i), f"ys{i + 1}")
    ax_output.set_ylabel(r"sampled output $y_s$")
    _hybrid_lines(ax_timers, arc, x, arc.tau_c, r"$\tau_c$", _COLORS[0], "tau_c")
    _hybrid_lines(ax_timers, arc, x, arc.tau_g, r"$\tau_g$", _COLORS[1], "tau_g")
    ax_timers.set_ylabel("timers")
    ax_timers.set_ylim(top=1.4 * float(max(np.max(arc.tau_c), np.max(arc.tau_g))))  # room for the legend
    error = arc.error(x_opt)
    _hybrid_lines(ax_error, arc, x, np.where(error > 0, error, np.nan), r"$\|x-\tilde x\|$", "k", "error")
    ax_error.set_yscale("log")
    ax_error.set_ylabel(r"$\|x-\tilde x\|$")
    for axis in (ax_timers, ax_error):
        axis.set_xlabel("$t$" if versus == "t" else "$j$")
    for axis in (ax_input, ax_output):
        axis.legend(loc="best", fontsize=7, ncol=2, framealpha=0.8)
    ax_timers.legend(loc="upper center", fontsize=7, ncol=2, framealpha=0.8)
    for axis in axes.ravel():
        axis.grid(True, alpha=0.3)
    if title:
        figure.suptitle(_plain(title), fontsize=10)
    return figure


def plot_arc(
    arc: HybridArc,
    x_opt: NDArray[np.float64],
    path: str | Path,
    title: str = "",
    *,
    versus: Literal["t", "j"] = "t",
) -> Path:
    """Draw :func:`arc_figure` to ``path`` (.png or .pdf) and return the path."""
    return save_figure(arc_figure(arc, x_opt, title=title, versus=versus), path)


# -- error versus the bounds of Theorems 1 and 2 (Figure 1) ---------------------------------------------


def _bound_times(t_end: float, tau_min: float) -> NDArray[np.float64]:
    """Uniform times in [0, t_end] plus tau_min, where the settling term of the bound starts."""
    times = np.linspace(0.0, t_end, BOUND_POINTS)
    return np.union1d(times, [tau_min]) if tau_min < t_end else times


def _error_panel(
    axis: Axes,
    arc: HybridArc,
    x_opt: NDArray[np.float64],
    constants: HFOConstants,
    contraction: Literal["paper", "sound"],
) -> tuple[float, float]:
    """One panel of :func:`error_figure`; returns (smallest positive error, largest bound value)."""
    error = arc.error(x_opt)
    positive = error > 0
    axis.semilogy(arc.t[positive], error[positive], color="k", lw=1.1, label=r"$\|x-\tilde x\|$", gid="error")
    times = _bound_times(arc.t_final, constants.timing.tau_min)
    note, radii, highest = _hypotheses_note(constants), constants.radii, 0.0
    for theorem, color, style in ((1, _COLORS[0], "-"), (2, _COLORS[1], "--")):
        bound = state_error_bound(constants, times, float(error[0]), theorem=theorem, contraction=contraction)
        label = f"Theorem {theorem} bound{note}{_inequality_note(constants) if theorem == 1 else ''}"
        axis.semilogy(times, bound, color=color, ls=style, lw=1.4, label=label, gid=f"theorem{theorem}")
        highest = max(highest, float(np.max(bound)))
    axis.axhline(
        radii.r, color=_COLORS[3], ls=":", lw=1.4, label=rf"$r = {math_number(radii.r, 5)}$ (Theorem 1)", gid="r"
    )
    axis.axhline(
        radii.r_proof,
        color=_COLORS[2],
        ls="-.",
        lw=1.2,
        label=rf"$r_{{\mathrm{{proof}}}} = {math_number(radii.r_proof, 5)}$ (eq. (C1lastoneone))",
        gid="r_proof",
    )
    final = float(error[-1])
    if final > 0:
        axis.text(
            0.97,
            0.55,
            rf"$r\,/\,\|x(T)-\tilde x\| = {math_number(radii.r / final, 3)}$",
            transform=axis.transAxes,
            ha="right",
            fontsize=8.5,
            bbox={"facecolor": "white", "edgecolor": "0.7", "alpha": 0.9},
            gid="gap",
        )
    axis.set_xlabel("$t$")
    axis.set_xlim(0, arc.t_final)
    axis.grid(True, which="major", alpha=0.3)
    return (float(np.min(error[positive])) if np.any(positive) else math.inf), highest


def error_figure(
    runs: Mapping[str, HybridArc],
    x_opt: NDArray[np.float64],
    constants: HFOConstants,
    *,
    title: str = "",
    contraction: Literal["paper", "sound"] = "paper",
    reference: frozenset[str] = frozenset(),
) -> Figure:
    """||x - x_tilde|| against t (log axis) with the bounds of Theorems 1 and 2, as Figure 1 of the paper.

    One panel per run (the paper shows H_FO left, H_FO^iota right). Each panel draws the
    simulated error at every row of the arc, the bounds of eq. (C1lastoneone) (Theorem 1) and
    eq. (th2Lastone) (Theorem 2) on ||x(t, j) - x_tilde|| from
    :func:`~hfo_analysis.constants.state_error_bound` with error0 = ||x(0, 0) - x_tilde||, and the
    horizontal lines r (the radius defined above Theorem 1) and r_proof (the radius the proof
    supports, the limit of the Theorem 1 bound). The bounds are drawn even when Theorem 1's
    hypotheses fail; the legend then says so. They are bounds of the nominal H_FO: on a perturbed
    run they are a reference only (Theorem 2 gives (tau, epsilon)-closeness, Def. 5.23).

    Parameters
    ----------
    runs
        Panel title -> arc, in panel order.
    x_opt
        x_tilde of the nominal problem.
    constants
        :func:`~hfo_analysis.constants.compute_constants` of the nominal problem.
    title
        Figure title.
    contraction
        Per-iteration factor of the bounds: the paper's q^{ell/2} or the sound
        min(1, ||I - gamma Qu||)^ell.
    reference
        Titles of the runs (perturbed ones) for which the nominal bounds are a reference only;
        their panel title says so.

    Returns
    -------
    Figure
        Per panel, lines with gids ``error``, ``theorem1``, ``theorem2``, ``r``, ``r_proof``, and
        a text with gid ``gap`` giving r / final error.
    """
    if not runs:
        raise ProblemError("error figure: expected at least one run")
    figure, axes = plt.subplots(1, len(runs), figsize=FIGURE_SIZE, sharey=True, layout="constrained", squeeze=False)
    lowest, highest = math.inf, 0.0
    for axis, (label, arc) in zip(axes[0], runs.items(), strict=True):
        low, high = _error_panel(axis, arc, x_opt, constants, contraction)
        lowest, highest = min(lowest, low), max(highest, high)
        final = float(arc.error(x_opt)[-1])
        heading = f"{label}: final error {final:.3g}"
        axis.set_title(heading + ("\n(nominal bounds: a reference only)" if label in reference else ""), fontsize=9)
    axes[0, 0].set_ylabel(r"$\|x-\tilde x\|$")
    if math.isfinite(lowest):
        axes[0, 0].set_ylim(lowest / 10, highest * 5)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    heading = (_plain(title) + "\n" if title else "") + "bounds with " + _rate_note(constants)
    figure.suptitle(heading, fontsize=10)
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
) -> Path:
    """Draw :func:`error_figure` to ``path`` (.png or .pdf) and return the path."""
    figure = error_figure(runs, x_opt, constants, title=title, contraction=contraction, reference=reference)
    return save_figure(figure, path)


# -- r and M against the rate rho' --------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RateCurve:
    """The radius r and the constant M as functions of the decay rate rho' (why rho_used was chosen).

    Attributes
    ----------
    rates
        The rates rho' (increasing, in (0, rho]).
    M
        M(rho') = sqrt(kappa(rho')) of the Lyapunov SDP (:class:`~hfo_analysis.certify.LyapunovSDP`,
        floating point, 1 where rho' <= -log_norm(A)); ``inf`` where the SDP is not solved.
    M_sampled
        sup_t ||e^{At}|| e^{rho' t} sampled (:func:`~hfo_analysis.constants.sampled_exponential_peak`):
        a lower bound of the best M(rho').
    r
        The radius above Theorem 1 with M(rho'): M ||B|| d_U / rho' (2 - e^{-rho' tau_min} + q^{ell/2}),
        the objective :func:`~hfo_analysis.constants.choose_rate` minimises.
    r_proof
        The same with e^{-rho' tau_max} (eq. (C1lastoneone)).
    r_sampled
        r with M_sampled: no certificate of ||e^{At}|| <= M e^{-rho' t} gives a smaller r at rho'.
    method
        How the curves were computed.
    """

    rates: NDArray[np.float64]
    M: NDArray[np.float64]
    M_sampled: NDArray[np.float64]
    r: NDArray[np.float64]
    r_proof: NDArray[np.float64]
    r_sampled: NDArray[np.float64]
    method: str


def radius_versus_rate(
    A: NDArray[np.float64], constants: HFOConstants, ratios: ArrayLike | None = None, *, peak_points: int = 400
) -> RateCurve:
    """r(rho') and M(rho') on a grid of rho'/rho, with the same SDP and formula as ``choose_rate``.

    Parameters
    ----------
    A
        The system matrix the constants were computed for.
    constants
        :func:`~hfo_analysis.constants.compute_constants` of the problem (rho, ||B||, d_U, q, ell, timing).
    ratios
        Values of rho'/rho in (0, 1]; by default :data:`RATE_RATIOS` (plus 1 when A is not
        defective) plus the chosen ratio ``constants.choice.ratio``.
    peak_points
        Uniform samples of each :func:`~hfo_analysis.constants.sampled_exponential_peak`.
    """
    spectrum = constants.spectrum
    if ratios is None:
        extra = [constants.choice.ratio] + ([] if spectrum.defective else [1.0])
        ratios = np.union1d(RATE_RATIOS, extra)
    ratios = np.asarray(ratios, dtype=float)
    if ratios.ndim != 1 or ratios.size == 0 or np.any(ratios <= 0) or np.any(ratios > 1):
        raise ProblemError("ratios: expected a non-empty vector of values in (0, 1]")
    rates = np.sort(ratios) * spectrum.rho
    sdp = LyapunovSDP(A)
    M = np.array([1.0 if rate <= -spectrum.log_norm else math.sqrt(sdp.solve(rate).kappa) for rate in rates])
    M_sampled = np.array([sampled_exponential_peak(A, rate, points=peak_points).value for rate in rates])
    timing, steps = constants.timing, constants.steps
    factor = steps.sqrt_q**constants.ell
    scale = (constants.norm_B, constants.diameter.value)

    def radius(m: NDArray[np.float64], tau: float) -> NDArray[np.float64]:
        return radius_formula(m, *scale, rates, tau, factor)

    return RateCurve(
        rates=rates,
        M=M,
        M_sampled=M_sampled,
        r=radius(M, timing.tau_min),
        r_proof=radius(M, timing.tau_max),
        r_sampled=radius(M_sampled, timing.tau_min),
        method=(
            f"{rates.size} rates; M = sqrt(kappa) of the Lyapunov SDP (cvxpy + Clarabel, floats, not verified), "
            "M_sampled = sampled sup ||e^(At)|| e^(rho' t); r from radius_formula"
        ),
    )


def bound_figure(curve: RateCurve, constants: HFOConstants, *, title: str = "") -> Figure:
    """Why rho' was chosen: r(rho') (top) and M(rho') (bottom), log axes, with rho_used marked.

    Parameters
    ----------
    curve
        From :func:`radius_versus_rate`.
    constants
        The constants whose rho_used, certified M and r are marked.
    title
        Figure title.

    Returns
    -------
    Figure
        Lines with gids ``r``, ``r_proof``, ``r_sampled`` (top), ``M``, ``M_sampled`` (bottom) and
        markers ``r_chosen``, ``M_chosen``.
    """
    figure, (ax_r, ax_m) = plt.subplots(2, 1, figsize=FIGURE_SIZE, sharex=True, layout="constrained")
    rates = curve.rates
    ax_r.semilogy(rates, curve.r, color=_COLORS[0], lw=1.5, label=r"$r(\rho')$, Lyapunov $M$", gid="r")
    ax_r.semilogy(
        rates, curve.r_proof, color=_COLORS[2], ls="-.", lw=1.1, label=r"$r_{\mathrm{proof}}(\rho')$", gid="r_proof"
    )
    ax_r.semilogy(
        rates,
        curve.r_sampled,
        color="0.5",
        ls=":",
        lw=1.3,
        label=r"$r$ with sampled $M$ (no certificate does better)",
        gid="r_sampled",
    )
    radii = constants.radii
    chosen = rf"chosen $\rho' = {math_number(constants.rho_used, 4)}$: {_radius_label(radii)}"
    ax_r.plot([constants.rho_used], [radii.r], "o", color=_COLORS[3], ms=7, label=chosen, gid="r_chosen")
    ax_m.semilogy(rates, curve.M, color=_COLORS[1], lw=1.5, label=r"$M(\rho') = \sqrt{\kappa}$ (Lyapunov SDP)", gid="M")
    ax_m.semilogy(
        rates,
        curve.M_sampled,
        color="0.5",
        ls=":",
        lw=1.3,
        label=r"$\mathrm{sup}_t\,\|e^{At}\|\,e^{\rho' t}$ (sampled)",
        gid="M_sampled",
    )
    certified = constants.bound.certified
    M_label = rf"$M = {math_number(constants.M, 4, 'up' if certified else 'nearest')}$ " + (
        "(certified)" if certified else "(NOT certified)"
    )
    ax_m.plot([constants.rho_used], [constants.M], "o", color=_COLORS[3], ms=7, label=M_label, gid="M_chosen")
    rho_label = rf"$\rho = {math_number(constants.rho, 4)}$" + (
        r" ($M \to \infty$: A defective)" if constants.spectrum.defective else ""
    )
    for axis in (ax_r, ax_m):
        axis.axvline(constants.rho_used, color=_COLORS[3], lw=0.8, alpha=0.6)
        axis.axvline(constants.rho, color="k", lw=0.8, ls="--", label=rho_label if axis is ax_m else None)
        axis.grid(True, which="major", alpha=0.3)
        axis.legend(loc="upper center", fontsize=7.5, framealpha=0.85)
    finite_r = curve.r[np.isfinite(curve.r)]
    if finite_r.size:  # the minimum matters, not the blow-up as rho' -> rho: clip at 100 r_min
        low = min(float(np.min(curve.r_sampled)), float(np.min(finite_r)), radii.r)
        ax_r.set_ylim(0.5 * low, min(100 * low, 3 * float(np.max(finite_r))))
    ax_r.set_ylabel("radius")
    ax_m.set_ylabel("$M$")
    ax_m.set_xlabel(r"decay rate $\rho'$")
    ax_m.set_xlim(0, constants.rho * 1.02)
    heading = (_plain(title) + "\n" if title else "") + (
        r"$r(\rho') = M(\rho')\,\|B\|\,d_U/\rho'\,(2 - e^{-\rho'\tau_{\min}} + q^{\ell/2})$, minimised over $\rho'$"
    )
    figure.suptitle(heading, fontsize=10)
    return figure


def plot_bound(curve: RateCurve, constants: HFOConstants, path: str | Path, *, title: str = "") -> Path:
    """Draw :func:`bound_figure` to ``path`` (.png or .pdf) and return the path."""
    return save_figure(bound_figure(curve, constants, title=title), path)


# -- the pre-feedback design trade-off (Remark tunerho) ---------------------------------------------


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
    return f"{len(above)} screened designs above the axis\n(r up to ${math_number(max(above), 2)}$)"


def tradeoff_figure(design: PreFeedbackDesign, *, title: str = "") -> Figure:
    """r (top) and M (bottom) against the closed-loop decay rate rho(A + B K) of the gains explored.

    Screening estimates (sweep and refinement, not verified) are small markers, one colour per
    pole shape; certified points (:func:`~hfo_analysis.constants.compute_constants` of the pre-fed
    problem) are large squares, the open loop K = 0 a star and the chosen design a circle. The
    target eta and the open-loop r are horizontal lines. The bottom panel shows the peaking of M
    that gives r a positive minimum over the gains (Remark tunerho does not account for it).

    Returns
    -------
    Figure
        Per panel, scatter collections with gids ``screen_<shape>``, ``certified``, ``open_loop``,
        ``chosen`` and lines ``eta``, ``r_open_loop`` (top).
    """
    points = [p for p in design.tradeoff if math.isfinite(p.r) and math.isfinite(p.M) and p.decay_rate > 0]
    figure, (ax_r, ax_m) = plt.subplots(2, 1, figsize=FIGURE_SIZE, sharex=True, layout="constrained")
    shapes = sorted({p.shape for p in points if not p.certified})
    chosen = design.constants
    groups = [
        (
            f"screen_{shape}",
            [p for p in points if not p.certified and p.shape == shape],
            {"s": 10, "color": _color(index), "alpha": 0.6, "label": f"screening estimate ({shape})"},
        )
        for index, shape in enumerate(shapes)
    ]
    groups += [
        (
            "certified",
            [p for p in points if p.certified and p.shape != "open_loop"],
            {"s": 45, "marker": "s", "facecolor": "none", "edgecolor": "k", "lw": 1.2, "label": "certified"},
        ),
        (
            "open_loop",
            [p for p in points if p.shape == "open_loop"],
            {
                "s": 90,
                "marker": "*",
                "color": _COLORS[4],
                "edgecolor": "k",
                "lw": 0.5,
                "label": "open loop $K = 0$",
                "zorder": 3,
            },
        ),
    ]
    for axis, key in ((ax_r, "r"), (ax_m, "M")):
        for gid, group, style in groups:
            axis.scatter([p.decay_rate for p in group], [getattr(p, key) for p in group], gid=gid, **style)
        axis.scatter(
            [chosen.rho],
            [chosen.radii.r if key == "r" else chosen.M],
            s=70,
            marker="o",
            facecolor="none",
            edgecolor=_COLORS[3],
            lw=2,
            label="chosen: " + _radius_label(chosen.radii),
            gid="chosen",
            zorder=4,
        )
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.grid(True, which="major", alpha=0.3)
    off_scale = _clip_radius_axis(ax_r, design, points)
    ax_r.axhline(
        design.eta, color=_COLORS[3], ls="--", lw=1.2, label=rf"target $\eta = {math_number(design.eta, 4)}$", gid="eta"
    )
    if design.open_loop is not None:
        r_open = design.open_loop.radii.r
        ax_r.axhline(
            r_open,
            color=_COLORS[4],
            ls=":",
            lw=1.2,
            label=f"open-loop $r = {math_number(r_open, 4)}$",
            gid="r_open_loop",
        )
    ax_r.set_ylabel("radius $r$")
    ax_m.set_ylabel(r"$M$ (peaking)")
    ax_m.set_xlabel(r"closed-loop decay rate $\rho(A + BK)$")
    handles, labels = ax_r.get_legend_handles_labels()
    if off_scale:
        handles.append(Line2D([], [], ls="none", gid="off_scale"))
        labels.append(off_scale)
    figure.legend(handles, labels, loc="outside right center", fontsize=7.5, frameon=False)
    verdict = "reached" if design.achieved else "NOT reached"
    heading = (_plain(title) + "\n" if title else "") + (
        f"pre-feedback design ({design.design_method}, Remark tunerho): "
        rf"$r \leq \eta$ {verdict}, best design: {_radius_label(chosen.radii)}"
    )
    figure.suptitle(heading, fontsize=10)
    return figure


def plot_tradeoff(design: PreFeedbackDesign, path: str | Path, *, title: str = "") -> Path:
    """Draw :func:`tradeoff_figure` to ``path`` (.png or .pdf) and return the path."""
    return save_figure(tradeoff_figure(design, title=title), path)
