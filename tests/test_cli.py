"""The ``hfo`` command: JSON keys of DESIGN.md, files written, one-line errors with exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.io
from conftest import ROOT, SECTION6

from hfo_analysis import HybridArc, Perturbation, simulate
from hfo_analysis.cli import main
from hfo_analysis.semantics import DEFAULT_SEMANTICS

SIMULATE_KEYS = {
    "t_end",
    "jumps",
    "x_final",
    "u_final",
    "error_final",
    "sampling",
    "reset",
    "seed",
    "case3",
    "perturbed",
}


def run_json(capsys, *args: str) -> dict:
    """Run ``hfo ARGS --json``; check exit 0 and empty stderr; return the JSON object."""
    assert main([*args, "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return json.loads(captured.out)


def assert_one_line_error(capsys, args: list[str], fragment: str) -> None:
    """``hfo ARGS`` exits with status 2 and one stderr line ``hfo: error: ...FRAGMENT...``."""
    try:
        status = main(args)
    except SystemExit as stop:  # argparse errors
        status = stop.code
    captured = capsys.readouterr()
    assert status == 2
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("hfo: error: ")
    assert fragment in lines[0]
    assert "Traceback" not in captured.err


def test_simulate_json_post_jump_converges(capsys, section6):
    result = run_json(capsys, "simulate", str(SECTION6), "--t-end", "20", "--sampling", "post_jump", "--reset", "mid")
    assert SIMULATE_KEYS <= result.keys()
    assert result["t_end"] == 20.0
    assert result["error_final"] < 1e-10
    np.testing.assert_allclose(result["x_final"], [3.5625] * 4, rtol=0, atol=1e-10)
    np.testing.assert_allclose(result["u_final"], [3.5625], rtol=0, atol=1e-12)
    assert (result["sampling"], result["reset"], result["seed"], result["case3"], result["perturbed"]) == (
        "post_jump",
        "mid",
        0,
        "g1_first",
        False,
    )
    arc = simulate(section6, 20.0, sampling="post_jump", reset="mid")
    assert result["jumps"] == arc.jumps == result["jumps_g1"] + result["jumps_g2"]
    assert result["jumps_g2"] == arc.jump_kinds.count("G2")


def test_simulate_json_defaults_do_not_converge(capsys, section6):
    result = run_json(capsys, "simulate", str(SECTION6))  # the one set of defaults: t_end 20, pre_jump, mid
    assert result["t_end"] == 20.0
    assert {key: result[key] for key in ("sampling", "case3", "reset", "seed")} == DEFAULT_SEMANTICS.to_dict()
    assert DEFAULT_SEMANTICS.to_dict() == {"sampling": "pre_jump", "case3": "g1_first", "reset": "mid", "seed": 0}
    x_final = np.array(result["x_final"])
    assert result["error_final"] == pytest.approx(np.linalg.norm(x_final - section6.optimum.x), rel=1e-12)
    assert result["error_final"] > 0.1
    # the asymptotic error: the largest ||x - x_opt|| at the rows of the last tau_max = 0.2 s
    arc = simulate(section6, 20.0, sampling="pre_jump", reset="mid")
    late = np.linalg.norm(arc.x[arc.t >= 19.8] - section6.optimum.x, axis=1)
    assert result["asymptotic_error"] == pytest.approx(np.max(late), rel=1e-12) and np.max(late) > 0.1


def test_simulate_options_reach_the_simulator(capsys, section6):
    result = run_json(
        capsys,
        "simulate",
        str(SECTION6),
        "--t-end",
        "2.013",
        "--reset",
        "random",
        "--seed",
        "4",
        "--case3",
        "g2_first",
        "--sampling",
        "measured",
    )
    arc = simulate(section6, 2.013, reset="random", seed=4, case3="g2_first", sampling="measured")
    assert result["jumps"] == arc.jumps
    np.testing.assert_array_equal(result["x_final"], arc.x_final)
    sequence = run_json(capsys, "simulate", str(SECTION6), "--t-end", "2.013", "--reset", "0.15,0.2")
    np.testing.assert_array_equal(sequence["x_final"], simulate(section6, 2.013, reset=[0.15, 0.2]).x_final)
    limited = run_json(capsys, "simulate", str(SECTION6), "--t-end", "2.013", "--j-max", "7")
    assert limited["jumps"] == 7 and limited["termination"] == "j_max"


def test_simulate_perturbed(capsys, tmp_path, section6):
    path = tmp_path / "perturbed.toml"
    section6.replace(perturbation=Perturbation(A_hat="ones", B_hat="ones", H_hat="ones", scale=0.1)).save(path)
    result = run_json(capsys, "simulate", str(path), "--t-end", "1.013", "--perturbed")
    assert result["perturbed"] is True
    assert result["x_final"] != run_json(capsys, "simulate", str(path), "--t-end", "1.013")["x_final"]


def test_simulate_human_output(capsys):
    assert main(["simulate", str(SECTION6), "--t-end", "1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("simulated H_FO up to t = 1:") and "||x - x_opt|| at the end" in out


def test_simulate_plot_writes_a_png(capsys, tmp_path):
    path = tmp_path / "arc.png"
    run_json(capsys, "simulate", str(SECTION6), "--t-end", "2", "--plot", str(path))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_save(capsys, tmp_path, section6):
    jumps = None
    for suffix in ("npz", "csv", "mat"):
        path = tmp_path / f"arc.{suffix}"
        jumps = run_json(capsys, "simulate", str(SECTION6), "--t-end", "1.013", "--save", str(path))["jumps"]
        assert path.stat().st_size > 0
    arc = HybridArc.from_npz(tmp_path / "arc.npz")
    assert arc.jumps == jumps
    np.testing.assert_array_equal(arc.x, simulate(section6, 1.013).x)
    assert scipy.io.loadmat(tmp_path / "arc.mat")["t"].shape == (arc.t.size, 1)
    assert HybridArc.from_csv(tmp_path / "arc.csv").jumps == HybridArc.from_mat(tmp_path / "arc.mat").jumps == jumps


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["simulate", "missing.toml", "--t-end", "1"], "missing.toml: cannot read the problem file"),
        (
            ["simulate", str(SECTION6), "--t-end", "1", "--reset", "median"],
            "reset: expected one of min, max, mid, random",
        ),
        (["simulate", str(SECTION6), "--t-end", "1", "--reset", "0.1"], "reset: sequence value 0.1 lies outside"),
        (
            ["simulate", str(SECTION6), "--t-end", "1", "--sampling", "later"],
            "argument --sampling: invalid choice: 'later'",
        ),
        (["simulate", str(SECTION6), "--t-end", "soon"], "argument --t-end: expected a number, found 'soon'"),
        (["simulate", str(SECTION6), "--t-end", "-1"], "argument --t-end: expected a positive finite time, found -1"),
        (["simulate", str(SECTION6), "--t-end", "inf"], "argument --t-end: expected a positive finite time, found inf"),
        (
            ["simulate", str(SECTION6), "--t-end", "1", "--perturbed"],
            "perturbed: the problem has no [perturbation] section",
        ),
        (
            ["simulate", str(SECTION6), "--t-end", "1", "--save", "arc.txt"],
            "--save: expected a file ending in .npz, .csv or .mat",
        ),
        (["frobnicate"], "argument command: invalid choice: 'frobnicate'"),
        ([], "the following arguments are required: command"),
    ],
)
def test_bad_arguments(capsys, args, fragment):
    assert_one_line_error(capsys, args, fragment)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[plant\n", "not valid TOML"),
        (
            SECTION6.read_text().replace("B = [[3.0], [0.0], [0.0], [0.0]]", "B = [[3.0], [0.0], [0.0]]"),
            "plant.B: expected 4 rows instead of 3",
        ),
        (SECTION6.read_text().replace("gamma = 0.35", "gamma = -0.35"), "algorithm.gamma: expected a positive number"),
        (SECTION6.read_text().replace("[timing]", "[timings]"), "timings: unknown top-level key or section"),
    ],
)
def test_bad_problem_files(capsys, tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert_one_line_error(capsys, ["simulate", str(path), "--t-end", "1", "--json"], fragment)


def test_python_dash_m(tmp_path):
    command = [
        sys.executable,
        "-m",
        "hfo_analysis",
        "simulate",
        str(SECTION6),
        "--t-end",
        "20",
        "--sampling",
        "post_jump",
        "--reset",
        "mid",
        "--json",
    ]
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["error_final"] < 1e-10
    bad = subprocess.run(
        [*command[:4], str(ROOT / "nowhere.toml"), "--t-end", "1"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and bad.stderr.startswith("hfo: error: ") and "Traceback" not in bad.stderr


def test_json_has_no_infinity_and_says_which_number_was_not_finite():
    """JSON has no inf/NaN: null, with KEY_nonfinite beside it; strict JSON parsers accept the output."""
    import json as json_module

    from hfo_analysis.cli.common import jsonable

    value = {"r": float("inf"), "M": np.float64("nan"), "x": np.array([1.0, -np.inf]), "ok": 2.5}
    text = json_module.dumps(jsonable(value), allow_nan=False)
    assert json_module.loads(text) == {
        "r": None,
        "r_nonfinite": "inf",
        "M": None,
        "M_nonfinite": "nan",
        "x": [1.0, None],
        "ok": 2.5,
    }
