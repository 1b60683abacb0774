"""hfo_analysis: analysis and design of hybrid feedback optimization of linear plants.

The hybrid system H_FO of Chuy, Hale and Sanfelice ("A Hybrid Systems Model of Feedback
Optimization for Linear Systems: Convergence and Robustness"): a continuous-time LTI plant driven
by a discrete-time projected-gradient controller that samples the output intermittently.
"""

from .arc import Closeness, HybridArc, closeness
from .certify import (
    CertifiedBound,
    ExponentialBound,
    LyapunovCheck,
    LyapunovSDP,
    LyapunovSolution,
    certify_exponential_bound,
    verify_lyapunov_certificate,
)
from .constants import (
    HFOConstants,
    Provenance,
    Radii,
    RateChoice,
    SampledPeak,
    SpectralInfo,
    StepSizeAnalysis,
    choose_rate,
    compute_constants,
    radius_formula,
    radius_function,
    sampled_exponential_peak,
    spectral_info,
    state_error_bound,
    step_size_analysis,
    theorem1_bound,
    theorem2_bound,
    timescale_ell,
)
from .design import GammaTuning, PreFeedbackDesign, TradeoffPoint, design_prefeedback, tune_gamma
from .errors import CertificationError, HFOError, ProblemError, SolverError
from .flow import LinearFlow
from .model import Case3Order, HybridFO, HybridState, ResetPolicy, Sampling, reset_policy
from .problem import (
    Algorithm,
    FOProblem,
    InitialCondition,
    Objective,
    Perturbation,
    Plant,
    SteadyStateOptimum,
    Timing,
    load_problem,
    problem_from_dict,
)
from .sets import Ball, Box, Diameter, InputSet, Polytope
from .simulate import simulate

__all__ = [
    "Algorithm",
    "Ball",
    "Box",
    "CertificationError",
    "Case3Order",
    "CertifiedBound",
    "Closeness",
    "Diameter",
    "ExponentialBound",
    "FOProblem",
    "GammaTuning",
    "HFOConstants",
    "HFOError",
    "HybridArc",
    "HybridFO",
    "HybridState",
    "InitialCondition",
    "InputSet",
    "LinearFlow",
    "LyapunovCheck",
    "LyapunovSDP",
    "LyapunovSolution",
    "Objective",
    "Perturbation",
    "Plant",
    "Polytope",
    "PreFeedbackDesign",
    "ProblemError",
    "Provenance",
    "Radii",
    "RateChoice",
    "ResetPolicy",
    "SampledPeak",
    "Sampling",
    "SolverError",
    "SpectralInfo",
    "SteadyStateOptimum",
    "StepSizeAnalysis",
    "Timing",
    "TradeoffPoint",
    "certify_exponential_bound",
    "choose_rate",
    "closeness",
    "compute_constants",
    "design_prefeedback",
    "load_problem",
    "problem_from_dict",
    "radius_formula",
    "radius_function",
    "reset_policy",
    "sampled_exponential_peak",
    "simulate",
    "spectral_info",
    "state_error_bound",
    "step_size_analysis",
    "theorem1_bound",
    "theorem2_bound",
    "timescale_ell",
    "tune_gamma",
    "verify_lyapunov_certificate",
]
