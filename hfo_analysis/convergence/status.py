"""What a closed-loop verdict says, as one value instead of ``bool | None`` plus prose."""

from __future__ import annotations

from enum import Enum

__all__ = ["Verdict"]


class Verdict(Enum):
    """The answer of a verdict check, each member with its meaning.

    ``holds`` is the JSON value of the check (true / false / null); ``certified`` says whether the
    answer was verified rigorously (exact rationals) rather than computed in floating point.
    """

    #: Every solution converges: a global contraction rate_upper < 1, verified exactly.
    CONVERGES = "converges"
    #: An admissible periodic solution moves away from the optimum: its linearisation's spectral
    #: radius per period (rate_lower, floating point) exceeds 1.
    DIVERGES = "diverges"
    #: Neither: the rate bracket [rate_lower, rate_upper] contains 1.
    UNDECIDED = "undecided"
    #: The verdict could not be computed (an error, named in the detail).
    NOT_COMPUTED = "not computed"
    #: The statement is not claimed for this problem (e.g. Theorem 1's inequality when its hypotheses fail).
    NOT_APPLICABLE = "not applicable"

    @property
    def holds(self) -> bool | None:
        """True, False, or None (undecided, not computed, not applicable)."""
        return {Verdict.CONVERGES: True, Verdict.DIVERGES: False}.get(self)

    @property
    def certified(self) -> bool:
        """Whether the answer rests on an exactly verified certificate (only CONVERGES does)."""
        return self is Verdict.CONVERGES

    @property
    def decided(self) -> bool:
        """Whether the verdict answers the question (converges or diverges)."""
        return self.holds is not None
