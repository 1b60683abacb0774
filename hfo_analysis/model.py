"""The hybrid system H_FO = (C, F, D, G) of H_FO's definition and its perturbed version H_FO^iota.

The state is zeta = (x, u, y_s, z, tau_c, tau_g) of the state of H_FO (Section III). The data are

* flow set C (the flow set C): tau_c in [0, tau_max], tau_g in [0, tau_comp];
* flow map F (the flow map F): x' = A x + B u, tau_c' = tau_g' = -1, the rest constant;
* jump set D (jpset): tau_c = 0 or tau_g = 0;
* jump map G (the jump map G): G1 one projected-gradient step, G2 a new input and a new
  sample, G3 = G1 u G2 when both timers are zero.

The perturbed system H_FO^iota of Section V-B (C_iota and H_FO^iota's definition) replaces A, B by A + A_hat,
B + B_hat, the sampled H by H + H_hat, the timer rates by -1 + kappa, the compute reset by
tau_comp + theta_comp and the reset interval by [tau_min + theta_min, tau_max + theta_max]. The
controller's gradient keeps the nominal H (G_{1,iota}).

Where the paper is set-valued or ambiguous the choice is an explicit option (README,
"Sampling semantics"): the output sampled at a Case (ii) jump (:class:`Sampling`), the order inside G3
(:class:`Case3Order`) and the value tau_c is reset to (:class:`ResetPolicy`), together a
:class:`~hfo_analysis.semantics.Semantics` (re-exported here). The batched maps the simulator runs
are in :mod:`hfo_analysis.kernels`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from .errors import ProblemError
from .problem import FOProblem
from .semantics import (
    RESET_TOLERANCE,
    Case3Order,
    ResetPolicy,
    Sampling,
    Semantics,
    parse_semantics,
    reset_policy,
)
from .sets import InputSet

__all__ = [
    "Sampling",
    "Case3Order",
    "HybridState",
    "HybridFO",
    "ResetPolicy",
    "reset_policy",
    "Semantics",
    "parse_semantics",
    "SIMULTANEITY_TOLERANCE",
]

#: Timers reaching zero within this fraction of tau_comp of each other are simultaneous (Case (iii)).
SIMULTANEITY_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class HybridState:
    """A point zeta = (x, u, y_s, z, tau_c, tau_g) of the state space X of the state of H_FO (Section III)."""

    x: NDArray[np.float64]
    u: NDArray[np.float64]
    ys: NDArray[np.float64]
    z: NDArray[np.float64]
    tau_c: float
    tau_g: float

    def as_vector(self) -> NDArray[np.float64]:
        """zeta stacked as one vector of length n + 2m + p + 2."""
        return np.concatenate([self.x, self.u, self.ys, self.z, [self.tau_c, self.tau_g]])


@dataclass(frozen=True, eq=False)
class HybridFO:
    """The data (C, F, D, G) of H_FO (H_FO's definition) or of H_FO^iota (H_FO^iota's definition).

    Build it with :meth:`from_problem`; the attributes are the matrices and constants that the
    flow and jump maps use.
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    Psi: NDArray[np.float64]
    d: NDArray[np.float64]
    H_gradient: NDArray[np.float64]
    H_sample: NDArray[np.float64]
    Qu: NDArray[np.float64]
    Qy: NDArray[np.float64]
    yhat: NDArray[np.float64]
    gamma: float
    input_set: InputSet
    tau_comp: float
    tau_c_low: float
    tau_c_high: float
    rate_c: float
    rate_g: float
    sampling: Sampling
    perturbed: bool

    @classmethod
    def from_problem(
        cls,
        problem: FOProblem,
        *,
        perturbed: bool = False,
        sampling: Sampling | str | Semantics | None = None,
    ) -> HybridFO:
        """The nominal H_FO of ``problem``, or H_FO^iota with its ``[perturbation]`` data.

        ``sampling`` is a :class:`Sampling` (or its name) or a :class:`Semantics` (its sampling is
        used); the default is that of :data:`~hfo_analysis.semantics.DEFAULT_SEMANTICS`.
        """
        if isinstance(sampling, Semantics):
            sampling = sampling.sampling
        sampling = parse_semantics(sampling=sampling).sampling
        plant, objective, timing = problem.plant, problem.objective, problem.timing
        H = problem.H
        model = cls(
            A=plant.A,
            B=plant.B,
            Psi=plant.Psi,
            d=plant.d,
            H_gradient=H,
            H_sample=H,
            Qu=objective.Qu,
            Qy=objective.Qy,
            yhat=objective.yhat,
            gamma=problem.algorithm.gamma,
            input_set=problem.input_set,
            tau_comp=timing.tau_comp,
            tau_c_low=timing.tau_min,
            tau_c_high=timing.tau_max,
            rate_c=1.0,
            rate_g=1.0,
            sampling=sampling,
            perturbed=False,
        )
        if not perturbed:
            return model
        if problem.perturbation is None:
            raise ProblemError("perturbed: the problem has no [perturbation] section")
        pert = problem.perturbation
        A_hat, B_hat, H_hat = problem.perturbation_matrices()
        return replace(
            model,
            A=plant.A + A_hat,
            B=plant.B + B_hat,
            H_sample=H + H_hat,
            tau_comp=timing.tau_comp + pert.theta_comp,
            tau_c_low=timing.tau_min + pert.theta_min,
            tau_c_high=timing.tau_max + pert.theta_max,
            rate_c=1.0 - pert.kappa_c,
            rate_g=1.0 - pert.kappa_g,
            perturbed=True,
        )

    # -- C and D -------------------------------------------------------------------------------

    def in_flow_set(self, state: HybridState) -> bool:
        """zeta in C (the flow set C, or C_iota of C_iota)."""
        return 0.0 <= state.tau_c <= self.tau_c_high and 0.0 <= state.tau_g <= self.tau_comp

    def in_jump_set(self, state: HybridState) -> bool:
        """zeta in D (the jump set D); D_iota = D."""
        return state.tau_c == 0.0 or state.tau_g == 0.0

    # -- F ---------------------------------------------------------------------------------------

    def flow(self, state: HybridState) -> HybridState:
        """F(zeta) of the flow map F (F_iota under perturbation), returned as a tangent vector."""
        m, p = self.B.shape[1], self.d.size
        return HybridState(
            self.A @ state.x + self.B @ state.u, np.zeros(m), np.zeros(p), np.zeros(m), -self.rate_c, -self.rate_g
        )

    # -- G ---------------------------------------------------------------------------------------

    def gradient(self, z: NDArray[np.float64], ys: NDArray[np.float64]) -> NDArray[np.float64]:
        """nabla_u Phi(z, y_s) = Qu z + H^T Qy (y_s - yhat) (the gradient iteration of Section IV), nominal H."""
        return self.Qu @ z + self.H_gradient.T @ (self.Qy @ (ys - self.yhat))

    @cached_property
    def step_matrix(self) -> NDArray[np.float64]:
        """I - gamma Qu: the linear part of one gradient step with y_s held."""
        return np.eye(self.Qu.shape[0]) - self.gamma * self.Qu

    @cached_property
    def offset_gain(self) -> NDArray[np.float64]:
        """gamma H^T Qy, with the nominal H."""
        return self.gamma * self.H_gradient.T @ self.Qy

    def gradient_offset(self, ys: NDArray[np.float64]) -> NDArray[np.float64]:
        """gamma H^T Qy (y_s - yhat): the part of gamma grad that is constant while y_s is held."""
        return self.offset_gain @ (ys - self.yhat)

    def gradient_step(self, z: NDArray[np.float64], offset: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pi_U[z - gamma grad] = Pi_U[(I - gamma Qu) z - offset] with ``offset`` from :meth:`gradient_offset`."""
        return self.input_set.project(self.step_matrix @ z - offset)

    def gradient_steps(self, z: NDArray[np.float64], ys: NDArray[np.float64], k: int) -> NDArray[np.float64]:
        """z_0 = z and k steps of G1 (the jump map G1) with y_s held, each by :meth:`gradient_step`:
        the iterates as the rows of a (k + 1) x m array (batched in :func:`~hfo_analysis.kernels.gradient_iterator`)."""
        project, step_matrix, offset, iterates = self.input_set.project, self.step_matrix, self.gradient_offset(ys), [z]
        for _ in range(k):
            iterates.append(project(step_matrix @ iterates[-1] - offset))
        return np.array(iterates)

    def g1(self, state: HybridState) -> HybridState:
        """Case (i), the jump map G1: z+ = Pi_U[z - gamma grad], tau_g+ = tau_comp (+ theta_comp)."""
        z = self.gradient_step(state.z, self.gradient_offset(state.ys))
        return HybridState(state.x, state.u, state.ys, z, state.tau_c, self.tau_comp)

    @cached_property
    def sampled(self) -> tuple[int, NDArray[np.float64]]:
        """What y_s is sampled from at a Case (ii) jump, per :attr:`sampling`: ``(i, S)`` with
        y_s+ = S v_i + d and v = (x, u, z) before the jump, i.e. H u (pre_jump, the jump map G2 as
        written), H z (post_jump) or Psi x (measured)."""
        if self.sampling is Sampling.PRE_JUMP:
            return 1, self.H_sample
        if self.sampling is Sampling.POST_JUMP:
            return 2, self.H_sample
        return 0, self.Psi

    def sample_values(
        self, x: NDArray[np.float64], u: NDArray[np.float64], z: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The value y_s takes at a Case (ii) jump from (x, u, z), per :attr:`sampled`."""
        index, gain = self.sampled
        return gain @ (x, u, z)[index] + self.d

    def sample(self, state: HybridState) -> NDArray[np.float64]:
        """The value y_s takes at a Case (ii) jump from ``state``, per :attr:`sampling`."""
        return self.sample_values(state.x, state.u, state.z)

    def check_reset(self, tau_c: float) -> float:
        """``tau_c`` if it lies in the reset interval of G2 (the jump map G2); raises otherwise."""
        if not self.tau_c_low - RESET_TOLERANCE <= tau_c <= self.tau_c_high + RESET_TOLERANCE:
            raise ProblemError(f"reset: tau_c = {tau_c:g} outside [{self.tau_c_low:g}, {self.tau_c_high:g}]")
        return tau_c

    def g2(self, state: HybridState, tau_c: float) -> HybridState:
        """Case (ii), the jump map G2: u+ = z, y_s+ sampled, tau_c+ = ``tau_c`` in the reset interval."""
        tau_c = self.check_reset(tau_c)
        return HybridState(state.x, state.z.copy(), self.sample(state), state.z, tau_c, state.tau_g)

    def jump_kinds(self, state: HybridState, order: Case3Order = Case3Order.G1_FIRST) -> tuple[str, ...]:
        """The maps of G (the jump map G) applicable at ``state`` in D, in the order taken.

        Case (i) gives ``("G1",)``, Case (ii) ``("G2",)``; Case (iii) gives both, ordered by
        ``order``: after the first the state is still in D and the second follows.
        """
        if state.tau_c == 0.0 and state.tau_g == 0.0:
            return ("G1", "G2") if order is Case3Order.G1_FIRST else ("G2", "G1")
        if state.tau_g == 0.0:
            return ("G1",)
        if state.tau_c == 0.0:
            return ("G2",)
        return ()
