"""Matplotlib figure of a sampled robustness margin (Theorem 3): eps versus delta (Agg backend, files only)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..robustness import RobustnessResult  # noqa: E402

__all__ = ["plot_robustness"]


def plot_robustness(result: RobustnessResult, path: str | Path) -> Path:
    """Plot eps(delta) (log-log) with the target eps as a horizontal line and delta_max as a vertical one.

    The thick line is eps(delta), the max over the sampled solutions; thin lines are the sampled
    solutions one by one. Points where a perturbed solution jumps differently (G1/G2) from its
    closest nominal solution are circled; deltas where A + delta A_hat is not Hurwitz are shaded.
    Infinite or zero epsilons (and delta = 0) cannot be drawn on log axes and are left out.

    Parameters
    ----------
    result
        The result of :func:`~hfo_analysis.robustness.robustness_margin`.
    path
        Output file (``.png`` or ``.pdf``).

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    curve = [point for point in result.curve if point.delta > 0]
    deltas = np.array([point.delta for point in curve])
    figure, axis = plt.subplots(figsize=(8.0, 4.5), layout="constrained")

    def drawable(values: np.ndarray) -> np.ndarray:
        return np.where(np.isfinite(values) & (values > 0), values, np.nan)

    per_solution = np.array([point.per_solution for point in curve]).reshape(len(curve), len(result.solutions))
    for index, solution in enumerate(result.solutions):
        axis.plot(deltas, drawable(per_solution[:, index]), lw=0.7, alpha=0.6, label=solution.label)
    eps_curve = drawable(np.array([point.epsilon for point in curve]))
    axis.plot(deltas, eps_curve, color="black", lw=2.0, marker="o", ms=3.5, label="eps(delta) = max")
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
        )
    unstable = [point.delta for point in curve if not point.hurwitz]
    if unstable:
        axis.axvspan(min(unstable), deltas.max() if deltas.size else min(unstable), color="0.9", zorder=0)
        axis.text(
            min(unstable),
            0.03,
            " A + delta A_hat not Hurwitz",
            transform=axis.get_xaxis_transform(),
            fontsize=8,
            rotation=90,
            va="bottom",
        )
    axis.axhline(result.eps, color="tab:blue", ls="--", lw=1.2, label=f"target eps = {result.eps:g}")
    if result.delta_max > 0:
        axis.axvline(result.delta_max, color="tab:green", ls="--", lw=1.2, label=f"delta_max = {result.delta_max:.4g}")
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
    figure.savefig(path, dpi=150)
    plt.close(figure)
    return path
