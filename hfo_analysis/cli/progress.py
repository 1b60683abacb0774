"""Progress of the ``hfo`` commands that can take more than a few seconds (``design``, ``report``, ``robustness``).

:func:`progress` is a context manager yielding a callback ``step(message)``: on a terminal (stderr
a TTY, no ``--json``) a tqdm bar on stderr shows the elapsed time, refreshed in the background,
and the stage the computation reports through the callback; otherwise it prints nothing.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["progress", "progress_enabled"]

#: Seconds between two refreshes of the elapsed time.
REFRESH = 0.5


def progress_enabled(as_json: bool) -> bool:
    """True iff progress is shown: stderr is a terminal and the output is not JSON."""
    return not as_json and sys.stderr.isatty()


@contextmanager
def progress(description: str, as_json: bool) -> Iterator[Callable[[str], None]]:
    """A tqdm bar on stderr (when :func:`progress_enabled`) and the callback that names the current stage.

    Parameters
    ----------
    description
        The bar's prefix, e.g. ``"hfo design"``.
    as_json
        The command's ``--json``: no bar with it.
    """
    if not progress_enabled(as_json):
        yield lambda message: None
        return
    from tqdm import tqdm  # here, not at import: every hfo command imports this module

    bar = tqdm(total=None, file=sys.stderr, desc=description, bar_format="{desc}: {elapsed}{postfix}", leave=False)
    lock, done = threading.Lock(), threading.Event()

    def refresh() -> None:
        while not done.wait(REFRESH):
            with lock:
                bar.refresh()

    def step(message: str) -> None:
        with lock:
            bar.set_postfix_str(message)

    thread = threading.Thread(target=refresh, daemon=True)
    thread.start()
    try:
        yield step
    finally:
        done.set()
        thread.join()
        bar.close()
