"""The Section VI study (studies/paper_section6/run.py) end to end in its quick mode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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
    A = np.array([[-3.0, 0, 0, 0], [3, -3, 0, 0], [0, 3, -3, 0], [0, 0, 3, -3]]) + mu * np.ones((4, 4))
    b = np.array([3.0, 0, 0, 0]) + mu
    d, yhat, Qu, Qy = np.full(4, 0.2), np.full(4, 4.0), 0.08, 0.3
    H = -np.linalg.solve(np.array([[-3.0, 0, 0, 0], [3, -3, 0, 0], [0, 3, -3, 0], [0, 0, 3, -3]]), [3.0, 0, 0, 0])
    Hs = H + mu  # y_s = (H + H_hat) u + d at an input change, the gradient uses the nominal H
    u = np.clip(-(H @ (Qy * (d - yhat))) / (Qu + Qy * H @ Hs), -5, 5)
    x_inf = -np.linalg.solve(A, b * u)
    x_opt = np.array(results["constants"]["x_opt"])
    expected = np.linalg.norm(x_inf - x_opt)
    assert expected == pytest.approx(3.91, abs=0.005)
    rows = results["table1"]["post_jump"]["rows"]
    (row,) = [r for r in rows if r["perturbation.scale"] == mu and r["perturbation.kappa_c"] == -2]
    assert row["error"] == pytest.approx(expected, rel=1e-4)  # kappa = 0.5 (slower timers) has not settled by t = 10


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
