"""hfo_analysis: analysis and design of hybrid feedback optimization of linear plants.

The hybrid system H_FO of Chuy, Hale and Sanfelice ("A Hybrid Systems Model of Feedback
Optimization for Linear Systems: Convergence and Robustness"): a continuous-time LTI plant driven
by a discrete-time projected-gradient controller that samples the output intermittently.

Every public name is exported lazily (PEP 562): ``import hfo_analysis`` imports none of its
modules, and ``hfo_analysis.NAME`` imports the module defining NAME on first use, so the cost of
cvxpy, CasADi, python-control, matplotlib or Dask is paid only by what needs them.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

#: The public names, by the module (relative to the package) that defines them: what users call and
#: the types of what it returns. Internals (the compiled SDPs, the flow maps, the sweep's helpers)
#: stay importable from their modules but are not part of this list.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "arc": ("Closeness", "HybridArc", "closeness"),
    "certify": (
        "CertifiedBound",
        "ExponentialBound",
        "LyapunovCheck",
        "certify_exponential_bound",
        "verify_lyapunov_certificate",
    ),
    "constants": (
        "HFOConstants",
        "Radii",
        "RateChoice",
        "SampledPeak",
        "SpectralInfo",
        "StepSizeAnalysis",
        "choose_rate",
        "compute_constants",
        "radius_formula",
        "radius_function",
        "sampled_exponential_peak",
        "spectral_info",
        "state_error_bound",
        "step_size_analysis",
        "theorem1_bound",
        "theorem2_bound",
        "timescale_ell",
    ),
    "convergence": ("ConvergenceVerdict", "closed_loop_verdict"),
    "convergence.timing": ("IterationCounts",),
    "design": ("PreFeedbackDesign", "TradeoffPoint", "design_prefeedback"),
    "errors": ("CertificationError", "HFOError", "ProblemError", "SolverError"),
    "hypotheses": ("Check", "CheckReport", "check_hypotheses"),
    "lti": ("Controllability", "HurwitzTest", "ModeMargin", "dc_gain", "is_hurwitz", "steady_state"),
    "margins": ("DirectionalMargin", "StabilityRadius", "complex_stability_radius", "directional_margin"),
    "model": ("HybridFO", "HybridState"),
    "optimum": ("SteadyStateOptimum", "steady_state_optimum"),
    "semantics": ("Case3Order", "ResetPolicy", "Sampling", "Semantics", "parse_semantics", "reset_policy"),
    "problem": (
        "Algorithm",
        "FOProblem",
        "InitialCondition",
        "Objective",
        "Perturbation",
        "Plant",
        "Timing",
        "load_problem",
        "problem_from_dict",
    ),
    "report.analysis": ("ProblemAnalysis", "ReportOptions", "SimulationSummary", "analyse_problem"),
    "report.document": ("ReportFiles", "write_report"),
    "robustness": (
        "PerturbationDirection",
        "RobustnessPoint",
        "RobustnessResult",
        "SampledSolution",
        "perturbation_direction",
        "robustness_margin",
    ),
    "sets": ("Ball", "Box", "Diameter", "InputSet", "Polytope"),
    "simulate": ("simulate",),
    "sweep": (
        "SweepAxis",
        "SweepInterrupted",
        "SweepOptions",
        "evaluate_point",
        "parse_set",
        "run_sweep",
        "sweep_points",
    ),
    "provenance": ("CONSTANTS_PROVENANCE", "Provenance"),
    "serialise": ("to_json",),
    "tuning": ("GammaPoint", "GammaTuning", "TimingPoint", "TimingTuning", "tune_gamma", "tune_timing"),
    "worstcase": ("TimerEffect", "UpperBound", "WorstCase", "worst_case"),
}

_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str) -> Any:
    """Import the module that defines ``name`` and return it (cached in the package)."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package's module type. ``simulate`` is both a module and the function it exports; the
    import system binds the module to the package when it first imports it, so this property keeps
    ``hfo_analysis.simulate`` the function (``importlib.import_module("hfo_analysis.simulate")``
    still returns the module)."""

    @property
    def simulate(self) -> Any:
        return importlib.import_module(".simulate", __name__).simulate

    @simulate.setter
    def simulate(self, value: Any) -> None:
        """Ignore the import system binding the submodule; the property resolves the function."""


sys.modules[__name__].__class__ = _Package
