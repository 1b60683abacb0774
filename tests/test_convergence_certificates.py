"""Global certificates and the rate bracket, checked against brute force and simulations."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import two_input_problem

from hfo_analysis import (
    Algorithm,
    Ball,
    Box,
    FOProblem,
    InitialCondition,
    Objective,
    Plant,
    Polytope,
    Timing,
    simulate,
)
from hfo_analysis.convergence import closed_loop_verdict, iteration_counts, linearize, period_map, periodic_pattern
from hfo_analysis.convergence.linear import spectral_radius
from hfo_analysis.convergence.status import Verdict
from hfo_analysis.model import HybridFO


def _cascade(gamma: float) -> FOProblem:
    """An 8-state cascade with 3 inputs whose admissible count patterns need more than 3 periods.

    tau_comp = 0.1 and periods in [0.625, 0.64] give 6 or 7 inner iterations, but no constant count:
    a periodic pattern averages 6.25 .. 6.4 iterations, so at most 3 of every 4 periods hold 6.
    """
    n, m = 8, 3
    A = -np.eye(n) + np.diag(np.full(n - 1, 0.8), 1)
    B = np.zeros((n, m))
    B[2, 0] = B[5, 1] = B[7, 2] = 1.0
    return FOProblem(
        Plant(A, B, np.eye(n), np.zeros(n)),
        Objective(np.diag([0.3, 0.6, 1.0]), np.eye(n), np.linspace(-1.0, 1.0, n)),
        Box(-50.0 * np.ones(m), 50.0 * np.ones(m)),
        Timing(0.1, 0.625, 0.64),
        Algorithm(gamma),
        InitialCondition(),
    )


def _slowest_short_pattern(problem: FOProblem, sampling: str) -> float:
    """Brute force: the largest spectral radius per period over admissible patterns of length <= 3."""
    model = HybridFO.from_problem(problem, sampling=sampling)
    counts, lin = iteration_counts(model), linearize(problem, model)
    maps = {k: period_map(model, lin, k) for k in counts.all}
    best = 0.0
    for length in (1, 2, 3):
        for pattern in itertools.product(counts.all, repeat=length):
            if periodic_pattern(counts, pattern) is None:
                continue
            product = np.eye(maps[pattern[0]].shape[0])
            for k in pattern:
                product = maps[k] @ product
            best = max(best, spectral_radius(product) ** (1.0 / length))
    return best


def _simulated_rate(problem: FOProblem, verdict, sampling: str, cycles: int, size: float) -> float:
    """Rate per period of ||u_p - u*|| along the witness's periodic timing, from the simulator.

    The rate is read over the second half of ``cycles`` repetitions of the pattern (the first
    half lets the slowest mode take over), from u(0, 0) = u* + ``size`` (1, ..., -0.5).
    """
    witness = verdict.witness
    u_star = verdict.linearization.u
    start = u_star + size * np.linspace(1.0, -0.5, u_star.size)
    initial = InitialCondition(
        x=verdict.linearization.x, u=start, z=start, tau_c=witness.periods[0], tau_g=witness.pattern.tau_g_at_change
    )
    periods = list(witness.periods[1:] + witness.periods[:1])
    horizon = sum(witness.periods) * cycles + 0.5 * witness.periods[0]
    arc = simulate(problem.replace(initial=initial), horizon, sampling=sampling, reset=periods)
    rows = [row for row, kind in zip(arc.jump_rows, arc.jump_kinds, strict=True) if kind == "G2"]
    errors = np.linalg.norm(arc.u[rows] - u_star, axis=1)
    length = len(witness.counts)
    first, last = length * (cycles // 2), length * (cycles - 1)
    return float((errors[last] / errors[first]) ** (1.0 / (last - first)))


@pytest.fixture(scope="module")
def cascade_verdict():
    problem = _cascade(0.01)
    return problem, closed_loop_verdict(problem, "post_jump")


def test_cascade_lower_bound_is_a_pattern_longer_than_three(cascade_verdict):
    problem, verdict = cascade_verdict
    short = _slowest_short_pattern(problem, "post_jump")
    assert len(verdict.witness.counts) > 3
    assert verdict.rate_lower > short * (1 + 1e-4)
    assert verdict.status is Verdict.CONVERGES and verdict.rate_lower <= verdict.rate_upper < 1


def test_cascade_witness_rate_is_reproduced_by_simulation(cascade_verdict):
    problem, verdict = cascade_verdict
    rate = _simulated_rate(problem, verdict, "post_jump", cycles=60, size=0.1)
    assert rate == pytest.approx(verdict.rate_lower, abs=1e-4)


def test_divergent_cascade_witness_diverges_in_simulation():
    problem = _cascade(0.1)
    verdict = closed_loop_verdict(problem, "post_jump")
    assert verdict.status is Verdict.DIVERGES and verdict.rate_lower > _slowest_short_pattern(problem, "post_jump")
    rate = _simulated_rate(problem, verdict, "post_jump", cycles=4, size=1e-12)
    assert rate == pytest.approx(verdict.rate_lower, rel=1e-2)


def _issue_cascade() -> FOProblem:
    """Issue 9's 8-state non-normal cascade (the corpus plant x_i' = -x_i + 2 x_{i+1}, 3 inputs, box U).

    The issue recorded only the plant, U and the counts 6..8 of its witness (6, 7, 8, 6, 8, 7, 6, 8);
    here tau_comp = 0.025 s with periods in [0.15, 0.2] s admit exactly those counts, the optimum is
    inside U and Qy = 0.01 I, gamma = 4e-4 keep the loop slow (rates near 0.997 per period).
    """
    sys.path.insert(0, str(Path(__file__).parents[1] / "studies" / "benchmarks"))
    from corpus import cascade

    problem = cascade()
    H = -problem.plant.Psi @ np.linalg.solve(problem.plant.A, problem.plant.B)
    objective = Objective(np.eye(3), 0.01 * np.eye(8), H @ np.array([0.3, -0.2, 0.1]))
    return problem.replace(timing=Timing(0.025, 0.15, 0.2), algorithm=Algorithm(4e-4), objective=objective)


ISSUE_PATTERN = (6, 7, 8, 6, 8, 7, 6, 8)


def test_issue_cascade_search_reaches_the_issue_pattern_and_is_sound():
    """rate_lower >= the issue's pattern and every short pattern (brute force) >= 0.99370; the
    certificate bounds it; the simulated witness and random solutions agree with the bracket."""
    problem = _issue_cascade()
    verdict = closed_loop_verdict(problem, "pre_jump")
    model = HybridFO.from_problem(problem, sampling="pre_jump")
    counts, lin = iteration_counts(model), linearize(problem, model)
    assert counts.all == (6, 7, 8) and periodic_pattern(counts, ISSUE_PATTERN) is not None
    product = np.eye(2 * problem.plant.m)
    for k in ISSUE_PATTERN:
        product = period_map(model, lin, k) @ product
    issue_rate = spectral_radius(product) ** (1.0 / len(ISSUE_PATTERN))
    assert 0.99370 <= issue_rate <= verdict.rate_lower
    assert verdict.rate_lower >= _slowest_short_pattern(problem, "pre_jump") * (1 - 1e-12)
    assert verdict.status is Verdict.CONVERGES and verdict.rate_lower <= verdict.rate_upper < 1
    rate = _simulated_rate(problem, verdict, "pre_jump", cycles=200, size=1e-3)
    assert rate == pytest.approx(verdict.rate_lower, abs=2e-5)


def _nonlinear_period(model: HybridFO, state: np.ndarray, k: int) -> np.ndarray:
    """One input period of the nonlinear loop: (u) -> u+ (post_jump) or (u, u_old) -> (u+, u)."""
    m = model.Qu.shape[0]
    u, old = state[:m], state[m:]
    sample = model.H_sample @ (u if model.sampling.value == "post_jump" else old) + model.d
    z = model.gradient_steps(u, sample, k)[-1]
    return z if model.sampling.value == "post_jump" else np.concatenate([z, u])


CERTIFIED = {
    "box, interior optimum": (two_input_problem(Box(-np.ones(2), np.ones(2))), "post_jump"),
    "box, optimum on an edge": (two_input_problem(Box(-np.ones(2), np.ones(2)), yhat_scale=6.0), "post_jump"),
    "ball": (two_input_problem(Ball(np.zeros(2), 1.0), gamma=0.25), "post_jump"),
    "triangle, optimum on a face": (
        two_input_problem(Polytope(np.array([[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]), np.array([0.2, 1.0, 1.0])), 8.0),
        "post_jump",
    ),
    "box, pre_jump": (two_input_problem(Box(-np.ones(2), np.ones(2)), gamma=0.05), "pre_jump"),
}


@pytest.mark.parametrize("name", list(CERTIFIED))
def test_global_certificate_holds_on_sampled_period_maps(name):
    """||F(x) - x*||_P <= c ||x - x*||_P for sampled states of U and every count, and two-period sequences."""
    problem, sampling = CERTIFIED[name]
    verdict = closed_loop_verdict(problem, sampling)
    certificate = verdict.global_certificate
    assert verdict.status is Verdict.CONVERGES and certificate.certified, verdict.detail
    assert verdict.rate_lower <= verdict.rate_upper < 1
    model = HybridFO.from_problem(problem, sampling=sampling)
    u_star, m = verdict.linearization.u, problem.plant.m
    star = u_star if sampling == "post_jump" else np.concatenate([u_star, u_star])
    box = problem.input_set.bounding_box()
    rng = np.random.default_rng(7)
    samples = rng.uniform(box.lower, box.upper, (150, star.size // m, m)).reshape(150, -1)
    points = [problem.input_set.project(p) for p in samples.reshape(-1, m)]
    samples = np.array(points).reshape(150, -1)
    P, c = certificate.P, verdict.rate_upper

    def norm(v):
        return float(np.sqrt(v @ P @ v))

    worst = 0.0
    for state in samples:
        for ks in itertools.chain(((k,) for k in verdict.counts.all), itertools.product(verdict.counts.all, repeat=2)):
            after = state
            for k in ks:
                after = _nonlinear_period(model, after, k)
            worst = max(worst, (norm(after - star) / norm(state - star)) ** (1.0 / len(ks)))
    assert worst <= c * (1 + 1e-9)


def test_uncertified_numbers_never_make_the_verdict_true():
    problem = two_input_problem(Box(-np.ones(2), np.ones(2)), gamma=1.5)
    verdict = closed_loop_verdict(problem, "post_jump")
    assert verdict.status is not Verdict.CONVERGES
    if verdict.rate_upper is not None:
        assert verdict.rate_upper >= 1


def test_rate_bracket_is_in_the_json(cascade_verdict):
    _, verdict = cascade_verdict
    value = verdict.to_dict()
    assert value["rate_lower"] == verdict.rate_lower and value["rate_upper"] == verdict.rate_upper
    assert value["witness"]["counts"] == list(verdict.witness.counts)


def _fast_plant_problem() -> FOProblem:
    """The two-input problem with a plant five times faster (same steady-state gain) and a slow inner
    loop: the plant settles within a period, where the certificate of convergence/separated.py holds."""
    import dataclasses

    problem = two_input_problem(Box(-np.ones(2), np.ones(2)), gamma=0.03)
    plant = problem.plant
    return dataclasses.replace(problem, plant=Plant(5 * plant.A, 5 * plant.B, plant.Psi, plant.d))


def _measured_worst_ratio(problem: FOProblem, verdict) -> float:
    """The largest ||(xi+, e+)||_P / ||(xi, e)||_P of the certificate's P over sampled states, period
    lengths in [period_low, period_high] and the counts each length admits, with the exact period
    (matrix exponential of the plant, the projected gradient steps)."""
    from scipy.linalg import expm

    model = HybridFO.from_problem(problem, sampling="measured")
    lin, counts = verdict.linearization, verdict.counts
    n, m = problem.plant.n, problem.plant.m
    augmented = np.block([[model.A, model.B], [np.zeros((m, n + m))]])
    rng = np.random.default_rng(3)
    P = verdict.global_certificate.P
    worst = 0.0
    for _ in range(300):
        x = lin.x + rng.normal(size=n) * rng.choice([1e-3, 1.0])
        u = problem.input_set.project(rng.uniform(-1.5, 1.5, m))
        r = rng.uniform(counts.period_low, counts.period_high)
        flow = expm(augmented * r)[:n]
        for k in {int(np.floor(r / counts.tau_comp)), int(np.ceil(r / counts.tau_comp))} & set(counts.all):
            z = model.gradient_steps(u, model.Psi @ x + model.d, k)[-1]
            before = np.concatenate([x - lin.x, u - lin.u])
            after = np.concatenate([flow @ np.concatenate([x, u]) - lin.x, z - lin.u])
            worst = max(worst, np.sqrt((after @ P @ after) / (before @ P @ before)))
    return worst


@pytest.mark.parametrize("kind", ["S-procedure", "Young", "separated"])
def test_measured_certificate_holds_on_sampled_periods(kind, monkeypatch):
    """Measured sampling: ||(xi+, e+)||_P <= c ||(xi, e)||_P on sampled exact periods, for the
    certificate over cells with both bounds of the exponential's remainder (Young's inequality
    forced by a zero block limit; the separated certificate switched off so that the cells are
    used), and for the separated one (convergence/separated.py: V = beta ||xi - X e||_W^2 + e^T P e,
    the only one tried beyond max_sdp_states) on a fast plant."""
    from hfo_analysis.budget import Limits, limits
    from hfo_analysis.convergence import measured

    if kind == "separated":
        problem, state_limit, method = _fast_plant_problem(), 4, "transient"  # n + m = 5
    else:
        monkeypatch.setattr(measured, "separated_certificate", lambda *args: None)
        if kind == "Young":
            monkeypatch.setattr(measured, "MAX_BLOCK_DIMENSION", 0)
        problem, state_limit, method = two_input_problem(Box(-np.ones(2), np.ones(2)), gamma=0.2), 30, "cells"
    with limits(Limits(max_sdp_states=state_limit)):
        verdict = closed_loop_verdict(problem, "measured")
    certificate = verdict.global_certificate
    assert verdict.status is Verdict.CONVERGES and certificate.certified, verdict.detail
    assert method in certificate.method
    assert verdict.rate_lower <= verdict.rate_upper < 1
    assert _measured_worst_ratio(problem, verdict) <= verdict.rate_upper * (1 + 1e-9)


def test_plant_decay_bounds_hold_on_samples():
    """PlantDecay (convergence/separated.py): ||e^{A r} d||_W^2 <= eps^2 ||d||_W^2 for sampled
    r >= r_low and d, ||K d||^2 <= sigma^2 ||d||_W^2, and X = -A^{-1} B, against numpy / scipy."""
    from scipy.linalg import eigh, expm

    from hfo_analysis.convergence import measured, separated
    from hfo_analysis.convergence.incremental import to_float

    problem = _fast_plant_problem()
    model = HybridFO.from_problem(problem, sampling="measured")
    counts = iteration_counts(model)
    decay = separated.plant_decay(model, measured.sample_map(model), counts.period_low)
    W, K = to_float(decay.W), to_float(decay.K)
    eps2, sigma2 = float(decay.eps2), float(decay.sigma2)
    assert eps2 < 1
    np.testing.assert_allclose(to_float(decay.X), -np.linalg.solve(model.A, model.B), rtol=1e-12, atol=1e-14)
    gamma_K = model.gamma * model.H_gradient.T @ model.Qy @ model.Psi
    np.testing.assert_allclose(K, gamma_K, rtol=1e-9, atol=1e-14)
    assert eigh(K.T @ K, W, eigvals_only=True)[-1] <= sigma2
    rng = np.random.default_rng(11)
    for r in rng.uniform(counts.period_low, 4 * counts.period_low, 20):
        E = expm(model.A * r)
        for d in rng.normal(size=(10, problem.plant.n)):
            assert (E @ d) @ W @ (E @ d) <= eps2 * (d @ W @ d) * (1 + 1e-12)


def _long_period_chains():
    """The two-input problem with long periods (long counts: real chains) under measured sampling:
    (model, counts, lift, facts, exponentials, vertices, the shared chains at rate 0.9)."""
    import dataclasses

    from hfo_analysis.convergence import measured

    problem = dataclasses.replace(
        two_input_problem(Box(-np.ones(2), np.ones(2)), gamma=0.2), timing=Timing(0.05, 0.4, 0.45)
    )
    model = HybridFO.from_problem(problem, sampling="measured")
    counts, lin = iteration_counts(model), linearize(problem, model)
    lift = measured.measured_lifting(model)
    facts = measured.projection_facts(model, lift, lin.u)
    exponentials = measured._Exponentials(model)
    vertices = measured._vertices(counts, 1, 2)
    chains = measured._count_chains(exponentials, vertices, counts, lift, facts, 0.9)
    return model, counts, lift, facts, exponentials, vertices, chains


def test_chain_sdp_data_are_the_exact_chain_blocks():
    """ChainSDP's Clarabel data (convergence/chain.py, built directly): at random unknowns x, each
    semidefinite block s = b - A x, unpacked from Clarabel's scaled triangle, is -MARGIN I minus the
    chain's block computed exactly by chain_blocks (the exact verification's matrices) at the P,
    multipliers, p and storages x decodes to."""

    import flint

    from hfo_analysis.convergence.chain import ChainSDP, chain_blocks
    from hfo_analysis.convergence.incremental import MARGIN, to_float

    model, counts, lift, facts, exponentials, vertices, chains = _long_period_chains()
    sdp = ChainSDP(chains, lift.state_dim)
    rng = np.random.default_rng(2)
    x = rng.integers(-8, 9, sdp.width) / 8.0  # dyadic: exact as rationals
    A, b, cones = sdp.problem(0.81)
    s = b - A @ x
    P, lam, p, storages = sdp.decode(x)
    exact = [flint.fmpq_mat([[flint.fmpq(int(v * 8), 8) for v in row] for row in np.atleast_2d(M)]) for M in (P,)]
    blocks_found = []
    offset = A.shape[0] - sum(cone.dim * (cone.dim + 1) // 2 for cone in sdp.cones)
    for cone in sdp.cones:
        size = cone.dim * (cone.dim + 1) // 2
        triangle = s[offset : offset + size]
        offset += size
        matrix = np.zeros((cone.dim, cone.dim))
        q = 0
        for j in range(cone.dim):
            for i in range(j + 1):
                matrix[i, j] = matrix[j, i] = triangle[q] / (1.0 if i == j else np.sqrt(2.0))
                q += 1
        blocks_found.append(matrix)
    first = 2 if sdp.bounds_p else 1
    np.testing.assert_allclose(blocks_found[0], P - np.eye(P.shape[0]), atol=1e-12)
    if sdp.bounds_p:
        np.testing.assert_allclose(blocks_found[1], p * np.eye(P.shape[0]) - P, atol=1e-12)
    expected = []
    for chain, values, S in zip(chains, lam, storages, strict=True):
        links, closures = chain_blocks(
            chain,
            exact[0],
            [flint.fmpq(int(v * 8), 8) for v in values],
            [flint.fmpq_mat([[flint.fmpq(int(v * 8), 8) for v in row] for row in M]) for M in S],
            flint.fmpq(81, 100),
            flint.fmpq(int(p * 8), 8),
        )
        expected += [to_float(block) for block in links + closures]
    assert len(expected) == len(blocks_found) - first
    for found, block in zip(blocks_found[first:], expected, strict=True):
        scale = 1 + np.max(np.abs(block))
        np.testing.assert_allclose(found, -MARGIN * np.eye(block.shape[0]) - block, atol=1e-10 * scale)


def test_measured_chain_blocks_add_up_to_the_lifted_inequalities():
    """The chain form (convergence/chain.py): for arbitrary rational P, p, multipliers and storages,
    its links and each closure, embedded back in zeta (y = B x), add up exactly to the lifted
    inequality of that vertex built directly by period_inequality (the telescoping argument)."""
    import dataclasses

    import flint

    from hfo_analysis.convergence import measured
    from hfo_analysis.convergence.chain import chain_blocks
    from hfo_analysis.convergence.incremental import blocks, inequality_matrix, period_inequality, preconditioned

    model, counts, lift, facts, exponentials, vertices, chains = _long_period_chains()
    rng = np.random.default_rng(5)
    N, m, n = lift.state_dim, lift.m, model.A.shape[0]

    def rational(rows, cols, symmetric=False):
        values = rng.integers(-9, 10, (rows, cols))
        values = values + values.T if symmetric else values
        return flint.fmpq_mat([[flint.fmpq(int(v), 8) for v in row] for row in values])

    maps = [exponentials.vertex(r)[0] for r in vertices]
    radius = measured._remainders(exponentials, vertices, counts)
    assert max(len(chain.links) for chain in chains) >= 3  # long counts: a real chain
    for chain in chains:
        k = chain.count
        base = preconditioned(period_inequality(lift, k, facts, measured.MEASURED_LAG), lift, 0.9)
        lam = [flint.fmpq(int(v), 16) for v in rng.integers(0, 20, chain.multipliers)]
        S = [rational(len(link.passed), len(link.passed), True) for link in chain.links]
        P, p, c2 = rational(N, N, True), flint.fmpq(3), flint.fmpq(81, 100)
        links, closures = chain_blocks(chain, P, lam, S, c2, p)
        r = chain.received.nrows() - m
        B = chain.received
        ends = sorted(vertex for count, vertex in radius if count == k)
        for i, (vertex, closure) in enumerate(zip(ends, closures, strict=True)):
            keep = blocks([[maps[vertex]], [0]], [n, m], [N])
            full = measured.with_remainder(
                dataclasses.replace(base, new_state=base.new_state + keep * base.state),
                n,
                radius[k, vertex],
                base.multipliers + i,
            )
            width = full.dim
            total = flint.fmpq_mat(width, width)
            for j, (link, matrix) in enumerate(zip(chain.links, links, strict=True)):
                embedding = flint.fmpq_mat(link.dim, width)
                for a in range(r):
                    for c in range(N):
                        embedding[a, c] = B[a, c]
                for a in range(link.dim - r):  # the link's steps j + 1, j + 2, ...
                    embedding[r + a, N + j * m + a] = 1
                total += embedding.transpose() * matrix * embedding
            embedding = flint.fmpq_mat(closure.nrows(), width)
            for a in range(N):
                embedding[a, a] = 1
            for a in range(closure.nrows() - N):  # the last step, then the remainder's columns
                embedding[N + a, N + (k - 1) * m + a] = 1
            total += embedding.transpose() * closure * embedding
            assert total == inequality_matrix(full, P, lam, c2, p)


def test_measured_cells_are_not_attempted_beyond_the_sdp_state_limit(monkeypatch):
    """n + m above Limits.max_sdp_states: only the separated certificate is tried (no chain SDP is
    built); on the two-input problem it does not prove convergence, so the verdict is undecided and
    says which limit to raise."""
    from hfo_analysis.budget import Limits, limits
    from hfo_analysis.convergence import measured

    def refuse(*args):
        raise AssertionError("a chain SDP was built beyond the state limit")

    monkeypatch.setattr(measured, "ChainSDP", refuse)
    problem = two_input_problem(Box(-np.ones(2), np.ones(2)), gamma=0.2)  # n + m = 5
    with limits(Limits(max_sdp_states=4)):
        verdict = closed_loop_verdict(problem, "measured")
    assert verdict.global_certificate is None and verdict.status is Verdict.UNDECIDED
    assert "max_sdp_states = 4" in verdict.detail and "--max-sdp-states" in verdict.detail


def test_relaxation_probe_agrees_with_the_unshared_chains(monkeypatch):
    """measured._relaxation_infeasible: below the pattern lower bound (c = 0.5 < rate_lower) the
    shared chains are infeasible, the probe (here the one unshared chain of the closure the shared
    infeasibility certificate weighs most: PROBE_WEIGHT 1) says so, and the whole unshared problem
    is infeasible too; without an infeasibility certificate the probe is each count's first chain
    (its shortest period)."""
    from hfo_analysis.convergence import measured
    from hfo_analysis.convergence.chain import ChainSDP

    monkeypatch.setattr(measured, "PROBE_WEIGHT", 1.0)
    model, counts, lift, facts, exponentials, vertices, chains = _long_period_chains()
    single = measured._unshared(chains)
    assert [end for chain in chains for end in chain.closures] == [chain.closures[0] for chain in single]
    shared = ChainSDP(chains, lift.state_dim)
    assert shared.solve(0.5) is None and shared.closure_weights is not None
    assert measured._relaxation_infeasible(shared, single, lift.state_dim)
    assert ChainSDP(single, lift.state_dim).solve(0.5) is None
    probes = []
    monkeypatch.setattr(measured, "ChainSDP", lambda picked, dim: probes.append(picked) or ChainSDP(picked, dim))
    shared.closure_weights = None  # as after a numerical error
    assert measured._relaxation_infeasible(shared, single, lift.state_dim)
    assert [chain.count for chain in probes[0]] == sorted({chain.count for chain in single})
    first = {chain.count: chain for chain in reversed(single)}
    assert all(chain is first[chain.count] for chain in probes[0])
