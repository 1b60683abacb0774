"""Exact global contraction for one input and an interval U (post_jump).

The period map with the projection is a continuous piecewise-linear map of the interval, computed
exactly in rational arithmetic; the worst ratio |F_k(u) - u*| / |u - u*| over U is attained at a
breakpoint or as a one-sided slope at u*.
"""

from __future__ import annotations

import flint

from ..certify import as_fmpq, as_fmpq_mat
from ..model import HybridFO, Sampling
from ..sets import Ball
from .incremental import exact_interval_bounds
from .linear import exact_gains
from .timing import IterationCounts

__all__ = ["global_scalar_contraction"]


def _clamp_affine(points: list[flint.fmpq], values: list[flint.fmpq], slope_z, coupling, shift, lo, hi):
    """Piecewise-linear g(u) = clamp(slope_z f(u) - coupling u + shift, lo, hi) from f on ``points``."""
    new_points, new_values = [], []
    for index in range(len(points)):
        u = points[index]
        w = slope_z * values[index] - coupling * u + shift
        if index > 0:
            u0 = points[index - 1]
            w0 = slope_z * values[index - 1] - coupling * u0 + shift
            for bound in (lo, hi):
                if (w0 - bound) * (w - bound) < 0:
                    crossing = u0 + (bound - w0) * (u - u0) / (w - w0)
                    new_points.append(crossing)
                    new_values.append(bound)
        new_points.append(u)
        new_values.append(min(max(w, lo), hi))
    order = sorted(range(len(new_points)), key=lambda i: new_points[i])
    return [new_points[i] for i in order], [new_values[i] for i in order]


def global_scalar_contraction(model: HybridFO, counts: IterationCounts) -> flint.fmpq | None:
    """max over k and u in U of |F_k(u) - u*| / |u - u*|, exactly (post_jump, m = 1, interval U).

    F_k is the period map with the projection, a continuous piecewise-linear map of U computed in
    rational arithmetic; on each linear piece the ratio is monotone, so its maximum is attained at
    a breakpoint or as the slope at u*. Under perturbation u* is the loop's own fixed point
    (gradient with H, samples with H + H_hat); ``None`` if Qu + H^T Qy (H + H_hat) <= 0.
    """
    input_set = model.input_set
    if model.sampling is not Sampling.POST_JUMP or isinstance(input_set, Ball):
        return None
    q = as_fmpq
    ((lo, hi),) = exact_interval_bounds(input_set)
    if lo == hi:  # U = {u*}: every period map is the constant u*
        return flint.fmpq(0)
    gamma = q(model.gamma)
    H_g, H_s = exact_gains(model)
    Qy = as_fmpq_mat(model.Qy)
    d = as_fmpq_mat(model.d.reshape(-1, 1))
    yhat = as_fmpq_mat(model.yhat.reshape(-1, 1))
    qu = q(model.Qu[0, 0])
    hqh = (H_g.transpose() * Qy * H_s)[0, 0]
    hqc = (H_g.transpose() * Qy * (d - yhat))[0, 0]
    if qu + hqh <= 0:
        return None
    unconstrained = -hqc / (qu + hqh)
    star = min(max(unconstrained, lo), hi)
    slope_z, coupling, shift = 1 - gamma * qu, gamma * hqh, -gamma * hqc
    worst = flint.fmpq(0)
    for k in counts.all:
        points = [lo, hi] + ([star] if lo < star < hi else [])
        points.sort()
        values = list(points)
        for _ in range(k):
            points, values = _clamp_affine(points, values, slope_z, coupling, shift, lo, hi)
        for index, u in enumerate(points):
            if u != star:
                worst = max(worst, abs(values[index] - star) / abs(u - star))
            for neighbour in (index - 1, index + 1):
                if u == star and 0 <= neighbour < len(points):
                    worst = max(worst, abs((values[neighbour] - values[index]) / (points[neighbour] - u)))
    return worst
