"""The LaTeX report of ``hfo report``: tables and figures of one analysis, compiled to PDF.

:func:`write_report` turns a :class:`~hfo_analysis.report.analysis.ProblemAnalysis` into a
directory holding ``report.tex``, one ``.tex`` file per table, one ``.pdf`` figure per plot and,
where ``pdflatex`` exists, ``report.pdf``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ProblemError
from .analysis import ProblemAnalysis, summary_lines
from .figures import plot_arc, plot_bound, plot_error, plot_tradeoff, radius_versus_rate
from .latex import (
    check_table,
    compile_latex,
    constants_table,
    design_table,
    latex_document,
    latex_escape,
    pdflatex_available,
    verdict_table,
)

__all__ = ["ReportFiles", "write_report"]


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote: the LaTeX source, the PDF (None without pdflatex), the parts."""

    directory: Path
    tex: Path
    pdf: Path | None
    tables: tuple[Path, ...]
    figures: tuple[Path, ...]

    def to_dict(self) -> dict[str, object]:
        return {
            "directory": str(self.directory),
            "tex": str(self.tex),
            "pdf": None if self.pdf is None else str(self.pdf),
            "tables": [str(p) for p in self.tables],
            "figures": [str(p) for p in self.figures],
        }


def _figure(name: str, caption: str, width: str = r"\linewidth") -> str:
    return "\n".join(
        [
            r"\begin{figure}[H]",
            r"\centering",
            rf"\includegraphics[width={width}]{{{name}}}",
            rf"\caption{{{caption}}}",
            r"\end{figure}",
        ]
    )


def _eigenvalues(values: np.ndarray) -> str:
    """Distinct eigenvalues as LaTeX, with multiplicities (``-3\\,(\\times 4)``)."""
    distinct, counts = np.unique(np.round(values, 8), return_counts=True)
    parts = []
    for value, count in zip(distinct, counts, strict=True):
        text = f"{value.real:.4g}" + (f"{value.imag:+.4g}\\mathrm{{i}}" if value.imag else "")
        parts.append(text + (f"\\,(\\times {count})" if count > 1 else ""))
    return ", ".join(parts)


def _problem_section(analysis: ProblemAnalysis) -> str:
    problem, c = analysis.problem, analysis.constants
    plant, timing = problem.plant, problem.timing
    items = [
        rf"plant: $n = {plant.n}$ states, $m = {plant.m}$ inputs, $p = {plant.p}$ outputs; "
        rf"eigenvalues of $A$: ${_eigenvalues(c.spectrum.eigenvalues)}$",
        rf"input set $\mathcal U$: {latex_escape(type(problem.input_set).__name__.lower())}, "
        rf"diameter $d_{{\mathcal U}} = {c.diameter.value:.4g}$",
        rf"timing: $\tau_{{c,\mathrm{{comp}}}} = {timing.tau_comp:g}$\,s, $[\tau_{{c,\min}}, \tau_{{c,\max}}] = "
        rf"[{timing.tau_min:g}, {timing.tau_max:g}]$\,s; step size $\gamma = {c.steps.gamma:g}$",
        rf"optimum of problem (4): $\tilde u = ({', '.join(f'{v:.6g}' for v in c.u_opt)})$",
    ]
    if problem.perturbation is not None:
        items.append(
            r"a \texttt{[perturbation]} section: the perturbed system $\mathcal H_{FO}^\iota$ is simulated too"
        )
    return "\n".join([r"\begin{itemize}", *[rf"\item {item}" for item in items], r"\end{itemize}"])


def _summary_section(analysis: ProblemAnalysis) -> str:
    lines = [rf"\item {latex_escape(line)}" for line in summary_lines(analysis)[1:]]  # [0] repeats the problem
    return "\n".join([r"\begin{itemize}", *lines, r"\end{itemize}"])


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def write_report(analysis: ProblemAnalysis, directory: str | Path, *, compile_pdf: bool = True) -> ReportFiles:
    """Write ``report.tex`` with its tables and figures to ``directory`` and compile it.

    Parameters
    ----------
    analysis
        The result of :func:`~hfo_analysis.report.analysis.analyse_problem`.
    directory
        Output directory (created if missing).
    compile_pdf
        Run ``pdflatex`` when it is installed (the PDF is skipped, not an error, when it is not).

    Returns
    -------
    ReportFiles
        The paths written.

    Raises
    ------
    ProblemError
        If ``directory`` exists and is not a directory.
    SolverError
        If pdflatex fails (the message quotes the first error of the log).
    """
    out = Path(directory)
    if out.exists() and not out.is_dir():
        raise ProblemError(f"-o: {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    c, main = analysis.constants, analysis.main_sampling
    name = analysis.problem.name or "problem"
    tables = [
        _write(out / "constants.tex", constants_table(c.to_dict())),
        _write(out / "verdicts.tex", verdict_table({s.value: r for s, r in analysis.checks.items()})),
        _write(out / f"check_{main.value}.tex", check_table(analysis.checks[main])),
    ]
    nominal = {f"H_FO, {s.sampling.value}": s.arc for s in analysis.simulations if not s.perturbed}
    figures = [plot_error(nominal, c.x_opt, c, out / "error.pdf", title=f"{name}: reset {analysis.options.reset}")]
    main_run = next(s for s in analysis.simulations if s.sampling == main and not s.perturbed)
    figures.append(plot_arc(main_run.arc, c.x_opt, out / "arc.pdf", title=f"{name}: sampling {main.value}"))
    figures.append(plot_bound(radius_versus_rate(analysis.problem.plant.A, c), c, out / "rate.pdf", title=name))
    perturbed = [s for s in analysis.simulations if s.perturbed]
    if perturbed:
        runs = {f"H_FO, {main.value}": main_run.arc, f"H_FO^iota, {main.value}": perturbed[0].arc}
        figures.append(
            plot_error(runs, c.x_opt, c, out / "perturbed.pdf", title=name, reference=frozenset(list(runs)[1:]))
        )
    if analysis.design is not None:
        tables.append(_write(out / "design.tex", design_table(analysis.design.to_dict())))
        figures.append(plot_tradeoff(analysis.design, out / "tradeoff.pdf", title=name))
    body = _body(analysis, [p.name for p in tables], [p.name for p in figures])
    tex = _write(out / "report.tex", latex_document(body, title=f"hfo report: {name}"))
    pdf = compile_latex(tex) if compile_pdf and pdflatex_available() else None
    return ReportFiles(out, tex, pdf, tuple(tables), tuple(figures))


def _body(analysis: ProblemAnalysis, tables: list[str], figures: list[str]) -> str:
    main = analysis.main_sampling.value
    parts = [
        r"\section{Problem}",
        _problem_section(analysis),
        r"\section{Summary}",
        _summary_section(analysis),
        r"\section{Constants of Theorems 1 and 2}",
        r"\begin{center}\input{constants.tex}\end{center}",
        r"\section{Hypotheses and the sharp closed-loop verdict}",
        "Between input changes the sampled output is held, so the inner iterations of one input period "
        "compose to a recursion in the inputs; its behaviour over every admissible number of inner "
        "iterations decides convergence. Per sampling semantics (DESIGN.md):",
        r"\begin{center}\input{verdicts.tex}\end{center}",
        rf"Every hypothesis under \texttt{{{latex_escape(main)}}} sampling:",
        rf"\begin{{center}}\small\input{{check_{main}.tex}}\end{{center}}",
        r"\section{Simulations}",
        "Exact event-driven simulations (closed-form event times, matrix-exponential flows) with the "
        "bounds of Theorems 1 and 2 and the radius $r$.",
        _figure("error.pdf", r"$\|x - \tilde x\|$ under each sampling semantics, with the bounds of Theorems 1 and 2."),
        _figure("arc.pdf", rf"The hybrid arc under \texttt{{{latex_escape(main)}}} sampling (jumps dashed)."),
        r"\section{Choice of the decay rate}",
        _figure("rate.pdf", r"The radius $r$ and the constant $M$ as functions of the decay rate $\rho'$."),
    ]
    if "perturbed.pdf" in figures:
        parts += [
            r"\section{The perturbed system}",
            _figure("perturbed.pdf", r"Nominal $\mathcal H_{FO}$ and perturbed $\mathcal H_{FO}^\iota$."),
        ]
    if "design.tex" in tables:
        parts += [
            r"\section{Pre-feedback design (Remark tunerho)}",
            r"\begin{center}\input{design.tex}\end{center}",
            _figure("tradeoff.pdf", r"Radius versus closed-loop decay rate of the explored gains."),
        ]
    elif analysis.design_error is not None:
        parts += [r"\section{Pre-feedback design}", latex_escape(analysis.design_error)]
    return "\n\n".join(parts)
