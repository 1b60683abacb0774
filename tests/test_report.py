"""``hfo report``: the files written, the compiled PDF, the JSON summary against independent computations."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import unicodedata
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SECTION6

from hfo_analysis import load_problem, simulate
from hfo_analysis.cli import main
from hfo_analysis.constants import compute_constants
from hfo_analysis.convergence import closed_loop_verdict
from hfo_analysis.hypotheses import THEOREM1_HYPOTHESES
from hfo_analysis.model import Sampling
from hfo_analysis.report.summary import radius_text
from hfo_analysis.rounding import rounded_decimal

PERTURBED = ROOT / "problems" / "paper_section6_perturbed.toml"

#: A scalar plant with a small step size: every hypothesis of Theorem 1 holds (``hfo check``).
SCALAR = """
name = "scalar-good"

[plant]
A = [[-1.0]]
B = [[1.0]]
Psi = [[1.0]]
d = [0.0]

[objective]
Qu = [[1.0]]
Qy = [[0.1]]
yhat = [2.0]

[input_set]
kind = "box"
lower = [-1.0]
upper = [1.0]

[timing]
tau_comp = 0.05
tau_min = 0.15
tau_max = 0.20

[algorithm]
gamma = 0.1
"""

needs_pdflatex = pytest.mark.skipif(
    shutil.which("pdflatex") is None, reason="pdflatex is not installed: hfo report writes no PDF"
)
needs_poppler = pytest.mark.skipif(
    shutil.which("pdfinfo") is None or shutil.which("pdftotext") is None,
    reason="poppler-utils (pdfinfo, pdftotext) are not installed: the PDF cannot be inspected",
)


def run_report(capsys, *args: str) -> dict:
    """Run ``hfo report ARGS --json``; check exit 0 and an empty stderr; return the JSON object."""
    assert main(["report", *args, "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return json.loads(captured.out)


def run_in_module(tmp_path_factory, problem: Path, name: str) -> tuple[dict, Path]:
    """``hfo report PROBLEM -o DIR --quick --json`` in a subprocess (capsys is function-scoped)."""
    out = tmp_path_factory.mktemp(name) / "report"
    process = subprocess.run(
        [sys.executable, "-m", "hfo_analysis", "report", str(problem), "-o", str(out), "--quick", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert process.returncode == 0, process.stderr
    assert process.stderr == ""
    return json.loads(process.stdout), out


@pytest.fixture(scope="module")
def section6(tmp_path_factory) -> tuple[dict, Path]:
    """The quick report of Section VI: (JSON result, output directory)."""
    return run_in_module(tmp_path_factory, SECTION6, "section6")


@pytest.fixture(scope="module")
def perturbed(tmp_path_factory) -> tuple[dict, Path]:
    """The quick report of the perturbed Section VI example."""
    return run_in_module(tmp_path_factory, PERTURBED, "perturbed")


def pdf_text(pdf: Path) -> str:
    text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], capture_output=True, text=True, check=True).stdout
    return " ".join(unicodedata.normalize("NFC", text).split())  # pdftotext writes A + U+0302 for a hat


def pdf_pages(pdf: Path) -> int:
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, check=True).stdout
    return int(next(line.split()[-1] for line in info.splitlines() if line.startswith("Pages:")))


# -- files -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("fixture", ["section6", "perturbed"])
def test_every_table_and_figure_is_written_and_input(request, fixture):
    result, out = request.getfixturevalue(fixture)
    files = result["files"]
    assert Path(files["tex"]) == out / "report.tex"
    tex = (out / "report.tex").read_text()
    names = {Path(p).name for p in files["tables"]}
    assert names == {"constants.tex", "verdicts.tex", "check_pre_jump.tex"}  # no design table with --quick
    figures = {Path(p).name for p in files["figures"]}
    expected = {"error.pdf", "arc.pdf", "rate.pdf"} | ({"perturbed.pdf"} if fixture == "perturbed" else set())
    assert figures == expected
    for path in [*files["tables"], *files["figures"]]:
        assert Path(path).is_file() and Path(path).stat().st_size > 0
        assert f"{{{Path(path).name}}}" in tex  # \input{...} or \includegraphics{...}
    assert r"\section{The perturbed system}" in tex if fixture == "perturbed" else "perturbed" not in tex


def test_latex_summary_is_typeset(section6):
    _, out = section6
    tex = (out / "report.tex").read_text()
    summary = tex[tex.index(r"\section{Summary}") : tex.index(r"\section{Constants")]
    assert r"$\|x - \tilde x\|$" in summary
    assert r"$q \in (0, 1)$ (Lemma 3)" in summary  # the hypothesis statement, not its id
    assert "||" not in summary and "q_unit_interval" not in summary and "x_tilde" not in summary


# -- PDF -------------------------------------------------------------------------------------------


@needs_pdflatex
@needs_poppler
def test_section6_pdf_pages_and_key_numbers(section6):
    result, out = section6
    pdf = out / "report.pdf"
    assert result["files"]["pdf"] == str(pdf) and pdf.is_file()
    # problem + summary, constants, hypotheses, verdicts + error figure, arc + rate figures, appendices
    assert pdf_pages(pdf) == 7
    text = pdf_text(pdf)
    r = result["constants"]["r_certified_upper"]
    assert f"r ≤ {rounded_decimal(r, 4, 'up')}" in text and f"{r:.6g}" not in text  # one rounding of r everywhere
    assert "hfo report" in text and "hfo_analysis 0.1.0" in text and " UTC " in text  # how to reproduce it
    assert "DESIGN.md" not in text and "tunerho" not in text and "…" not in text and "gammaˆ2" not in text
    assert "Theorem 1 does not apply" in text
    assert "converges under post_jump sampling" in text
    assert "does not converge under pre_jump and measured sampling" in text
    for row in (r"pre.jump no", r"post.jump yes", r"measured no"):  # the verdict table (its \_ has no text)
        assert re.search(row, text)


@needs_pdflatex
@needs_poppler
def test_perturbed_pdf_says_what_the_perturbation_is(perturbed):
    _, out = perturbed
    text = pdf_text(out / "report.pdf")
    section = text[text.index("The perturbed system H") :]
    assert "Â = B̂ = Ĥ = µJ" in section and "µ = 0.1" in section
    assert "κc = −2" in section and "(0.5, 0.5, 0.5)" in section
    assert "µ∗ = 0.3" in section and "inside" in section


# -- JSON summary against independent computations -------------------------------------------------


def test_json_numbers_equal_independent_computations(section6):
    result, _ = section6
    problem = load_problem(SECTION6)
    constants = compute_constants(problem)
    assert result["constants"]["r"] == pytest.approx(constants.radii.r, rel=1e-12)
    assert result["options"]["t_end"] == 10.0 and result["options"]["quick"] is True
    assert result["design"] is None
    runs = {run["sampling"]: run for run in result["simulations"]}
    assert set(runs) == {s.value for s in Sampling}
    for sampling in Sampling:
        check = next(c for c in result["checks"][sampling.value]["checks"] if c["id"] == "closed_loop_convergence")
        assert check["holds"] is closed_loop_verdict(problem, sampling).holds
        arc = simulate(problem, 10.0, sampling=sampling, reset="mid")
        error = arc.error(constants.x_opt)
        late = error[arc.t >= arc.t_final - problem.timing.tau_max]
        run = runs[sampling.value]
        assert run["asymptotic_window"] == pytest.approx(0.2)
        assert run["asymptotic_error_min"] == pytest.approx(np.min(late), rel=1e-9, abs=1e-15)
        assert run["asymptotic_error"] == pytest.approx(np.max(late), rel=1e-9, abs=1e-15)
        assert run["error_final"] == pytest.approx(error[-1], rel=1e-9, abs=1e-15)
        assert run["jumps"] == arc.jumps
    checks = result["checks"]["pre_jump"]["checks"]
    failing = [c["id"] for c in checks if c["id"] in THEOREM1_HYPOTHESES and c["holds"] is not True]
    # rho_semisimple fails too (A is one Jordan block), but Theorem 1 is applied at rho' < rho, where M is finite
    assert result["theorem1_failing"] == failing == ["q_unit_interval"]
    assert next(c for c in checks if c["id"] == "rho_semisimple")["holds"] is False


def test_stdout_summary_is_plain_text_and_says_what_it_means(section6):
    summary = section6[0]["summary"]
    assert summary[0].startswith("Problem paper-section6: n = 4, m = 1")
    assert any("Theorem 1 does NOT apply" in line and "[q_unit_interval]" in line for line in summary)
    assert any(line.startswith("Simulated ||x - x_tilde|| over the last 0.2 s") for line in summary)
    assert summary[-1].startswith("For the loop: with pre_jump sampling it does NOT converge")
    assert all("\\" not in line and "$" not in line for line in summary)


def test_perturbed_json_has_the_margin_and_the_perturbed_run(perturbed):
    result, _ = perturbed
    assert result["margins"]["mu_star"] == pytest.approx(0.3, rel=1e-9)  # 1^T A^-1 1 = -10/3
    assert result["margins"]["scale"] == 0.1
    perturbed_runs = [run for run in result["simulations"] if run["perturbed"]]
    assert [run["sampling"] for run in perturbed_runs] == ["pre_jump"]
    problem = load_problem(PERTURBED)
    arc = simulate(problem, 10.0, sampling="pre_jump", reset="mid", perturbed=True)
    error = arc.error(compute_constants(problem).x_opt)
    assert perturbed_runs[0]["error_final"] == pytest.approx(error[-1], rel=1e-9)
    assert any(line.startswith("Perturbation of H_FO^iota: A_hat = B_hat = H_hat = mu J") for line in result["summary"])


# -- a problem where Theorem 1 applies; --no-pdf ---------------------------------------------------


def test_theorem1_holds_summary_and_no_pdf(tmp_path, capsys):
    path = tmp_path / "scalar.toml"
    path.write_text(SCALAR)
    assert main(["check", str(path), "--json"]) == 0
    checks = json.loads(capsys.readouterr().out)["checks"]
    assert all(c["holds"] is True for c in checks if c["id"] in THEOREM1_HYPOTHESES)
    out = tmp_path / "report"
    result = run_report(capsys, str(path), "-o", str(out), "--quick", "--no-pdf", "--t-end", "4")
    r = compute_constants(load_problem(path)).radii.r
    assert result["theorem1_failing"] == []
    radii = compute_constants(load_problem(path)).radii
    assert radii.certified and r <= radii.upper["r"]
    bound = float(result["summary"][1].split("r <= ")[1].split()[0])
    assert radii.upper["r"] <= bound <= radii.upper["r"] * (1 + 1e-3)  # the certified bound, rounded up
    assert result["summary"][1].startswith("Every hypothesis of Theorem 1 holds: ||x - x_tilde|| ends below r <= ")
    assert result["files"]["pdf"] is None
    assert (out / "report.tex").is_file() and not (out / "report.pdf").exists()
    assert all(run["t_end"] == pytest.approx(4.0) for run in result["simulations"])


def test_plain_summary_prints_a_large_radius_without_latex(tmp_path):
    # x' = -1e-4 x + u, U = [-1, 1]: r >= r_any_input = M ||B|| d_U / rho' >= 2 / 1e-4 = 2e4 (M >= 1, rho' <= rho)
    path = tmp_path / "slow.toml"
    path.write_text(SCALAR.replace("A = [[-1.0]]", "A = [[-1e-4]]"))
    radii = compute_constants(load_problem(path)).radii
    line = radius_text(radii)
    assert radii.certified and "\\" not in line.text and "{" not in line.text
    bound = float(line.text.removeprefix("<= "))
    assert 2e4 <= radii.upper["r"] <= bound <= radii.upper["r"] * (1 + 1e-3)  # the certified bound, rounded up
    assert r"\times 10^{" in line.latex


# -- bad input -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--t-end", "-1"], "--t-end: expected a positive time, found -1"),
        (["--eta", "0"], "--eta: expected a positive target radius, found 0"),
        (["-o", "{file}"], "exists and is not a directory"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, extra, fragment):
    existing = tmp_path / "taken.txt"
    existing.write_text("not a directory")
    args = ["report", str(SECTION6), "-o", str(tmp_path / "out"), "--quick"]
    args += [a.format(file=existing) for a in extra]
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hfo: error: ") and fragment in lines[0]
    assert not (tmp_path / "out").exists()


def test_problem_data_in_full_when_small_and_summarised_when_large():
    from hfo_analysis.report.document import FULL_MATRIX, _data_item

    rng = np.random.default_rng(1)
    large = rng.normal(size=(FULL_MATRIX + 4, FULL_MATRIX + 4))
    text = _data_item("A", large)
    assert rf"${FULL_MATRIX + 4}\times {FULL_MATRIX + 4}$" in text and "bmatrix" not in text
    norm = float(text.split(r"\|A\|_2 = ")[1].split("$")[0])
    assert norm == pytest.approx(np.linalg.norm(large, 2), rel=1e-3)
    assert "Q_y_" not in _data_item("Q_y", large)  # a subscripted name is bracketed before its entries' subscript
    small = _data_item("A", load_problem(SECTION6).plant.A)
    assert r"\begin{bmatrix} -3 & 0 & 0 & 0 \\ 3 & -3 & 0 & 0" in small
