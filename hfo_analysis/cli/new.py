"""``hfo new FILE``: a commented problem-file template that loads as it is (then edit it).

The template has every section and key of the problem file, each with its shape, unit and
default in a comment (README.md, "Problem file reference"); its data are a valid problem: a
stable plant A = -diag(1, ..., n), B with a first column of ones (so (A, B) is controllable),
Psi = I, d = 0, Qu = I, Qy = I, a target yhat outside what U reaches, U the unit box, ball or
cross-polytope, the timing of the paper's Section VI and the step size gamma = 1 / L^2 (half the
largest with q < 1).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ProblemError
from ..lti import dc_gain
from .common import add_command, add_json

__all__ = ["register", "template"]

#: Largest template sizes (a larger plant is written by a script, not by hand).
MAX_STATES = 500
MAX_INPUTS = 50


def _row(values: Any) -> str:
    return "[" + ", ".join(f"{float(v) + 0.0:g}" for v in np.ravel(values)) + "]"  # + 0.0: no "-0"


def _matrix(values: np.ndarray) -> str:
    """A TOML array of rows, one row per line."""
    rows = ",\n".join(f"    {_row(row)}" for row in np.atleast_2d(values))
    return f"[\n{rows},\n]"


def _input_set(kind: str, m: int) -> str:
    if kind == "box":
        return "\n".join(
            [
                "[input_set]                 # U, the set the inputs are projected onto",
                'kind = "box"                # box | ball | polytope',
                f"lower = {_row(-np.ones(m))}  # (m,) lower bounds of u",
                f"upper = {_row(np.ones(m))}  # (m,) upper bounds of u, >= lower",
            ]
        )
    if kind == "ball":
        return "\n".join(
            [
                "[input_set]                 # U = {u : ||u - center|| <= radius}",
                'kind = "ball"',
                f"center = {_row(np.zeros(m))}  # (m,)",
                "radius = 1.0                # > 0",
            ]
        )
    G = np.vstack([np.eye(m), -np.eye(m)])
    return "\n".join(
        [
            "[input_set]                 # U = {u : G u <= h}, bounded and with an interior",
            'kind = "polytope"',
            f"G = {_matrix(G)}  # (k, m), one inequality per row",
            f"h = {_row(np.ones(2 * m))}  # (k,)",
        ]
    )


def template(states: int, inputs: int, input_set: str, name: str = "my-problem") -> str:
    """The TOML text of a valid problem with n = ``states``, m = ``inputs``, U of kind ``input_set``.

    Raises
    ------
    ProblemError
        If a size is not a positive integer up to :data:`MAX_STATES` / :data:`MAX_INPUTS`, or the
        kind is not box, ball or polytope.
    """
    if not 1 <= states <= MAX_STATES:
        raise ProblemError(f"--states: expected an integer from 1 to {MAX_STATES}, found {states}")
    if not 1 <= inputs <= min(MAX_INPUTS, states):
        raise ProblemError(f"--inputs: expected an integer from 1 to min({MAX_INPUTS}, --states), found {inputs}")
    if input_set not in ("box", "ball", "polytope"):
        raise ProblemError(f"--set: expected box, ball or polytope, found {input_set!r}")
    n, m = states, inputs
    A = -np.diag(np.arange(1.0, n + 1))
    B = np.eye(n, m)
    B[:, 0] = 1.0  # with the distinct eigenvalues of A, (A, B) is controllable
    H = dc_gain(A, B)  # Psi = I
    L = float(np.linalg.eigvalsh(np.eye(m) + H.T @ H)[-1])
    gamma = float(f"{1.0 / L**2:.2g}")  # half of 2 mu_u / L^2 (mu_u = 1): q = 1 - 1/L^2 in (0, 1)
    yhat = H @ (2.0 * np.ones(m))  # the output of u = 2: outside U, so the projection is active
    return "\n".join(
        [
            f"# hfo problem file (TOML): n = {n} states, m = {m} inputs, p = {n} outputs.",
            "# Every key, its shape, unit and default: README.md, section 'Problem file reference'.",
            "# Matrices are arrays of rows: A = [[a11, a12], [a21, a22]]. Times are in seconds.",
            "# Check it with `hfo check FILE`; `hfo constants FILE` and `hfo simulate FILE --t-end 20` follow.",
            "",
            f'name = "{name}"              # optional, used in titles',
            "",
            "[plant]                     # x' = A x + B u, y = Psi x + d",
            f"A = {_matrix(A)}  # (n, n), Hurwitz (Assumption 1)",
            f"B = {_matrix(B)}  # (n, m)",
            f"Psi = {_matrix(np.eye(n))}  # (p, n); optional, default the identity (then p = n)",
            f"d = {_row(np.zeros(n))}  # (p,) output offset; optional, default 0",
            "",
            "[objective]                 # minimise 1/2 u^T Qu u + 1/2 (y - yhat)^T Qy (y - yhat) over U",
            f"Qu = {_matrix(np.eye(m))}  # (m, m), symmetric positive definite",
            f"Qy = {_matrix(np.eye(n))}  # (p, p), symmetric positive definite",
            f"yhat = {_row(yhat)}  # (p,) target output",
            "",
            _input_set(input_set, m),
            "",
            "[timing]                    # seconds; Assumption 2 needs tau_comp <= tau_min",
            "tau_comp = 0.05             # tau_g,comp: time of one gradient step (> 0)",
            "tau_min = 0.15              # tau_c,min: shortest time between input changes (> 0)",
            "tau_max = 0.2               # tau_c,max: longest time between input changes (>= tau_min)",
            "",
            "[algorithm]",
            f"gamma = {gamma:g}             # step size > 0; Theorem 1 needs q = 1 - 2 gamma mu_u + gamma^2 L^2 < 1",
            "",
            "# [initial]                 # optional: phi(0, 0); each key has a default",
            f"# x = {_row(np.zeros(n))}  # (n,), default 0",
            f"# u = {_row(np.zeros(m))}  # (m,), default the projection of 0 onto U",
            "# z = ...                   # (m,), default u",
            "# ys = ...                  # (p,), default H u + d",
            "# tau_c = 0.2               # in [tau_min, tau_max], default tau_max",
            "# tau_g = 0.05              # default tau_comp",
            "",
            "# [perturbation]            # optional: the perturbed system H_FO^iota (Section V-B)",
            '# A_hat = "ones"            # (n, n) or "ones" (all-ones), scaled by `scale`; default none',
            '# B_hat = "ones"            # (n, m) or "ones"',
            '# H_hat = "ones"            # (p, m) or "ones"',
            "# scale = 0.1               # mu, multiplies A_hat, B_hat, H_hat; default 1",
            "# kappa_c = 0.0             # timer rate errors: tau_c' = -1 + kappa_c; default 0",
            "# kappa_g = 0.0",
            "# theta_comp = 0.0          # reset errors (seconds); default 0",
            "# theta_min = 0.0",
            "# theta_max = 0.0",
            "",
        ]
    )


def _new_command(args: argparse.Namespace, problem: None) -> dict[str, Any]:
    from ..problem import load_problem

    path = Path(args.file)
    if path.exists() and not args.force:
        raise ProblemError(f"{args.file}: exists (give --force to overwrite it)")
    if not path.parent.is_dir():
        raise ProblemError(f"{args.file}: directory {str(path.parent)!r} does not exist")
    text = template(args.states, args.inputs, args.set, path.stem)
    path.write_text(text)
    loaded = load_problem(path)  # the template loads as it is
    return {"path": str(path), "states": loaded.plant.n, "inputs": loaded.plant.m, "input_set": args.set}


def _new_human(result: dict[str, Any]) -> str:
    return (
        f"wrote {result['path']}: a problem with n = {result['states']} states, m = {result['inputs']} inputs and a "
        f"{result['input_set']} U; edit it, then run hfo check {result['path']}"
    )


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``new``."""
    parser = add_command(commands, "new")
    parser.add_argument("file", help="the problem file to write (TOML)")
    parser.add_argument("--states", type=int, default=2, help="number of states n (default 2)")
    parser.add_argument("--inputs", type=int, default=1, help="number of inputs m <= n (default 1)")
    parser.add_argument("--set", choices=["box", "ball", "polytope"], default="box", help="kind of U (default box)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")
    add_json(parser)
    parser.set_defaults(run=_new_command, human=_new_human, writes_problem=True)
