"""A corpus of plants for the design and worst-case benchmarks: symmetric, non-normal, defective, MIMO.

Every problem is built from a seed or a closed form, so the benchmarks are reproducible; each U
kind (box, ball, polytope) appears. ``heat_rod`` and ``cascade`` are the plants of issue 10.
"""

from __future__ import annotations

import numpy as np

from hfo_analysis import Algorithm, Ball, Box, FOProblem, InputSet, Objective, Plant, Polytope, Timing

TIMING = Timing(tau_comp=0.05, tau_min=0.15, tau_max=0.2)


def _problem(
    A, B, Psi, input_set: InputSet, name: str, *, gamma_fraction: float = 0.5, seed: int = 0, yhat=None
) -> FOProblem:
    """Qu = I, Qy = I, yhat = the output of an input outside U (the projection is active) unless given, and
    gamma = gamma_fraction * 2 mu_u / L^2 (so q < 1 for the open loop)."""
    rng = np.random.default_rng(seed)
    n, m = B.shape
    p = Psi.shape[0]
    H = -Psi @ np.linalg.solve(A, B)
    yhat = H @ (3.0 * rng.choice([-1.0, 1.0], size=m)) if yhat is None else np.asarray(yhat, dtype=float)
    L = float(np.linalg.eigvalsh(np.eye(m) + H.T @ H)[-1])
    gamma = gamma_fraction * 2 / L**2
    return FOProblem(
        Plant(A, B, Psi, np.zeros(p)),
        Objective(np.eye(m), np.eye(p), yhat),
        input_set,
        TIMING,
        Algorithm(gamma),
        name=name,
    )


def heat_rod(n: int = 24, input_kind: str = "ball") -> FOProblem:
    """n-node heat rod: A = -(n+1)^2/100 tridiag(-1, 2, -1) (Dirichlet ends), heaters at nodes j = (n+1)/5 and
    n + 1 - j (1-based) (symmetric, so the modes k = 5, 10, ... are nearly uncontrollable: B is moved by 1e-8),
    four temperature sensors, U a ball of radius 1 (or a box)."""
    A = -((n + 1) ** 2 / 100.0) * (2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1))
    B = np.zeros((n, 2))
    j = (n + 1) // 5
    B[j - 1, 0] = B[n - j, 1] = 1.0
    B += 1e-8 * np.random.default_rng(1).standard_normal(B.shape)
    Psi = np.zeros((4, n))
    for row, node in enumerate(np.linspace(1, n - 2, 4).astype(int)):
        Psi[row, node] = 1.0
    input_set = Ball(np.zeros(2), 1.0) if input_kind == "ball" else Box(-np.ones(2), np.ones(2))
    return _problem(A, B, Psi, input_set, f"heat-rod-{n}-{input_kind}")


def cascade(n: int = 8, m: int = 3, input_kind: str = "box") -> FOProblem:
    """A non-normal cascade: x_i' = -x_i + 2 x_{i+1} (strong forward coupling, ||e^{At}|| peaks near
    2^(n-1)/(n-1)!), inputs on the last, middle and first states, all states measured, box U."""
    A = -np.eye(n) + 2.0 * np.eye(n, k=1)
    B = np.zeros((n, m))
    for column, node in enumerate(np.linspace(n - 1, 0, m).astype(int)):
        B[node, column] = 1.0
    input_set = Box(-np.ones(m), np.ones(m)) if input_kind == "box" else Ball(np.zeros(m), 1.0)
    return _problem(A, B, np.eye(n), input_set, f"cascade-{n}-{input_kind}")


def heat_grid(side: int = 5, input_kind: str = "box", seed: int = 2) -> FOProblem:
    """A side x side grid of thermal masses (random conductances and leaks), three heaters (a corner, the
    opposite corner, the centre's neighbour) and two temperature sensors: fewer outputs than inputs (p < m);
    yhat = 1 (the held-out plants' objective)."""
    rng = np.random.default_rng(seed)
    n = side * side
    L = np.zeros((n, n))
    for k in range(n):
        for neighbour in ([k + 1] if k % side + 1 < side else []) + ([k + side] if k + side < n else []):
            weight = rng.uniform(0.5, 1.5)
            L[[k, neighbour], [k, neighbour]] += weight
            L[k, neighbour] = L[neighbour, k] = -weight
    A = -L - np.diag(rng.uniform(0.01, 0.1, n))
    B = np.zeros((n, 3))
    B[0, 0] = B[n - 1, 1] = B[n // 2 + 1, 2] = 1.0
    Psi = np.eye(n)[[n // 2, n // 3]]
    return _problem(A, B, Psi, random_set(rng, input_kind, 3), f"heat-grid-{n}-{input_kind}", yhat=np.ones(2))


def block_cascade(blocks: int = 12, m: int = 3, input_kind: str = "ball", seed: int = 3) -> FOProblem:
    """A chain of non-normal 2 x 2 blocks [[-s, w], [0, -s]] (s in [0.8, 1.5], w in [1.5, 4]) coupled forward
    with weight 1: a stiff, strongly non-normal plant (cond(Qu + H^T Qy H) ~ 1e8), five states measured; yhat = 1
    puts the optimum inside U, where the accuracy of u_tilde along K0's weak directions decides the error."""
    rng = np.random.default_rng(seed)
    n = 2 * blocks
    A = np.zeros((n, n))
    for k in range(blocks):
        s, w = rng.uniform(0.8, 1.5), rng.uniform(1.5, 4.0)
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[-s, w], [0.0, -s]]
        if k + 1 < blocks:
            A[2 * k + 1, 2 * k + 2] = 1.0
    B = np.zeros((n, m))
    for column, node in enumerate(np.linspace(n - 1, 0, m).astype(int)):
        B[node, column] = 1.0
    Psi = np.eye(n)[np.linspace(0, n - 1, 5).astype(int)]
    name = f"block-cascade-{n}-{input_kind}"
    return _problem(A, B, Psi, random_set(rng, input_kind, m), name, yhat=np.ones(Psi.shape[0]))


def swing_network(buses: int = 15, m: int = 3, seed: int = 11, input_kind: str = "box") -> FOProblem:
    """A grounded power network in swing-equation form (2 buses states: angles, frequencies): a random
    spanning path plus buses / 2 random lines (susceptances U(0.5, 2)), inertias U(0.5, 2), light damping
    U(0.05, 0.3), ground ties U(0.05, 0.3); inputs are the power injections at m random buses, the first four
    angles are measured; lightly damped oscillatory modes (rho ~ 0.03 - 0.1); yhat = 1."""
    rng = np.random.default_rng(seed)
    W = np.zeros((buses, buses))
    for i in range(buses - 1):
        W[i, i + 1] = W[i + 1, i] = rng.uniform(0.5, 2.0)
    for _ in range(buses // 2):
        i, j = rng.choice(buses, 2, replace=False)
        W[i, j] = W[j, i] = rng.uniform(0.5, 2.0)
    laplacian = np.diag(W.sum(axis=1)) - W + np.diag(rng.uniform(0.05, 0.3, buses))
    inertia, damping = rng.uniform(0.5, 2.0, buses), rng.uniform(0.05, 0.3, buses)
    A = np.block(
        [[np.zeros((buses, buses)), np.eye(buses)], [-laplacian / inertia[:, None], -np.diag(damping / inertia)]]
    )
    B = np.zeros((2 * buses, m))
    for column, bus in enumerate(rng.choice(buses, m, replace=False)):
        B[buses + bus, column] = 1.0 / inertia[bus]
    Psi = np.eye(2 * buses)[:4]
    name = f"swing-{2 * buses}-{input_kind}"
    return _problem(A, B, Psi, random_set(rng, input_kind, m), name, yhat=np.ones(4))


def random_plant(seed: int, n: int, m: int, p: int, input_kind: str, *, symmetric: bool = False) -> FOProblem:
    """A random Hurwitz plant (symmetric if asked) with random B, Psi and U of ``input_kind``."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    if symmetric:
        M = (M + M.T) / 2
    A = M - (np.max(np.linalg.eigvals(M).real) + rng.uniform(0.3, 1.0)) * np.eye(n)
    B, Psi = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    return _problem(A, B, Psi, random_set(rng, input_kind, m), f"random-{input_kind}-{n}x{m}-{seed}", seed=seed)


def defective(n: int = 4, input_kind: str = "polytope") -> FOProblem:
    """The Section VI kind of plant: one Jordan block 3(N - I), one input on the last state."""
    A = 3.0 * (np.eye(n, k=1) - np.eye(n))
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    rng = np.random.default_rng(3)
    return _problem(A, B, np.eye(n), random_set(rng, input_kind, 1), f"jordan-{n}-{input_kind}")


def random_set(rng: np.random.Generator, kind: str, m: int) -> InputSet:
    """A box, ball or bounded polytope in R^m around the origin."""
    if kind == "box":
        return Box(-rng.uniform(0.5, 1.5, m), rng.uniform(0.5, 1.5, m))
    if kind == "ball":
        return Ball(0.1 * rng.standard_normal(m), float(rng.uniform(0.5, 1.5)))
    G = np.vstack([np.eye(m), -np.eye(m), rng.standard_normal((m + 1, m))])
    return Polytope(G, rng.uniform(0.5, 1.5, G.shape[0]))


def corpus() -> list[FOProblem]:
    """The benchmark corpus: n from 1 to 30, each U kind, symmetric / non-normal / defective / MIMO."""
    return [
        heat_rod(24, "ball"),
        cascade(8, 3, "box"),
        defective(4, "polytope"),
        random_plant(1, 6, 2, 3, "box", symmetric=True),
        random_plant(2, 10, 3, 4, "ball"),
        random_plant(3, 12, 2, 3, "polytope"),
        random_plant(4, 30, 3, 5, "box"),
        heat_rod(30, "box"),
    ]


def held_out_style() -> list[FOProblem]:
    """Plants of the kinds the maintainers test on (issue 10), beyond the corpus: a 30-state lightly damped
    swing network, a 25-node heat grid with fewer sensors than heaters, a 16-state cascade (DC gain 2^15)."""
    return [swing_network(15, 3, 11, "box"), heat_grid(5, "box"), cascade(16, 3, "box")]


def full_triangle(n: int = 50, seed: int = 0) -> FOProblem:
    """A = -diag(U(1, 3)) + a full random upper triangle N(0, 1) (strongly non-normal, issue 11); B and Psi
    random / sqrt(n), m = 2, p = 3, box U."""
    rng = np.random.default_rng(seed)
    A = -np.diag(rng.uniform(1.0, 3.0, size=n)) + np.triu(rng.normal(size=(n, n)), 1)
    B, Psi = rng.normal(size=(n, 2)) / np.sqrt(n), rng.normal(size=(3, n)) / np.sqrt(n)
    return _problem(A, B, Psi, Box(-np.ones(2), np.ones(2)), f"full-triangle-{n}", seed=seed)
