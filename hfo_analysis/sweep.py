"""Parameter sweeps over problem-file keys, evaluated point by point on Dask.

A sweep is the Cartesian product of *axes*. Each axis comes from one axis specification (``hfo sweep --set``)
``KEY=v1,v2,...`` or, for keys tied to one value list, ``K1+K2=v1,v2,...``. A key is a dotted
path into the tables of the problem file (``perturbation.scale``, ``timing.tau_max``,
``algorithm.gamma``); for ``what="worst-case"`` the bare keys ``delta_A``, ``delta_B`` and
``delta_H`` sweep the norm bounds of :func:`~hfo_analysis.worstcase.worst_case` instead.

Every point is evaluated on its own copy of the problem, rebuilt from the dict form of the problem
file (:meth:`~hfo_analysis.problem.FOProblem.to_dict`, :func:`~hfo_analysis.problem.problem_from_dict`)
so that it goes through the normal validation. Before any work starts every point is validated: a
key or value that fails on every point it belongs to is a :class:`~hfo_analysis.errors.ProblemError`
naming its axis specification; a combination that fails on some points only (``timing.tau_min``
above ``timing.tau_max``, say) gives rows with ``status == "failed"`` and the sweep goes on.

Rows (dicts, one per point, in point order):

=========================== =====================================================================
key                         value
=========================== =====================================================================
each swept key              the value of the point, under the key exactly as given
``index``                   point number (first axis slowest)
``what``                    ``"simulate"``, ``"constants"``, ``"check"`` or ``"worst-case"``
``asymptotic_error``        ``simulate``: max ||x - x_tilde|| over the last tau_max of a simulation
                            to ``t_end`` (:meth:`~hfo_analysis.arc.HybridArc.asymptotic_error`),
                            x_tilde the nominal optimum; otherwise ``None``
``fixed_point_error``       ``worst-case``: the worst ||x_inf - x_tilde|| of the perturbed fixed
                            point (``inf`` when unbounded); otherwise ``None``
``error_final``             ``simulate``: ||x - x_tilde|| at ``t_end``; otherwise ``None``
``r``                       radius r of Theorem 1 of the nominal problem (``None`` if A is not
                            Hurwitz, say; ``message`` says why). Computed once per distinct
                            nominal problem (the point problem without ``[perturbation]``)
``hurwitz``                 Assumption 1 for the simulated model: A + A_hat with a
                            ``[perturbation]`` (unless ``nominal``), else A
``spectral_abscissa``       max Re lambda of that matrix
``closed_loop_convergence`` :func:`~hfo_analysis.convergence.closed_loop_verdict` ``.holds`` for that
                            model (False when it is not Hurwitz)
``status``                  ``"ok"`` or ``"failed"``
``message``                 ``None``, the one-line error of a failed point, or notes of an ok point
``check.<id>``              ``what="check"``: every hypothesis verdict; ``all_hold`` beside them
=========================== =====================================================================

The perturbed model H_FO^iota is simulated (and checked) when the point problem has a
``[perturbation]`` section, the nominal H_FO otherwise or with ``nominal=True``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from .budget import check_points
from .errors import HFOError, ProblemError
from .lti import is_hurwitz
from .problem import FOProblem, problem_from_dict
from .semantics import DEFAULT_SEMANTICS, DEFAULT_T_END, Semantics, parse_semantics
from .validation import as_choice

if TYPE_CHECKING:
    from .constants import HFOConstants

__all__ = [
    "WHATS",
    "OPTION_KEYS",
    "ROW_FIELDS",
    "SweepAxis",
    "SweepOptions",
    "SweepInterrupted",
    "parse_set",
    "sweep_points",
    "apply_point",
    "evaluate_point",
    "nominal_constants",
    "run_sweep",
]

#: What a sweep evaluates at each point.
WHATS = ("simulate", "constants", "check", "worst-case")

#: Bare keys of ``what="worst-case"`` sweeping the bounds of :func:`~hfo_analysis.worstcase.worst_case`.
OPTION_KEYS = ("delta_A", "delta_B", "delta_H")

#: The fields every row has, after the swept keys (see the module table).
ROW_FIELDS = (
    "index",
    "what",
    "asymptotic_error",
    "fixed_point_error",
    "error_final",
    "r",
    "hurwitz",
    "spectral_abscissa",
    "closed_loop_convergence",
    "status",
    "message",
)


@dataclass(frozen=True)
class SweepAxis:
    """One axis specification: keys tied to one list of values.

    Attributes
    ----------
    keys
        Dotted problem-file paths (or bare option keys), all taking the same value at a point.
    values
        The values, parsed as TOML scalars.
    spec
        The specification as given, for error messages.
    """

    keys: tuple[str, ...]
    values: tuple[Any, ...]
    spec: str


@dataclass(frozen=True)
class SweepOptions:
    """How each point is evaluated (the defaults of ``hfo sweep``).

    Attributes
    ----------
    sampling, case3, reset, seed
        Semantics of the simulation and of the verdicts, as in :func:`~hfo_analysis.simulate.simulate`,
        validated by :func:`~hfo_analysis.semantics.parse_semantics` and kept in the spelling of
        :meth:`Semantics.to_dict` (what the workers receive); :attr:`semantics` is the parsed object.
    t_end
        Final time of the simulation of ``what="simulate"`` (default
        :data:`~hfo_analysis.semantics.DEFAULT_T_END`).
    nominal
        Simulate and check the nominal H_FO even when the problem has a ``[perturbation]``.
    delta_A, delta_B, delta_H, starts, worst_seed
        Arguments of :func:`~hfo_analysis.worstcase.worst_case` (``what="worst-case"``).
    """

    sampling: str = DEFAULT_SEMANTICS.sampling.value
    case3: str = DEFAULT_SEMANTICS.case3.value
    reset: str = DEFAULT_SEMANTICS.reset.spec
    seed: int = DEFAULT_SEMANTICS.seed
    t_end: float = DEFAULT_T_END
    nominal: bool = False
    delta_A: float = 0.1
    delta_B: float = 0.1
    delta_H: float = 0.1
    starts: int = 12
    worst_seed: int = 0

    def __post_init__(self) -> None:
        semantics = parse_semantics(sampling=self.sampling, case3=self.case3, reset=self.reset, seed=self.seed)
        for name, value in semantics.to_dict().items():
            object.__setattr__(self, name, value)
        try:
            t_end = float(self.t_end)
        except (TypeError, ValueError):
            t_end = math.nan
        if not math.isfinite(t_end) or t_end <= 0:
            raise ProblemError(f"t_end: expected a positive finite time, found {self.t_end!r}")
        object.__setattr__(self, "t_end", t_end)
        for name in OPTION_KEYS:
            object.__setattr__(self, name, _bound(name, getattr(self, name)))

    @property
    def semantics(self) -> Semantics:
        """The semantics of the simulation and of the verdicts."""
        return parse_semantics(sampling=self.sampling, case3=self.case3, reset=self.reset, seed=self.seed)

    def to_dict(self) -> dict[str, Any]:
        """The options as a plain dict (what the workers receive)."""
        return asdict(self)


class SweepInterrupted(KeyboardInterrupt):
    """Raised by :func:`run_sweep` on KeyboardInterrupt; ``rows`` holds the finished rows (point order)."""

    def __init__(self, rows: list[dict[str, Any]], points: int) -> None:
        super().__init__(f"sweep interrupted: {len(rows)} of {points} points finished")
        self.rows = rows
        self.points = points


def _bound(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ProblemError(f"{name}: expected a non-negative number, found {value!r}") from None
    if not math.isfinite(number) or number < 0:
        raise ProblemError(f"{name}: expected a non-negative number, found {value!r}")
    return number


# -- axes and points --------------------------------------------------------------------------------


def _parse_value(text: str) -> Any:
    """A TOML scalar (``0.5``, ``-2``, ``true``, ``"ones"``, ``inf``), else a float (``.5``), else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def parse_set(spec: str) -> SweepAxis:
    """Parse one axis specification ``KEY=v1,v2,...`` or ``K1+K2=v1,v2,...``.

    Parameters
    ----------
    spec
        Keys (dotted paths into the problem file, ``+`` between tied keys), ``=``, and
        comma-separated values parsed as TOML scalars (a bare word such as ``ones`` is a string).

    Returns
    -------
    SweepAxis

    Raises
    ------
    ProblemError
        If the specification has no ``=``, an empty key or value, or a repeated key.

    Examples
    --------
    >>> axis = parse_set("perturbation.kappa_c+perturbation.kappa_g=-2,-1.5")
    >>> axis.keys, axis.values
    (('perturbation.kappa_c', 'perturbation.kappa_g'), (-2, -1.5))
    """
    if not isinstance(spec, str) or "=" not in spec:
        raise ProblemError(f"sweep axis {spec!r}: expected KEY=v1,v2,... (or K1+K2=v1,v2,...)")
    left, right = spec.split("=", 1)
    keys = tuple(key.strip() for key in left.split("+"))
    for key in keys:
        if not key or any(not part for part in key.split(".")):
            raise ProblemError(f"sweep axis {spec!r}: expected a dotted key such as timing.tau_max, found {key!r}")
    if len(set(keys)) != len(keys):
        raise ProblemError(f"sweep axis {spec!r}: a key appears twice")
    texts = [text.strip() for text in right.split(",")]
    if not right.strip() or any(not text for text in texts):
        raise ProblemError(f"sweep axis {spec!r}: expected comma-separated values after '=', found {right!r}")
    return SweepAxis(keys, tuple(_parse_value(text) for text in texts), spec)


def sweep_points(axes: Sequence[SweepAxis]) -> list[dict[str, Any]]:
    """The Cartesian product of the axes, first axis slowest: one ``{key: value}`` dict per point.

    Raises
    ------
    ProblemError
        If a key belongs to two axes.

    Examples
    --------
    >>> points = sweep_points([parse_set("a.x=1,2"), parse_set("a.y+a.z=3,4")])
    >>> points[1], len(points)
    ({'a.x': 1, 'a.y': 4, 'a.z': 4}, 4)
    """
    seen: dict[str, str] = {}
    for axis in axes:
        for key in axis.keys:
            if key in seen:
                raise ProblemError(f"sweep axis {axis.spec!r}: key {key} is already swept by axis {seen[key]!r}")
            seen[key] = axis.spec
    return [
        {key: value for axis, value in zip(axes, combination, strict=True) for key in axis.keys}
        for combination in itertools.product(*(axis.values for axis in axes))
    ]


def _split_point(point: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(problem-file keys, option keys) of a point."""
    problem_keys = {key: value for key, value in point.items() if key not in OPTION_KEYS}
    option_keys = {key: value for key, value in point.items() if key in OPTION_KEYS}
    return problem_keys, option_keys


def _apply_to_dict(data: Mapping[str, Any], point: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of the problem-file tables ``data`` with the point's dotted keys set.

    A missing table on the path is created (so ``perturbation.scale`` adds a ``[perturbation]``);
    unknown sections and keys are left to :func:`problem_from_dict` to reject.
    """
    result = json.loads(json.dumps(data))
    for key, value in point.items():
        *sections, leaf = key.split(".")
        table = result
        for depth, section in enumerate(sections):
            child = table.setdefault(section, {})
            if not isinstance(child, dict):
                path = ".".join(sections[: depth + 1])
                raise ProblemError(f"{key}: {path} is a value, not a table")
            table = child
        table[leaf] = value
    return result


def apply_point(problem: FOProblem, point: Mapping[str, Any]) -> FOProblem:
    """A copy of ``problem`` with the point's keys set, validated like a problem file.

    Parameters
    ----------
    problem
        The base problem.
    point
        ``{dotted key: value}``; option keys (``delta_A``, ...) are ignored here.

    Raises
    ------
    ProblemError
        The one-line error of :func:`~hfo_analysis.problem.problem_from_dict` for a bad key or value.

    Examples
    --------
    >>> from hfo_analysis import load_problem
    >>> base = load_problem("problems/paper_section6_perturbed.toml")
    >>> apply_point(base, {"perturbation.scale": 0.3}).perturbation.scale
    0.3
    """
    problem_keys, _ = _split_point(point)
    return problem_from_dict(_apply_to_dict(problem.to_dict(), problem_keys))


def _nominal_dict(data: Mapping[str, Any]) -> dict[str, Any]:
    """The problem-file tables without ``[perturbation]`` and the name: what the constants depend on."""
    return {key: value for key, value in data.items() if key not in ("perturbation", "name")}


def _canonical(data: Mapping[str, Any]) -> str:
    return json.dumps(data, sort_keys=True)


# -- evaluation of one point ------------------------------------------------------------------------


def undecided_constants(error: BaseException) -> dict[str, Any]:
    """The :func:`nominal_constants` of a nominal problem whose constants could not be computed."""
    return {"r": None, "theorem1_applies": None, "message": f"r not computable: {one_line(error)}"}


@lru_cache(maxsize=64)
def _constants_cached(canonical: str) -> HFOConstants | Exception:
    """:func:`~hfo_analysis.constants.compute_constants` of the nominal tables ``canonical``, or the
    exception it raised; cached per distinct nominal problem in this process."""
    from .constants import compute_constants

    try:
        return compute_constants(problem_from_dict(json.loads(canonical)))
    except Exception as error:  # reported in the rows (r is None), never fatal to the sweep
        return error


def nominal_constants(nominal: Mapping[str, Any]) -> dict[str, Any]:
    """``{"r", "theorem1_applies", "message"}`` of :func:`~hfo_analysis.constants.compute_constants`
    for the nominal problem-file tables ``nominal``; cached per distinct problem in this process.

    Never raises: when the constants cannot be computed, ``r`` and ``theorem1_applies`` are ``None``
    and ``message`` says why."""
    constants = _constants_cached(_canonical(nominal))
    if isinstance(constants, Exception):
        return undecided_constants(constants)
    return {"r": float(constants.radii.r), "theorem1_applies": bool(constants.theorem1_applies), "message": None}


def one_line(error: BaseException) -> str:
    """The first line of an error; prefixed by its type unless it is one of ours."""
    lines = str(error).strip().splitlines()
    text = lines[0] if lines else ""
    if isinstance(error, HFOError):
        return text or type(error).__name__
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _hurwitz(problem: FOProblem, perturbed: bool) -> tuple[bool, float]:
    A = problem.plant.A + problem.perturbation_matrices()[0] if perturbed else problem.plant.A
    test = is_hurwitz(A)
    return test.holds, test.abscissa


def _simulate_fields(problem: FOProblem, options: SweepOptions, perturbed: bool) -> dict[str, Any]:
    from .simulate import simulate

    arc = simulate(problem, options.t_end, semantics=options.semantics, perturbed=perturbed)
    x_opt = problem.optimum.x
    with np.errstate(over="ignore", invalid="ignore"):
        final = float(arc.error(x_opt)[-1])
    # a diverged run overflows to NaN states: its error is infinite
    return {
        "asymptotic_error": arc.asymptotic_error(x_opt, problem.timing.tau_max),
        "error_final": math.inf if math.isnan(final) else final,
        "jumps": int(arc.jumps),
    }


def _worst_case_fields(problem: FOProblem, options: SweepOptions, overrides: Mapping[str, Any]) -> dict[str, Any]:
    from .worstcase import worst_case

    bounds = [_bound(name, overrides.get(name, getattr(options, name))) for name in OPTION_KEYS]
    result = worst_case(problem, *bounds, starts=options.starts, seed=options.worst_seed, semantics=options.semantics)
    return {
        "fixed_point_error": math.inf if result.unbounded else float(result.error),
        "error_final": None,
        "worst_case.unbounded": bool(result.unbounded),
        "worst_case.converges": result.converges,
    }


def _verdict(problem: FOProblem, options: SweepOptions, perturbed: bool) -> bool | None:
    from .convergence import closed_loop_verdict

    return closed_loop_verdict(problem, perturbed=perturbed, semantics=options.semantics).holds


def _measure(
    problem_dict: Mapping[str, Any], point: Mapping[str, Any], what: str, options: SweepOptions
) -> dict[str, Any]:
    """The measured fields of one point and its ``notes``, without the nominal constants (raises if the point fails)."""
    problem_keys, overrides = _split_point(point)
    data = _apply_to_dict(problem_dict, problem_keys)
    problem = problem_from_dict(data)
    perturbed = problem.perturbation is not None and not options.nominal
    notes: list[str] = []
    hurwitz, abscissa = _hurwitz(problem, perturbed)
    row: dict[str, Any] = {"asymptotic_error": None, "fixed_point_error": None, "error_final": None}
    if what == "simulate":
        row |= _simulate_fields(problem, options, perturbed)
    elif what == "worst-case":
        row |= _worst_case_fields(problem, options, overrides)
    convergence: bool | None
    if what == "check":
        from .convergence import Verdict
        from .hypotheses import check_hypotheses

        constants = _constants_cached(_canonical(_nominal_dict(data)))  # shared by every perturbation of the problem
        if isinstance(constants, Exception):
            constants = None  # check_hypotheses computes them again and reports the failure per check
        report = check_hypotheses(problem, constants=constants, semantics=options.semantics)
        for check in report.checks:
            row[f"check.{check.id}"] = check.holds
        row["all_hold"] = report.all_hold
        verdict = report["perturbed_closed_loop_convergence" if perturbed else "closed_loop_convergence"]
        convergence = verdict.holds
        if verdict.status is Verdict.NOT_COMPUTED:
            notes.append(f"closed_loop_convergence {verdict.detail}")
    elif not hurwitz:
        convergence = False
    else:
        try:
            convergence = _verdict(problem, options, perturbed)
        except HFOError as error:
            convergence = None
            notes.append(f"closed_loop_convergence could not be decided: {one_line(error)}")
    row |= {"hurwitz": hurwitz, "spectral_abscissa": abscissa, "closed_loop_convergence": convergence}
    row["notes"] = notes
    return row


def measure_outcome(
    problem_dict: Mapping[str, Any], point: Mapping[str, Any], what: str, options: SweepOptions
) -> dict[str, Any] | str:
    """:func:`_measure`, or the one-line error of a failing point."""
    try:
        return _measure(problem_dict, point, what, options)
    except Exception as error:  # one failing point must not kill the sweep
        return one_line(error)


def build_row(
    point: Mapping[str, Any],
    index: int,
    what: str,
    outcome: Mapping[str, Any] | str,
    summary: Mapping[str, Any] | None,
) -> dict[str, Any]:
    """The row of a point from its :func:`measure_outcome` and its :func:`nominal_constants` (module table).

    Every scheduler builds its rows here, so that they are the same whichever process measured the point.
    """
    row: dict[str, Any] = {**point, "index": index, "what": what}
    if isinstance(outcome, str):
        return (
            row | {field: None for field in ROW_FIELDS if field not in row} | {"status": "failed", "message": outcome}
        )
    measured = dict(outcome)
    notes = [summary["message"]] if summary["message"] else []
    notes += measured.pop("notes")
    measured["r"] = summary["r"]
    if what == "constants":
        measured["theorem1_applies"] = summary["theorem1_applies"]
    return (
        row
        | {field: measured.get(field) for field in ROW_FIELDS if field not in row}
        | measured
        | {"status": "ok", "message": "; ".join(notes) or None}
    )


def evaluate_point(
    problem_dict: Mapping[str, Any],
    point: Mapping[str, Any],
    what: str,
    options: SweepOptions | Mapping[str, Any] | None = None,
    nominal: Mapping[str, Any] | None = None,
    index: int = 0,
) -> dict[str, Any]:
    """Evaluate one sweep point; never raises for a failing point (``status == "failed"``).

    What the ``local`` scheduler runs per point; a distributed sweep measures chunks of points on the
    workers (:func:`~hfo_analysis.execution.measure_chunk`) and builds the same rows on the client.

    Parameters
    ----------
    problem_dict
        The base problem as problem-file tables (:meth:`FOProblem.to_dict`).
    point
        ``{key: value}`` of this point (see :func:`sweep_points`).
    what
        One of :data:`WHATS`.
    options
        :class:`SweepOptions` or a dict of its fields.
    nominal
        Precomputed :func:`nominal_constants` of this point's nominal problem (computed, and cached
        in this process, when ``None``).
    index
        Point number, copied into the row.

    Returns
    -------
    dict
        The row (module table).
    """
    what = as_choice(what, WHATS, "what")
    if not isinstance(options, SweepOptions):
        options = SweepOptions(**(options or {}))
    outcome = measure_outcome(problem_dict, point, what, options)
    if nominal is None and not isinstance(outcome, str):
        nominal = nominal_constants(_nominal_dict(_apply_to_dict(problem_dict, _split_point(point)[0])))
    return build_row(point, index, what, outcome, nominal)


# -- the sweep ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepPlan:
    """The validated work: points, their nominal-problem keys, and the distinct nominal problems."""

    problem_dict: dict[str, Any]
    points: list[dict[str, Any]]
    nominal_of: list[str]
    nominals: dict[str, dict[str, Any]]
    invalid: dict[int, str]


def _plan(problem: FOProblem, axes: Sequence[SweepAxis], what: str) -> SweepPlan:
    """Validate every point before any work; reject keys or values that fail on all their points."""
    for axis in axes:
        for key in axis.keys:
            if key in OPTION_KEYS and what != "worst-case":
                raise ProblemError(
                    f"sweep axis {axis.spec!r}: {key} is an option of what='worst-case', not a problem key"
                )
    points = sweep_points(axes)
    base = problem.to_dict()
    nominal_of: list[str] = []
    nominals: dict[str, dict[str, Any]] = {}
    invalid: dict[int, str] = {}
    for index, point in enumerate(points):
        problem_keys, overrides = _split_point(point)
        try:
            data = _apply_to_dict(base, problem_keys)
            problem_from_dict(data)
            for name, value in overrides.items():
                _bound(name, value)
        except ProblemError as error:
            invalid[index] = one_line(error)
            nominal_of.append("")
            continue
        nominal = _nominal_dict(data)
        key = hashlib.sha1(_canonical(nominal).encode()).hexdigest()[:16]
        nominals.setdefault(key, nominal)
        nominal_of.append(key)
    positions = list(itertools.product(*(range(len(axis.values)) for axis in axes)))  # same order as points
    for k, axis in enumerate(axes):
        for j in range(len(axis.values)):
            indices = [i for i, position in enumerate(positions) if position[k] == j]
            if all(i in invalid for i in indices):
                message = invalid[indices[0]]
                raise ProblemError(f"sweep axis {_blamed(axes, message, axis).spec!r}: {message}")
    return SweepPlan(base, points, nominal_of, nominals, invalid)


def _blamed(axes: Sequence[SweepAxis], message: str, default: SweepAxis) -> SweepAxis:
    """The axis whose key the error ``message`` names (``gamma: unknown ...``), else ``default``."""
    for prefix in (lambda key: key, lambda key: key.split(".")[0]):
        for axis in axes:
            if any(message.startswith(f"{prefix(key)}:") for key in axis.keys):
                return axis
    return default


def _sweep_settings(what: str, sampling: str | None, scheduler: str, options: dict[str, Any]) -> dict[str, Any]:
    """The validated :class:`SweepOptions` of :func:`run_sweep` as the workers receive them; the
    scheduler checked before any work."""
    from .execution import check_address

    what = as_choice(what, WHATS, "what")
    unknown = set(options) - {f.name for f in fields(SweepOptions)}
    if unknown:
        raise ProblemError(f"run_sweep: unknown option {sorted(unknown)[0]!r}")
    if scheduler not in ("local", "processes"):
        check_address(scheduler)
    return SweepOptions(**({**options, "sampling": sampling} if sampling is not None else options)).to_dict()


def run_sweep(
    problem: FOProblem,
    sets: Sequence[str],
    what: str = "simulate",
    sampling: str | None = None,
    scheduler: str = "local",
    on_row: Callable[[dict[str, Any]], None] | None = None,
    **options: Any,
) -> list[dict[str, Any]]:
    """Evaluate ``problem`` at every point of the axes, on Dask.

    Parameters
    ----------
    problem
        The base problem.
    sets
        Axis specifications (:func:`parse_set`); their Cartesian product is swept.
    what
        ``"simulate"``, ``"constants"``, ``"check"`` or ``"worst-case"`` (module table).
    sampling
        Sampling semantics at a Case (ii) jump (:class:`~hfo_analysis.model.Sampling`; default that
        of :data:`~hfo_analysis.semantics.DEFAULT_SEMANTICS`), as the other fields of the semantics
        in ``options``.
    scheduler
        ``"local"`` (Dask's synchronous scheduler in this process), ``"processes"`` (a new
        ``distributed.LocalCluster``: one single-threaded worker process per core, one BLAS thread)
        or the address ``tcp://host:port`` of a running Dask scheduler.
    on_row
        Called with each row as soon as its point finishes (completion order).
    **options
        Fields of :class:`SweepOptions` (``t_end``, ``nominal``, ``delta_A``, ...).

    Returns
    -------
    list of dict
        The rows in point order (module table).

    Raises
    ------
    ProblemError
        A bad axis specification, key, value or option, detected before any work starts.
    SweepInterrupted
        On KeyboardInterrupt, with the rows that finished.

    Examples
    --------
    >>> from hfo_analysis import load_problem
    >>> rows = run_sweep(load_problem("problems/paper_section6_perturbed.toml"),
    ...                  ["perturbation.scale=0.1,0.5"], what="constants")
    >>> [(row["perturbation.scale"], row["hurwitz"]) for row in rows]
    [(0.1, True), (0.5, False)]
    """
    from .execution import run_distributed, run_local

    settings = _sweep_settings(what, sampling, scheduler, options)
    if not sets:
        raise ProblemError("sets: give at least one KEY=v1,v2,... to sweep")
    axes = [parse_set(spec) for spec in sets]
    check_points(math.prod(len(axis.values) for axis in axes))
    plan = _plan(problem, axes, what)
    rows: dict[int, dict[str, Any]] = {}

    def emit(row: dict[str, Any]) -> None:
        rows[row["index"]] = row
        if on_row is not None:
            on_row(row)

    token = uuid.uuid4().hex[:12]
    try:
        for index, message in plan.invalid.items():
            emit(build_row(plan.points[index], index, what, message, None))
        if scheduler == "local":
            run_local(plan, what, settings, token, emit)
        else:
            run_distributed(plan, what, settings, token, emit, None if scheduler == "processes" else scheduler)
    except KeyboardInterrupt:
        raise SweepInterrupted([rows[i] for i in sorted(rows)], len(plan.points)) from None
    return [rows[i] for i in sorted(rows)]
