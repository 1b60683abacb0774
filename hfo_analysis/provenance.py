"""How each reported number is obtained: the one declaration of the provenance texts.

:data:`CONSTANTS_PROVENANCE` says, for every number of ``hfo constants --json``
(:meth:`hfo_analysis.constants.HFOConstants.to_dict`), what it is and how it is computed, in plain
text. The JSON ``provenance`` map gives this text followed by the run-time details (the
eigen-solver, the certificate, the optimiser used for that problem); the CLI printer shows it as
it is and the LaTeX tables through :func:`hfo_analysis.report.latex.plain_math`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CONSTANTS_PROVENANCE", "FLOATING_POINT", "Provenance"]


@dataclass(frozen=True)
class Provenance:
    """How one reported number was obtained (its JSON object ``{"method": ..., "certified": ...}``)."""

    method: str
    certified: bool


#: The run-time detail of a number computed in floating point and not verified.
FLOATING_POINT = "floating point (numpy), not verified"

_RADIUS = "float evaluation of its formula with the reported rho_used, M, ||B||, d_U, q and ell"

#: JSON key -> how the number is obtained (plain text; the paper's names and equation numbers).
CONSTANTS_PROVENANCE: dict[str, str] = {
    "H": "H = -Psi A^(-1) B (Section II-B), LU solve (numpy)",
    "u_opt": "the solution u_tilde of problem (4), a QP",
    "x_opt": "x_tilde = -A^(-1) B u_tilde (numpy solve)",
    "eigenvalues": "eigenvalues of A",
    "rho": "min |Re lambda(A)|, the rate rho of Theorem 1",
    "defective": "the slowest eigenvalues of A have fewer eigenvectors than their multiplicity",
    "slow_eigenvalues": "the eigenvalues of A on the slowest real part",
    "algebraic_multiplicity": "algebraic multiplicity of the slowest eigenvalue",
    "geometric_multiplicity": "geometric multiplicity of the slowest eigenvalue (SVD rank)",
    "slow_eigenvalue_condition": "1/|y^H x| for unit left/right eigenvectors of the slowest eigenvalue",
    "eigenvector_condition": "condition number of the eigenvector basis of A (numpy cond)",
    "log_norm": "lambda_max((A + A^T)/2), numpy eigvalsh",
    "rho_used": "the decay rate rho' of ||e^(At)|| <= M e^(-rho' t), chosen to minimise r",
    "rate_ratio": "rho_used / rho",
    "M": "M with ||e^(At)|| <= M e^(-rho' t) for all t >= 0",
    "M_sampled": "sup of ||e^(At)|| e^(rho' t) sampled on a grid: a lower bound of the best M",
    "M_sampled_t": "where the sampled supremum M_sampled is attained",
    "norm_B": "||B||, spectral norm by SVD (numpy)",
    "L": "lambda_max(Qu + H^T Qy H), the L defined before Lemma 3, numpy eigvalsh",
    "mu_u": "lambda_min(Qu), numpy eigvalsh",
    "lambda_max_Qu": "lambda_max(Qu), numpy eigvalsh",
    "gamma": "the step size gamma, problem data ([algorithm] gamma)",
    "q": "q = 1 - 2 gamma mu_u + gamma^2 L^2 (Lemma 3)",
    "sqrt_q": "sqrt(q), the paper's factor per iteration in the proof of Theorem 1",
    "contraction_factor": "max_i |1 - gamma lambda_i(Qu)| = ||I - gamma Qu||_2, the sound factor per iteration",
    "gamma_max_paper": "2/(mu_u + L), the step-size interval of Theorems 1-2",
    "gamma_max_q": "2 mu_u / L^2: q < 1 iff gamma < this",
    "gamma_max_contraction": "2 / lambda_max(Qu): ||I - gamma Qu|| < 1 iff gamma < this",
    "ell": "largest integer ell with ell tau_comp <= tau_min (Assumption 2)",
    "tau_comp": "problem data ([timing] tau_comp)",
    "tau_min": "problem data ([timing] tau_min)",
    "tau_max": "problem data ([timing] tau_max)",
    "d_U": "the diameter d_U of U",
    "d_U_certified_upper": "verified upper bound of d_U",
    "norm_B_certified_upper": "verified upper bound of ||B|| (exact Gram-matrix test)",
    "r": "Theorem 1's radius with e^(-rho' tau_min), as defined above the theorem; " + _RADIUS,
    "r_proof": "the radius with e^(-rho' tau_max), as the proof of Theorem 1 supports; " + _RADIUS,
    "r_global": "Theorem 2's radius, e^(-2 rho' tau_max); " + _RADIUS,
    "r_sound": "the radius with the sound factor min(1, ||I - gamma Qu||)^ell for q^(ell/2); " + _RADIUS,
    "r_any_input": "M ||B|| d_U / rho': what any input sequence in U gives; " + _RADIUS,
    "r_certified_upper": "rigorous upper bound of r",
    "r_proof_certified_upper": "rigorous upper bound of r_proof",
    "r_global_certified_upper": "rigorous upper bound of r_global",
    "r_sound_certified_upper": "rigorous upper bound of r_sound",
    "r_any_input_certified_upper": "rigorous upper bound of r_any_input",
    "r_gradient": "CasADi gradient of the symbolic r (radius_function), M held fixed",
}
