"""Exception hierarchy of :mod:`hfo_analysis`.

Every error the toolkit raises on purpose derives from :class:`HFOError`; the CLI turns it into
one line on stderr and exit status 2.
"""

from __future__ import annotations

__all__ = ["HFOError", "ProblemError", "SolverError", "CertificationError"]


class HFOError(Exception):
    """Root of every error raised by :mod:`hfo_analysis`."""


class ProblemError(HFOError, ValueError):
    """The problem data (plant, objective, input set, timing, ...) is malformed or inconsistent."""


class SolverError(HFOError, RuntimeError):
    """A numerical solver did not succeed (infeasible, unbounded, not converged)."""


class CertificationError(HFOError):
    """A certificate failed its rigorous verification."""
