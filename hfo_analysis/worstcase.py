"""Stability margins of A and worst-case model perturbations of H_FO^iota (Section V-B, issue 4).

Margins (Assumption 1 for A + A_hat):

* :func:`complex_stability_radius`: min over omega of sigma_min(A - i omega I), the smallest complex
  perturbation (spectral norm) that moves an eigenvalue onto the imaginary axis. Computed by the
  Boyd-Balakrishnan level-set iteration on the Hamiltonian [[A, -g I], [g I, -A^T]] (its
  imaginary eigenvalues i omega are the frequencies where a singular value of A - i omega I equals
  g) and refined by a bounded local minimisation over omega.
* :func:`directional_margin`: mu* = the smallest mu >= 0 with A + mu E not Hurwitz. A crossing of
  the imaginary axis means two eigenvalues with lambda_i + lambda_j = 0, i.e. the Kronecker sum
  (A + mu E) (+) (A + mu E) is singular: mu* is among the real positive eigenvalues of the pencil
  (A (+) A, -(E (+) E)) (this includes the real crossing det(A + mu E) = 0, generalised eigenvalues
  of (A, -E)); each candidate is confirmed on the spectrum of A + mu E and the result is checked
  against bisection on the spectral abscissa. Section VI: E = J gives mu* = 0.3 by the matrix
  determinant lemma (1 + mu 1^T A^-1 1 = 0), so Table I's mu >= 0.3 violate Assumption 1.

Worst case (:func:`worst_case`): over ||A_hat||_F <= a, ||B_hat||_F <= b, ||H_hat||_F <= h,
maximise ||x_inf - x_tilde|| where u_inf is the fixed point of the perturbed loop
u = Pi_U[u - gamma (Qu u + H^T Qy (y_s - yhat))] (y_s = (H + H_hat) u + d, or Psi x + d with the
``measured`` sampling; the gradient keeps the nominal H, G_{1,iota}) and
x_inf = -(A + A_hat)^-1 (B + B_hat) u_inf. One CasADi/IPOPT NLP is built and re-solved from several
starts; the box projection is handled exactly by an active-set pattern passed as a parameter.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from .budget import check_dense
from .convergence import closed_loop_verdict, iteration_counts
from .errors import ProblemError, SolverError
from .model import HybridFO, Sampling
from .problem import FOProblem, Perturbation
from .sets import Box
from .validation import as_matrix

__all__ = [
    "StabilityRadius",
    "DirectionalMargin",
    "WorstCase",
    "TimerEffect",
    "complex_stability_radius",
    "directional_margin",
    "direction_matrix",
    "perturbed_fixed_point",
    "asymptotic_error",
    "worst_case",
    "TABLE1_MU",
]

#: The values of mu in Table I of the paper.
TABLE1_MU = (0.1, 0.3, 0.5, 0.7, 0.9)


# -- margins -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StabilityRadius:
    """Complex stability radius r_C(A) = min_omega sigma_min(A - i omega I) (0 if A is not Hurwitz)."""

    value: float
    omega: float
    method: str


def _sigma_min(A: NDArray[np.float64], omega: float) -> float:
    return float(np.linalg.svd(A - 1j * omega * np.eye(A.shape[0]), compute_uv=False)[-1])


def _imaginary_frequencies(A: NDArray[np.float64], level: float) -> NDArray[np.float64]:
    """Non-negative omega with i omega an eigenvalue of the Hamiltonian [[A, -level I], [level I, -A^T]]."""
    n = A.shape[0]
    hamiltonian = np.block([[A, -level * np.eye(n)], [level * np.eye(n), -A.T]])
    eigenvalues = np.linalg.eigvals(hamiltonian)
    scale = max(1.0, float(np.linalg.norm(hamiltonian, 2)))
    on_axis = eigenvalues[np.abs(eigenvalues.real) <= 1e-8 * scale]
    return np.unique(np.round(np.abs(on_axis.imag), 14))


def complex_stability_radius(A: NDArray[np.float64], tol: float = 1e-10) -> StabilityRadius:
    """The complex stability radius of A (Assumption 1 margin, spectral norm).

    Boyd-Balakrishnan: start from the level g = min sigma_min at omega = 0 and |Im lambda(A)|;
    the Hamiltonian at level (1 - 2 tol) g has imaginary eigenvalues i omega_k bounding the
    intervals where sigma_min < g; the next level is the minimum at their midpoints. Stops when
    no such interval remains, then polishes omega by a bounded scalar minimisation.

    Examples
    --------
    >>> complex_stability_radius(np.diag([-1.0, -2.0])).value  # doctest: +ELLIPSIS
    1.0...
    """
    A = as_matrix(A, "A")
    eigenvalues = np.linalg.eigvals(A)
    if np.max(eigenvalues.real) >= 0:
        worst = eigenvalues[int(np.argmax(eigenvalues.real))]
        return StabilityRadius(0.0, float(abs(worst.imag)), "A is not Hurwitz: radius 0")
    candidates = np.unique(np.concatenate([[0.0], np.abs(eigenvalues.imag)]))
    values = [_sigma_min(A, w) for w in candidates]
    best = int(np.argmin(values))
    level, omega = values[best], float(candidates[best])
    for _ in range(100):
        frequencies = _imaginary_frequencies(A, level * (1 - 2 * tol))
        if frequencies.size < 2:
            break
        mids = np.concatenate([[0.0], 0.5 * (frequencies[:-1] + frequencies[1:])])
        trial = [_sigma_min(A, w) for w in mids]
        k = int(np.argmin(trial))
        if trial[k] >= level * (1 - tol):
            break
        level, omega = trial[k], float(mids[k])
    width = max(1e-3, 1e-2 * max(1.0, abs(omega)))
    polish = minimize_scalar(
        lambda w: _sigma_min(A, w),
        bounds=(max(0.0, omega - width), omega + width),
        method="bounded",
        options={"xatol": 1e-12},
    )
    if polish.fun < level:
        level, omega = float(polish.fun), float(polish.x)
    return StabilityRadius(
        float(level), omega, "Boyd-Balakrishnan level-set iteration (Hamiltonian eigenvalues) + bounded local polish"
    )


@dataclass(frozen=True)
class DirectionalMargin:
    """mu* = min{mu >= 0 : A + mu E not Hurwitz} for a direction E, and how it was found.

    Attributes
    ----------
    mu_star
        The margin (``inf`` if A + mu E is Hurwitz for every mu >= 0).
    crossing
        ``"real"`` (eigenvalue 0: det(A + mu E) = 0), ``"complex"`` (pair +- i omega) or ``"none"``.
    omega
        Frequency of the crossing eigenvalue.
    structured_radius
        mu* ||E||_2: the real structured stability radius along E.
    mu_bisection
        mu* from the independent bisection on the spectral abscissa (``None`` if not bracketed).
    violating_table1
        The mu of Table I (all >= mu*) for which A + mu E violates Assumption 1.
    """

    mu_star: float
    crossing: str
    omega: float
    structured_radius: float
    norm_E: float
    mu_bisection: float | None
    violating_table1: tuple[float, ...]
    method: str


def direction_matrix(spec: str | NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """The direction E: ``"ones"`` (all-ones J of Section VI) or an n x n matrix (validated)."""
    if isinstance(spec, str):
        if spec != "ones":
            raise ProblemError(f'direction: expected "ones" or an {n} x {n} matrix, found {spec!r}')
        return np.ones((n, n))
    return as_matrix(spec, "direction", rows=n, cols=n)


def _abscissa(M: NDArray[np.float64]) -> float:
    return float(np.max(np.linalg.eigvals(M).real))


def _crossing_candidates(A: NDArray[np.float64], E: NDArray[np.float64]) -> NDArray[np.float64]:
    """Real positive mu with (A + mu E) (+) (A + mu E) singular: eigenvalues of (A (+) A, -(E (+) E))."""
    n = A.shape[0]
    check_dense(n * n, "margin: the Kronecker sums A (+) A, E (+) E of the crossing test", copies=6)
    eye = np.eye(n)
    kron_A = np.kron(A, eye) + np.kron(eye, A)
    kron_E = np.kron(E, eye) + np.kron(eye, E)
    with np.errstate(all="ignore"):
        mus = scipy.linalg.eigvals(kron_A, -kron_E)
    mus = mus[np.isfinite(mus)]
    real = mus[np.abs(mus.imag) <= 1e-7 * np.maximum(1.0, np.abs(mus))].real
    # det(A + mu E) = 0 directly (more accurate for the real crossing)
    with np.errstate(all="ignore"):
        direct = scipy.linalg.eigvals(A, -E)
    direct = direct[np.isfinite(direct)]
    direct = direct[np.abs(direct.imag) <= 1e-7 * np.maximum(1.0, np.abs(direct))].real
    return np.unique(np.concatenate([real, direct])[np.concatenate([real, direct]) > 0])


def _bisection_margin(A: NDArray[np.float64], E: NDArray[np.float64], upper: float) -> float | None:
    """First mu in (0, upper] where the spectral abscissa of A + mu E reaches 0 (scan + bisection)."""
    grid = np.linspace(0.0, upper, 401)
    values = [_abscissa(A + mu * E) for mu in grid]
    index = next((i for i, v in enumerate(values) if v >= 0), None)
    if index is None or index == 0:
        return None
    lo, hi = grid[index - 1], grid[index]
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _abscissa(A + mid * E) < 0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * max(1.0, hi):
            break
    return float(0.5 * (lo + hi))


def directional_margin(A: NDArray[np.float64], E: NDArray[np.float64]) -> DirectionalMargin:
    """mu* for A + mu E (see the module notes); A must be Hurwitz.

    Examples
    --------
    Section VI: A = 3(N - I) (N the shift), E = J; 1^T A^-1 1 = -10/3, so mu* = 0.3.
    """
    A = as_matrix(A, "A")
    E = direction_matrix(E, A.shape[0])
    if _abscissa(A) >= 0:
        raise ProblemError("A: expected a Hurwitz matrix for a stability margin (Assumption 1 fails already)")
    norm_E = float(np.linalg.norm(E, 2))
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    mu_star, crossing, omega = np.inf, "none", 0.0
    for mu in _crossing_candidates(A, E):
        eigenvalues = np.linalg.eigvals(A + mu * E)
        on_axis = eigenvalues[np.abs(eigenvalues.real) <= 1e-6 * scale * max(1.0, mu * norm_E)]
        if on_axis.size:
            mu_star = float(mu)
            w = float(np.max(np.abs(on_axis.imag)))
            crossing = "real" if w <= 1e-6 * scale else "complex"
            omega = 0.0 if crossing == "real" else w
            break
    method = "Kronecker-sum pencil (A(+)A, -(E(+)E)) and det(A + mu E) = 0 via eig(A, -E), confirmed on eig(A + mu E)"
    upper = 2 * mu_star if np.isfinite(mu_star) else 10.0 * scale / max(norm_E, 1e-300)
    mu_bisection = _bisection_margin(A, E, upper)
    if mu_bisection is not None and mu_bisection < mu_star * (1 - 1e-6):
        mu_star, method = mu_bisection, "bisection on the spectral abscissa (pencil candidates missed the crossing)"
        eigenvalues = np.linalg.eigvals(A + mu_star * E)
        top = eigenvalues[int(np.argmax(eigenvalues.real))]
        omega = float(abs(top.imag))
        crossing = "real" if omega <= 1e-6 * scale else "complex"
    violating = tuple(mu for mu in TABLE1_MU if mu >= mu_star - 1e-12 and _abscissa(A + mu * E) >= -1e-12 * scale)
    return DirectionalMargin(mu_star, crossing, omega, mu_star * norm_E, norm_E, mu_bisection, violating, method)


# -- worst case --------------------------------------------------------------------------------------


def _sample_gain(
    problem: FOProblem,
    sampling: Sampling,
    A_hat: NDArray[np.float64],
    B_hat: NDArray[np.float64],
    H_hat: NDArray[np.float64],
) -> NDArray[np.float64]:
    plant = problem.plant
    if sampling is Sampling.MEASURED:
        return -plant.Psi @ np.linalg.solve(plant.A + A_hat, plant.B + B_hat)
    return problem.H + H_hat


def perturbed_fixed_point(
    problem: FOProblem,
    A_hat: NDArray[np.float64],
    B_hat: NDArray[np.float64],
    H_hat: NDArray[np.float64],
    sampling: Sampling | str = Sampling.PRE_JUMP,
    max_iter: int = 200000,
) -> NDArray[np.float64]:
    """u_inf = Pi_U[u_inf - t (K u_inf + c)] by projected fixed-point iteration (numpy).

    K = Qu + H^T Qy H_s with H_s = H + H_hat (or the perturbed plant's DC gain for ``measured``),
    c = H^T Qy (d - yhat); t = lambda_min(sym K) / ||K||^2 makes the map a contraction.

    Raises
    ------
    SolverError
        If sym K is not positive definite (no unique fixed point guaranteed) or no convergence.
    """
    sampling = Sampling(sampling)
    H, Qu, Qy = problem.H, problem.objective.Qu, problem.objective.Qy
    K = Qu + H.T @ Qy @ _sample_gain(problem, sampling, A_hat, B_hat, H_hat)
    c = H.T @ Qy @ (problem.plant.d - problem.objective.yhat)
    smallest = float(np.linalg.eigvalsh((K + K.T) / 2)[0])
    if smallest <= 0:
        raise SolverError("perturbed fixed point: Qu + H^T Qy H_s is not positive definite; no unique fixed point")
    step = smallest / float(np.linalg.norm(K, 2)) ** 2
    project = problem.input_set.project
    u = project(np.zeros(K.shape[0]))
    for _ in range(max_iter):
        new = project(u - step * (K @ u + c))
        if np.linalg.norm(new - u) <= 1e-15 * (1 + np.linalg.norm(u)):
            return new
        u = new
    raise SolverError("perturbed fixed point: the projected iteration did not converge")


def asymptotic_error(
    problem: FOProblem,
    A_hat: NDArray[np.float64],
    B_hat: NDArray[np.float64],
    H_hat: NDArray[np.float64],
    sampling: Sampling | str = Sampling.PRE_JUMP,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """(||x_inf - x_tilde||, u_inf, x_inf) with x_inf = -(A + A_hat)^-1 (B + B_hat) u_inf."""
    u = perturbed_fixed_point(problem, A_hat, B_hat, H_hat, sampling)
    x = -np.linalg.solve(problem.plant.A + A_hat, (problem.plant.B + B_hat) @ u)
    return float(np.linalg.norm(x - problem.optimum.x)), u, x


@dataclass(frozen=True, eq=False)
class TimerEffect:
    """Effect of the problem's timer perturbations (kappa, theta) alone on H_FO^iota."""

    nominal_counts: tuple[int, ...]
    perturbed_counts: tuple[int, ...]
    nominal_converges: bool | None
    perturbed_converges: bool | None
    detail: str


@dataclass(frozen=True, eq=False)
class WorstCase:
    """The worst asymptotic error over the Frobenius-norm balls of A_hat, B_hat, H_hat.

    ``error`` is ``None`` when ``unbounded`` (then ``A_hat`` is a destabilising perturbation).
    ``converges`` is the sharp verdict (:func:`closed_loop_verdict`) for the maximiser.
    """

    bounds: tuple[float, float, float]
    unbounded: bool
    error: float | None
    A_hat: NDArray[np.float64]
    B_hat: NDArray[np.float64]
    H_hat: NDArray[np.float64]
    u_inf: NDArray[np.float64] | None
    x_inf: NDArray[np.float64] | None
    nominal_error: float
    converges: bool | None
    converges_detail: str
    perturbed_hurwitz: bool
    starts: int
    solves: int
    successful_solves: int
    sampling: Sampling
    method: str
    timer: TimerEffect | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (the keys of issue 4)."""
        a, b, h = self.bounds
        timer = None
        if self.timer is not None:
            t = self.timer
            timer = {
                "nominal_iteration_counts": list(t.nominal_counts),
                "perturbed_iteration_counts": list(t.perturbed_counts),
                "nominal_converges": t.nominal_converges,
                "perturbed_converges": t.perturbed_converges,
                "detail": t.detail,
            }
        return {
            "delta_A": a,
            "delta_B": b,
            "delta_H": h,
            "unbounded": self.unbounded,
            "error": self.error,
            "nominal_error": self.nominal_error,
            "A_hat": self.A_hat.tolist(),
            "B_hat": self.B_hat.tolist(),
            "H_hat": self.H_hat.tolist(),
            "norms_F": [float(np.linalg.norm(m)) for m in (self.A_hat, self.B_hat, self.H_hat)],
            "u_inf": None if self.u_inf is None else self.u_inf.tolist(),
            "x_inf": None if self.x_inf is None else self.x_inf.tolist(),
            "converges": self.converges,
            "converges_detail": self.converges_detail,
            "perturbed_hurwitz": self.perturbed_hurwitz,
            "starts": self.starts,
            "solves": self.solves,
            "successful_solves": self.successful_solves,
            "sampling": self.sampling.value,
            "timer": timer,
            "method": self.method,
            "notes": list(self.notes),
        }


def _patterns(m: int) -> list[tuple[int, ...]]:
    """Active-set patterns per input: 0 free, 1 at the lower bound, 2 at the upper bound."""
    if 3**m <= 27:
        return list(itertools.product((0, 1, 2), repeat=m))
    return [(0,) * m]


def _pattern_of(u: NDArray[np.float64], box: Box) -> tuple[int, ...]:
    tol = 1e-9 * (1 + np.abs(u))
    return tuple(
        1 if ui <= lo + t else 2 if ui >= hi - t else 0
        for ui, lo, hi, t in zip(u, box.lower, box.upper, tol, strict=True)
    )


def _build_nlp(problem: FOProblem, sampling: Sampling) -> tuple[ca.Function, dict[str, Any]]:
    """The NLP max ||x - x_tilde||^2 s.t. norm balls, (A + A_hat) x + (B + B_hat) u = 0, fixed point.

    The fixed point of u = Pi_box[u - gamma g(u)] with a given active-set pattern (parameters
    f, l, r in {0, 1}^m, f + l + r = 1) is: f g = 0 on free inputs, u = lower where l, u = upper
    where r, with l g >= 0 and r g <= 0 (the gradient points out of the box), u in the box.
    """
    plant, objective = problem.plant, problem.objective
    n, m, p = plant.n, plant.m, plant.p
    H = problem.H
    dA, dB, dH = ca.SX.sym("dA", n, n), ca.SX.sym("dB", n, m), ca.SX.sym("dH", p, m)
    u, x = ca.SX.sym("u", m), ca.SX.sym("x", n)
    free, low, up = ca.SX.sym("f", m), ca.SX.sym("l", m), ca.SX.sym("r", m)
    box = problem.input_set
    assert isinstance(box, Box)
    ys = ca.mtimes(plant.Psi, x) + plant.d if sampling is Sampling.MEASURED else ca.mtimes(H + dH, u) + plant.d
    g = ca.mtimes(objective.Qu, u) + ca.mtimes(H.T @ objective.Qy, ys - objective.yhat)
    constraints = [
        ca.sumsqr(dA),
        ca.sumsqr(dB),
        ca.sumsqr(dH),
        ca.mtimes(plant.A + dA, x) + ca.mtimes(plant.B + dB, u),
        free * g + low * (u - box.lower) + up * (u - box.upper),
        low * g,
        -up * g,
    ]
    w = ca.vertcat(ca.vec(dA), ca.vec(dB), ca.vec(dH), u, x)
    error = x - problem.optimum.x
    nlp = {"x": w, "p": ca.vertcat(free, low, up), "f": -ca.sumsqr(error), "g": ca.vertcat(*constraints)}
    options = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.max_iter": 300, "ipopt.tol": 1e-10}
    solver = ca.nlpsol("worst_case", "ipopt", nlp, options)
    return solver, {"n": n, "m": m, "p": p}


def _sphere_point(rng: np.random.Generator, shape: tuple[int, int], radius: float) -> NDArray[np.float64]:
    if radius == 0:
        return np.zeros(shape)
    sample = rng.standard_normal(shape)
    return radius * sample / np.linalg.norm(sample)


def _unpack(w: NDArray[np.float64], n: int, m: int, p: int):
    sizes = np.cumsum([n * n, n * m, p * m])
    A_hat = w[: sizes[0]].reshape((n, n), order="F")
    B_hat = w[sizes[0] : sizes[1]].reshape((n, m), order="F")
    H_hat = w[sizes[1] : sizes[2]].reshape((p, m), order="F")
    return A_hat, B_hat, H_hat


def _hurwitz(M: NDArray[np.float64]) -> bool:
    return _abscissa(M) < -1e-12 * max(1.0, float(np.linalg.norm(M, 2)))


def _timer_effect(problem: FOProblem, sampling: Sampling) -> TimerEffect | None:
    pert = problem.perturbation
    if pert is None:
        return None
    timers_only = problem.replace(
        perturbation=Perturbation(
            kappa_c=pert.kappa_c,
            kappa_g=pert.kappa_g,
            theta_comp=pert.theta_comp,
            theta_min=pert.theta_min,
            theta_max=pert.theta_max,
        )
    )
    nominal = iteration_counts(HybridFO.from_problem(problem, sampling=sampling))
    perturbed = iteration_counts(HybridFO.from_problem(timers_only, perturbed=True, sampling=sampling))
    v_nom = closed_loop_verdict(problem, sampling, perturbed=False)
    v_pert = closed_loop_verdict(timers_only, sampling, perturbed=True)
    detail = (
        f"inner iterations per input period: nominal {nominal.k_min}..{nominal.k_max}, with the timer "
        f"perturbations {perturbed.k_min}..{perturbed.k_max}; verdict nominal {v_nom.holds}, perturbed timers "
        f"{v_pert.holds} ({v_pert.detail})"
    )
    return TimerEffect(nominal.all, perturbed.all, v_nom.holds, v_pert.holds, detail)


def _verdict_for(
    problem: FOProblem,
    sampling: Sampling,
    A_hat: NDArray[np.float64],
    B_hat: NDArray[np.float64],
    H_hat: NDArray[np.float64],
) -> tuple[bool | None, str, bool]:
    timers = problem.perturbation or Perturbation()
    perturbed = problem.replace(perturbation=replace(timers, A_hat=A_hat, B_hat=B_hat, H_hat=H_hat, scale=1.0))
    if not _hurwitz(problem.plant.A + A_hat):
        return False, "x does not converge: A + A_hat is not Hurwitz (Assumption 1 fails)", False
    try:
        verdict = closed_loop_verdict(perturbed, sampling, perturbed=True)
    except (SolverError, ProblemError) as error:
        return None, f"could not decide: {error}", True
    return verdict.holds, verdict.detail, True


def worst_case(
    problem: FOProblem,
    delta_A: float,
    delta_B: float,
    delta_H: float,
    *,
    sampling: Sampling | str = Sampling.PRE_JUMP,
    starts: int = 12,
    seed: int = 0,
) -> WorstCase:
    """Worst asymptotic error ||x_inf - x_tilde|| over ||A_hat||_F <= a, ||B_hat||_F <= b, ||H_hat||_F <= h.

    If a >= sigma_min(A), A + A_hat can be made singular (A_hat = -sigma_min u v^T) and the worst
    case is unbounded. Otherwise A + A_hat is invertible on the whole ball and one IPOPT NLP
    (:func:`_build_nlp`) is solved from ``starts`` random points on the norm spheres, each with the
    active-set pattern of its own fixed point, plus every pattern from the best start. Each IPOPT
    result is re-evaluated with the numpy projected fixed-point iteration; the reported error is
    that independent value.

    Raises
    ------
    ProblemError
        Negative bounds, or an input set other than a box.
    """
    sampling = Sampling(sampling)
    bounds = []
    for name, value in (("delta_A", delta_A), ("delta_B", delta_B), ("delta_H", delta_H)):
        number = float(value)
        if not np.isfinite(number) or number < 0:
            raise ProblemError(f"{name}: expected a non-negative number, found {value!r}")
        bounds.append(number)
    a, b, h = bounds
    plant = problem.plant
    n, m, p = plant.n, plant.m, plant.p
    zeros = (np.zeros((n, n)), np.zeros((n, m)), np.zeros((p, m)))
    nominal_error = asymptotic_error(problem, *zeros, sampling=sampling)[0]
    timer = _timer_effect(problem, sampling)
    U, s, Vt = np.linalg.svd(plant.A)
    if a >= s[-1]:
        A_hat = -s[-1] * np.outer(U[:, -1], Vt[-1])
        detail = (
            f"unbounded: ||A_hat||_F = {a:g} >= sigma_min(A) = {s[-1]:.6g}, so A + A_hat can be singular "
            "(A_hat = -sigma_min u v^T); no steady state"
        )
        return WorstCase(
            bounds=(a, b, h),
            unbounded=True,
            error=None,
            A_hat=A_hat,
            B_hat=zeros[1],
            H_hat=zeros[2],
            u_inf=None,
            x_inf=None,
            nominal_error=nominal_error,
            converges=False,
            converges_detail=detail,
            perturbed_hurwitz=False,
            starts=0,
            solves=0,
            successful_solves=0,
            sampling=sampling,
            method="closed form: rank-one singularising perturbation (a >= sigma_min(A))",
            timer=timer,
        )
    if not isinstance(problem.input_set, Box):
        raise ProblemError("input_set: the worst-case NLP supports box input sets only")
    solver, _ = _build_nlp(problem, sampling)
    rng = np.random.default_rng(seed)
    big = 1e20
    lbx = np.concatenate([-big * np.ones(n * n + n * m + p * m), problem.input_set.lower, -big * np.ones(n)])
    ubx = np.concatenate([big * np.ones(n * n + n * m + p * m), problem.input_set.upper, big * np.ones(n)])
    for (lo, hi), radius in zip(
        ((0, n * n), (n * n, n * n + n * m), (n * n + n * m, n * n + n * m + p * m)), bounds, strict=True
    ):
        if radius == 0:
            lbx[lo:hi] = ubx[lo:hi] = 0.0
    lbg = np.concatenate([-big * np.ones(3), np.zeros(n + m), np.zeros(2 * m)])
    ubg = np.concatenate([[a**2, b**2, h**2], np.zeros(n + m), big * np.ones(2 * m)])

    def evaluate(mats) -> tuple[float, NDArray[np.float64], NDArray[np.float64]] | None:
        try:
            return asymptotic_error(problem, *mats, sampling=sampling)
        except (SolverError, np.linalg.LinAlgError):
            return None

    best: tuple[float, tuple, NDArray[np.float64], NDArray[np.float64]] | None = None
    successes, runs = 0, 0

    def solve(mats, pattern) -> None:
        nonlocal best, successes, runs
        result = evaluate(mats)
        if result is None:
            return
        _, u0, x0 = result
        params = np.concatenate(
            [[1.0 * (k == 0) for k in pattern], [1.0 * (k == 1) for k in pattern], [1.0 * (k == 2) for k in pattern]]
        )
        w0 = np.concatenate([mats[0].ravel(order="F"), mats[1].ravel(order="F"), mats[2].ravel(order="F"), u0, x0])
        sol = solver(x0=w0, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        runs += 1
        if not solver.stats()["success"]:
            return
        w = np.asarray(sol["x"], dtype=float).ravel()
        cand = _unpack(w, n, m, p)
        norms = [np.linalg.norm(M) for M in cand]
        # project back onto the balls (IPOPT tolerance), then evaluate independently
        cand = tuple(M * min(1.0, r / nm) if nm > 0 else M for M, r, nm in zip(cand, bounds, norms, strict=True))
        checked = evaluate(cand)
        if checked is None:
            return
        successes += 1
        if best is None or checked[0] > best[0]:
            best = (checked[0], cand, checked[1], checked[2])

    for _ in range(starts):
        mats = (_sphere_point(rng, (n, n), a), _sphere_point(rng, (n, m), b), _sphere_point(rng, (p, m), h))
        result = evaluate(mats)
        if result is None:
            continue
        if best is None or result[0] > best[0]:
            best = (result[0], mats, result[1], result[2])
        solve(mats, _pattern_of(result[1], problem.input_set))
    if best is None:
        raise SolverError("worst case: no start gave a well-defined fixed point")
    for pattern in _patterns(m):
        solve(best[1], pattern)
    error, mats, u_inf, x_inf = best
    notes = []
    r_C = complex_stability_radius(plant.A).value
    if a < r_C:
        notes.append(
            f"delta_A = {a:g} < the complex stability radius {r_C:.6g} of A (<= ||A_hat||_2 <= ||A_hat||_F): "
            "A + A_hat is Hurwitz for every admissible A_hat, so Assumption 1 holds on the whole ball"
        )
    else:
        notes.append(
            f"delta_A = {a:g} >= the complex stability radius {r_C:.6g} of A: some real perturbations of that size "
            "may make A + A_hat non-Hurwitz (the NLP does not exclude them); the maximiser's own spectrum is checked"
        )
    converges, detail, hurwitz = _verdict_for(problem, sampling, *mats)
    method = (
        f"multi-start IPOPT (CasADi nlpsol built once, {runs} solves) with the box projection as an active-set "
        "pattern parameter; every result re-evaluated by a numpy projected fixed-point iteration"
    )
    return WorstCase(
        bounds=(a, b, h),
        unbounded=False,
        error=float(error),
        A_hat=mats[0],
        B_hat=mats[1],
        H_hat=mats[2],
        u_inf=u_inf,
        x_inf=x_inf,
        nominal_error=nominal_error,
        converges=converges,
        converges_detail=detail,
        perturbed_hurwitz=hurwitz,
        starts=starts,
        solves=runs,
        successful_solves=successes,
        sampling=sampling,
        method=method,
        timer=timer,
        notes=tuple(notes),
    )
