"""Hybrid arcs (solutions of H_FO) and their (tau, epsilon)-closeness (Definition 5.23).

A :class:`HybridArc` stores, like the Hybrid Equations Toolbox, one row per recorded point: the
start of the arc, the end of every flow and the state after every jump. A jump appears as two
consecutive rows with the same t and j increased by one. Inside a flow interval the state is
evaluated exactly (:meth:`HybridArc.x_at`): x follows the linear flow, the timers decrease
linearly and u, y_s, z are constant.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.io
from numpy.typing import NDArray

from .errors import ProblemError
from .flow import LinearFlow

__all__ = ["HybridArc", "Closeness", "closeness"]

_COMPONENTS = ("x", "u", "ys", "z")


@dataclass(frozen=True, eq=False)
class HybridArc:
    """A hybrid arc phi of H_FO sampled at its flow ends and jumps.

    Attributes
    ----------
    t, j
        Hybrid time of each row.
    x, u, ys, z, tau_c, tau_g
        State components of eq. (states) at each row.
    jump_kinds
        ``"G1"`` or ``"G2"`` for each jump, in order.
    termination
        Why the simulation stopped: ``"t_end"`` or ``"j_max"``.
    A_flow, B_flow, rate_c, rate_g
        Flow data (of H_FO or H_FO^iota) used for exact evaluation inside flows.
    """

    t: NDArray[np.float64]
    j: NDArray[np.int64]
    x: NDArray[np.float64]
    u: NDArray[np.float64]
    ys: NDArray[np.float64]
    z: NDArray[np.float64]
    tau_c: NDArray[np.float64]
    tau_g: NDArray[np.float64]
    jump_kinds: tuple[str, ...]
    termination: str
    A_flow: NDArray[np.float64]
    B_flow: NDArray[np.float64]
    rate_c: float = 1.0
    rate_g: float = 1.0

    # -- summary ---------------------------------------------------------------------------------

    @property
    def jumps(self) -> int:
        """Number of jumps."""
        return len(self.jump_kinds)

    @property
    def x_final(self) -> NDArray[np.float64]:
        """x at the last hybrid time of the arc."""
        return self.x[-1]

    @property
    def u_final(self) -> NDArray[np.float64]:
        """u at the last hybrid time of the arc."""
        return self.u[-1]

    @property
    def t_final(self) -> float:
        """Last ordinary time of the arc."""
        return float(self.t[-1])

    @cached_property
    def _jump_rows(self) -> NDArray[np.int64]:
        """Row index of the state *after* each jump."""
        return np.flatnonzero(np.diff(self.j) == 1) + 1

    @property
    def jump_times(self) -> NDArray[np.float64]:
        """Ordinary time t of each jump."""
        return self.t[self._jump_rows]

    @cached_property
    def _intervals(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """First and last row of each interval I^j (j = 0 .. jumps)."""
        starts = np.concatenate([[0], self._jump_rows])
        ends = np.concatenate([self._jump_rows - 1, [self.t.size - 1]])
        return starts, ends

    @property
    def flow_lengths(self) -> NDArray[np.float64]:
        """Length of each interval I^j = {t : (t, j) in dom phi}."""
        starts, ends = self._intervals
        return self.t[ends] - self.t[starts]

    def state_matrix(self) -> NDArray[np.float64]:
        """All rows as zeta = (x, u, y_s, z, tau_c, tau_g), one per row (HyEQ's ``x``)."""
        return np.column_stack([self.x, self.u, self.ys, self.z, self.tau_c, self.tau_g])

    def error(self, x_ref: NDArray[np.float64]) -> NDArray[np.float64]:
        """||x - x_ref|| at every row."""
        return np.linalg.norm(self.x - x_ref, axis=1)

    # -- dense evaluation ----------------------------------------------------------------------

    @cached_property
    def _flow(self) -> LinearFlow:
        return LinearFlow(self.A_flow, self.B_flow)

    def _interval_rows(self, j: int) -> tuple[int, int]:
        if not 0 <= j <= self.jumps:
            raise ProblemError(f"j = {j}: the arc has intervals j = 0 .. {self.jumps}")
        starts, ends = self._intervals
        return int(starts[j]), int(ends[j])

    def x_at(self, t: float, j: int) -> NDArray[np.float64]:
        """x(t, j), exact inside the flow interval I^j (a matrix exponential from its start)."""
        start, end = self._interval_rows(j)
        t_start, t_end = self.t[start], self.t[end]
        tol = 1e-12 * max(1.0, abs(t_end))
        if not t_start - tol <= t <= t_end + tol:
            raise ProblemError(f"(t, j) = ({t:g}, {j}) is not in dom phi: I^{j} = [{t_start:g}, {t_end:g}]")
        row = start + int(np.searchsorted(self.t[start : end + 1], t, side="right")) - 1
        row = min(max(row, start), end)
        return self._flow.step(self.x[row], self.u[row], float(t - self.t[row]))

    def state_at(self, t: float, j: int) -> NDArray[np.float64]:
        """The whole state zeta(t, j) as a vector, exact inside flows."""
        start, _ = self._interval_rows(j)
        x = self.x_at(t, j)
        elapsed = t - self.t[start]
        return np.concatenate(
            [
                x,
                self.u[start],
                self.ys[start],
                self.z[start],
                [self.tau_c[start] - self.rate_c * elapsed, self.tau_g[start] - self.rate_g * elapsed],
            ]
        )

    def dense_interval(self, j: int, points: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``points`` equally spaced times of I^j (endpoints included) and zeta there (rows)."""
        start, end = self._interval_rows(j)
        times = np.linspace(self.t[start], self.t[end], max(points, 2) if end > start else 1)
        states = np.array([self.state_at(time, j) for time in times])
        return times, states

    # -- truncation ------------------------------------------------------------------------------

    def _take(self, rows: NDArray[np.int64], termination: str) -> HybridArc:
        fields = {name: getattr(self, name)[rows] for name in ("t", "j", "x", "u", "ys", "z", "tau_c", "tau_g")}
        kinds = self.jump_kinds[: int(fields["j"][-1])]
        return replace(self, **fields, jump_kinds=kinds, termination=termination)

    def restrict_j(self, j_max: int) -> HybridArc:
        """The arc on {(t, j) in dom phi : j <= j_max}."""
        return self._take(np.flatnonzero(self.j <= j_max), "j_max")

    def restrict_t(self, t_max: float) -> HybridArc:
        """The arc on {(t, j) in dom phi : t <= t_max}, cut exactly inside a flow.

        Raises
        ------
        ProblemError
            If ``t_max`` lies before the start of the arc (or is not a number): the restriction
            would be empty.
        """
        if not t_max >= self.t[0]:
            raise ProblemError(f"t_max: expected a time >= {self.t[0]:g} (the start of the arc), found {t_max:g}")
        rows = np.flatnonzero(self.t <= t_max)
        arc = self._take(rows, "t_end")
        last = rows[-1]
        if self.t[last] < t_max and last + 1 < self.t.size and self.j[last + 1] == self.j[last]:
            state = self.state_at(t_max, int(self.j[last]))
            n, m, p = self.x.shape[1], self.u.shape[1], self.ys.shape[1]
            pieces = np.split(state, np.cumsum([n, m, p, m, 1]))
            extended = {
                "t": np.append(arc.t, t_max),
                "j": np.append(arc.j, arc.j[-1]),
                **{
                    name: np.vstack([getattr(arc, name), piece])
                    for name, piece in zip(_COMPONENTS, pieces[:4], strict=True)
                },
                "tau_c": np.append(arc.tau_c, pieces[4]),
                "tau_g": np.append(arc.tau_g, pieces[5]),
            }
            arc = replace(arc, **extended)
        return arc

    # -- export ------------------------------------------------------------------------------------

    def _columns(self) -> list[str]:
        names = ["t", "j"]
        for name in _COMPONENTS:
            names += [f"{name}{i + 1}" for i in range(getattr(self, name).shape[1])]
        return names + ["tau_c", "tau_g"]

    def to_npz(self, path: str | Path) -> None:
        """Save every array, the jump kinds and the flow data to a NumPy ``.npz`` file."""
        np.savez(
            path,
            t=self.t,
            j=self.j,
            x=self.x,
            u=self.u,
            ys=self.ys,
            z=self.z,
            tau_c=self.tau_c,
            tau_g=self.tau_g,
            jump_kinds=np.array(self.jump_kinds, dtype="U2"),
            termination=self.termination,
            A_flow=self.A_flow,
            B_flow=self.B_flow,
            rates=np.array([self.rate_c, self.rate_g]),
        )

    @classmethod
    def from_npz(cls, path: str | Path) -> HybridArc:
        """Load an arc written by :meth:`to_npz`."""
        with np.load(path) as data:
            rate_c, rate_g = data["rates"]
            return cls(
                t=data["t"],
                j=data["j"],
                x=data["x"],
                u=data["u"],
                ys=data["ys"],
                z=data["z"],
                tau_c=data["tau_c"],
                tau_g=data["tau_g"],
                jump_kinds=tuple(str(k) for k in data["jump_kinds"]),
                termination=str(data["termination"]),
                A_flow=data["A_flow"],
                B_flow=data["B_flow"],
                rate_c=float(rate_c),
                rate_g=float(rate_g),
            )

    def to_csv(self, path: str | Path) -> None:
        """Save the rows as CSV with columns t, j, x1.., u1.., ys1.., z1.., tau_c, tau_g."""
        with Path(path).open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self._columns())
            for row in np.column_stack([self.t, self.j, self.state_matrix()]):
                writer.writerow([repr(float(v)) for v in row])

    def to_mat(self, path: str | Path) -> None:
        """Save a MATLAB ``.mat`` file in the Hybrid Equations Toolbox layout (``t``, ``j``, ``x``).

        ``x`` holds the whole state zeta per row; the components are also saved by name.
        """
        scipy.io.savemat(
            path,
            {
                "t": self.t[:, None],
                "j": self.j[:, None].astype(float),
                "x": self.state_matrix(),
                "x_plant": self.x,
                "u": self.u,
                "ys": self.ys,
                "z": self.z,
                "tau_c": self.tau_c[:, None],
                "tau_g": self.tau_g[:, None],
                "jump_kinds": np.array(self.jump_kinds, dtype=object),
            },
        )


@dataclass(frozen=True)
class Closeness:
    """Smallest epsilon for which two arcs are (tau, epsilon)-close (Definition 5.23).

    ``epsilon`` is the infimum over the sampled points: every epsilon larger than it makes the
    arcs (tau, epsilon)-close on those points. ``method`` says how the points were chosen.
    """

    epsilon: float
    tau: float
    method: str


def _one_sided(first: HybridArc, second: HybridArc, tau: float, points: int) -> float:
    """sup over (t, j) in dom first, t + j <= tau, of inf over s in I^j(second) of
    max(|t - s|, |first(t, j) - second(s, j)|)."""
    worst = 0.0
    for j in range(first.jumps + 1):
        start, end = first._interval_rows(j)
        if first.t[start] + j > tau:
            break
        if j > second.jumps:
            return float("inf")
        times, states = first.dense_interval(j, points)
        keep = times + j <= tau
        times, states = times[keep], states[keep]
        other_times, other_states = second.dense_interval(j, points)
        gaps = np.abs(times[:, None] - other_times[None, :])
        distances = np.linalg.norm(states[:, None, :] - other_states[None, :, :], axis=-1)
        worst = max(worst, float(np.max(np.min(np.maximum(gaps, distances), axis=1))))
    return worst


def closeness(first: HybridArc, second: HybridArc, tau: float, points: int = 20) -> Closeness:
    """The smallest epsilon making ``first`` and ``second`` (tau, epsilon)-close (Def. 5.23).

    Each flow interval I^j with t + j <= tau is sampled at ``points`` equally spaced times
    (endpoints, hence every jump, included) and the state there is evaluated exactly; for each
    sampled (t, j) of one arc the best s in the other arc's I^j is searched on the same grid.

    Parameters
    ----------
    first, second
        Hybrid arcs with states of the same dimensions.
    tau
        Hybrid-time horizon: points with t + j <= tau are compared.
    points
        Samples per flow interval; the estimate converges as it grows.

    Returns
    -------
    Closeness
        ``epsilon`` is ``inf`` when one arc has a j with t + j <= tau that the other lacks.
    """
    if first.state_matrix().shape[1] != second.state_matrix().shape[1]:
        raise ProblemError("closeness: the two arcs have states of different dimensions")
    epsilon = max(_one_sided(first, second, tau, points), _one_sided(second, first, tau, points))
    method = f"grid estimate: {points} exactly evaluated points per flow interval, jumps included"
    return Closeness(epsilon, tau, method)
