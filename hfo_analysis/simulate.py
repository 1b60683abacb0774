"""Exact event-driven simulation of H_FO and H_FO^iota.

The timers decrease linearly, so the next jump time is known in closed form:
h = min(tau_c / rate_c, tau_g / rate_g). Flows in between have a constant input and are integrated
exactly (:class:`~hfo_analysis.flow.LinearFlow`). There is no zero-crossing search and no step
size: the only approximations are floating-point rounding and, for polytopes, the QP tolerance of
the projection (polished on its active set).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

from .arc import HybridArc
from .errors import ProblemError
from .flow import LinearFlow
from .model import SIMULTANEITY_TOLERANCE, Case3Order, HybridFO, HybridState, ResetPolicy, Sampling, reset_policy
from .problem import FOProblem

__all__ = ["simulate", "initial_hybrid_state"]

#: Distinct flow lengths whose exponentials the event loop keeps at hand.
PAIR_CACHE_SIZE = 256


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
        Optional maximum number of jumps; the arc is the solution on j <= ``j_max``: after jump
        ``j_max`` it flows until jump ``j_max + 1`` is due (or ``t_end``), like
        :meth:`HybridArc.restrict_j`.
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
    state = initial_hybrid_state(problem, model)
    return _run(model, state, float(t_end), j_max, order is Case3Order.G1_FIRST, resets)


def _run(
    model: HybridFO, state: HybridState, t_end: float, j_max: int | None, g1_first: bool, resets: Iterator[float]
) -> HybridArc:
    """The event loop: jumps while a timer is zero, otherwise flow exactly to the next timer zero.

    The state is kept in local variables (this loop is the simulator's hot path); the maps are
    the model's own (:meth:`HybridFO.gradient_step`, :meth:`HybridFO.sample_values`).
    Timers within ``SIMULTANEITY_TOLERANCE * tau_comp`` of each other reach zero together.
    """
    flow = LinearFlow(model.A, model.B)
    x, u, ys, z, tau_c, tau_g = state.x, state.u, state.ys, state.z, state.tau_c, state.tau_g
    offset = model.gradient_offset(ys)
    gradient_step = model.gradient_stepper()
    pairs: dict[float, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}  # h -> (e^{Ah}, Gamma(h))
    drives: dict[float, NDArray[np.float64]] = {}  # h -> Gamma(h) u for the input held now
    rate_c, rate_g, tau_comp = model.rate_c, model.rate_g, model.tau_comp
    tolerance = SIMULTANEITY_TOLERANCE * tau_comp
    jumps_left = np.inf if j_max is None else j_max
    t, j = 0.0, 0
    times, counters, xs, us, yss, zs, tcs, tgs, kinds = [t], [j], [x], [u], [ys], [z], [tau_c], [tau_g], []
    termination = "t_end"
    while t < t_end:
        if tau_c == 0.0 or tau_g == 0.0:
            if jumps_left <= 0:
                termination = "j_max"
                break
            jumps_left -= 1
            if tau_g == 0.0 and (tau_c != 0.0 or g1_first):
                z = gradient_step(z, offset)
                tau_g = tau_comp
                kinds.append("G1")
            else:
                ys = model.sample_values(x, u, z)
                u = z
                offset = model.gradient_offset(ys)
                drives.clear()
                tau_c = model.check_reset(next(resets))
                kinds.append("G2")
            j += 1
        else:
            to_c, to_g = tau_c / rate_c, tau_g / rate_g
            h = to_c if to_c < to_g else to_g
            if t + h >= t_end:
                h = t_end - t
                tau_c, tau_g, t = tau_c - rate_c * h, tau_g - rate_g * h, t_end
            else:
                simultaneous = abs(to_c - to_g) <= tolerance
                tau_c = 0.0 if (to_c <= to_g or simultaneous) else tau_c - rate_c * h
                tau_g = 0.0 if (to_g <= to_c or simultaneous) else tau_g - rate_g * h
                t += h
            pair = pairs.get(h)
            if pair is None:
                if len(pairs) >= PAIR_CACHE_SIZE:  # many distinct lengths (random resets): bound memory
                    pairs.clear()
                pair = pairs[h] = flow.matrices(h)
            drive = drives.get(h)
            if drive is None:
                drive = drives[h] = pair[1] @ u
            x = pair[0] @ x + drive
        times.append(t)
        counters.append(j)
        xs.append(x)
        us.append(u)
        yss.append(ys)
        zs.append(z)
        tcs.append(tau_c)
        tgs.append(tau_g)

    def stack(rows: list[NDArray[np.float64]]) -> NDArray[np.float64]:
        return np.concatenate(rows).reshape(len(rows), -1)

    return HybridArc(
        t=np.array(times), j=np.array(counters, dtype=np.int64), x=stack(xs), u=stack(us),
        ys=stack(yss), z=stack(zs), tau_c=np.array(tcs), tau_g=np.array(tgs),
        jump_kinds=tuple(kinds), termination=termination,
        A_flow=model.A, B_flow=model.B, rate_c=model.rate_c, rate_g=model.rate_g,
    )
