"""The PPE's Laplacians (`method.laplacian`). LSMPS's least-squares rows (Tamai & Koshizuka
2014) are exact for a quadratic pressure on a jittered lattice, in 2D and 3D, in the interior and
next to the edge of the fluid, where K&O's rows are not; a free-surface neighbour adds to the
diagonal only; wall rows and rows that cannot be fitted keep K&O's; and the GMRES solve on them
returns a quadratic exactly."""
import numpy as np
import pytest

from pmps.core.lattice import ideal_lattice_constants
from pmps.core.neighbours import neighbour_list
from pmps.core.vector import space
from pmps.physics.pressure.matrix import HIGHER_ORDER, KOSHIZUKA_OKA, LEAST_SQUARES, ppe_matrix

FLUID, WALL, DUMMY = 0, 1, 2
L0 = 0.01
RHO = 1000.0


def jittered_block(sides, jitter, seed=0):
    """Lattice sites (i + 1/2) l0 of a block of sides[a] sites per axis, moved by up to
    jitter l0 along each axis."""
    axes = np.meshgrid(*[np.arange(s) for s in sides], indexing="ij")
    pos = np.stack([(a.ravel() + 0.5) * L0 for a in axes], axis=1)
    return pos + np.random.default_rng(seed).uniform(-jitter, jitter, pos.shape) * L0


def quadratic(pos):
    """p = x^2 + 2 y^2 (+ 3 z^2) - x y + 50 x: its Laplacian is 6 (12 in 3D)."""
    x, y = pos[:, 0], pos[:, 1]
    p = x * x + 2 * y * y - x * y + 50 * x
    if pos.shape[1] == 3:
        p = p + 3 * pos[:, 2] ** 2
    return p, 6.0 if pos.shape[1] == 2 else 12.0


def matrices(pos, kind, unknown_mask, re_over_l0):
    """Dense A of the least-squares Laplacian, A of K&O's, and lambda0 n0/(2d)."""
    n, dim = pos.shape
    re = re_over_l0 * L0
    centres = np.arange(n, dtype=np.int64)
    indptr, indices, short_end = neighbour_list(pos, np.ones(n, np.bool_), centres, re + 0.3 * L0,
                                                1.5 * L0)
    unknown = np.full(n, -1, np.int64)
    unknown[unknown_mask] = np.arange(unknown_mask.sum())
    density = np.full(n, RHO)
    n0, lam = ideal_lattice_constants(re_over_l0, L0, dim)
    row_scale = lam * n0 / (2 * dim)
    m = int(unknown_mask.sum())
    common = (pos, kind, density, unknown, centres, indptr[:-1], short_end, indptr[1:], indices,
              re, 0.0, unknown.copy())
    ls, pc = ppe_matrix(*common, 2 * re, 0, m, np.empty(0, np.int32), space(dim), LEAST_SQUARES,
                        row_scale)
    ko, _ = ppe_matrix(*common, 0.0, 0, m, np.empty(0, np.int32), space(dim), KOSHIZUKA_OKA, 0.0)
    assert np.array_equal(pc[2], ko[2]) and np.array_equal(pc[1], ko[1])  # P: K&O's rows
    return dense(ls, m), dense(ko, m), row_scale


def dense(csr, m):
    rp, cols, vals = csr[0], csr[1], csr[2]
    A = np.zeros((m, m))
    for r in range(m):
        A[r, cols[rp[r]:rp[r + 1]]] = vals[rp[r]:rp[r + 1]]
    return A


@pytest.mark.parametrize("dim, sides, re_over_l0", [(2, (16, 16), 3.1), (3, (9, 9, 9), 2.1)])
def test_least_squares_rows_are_exact_for_a_quadratic_on_a_jittered_lattice(dim, sides,
                                                                             re_over_l0):
    """Every particle an unknown: A p = -lambda0 n0/(2d) lap(p)/rho at every interior row, and
    at the rows within re of the block's faces (one-sided neighbourhoods) that the fit keeps
    (measured: 97 % in 2D); the others there are K&O's rows, whose couplings are all positive.
    K&O's rows, exact on the ideal lattice, are not at a jitter of 0.2 l0: there the linear
    part of this field (50 x) leaks into their Laplacian, whose interior rows are off by 51
    times the Laplacian in the median (41 in 3D)."""
    pos = jittered_block(sides, 0.2, seed=dim)
    n = len(pos)
    kind = np.zeros(n, np.int8)
    A, A_ko, row_scale = matrices(pos, kind, np.ones(n, bool), re_over_l0)
    p, lap = quadratic(pos)
    expected = -row_scale * lap / RHO
    err = np.abs(A @ p / expected - 1)
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    depth = np.minimum(pos - lo, hi - pos).min(axis=1)        # distance to the block's faces
    interior = depth > re_over_l0 * L0
    edge = (depth > 0.8 * L0) & ~interior                     # one-sided, not the outer layer
    assert interior.sum() > 0.1 * n and edge.sum() > 0.1 * n
    assert err[interior].max() < 1e-9, err[interior].max()
    fitted = err < 1e-9
    assert fitted[edge].mean() > 0.9, fitted[edge].mean()
    kept = edge & ~fitted
    assert np.allclose(A[kept], A_ko[kept], rtol=0, atol=1e-14 * np.abs(A_ko).max())
    ko_err = np.abs(A_ko @ p / expected - 1)
    assert ko_err[interior].max() > 0.1, ko_err[interior].max()   # the control: K&O is not exact


def test_a_free_surface_neighbour_adds_to_the_diagonal_only():
    """The rows of the unknowns with the top layers held at p = 0 are the all-unknown rows
    without the surface's columns: the fit is the same, the surface's p_j = 0 drops out. Every
    off-diagonal entry is negative or zero and every row strictly dominant where it touches
    the surface: an M-matrix, as K&O's."""
    pos = jittered_block((14, 12), 0.2, seed=4)
    n = len(pos)
    kind = np.zeros(n, np.int8)
    free = pos[:, 1] < 0.1
    A_all, _, _ = matrices(pos, kind, np.ones(n, bool), 3.1)
    A, _, _ = matrices(pos, kind, free, 3.1)
    idx = np.flatnonzero(free)
    assert np.allclose(A, A_all[np.ix_(idx, idx)], rtol=0, atol=1e-14 * np.abs(A_all).max())
    assert not np.allclose(A, A.T, atol=1e-6 * np.abs(A).max())   # the fit's rows: not symmetric
    off = A - np.diag(np.diag(A))
    assert off.max() <= 0.0
    margin = np.diag(A) + off.sum(axis=1)                         # the couplings to the surface
    assert margin.min() > -1e-12 * np.abs(A).max()
    assert (margin > 1e-6 * np.abs(A).max()).sum() > 0


def test_wall_rows_and_unfitted_rows_keep_koshizuka_okas():
    """A wall particle's row (a one-sided neighbourhood: the fit gives negative couplings and a
    negative row sum there) and the row of a particle whose neighbours lie on a line (no quadratic across it)
    are K&O's rows; the fluid's interior rows are not."""
    pos = jittered_block((14, 12), 0.1, seed=6)
    n = len(pos)
    kind = np.where(pos[:, 1] < L0, WALL, FLUID).astype(np.int8)      # the bottom row: a wall
    A, A_ko, _ = matrices(pos, kind, np.ones(n, bool), 3.1)
    wall = np.flatnonzero(kind == WALL)
    assert np.allclose(A[wall], A_ko[wall], rtol=0, atol=1e-14 * np.abs(A_ko).max())
    inside = np.flatnonzero((pos[:, 1] > 5 * L0) & (pos[:, 1] < 7 * L0)
                            & (pos[:, 0] > 5 * L0) & (pos[:, 0] < 9 * L0))
    assert not np.allclose(A[inside], A_ko[inside], atol=1e-3 * np.abs(A_ko).max())
    line = np.stack([np.arange(9) * L0, np.zeros(9)], axis=1)       # a thin jet
    A, A_ko, _ = matrices(line, np.zeros(9, np.int8), np.ones(9, bool), 3.1)
    assert np.allclose(A, A_ko, rtol=0, atol=1e-14 * np.abs(A_ko).max())


def test_gmres_on_the_least_squares_rows_returns_a_quadratic():
    """A jittered square with p fixed to the quadratic outside (Dirichlet), the right-hand side
    -lambda0 n0/(2d) lap(p)/rho: PressureSolver with symmetric=False (GMRES, preconditioned on
    K&O's symmetric rows: block Jacobi with incomplete Cholesky by default, or BoomerAMG)
    returns the quadratic at every unknown; K&O's rows solved by CG do not."""
    from mpi4py import MPI
    from pmps.parallel.petsc import PETSc, init
    from pmps.physics.pressure.solve import PressureSolver
    init([])
    pos = jittered_block((30, 30), 0.2, seed=8)
    pos -= pos.mean(axis=0)
    n = len(pos)
    kind = np.zeros(n, np.int8)
    dirichlet = (np.abs(pos) > 0.15 - 4 * L0).any(axis=1)
    free = np.flatnonzero(~dirichlet)
    A_all, A_ko_all, row_scale = matrices(pos, kind, np.ones(n, bool), 3.1)
    p, lap = quadratic(pos)
    # the Dirichlet neighbours' couplings move to the right-hand side (-A_ij p_j)
    rhs = np.full(free.size, -row_scale * lap / RHO) - A_all[np.ix_(free, np.flatnonzero(dirichlet))] @ p[dirichlet]
    rhs_ko = (np.full(free.size, -row_scale * lap / RHO)
              - A_ko_all[np.ix_(free, np.flatnonzero(dirichlet))] @ p[dirichlet])
    A = A_all[np.ix_(free, free)]
    P = A_ko_all[np.ix_(free, free)]

    def csr(M):
        rows, cols = np.nonzero(M)
        rp = np.searchsorted(rows, np.arange(len(M) + 1)).astype(np.int64)
        return rp, cols.astype(np.int64), M[rows, cols]

    opts = PETSc.Options()
    opts["ls_ksp_rtol"] = 1e-13
    opts["lsmg_ksp_rtol"] = 1e-13
    opts["lsmg_pc_type"] = "hypre"
    opts["ko_ksp_rtol"] = 1e-13
    try:
        ls = PressureSolver(MPI.COMM_SELF, options_prefix="ls_", symmetric=False)
        x = ls.solve(csr(A), csr(P), rhs, np.zeros(free.size), free.size)
        assert ls.describe() == "gmres+bjacobi (on the MPS matrix)"
        mg = PressureSolver(MPI.COMM_SELF, options_prefix="lsmg_", symmetric=False)
        x_mg = mg.solve(csr(A), csr(P), rhs, np.zeros(free.size), free.size)
        assert mg.describe() == "gmres+hypre (on the MPS matrix)"
        ko = PressureSolver(MPI.COMM_SELF, options_prefix="ko_")
        x_ko = ko.solve(csr(P), None, rhs_ko, np.zeros(free.size), free.size)
    finally:
        for k in ("ls_ksp_rtol", "lsmg_ksp_rtol", "lsmg_pc_type", "ko_ksp_rtol"):
            del opts[k]
    scale = np.abs(p).max()
    assert np.abs(x - p[free]).max() < 1e-8 * scale
    assert np.abs(x_mg - p[free]).max() < 1e-8 * scale
    assert np.abs(x_ko - p[free]).max() > 1e-3 * scale     # the control


def test_higher_order_rows_are_symmetric_and_exact_on_the_ideal_lattice():
    """Khayyer & Gotoh's kernel re/r^3 with the scale 2/S of the `higher_order` model: on the
    ideal square lattice its interior rows give a quadratic's Laplacian exactly, as K&O's do
    (Khayyer & Gotoh's scale 1/n0 gives lap x^2 = 1.24 there), and the matrix is symmetric with
    positive couplings; jittered by 0.2 l0 it is exact no more."""
    from types import SimpleNamespace
    from pmps.physics.pressure.laplacian.higher_order import HigherOrderLaplacian
    n0, lam = ideal_lattice_constants(3.1, L0, 2)
    sim = SimpleNamespace(re_lap=3.1 * L0, l0=L0, dim=2, lambda0=lam, n0_lap=n0)
    scale = HigherOrderLaplacian(sim).scale
    row_scale = lam * n0 / 4
    for jitter, exact in ((0.0, True), (0.2, False)):
        pos = jittered_block((16, 16), jitter, seed=3)
        n = len(pos)
        centres = np.arange(n, dtype=np.int64)
        indptr, indices, short_end = neighbour_list(pos, np.ones(n, np.bool_), centres,
                                                    3.4 * L0, 1.5 * L0)
        unknown = np.arange(n, dtype=np.int64)
        a, _ = ppe_matrix(pos, np.zeros(n, np.int8), np.full(n, RHO), unknown, centres,
                          indptr[:-1], short_end, indptr[1:], indices, 3.1 * L0, 0.0,
                          unknown.copy(), 0.0, 0, n, np.empty(0, np.int32), space(2),
                          HIGHER_ORDER, scale)
        A = dense(a, n)
        assert np.allclose(A, A.T, rtol=0, atol=1e-14 * np.abs(A).max())
        assert (A - np.diag(np.diag(A))).max() <= 0.0
        p, lap = quadratic(pos)
        depth = np.minimum(pos - pos.min(axis=0), pos.max(axis=0) - pos).min(axis=1)
        err = np.abs(A @ p / (-row_scale * lap / RHO) - 1)[depth > 3.1 * L0]
        assert (err.max() < 1e-9) if exact else (err.max() > 0.05), (jitter, err.max())
