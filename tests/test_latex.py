"""LaTeX tables (hfo_analysis.report.latex) and ``hfo table``: numbers parsed back from the cells
equal the ``--json`` numbers of ``hfo constants``/``check``/``design`` (and independent numpy
computations) at the printed precision; every table compiles with pdflatex; escaping; bad input."""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import SECTION6

from hfo_analysis import ProblemError, SolverError
from hfo_analysis.cli import main
from hfo_analysis.hypotheses import check_hypotheses
from hfo_analysis.report import (
    check_table,
    compile_latex,
    constants_table,
    design_table,
    latex_document,
    latex_escape,
    latex_number,
    latex_vector,
    plain_math,
    sweep_table,
    verdict_details,
    verdict_table,
)
from hfo_analysis.report.latex import CHECK_STATEMENTS

needs_pdflatex = pytest.mark.skipif(
    shutil.which("pdflatex") is None, reason="pdflatex not installed (Debian: texlive-latex-recommended)"
)
DAGGER, AST = r"{}^{\dagger}", r"{}^{\ast}"


# -- helpers ---------------------------------------------------------------------------------------


def hfo_json(*args: str) -> dict:
    """Run ``hfo ARGS --json`` in this process; check exit 0; return the JSON object."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main([*args, "--json"]) == 0
    return json.loads(out.getvalue())


def body_rows(latex: str) -> list[list[str]]:
    """The cells of the rows between \\midrule and \\bottomrule."""
    body = latex.split("\\midrule\n", 1)[1].split("\\bottomrule", 1)[0]
    return [[cell.strip() for cell in line.removesuffix(" \\\\").split(" & ")] for line in body.splitlines()]


def key_values(latex: str) -> dict[str, str]:
    """Quantity -> Value cell of a three-column Quantity/Value/Method table."""
    return {row[0]: row[1] for row in body_rows(latex)}


def parse_number(cell: str) -> float:
    """A number cell written by latex_number back to a float (marks and units dropped)."""
    text = cell.strip().strip("$")
    for piece in (DAGGER, AST, r"\,\mathrm{s}^{-1}", r"\,\mathrm{s}"):
        text = text.replace(piece, "")
    text = re.sub(r"\\times 10\^\{(-?\d+)\}", r"e\1", text)
    return float(text.replace(r"\infty", "inf"))


def parse_list(cell: str) -> list[float]:
    """A list cell ``$(a,\\allowbreak\\ b)$``, ``$[a, ...]$`` or ``$a, b$`` (real poles) back to floats."""
    inner = cell.strip().strip("$").strip("()[]")
    return [float(part) for part in inner.split(r",\allowbreak\ ")]


def nearest(value: float, digits: int = 4) -> float:
    """``value`` at ``digits`` significant figures, by Python's own formatting."""
    return float(f"{value:.{digits}g}")


def unit_in_last_place(value: float, digits: int = 4) -> float:
    return 10.0 ** (math.floor(math.log10(abs(value))) - digits + 1)


def assert_upper(cell: str, value: float) -> None:
    """A certified upper bound: marked, at least ``value``, and at most one printed digit above it."""
    assert DAGGER in cell, cell
    printed = parse_number(cell)
    assert value <= printed <= value + unit_in_last_place(value) * 1.000001, (cell, value)
    assert abs(printed - nearest(value)) <= unit_in_last_place(value) * 1.000001


def assert_lower(cell: str, value: float) -> None:
    """A certified lower bound (the rate rho'): marked, at most ``value``, within one printed digit."""
    assert DAGGER in cell, cell
    printed = parse_number(cell)
    assert value - unit_in_last_place(value) * 1.000001 <= printed <= value, (cell, value)


def compile_in_document(tmp_path, body: str, name: str) -> str:
    """Compile ``body`` in latex_document; return the log (and check the pdf exists)."""
    tex = tmp_path / f"{name}.tex"
    tex.write_text(latex_document(body, title=f"{name} table"))
    pdf = compile_latex(tex)
    assert pdf.is_file() and pdf.stat().st_size > 1000
    return tex.with_suffix(".log").read_text(errors="replace")


# -- module fixtures: each command once ------------------------------------------------------------


@pytest.fixture(scope="module")
def constants_json() -> dict:
    return hfo_json("constants", str(SECTION6))


@pytest.fixture(scope="module")
def check_json() -> dict:
    return hfo_json("check", str(SECTION6))


@pytest.fixture(scope="module")
def verdicts_json(section6) -> dict:
    """{sampling: check_hypotheses(...).to_dict()} of Section VI, as ``hfo report`` builds it."""
    return {s: check_hypotheses(section6, sampling=s).to_dict() for s in ("pre_jump", "post_jump", "measured")}


@pytest.fixture(scope="module")
def design_json() -> dict:
    return hfo_json("design", str(SECTION6), "--eta", "5")


@pytest.fixture(scope="module")
def design_table_json() -> dict:
    return hfo_json("table", str(SECTION6), "--kind", "design", "--eta", "5")


# -- numbers and escaping --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "kwargs", "expected"),
    [
        (101.6665012, {"rounding": "up"}, "$101.7$"),
        (101.6665012, {"rounding": "down"}, "$101.6$"),
        (101.6665012, {}, "$101.7$"),
        (1.4098454, {"rounding": "up"}, "$1.41$"),
        (-1.23456e-5, {}, r"$-1.235\times 10^{-5}$"),
        (3.2882575e18, {}, r"$3.288\times 10^{18}$"),
        (123456.0, {}, r"$1.235\times 10^{5}$"),
        (9.99996, {}, "$10$"),
        (0.0009766, {}, "$0.0009766$"),
        (0.0, {}, "$0$"),
        (3, {}, "$3$"),
        (np.float64(0.35), {}, "$0.35$"),
        (float("inf"), {}, r"$\infty$"),
        ("-inf", {}, r"$-\infty$"),
        (float("nan"), {}, r"$\mathrm{NaN}$"),
        (None, {}, "---"),
        (True, {}, "yes"),
        (
            0.98254239,
            {"unit": r"\mathrm{s}^{-1}", "mark": r"\dagger", "rounding": "down"},
            r"$0.9825{}^{\dagger}\,\mathrm{s}^{-1}$",
        ),
        (0.15, {"digits": 2, "unit": r"\mathrm{s}"}, r"$0.15\,\mathrm{s}$"),
    ],
)
def test_latex_number(value, kwargs, expected):
    assert latex_number(value, **kwargs) == expected


def test_latex_vector_cuts_long_rows_and_columns():
    assert latex_vector(np.arange(8.0), max_entries=4) == r"$(0,\allowbreak\ 1,\allowbreak\ 2,\allowbreak\ \dots)$"
    matrix = latex_vector(np.arange(20.0).reshape(5, 4), max_entries=3)
    assert matrix == r"$\begin{bmatrix} 0 & 1 & \dots \\ 4 & 5 & \dots \\ \vdots \end{bmatrix}$"


def test_latex_number_outward_rounding_brackets_the_value():
    rng = np.random.default_rng(7)
    for value in 10.0 ** rng.uniform(-8, 12, size=300) * rng.choice([-1, 1], size=300):
        up, down = parse_number(latex_number(value, rounding="up")), parse_number(latex_number(value, rounding="down"))
        assert down <= value <= up
        assert up - down <= unit_in_last_place(value) * 1.000001
        assert abs(parse_number(latex_number(value)) - nearest(value)) <= 1e-12 * abs(value)


@pytest.mark.parametrize(
    ("text", "escaped"),
    [
        ("tau_min", r"tau\_min"),
        ("50%", r"50\%"),
        ("A & B", r"A \& B"),
        ("#1", r"\#1"),
        ("e^(At)", r"e\textasciicircum{}(At)"),
        ("~1", r"\textasciitilde{}1"),
        ("a\\b", r"a\textbackslash{}b"),
        ("{x}", r"\{x\}"),
        ("$5", r"\$5"),
        (
            "||x|| <= 1 > 0",
            r"\ensuremath{|}\ensuremath{|}x\ensuremath{|}\ensuremath{|} \ensuremath{<}= 1 \ensuremath{>} 0",
        ),
    ],
)
def test_latex_escape(text, escaped):
    assert latex_escape(text) == escaped


@needs_pdflatex
def test_escaped_text_compiles_and_reads_back(tmp_path):
    text = r"a_b 50% & #1 ~x ^y \z <a> |b| {c} $d"
    compile_in_document(tmp_path, latex_escape(text), "escape")
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext not installed")
    extracted = subprocess.run(["pdftotext", "escape.pdf", "-"], cwd=tmp_path, capture_output=True, text=True).stdout
    # OT1 draws _ as a rule and ~ ^ as accents (not extractable); the other characters come back.
    for fragment in ("50% & #1", r"\z <a> |b| {c} $d"):
        assert fragment in extracted


@needs_pdflatex
def test_compile_latex_reports_the_first_error_line(tmp_path):
    tex = tmp_path / "bad.tex"
    tex.write_text(latex_document(r"\undefinedcommandxyz"))
    with pytest.raises(SolverError, match=r"pdflatex failed on bad.tex: ! Undefined control sequence"):
        compile_latex(tex)


# -- constants -------------------------------------------------------------------------------------


def test_constants_table_numbers_match_json_and_numpy(constants_json, section6):
    c = constants_json
    cells = key_values(constants_table(c))
    assert parse_number(cells[r"$\rho$"]) == nearest(c["rho"])
    assert cells[r"$\rho$"].endswith(r"\,\mathrm{s}^{-1}$")
    assert_lower(cells[r"$\rho'$"], c["rho_used"])
    assert_upper(cells["$M$"], c["M"])
    assert AST in cells["$M$ (sampled)"] and parse_number(cells["$M$ (sampled)"]) == nearest(c["M_sampled"])
    assert_upper(cells[r"$\|B\|$"], c["norm_B_certified_upper"])
    assert_upper(cells[r"$d_{\mathcal U}$"], c["d_U_certified_upper"])
    for key, symbol in (
        ("L", "$L$"),
        ("mu_u", r"$\lambda_{\min}(Q_u)$"),
        ("gamma", r"$\gamma$"),
        ("q", "$q$"),
        ("contraction_factor", r"$\|I - \gamma Q_u\|$"),
    ):
        assert DAGGER not in cells[symbol]
        assert parse_number(cells[symbol]) == nearest(c[key]), key
    assert parse_number(cells[r"$\ell$"]) == c["ell"]
    for key, symbol in (("tau_comp", r"$\tau_{g,\mathrm{comp}}$"), ("tau_min", r"$\tau_{c,\min}$")):
        assert parse_number(cells[symbol]) == nearest(c[key]) and cells[symbol].endswith(r"\,\mathrm{s}$")
    for key, symbol in (("r", "$r$"), ("r_proof", r"$r_{\mathrm{proof}}$"), ("r_any_input", r"$r_{\mathrm{any}}$")):
        assert_upper(cells[symbol], c[f"{key}_certified_upper"])
    assert parse_list(cells[r"$\tilde x$"]) == [nearest(v) for v in c["x_opt"]]
    assert cells["Theorem 1"] == r"\textbf{does not apply}"

    # independent numpy values of the Section VI example, at the printed precision
    plant, objective = section6.plant, section6.objective
    H = -plant.Psi @ np.linalg.solve(plant.A, plant.B)
    independent = {
        r"$\rho$": np.min(np.abs(np.linalg.eigvals(plant.A).real)),
        "$L$": np.linalg.eigvalsh(objective.Qu + H.T @ objective.Qy @ H)[-1],
        r"$\lambda_{\min}(Q_u)$": np.linalg.eigvalsh(objective.Qu)[0],
        r"$\|B\|$": np.linalg.norm(plant.B, 2),
        r"$d_{\mathcal U}$": 10.0,
    }
    for symbol, value in independent.items():
        assert parse_number(cells[symbol]) == pytest.approx(value, rel=unit_in_last_place(value) / value), symbol
    gamma, mu, L = section6.algorithm.gamma, independent[r"$\lambda_{\min}(Q_u)$"], independent["$L$"]
    assert parse_number(cells["$q$"]) == nearest(1 - 2 * gamma * mu + gamma**2 * L**2)


def test_constants_table_marks_and_method_column(constants_json):
    latex = constants_table(constants_json)
    rows = body_rows(latex)
    assert all(len(row) == 3 and row[2] for row in rows), "every row says how its number was obtained"
    assert r"certified: verified in exact rational / ball arithmetic" in latex
    assert "estimate: sampled, not a bound" in latex
    assert latex.count(r"\begin{tabular}") == 1 and r"\begin{table}" not in latex and r"\toprule" in latex


def test_constants_table_marks_only_what_is_certified(make_random_problem, monkeypatch):
    from hfo_analysis.constants import compute_constants
    from hfo_analysis.sets import DiameterBracket, Polytope

    # a polytope whose d_U has no exact certificate (as when its LP duals cannot be made exact)
    uncertified = DiameterBracket(0.0, float("inf"), False, "not certified")
    monkeypatch.setattr(Polytope, "certified_diameter", lambda self: uncertified)
    data = compute_constants(make_random_problem(3, "polytope")).to_dict()
    assert not data["r_certified"] and not data["provenance"]["d_U_certified_upper"]["certified"]
    rows = {row[0]: row for row in body_rows(constants_table(data))}
    for symbol, key in (("$r$", "r"), (r"$r_{\mathrm{sound}}$", "r_sound"), (r"$d_{\mathcal U}$", "d_U")):
        assert DAGGER not in rows[symbol][1] and parse_number(rows[symbol][1]) == nearest(data[key]), symbol
    assert "radii not certified" in rows["$r$"][2] and "not verified" in rows[r"$d_{\mathcal U}$"][2]
    assert_upper(rows["$M$"][1], data["M"])  # M is still certified
    assert_upper(rows[r"$\|B\|$"][1], data["norm_B_certified_upper"])


def test_constants_table_without_provenance_marks_no_bound(constants_json):
    """A dict without provenance (hand-made, older JSON) must not have ||B|| or d_U marked certified."""
    data = {key: value for key, value in constants_json.items() if key != "provenance"}
    cells = key_values(constants_table(data))
    for symbol, key in ((r"$\|B\|$", "norm_B"), (r"$d_{\mathcal U}$", "d_U"), ("$r$", "r")):
        assert DAGGER not in cells[symbol] and parse_number(cells[symbol]) == nearest(data[key]), symbol


# -- check -----------------------------------------------------------------------------------------


def test_check_table_lists_every_hypothesis(check_json):
    rows = body_rows(check_table(check_json))
    assert len(rows) == len(check_json["checks"])
    status = {True: "holds", False: r"\textbf{fails}", None: r"\textit{undecided}"}
    for row, check in zip(rows, check_json["checks"], strict=True):
        assert check["id"] in CHECK_STATEMENTS, f"no readable statement for {check['id']}"
        assert row[0].startswith(CHECK_STATEMENTS[check["id"]])
        assert rf"\texttt{{{latex_escape(check['id'])}}}" in row[0]
        applicable = check["holds"] is not None or check["id"] in check_json["not_holding"]
        assert row[1] == (status[check["holds"]] if applicable else r"\textit{not applicable}")
        detail = row[2].removeprefix(r"\footnotesize ")
        assert detail == plain_math(check["detail"])  # in full: no truncation by default
    short = body_rows(check_table(check_json, detail_chars=40))
    assert any(row[2].endswith(r"~\dots") for row in short)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            "q = 1 - 2 gamma mu_u + gamma^2 L^2 = 1.1447",
            r"$q = 1 - 2 \gamma \lambda_{\min}(Q_u) + \gamma^2 L^2 = 1.1447$",
        ),
        ("no finite M gives ||e^(At)|| <= M e^(-rho t)", r"no finite $M$ gives $\|e^{At}\| \le M e^{-\rho t}$"),
        ("ell = 3: 3 x tau_comp = 0.15", r"$\ell = 3$: $3 \times \tau_{g,\mathrm{comp}} = 0.15$"),
        ("(smallest eigenvalue 0.08)", r"(smallest eigenvalue $0.08$)"),
        ("pre_jump: see Remark 5", r"pre\_jump: see Remark $5$"),
    ],
)
def test_plain_details_become_mathematics(text, expected):
    assert plain_math(text) == expected


def test_every_detail_is_typeset_without_ascii_mathematics(check_json, verdicts_json):
    details = [c["detail"] for c in check_json["checks"]]
    details += [c["detail"] for report in verdicts_json.values() for c in report["checks"]]
    for detail in details:
        latex = plain_math(detail)
        assert latex.count("$") % 2 == 0, latex
        text = "".join(latex.split("$")[0::2])  # outside math
        for ascii_math in ("<=", ">=", "^", "||", "gamma", "mu_u", "tau_min", "tunerho", "initconds", "ensuremath"):
            assert ascii_math not in text, (ascii_math, latex)


def test_cli_check_table_with_post_jump(tmp_path):
    result = hfo_json("table", str(SECTION6), "--kind", "check", "--sampling", "post_jump")
    assert result["kind"] == "check" and result["path"] is None
    assert result["data"]["sampling"] == "post_jump"
    rows = {row[0].split(r"\texttt{")[1].split("}")[0]: row for row in body_rows(result["latex"])}
    verdict = next(c for c in result["data"]["checks"] if c["id"] == "closed_loop_convergence")
    assert verdict["holds"] is True and rows[r"closed\_loop\_convergence"][1] == "holds"
    assert rows[r"q\_unit\_interval"][1] == r"\textbf{fails}"
    assert "sampling = post\\_jump" in result["latex"]


# -- closed-loop verdicts --------------------------------------------------------------------------


def test_verdict_table_cells_follow_the_verdicts(verdicts_json, section6):
    from hfo_analysis.convergence import closed_loop_verdict

    rows = body_rows(verdict_table(verdicts_json))
    assert [row[0] for row in rows] == [r"\texttt{pre\_jump}", r"\texttt{post\_jump}", r"\texttt{measured}"]
    converges = {True: "yes", False: r"\textbf{no}", None: "undecided"}
    for row, (sampling, report) in zip(rows, verdicts_json.items(), strict=True):
        verdict = next(c for c in report["checks"] if c["id"] == "closed_loop_convergence")
        assert verdict["holds"] is closed_loop_verdict(section6, sampling).holds  # independent call
        assert row[1] == converges[verdict["holds"]]
        assert row[2] == "$" + ", ".join(str(k) for k in verdict["value"]["iteration_counts"]) + "$"
        assert len(row) == 4  # the long detail is verdict_details', for an appendix
    assert verdict_details(verdicts_json) == [
        plain_math(next(c for c in r["checks"] if c["id"] == "closed_loop_convergence")["detail"])
        for r in verdicts_json.values()
    ]
    # Section VI: pre_jump and measured diverge (a witness), post_jump converges (Figure 1)
    value = {
        s: next(c for c in verdicts_json[s]["checks"] if c["id"] == "closed_loop_convergence")["value"]
        for s in verdicts_json
    }
    for index, sampling in ((0, "pre_jump"), (2, "measured")):
        radius = value[sampling]["witness"]["spectral_radius_per_period"]
        assert radius > 1 and rows[index][3].startswith("expands by ") and DAGGER not in rows[index][3]
        assert parse_number(rows[index][3].removeprefix("expands by ")) == nearest(radius)
    contraction = value["post_jump"]["global_contraction"]
    assert contraction < 1 and rows[1][3].startswith("contracts by at most ")
    assert_upper(rows[1][3].removeprefix("contracts by at most "), contraction)
    # the exact ratio over all of U is at least the spectral radius of the slowest periodic solution
    assert contraction >= value["post_jump"]["witness"]["spectral_radius_per_period"] - 1e-12
    assert "bounds rounded outward" in verdict_table(verdicts_json)


def test_verdict_table_and_labels_reject_bad_input(verdicts_json, constants_json):
    report = verdicts_json["post_jump"]
    without = {**report, "checks": [c for c in report["checks"] if c["id"] != "closed_loop_convergence"]}
    with pytest.raises(ProblemError, match="'post_jump' report has no closed_loop_convergence check"):
        verdict_table({"post_jump": without})
    with pytest.raises(ProblemError, match=r"label: expected a LaTeX label key .* found 'a%b'"):
        constants_table(constants_json, label="a%b", floating=True)
    one_line = constants_table(constants_json, caption="two\nlines")
    assert one_line.startswith("% caption: two lines\n% hfo_analysis:")


# -- design ----------------------------------------------------------------------------------------


def test_design_table_numbers_match_json(design_json, design_table_json):
    d = design_json
    assert design_table_json["data"]["r_certified_upper"] == d["r_certified_upper"]
    latex = design_table_json["latex"]
    assert latex == design_table(design_table_json["data"])
    cells = key_values(latex)
    assert parse_number(cells[r"$\eta$"]) == 5.0
    assert parse_list(cells["$K$"]) == [nearest(k) for k in np.ravel(d["K"])]
    real_parts = [
        float(part.split(r" \pm ")[0]) for part in cells[r"$\lambda(A + BK)$"].strip("$").split(r",\allowbreak\ ")
    ]
    assert real_parts == [nearest(re) for re, im in d["poles"] if im >= 0]  # conjugate pairs written once
    assert_upper(cells["$r$"], d["r_certified_upper"])
    assert_upper(cells["$M$"], d["M"])
    assert_lower(cells[r"$\rho'$"], d["rho_used"])
    assert parse_number(cells[r"$\rho$"]) == nearest(min(-re for re, _ in d["poles"]))
    assert parse_number(cells["$q$"]) == nearest(d["q"]) and parse_number(cells["$L$"]) == nearest(d["L"])
    assert parse_number(cells["$r$ (open loop)"]) == nearest(d["r_open_loop"])
    assert cells["achieved"] == (r"\textbf{no}" if not d["achieved"] else "yes")
    assert not d["achieved"] and parse_number(cells["$r$"]) > 5.0


def matrix_design(design_json: dict) -> dict:
    """The design dict with a 2 x 3 gain and a complex pole pair (m > 1)."""
    return {
        **design_json,
        "K": [[1.0, -2.5, 3.0], [4.0, 5.0, -6.25]],
        "poles": [[-1.0, 2.0], [-1.0, -2.0], [-3.0, 0.0]],
    }


def test_design_table_matrix_gain_and_complex_poles(design_json):
    latex = design_table(matrix_design(design_json))
    assert r"\begin{bmatrix} 1 & -2.5 & 3 \\ 4 & 5 & -6.25 \end{bmatrix}" in latex
    poles = next(line for line in latex.splitlines() if line.startswith(r"$\lambda(A + BK)$ & "))
    assert poles.split(" & ")[1] == r"$-1 \pm 2\mathrm{i},\allowbreak\ -3$"


def test_design_table_summarises_a_large_gain(design_json):
    """A 3 x 8 gain does not fit the Value column: its size and spectral norm (by numpy) instead."""
    K = np.arange(24.0).reshape(3, 8) - 11.5
    latex = design_table({**design_json, "K": K.tolist()})
    cell = next(line for line in latex.splitlines() if line.startswith("$K$ & ")).split(" & ")[1]
    assert cell.startswith(r"$3\times 8$, $\|K\| = ") and "bmatrix" not in cell
    assert parse_number(cell.split(" = ")[1].split("$")[0]) == nearest(np.linalg.norm(K, 2))


# -- sweep -----------------------------------------------------------------------------------------

HAND_ROWS = [
    {
        "algorithm.gamma": 0.05,
        "timing.tau_max": 0.2,
        "what": "simulate",
        "asymptotic_error": 8.09e-15,
        "r": 91.74,
        "hurwitz": True,
        "closed_loop_convergence": None,
        "status": "ok",
        "message": None,
    },
    {
        "algorithm.gamma": 0.35,
        "timing.tau_max": 0.1,
        "what": "simulate",
        "asymptotic_error": None,
        "r": None,
        "hurwitz": False,
        "closed_loop_convergence": False,
        "status": "failed",
        "message": "timing: expected tau_min <= tau_max, 100% & #1",
    },
]


def test_sweep_table_from_rows():
    latex = sweep_table(HAND_ROWS, ["algorithm.gamma", "timing.tau_max"])
    header = latex.split("\\toprule\n", 1)[1].split(" \\\\", 1)[0].split(" & ")
    assert header == [r"$\gamma$", r"$\tau_{c,\max}$ (s)", "error", "$r$", "Hurwitz", "converges", "status"]
    ok, failed = body_rows(latex)
    assert [parse_number(ok[0]), parse_number(ok[1]), parse_number(ok[2]), parse_number(ok[3])] == [
        0.05,
        0.2,
        8.09e-15,
        91.74,
    ]
    assert ok[4:] == ["yes", "undecided", "ok"]
    assert failed[2:6] == ["---", "---", r"\textbf{no}", r"\textbf{no}"]
    assert failed[6].startswith(r"failed: \footnotesize timing: expected $\tau_{c,\min} \le \tau_{c,\max}")
    assert r"100$\% \& \#$1$" in failed[6]
    assert "2 points, what = simulate" in latex
    # no status column when every point is ok; an all-None result column is left out
    plain = sweep_table([{**HAND_ROWS[0], "asymptotic_error": None}], ["algorithm.gamma", "timing.tau_max"])
    assert "status" not in plain and "error" not in plain.split("\\midrule")[0]


def test_cli_sweep_table_r_matches_constants(constants_json):
    result = hfo_json(
        "table", str(SECTION6), "--kind", "sweep", "--set", "algorithm.gamma=0.05,0.35", "--what", "constants"
    )
    assert result["data"]["keys"] == ["algorithm.gamma"]
    rows = body_rows(result["latex"])
    assert [parse_number(row[0]) for row in rows] == [0.05, 0.35]
    header = result["latex"].split("\\toprule\n", 1)[1].split(" \\\\", 1)[0].split(" & ")
    r_column = header.index("$r$")
    assert [parse_number(row[r_column]) for row in rows] == [nearest(row["r"]) for row in result["data"]["rows"]]
    assert parse_number(rows[1][r_column]) == nearest(constants_json["r"])  # gamma = 0.35 is the file's


# -- compiling -------------------------------------------------------------------------------------


@needs_pdflatex
def test_every_table_compiles_without_overfull_boxes(tmp_path, constants_json, check_json, design_json, verdicts_json):
    tables = {
        "verdicts": verdict_table(verdicts_json, floating=True, caption="Verdicts", label="tab:v"),
        "verdicts-bare": verdict_table(verdicts_json),
        "constants": constants_table(constants_json, floating=True, caption="Constants", label="tab:c"),
        "check": check_table(check_json),
        "design": design_table(design_json),
        "design-matrix": design_table(matrix_design(design_json)),
        "sweep": sweep_table(HAND_ROWS, ["algorithm.gamma", "timing.tau_max"]),
    }
    for name, latex in tables.items():
        log = compile_in_document(tmp_path, latex, name)
        assert "Overfull \\hbox" not in log, name


# -- CLI output and bad input ----------------------------------------------------------------------


def test_cli_writes_a_file_with_float_caption_and_label(tmp_path, capsys):
    out = tmp_path / "constants.tex"
    args = ["table", str(SECTION6), "--kind", "constants", "-o", str(out), "--caption", "Section VI", "--label", "t:c"]
    assert main([*args, "--float"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("wrote the constants table") and str(out) in lines[0]
    text = out.read_text()
    assert text.startswith("\\begin{table}[htbp]\n\\centering\n\\caption{Section VI}\n\\label{t:c}\n")
    assert text.rstrip().endswith("\\end{table}")
    assert main([*args, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["path"] == str(out) and result["latex"] == out.read_text() and result["data"]["ell"] == 3
    assert result["latex"].startswith("% caption: Section VI\n% label: t:c\n")
    assert "\\begin{table}" not in result["latex"] and "\\caption" not in result["latex"]


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--kind", "design"], "--eta is required"),
        (["--kind", "constants", "--eta", "5"], "--eta applies only to --kind design"),
        (["--kind", "check", "--set", "algorithm.gamma=1"], "--set applies only to --kind sweep"),
        (["--kind", "sweep"], "give at least one --set"),
        (["--kind", "sweep", "--set", "algorithm.gamma"], "expected KEY=v1,v2"),
        (["--kind", "constants", "--digits", "0"], "--digits: expected an integer >= 1"),
        (["--kind", "constants", "--label", "tab:c}x"], "label: expected a LaTeX label key"),
        (["--kind", "nonsense"], "invalid choice"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(capsys, args, fragment):
    try:
        status = main(["table", str(SECTION6), *args])
    except SystemExit as stop:  # argparse errors
        status = stop.code
    captured = capsys.readouterr()
    assert status == 2 and captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hfo: error: ") and fragment in lines[0], captured.err
