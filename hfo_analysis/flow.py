"""Exact flows of x' = A x + B u with u held constant (eq. (fwmap), Lemma 1).

Over a flow of length h with constant input u,
x(h) = e^{A h} x(0) + (int_0^h e^{A s} ds) B u, and both matrices are blocks of one exponential:
expm([[A, B], [0, 0]] h) = [[e^{A h}, Gamma(h)], [0, I]]. Lengths repeat (tau_comp, the same
remainders of the reset interval), so the pairs are cached.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

__all__ = ["LinearFlow"]


class LinearFlow:
    """Exact propagator of x' = A x + B u for piecewise-constant u, with an LRU cache.

    Parameters
    ----------
    A, B
        Flow matrices (n x n, n x m).
    cache_size
        Number of distinct flow lengths whose exponentials are kept.

    Notes
    -----
    Lengths are looked up with 13 significant digits, so two lengths that differ by less than
    about 1e-13 relative (rounding noise of the timer arithmetic) share one exponential; the
    induced error in x is of order 1e-13 * ||A|| h ||x||.
    """

    def __init__(self, A: NDArray[np.float64], B: NDArray[np.float64], cache_size: int = 4096) -> None:
        self.A, self.B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
        n, m = self.B.shape
        self._generator = np.zeros((n + m, n + m))
        self._generator[:n, :n] = self.A
        self._generator[:n, n:] = self.B
        self._cache: OrderedDict[float, tuple[NDArray[np.float64], NDArray[np.float64]]] = OrderedDict()
        self._exact: dict[float, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self._cache_size = cache_size
        self.hits = 0
        self.misses = 0

    def matrices(self, h: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(e^{A h}, Gamma(h)) with Gamma(h) = int_0^h e^{A s} ds B."""
        exact = self._exact.get(h)
        if exact is not None:
            self.hits += 1
            return exact
        key = float(f"{h:.13e}")
        cached = self._cache.get(key)
        if cached is not None:
            self.hits += 1
            self._cache.move_to_end(key)
            self._remember(h, cached)
            return cached
        self.misses += 1
        n = self.A.shape[0]
        block = scipy.linalg.expm(self._generator * h)
        pair = (np.ascontiguousarray(block[:n, :n]), np.ascontiguousarray(block[:n, n:]))
        self._cache[key] = pair
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        self._remember(h, pair)
        return pair

    def _remember(self, h: float, pair: tuple[NDArray[np.float64], NDArray[np.float64]]) -> None:
        """Index ``pair`` by the exact float ``h`` too: repeated lengths then skip the key formatting."""
        if len(self._exact) >= self._cache_size:
            self._exact.clear()
        self._exact[h] = pair

    def step(self, x: NDArray[np.float64], u: NDArray[np.float64], h: float) -> NDArray[np.float64]:
        """x(h) from x(0) = ``x`` under the constant input ``u``."""
        if h == 0.0:
            return x.copy()
        transition, gain = self.matrices(h)
        return transition @ x + gain @ u
