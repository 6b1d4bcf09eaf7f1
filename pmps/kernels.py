"""Numba kernels of the MPS method over local particle arrays (owned first, then ghosts).

Every kernel loops over *centres* (owned, active, non-dummy particles: indices < n_owned) and
reads neighbours from the CSR neighbour list built by `neighbour_list`; neighbours may be ghosts.
Distances are recomputed from the positions passed in, with each operator's own radius, so one
list built with a skin serves the whole time step (a Verlet list).

Notation (Koshizuka & Oka 1996; the seed's formulas 3-10): w(r) = re/r - 1 for 0 < r <= re,
n_i = sum_j w_ij, grad phi_i = d/n0 sum_j (phi_j - phi_i) r_ij w_ij / |r_ij|^2,
lap phi_i = 2d/(lambda0 n0) sum_j w_ij (phi_j - phi_i).
"""
import math

import numpy as np
from numba import njit

FLUID, WALL, DUMMY = 0, 1, 2
DIM = 2


@njit(cache=True)
def weight(r, re):
    """The standard MPS kernel w(r) = re/r - 1 on (0, re], 0 elsewhere.

    Written without a branch on r < re (re/r - 1 <= 0 beyond re): whether a neighbour lies
    inside re is a coin toss once particles leave the lattice, and mispredicted branches made
    the kernels 2-3 times slower in a developed flow than on the initial lattice."""
    if r <= 0.0:
        return 0.0
    return max(re / r - 1.0, 0.0)


@njit(cache=True, inline="always")
def _separation(pos, i, j):
    """r_j - r_i as (dx, dy), its squared length and its length."""
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    r2 = dx * dx + dy * dy
    return dx, dy, r2, math.sqrt(r2)


def lattice_distances(re_over_l0):
    """Distances (in l0) from a site of the ideal square lattice to its neighbours within re."""
    k = int(math.ceil(re_over_l0)) + 1
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    r = np.hypot(i, j).ravel()
    return r[(r > 0) & (r < re_over_l0)]


def ideal_lattice_constants(re_over_l0, l0=1.0):
    """n0 and lambda0 of a particle inside a full square lattice of spacing l0 (2D).

    lambda0 = sum r^2 w / sum w (formula 9) in m^2 when l0 is in m.
    """
    r = lattice_distances(re_over_l0) * l0
    re = re_over_l0 * l0
    w = re / r - 1.0
    n0 = float(w.sum())
    lam0 = float((r * r * w).sum() / n0)
    return n0, lam0


# --------------------------------------------------------------------------------------------
# Neighbour search: cell linked list, O(N)
# --------------------------------------------------------------------------------------------
# Cells of the neighbour search are this many times smaller than the radius: the (2k+1)^2 cells
# searched cover (2k+1)^2/(k^2 pi) times the circle's area, 2.9 for k = 1, 2.0 for k = 2.
CELLS_PER_RADIUS = 2


def neighbour_cell_size(radius):
    return radius / CELLS_PER_RADIUS


@njit(cache=True)
def _cell_sort(pos, searchable, origin, inv_cell, ncx, ncy):
    """Counting sort of searchable particles into cells; returns (cell_start, cell_particles)."""
    n = pos.shape[0]
    ncell = ncx * ncy
    cell_of = np.full(n, -1, np.int64)
    count = np.zeros(ncell + 1, np.int64)
    for p in range(n):
        if not searchable[p]:
            continue
        cx = int((pos[p, 0] - origin[0]) * inv_cell)
        cy = int((pos[p, 1] - origin[1]) * inv_cell)
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        c = cx * ncy + cy
        cell_of[p] = c
        count[c + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    start = count.copy()
    fill = count[:-1].copy()
    members = np.empty(count[ncell], np.int64)
    for p in range(n):
        c = cell_of[p]
        if c >= 0:
            members[fill[c]] = p
            fill[c] += 1
    return start, members


@njit(cache=True)
def neighbour_list(pos, searchable, centres, radius, short_radius, max_neighbours=64,
                   anchor_x=0.0, anchor_y=0.0, re_number_density=0.0, number_density_out=None,
                   kind=None):
    """CSR list of all searchable j != i within `radius` of each centre i.

    Each row holds first the neighbours within `short_radius`, then the others, so operators with
    the short radius (number density, gradient) read only [indptr[k], short_end[k]).
    The cells (of side radius / CELLS_PER_RADIUS) lie on a grid through (anchor_x, anchor_y), the
    one `cell_order` uses: for particles in that order each of the two parts of a row ascends.
    centres: (m,) indices into pos. Returns indptr (m+1,), indices (nnz,) into pos, short_end (m,).
    With number_density_out, the number density of each centre over re_number_density (<= the
    short radius) is written there on the way, summed in the order `number_density` sums.
    With kind, a solid centre with no fluid particle in the cells searched (a dry wall: no fluid
    within the radius, nor within reach of any operator before the list is rebuilt) gets an empty
    row and number density 0: it takes part in nothing (p = 0), and in the dam break most of the
    tall walls are dry (a fifth of the centres at 1k particles).
    """
    n = pos.shape[0]
    with_nd = number_density_out is not None
    m = centres.shape[0]
    indptr = np.zeros(m + 1, np.int64)
    short_end = np.zeros(m, np.int64)
    if n == 0 or m == 0:
        return indptr, np.empty(0, np.int32), short_end
    xmin = np.inf
    ymin = np.inf
    xmax = -np.inf
    ymax = -np.inf
    for p in range(n):
        if searchable[p]:
            xmin = min(xmin, pos[p, 0])
            xmax = max(xmax, pos[p, 0])
            ymin = min(ymin, pos[p, 1])
            ymax = max(ymax, pos[p, 1])
    if xmin > xmax:
        return indptr, np.empty(0, np.int32), short_end
    cell = radius / CELLS_PER_RADIUS
    inv_cell = 1.0 / cell
    xmin = anchor_x + math.floor((xmin - anchor_x) * inv_cell) * cell
    ymin = anchor_y + math.floor((ymin - anchor_y) * inv_cell) * cell
    origin = np.array([xmin, ymin])
    ncx = int((xmax - xmin) * inv_cell) + 1
    ncy = int((ymax - ymin) * inv_cell) + 1
    start, members = _cell_sort(pos, searchable, origin, inv_cell, ncx, ncy)
    r2max = radius * radius
    r2short = short_radius * short_radius
    # the candidates' coordinates in cell order: each stencil column (2k+1 consecutive cells)
    # is one contiguous run of memory
    n_members = members.shape[0]
    xs = np.empty(n_members)
    ys = np.empty(n_members)
    for q in range(n_members):
        xs[q] = pos[members[q], 0]
        ys[q] = pos[members[q], 1]
    # fluid among the candidates before each one, in cell order: the fluid of a stencil column
    # is a difference of two entries
    skip_dry = kind is not None
    fluid_before = np.zeros(n_members + 1 if skip_dry else 1, np.int64)
    if skip_dry:
        for q in range(n_members):
            fluid_before[q + 1] = fluid_before[q] + (kind[members[q]] == FLUID)
    # one sweep; each row is written where the previous one ended (short neighbours directly,
    # the others through a row buffer, appended), into an array of `cap` slots a row of which
    # only the used part is touched; a row that may overflow makes the sweep run again wider.
    # Every candidate is stored and the counts advance by the comparisons: no branch on the
    # distance, whose outcome is random in a disordered flow (2x faster there than branching)
    cap = max_neighbours
    while True:
        indices = np.empty(m * cap + 1, np.int32)
        far = np.empty(cap + 1, np.int32)
        f = 0
        overflow = False
        for k in range(m):
            i = centres[k]
            xi = pos[i, 0]
            yi = pos[i, 1]
            cx = min(max(int((xi - xmin) * inv_cell), 0), ncx - 1)
            cy = min(max(int((yi - ymin) * inv_cell), 0), ncy - 1)
            ay0 = max(cy - CELLS_PER_RADIUS, 0)
            ay1 = min(cy + CELLS_PER_RADIUS + 1, ncy)
            ax0 = max(cx - CELLS_PER_RADIUS, 0)
            ax1 = min(cx + CELLS_PER_RADIUS + 1, ncx)
            fs = 0
            fl = 0
            if skip_dry and kind[i] != FLUID:
                wet = 0
                for ax in range(ax0, ax1):
                    wet += (fluid_before[start[ax * ncy + ay1]]
                            - fluid_before[start[ax * ncy + ay0]])
                if wet == 0:
                    if with_nd:
                        number_density_out[i] = 0.0
                    short_end[k] = f
                    indptr[k + 1] = f
                    continue
            for ax in range(ax0, ax1):
                q0 = start[ax * ncy + ay0]
                q1 = start[ax * ncy + ay1]
                if fs + fl + q1 - q0 > cap:
                    overflow = True
                    break
                for q in range(q0, q1):
                    j = members[q]
                    dx = xs[q] - xi
                    dy = ys[q] - yi
                    r2 = dx * dx + dy * dy
                    indices[f + fs] = j
                    far[fl] = j
                    fs += (r2 < r2short) & (j != i)
                    fl += (r2 < r2max) & (r2 >= r2short)
            if overflow:
                break
            if with_nd:
                nd = 0.0
                for q in range(f, f + fs):
                    j = indices[q]
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    nd += weight(math.sqrt(dx * dx + dy * dy), re_number_density)
                number_density_out[i] = nd
            short_end[k] = f + fs
            for q in range(fl):
                indices[f + fs + q] = far[q]
            f += fs + fl
            indptr[k + 1] = f
        if not overflow:
            break
        cap *= 2
    return indptr, indices[:f], short_end


@njit(cache=True)
def cell_order(pos, active, cell, anchor_x, anchor_y):
    """Permutation that sorts particles by the cell (side `cell`, grid through the anchor) they
    lie in, column by column (x, then y), stable; inactive particles last. Particles stored in
    this order are near each other in memory when near in space, and neighbour_list rows come
    out ascending (cheap to sort for the PPE matrix)."""
    n = pos.shape[0]
    perm = np.empty(n, np.int64)
    if n == 0:
        return perm
    inv = 1.0 / cell
    cxs = np.empty(n, np.int64)
    cys = np.empty(n, np.int64)
    cx0 = np.iinfo(np.int64).max
    cy0 = cx0
    cx1 = -cx0
    cy1 = -cx0
    for p in range(n):
        if active[p]:
            cxs[p] = int(math.floor((pos[p, 0] - anchor_x) * inv))
            cys[p] = int(math.floor((pos[p, 1] - anchor_y) * inv))
            cx0 = min(cx0, cxs[p])
            cx1 = max(cx1, cxs[p])
            cy0 = min(cy0, cys[p])
            cy1 = max(cy1, cys[p])
    if cx0 > cx1:
        for p in range(n):
            perm[p] = p
        return perm
    ncy = cy1 - cy0 + 1
    ncell = (cx1 - cx0 + 1) * ncy
    count = np.zeros(ncell + 2, np.int64)
    key = np.empty(n, np.int64)
    for p in range(n):
        key[p] = (cxs[p] - cx0) * ncy + (cys[p] - cy0) if active[p] else ncell
        count[key[p] + 1] += 1
    for c in range(ncell + 1):
        count[c + 1] += count[c]
    for p in range(n):
        perm[count[key[p]]] = p
        count[key[p]] += 1
    return perm


@njit(cache=True)
def max_fluid_speed(vel, kind, active):
    """Largest |u| of the active fluid particles (0 when there are none): the Courant limit."""
    u2 = 0.0
    for p in range(vel.shape[0]):
        if active[p] and kind[p] == FLUID:
            u2 = max(u2, vel[p, 0] * vel[p, 0] + vel[p, 1] * vel[p, 1])
    return math.sqrt(u2)


@njit(cache=True)
def deactivate_outside(pos, vel, pressure, active, lower, upper):
    """Active particles outside [lower, upper] become inactive, at rest and without pressure."""
    for p in range(pos.shape[0]):
        if active[p] and (pos[p, 0] < lower[0] or pos[p, 1] < lower[1] or pos[p, 0] > upper[0]
                          or pos[p, 1] > upper[1]):
            active[p] = False
            vel[p, 0] = 0.0
            vel[p, 1] = 0.0
            pressure[p] = 0.0


@njit(cache=True)
def max_displacement(pos, ref, centres):
    """Largest |pos - ref| over the centres: tells when the Verlet list's skin is used up."""
    d2 = 0.0
    for k in range(centres.shape[0]):
        i = centres[k]
        dx = pos[i, 0] - ref[i, 0]
        dy = pos[i, 1] - ref[i, 1]
        d2 = max(d2, dx * dx + dy * dy)
    return math.sqrt(d2)


# --------------------------------------------------------------------------------------------
# Operators
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def number_density(pos, centres, start, end, indices, re, out, vel=None, re_div=0.0,
                   coeff_div=0.0, div_out=None):
    """n_i = sum_j w(|r_j - r_i|) over every neighbour kind (formula 3); also counts them.

    With div_out, in the same pass, the velocity divergence
        div u_i = coeff_div sum_j (u_j - u_i).(r_j - r_i) w(r, re_div) / r^2
    over every neighbour kind (coeff_div = d/n0; solids carry their wall velocity, so a wall's
    impermeability enters here).
    """
    count = np.zeros(centres.shape[0], np.int64)
    for k in range(centres.shape[0]):
        i = centres[k]
        s = 0.0
        c = 0
        d = 0.0
        for q in range(start[k], end[k]):
            j = indices[q]
            dx, dy, r2, r = _separation(pos, i, j)
            # no branch on r < re (see weight): beyond it w = 0
            s += weight(r, re)
            c += r < re
            if div_out is not None:
                d += (((vel[j, 0] - vel[i, 0]) * dx + (vel[j, 1] - vel[i, 1]) * dy)
                      * weight(r, re_div) / (r2 if r2 > 0.0 else 1.0))
        out[i] = s
        count[k] = c
        if div_out is not None:
            div_out[i] = coeff_div * d
    return count


@njit(cache=True)
def viscosity_and_gravity(pos, vel, kind, slip, density, viscosity, centres, start, end, indices,
                          re, coeff, gravity, acc):
    """acc_i = (1/rho_i) mu lap u + g for fluid centres (explicit step 1 of the seed).

    coeff = 2d/(lambda0 n0) of the Laplacian radius. Fluid pairs use the harmonic mean of the
    dynamic viscosities (continuous shear stress across an interface); no-slip solids use the
    fluid's own and their wall velocity; slip walls exert no shear.
    """
    for k in range(centres.shape[0]):
        i = centres[k]
        if kind[i] != FLUID:
            continue
        ax = 0.0
        ay = 0.0
        mui = viscosity[i]
        if mui > 0.0:
            for q in range(start[k], end[k]):
                j = indices[q]
                if kind[j] != FLUID and slip[j]:
                    continue
                dx, dy, _, r = _separation(pos, i, j)
                # no test of r < re: w = 0 beyond it (a branch on it is mispredicted)
                if kind[j] == FLUID:
                    muj = viscosity[j]
                    mu = 2.0 * mui * muj / (mui + muj) if mui + muj > 0.0 else 0.0
                else:
                    mu = mui
                w = weight(r, re)
                ax += mu * w * (vel[j, 0] - vel[i, 0])
                ay += mu * w * (vel[j, 1] - vel[i, 1])
        acc[i, 0] = coeff * ax / density[i] + gravity[0]
        acc[i, 1] = coeff * ay / density[i] + gravity[1]


@njit(cache=True)
def predict(pos, vel, acc, kind, centres, dt):
    """u* = u + dt a, r* = r + dt u* for fluid centres."""
    for k in range(centres.shape[0]):
        i = centres[k]
        if kind[i] != FLUID:
            continue
        vel[i, 0] += dt * acc[i, 0]
        vel[i, 1] += dt * acc[i, 1]
        pos[i, 0] += dt * vel[i, 0]
        pos[i, 1] += dt * vel[i, 1]


@njit(cache=True)
def collision(pos, vel, kind, density, centres, start, end, indices, distance, restitution, dt,
              solids_only=False):
    """Particles closer than `distance` and approaching exchange normal momentum (restitution e).

    Jacobi form: every change is computed from the velocities before any is applied, so the result
    does not depend on the order of particles (and so not on the number of ranks). Masses scale
    with density; solids are immovable. solids_only: only fluid-solid pairs (they need no ghost
    exchange: solids do not move with the fluid). Returns the number of colliding pairs seen.
    """
    m = centres.shape[0]
    dv = np.zeros((m, 2))
    hits = 0
    for k in range(m):
        i = centres[k]
        if kind[i] != FLUID:
            continue
        for q in range(start[k], end[k]):
            j = indices[q]
            if solids_only and kind[j] == FLUID:
                continue
            dx, dy, _, r = _separation(pos, i, j)
            if r >= distance or r <= 0.0:
                continue
            nx = dx / r
            ny = dy / r
            approach = (vel[i, 0] - vel[j, 0]) * nx + (vel[i, 1] - vel[j, 1]) * ny
            if approach <= 0.0:
                continue
            if kind[j] == FLUID:
                share = density[j] / (density[i] + density[j])
            else:
                share = 1.0
            impulse = (1.0 + restitution) * share * approach
            dv[k, 0] -= impulse * nx
            dv[k, 1] -= impulse * ny
            hits += 1
    for k in range(m):
        i = centres[k]
        if kind[i] != FLUID:
            continue
        vel[i, 0] += dv[k, 0]
        vel[i, 1] += dv[k, 1]
        pos[i, 0] += dt * dv[k, 0]
        pos[i, 1] += dt * dv[k, 1]
    return hits


@njit(cache=True)
def pressure_gradient_correction(pos, vel, pressure, kind, density, centres, start, end, indices,
                                 re, coeff, dt, corrected, det_min):
    """Step 3 of the seed: u -= dt grad(p)/rho, r -= dt^2 grad(p)/rho for fluid centres.

    grad p_i = (d/n0) C_i sum_j (p_j - p_min,i) r_ij w / |r_ij|^2 over fluid and wall neighbours,
    p_min,i the smallest pressure among i and its neighbours (Koshizuka & Oka 1996): only repulsive
    terms, which keeps particles from clustering. coeff = d/n0. With several densities each pair's
    term is divided by the pair density (rho_i + rho_j)/2, the same 2/(rho_i + rho_j) as the PPE's
    coefficients: the correction is then the one the PPE assumed (a projection consistent with
    div((1/rho) grad p), as face densities in finite volumes). Dividing by rho_i alone over-corrects
    light particles next to heavy ones (water next to molten metal is thrown off) and
    under-corrects the heavy ones. One density: the standard 1/rho.

    C_i is the identity (K&O) or, when `corrected`, the corrective matrix of the gradient
    correction (Khayyer & Gotoh 2011, J. Comput. Phys. 230:3093; Randles & Libersky 1996):
    C_i = [(d/n0) sum_j w r_ij r_ij^T / |r_ij|^2]^-1 over the same neighbours, so that a linear
    pressure field gives its exact gradient whatever the arrangement (near walls, at the surface,
    inside the fluid). Neighbourhoods whose matrix has det < det_min (the full lattice's is 1:
    the free surface, a front, a splash) keep C = I.
    """
    m = centres.shape[0]
    gx = np.zeros(m)
    gy = np.zeros(m)
    for k in range(m):
        i = centres[k]
        if kind[i] != FLUID:
            continue
        # one pass: sum (p_j - p_min) f_ij = sum p_j f_ij - p_min sum f_ij, with p_min known
        # only at the end (a second pass over the neighbours took 40 % of the kernel)
        pmin = pressure[i]
        a00 = 0.0
        a01 = 0.0
        a11 = 0.0
        px = 0.0
        py = 0.0
        fx = 0.0
        fy = 0.0
        for q in range(start[k], end[k]):
            j = indices[q]
            if kind[j] == DUMMY:
                continue
            dx, dy, r2, r = _separation(pos, i, j)
            if r >= re or r <= 0.0:
                continue
            if pressure[j] < pmin:
                pmin = pressure[j]
            ww = weight(r, re) / r2
            a00 += ww * dx * dx
            a01 += ww * dx * dy
            a11 += ww * dy * dy
            f = ww * 2.0 / (density[i] + density[j])
            px += pressure[j] * f * dx
            py += pressure[j] * f * dy
            fx += f * dx
            fy += f * dy
        c00 = 1.0
        c01 = 0.0
        c11 = 1.0
        if corrected:
            a00 *= coeff
            a01 *= coeff
            a11 *= coeff
            det = a00 * a11 - a01 * a01
            if det > det_min:
                c00 = a11 / det
                c01 = -a01 / det
                c11 = a00 / det
        sx = px - pmin * fx
        sy = py - pmin * fy
        gx[k] = coeff * (c00 * sx + c01 * sy)
        gy[k] = coeff * (c01 * sx + c11 * sy)
    for k in range(m):
        i = centres[k]
        if kind[i] != FLUID:
            continue
        vel[i, 0] -= dt * gx[k]
        vel[i, 1] -= dt * gy[k]
        pos[i, 0] -= dt * dt * gx[k]
        pos[i, 1] -= dt * dt * gy[k]


# --------------------------------------------------------------------------------------------
# Pressure Poisson equation
# --------------------------------------------------------------------------------------------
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


@njit(cache=True)
def ppe_matrix(pos, kind, density, unknown, centres, start, short_end, end, indices, re,
               diagonal_shift, row_of_centre, pc_radius, first_row, end_row, index_like):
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
    for k in range(m):
        row = row_of_centre[k]
        if row < 0:
            continue
        i = centres[k]
        ci = unknown[i]
        # the diagonal's slot is opened where its column falls in the (nearly) ascending row:
        # put first, the sort would shift it past half the row
        d = -1
        d_pc = -1
        f = 0
        f_pc = 0
        diag = diagonal_shift
        lumped = 0.0
        # the list row is two runs (short radius, then the rest), each ascending in local index
        # when the particles are in cell order: merged, the columns come out nearly sorted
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
            dx, dy, _, r = _separation(pos, i, j)
            if r >= re:
                continue
            a = weight(r, re) * 2.0 / (density[i] + density[j])
            diag += a
            cj = unknown[j]
            if cj >= 0:
                if d < 0 and cj > ci:
                    d = f
                    cols[f] = ci
                    f += 1
                cols[f] = cj
                vals[f] = -a
                f += 1
                if with_pc:
                    if r < pc_radius:
                        if d_pc < 0 and cj > ci:
                            d_pc = f_pc
                            cols_pc[f_pc] = ci
                            f_pc += 1
                        cols_pc[f_pc] = cj
                        vals_pc[f_pc] = -a
                        f_pc += 1
                    else:
                        lumped += a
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
            vals_pc[d_pc] = diag - lumped if f_pc > 1 else diag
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


# --------------------------------------------------------------------------------------------
# Surface tension: inter-particle potential force (Kondo, Koshizuka, Suzuki & Takimoto 2007)
# --------------------------------------------------------------------------------------------
def _potential_pairs(re):
    """Distances (in l0) and normal components of the pairs that cross a straight cut through the
    ideal square lattice, per lattice column: i above the cut in one column, j below it anywhere."""
    k = int(math.ceil(re)) + 1
    out = []
    for a in range(k + 1):            # i at (0, a + 1/2)
        for b in range(k + 1):        # j at (mx, -(b + 1/2))
            for mx in range(-k, k + 1):
                r = math.hypot(mx, a + b + 1.0)
                if r < re:
                    out.append((r, (a + b + 1.0) / r))
    return out


def potential_minus_phi(r, re, r0):
    """-phi(r) = integral from r to re of (s - r0)(re - s) ds, in l0 units (phi(re) = 0).
    With r0 = 1 this is Kondo et al.'s (1/3)(r - 3/2 + re/2)(r - re)^2."""
    def f(s):
        return -s ** 3 / 3.0 + (re + r0) * s ** 2 / 2.0 - r0 * re * s
    return f(re) - f(r)


def potential_lattice_sum(re_over_l0, r0_over_l0=1.0):
    """S = sum of -phi(r_ij)/l0^3 over the pairs that cross a straight cut through the ideal
    square lattice, per lattice column, with phi the potential of `potential_force` (l0 = 1
    units, dimensionless).

    Cutting the lattice creates two surfaces of length l0 per column, so the pair coefficient
    that gives the surface energy sigma [J/m^2 = N/m] is C = 2 sigma / (S l0^2) (Kondo et al.
    2007: the coefficient is calibrated so that the potential energy of the surface is sigma).
    """
    re = float(re_over_l0)
    return sum(potential_minus_phi(r, re, r0_over_l0) for r, _ in _potential_pairs(re))


def potential_virial(re_over_l0, r0_over_l0=1.0):
    """sum over the crossing pairs of phi'(r) n_y (l0 = 1): the normal stress the potential
    carries across a cut of the ideal lattice, per column, in units of C l0. With Kondo's r0 = l0
    it is a tension (the cohesive 'internal pressure' P_int = C l0 * this, which the MPS pressure
    balances in the bulk)."""
    re = float(re_over_l0)
    return sum((r - r0_over_l0) * (re - r) * ny for r, ny in _potential_pairs(re))


@njit(cache=True)
def potential_force(pos, kind, fluid, density, coeff, centres, start, end, indices, re, l0, r0,
                    acc):
    """Add the surface-tension acceleration of the inter-particle potential model to acc.

    Kondo, Koshizuka, Suzuki & Takimoto 2007 (Proc. ASME/JSME FEDSM2007-37215; also Trans.
    JSME B 73:2031): pairs closer than re interact through the potential
        phi(r) = -(1/3) (r - 3/2 l0 + 1/2 re) (r - re)^2,   0 < r < re,
    whose minimum is at the lattice spacing r = l0. The force on i,
        F_i = sum_j C_ij phi'(r_ij) (r_j - r_i)/r_ij,   phi'(r) = (r - l0)(re - r),
    attracts for l0 < r < re and repels for r < l0; it is antisymmetric in i, j (momentum is
    conserved) and a_i = F_i / m_i with the 2D particle mass m_i = rho_i l0^2 (per unit depth).
    coeff[a, b] [N/m^3] is the pair coefficient of fluid a with fluid b; the last column is
    solids (kind WALL or DUMMY, fluid index -1).
    """
    nsolid = coeff.shape[1] - 1
    for k in range(centres.shape[0]):
        i = centres[k]
        if kind[i] != FLUID:
            continue
        fi = fluid[i]
        fx = 0.0
        fy = 0.0
        for q in range(start[k], end[k]):
            j = indices[q]
            dx, dy, _, r = _separation(pos, i, j)
            if r >= re or r <= 0.0:
                continue
            fj = fluid[j] if kind[j] == FLUID else nsolid
            c = coeff[fi, fj]
            if c == 0.0:
                continue
            f = c * (r - r0) * (re - r) / r
            fx += f * dx
            fy += f * dy
        m = density[i] * l0 * l0
        acc[i, 0] += fx / m
        acc[i, 1] += fy / m


@njit(cache=True)
def solid_density(pos, kind, density, centres, start, end, indices, re, default, out):
    """Density of solid centres (walls) for the PPE: the w-weighted mean density of the fluid
    within re, or `default` when no fluid is near. Fluid centres copy their own density."""
    for k in range(centres.shape[0]):
        i = centres[k]
        if kind[i] == FLUID:
            out[i] = density[i]
            continue
        s = 0.0
        ws = 0.0
        for q in range(start[k], end[k]):
            j = indices[q]
            if kind[j] != FLUID:
                continue
            r = math.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1])
            if r < re:
                w = weight(r, re)
                s += w * density[j]
                ws += w
        out[i] = s / ws if ws > 0.0 else default


# --------------------------------------------------------------------------------------------
# Surface tension: curvature from the number density (Nomura et al. 2001; Duan, Koshizuka &
# Oka 2003) as a continuum surface force on free-surface particles
# --------------------------------------------------------------------------------------------
def flat_surface_number_density(re_over_l0):
    """Number density (MPS weight, radius re) of a particle in the top row of a half-infinite
    ideal square lattice: the value of a flat free surface (l0 = 1 units)."""
    re = float(re_over_l0)
    k = int(math.ceil(re)) + 1
    s = 0.0
    for ix in range(-k, k + 1):
        for iy in range(-k, 1):
            r = math.hypot(ix, iy)
            if 0.0 < r < re:
                s += re / r - 1.0
    return s


@njit(cache=True)
def surface_curvature(pos, kind, sigma, centres, start, end, indices, re, l0, n_flat, n_full,
                      curvature, row):
    """Curvature [1/m] of the fluid centres in the surface row from their number density; 0 off
    the surface row (and for fluids without surface tension).

    After Nomura et al. 2001 and Duan, Koshizuka & Oka 2003 (Nucl. Eng. Des. 225:37): a convex
    surface leaves a particle on it fewer neighbours than a flat one. With the MPS weight
    w = re/r - 1 of radius re, the deficit of a surface point with curvature kappa (the thin
    lens between the tangent and the surface, kappa x^2/2 thick) is
    kappa/l0^2 int_0^re x^2 w dx = kappa re^3/(6 l0^2), so
        kappa_i = 6 l0^2 (n_flat - n_i) / re^3,
    n_flat the number density of the top row of a half lattice (`flat_surface_number_density`).
    All particle kinds count (a wall completes the neighbourhood as fluid would). The surface
    row: particles whose n_i is nearer n_flat than the bulk value n_full; row[i] = 1 for them,
    0 otherwise (an explicit flag: a flat surface has kappa = 0 up to round-off).
    """
    for k in range(centres.shape[0]):
        i = centres[k]
        curvature[i] = 0.0
        row[i] = 0.0
        if kind[i] != FLUID or sigma[i] == 0.0:
            continue
        s = 0.0
        for q in range(start[k], end[k]):
            j = indices[q]
            s += weight(math.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1]), re)
        if s > 0.5 * (n_flat + n_full):
            continue
        row[i] = 1.0
        curvature[i] = 6.0 * (n_flat - s) * l0 * l0 / (re * re * re)


@njit(cache=True)
def interface_curvature(pos, kind, fluid, pair_sigma, centres, start, end, indices, re, l0, n_flat,
                        n_full, curvature, row):
    """Curvature [1/m] of the fluid centres in a liquid-liquid interface row; 0 elsewhere.

    The estimate of `surface_curvature` applied to each fluid's own particles: the number
    density n_own,i counts the particle's own fluid and the solids, particles of other fluids
    are outside (a colour function), so kappa_i = 6 l0^2 (n_own,flat - n_own,i) / re^3 is the
    curvature of its fluid's boundary, convex positive (a drop's rows have kappa > 0, the rows
    of the liquid around it kappa < 0). The interface row: n_own,i nearer n_flat than n_full,
    with another fluid within re that it has a tension with (pair_sigma), and not in the
    free-surface row (n of every kind nearer n_flat than n_full: that row takes the
    free-surface force). row[i] = 1 there, 0 elsewhere.
    """
    thr = 0.5 * (n_flat + n_full)
    for k in range(centres.shape[0]):
        i = centres[k]
        curvature[i] = 0.0
        row[i] = 0.0
        if kind[i] != FLUID:
            continue
        fi = fluid[i]
        s_own = 0.0
        s_other = 0.0
        s_sigma = 0.0
        for q in range(start[k], end[k]):
            j = indices[q]
            w = weight(math.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1]), re)
            if w > 0.0:
                if kind[j] != FLUID or fluid[j] == fi:
                    s_own += w
                else:
                    s_other += w
                    s_sigma += w * pair_sigma[fi, fluid[j]]
        if s_own > thr or s_other == 0.0 or s_own + s_other <= thr or s_sigma == 0.0:
            continue
        row[i] = 1.0
        curvature[i] = 6.0 * (n_flat - s_own) * l0 * l0 / (re * re * re)


@njit(cache=True)
def interface_force(pos, kind, fluid, pair_sigma, density, centres, start, end, indices, re,
                    coeff, re_st, curvature, row, acc, smoothed):
    """Add the continuum surface force of liquid-liquid interfaces, sigma_ab kappa grad c / rho,
    to acc of fluid centres (Brackbill, Kothe & Zemach 1992, J. Comput. Phys. 100:335).
    Each pair's term is divided by the pair density (rho_i + rho_j)/2, as the pressure
    gradient's (`pressure_gradient_correction`): the force and the pressure jump it holds up
    are discretised alike and balance pair by pair at rest whatever the density ratio (the
    balanced-force idea of Francois et al. 2006, J. Comput. Phys. 213:141); dividing by rho_i
    alone, the jump of a drop 1.2 times denser than the liquid around it came out 15 % high.

    c is each particle's own colour (1 for its fluid, 0 for the others; solids and the void
    are neutral: they add nothing), its MPS gradient with the tension of each pair inside,
        g_i = (d/n0) sum_{j other fluid} sigma_ab (0 - 1) (r_j - r_i) w_ij / |r_ij|^2,
    (coeff = d/n0 of radius re), points into i's own fluid. On the ideal lattice the sum of
    |grad c| l0^2 over a column across a flat interface is exactly l0 (the identity
    (d/n0) sum_j w (r_ij.n)^2 / r^2 = 1 that makes the MPS gradient exact for linear fields),
    half on either side: the force per unit length is sigma_ab kappa whatever the number of
    particles the rows hold (a staircase row holds more per length than a straight one).
    kappa_i, the curvature of i's own fluid (convex > 0), is the w-weighted mean (radius re_st)
    over the interface rows of both sides (`interface_curvature`, refined by `curvature_fit`;
    known at ghosts), the other fluid's with its sign turned: one interface has one curvature,
    and where one side's row misses particles (the concave side of a corner, whose number
    density is above the row threshold) the other side's still gives it. Written to
    smoothed[i]. kappa and grad c change sign together between the two sides, so both push
    towards the same side: the pressure jumps by sigma_ab kappa across the interface.
    """
    wself = 1e-9
    for k in range(centres.shape[0]):
        i = centres[k]
        smoothed[i] = 0.0
        if kind[i] != 0:
            continue
        fi = fluid[i]
        gx = 0.0
        gy = 0.0
        ks = curvature[i] * wself * row[i]
        ws = wself * row[i]
        for q in range(start[k], end[k]):
            j = indices[q]
            if kind[j] != 0:
                continue
            dx, dy, r2, r = _separation(pos, i, j)
            if r >= re_st or r <= 0.0:
                continue
            if row[j] != 0.0:
                # one interface, one curvature: the rows of both sides, the other's sign turned
                w = re_st / r - 1.0
                ks += curvature[j] * w if fluid[j] == fi else -curvature[j] * w
                ws += w
            if fluid[j] != fi and r < re:
                # the pair density, as in the pressure gradient: the two balance pair by pair
                f = pair_sigma[fi, fluid[j]] * (re / r - 1.0) / r2 * 2.0 / (density[i] + density[j])
                gx -= f * dx
                gy -= f * dy
        if ws == 0.0 or (gx == 0.0 and gy == 0.0):
            continue
        kappa = ks / ws
        smoothed[i] = kappa
        a = coeff * kappa
        acc[i, 0] += a * gx
        acc[i, 1] += a * gy


@njit(cache=True)
def curvature_force(pos, kind, sigma, density, centres, start, end, indices, re, l0, curvature,
                    row, acc, smoothed):
    """Add the continuum surface force sigma kappa n / (rho l0) to acc of surface-row centres.

    kappa is `surface_curvature` averaged (weight w) over the surface-row particles within re,
    which removes the staircase noise of single particles; it is written to smoothed[i]. The
    unit inward normal is that of sum_j (r_j - r_i) w_ij. The force per unit length sigma kappa
    acts on the surface row, one particle (l0) thick: a_i = sigma_i kappa_i n_i / (rho_i l0),
    and the pressure under the surface then carries Laplace's jump sigma kappa (the continuum
    surface force of Brackbill, Kothe & Zemach 1992 with a one-particle delta). curvature and the
    surface-row flag row must be known at ghosts. The average is over the neighbours only (the
    particle's own estimate counts only when it has no surface-row neighbour).

    """
    wself = 1e-9
    for k in range(centres.shape[0]):
        i = centres[k]
        smoothed[i] = 0.0
        if kind[i] != 0 or row[i] == 0.0:
            continue
        vx = 0.0
        vy = 0.0
        ks = curvature[i] * wself
        ws = wself
        for q in range(start[k], end[k]):
            j = indices[q]
            dx, dy, _, r = _separation(pos, i, j)
            if r >= re or r <= 0.0:
                continue
            w = re / r - 1.0
            vx += dx * w
            vy += dy * w
            if row[j] != 0.0 and kind[j] == 0:
                ks += curvature[j] * w
                ws += w
        norm = math.hypot(vx, vy)
        if norm == 0.0:
            continue
        kappa = ks / ws
        smoothed[i] = kappa
        a = sigma[i] * kappa / (density[i] * l0 * norm)
        acc[i, 0] += a * vx
        acc[i, 1] += a * vy


@njit(cache=True)
def curvature_fit(pos, kind, fluid, row, nd_curvature, centres, start, end, indices, re, kappa_max,
                  colour, out):
    """Curvature [1/m] of surface-row centres (row[i] != 0) from a least-squares parabola through
    the surface-row particles within re, in the local frame of the inward normal of
    sum_j (r_j - r_i) w_ij: y = c0 + c1 x + c2 x^2, kappa = 2 c2 / (1 + c1^2)^(3/2) (convex
    positive). row: the surface-row flag of `surface_curvature`, known at ghosts. With fewer than
    4 points or an ill-conditioned fit (spray, corners) the number-density estimate nd_curvature
    is kept; the fit is clipped to +-kappa_max (the number-density estimate's range: an
    isolated particle's value), as thin jets make ill-posed fits. colour: a liquid-liquid
    interface row, the normal and the points of the particle's own fluid only (`curvature_force`)."""
    for k in range(centres.shape[0]):
        i = centres[k]
        out[i] = 0.0
        if kind[i] != 0 or row[i] == 0.0:
            continue
        vx = 0.0
        vy = 0.0
        for q in range(start[k], end[k]):
            j = indices[q]
            if colour and kind[j] == 0 and fluid[j] != fluid[i]:
                continue
            dx, dy, _, r = _separation(pos, i, j)
            if 0.0 < r < re:
                w = re / r - 1.0
                vx += dx * w
                vy += dy * w
        norm = math.hypot(vx, vy)
        if norm == 0.0:
            continue
        nx = vx / norm
        ny = vy / norm
        # normal equations of the weighted fit, the centre itself included at (0, 0)
        s0 = 1.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        s4 = 0.0
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        npts = 1
        for q in range(start[k], end[k]):
            j = indices[q]
            if row[j] == 0.0 or kind[j] != 0 or (colour and fluid[j] != fluid[i]):
                continue
            dx, dy, _, r = _separation(pos, i, j)
            if r <= 0.0 or r >= re:
                continue
            x = -dx * ny + dy * nx
            y = dx * nx + dy * ny
            s0 += 1.0
            s1 += x
            s2 += x * x
            s3 += x * x * x
            s4 += x * x * x * x
            t0 += y
            t1 += x * y
            t2 += x * x * y
            npts += 1
        det = s0 * (s2 * s4 - s3 * s3) - s1 * (s1 * s4 - s3 * s2) + s2 * (s1 * s3 - s2 * s2)
        scale = s0 * s2 * s4
        if npts < 4 or scale <= 0.0 or abs(det) < 1e-6 * scale:
            out[i] = nd_curvature[i]   # too few points for a fit: the number-density estimate
            continue
        # Cramer's rule for c1, c2
        c1 = (s0 * (t1 * s4 - s3 * t2) - t0 * (s1 * s4 - s3 * s2) + s2 * (s1 * t2 - t1 * s2)) / det
        c2 = (s0 * (s2 * t2 - t1 * s3) - s1 * (s1 * t2 - t1 * s2) + t0 * (s1 * s3 - s2 * s2)) / det
        kappa = 2.0 * c2 / (1.0 + c1 * c1) ** 1.5
        out[i] = min(max(kappa, -kappa_max), kappa_max)


@njit(cache=True)
def probe_partials(pos, kind, active, pressure, number_density, m, probe_pos, is_level, radius,
                   half_width, n_min, out):
    """This rank's share of the probes, over its owned particles 0..m-1 (pmps.probes).

    Pressure probe q: out[q] = (sum w p, sum w) over active fluid and wall particles closer than
    radius[q], w = (1 - r/radius)^2 (smooth, and finite where a particle sits on the probe).
    Water-level probe q: out[q, 0] = the highest y of an active fluid particle with
    number_density >= n_min within half_width of the vertical line x = probe_pos[q, 0] and
    above probe_pos[q, 1]; -inf if none.
    """
    for q in range(probe_pos.shape[0]):
        px = probe_pos[q, 0]
        py = probe_pos[q, 1]
        if is_level[q]:
            best = -np.inf
            for i in range(m):
                if (active[i] and kind[i] == FLUID and abs(pos[i, 0] - px) < half_width
                        and pos[i, 1] >= py and number_density[i] >= n_min and pos[i, 1] > best):
                    best = pos[i, 1]
            out[q, 0] = best
            out[q, 1] = 0.0
            continue
        re = radius[q]
        sw = 0.0
        swp = 0.0
        for i in range(m):
            if not active[i] or kind[i] == DUMMY:
                continue
            dx = pos[i, 0] - px
            dy = pos[i, 1] - py
            r2 = dx * dx + dy * dy
            if r2 < re * re:
                s = 1.0 - math.sqrt(r2) / re
                w = s * s
                sw += w
                swp += w * pressure[i]
        out[q, 0] = swp
        out[q, 1] = sw
