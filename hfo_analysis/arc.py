"""Hybrid arcs (solutions of H_FO) and their (tau, epsilon)-closeness (Definition 5.23).

A :class:`HybridArc` stores, like the Hybrid Equations Toolbox, one row per recorded point: the
start of the arc, the end of every flow and the state after every jump. A jump appears as two
consecutive rows with the same t and j increased by one. Inside a flow interval the state is
evaluated exactly (:meth:`HybridArc.x_at`): x follows the linear flow, the timers decrease
linearly and u, y_s, z are constant.
"""

from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io
from numpy.typing import NDArray

from .errors import ProblemError
from .flow import LinearFlow
from .serialise import to_json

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
        State components of H_FO at each row (Section III of the paper): x the plant state.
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
    def jump_rows(self) -> NDArray[np.int64]:
        """Row index of the state *after* each jump."""
        return np.flatnonzero(np.diff(self.j) == 1) + 1

    @property
    def jump_times(self) -> NDArray[np.float64]:
        """Ordinary time t of each jump."""
        return self.t[self.jump_rows]

    @cached_property
    def _intervals(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """First and last row of each interval I^j (j = 0 .. jumps)."""
        starts = np.concatenate([[0], self.jump_rows])
        ends = np.concatenate([self.jump_rows - 1, [self.t.size - 1]])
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

    def late_error(self, x_ref: NDArray[np.float64], window: float) -> tuple[float, float]:
        """min and max of ||x - x_ref|| over the rows with t >= t_final - ``window``; NaN if a state
        there is NaN (:meth:`asymptotic_error` is the max over the last tau_max)."""
        late = self.error(x_ref)[self.t >= self.t_final - window]
        return float(np.min(late)), float(np.max(late))

    def asymptotic_error(self, x_ref: NDArray[np.float64], tau_max: float) -> float:
        """The asymptotic error: max ||x - x_ref|| over the last ``tau_max`` of ordinary time.

        The one definition that ``hfo simulate``, ``hfo plot``, ``hfo sweep`` and ``hfo report``
        report (key ``asymptotic_error``). ``tau_max`` is the problem's: every nominal input period
        lasts at most tau_max, so the window always holds an input change, and on a limit cycle
        whose period is one input period the max is its amplitude. A diverged arc (states
        overflowing to NaN) has an infinite asymptotic error.
        """
        with np.errstate(over="ignore", invalid="ignore"):
            high = self.late_error(x_ref, tau_max)[1]
        return math.inf if math.isnan(high) else high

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
        times, states = self._grid(slice(j, j + 1), points)
        size = times.shape[1] if end > start else 1
        return times[0, :size], states[0, :size]

    def _grid(self, intervals: slice, points: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Times (J, P) and states zeta (J, P, d) at P = max(points, 2) equally spaced times of each I^j.

        The times are those of ``np.linspace`` over each interval, and each state equals
        :meth:`state_at` there (up to the summation order of the batched products). An interval of
        a single row (two jumps at one t) repeats its one point P times.
        """
        starts, ends = (rows[intervals] for rows in self._intervals)
        size = max(points, 2)
        t0, t1 = self.t[starts], self.t[ends]
        times = t0[:, None] + np.arange(size) * ((t1 - t0) / (size - 1))[:, None]
        times[:, -1] = t1
        rows = np.clip(np.searchsorted(self.t, times, side="right") - 1, starts[:, None], ends[:, None])
        x = _flow_states(self._flow, self.x[rows], self.u[rows], times - self.t[rows])
        held = np.concatenate([self.u[starts], self.ys[starts], self.z[starts]], axis=1)
        elapsed = times - t0[:, None]
        timers = np.stack(
            [self.tau_c[starts, None] - self.rate_c * elapsed, self.tau_g[starts, None] - self.rate_g * elapsed],
            axis=-1,
        )
        states = np.concatenate([x, np.broadcast_to(held[:, None, :], (*times.shape, held.shape[1])), timers], axis=-1)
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

    # -- export ----------------------------------------------------------------------------------
    #
    # One layout in every format: t, j (integer), the plant state x, u, ys, z, tau_c, tau_g by name,
    # the hybrid state zeta = (x, u, ys, z, tau_c, tau_g) (HyEQ's ``x``) as ``zeta``, and the metadata
    # jump_kinds, termination, A_flow, B_flow, rates = (rate_c, rate_g) needed to read the arc back.

    def _columns(self) -> list[str]:
        names = ["t", "j"]
        for name in _COMPONENTS:
            names += [f"{name}{i + 1}" for i in range(getattr(self, name).shape[1])]
        return names + ["tau_c", "tau_g"]

    def _metadata(self) -> dict[str, Any]:
        return {
            "jump_kinds": list(self.jump_kinds),
            "termination": self.termination,
            "A_flow": self.A_flow.tolist(),
            "B_flow": self.B_flow.tolist(),
            "rates": [self.rate_c, self.rate_g],
        }

    @classmethod
    def _from_parts(cls, arrays: dict[str, Any], metadata: dict[str, Any]) -> HybridArc:
        rate_c, rate_g = (float(v) for v in np.ravel(metadata["rates"]))
        return cls(
            t=np.asarray(arrays["t"], dtype=float).ravel(),
            j=np.asarray(arrays["j"]).ravel().astype(np.int64),
            **{name: np.atleast_2d(np.asarray(arrays[name], dtype=float)) for name in _COMPONENTS},
            tau_c=np.asarray(arrays["tau_c"], dtype=float).ravel(),
            tau_g=np.asarray(arrays["tau_g"], dtype=float).ravel(),
            jump_kinds=tuple(str(k).strip() for k in metadata["jump_kinds"]),
            termination=str(metadata["termination"]),
            A_flow=np.atleast_2d(np.asarray(metadata["A_flow"], dtype=float)),
            B_flow=np.atleast_2d(np.asarray(metadata["B_flow"], dtype=float)),
            rate_c=rate_c,
            rate_g=rate_g,
        )

    def to_dict(self) -> dict[str, Any]:
        """Every array and the metadata as JSON-serialisable lists, numbers and strings (the export layout).

        A number that is not finite (a diverging arc) is ``None``, and ``non_finite`` says how many.
        """
        arrays = {name: getattr(self, name) for name in ("t", "x", "u", "ys", "z", "tau_c", "tau_g")}
        count = sum(int(np.count_nonzero(~np.isfinite(values))) for values in arrays.values())
        return to_json({**arrays, "j": self.j, **self._metadata(), "non_finite": count})

    def to_npz(self, path: str | Path) -> None:
        """Save the export layout to a NumPy ``.npz`` file (:meth:`from_npz` reads it back)."""
        metadata = self._metadata()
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
            zeta=self.state_matrix(),
            jump_kinds=np.array(self.jump_kinds, dtype="U2"),
            termination=self.termination,
            A_flow=self.A_flow,
            B_flow=self.B_flow,
            rates=np.array(metadata["rates"]),
        )

    @classmethod
    def from_npz(cls, path: str | Path) -> HybridArc:
        """Load an arc written by :meth:`to_npz`."""
        with np.load(path) as data:
            arrays = {name: data[name] for name in data.files}
        return cls._from_parts(arrays, arrays)

    def to_csv(self, path: str | Path) -> None:
        """Save the rows as CSV: ``#`` comment lines with the metadata (JSON), then a header line and
        one row per point with columns t, j (an integer), x1.., u1.., ys1.., z1.., tau_c, tau_g (the
        hybrid state zeta is every column after j). :meth:`from_csv` reads it back."""
        with Path(path).open("w", newline="") as handle:
            for key, value in self._metadata().items():
                handle.write(f"# {key}: {json.dumps(value)}\n")
            writer = csv.writer(handle)
            writer.writerow(self._columns())
            for t, j, state in zip(self.t, self.j, self.state_matrix(), strict=True):
                writer.writerow([repr(float(t)), int(j), *(repr(float(v)) for v in state)])

    @classmethod
    def from_csv(cls, path: str | Path) -> HybridArc:
        """Load an arc written by :meth:`to_csv`.

        Raises
        ------
        ProblemError
            If the file lacks the metadata lines or a column of the layout.
        """
        metadata: dict[str, Any] = {}
        with Path(path).open(newline="") as handle:
            lines = handle.read().splitlines()
        body = [line for line in lines if not line.startswith("#")]
        for line in lines:
            if line.startswith("# ") and ": " in line:
                key, value = line[2:].split(": ", 1)
                metadata[key] = json.loads(value)
        missing = {"jump_kinds", "termination", "A_flow", "B_flow", "rates"} - set(metadata)
        if missing or not body:
            raise ProblemError(f"{path}: not an arc written by to_csv (missing {', '.join(sorted(missing)) or 'rows'})")
        rows = list(csv.reader(body))
        header, values = rows[0], np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
        columns = {name: values[:, k] for k, name in enumerate(header)}
        arrays: dict[str, Any] = {name: columns[name] for name in ("t", "j", "tau_c", "tau_g")}
        for name in _COMPONENTS:
            count = sum(1 for column in header if re.fullmatch(rf"{name}\d+", column))
            arrays[name] = np.column_stack([columns[f"{name}{i + 1}"] for i in range(count)])
        return cls._from_parts(arrays, metadata)

    def to_mat(self, path: str | Path) -> None:
        """Save a MATLAB ``.mat`` file: ``t``, ``j`` (integer) and the components as columns, ``x`` the plant
        state as in ``.npz`` and ``.csv``, ``zeta`` the hybrid state (the Hybrid Equations Toolbox's
        ``x``), and the metadata. :meth:`from_mat` reads it back."""
        metadata = self._metadata()
        scipy.io.savemat(
            path,
            {
                "t": self.t[:, None],
                "j": self.j[:, None],
                "x": self.x,
                "u": self.u,
                "ys": self.ys,
                "z": self.z,
                "tau_c": self.tau_c[:, None],
                "tau_g": self.tau_g[:, None],
                "zeta": self.state_matrix(),
                "jump_kinds": np.array(self.jump_kinds, dtype="U2") if self.jump_kinds else np.zeros((0,), dtype="U2"),
                "termination": self.termination,
                "A_flow": self.A_flow,
                "B_flow": self.B_flow,
                "rates": np.array(metadata["rates"]),
            },
        )

    @classmethod
    def from_mat(cls, path: str | Path) -> HybridArc:
        """Load an arc written by :meth:`to_mat`."""
        data = scipy.io.loadmat(path)
        metadata = {
            "jump_kinds": [str(k) for k in np.ravel(data["jump_kinds"])] if data["jump_kinds"].size else [],
            "termination": str(np.ravel(data["termination"])[0]),
            "A_flow": data["A_flow"],
            "B_flow": data["B_flow"],
            "rates": data["rates"],
        }
        return cls._from_parts(data, metadata)


@dataclass(frozen=True)
class Closeness:
    """Smallest epsilon for which two arcs are (tau, epsilon)-close (Definition 5.23).

    ``epsilon`` is the infimum over the sampled points: every epsilon larger than it makes the
    arcs (tau, epsilon)-close on those points. ``method`` says how the points were chosen.
    """

    epsilon: float
    tau: float
    method: str


#: Elements of the temporary arrays of one block of the batched closeness (about 8 MB of float64; a block holds
#: at least one sample, or one interval, so a finer grid than ~280 points per interval exceeds it).
_BLOCK = 1 << 20


def _flow_states(
    flow: LinearFlow, x0: NDArray[np.float64], u0: NDArray[np.float64], h: NDArray[np.float64]
) -> NDArray[np.float64]:
    """x(h) = e^{A h} x0 + Gamma(h) u0 (the exact flow) for every entry of ``h``; ``x0``, ``u0`` carry one more axis.

    Each distinct length is exponentiated once through the cache of ``flow``, in the order of first
    appearance (the cache shares one exponential between lengths equal to 13 digits, so this makes
    the samples share them as a loop over the samples would); the products are batched in blocks
    of at most ``_BLOCK`` matrix entries. ``h = 0`` returns x0 itself, as :meth:`LinearFlow.step`.
    """
    x = x0.copy()
    moving = np.flatnonzero(h.ravel() != 0.0)
    if moving.size == 0:
        return x
    lengths, first_seen, which = np.unique(h.ravel()[moving], return_index=True, return_inverse=True)
    pairs = [None] * lengths.size
    for k in np.argsort(first_seen):
        pairs[k] = flow.matrices(float(lengths[k]))
    n, m = x0.shape[-1], u0.shape[-1]
    flat_x, flat_x0, flat_u0 = x.reshape(-1, n), x0.reshape(-1, n), u0.reshape(-1, m)
    block = max(1, _BLOCK // (n * (n + m)))
    for first in range(0, moving.size, block):
        rows = moving[first : first + block]
        used, index = np.unique(which[first : first + block], return_inverse=True)
        transitions = np.stack([pairs[k][0] for k in used])[index]
        gains = np.stack([pairs[k][1] for k in used])[index]
        flat_x[rows] = (transitions @ flat_x0[rows, :, None] + gains @ flat_u0[rows, :, None])[..., 0]
    return x


def _horizon(arc: HybridArc, tau: float) -> int:
    """The last j with (t, j) in dom ``arc`` for some t + j <= tau (-1 when there is none)."""
    starts, _ = arc._intervals
    return int(np.count_nonzero(arc.t[starts] + np.arange(starts.size) <= tau)) - 1


def _two_sided(
    grids: tuple[tuple[NDArray[np.float64], NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]],
    tau: float,
) -> float:
    """The larger of the two one-sided suprema of Definition 5.23 on grids of :meth:`HybridArc._grid`.

    For the first arc: sup over sampled (t, j), t + j <= tau, of inf over the sampled s in I^j of
    the second of max(|t - s|, |phi(t, j) - phi'(s, j)|); and the same with the arcs swapped. Both
    use one matrix of these maxima per j (one side takes its row minima, the other its column
    minima). A distance that is not a number (a NaN state, inf - inf) counts as infinite.
    """
    (times, states), (other_times, other_states) = grids
    count, size = times.shape
    index = np.arange(count)[:, None]
    keep, other_keep = times + index <= tau, other_times + index <= tau
    block = max(1, _BLOCK // (size * other_times.shape[1] * states.shape[2]))
    worst = 0.0
    for first in range(0, count, block):
        chunk = slice(first, first + block)
        gaps = np.abs(times[chunk, :, None] - other_times[chunk, None, :])
        differences = states[chunk, :, None, :] - other_states[chunk, None, :, :]
        distances = np.sqrt(np.einsum("jpqi,jpqi->jpq", differences, differences))
        distances[np.isnan(distances)] = np.inf
        costs = np.maximum(gaps, distances)
        worst = max(
            worst,
            float(np.max(np.min(costs, axis=2), initial=0.0, where=keep[chunk])),
            float(np.max(np.min(costs, axis=1), initial=0.0, where=other_keep[chunk])),
        )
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
        ``epsilon`` is ``inf`` when one arc has a j with t + j <= tau that the other lacks, or
        when a compared state is not a number (NaN counts as infinitely far).

    Raises
    ------
    ProblemError
        If the states have different dimensions or ``tau`` is NaN.

    Notes
    -----
    Each arc's grid is evaluated once for both one-sided suprema, with batched matrix
    exponential products (the exact flow); the distances are broadcast over the grid of each I^j.
    """
    if first.state_matrix().shape[1] != second.state_matrix().shape[1]:
        raise ProblemError("closeness: the two arcs have states of different dimensions")
    if np.isnan(tau):
        raise ProblemError("closeness: tau: expected a number, found nan")
    last_first, last_second = _horizon(first, tau), _horizon(second, tau)
    if last_first > second.jumps or last_second > first.jumps:
        epsilon = float("inf")
    elif max(last_first, last_second) < 0:
        epsilon = 0.0
    else:
        intervals = slice(0, max(last_first, last_second) + 1)
        epsilon = _two_sided((first._grid(intervals, points), second._grid(intervals, points)), tau)
    method = f"grid estimate: {points} exactly evaluated points per flow interval, jumps included"
    return Closeness(epsilon, tau, method)
