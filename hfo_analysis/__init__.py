"""hfo_analysis: analysis and design of hybrid feedback optimization of linear plants.

The hybrid system H_FO of Chuy, Hale and Sanfelice ("A Hybrid Systems Model of Feedback
Optimization for Linear Systems: Convergence and Robustness"): a continuous-time LTI plant driven
by a discrete-time projected-gradient controller that samples the output intermittently.
"""

from .arc import Closeness, HybridArc, closeness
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
    "Closeness",
    "Diameter",
    "FOProblem",
    "HFOError",
    "HybridArc",
    "HybridFO",
    "HybridState",
    "InitialCondition",
    "InputSet",
    "LinearFlow",
    "Objective",
    "Perturbation",
    "Plant",
    "Polytope",
    "ProblemError",
    "ResetPolicy",
    "Sampling",
    "SolverError",
    "SteadyStateOptimum",
    "Timing",
    "closeness",
    "load_problem",
    "problem_from_dict",
    "reset_policy",
    "simulate",
]
