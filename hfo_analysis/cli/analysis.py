"""``hfo constants`` and ``hfo check``: the constants and the hypotheses of one problem file."""

from __future__ import annotations

import argparse
from typing import Any

from ..constants import compute_constants
from ..hypotheses import check_hypotheses
from ..problem import FOProblem
from ..provenance import CONSTANTS_PROVENANCE
from .common import (
    add_case3,
    add_json,
    add_problem_command,
    add_sampling,
    format_number,
    format_vector,
    semantics_from_args,
)

__all__ = ["register"]

# -- constants -------------------------------------------------------------------------------------


def _constants_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    return compute_constants(problem).to_dict()


def _status(certified: bool) -> str:
    return "[certified]" if certified else "[estimate]"


def _first_clause(method: str) -> str:
    """The first clause of a provenance text (the whole text is in ``--json``)."""
    return method.split("; ")[0].split(": ")[0]


def _how(provenance: dict[str, Any], key: str) -> str:
    """The first clause of how this problem's ``key`` was computed (after the statement of
    :data:`~hfo_analysis.provenance.CONSTANTS_PROVENANCE`)."""
    return _first_clause(provenance[key]["method"].removeprefix(CONSTANTS_PROVENANCE[key] + "; "))


def _constants_human(result: dict[str, Any]) -> str:
    def line(name: str, value: str, status: str, how: str) -> str:
        return f"  {name:<13} {value:<18} {status:<14} {how}"

    g = format_number
    provenance = result["provenance"]
    lines = [
        "constants of Theorems 1 and 2 (hfo constants; add --json for every field and its provenance)",
        *(
            line(key, format_vector(result[key]), "[float]", CONSTANTS_PROVENANCE[key])
            for key in ("H", "u_opt", "x_opt")
        ),
        line("rho", g(result["rho"]), "[float]", CONSTANTS_PROVENANCE["rho"]),
        line(
            "defective",
            "yes" if result["defective"] else "no",
            "[numerical]",
            f"slowest eigenvalues: algebraic multiplicity {result['algebraic_multiplicity']}, geometric "
            f"{result['geometric_multiplicity']}; eigenvector basis condition {g(result['eigenvector_condition'])}",
        ),
        line(
            "rho_used",
            g(result["rho_used"], rounding="down"),
            _status(result["M_certified"]),
            f"rho'/rho = {g(result['rate_ratio'], 4)}, chosen to minimise r",
        ),
        line(
            "M",
            g(result["M"], rounding="up"),
            _status(result["M_certified"]),
            _how(provenance, "M"),
        ),
        line(
            "M_sampled",
            g(result["M_sampled"]),
            "[estimate]",
            f"sup of ||e^(At)|| e^(rho' t) sampled (max at t = {g(result['M_sampled_t'], 4)}); lower bound of best M",
        ),
        line("||B||", g(result["norm_B"]), "[float]", CONSTANTS_PROVENANCE["norm_B"]),
        *(line(key, g(result[key]), "[float]", CONSTANTS_PROVENANCE[key]) for key in ("L", "mu_u")),
        line(
            "q",
            g(result["q"]),
            "[float]",
            f"1 - 2 gamma mu_u + gamma^2 L^2; in (0, 1): {'yes' if result['q_in_unit_interval'] else 'NO'}",
        ),
        line(
            "contraction",
            g(result["contraction_factor"]),
            "[float]",
            f"||I - gamma Qu||, sound factor per inner iteration (sqrt(q) = {g(result['sqrt_q'])})",
        ),
        line(
            "gamma",
            g(result["gamma"]),
            "[data]",
            f"paper: < 2/(mu_u+L) = {g(result['gamma_max_paper'])}; q < 1 iff < 2 mu_u/L^2 = "
            f"{g(result['gamma_max_q'])}; contraction < 1 iff < {g(result['gamma_max_contraction'])}",
        ),
        line("ell", str(result["ell"]), "[data]", "largest ell with ell tau_comp <= tau_min (Assumption 2)"),
        line("d_U", g(result["d_U"]), "[exact]" if result["d_U_exact"] else "[upper bound]", "diameter of U"),
    ]
    for key in ("r", "r_proof", "r_global", "r_sound", "r_any_input"):
        upper = result[f"{key}_certified_upper"]
        how = "upper bound by ball arithmetic" if result["r_certified"] else "upper bound, NOT certified"
        lines.append(
            line(
                key,
                f"<= {g(upper, rounding='up')}",
                _status(result["r_certified"]),
                f"{how} (formula {g(result[key])})",
            )
        )
    if not result["theorem1_applies"]:
        lines.append("  Theorem 1 does NOT apply to this problem (see the notes).")
    lines += ["notes:"] + [f"  - {note}" for note in result["notes"]]
    return "\n".join(lines)


def _add_constants(commands: argparse._SubParsersAction) -> None:
    parser = add_problem_command(commands, "constants")
    add_json(parser)
    parser.set_defaults(run=_constants_command, human=_constants_human)


# -- check ---------------------------------------------------------------------------------------


def _check_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    return check_hypotheses(problem, semantics=semantics_from_args(args)).to_dict()


def _check_human(result: dict[str, Any]) -> str:
    marks = {True: "holds", False: "FAILS", None: "undecided"}
    lines = [f"hypotheses (hfo check, sampling={result['sampling']}, case3={result['case3']}):"]
    for check in result["checks"]:
        mark = marks[check["holds"]] if check["holds"] is not None or check["id"] in result["not_holding"] else "n/a"
        lines.append(f"  {check['id']:<34} {mark:<9} {check['detail']}")
    failing = result["not_holding"]
    verdict = "every hypothesis holds" if result["all_hold"] else "not all hold: " + ", ".join(failing)
    lines.append(f"  => {verdict}")
    return "\n".join(lines)


def _add_check(commands: argparse._SubParsersAction) -> None:
    parser = add_problem_command(commands, "check")
    add_sampling(parser)
    add_case3(parser)
    add_json(parser)
    parser.set_defaults(run=_check_command, human=_check_human)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``constants`` and ``check``."""
    _add_constants(commands)
    _add_check(commands)
