"""The whole analysis of one problem in words: what holds, what fails, what that means for the loop.

:func:`summary_lines` (plain text, ``hfo report``'s stdout and JSON) and :func:`summary_latex` (the
report's summary) give the same sentences. One rounding policy per quantity: radii with 4
significant figures (a certified radius its upper bound rounded up, :func:`radius_text`), errors
with 3, the margins with 4.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..hypotheses import STATEMENTS, THEOREM1_HYPOTHESES
from ..rounding import format_number
from .latex import CHECK_STATEMENTS, latex_escape, latex_number, math_number

if TYPE_CHECKING:
    from ..constants import Radii
    from .analysis import ProblemAnalysis

__all__ = ["summary_lines", "summary_latex", "perturbation_latex", "radius_text"]


@dataclass(frozen=True)
class _Line:
    """One summary sentence, as plain text (stdout, JSON) and as LaTeX (the report)."""

    text: str
    latex: str


def radius_text(radii: Radii, key: str = "r") -> _Line:
    """The radius ``key`` with 4 significant figures, ``<=`` its certified upper bound rounded up when
    the radii are certified (as the tables and figures print it), else ``=`` the float."""
    if radii.certified:
        upper = radii.upper[key]
        return _Line(f"<= {format_number(upper, 4, 'up')}", rf"\le {math_number(upper, 4, 'up')}")
    value = getattr(radii, key)
    return _Line(
        f"= {format_number(value, 4)} (not certified)", rf"= {math_number(value, 4)}\ (\text{{not certified}})"
    )


#: Plain-text statements of Theorem 1's hypotheses (the LaTeX ones are ``latex.CHECK_STATEMENTS``).
HYPOTHESIS_TEXT = {check_id: STATEMENTS[check_id].text for check_id in THEOREM1_HYPOTHESES}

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
    r = radius_text(analysis.constants.radii)
    failing = analysis.failing_hypotheses()
    if not failing:
        checks = analysis.checks[analysis.main_sampling]["checks"]
        inequality = next((c for c in checks if c["id"] == "theorem1_inequality"), None)
        text = tex = ""
        if inequality is not None and inequality["holds"] is False:
            constant = inequality["value"]["constant_term"]
            text = (
                f" Its inequality as stated is false here (constant term {constant:.4g} < 0 at t = 0): the paper's "
                "curve is not a bound; the corrected inequality is used."
            )
            tex = (
                rf" Its inequality as stated is \textbf{{false}} here (constant term ${_math(constant, 4)} < 0$ at "
                "$t = 0$): the paper's curve is not a bound; the corrected inequality is used."
            )
        return _Line(
            f"Every hypothesis of Theorem 1 holds: ||x - x_tilde|| ends below r {r.text} for every solution." + text,
            rf"Every hypothesis of Theorem~1 holds: $\|x - \tilde x\|$ ends below $r {r.latex}$ "
            "for every solution." + tex,
        )
    text = _join([f"{HYPOTHESIS_TEXT.get(i, i)} [{i}]" for i in failing])
    tex = _join([CHECK_STATEMENTS.get(i, latex_escape(i)) for i in failing])
    return _Line(
        f"Theorem 1 does NOT apply: it needs {text}, which fail; its radius r {r.text} is then no proven bound.",
        rf"Theorem~1 does \textbf{{not}} apply: {tex} \textbf{{fail}}; its radius $r {r.latex}$ is then "
        "no proven bound.",
    )


def _math(value: float, digits: int = 3) -> str:
    return latex_number(value, digits).strip("$")


def _radius(analysis: ProblemAnalysis) -> _Line:
    radii = analysis.constants.radii
    status = "certified upper bounds" if radii.certified else "floating point, NOT certified"
    r, proof = radius_text(radii), radius_text(radii, "r_proof")
    return _Line(
        f"Radius r {r.text}; with tau_c,max as in the proof r_proof {proof.text} ({status}).",
        rf"Radius $r {r.latex}$; with $\tau_{{c,\max}}$ as in the proof $r_{{\mathrm{{proof}}}} {proof.latex}$ "
        f"({status}).",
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
        inside = margins.get("perturbed_hurwitz", scale < mu_star)
        estimate = " (an estimate: a scan of the spectral abscissa)" if margins.get("mu_star_estimate") else ""
        direction = ("J", "J") if data.get("A_hat") == "ones" else ("the given A_hat", r"\text{the given }\hat A")
        lines.append(
            _Line(
                f"A + mu {direction[0]} stays Hurwitz for 0 <= mu < mu* = {mu_star:.4g}{estimate}: mu = {scale:g} is "
                f"{'inside' if inside else 'OUTSIDE'} (Assumption 1 {'holds' if inside else 'fails'} for H_FO^iota).",
                rf"$A + \mu\,{direction[1]}$ stays Hurwitz for $0 \le \mu < \mu^* = {_math(mu_star, 4)}${estimate}: "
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
        text += "; choose a sampling that converges (above) or change gamma or the timing (hfo design --tune)"
        tex += (
            r"; choose a sampling that converges (above) or change $\gamma$ or the timing (\texttt{hfo design --tune})"
        )
    if analysis.failing_hypotheses():
        text += "; Theorem 1 guarantees nothing here"
        tex += "; Theorem~1 guarantees nothing here"
    else:
        r = radius_text(analysis.constants.radii)
        text += f"; Theorem 1 keeps it ultimately within r {r.text} of x_tilde"
        tex += rf"; Theorem~1 keeps it ultimately within $r {r.latex}$ of $\tilde x$"
    return _Line(text + ".", tex + ".")


def _design(analysis: ProblemAnalysis) -> list[_Line]:
    if analysis.design is not None:
        d, radii = analysis.design, analysis.constants.radii
        data = d.to_dict()
        applies = data["theorem1_applies"]
        if d.certified and applies:
            best = "Best certified"
        elif d.certified:
            failing = ", ".join(data.get("failing_hypotheses") or []) or "a hypothesis"
            best = f"Best (r certified, but Theorem 1 does NOT apply to the pre-fed problem: {failing} fail)"
        else:
            best = "Best (NOT certified)"
        if d.achieved and applies:
            verdict, verdict_tex = "achieved", "achieved"
        elif d.r <= d.eta:
            verdict = verdict_tex = "not achieved: r is below eta but not proven"
        else:
            verdict, verdict_tex = "NOT achieved", r"\textbf{not} achieved"
        r_design = radius_text(d.constants.radii)
        r_open = radius_text(radii)
        return [
            _Line(
                f"{best} pre-feedback design (Remark 5 of the paper): r {r_design.text} against the target "
                f"eta = {format_number(d.eta, 4)} ({verdict}; without feedback r {r_open.text}).",
                rf"{latex_escape(best)} pre-feedback design (Remark~5 of the paper): $r {r_design.latex}$ against the "
                rf"target $\eta = {math_number(d.eta, 4)}$ ({verdict_tex}; without feedback $r {r_open.latex}$).",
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
