"""Exact event-driven simulation of H_FO and H_FO^iota.

The timers decrease linearly, so the next jump time is known in closed form:
h = min(tau_c / rate_c, tau_g / rate_g). Flows in between have a constant input and are integrated
exactly (:class:`~hfo_analysis.flow.LinearFlow`). There is no zero-crossing search and no step
size: the only approximations are floating-point rounding and, for polytopes, the QP tolerance of
the projection (polished on its active set).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .arc import HybridArc
from .errors import ProblemError
from .flow import LinearFlow
from .model import SIMULTANEITY_TOLERANCE, Case3Order, HybridFO, HybridState, ResetPolicy, Sampling, reset_policy
from .problem import FOProblem

__all__ = ["simulate", "initial_hybrid_state"]


def initial_hybrid_state(problem: FOProblem, model: HybridFO) -> HybridState:
    """phi(0, 0) from the problem's ``[initial]`` table; it must lie in C (or C_iota).

    Raises
    ------
    ProblemError
        If a timer lies outside its interval of C, or u, z lie outside U.
    """
    values = problem.initial_state()
    state = HybridState(values["x"], values["u"], values["ys"], values["z"], float(values["tau_c"]), float(values["tau_g"]))
    if not 0.0 <= state.tau_c <= model.tau_c_high:
        raise ProblemError(f"initial.tau_c: expected a value in [0, {model.tau_c_high:g}] (the flow set C), found {state.tau_c:g}")
    if not 0.0 <= state.tau_g <= model.tau_comp:
        raise ProblemError(f"initial.tau_g: expected a value in [0, {model.tau_comp:g}] (the flow set C), found {state.tau_g:g}")
    for name in ("u", "z"):
        if not problem.input_set.contains(getattr(state, name), tol=1e-9):
            raise ProblemError(f"initial.{name}: expected a point of the input set U")
    return state


def _flow_until_event(model: HybridFO, state: HybridState, t: float, t_end: float) -> tuple[float, float, float, bool]:
    """Length of the next flow and the timers at its end; the flag says whether t_end cuts it."""
    to_c = state.tau_c / model.rate_c
    to_g = state.tau_g / model.rate_g
    h = min(to_c, to_g)
    if t + h >= t_end:
        h = t_end - t
        return h, state.tau_c - model.rate_c * h, state.tau_g - model.rate_g * h, True
    simultaneous = abs(to_c - to_g) <= SIMULTANEITY_TOLERANCE * model.tau_comp
    tau_c = 0.0 if (to_c <= to_g or simultaneous) else state.tau_c - model.rate_c * h
    tau_g = 0.0 if (to_g <= to_c or simultaneous) else state.tau_g - model.rate_g * h
    return h, tau_c, tau_g, False


def simulate(
    problem: FOProblem,
    t_end: float,
    j_max: int | None = None,
    sampling: Sampling | str = Sampling.PRE_JUMP,
    reset: str | Sequence[float] | ResetPolicy = "min",
    seed: int = 0,
    case3: Case3Order | str = Case3Order.G1_FIRST,
    perturbed: bool = False,
) -> HybridArc:
    """Simulate one solution of H_FO (eq. (hybridFO)) or H_FO^iota (eq. (HFOR)) exactly.

    Parameters
    ----------
    problem
        The problem; its ``[initial]`` table gives phi(0, 0).
    t_end
        Final ordinary time. The arc ends when a flow reaches ``t_end``; jumps due exactly at
        ``t_end`` are not taken.
    j_max
        Optional maximum number of jumps; the arc ends right after jump ``j_max``.
    sampling
        Value of y_s at a Case (ii) jump: ``"pre_jump"`` (eq. (g2def) as written), ``"post_jump"``
        or ``"measured"`` (:class:`~hfo_analysis.model.Sampling`).
    reset
        Value tau_c is reset to in G2: ``"min"``, ``"max"``, ``"mid"``, ``"random"`` or explicit
        values (used cyclically).
    seed
        Seed of the ``"random"`` reset policy.
    case3
        Order of G1 and G2 when both timers are zero (Case (iii)): ``"g1_first"`` or ``"g2_first"``.
        Timers reaching zero within ``1e-9 * tau_comp`` of each other are simultaneous.
    perturbed
        Simulate H_FO^iota with the problem's ``[perturbation]`` data.

    Returns
    -------
    HybridArc
        Rows at the start, at every flow end and after every jump.

    Examples
    --------
    >>> from hfo_analysis import load_problem, simulate
    >>> arc = simulate(load_problem("problems/paper_section6.toml"), 20.0, sampling="post_jump", reset="mid")
    >>> bool(arc.error(load_problem("problems/paper_section6.toml").optimum.x)[-1] < 1e-10)
    True
    """
    if not np.isfinite(t_end) or t_end < 0:
        raise ProblemError(f"t_end: expected a non-negative finite time, found {t_end}")
    if j_max is not None and j_max < 0:
        raise ProblemError(f"j_max: expected a non-negative integer, found {j_max}")
    try:
        order = Case3Order(case3)
    except ValueError:
        raise ProblemError(f"case3: expected 'g1_first' or 'g2_first', found {case3!r}") from None
    model = HybridFO.from_problem(problem, perturbed=perturbed, sampling=sampling)
    resets = reset_policy(reset, seed).chooser(model.tau_c_low, model.tau_c_high)
    flow = LinearFlow(model.A, model.B)
    state = initial_hybrid_state(problem, model)

    t, j = 0.0, 0
    times, counters, rows, kinds = [t], [j], [state], []
    termination = "t_end"
    while True:
        pending = model.jump_kinds(state, order) if t < t_end else ()
        if pending:
            if j_max is not None and j >= j_max:
                termination = "j_max"
                break
            kind = pending[0]
            state = model.g1(state) if kind == "G1" else model.g2(state, next(resets))
            j += 1
            kinds.append(kind)
        else:
            if t >= t_end:
                break
            h, tau_c, tau_g, cut = _flow_until_event(model, state, t, t_end)
            x = flow.step(state.x, state.u, h)
            state = HybridState(x, state.u, state.ys, state.z, tau_c, tau_g)
            t = t_end if cut else t + h
        times.append(t)
        counters.append(j)
        rows.append(state)

    return HybridArc(
        t=np.array(times), j=np.array(counters, dtype=np.int64),
        x=np.array([r.x for r in rows]), u=np.array([r.u for r in rows]),
        ys=np.array([r.ys for r in rows]), z=np.array([r.z for r in rows]),
        tau_c=np.array([r.tau_c for r in rows]), tau_g=np.array([r.tau_g for r in rows]),
        jump_kinds=tuple(kinds), termination=termination,
        A_flow=model.A, B_flow=model.B, rate_c=model.rate_c, rate_g=model.rate_g,
    )
