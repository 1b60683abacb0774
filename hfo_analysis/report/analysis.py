"""The whole analysis of one problem, as data (``hfo report``; its words are in :mod:`.summary`).

:func:`analyse_problem` runs, on one problem file, everything the toolkit knows: the constants of
Theorems 1 and 2, every hypothesis with the sharp closed-loop verdict under each sampling semantics,
an exact simulation per semantics, the stability margins of A and, unless ``quick``, the best
pre-feedback design (Remark 5 of the paper). :mod:`hfo_analysis.report.summary` says in words
what holds, what fails and what that means for the loop; the LaTeX document is assembled in
:mod:`hfo_analysis.report.document`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..arc import HybridArc
from ..constants import HFOConstants, RateCurve, compute_constants, rate_curve
from ..errors import HFOError
from ..hypotheses import THEOREM1_HYPOTHESES, check_hypotheses
from ..model import Sampling
from ..problem import FOProblem
from ..semantics import DEFAULT_SEMANTICS, DEFAULT_T_END, Semantics, parse_semantics
from ..serialise import json_key, to_json
from ..simulate import simulate

__all__ = ["ReportOptions", "SimulationSummary", "ProblemAnalysis", "analyse_problem"]


@dataclass(frozen=True)
class ReportOptions:
    """What :func:`analyse_problem` computes.

    Attributes
    ----------
    t_end
        Final ordinary time of the simulations (default :data:`~hfo_analysis.semantics.DEFAULT_T_END`).
    reset
        The tau_c reset policy of the simulations (``min``, ``max``, ``mid``, ``random`` or values;
        default that of :data:`~hfo_analysis.semantics.DEFAULT_SEMANTICS`), validated on construction.
    samplings
        The sampling semantics analysed (the paper leaves the value of y_s at an input change open,
        so all three by default).
    eta
        Target radius of the pre-feedback design; ``None`` chooses r / 2.
    quick
        Skip the pre-feedback design and shorten the simulations (for CI and a first look).
    """

    t_end: float = DEFAULT_T_END
    reset: str = DEFAULT_SEMANTICS.reset.spec
    samplings: tuple[Sampling, ...] = (Sampling.PRE_JUMP, Sampling.POST_JUMP, Sampling.MEASURED)
    eta: float | None = None
    quick: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "reset", parse_semantics(reset=self.reset).reset.spec)
        samplings = tuple(parse_semantics(sampling=s).sampling for s in self.samplings)
        object.__setattr__(self, "samplings", samplings)

    def semantics(self, sampling: Sampling) -> Semantics:
        """The semantics of the analysis under ``sampling``."""
        return parse_semantics(sampling=sampling, reset=self.reset)


@dataclass(frozen=True, eq=False)
class SimulationSummary:
    """One exact simulation of H_FO (or H_FO^iota) and its error ||x - x_tilde||.

    ``late_window`` is the window of the asymptotic error, the problem's tau_max
    (:meth:`~hfo_analysis.arc.HybridArc.asymptotic_error`).
    """

    __json_attributes__ = (
        "sampling",
        "perturbed",
        "t_end",
        "jumps",
        "error_final",
        "asymptotic_error",
        "asymptotic_error_min",
        "late_window",
    )

    sampling: Sampling
    perturbed: bool
    arc: HybridArc
    x_opt: np.ndarray
    late_window: float = field(metadata=json_key("asymptotic_window"))

    @property
    def t_end(self) -> float:
        """The ordinary time the simulation reached."""
        return self.arc.t_final

    @property
    def jumps(self) -> int:
        """The number of jumps of the simulation."""
        return self.arc.jumps

    @property
    def error(self) -> np.ndarray:
        return self.arc.error(self.x_opt)

    @property
    def error_final(self) -> float:
        return float(self.error[-1])

    @property
    def late_range(self) -> tuple[float, float]:
        """min and max of ||x - x_tilde|| over the last ``late_window`` of ordinary time."""
        return self.arc.late_error(self.x_opt, self.late_window)

    @property
    def asymptotic_error(self) -> float:
        """The asymptotic error (max of :attr:`late_range`, infinite for a diverged arc)."""
        return self.arc.asymptotic_error(self.x_opt, self.late_window)

    @property
    def asymptotic_error_min(self) -> float:
        """The min of :attr:`late_range`."""
        return self.late_range[0]

    def to_dict(self) -> dict[str, Any]:
        return to_json(self)


@dataclass(frozen=True, eq=False)
class ProblemAnalysis:
    """Everything :func:`analyse_problem` found; ``to_dict`` is the ``hfo report --json`` payload."""

    problem: FOProblem
    options: ReportOptions
    constants: HFOConstants
    checks: dict[Sampling, dict[str, Any]]
    simulations: tuple[SimulationSummary, ...]
    margins: dict[str, Any]
    rate_curve: RateCurve
    design: Any = None
    design_error: str | None = None

    @property
    def main_sampling(self) -> Sampling:
        return self.options.samplings[0]

    def verdict(self, sampling: Sampling) -> dict[str, Any]:
        """The ``closed_loop_convergence`` check under ``sampling``."""
        return next(c for c in self.checks[sampling]["checks"] if c["id"] == "closed_loop_convergence")

    def failing_hypotheses(self) -> list[str]:
        """Ids of Theorem 1's hypotheses that do not hold (None counts as not holding)."""
        checks = self.checks[self.main_sampling]["checks"]
        return [c["id"] for c in checks if c["id"] in THEOREM1_HYPOTHESES and c["holds"] is not True]

    def to_dict(self) -> dict[str, Any]:
        # a view, not a field walk: the report names the problem, picks options and adds the summary prose
        from .summary import summary_lines

        data = {
            "problem": self.problem.name,
            "options": {
                "t_end": self.options.t_end,
                "reset": self.options.reset,
                "samplings": self.options.samplings,
                "eta": self.options.eta,
                "quick": self.options.quick,
            },
            "constants": self.constants.to_dict(),
            "checks": {s.value: report for s, report in self.checks.items()},
            "theorem1_failing": self.failing_hypotheses(),
            "simulations": [s.to_dict() for s in self.simulations],
            "margins": self.margins,
            "design": None if self.design is None else self.design.to_dict(),
            "design_error": self.design_error,
            "summary": summary_lines(self),
        }
        return to_json(data)


def _margins(problem: FOProblem) -> dict[str, Any]:
    """Complex stability radius of A and, with a [perturbation], the margin mu* along A_hat."""
    from ..lti import is_hurwitz
    from ..margins import complex_stability_radius, directional_margin

    A = problem.plant.A
    radius = complex_stability_radius(A)
    result: dict[str, Any] = {"complex_stability_radius": radius.value, "method": radius.method}
    perturbation = problem.perturbation
    if perturbation is not None and perturbation.A_hat is not None:
        A_hat = problem.perturbation_matrices()[0]
        direction = A_hat / perturbation.scale if perturbation.scale else None
        if direction is not None and np.any(direction):
            margin = directional_margin(A, direction, radius)
            result.update(
                mu_star=margin.mu_star,
                scale=perturbation.scale,
                mu_star_method=margin.method,
                mu_star_estimate=margin.estimate,
                perturbed_hurwitz=bool(is_hurwitz(A + A_hat).holds),
            )
    return result


def analyse_problem(
    problem: FOProblem, options: ReportOptions | None = None, progress: Callable[[str], None] | None = None
) -> ProblemAnalysis:
    """Constants, hypotheses, verdicts, simulations, margins and (unless quick) the design.

    Parameters
    ----------
    problem
        The problem (a ``[perturbation]`` adds a simulation of H_FO^iota and the margin mu*).
    options
        What to compute; defaults to :class:`ReportOptions`.
    progress
        Called with a short message as each stage starts (``hfo report`` shows it on a terminal).

    Returns
    -------
    ProblemAnalysis
        Every result, with the provenance each carries.
    """
    options = options or ReportOptions()
    step = progress or (lambda message: None)
    step("constants")
    constants = compute_constants(problem)
    checks = {}
    for sampling in options.samplings:
        step(f"hypotheses and verdict, {sampling.value}")
        semantics = options.semantics(sampling)
        checks[sampling] = check_hypotheses(problem, constants=constants, semantics=semantics).to_dict()
    window = problem.timing.tau_max  # the window of the asymptotic error (HybridArc.asymptotic_error)
    step("simulations")
    simulations = [
        SimulationSummary(
            s, False, simulate(problem, options.t_end, semantics=options.semantics(s)), constants.x_opt, window
        )
        for s in options.samplings
    ]
    if problem.perturbation is not None:
        main = options.samplings[0]  # ProblemAnalysis.main_sampling
        arc = simulate(problem, options.t_end, semantics=options.semantics(main), perturbed=True)
        simulations.append(SimulationSummary(main, True, arc, constants.x_opt, window))
    design, design_error = None, None
    if not options.quick:
        from ..design import design_prefeedback

        eta = options.eta if options.eta is not None else constants.radii.r / 2
        step("pre-feedback design")
        try:
            design = design_prefeedback(problem, eta, progress=step)
        except HFOError as error:
            design_error = str(error)
    return ProblemAnalysis(
        problem=problem,
        options=options,
        constants=constants,
        checks=checks,
        simulations=tuple(simulations),
        margins=_margins(problem),
        rate_curve=rate_curve(problem.plant.A, constants),
        design=design,
        design_error=design_error,
    )
