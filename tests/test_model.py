"""The data (C, F, D, G) of H_FO and H_FO^iota, and the reset policies of tau_c."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import pytest

from hfo_analysis import (
    Case3Order,
    HybridFO,
    HybridState,
    Perturbation,
    ProblemError,
    ResetPolicy,
    Sampling,
    reset_policy,
)
from hfo_analysis.kernels import gradient_iterator, gradient_steps_matrix
from hfo_analysis.semantics import DEFAULT_SEMANTICS, Semantics, parse_semantics

#: x(0, 0) and y_s(0, 0) of the initial conditions of Section VI.
X0 = np.array([0.0, 5.0, 10.0, 15.0])
YS0 = np.array([0.2, 5.2, 10.2, 15.2])


def state(**changes) -> HybridState:
    """A Section VI state: the initial conditions of Section VI with ``changes``."""
    values = {"x": X0, "u": np.array([1.0]), "ys": YS0, "z": np.array([2.0]), "tau_c": 0.1, "tau_g": 0.02}
    values.update(changes)
    return HybridState(**values)


def test_nominal_model_data(section6):
    model = HybridFO.from_problem(section6)
    np.testing.assert_array_equal(model.A, section6.plant.A)
    np.testing.assert_array_equal(model.B, section6.plant.B)
    np.testing.assert_allclose(model.H_gradient, np.ones((4, 1)), atol=1e-14)
    np.testing.assert_array_equal(model.H_sample, model.H_gradient)
    assert (model.tau_comp, model.tau_c_low, model.tau_c_high) == (0.05, 0.15, 0.2)
    assert (model.rate_c, model.rate_g, model.perturbed) == (1.0, 1.0, False)
    assert model.sampling is Sampling.PRE_JUMP


def test_perturbed_model_data(section6):
    perturbation = Perturbation(
        A_hat="ones",
        B_hat="ones",
        H_hat="ones",
        scale=0.3,
        kappa_c=-1.0,
        kappa_g=0.5,
        theta_comp=0.5,
        theta_min=0.25,
        theta_max=0.5,
    )
    model = HybridFO.from_problem(section6.replace(perturbation=perturbation), perturbed=True, sampling="measured")
    np.testing.assert_allclose(model.A, section6.plant.A + 0.3, atol=0)
    np.testing.assert_allclose(model.B, section6.plant.B + 0.3, atol=0)
    np.testing.assert_allclose(model.H_sample, np.full((4, 1), 1.3), atol=1e-14)
    np.testing.assert_allclose(model.H_gradient, np.ones((4, 1)), atol=1e-14)  # G_{1,iota}: nominal H
    assert model.tau_comp == pytest.approx(0.55)
    assert (model.tau_c_low, model.tau_c_high) == pytest.approx((0.4, 0.7))
    assert (model.rate_c, model.rate_g) == (2.0, 0.5)
    assert model.perturbed and model.sampling is Sampling.MEASURED


def test_flow_and_jump_sets(section6):
    model = HybridFO.from_problem(section6)
    assert model.in_flow_set(state(tau_c=0.2, tau_g=0.05)) and model.in_flow_set(state(tau_c=0.0, tau_g=0.0))
    assert not model.in_flow_set(state(tau_c=0.21)) and not model.in_flow_set(state(tau_g=-1e-3))
    assert model.in_jump_set(state(tau_c=0.0)) and model.in_jump_set(state(tau_g=0.0))
    assert not model.in_jump_set(state())


def test_flow_map(section6):
    model = HybridFO.from_problem(section6)
    tangent = model.flow(state())
    np.testing.assert_allclose(tangent.x, section6.plant.A @ X0 + section6.plant.B @ [1.0])
    np.testing.assert_array_equal(np.concatenate([tangent.u, tangent.ys, tangent.z]), np.zeros(6))
    assert (tangent.tau_c, tangent.tau_g) == (-1.0, -1.0)


def test_g1_by_hand(section6):
    # G1 at the initial conditions of Section VI: grad = Qu z + H^T Qy (ys - yhat) = 0.3 * (-3.8 + 1.2 + 6.2 + 11.2).
    model = HybridFO.from_problem(section6)
    after = model.g1(state(z=np.array([0.0]), tau_g=0.0))
    np.testing.assert_allclose(after.z, [-0.35 * 0.3 * 14.8], rtol=1e-14)
    assert after.tau_g == 0.05 and after.tau_c == 0.1
    np.testing.assert_array_equal(after.u, [1.0])
    np.testing.assert_array_equal(after.ys, YS0)
    clipped = model.g1(state(z=np.array([-4.0]), tau_g=0.0))  # -4 - 0.35 (0.08 * -4 + 4.44) < -5
    np.testing.assert_array_equal(clipped.z, [-5.0])


def g1_iterates(model: HybridFO, z: np.ndarray, ys: np.ndarray, k: int) -> np.ndarray:
    """z_0 = z and k jumps G1 (:meth:`HybridFO.g1`, the jump map G1) with y_s held, as rows."""
    states = [state(z=z, ys=ys, tau_g=0.0)]
    for _ in range(k):
        states.append(model.g1(states[-1]))
    return np.array([s.z for s in states])


def test_gradient_steps_are_g1_repeated(section6):
    # From z = 0 at the initial conditions of Section VI: z+ = 0.972 z - 1.554, so z leaves U = [-5, 5] at the 4th step.
    model = HybridFO.from_problem(section6)
    z = np.array([0.0])
    expected = g1_iterates(model, z, YS0, 30)
    assert expected[3, 0] > -5.0 and expected[4, 0] == -5.0
    np.testing.assert_array_equal(model.gradient_steps(z, YS0, 30), expected)
    iterate = gradient_iterator(model)
    for k in (0, 1, 3, 4, 30):  # 30 steps: more than the 8 powers stacked at first
        np.testing.assert_allclose(iterate(z, YS0, k), expected[: k + 1], rtol=0, atol=1e-13)
    unconstrained = gradient_steps_matrix(model, 3) @ np.concatenate([z, YS0 - section6.objective.yhat])
    np.testing.assert_allclose(unconstrained[1:], -1.554 * np.cumsum(0.972 ** np.arange(3)), rtol=1e-14)
    np.testing.assert_allclose(unconstrained, expected[:4, 0], rtol=0, atol=1e-14)


@pytest.mark.parametrize("kind", ["box", "ball", "polytope"])
def test_gradient_iterator_with_and_without_projection(make_random_problem, kind):
    problem = make_random_problem(7, kind)
    model, input_set, objective = HybridFO.from_problem(problem), problem.input_set, problem.objective
    iterate, rng = gradient_iterator(model), np.random.default_rng(3)
    m, p = problem.plant.m, problem.plant.p
    z = 0.5 * (input_set.project(0.3 * rng.normal(size=m)) + input_set.project(0.3 * rng.normal(size=m)))
    # y_s making z a fixed point of G1 (zero gradient), then moved: by little the iterates stay in U
    # (one batched product), by much they reach the boundary (one projection per step).
    fixed = objective.yhat + np.linalg.lstsq(model.H_gradient.T @ objective.Qy, -objective.Qu @ z, rcond=None)[0]
    for scale, inside in ((1e-4, True), (30.0, False)):
        ys = fixed + scale * rng.normal(size=p)
        unconstrained = (gradient_steps_matrix(model, 6) @ np.concatenate([z, ys - objective.yhat])).reshape(7, m)
        assert input_set.contains_all(unconstrained[1:]) is inside
        np.testing.assert_allclose(iterate(z, ys, 6), g1_iterates(model, z, ys, 6), rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", ["box", "ball", "polytope"])
def test_contains_all_is_exact_membership_of_every_row(make_random_problem, kind):
    # The exact test that lets the batched G1 steps skip the projection (kernels.gradient_iterator).
    input_set = make_random_problem(8, kind).input_set
    rng = np.random.default_rng(4)
    m = input_set.dim
    assert input_set.contains_all(np.zeros((0, m)))
    for rows in (1, 5, 100):  # 100 rows: past the size where Box compares Python floats
        points = 1.5 * rng.normal(size=(rows, m))
        projected = np.array([input_set.project(point) for point in points])
        for stack in (points, projected, projected[: rows // 2 + 1]):
            assert input_set.contains_all(stack) == all(input_set.contains(point, tol=0.0) for point in stack)
    inside = [input_set.contains(point, tol=0.0) for point in points]
    assert not all(inside) and any(inside) and input_set.contains_all(points[inside])  # both answers occur


@pytest.mark.parametrize(
    ("sampling", "expected"),
    [
        ("pre_jump", np.full(4, 1.2)),  # H u + d with the old u = 1
        ("post_jump", np.full(4, 2.2)),  # H z + d with the new u = z = 2
        ("measured", X0 + 0.2),  # Psi x + d
    ],
)
def test_g2_sampling(section6, sampling, expected):
    model = HybridFO.from_problem(section6, sampling=sampling)
    after = model.g2(state(tau_c=0.0), 0.17)
    np.testing.assert_allclose(after.ys, expected, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(after.u, [2.0])
    np.testing.assert_array_equal(after.z, [2.0])
    np.testing.assert_array_equal(after.x, X0)
    assert (after.tau_c, after.tau_g) == (0.17, 0.02)
    with pytest.raises(ProblemError, match=r"reset: tau_c = 0.21 outside \[0.15, 0.2\]"):
        model.g2(state(tau_c=0.0), 0.21)


def test_perturbed_g1_and_g2(section6):
    problem = section6.replace(perturbation=Perturbation(H_hat=[[1.0], [0.0], [0.0], [2.0]], theta_comp=0.01))
    model = HybridFO.from_problem(problem, perturbed=True)
    nominal = HybridFO.from_problem(problem)
    before = state(tau_g=0.0, tau_c=0.0)
    np.testing.assert_array_equal(model.g1(before).z, nominal.g1(before).z)
    assert model.g1(before).tau_g == pytest.approx(0.06)
    np.testing.assert_allclose(model.g2(before, 0.15).ys, [2.2, 1.2, 1.2, 3.2], atol=1e-14)  # (H + H_hat) u + d


def test_jump_kinds(section6):
    model = HybridFO.from_problem(section6)
    assert model.jump_kinds(state(tau_g=0.0)) == ("G1",)
    assert model.jump_kinds(state(tau_c=0.0)) == ("G2",)
    assert model.jump_kinds(state(tau_c=0.0, tau_g=0.0)) == ("G1", "G2")
    assert model.jump_kinds(state(tau_c=0.0, tau_g=0.0), Case3Order.G2_FIRST) == ("G2", "G1")
    assert model.jump_kinds(state()) == ()


def test_state_vector_order():
    vector = state().as_vector()
    np.testing.assert_array_equal(vector, np.concatenate([X0, [1.0], YS0, [2.0], [0.1, 0.02]]))


def test_bad_sampling_and_missing_perturbation(section6):
    with pytest.raises(ProblemError, match="sampling: expected one of pre_jump, post_jump, measured, found 'sensor'"):
        HybridFO.from_problem(section6, sampling="sensor")
    with pytest.raises(ProblemError, match=r"perturbed: the problem has no \[perturbation\] section"):
        HybridFO.from_problem(section6, perturbed=True)


# -- reset policies -------------------------------------------------------------------------------


def first(stream: Iterator[float], count: int) -> list[float]:
    """The first ``count`` values of a reset stream."""
    return list(itertools.islice(stream, count))


def test_reset_policies():
    assert first(reset_policy("min").chooser(0.1, 0.3), 3) == [0.1] * 3
    assert first(reset_policy("max").chooser(0.1, 0.3), 3) == [0.3] * 3
    assert first(reset_policy("mid").chooser(0.1, 0.3), 2) == pytest.approx([0.2, 0.2])
    generator = np.random.default_rng(42)
    expected = [generator.uniform(0.1, 0.3) for _ in range(5)]
    assert first(reset_policy("random", seed=42).chooser(0.1, 0.3), 5) == expected
    assert first(reset_policy("random", seed=42).chooser(0.1, 0.3), 5) == expected  # a fresh stream
    assert first(reset_policy("0.1, 0.25").chooser(0.1, 0.3), 5) == [0.1, 0.25, 0.1, 0.25, 0.1]
    assert first(reset_policy([0.3, 0.2, 0.1]).chooser(0.1, 0.3), 4) == [0.3, 0.2, 0.1, 0.3]
    policy = ResetPolicy("sequence", values=[0.2])
    assert reset_policy(policy) is policy
    assert repr(policy) == "sequence[0.2]" and repr(reset_policy("mid")) == "mid"


def test_reset_policy_errors():
    with pytest.raises(
        ProblemError, match="reset: expected one of min, max, mid, random or a list of numbers, found 'soon'"
    ):
        reset_policy("soon")
    with pytest.raises(ProblemError, match="reset: an explicit sequence needs at least one value"):
        ResetPolicy("sequence")
    with pytest.raises(ProblemError, match=r"reset: sequence value 0.4 lies outside the reset interval \[0.1, 0.3\]"):
        reset_policy([0.2, 0.4]).chooser(0.1, 0.3)


def test_semantics_parse_once_with_one_set_of_defaults():
    assert DEFAULT_SEMANTICS == Semantics() == parse_semantics()
    assert DEFAULT_SEMANTICS.to_dict() == {"sampling": "pre_jump", "case3": "g1_first", "reset": "mid", "seed": 0}
    chosen = parse_semantics(sampling="measured", case3="g2_first", reset="0.2,0.3", seed=4)
    assert chosen.sampling is Sampling.MEASURED and chosen.case3 is Case3Order.G2_FIRST and not chosen.g1_first
    assert chosen.reset == ResetPolicy("sequence", 4, (0.2, 0.3)) and chosen.reset.spec == "0.2,0.3"
    assert parse_semantics(chosen) is chosen  # nothing replaced
    reseeded = parse_semantics(chosen, seed=9)
    assert reseeded.reset.seed == reseeded.seed == 9 and reseeded.reset.values == (0.2, 0.3)
    assert parse_semantics(reset=ResetPolicy("random", 7)).seed == 7  # a policy keeps its own seed
    stream = parse_semantics(reset="random", seed=42).reset.chooser(0.1, 0.3)
    generator = np.random.default_rng(42)
    assert first(stream, 3) == [generator.uniform(0.1, 0.3) for _ in range(3)]
    with pytest.raises(AttributeError):
        chosen.sampling = Sampling.PRE_JUMP  # frozen


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"sampling": "bad"}, "sampling: expected one of pre_jump, post_jump, measured, found 'bad'"),
        ({"case3": "bad"}, "case3: expected one of g1_first, g2_first, found 'bad'"),
        ({"reset": "soon"}, "reset: expected one of min, max, mid, random or a list of numbers"),
        ({"reset": ["a"]}, "reset: expected a policy name or a list of numbers"),
        ({"seed": -1}, "seed: expected a non-negative integer, found -1"),
        ({"seed": 1.5}, "seed: expected a non-negative integer, found 1.5"),
    ],
)
def test_semantics_errors_name_the_field(changes, message):
    with pytest.raises(ProblemError, match=message):
        parse_semantics(**changes)
    with pytest.raises(ProblemError, match=message):
        Semantics(**changes)


def test_every_entry_point_parses_its_semantics_once(section6):
    # Bad values raise the one parser's ProblemError naming the argument, not a bare ValueError.
    from hfo_analysis import (
        ReportOptions,
        SweepOptions,
        check_hypotheses,
        closed_loop_verdict,
        robustness_margin,
        simulate,
        worst_case,
    )
    from hfo_analysis.convergence import iteration_counts

    sampling, case3 = "sampling: expected one of pre_jump", "case3: expected one of g1_first, g2_first"
    calls = [
        (lambda: worst_case(section6, 0.1, 0.1, 0.1, sampling="bad"), sampling),
        (lambda: closed_loop_verdict(section6, case3="bad"), case3),
        (lambda: check_hypotheses(section6, sampling="bad"), sampling),
        (lambda: simulate(section6, 1.0, reset="soon"), "reset: expected one of min, max, mid, random"),
        (lambda: robustness_margin(section6, 1.0, 0.1, case3="bad"), case3),
        (lambda: HybridFO.from_problem(section6, sampling="bad"), sampling),
        (lambda: iteration_counts(HybridFO.from_problem(section6), "bad"), case3),
        (lambda: SweepOptions(seed=-2), "seed: expected a non-negative integer"),
        (lambda: ReportOptions(reset="median"), "reset: expected one of"),
    ]
    for call, message in calls:
        with pytest.raises(ProblemError, match=message):
            call()
    # a Semantics given whole wins over the keyword defaults; a keyword given replaces its field
    chosen = Semantics(sampling="post_jump", reset="min")
    arc = simulate(section6, 1.0, semantics=chosen)
    np.testing.assert_array_equal(arc.x, simulate(section6, 1.0, sampling="post_jump", reset="min").x)
    assert closed_loop_verdict(section6, semantics=chosen).sampling is Sampling.POST_JUMP
    assert check_hypotheses(section6, ids=["hurwitz"], semantics=chosen).sampling is Sampling.POST_JUMP
    assert closed_loop_verdict(section6, "measured", semantics=chosen).sampling is Sampling.MEASURED
