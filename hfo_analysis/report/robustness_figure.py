"""Matplotlib figure of a sampled robustness margin (Theorem 3): eps versus delta (Agg backend, files only).

As the kinds of :mod:`~hfo_analysis.report.figures`: :func:`robustness_figure` draws it and returns the open
figure (every data artist carries a ``gid``), :func:`plot_robustness` saves it with
:func:`~hfo_analysis.report.figures.save_figure`.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..robustness import RobustnessResult
from .figures import FIGURE_SIZE, save_figure

__all__ = ["robustness_figure", "plot_robustness"]


def _drawable(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """``values`` with the entries a log axis cannot show (inf, 0) replaced by NaN."""
    return np.where(np.isfinite(values) & (values > 0), values, np.nan)


def robustness_figure(result: RobustnessResult) -> Figure:
    """eps(delta) (log-log) with the target eps as a horizontal line and delta_max as a vertical one.

    The thick line (gid ``eps``) is eps(delta), the max over the sampled solutions; thin lines (gid
    ``solution:<label>``) are the sampled solutions one by one. Points where a perturbed solution
    jumps differently (G1/G2) from its closest nominal solution are circled (``patterns``); deltas
    where A + delta A_hat is not Hurwitz are shaded (``unstable``); ``target`` and ``delta_max``
    are the lines. Infinite or zero epsilons (and delta = 0) cannot be drawn on log axes and are
    left out.

    Parameters
    ----------
    result
        The result of :func:`~hfo_analysis.robustness.robustness_margin`.

    Returns
    -------
    Figure
        The open figure.
    """
    curve = [point for point in result.curve if point.delta > 0]
    deltas = np.array([point.delta for point in curve])
    figure, axis = plt.subplots(figsize=FIGURE_SIZE, layout="constrained")
    per_solution = np.array([point.per_solution for point in curve]).reshape(len(curve), len(result.solutions))
    for index, solution in enumerate(result.solutions):
        axis.plot(
            deltas,
            _drawable(per_solution[:, index]),
            lw=0.7,
            alpha=0.6,
            label=solution.label,
            gid=f"solution:{solution.label}",
        )
    eps_curve = _drawable(np.array([point.epsilon for point in curve]))
    axis.plot(deltas, eps_curve, color="black", lw=2.0, marker="o", ms=3.5, label="eps(delta) = max", gid="eps")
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
    unstable = [point.delta for point in curve if not point.hurwitz]
    if unstable:
        axis.axvspan(min(unstable), deltas.max(), color="0.9", zorder=0, gid="unstable")
        axis.text(
            min(unstable),
            0.03,
            " A + delta A_hat not Hurwitz",
            transform=axis.get_xaxis_transform(),
            fontsize=8,
            rotation=90,
            va="bottom",
        )
    axis.axhline(result.eps, color="tab:blue", ls="--", lw=1.2, label=f"target eps = {result.eps:g}", gid="target")
    if result.delta_max > 0:
        axis.axvline(
            result.delta_max,
            color="tab:green",
            ls="--",
            lw=1.2,
            label=f"delta_max = {result.delta_max:.4g}",
            gid="delta_max",
        )
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.set_xlabel("perturbation scale delta")
    axis.set_ylabel("sampled (tau, eps)-closeness eps(delta)")
    axis.set_title(
        f"robustness along '{result.direction.name}' (tau = {result.tau:g}, sampling = {result.sampling}): "
        "sampled estimate, not certified",
        fontsize=9,
    )
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return figure


def plot_robustness(result: RobustnessResult, path: str | Path) -> Path:
    """Draw :func:`robustness_figure` to ``path`` (.png or .pdf) and return the path.

    Raises
    ------
    ProblemError
        If the suffix is not .png or .pdf, or the directory does not exist
        (:func:`~hfo_analysis.report.figures.check_figure_path`).
    """
    return save_figure(robustness_figure(result), path)
