"""A ``measured`` certificate whose size does not grow with the plant: its transient by one norm.

With X = -A^{-1} B (the steady state of a held input) write the plant's state at an input change
as xi_p = X e_p + d_p. Over a period of length r (:mod:`.measured`),

    d_{p+1} = xi_{p+1} - X e_{p+1} = E(r) d_p + X (e_p - e_{p+1}),

since Gamma(r) = (E(r) - I) A^{-1} B = X - E(r) X; the sample the inner iterations see is
K xi_p = C e_p + z_p with K = gamma H_g^T Qy Psi, C = K X and z_p = K d_p. Let W > 0 and alpha > 0
satisfy A^T W + W A + 2 alpha W <= 0 (verified exactly), so ||E(r) d||_W <= e^{-alpha r} ||d||_W
<= eps ||d||_W for every period r >= r_low, eps^2 >= e^{-2 alpha r_low} (ball arithmetic); let
K^T K <= sigma^2 W (verified exactly), so ||z_p|| <= sigma ||d_p||_W. With Young's inequality,
for any eta > 0,

    ||d_{p+1}||_W^2 <= (1 + eta) eps^2 ||d_p||_W^2 + (1 + 1/eta) ||X (e_p - e_{p+1})||_W^2.

The certificate is V = e^T P e + beta ||d||_W^2, P >= I, beta > 0, with
V_{p+1} <= c^2 V_p for every count k and every period length. Choosing (1 + eta) eps^2
= (c^2 + eps^2) / 2 < c^2, the d-terms of V_{p+1} - c^2 V_p are at most
beta a_1 ||X (e_p - e_{p+1})||_W^2 + beta a_2 ||z_p||^2 with a_1 = (c^2 + eps^2) / (c^2 - eps^2)
and a_2 = -(c^2 - eps^2) / (2 sigma^2) < 0 (||d_p||_W^2 >= ||z_p||^2 / sigma^2). So it suffices
that, for each count k, on zeta = (e_p, z_p, Delta_0, ..., Delta_{k-1}) (a lifting as in
:mod:`.incremental`, with z_p an extra input of the coupling and e_{p+1} = w_k)

    ||e_{p+1}||_P^2 - c^2 ||e_p||_P^2 + beta (a_1 ||e_p - e_{p+1}||_G^2 + a_2 ||z_p||^2)
        + sum_l lambda_l g_l(zeta) <= 0,    G = X^T W X,

an LMI of dimension 2 m + k m whatever n, with the same projection constraints g_l; every
inequality, G, sigma^2 and the decay of W are decided in exact rationals. In (xi, e) the norm is
V = beta ||xi - X e||_W^2 + ||e||_P^2. The bound is a small-gain argument: it holds when the plant
settles within a period faster than the inner loop contracts (eps well below c), which is where
the certificates over cells of :mod:`.measured` are too large to solve (n + m beyond
``max_sdp_states``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import flint
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ..certify import ARB_PRECISION, arb_upper, as_fmpq, as_fmpq_mat, fmpq_to_float, rounded_fmpq_mat
from ..model import HybridFO
from .incremental import (
    MARGIN,
    ContractionSearch,
    IncrementalCertificate,
    PeriodInequality,
    PeriodLifting,
    blocks,
    certify,
    congruence,
    is_negative_semidefinite,
    multiplier_map,
    multiplier_term,
    period_inequality,
    preconditioned,
    projection_facts,
    rounded_multipliers,
    solved,
    to_float,
    verified_norm,
)
from .linear import exact_step_data
from .timing import IterationCounts

__all__ = ["PlantDecay", "plant_decay", "separated_lifting", "SeparatedSDP", "separated_certificate"]

#: alpha as a fraction of the plant's decay rate -max Re lambda(A) (W stays well conditioned).
DECAY_FRACTION = 0.5

#: Relative margin of sigma^2 above the float generalised eigenvalue before the exact check.
SIGMA_MARGIN = 1e-3


@dataclass(frozen=True, eq=False)
class PlantDecay:
    """The verified facts about the plant of the module notes, in exact rationals.

    Attributes
    ----------
    W
        W > 0 with A^T W + W A + 2 alpha W <= 0.
    X
        -A^{-1} B.
    K
        gamma H_g^T Qy Psi (the sample's map to the inner iterations).
    eps2
        eps^2 >= e^{-2 alpha r_low}: ||E(r)||_W^2 <= eps2 for every period r >= r_low.
    sigma2
        K^T K <= sigma2 W.
    """

    W: flint.fmpq_mat
    X: flint.fmpq_mat
    K: flint.fmpq_mat
    eps2: flint.fmpq
    sigma2: flint.fmpq

    @property
    def gram(self) -> flint.fmpq_mat:
        """G = X^T W X."""
        return self.X.transpose() * self.W * self.X


def _lyapunov_weight(A: NDArray[np.float64]) -> tuple[flint.fmpq_mat, flint.fmpq] | None:
    """(W, alpha) with W > 0 and A^T W + W A + 2 alpha W <= 0 decided exactly, alpha DECAY_FRACTION
    of the decay rate and W from (A + alpha I)^T W + W (A + alpha I) = -I; ``None`` if A is not
    Hurwitz or a check fails."""
    n = A.shape[0]
    decay = -float(np.max(np.linalg.eigvals(A).real))
    if not decay > 0:
        return None
    alpha = as_fmpq(DECAY_FRACTION * decay)
    W_float = scipy.linalg.solve_continuous_lyapunov((A + fmpq_to_float(alpha) * np.eye(n)).T, -np.eye(n))
    W_float = (W_float + W_float.T) / 2
    if not np.all(np.isfinite(W_float)):
        return None
    scale = float(np.max(np.abs(W_float)))
    W = rounded_fmpq_mat(W_float / scale) * as_fmpq(scale)
    A_q = as_fmpq_mat(A)
    if not is_negative_semidefinite(-W) or W.det() == 0:
        return None
    if not is_negative_semidefinite(A_q.transpose() * W + W * A_q + 2 * alpha * W):
        return None
    return W, alpha


def plant_decay(model: HybridFO, K: flint.fmpq_mat, period_low: float) -> PlantDecay | None:
    """The :class:`PlantDecay` of the model's plant, ``K`` the sample's map and ``period_low`` the
    shortest period; ``None`` if A is not Hurwitz or a check fails."""
    weight = _lyapunov_weight(model.A)
    if weight is None:
        return None
    W, alpha = weight
    with flint.ctx.workprec(ARB_PRECISION):
        eps2 = as_fmpq(arb_upper((-2 * flint.arb(alpha) * flint.arb(as_fmpq(period_low))).exp()))
    K_float, W_float = to_float(K), to_float(W)
    largest = float(scipy.linalg.eigh(K_float.T @ K_float, W_float, eigvals_only=True)[-1])
    sigma2 = as_fmpq(max(largest, 0.0) * (1 + SIGMA_MARGIN) + 1e-300)
    if not is_negative_semidefinite(K.transpose() * K - sigma2 * W):
        return None
    X = as_fmpq_mat(model.A).solve(-as_fmpq_mat(model.B))
    return PlantDecay(W, X, K, eps2, sigma2)


def separated_lifting(model: HybridFO) -> PeriodLifting:
    """The lifting on x = (e_p, z_p): w_0 = e_p, delta_i = a w_i - C e_p - z_p, x+ = (w_k, 0) (its
    second half unused: z_{p+1} enters only through beta ||d_{p+1}||_W^2)."""
    a, C = exact_step_data(model)
    m = a.nrows()
    return PeriodLifting(
        a,
        blocks([[C, 1]], [m], [m, m]),
        blocks([[1, 0]], [m], [m, m]),
        blocks([[0, 0], [0, 0]], [m, m], [m, m]),
        blocks([[1], [0]], [m, m], [m]),
        (blocks([[1, 0]], [m], [m, m]),),
    )


def _rows(matrix: flint.fmpq_mat, start: int, stop: int) -> flint.fmpq_mat:
    return flint.fmpq_mat([[matrix[i, j] for j in range(matrix.ncols())] for i in range(start, stop)])


@dataclass(frozen=True, eq=False)
class _Terms:
    """One count's inequality as maps of zeta: e_p, e_{p+1}, z_p, and its projection constraints."""

    ineq: PeriodInequality
    old: flint.fmpq_mat
    new: flint.fmpq_mat
    z: flint.fmpq_mat

    @classmethod
    def of(cls, ineq: PeriodInequality, m: int) -> _Terms:
        return cls(ineq, _rows(ineq.state, 0, m), _rows(ineq.new_state, 0, m), _rows(ineq.state, m, 2 * m))

    def transient(self, gram: flint.fmpq_mat) -> tuple[flint.fmpq_mat, flint.fmpq_mat]:
        """(D^T G D, Z^T Z): the quadratic forms of ||e_p - e_{p+1}||_G^2 and ||z_p||^2 in zeta."""
        D = self.old - self.new
        return D.transpose() * gram * D, self.z.transpose() * self.z


def transient_weights(c2: flint.fmpq, eps2: flint.fmpq, sigma2: flint.fmpq) -> tuple[flint.fmpq, flint.fmpq] | None:
    """(a_1, a_2) of the module notes at contraction c^2, or ``None`` when c^2 <= eps^2."""
    if c2 <= eps2:
        return None
    return (c2 + eps2) / (c2 - eps2), -(c2 - eps2) / (2 * sigma2)


class SeparatedSDP:
    """Find P >= I, beta >= 0 and multipliers for every count at a contraction c (module notes)."""

    def __init__(self, terms: list[_Terms], decay: PlantDecay, m: int) -> None:
        self.terms, self.decay, self.m = terms, decay, m
        gram = decay.gram
        self.c2, self.a1, self.a2 = (cp.Parameter(nonneg=True), cp.Parameter(nonneg=True), cp.Parameter())
        self.P = cp.Variable((m, m), symmetric=True)
        self.beta = cp.Variable(nonneg=True)
        self.lam = [cp.Variable(max(t.ineq.multipliers, 1), nonneg=True) for t in terms]
        constraints = [self.P >> np.eye(m)]
        P_vec = cp.vec(self.P, order="F")
        for t, lam in zip(terms, self.lam, strict=True):
            dim = t.ineq.dim
            step, disturbance = (to_float(q).ravel(order="F") for q in t.transient(gram))
            total = (
                congruence(to_float(t.new)) @ P_vec
                - self.c2 * (congruence(to_float(t.old)) @ P_vec)
                + (self.a1 * self.beta) * step
                + (self.a2 * self.beta) * disturbance
            )
            if t.ineq.groups:
                total = total + multiplier_map(t.ineq.left, t.ineq.right, t.ineq.groups, t.ineq.multipliers) @ lam
            constraints.append(cp.reshape(total, (dim, dim), order="F") << -MARGIN * np.eye(dim))
            for incoming, outgoing in t.ineq.balances:
                if incoming:
                    constraints.append(cp.sum(lam[list(incoming)]) <= cp.sum(lam[list(outgoing)]))
        self.problem = cp.Problem(cp.Minimize(0), constraints)

    def solve(self, c: float):
        """(the norm on (xi, e), P, beta, multipliers) at contraction ``c``, or ``None``."""
        weights = transient_weights(as_fmpq(c * c), self.decay.eps2, self.decay.sigma2)
        if weights is None:
            return None
        self.c2.value, self.a1.value, self.a2.value = c * c, *(fmpq_to_float(w) for w in weights)
        if not solved(self.problem) or self.P.value is None or self.beta.value is None:
            return None
        multipliers = [np.zeros(lam.shape) if lam.value is None else np.maximum(lam.value, 0.0) for lam in self.lam]
        return self._norm(self.P.value, float(self.beta.value)), self.P.value, float(self.beta.value), multipliers

    def _norm(self, P: NDArray[np.float64], beta: float) -> NDArray[np.float64]:
        """V on (xi, e): beta ||xi - X e||_W^2 + ||e||_P^2 as a matrix (floating point)."""
        W, X = to_float(self.decay.W), to_float(self.decay.X)
        WX = W @ X
        return beta * np.block([[W, -WX], [-WX.T, X.T @ WX]]) + np.block(
            [[np.zeros_like(W), np.zeros_like(WX)], [np.zeros_like(WX.T), P]]
        )

    def verify(self, solution, c2: flint.fmpq) -> bool:
        """Decide exactly: P > 0, beta > 0, c^2 > eps^2 and every count's inequality <= 0."""
        _, P_float, beta_float, multipliers = solution
        norm = verified_norm(P_float, 0.0, False)
        weights = transient_weights(c2, self.decay.eps2, self.decay.sigma2)
        beta = as_fmpq(beta_float)
        if norm is None or weights is None or beta <= 0:
            return False
        P, (a1, a2), gram = norm[0], weights, self.decay.gram
        for t, values in zip(self.terms, multipliers, strict=True):
            step, disturbance = t.transient(gram)
            lam = rounded_multipliers(values, t.ineq.balances)
            total = t.new.transpose() * P * t.new - c2 * (t.old.transpose() * P * t.old)
            total += beta * (a1 * step + a2 * disturbance)
            if not is_negative_semidefinite(total + multiplier_term(t.ineq.left, t.ineq.right, t.ineq.groups, lam)):
                return False
        return True


def separated_certificate(
    model: HybridFO,
    counts: IterationCounts,
    u: NDArray[np.float64],
    rate_lower: float,
    K: flint.fmpq_mat,
    lag: int,
    search: ContractionSearch,
) -> IncrementalCertificate | None:
    """The certificate of the module notes at the contractions of ``search`` (``lag``: the steps
    paired in the constraints), verified exactly; ``None`` when the plant's decay is not verified
    or no contraction is feasible."""
    decay = plant_decay(model, K, counts.period_low)
    if decay is None:
        return None
    lift = separated_lifting(model)
    facts = projection_facts(model, lift, u)
    m = lift.m
    terms = [_Terms.of(preconditioned(period_inequality(lift, k, facts, lag), lift, rate_lower), m) for k in counts.all]
    method = (
        "measured samples with the plant's transient bounded in one norm (V = e^T P e + beta ||xi - X e||_W^2, "
        "A^T W + W A + 2 alpha W <= 0) and the projection inequalities between steps"
    )
    return certify(SeparatedSDP(terms, decay, m), rate_lower, method, search)
