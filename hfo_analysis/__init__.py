"""hfo_analysis: analysis and design of hybrid feedback optimization of linear plants.

The hybrid system H_FO of Chuy, Hale and Sanfelice ("A Hybrid Systems Model of Feedback
Optimization for Linear Systems: Convergence and Robustness"): a continuous-time LTI plant driven
by a discrete-time projected-gradient controller that samples the output intermittently.

Importing the package does not import Dask: :mod:`hfo_analysis.sweep` imports ``dask`` and
``distributed`` only when :func:`run_sweep` runs.
"""

from __future__ import annotations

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
from .convergence import ConvergenceVerdict, closed_loop_verdict
from .design import PreFeedbackDesign, TradeoffPoint, design_prefeedback
from .errors import CertificationError, HFOError, ProblemError, SolverError
from .flow import LinearFlow
from .hypotheses import CheckReport, check_hypotheses
from .margins import complex_stability_radius, directional_margin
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
from .report.analysis import ProblemAnalysis, ReportOptions, SimulationSummary, analyse_problem
from .report.document import ReportFiles, write_report
from .robustness import (
    PerturbationDirection,
    RobustnessPoint,
    RobustnessResult,
    SampledSolution,
    perturbation_direction,
    robustness_margin,
)
from .sets import Ball, Box, Diameter, InputSet, Polytope
from .simulate import simulate
from .sweep import (
    SweepAxis,
    SweepInterrupted,
    SweepOptions,
    apply_point,
    evaluate_point,
    parse_set,
    run_sweep,
    sweep_points,
)
from .tuning import GammaTuning, TimingTuning, tune_gamma, tune_timing
from .worstcase import WorstCase, worst_case

__all__ = [
    "Algorithm",
    "Ball",
    "Box",
    "Case3Order",
    "CertificationError",
    "CertifiedBound",
    "CheckReport",
    "Closeness",
    "ConvergenceVerdict",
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
    "PerturbationDirection",
    "Plant",
    "Polytope",
    "PreFeedbackDesign",
    "ProblemAnalysis",
    "ProblemError",
    "Provenance",
    "Radii",
    "RateChoice",
    "ReportFiles",
    "ReportOptions",
    "ResetPolicy",
    "RobustnessPoint",
    "RobustnessResult",
    "SampledPeak",
    "SampledSolution",
    "Sampling",
    "SimulationSummary",
    "SolverError",
    "SpectralInfo",
    "SteadyStateOptimum",
    "StepSizeAnalysis",
    "SweepAxis",
    "SweepInterrupted",
    "SweepOptions",
    "Timing",
    "TimingTuning",
    "TradeoffPoint",
    "WorstCase",
    "analyse_problem",
    "apply_point",
    "certify_exponential_bound",
    "check_hypotheses",
    "choose_rate",
    "closed_loop_verdict",
    "closeness",
    "complex_stability_radius",
    "compute_constants",
    "design_prefeedback",
    "directional_margin",
    "evaluate_point",
    "load_problem",
    "parse_set",
    "perturbation_direction",
    "problem_from_dict",
    "radius_formula",
    "radius_function",
    "reset_policy",
    "robustness_margin",
    "run_sweep",
    "sampled_exponential_peak",
    "simulate",
    "spectral_info",
    "state_error_bound",
    "step_size_analysis",
    "sweep_points",
    "theorem1_bound",
    "theorem2_bound",
    "timescale_ell",
    "tune_gamma",
    "tune_timing",
    "verify_lyapunov_certificate",
    "worst_case",
    "write_report",
]
