"""``hfo new``: a commented template that loads as it is; ``hfo --version``; progress on a terminal."""

from __future__ import annotations

import io
import json
import sys
import tomllib

import numpy as np
import pytest

from hfo_analysis import load_problem
from hfo_analysis.cli import main
from hfo_analysis.cli.progress import progress
from hfo_analysis.hypotheses import NOMINAL_CHECKS, check_hypotheses


@pytest.mark.parametrize(("states", "inputs", "kind"), [(2, 1, "box"), (5, 3, "ball"), (4, 2, "polytope")])
def test_template_loads_and_satisfies_the_step_size_hypotheses(tmp_path, capsys, states, inputs, kind):
    path = tmp_path / "mine.toml"
    args = ["new", str(path), "--states", str(states), "--inputs", str(inputs), "--set", kind, "--json"]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out) == {
        "path": str(path),
        "states": states,
        "inputs": inputs,
        "input_set": kind,
    }
    text = path.read_text()
    assert text.count("#") > 30 and "Problem file reference" in text  # commented, and points to the README
    problem = load_problem(path)
    assert (problem.plant.n, problem.plant.m, problem.input_set.kind) == (states, inputs, kind)
    # q = 1 - 2 gamma mu_u + gamma^2 L^2 in (0, 1) from the file's data, by hand
    data = tomllib.loads(text)
    A, B = np.array(data["plant"]["A"]), np.array(data["plant"]["B"])
    H = -np.linalg.solve(A, B)
    Qu, Qy = np.array(data["objective"]["Qu"]), np.array(data["objective"]["Qy"])
    L = np.linalg.eigvalsh(Qu + H.T @ Qy @ H)[-1]
    gamma, mu = data["algorithm"]["gamma"], np.linalg.eigvalsh(Qu)[0]
    assert 0 < 1 - 2 * gamma * mu + gamma**2 * L**2 < 1
    assert np.linalg.matrix_rank(np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(states)])) == states
    report = check_hypotheses(problem, sampling="post_jump")
    for check in NOMINAL_CHECKS:
        assert report[check].holds is True, check
    assert "-0," not in text and "-0]" not in text


def test_existing_file_needs_force(tmp_path, capsys):
    path = tmp_path / "taken.toml"
    path.write_text("keep me")
    assert main(["new", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hfo: error: ") and "--force" in err and err.count("\n") == 1
    assert path.read_text() == "keep me"
    assert main(["new", str(path), "--force"]) == 0 and load_problem(path).plant.n == 2


@pytest.mark.parametrize(("args", "fragment"), [(["--states", "0"], "--states"), (["--inputs", "3"], "--inputs")])
def test_bad_sizes_are_one_line_errors(tmp_path, capsys, args, fragment):
    assert main(["new", str(tmp_path / "p.toml"), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"hfo: error: {fragment}") and not (tmp_path / "p.toml").exists()


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip().startswith("hfo 0.")


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_shows_the_stages_on_a_terminal_only(monkeypatch):
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    with progress("hfo design", as_json=False) as step:
        step("sweep and refinement")
    assert "hfo design" in terminal.getvalue() and "sweep and refinement" in terminal.getvalue()
    quiet = _Terminal()
    monkeypatch.setattr(sys, "stderr", quiet)
    with progress("hfo design", as_json=True) as step:
        step("sweep")
    assert quiet.getvalue() == ""
