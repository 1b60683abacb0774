"""Every hypothesis check, on the Section VI example and on problems built to break one at a time."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hfo_analysis import Algorithm, InitialCondition, Perturbation, Plant, Timing
from hfo_analysis.cli import main
from hfo_analysis.hypotheses import NOMINAL_CHECKS, PERTURBED_CHECKS, STATEMENTS, THEOREM1_HYPOTHESES, check_hypotheses
from hfo_analysis.report.latex import CHECK_STATEMENTS
from hfo_analysis.report.summary import HYPOTHESIS_TEXT


@pytest.mark.parametrize(("sampling", "converges"), [("pre_jump", False), ("post_jump", True), ("measured", False)])
def test_section6_checks(section6, sampling, converges):
    report = check_hypotheses(section6, sampling=sampling)
    holds = {check.id: check.holds for check in report.checks}
    assert tuple(holds) == NOMINAL_CHECKS  # no [perturbation]: every nominal check, in order
    expected = {
        "hurwitz": True,
        "rho_semisimple": False,
        "timescale": True,
        "stepsize": True,
        "q_unit_interval": False,
        "qu_spd": True,
        "qy_spd": True,
        "input_set": True,
        "initial_conditions": True,
        "controllable": True,
        "closed_loop_convergence": converges,
    }
    for check_id, value in expected.items():
        assert holds[check_id] is value, check_id
    assert report.all_hold is False
    # the numbers behind the checks, against closed forms: L = 0.08 + 4 * 0.3, q = 1 - 2 g mu + g^2 L^2
    L, gamma = 0.08 + 1.2, 0.35
    assert report["q_unit_interval"].value == pytest.approx(1 - 2 * gamma * 0.08 + gamma**2 * L**2, rel=1e-12)
    assert report["stepsize"].value["upper"] == pytest.approx(2 / (0.08 + L), rel=1e-12)
    assert report["timescale"].value == 3


def test_small_step_makes_q_a_contraction(section6):
    report = check_hypotheses(section6.replace(algorithm=Algorithm(0.05)), sampling="post_jump")
    q = 1 - 2 * 0.05 * 0.08 + 0.05**2 * 1.28**2
    assert report["q_unit_interval"].holds is True and report["q_unit_interval"].value == pytest.approx(q)


def test_non_hurwitz_plant_is_reported_not_raised(section6):
    unstable = section6.replace(plant=Plant(section6.plant.A + 4.0 * np.eye(4), section6.plant.B))
    report = check_hypotheses(unstable)
    assert report["hurwitz"].holds is False and "not Hurwitz" in report["hurwitz"].detail
    assert report["hurwitz"].value == pytest.approx(1.0)
    assert report["closed_loop_convergence"].holds is False
    assert report["rho_semisimple"].holds is None and "could not decide" in report["rho_semisimple"].detail
    # H exists (A + 4I is invertible), so the step-size checks are decided, against numpy's L
    H = -np.linalg.solve(unstable.plant.A, unstable.plant.B)
    L = np.linalg.eigvalsh(section6.objective.Qu + H.T @ section6.objective.Qy @ H)[-1]
    assert report["stepsize"].holds is False and report["stepsize"].value["upper"] == pytest.approx(2 / (0.08 + L))
    assert report.all_hold is False


def test_singular_plant_leaves_h_dependent_checks_undecided(section6):
    A = np.diag([-1.0, 0.0])
    singular = section6.replace(
        plant=Plant(A, np.array([[1.0], [1.0]]), np.eye(2), np.zeros(2)),
        objective=type(section6.objective)(section6.objective.Qu, np.eye(2), np.zeros(2)),
        initial=InitialCondition(),
    )
    report = check_hypotheses(singular)
    assert report["hurwitz"].holds is False
    for check_id in ("stepsize", "q_unit_interval"):
        assert report[check_id].holds is None and "singular" in report[check_id].detail


def test_timescale_and_initial_condition_failures(section6):
    report = check_hypotheses(section6.replace(timing=Timing(0.2, 0.15, 0.3), initial=InitialCondition()))
    assert report["timescale"].holds is False and report["timescale"].value == 0
    shifted = section6.replace(initial=InitialCondition(tau_c=0.1, tau_g=0.02, u=np.array([1.0]), z=np.array([0.0])))
    check = check_hypotheses(shifted)["initial_conditions"]
    assert check.holds is False
    assert "tau_c(0,0) = 0.1" in check.detail and "tau_g(0,0)" in check.detail and "z(0,0)" in check.detail


def test_uncontrollable_pair(section6):
    plant = Plant(np.diag([-1.0, -2.0, -3.0, -4.0]), np.array([[1.0], [1.0], [0.0], [0.0]]))
    check = check_hypotheses(section6.replace(plant=plant, initial=InitialCondition()))["controllable"]
    assert check.holds is False and check.value["stabilisable"] is True
    # diagonal A: the modes whose row of B is zero (-3, -4) are exactly the uncontrollable ones (PBH)
    assert sorted(mode["eigenvalue"][0] for mode in check.value["nearly_uncontrollable"]) == [-4.0, -3.0]


def test_table1_perturbation_violates_assumption_1_from_mu_star(section6):
    # A + mu J is singular iff 1 + mu 1^T A^-1 1 = 0 (matrix determinant lemma): mu* = 0.3 here
    ones = np.ones(4)
    mu_star = -1.0 / (ones @ np.linalg.solve(section6.plant.A, ones))
    assert mu_star == pytest.approx(0.3)
    for mu, hurwitz in ((0.1, True), (0.29, True), (0.3, False), (0.5, False)):
        perturbed = section6.replace(perturbation=Perturbation(A_hat="ones", B_hat="ones", H_hat="ones", scale=mu))
        report = check_hypotheses(perturbed, sampling="post_jump")
        assert report["perturbed_hurwitz"].holds is hurwitz, mu
        if not hurwitz:
            assert report["perturbed_closed_loop_convergence"].holds is False


def test_check_cli_json_contract(section6, capsys):
    assert main(["check", "problems/paper_section6.toml", "--sampling", "post_jump", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["all_hold"] is False and result["sampling"] == "post_jump"
    ids = [check["id"] for check in result["checks"]]
    assert ids == list(NOMINAL_CHECKS)
    for check in result["checks"]:
        assert set(check) == {"id", "holds", "value", "detail"} and check["detail"]
    assert main(["check", "problems/paper_section6.toml"]) == 0
    out = capsys.readouterr().out
    assert "closed_loop_convergence" in out and "FAILS" in out


def test_every_check_has_one_statement(section6):
    """The summary's text and the report's LaTeX of a check are read from the one STATEMENTS table."""
    perturbed = section6.replace(perturbation=Perturbation(A_hat="ones", scale=0.1))
    ids = [check.id for check in check_hypotheses(perturbed, ids=tuple(STATEMENTS)).checks]
    assert ids == [*NOMINAL_CHECKS, *PERTURBED_CHECKS] and sorted(ids) == sorted(STATEMENTS)
    assert CHECK_STATEMENTS == {i: STATEMENTS[i].latex for i in ids}
    assert set(HYPOTHESIS_TEXT) == set(THEOREM1_HYPOTHESES) <= set(ids)
    assert all(STATEMENTS[i].text and "$" not in STATEMENTS[i].text for i in ids)


def test_theorem1_is_applied_at_the_certified_rate_of_a_defective_plant(section6):
    """Section VI with gamma = 0.05 (q < 1): A is one Jordan block, so ``rho_semisimple`` fails (no finite M at
    rho = 3), yet every hypothesis of Theorem 1 as the toolkit applies it holds, as ``theorem1_applies`` says (one
    rule): the bound ||e^{At}|| <= M e^{-rho' t} the proof needs holds at rho', checked here by expm on a dense grid."""
    import scipy.linalg

    from hfo_analysis.constants import compute_constants

    problem = section6.replace(algorithm=Algorithm(0.05))
    constants = compute_constants(problem)
    report = check_hypotheses(problem, constants=constants)
    assert report["rho_semisimple"].holds is False
    assert all(report[check_id].holds is True for check_id in THEOREM1_HYPOTHESES)
    assert constants.theorem1_applies is True
    A, rate = problem.plant.A, constants.rho_used
    peaks = [np.linalg.norm(scipy.linalg.expm(A * t), 2) * np.exp(rate * t) for t in np.linspace(0, 40, 4001)]
    assert max(peaks) <= constants.M * (1 + 1e-9) and rate < constants.rho
