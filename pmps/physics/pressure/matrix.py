"""The PPE's matrix rows in the CSR layout PETSc's AIJ matrices store (diagonal and off-diagonal
blocks), written straight from the neighbour list."""
import numpy as np
from numba import njit

from pmps.core.kernel import separation, weight
from pmps.core.particles import DUMMY, FLUID
from pmps.physics.pressure.least_squares_fit import fit_coupling, fit_row, squares

# ppe_matrix's `laplacian`: the form of A's rows (pmps.physics.pressure.laplacian's models)
KOSHIZUKA_OKA, LEAST_SQUARES, HIGHER_ORDER = 0, 1, 2


@njit(cache=True, inline="always")
def _sort_row(cols, vals, first, end):
    """Insertion sort of cols[first:end] (with vals): O(n) on the nearly sorted rows that cell
    ordering of the particles gives; rows are short (~30 entries)."""
    for a in range(first + 1, end):
        c = cols[a]
        v = vals[a]
        b = a - 1
        while b >= first and cols[b] > c:
            cols[b + 1] = cols[b]
            vals[b + 1] = vals[b]
            b -= 1
        cols[b + 1] = c
        vals[b + 1] = v


@njit(cache=True, inline="always")
def _push(cols, vals, f, d, ci, cj, v):
    """Append column cj with value v at cols[f] of a row being gathered, the diagonal's slot
    (column ci) opened first where the ascending columns pass it. Returns the new fill and the
    diagonal's slot (-1 while not opened)."""
    if d < 0 and cj > ci:
        d = f
        cols[f] = ci
        f += 1
    cols[f] = cj
    vals[f] = v
    return f + 1, d


@njit(cache=True)
def ppe_matrix(pos, kind, density, unknown, centres, start, short_end, end, indices, re,
               diagonal_shift, row_of_centre, pc_radius, first_row, end_row, index_like, dim,
               laplacian=KOSHIZUKA_OKA, laplacian_scale=0.0):
    """CSR rows of the symmetric PPE matrix A for the centres that are unknowns, and of its
    preconditioning matrix P, in the layout PETSc's AIJ matrices store.

    The equation is the MPS Laplacian of p/rho multiplied by -lambda0 n0/(2d):
        sum_j a_ij (p_i - p_j) + shift p_i = rhs_i,   a_ij = w_ij 2/(rho_i + rho_j),
    over fluid and wall neighbours j (dummies carry no pressure). A free-surface neighbour has
    p_j = 0: it adds to the diagonal only, its column is absent, so A stays symmetric and strictly
    diagonally dominant in every row touching the surface. `shift` is the compressibility term.
    unknown[j]: global row number of particle j, or -1 (surface, dummy, not an unknown).
    row_of_centre[k]: local row of centre k or -1. Columns are sorted in every row.

    P keeps the couplings of A closer than pc_radius (the nearest ring of the lattice for
    1.5 l0) and adds the others to its diagonal, so that its row sums are those of A: a sparser
    SPD matrix with A's boundary conditions, spectrally close to A, on which a multigrid or an
    incomplete factorisation is several times cheaper to build and apply (CG still solves A).
    pc_radius <= 0: no P (its arrays are empty).

    This rank's rows are the global rows [first_row, end_row). Each matrix comes split as MPIAIJ keeps it, so PETSc takes the arrays as they are:
    (indptr, columns - first_row, values) of the columns in that range (the "diagonal block";
    on one rank the whole matrix), then (indptr, global columns, values) of the others. Index
    arrays have the dtype of index_like (PETSc's integer). Returns (A's six arrays, P's six).

    laplacian: the form of A's rows (pmps.physics.pressure.laplacian), scaled as the MPS
    Laplacian's by -lambda0 n0/(2d), so that the right-hand side is the same:
    - LEAST_SQUARES: the fluid rows are LSMPS's least-squares Laplacian (least_squares_fit),
      a_ij = laplacian_scale c_ij 2/(rho_i + rho_j), laplacian_scale = lambda0 n0/(2d); P stays
      K&O's (with pc_radius past re, all of K&O's rows). A row keeps K&O's form where the fit is
      undetermined or one of its couplings c_ij is negative, and so do the walls' rows: A is
      then an M-matrix as K&O's is, but not symmetric.
    - HIGHER_ORDER (2D): Khayyer & Gotoh's (2010) kernel, a_ij = laplacian_scale (re/r^3)
      2/(rho_i + rho_j), laplacian_scale = lambda0 n0/(2d) 2/S with S the ideal lattice's sum of
      (re/r^3) x^2 (so that it gives lap x^2 = 2 there). Symmetric; P from its own couplings,
      as K&O's.
    """
    m = centres.shape[0]
    nrows = 0
    bound = 0
    longest = 1
    for k in range(m):
        if row_of_centre[k] >= 0:
            nrows += 1
            bound += end[k] - start[k] + 1
            longest = max(longest, end[k] - start[k] + 1)
    with_pc = pc_radius > 0.0
    out_a = _csr_pair(nrows, bound, index_like)
    out_p = _csr_pair(nrows if with_pc else 0, bound if with_pc else 0, index_like)
    # one sweep; a row is gathered (each pair's distance computed once), sorted, and appended
    # to the diagonal and off-diagonal blocks, each where its previous row ended
    cols = np.empty(longest, np.int64)
    vals = np.empty(longest, np.float64)
    cols_pc = np.empty(longest, np.int64)
    vals_pc = np.empty(longest, np.float64)
    fill_a = np.zeros(2, np.int64)
    fill_p = np.zeros(2, np.int64)
    nb = len(squares(dim))
    moments = np.empty((nb, nb))
    coeff = np.empty(nb)
    for k in range(m):
        row = row_of_centre[k]
        if row < 0:
            continue
        i = centres[k]
        ci = unknown[i]
        fitted = laplacian == LEAST_SQUARES and kind[i] == FLUID and fit_row(
            pos, kind, i, start[k], end[k], indices, re, moments, coeff, dim)
        while True:   # once more as K&O's row if the fit gives a negative coupling
            # the diagonal's slot is opened where its column falls in the (nearly) ascending
            # row: put first, the sort would shift it past half the row
            d = -1
            d_pc = -1
            f = 0
            f_pc = 0
            diag = diagonal_shift
            diag_ko = diagonal_shift
            lumped = 0.0
            negative = False
            # the list row is two runs (short radius, then the rest), each ascending in local
            # index when the particles are in cell order: merged, the columns come out nearly
            # sorted
            qa = start[k]
            qb = short_end[k]
            while qa < short_end[k] or qb < end[k]:
                if qb >= end[k] or (qa < short_end[k] and indices[qa] < indices[qb]):
                    j = indices[qa]
                    qa += 1
                else:
                    j = indices[qb]
                    qb += 1
                if kind[j] == DUMMY:
                    continue
                r_ij, _, r = separation(pos, i, j, dim)
                if r >= re:
                    continue
                if laplacian == HIGHER_ORDER:
                    a_ko = laplacian_scale * re / (r * r * r) * 2.0 / (density[i] + density[j])
                else:
                    a_ko = weight(r, re) * 2.0 / (density[i] + density[j])
                a = a_ko
                if fitted:
                    c = fit_coupling(r_ij, r, re, coeff, dim)
                    if c < 0.0:
                        negative = True
                        break
                    a = laplacian_scale * c * 2.0 / (density[i] + density[j])
                diag += a
                diag_ko += a_ko
                cj = unknown[j]
                if cj >= 0:
                    f, d = _push(cols, vals, f, d, ci, cj, -a)
                    if with_pc:
                        if r < pc_radius:
                            f_pc, d_pc = _push(cols_pc, vals_pc, f_pc, d_pc, ci, cj, -a_ko)
                        else:
                            lumped += a_ko
            if not negative:
                break
            fitted = False
        if d < 0:
            d = f
            cols[f] = ci
            f += 1
        vals[d] = diag
        _sort_row(cols, vals, 0, f)
        _append_row(out_a, fill_a, row, cols, vals, f, first_row, end_row)
        if with_pc:
            if d_pc < 0:
                d_pc = f_pc
                cols_pc[f_pc] = ci
                f_pc += 1
            # a row left with no coupling keeps A's diagonal: lumped, it would be near-singular
            vals_pc[d_pc] = diag_ko - lumped if f_pc > 1 else diag_ko
            _sort_row(cols_pc, vals_pc, 0, f_pc)
            _append_row(out_p, fill_p, row, cols_pc, vals_pc, f_pc, first_row, end_row)
    return _csr_trim(out_a, fill_a), _csr_trim(out_p, fill_p)


@njit(cache=True, inline="always")
def _csr_pair(nrows, bound, index_like):
    it = index_like.dtype
    return (np.zeros(nrows + 1, it), np.empty(bound, it), np.empty(bound, np.float64),
            np.zeros(nrows + 1, it), np.empty(bound, it), np.empty(bound, np.float64))


@njit(cache=True, inline="always")
def _append_row(out, fill, row, cols, vals, f, lo, hi):
    """Append one sorted row: columns in [lo, hi) to the diagonal block (renumbered from 0),
    the others to the off-diagonal block (global)."""
    rp_d, cols_d, vals_d, rp_o, cols_o, vals_o = out
    a = fill[0]
    b = fill[1]
    for q in range(f):
        c = cols[q]
        if lo <= c and c < hi:
            cols_d[a] = c - lo
            vals_d[a] = vals[q]
            a += 1
        else:
            cols_o[b] = c
            vals_o[b] = vals[q]
            b += 1
    fill[0] = a
    fill[1] = b
    rp_d[row + 1] = a
    rp_o[row + 1] = b


@njit(cache=True, inline="always")
def _csr_trim(out, fill):
    rp_d, cols_d, vals_d, rp_o, cols_o, vals_o = out
    return (rp_d, cols_d[:fill[0]], vals_d[:fill[0]], rp_o, cols_o[:fill[1]], vals_o[:fill[1]])


@njit(cache=True)
def split_diagonal_block(rp, cols, vals, lo, hi):
    """CSR rows with global columns (sorted) -> the layout ppe_matrix writes directly: the
    "diagonal" block (columns lo <= c < hi, renumbered from 0) and the "off-diagonal" rest
    (global columns), the two parts PETSc's MPIAIJ stores."""
    n = rp.shape[0] - 1
    out = _csr_pair(n, cols.shape[0], cols)
    fill = np.zeros(2, np.int64)
    for r in range(n):
        f = rp[r + 1] - rp[r]
        _append_row(out, fill, r, cols[rp[r]:rp[r + 1]], vals[rp[r]:rp[r + 1]], f, lo, hi)
    return _csr_trim(out, fill)

