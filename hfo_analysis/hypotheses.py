"""Every hypothesis of the paper's results as a named check with a value and an explanation.

Each :class:`Check` has an ``id``, ``holds`` (True, False, or None for "could not decide"), a
``value`` and a ``detail`` sentence. :func:`check_hypotheses` runs them all and never stops at a
failing one: a check whose data cannot be computed (e.g. H for a singular A) reports ``None`` and
says why. The statement of each id, in plain text and LaTeX, is defined once in :data:`STATEMENTS`;
the table below says where in the paper each comes from.

========================== ==========================================================================
id                         hypothesis
========================== ==========================================================================
``hurwitz``                Assumption 1: A is Hurwitz
``rho_semisimple``         a finite M with ||e^{At}|| <= M e^{-rho t} exists for rho of rho's definition (Theorem 1
                           as stated; the toolkit applies it at rho' < rho when not, so it is informative only)
``timescale``              Assumption 2: ell tau_comp <= tau_min for some ell >= 1
``stepsize``               gamma in (0, 2/(mu_u + L)) (Lemma 3, Theorems 1 and 2)
``q_unit_interval``        q = 1 - 2 gamma mu_u + gamma^2 L^2 in (0, 1) (Lemma 3)
``qu_spd``, ``qy_spd``     Qu, Qy symmetric positive definite (the quadratic objective of Section III)
``input_set``              U non-empty, compact, convex
``initial_conditions``     Theorem 1's initial conditions: tau_c in [tau_min, tau_max], tau_g = tau_comp, z = u
``well_posed``             Definition 1 / Lemma 1 and Proposition 1 (closed sets, compact reset interval)
``controllable``           (A, B) controllable by the PBH test, needed by Remark 5 (pre-feedback design)
``closed_loop_convergence``every solution converges (:mod:`~hfo_analysis.convergence`)
``theorem1_inequality``    Theorem 1's inequality as stated is not contradicted at t = 0 (it is false otherwise)
``perturbed_hurwitz``      Assumption 1 for A + A_hat (only with a ``[perturbation]``)
``perturbed_closed_loop_convergence`` the verdict for H_FO^iota (only with a ``[perturbation]``)
========================== ==========================================================================
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .constants import (
    HFOConstants,
    compute_constants,
    step_size_analysis,
    theorem1_constant,
    timescale_ell,
)
from .convergence import Verdict, closed_loop_verdict
from .errors import HFOError, ProblemError
from .lti import format_eigenvalue, is_hurwitz, pbh_controllability
from .model import Case3Order, Sampling, Semantics, parse_semantics
from .problem import FOProblem
from .serialise import NOT_IN_JSON, to_json

__all__ = [
    "THEOREM1_HYPOTHESES",
    "NOMINAL_CHECKS",
    "PERTURBED_CHECKS",
    "STATEMENTS",
    "Statement",
    "Check",
    "CheckReport",
    "check_hypotheses",
    "spectral_abscissa_check",
]


@dataclass(frozen=True)
class Check:
    """One hypothesis: whether it holds, the number it rests on, and one explanatory sentence."""

    id: str
    holds: bool | None
    value: Any
    detail: str
    # verdict checks, an uncomputed or inapplicable one: what its holds means (its JSON is value.status)
    status: Verdict | None = field(default=None, metadata=NOT_IN_JSON)

    def to_dict(self) -> dict[str, Any]:
        return to_json(self)


@dataclass(frozen=True)
class CheckReport:
    """All checks of one problem under one sampling semantics."""

    __json_attributes__ = ("checks", "all_hold", "not_holding", "sampling", "case3")

    checks: tuple[Check, ...]
    sampling: Sampling
    case3: Case3Order

    @property
    def all_hold(self) -> bool:
        """True only if every check holds (None counts as not holding)."""
        return all(check.holds is True for check in self.checks)

    @property
    def not_holding(self) -> list[str]:
        """The ids of the checks that do not hold (false or undecided), the not-applicable ones left out."""
        return [
            check.id for check in self.checks if check.holds is not True and check.status is not Verdict.NOT_APPLICABLE
        ]

    def __getitem__(self, check_id: str) -> Check:
        for check in self.checks:
            if check.id == check_id:
                return check
        raise KeyError(check_id)

    def to_dict(self) -> dict[str, Any]:
        return to_json(self)


def spectral_abscissa_check(A: NDArray[np.float64], check_id: str, name: str) -> Check:
    """Assumption 1 for the matrix ``A``: every eigenvalue has a negative real part.

    The decision is :func:`~hfo_analysis.lti.is_hurwitz` (its tolerance relative to ||A||).
    """
    test = is_hurwitz(A, name=name)
    if test.holds:
        detail = f"{name} is Hurwitz: every eigenvalue has real part <= {test.abscissa:.6g} (Assumption 1 holds)"
        return Check(check_id, True, test.abscissa, detail)
    detail = (
        f"{name} is not Hurwitz: {test.reason}, so the "
        "plant has no steady state and Assumption 1 fails (stabilise it first, Remark 1)"
    )
    return Check(check_id, False, test.abscissa, detail)


def _undecided(check_id: str, error: HFOError) -> Check:
    return Check(check_id, None, None, f"could not decide: {error}", Verdict.NOT_COMPUTED)


class _Checker:
    """Computes the shared quantities lazily so that one failure does not block the others."""

    def __init__(
        self, problem: FOProblem, sampling: Sampling, case3: Case3Order, constants: HFOConstants | None
    ) -> None:
        self.problem, self.sampling, self.case3 = problem, sampling, case3
        if constants is not None:
            self.constants = constants  # the cached_property below is then never computed

    @cached_property
    def constants(self) -> HFOConstants:
        return compute_constants(self.problem)

    @cached_property
    def steps(self):
        objective = self.problem.objective
        return step_size_analysis(objective.Qu, objective.Qy, self.problem.H, self.problem.algorithm.gamma)

    def hurwitz(self) -> Check:
        return spectral_abscissa_check(self.problem.plant.A, "hurwitz", "A")

    def rho_semisimple(self) -> Check:
        c = self.constants
        value = {"rho": c.rho, "rho_used": c.rho_used, "M": c.M, "M_certified": c.bound.certified}
        if not c.spectrum.defective:
            detail = (
                f"the slowest eigenvalues (real part {-c.rho:.6g}) are semisimple: ||e^(At)|| <= M e^(-rho' t) "
                f"with M = {c.M:.6g} at rho' = {c.rho_used:.6g}"
            )
            return Check("rho_semisimple", True, value, detail)
        detail = (
            f"the slowest eigenvalue(s) (real part {-c.rho:.6g}, algebraic multiplicity "
            f"{c.spectrum.algebraic_multiplicity}, geometric {c.spectrum.geometric_multiplicity}) are defective: "
            f"no finite M gives ||e^(At)|| <= M e^(-rho t) with rho = {c.rho:.6g} as Theorem 1 assumes; the toolkit "
            f"applies the theorem (whose proof needs only such a bound) at rho' = {c.rho_used:.6g} with M = {c.M:.6g}"
        )
        return Check("rho_semisimple", False, value, detail)

    def timescale(self) -> Check:
        timing = self.problem.timing
        ell = timescale_ell(timing)
        if ell >= 1:
            detail = (
                f"ell = {ell}: {ell} x tau_comp = {ell * timing.tau_comp:.6g} <= tau_min = {timing.tau_min:.6g}, "
                f"so at least {ell} gradient steps are computed per input (Assumption 2 holds)"
            )
            return Check("timescale", True, ell, detail)
        detail = (
            f"tau_comp = {timing.tau_comp:.6g} > tau_min = {timing.tau_min:.6g}: an input may be applied before "
            "any gradient step is finished (Assumption 2 fails)"
        )
        return Check("timescale", False, ell, detail)

    def stepsize(self) -> Check:
        s = self.steps
        value = {"gamma": s.gamma, "upper": s.gamma_max_paper}
        if s.gamma_in_paper_interval:
            detail = (
                f"gamma = {s.gamma:.6g} lies in the paper's interval (0, 2/(mu_u + L)) = (0, {s.gamma_max_paper:.6g})"
            )
            if not s.q_in_unit_interval:
                detail += (
                    f", but that interval does not give q < 1 (that needs gamma < 2 mu_u/L^2 = {s.gamma_max_q:.6g})"
                )
            return Check("stepsize", True, value, detail)
        detail = (
            f"gamma = {s.gamma:.6g} is outside the paper's interval (0, 2/(mu_u + L)) = (0, {s.gamma_max_paper:.6g})"
        )
        return Check("stepsize", False, value, detail)

    def q_unit_interval(self) -> Check:
        s = self.steps
        if s.q_in_unit_interval:
            detail = (
                f"q = {s.q:.6g} (1 - q = {s.one_minus_q:.3g}) lies in (0, 1): Lemma 3 contracts by sqrt(q) = "
                f"{s.sqrt_q:.6g} per gradient step"
            )
            return Check("q_unit_interval", True, s.q, detail)
        detail = (
            f"q = 1 - 2 gamma mu_u + gamma^2 L^2 = {s.q:.6g} is not in (0, 1), so Lemma 3 and Theorems 1-2 do "
            f"not apply (q < 1 iff gamma < 2 mu_u / L^2 = {s.gamma_max_q:.6g}); the sound factor "
            f"||I - gamma Qu|| = {s.contraction:.6g} is what the held-output iteration actually contracts by"
        )
        return Check("q_unit_interval", False, s.q, detail)

    def _spd(self, check_id: str, name: str, matrix: NDArray[np.float64]) -> Check:
        symmetric = bool(np.allclose(matrix, matrix.T, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(matrix)))))
        smallest = float(np.linalg.eigvalsh((matrix + matrix.T) / 2)[0])
        holds = symmetric and smallest > 0
        detail = f"{name} is {'' if holds else 'not '}symmetric positive definite (smallest eigenvalue {smallest:.6g})"
        return Check(check_id, holds, smallest, detail)

    def qu_spd(self) -> Check:
        return self._spd("qu_spd", "Qu", self.problem.objective.Qu)

    def qy_spd(self) -> Check:
        return self._spd("qy_spd", "Qy", self.problem.objective.Qy)

    def input_set(self) -> Check:
        input_set = self.problem.input_set
        diameter = input_set.diameter()
        detail = (
            f"U is a non-empty, compact, convex {input_set.kind} in R^{input_set.dim} with diameter "
            f"d_U = {diameter.value:.6g} ({diameter.method})"
        )
        return Check(
            "input_set", True, {"kind": input_set.kind, "d_U": diameter.value, "exact": diameter.exact}, detail
        )

    def initial_conditions(self) -> Check:
        state, timing = self.problem.initial_state(), self.problem.timing
        tol = 1e-9 * timing.tau_comp
        problems = []
        if not timing.tau_min - tol <= state["tau_c"] <= timing.tau_max + tol:
            problems.append(f"tau_c(0,0) = {state['tau_c']:.6g} is not in [tau_min, tau_max]")
        if abs(state["tau_g"] - timing.tau_comp) > tol:
            problems.append(f"tau_g(0,0) = {state['tau_g']:.6g} differs from tau_comp = {timing.tau_comp:.6g}")
        if not np.allclose(state["z"], state["u"], rtol=0, atol=1e-12):
            problems.append("z(0,0) differs from u(0,0)")
        value = {"tau_c": state["tau_c"], "tau_g": state["tau_g"]}
        if not problems:
            detail = (
                "the initial state satisfies Theorem 1's initial conditions: tau_c in [tau_min, tau_max], "
                "tau_g = tau_comp, z = u"
            )
            return Check("initial_conditions", True, value, detail)
        detail = "Theorem 1's initial conditions fails (Theorem 1 needs it; Theorem 2 does not): " + "; ".join(problems)
        return Check("initial_conditions", False, value, detail)

    def well_posed(self) -> Check:
        timing = self.problem.timing
        holds = timing.tau_comp > 0 and 0 < timing.tau_min <= timing.tau_max
        detail = (
            "hybrid basic conditions (Definition 1, Lemma 1): C and D are closed, F is linear, G1 is continuous "
            "(Pi_U onto a closed convex U) and G2 resets tau_c to the compact interval "
            f"[{timing.tau_min:.6g}, {timing.tau_max:.6g}]; every maximal solution is complete and non-Zeno "
            "(Proposition 1) since every reset is positive"
        )
        return Check("well_posed", holds, {"tau_comp": timing.tau_comp, "tau_min": timing.tau_min}, detail)

    def controllable(self) -> Check:
        report = pbh_controllability(self.problem.plant.A, self.problem.plant.B)
        if report.controllable:
            weakest = report.modes[0]
            detail = (
                f"(A, B) is controllable (PBH test): every mode can be moved by pre-feedback (Remark 5); the "
                f"smallest margin is sigma_min[A - lambda I, B] = {weakest.singular_value:.3g} (relative "
                f"{weakest.relative:.3g}) at lambda = {format_eigenvalue(weakest.eigenvalue)}"
            )
            return Check("controllable", True, report.to_dict(), detail)
        stable = "stable, so (A, B) is stabilisable" if report.stabilisable else "NOT all stable: not stabilisable"
        detail = (
            f"(A, B) is not controllable (PBH test, relative tolerance {report.tolerance:g}): "
            f"{len(report.nearly_uncontrollable)} nearly uncontrollable mode(s) {report.describe()}; they are "
            f"{stable}, and pre-feedback cannot move them (Remark 5's pole placement is limited to the others)"
        )
        return Check("controllable", False, report.to_dict(), detail)

    def _verdict(self, check_id: str, perturbed: bool) -> Check:
        verdict = closed_loop_verdict(self.problem, self.sampling, self.case3, perturbed=perturbed)
        detail = f"{self.sampling.value}: {verdict.detail}"
        return Check(check_id, verdict.holds, verdict.to_dict(), detail, verdict.status)

    def closed_loop_convergence(self) -> Check:
        hurwitz = self.hurwitz()
        if not hurwitz.holds:
            return Check("closed_loop_convergence", False, None, "x does not converge: " + hurwitz.detail)
        return self._verdict("closed_loop_convergence", perturbed=False)

    def theorem1_inequality(self) -> Check:
        c = self.constants
        constant = theorem1_constant(c)
        value = {"constant_term": constant, "M": c.M, "rho_used": c.rho_used, "applies": c.theorem1_applies}
        if not c.theorem1_applies:
            detail = "Theorem 1's hypotheses fail, so its inequality is not claimed for this problem"
            return Check("theorem1_inequality", None, value, detail, Verdict.NOT_APPLICABLE)
        if constant >= 0:
            detail = (
                f"the constant term of Theorem 1's inequality at t = 0 is {constant:.4g} >= 0, so it is not "
                "contradicted at t = 0; on [0, tau_min) it still rests on a step its proof does not support, and the "
                "toolkit uses the corrected inequality (theorem1_bound(corrected=True))"
            )
            return Check("theorem1_inequality", True, value, detail)
        threshold = "every" if c.M <= 1 else f"||phi(0, 0)||_A < {-constant / (c.M - 1):.4g}, e.g. every"
        detail = (
            "Theorem 1's inequality is false for this problem: its constant term at t = 0, "
            "M^2 K (2 - e^(-rho tau_max) + q^(ell/2)) - M K (1 + q^(ell/2) e^(rho tau_min)) with K = ||B|| d_U/rho, "
            f"is {constant:.4g} < 0 (M = {c.M:.6g}, rho' = {c.rho_used:.6g}), so at t = 0 it promises "
            f"||phi(0, 0)||_A <= M ||phi(0, 0)||_A {constant:+.4g}, below ||phi(0, 0)||_A for {threshold} start "
            "in A; the proof bounds the settling term by q^(ell/2) [1 - e^(rho tau_min) e^(-rho t)] < 0 for "
            "t < tau_min and drops a max(0, .): the corrected inequality replaces e^(rho (tau_min - t)) by "
            "min(1, e^(rho (tau_min - t))) inside max(0, .) (theorem1_bound(corrected=True))"
        )
        return Check("theorem1_inequality", False, value, detail)

    def perturbed_hurwitz(self) -> Check:
        A_hat, _, _ = self.problem.perturbation_matrices()
        return spectral_abscissa_check(self.problem.plant.A + A_hat, "perturbed_hurwitz", "A + A_hat")

    def perturbed_closed_loop_convergence(self) -> Check:
        hurwitz = self.perturbed_hurwitz()
        if not hurwitz.holds:
            return Check("perturbed_closed_loop_convergence", False, None, "x does not converge: " + hurwitz.detail)
        return self._verdict("perturbed_closed_loop_convergence", perturbed=True)


#: Ids of the hypotheses of Theorem 1 as the toolkit applies it (Assumptions 1 and 2, Lemma 3, the quadratic
#: objective, its initial conditions). Not ``rho_semisimple``: the theorem's proof uses only a bound
#: ||e^{At}|| <= M e^{-rho t}, so it holds at the rate rho' < rho the toolkit certifies M for (DESIGN.md's first
#: pitfall); the check still reports where the paper's rho itself has no finite M. One rule with
#: ``HFOConstants.theorem1_applies``.
THEOREM1_HYPOTHESES = (
    "hurwitz",
    "timescale",
    "stepsize",
    "q_unit_interval",
    "qu_spd",
    "qy_spd",
    "input_set",
    "initial_conditions",
    "well_posed",
)


@dataclass(frozen=True)
class Statement:
    """How a hypothesis reads: in plain text (the summary, the CLI) and in LaTeX (the report's tables)."""

    text: str
    latex: str


#: The statement of every check id, the one definition the summary and the report's tables read.
STATEMENTS = {
    "hurwitz": Statement("A Hurwitz (Assumption 1)", r"$A$ Hurwitz (Ass.~1)"),
    "rho_semisimple": Statement(
        "a finite M with ||e^(At)|| <= M e^(-rho t)", r"finite $M$ with $\|e^{At}\| \le M e^{-\rho t}$"
    ),
    "timescale": Statement(
        "ell tau_g,comp <= tau_c,min with ell >= 1 (Assumption 2)",
        r"$\ell\,\tau_{g,\mathrm{comp}} \le \tau_{c,\min}$, $\ell \ge 1$ (Ass.~2)",
    ),
    "stepsize": Statement("gamma in (0, 2/(mu_u + L))", r"$\gamma \in (0, 2/(\lambda_{\min}(Q_u) + L))$"),
    "q_unit_interval": Statement("q in (0, 1) (Lemma 3)", r"$q \in (0, 1)$ (Lemma 3)"),
    "qu_spd": Statement("Qu positive definite", r"$Q_u \succ 0$"),
    "qy_spd": Statement("Qy positive definite", r"$Q_y \succ 0$"),
    "input_set": Statement("U non-empty, compact, convex", r"$\mathcal U$ non-empty, compact, convex"),
    "initial_conditions": Statement(
        "Theorem 1's initial conditions",
        r"initial conditions: $\tau_c \in [\tau_{c,\min}, \tau_{c,\max}]$, "
        r"$\tau_g = \tau_{g,\mathrm{comp}}$, $z = u$",
    ),
    "well_posed": Statement("the hybrid basic conditions (Lemma 1)", "hybrid basic conditions (Def.~1, Lemma 1)"),
    "controllable": Statement("(A, B) controllable (pre-feedback)", r"$(A, B)$ controllable (pre-feedback)"),
    "closed_loop_convergence": Statement(
        "every solution converges (sharp analysis)", "every solution converges (sharp analysis)"
    ),
    "theorem1_inequality": Statement(
        "Theorem 1's inequality not contradicted at t = 0", r"Theorem~1's inequality not contradicted at $t = 0$"
    ),
    "perturbed_hurwitz": Statement(
        "A + A_hat Hurwitz (Assumption 1 for H_FO^iota)", r"$A + \hat A$ Hurwitz (Ass.~1 for $\mathcal H_{FO}^{\iota}$)"
    ),
    "perturbed_closed_loop_convergence": Statement(
        "every solution of H_FO^iota converges", r"every solution of $\mathcal H_{FO}^{\iota}$ converges"
    ),
}
#: Ids of every check of a problem, in the order :func:`check_hypotheses` runs them.
NOMINAL_CHECKS = (
    "hurwitz",
    "rho_semisimple",
    *THEOREM1_HYPOTHESES[1:],
    "controllable",
    "closed_loop_convergence",
    "theorem1_inequality",
)
#: Ids of the checks of H_FO^iota, run when the problem has a ``[perturbation]``.
PERTURBED_CHECKS = ("perturbed_hurwitz", "perturbed_closed_loop_convergence")


def _run(check_id: str, method: Callable[[], Check]) -> Check:
    try:
        return method()
    except HFOError as error:
        return _undecided(check_id, error)


def check_hypotheses(
    problem: FOProblem,
    sampling: Sampling | str | None = None,
    case3: Case3Order | str | None = None,
    *,
    constants: HFOConstants | None = None,
    ids: Sequence[str] | None = None,
    semantics: Semantics | None = None,
) -> CheckReport:
    """Run every check (module table) for ``problem`` under the given sampling semantics.

    ``constants``, when given, must be :func:`~hfo_analysis.constants.compute_constants` of
    ``problem`` (they do not depend on the sampling or on a ``[perturbation]``): callers that check
    several semantics or perturbations of one problem compute them once. Otherwise they are computed
    here, and a failure to compute them makes the checks that need them undecided. ``ids``, when
    given, selects the checks to run (e.g. :data:`THEOREM1_HYPOTHESES`), in the module table's order.

    Examples
    --------
    >>> from hfo_analysis import load_problem
    >>> report = check_hypotheses(load_problem("problems/paper_section6.toml"), sampling="post_jump")
    >>> report["q_unit_interval"].holds, report["closed_loop_convergence"].holds
    (False, True)
    """
    semantics = parse_semantics(semantics, sampling=sampling, case3=case3)
    sampling, case3 = semantics.sampling, semantics.case3
    checker = _Checker(problem, sampling, case3, constants)
    available = NOMINAL_CHECKS + (PERTURBED_CHECKS if problem.perturbation is not None else ())
    unknown = set(ids or ()) - set(available)
    if unknown:
        raise ProblemError(f"check: unknown check id(s) {', '.join(sorted(unknown))}")
    chosen = available if ids is None else tuple(check_id for check_id in available if check_id in ids)
    return CheckReport(tuple(_run(check_id, getattr(checker, check_id)) for check_id in chosen), sampling, case3)
