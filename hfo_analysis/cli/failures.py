"""How the ``hfo`` command fails: one line on stderr, whatever went wrong, and never a traceback.

An :class:`~hfo_analysis.errors.HFOError` is reported as it is. Anything else that escapes a
command (an overflow, a ``LinAlgError``, a cvxpy ``SolverError``, a ``MemoryError``) is the last
line of defence: :func:`describe_failure` names the command and what failed. SIGTERM (a timeout,
a scheduler) unwinds the command like an exception (:func:`terminate_on_sigterm`), so its staged
output files are removed too.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["Terminated", "terminate_on_sigterm", "describe_failure", "one_line"]

#: Longest error line (characters); longer messages are cut.
MAX_LINE = 2000

#: Exceptions of numerical libraries and of the interpreter: what they mean, and a hint.
_NUMBERS = "the problem's numbers are probably out of the range this computation handles"
_FAILURES = (
    ("OverflowError", "a number overflowed double precision", _NUMBERS),
    ("FloatingPointError", "a floating-point operation failed", _NUMBERS),
    ("ZeroDivisionError", "a division by zero", _NUMBERS),
    ("LinAlgError", "a linear-algebra routine failed", _NUMBERS),
    ("SolverError", "an optimisation solver failed", _NUMBERS),
    ("MemoryError", "out of memory", "lower the problem size, or --max-memory to refuse such runs up front"),
    ("RecursionError", "the input is nested too deeply", "simplify the input"),
    ("OSError", "a file or system operation failed", "check the paths and the free space"),
)


class Terminated(BaseException):
    """SIGTERM arrived: unwind the command (a ``BaseException``, so that no ``except Exception`` stops it)."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


@contextmanager
def terminate_on_sigterm() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` in the body (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def one_line(message: str) -> str:
    """``message`` on one line: control characters (a newline in a TOML key, say) escaped, long text cut."""
    text = "".join(char if char.isprintable() else repr(char)[1:-1] for char in message)
    return text if len(text) <= MAX_LINE else text[: MAX_LINE - 3] + "..."


def describe_failure(command: str, error: BaseException) -> str:
    """One line saying which command failed, in what, and why (for an exception that is not an HFOError)."""
    names = {cls.__name__ for cls in type(error).__mro__}
    library = type(error).__module__.split(".")[0]
    detail = one_line(str(error))[:300] or type(error).__name__
    for name, meaning, hint in _FAILURES:
        if name in names:
            origin = f" in {library}" if library not in ("builtins", "hfo_analysis") else ""
            return f"{command}: {meaning}{origin} ({type(error).__name__}: {detail}); {hint}"
    return f"{command}: internal error ({type(error).__name__}: {detail}); please report it (HFO_DEBUG=1 shows where)"
