"""The LaTeX report of ``hfo report``: tables and figures of one analysis, compiled to PDF.

:func:`write_report` turns a :class:`~hfo_analysis.report.analysis.ProblemAnalysis` into a
directory holding ``report.tex``, one ``.tex`` file per table, one ``.pdf`` figure per plot and,
where ``pdflatex`` exists, ``report.pdf``.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ..errors import ProblemError
from ..serialise import to_json
from ..version import toolkit_version
from .analysis import ProblemAnalysis
from .figures import plot_arc, plot_bound, plot_error, plot_tradeoff
from .latex import (
    INLINE_ENTRIES,
    check_table,
    compile_latex,
    constants_table,
    design_table,
    latex_document,
    latex_escape,
    math_number,
    matrix_block,
    pdflatex_available,
    vector_cell,
    verdict_details,
    verdict_table,
)
from .summary import perturbation_latex, summary_latex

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
        return to_json(self)


#: Float placement: top, bottom or a float page, with limits that let two figures share a page
#: and forbid float pages that are mostly blank (set at the start of the body).
_FLOAT_PARAMETERS = "\n".join(
    [
        r"\renewcommand{\topfraction}{0.9}",
        r"\renewcommand{\bottomfraction}{0.9}",
        r"\renewcommand{\textfraction}{0.05}",
        r"\renewcommand{\floatpagefraction}{0.6}",
        r"\setcounter{topnumber}{3}",
        r"\setcounter{bottomnumber}{2}",
        r"\setcounter{totalnumber}{4}",
    ]
)


def _figure(name: str, caption: str, width: str = r"\linewidth") -> str:
    """A floating figure of the graphics file ``name``."""
    return "\n".join(
        [
            r"\begin{figure}[htbp]",
            r"\centering",
            rf"\includegraphics[width={width}]{{{name}}}",
            rf"\caption{{{caption}}}",
            r"\end{figure}",
        ]
    )


def _table(name: str, caption: str, size: str = "") -> str:
    """A floating table holding the tabular of the file ``name``, caption above."""
    return "\n".join(
        [r"\begin{table}[htbp]", r"\centering" + size, rf"\caption{{{caption}}}", rf"\input{{{name}}}", r"\end{table}"]
    )


def _eigenvalues(values: np.ndarray) -> str:
    """Distinct eigenvalues as LaTeX, with multiplicities (``-3\\,(\\times 4)``)."""
    distinct, counts = np.unique(np.round(values, 8), return_counts=True)
    parts = []
    for value, count in zip(distinct, counts, strict=True):
        text = f"{value.real:.4g}" + (f"{value.imag:+.4g}\\mathrm{{i}}" if value.imag else "")
        parts.append(text + (f"\\,(\\times {count})" if count > 1 else ""))
    return ", ".join(parts)


def _problem_section(analysis: ProblemAnalysis, command: str | None) -> str:
    problem, c = analysis.problem, analysis.constants
    plant, timing = problem.plant, problem.timing
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    breakable = latex_escape(command or "").replace("/", r"/\allowbreak{}").replace(r"\_", r"\char95\allowbreak{}")
    how = rf"\texttt{{{breakable}}}" if command else "the Python API (no command line)"
    items = [
        rf"written by \texttt{{hfo\char95{{}}analysis}} {latex_escape(toolkit_version())} on {stamp} with {how}; "
        r"the problem data are in Appendix~\ref{sec:data}",
        rf"plant: $n = {plant.n}$ states, $m = {plant.m}$ inputs, $p = {plant.p}$ outputs; "
        rf"eigenvalues of $A$: ${_eigenvalues(c.spectrum.eigenvalues)}$",
        rf"input set $\mathcal U$: {latex_escape(type(problem.input_set).__name__.lower())}, "
        rf"diameter $d_{{\mathcal U}} = {math_number(c.diameter.value, 4)}$",
        rf"timing: $\tau_{{g,\mathrm{{comp}}}} = {timing.tau_comp:g}$\,s, $[\tau_{{c,\min}}, \tau_{{c,\max}}] = "
        rf"[{timing.tau_min:g}, {timing.tau_max:g}]$\,s; step size $\gamma = {c.steps.gamma:g}$",
        r"optimum of problem (4): $\tilde u$: " + vector_cell(c.u_opt, 4, r"\tilde u"),
    ]
    if problem.perturbation is not None:
        items.append(
            r"a \texttt{[perturbation]} section: the perturbed system $\mathcal H_{FO}^\iota$ is analysed and "
            r"simulated too (Section~\ref{sec:perturbed})"
        )
    return "\n".join([r"\begin{itemize}", *[rf"\item {item}" for item in items], r"\end{itemize}"])


#: Matrices with at most this many rows and columns are printed in full in the appendix.
FULL_MATRIX = 8


def _data_item(name: str, values: np.ndarray, where: str = "the problem file") -> str:
    """One entry of the problem data: the matrix in full when small, else its size and norms (and ``where``
    it is in full)."""
    if np.ndim(values) == 1:
        return f"${name}$: {vector_cell(values, 6, name)}"
    array = np.atleast_2d(np.asarray(values, dtype=float))
    if max(array.shape) <= FULL_MATRIX:
        return rf"$\displaystyle {name} = {matrix_block(values)}$"
    rows, columns = array.shape
    norms = rf"$\|{name}\|_2 = {math_number(np.linalg.norm(array, 2), 4)}$, "
    norms += rf"$\|{name}\|_F = {math_number(np.linalg.norm(array), 4)}$, "
    norms += rf"$\max_{{ij}} |({name})_{{ij}}| = {math_number(np.max(np.abs(array)), 4)}$"
    return rf"${name}$: ${rows}\times {columns}$, " + norms + f" (in full in {where})"


def _data_section(analysis: ProblemAnalysis) -> str:
    """Appendix: every datum of the problem file (small matrices in full), the initial state, U."""
    problem = analysis.problem
    plant, objective = problem.plant, problem.objective
    matrices = [
        ("A", plant.A),
        ("B", plant.B),
        (r"\Psi", plant.Psi),
        ("d", plant.d),
        ("Q_u", objective.Qu),
        ("Q_y", objective.Qy),
        (r"\hat y", objective.yhat),
    ]
    items = [_data_item(name, values) for name, values in matrices]
    items.append(r"$\mathcal U$: " + _input_set_text(problem.input_set.to_dict()))
    start = problem.initial_state()
    initial = "; ".join(
        f"${symbol}$: {vector_cell(start[key], 6, symbol)}" if np.ndim(start[key]) else rf"${symbol} = {start[key]:g}$"
        for key, symbol in (
            ("x", "x"),
            ("u", "u"),
            ("z", "z"),
            ("ys", "y_s"),
            ("tau_c", r"\tau_c"),
            ("tau_g", r"\tau_g"),
        )
        if key in start
    )
    items.append(r"initial state $\phi(0,0)$ (the file's \texttt{[initial]} or its defaults): " + initial)
    if analysis.design is not None and np.size(analysis.design.K) > INLINE_ENTRIES:  # the design table omits it
        gain = _data_item("K", analysis.design.K, r"the JSON of \texttt{hfo design}")
        items.append(gain + r", the pre-feedback gain of Table~\ref{tab:design}")
    lines = [r"\section{Problem data}\label{sec:data}", r"\begin{itemize}"]
    lines += [rf"\item {item}" for item in items]
    return "\n".join([*lines, r"\end{itemize}"])


def _input_set_text(table: dict) -> str:
    """The ``[input_set]`` table in words and mathematics."""
    kind = table["kind"]
    if kind == "box":
        lower, upper = (vector_cell(table[key], 6, key) for key in ("lower", "upper"))
        return f"box, lower {lower}, upper {upper}"
    if kind == "ball":
        return f"ball, center {vector_cell(table['center'], 6, 'c')}, radius ${math_number(table['radius'], 6)}$"
    G, h = np.asarray(table["G"], dtype=float), np.asarray(table["h"], dtype=float)
    return r"polytope $\{u : Gu \le h\}$, " + (
        rf"$G = {matrix_block(G)}$, $h = {matrix_block(h[:, None])}$"
        if max(G.shape) <= FULL_MATRIX
        else rf"${G.shape[0]}$ inequalities"
    )


def _summary_section(analysis: ProblemAnalysis) -> str:
    lines = [rf"\item {line}" for line in summary_latex(analysis)[1:]]  # [0] repeats the problem section
    return "\n".join([r"\begin{itemize}", *lines, r"\end{itemize}"])


def _perturbed_section(analysis: ProblemAnalysis) -> str:
    """What H_FO^iota changes (Section V-B of the paper), this problem's perturbation and the margin mu*."""
    text = (
        r"The perturbed system $\mathcal H_{FO}^\iota$ (Section~V-B of the paper) flows with "
        r"$(A + \hat A)x + (B + \hat B)u$, samples the output with $H + \hat H$ (the gradient keeps the nominal "
        r"$H$), lets the timers $\tau_c$, $\tau_g$ run at the rates $-1 + \kappa_c$, $-1 + \kappa_g$, resets "
        r"$\tau_g$ to $\tau_{g,\mathrm{comp}} + \theta_{\mathrm{comp}}$ and $\tau_c$ into "
        r"$[\tau_{c,\min} + \theta_{\min}, \tau_{c,\max} + \theta_{\max}]$. For this problem:"
    )
    lines = [rf"\item {line}" for line in perturbation_latex(analysis)]
    return "\n".join([text, r"\begin{itemize}", *lines, r"\end{itemize}"])


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _problem_name(analysis: ProblemAnalysis) -> str:
    """The problem's name in titles (``problem`` when the file gives none)."""
    return analysis.problem.name or "problem"


def _write_tables(analysis: ProblemAnalysis, out: Path) -> list[Path]:
    """The constants, verdict, check and (with a design) design tables, written to ``out``."""
    main = analysis.main_sampling
    tables = [
        _write(out / "constants.tex", constants_table(analysis.constants.to_dict())),
        _write(out / "verdicts.tex", verdict_table({s.value: r for s, r in analysis.checks.items()})),
        _write(out / f"check_{main.value}.tex", check_table(analysis.checks[main])),
    ]
    if analysis.design is not None:
        tables.append(_write(out / "design.tex", design_table(analysis.design.to_dict())))
    return tables


def _write_figures(analysis: ProblemAnalysis, out: Path) -> list[Path]:
    """The error, arc and rate figures, the perturbed error and the design trade-off where they apply."""
    c, main, problem = analysis.constants, analysis.main_sampling, analysis.problem
    name = _problem_name(analysis)
    nominal = {rf"$\mathcal{{H}}_{{FO}}$, {s.sampling.value}": s.arc for s in analysis.simulations if not s.perturbed}
    window = analysis.simulations[0].late_window
    error_title = f"{name}: reset {analysis.options.reset}"
    figures = [plot_error(nominal, c.x_opt, c, out / "error.pdf", title=error_title, late_window=window)]
    main_run = next(s for s in analysis.simulations if s.sampling == main and not s.perturbed)
    arc_title = f"{name}: sampling {main.value}"
    figures.append(
        plot_arc(main_run.arc, c.x_opt, out / "arc.pdf", title=arc_title, u_opt=c.u_opt, input_set=problem.input_set)
    )
    figures.append(plot_bound(analysis.rate_curve, c, out / "rate.pdf", title=name))
    perturbed = [s for s in analysis.simulations if s.perturbed]
    if perturbed:
        runs = {
            rf"$\mathcal{{H}}_{{FO}}$, {main.value}": main_run.arc,
            rf"$\mathcal{{H}}_{{FO}}^{{\iota}}$, {main.value}": perturbed[0].arc,
        }
        reference = frozenset(list(runs)[1:])
        path = out / "perturbed.pdf"
        figures.append(plot_error(runs, c.x_opt, c, path, title=name, reference=reference, late_window=window))
    if analysis.design is not None:
        figures.append(plot_tradeoff(analysis.design, out / "tradeoff.pdf", title=name))
    return figures


def write_report(
    analysis: ProblemAnalysis, directory: str | Path, *, compile_pdf: bool = True, command: str | None = None
) -> ReportFiles:
    """Write ``report.tex`` with its tables and figures to ``directory`` and compile it.

    Parameters
    ----------
    analysis
        The result of :func:`~hfo_analysis.report.analysis.analyse_problem`.
    directory
        Output directory (created if missing).
    compile_pdf
        Run ``pdflatex`` when it is installed (the PDF is skipped, not an error, when it is not).
    command
        The command line that reproduces the report (``hfo report`` passes its own), printed in
        its first section with the toolkit's version and the date.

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
        raise ProblemError(f"directory: {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    tables, figures = _write_tables(analysis, out), _write_figures(analysis, out)
    body = _body(analysis, [p.name for p in tables], [p.name for p in figures], command)
    tex = _write(out / "report.tex", latex_document(body, title=f"hfo report: {_problem_name(analysis)}"))
    pdf = out / compile_latex(tex).name if compile_pdf and pdflatex_available() else None
    return ReportFiles(out, tex, pdf, tuple(tables), tuple(figures))


def _body(analysis: ProblemAnalysis, tables: list[str], figures: list[str], command: str | None) -> str:
    main = latex_escape(analysis.main_sampling.value)
    parts = [
        _FLOAT_PARAMETERS,
        r"\section{Problem}",
        _problem_section(analysis, command),
        r"\section{Summary}",
        _summary_section(analysis),
        r"\clearpage",
        r"\section{Constants of Theorems 1 and 2}",
        r"Table~\ref{tab:constants} lists every constant of Theorems~1 and~2 and how it was obtained.",
        _table("constants.tex", r"Constants of Theorems~1 and~2.\label{tab:constants}"),
        r"\section{Hypotheses}",
        rf"Table~\ref{{tab:check}} checks every hypothesis of Theorems~1 and~2 under \texttt{{{main}}} sampling "
        r"(the value of $y_s$ at an input change, which the paper leaves open), with the number each rests on.",
        _table(
            f"check_{analysis.main_sampling.value}.tex",
            rf"Every hypothesis under \texttt{{{main}}} sampling.\label{{tab:check}}",
            r"\small",
        ),
        r"\clearpage",
        r"\section{The sharp closed-loop verdict and simulations}",
        "Between input changes the sampled output is held, so the inner iterations of one input period "
        "compose to a recursion in the inputs; its behaviour over every admissible number of inner "
        r"iterations decides convergence (Table~\ref{tab:verdicts}, one row per sampling semantics). "
        "Exact event-driven simulations (closed-form event times, matrix-exponential flows) show the "
        r"error with the bounds of Theorems 1 and 2 and the radius $r$ (Figures~\ref{fig:error} and~\ref{fig:arc}); "
        r"Figure~\ref{fig:rate} shows how the decay rate $\rho'$ of the bound was chosen.",
        _table(
            "verdicts.tex",
            r"The sharp closed-loop verdict per sampling semantics (the evidence of each is in "
            r"Appendix~\ref{sec:evidence}).\label{tab:verdicts}",
        ),
        _figure(
            "error.pdf",
            r"$\|x - \tilde x\|$ under each sampling semantics, with the bounds of Theorems 1 and 2.\label{fig:error}",
        ),
        _figure("arc.pdf", rf"The hybrid arc under \texttt{{{main}}} sampling (jumps dashed).\label{{fig:arc}}"),
        _figure(
            "rate.pdf",
            r"The radius $r$ and the constant $M$ as functions of the decay rate $\rho'$.\label{fig:rate}",
        ),
    ]
    if "perturbed.pdf" in figures:
        parts += [
            r"\section{The perturbed system}\label{sec:perturbed}",
            _perturbed_section(analysis),
            _figure(
                "perturbed.pdf",
                r"Nominal $\mathcal H_{FO}$ and perturbed $\mathcal H_{FO}^\iota$ (bounds of the nominal system, "
                r"for reference).",
            ),
        ]
    if "design.tex" in tables:
        parts += [
            r"\section{Pre-feedback design (Remark 5 of the paper)}",
            r"A gain $K$ with $u = v + Kx$ changes the plant to $(A + BK, B)$; Table~\ref{tab:design} gives the "
            rf"design with the smallest {_design_kind(analysis)} radius $r$, Figure~\ref{{fig:tradeoff}} the "
            "explored gains.",
            _table(
                "design.tex",
                rf"The pre-feedback design with the smallest {_design_kind(analysis)} $r$.\label{{tab:design}}",
            ),
            _figure("tradeoff.pdf", r"Radius versus closed-loop decay rate of the explored gains.\label{fig:tradeoff}"),
        ]
    elif analysis.design_error is not None:
        parts += [r"\section{Pre-feedback design}", latex_escape(analysis.design_error)]
    parts += [r"\clearpage", r"\appendix", _data_section(analysis), _evidence_section(analysis)]
    return "\n\n".join(parts)


def _design_kind(analysis: ProblemAnalysis) -> str:
    """``certified`` only for a design whose radius is certified and to which Theorem 1 applies."""
    design = analysis.design
    applies = design.to_dict()["theorem1_applies"]
    return "certified" if design.certified and applies else "computed (not a proven bound)"


def _evidence_section(analysis: ProblemAnalysis) -> str:
    """Appendix: the evidence of each closed-loop verdict, in full."""
    details = verdict_details({s.value: r for s, r in analysis.checks.items()})
    lines = [r"\section{Evidence of the closed-loop verdicts}\label{sec:evidence}", r"\begin{itemize}"]
    return "\n".join([*lines, *[rf"\item {detail}" for detail in details], r"\end{itemize}"])
