"""The choices the paper leaves open, as one frozen, validated object (README, "Sampling semantics").

H_FO is set-valued or ambiguous in three places: the value y_s takes at a Case (ii) jump
(:class:`Sampling`), the order of G1 and G2 inside G3 = G1 u G2 (:class:`Case3Order`) and the value
tau_c is reset to in its interval (:class:`ResetPolicy`, seeded by ``seed`` when random). A
:class:`Semantics` holds the four; :func:`parse_semantics` is the one parser every entry point
(simulation, verdict, checks, worst case, robustness, tuning, sweeps, report, CLI) calls, so that
defaults and error messages are the same everywhere.

The defaults (:data:`DEFAULT_SEMANTICS`): ``pre_jump`` (the jump map G2 as written),
``g1_first``, ``mid`` (the centre of the reset interval: the policy of the report, the study and
``hfo plot``, and the one under which the paper's Figure 1 reproduces) and seed 0.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any

import numpy as np

from .errors import ProblemError
from .validation import as_choice

__all__ = [
    "Sampling",
    "Case3Order",
    "ResetPolicy",
    "reset_policy",
    "Semantics",
    "parse_semantics",
    "DEFAULT_SEMANTICS",
    "DEFAULT_T_END",
]

#: A value of the reset policy may lie this far outside the reset interval (rounding of its ends).
RESET_TOLERANCE = 1e-12


class Sampling(StrEnum):
    """What y_s becomes at a Case (ii) jump (the jump map G2 is ambiguous; README "Sampling semantics").

    ``pre_jump``: y_s+ = H u + d with the input *before* the jump (the jump map G2 read literally).
    ``post_jump``: y_s+ = H u+ + d, the steady state of the newly applied input.
    ``measured``: y_s+ = Psi x + d, what a sensor returns.
    """

    PRE_JUMP = "pre_jump"
    POST_JUMP = "post_jump"
    MEASURED = "measured"


class Case3Order(StrEnum):
    """Which jump of G3 = G1 u G2 (Case (iii), the jump map G) is taken first; the other follows."""

    G1_FIRST = "g1_first"
    G2_FIRST = "g2_first"


@dataclass(frozen=True)
class ResetPolicy:
    """Chooses the value of tau_c in the reset interval [low, high] of G2 (the jump map G2).

    Parameters
    ----------
    kind
        ``"min"``, ``"max"``, ``"mid"``, ``"random"`` (uniform, seeded) or ``"sequence"``.
    seed
        Seed of the random policy.
    values
        The explicit values of the ``"sequence"`` policy, used in order and then cyclically.
    """

    kind: str
    seed: int = 0
    values: tuple[float, ...] = ()

    KINDS = ("min", "max", "mid", "random", "sequence")

    def __post_init__(self) -> None:
        if self.kind not in self.KINDS:
            raise ProblemError(
                f"reset: expected one of {', '.join(self.KINDS[:-1])} or a list of numbers, found {self.kind!r}"
            )
        if self.kind == "sequence" and len(self.values) == 0:
            raise ProblemError("reset: an explicit sequence needs at least one value")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise ProblemError(f"seed: expected a non-negative integer, found {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "values", tuple(float(v) for v in self.values))

    def __repr__(self) -> str:
        return self.kind if self.kind != "sequence" else f"sequence{list(self.values)}"

    @property
    def spec(self) -> str:
        """The policy as ``--reset`` spells it: its name, or its values joined by commas."""
        return self.kind if self.kind != "sequence" else ",".join(f"{v:g}" for v in self.values)

    def chooser(self, low: float, high: float) -> Iterator[float]:
        """A fresh stream of reset values in [low, high] (one per Case (ii) jump)."""
        if self.kind == "min":
            return itertools.repeat(low)
        if self.kind == "max":
            return itertools.repeat(high)
        if self.kind == "mid":
            return itertools.repeat(0.5 * (low + high))
        if self.kind == "random":
            generator = np.random.default_rng(self.seed)
            return (float(generator.uniform(low, high)) for _ in itertools.count())
        for value in self.values:
            if not low - RESET_TOLERANCE <= value <= high + RESET_TOLERANCE:
                raise ProblemError(
                    f"reset: sequence value {value:g} lies outside the reset interval [{low:g}, {high:g}]"
                )
        return itertools.cycle(self.values)


def reset_policy(spec: str | Sequence[float] | ResetPolicy, seed: int = 0) -> ResetPolicy:
    """Parse a reset specification: a policy name, comma-separated values, a list of values, or a
    :class:`ResetPolicy` (returned as it is)."""
    if isinstance(spec, ResetPolicy):
        return spec
    if isinstance(spec, str):
        if spec in ResetPolicy.KINDS[:-1]:
            return ResetPolicy(spec, seed)
        try:
            values = [float(v) for v in spec.split(",")]
        except ValueError:
            return ResetPolicy(spec, seed)  # raises the one-line error
        return ResetPolicy("sequence", seed, tuple(values))
    try:
        values = tuple(float(v) for v in spec)
    except (TypeError, ValueError):
        raise ProblemError(f"reset: expected a policy name or a list of numbers, found {spec!r}") from None
    return ResetPolicy("sequence", seed, values)


@dataclass(frozen=True)
class Semantics:
    """How H_FO's open choices are resolved: sampling, Case (iii) order, reset policy and its seed.

    The fields are validated and normalised on construction (strings become the enums, a reset
    specification its :class:`ResetPolicy` seeded by ``seed``: one seed, the semantics' own, so a
    policy given with another seed is reseeded); a bad value raises a
    :class:`~hfo_analysis.errors.ProblemError` naming the field.

    Examples
    --------
    >>> Semantics(sampling="post_jump").to_dict()
    {'sampling': 'post_jump', 'case3': 'g1_first', 'reset': 'mid', 'seed': 0}
    """

    sampling: Sampling = Sampling.PRE_JUMP
    case3: Case3Order = Case3Order.G1_FIRST
    reset: ResetPolicy = ResetPolicy("mid")
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sampling", as_choice(self.sampling, Sampling, "sampling"))
        object.__setattr__(self, "case3", as_choice(self.case3, Case3Order, "case3"))
        policy = reset_policy(self.reset, self.seed)
        if policy.seed != self.seed:  # one seed: the semantics' own
            policy = replace(policy, seed=self.seed)
        object.__setattr__(self, "reset", policy)
        object.__setattr__(self, "seed", policy.seed)

    @property
    def g1_first(self) -> bool:
        """Whether G1 is taken first in Case (iii)."""
        return self.case3 is Case3Order.G1_FIRST

    def to_dict(self) -> dict[str, Any]:
        """The semantics as the JSON outputs and the CLI spell them."""
        return {"sampling": self.sampling.value, "case3": self.case3.value, "reset": self.reset.spec, "seed": self.seed}


#: The semantics every entry point uses unless told otherwise.
DEFAULT_SEMANTICS = Semantics()

#: Final ordinary time of a simulation unless told otherwise (:func:`~hfo_analysis.simulate.simulate`,
#: ``hfo simulate``, ``hfo plot``, ``hfo sweep``, ``hfo report``): 20 s, by when the paper's Figure 1
#: example (Section VI, post_jump) has reached its rounding level (the paper states no horizon).
DEFAULT_T_END = 20.0


def parse_semantics(
    semantics: Semantics | None = None,
    *,
    sampling: Sampling | str | None = None,
    case3: Case3Order | str | None = None,
    reset: str | Sequence[float] | ResetPolicy | None = None,
    seed: int | None = None,
) -> Semantics:
    """The one parser of the semantics: ``semantics`` (default :data:`DEFAULT_SEMANTICS`) with the
    fields given as keywords replaced (the keyword arguments public functions keep take this way).

    Raises
    ------
    ProblemError
        A field has no valid value; the message names it.

    Examples
    --------
    >>> parse_semantics(sampling="measured", reset="0.2,0.3").reset
    sequence[0.2, 0.3]
    """
    base = DEFAULT_SEMANTICS if semantics is None else semantics
    if not isinstance(base, Semantics):
        raise ProblemError(f"semantics: expected a Semantics, found {type(base).__name__}")
    given = {"sampling": sampling, "case3": case3, "reset": reset, "seed": seed}
    changes = {name: value for name, value in given.items() if value is not None}
    if not changes:
        return base
    if isinstance(reset, ResetPolicy) and seed is None:
        changes["seed"] = reset.seed
    return replace(base, **changes)
