"""The PPE matrix: symmetric, positive diagonal, diagonally dominant, and exact for a quadratic."""
import numpy as np
import pytest

from pmps.core.lattice import ideal_lattice_constants
from pmps.core.neighbours import neighbour_list
from pmps.physics.number_density import number_density
from pmps.physics.pressure.matrix import KOSHIZUKA_OKA, ppe_matrix
from pmps.core.vector import space

FLUID, WALL, DUMMY = 0, 1, 2


def lattice_box(nx, ny, l0=0.01, jitter=0.0, seed=0):
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pos = np.stack([(i.ravel() + 0.5) * l0, (j.ravel() + 0.5) * l0], axis=1)
    if jitter:
        pos += np.random.default_rng(seed).uniform(-jitter, jitter, pos.shape) * l0
    return pos


def dense(rp, cols, vals, m):
    A = np.zeros((m, m))
    for r in range(m):
        A[r, cols[rp[r]:rp[r + 1]]] = vals[rp[r]:rp[r + 1]]
    return A


def assemble(pos, dirichlet, re_over_l0=3.1, l0=0.01, density=None, shift=0.0, pc_radius=0.0,
             with_pc=False):
    n = len(pos)
    kind = np.zeros(n, np.int8)
    density = np.full(n, 1000.0) if density is None else density
    centres = np.arange(n, dtype=np.int64)
    re = re_over_l0 * l0
    indptr, indices, short_end = neighbour_list(pos, np.ones(n, np.bool_), centres,
                                                  re + 0.6 * l0, 2.1 * l0)
    unknown = np.full(n, -1, np.int64)
    free = ~dirichlet
    unknown[free] = np.arange(free.sum())
    row_of_centre = unknown.copy()
    (rp, cols, vals, _, off, _), (rp_pc, cols_pc, vals_pc, _, off_pc, _) = ppe_matrix(
        pos, kind, density, unknown, centres, indptr[:-1], short_end, indptr[1:], indices, re,
        shift, row_of_centre, pc_radius * l0, 0, int(free.sum()), np.empty(0, np.int32), space(2),
        KOSHIZUKA_OKA, 0.0)
    assert len(off) == len(off_pc) == 0 and cols.dtype == np.int32  # one rank: all diagonal block
    m = int(free.sum())
    A = dense(rp, cols, vals, m)
    if with_pc:
        return A, dense(rp_pc, cols_pc, vals_pc, m), (rp, cols, vals), (rp_pc, cols_pc, vals_pc)
    return A, (rp, cols, vals), unknown


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_matrix_symmetric_positive_dominant(jitter):
    pos = lattice_box(14, 12, jitter=jitter, seed=3)
    dirichlet = pos[:, 1] > 0.1  # top rows are a free surface
    A, (rp, cols, vals), _ = assemble(pos, dirichlet, density=np.linspace(900, 1100, len(pos)))
    assert np.allclose(A, A.T, rtol=0, atol=1e-14 * np.abs(A).max())
    d = np.diag(A)
    assert (d > 0).all()
    off = np.abs(A).sum(axis=1) - d
    assert (d >= off * (1 - 1e-12)).all()
    # rows touching the surface are strictly dominant
    touching = d > off * (1 + 1e-9)
    assert touching.sum() > 0
    assert (np.diff(rp) > 1).all()
    for r in range(len(rp) - 1):  # columns sorted
        assert (np.diff(cols[rp[r]:rp[r + 1]]) > 0).all()
    assert np.all(np.linalg.eigvalsh(A) > 0)


def test_manufactured_quadratic_solution_petsc():
    """On a full lattice the MPS Laplacian with lambda0 is exact for quadratics, so solving the
    PPE with the exact boundary values must return p = x^2 + 2 y^2 at every unknown."""
    from pmps.parallel.petsc import PETSc, init
    init([])
    l0, re_l = 0.01, 3.1
    pos = lattice_box(30, 30, l0)
    pos -= pos.mean(axis=0)
    edge = 0.15 - 4 * l0
    dirichlet = (np.abs(pos) > edge).any(axis=1)
    rho = 1000.0
    A, (rp, cols, vals), unknown = assemble(pos, dirichlet, re_l, l0)
    exact = pos[:, 0] ** 2 + 2 * pos[:, 1] ** 2
    lap = 2.0 + 4.0
    n0, lam = ideal_lattice_constants(re_l, l0)
    scale = lam * n0 / 4.0
    # rhs: -scale * lap(p)/rho plus the known Dirichlet neighbours' contributions
    free = np.flatnonzero(~dirichlet)
    rhs = np.full(len(free), -scale * lap / rho)
    for r, i in enumerate(free):
        d = np.hypot(*(pos - pos[i]).T)
        nb = dirichlet & (d < re_l * l0) & (d > 0)
        rhs[r] += np.sum((re_l * l0 / d[nb] - 1) * (2 / (2 * rho)) * exact[nb])
    from mpi4py import MPI
    from pmps.physics.pressure.solve import PressureSolver
    opts = PETSc.Options()
    opts["ksp_rtol"] = 1e-13
    try:
        s = PressureSolver(MPI.COMM_SELF)
        p = s.solve((rp, cols, vals), None, rhs, np.zeros(len(free)), len(free))
        # the same with a multigrid built on the nearest-ring matrix
        _, _, _, pc = assemble(pos, dirichlet, re_l, l0, pc_radius=1.5, with_pc=True)
        opts["mg_pc_type"] = "hypre"
        opts["mg_ksp_rtol"] = 1e-13
        mg = PressureSolver(MPI.COMM_SELF, options_prefix="mg_")
        p_pc = mg.solve((rp, cols, vals), pc, rhs, np.zeros(len(free)), len(free))
        assert mg.describe() == "cg+hypre (on the nearest ring)"
    finally:
        for k in ("ksp_rtol", "mg_pc_type", "mg_ksp_rtol"):
            del opts[k]
    assert np.max(np.abs(p - exact[free])) < 1e-8 * exact.max()
    assert np.max(np.abs(p_pc - exact[free])) < 1e-8 * exact.max()


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_preconditioning_matrix_sparser_spd_same_row_sums(jitter):
    """P keeps A's couplings closer than the radius and lumps the others onto its diagonal:
    symmetric, positive definite, the row sums (the coupling to the free surface) of A."""
    l0 = 0.01
    pos = lattice_box(14, 12, l0, jitter=jitter, seed=5)
    dirichlet = pos[:, 1] > 0.1
    A, P, _, (rp_pc, _, _) = assemble(pos, dirichlet, 3.1, l0, density=np.linspace(900, 1100, len(pos)),
                                      pc_radius=1.5, with_pc=True)
    assert np.allclose(P, P.T, rtol=0, atol=1e-14 * np.abs(P).max())
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.allclose(P.sum(axis=1), A.sum(axis=1), rtol=1e-12, atol=1e-12 * np.abs(A).max())
    free = np.flatnonzero(~dirichlet)
    d = np.hypot(*(pos[free][:, None, :] - pos[free][None, :, :]).transpose(2, 0, 1))
    off = ~np.eye(len(free), dtype=bool)
    near = off & (d < 1.5 * l0)
    assert np.array_equal(P[near], A[near])          # near couplings kept as they are
    assert not P[off & ~near].any()                  # the others dropped
    assert np.count_nonzero(A[off & ~near]) > 2 * np.count_nonzero(P[near])  # much sparser
    # spectrally close to A: A - P is the (positive semi-definite) Laplacian of the dropped
    # couplings, so the spectrum of P^-1 A starts at 1; it stays within a few units (measured
    # 2.5 on the lattice, 3.6 jittered, where A's own condition number is ~100)
    ev = np.linalg.eigvals(np.linalg.solve(P, A)).real
    assert ev.min() > 1 - 1e-9 and ev.max() < 4.5


def test_ideal_lattice_constants():
    n0, lam = ideal_lattice_constants(2.1)
    # 4 neighbours at 1 (w = 1.1), 4 at sqrt 2 (w = 2.1/sqrt2 - 1), 4 at 2 (w = 0.05)
    assert n0 == pytest.approx(4 * 1.1 + 4 * (2.1 / np.sqrt(2) - 1) + 4 * 0.05, rel=1e-12)
    lam_expected = (4 * 1.1 + 4 * 2 * (2.1 / np.sqrt(2) - 1) + 16 * 0.05) / n0
    assert lam == pytest.approx(lam_expected, rel=1e-12)


def test_neighbour_list_short_part_first_and_complete():
    """Each row: the neighbours within the short radius first, then the rest; same set as a
    brute-force search."""
    rng = np.random.default_rng(7)
    pos = rng.uniform(0, 0.3, (800, 2))
    long_r, short_r = 0.037, 0.027
    c = np.arange(0, 800, 3, dtype=np.int64)
    ip, ix, se = neighbour_list(pos, np.ones(800, np.bool_), c, long_r, short_r)
    for k, i in enumerate(c):
        d = np.hypot(*(pos - pos[i]).T)
        row = ix[ip[k]:ip[k + 1]]
        assert set(row) == set(np.flatnonzero((d < long_r) & (d > 0)))
        assert set(ix[ip[k]:se[k]]) == set(np.flatnonzero((d < short_r) & (d > 0)))


def test_neighbour_list_rows_wider_than_the_capacity():
    """A row that may not fit the slots of a row makes the sweep run again wider: the list is the
    same whatever capacity it starts from."""
    rng = np.random.default_rng(8)
    pos = rng.uniform(0, 0.3, (800, 2))
    c = np.arange(800, dtype=np.int64)
    wide = neighbour_list(pos, np.ones(800, np.bool_), c, 0.037, 0.027, 256)
    narrow = neighbour_list(pos, np.ones(800, np.bool_), c, 0.037, 0.027, 4)
    assert all(np.array_equal(a, b) for a, b in zip(wide, narrow))


def test_number_density_count_and_divergence_against_direct_sums():
    """On scattered particles (a coincident pair among them: w(0) = 0, no NaN) the fused kernel
    gives n_i = sum w, the count within re and div u = d/n0 sum (u_ij . r_ij) w / r^2."""
    rng = np.random.default_rng(9)
    pos = rng.uniform(0, 0.2, (400, 2))
    pos[1] = pos[0]
    vel = rng.normal(size=(400, 2))
    re = 0.021
    c = np.arange(400, dtype=np.int64)
    ip, ix, se = neighbour_list(pos, np.ones(400, np.bool_), c, re + 0.005, re + 0.005)
    n = np.zeros(400)
    div = np.zeros(400)
    count = number_density(pos, c, ip[:-1], se, ix, re, n, space(2), vel, re, 2 / 6.5, div)
    for i in range(400):
        d = pos - pos[i]
        r = np.hypot(*d.T)
        near = (r < re) & (np.arange(400) != i)
        w = np.where(r[near] > 0, re / np.where(r[near] > 0, r[near], 1) - 1, 0.0)
        assert n[i] == pytest.approx(w.sum(), rel=1e-12, abs=1e-12)
        assert count[i] == near.sum()
        r2 = np.where(r[near] > 0, r[near] ** 2, 1.0)
        dv = ((vel[near] - vel[i]) * d[near]).sum(axis=1) * w / r2
        assert div[i] == pytest.approx(2 / 6.5 * dv.sum(), rel=1e-10, abs=1e-10)
    assert np.isfinite(div).all() and np.isfinite(n).all()


def test_tuned_settings_follow_the_preconditioner_in_use():
    """-pc_type hypre gets pmps's BoomerAMG settings, as the choice by size does; an option the
    user gives wins, and another hypre type (Euclid) gets none of them."""
    from mpi4py import MPI
    from pmps.parallel.petsc import PETSc, init
    init([])
    from pmps.physics.pressure.solve import HYPRE_DEFAULTS, PressureSolver
    opts = PETSc.Options()
    try:
        opts["t1_pc_type"] = "hypre"
        opts["t1_pc_hypre_boomeramg_coarsen_type"] = "PMIS"
        PressureSolver(MPI.COMM_SELF, options_prefix="t1_")._new_ksp(100)
        assert (opts.getString("t1_pc_hypre_boomeramg_relax_type_down")
                == HYPRE_DEFAULTS["pc_hypre_boomeramg_relax_type_down"])
        assert opts.getString("t1_pc_hypre_boomeramg_coarsen_type") == "PMIS"
        opts["t2_pc_type"] = "hypre"
        opts["t2_pc_hypre_type"] = "euclid"
        PressureSolver(MPI.COMM_SELF, options_prefix="t2_")._new_ksp(100)
        assert not opts.hasName("t2_pc_hypre_boomeramg_relax_type_down")
    finally:
        for name in opts.getAll():
            if name.startswith(("t1_", "t2_")):
                del opts[name]


@pytest.mark.parametrize("pc, released", [("hypre", True), ("gamg", False)])
def test_large_solves_let_go_of_boomeramg_and_the_operators(monkeypatch, pc, released):
    """From RELEASE_FROM_ROWS rows on a rank, a BoomerAMG solve leaves the KSP without its
    operators (KSPReset: their memory and the hierarchy's are free until the next step), and the
    next solve gives the same pressure; GAMG keeps them (it refuses a new row count after a
    reset). The 1D Laplacian of 400 rows, the threshold lowered to 100."""
    from pmps.parallel.petsc import PETSc, init
    init([])
    from mpi4py import MPI
    import pmps.physics.pressure.solve as solve
    n = 400
    i = np.arange(n)
    pairs = [(i, i, 2.0 * np.ones(n)), (i[1:], i[:-1], -np.ones(n - 1)), (i[:-1], i[1:], -np.ones(n - 1))]
    rows = np.concatenate([r for r, _, _ in pairs])
    order = np.lexsort((np.concatenate([c for _, c, _ in pairs]), rows))
    cols = np.concatenate([c for _, c, _ in pairs])[order].astype(np.int32)
    vals = np.concatenate([v for _, _, v in pairs])[order]
    rp = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(np.int32)
    exact = 0.5 * (i + 1) * (n - i)                      # -p'' = 1, p = 0 outside the ends
    monkeypatch.setattr(solve, "RELEASE_FROM_ROWS", 100)
    opts = PETSc.Options()
    opts["rel_pc_type"] = pc
    opts["rel_ksp_rtol"] = 1e-12
    try:
        s = solve.PressureSolver(MPI.COMM_SELF, options_prefix="rel_")
        first = s.solve((rp, cols, vals), None, np.ones(n), np.zeros(n), n)
        held = s.ksp.getOperators()[0].getSize()
        again = s.solve((rp, cols, vals), None, np.ones(n), np.zeros(n), n)
        assert s.describe() == f"cg+{pc}"
    finally:
        for k in ("rel_pc_type", "rel_ksp_rtol"):
            del opts[k]
    assert held == ((-1, -1) if released else (n, n))
    assert np.max(np.abs(first - exact)) < 1e-8 * exact.max()
    assert np.array_equal(first, again)


def test_eisenstat_solves_rows_that_repeat_their_columns():
    """Pairs of particles that see only each other give runs of rows with the same columns
    (inodes, in PETSc's terms). PETSc 3.18's Eisenstat preconditioner with omega != 1, pmps's
    choice for small systems on one rank, crashed (SEGV) on such a matrix; the solver's matrices
    are built without inodes. The solve runs in a child process: a crash fails this test
    instead of ending the suite."""
    import subprocess
    import sys
    from conftest import ROOT, pmps_env
    code = """
import numpy as np
from mpi4py import MPI
from pmps.parallel.petsc import init
init([])
from pmps.physics.pressure.solve import PressureSolver
pairs = 3
block = np.array([[2.0, -0.4], [-0.4, 2.0]])
rp = np.arange(0, 4 * pairs + 1, 2)
cols = np.repeat(np.arange(2 * pairs).reshape(pairs, 2), 2, axis=0).ravel()
vals = np.tile(block.ravel(), pairs)
rhs = np.arange(1.0, 2 * pairs + 1)
s = PressureSolver(MPI.COMM_SELF)
assert s.pc_type(2 * pairs) == "eisenstat", s.pc_type(2 * pairs)
p = s.solve((rp, cols, vals), None, rhs, np.zeros(2 * pairs), 2 * pairs)
exact = np.linalg.solve(np.kron(np.eye(pairs), block), rhs)
print("error", np.abs(p - exact).max())
"""
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=pmps_env(),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert float(r.stdout.split()[-1]) < 1e-6
