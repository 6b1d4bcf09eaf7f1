"""The solver's steps between the operators, each against its documented rule: the free-surface
detector with the case defaults, the PPE's compressibility term, the time step's limits, the
pressure gauge's weight."""

import numpy as np
import pytest

from conftest import ROOT
from pmps.core.neighbours import neighbour_list
from pmps.physics.number_density import number_density
from pmps.physics.pressure.matrix import KOSHIZUKA_OKA, ppe_matrix
from pmps.io.probes import probe_partials
from pmps.core.vector import space

FLUID, WALL, DUMMY = 0, 1, 2


@pytest.fixture(scope="module")
def still_tank():
    """A Simulation of cases/hydrostatic.toml on one process (built, not run)."""
    from mpi4py import MPI
    from pmps.io.case import load_case
    from pmps.io.geometry import build_particles
    from pmps.parallel.petsc import init
    from pmps.solver import Simulation
    init([])
    case = load_case(ROOT / "cases" / "hydrostatic.toml", [])
    return Simulation(case, build_particles(case), MPI.COMM_SELF)


def _block_with_void(l0):
    """A lattice block (rows y <= 0) with a vacancy in its top row and a notch (a 45-degree
    staircase of removed sites) at its top right; returns positions and, per site, whether one of
    its 8 lattice neighbours is void (outside the block or removed)."""
    i, j = np.meshgrid(np.arange(-22, 23), np.arange(-16, 1), indexing="ij")
    keep = np.ones(i.shape, bool)
    keep[(i == -6) & (j == 0)] = False                       # a vacancy
    keep[(i - 6) > 3 + j] = False                            # the staircase: (i, j) with i > 9 + j
    keep &= ~((i > 12))                                      # the block's right end
    sites = {(a, b) for a, b in zip(i[keep], j[keep])}
    touched = np.array([any((a + da, b + db) not in sites for da in (-1, 0, 1) for db in (-1, 0, 1))
                        for a, b in zip(i[keep], j[keep])])
    pos = np.stack([i[keep], j[keep]], axis=1) * l0
    return pos.astype(float), touched


@pytest.mark.parametrize("detector", ["number_density", "neighbour_count"])
def test_free_surface_of_a_still_layer_is_its_top_row(still_tank, detector):
    """With the case's defaults (beta, neighbour_count_ratio, re), the detector flags exactly the
    particles that the void touches, an empty site among their 8 lattice neighbours: the top
    row, the sites around a vacancy (also diagonally: one missing neighbour at sqrt(2) l0 takes
    7 % of n0) and the steps of a staircase; none of the particles below them."""
    sim = still_tank
    l0 = sim.l0
    pos, touched = _block_with_void(l0)
    n = len(pos)
    c = np.flatnonzero((np.abs(pos[:, 0]) < 18 * l0) & (pos[:, 1] > -10 * l0)).astype(np.int64)
    short = sim.neighbours.short_radius
    ip, ix, se = neighbour_list(pos, np.ones(n, np.bool_), c, short, short)
    nd = np.zeros(n)
    counts = number_density(pos, c, ip[:-1], ip[1:], ix, sim.re_nd, nd, sim.space)
    from pmps.physics.pressure.free_surface import DETECTORS
    surface = DETECTORS.create(detector, sim).detect(sim, nd[c], counts)
    assert touched[c].sum() > 40
    assert np.array_equal(surface, touched[c]), (pos[c][surface != touched[c]] / l0)


def test_ppe_diagonal_holds_the_compressibility_term(still_tank):
    """The PPE matrix with compressibility alpha: A(alpha) = A(0) + scale alpha/dt^2 I, scale =
    lambda0 n0/(2d) (the quasi-compressible term (alpha/dt^2) p of Tanaka & Masunaga 2010), as
    the solver assembles it."""
    sim = still_tank
    l0 = sim.l0
    i, j = np.meshgrid(np.arange(12), np.arange(10), indexing="ij")
    pos = np.stack([i.ravel(), j.ravel()], axis=1) * l0 + 0.5 * l0
    n = len(pos)
    surface = pos[:, 1] > 8 * l0
    centres = np.arange(n, dtype=np.int64)
    ip, ix, se = neighbour_list(pos, np.ones(n, np.bool_), centres, sim.re_lap + l0, sim.re_nd)
    unknown = np.where(surface, -1, np.cumsum(~surface) - 1).astype(np.int64)
    m = int((~surface).sum())
    dt = 1e-3
    scale = sim.lambda0 * sim.n0_lap / (2 * sim.dim)

    def diag(shift):
        (rp, cols, vals, *_), _ = ppe_matrix(
            pos, np.zeros(n, np.int8), np.full(n, 1000.0), unknown, centres, ip[:-1], se, ip[1:],
            ix, sim.re_lap, shift, unknown.copy(), 0.0, 0, m, np.empty(0, np.int32), sim.space,
            KOSHIZUKA_OKA, 0.0)
        return np.array([vals[rp[r]:rp[r + 1]][cols[rp[r]:rp[r + 1]] == r][0] for r in range(m)])

    alpha = sim.compressibility
    assert alpha > 0
    d0, d1 = diag(0.0), diag(scale * alpha / dt ** 2)
    assert np.allclose(d1 - d0, scale * alpha / dt ** 2, rtol=1e-9)
    # the solver passes that shift: compressibility / dt^2 times the scale (a run with and
    # without it differ; here the value it hands the kernel)
    assert scale * alpha / dt ** 2 > 1e-3 * d0.min()


def test_time_step_follows_courant_viscosity_and_capillarity(still_tank):
    """dt = min(dt_max, C l0/|u|max, l0^2/(8 nu), capillary limit) (the README's method summary)."""
    sim = still_tank
    vel = sim.owned["velocity"]
    fluid = np.flatnonzero(sim.owned["kind"] == FLUID)
    saved = vel.copy(), sim.nu_max, sim.capillary_dt
    try:
        vel[:] = 0.0
        assert sim.time_step_size() == sim.dt_max
        vel[fluid[7]] = [3.0, -4.0]                      # |u| = 5 m/s
        assert sim.time_step_size() == pytest.approx(sim.courant * sim.l0 / 5.0, rel=1e-14)
        assert sim.courant * sim.l0 / 5.0 < sim.dt_max
        vel[fluid[7]] = [0.01, 0.0]
        sim.nu_max = 1.0                                  # a very viscous fluid
        assert sim.time_step_size() == pytest.approx(0.125 * sim.l0 ** 2, rel=1e-14)
        sim.nu_max, sim.capillary_dt = 0.0, 1e-6
        assert sim.time_step_size() == 1e-6
    finally:
        vel[:], sim.nu_max, sim.capillary_dt = saved


def test_pressure_gauge_is_its_documented_weighted_mean():
    """A pressure gauge reads sum w p / sum w over active fluid and wall particles within its
    radius, w = (1 - r/R)^2 (the README's gauges); dummies and inactive particles are left out. On a
    jittered cloud with a quadratic pressure (whose mean depends on the weight)."""
    rng = np.random.default_rng(2)
    pos = rng.uniform(-1, 1, (400, 2)) * 0.05
    kind = rng.choice([FLUID, WALL, DUMMY], 400, p=[0.6, 0.3, 0.1]).astype(np.int8)
    active = rng.random(400) > 0.1
    p = 1e4 * (pos ** 2).sum(axis=1) + 50.0 * pos[:, 0] / 0.05
    probe = np.array([[0.004, -0.003], [0.0, -0.02]])
    R = np.array([0.03, 0.02])
    out = np.zeros((2, 2))
    probe_partials(pos, kind, active, p, np.zeros(400), 400, probe, np.zeros(2, np.bool_), R,
                     0.001, 0.0, out, space(2))
    for q in range(2):
        r = np.hypot(*(pos - probe[q]).T)
        sel = active & (kind != DUMMY) & (r < R[q])
        w = (1 - r[sel] / R[q]) ** 2
        assert out[q, 0] / out[q, 1] == pytest.approx((w * p[sel]).sum() / w.sum(), rel=1e-12)
        assert out[q, 1] == pytest.approx(w.sum(), rel=1e-12)


def test_tank_motion_body_force_in_3d():
    """In 3D (cases/sloshing_3d.toml, z up) the moving tank's inertial force acts along x alone,
    -A w^2 cos w t beside gravity's -g along z, and nothing after its cycles; the explicit step
    hands it to every fluid centre (water at rest: no viscous term)."""
    from mpi4py import MPI
    from pmps.io.case import load_case
    from pmps.io.geometry import build_particles
    from pmps.parallel.petsc import init
    from pmps.solver import Simulation
    init([])
    case = load_case(ROOT / "cases" / "sloshing_3d.toml", [])
    sim = Simulation(case, build_particles(case), MPI.COMM_SELF)
    assert sim.dim == 3
    A, T, g = 0.004, 0.82, 9.81
    w = 2 * np.pi / T
    for t, along in ((0.0, -A * w * w), (T / 4, 0.0), (T / 2, A * w * w), (0.7 * T, None),
                     (T + 1e-9, 0.0), (10.0, 0.0)):
        expect = -A * w * w * np.cos(w * t) if along is None else along
        f = sim.body_force(t)
        assert f.shape == (3,)
        assert f[0] == pytest.approx(expect, abs=1e-12) and f[1] == 0.0 and f[2] == -g
    sim.local["velocity"][:] = 0.0
    acc = sim.viscosity_and_body_force(T / 2)
    fluid = sim.centres[sim.local["kind"][sim.centres] == FLUID]
    assert len(fluid) == 20 * 6 * 12
    assert np.allclose(acc[fluid], [A * w * w, 0.0, -g], rtol=0, atol=1e-12)


@pytest.mark.parametrize("dim, n, flat, vacancy", [(2, 11, 0.4365, 0.171), (3, 9, 0.3079, 0.064)])
def test_first_moment_of_lattice_neighbourhoods(dim, n, flat, vacancy):
    """The first_moment detector's measure |sum w r_ij| / sum w |r_ij| (re = 2.1 l0) against the
    same sums written out with numpy on a jittered lattice (to 1e-12), and on the ideal lattice:
    0 inside, a flat surface's value (in 2D by hand: 2.17 / 4.972 = 0.4365), and for the
    particles around an interior vacancy at most `vacancy`, below the default threshold 0.2 that
    a flat surface exceeds."""
    from pmps.physics.pressure.free_surface.first_moment import first_moment
    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(*[np.arange(n)] * dim, indexing="ij"), -1).reshape(-1, dim) * 1.0

    def moment(pos):
        c = np.arange(len(pos), dtype=np.int64)
        ip, ix, _ = neighbour_list(pos, np.ones(len(pos), np.bool_), c, 2.1, 2.1)
        out = np.zeros(len(pos))
        first_moment(pos, c, ip[:-1], ip[1:], ix, 2.1, out, space(dim))
        return out

    jittered = grid + rng.uniform(-0.1, 0.1, grid.shape)
    r = jittered[None] - jittered[:, None]
    dist = np.linalg.norm(r, axis=2)
    w = np.where((dist > 0) & (dist < 2.1), 2.1 / np.where(dist > 0, dist, 1) - 1, 0.0)
    expect = np.linalg.norm((w[..., None] * r).sum(axis=1), axis=1) / (w * dist).sum(axis=1)
    assert np.allclose(moment(jittered), expect, rtol=0, atol=1e-12)

    m = moment(grid)
    middle = np.all((grid >= 3) & (grid <= n - 4), axis=1)
    top = (grid[:, -1] == n - 1) & np.all((grid[:, :-1] >= 3) & (grid[:, :-1] <= n - 4), axis=1)
    assert np.abs(m[middle]).max() < 1e-12
    assert np.allclose(m[top], flat, atol=5e-5)
    centre = np.all(grid == n // 2, axis=1)
    holed = grid[~centre]
    around = np.linalg.norm(holed - n // 2, axis=1) < 2.1
    m_holed = moment(holed)
    assert m_holed[around].max() == pytest.approx(vacancy, abs=1e-3)
    assert m_holed[around].max() < 0.2 < flat


def test_first_moment_detector_needs_both_conditions(still_tank):
    """A particle is free surface under first_moment only where n* < beta n0 and its moment
    exceeds surface_moment: the block's top row (low n*, lopsided) is; the particles around an
    interior vacancy (n* as low, the neighbourhood nearly symmetric) are not; and the top row is
    not when its n* is given as n0."""
    from types import SimpleNamespace
    from pmps.physics.pressure.free_surface import DETECTORS
    sim0 = still_tank
    l0 = sim0.l0
    i, j = np.meshgrid(np.arange(-10, 11), np.arange(-10, 1), indexing="ij")
    keep = ~((i == 0) & (j == -5))
    pos = np.stack([i[keep], j[keep]], axis=1) * l0 * 1.0
    c = np.flatnonzero((np.abs(pos[:, 0]) < 6 * l0) & (pos[:, 1] > -9 * l0)).astype(np.int64)
    short = sim0.neighbours.short_radius
    ip, ix, se = neighbour_list(pos, np.ones(len(pos), np.bool_), c, short, short)
    nd = np.zeros(len(pos))
    counts = number_density(pos, c, ip[:-1], ip[1:], ix, sim0.re_nd, nd, sim0.space)
    rows = SimpleNamespace(short_rows=lambda: (ip[:-1], ip[1:], ix))
    sim = SimpleNamespace(case=sim0.case, n0=sim0.n0, re_nd=sim0.re_nd, space=sim0.space,
                          centres=c, local={"position": pos}, neighbours=rows)
    detector = DETECTORS.create("first_moment", sim)
    surface = detector.detect(sim, nd[c], counts)
    top = pos[c, 1] == 0
    hole = (np.linalg.norm(pos[c] - np.array([0, -5 * l0]), axis=1) < 1.5 * l0)
    low = nd[c] < 0.97 * sim0.n0
    assert low[hole].all() and low[top].all()       # the number-density test flags both
    assert np.array_equal(surface, top)
    assert not detector.detect(sim, np.where(top, sim0.n0, nd[c]), counts).any()


def test_a_run_from_python_solves_with_its_cases_solver_options():
    """Started from Python (not `pmps run`, whose command line goes first), a run takes its
    case's `solver.options`: the PPE's tolerance is the case's, not PETSc's default 1e-5; the
    next case in the same process takes its own, and an option given to `init` (the command
    line) wins over the case's."""
    from mpi4py import MPI
    from pmps.io.case import load_case
    from pmps.io.geometry import build_particles
    from pmps.parallel import petsc
    from pmps.parallel.petsc import PETSc, init, set_defaults
    from pmps.solver import Simulation
    init([])
    opts = PETSc.Options()
    # a value given as a command line's is put back after the test; an earlier case's is not
    # (the next case sets its own)
    held = (opts.getString("ksp_rtol") if opts.hasName("ksp_rtol")
            and "ksp_rtol" not in petsc._FROM_CASE else None)
    set_defaults([])
    opts.delValue("ksp_rtol")

    def tolerance(rtol):
        case = load_case(ROOT / "cases" / "hydrostatic.toml",
                         [f"solver.options=-ksp_type cg -ksp_rtol {rtol}"])
        sim = Simulation(case, build_particles(case), MPI.COMM_SELF)
        sim.advance(1.0)
        return sim.pressure_solver.ksp.getTolerances()[0]

    try:
        assert tolerance(3e-9) == pytest.approx(3e-9)
        assert tolerance(4e-9) == pytest.approx(4e-9)
        init(["-ksp_rtol", "5e-9"])
        assert tolerance(6e-9) == pytest.approx(5e-9)
    finally:
        set_defaults([])
        opts.delValue("ksp_rtol")
        if held is not None:
            opts["ksp_rtol"] = held
