"""Exact flows of x' = A x + B u with u held constant (the flow map F, Lemma 1).

Over a flow of length h with constant input u,
x(h) = e^{A h} x(0) + (int_0^h e^{A s} ds) B u, and both matrices are blocks of one exponential:
expm([[A, B], [0, 0]] h) = [[e^{A h}, Gamma(h)], [0, I]]. Lengths repeat (tau_comp, the same
remainders of the reset interval), so the pairs are cached.

Lengths that never repeat (random resets) would each cost a fresh exponential. When A has a
well-conditioned eigenvector basis (:class:`ModalFlow`), flows of any lengths are taken instead in
its coordinates, where e^{A h} is diagonal: O(n) per flow plus two basis changes per sequence.
"""

from __future__ import annotations

from collections import OrderedDict
from functools import cached_property

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

__all__ = ["LinearFlow", "ModalFlow", "MODAL_CONDITION"]

#: Largest condition number of the eigenvector basis for which :class:`ModalFlow` is used: its
#: error relative to expm is about this times the unit roundoff times ||A h||.
MODAL_CONDITION = 1e3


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

    @cached_property
    def modal(self) -> ModalFlow | None:
        """The flow in the eigenbasis of A, or ``None`` if that basis is ill-conditioned
        (condition number above :data:`MODAL_CONDITION`) or A has non-finite eigenvalues."""
        return ModalFlow.of(self.A, self.B)


class ModalFlow:
    """x' = A x + B u in the coordinates xi = V^{-1} x of an eigenvector basis A = V diag(lambda) V^{-1}.

    There each flow of length h with input u is xi <- e^{lambda h} xi + phi(lambda, h) V^{-1} B u
    with phi(lambda, h) = (e^{lambda h} - 1) / lambda = h expm1(lambda h)/(lambda h) (exact, Lemma 1),
    elementwise. Symmetric A uses an orthogonal basis (``eigh``); otherwise the complex basis of
    ``eig``, and the real part of V xi is returned.

    Use :meth:`of`, which returns ``None`` when the basis is not well conditioned.
    """

    def __init__(self, eigenvalues: NDArray, basis: NDArray, inverse: NDArray, B: NDArray[np.float64]) -> None:
        self.eigenvalues, self.basis, self.inverse = eigenvalues, basis, inverse
        self.input_gain = inverse @ B

    @classmethod
    def of(cls, A: NDArray[np.float64], B: NDArray[np.float64]) -> ModalFlow | None:
        """The modal flow of (A, B), or ``None`` if cond(V) > :data:`MODAL_CONDITION`."""
        if not np.all(np.isfinite(A)):
            return None
        if np.array_equal(A, A.T):
            eigenvalues, basis = np.linalg.eigh(A)
            return cls(eigenvalues, basis, basis.T, B)
        eigenvalues, basis = np.linalg.eig(A)
        if np.any(eigenvalues == 0) or not np.linalg.cond(basis) <= MODAL_CONDITION:
            return None
        return cls(eigenvalues, basis, np.linalg.inv(basis), B)

    def rows(self, x: NDArray[np.float64], u: NDArray[np.float64], lengths: NDArray[np.float64]) -> NDArray[np.float64]:
        """x after 0, 1, ..., k flows of the given ``lengths`` from x, u held: shape (k + 1, n)."""
        lengths = np.asarray(lengths, dtype=float)
        exponent = np.multiply.outer(lengths, self.eigenvalues)
        decay = np.exp(exponent)
        with np.errstate(invalid="ignore", divide="ignore"):
            drive = np.where(exponent == 0, lengths[:, None], np.expm1(exponent) / self.eigenvalues)
        xi = np.empty((lengths.size + 1, self.eigenvalues.size), dtype=decay.dtype)
        xi[0] = self.inverse @ x
        forced = self.input_gain @ u
        for k in range(lengths.size):
            xi[k + 1] = decay[k] * xi[k] + drive[k] * forced
        states = xi @ self.basis.T
        return np.ascontiguousarray(states.real if np.iscomplexobj(states) else states)
