"""An independent reference simulator of H_FO and H_FO^iota, built on ``solve_ivp``.

It shares nothing with :mod:`hfo_analysis.simulate`, ``flow`` or ``model``: it reads only the raw
numbers of an :class:`~hfo_analysis.FOProblem`, computes H = -Psi A^{-1} B with numpy, integrates
(x, tau_c, tau_g) with ``scipy.integrate.solve_ivp`` (DOP853, rtol = atol = 1e-12) between jumps
with terminal events on the two timers, and applies G1 (the jump map G1), G2 (the jump map G2) and
G3 = G1 u G2 (the jump map G) and their perturbed versions (Section V-B) written out again from the
paper. Projections are closed forms for the box and the ball, and an exhaustive KKT active-set
enumeration for polytopes.

The tests compare :func:`hfo_analysis.simulate` against it; the benchmark
``studies/benchmarks/bench_simulate.py`` uses it as the solve_ivp baseline.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

Vector = NDArray[np.float64]
Projection = Callable[[Vector], Vector]

#: Timers reaching zero within this fraction of tau_comp of each other are simultaneous.
SIMULTANEITY = 1e-9
RTOL = ATOL = 1e-12


# -- projections ----------------------------------------------------------------------------------


def box_projection(lower: Vector, upper: Vector) -> Projection:
    """Closed-form projection onto the box [lower, upper] (componentwise clipping)."""

    def project(v: Vector) -> Vector:
        return np.minimum(np.maximum(v, lower), upper)

    return project


def ball_projection(center: Vector, radius: float) -> Projection:
    """Closed-form projection onto the ball ||u - center|| <= radius (radial scaling)."""

    def project(v: Vector) -> Vector:
        offset = v - center
        distance = float(np.sqrt(offset @ offset))
        return v.copy() if distance <= radius else center + offset * (radius / distance)

    return project


def polytope_projection(G: NDArray[np.float64], h: Vector) -> Projection:
    """Exact projection onto {u : G u <= h} by enumerating the KKT active sets.

    For each set S of at most m linearly independent rows, the equality-constrained projection
    u = v - G_S^T lambda with G_S G_S^T lambda = G_S v - h_S is a KKT point of the projection
    QP when it is feasible and lambda >= 0. Some such S always exists (Caratheodory), and the
    KKT point of a strictly convex QP is its minimiser.
    """
    k, m = G.shape
    subsets = [
        list(rows)
        for size in range(1, min(m, k) + 1)
        for rows in itertools.combinations(range(k), size)
        if np.linalg.matrix_rank(G[list(rows)]) == size
    ]
    scale = 1e-10 * (1.0 + np.abs(h))

    def project(v: Vector) -> Vector:
        if np.all(G @ v <= h):
            return v.copy()
        best, best_distance = None, np.inf
        for rows in subsets:
            G_s = G[rows]
            multipliers = np.linalg.solve(G_s @ G_s.T, G_s @ v - h[rows])
            candidate = v - G_s.T @ multipliers
            if np.all(multipliers >= -1e-10) and np.all(G @ candidate <= h + scale):
                distance = float(np.linalg.norm(candidate - v))
                if distance < best_distance:
                    best, best_distance = candidate, distance
        if best is None:
            raise RuntimeError("polytope_projection: no KKT point found")
        return best

    return project


def projection_of(input_set: Any) -> Projection:
    """The independent projection for a :class:`hfo_analysis.InputSet`, read from its data."""
    if input_set.kind == "box":
        return box_projection(input_set.lower, input_set.upper)
    if input_set.kind == "ball":
        return ball_projection(input_set.center, input_set.radius)
    return polytope_projection(input_set.G, input_set.h)


# -- the system -------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ReferenceSystem:
    """The data of H_FO (or H_FO^iota): flow matrices, controller, timers, projection."""

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    Psi: NDArray[np.float64]
    d: Vector
    H_gradient: NDArray[np.float64]
    H_sample: NDArray[np.float64]
    Qu: NDArray[np.float64]
    Qy: NDArray[np.float64]
    yhat: Vector
    gamma: float
    project: Projection
    tau_comp: float
    tau_low: float
    tau_high: float
    rate_c: float
    rate_g: float


def _perturbation_matrix(value: Any, scale: float, shape: tuple[int, int]) -> NDArray[np.float64]:
    """A_hat, B_hat or H_hat of Section V-B: zero, ``scale`` J (all ones) or ``scale`` M."""
    if value is None:
        return np.zeros(shape)
    if isinstance(value, str):
        return scale * np.ones(shape)
    return scale * np.asarray(value, dtype=float)


def reference_system(problem: Any, perturbed: bool = False) -> ReferenceSystem:
    """Build the reference data from the raw numbers of an :class:`hfo_analysis.FOProblem`.

    Parameters
    ----------
    problem
        The problem; only its plain arrays and scalars are read.
    perturbed
        Use H_FO^iota: A + A_hat, B + B_hat, sampled H + H_hat, timer rates 1 - kappa, compute
        time tau_comp + theta_comp, reset interval [tau_min + theta_min, tau_max + theta_max].
    """
    plant, objective, timing = problem.plant, problem.objective, problem.timing
    A, B, Psi = (np.asarray(M, dtype=float) for M in (plant.A, plant.B, plant.Psi))
    H = -Psi @ np.linalg.solve(A, B)
    n, m, p = A.shape[0], B.shape[1], Psi.shape[0]
    A_hat, B_hat, H_hat = np.zeros((n, n)), np.zeros((n, m)), np.zeros((p, m))
    kappa_c = kappa_g = theta_comp = theta_min = theta_max = 0.0
    if perturbed:
        pert = problem.perturbation
        A_hat = _perturbation_matrix(pert.A_hat, pert.scale, (n, n))
        B_hat = _perturbation_matrix(pert.B_hat, pert.scale, (n, m))
        H_hat = _perturbation_matrix(pert.H_hat, pert.scale, (p, m))
        kappa_c, kappa_g = pert.kappa_c, pert.kappa_g
        theta_comp, theta_min, theta_max = pert.theta_comp, pert.theta_min, pert.theta_max
    return ReferenceSystem(
        A=A + A_hat,
        B=B + B_hat,
        Psi=Psi,
        d=np.asarray(plant.d, dtype=float),
        H_gradient=H,
        H_sample=H + H_hat,
        Qu=objective.Qu,
        Qy=objective.Qy,
        yhat=objective.yhat,
        gamma=problem.algorithm.gamma,
        project=projection_of(problem.input_set),
        tau_comp=timing.tau_comp + theta_comp,
        tau_low=timing.tau_min + theta_min,
        tau_high=timing.tau_max + theta_max,
        rate_c=1.0 - kappa_c,
        rate_g=1.0 - kappa_g,
    )


def reference_initial_state(problem: Any, system: ReferenceSystem) -> dict[str, Any]:
    """phi(0, 0) with the defaults of DESIGN.md: x = 0, u = z = Pi_U(0), ys = H u + d,
    tau_c = tau_max, tau_g = tau_comp (nominal timing constants)."""
    init, plant, timing = problem.initial, problem.plant, problem.timing
    n, m = plant.A.shape[0], plant.B.shape[1]
    u = system.project(np.zeros(m)) if init.u is None else np.array(init.u, dtype=float)
    z = u.copy() if init.z is None else np.array(init.z, dtype=float)
    H = system.H_gradient
    return {
        "x": np.zeros(n) if init.x is None else np.array(init.x, dtype=float),
        "u": u,
        "ys": H @ u + system.d if init.ys is None else np.array(init.ys, dtype=float),
        "z": z,
        "tau_c": timing.tau_max if init.tau_c is None else float(init.tau_c),
        "tau_g": timing.tau_comp if init.tau_g is None else float(init.tau_g),
    }


def reset_values(reset: str | Sequence[float], low: float, high: float, seed: int = 0) -> Iterator[float]:
    """Values of tau_c+ in [low, high], one per G2 jump, in order.

    ``"min"``, ``"max"``, ``"mid"``: constant; ``"random"``: ``default_rng(seed).uniform(low,
    high)`` drawn once per jump; a sequence of numbers: used in order, cyclically.
    """
    if reset == "min":
        return itertools.repeat(low)
    if reset == "max":
        return itertools.repeat(high)
    if reset == "mid":
        return itertools.repeat((low + high) / 2)
    if reset == "random":
        generator = np.random.default_rng(seed)
        return (float(generator.uniform(low, high)) for _ in itertools.count())
    if isinstance(reset, str):
        raise ValueError(f"unknown reset {reset!r}")
    return itertools.cycle([float(v) for v in reset])


# -- jump maps ------------------------------------------------------------------------------------


def g1(system: ReferenceSystem, state: dict[str, Any]) -> dict[str, Any]:
    """G1 (the jump map G1): z+ = Pi_U[z - gamma (Qu z + H^T Qy (ys - yhat))], tau_g+ = tau_comp."""
    z, ys = state["z"], state["ys"]
    gradient = system.Qu @ z + system.H_gradient.T @ system.Qy @ (ys - system.yhat)
    return {**state, "z": system.project(z - system.gamma * gradient), "tau_g": system.tau_comp}


def g2(system: ReferenceSystem, state: dict[str, Any], sampling: str, tau_c: float) -> dict[str, Any]:
    """G2 (the jump map G2): u+ = z, ys+ sampled per ``sampling``, z+ = z, tau_c+ = ``tau_c``."""
    if sampling == "pre_jump":
        ys = system.H_sample @ state["u"] + system.d
    elif sampling == "post_jump":
        ys = system.H_sample @ state["z"] + system.d
    elif sampling == "measured":
        ys = system.Psi @ state["x"] + system.d
    else:
        raise ValueError(f"unknown sampling {sampling!r}")
    return {**state, "u": state["z"].copy(), "ys": ys, "tau_c": tau_c}


# -- simulation ------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Segment:
    """One flow interval: its jump counter j, start and end times and the dense solution."""

    j: int
    t0: float
    t1: float
    solution: Any


@dataclass(frozen=True, eq=False)
class ReferenceArc:
    """What the reference simulation returns."""

    jump_kinds: tuple[str, ...]
    jump_times: Vector
    final: dict[str, Any]
    segments: list[Segment]

    def final_vector(self) -> Vector:
        """The final state zeta = (x, u, ys, z, tau_c, tau_g) as one vector."""
        f = self.final
        return np.concatenate([f["x"], f["u"], f["ys"], f["z"], [f["tau_c"], f["tau_g"]]])

    def x_at(self, t: float, j: int) -> Vector:
        """x(t, j) from the dense output of the flow interval I^j."""
        n = self.final["x"].size
        segment = next(s for s in self.segments if s.j == j)
        if not segment.t0 - 1e-12 <= t <= segment.t1 + 1e-12:
            raise ValueError(f"t = {t} outside I^{j} = [{segment.t0}, {segment.t1}]")
        return segment.solution(t)[:n]


def _flow(
    system: ReferenceSystem, state: dict[str, Any], t: float, t_end: float
) -> tuple[Any, float, dict[str, Any], bool]:
    """Integrate (x, tau_c, tau_g) from ``t`` until a timer reaches zero or ``t_end``.

    Returns the solve_ivp solution, the end time, the state there and whether a timer event
    (not ``t_end``) ended the flow.
    """
    n = state["x"].size
    u = state["u"]
    forcing = system.B @ u
    rates = np.array([-system.rate_c, -system.rate_g])

    def rhs(_: float, y: Vector) -> Vector:
        return np.concatenate([system.A @ y[:n] + forcing, rates])

    def timer_c(_: float, y: Vector) -> float:
        return y[n]

    def timer_g(_: float, y: Vector) -> float:
        return y[n + 1]

    for event in (timer_c, timer_g):
        event.terminal, event.direction = True, -1
    y0 = np.concatenate([state["x"], [state["tau_c"], state["tau_g"]]])
    solution = solve_ivp(
        rhs,
        (t, t_end),
        y0,
        method="DOP853",
        rtol=RTOL,
        atol=ATOL,
        events=(timer_c, timer_g),
        dense_output=True,
    )
    if solution.status == -1:
        raise RuntimeError(f"solve_ivp failed: {solution.message}")
    t_stop, y = float(solution.t[-1]), solution.y[:, -1]
    event = solution.status == 1 and t_stop < t_end
    tau_c, tau_g = float(y[n]), float(y[n + 1])
    if event:
        tolerance = SIMULTANEITY * system.tau_comp
        if tau_c / system.rate_c <= tolerance:
            tau_c = 0.0
        if tau_g / system.rate_g <= tolerance:
            tau_g = 0.0
    return solution.sol, t_stop, {**state, "x": y[:n].copy(), "tau_c": tau_c, "tau_g": tau_g}, event


def simulate_reference(
    problem: Any,
    t_end: float,
    *,
    sampling: str = "pre_jump",
    reset: str | Sequence[float] = "min",
    seed: int = 0,
    case3: str = "g1_first",
    perturbed: bool = False,
) -> ReferenceArc:
    """Simulate H_FO (or H_FO^iota) with solve_ivp between jumps; same options as ``simulate``.

    Jumps due exactly at ``t_end`` are not taken: the arc ends when a flow reaches ``t_end``.
    """
    system = reference_system(problem, perturbed)
    state = reference_initial_state(problem, system)
    resets = reset_values(reset, system.tau_low, system.tau_high, seed)
    t, j = 0.0, 0
    kinds: list[str] = []
    times: list[float] = []
    segments: list[Segment] = []
    while True:
        due = [name for name in ("G1", "G2") if state["tau_g" if name == "G1" else "tau_c"] == 0.0]
        if due and t < t_end:
            if len(due) == 2 and case3 == "g2_first":
                due.reverse()
            kind = due[0]
            state = g1(system, state) if kind == "G1" else g2(system, state, sampling, next(resets))
            kinds.append(kind)
            times.append(t)
            j += 1
            continue
        if t >= t_end:
            break
        solution, t_stop, state, event = _flow(system, state, t, t_end)
        segments.append(Segment(j, t, t_stop, solution))
        t = t_stop if event else t_end
        if not event:
            break
    return ReferenceArc(tuple(kinds), np.array(times), state, segments)
