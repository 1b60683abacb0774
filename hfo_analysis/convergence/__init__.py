"""The sharp closed-loop verdict: does every solution of H_FO converge to the optimum?

Theorem 1 bounds ||x - x_tilde|| by a radius r that never falls below M ||B|| d_U / rho and says
nothing about whether the loop actually converges. This package decides it from the structure of
H_FO itself. Between two input changes (Case (ii) jumps) y_s is held, so the k inner iterations
of G1 are an affine map of z (projection aside); over one input period the composition is a
linear recursion in the inputs:

* ``post_jump`` (y_s = H u_p + d): order one, e_{p+1} = T_k e_p;
* ``pre_jump`` (y_s = H u_{p-1} + d, G2 as written in the paper): order two, on (e_p, e_{p-1});
* ``measured`` (y_s = Psi x + d): the plant state enters, on (x_p, e_p), and the map also
  depends on the period length r.

The admissible numbers k of inner iterations per period (:mod:`.timing`) follow from tau_comp,
the reset interval [tau_min, tau_max] (both scaled by the timer rates under perturbation), the
free-running compute timer and the Case (iii) order.

The verdict brackets the worst asymptotic rate per input period over all solutions,
``rate_lower <= rate <= rate_upper``:

* ``rate_lower``: the slowest admissible periodic pattern of counts found (:mod:`.patterns`,
  branch and bound over count sequences), from the linearisation at the fixed point
  (:mod:`.linear`), which is exact near it;
* ``rate_upper``: a certified global contraction ||x_{p+1}||_P <= c ||x_p||_P for every period
  and every count (:mod:`.incremental`: incremental quadratic certificates with the projection
  as a linear difference inclusion (box) or through its firm nonexpansiveness (any U), verified
  exactly in rationals; for one input and an interval U also the exact piecewise-linear period
  maps of :mod:`.scalar`); ``measured`` sampling over the whole interval of period lengths
  (:mod:`.measured`).

:class:`Verdict` DIVERGES when rate_lower > 1 (a divergent admissible periodic solution: the
optimum is unstable for it), CONVERGES when the certified rate_upper < 1, UNDECIDED otherwise with
both numbers; its ``holds`` (true / false / null) is the JSON value of the check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..budget import check_verdict
from ..certify import float_up
from ..model import Case3Order, HybridFO, Sampling, Semantics, parse_semantics
from ..problem import FOProblem
from ..serialise import to_json
from ..sets import InputSet
from .incremental import IncrementalCertificate, incremental_certificate
from .linear import (
    Linearization,
    LyapunovCertificate,
    linearize,
    local_common_lyapunov,
    period_map,
    spectral_radius,
)
from .measured import cells_not_attempted, measured_certificate
from .patterns import PatternWitness, slowest_pattern
from .scalar import global_scalar_contraction
from .status import Verdict
from .timing import IterationCounts, PeriodicPattern, iteration_counts, periodic_pattern

__all__ = [
    "IterationCounts",
    "Linearization",
    "ConvergenceVerdict",
    "Verdict",
    "iteration_counts",
    "PeriodicPattern",
    "PatternWitness",
    "periodic_pattern",
    "linearize",
    "period_map",
    "closed_loop_verdict",
]


@dataclass(frozen=True, eq=False)
class ConvergenceVerdict:
    """Whether every solution of H_FO converges to the optimum, and why.

    Attributes
    ----------
    status
        CONVERGES (certified rate_upper < 1), DIVERGES (rate_lower > 1: a divergent admissible
        solution) or UNDECIDED (both numbers in ``detail``).
    detail
        One or two sentences a control engineer understands.
    counts
        Admissible inner-iteration counts.
    linearization
        Fixed point and step derivative.
    max_constant_radius
        Largest spectral radius of the linearised period map over the constant counts.
    rate_lower
        Spectral radius per period of the slowest admissible periodic pattern found (``witness``).
    rate_upper
        Certified global contraction per period (``global_contraction``), ``None`` without one.
    witness
        The slowest admissible periodic solution found (divergent when the status is DIVERGES).
    certificate
        The common quadratic Lyapunov function of the linearisation (local), when found.
    global_certificate
        The incremental certificate (:mod:`.incremental`), when found (possibly with c >= 1).
    global_contraction
        The certified global contraction per period: the smaller of the incremental certificate's
        c and, for one input and an interval U (post_jump), the exact worst ratio
        |F_k(u) - u*| / |u - u*| over U.
    """

    status: Verdict
    detail: str
    sampling: Sampling
    counts: IterationCounts
    linearization: Linearization
    max_constant_radius: float
    rate_lower: float | None = None
    rate_upper: float | None = None
    witness: PatternWitness | None = None
    certificate: LyapunovCertificate | None = None
    global_certificate: IncrementalCertificate | None = None
    global_contraction: float | None = None

    @property
    def holds(self) -> bool | None:
        """The status as the check's JSON value: true, false or null."""
        return self.status.holds

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``value`` of the ``closed_loop_convergence`` check)."""
        data = {
            "status": self.status,
            "sampling": self.sampling,
            "iteration_counts": self.counts.all,
            "constant_counts": self.counts.constant,
            "max_spectral_radius_constant_counts": self.max_constant_radius,
            "rate_lower": self.rate_lower,
            "rate_upper": self.rate_upper,
            "witness": None
            if self.witness is None
            else {
                "counts": self.witness.counts,
                "periods": self.witness.periods,
                "tau_g_at_input_change": self.witness.pattern.tau_g_at_change,
                "spectral_radius_per_period": self.witness.radius_per_period,
            },
            "lyapunov_contraction": None if self.certificate is None else self.certificate.contraction,
            "lyapunov_certified": None if self.certificate is None else self.certificate.certified,
            "global_contraction": self.global_contraction,
            "global_certificate": None
            if self.global_certificate is None
            else {
                "contraction": self.global_certificate.contraction,
                "certified": self.global_certificate.certified,
                "method": self.global_certificate.method,
            },
            "fixed_point_u": self.linearization.u,
            "linearization_scope": self.linearization.scope,
        }
        return to_json(data)


def _pattern_evaluator(model: HybridFO, lin: Linearization, maps: dict[int, NDArray[np.float64]]):
    """Spectral radius per period of a timed pattern (measured: the maps at the pattern's own periods)."""

    measured: dict[tuple[int, float], NDArray[np.float64]] = {}  # patterns repeat periods (bounds of the LP)

    def evaluate(timing: PeriodicPattern) -> float:
        if model.sampling is Sampling.MEASURED:
            for k, r in zip(timing.counts, timing.periods, strict=True):
                if (k, r) not in measured:
                    measured[k, r] = period_map(model, lin, k, r)
            factors = [measured[k, r] for k, r in zip(timing.counts, timing.periods, strict=True)]
        else:
            factors = [maps[k] for k in timing.counts]
        product = factors[0]
        for factor in factors[1:]:
            product = factor @ product
        return spectral_radius(product) ** (1.0 / len(factors))

    return evaluate


def _linear_analysis(
    model: HybridFO, lin: Linearization, counts: IterationCounts
) -> tuple[float, LyapunovCertificate | None, PatternWitness | None]:
    """(largest spectral radius of the constant-count period maps, the local common Lyapunov
    certificate (not under measured sampling), the slowest admissible count pattern found)."""
    maps = {
        k: period_map(model, lin, k, min(max(k * counts.tau_comp, counts.period_low), counts.period_high))
        for k in counts.all
    }
    constant_map = (  # the clamped period of ``maps`` differs from k tau_comp only under measured sampling
        (lambda k: period_map(model, lin, k, k * counts.tau_comp)) if model.sampling is Sampling.MEASURED else maps.get
    )
    max_constant = max(spectral_radius(constant_map(k)) for k in (counts.constant or counts.all))
    local = None if model.sampling is Sampling.MEASURED else local_common_lyapunov(model, lin, counts)
    witness = slowest_pattern(maps, counts, _pattern_evaluator(model, lin, maps), None if local is None else local.P)
    return max_constant, local, witness


def _global_rate(
    problem: FOProblem, model: HybridFO, counts: IterationCounts, lin: Linearization, rate_lower: float | None
) -> tuple[float | None, str | None, IncrementalCertificate | None]:
    """(rate_upper, how, the global certificate tried): the smallest certified global contraction per
    input period, from the global certificate or, for m = 1, the exact scalar period maps."""
    certificate_of = measured_certificate if model.sampling is Sampling.MEASURED else incremental_certificate
    global_certificate = certificate_of(model, counts, lin.u, rate_lower or 0.0)
    upper_candidates = []
    if global_certificate is not None and global_certificate.certified:
        upper_candidates.append((global_certificate.contraction, global_certificate.method))
    if problem.plant.m == 1:
        exact = global_scalar_contraction(model, counts)
        if exact is not None:
            upper_candidates.append(
                (float_up(exact), "exact piecewise-linear period maps of the interval U (rational arithmetic)")
            )
    rate_upper, method = min(upper_candidates, default=(None, None))
    return rate_upper, method, global_certificate


def closed_loop_verdict(
    problem: FOProblem,
    sampling: Sampling | str | None = None,
    case3: Case3Order | str | None = None,
    perturbed: bool = False,
    *,
    semantics: Semantics | None = None,
) -> ConvergenceVerdict:
    """Decide whether every solution of H_FO (or H_FO^iota) converges (see the package notes).

    Parameters
    ----------
    problem
        The problem; A must be Hurwitz and invertible.
    sampling, case3, perturbed, semantics
        The semantics, as in :func:`~hfo_analysis.simulate.simulate` (the reset policy plays no role).
    """
    semantics = parse_semantics(semantics, sampling=sampling, case3=case3)
    model = HybridFO.from_problem(problem, perturbed=perturbed, sampling=semantics.sampling)
    counts = iteration_counts(model, semantics.case3)
    check_verdict(problem, counts, perturbed)
    lin = linearize(problem, model)
    max_constant, local, witness = _linear_analysis(model, lin, counts)
    rate_lower = None if witness is None else witness.radius_per_period
    common = {
        "sampling": model.sampling,
        "counts": counts,
        "linearization": lin,
        "max_constant_radius": max_constant,
        "rate_lower": rate_lower,
        "witness": witness,
        "certificate": local,
    }
    if _is_single_point(problem.input_set):
        common |= {"rate_upper": 0.0, "global_contraction": 0.0}
        detail = (
            f"converges for every solution: U = {{u*}} with u* = {_fmt(lin.u)} is a single point, so every input "
            "is u* and x converges to x_tilde (A is Hurwitz)"
        )
        return ConvergenceVerdict(Verdict.CONVERGES, detail, **common)
    if witness is not None and witness.radius_per_period > 1 + 1e-9:
        detail = (
            f"diverges: an admissible solution, {witness.describe()} > 1, moves away from the optimum "
            f"u* = {_fmt(lin.u)}"
        )
        if lin.degenerate:
            detail += " (degenerate active set: the linearisation is one-sided)"
        return ConvergenceVerdict(Verdict.DIVERGES, detail, **common)
    counts_text = f"{counts.k_min}..{counts.k_max} inner iterations per input period"
    lower_text = "none admissible" if rate_lower is None else f"{rate_lower:.6g}"
    rate_upper, method, global_certificate = _global_rate(problem, model, counts, lin, rate_lower)
    common |= {"rate_upper": rate_upper, "global_certificate": global_certificate, "global_contraction": rate_upper}
    if rate_upper is not None and rate_upper < 1:
        detail = (
            f"converges for every solution: with {counts_text}, every input period contracts the distance of "
            f"{_PERIOD_STATE[model.sampling]} to the fixed point (u* = {_fmt(lin.u)}) by a factor of at most "
            f"{rate_upper:.6g} "
            f"for every sequence of counts ({method}); the slowest admissible periodic solution found contracts by "
            f"{lower_text} per period"
        )
        return ConvergenceVerdict(Verdict.CONVERGES, detail, **common)
    bracket = (
        f"worst rate per input period in [{lower_text}, {'unbounded' if rate_upper is None else f'{rate_upper:.6g}'}]"
    )
    if global_certificate is not None and not global_certificate.certified:
        bracket += f" (a numerical, unverified global certificate gives {global_certificate.contraction:.6g})"
    detail = f"undecided: {bracket}: no divergent admissible periodic solution found, no global certificate below 1"
    skipped = cells_not_attempted(model) if model.sampling is Sampling.MEASURED else None
    if skipped is not None:
        detail += f" ({skipped})"
    if local is not None and local.contraction < 1:
        status = "exactly verified" if local.certified else "numerical, not verified"
        detail += (
            f"; locally exponentially stable: a common quadratic Lyapunov function ({status}) contracts the "
            f"linearised loop by {local.contraction:.4g} per period for every sequence of {counts_text} ({lin.scope})"
        )
    return ConvergenceVerdict(Verdict.UNDECIDED, detail, **common)


def _is_single_point(input_set: InputSet) -> bool:
    """Whether U is one point (its diameter is exactly zero)."""
    diameter = input_set.diameter()
    return diameter.exact and diameter.value == 0.0


#: The period state whose distance to the fixed point a certificate contracts.
_PERIOD_STATE = {
    Sampling.POST_JUMP: "u_p",
    Sampling.PRE_JUMP: "(u_p, u_{p-1})",
    Sampling.MEASURED: "(x_p, u_p)",
}


def _fmt(values: NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in np.ravel(values)) + "]"
