"""The lifted period inequalities as chains of small LMIs: blocks independent of the count.

The inequality of count k (:mod:`.incremental`) is a quadratic form M(P, lambda) in
zeta = (x, eta_1, ..., eta_k), one block of columns per step (after the preconditioning the step
blocks still enter each constraint only through that step's increment). Every constraint g_l
involves at most L + 1 consecutive step blocks (the constraints between steps pair steps at most
a lag apart; L is read off the data) and x only through y = B x, B a basis of the rows the
constraints apply to x (the inner iterations see x only through the held input and the sample,
rank r <= 2 m, found exactly by row reduction); the objective ||x+||_P^2 - c^2 ||x||_P^2 involves x
and the last step only (plus the remainder's columns, :mod:`.measured`). The sparsity graph is
thus chordal with the cliques C_j = y + steps {j, ..., j + L}, j = 1, ..., J = max(1, k - L), and
the closure x + step k, on a path; by the chordal decomposition of negative semidefinite matrices
(Agler, Helton, McCullough and Rodman 1988; Grone, Johnson, Sa and Wolkowicz 1984; Vandenberghe
and Andersen 2015, Sec. 9) M <= 0 iff M is a sum of negative semidefinite matrices each supported
on one clique. With the constraints split among the cliques (each to the first clique holding it,
Q_j their sum) that reads: there are storage matrices S_j on the separators (S_0 = 0; S_j on
y + steps {j + 1, ..., j + L} for j < J, S_J on y + step k) with

    Q_j + S_j - S_{j-1} <= 0 on C_j  (the links, j = 1..J),
    ||x+||_P^2 - c^2 ||x||_P^2 - S_J(B x, eta_k) <= 0 on x + step k  (the closure),

a dissipation inequality per step with the storage V_j = S_j. Embedded in zeta (y = B x), the
storages telescope: the sum of all blocks is M, so each block <= 0 implies M <= 0 (this is what the
exact verification checks, block by block, with the same rational S_j on both sides). For one
count and one objective the chain is equivalent to the lifted LMI; the vertices of
:mod:`.measured` differ only in the objective (their flow and remainder), so the vertices of a
count may share its links, storages and multipliers, each adding only its closure (a restriction:
in the lifted form each vertex had its own multipliers; on 4 of the 173 certified corpus loops it
loses the certificate, and :mod:`.measured` then solves one chain per count and vertex). The
links have dimension r + (L + 1) m and the closures N + m (+ n for a remainder), whatever k.

Numbers (corpus of studies/benchmarks/verdict_corpus.py, loaded 2-core machine): for
``measured`` the chain halves the mean verdict time (173 certified, the same c as the lifted
form); for ``post_jump`` the lifted form with Clarabel's own chordal decomposition is 2 to 12 times
faster (x is only the held input, the links are barely smaller than the lifted blocks and the
storages add unknowns), so :mod:`.incremental` keeps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import clarabel
import flint
import numpy as np
import scipy.linalg
import scipy.sparse
from numpy.typing import NDArray

from ..certify import SDP_SOLVER_OPTIONS, rounded_fmpq_mat
from .incremental import (
    MARGIN,
    ROUNDING_BITS,
    PeriodInequality,
    blocks,
    congruence,
    form_coefficients,
    inequality_matrix,
    is_negative_semidefinite,
    multiplier_map,
    multiplier_term,
    rounded_multipliers,
    to_float,
    verified_norm,
)

__all__ = ["Link", "CountChain", "count_chain", "ChainSDP", "chain_blocks", "INFEASIBLE"]

#: Clarabel settings of the chain SDPs: no chordal decomposition (the blocks are small already; it
#: only adds cones), infeasibility declared at 1e-5 instead of 1e-8 (undecided corpus loops
#: 15-25 % faster, the same certificates), and a duality gap of 1e-4 instead of 1e-8 without
#: presolve (a feasibility problem: the gap only measures the zero objective's dual; the iterate is
#: strictly feasible once the residuals are small, 10 instead of 12 iterations and 10-15 % less
#: time on the slowest certified corpus loops). A solution is verified exactly anyway.
CHAIN_SOLVER_OPTIONS = {
    "chordal_decomposition_enable": False,
    "tol_infeas_abs": 1e-5,
    "tol_infeas_rel": 1e-5,
    "tol_gap_abs": 1e-4,
    "tol_gap_rel": 1e-4,
    "presolve_enable": False,
}


@dataclass(frozen=True)
class Link:
    """One link of a chain: sum_l lambda_l g_l over its constraints, plus S_j - S_{j-1}.

    ``left``, ``right`` and ``groups`` are those of :class:`~.incremental.PeriodInequality` on the
    link's coordinates (y, its steps), the groups indexing the count's multipliers; ``passed`` and
    ``received`` are the link coordinates of the storage it passes on (S_j) and of the one it
    receives (S_{j-1}, ``None`` for the first link).
    """

    dim: int
    left: flint.fmpq_mat
    right: flint.fmpq_mat
    groups: tuple[int, ...]
    passed: tuple[int, ...]
    received: tuple[int, ...] | None


@dataclass(frozen=True)
class CountChain:
    """The chain of one count: its links, and one closure per objective (module notes).

    ``closures`` are inequalities on (x, last step, their own columns) with their own groups
    (indices after the links' ones, ``multipliers`` in all); each receives the last storage through
    ``received``, the map from (x, last step) to the storage's coordinates (y = B x, the last step).
    """

    count: int
    multipliers: int
    balances: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]
    links: tuple[Link, ...]
    closures: tuple[PeriodInequality, ...]
    received: flint.fmpq_mat


def _step_blocks(ineq: PeriodInequality, N: int, m: int) -> tuple[list[int], list[int]]:
    """Per group, the first and last step block (1..k) its rows touch (0 for x alone)."""
    k = ineq.count
    first, last = [k + 1] * ineq.multipliers, [0] * ineq.multipliers
    for rows in (ineq.left, ineq.right):
        for r, group in enumerate(ineq.groups):
            for b in range(1, k + 1):
                if any(rows[r, c] != 0 for c in range(N + (b - 1) * m, N + b * m)):
                    first[group], last[group] = min(first[group], b), max(last[group], b)
    return [f if f <= k else 0 for f in first], last


def _columns(matrix: flint.fmpq_mat, columns: list[int], rows: list[int] | None = None) -> flint.fmpq_mat:
    rows = range(matrix.nrows()) if rows is None else rows
    table = [[matrix[r, c] for c in columns] for r in rows]
    return flint.fmpq_mat(table) if table else flint.fmpq_mat(0, len(columns))


def _plant_basis(ineq: PeriodInequality, N: int) -> tuple[flint.fmpq_mat, list[int]]:
    """(B, pivots): a reduced row echelon basis of the rows the constraints apply to x, and its pivot
    columns (a row v of that space is exactly sum_i v[pivots[i]] B_i).

    The columns are ordered by a pivoted QR of the rows first (largest first), so that the echelon
    form pivots on large entries and B stays well scaled (plain column order gave entries 1e6)."""
    rows = _columns(ineq.left, list(range(N))).table() + _columns(ineq.right, list(range(N))).table()
    if not rows:
        return flint.fmpq_mat(0, N), []
    data = flint.fmpq_mat(rows)
    order = [int(c) for c in scipy.linalg.qr(to_float(data), mode="r", pivoting=True)[1]]
    echelon, rank = _columns(data, order).rref()
    basis = flint.fmpq_mat(rank, N)
    for i in range(rank):
        for j, column in enumerate(order):
            basis[i, column] = echelon[i, j]
    pivots = [order[next(j for j in range(N) if echelon[i, j] != 0)] for i in range(rank)]
    return basis, pivots


def count_chain(base: PeriodInequality, closures: list[PeriodInequality], N: int, m: int) -> CountChain:
    """The chain of ``base`` (the constraints of one count on (x, step blocks)) with one closure per
    objective in ``closures`` (inequalities without base's constraints, on base's columns and possibly
    more after the step blocks, with their own groups numbered from base's count on).

    Raises ``ValueError`` when an objective involves a step other than the last.
    """
    k = base.count
    first, last = _step_blocks(base, N, m)
    span = max((hi - lo for lo, hi in zip(first, last, strict=True) if lo > 0), default=0)
    J = max(1, k - span)
    clique = [min(max(lo, 1), J) for lo in first]
    basis, pivots = _plant_basis(base, N)
    r = len(pivots)

    def coordinates(j: int) -> list[int]:
        """The columns of zeta link j reads: y by its pivots, then its steps."""
        return pivots + [N + (b - 1) * m + c for b in range(j, min(j + span, k) + 1) for c in range(m)]

    def local(j: int, steps: range) -> tuple[int, ...]:
        return tuple(range(r)) + tuple(r + (b - j) * m + c for b in steps for c in range(m))

    links = []
    for j in range(1, J + 1):
        rows = [i for i, group in enumerate(base.groups) if clique[group] == j]
        columns = coordinates(j)
        links.append(
            Link(
                len(columns),
                _columns(base.left, columns, rows),
                _columns(base.right, columns, rows),
                tuple(base.groups[i] for i in rows),
                local(j, range(j + 1, j + span + 1)) if j < J else local(j, range(k, k + 1)),
                local(j, range(j, j + span)) if j > 1 else None,
            )
        )
    ends = [_closure(ineq, base.dim, N, m) for ineq in closures]
    received = blocks([[basis, 0, 0], [0, 1, 0]], [r, m], [N, m, ends[0].dim - N - m])
    multipliers = max(base.multipliers, *(ineq.multipliers for ineq in closures))
    return CountChain(k, multipliers, base.balances, tuple(links), tuple(ends), received)


def _closure(ineq: PeriodInequality, width: int, N: int, m: int) -> PeriodInequality:
    """``ineq`` restricted to x, the last step block and its own extra columns."""
    columns = list(range(N)) + list(range(width - m, ineq.dim))
    outside = range(N, width - m)
    for matrix in (ineq.new_state, ineq.state, ineq.left, ineq.right):
        if any(matrix[i, c] != 0 for i in range(matrix.nrows()) for c in outside):
            raise ValueError("count_chain: an objective involves a step other than the last")
    return PeriodInequality(
        ineq.count,
        _columns(ineq.new_state, columns),
        _columns(ineq.state, columns),
        _columns(ineq.left, columns),
        _columns(ineq.right, columns),
        ineq.groups,
        (),
        ineq.growth,
        ineq.remainder,
    )


def _embedding(positions: tuple[int, ...], dim: int) -> scipy.sparse.csr_matrix:
    """The matrix of S -> vec(E^T S E) (column-major) with E selecting ``positions`` of ``dim``."""
    size = len(positions)
    rows = [positions[a] + dim * positions[b] for b in range(size) for a in range(size)]
    return scipy.sparse.csr_matrix((np.ones(size * size), (rows, range(size * size))), shape=(dim * dim, size * size))


def _embedded(S: flint.fmpq_mat, positions: tuple[int, ...], dim: int) -> flint.fmpq_mat:
    """E^T S E in exact rationals."""
    table = [[flint.fmpq(0)] * dim for _ in range(dim)]
    for a, i in enumerate(positions):
        for b, j in enumerate(positions):
            table[i][j] = S[a, b]
    return flint.fmpq_mat(table)


def _triangle(dim: int) -> list[tuple[int, int]]:
    """The entries (i, j), i <= j, of a symmetric matrix in Clarabel's order (upper triangle by columns)."""
    return [(i, j) for j in range(dim) for i in range(j + 1)]


@cache
def _symmetric_basis(dim: int) -> scipy.sparse.csr_matrix:
    """The matrix of the upper triangle's entries (:func:`_triangle`) -> vec(S) of the symmetric S
    (cached: shared, never modified)."""
    entries = _triangle(dim)
    rows = [i + dim * j for i, j in entries] + [j + dim * i for i, j in entries if i != j]
    columns = list(range(len(entries))) + [q for q, (i, j) in enumerate(entries) if i != j]
    return scipy.sparse.csr_matrix((np.ones(len(rows)), (rows, columns)), shape=(dim * dim, len(entries)))


@cache
def _scaled_triangle(dim: int) -> scipy.sparse.csr_matrix:
    """The matrix of vec(M) -> Clarabel's PSD triangle of sym(M): the upper triangle by columns, the
    off-diagonal entries (M_ij + M_ji) / sqrt(2) (cached: shared, never modified)."""
    rows, columns, values = [], [], []
    for q, (i, j) in enumerate(_triangle(dim)):
        weight = 1.0 if i == j else 0.5 * math.sqrt(2.0)
        for position in {i + dim * j, j + dim * i}:
            rows.append(q)
            columns.append(position)
            values.append(weight)
    return scipy.sparse.csr_matrix((values, (rows, columns)), shape=(dim * (dim + 1) // 2, dim * dim))


#: Clarabel's statuses that come with a certificate of infeasibility (its dual iterate).
INFEASIBLE = ("PrimalInfeasible", "AlmostPrimalInfeasible")


@dataclass(frozen=True)
class _Cone:
    """One semidefinite block sym(M(x)) <= -bound I, M(x) = fixed x + c^2 scaled x as maps to vec(M)
    (column-major; ``scaled`` ``None`` when c does not enter), x the SDP's unknowns."""

    dim: int
    fixed: scipy.sparse.csr_matrix
    scaled: scipy.sparse.csr_matrix | None = None
    bound: float = MARGIN
    closure: bool = False


def _placed(pieces: list[tuple[int, object]], rows: int, width: int) -> scipy.sparse.csr_matrix:
    """The sum of the matrices of ``pieces`` (column offset, matrix) as columns of a rows x width matrix."""
    parts = [(offset, scipy.sparse.coo_matrix(matrix)) for offset, matrix in pieces]
    parts = [(offset, part) for offset, part in parts if part.nnz]
    if not parts:
        return scipy.sparse.csr_matrix((rows, width))
    return scipy.sparse.csr_matrix(
        (
            np.concatenate([part.data for _, part in parts]),
            (
                np.concatenate([part.row for _, part in parts]),
                np.concatenate([part.col + offset for offset, part in parts]),
            ),
        ),
        shape=(rows, width),
    )


def _closure_weights(cones: list[_Cone], dual: NDArray[np.float64], start: int) -> list[float]:
    """Per closure cone, the norm of its block of the dual vector (the cones' blocks follow ``start``
    linear rows), relative to the largest (0 where all vanish)."""
    norms, offset = [], start
    for cone in cones:
        size = cone.dim * (cone.dim + 1) // 2
        if cone.closure:
            norms.append(float(np.linalg.norm(dual[offset : offset + size])))
        offset += size
    largest = max(norms, default=0.0)
    return [value / largest if largest > 0 else 0.0 for value in norms]


class ChainSDP:
    """Find P >= I, multipliers and storages for every chain at a contraction c, as one Clarabel
    problem built directly (no modelling layer: compiling it in cvxpy took 0.5 to 0.8 s of a 3 to 5 s verdict).

    The unknowns x are the upper triangle of P, p (>= lambda_max(P), where a closure has a
    remainder), each chain's multipliers and the upper triangles of its storages; every block is
    linear in x with c^2 entering only the closures' c^2 ||x||_P^2 terms. After each solve,
    ``contraction`` is its c, ``status`` Clarabel's status and ``closure_weights`` (when it proved
    the problem infeasible, or nearly) the norm of the infeasibility certificate's block at each
    closure, relative to the largest: which closures the proof uses.
    """

    def __init__(self, chains: list[CountChain], state_dim: int) -> None:
        self.chains, self.state_dim = chains, state_dim
        self.bounds_p = any(end.remainder > 0 for chain in chains for end in chain.closures)  # p >= lambda_max(P)
        offset = state_dim * (state_dim + 1) // 2 + 1  # P, then p
        self.lam, self.storage = [], []
        for chain in chains:
            self.lam.append(slice(offset, offset + chain.multipliers))
            offset += chain.multipliers
            slices = []
            for link in chain.links:
                size = len(link.passed) * (len(link.passed) + 1) // 2
                slices.append(slice(offset, offset + size))
                offset += size
            self.storage.append(slices)
        self.width = offset
        self.status: str | None = None
        self.contraction: float | None = None
        self.closure_weights: list[float] | None = None
        self.cones = self._norm_cones() + [cone for index in range(len(chains)) for cone in self._chain_cones(index)]
        self.linear = self._linear_rows()

    def _norm_cones(self) -> list[_Cone]:
        """P >= I (-P <= -I) and, with a remainder, P - p I <= 0."""
        N = self.state_dim
        basis = _symmetric_basis(N)
        eye = np.eye(N).ravel(order="F")[:, None]
        cones = [_Cone(N, -_placed([(0, basis)], N * N, self.width), bound=1.0)]
        if self.bounds_p:
            cones.append(_Cone(N, _placed([(0, basis), (basis.shape[1], -eye)], N * N, self.width), bound=0.0))
        return cones

    def _chain_cones(self, index: int) -> list[_Cone]:
        """The links' and closures' blocks of chain ``index`` (module notes), as maps of x."""
        chain, lam, storage = self.chains[index], self.lam[index], self.storage[index]
        N = self.state_dim
        P_basis = _symmetric_basis(N)
        bases = [_symmetric_basis(len(link.passed)) for link in chain.links]
        cones = []
        for j, link in enumerate(chain.links):
            pieces = [(storage[j].start, _embedding(link.passed, link.dim) @ bases[j])]
            if link.received is not None:
                pieces.append((storage[j - 1].start, -(_embedding(link.received, link.dim) @ bases[j - 1])))
            if link.groups:
                pieces.append((lam.start, multiplier_map(link.left, link.right, link.groups, chain.multipliers)))
            cones.append(_Cone(link.dim, _placed(pieces, link.dim**2, self.width)))
        for end in chain.closures:
            state = to_float(end.state)
            new, remainder = form_coefficients(end, state)
            received = congruence(to_float(_received(chain, end.dim)))
            pieces = [(0, new @ P_basis), (storage[-1].start, -(received @ bases[-1]))]
            if remainder is not None:
                pieces.append((P_basis.shape[1], remainder[:, None]))
            if end.groups:
                pieces.append((lam.start, multiplier_map(end.left, end.right, end.groups, chain.multipliers)))
            scaled = _placed([(0, -(congruence(state) @ P_basis))], end.dim**2, self.width)
            cones.append(_Cone(end.dim, _placed(pieces, end.dim**2, self.width), scaled, closure=True))
        return cones

    def _linear_rows(self) -> scipy.sparse.csr_matrix:
        """G with G x <= 0: p >= 0, every multiplier >= 0 and the balances of each chain."""
        rows: list[dict[int, float]] = [{self.state_dim * (self.state_dim + 1) // 2: -1.0}]
        for chain, lam in zip(self.chains, self.lam, strict=True):
            rows += [{lam.start + i: -1.0} for i in range(chain.multipliers)]
            for incoming, outgoing in chain.balances:
                if incoming:
                    row: dict[int, float] = {}
                    for i, sign in [(i, 1.0) for i in incoming] + [(i, -1.0) for i in outgoing]:
                        row[lam.start + i] = row.get(lam.start + i, 0.0) + sign
                    rows.append(row)
        entries = [(r, c, v) for r, row in enumerate(rows) for c, v in row.items()]
        r, c, v = zip(*entries, strict=True)
        return scipy.sparse.csr_matrix((v, (r, c)), shape=(len(rows), self.width))

    def problem(self, c2: float) -> tuple[scipy.sparse.csc_matrix, NDArray[np.float64], list]:
        """(A, b, cones) of Clarabel's A x + s = b, s in the cones, at contraction c^2."""
        matrices, offsets, cones = (
            [self.linear],
            [np.zeros(self.linear.shape[0])],
            [clarabel.NonnegativeConeT(self.linear.shape[0])],
        )
        for cone in self.cones:  # s = -bound I - M(x) in the PSD cone
            total = cone.fixed if cone.scaled is None else cone.fixed + c2 * cone.scaled
            triangle = _scaled_triangle(cone.dim)
            matrices.append(triangle @ total)
            offsets.append(-cone.bound * (triangle @ np.eye(cone.dim).ravel(order="F")))
            cones.append(clarabel.PSDTriangleConeT(cone.dim))
        return scipy.sparse.vstack(matrices, format="csc"), np.concatenate(offsets), cones

    def solve(self, c: float):
        """(P, multipliers, p, storages) at contraction ``c``, or ``None`` unless the solver reports
        the problem solved."""
        self.contraction = c
        A, b, cones = self.problem(c * c)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        for name, value in {**SDP_SOLVER_OPTIONS, **CHAIN_SOLVER_OPTIONS}.items():
            setattr(settings, name, value)
        try:
            solution = clarabel.DefaultSolver(
                scipy.sparse.csc_matrix((self.width, self.width)), np.zeros(self.width), A, b, cones, settings
            ).solve()
        except BaseException as error:  # a Rust panic surfaces as a BaseException
            if isinstance(error, KeyboardInterrupt | SystemExit):
                raise
            return None
        self.status = str(solution.status)
        self.closure_weights = (
            _closure_weights(self.cones, np.asarray(solution.z), self.linear.shape[0])
            if self.status in INFEASIBLE
            else None
        )
        if self.status != "Solved":
            return None
        P, multipliers, p, storages = self.decode(np.asarray(solution.x))
        return P, [np.maximum(values, 0.0) for values in multipliers], p, storages

    def decode(self, x: NDArray[np.float64]):
        """(P, multipliers, p, storages) of the unknowns ``x``."""
        N = self.state_dim
        P = (_symmetric_basis(N) @ x[: N * (N + 1) // 2]).reshape((N, N), order="F")
        storages = [
            [
                (_symmetric_basis(len(link.passed)) @ x[part]).reshape((len(link.passed),) * 2, order="F")
                for link, part in zip(chain.links, slices, strict=True)
            ]
            for chain, slices in zip(self.chains, self.storage, strict=True)
        ]
        return P, [x[lam] for lam in self.lam], float(x[N * (N + 1) // 2]), storages

    def verify(self, solution, c2: flint.fmpq) -> bool:
        """Decide exactly that P > 0, p I >= P (with a remainder) and every block of every chain is <= 0."""
        P_float, multipliers, p_float, storages = solution
        norm = verified_norm(P_float, p_float, self.bounds_p)
        if norm is None:
            return False
        P, p = norm
        for chain, values, storage in zip(self.chains, multipliers, storages, strict=True):
            lam = rounded_multipliers(values, chain.balances)
            S = [rounded_fmpq_mat((value + value.T) / 2, ROUNDING_BITS) for value in storage]
            links, closures = chain_blocks(chain, P, lam, S, c2, p)
            if not all(is_negative_semidefinite(block) for block in links + closures):
                return False
        return True


def chain_blocks(
    chain: CountChain,
    P: flint.fmpq_mat,
    lam: list[flint.fmpq],
    S: list[flint.fmpq_mat],
    c2: flint.fmpq,
    p: flint.fmpq,
) -> tuple[list[flint.fmpq_mat], list[flint.fmpq_mat]]:
    """(the links' matrices, the closures' matrices) in exact rationals for P, p, the multipliers and
    the storages S_1..S_J (module notes: embedded in zeta, each closure plus all links is the lifted
    inequality of its vertex)."""
    links = []
    for j, link in enumerate(chain.links):
        total = multiplier_term(link.left, link.right, link.groups, lam) + _embedded(S[j], link.passed, link.dim)
        if link.received is not None:
            total -= _embedded(S[j - 1], link.received, link.dim)
        links.append(total)
    closures = []
    for end in chain.closures:
        received = _received(chain, end.dim)
        closures.append(inequality_matrix(end, P, lam, c2, p) - received.transpose() * S[-1] * received)
    return links, closures


def _received(chain: CountChain, dim: int) -> flint.fmpq_mat:
    """The map from a closure's coordinates to the last storage's: ``chain.received`` and zeros on the
    closure's own columns beyond it."""
    rows, columns = chain.received.nrows(), chain.received.ncols()
    return blocks([[chain.received, 0]], [rows], [columns, dim - columns])
