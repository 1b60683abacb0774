"""The Section VI study (studies/paper_section6/run.py) end to end in its quick mode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import post_jump_steady_state_error

from hfo_analysis.problem import load_problem

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "studies" / "paper_section6" / "run.py"


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("section6")
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    return out, json.loads((out / "results.json").read_text())


def test_every_artefact_is_written(study):
    out, _ = study
    for name in ("README.md", "constants.tex", "verdicts.tex", "check_pre_jump.tex", "figure1.png"):
        assert (out / name).stat().st_size > 0, name
    for sampling in ("pre_jump", "post_jump", "measured"):
        assert r"\toprule" in (out / f"table1_{sampling}.tex").read_text()


def test_table1_hurwitz_verdicts_match_the_eigenvalues(study):
    _, results = study
    A = np.array([[-3.0, 0, 0, 0], [3, -3, 0, 0], [0, 3, -3, 0], [0, 0, 3, -3]])
    for rows in (results["table1"][s]["rows"] for s in ("pre_jump", "post_jump", "measured")):
        assert rows
        for row in rows:
            abscissa = np.max(np.linalg.eigvals(A + row["perturbation.scale"] * np.ones((4, 4))).real)
            assert row["hurwitz"] == (abscissa < -1e-9), row["perturbation.scale"]


def test_table1_under_the_stated_model_closed_form(study):
    """mu = 0.1, post_jump: the steady state of the perturbed loop, computed in closed form."""
    _, results = study
    mu = 0.1
    expected = post_jump_steady_state_error(load_problem(ROOT / "problems" / "paper_section6_perturbed.toml"), mu)
    rows = results["table1"]["post_jump"]["rows"]
    (row,) = [r for r in rows if r["perturbation.scale"] == mu and r["perturbation.kappa_c"] == -2]
    # kappa = 0.5 (slower timers) has not settled by t = 10
    assert row["asymptotic_error"] == pytest.approx(expected, rel=1e-4)


def test_readme_states_the_findings_with_their_numbers(study):
    out, results = study
    text = (out / "README.md").read_text()
    assert "QUICK MODE" in text
    assert "mu* = 0.3" in text
    assert f"q = 1 - 2 gamma mu_u + gamma^2 L^2 = {results['constants']['q']:.4g} > 1" in text
    assert "3.26e-15" in text
    verdicts = results["verdicts"]
    assert verdicts["post_jump"]["holds"] is True
    assert verdicts["pre_jump"]["holds"] is False and verdicts["measured"]["holds"] is False
    assert results["figure1"]["post_jump"]["error_final"] < 1e-7


def test_table1_fits_equal_independent_least_squares(study):
    """The README's fit of the paper's Table I is computed, not quoted: check it against lstsq."""
    out, results = study
    fits, paper = results["fits"], results["paper"]
    mu, error = np.asarray(paper["table1_mu"]), np.asarray(paper["table1_error"])
    quadratic, *_ = np.linalg.lstsq(np.vander(mu, 3, increasing=True), error, rcond=None)
    assert fits["quadratic"] == pytest.approx(quadratic, rel=1e-9)
    assert quadratic == pytest.approx(paper["regression"], abs=1e-3)  # the paper's regression is this fit
    a, b = fits["rational_a"], fits["rational_b"]
    # a mu / (1 - b mu) = e  <=>  a mu + b (mu e) = e: linear least squares gives a starting point this close
    linear, *_ = np.linalg.lstsq(np.column_stack([mu, mu * error]), error, rcond=None)
    assert (a, b) == pytest.approx(linear, rel=0.02)
    residual = np.max(np.abs(a * mu / (1 - b * mu) - error))
    assert fits["rational_max_residual"] == pytest.approx(residual, rel=1e-9) and residual < 0.005
    identity_rows = results["table1"]["identity_post_jump"]["rows"]
    identity = {row["perturbation.scale"]: row["asymptotic_error"] for row in identity_rows}
    deviation = max(abs(identity[m] / e - 1) for m, e in zip(mu, error, strict=True) if m in identity)
    assert fits["identity_max_relative_deviation"] == pytest.approx(deviation, rel=1e-12)
    text = (out / "README.md").read_text()
    assert f"fit {a:.4g} mu/(1 - {b:.3g} mu)" in text
    assert f"at most {100 * deviation:.1f}%" in text


def test_identity_variant_is_written_and_its_command_quoted(study):
    out, results = study
    problem = load_problem(out / "paper_section6_perturbed_identity.toml")
    assert np.array_equal(problem.perturbation.A_hat, np.eye(4))
    assert problem.perturbation.B_hat == "ones" and problem.perturbation.scale == 0.1
    text = (out / "README.md").read_text()
    assert f"hfo sweep {out / 'paper_section6_perturbed_identity.toml'} --set perturbation.scale=0.1,0.3" in text
    assert "--t-end 10`" in text  # quick mode quotes the t_end it ran


def test_kappa_spread_is_computed_from_the_rows(study):
    _, results = study
    for sampling in ("pre_jump", "post_jump", "measured"):
        rows = [r for r in results["table1"][sampling]["rows"] if r["hurwitz"]]
        errors = np.array([r["asymptotic_error"] for r in rows])
        assert results["table1"][sampling]["kappa_spread"] == pytest.approx(np.ptp(errors) / np.max(errors))
