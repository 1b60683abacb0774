"""Upper bound of the pre/post-jump worst case: a branch-and-bound over cells of u that keeps the fixed point unique.

The reduction
    Under the pre/post-jump samplings the perturbed loop's fixed point u depends on H_hat alone: it solves the
    VI (K u + c, U) with K = K0 + F H_hat (F = H^T Qy, K0 = Qu + F H, c = F (d - yhat)), and the worst case asks
    for sym K > 0. Its state x = T u + z (T = -A^-1 B, ||A z|| <= a ||x|| + b ||u||) does not move u. So the worst
    error is the largest error over (A_hat, B_hat) at the points of

        F_h = {u in U : some H_hat with ||H_hat||_F <= h and sym(K0 + F H_hat) >= 0 has
               -(K0 u + c + F H_hat u) in the normal cone N_U(u)}.

    The branch-and-bound over s = H^T Qy H_hat u that this bound replaces (the cells of
    :mod:`hfo_analysis.worstcase_measured`) kept of sym K > 0 only the cut u^T K u >= 0; where it binds (delta_H
    well above the uniqueness scale), that bound stayed near the norm-bounded one (a 24-state block cascade,
    polytope U, delta_H = 914.6: 6340 after 1600 cells, against an error of 2478; this one: 2740 after 800).
A cell
    A box of xi in u = Q xi (Q: K0's eigenvectors, so that stiff directions of K0, along which u barely moves,
    are axes): xi = xi_c + half zeta, |zeta_i| <= 1, u_c = Q xi_c. The fixed point's bilinear term is
    F H_hat u = F H_hat u_c + sum_i half_i F (zeta_i H_hat q_i); each product zeta_i H_hat q_i lies on the
    segment [-1, 1] H_hat q_i, whose hull {v : ||a + v|| + ||a - v|| <= 2 ||a||} (a = H_hat q_i) is a pair of
    second-order cones, and the column norms ||H_hat q_i|| share the budget h (sum_i ||H_hat q_i||^2 =
    ||H_hat||_F^2). So the cell holds a point of F_h only if the convex program

        K0^-1/2 (K0 u + c + F H_hat u_c + sum_i half_i F v_i + n) = 0,  u = Q (xi_c + half zeta) in U, |zeta| <= 1,
        ||H_hat q_i + v_i|| + ||H_hat q_i - v_i|| <= 2 tau_i,  ||tau|| <= h,
        I + K0^-1/2 sym(F H_hat) K0^-1/2 >= 0  (sym(K0 + F H_hat) >= 0, congruent by K0^-1/2)

    is feasible, with n in the normal cone relaxed to the cell: G_J^T lambda, lambda >= 0, over the faces J the
    cell meets (a box or polytope), or mu (u_c - u0) + Q (half w), |w_i| <= mu (the hull of mu zeta), when the
    cell reaches the sphere of a ball U = {||u - u0|| <= R}. :class:`_CellProgram` solves it as min t with every
    constraint but the box relaxed by t (so it is always feasible; the residual scaled to unit size,
    :meth:`_CellProgram.scale`), written out for Clarabel once (its semidefinite cone for the LMI) and updated
    in place per cell; t > :data:`CELL_TOLERANCE` shows the cell empty, and a solve that does not end solved
    keeps the cell. (The per-axis segments matter: one ball of radius ||K0^-1/2 F|| h ||half|| for the whole
    bilinear remainder left a 20-state swing network's bound at 9.77 after 800 cells, against 5.03.)
The cell's bound
    :func:`~hfo_analysis.worstcase_measured.jump_bound`: the Lagrangian dual bound of max ||T u + z - x_tilde||
    with ||T u - T u_c|| at most max ||T Q (xi - xi_c)|| over the box and ||u|| <= ||u_c|| + ||half||.
The search
    Best-first: the cell with the largest bound is halved along the axis with the largest half-width, weighted
    by ||T q_i|| (how far the error moves) at even depths and unweighted at odd ones (the feasibility test's
    relaxation shrinks with the widths, the error's spread with the weighted widths), until the bound is at
    most a target or the cell budget (:func:`cell_budget`) is spent; the bound is the largest over the leaves.
    Floating point (the conic solves, the duals): an estimate of an upper bound, not certified.
"""

from __future__ import annotations

import heapq
import math
from typing import TYPE_CHECKING

import clarabel
import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from .problem import FOProblem
from .sets import Ball
from .variational import polytope_faces
from .worstcase_measured import MeasuredBound, jump_bound, jump_data

if TYPE_CHECKING:
    from .worstcase_measured import _Data

__all__ = ["CELLS", "CELL_TOLERANCE", "JumpBranchAndBound", "cell_budget"]

#: A cell is empty when its relaxed program needs t above this (the constraints are scaled to unit size).
CELL_TOLERANCE = 1e-6

#: Cells of the search with at most three inputs (about 1.3 ms each on this machine); a cell's program grows like
#: m^2, so with m > 3 inputs the budget is CELLS (3 / m)^2 (:func:`cell_budget`).
CELLS = 6000


#: A cell whose half-widths are all below RESOLUTION times the root's is not halved: the search ends there (a
#: search left to converge on one point halved it to widths of 1e-200, where rounding dropped the cell holding
#: the maximiser).
RESOLUTION = 1e-8


#: The root cell is U's bounding box in the frame widened by this (relative): a polytope's LP extents are
#: accurate to about 1e-9.
EXTENT_MARGIN = 1e-7


def cell_budget(m: int) -> int:
    """The search's cell budget with m inputs: :data:`CELLS`, times (3 / m)^2 above three inputs."""
    return max(int(CELLS * min(1.0, (3 / m) ** 2)), 1)


def _frame_extents(problem: FOProblem, Q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(lowest, highest) xi = Q^T u over U, axis by axis (U's support function along +-q_i), widened by
    :data:`EXTENT_MARGIN` (relative) against the LPs' tolerance."""
    U = problem.input_set
    lowest, highest = np.array([-U.support(-q) for q in Q.T]), np.array([U.support(q) for q in Q.T])
    margin = EXTENT_MARGIN * (1 + np.maximum(np.abs(lowest), np.abs(highest)))
    return lowest - margin, highest + margin


class _Layout:
    """Where each variable of the cell's program sits in Clarabel's x (module notes): t, zeta (m), Y = H_hat / h
    (p x m, row-major), V (p x m, row-major; column i relaxes zeta_i H_hat q_i / h to a segment), the bounds
    s+_i >= ||Y q_i + V_i|| and s-_i >= ||Y q_i - V_i||, tau_i >= (s+_i + s-_i) / 2, and U's multipliers: lambda
    (a box or polytope) or mu with w = mu zeta (a ball), both divided by the residual's scale."""

    def __init__(self, m: int, p: int, multipliers: int) -> None:
        sizes = {"t": 1, "zeta": m, "Y": p * m, "V": p * m, "plus": m, "minus": m, "tau": m, "extra": multipliers}
        self.slices, start = {}, 0
        for name, size in sizes.items():
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]

    @property
    def t(self) -> int:
        """The index of t."""
        return self.slices["t"].start


class _CellProgram:
    """The cell's feasibility program (module notes) in Clarabel's form min t s.t. A x + s = b, s in K, for cells
    in the frame Q of K0's eigenvectors: the constant rows are built once, the cell's entries are written per cell
    (:meth:`empty`)."""

    def __init__(self, data: _Data, h: float) -> None:
        problem = data.problem
        F = problem.H.T @ problem.objective.Qy
        m, p = F.shape
        eigenvalues, Q = data.k0_eigen
        root_inverse = data.root_inverse
        self.K0, self.Q, self.c, self.root_inverse = data.K0, Q, data.c, root_inverse
        self.scaled_F = h * root_inverse @ F  # h K0^-1/2 F
        self.coupling = float(np.linalg.norm(self.scaled_F, 2))  # ||K0^-1/2 F|| h
        self.roots = eigenvalues**0.5
        self.stiff = Q * self.roots  # K0^1/2 Q
        self.ball = problem.input_set if isinstance(problem.input_set, Ball) else None
        self.faces = polytope_faces(problem.input_set)
        multipliers = self.faces[0].shape[0] if self.faces is not None else 1 + m
        self.m, self.p = m, p
        self.x = x = _Layout(m, p, multipliers)
        self.rows: dict[str, slice] = {}
        blocks: list[NDArray[np.float64]] = []
        rhs: list[NDArray[np.float64]] = []
        cones: list = []

        def block(name: str, rows: int, cone) -> NDArray[np.float64]:
            start = sum(len(b) for b in rhs)
            self.rows[name] = slice(start, start + rows)
            blocks.append(np.zeros((rows, x.size)))
            rhs.append(np.zeros(rows))
            cones.append(cone)
            return blocks[-1]

        eye = np.eye(m)
        # nonnegative rows
        rows = block("t", 1, clarabel.NonnegativeConeT(1))
        rows[0, x.t] = -1.0
        rows = block("box", 2 * m, clarabel.NonnegativeConeT(2 * m))
        rows[:, x["zeta"]] = np.vstack([eye, -eye])
        rhs[-1][:] = 1.0
        rows = block("tau", m, clarabel.NonnegativeConeT(m))
        rows[:, x["plus"]], rows[:, x["minus"]], rows[:, x["tau"]] = eye, eye, -2 * eye
        if self.faces is not None:
            G, h_U = self.faces
            faces = G.shape[0]
            rows = block("multipliers", faces, clarabel.NonnegativeConeT(faces))
            rows[:, x["extra"]] = -np.eye(faces)
            rows = block("faces", faces, clarabel.NonnegativeConeT(faces))  # G Q (half zeta) - t (1 + |h|) <= slack
            rows[:, x.t] = -(1 + np.abs(h_U))
        else:
            rows = block("multipliers", 1 + 2 * m, clarabel.NonnegativeConeT(1 + 2 * m))  # mu >= |w_i|
            extra = np.zeros((1 + 2 * m, 1 + m))
            extra[:, 0] = -1.0
            extra[1:, 1:] = np.vstack([eye, -eye])
            rows[:, x["extra"]] = extra
        # second-order cones
        Y_of_column = [np.kron(np.eye(p), Q[:, i][None, :]) for i in range(m)]  # Y q_i as rows over vec(Y)
        for i in range(m):
            V_i = np.kron(np.eye(p), eye[i][None, :])  # V's column i
            for name, sign in (("plus", 1.0), ("minus", -1.0)):
                rows = block(f"{name}{i}", p + 1, clarabel.SecondOrderConeT(p + 1))
                rows[0, x[name].start + i] = -1.0
                rows[1:, x["Y"]], rows[1:, x["V"]] = -Y_of_column[i], -sign * V_i
        rows = block("norms", m + 1, clarabel.SecondOrderConeT(m + 1))  # ||tau|| <= 1 + t
        rows[0, x.t] = -1.0
        rhs[-1][0] = 1.0
        rows[1:, x["tau"]] = -eye
        rows = block("residual", m + 1, clarabel.SecondOrderConeT(m + 1))  # ||residual|| <= t
        rows[0, x.t] = -1.0
        if self.faces is None:
            rows = block("ball", m + 1, clarabel.SecondOrderConeT(m + 1))  # ||u - u0|| <= R (1 + t)
            rows[0, x.t] = -self.ball.radius
            rhs[-1][0] = self.ball.radius
        # the LMI (1 + t) I + h K0^-1/2 sym(F Y) K0^-1/2 >= 0, upper triangle by columns, off-diagonals times sqrt 2
        pairs = [(i, j) for j in range(m) for i in range(j + 1)]
        rows = block("lmi", len(pairs), clarabel.PSDTriangleConeT(m))
        for row, (i, j) in enumerate(pairs):
            weight = 1.0 if i == j else math.sqrt(2.0)
            both = np.outer(self.scaled_F[i], root_inverse[:, j]) + np.outer(self.scaled_F[j], root_inverse[:, i])
            rows[row, x["Y"]] = -weight * both.ravel() / 2
            if i == j:
                rows[row, x.t] = -1.0
                rhs[-1][row] = 1.0
        self.A, self.b, self.cones = np.vstack(blocks), np.concatenate(rhs), cones
        self.objective = np.zeros(x.size)
        self.objective[x.t] = 1.0
        self.P = sparse.csc_matrix((x.size, x.size))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        # one solver for every cell, its data overwritten in place (the structural zeros kept)
        settings.presolve_enable = settings.input_sparse_dropzeros = settings.chordal_decomposition_enable = False
        structure = self.A != 0
        residual = slice(self.rows["residual"].start + 1, self.rows["residual"].stop)
        for column in ("zeta", "Y", "V", "extra"):
            structure[residual, x[column]] = True
        structure[self.rows["faces" if self.faces is not None else "ball"], x["zeta"]] = True
        self.columns, self.row_indices = np.nonzero(structure.T)  # column-major: CSC order
        A = sparse.csc_matrix((self.A[self.row_indices, self.columns], (self.row_indices, self.columns)), self.A.shape)
        self.solver = clarabel.DefaultSolver(self.P, self.objective, A, self.b, self.cones, settings)
        self.t = math.nan

    def _centre(self, center: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(u_c, g = K0^-1/2 (K0 u_c + c)) of the cell centred at xi_c."""
        u_c = self.Q @ center
        return u_c, self.root_inverse @ (self.K0 @ u_c + self.c)

    def _scale(self, u_c: NDArray[np.float64], g: NDArray[np.float64], half: NDArray[np.float64]) -> float:
        """:meth:`scale` from the cell's (u_c, g) of :meth:`_centre`."""
        bilinear = self.coupling * (float(np.linalg.norm(u_c)) + float(np.linalg.norm(half)))
        return max(float(np.linalg.norm(g)) + bilinear + float(np.linalg.norm(self.roots * half)), 1e-300)

    def scale(self, center: NDArray[np.float64], half: NDArray[np.float64]) -> float:
        """The size the cell's residual is divided by: ||K0^-1/2 (K0 u_c + c)|| plus the largest sizes of its
        bilinear and linear terms over the cell (||K0^-1/2 F|| h (||u_c|| + r) and max ||K0^1/2 (u - u_c)||)."""
        return self._scale(*self._centre(center), half)

    def _fill(self, center: NDArray[np.float64], half: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """(A, b) of the cell xi_c +- half: the residual scaled to unit size (module notes)."""
        A, b, x, rows = self.A.copy(), self.b.copy(), self.x, self.rows
        u_c, g = self._centre(center)
        r = float(np.linalg.norm(half))
        scale = self._scale(u_c, g, half)
        residual = slice(rows["residual"].start + 1, rows["residual"].stop)
        b[residual] = g / scale
        A[residual, x["zeta"]] = -self.stiff * (half / scale)
        A[residual, x["Y"]] = -np.kron(self.scaled_F, u_c[None, :] / scale)
        A[residual, x["V"]] = -np.kron(self.scaled_F, half[None, :] / scale)
        move = self.Q * half  # u - u_c = move @ zeta
        if self.faces is not None:
            G, h_U = self.faces
            slack = h_U - G @ u_c
            meets = slack - np.abs(G @ self.Q) @ half <= 0  # the faces the cell meets
            A[rows["faces"], x["zeta"]] = G @ move
            b[rows["faces"]] = slack
            A[residual, x["extra"]] = -(self.root_inverse @ G.T) * meets
        else:
            offset = u_c - self.ball.center
            reaches = float(np.linalg.norm(offset)) + r >= self.ball.radius
            ball = slice(rows["ball"].start + 1, rows["ball"].stop)
            A[ball, x["zeta"]] = -move
            b[ball] = offset
            if reaches:  # mu (u - u0) = mu (u_c - u0) + Q (half w), w = mu zeta, both through K0^-1/2
                extra = np.column_stack([self.root_inverse @ offset, self.root_inverse @ move])
                A[residual, x["extra"]] = -extra
        return A, b

    def empty(self, center: NDArray[np.float64], half: NDArray[np.float64]) -> bool:
        """Whether the cell xi_c +- half holds no point of F_h (t > :data:`CELL_TOLERANCE` at the optimum); a
        solve that does not end solved keeps the cell. ``t`` keeps the optimum (nan without one)."""
        A, b = self._fill(center, half)
        self.solver.update(A=A[self.row_indices, self.columns], b=b)
        solution = self.solver.solve()
        solved = solution.status == clarabel.SolverStatus.Solved
        self.t = float(solution.x[0]) if solved else math.nan
        return solved and self.t > CELL_TOLERANCE


class JumpBranchAndBound:
    """The best-first branch-and-bound over cells of u (module notes), resumable: :meth:`run` splits cells until
    the bound is at most a target or a cell budget is spent; :attr:`value` is the bound.

    Raises
    ------
    SolverError
        If a < sigma_min(A) fails (no bound).
    """

    def __init__(self, problem: FOProblem, a: float, b: float, h: float) -> None:
        self.data = jump_data(problem, a, b)
        self.program = _CellProgram(self.data, h)
        self.Q = Q = self.program.Q
        self.TQ = self.data.T @ Q
        self.weights = (np.linalg.norm(self.TQ, axis=0), np.ones(Q.shape[1]))
        lowest, highest = _frame_extents(problem, Q)
        self.heap: list = []
        self.history: list[float] = []
        self.root_half = (highest - lowest) / 2
        self._push((lowest + highest) / 2, self.root_half, (0, math.inf, self.data.x_cap, {}))

    def _push(self, center: NDArray[np.float64], half: NDArray[np.float64], parent: tuple) -> None:
        """Evaluate one cell: dropped when empty, else queued with its bound. ``parent`` = (the cell's depth, the
        parent's bound, which covers the cell, its bound of ||x||, its dual multipliers)."""
        data = self.data
        depth, ceiling, x_bound, starts = parent
        if self.program.empty(center, half):
            self.history.append(self.value if self.heap else 0.0)
            return
        u_c = self.Q @ center
        spread = min(
            float(np.linalg.norm(self.TQ, axis=0) @ half), float(np.linalg.norm(self.TQ, 2) * np.linalg.norm(half))
        )
        u_top = min(float(np.linalg.norm(u_c)) + float(np.linalg.norm(half)), data.u_max)
        solved: dict = {}
        bound, x, x_top = jump_bound(data, data.T @ u_c, spread, u_top, x_bound, (starts, solved))
        bound = min(bound, ceiling)
        entry = (-bound, len(self.history), center, half, depth, u_c, x, min(x_top, x_bound), {**starts, **solved})
        heapq.heappush(self.heap, entry)
        self.history.append(self.value)

    @property
    def cells(self) -> int:
        """Cells evaluated so far."""
        return len(self.history)

    @property
    def value(self) -> float:
        """The bound: the largest over the leaves (0 when every cell is empty)."""
        return -self.heap[0][0] if self.heap else 0.0

    def run(self, target: float = 0.0, budget: int | None = None) -> MeasuredBound:
        """Halve the cell with the largest bound (module notes) until the bound is at most ``target`` or
        ``budget`` cells are spent in all (default :func:`cell_budget`)."""
        budget = cell_budget(self.Q.shape[1]) if budget is None else budget
        while self.heap and self.cells < budget and self.value > target:
            if np.all(self.heap[0][3] <= RESOLUTION * self.root_half):
                break  # the top cell is resolved: halving it further would only blur it in floating point
            bound, _, center, half, depth, _, _, x_bound, starts = heapq.heappop(self.heap)
            axis = int(np.argmax(half * self.weights[depth % 2]))
            for sign in (-1.0, 1.0):
                child_half = half.copy()
                child_half[axis] /= 2
                child_center = center.copy()
                child_center[axis] += sign * child_half[axis]
                self._push(child_center, child_half, (depth + 1, -bound, x_bound, starts))
        if not self.heap:
            u = self.data.problem.optimum.u
            return MeasuredBound(0.0, self.cells, u, self.data.T @ u)
        top = self.heap[0]
        return MeasuredBound(self.value, self.cells, top[5], top[6])
