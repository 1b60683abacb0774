"""The simulator's kernels: the maps of one input period of H_FO, batched.

Over an input period u and y_s are held (Section III), so the period's state work is affine in the
state opening it while no projection is active: its x rows are e^{A o_i} x + Gamma(o_i) u at the
offsets o_i of its flow ends (Lemma 1) and its G1 iterates (the jump map G1) are affine in
(z, y_s) (:func:`gradient_steps_matrix`). The propagators of a period (:class:`SteppedPeriod`,
:class:`ModalPeriod`, :class:`FusedPeriod`) map the carry w = (x, u, y_s, z, 1) opening it to its
x rows, its z iterates and the carry after the G2 jump closing it; when an iterate leaves U they
fall back on the projected steps one by one (:meth:`HybridFO.gradient_steps`), the exact semantics.
:mod:`hfo_analysis.simulate` schedules the periods and picks the propagator.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .flow import LinearFlow
from .model import HybridFO

__all__ = [
    "gradient_steps_matrix",
    "gradient_iterator",
    "Carry",
    "PeriodMaps",
    "SteppedPeriod",
    "ModalPeriod",
    "FusedPeriod",
    "Propagator",
]

#: Rows of the first G1 stack a :func:`gradient_iterator` builds (grown on demand).
FIRST_STACK_STEPS = 7


def iteration_stack(step_matrix: NDArray[np.float64], gain: NDArray[np.float64], count: int) -> NDArray[np.float64]:
    """[a^i, -(sum_{j<i} a^j) ``gain``] for i = 0 .. ``count`` - 1 (a = ``step_matrix``), stacked in rows."""
    eye = np.eye(step_matrix.shape[0])
    powers, sums = [eye], [np.zeros_like(eye)]
    for _ in range(count - 1):
        powers.append(step_matrix @ powers[-1])
        sums.append(step_matrix @ sums[-1] + eye)
    return np.hstack([np.vstack(powers), -np.vstack(sums) @ gain])


def gradient_steps_matrix(model: HybridFO, k: int) -> NDArray[np.float64]:
    """[a^i, -(sum_{j<i} a^j) gamma H^T Qy] for i = 0 .. k, stacked in rows (a = I - gamma Qu).

    While no projection is active, the G1 iterates (the jump map G1) with y_s held are
    z_i = [a^i, -(sum_{j<i} a^j) gamma H^T Qy] (z_0, y_s - yhat).
    """
    return iteration_stack(model.step_matrix, model.offset_gain, k + 1)


_Iterator = Callable[[NDArray[np.float64], NDArray[np.float64], int], NDArray[np.float64]]


def gradient_iterator(model: HybridFO) -> _Iterator:
    """:meth:`HybridFO.gradient_steps` batched: a closure for the simulator's hot loop.

    The closure maps ``(z, ys, k)`` to the iterates z_0 = z, z_{i+1} = Pi_U[a z_i - b] (i < k)
    with a = I - gamma Qu and b = gamma H^T Qy (y_s - yhat) (:meth:`HybridFO.gradient_offset`), as the
    rows of a (k + 1) x m array. Without projection z_i = a^i z - (sum_{j<i} a^j) b, so all the
    iterates come from one product with :func:`gradient_steps_matrix` (stacked once, grown on
    demand); they are the projected iterates when every one lies in U, Pi_U being then the
    identity on each (:meth:`InputSet.contains_all`). Otherwise the k steps are taken one by
    one with the projection (:meth:`HybridFO.gradient_steps`).
    """
    contains_all, target, m = model.input_set.contains_all, model.yhat, model.step_matrix.shape[0]
    stack = gradient_steps_matrix(model, FIRST_STACK_STEPS)

    def iterate(z: NDArray[np.float64], ys: NDArray[np.float64], k: int) -> NDArray[np.float64]:
        nonlocal stack
        rows = (k + 1) * m
        if rows > stack.shape[0]:
            stack = gradient_steps_matrix(model, 2 * k + 1)
        iterates = (stack[:rows] @ np.concatenate((z, ys - target))).reshape(k + 1, m)
        return iterates if contains_all(iterates[1:]) else model.gradient_steps(z, ys, k)

    return iterate


class Carry:
    """Layout of the carry w = (x, u, y_s, z, 1): the state opening a period, as one vector; the
    attributes ``x``, ``u``, ``ys``, ``z`` are the slices of w holding them."""

    def __init__(self, n: int, m: int, p: int) -> None:
        self.n, self.m, self.p, self.size = n, m, p, n + 2 * m + p + 1
        self.x, self.u, self.ys, self.z = slice(0, n), slice(n, n + m), slice(n + m, n + m + p), slice(n + m + p, -1)

    def pack(
        self, x: NDArray[np.float64], u: NDArray[np.float64], ys: NDArray[np.float64], z: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """w of (x, u, y_s, z)."""
        return np.concatenate((x, u, ys, z, [1.0]))


class PeriodMaps:
    """What the propagators of the periods share: the model, its flows, its batched G1 steps
    (:func:`gradient_iterator`), the layout of the carry, and the G1 matrices
    (:func:`gradient_steps_matrix`) by number of steps."""

    def __init__(self, model: HybridFO, flow: LinearFlow, carry: Carry) -> None:
        self.model, self.flow, self.carry, self.iterate = model, flow, carry, gradient_iterator(model)
        self._steps: dict[int, NDArray[np.float64]] = {}

    def steps_matrix(self, k: int) -> NDArray[np.float64]:
        """:func:`gradient_steps_matrix` of ``k`` steps."""
        matrix = self._steps.get(k)
        if matrix is None:
            matrix = self._steps[k] = gradient_steps_matrix(self.model, k)
        return matrix

    def after_g2(self, x: NDArray[np.float64], u: NDArray[np.float64], z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The carry after the G2 jump (the jump map G2) closing a period that ends at (x, u, z):
        u+ = z+ = z, y_s+ sampled (:meth:`HybridFO.sample_values`)."""
        return self.carry.pack(x, z, self.model.sample_values(x, u, z), z)


class SteppedPeriod:
    """A period propagated map by map: its flows one by one with the cached pairs
    (e^{A h}, Gamma(h)) (Lemma 1, u held; the drives Gamma(h_i) u from one product), its G1 steps
    by :func:`gradient_iterator`, then its G2 jump. Cheap to build (periods met once);
    for large plants also faster than :class:`FusedPeriod`, whose matrix would not stay in the
    processor's cache."""

    def __init__(self, maps: PeriodMaps, flows: tuple[float, ...], g1_steps: int) -> None:
        pairs = [maps.flow.matrices(length) for length in flows]
        self.transitions = [transition for transition, _ in pairs]
        self.gains = np.vstack([gain for _, gain in pairs]) if pairs else np.zeros((0, maps.carry.m))
        self.size = sum(transition.size for transition in self.transitions) + self.gains.size
        self.maps, self.g1_steps = maps, g1_steps

    def __call__(self, w: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """x after 0, 1, ... flows, the z iterates, and the carry after the closing G2, from ``w``."""
        carry = self.maps.carry
        x, u = w[carry.x], w[carry.u]
        rows = [x]
        for transition, drive in zip(self.transitions, (self.gains @ u).reshape(-1, carry.n), strict=True):
            rows.append(transition @ rows[-1] + drive)
        x_block = np.array(rows)
        z_block = self.maps.iterate(w[carry.z], w[carry.ys], self.g1_steps)
        return x_block, z_block, self.maps.after_g2(x_block[-1], u, z_block[-1])


class ModalPeriod:
    """A period met for the first time, its flows taken in the eigenbasis of A
    (:class:`~hfo_analysis.flow.ModalFlow`: no matrix exponential for its new flow lengths, which
    random resets make the rule), its G1 steps by :func:`gradient_iterator`, then its G2 jump."""

    def __init__(self, maps: PeriodMaps, flows: tuple[float, ...], g1_steps: int) -> None:
        self.modal, self.lengths = maps.flow.modal, np.array(flows)
        self.maps, self.g1_steps, self.size = maps, g1_steps, self.lengths.size

    def __call__(self, w: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """x after 0, 1, ... flows, the z iterates, and the carry after the closing G2, from ``w``."""
        carry = self.maps.carry
        u = w[carry.u]
        x_block = self.modal.rows(w[carry.x], u, self.lengths)
        z_block = self.maps.iterate(w[carry.z], w[carry.ys], self.g1_steps)
        return x_block, z_block, self.maps.after_g2(x_block[-1], u, z_block[-1])


class FusedPeriod:
    """A period as one affine map of its carry w while no projection is active (small plants).

    One product gives the x rows, the G1 iterates with y_s held
    (:func:`gradient_steps_matrix`) and the carry after the closing G2 jump (the jump map G2:
    u+ = z+ = z_k, y_s+ from :attr:`HybridFO.sampled`). With u held, x after the i-th flow is
    e^{A o_i} x_0 + Gamma(o_i) u at the offset o_i of its end (Lemma 1), composed from the cached
    per-length pairs: e^{A o_i} = e^{A h_i} e^{A o_{i-1}}, Gamma(o_i) = e^{A h_i} Gamma(o_{i-1}) +
    Gamma(h_i). The iterates are those of G1 when every one lies in U (Pi_U is then the identity
    on each); otherwise, non-finite values included, the G1 steps and G2 are taken map by map
    (:meth:`HybridFO.gradient_steps`).
    """

    def __init__(self, maps: PeriodMaps, flows: tuple[float, ...], g1_steps: int) -> None:
        carry, model, k = maps.carry, maps.model, g1_steps
        n, m = carry.n, carry.m
        x_end, z_end = (len(flows) + 1) * n, (len(flows) + 1) * n + (k + 1) * m
        matrix = np.zeros((z_end + carry.size, carry.size))
        matrix[:n, :n] = np.eye(n)
        for row, length in zip(range(n, x_end, n), flows, strict=True):
            transition, gain = maps.flow.matrices(length)
            matrix[row : row + n, : n + m] = transition @ matrix[row - n : row, : n + m]
            matrix[row : row + n, n : n + m] += gain
        steps = maps.steps_matrix(k)
        matrix[x_end:z_end, carry.z], matrix[x_end:z_end, carry.ys] = steps[:, :m], steps[:, m:]
        matrix[x_end:z_end, -1] = -steps[:, m:] @ model.yhat
        after, x_last, z_last = matrix[z_end:], matrix[x_end - n : x_end], matrix[z_end - m : z_end]
        after[carry.x], after[carry.u], after[carry.z] = x_last, z_last, z_last
        u_now = np.zeros((m, carry.size))
        u_now[:, carry.u] = np.eye(m)
        index, gain = model.sampled
        after[carry.ys] = gain @ (after[carry.x], u_now, after[carry.z])[index]
        after[carry.ys, -1] += model.d
        after[-1, -1] = 1.0
        self.matrix, self.x_end, self.z_end, self.size = matrix, x_end, z_end, matrix.size
        self.maps, self.g1_steps, self.contains_all = maps, k, model.input_set.contains_all

    def __call__(self, w: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """x after 0, 1, ... flows, the z iterates, and the carry after the closing G2, from ``w``."""
        carry = self.maps.carry
        values = self.matrix @ w
        x_block = values[: self.x_end].reshape(-1, carry.n)
        z_block = values[self.x_end : self.z_end].reshape(-1, carry.m)
        if self.contains_all(z_block[1:]):
            return x_block, z_block, values[self.z_end :]
        z_block = self.maps.model.gradient_steps(w[carry.z], w[carry.ys], self.g1_steps)
        return x_block, z_block, self.maps.after_g2(x_block[-1], w[carry.u], z_block[-1])


Propagator = SteppedPeriod | FusedPeriod | ModalPeriod
