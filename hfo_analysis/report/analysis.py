"""The whole analysis of one problem, as data and as a plain-language summary (``hfo report``).

:func:`analyse_problem` runs, on one problem file, everything the toolkit knows: the constants of
Theorems 1 and 2, every hypothesis with the sharp closed-loop verdict under each sampling semantics,
an exact simulation per semantics, the stability margins of A and, unless ``quick``, the best
certified pre-feedback design (Remark tunerho). :func:`summary_lines` (plain text)
and :func:`summary_latex` say in words what holds, what fails and what that means for the loop.
The LaTeX document is assembled in :mod:`hfo_analysis.report.document`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..arc import HybridArc
from ..constants import HFOConstants, compute_constants
from ..errors import HFOError
from ..hypotheses import THEOREM1_HYPOTHESES, check_hypotheses
from ..model import Sampling
from ..problem import FOProblem
from ..simulate import simulate
from .latex import CHECK_STATEMENTS, latex_escape, latex_number

__all__ = [
    "ReportOptions",
    "SimulationSummary",
    "ProblemAnalysis",
    "analyse_problem",
    "summary_lines",
    "summary_latex",
    "perturbation_latex",
]


@dataclass(frozen=True)
class ReportOptions:
    """What :func:`analyse_problem` computes.

    Attributes
    ----------
    t_end
        Final ordinary time of the simulations.
    reset
        The tau_c reset policy of the simulations (``min``, ``max``, ``mid``, ``random``).
    samplings
        The sampling semantics analysed (DESIGN.md: the paper is ambiguous, so all three by default).
    eta
        Target radius of the pre-feedback design; ``None`` chooses r / 2.
    quick
        Skip the pre-feedback design and shorten the simulations (for CI and a first look).
    """

    t_end: float = 20.0
    reset: str = "mid"
    samplings: tuple[Sampling, ...] = (Sampling.PRE_JUMP, Sampling.POST_JUMP, Sampling.MEASURED)
    eta: float | None = None
    quick: bool = False


@dataclass(frozen=True, eq=False)
class SimulationSummary:
    """One exact simulation of H_FO (or H_FO^iota) and its error ||x - x_tilde||."""

    sampling: Sampling
    perturbed: bool
    arc: HybridArc
    x_opt: np.ndarray
    late_window: float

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

    def to_dict(self) -> dict[str, Any]:
        low, high = self.late_range
        return {
            "sampling": self.sampling.value,
            "perturbed": self.perturbed,
            "t_end": self.arc.t_final,
            "jumps": self.arc.jumps,
            "error_final": self.error_final,
            "late_error_min": low,
            "late_error_max": high,
            "late_window": self.late_window,
        }


@dataclass(frozen=True, eq=False)
class ProblemAnalysis:
    """Everything :func:`analyse_problem` found; ``to_dict`` is the ``hfo report --json`` payload."""

    problem: FOProblem
    options: ReportOptions
    constants: HFOConstants
    checks: dict[Sampling, dict[str, Any]]
    simulations: tuple[SimulationSummary, ...]
    margins: dict[str, Any]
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
        return {
            "problem": self.problem.name,
            "options": {
                "t_end": self.options.t_end,
                "reset": self.options.reset,
                "samplings": [s.value for s in self.options.samplings],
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


def _margins(problem: FOProblem) -> dict[str, Any]:
    """Complex stability radius of A and, with a [perturbation], the margin mu* along A_hat."""
    from ..margins import complex_stability_radius, directional_margin

    A = problem.plant.A
    radius = complex_stability_radius(A)
    result: dict[str, Any] = {"complex_stability_radius": radius.value, "method": radius.method}
    perturbation = problem.perturbation
    if perturbation is not None and perturbation.A_hat is not None:
        direction = problem.perturbation_matrices()[0] / perturbation.scale if perturbation.scale else None
        if direction is not None and np.any(direction):
            margin = directional_margin(A, direction)
            result.update(mu_star=margin.mu_star, scale=perturbation.scale, mu_star_method=margin.method)
    return result


def analyse_problem(problem: FOProblem, options: ReportOptions | None = None) -> ProblemAnalysis:
    """Constants, hypotheses, verdicts, simulations, margins and (unless quick) the design.

    Parameters
    ----------
    problem
        The problem (a ``[perturbation]`` adds a simulation of H_FO^iota and the margin mu*).
    options
        What to compute; defaults to :class:`ReportOptions`.

    Returns
    -------
    ProblemAnalysis
        Every result, with the provenance each carries.
    """
    options = options or ReportOptions()
    constants = compute_constants(problem)
    checks = {s: check_hypotheses(problem, sampling=s, constants=constants).to_dict() for s in options.samplings}
    window = problem.timing.tau_max * 5
    simulations = [
        SimulationSummary(
            s, False, simulate(problem, options.t_end, sampling=s, reset=options.reset), constants.x_opt, window
        )
        for s in options.samplings
    ]
    if problem.perturbation is not None:
        main = options.samplings[0]  # ProblemAnalysis.main_sampling
        arc = simulate(problem, options.t_end, sampling=main, reset=options.reset, perturbed=True)
        simulations.append(SimulationSummary(main, True, arc, constants.x_opt, window))
    design, design_error = None, None
    if not options.quick:
        from ..design import design_prefeedback

        eta = options.eta if options.eta is not None else constants.radii.r / 2
        try:
            design = design_prefeedback(problem, eta)
        except HFOError as error:
            design_error = str(error)
    return ProblemAnalysis(
        problem=problem,
        options=options,
        constants=constants,
        checks=checks,
        simulations=tuple(simulations),
        margins=_margins(problem),
        design=design,
        design_error=design_error,
    )


@dataclass(frozen=True)
class _Line:
    """One summary sentence, as plain text (stdout, JSON) and as LaTeX (the report)."""

    text: str
    latex: str


#: Plain-text statements of Theorem 1's hypotheses (the LaTeX ones are ``latex.CHECK_STATEMENTS``).
HYPOTHESIS_TEXT = {
    "hurwitz": "A Hurwitz (Assumption 1)",
    "rho_semisimple": "a finite M with ||e^(At)|| <= M e^(-rho t)",
    "timescale": "ell tau_g,comp <= tau_c,min with ell >= 1 (Assumption 2)",
    "stepsize": "gamma in (0, 2/(mu_u + L))",
    "q_unit_interval": "q in (0, 1) (Lemma 2)",
    "qu_spd": "Qu positive definite",
    "qy_spd": "Qy positive definite",
    "input_set": "U non-empty, compact, convex",
    "initial_conditions": "the initial conditions (initconds)",
    "well_posed": "the hybrid basic conditions (Lemma 1)",
}

_VERDICT_WORDS = {True: "converges", False: "does NOT converge", None: "is undecided"}
_VERDICT_TEX = {True: "converges", False: r"does \textbf{not} converge", None: r"is \textit{undecided}"}


def _number(value: float, digits: int = 3) -> _Line:
    return _Line(f"{value:.{digits}g}", latex_number(value, digits))


def _code(name: str) -> str:
    r"""``name`` in typewriter type; ``_`` is the font's own glyph (``\char95``), so the PDF's text keeps it."""
    return r"\texttt{" + latex_escape(name).replace(r"\_", r"\char95{}") + "}"


def _join(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def _theorem1(analysis: ProblemAnalysis) -> _Line:
    r = analysis.constants.radii.r
    failing = analysis.failing_hypotheses()
    if not failing:
        return _Line(
            f"Every hypothesis of Theorem 1 holds: ||x - x_tilde|| ends below r = {r:.4g} for every solution.",
            rf"Every hypothesis of Theorem~1 holds: $\|x - \tilde x\|$ ends below $r = {_math(r, 4)}$ "
            "for every solution.",
        )
    text = _join([f"{HYPOTHESIS_TEXT.get(i, i)} [{i}]" for i in failing])
    tex = _join([CHECK_STATEMENTS.get(i, latex_escape(i)) for i in failing])
    return _Line(
        f"Theorem 1 does NOT apply: it needs {text}, which fail; its radius r = {r:.4g} is then no proven bound.",
        rf"Theorem~1 does \textbf{{not}} apply: {tex} \textbf{{fail}}; its radius $r = {_math(r, 4)}$ is then "
        "no proven bound.",
    )


def _math(value: float, digits: int = 3) -> str:
    return latex_number(value, digits).strip("$")


def _radius(analysis: ProblemAnalysis) -> _Line:
    radii = analysis.constants.radii
    status = "certified upper bound" if radii.certified else "floating point, NOT certified"
    r = radii.upper["r"] if radii.certified else radii.r
    return _Line(
        f"Radius r = {r:.6g} ({status}); with tau_c,max as in the proof r_proof = {radii.r_proof:.6g}.",
        rf"Radius $r = {_math(r, 6)}$ ({status}); with "
        rf"$\tau_{{c,\max}}$ as in the proof $r_{{\mathrm{{proof}}}} = {_math(radii.r_proof, 6)}$.",
    )


def _verdicts(analysis: ProblemAnalysis) -> list[_Line]:
    """The sharp closed-loop verdict per sampling, grouped by outcome, and the simulated late error."""
    groups: dict[bool | None, list[str]] = {True: [], False: [], None: []}
    for sampling in analysis.options.samplings:
        groups[analysis.verdict(sampling)["holds"]].append(sampling.value)
    reasons = {
        True: "certified for every admissible timing",
        False: "an admissible timing pattern makes the input recursion expand",
        None: "no certificate covers every solution",
    }
    text, tex = [], []
    for holds in (True, False, None):
        if groups[holds]:
            names = groups[holds]
            text.append(f"{_VERDICT_WORDS[holds]} under {', '.join(names)} ({reasons[holds]})")
            codes = _join([_code(n) for n in names])
            tex.append(rf"{_VERDICT_TEX[holds]} under {codes} sampling ({reasons[holds]})")
    verdict = _Line(
        "Closed loop (sharp analysis): " + "; ".join(text) + ".",
        "Closed loop (sharp analysis): " + "; ".join(tex) + ".",
    )
    runs = [s for s in analysis.simulations if not s.perturbed]
    window = runs[0].late_window
    ranges = [(s.sampling.value, *(_number(v) for v in s.late_range)) for s in runs]
    simulated = _Line(
        f"Simulated ||x - x_tilde|| over the last {window:g} s: "
        + ", ".join(f"{name} {low.text} .. {high.text}" for name, low, high in ranges)
        + ".",
        rf"Simulated $\|x - \tilde x\|$ over the last {window:g}\,s: "
        + ", ".join(rf"{_code(name)} {low.latex}\,--\,{high.latex}" for name, low, high in ranges)
        + ".",
    )
    return [verdict, simulated]


def _perturbation(analysis: ProblemAnalysis) -> list[_Line]:
    """What the perturbation is, the margin mu* along A_hat and the verdict for H_FO^iota."""
    perturbation = analysis.problem.perturbation
    if perturbation is None:
        return []
    data = perturbation.to_dict()
    given = [name for name in ("A_hat", "B_hat", "H_hat") if name in data]
    ones = all(data[name] == "ones" for name in given)
    hats = {"A_hat": r"\hat A", "B_hat": r"\hat B", "H_hat": r"\hat H"}
    theta = ", ".join(f"{t:g}" for t in (perturbation.theta_comp, perturbation.theta_min, perturbation.theta_max))
    lines = [
        _Line(
            f"Perturbation of H_FO^iota: {' = '.join(given) or 'no matrix'} = "
            f"{'mu J (J all ones)' if ones else 'mu times the given matrices'} with mu = {perturbation.scale:g}; "
            f"kappa_c = {perturbation.kappa_c:g}, kappa_g = {perturbation.kappa_g:g}; "
            f"(theta_comp, theta_min, theta_max) = ({theta}).",
            r"Perturbation of $\mathcal H_{FO}^\iota$: "
            + (rf"${' = '.join(hats[name] for name in given)} = " if given else r"no matrix, $")
            + (r"\mu J$ ($J$ all ones)" if ones else r"\mu\,{}$times the given matrices")
            + rf" with $\mu = {perturbation.scale:g}$; $\kappa_c = {perturbation.kappa_c:g}$, "
            rf"$\kappa_g = {perturbation.kappa_g:g}$; "
            rf"$(\theta_{{\mathrm{{comp}}}}, \theta_{{\min}}, \theta_{{\max}}) = ({theta})$.",
        )
    ]
    margins = analysis.margins
    if "mu_star" in margins:
        mu_star, scale = margins["mu_star"], margins["scale"]
        inside = scale < mu_star
        direction = ("J", "J") if data.get("A_hat") == "ones" else ("the given A_hat", r"\text{the given }\hat A")
        lines.append(
            _Line(
                f"A + mu {direction[0]} stays Hurwitz for 0 <= mu < mu* = {mu_star:.4g}: mu = {scale:g} is "
                f"{'inside' if inside else 'OUTSIDE'} (Assumption 1 {'holds' if inside else 'fails'} for H_FO^iota).",
                rf"$A + \mu\,{direction[1]}$ stays Hurwitz for $0 \le \mu < \mu^* = {_math(mu_star, 4)}$: "
                rf"$\mu = {scale:g}$ is "
                + (r"inside (Assumption~1 holds" if inside else r"\textbf{outside} (Assumption~1 \textbf{fails}")
                + r" for $\mathcal H_{FO}^\iota$).",
            )
        )
    checks = analysis.checks[analysis.main_sampling]["checks"]
    check = next((c for c in checks if c["id"] == "perturbed_closed_loop_convergence"), None)
    run = next((s for s in analysis.simulations if s.perturbed), None)
    if check is not None and run is not None:
        low, high = (_number(v) for v in run.late_range)
        main = run.sampling.value
        lines.append(
            _Line(
                f"H_FO^iota under {main} sampling {_VERDICT_WORDS[check['holds']]} (sharp analysis); simulated "
                f"||x - x_tilde|| (nominal optimum) {low.text} .. {high.text} over the last {run.late_window:g} s.",
                rf"$\mathcal H_{{FO}}^\iota$ under {_code(main)} sampling "
                rf"{_VERDICT_TEX[check['holds']]} (sharp analysis); simulated $\|x - \tilde x\|$ (nominal optimum) "
                rf"{low.latex}\,--\,{high.latex} over the last {run.late_window:g}\,s.",
            )
        )
    return lines


def _bottom_line(analysis: ProblemAnalysis) -> _Line:
    """What the analysis means for the loop as run (the first sampling) and how to fix it."""
    main = analysis.main_sampling
    holds = analysis.verdict(main)["holds"]
    good = [s.value for s in analysis.options.samplings if analysis.verdict(s)["holds"] is True]
    outcome = {
        True: "converges to the optimum for every admissible timing",
        False: "does NOT converge to the optimum",
        None: "is not proven to converge to the optimum from everywhere",
    }[holds]
    text = f"For the loop: with {main.value} sampling it {outcome}"
    tex = rf"For the loop: with {_code(main.value)} sampling it " + outcome.replace("NOT", r"\textbf{not}")
    if holds is not True and good:
        text += f"; it converges with {', '.join(good)} sampling"
        tex += "; it converges with " + _join([_code(g) for g in good]) + " sampling"
    if analysis.failing_hypotheses():
        text += "; Theorem 1 guarantees nothing here"
        tex += "; Theorem~1 guarantees nothing here"
    else:
        r = analysis.constants.radii.r
        text += f"; Theorem 1 keeps it ultimately within r = {r:.4g} of x_tilde"
        tex += rf"; Theorem~1 keeps it ultimately within $r = {_math(r, 4)}$ of $\tilde x$"
    return _Line(text + ".", tex + ".")


def _design(analysis: ProblemAnalysis) -> list[_Line]:
    if analysis.design is not None:
        d, r = analysis.design, analysis.constants.radii.r
        if d.failing_hypotheses:
            best = "Best (Theorem 1 does not apply: " + ", ".join(d.failing_hypotheses) + ")"
        else:
            best = "Best certified" if d.certified else "Best (NOT certified)"
        if d.achieved:
            verdict, verdict_tex = "achieved", "achieved"
        elif d.r <= d.eta:
            verdict = verdict_tex = "not achieved: r is below eta but not certified"
        else:
            verdict, verdict_tex = "NOT achieved", r"\textbf{not} achieved"
        return [
            _Line(
                f"{best} pre-feedback design (Remark tunerho): r = {d.r:.4g} against the target "
                f"eta = {d.eta:.4g} ({verdict}; without feedback r = {r:.4g}).",
                rf"{latex_escape(best)} pre-feedback design (Remark tunerho): $r = {_math(d.r, 4)}$ against the target "
                rf"$\eta = {_math(d.eta, 4)}$ ({verdict_tex}; without feedback $r = {_math(r, 4)}$).",
            )
        ]
    if analysis.design_error is not None:
        return [
            _Line(
                f"Pre-feedback design failed: {analysis.design_error}",
                f"Pre-feedback design failed: {latex_escape(analysis.design_error)}",
            )
        ]
    return []


def _summary(analysis: ProblemAnalysis) -> list[_Line]:
    c, plant = analysis.constants, analysis.problem.plant
    name = analysis.problem.name or "(unnamed)"
    radius = analysis.margins["complex_stability_radius"]
    head = _Line(
        f"Problem {name}: n = {plant.n}, m = {plant.m}, gamma = {c.steps.gamma:g}, "
        f"tau_c in [{c.timing.tau_min:g}, {c.timing.tau_max:g}] s, tau_g,comp = {c.timing.tau_comp:g} s.",
        rf"Problem {latex_escape(name)}: $n = {plant.n}$, $m = {plant.m}$, $\gamma = {c.steps.gamma:g}$, "
        rf"$\tau_c \in [{c.timing.tau_min:g}, {c.timing.tau_max:g}]$\,s, "
        rf"$\tau_{{g,\mathrm{{comp}}}} = {c.timing.tau_comp:g}$\,s.",
    )
    robust = _Line(
        f"A stays Hurwitz under every complex perturbation of norm below {radius:.4g} (complex stability radius).",
        rf"$A$ stays Hurwitz under every complex perturbation of norm below ${_math(radius, 4)}$ "
        "(complex stability radius).",
    )
    return [
        head,
        _theorem1(analysis),
        _radius(analysis),
        *_verdicts(analysis),
        robust,
        *_perturbation(analysis),
        *_design(analysis),
        _bottom_line(analysis),
    ]


def summary_lines(analysis: ProblemAnalysis) -> list[str]:
    """What holds, what fails and what that means for the loop, one plain-text sentence per line.

    The first line names the problem, the last says what the analysis means for the loop as run.
    """
    return [line.text for line in _summary(analysis)]


def summary_latex(analysis: ProblemAnalysis) -> list[str]:
    """The sentences of :func:`summary_lines` as LaTeX (math typeset, hypotheses stated)."""
    return [line.latex for line in _summary(analysis)]


def perturbation_latex(analysis: ProblemAnalysis) -> list[str]:
    """The sentences of the summary about H_FO^iota as LaTeX (empty without a ``[perturbation]``)."""
    return [line.latex for line in _perturbation(analysis)]
