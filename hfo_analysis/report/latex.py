"""LaTeX tables of the constants, hypotheses, designs and sweeps, and a small pdflatex driver.

Every table function is pure: it takes the dictionary of the matching ``to_dict()`` (the JSON
object of ``hfo constants``, ``hfo check``, ``hfo design``, or the rows of ``hfo sweep``) and
returns LaTeX source, a booktabs ``tabular`` (or, with ``floating=True``, a ``table`` float with
its caption and label). The tables need ``booktabs``, ``array`` and ``amsmath`` (all in Debian's
``texlive-latex-base`` / ``texlive-latex-recommended``); :func:`latex_document` loads them.

Conventions
-----------
* Numbers have ``digits`` significant figures (4 by default); very large or small magnitudes
  are written ``$1.23\\times 10^{-5}$``; rates carry ``s^{-1}`` and times ``s``.
* ``$^{\\dagger}$`` marks a *certified* number: verified in exact rational or ball arithmetic. A
  certified upper bound (M, ||B||, d_U, r) is printed rounded *up* and the certified decay rate
  rho' rounded *down*, so the printed numbers are themselves a valid certificate.
* ``$^{\\ast}$`` marks an estimate (a sampled value, not a bound); unmarked numbers are floating
  point evaluations or problem data.
* Without ``floating=True`` a caption and a label are kept as ``% caption:`` and ``% label:``
  comment lines above the ``tabular`` (a bare ``tabular`` cannot hold them).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ProblemError, SolverError
from ..hypotheses import STATEMENTS
from ..provenance import CONSTANTS_PROVENANCE
from ..rounding import Rounding, rounded_decimal

__all__ = [
    "CERTIFIED_MARK",
    "ESTIMATE_MARK",
    "latex_escape",
    "latex_number",
    "math_number",
    "latex_vector",
    "matrix_block",
    "vector_cell",
    "plain_math",
    "constants_table",
    "check_table",
    "design_table",
    "sweep_table",
    "verdict_table",
    "verdict_details",
    "latex_document",
    "pdflatex_available",
    "compile_latex",
]

#: Superscript marking a certified number (verified in exact rational / ball arithmetic).
CERTIFIED_MARK = r"\dagger"
#: Superscript marking an estimate (sampled, not a bound).
ESTIMATE_MARK = r"\ast"

SECONDS = r"\mathrm{s}"
PER_SECOND = r"\mathrm{s}^{-1}"

_CERTIFIED_NOTE = (
    rf"${{}}^{{{CERTIFIED_MARK}}}$ certified: verified in exact rational / ball arithmetic (bounds rounded outward)"
)
_ESTIMATE_NOTE = rf"${{}}^{{{ESTIMATE_MARK}}}$ estimate: sampled, not a bound"

_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": r"\ensuremath{<}",
    ">": r"\ensuremath{>}",
    "|": r"\ensuremath{|}",
}
_ESCAPE_PATTERN = re.compile("|".join(re.escape(char) for char in _ESCAPES))
_BAD_LABEL = re.compile(r"[\\{}%#~^$\n]")

#: List separator in math mode that lets a long vector wrap in a p-column.
_COMMA = r",\allowbreak\ "

# Column widths: the tables fit a 16 cm text width (latex_document's 2.5 cm margins).
_P = r">{\raggedright\arraybackslash}p{%s}"


# -- cells -----------------------------------------------------------------------------------------


def latex_escape(text: Any) -> str:
    r"""Escape text for LaTeX's text mode (``\ & % $ # _ { } ~ ^ < > |``).

    Parameters
    ----------
    text
        Any value; it is converted with ``str`` first.

    Examples
    --------
    >>> latex_escape("tau_min = 50% & ~1")
    'tau\\_min = 50\\% \\& \\textasciitilde{}1'
    """
    return _ESCAPE_PATTERN.sub(lambda match: _ESCAPES[match.group(0)], str(text))


def _shorten(text: str, max_chars: int | None) -> str:
    """``text`` cut at a word boundary to at most ``max_chars`` characters, then typeset (:func:`plain_math`)."""
    if max_chars is None or len(text) <= max_chars:
        return plain_math(text)
    cut = text[:max_chars].rsplit(" ", 1)[0].rstrip(" ,;:")
    return plain_math(cut) + r"~\dots"


def _as_float(value: Any) -> float | None:
    """``value`` as a float (JSON's ``"inf"``/``"nan"`` strings included), ``None`` if it is none."""
    if value is None:
        return None
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return None
    return float(value)


def math_number(value: Any, digits: int = 4, rounding: Rounding = "nearest") -> str:
    r"""The number as math-mode source without the ``$`` (LaTeX and matplotlib's mathtext).

    ``value``, ``digits`` and ``rounding`` are as in :func:`latex_number`; ``None`` and NaN give
    ``\mathrm{NaN}``.

    Examples
    --------
    >>> math_number(1.8765e16, 3), math_number(0.98254, rounding="down")
    ('1.88\\times 10^{16}', '0.9825')
    """
    if isinstance(value, bool | np.bool_):
        raise TypeError("a boolean is not a number")
    if isinstance(value, int | np.integer):
        return f"{int(value)}"
    number = _as_float(value)
    if number is None or math.isnan(number):
        return r"\mathrm{NaN}"
    if math.isinf(number):
        return r"\infty" if number > 0 else r"-\infty"
    if number == 0:
        return "0"
    rounded = rounded_decimal(number, digits, rounding)
    exponent = rounded.adjusted()
    if -4 <= exponent < digits:
        text = f"{rounded:f}"
        return text.rstrip("0").rstrip(".") if "." in text else text
    mantissa = f"{rounded.scaleb(-exponent):f}"
    mantissa = mantissa.rstrip("0").rstrip(".") if "." in mantissa else mantissa
    return rf"{mantissa}\times 10^{{{exponent}}}"


def latex_number(
    value: Any, digits: int = 4, *, unit: str | None = None, mark: str | None = None, rounding: Rounding = "nearest"
) -> str:
    r"""A number as a LaTeX cell: ``$-3.292$``, ``$1.23\times 10^{-5}$``, ``$\infty$``, ``---``.

    Parameters
    ----------
    value
        A float or int (numpy scalars and JSON's ``"inf"``/``"nan"`` strings accepted); ``None``
        gives ``---`` and a boolean ``yes``/``no``.
    digits
        Significant figures.
    unit
        Math-mode unit appended after a thin space, e.g. ``r"\mathrm{s}^{-1}"``.
    mark
        Math-mode superscript after the number, e.g. :data:`CERTIFIED_MARK`.
    rounding
        ``"nearest"`` (half to even), ``"up"`` (for a printed upper bound) or ``"down"`` (for a
        printed lower bound), at the last printed digit.

    Examples
    --------
    >>> latex_number(101.6665, rounding="up"), latex_number(-1.23456e-5), latex_number(None)
    ('$101.7$', '$-1.235\\times 10^{-5}$', '---')
    """
    if value is None:
        return "---"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    body = math_number(value, digits, rounding)
    if mark:
        body += f"{{}}^{{{mark}}}"
    if unit:
        body += rf"\,{unit}"
    return f"${body}$"


def latex_vector(values: Any, digits: int = 4, *, max_entries: int = 6) -> str:
    r"""A vector as ``$(a, b, c)$``, or a matrix with more than one row as an amsmath ``bmatrix``.

    A single-row matrix (a gain K with m = 1) is written ``$[a, b, c]$``. Rows and vectors longer
    than ``max_entries`` are cut with ``\dots``, matrices with more rows with ``\vdots``.
    """
    array = np.asarray(values, dtype=float)

    def entries(row: Any, separator: str) -> str:
        cells = [math_number(v, digits) for v in np.ravel(row)]
        if len(cells) > max_entries:
            cells = cells[: max_entries - 1] + [r"\dots"]
        return separator.join(cells)

    if array.ndim == 2 and array.shape[0] > 1 and array.shape[1] > 1:
        rows = [entries(row, " & ") for row in array]
        if len(rows) > max_entries:
            rows = rows[: max_entries - 1] + [r"\vdots"]
        rows = r" \\ ".join(rows)
        return rf"$\begin{{bmatrix}} {rows} \end{{bmatrix}}$"
    if array.ndim == 2 and array.shape[0] == 1:
        return "$[" + entries(array, _COMMA) + "]$"
    return "$(" + entries(array, _COMMA) + ")$"


#: Vectors with at most this many entries are printed in full (they wrap); longer ones are summarised.
FULL_VECTOR = 16


def vector_cell(values: Any, digits: int = 4, name: str = "v") -> str:
    r"""A vector in full (it wraps) when it has at most :data:`FULL_VECTOR` entries, else its size and norms.

    Examples
    --------
    >>> vector_cell([1.0, 2.0])
    '$(1,\\allowbreak\\ 2)$'
    """
    array = np.ravel(np.asarray(values, dtype=float))
    if array.size <= FULL_VECTOR:
        return latex_vector(array, digits, max_entries=FULL_VECTOR)
    norm, peak = math_number(np.linalg.norm(array), digits), math_number(np.max(np.abs(array)), digits)
    return rf"${array.size}$ entries, $\|{name}\| = {norm}$, $\max_i |{name}_i| = {peak}$"


def _complex_list(pairs: Iterable[Sequence[float]], digits: int = 4, unit: str | None = None) -> str:
    """Eigenvalues given as (re, im) pairs, conjugate pairs written once as ``a \\pm b\\mathrm{i}``."""
    pairs = [(float(re_), float(im)) for re_, im in pairs]
    cells = []
    for re_, im in pairs:
        if im < 0 and (re_, -im) in pairs:
            continue
        text = math_number(re_, digits)
        if im:
            text += (r" \pm " if (re_, -im) in pairs else (" + " if im > 0 else " - ")) + (
                math_number(abs(im), digits) + r"\mathrm{i}"
            )
        cells.append(text)
    return "$" + _COMMA.join(cells) + (rf"\,{unit}" if unit else "") + "$"


def _yes_no(value: bool | None, undecided: str = "undecided") -> str:
    return {True: "yes", False: r"\textbf{no}", None: undecided}[None if value is None else bool(value)]


# -- plain text of the checks as LaTeX -------------------------------------------------------------

#: Identifiers of the plain-text details (``hfo check``) and their math-mode form.
_SYMBOLS = {
    "gamma": r"\gamma",
    "mu_u": r"\lambda_{\min}(Q_u)",
    "rho": r"\rho",
    "rho'": r"\rho'",
    "ell": r"\ell",
    "eta": r"\eta",
    "kappa": r"\kappa",
    "kappa_c": r"\kappa_c",
    "kappa_g": r"\kappa_g",
    "theta": r"\theta",
    "delta": r"\delta",
    "eps": r"\varepsilon",
    "epsilon": r"\varepsilon",
    "mu": r"\mu",
    "mu*": r"\mu^*",
    "tau_c": r"\tau_c",
    "tau_g": r"\tau_g",
    "tau_comp": r"\tau_{g,\mathrm{comp}}",
    "tau_min": r"\tau_{c,\min}",
    "tau_max": r"\tau_{c,\max}",
    "d_U": r"d_{\mathcal U}",
    "Pi_U": r"\Pi_{\mathcal U}",
    "Qu": "Q_u",
    "Qy": "Q_y",
    "U": r"\mathcal U",
    "u*": "u^*",
    "x*": "x^*",
    "x_tilde": r"\tilde x",
    "u_tilde": r"\tilde u",
    "x_opt": r"\tilde x",
    "u_opt": r"\tilde u",
    "A_hat": r"\hat A",
    "B_hat": r"\hat B",
    "H_hat": r"\hat H",
    "y_s": "y_s",
    "G1": "G_1",
    "G2": "G_2",
    "R": r"\mathbb R",
    "inf": r"\infty",
    "lambda_max": r"\lambda_{\max}",
    "lambda_min": r"\lambda_{\min}",
}
#: One-letter names that are mathematics in the details ("a" and "s", the article and the unit, are not).
_LETTERS = frozenset("ABCDFHIJKLMPQTenmpqjktuxyz")
_OPERATORS = {"<=": r"\le", ">=": r"\ge", "!=": r"\ne"}
_MATH_PUNCTUATION = frozenset("()[],-+/=<>")
_TOKEN = re.compile(
    r"(?P<space>\s+)|(?P<norm>\|\|)|(?P<op><=|>=|!=)|(?P<number>\d+(?:\.\d+)?(?:e[-+]?\d+)?)"
    r"|(?P<word>[A-Za-z][A-Za-z0-9_]*'?\*?)|(?P<group>\^\()|(?P<other>.)"
)


#: Inline math longer than this many characters may break after its commas (long count patterns).
_BREAKABLE_MATH = 40


def _join_math(pieces: list[str]) -> str:
    """Math pieces joined, with a space where a control word would run into a letter."""
    text = ""
    for piece in pieces:
        if re.search(r"\\[A-Za-z]+$", text) and piece[:1].isalpha():
            text += " "
        text += piece
    return text.strip()


def plain_math(text: str) -> str:
    r"""A plain-text detail (``hfo check``) as LaTeX: its formulas in math mode, its words escaped.

    Runs of symbols, numbers and operators (``gamma^2 L^2 <= 1``, ``||e^(At)||``) become one
    ``$...$`` group: ``^(...)`` an exponent, ``||`` a norm, ``<=`` ``\le``, ``3 x 0.05`` a product and
    the paper's names (gamma, mu_u, tau_min, U, ...) their symbols; everything else is text,
    escaped by :func:`latex_escape`.

    Examples
    --------
    >>> plain_math("q = 1 - 2 gamma mu_u + gamma^2 L^2 is not in (0, 1), see Lemma 3")
    '$q = 1 - 2 \\gamma \\lambda_{\\min}(Q_u) + \\gamma^2 L^2$ is not in $(0, 1)$, see Lemma $3$'
    """
    out: list[str] = []
    run: list[str] = []
    words: list[str] = []
    depth = 0
    previous = ""
    for match in _TOKEN.finditer(text):
        kind, token = match.lastgroup or "other", match.group(0)
        if kind == "space":
            (run if run else words).append(" ")
            continue
        math, depth = _token_math(kind, token, run, depth, previous)
        if math is None:
            if run:
                _flush_math(run, depth, out, words)
                depth = 0
            words.append(token)
        else:
            if not run:
                out.append(latex_escape("".join(words)))
                words.clear()
            run.append(math)
        previous = token
    if run:
        _flush_math(run, depth, out, words)
    out.append(latex_escape("".join(words)))
    return "".join(out)


def _token_math(kind: str, token: str, run: list[str], depth: int, previous: str) -> tuple[str | None, int]:
    """The math-mode form of one token of :func:`plain_math` (``None``: text) and the new ``^(`` depth.

    ``run`` is the math run so far, ``depth`` the open ``^(...)`` groups, ``previous`` the last token.
    """
    if kind == "number":
        return ("{" + token + "}" if run and run[-1] == "^" and len(token) > 1 else token), depth
    if kind == "norm":
        return r"\|", depth
    if kind == "op":
        return _OPERATORS[token], depth
    if kind == "group":
        return ("^{", depth + 1) if run else (None, depth)
    if kind == "word":
        if token in _SYMBOLS:
            return _SYMBOLS[token], depth
        if token == "x" and previous[:1].isdigit():
            return r"\times", depth
        return (token if depth or (len(token) == 1 and token in _LETTERS) else None), depth
    if token == ")" and depth:
        return "}", depth - 1
    if token == "^" and run:
        return "^", depth
    if token in ")]":
        opening = "(" if token == ")" else "["
        return (token if run and run.count(opening) > run.count(token) else None), depth
    if token in _MATH_PUNCTUATION and (run or token not in ","):
        return token, depth
    return None, depth


def _flush_math(run: list[str], depth: int, out: list[str], words: list[str]) -> None:
    """End the math run of :func:`plain_math`: close its ``depth`` groups, append it to ``out``, empty it.

    Trailing spaces and openers (``,``, ``(``, ``[``, ``-``) go back to the text ``words``; a run of
    punctuation only is text.
    """
    trailing: list[str] = []
    while run and (run[-1].isspace() or run[-1] in (",", "(", "[", "-")) and depth == 0:
        trailing.append(run.pop())
    run.extend("}" * depth)
    body = _join_math(run)
    if body and any(piece not in _MATH_PUNCTUATION and not piece.isspace() for piece in run):
        if len(body) > _BREAKABLE_MATH:  # a long list of numbers may break after its commas
            body = body.replace(", ", r",\allowbreak ")
        out.append(f"${body}$")
    elif body:
        out.append(latex_escape(body))
    words.extend(reversed(trailing))
    run.clear()


# -- table assembly --------------------------------------------------------------------------------


def _tabular(
    colspec: str, header: Sequence[str], rows: Sequence[Sequence[str]], notes: Sequence[str], what: str
) -> str:
    """A booktabs tabular with notes in ``\\footnotesize`` below the bottom rule."""
    lines = [
        f"% hfo_analysis: {what}; needs \\usepackage{{booktabs,array,amsmath}}",
        f"\\begin{{tabular}}{{{colspec}}}",
        r"\toprule",
        " & ".join(header) + r" \\",
        r"\midrule",
    ]
    lines += [" & ".join(row) + r" \\" for row in rows]
    lines.append(r"\bottomrule")
    columns = len(header)
    lines += [rf"\multicolumn{{{columns}}}{{@{{}}l}}{{\footnotesize {note}}} \\" for note in notes]
    lines.append(r"\end{tabular}")
    return "\n".join(lines)


def _wrap(tabular: str, caption: str | None, label: str | None, floating: bool) -> str:
    """The tabular, in a ``table`` float with caption and label, or with them as comments.

    Raises
    ------
    ProblemError
        If ``label`` holds a character that ends or breaks ``\\label{...}``.
    """
    if label and _BAD_LABEL.search(label):
        raise ProblemError(f"label: expected a LaTeX label key without \\ {{ }} % # ~ ^ $, found {label!r}")
    if floating:
        lines = [r"\begin{table}[htbp]", r"\centering"]
        if caption:
            lines.append(rf"\caption{{{caption}}}")
        if label:
            lines.append(rf"\label{{{label}}}")
        return "\n".join([*lines, tabular, r"\end{table}"]) + "\n"
    comments = [f"% caption: {' '.join(caption.splitlines())}"] if caption else []
    comments += [f"% label: {label}"] if label else []
    return "\n".join([*comments, tabular]) + "\n"


def _notes(rows: Sequence[Sequence[str]]) -> list[str]:
    """The notes explaining the marks that occur in ``rows``."""
    text = "".join("".join(row) for row in rows)
    notes = []
    if CERTIFIED_MARK in text:
        notes.append(_CERTIFIED_NOTE)
    if ESTIMATE_MARK in text:
        notes.append(_ESTIMATE_NOTE)
    return notes


def _certified(value: Any, certified: bool, digits: int, *, unit: str | None = None, lower: bool = False) -> str:
    """A certified upper (or, with ``lower``, lower) bound, rounded outward and marked; else plain."""
    if not certified:
        return latex_number(value, digits, unit=unit)
    return latex_number(value, digits, unit=unit, mark=CERTIFIED_MARK, rounding="down" if lower else "up")


def _decay_rows(d: Mapping[str, Any], digits: int, matrix: str) -> list[list[str]]:
    """The rows rho', M and M (sampled) of ||e^{matrix t}|| <= M e^{-rho' t}, shared by two tables."""
    certified = bool(d["M_certified"])
    ratio = math_number(d["rho_used"] / d["rho"], digits)
    return [
        [
            r"$\rho'$",
            _certified(d["rho_used"], certified, digits, unit=PER_SECOND, lower=True),
            rf"decay rate of the bound, minimises $r$ ($\rho'/\rho = {ratio}$)",
        ],
        [
            r"$M$",
            _certified(d["M"], certified, digits),
            rf"$\|e^{{{matrix}t}}\| \le M e^{{-\rho' t}}$: Lyapunov SDP, $P$ "
            + ("verified in exact rationals" if certified else "not verified"),
        ],
        [
            r"$M$ (sampled)",
            latex_number(d["M_sampled"], digits, mark=ESTIMATE_MARK),
            rf"$\max_t \|e^{{{matrix}t}}\| e^{{\rho' t}}$ on a grid: lower bound of the best $M$",
        ],
    ]


def _quantity_table(
    rows: Sequence[Sequence[str]],
    widths: tuple[str, str],
    what: str,
    caption: str | None,
    label: str | None,
    floating: bool,
) -> str:
    """A Quantity / Value / Method table with the notes of its marks."""
    colspec = f"@{{}}l{_P % widths[0]}{_P % widths[1]}@{{}}"
    return _wrap(_tabular(colspec, ["Quantity", "Value", "Method"], rows, _notes(rows), what), caption, label, floating)


# -- closed-loop verdicts ------------------------------------------------------------------------------


def verdict_table(
    checks: Mapping[str, Mapping[str, Any]],
    *,
    caption: str | None = None,
    label: str | None = None,
    floating: bool = False,
) -> str:
    """The sharp closed-loop verdict under each sampling semantics, side by side.

    The evidence column gives, for a divergent loop, the spectral radius per input period of the
    divergent admissible solution (floating point) and, for a loop proved to converge, the exact
    global contraction factor per input period (certified, rounded up); otherwise ``---``. The
    detail of each verdict (:func:`verdict_details`) is long: the report puts it in an appendix.

    Parameters
    ----------
    checks
        Sampling name -> ``check_hypotheses(problem, sampling=...).to_dict()``.
    caption, label, floating
        As in :func:`constants_table`.
    """
    rows = []
    for sampling, report in checks.items():
        verdict = _verdict(sampling, report)
        value = verdict.get("value") or {}
        counts = value.get("iteration_counts") or []
        witness, contraction = value.get("witness"), value.get("global_contraction")
        lower, upper = value.get("rate_lower"), value.get("rate_upper")
        if verdict["holds"] is False and witness is not None:
            evidence = "expands by " + latex_number(witness["spectral_radius_per_period"])
        elif verdict["holds"] is True and contraction is not None:
            evidence = "contracts by at most " + _certified(contraction, True, 4)
        elif lower is not None:
            evidence = f"rate in [{latex_number(lower)}, {latex_number(math.inf if upper is None else upper)}]"
        else:
            evidence = "---"
        rows.append(
            [
                rf"\texttt{{{latex_escape(sampling)}}}",
                _yes_no(verdict["holds"]),
                "$" + ", ".join(str(k) for k in counts) + "$" if counts else "---",
                evidence,
            ]
        )
    tabular = _tabular(
        "@{}llll@{}",
        ["sampling", "converges", "$k$ per period", "factor per input period"],
        rows,
        _notes(rows),
        "sharp closed-loop verdicts",
    )
    return _wrap(tabular, caption, label, floating)


def _verdict(sampling: str, report: Mapping[str, Any]) -> Mapping[str, Any]:
    """The ``closed_loop_convergence`` check of one report."""
    verdict = next((c for c in report["checks"] if c["id"] == "closed_loop_convergence"), None)
    if verdict is None:
        raise ProblemError(f"verdict table: the {sampling!r} report has no closed_loop_convergence check")
    return verdict


def verdict_details(checks: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The detail of each sharp closed-loop verdict as LaTeX (:func:`plain_math`), one per sampling."""
    return [plain_math(_verdict(sampling, report)["detail"]) for sampling, report in checks.items()]


# -- constants -------------------------------------------------------------------------------------


def constants_table(
    data: Mapping[str, Any],
    *,
    digits: int = 4,
    caption: str | None = None,
    label: str | None = None,
    floating: bool = False,
) -> str:
    r"""The constants of Theorems 1 and 2, one row each with its value and how it was obtained.

    Parameters
    ----------
    data
        ``compute_constants(problem).to_dict()`` (or the JSON of ``hfo constants``).
    digits
        Significant figures.
    caption, label
        LaTeX source, inserted verbatim (a ``% caption:`` / ``% label:`` comment unless ``floating``).
    floating
        Wrap the tabular in a ``table`` float.

    Returns
    -------
    str
        LaTeX source. Rows: the optimum (ũ, x̃) of problem (4); rho = min |Re lambda(A)| and whether its
        eigenvalues are defective; the rate rho' and M with ||e^{At}|| <= M e^{-rho' t} (certified
        by a Lyapunov matrix verified in exact rationals); the sampled supremum of
        ||e^{At}|| e^{rho' t}; ||B||; d_U; L of Theorem 1; lambda_min(Qu); gamma; q of Lemma 3; the sound
        factor ||I - gamma Qu||; ell of Assumption 2; the timing; the radii r (above Theorem 1),
        r_proof (the limit of the bound of Theorem 1), r_global (Theorem 2), r_sound and
        r_any_input = M ||B|| d_U / rho'.
    """
    rows = [
        *_optimum_rows(data, digits),
        *_plant_rows(data, digits),
        *_gain_rows(data, digits),
        *_timing_rows(data, digits),
        *_radius_rows(data, digits),
    ]
    return _quantity_table(rows, ("3.4cm", "7.6cm"), "constants", caption, label, floating)


def _proven(d: Mapping[str, Any], key: str) -> bool:
    """``key`` is present and its provenance says certified (no provenance: not certified)."""
    return key in d and bool(d.get("provenance", {}).get(key, {}).get("certified", False))


def _bound(d: Mapping[str, Any], key: str, digits: int, certified: bool = True) -> str:
    """The certified upper bound of ``key`` if there is one (rounded up, marked), else its float."""
    upper = f"{key}_certified_upper"
    certified = certified and _proven(d, upper)
    return _certified(d[upper] if certified else d[key], certified, digits)


def _provenance_row(symbol: str, value: str, key: str) -> list[str]:
    """A row whose method is the provenance text of ``key`` (:data:`CONSTANTS_PROVENANCE`)."""
    return [symbol, value, plain_math(CONSTANTS_PROVENANCE[key])]


def _optimum_rows(d: Mapping[str, Any], g: int) -> list[list[str]]:
    """The optimum (u tilde, x tilde) of problem (4)."""
    return [
        _provenance_row(r"$\tilde u$", vector_cell(d["u_opt"], g, r"\tilde u"), "u_opt"),
        _provenance_row(r"$\tilde x$", vector_cell(d["x_opt"], g, r"\tilde x"), "x_opt"),
    ]


def _plant_rows(d: Mapping[str, Any], g: int) -> list[list[str]]:
    """rho, the slowest eigenvalue, the decay bound of e^{At}, ||B|| and d_U."""
    return [
        [
            r"$\rho$",
            latex_number(d["rho"], g, unit=PER_SECOND),
            r"$\min_i |\mathrm{Re}\,\lambda_i(A)|$, LAPACK eigenvalues",
        ],
        [
            r"slowest $\lambda(A)$",
            "defective" if d["defective"] else "semisimple",
            f"algebraic multiplicity {d['algebraic_multiplicity']}, geometric {d['geometric_multiplicity']} (SVD rank)",
        ],
        *_decay_rows(d, g, "A"),
        _provenance_row(r"$\|B\|$", _bound(d, "norm_B", g), "norm_B_certified_upper"),
        [
            r"$d_{\mathcal U}$",
            _bound(d, "d_U", g),
            r"diameter of $\mathcal U$, "
            + ("closed form (exact)" if d["d_U_exact"] else "upper bound")
            + ("" if _proven(d, "d_U_certified_upper") else ", not verified"),
        ],
    ]


def _gain_rows(d: Mapping[str, Any], g: int) -> list[list[str]]:
    """L, lambda_min(Qu), gamma, q of Lemma 3 and the sound contraction factor."""
    q_ok = "yes" if d["q_in_unit_interval"] else r"\textbf{no}"
    return [
        _provenance_row(r"$L$", latex_number(d["L"], g), "L"),
        _provenance_row(r"$\lambda_{\min}(Q_u)$", latex_number(d["mu_u"], g), "mu_u"),
        [
            r"$\gamma$",
            latex_number(d["gamma"], g),
            rf"data; the paper asks $\gamma < 2/(\lambda_{{\min}}(Q_u)+L) = {math_number(d['gamma_max_paper'], g)}$",
        ],
        [
            r"$q$",
            latex_number(d["q"], g),
            rf"$1 - 2\gamma\lambda_{{\min}}(Q_u) + \gamma^2L^2$ (Lemma 3); in $(0,1)$: {q_ok} "
            rf"(iff $\gamma < 2\lambda_{{\min}}(Q_u)/L^2 = {math_number(d['gamma_max_q'], g)}$)",
        ],
        [
            r"$\|I - \gamma Q_u\|$",
            latex_number(d["contraction_factor"], g),
            rf"sound contraction per gradient step, $y_s$ held ($\sqrt q = {math_number(d['sqrt_q'], g)}$)",
        ],
    ]


def _timing_rows(d: Mapping[str, Any], g: int) -> list[list[str]]:
    """ell of Assumption 2 and the timing data."""
    return [
        [
            r"$\ell$",
            latex_number(d["ell"], g),
            r"largest $\ell$ with $\ell\,\tau_{g,\mathrm{comp}} \le \tau_{c,\min}$ (Ass. 2)",
        ],
        [r"$\tau_{g,\mathrm{comp}}$", latex_number(d["tau_comp"], g, unit=SECONDS), "data"],
        [r"$\tau_{c,\min}$", latex_number(d["tau_min"], g, unit=SECONDS), "data"],
        [r"$\tau_{c,\max}$", latex_number(d["tau_max"], g, unit=SECONDS), "data"],
    ]


def _radius_rows(d: Mapping[str, Any], g: int) -> list[list[str]]:
    """The radii r, r_proof, r_global, r_sound, r_any_input and whether Theorem 1 applies."""
    r_cert = bool(d["r_certified"])

    def radius(key: str) -> str:
        return _bound(d, key, g, certified=r_cert)

    return [
        [
            r"$r$",
            radius("r"),
            r"Theorem 1, with $e^{-\rho'\tau_{c,\min}}$ as defined"
            + ("" if r_cert else r"; \textbf{radii not certified}"),
        ],
        [r"$r_{\mathrm{proof}}$", radius("r_proof"), r"with $e^{-\rho'\tau_{c,\max}}$, as the proof supports"],
        [r"$r_{\mathrm{global}}$", radius("r_global"), r"Theorem 2, $e^{-2\rho'\tau_{c,\max}}$"],
        [
            r"$r_{\mathrm{sound}}$",
            radius("r_sound"),
            r"sound factor $\min(1, \|I-\gamma Q_u\|)^{\ell}$ for $q^{\ell/2}$",
        ],
        [
            r"$r_{\mathrm{any}}$",
            radius("r_any_input"),
            r"$M\|B\|d_{\mathcal U}/\rho'$: what any input sequence in $\mathcal U$ gives",
        ],
        [
            "Theorem 1",
            "applies" if d["theorem1_applies"] else r"\textbf{does not apply}",
            "its hypotheses hold"
            if d["theorem1_applies"]
            else "a hypothesis fails (check table): the radii are formulas only",
        ],
    ]


# -- check -----------------------------------------------------------------------------------------

#: A readable statement of each hypothesis id of :func:`hfo_analysis.hypotheses.check_hypotheses`.
CHECK_STATEMENTS = {check_id: statement.latex for check_id, statement in STATEMENTS.items()}


def check_table(
    data: Mapping[str, Any],
    *,
    detail_chars: int | None = None,
    caption: str | None = None,
    label: str | None = None,
    floating: bool = False,
) -> str:
    """Every hypothesis: a readable statement and its id, holds / fails / undecided, the detail.

    Parameters
    ----------
    data
        ``check_hypotheses(problem, ...).to_dict()`` (or the JSON of ``hfo check``).
    detail_chars
        Details longer than this are cut at a word and end in ``\\dots`` (``None``, the default:
        never; the column wraps).
    caption, label, floating
        As in :func:`constants_table`.
    """
    rows = []
    for check in data["checks"]:
        statement = CHECK_STATEMENTS.get(check["id"], latex_escape(check["id"].replace("_", " ")))
        status = {True: "holds", False: r"\textbf{fails}", None: r"\textit{undecided}"}[check["holds"]]
        applicable = check["holds"] is not None or check["id"] in data.get("not_holding", [check["id"]])
        status = status if applicable else r"\textit{not applicable}"
        rows.append(
            [
                rf"{statement} \newline {{\footnotesize\texttt{{{latex_escape(check['id'])}}}}}",
                status,
                rf"\footnotesize {_shorten(check['detail'], detail_chars)}",
            ]
        )
    verdict = "every hypothesis holds" if data["all_hold"] else "not every hypothesis holds"
    notes = [f"sampling = {latex_escape(data['sampling'])}, case3 = {latex_escape(data['case3'])}: {verdict}"]
    tabular = _tabular(
        f"@{{}}{_P % '4.6cm'}l{_P % '8.7cm'}@{{}}", ["Hypothesis", "Status", "Detail"], rows, notes, "check"
    )
    return _wrap(tabular, caption, label, floating)


# -- design ----------------------------------------------------------------------------------------


def design_table(
    data: Mapping[str, Any],
    *,
    digits: int = 4,
    caption: str | None = None,
    label: str | None = None,
    floating: bool = False,
) -> str:
    """A pre-feedback design u = K x + v (Remark 5 of the paper): K, poles, certified r, rho', M, eta.

    A gain with more than :data:`INLINE_ENTRIES` entries is summarised by its size and norm (the
    report prints it in full in its appendix, :func:`matrix_block`).

    Parameters
    ----------
    data
        ``design_prefeedback(problem, eta, method=...).to_dict()`` (or the JSON of ``hfo design``).
    digits, caption, label, floating
        As in :func:`constants_table`.
    """
    d, g = data, digits
    r_cert = bool(d["r_certified"])
    method = {"place": "pole placement", "lqr": "LQR weight sweep", "lyapunov": "Lyapunov-gain SDP"}.get(
        d["design_method"], "best certified of the Lyapunov-gain SDP, LQR, gradient and pole-placement families"
    )
    if d.get("family"):
        family = latex_escape(d["family"]).replace("+", r"+\allowbreak{}")
        method += rf" and their refinements, chosen: \texttt{{{family}}}"
    if not r_cert:
        how = r"$r$ not certified"
    else:
        how = r"certified $r \le \eta$" if d["achieved"] else r"certified $r > \eta$"
    if not d["theorem1_applies"]:
        how += r"; Theorem~1 does not apply to the pre-fed problem: $r$ is no proven radius"
    rows = [
        [r"$\eta$", latex_number(d["eta"], g), "target radius"],
        [r"$K$", _gain_cell(d["K"], g), f"{method}; pre-fed plant $(A + BK, B)$"],
        [r"$\lambda(A + BK)$", _complex_list(d["poles"], g), "poles of the pre-fed plant"],
        [r"$\rho$", latex_number(d["rho"], g, unit=PER_SECOND), r"$\min_i |\mathrm{Re}\,\lambda_i(A + BK)|$"],
        *_decay_rows(d, g, "(A+BK)"),
        [r"$L$", latex_number(d["L"], g), r"$\lambda_{\max}(Q_u + H_K^\top Q_y H_K)$ of the pre-fed plant"],
        [r"$q$", latex_number(d["q"], g), "in $(0,1)$: " + _yes_no(d["q_in_unit_interval"])],
        [
            r"$r$",
            _certified(d["r_certified_upper"] if r_cert else d["r"], r_cert, g),
            "Theorem 1 radius of the pre-fed problem, ball arithmetic" + ("" if r_cert else " (NOT certified)"),
        ],
        [
            r"$r$ (open loop)",
            latex_number(d.get("r_open_loop"), g),
            "without pre-feedback (floating point)" if d.get("r_open_loop") is not None else "$A$ not Hurwitz",
        ],
        [r"$r_{\mathrm{any}}$", latex_number(d["r_any_input"], g), r"floor $M\|B\|d_{\mathcal U}/\rho'$"],
        ["achieved", _yes_no(d["achieved"]), how],
        ["Theorem 1", "applies" if d["theorem1_applies"] else r"\textbf{does not apply}", "to the pre-fed problem"],
        [
            "search",
            f"${d['screen_evaluations']}$ / ${d['certified_evaluations']}$",
            "gains screened / certified",
        ],
    ]
    return _quantity_table(rows, ("5.2cm", "6.4cm"), "design", caption, label, floating)


#: Matrices with more entries than this are summarised in a table cell (size and norm).
INLINE_ENTRIES = 6


def _gain_cell(values: Any, digits: int) -> str:
    """A gain as a vector or matrix if it is small, else its size and spectral norm."""
    array = np.atleast_2d(np.asarray(values, dtype=float))
    if array.size <= INLINE_ENTRIES:
        return latex_vector(values, digits)
    rows, columns = array.shape
    return rf"${rows}\times {columns}$, $\|K\| = {math_number(np.linalg.norm(array, 2), digits)}$ (appendix)"


def matrix_block(values: Any, digits: int = 6) -> str:
    r"""A vector or matrix in full as display math (``bmatrix``), for the report's appendix."""
    array = np.atleast_2d(np.asarray(values, dtype=float))
    rows = r" \\ ".join(" & ".join(math_number(v, digits) for v in row) for row in array)
    return rf"\begin{{bmatrix}} {rows} \end{{bmatrix}}"


# -- sweep -----------------------------------------------------------------------------------------

#: Column headers of sweep keys (matched on the last dotted component of a key).
SWEEP_HEADERS = {
    "gamma": r"$\gamma$",
    "tau_min": r"$\tau_{c,\min}$ (s)",
    "tau_max": r"$\tau_{c,\max}$ (s)",
    "tau_comp": r"$\tau_{g,\mathrm{comp}}$ (s)",
    "eta": r"$\eta$",
    "kappa_c": r"$\kappa_c$",
    "kappa_g": r"$\kappa_g$",
    "theta_comp": r"$\theta_{\mathrm{comp}}$",
    "theta_min": r"$\theta_{\min}$",
    "theta_max": r"$\theta_{\max}$",
    "mu": r"$\mu$",
    "delta_A": r"$\delta_A$",
    "delta_B": r"$\delta_B$",
    "delta_H": r"$\delta_H$",
}
_RESULT_COLUMNS = {
    "asymptotic_error": "error",
    "fixed_point_error": "error",
    "r": "$r$",
    "hurwitz": "Hurwitz",
    "closed_loop_convergence": "converges",
}


_ERROR_NOTES = {
    "simulate": r"error (simulate): $\max \|x - \tilde x\|$ over the last $\tau_{c,\max}$ of the simulation",
    "worst-case": "error (worst-case): the worst asymptotic error",
}


def _sweep_cell(value: Any, digits: int) -> str:
    if value is None or isinstance(value, bool | np.bool_):
        return latex_number(value)
    if isinstance(value, int | float | np.integer | np.floating):
        return latex_number(value, digits)
    if isinstance(value, list | tuple | np.ndarray):
        return latex_vector(value, digits)
    return latex_escape(value)


def sweep_table(
    rows: Sequence[Mapping[str, Any]],
    keys: Sequence[str],
    *,
    digits: int = 4,
    message_chars: int | None = 60,
    caption: str | None = None,
    label: str | None = None,
    floating: bool = False,
) -> str:
    """One row per sweep point: the swept keys, then error, r, hurwitz, closed-loop convergence.

    Parameters
    ----------
    rows
        The rows of ``hfo_analysis.sweep.run_sweep``: ``row[key]`` for every swept key, plus
        ``what``, ``error``, ``r``, ``hurwitz``, ``closed_loop_convergence``, ``status``, ``message``.
    keys
        The swept keys, in the order of the columns (as given to the sweep).
    digits
        Significant figures.
    message_chars
        A failed point's message is cut to this length (a ``status`` column appears only if a
        point failed).
    caption, label, floating
        As in :func:`constants_table`.
    """
    results = [key for key in _RESULT_COLUMNS if any(row.get(key) is not None for row in rows)]
    failed = any(row.get("status", "ok") != "ok" for row in rows)
    header = [SWEEP_HEADERS.get(key.rsplit(".", 1)[-1], rf"\texttt{{{latex_escape(key)}}}") for key in keys]
    header += [_RESULT_COLUMNS[key] for key in results] + (["status"] if failed else [])
    body = []
    for row in rows:
        cells = [_sweep_cell(row.get(key), digits) for key in keys]
        for key in results:
            value = row.get(key)
            if key in ("hurwitz", "closed_loop_convergence"):
                cells.append("---" if value is None and row.get("status", "ok") != "ok" else _yes_no(value))
            else:
                cells.append(latex_number(value, digits))
        if failed:
            status = latex_escape(row.get("status", "ok"))
            if row.get("message"):
                status += r": \footnotesize " + _shorten(str(row["message"]), message_chars)
            cells.append(status)
        body.append(cells)
    whats = sorted({str(row["what"]) for row in rows if row.get("what") is not None})
    notes = [f"{len(rows)} points" + (f", what = {latex_escape(', '.join(whats))}" if whats else "")]
    if {"asymptotic_error", "fixed_point_error"} & set(results):
        notes += [_ERROR_NOTES[what] for what in whats if what in _ERROR_NOTES]
    colspec = "@{}" + "l" * (len(header) - (1 if failed else 0)) + (_P % "4.5cm" if failed else "") + "@{}"
    tabular = _tabular(colspec, header, body, notes, "sweep")
    return _wrap(tabular, caption, label, floating)


# -- documents and pdflatex ------------------------------------------------------------------------


def latex_document(body: str, title: str | None = None) -> str:
    r"""A minimal ``article`` around ``body``, loading what the tables and figures need.

    The preamble loads ``amsmath``, ``amssymb``, ``booktabs``, ``array``, ``graphicx`` (for
    ``\includegraphics``), ``float`` (figures placed ``[H]``) and ``geometry`` (2.5 cm margins), all in Debian's
    ``texlive-latex-base`` / ``texlive-latex-recommended``.

    Parameters
    ----------
    body
        LaTeX source of the document's body.
    title
        Plain text (it is escaped), set as an unnumbered heading at the top.
    """
    lines = [
        r"\documentclass[11pt]{article}",
        r"\usepackage[margin=2.5cm]{geometry}",
        r"\usepackage{amsmath,amssymb}",
        r"\usepackage{booktabs,array}",
        r"\usepackage{graphicx,float}",
        r"\begin{document}",
    ]
    if title:
        lines.append(rf"\section*{{{latex_escape(title)}}}")
    return "\n".join([*lines, body.rstrip("\n"), r"\end{document}"]) + "\n"


def pdflatex_available() -> bool:
    """True iff ``pdflatex`` is on the PATH."""
    return shutil.which("pdflatex") is not None


def compile_latex(tex_path: str | Path, runs: int = 2, timeout: float = 120.0) -> Path:
    """Compile a .tex file with ``pdflatex -interaction=nonstopmode -halt-on-error`` in its directory.

    Parameters
    ----------
    tex_path
        The document; the .pdf, .log and .aux files go beside it.
    runs
        Number of pdflatex passes (2 resolves references).
    timeout
        Seconds allowed per pass.

    Returns
    -------
    Path
        The .pdf file.

    Raises
    ------
    SolverError
        If pdflatex is missing, times out, or fails: the message quotes the log's first ``!`` line.
    """
    tex_path = Path(tex_path).resolve()
    if not pdflatex_available():
        raise SolverError("pdflatex not found on the PATH (Debian: apt-get install texlive-latex-recommended)")
    if not tex_path.is_file():
        raise SolverError(f"compile_latex: {tex_path} does not exist")
    command = ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", tex_path.name]
    log = tex_path.with_suffix(".log")
    for _ in range(max(1, runs)):
        try:
            process = subprocess.run(command, cwd=tex_path.parent, capture_output=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            raise SolverError(f"pdflatex on {tex_path.name} took longer than {timeout:g} s") from None
        if process.returncode != 0:
            text = log.read_text(errors="replace") if log.is_file() else process.stdout.decode(errors="replace")
            first = next((line for line in text.splitlines() if line.startswith("!")), "no '!' line in the log")
            raise SolverError(f"pdflatex failed on {tex_path.name}: {first.strip()} (see {log})")
    return tex_path.with_suffix(".pdf")
