"""Parameter sweeps (hfo_analysis.sweep, ``hfo sweep``): points, validation, Dask schedulers, rows, CLI."""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
from conftest import ROOT, SECTION6, post_jump_steady_state_error

from hfo_analysis import ProblemError, load_problem
from hfo_analysis import sweep as sweep_module
from hfo_analysis.cli import main
from hfo_analysis.sweep import (
    ROW_FIELDS,
    SweepInterrupted,
    apply_point,
    evaluate_point,
    parse_set,
    run_sweep,
    sweep_points,
)

PERTURBED = ROOT / "problems" / "paper_section6_perturbed.toml"
MUS = (0.1, 0.3, 0.5, 0.7, 0.9)
KAPPAS = (-2, -1.5, -1, -0.5, 0.5)
TABLE1 = [
    "perturbation.scale=" + ",".join(map(str, MUS)),
    "perturbation.kappa_c+perturbation.kappa_g=" + ",".join(map(str, KAPPAS)),
]
KEYS = ["perturbation.scale", "perturbation.kappa_c", "perturbation.kappa_g"]


@pytest.fixture(scope="module")
def perturbed():
    return load_problem(PERTURBED)


@pytest.fixture(scope="module")
def table1_processes(perturbed):
    """The 25-point Table I sweep on a fresh LocalCluster (``scheduler="processes"``)."""
    return run_sweep(perturbed, TABLE1, what="simulate", scheduler="processes", t_end=5.0)


@pytest.fixture(scope="module")
def cluster():
    """One running two-worker Dask cluster for the tests that connect to an address."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, dashboard_address=None, env={"OPENBLAS_NUM_THREADS": "1"}
    ) as running:
        yield running


def independent_hurwitz(mu: float) -> bool:
    """A + mu J Hurwitz, from numpy eigenvalues; an eigenvalue within 1e-9 of the axis counts as on it."""
    A = load_problem(PERTURBED).plant.A
    return bool(np.max(np.linalg.eigvals(A + mu * np.ones((4, 4))).real) < -1e-9)


# -- axes and points -----------------------------------------------------------------------------


def test_parse_set_values_and_tied_keys():
    axis = parse_set("perturbation.kappa_c+perturbation.kappa_g=-2,-1.5,0.5")
    assert axis.keys == ("perturbation.kappa_c", "perturbation.kappa_g")
    assert axis.values == (-2, -1.5, 0.5)
    assert parse_set('perturbation.A_hat=ones,"ones"').values == ("ones", "ones")
    assert parse_set("a.b=true,1e-3,inf").values == (True, 1e-3, math.inf)


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ("perturbation.scale", "expected KEY=v1,v2"),
        ("perturbation.scale=", "expected comma-separated values"),
        ("perturbation.scale=0.1,,0.2", "expected comma-separated values"),
        ("=0.1", "expected a dotted key"),
        ("timing..tau_max=0.1", "expected a dotted key"),
        ("a.b+a.b=1", "a key appears twice"),
    ],
)
def test_parse_set_errors(spec, fragment):
    with pytest.raises(ProblemError, match=re.escape(f"sweep axis {spec!r}: {fragment}")):
        parse_set(spec)


def test_sweep_points_product_first_axis_slowest():
    points = sweep_points([parse_set(spec) for spec in TABLE1])
    assert len(points) == 25
    assert points[1] == {"perturbation.scale": 0.1, "perturbation.kappa_c": -1.5, "perturbation.kappa_g": -1.5}
    assert [p["perturbation.scale"] for p in points[::5]] == list(MUS)
    with pytest.raises(ProblemError, match="key a.b is already swept by axis 'a.b=1'"):
        sweep_points([parse_set("a.b=1"), parse_set("a.b+a.c=2")])


def test_apply_point_validates_and_creates_sections(perturbed, section6):
    changed = apply_point(perturbed, {"timing.tau_max": 0.3, "perturbation.scale": 0.5})
    assert (changed.timing.tau_max, changed.perturbation.scale) == (0.3, 0.5)
    assert perturbed.timing.tau_max == 0.2  # the base problem is untouched
    assert apply_point(section6, {"perturbation.scale": 0.2}).perturbation.scale == 0.2
    with pytest.raises(ProblemError, match="timing.tau_maxx: unknown key"):
        apply_point(perturbed, {"timing.tau_maxx": 1.0})
    with pytest.raises(ProblemError, match="timing.tau_max.x: timing.tau_max is a value, not a table"):
        apply_point(perturbed, {"timing.tau_max.x": 1.0})


# -- validation before any work -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ("perturbation.scal=0.1,0.3", "sweep axis 'perturbation.scal=0.1,0.3': perturbation.scal: unknown key"),
        ("plants.A=1", "sweep axis 'plants.A=1': plants: unknown top-level key"),
        (
            "perturbation.kappa_c=0.5,3",
            "sweep axis 'perturbation.kappa_c=0.5,3': perturbation.kappa_c: expected a number",
        ),
        ("algorithm.gamma=0.3,-1", "sweep axis 'algorithm.gamma=0.3,-1': algorithm.gamma"),
        ("delta_A=0.1", "delta_A is an option of what='worst-case'"),
        # values are matched by position, not by ==: nan != nan, and true == 1
        ("algorithm.gamma=0.3,nan", "sweep axis 'algorithm.gamma=0.3,nan': algorithm.gamma: expected a finite number"),
        ("perturbation.scale=1,true", "sweep axis 'perturbation.scale=1,true': perturbation.scale: expected a number"),
    ],
)
def test_bad_key_or_value_is_rejected_before_work(perturbed, spec, fragment):
    rows = []
    with pytest.raises(ProblemError, match=re.escape(fragment)):
        run_sweep(perturbed, [spec], what="constants", on_row=rows.append)
    assert rows == []


def test_bad_options_rejected(perturbed):
    with pytest.raises(ProblemError, match="what: expected one of"):
        run_sweep(perturbed, ["algorithm.gamma=0.3"], what="plot")
    with pytest.raises(ProblemError, match="scheduler: expected local, processes or an address"):
        run_sweep(perturbed, ["algorithm.gamma=0.3"], scheduler="cluster")
    with pytest.raises(ProblemError, match="scheduler foo://x:1: expected an address .*unknown address scheme"):
        run_sweep(perturbed, ["algorithm.gamma=0.3"], scheduler="foo://x:1")
    with pytest.raises(ProblemError, match="scheduler tcp://localhost: expected an address .*missing port"):
        run_sweep(perturbed, ["algorithm.gamma=0.3"], scheduler="tcp://localhost")
    with pytest.raises(ProblemError, match="t_end: expected a positive finite time"):
        run_sweep(perturbed, ["algorithm.gamma=0.3"], t_end=-1)
    with pytest.raises(ProblemError, match="unknown option 'tend'"):
        run_sweep(perturbed, ["algorithm.gamma=0.3"], tend=5)


# -- the Table I sweep on both schedulers ----------------------------------------------------------------


def test_table1_processes_rows_and_hurwitz(table1_processes, perturbed):
    rows = table1_processes
    assert [row["index"] for row in rows] == list(range(25))
    r = rows[0]["r"]
    assert r > 0
    for row, (mu, kappa) in zip(rows, [(mu, kappa) for mu in MUS for kappa in KAPPAS], strict=True):
        assert set(KEYS) | set(ROW_FIELDS) <= row.keys()
        assert (row["perturbation.scale"], row["perturbation.kappa_c"], row["perturbation.kappa_g"]) == (
            mu,
            kappa,
            kappa,
        )
        assert row["status"] == "ok" and row["what"] == "simulate"
        assert row["hurwitz"] is independent_hurwitz(mu) is (mu == 0.1)
        A_mu = perturbed.plant.A + mu * np.ones((4, 4))
        assert row["spectral_abscissa"] == pytest.approx(np.max(np.linalg.eigvals(A_mu).real), abs=1e-9)
        assert row["r"] == r  # the nominal problem is the same at every point
        assert isinstance(row["asymptotic_error"], float) and row["asymptotic_error"] >= row["error_final"] - 1e-12
        if not row["hurwitz"]:
            assert row["closed_loop_convergence"] is False
    diverging = [row["asymptotic_error"] for row in rows if row["perturbation.scale"] == 0.9]
    assert min(diverging) > 10 * max(row["asymptotic_error"] for row in rows if row["perturbation.scale"] == 0.1)


def test_local_and_processes_give_identical_rows(table1_processes, perturbed):
    streamed = []
    local = run_sweep(perturbed, TABLE1, what="simulate", scheduler="local", t_end=5.0, on_row=streamed.append)
    assert json.dumps(local) == json.dumps(table1_processes)
    assert sorted(row["index"] for row in streamed) == list(range(25))


def test_asymptotic_error_of_table1_first_entry(perturbed):
    rows = run_sweep(perturbed, ["perturbation.scale=0.1"], sampling="post_jump", t_end=30.0)
    # not the paper's: Table I prints 0.86 here (README, reports/paper_section6)
    assert rows[0]["asymptotic_error"] == pytest.approx(post_jump_steady_state_error(perturbed, 0.1), rel=1e-4)
    nominal = run_sweep(perturbed, ["perturbation.scale=0.3"], t_end=5.0, nominal=True)[0]
    assert nominal["hurwitz"] is True  # --nominal: the model simulated is H_FO, with A alone


def test_constants_cached_per_nominal_problem(perturbed, monkeypatch):
    import hfo_analysis.constants as constants

    calls = []
    original = constants.compute_constants

    def counting(problem):
        calls.append(problem.timing.tau_min)
        return original(problem)

    monkeypatch.setattr(constants, "compute_constants", counting)
    sweep_module._constants_cached.cache_clear()
    rows = run_sweep(perturbed, ["perturbation.scale=0.1,0.5", "perturbation.theta_min=0,0.5"], what="constants")
    assert len(rows) == 4 and len(calls) == 1
    calls.clear()
    sweep_module._constants_cached.cache_clear()
    rows = run_sweep(perturbed, ["timing.tau_min=0.15,0.1", "perturbation.scale=0.1,0.5"], what="constants")
    assert sorted(calls) == [0.1, 0.15]
    assert rows[0]["r"] != rows[2]["r"]


def test_eigenvalue_on_the_axis_is_not_hurwitz(perturbed):
    # A + mu J is singular at mu = -1 / (1^T A^-1 1) = 0.3: an eigenvalue at 0 up to rounding
    A = perturbed.plant.A
    mu = -1 / (np.ones(4) @ np.linalg.solve(A, np.ones(4)))
    assert mu == pytest.approx(0.3, abs=1e-12)
    row = run_sweep(perturbed, ["perturbation.scale=0.3"], what="constants")[0]
    assert abs(row["spectral_abscissa"]) < 1e-12
    assert row["hurwitz"] is False and row["closed_loop_convergence"] is False


def test_check_rows_carry_every_hypothesis(perturbed):
    rows = run_sweep(perturbed, ["perturbation.scale=0.1,0.3"], what="check")
    for row in rows:
        assert row["check.perturbed_hurwitz"] is row["hurwitz"]
        assert {"check.hurwitz", "check.q_unit_interval", "check.closed_loop_convergence"} <= row.keys()
        assert row["check.perturbed_closed_loop_convergence"] is row["closed_loop_convergence"]
        assert row["asymptotic_error"] is None and row["fixed_point_error"] is None and row["all_hold"] is False
    assert [row["hurwitz"] for row in rows] == [True, False]


def test_worst_case_sweeps_its_bounds(perturbed):
    sigma_min = np.linalg.svd(perturbed.plant.A, compute_uv=False)[-1]
    rows = run_sweep(perturbed, [f"delta_A=0,{2 * sigma_min}"], what="worst-case", delta_B=0.0, delta_H=0.0)
    assert rows[0]["status"] == "ok" and rows[0]["fixed_point_error"] < 1e-6  # no perturbation: the nominal fixed point
    assert rows[1]["fixed_point_error"] == math.inf and rows[1]["worst_case.unbounded"] is True
    assert rows[0]["asymptotic_error"] is None


# -- failing points --------------------------------------------------------------------------------------


def test_invalid_combination_is_a_failed_point(perturbed):
    rows = run_sweep(perturbed, ["timing.tau_min=0.15,0.3", "timing.tau_max=0.2,0.4"], what="constants")
    assert [row["status"] for row in rows] == ["ok", "ok", "failed", "ok"]
    assert rows[2]["message"] == "timing: expected tau_min <= tau_max, found tau_min = 0.3 > tau_max = 0.2"
    assert rows[2]["r"] is None and rows[2]["timing.tau_min"] == 0.3


def test_point_failing_at_evaluation_does_not_kill_the_sweep(perturbed, monkeypatch):
    original = sweep_module._simulate_fields

    def flaky(problem, options, perturbed_model):
        if problem.perturbation.scale == 0.5:
            raise RuntimeError("boom\nsecond line")
        return original(problem, options, perturbed_model)

    monkeypatch.setattr(sweep_module, "_simulate_fields", flaky)
    rows = run_sweep(perturbed, ["perturbation.scale=0.1,0.5,0.9"], t_end=2.0)
    assert [row["status"] for row in rows] == ["ok", "failed", "ok"]
    assert rows[1]["message"] == "RuntimeError: boom"
    assert set(ROW_FIELDS) <= rows[1].keys() and rows[1]["asymptotic_error"] is None


def test_r_not_computable_is_reported(perturbed):
    row = evaluate_point(perturbed.to_dict(), {"plant.A": [[0.0] * 4] * 4}, "constants", {})
    assert row["status"] == "ok" and row["r"] is None and row["hurwitz"] is False
    assert row["message"].startswith("r not computable")


def test_interrupt_keeps_finished_rows(perturbed, monkeypatch, tmp_path, capsys):
    original = sweep_module._simulate_fields

    def interrupted(problem, options, perturbed_model):
        if problem.perturbation.scale == 0.9:
            raise KeyboardInterrupt
        return original(problem, options, perturbed_model)

    monkeypatch.setattr(sweep_module, "_simulate_fields", interrupted)
    with pytest.raises(SweepInterrupted) as stop:
        run_sweep(perturbed, ["perturbation.scale=0.1,0.5,0.9"], t_end=2.0)
    assert [row["index"] for row in stop.value.rows] == [0, 1] and stop.value.points == 3
    out = tmp_path / "partial.csv"
    with pytest.raises(SystemExit) as exit_:
        main(["sweep", str(PERTURBED), "--set", "perturbation.scale=0.1,0.5,0.9", "--t-end", "2", "--csv", str(out)])
    assert exit_.value.code == 130
    assert "sweep interrupted: 2 of 3 points finished" in capsys.readouterr().err
    assert [row["index"] for row in csv.DictReader(out.open())] == ["0", "1"]


# -- the command -------------------------------------------------------------------------------------------


def test_cli_json_on_a_running_scheduler(cluster, capsys):
    from distributed import Client

    with Client(cluster.scheduler_address) as client:
        assert set(client.run(lambda: __import__("os").environ.get("OPENBLAS_NUM_THREADS")).values()) == {"1"}
    args = ["sweep", str(PERTURBED), *sum((["--set", spec] for spec in TABLE1), [])]
    assert main([*args, "--what", "check", "--scheduler", cluster.scheduler_address, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert (result["points"], result["what"], result["keys"]) == (25, "check", KEYS)
    assert result["scheduler"] == cluster.scheduler_address
    assert [row["index"] for row in result["rows"]] == list(range(25))
    assert [row["hurwitz"] for row in result["rows"]] == [independent_hurwitz(mu) for mu in MUS for _ in KAPPAS]


def test_cli_csv_and_human_table(tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    spec = "perturbation.kappa_c+perturbation.kappa_g=-2,0.5"
    assert main(["sweep", str(PERTURBED), "--set", "perturbation.scale=0.1,0.3", "--set", spec, "--t-end", "5",
                 "--csv", str(out)]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "sweep of 4 of 4 points, what=simulate, model H_FO^iota (perturbed)" in text
    rows = list(csv.DictReader(out.open()))
    assert [row["index"] for row in rows] == ["0", "1", "2", "3"]
    assert [row["hurwitz"] for row in rows] == ["true", "true", "false", "false"]
    assert rows[1]["perturbation.kappa_c"] == rows[1]["perturbation.kappa_g"] == "0.5"
    assert list(rows[0])[:3] == KEYS


def test_csv_stream_never_drops_a_column(tmp_path):
    from hfo_analysis.cli.sweep import _CsvStream

    out = tmp_path / "stream.csv"
    stream = _CsvStream(str(out), ["a.b"])
    failed = {"a.b": 2, **dict.fromkeys(ROW_FIELDS), "index": 1, "status": "failed"}
    stream.add(failed)
    stream.add({**failed, "index": 0, "status": "ok", "check.hurwitz": True})  # a column the header lacks
    rows = list(csv.DictReader(out.open()))  # read mid-sweep, as after a kill
    assert [(row["index"], row["check.hurwitz"]) for row in rows] == [("1", ""), ("0", "true")]
    stream.finish(sorted(stream.rows, key=lambda row: row["index"]))
    assert [row["index"] for row in csv.DictReader(out.open())] == ["0", "1"]
    assert stream.handle is None


def test_cli_errors_are_one_line(capsys):
    status = main(["sweep", str(SECTION6), "--set", "timing.tau_maxx=1,2"])
    captured = capsys.readouterr()
    assert status == 2 and captured.out == ""
    assert captured.err == "hfo: error: sweep axis 'timing.tau_maxx=1,2': timing.tau_maxx: unknown key\n"


def test_cli_latex(tmp_path, capsys):
    out = tmp_path / "sweep.tex"
    assert main(["sweep", str(PERTURBED), "--set", "perturbation.scale=0.1,0.3", "--what", "constants",
                 "--latex", str(out)]) == 0  # fmt: skip
    assert "\\toprule" in out.read_text()
