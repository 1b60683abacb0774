"""Matplotlib figure of a sampled robustness margin (Theorem 3): eps versus delta (Agg backend, files only).

As the kinds of :mod:`~hfo_analysis.report.figures`: :func:`robustness_figure` draws it and returns the open
figure (every data artist carries a ``gid``), :func:`plot_robustness` saves it with
:func:`~hfo_analysis.report.figures.save_figure`.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..robustness import RobustnessPoint, RobustnessResult
from .figures import FIGURE_SIZE, SMALL_FONT, TITLE_FONT, save_figure
from .latex import math_number

__all__ = ["robustness_figure", "plot_robustness"]


def _drawable(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """``values`` with the entries a log axis cannot show (inf, 0) replaced by NaN."""
    return np.where(np.isfinite(values) & (values > 0), values, np.nan)


def robustness_figure(result: RobustnessResult, *, mu_star: float | None = None) -> Figure:
    """eps(delta) (log-log) with the target eps as a horizontal line and delta_max as a vertical one.

    The thick line (gid ``eps``) is eps(delta), the max over the sampled solutions; the thin grey
    lines (gids ``solution:<label>``, one legend entry) are the sampled solutions one by one.
    Points where a perturbed solution jumps differently (G1/G2) from its closest nominal solution
    are circled (``patterns``). The deltas where A + delta A_hat is not Hurwitz are shaded
    (``unstable``) from ``mu_star`` when it is known (the exact margin of
    :func:`~hfo_analysis.worstcase.directional_margin`), else from the first evaluated delta found
    not Hurwitz. Infinite or zero epsilons (and delta = 0) cannot be drawn on log axes and are
    left out.

    Parameters
    ----------
    result
        The result of :func:`~hfo_analysis.robustness.robustness_margin`.
    mu_star
        The smallest delta with A + delta A_hat not Hurwitz, if known.

    Returns
    -------
    Figure
        The open figure.
    """
    curve = [point for point in result.curve if point.delta > 0]
    deltas = np.array([point.delta for point in curve])
    figure, axis = plt.subplots(figsize=FIGURE_SIZE, layout="constrained")
    _draw_solutions(axis, result, curve, deltas)
    eps_curve = _drawable(np.array([point.epsilon for point in curve]))
    _draw_epsilon(axis, curve, deltas, eps_curve)
    _shade_unstable(axis, curve, deltas, mu_star)
    _draw_thresholds(axis, result)
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.set_xlabel(r"perturbation scale $\delta$")
    axis.set_ylabel(r"sampled $(\tau, \varepsilon)$-closeness $\varepsilon(\delta)$")
    figure.suptitle(
        f"robustness along '{result.direction.name}' ($\\tau = {math_number(result.tau, 4)}$, "
        f"sampling {result.sampling}): a sampled estimate, not certified",
        fontsize=TITLE_FONT,
    )
    axis.grid(True, which="major", alpha=0.3)
    figure.legend(loc="outside lower center", ncol=3, fontsize=SMALL_FONT, frameon=False)
    return figure


def _draw_solutions(
    axis: Axes, result: RobustnessResult, curve: list[RobustnessPoint], deltas: NDArray[np.float64]
) -> None:
    """The thin grey lines: each sampled solution's epsilon against delta (one legend entry)."""
    per_solution = np.array([point.per_solution for point in curve]).reshape(len(curve), len(result.solutions))
    for index, solution in enumerate(result.solutions):
        axis.plot(
            deltas,
            _drawable(per_solution[:, index]),
            color="0.55",
            lw=0.9,
            alpha=0.8,
            label=f"each of the {len(result.solutions)} sampled solutions" if index == 0 else None,
            gid=f"solution:{solution.label}",
        )


def _draw_epsilon(
    axis: Axes, curve: list[RobustnessPoint], deltas: NDArray[np.float64], eps_curve: NDArray[np.float64]
) -> None:
    """The thick line eps(delta), with the points whose jump sequences differ circled."""
    axis.plot(
        deltas,
        eps_curve,
        color="black",
        lw=2.0,
        marker="o",
        ms=3.5,
        label=r"$\varepsilon(\delta)$: their maximum",
        gid="eps",
    )
    broken = np.array([not all(point.patterns_match) for point in curve], dtype=bool)
    if np.any(broken):
        axis.plot(
            deltas[broken],
            eps_curve[broken],
            ls="none",
            marker="o",
            ms=8,
            mfc="none",
            mec="tab:red",
            label="jump sequences differ",
            gid="patterns",
        )


def _shade_unstable(
    axis: Axes, curve: list[RobustnessPoint], deltas: NDArray[np.float64], mu_star: float | None
) -> None:
    """Shade the deltas where A + delta A_hat is not Hurwitz: from mu_star, else the first such delta."""
    unstable = [point.delta for point in curve if not point.hurwitz]
    start = mu_star if mu_star is not None and np.isfinite(mu_star) else (min(unstable) if unstable else None)
    if start is not None and deltas.size and start <= deltas.max():
        origin = rf"$\mu^* = {math_number(start, 4)}$" if mu_star is not None else "first evaluated"
        axis.axvspan(
            start,
            1.3 * deltas.max(),  # to beyond the last delta: the region goes on
            color="0.88",
            zorder=0,
            gid="unstable",
            label=rf"$A + \delta\hat A$ not Hurwitz (from {origin})",
        )


def _draw_thresholds(axis: Axes, result: RobustnessResult) -> None:
    """The target eps (horizontal) and, when positive, delta_max (vertical) as dashed lines."""
    lines = [(axis.axhline, result.eps, "tab:blue", rf"target $\varepsilon = {math_number(result.eps, 4)}$", "target")]
    if result.delta_max > 0:
        delta_label = rf"$\delta_{{\max}} = {math_number(result.delta_max, 4)}$"
        lines.append((axis.axvline, result.delta_max, "tab:green", delta_label, "delta_max"))
    for draw, value, color, label, gid in lines:
        draw(value, color=color, ls="--", lw=1.2, label=label, gid=gid)


def plot_robustness(result: RobustnessResult, path: str | Path, *, mu_star: float | None = None) -> Path:
    """Draw :func:`robustness_figure` to ``path`` (.png or .pdf) and return the path.

    Raises
    ------
    ProblemError
        If the suffix is not .png or .pdf, or the directory does not exist
        (:func:`~hfo_analysis.report.figures.check_figure_path`).
    """
    return save_figure(robustness_figure(result, mu_star=mu_star), path)
