"""The feedback-optimization problem: plant, objective, input set, timing, algorithm.

An :class:`FOProblem` holds everything the hybrid system H_FO of H_FO's definition needs: the LTI
plant of Section II, the quadratic objective of Section III, the input set U, the timer constants of
the flow set C and the jump map G2, the step size gamma of the jump map G1, an optional initial condition and an
optional perturbation for H_FO^iota (Section V-B). Problems are read from and written to the TOML
format of the README's problem file reference; every malformed entry raises :class:`~hfo_analysis.errors.ProblemError`
with one line naming the key.
"""

from __future__ import annotations

import os
import stat
import tomllib
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from .budget import check_file_entries
from .errors import ProblemError
from .lti import dc_gain
from .optimum import SteadyStateOptimum, steady_state_optimum
from .outputs import file_kind
from .serialise import to_json
from .sets import InputSet, input_set_from_dict
from .validation import as_matrix, as_scalar, as_vector, check_symmetric_positive_definite

if TYPE_CHECKING:
    import control

__all__ = [
    "Plant",
    "Objective",
    "Timing",
    "Algorithm",
    "InitialCondition",
    "Perturbation",
    "FOProblem",
    "load_problem",
    "read_problem_text",
    "read_regular_file",
    "problem_from_dict",
]


@dataclass(frozen=True, eq=False)
class Plant:
    """The LTI plant x' = A x + B u, y = Psi x + d of the plant of Section II."""

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    Psi: NDArray[np.float64] | None = None
    d: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        A = as_matrix(self.A, "plant.A", square=True)
        n = A.shape[0]
        B = as_matrix(self.B, "plant.B", rows=n)
        Psi = np.eye(n) if self.Psi is None else as_matrix(self.Psi, "plant.Psi", cols=n)
        d = np.zeros(Psi.shape[0]) if self.d is None else as_vector(self.d, "plant.d", Psi.shape[0])
        for name, value in (("A", A), ("B", B), ("Psi", Psi), ("d", d)):
            object.__setattr__(self, name, value)

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Input dimension."""
        return self.B.shape[1]

    @property
    def p(self) -> int:
        """Output dimension."""
        return self.Psi.shape[0]

    @cached_property
    def statespace(self) -> control.StateSpace:
        """The python-control state-space system (A, B, Psi, 0)."""
        import control

        return control.ss(self.A, self.B, self.Psi, np.zeros((self.p, self.m)))

    @cached_property
    def H(self) -> NDArray[np.float64]:
        """Steady-state input-output matrix H = -Psi A^{-1} B (the DC gain, Section II-B).

        Raises
        ------
        ProblemError
            If A is singular, so that H does not exist.
        """
        if np.linalg.matrix_rank(self.A) < self.n or np.linalg.cond(self.A) > 1e14:
            raise ProblemError(
                f"plant.A: singular (condition number {np.linalg.cond(self.A):.3g}); "
                "the steady-state map H = -Psi A^-1 B does not exist"
            )
        return as_matrix(dc_gain(self.A, self.B, self.Psi, "plant.A"), "plant: the DC gain H = -Psi A^-1 B")


@dataclass(frozen=True, eq=False)
class Objective:
    """Phi(u, y) = 1/2 u^T Qu u + 1/2 (y - yhat)^T Qy (y - yhat) of the quadratic objective of Section III."""

    Qu: NDArray[np.float64]
    Qy: NDArray[np.float64]
    yhat: NDArray[np.float64]

    def __post_init__(self) -> None:
        Qu = as_matrix(self.Qu, "objective.Qu")
        check_symmetric_positive_definite(Qu, "objective.Qu")
        Qy = as_matrix(self.Qy, "objective.Qy")
        check_symmetric_positive_definite(Qy, "objective.Qy")
        yhat = as_vector(self.yhat, "objective.yhat", Qy.shape[0])
        for name, value in (("Qu", (Qu + Qu.T) / 2), ("Qy", (Qy + Qy.T) / 2), ("yhat", yhat)):
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class Timing:
    """Timer constants: tau_comp = tau_{g,comp} (flow set C), [tau_min, tau_max] = [tau_{c,min}, tau_{c,max}] (G2)."""

    tau_comp: float
    tau_min: float
    tau_max: float

    def __post_init__(self) -> None:
        for name in ("tau_comp", "tau_min", "tau_max"):
            object.__setattr__(self, name, as_scalar(getattr(self, name), f"timing.{name}", positive=True))
        if self.tau_min > self.tau_max:
            raise ProblemError(
                f"timing: expected tau_min <= tau_max, found tau_min = {self.tau_min:g} > tau_max = {self.tau_max:g}"
            )
        if not np.isfinite(self.tau_max / self.tau_comp):
            raise ProblemError(
                f"timing: tau_max / tau_comp = {self.tau_max:g} / {self.tau_comp:g} overflows double precision "
                "(the number of gradient steps per input period)"
            )


@dataclass(frozen=True)
class Algorithm:
    """Projected-gradient step size gamma of the jump map G1."""

    gamma: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "gamma", as_scalar(self.gamma, "algorithm.gamma", positive=True))


@dataclass(frozen=True, eq=False)
class InitialCondition:
    """Initial hybrid state phi(0, 0); ``None`` entries take the defaults of the README's problem file reference.

    Defaults: x = 0, u = z = Pi_U(0), ys = H u + d, tau_c = tau_max, tau_g = tau_comp.
    """

    x: NDArray[np.float64] | None = None
    u: NDArray[np.float64] | None = None
    z: NDArray[np.float64] | None = None
    ys: NDArray[np.float64] | None = None
    tau_c: float | None = None
    tau_g: float | None = None

    def __post_init__(self) -> None:
        for name in ("x", "u", "z", "ys"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, as_vector(value, f"initial.{name}"))
        for name in ("tau_c", "tau_g"):
            value = getattr(self, name)
            if value is not None:
                number = as_scalar(value, f"initial.{name}")
                if number < 0:
                    raise ProblemError(f"initial.{name}: expected a non-negative number, found {number:g}")
                object.__setattr__(self, name, number)


@dataclass(frozen=True, eq=False)
class Perturbation:
    """Perturbation data of H_FO^iota (Section V-B, C_iota and the definition of iota).

    ``A_hat``, ``B_hat``, ``H_hat`` are matrices, ``"ones"`` (the all-ones matrix J of Section VI)
    or ``None`` (zero); each is multiplied by ``scale`` (mu in Table I).
    """

    A_hat: NDArray[np.float64] | str | None = None
    B_hat: NDArray[np.float64] | str | None = None
    H_hat: NDArray[np.float64] | str | None = None
    scale: float = 1.0
    kappa_c: float = 0.0
    kappa_g: float = 0.0
    theta_comp: float = 0.0
    theta_min: float = 0.0
    theta_max: float = 0.0

    def __post_init__(self) -> None:
        for name in ("A_hat", "B_hat", "H_hat"):
            value = getattr(self, name)
            if isinstance(value, str):
                if value != "ones":
                    raise ProblemError(f'perturbation.{name}: expected a matrix or "ones", found {value!r}')
            elif value is not None:
                object.__setattr__(self, name, as_matrix(value, f"perturbation.{name}"))
        object.__setattr__(self, "scale", as_scalar(self.scale, "perturbation.scale"))
        for name in ("kappa_c", "kappa_g"):
            object.__setattr__(self, name, as_scalar(getattr(self, name), f"perturbation.{name}", upper=1.0))
        for name in ("theta_comp", "theta_min", "theta_max"):
            object.__setattr__(self, name, as_scalar(getattr(self, name), f"perturbation.{name}"))

    def matrix(self, name: str, rows: int, cols: int) -> NDArray[np.float64]:
        """The scaled perturbation matrix ``name`` (``"A_hat"``, ...) of shape (rows, cols)."""
        value = getattr(self, name)
        if value is None:
            return np.zeros((rows, cols))
        if isinstance(value, str):
            return self.scale * np.ones((rows, cols))
        as_matrix(value, f"perturbation.{name}", rows, cols)
        return self.scale * value

    def to_dict(self) -> dict[str, Any]:
        """The ``[perturbation]`` table describing this perturbation."""
        return _toml_table(self)


@dataclass(frozen=True, eq=False)
class FOProblem:
    """A complete hybrid feedback-optimization problem (the data of H_FO, H_FO's definition)."""

    plant: Plant
    objective: Objective
    input_set: InputSet
    timing: Timing
    algorithm: Algorithm
    initial: InitialCondition = field(default_factory=InitialCondition)
    perturbation: Perturbation | None = None
    name: str = ""

    def __post_init__(self) -> None:
        plant, objective = self.plant, self.objective
        if objective.Qu.shape[0] != plant.m:
            raise ProblemError(f"objective.Qu: expected {plant.m} rows (inputs) instead of {objective.Qu.shape[0]}")
        if objective.Qy.shape[0] != plant.p:
            raise ProblemError(f"objective.Qy: expected {plant.p} rows (outputs) instead of {objective.Qy.shape[0]}")
        if self.input_set.dim != plant.m:
            raise ProblemError(f"input_set: expected dimension {plant.m} (inputs) instead of {self.input_set.dim}")
        sizes = {"x": plant.n, "u": plant.m, "z": plant.m, "ys": plant.p}
        for key, size in sizes.items():
            value = getattr(self.initial, key)
            if value is not None and value.size != size:
                raise ProblemError(f"initial.{key}: expected {size} entries instead of {value.size}")
        for key in ("u", "z"):
            value = getattr(self.initial, key)
            if value is not None and not self.input_set.contains(value, tol=1e-9):
                raise ProblemError(
                    f"initial.{key}: expected a point of the input set U (the flow set C needs {key} in U)"
                )
        if self.perturbation is not None:
            self._check_perturbation(self.perturbation)

    def _check_perturbation(self, perturbation: Perturbation) -> None:
        plant, timing = self.plant, self.timing
        for name, shape in (
            ("A_hat", (plant.n, plant.n)),
            ("B_hat", (plant.n, plant.m)),
            ("H_hat", (plant.p, plant.m)),
        ):
            perturbation.matrix(name, *shape)
        bounds = (
            ("theta_comp", timing.tau_comp, "tau_comp"),
            ("theta_min", timing.tau_min, "tau_min"),
            ("theta_max", timing.tau_max, "tau_max"),
        )
        for name, tau, label in bounds:
            if getattr(perturbation, name) <= -tau:
                raise ProblemError(f"perturbation.{name}: expected a value greater than -{label} = {-tau:g}")
        if timing.tau_min + perturbation.theta_min > timing.tau_max + perturbation.theta_max:
            raise ProblemError("perturbation: expected tau_min + theta_min <= tau_max + theta_max")

    # -- derived quantities -------------------------------------------------------------------

    @property
    def H(self) -> NDArray[np.float64]:
        """Steady-state matrix H = -Psi A^{-1} B of the nominal plant."""
        return self.plant.H

    @cached_property
    def optimum(self) -> SteadyStateOptimum:
        """The steady-state optimum of Section II for the given U (:func:`~hfo_analysis.optimum.steady_state_optimum`).

        Raises
        ------
        SolverError
            If Clarabel does not report an optimal solution.
        """
        return steady_state_optimum(self.plant, self.objective, self.input_set)

    def initial_state(self) -> dict[str, NDArray[np.float64] | float]:
        """The initial hybrid state with the README's defaults filled in."""
        init = self.initial
        u = init.u if init.u is not None else self.input_set.project(np.zeros(self.plant.m))
        z = init.z if init.z is not None else u
        ys = init.ys if init.ys is not None else self.H @ u + self.plant.d
        return {
            "x": init.x if init.x is not None else np.zeros(self.plant.n),
            "u": np.array(u, dtype=float),
            "ys": np.array(ys, dtype=float),
            "z": np.array(z, dtype=float),
            "tau_c": init.tau_c if init.tau_c is not None else self.timing.tau_max,
            "tau_g": init.tau_g if init.tau_g is not None else self.timing.tau_comp,
        }

    def perturbation_matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(A_hat, B_hat, H_hat), scaled; zeros where no perturbation is given."""
        perturbation = self.perturbation or Perturbation()
        plant = self.plant
        return (
            perturbation.matrix("A_hat", plant.n, plant.n),
            perturbation.matrix("B_hat", plant.n, plant.m),
            perturbation.matrix("H_hat", plant.p, plant.m),
        )

    def replace(self, **changes: Any) -> FOProblem:
        """A copy with some top-level parts replaced (see :func:`dataclasses.replace`)."""
        return replace(self, **changes)

    # -- construction and I/O -------------------------------------------------------------------

    @classmethod
    def from_statespace(
        cls,
        system: control.StateSpace,
        *,
        objective: Objective,
        input_set: InputSet,
        timing: Timing,
        algorithm: Algorithm,
        d: NDArray[np.float64] | None = None,
        initial: InitialCondition | None = None,
        perturbation: Perturbation | None = None,
        name: str = "",
    ) -> FOProblem:
        """Build a problem from a continuous-time python-control ``StateSpace`` (A, B, C, D).

        The output matrix C is Psi. A non-zero feedthrough D is rejected: the plant of
        the plant of Section II has none.
        """
        import control

        if not isinstance(system, control.StateSpace):
            raise ProblemError(f"system: expected a control.StateSpace, found {type(system).__name__}")
        if not system.isctime():
            raise ProblemError("system: expected a continuous-time system (dt = 0)")
        if np.any(np.asarray(system.D) != 0):
            raise ProblemError("system.D: expected zero feedthrough (y = Psi x + d has no D u term)")
        plant = Plant(np.asarray(system.A), np.asarray(system.B), np.asarray(system.C), d)
        return cls(plant, objective, input_set, timing, algorithm, initial or InitialCondition(), perturbation, name)

    def to_dict(self) -> dict[str, Any]:
        """The problem as the nested tables of the TOML problem file."""
        table: dict[str, Any] = {"name": self.name} if self.name else {}
        table |= {
            "plant": _toml_table(self.plant),
            "objective": _toml_table(self.objective),
            "input_set": self.input_set.to_dict(),
            "timing": _toml_table(self.timing),
            "algorithm": _toml_table(self.algorithm),
        }
        initial = _toml_table(self.initial)
        if initial:
            table["initial"] = initial
        if self.perturbation is not None:
            table["perturbation"] = self.perturbation.to_dict()
        return table

    def dumps(self) -> str:
        """The problem as TOML text (readable back by :func:`load_problem`)."""
        return tomli_w.dumps(self.to_dict())

    def save(self, path: str | Path) -> None:
        """Write the problem to a TOML file."""
        Path(path).write_text(self.dumps())


def _toml_table(part: Any) -> dict[str, Any]:
    """A part of the problem as its table of the problem file: :func:`to_json` without the unset
    (``None``) entries, which TOML cannot write."""
    return {key: value for key, value in to_json(part).items() if value is not None}


_TOP_LEVEL = {"name", "plant", "objective", "input_set", "timing", "algorithm", "initial", "perturbation"}
_KEYS = {
    "plant": ({"A", "B"}, {"Psi", "d"}),
    "objective": ({"Qu", "Qy", "yhat"}, set()),
    "timing": ({"tau_comp", "tau_min", "tau_max"}, set()),
    "algorithm": ({"gamma"}, set()),
    "initial": (set(), {"x", "u", "z", "ys", "tau_c", "tau_g"}),
    "perturbation": (
        set(),
        {"A_hat", "B_hat", "H_hat", "scale", "kappa_c", "kappa_g", "theta_comp", "theta_min", "theta_max"},
    ),
}


def _section(data: dict[str, Any], name: str, required: bool = True) -> dict[str, Any] | None:
    if name not in data:
        if required:
            raise ProblemError(f"missing section [{name}]")
        return None
    table = data[name]
    if not isinstance(table, dict):
        raise ProblemError(f"{name}: expected a table [{name}]")
    if name in _KEYS:
        needed, optional = _KEYS[name]
        missing = needed - table.keys()
        if missing:
            raise ProblemError(f"{name}.{sorted(missing)[0]}: missing")
        unknown = table.keys() - needed - optional
        if unknown:
            raise ProblemError(f"{name}.{sorted(unknown)[0]}: unknown key")
    return table


def problem_from_dict(data: dict[str, Any]) -> FOProblem:
    """Build an :class:`FOProblem` from the nested tables of a problem file."""
    unknown = data.keys() - _TOP_LEVEL
    if unknown:
        raise ProblemError(f"{sorted(unknown)[0]}: unknown top-level key or section")
    plant = Plant(**_section(data, "plant"))
    objective = Objective(**_section(data, "objective"))
    input_set = input_set_from_dict(_section(data, "input_set"), dim=plant.m)
    timing = Timing(**_section(data, "timing"))
    algorithm = Algorithm(**_section(data, "algorithm"))
    initial = InitialCondition(**(_section(data, "initial", required=False) or {}))
    perturbation_table = _section(data, "perturbation", required=False)
    perturbation = None if perturbation_table is None else Perturbation(**perturbation_table)
    name = data.get("name", "")
    if not isinstance(name, str):
        raise ProblemError(f"name: expected a string, found {name!r}")
    return FOProblem(plant, objective, input_set, timing, algorithm, initial, perturbation, name)


#: Largest problem file read (bytes): parsing costs about 0.2 s and 300 MB per 1e7 numbers.
MAX_FILE_BYTES = 128 * 2**20


def read_regular_file(path: str | Path, what: str = "the problem file", max_bytes: int | None = None) -> bytes:
    """The bytes of ``path``, which must be a regular file of at most ``max_bytes`` (:data:`MAX_FILE_BYTES`).

    The file is opened without blocking and checked with ``fstat`` before a byte is read, so a
    named pipe, a directory or a device such as ``/dev/zero`` is refused instead of hanging or
    filling the memory.

    Raises
    ------
    ProblemError
        Naming the file (``what`` says what it is for) and what is wrong.
    """
    path, limit = Path(path), MAX_FILE_BYTES if max_bytes is None else max_bytes
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as error:
        raise ProblemError(f"{path}: cannot read {what} ({error.strerror})") from None
    info = os.fstat(descriptor)
    if not stat.S_ISREG(info.st_mode):
        os.close(descriptor)
        raise ProblemError(f"{path}: is {file_kind(info.st_mode)}, not a regular file ({what})")
    with os.fdopen(descriptor, "rb") as handle:
        if info.st_size > limit:
            raise ProblemError(
                f"{path}: {what} has {info.st_size / 2**20:.0f} MB; files up to {limit // 2**20} MB are read"
            )
        try:
            data = handle.read(limit + 1)
        except OSError as error:
            raise ProblemError(f"{path}: cannot read {what} ({error.strerror})") from None
    if len(data) > limit:
        raise ProblemError(f"{path}: {what} grew beyond {limit // 2**20} MB while it was read")
    return data


def read_problem_text(path: str | Path) -> str:
    """The text of a problem file (:func:`read_regular_file`), decoded as UTF-8.

    Raises
    ------
    ProblemError
        Naming the file and what is wrong (the byte offset of the first invalid UTF-8 byte).
    """
    data = read_regular_file(path)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        hint = " (it looks like UTF-16)" if data[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise ProblemError(
            f"{path}: not UTF-8 text{hint}: byte 0x{data[error.start]:02x} at offset {error.start} "
            "(save the problem file as UTF-8)"
        ) from None


def load_problem(path: str | Path) -> FOProblem:
    """Read a problem file in the TOML format of the README's problem file reference.

    Raises
    ------
    ProblemError
        If the file cannot be read (see :func:`read_problem_text`), is not valid TOML, or any
        entry is malformed.
    """
    text = read_problem_text(path)
    check_file_entries(text.count(","), str(path))
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProblemError(f"{path}: not valid TOML ({error})") from None
    except RecursionError:
        raise ProblemError(f"{path}: not a problem file: arrays or tables nested too deeply to parse") from None
    return problem_from_dict(data)
