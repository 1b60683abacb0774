"""Matplotlib figures of hybrid arcs (Agg backend, files only)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from ..arc import HybridArc  # noqa: E402

__all__ = ["plot_arc"]


def _segments(arc: HybridArc, values: NDArray[np.float64], rows: NDArray[np.int64]):
    """Pairs (row, row + 1) as NaN-separated polylines (one draw call for all of them)."""
    t = np.column_stack([arc.t[rows], arc.t[rows + 1], np.full(rows.size, np.nan)]).ravel()
    v = np.column_stack([values[rows], values[rows + 1], np.full(rows.size, np.nan)]).ravel()
    return t, v


def _hybrid_lines(axis, arc: HybridArc, values: NDArray[np.float64], label: str, color: str) -> None:
    """Draw ``values`` (one per row) HyEQ-style: flows solid, jumps dashed."""
    same_j = np.diff(arc.j) == 0
    axis.plot(*_segments(arc, values, np.flatnonzero(same_j)), color=color, lw=1.2, label=label)
    axis.plot(*_segments(arc, values, np.flatnonzero(~same_j)), color=color, lw=0.8, ls="--", alpha=0.7)


def plot_arc(arc: HybridArc, x_opt: NDArray[np.float64], path: str | Path, title: str = "") -> Path:
    """Plot the hybrid arc (u, z, y_s, timers; flows solid, jumps dashed) and ||x - x_tilde||.

    Parameters
    ----------
    arc
        The simulated arc.
    x_opt
        The optimal steady state x_tilde = -A^{-1} B u_tilde.
    path
        Output file (.png or .pdf).
    title
        Figure title.
    """
    figure, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i in range(arc.u.shape[1]):
        _hybrid_lines(axes[0], arc, arc.u[:, i], f"$u_{{{i + 1}}}$", colors[i % len(colors)])
        _hybrid_lines(axes[0], arc, arc.z[:, i], f"$z_{{{i + 1}}}$", colors[(i + 3) % len(colors)])
    axes[0].set_ylabel("input / iterate")
    for i in range(arc.ys.shape[1]):
        _hybrid_lines(axes[1], arc, arc.ys[:, i], f"$y_{{s,{i + 1}}}$", colors[i % len(colors)])
    axes[1].set_ylabel("sampled output")
    _hybrid_lines(axes[2], arc, arc.tau_c, r"$\tau_c$", colors[0])
    _hybrid_lines(axes[2], arc, arc.tau_g, r"$\tau_g$", colors[1])
    axes[2].set_ylabel("timers")
    error = np.maximum(arc.error(x_opt), 1e-300)
    axes[3].semilogy(arc.t, error, color="k", lw=1.0)
    axes[3].set_ylabel(r"$\|x - \tilde{x}\|$")
    axes[3].set_xlabel("t")
    for axis in axes[:3]:
        axis.legend(loc="upper right", fontsize=7, ncol=4)
    for axis in axes:
        axis.grid(True, alpha=0.3)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path
