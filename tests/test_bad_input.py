"""Hostile and extreme input: one ``hfo: error:`` line and exit 2, or a correct result; never a traceback.

The corpus is data: each case is a problem file (a transformation of the Section VI file, or raw
bytes) and command-line arguments, and the fragment its one error line must contain. Every case
asserts exit status 2, exactly one line on stderr starting with ``hfo: error:``, no traceback, no
output on stdout, no file left behind (the corpus directory is compared before and after), and a
run of less than 60 s (a hang guard, not a benchmark). The cases run in-process through
:func:`hfo_analysis.cli.main`; the few that need a real process (a named pipe, a signal) run one.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from conftest import ROOT, SECTION6

from hfo_analysis import problem as problem_module
from hfo_analysis.budget import LimitError, Limits, check_simulation, limits
from hfo_analysis.cli import main
from hfo_analysis.cli.failures import describe_failure, one_line
from hfo_analysis.outputs import STAGING_PREFIX, OutputFiles
from hfo_analysis.problem import load_problem
from hfo_analysis.validation import MAX_MAGNITUDE

TEXT = SECTION6.read_text()

#: Longest a case may take (seconds): a guard against hangs, far above the usual 0.1-3 s.
HANG_GUARD = 60.0


def edit(old: str, new: str) -> Callable[[str], str]:
    """A transformation of the Section VI text replacing ``old`` (which must occur) by ``new``."""

    def apply(text: str) -> str:
        assert old in text, old
        return text.replace(old, new)

    return apply


def chain(*edits: Callable[[str], str]) -> Callable[[str], str]:
    def apply(text: str) -> str:
        for step in edits:
            text = step(text)
        return text

    return apply


def bidiagonal(n: int) -> str:
    """The Section VI chain -3 I + 3 (subdiagonal) with ``n`` states, one input, outputs = states."""
    A = -3.0 * np.eye(n) + 3.0 * np.eye(n, k=-1)
    B = np.zeros((n, 1))
    B[0, 0] = 3.0
    tables = {
        "plant": {"A": A.tolist(), "B": B.tolist()},
        "objective": {"Qu": [[0.08]], "Qy": (0.3 * np.eye(n)).tolist(), "yhat": [4.0] * n},
        "input_set": {"kind": "box", "lower": [-5.0], "upper": [5.0]},
        "timing": {"tau_comp": 0.05, "tau_min": 0.15, "tau_max": 0.2},
        "algorithm": {"gamma": 0.35},
    }
    return tomli_w.dumps(tables)


TIMING = "tau_comp = 0.05\ntau_min = 0.15\ntau_max = 0.20"
INITIAL_TIMERS = "tau_c = 0.175\ntau_g = 0.05"
HUGE_INT = "1" + "0" * 400

#: Problem files of the corpus: name -> bytes, or a transformation of the Section VI text.
FILES: dict[str, bytes | Callable[[str], str]] = {
    "section6.toml": lambda text: text,
    "utf16.toml": TEXT.encode("utf-16"),
    "bad_byte.toml": TEXT.encode() + b"# caf\xe9\n",
    "random.toml": np.random.default_rng(14).integers(0, 256, 4096, dtype=np.uint8).tobytes(),
    "nested.toml": ("x = " + "[" * 50_000 + "]" * 50_000 + "\n").encode(),
    "nested_tables.toml": ("x = " + "{a = " * 50_000 + "1" + "}" * 50_000 + "\n").encode(),
    "huge_int_gamma.toml": edit("gamma = 0.35", f"gamma = {HUGE_INT}"),
    "huge_int_entry.toml": edit("B = [[3.0]", f"B = [[{HUGE_INT}]"),
    "huge_int_tau.toml": edit("tau_max = 0.20", f"tau_max = {HUGE_INT}"),
    "huge_int_kappa.toml": lambda text: text + f"\n[perturbation]\nkappa_c = -{HUGE_INT}\n",
    "string_gamma.toml": edit("gamma = 0.35", 'gamma = "0.35"'),
    "bool_qu.toml": edit("Qu = [[0.08]]", "Qu = [[true]]"),
    "bool_d.toml": edit("d = [0.2, 0.2, 0.2, 0.2]", "d = [true, false, true, true]"),
    "table_gamma.toml": edit("gamma = 0.35", "gamma = {value = 0.35}"),
    "date_tau.toml": edit("tau_max = 0.20", "tau_max = 1979-05-27"),
    "inf_entry.toml": edit("yhat = [4.0, 4.0, 4.0, 4.0]", "yhat = [4.0, inf, 4.0, 4.0]"),
    "newline_key.toml": edit("[timing]", '["tim\\ning"]\nx = 1\n\n[timing]'),
    "huge_box.toml": edit("lower = [-5.0]\nupper = [5.0]", "lower = [-1e300]\nupper = [1e300]"),
    "huge_gamma.toml": edit("gamma = 0.35", "gamma = 1e300"),
    "huge_qy.toml": edit("Qy = [[0.3,", "Qy = [[1e300,"),
    "huge_d.toml": edit("d = [0.2,", "d = [1e300,"),
    "huge_ab.toml": lambda text: (
        re.sub(r"(-?3\.0)([,\]])", r"\1e300\2", text.split("Psi")[0]) + "Psi" + text.split("Psi")[1]
    ),
    "u_outside.toml": edit("u = [0.0]\nz = [0.0]", "u = [7.0]\nz = [7.0]"),
    "polytope_columns.toml": edit(
        'kind = "box"\nlower = [-5.0]\nupper = [5.0]',
        'kind = "polytope"\nG = [[1.0, 0, 0], [-1.0, 0, 0]]\nh = [1.0, 1.0]',
    ),
    "tau_comp_tiny.toml": chain(edit("tau_comp = 0.05", "tau_comp = 1e-300"), edit("tau_g = 0.05", "tau_g = 1e-300")),
    "tau_comp_1e-6.toml": chain(edit("tau_comp = 0.05", "tau_comp = 1e-6"), edit("tau_g = 0.05", "tau_g = 1e-6")),
    "timers_tiny.toml": chain(
        edit(TIMING, "tau_comp = 1e-300\ntau_min = 1e-300\ntau_max = 1e-300"),
        edit(INITIAL_TIMERS, "tau_c = 1e-300\ntau_g = 1e-300"),
    ),
    "tiny_a.toml": lambda text: (
        re.sub(r"(-?3\.0)([,\]])", r"\1e-300\2", text.split("B =")[0]) + "B =" + text.split("B =")[1]
    ),
    "many_inputs.toml": chain(
        edit("B = [[3.0], [0.0], [0.0], [0.0]]", f"B = {[[1.0] * 25] * 4}"),
        edit("Qu = [[0.08]]", f"Qu = {np.eye(25).tolist()}"),
        edit("lower = [-5.0]\nupper = [5.0]", f"lower = {[-5.0] * 25}\nupper = {[5.0] * 25}"),
        edit("u = [0.0]\nz = [0.0]\n", ""),
    ),
    "many_entries.toml": lambda text: text + "# " + "," * 200_000 + "\n",
    "kind_list.toml": edit('kind = "box"', "kind = [0.0]"),
    "tau_comp_denormal.toml": chain(edit("tau_comp = 0.05", "tau_comp = 5e-324"), edit("tau_g = 0.05", "tau_g = 0.0")),
    "kappa_fast.toml": lambda text: text + "\n[perturbation]\nkappa_c = -1e12\n",
    "bidiagonal150.toml": lambda text: bidiagonal(150),
}


@dataclass(frozen=True)
class Case:
    """``hfo ARGS`` must fail with one line containing ``fragment``; ``{dir}`` is the corpus directory."""

    id: str
    args: tuple[str, ...]
    fragment: str


def case(id: str, command: str, fragment: str) -> Case:
    return Case(id, tuple(command.split()), fragment)


S6 = "{dir}/section6.toml"
CASES = [
    # -- reading and decoding the problem file
    case("utf16", "check {dir}/utf16.toml", "not UTF-8 text (it looks like UTF-16): byte 0xff at offset 0"),
    case("invalid-utf8", "check {dir}/bad_byte.toml", f"not UTF-8 text: byte 0xe9 at offset {len(TEXT) + 5}"),
    case("random-bytes", "constants {dir}/random.toml", "random.toml: not UTF-8 text"),
    case("nested-arrays", "check {dir}/nested.toml", "nested too deeply"),
    case("nested-tables", "check {dir}/nested_tables.toml", "nested too deeply"),
    case("named-pipe-in-process", "check {dir}/pipe.toml", "pipe.toml: is a named pipe, not a regular file"),
    case("directory", "check {dir}/adir", "adir: is a directory, not a regular file (the problem file)"),
    case("dev-zero", "simulate /dev/zero --t-end 1", "/dev/zero: is a character device"),
    case("missing", "constants {dir}/missing.toml", "missing.toml: cannot read the problem file"),
    # -- types and ranges of the values
    case("huge-int-gamma", "check {dir}/huge_int_gamma.toml", "algorithm.gamma: an integer of about 401 digits"),
    case("huge-int-entry", "constants {dir}/huge_int_entry.toml", "plant.B[0][0]: an integer of about 401 digits"),
    case("huge-int-tau", "simulate {dir}/huge_int_tau.toml --t-end 1", "timing.tau_max: an integer of about 401"),
    case("huge-int-kappa", "check {dir}/huge_int_kappa.toml", "perturbation.kappa_c: an integer of about 401"),
    case(
        "string-gamma", "check {dir}/string_gamma.toml", "algorithm.gamma: expected a number, found the string '0.35'"
    ),
    case("bool-qu", "check {dir}/bool_qu.toml", "objective.Qu[0][0]: expected a number, found the boolean true"),
    case("bool-d", "simulate {dir}/bool_d.toml --t-end 1", "plant.d[0]: expected a number, found the boolean true"),
    case("table-gamma", "constants {dir}/table_gamma.toml", "algorithm.gamma: expected a number, found a table"),
    case("date-tau", "constants {dir}/date_tau.toml", "timing.tau_max: expected a number, found a value of type date"),
    case("inf-entry", "check {dir}/inf_entry.toml", "objective.yhat[1]: expected a finite number, found inf"),
    case("newline-key", "check {dir}/newline_key.toml", "tim\\ning: unknown top-level key"),
    case("huge-box", "constants {dir}/huge_box.toml", "input_set.lower[0]: -1e+300 is out of range"),
    case("huge-gamma", "constants {dir}/huge_gamma.toml", "algorithm.gamma: 1e+300 is out of range"),
    case("huge-qy", "check {dir}/huge_qy.toml", "objective.Qy[0][0]: 1e+300 is out of range"),
    case("huge-d", "check {dir}/huge_d.toml", "plant.d[0]: 1e+300 is out of range"),
    case("huge-a-b", "constants {dir}/huge_ab.toml", "plant.A[0][0]: -3e+300 is out of range"),
    case("tiny-a", "simulate {dir}/tiny_a.toml --t-end 1", "the DC gain H = -Psi A^-1 B[0][0]: 1e+300 is out of range"),
    case("kind-list", "check {dir}/kind_list.toml", "input_set.kind: expected one of box, ball, polytope"),
    case(
        "tau-comp-denormal", "check {dir}/tau_comp_denormal.toml", "tau_max / tau_comp = 0.2 / 4.94066e-324 overflows"
    ),
    case("u-outside-check", "check {dir}/u_outside.toml", "initial.u: expected a point of the input set U"),
    case(
        "u-outside-simulate", "simulate {dir}/u_outside.toml --t-end 1", "initial.u: expected a point of the input set"
    ),
    case(
        "polytope-columns", "check {dir}/polytope_columns.toml", "input_set: expected dimension 1 (inputs) instead of 3"
    ),
    # -- options
    case("eta-nan", f"report {S6} -o {{dir}}/report --quick --eta nan", "argument --eta: expected a positive target"),
    case("eta-inf", f"report {S6} -o {{dir}}/report --quick --eta inf", "argument --eta: expected a positive target"),
    case(
        "seed-negative",
        f"simulate {S6} --t-end 1 --reset random --seed -1",
        "argument --seed: expected an integer >= 0",
    ),
    case("t-end-nan", f"simulate {S6} --t-end nan", "argument --t-end: expected a positive finite time, found nan"),
    case("digits-huge", f"table {S6} --kind constants --digits 1e9", "argument --digits: expected an integer <= 17"),
    case("max-jumps-zero", f"simulate {S6} --t-end 1 --max-jumps 0", "argument --max-jumps: expected an integer >= 1"),
    case("max-memory-word", f"simulate {S6} --t-end 1 --max-memory lots", "argument --max-memory: expected a size"),
    case(
        "sweep-blames-its-set",
        f"sweep {S6} --set perturbation.scale=0.1,0.2 --set gamma=0.1,0.2",
        "sweep axis 'gamma=0.1,0.2': gamma: unknown top-level key",
    ),
    # -- output targets, checked before any work
    case("save-missing-dir", f"simulate {S6} --t-end 1 --save {{dir}}/missing/arc.npz", "directory '"),
    case(
        "save-under-file", f"simulate {S6} --t-end 1 --save {{dir}}/afile/arc.npz", "afile/arc.npz: cannot write there"
    ),
    case("save-onto-dir", f"simulate {S6} --t-end 1 --save {{dir}}/adir.npz", "adir.npz: is a directory"),
    case("save-proc", f"simulate {S6} --t-end 1 --save /proc/arc.npz", "cannot write in '/proc'"),
    case("save-onto-device", f"simulate {S6} --t-end 1 --save {{dir}}/devnull.npz", "is a character device"),
    case("save-device", f"simulate {S6} --t-end 1 --save /dev/null", "--save: expected a file ending in .npz"),
    case("save-trailing-slash", f"simulate {S6} --t-end 1 --save {{dir}}/arc.npz/", "names a directory"),
    case("report-under-file", f"report {S6} --quick -o {{dir}}/afile/report", "afile' is not a directory"),
    case("report-proc", f"report {S6} --quick -o /proc/report", "cannot write in '/proc'"),
    case("plot-onto-dir", f"plot {S6} --kind arc -o {{dir}}/adir.png", "adir.png: is a directory"),
    case("plot-bad-suffix", f"simulate {S6} --t-end 1 --save {{dir}}/ok.npz --plot {{dir}}/bad.xyz", "ending in .png"),
    case(
        "csv-then-bad-latex",
        f"sweep {S6} --set algorithm.gamma=0.1,0.2 --what constants --csv {{dir}}/ok.csv --latex /proc/x.tex",
        "--latex /proc/x.tex: cannot write in '/proc'",
    ),
    case(
        "same-file-twice",
        f"sweep {S6} --set algorithm.gamma=0.1 --csv {{dir}}/rows.txt --latex {{dir}}/rows.txt",
        "already written by another option",
    ),
    case("name-too-long", f"simulate {S6} --t-end 1 --save {{dir}}/{'a' * 300}.npz", "is too long"),
    case("table-proc", f"table {S6} --kind constants -o /proc/t.tex", "cannot write in '/proc'"),
    case("robustness-plot-dir", f"robustness {S6} --tau 1 --eps 0.1 --plot {{dir}}/adir.png", "is a directory"),
    # -- bounded work: refused up front, naming the option that lifts the limit
    case("tau-comp-tiny", "constants {dir}/tau_comp_tiny.toml", "tau_comp = 1e-300 s gives 2e+299 gradient steps"),
    case("tau-comp-tiny-simulate", "simulate {dir}/tau_comp_tiny.toml --t-end 1", "--max-jumps"),
    case("tau-comp-1e-6", "constants {dir}/tau_comp_1e-6.toml", "q^(ell/2) = 1.06991^150000 overflows"),
    case("tau-comp-1e-6-simulate", "simulate {dir}/tau_comp_1e-6.toml --t-end 20", "2.02e+07 jumps"),
    case("timers-tiny", "simulate {dir}/timers_tiny.toml --t-end 1", "--max-jumps"),
    case("kappa-fast", "simulate {dir}/kappa_fast.toml --t-end 20 --perturbed", "6.67e+12 input changes per second"),
    case("t-end-1e9", f"simulate {S6} --t-end 1e9", "about 2.67e+10 jumps up to t = 1e+09"),
    case(
        "robustness-many-deltas",
        f"robustness {S6} --tau 1 --eps 0.1 --deltas " + ",".join(["0.1"] * 1001),
        "--deltas: 1001 values; at most 1000",
    ),
    case("sweep-t-end-1e9", f"sweep {S6} --set algorithm.gamma=0.1,0.2 --t-end 1e9", "about 2.67e+10 jumps"),
    case("robustness-tau-1e9", f"robustness {S6} --tau 1e9 --eps 0.1", "--max-jumps"),
    case("many-entries", "check {dir}/many_entries.toml --max-states 1", "about 2e+05 array entries to parse"),
    case("exact-size", "constants {dir}/many_inputs.toml --max-sdp-states 4", "25 rows, beyond the limit"),
    case(
        "design-size",
        "design {dir}/bidiagonal150.toml --eta 1 --method lyapunov",
        "beyond the limit max_sdp_states = 30 states",
    ),
    case(
        "many-states",
        "simulate {dir}/bidiagonal150.toml --t-end 1 --max-states 100",
        "plant with 150 states: dimension 150",
    ),
    case("margin-states", "margin {dir}/bidiagonal150.toml --max-states 100", "plant with 150 states: dimension 150"),
    case("direction-pipe", f"margin {S6} --direction {{dir}}/pipe.toml", "is a named pipe, not a regular file"),
    case("direction-text", f"margin {S6} --direction {{dir}}/afile", "cannot read"),
]
SWEEP_AXIS = "algorithm.gamma=" + ",".join(f"{0.1 + 1e-4 * i:.4f}" for i in range(1000))
CASES.append(
    Case(
        "sweep-1000x1000",
        ("sweep", S6, "--set", SWEEP_AXIS, "--set", SWEEP_AXIS.replace("algorithm.gamma", "timing.tau_max")),
        "sweep: 1000000 points",
    )
)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The corpus directory: every file of :data:`FILES`, a directory, a plain file, a named pipe."""
    directory = tmp_path_factory.mktemp("corpus")
    for name, content in FILES.items():
        data = content if isinstance(content, bytes) else content(TEXT).encode()
        (directory / name).write_bytes(data)
    for name in ("adir", "adir.npz", "adir.png"):
        (directory / name).mkdir()
    (directory / "afile").write_text("a plain file\n")
    os.mkfifo(directory / "pipe.toml")
    (directory / "devnull.npz").symlink_to("/dev/null")
    return directory


def snapshot(directory: Path) -> set[str]:
    return {str(path.relative_to(directory)) for path in directory.rglob("*")}


def run_in_process(capsys: pytest.CaptureFixture[str], args: list[str]) -> tuple[int, str, str, float]:
    start = time.perf_counter()
    status = main(args)
    elapsed = time.perf_counter() - start
    captured = capsys.readouterr()
    return status, captured.out, captured.err, elapsed


def assert_one_line_error(status: int, out: str, err: str, fragment: str) -> None:
    assert status == 2, err
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("hfo: error: ")
    assert "Traceback" not in err
    assert fragment in lines[0], lines[0]


@pytest.mark.parametrize("bad", CASES, ids=[c.id for c in CASES])
def test_one_line_error_and_nothing_left_behind(capsys, corpus, bad):
    before = snapshot(corpus)
    args = [arg.format(dir=corpus) for arg in bad.args]
    status, out, err, elapsed = run_in_process(capsys, args)
    assert_one_line_error(status, out, err, bad.fragment)
    assert snapshot(corpus) == before
    assert elapsed < HANG_GUARD


def test_a_large_plant_gets_certified_constants_not_an_abort(capsys, corpus):
    """n = 150 (once an n^4 SDP allocation that aborted the process): a certified M, checked by sampling."""
    import json

    import scipy.linalg

    from hfo_analysis import load_problem

    status, out, err, elapsed = run_in_process(capsys, ["constants", str(corpus / "bidiagonal150.toml"), "--json"])
    assert status == 0, err
    result = json.loads(out)
    assert result["M_certified"] and elapsed < HANG_GUARD
    A, rate = load_problem(corpus / "bidiagonal150.toml").plant.A, result["rho_used"]
    sampled = max(np.linalg.norm(scipy.linalg.expm(A * t), 2) * np.exp(rate * t) for t in np.linspace(0, 20, 41))
    assert sampled <= result["M"] * (1 + 1e-12)


def test_a_late_failure_removes_the_earlier_outputs(capsys, corpus, monkeypatch):
    """simulate --save --plot: the arc is written, then drawing fails; neither file is left."""
    from hfo_analysis.errors import SolverError
    from hfo_analysis.report import figures

    def failing_plot(*args, **kwargs):
        raise SolverError("matplotlib failed on purpose")

    monkeypatch.setattr(figures, "plot_arc", failing_plot)
    before = snapshot(corpus)
    args = ["simulate", str(corpus / "section6.toml"), "--t-end", "1", "--save", str(corpus / "ok.npz")]
    status, out, err, _ = run_in_process(capsys, [*args, "--plot", str(corpus / "ok.png")])
    assert_one_line_error(status, out, err, "matplotlib failed on purpose")
    assert snapshot(corpus) == before


def test_outputs_are_written_whole_with_ordinary_permissions(capsys, corpus):
    target = corpus / "written" / "arc.npz"
    target.parent.mkdir()
    status, _, err, _ = run_in_process(capsys, ["simulate", str(SECTION6), "--t-end", "1", "--save", str(target)])
    assert status == 0, err
    assert [path.name for path in target.parent.iterdir()] == ["arc.npz"]
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_output_files_unit(tmp_path):
    """OutputFiles stages beside the target, commits by renaming, and discards on error."""
    target = tmp_path / "out.csv"
    with OutputFiles() as outputs:
        outputs.file(target, "--csv")
        staged = outputs.staged(target)
        assert staged.parent == tmp_path and staged.name.startswith(STAGING_PREFIX)
        staged.write_text("a,b\n")
        outputs.commit()
    assert target.read_text() == "a,b\n" and list(tmp_path.iterdir()) == [target]
    with pytest.raises(RuntimeError), OutputFiles() as outputs:
        outputs.directory(tmp_path / "new" / "report", "-o")
        (outputs.staged(tmp_path / "new" / "report") / "report.tex").write_text("x")
        raise RuntimeError("the command failed")
    assert list(tmp_path.iterdir()) == [target]


def test_a_file_larger_than_the_limit_is_refused_before_it_is_read(tmp_path, monkeypatch):
    monkeypatch.setattr(problem_module, "MAX_FILE_BYTES", 1000)
    path = tmp_path / "big.toml"
    path.write_text(TEXT + "#" * 2000 + "\n")
    with pytest.raises(problem_module.ProblemError, match="files up to 0 MB are read"):
        load_problem(path)


def test_numbers_at_the_range_limit_are_accepted(corpus):
    """MAX_MAGNITUDE itself is a valid number: the range check is not off by one."""
    problem = load_problem(corpus / "section6.toml")
    assert problem.replace().plant.d[0] == 0.2
    text = TEXT.replace("upper = [5.0]", f"upper = [{MAX_MAGNITUDE!r}]")
    path = corpus / "at_limit.toml"
    path.write_text(text)
    try:
        assert load_problem(path).input_set.upper[0] == MAX_MAGNITUDE
    finally:
        path.unlink()


def test_an_eigenvalue_next_to_the_axis_is_not_called_nonnegative(capsys, corpus):
    path = corpus / "slow.toml"
    path.write_text(TEXT.replace("A = [[-3.0, 0.0, 0.0, 0.0]", "A = [[-3e-300, 0.0, 0.0, 0.0]"))
    try:
        status, out, err, _ = run_in_process(capsys, ["check", str(path)])
    finally:
        path.unlink()
    assert status == 0, err
    hurwitz = next(line for line in out.splitlines() if line.strip().startswith("hurwitz"))
    assert "FAILS" in hurwitz and "-3e-300" in hurwitz and "within" in hurwitz and ">= 0" not in hurwitz


def test_a_long_verdict_search_is_refused_and_the_other_checks_run(capsys, corpus):
    """tau_comp = 1e-4: about 1500..2000 inner iterations, 500 counts; the verdict names --max-counts."""
    path = corpus / "fast_compute.toml"
    path.write_text(TEXT.replace("tau_comp = 0.05", "tau_comp = 1e-4").replace("tau_g = 0.05", "tau_g = 1e-4"))
    try:
        status, out, err, elapsed = run_in_process(capsys, ["check", str(path)])
    finally:
        path.unlink()
    assert status == 0, err
    verdict = next(line for line in out.splitlines() if "closed_loop_convergence" in line)
    assert "undecided" in verdict and "inner iterations per input period" in verdict and "--max-counts" in verdict
    assert "timescale" in out and elapsed < HANG_GUARD


def test_limits_are_context_scoped_and_lift_a_refusal(section6):
    with pytest.raises(LimitError, match=r"max_jumps = 10 .*the option --max-jumps"):
        with limits(Limits(max_jumps=10)):
            check_simulation(section6, 20.0)
    check_simulation(section6, 20.0)  # the defaults again
    with limits(Limits(max_jumps=10**11)):
        check_simulation(section6, 1e9, j_max=100)  # j_max bounds the jumps
    with pytest.raises(LimitError, match="--max-memory"), limits(Limits(max_memory=2**20)):
        check_simulation(section6, 20.0)


@pytest.mark.parametrize(
    ("error", "fragment"),
    [
        (OverflowError("(34, 'Numerical result out of range')"), "constants: a number overflowed double precision"),
        (np.linalg.LinAlgError("SVD did not converge"), "a linear-algebra routine failed in numpy"),
        (MemoryError(), "out of memory"),
        (RecursionError("maximum recursion depth exceeded"), "nested too deeply"),
        (KeyError("x"), "constants: internal error (KeyError"),
    ],
)
def test_library_failures_are_described_in_one_line(error, fragment):
    message = describe_failure("constants", error)
    assert fragment in message and "\n" not in message


def test_one_line_escapes_control_characters():
    assert one_line("a\nb\tc\x00") == "a\\nb\\tc\\x00"


def run_process(args: list[str], **options) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "hfo_analysis", *args]
    environment = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run(command, capture_output=True, text=True, env=environment, check=False, **options)


def test_a_named_pipe_without_writer_does_not_hang(corpus):
    done = run_process(["simulate", str(corpus / "pipe.toml"), "--t-end", "1"], timeout=HANG_GUARD)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "is a named pipe" in done.stderr and "Traceback" not in done.stderr


def test_sigterm_leaves_no_partial_output(corpus, tmp_path):
    """A terminated run (a timeout's SIGTERM) removes its staged files and exits with one line."""
    target = tmp_path / "arc.npz"
    process = subprocess.Popen(
        [sys.executable, "-m", "hfo_analysis", "simulate", str(SECTION6), "--t-end", "5e4"] + ["--save", str(target)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"},
    )
    deadline = time.monotonic() + HANG_GUARD
    while not any(tmp_path.iterdir()) and time.monotonic() < deadline:  # staged: the run has started
        time.sleep(0.05)
    process.terminate()
    _, err = process.communicate(timeout=HANG_GUARD)
    assert process.returncode == 143
    assert err.count("\n") == 1 and err.startswith("hfo: error: simulate: terminated") and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
