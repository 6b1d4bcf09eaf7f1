"""3D physics against analysis, with the same kernels and tools as in 2D (coarse and short, so
that CI runs them): the still tank (hydrostatic pressure, its noise, containment), the dam
break, the spherical drop, and sloshing (the first mode's period, the mirror across the width)."""
import time as clock
import types

import numpy as np
import pytest

import pmps
from conftest import VALIDATION_RANKS, drop_laplace_error, run_pmps, validation_ranks, write_report
from figures import band

G = 9.81


DAM_BREAK_3D = ["run", "cases/dam_break_3d.toml", "--quiet", "--end-time", "0.56"]
SLOSHING_3D = ["run", "cases/sloshing_3d.toml", "--quiet"]
# The runs start with the session, side by side (conftest.BackgroundRuns), on the validations'
# ranks: {fixture: {label: (CPU seconds, for the order; arguments)}}
BACKGROUND = {
    "still_tank_3d": {"still_tank_3d": (23, ["run", "cases/still_tank_3d.toml", "--quiet"])},
    "dam_break_3d": {"dam_break_3d": (11, DAM_BREAK_3D)},
    "spherical_drop": {"spherical_drop": (18, ["run", "cases/spherical_drop.toml", "--quiet"])},
    "sloshing_3d": {"sloshing_3d": (45, SLOSHING_3D)},
}


@pytest.fixture(scope="module")
def still_tank_3d(background_runs, results_dir):
    """Still water 0.2 m deep in a 0.3 m x 0.3 m box for 1 s; the bottom layer's pressure over
    the last half second."""
    out = background_runs.wait("still_tank_3d")
    with pmps.open(out) as res:
        r = types.SimpleNamespace(
            attrs=res.attrs, kind=res.kind, time=res.times, probes=res.probes,
            **{name: res.series(name) for name in ("position", "pressure", "active")})
    l0 = r.attrs["l0"]
    fluid = r.kind == 0
    z0 = r.position[0][fluid, 2]
    H = z0.max() + 0.5 * l0
    bottom = fluid.copy()
    bottom[fluid] = z0 < z0.min() + 0.5 * l0
    p = r.pressure[:, bottom].mean(axis=1)
    zb = r.position[:, bottom, 2].mean(axis=1)
    last = r.time > r.time[-1] - 0.5
    expected = 1000.0 * G * (H - zb[last]).mean()
    mean, std = p[last].mean(), p[last].std()
    # particle-scale noise of the bottom layer: each particle against the mean of its four
    # lattice neighbours in the layer (the checkerboard the layer's mean averages out)
    row = np.flatnonzero(bottom)
    xy = r.position[0][row, :2]
    ij = np.rint((xy - xy.min(axis=0)) / l0).astype(int)
    ij -= ij.min(axis=0)
    grid = np.full(ij.max(axis=0) + 1, -1)
    grid[ij[:, 0], ij[:, 1]] = np.arange(len(row))
    inner = grid[1:-1, 1:-1].ravel()
    around = [grid[:-2, 1:-1], grid[2:, 1:-1], grid[1:-1, :-2], grid[1:-1, 2:]]
    pr = r.pressure[last][:, row]
    second = pr[:, inner] - 0.25 * sum(pr[:, a.ravel()] for a in around)
    checker = float(np.sqrt((second ** 2).mean()) / mean)
    text = (f"3D still tank, bottom-layer pressure over the last 0.5 s: mean {mean:.1f} Pa vs "
            f"rho g (H - z) = {expected:.1f} Pa ({mean / expected - 1:+.2%}); std "
            f"{std / mean:.2%} of the mean; particle-scale noise {checker:.2%} of the mean")
    write_report(results_dir, "still_tank_3d.md", text)
    return r, mean, std, expected, checker


@pytest.mark.validation
def test_still_tank_3d_mean_pressure_and_containment(still_tank_3d):
    """Every fluid particle stays in the tank for 1 s, and the bottom pressure is rho g h."""
    r, mean, std, expected, checker = still_tank_3d
    fluid = r.kind == 0
    assert r.active[:, fluid].all()
    assert np.isfinite(r.position).all()
    x = r.position[:, fluid]
    assert (x[..., :2].min() > 0 and x[..., :2].max() < 0.3 and x[..., 2].min() > 0)
    band("still_tank_3d_mean", mean / expected - 1)


@pytest.mark.validation
def test_still_tank_3d_pressure_noise(still_tank_3d):
    r, mean, std, expected, checker = still_tank_3d
    band("still_tank_3d_noise", std / mean)
    band("still_tank_3d_checkerboard", checker)


def _dam_break_3d(out):
    """A run of cases/dam_break_3d.toml to t = 0.56 s (T = 4.9, tau = 3.5) written to `out`: its
    front and column curves, whether it kept its particles, l0."""
    from pmps.post.analysis import dam_break_curves, dam_break_geometry
    with pmps.open(out) as r:
        geo = dam_break_geometry(r.case)
        assert geo == {"a": 0.25, "n2": 2.0, "wall_x": 0.0, "floor_y": 0.0, "g": G}
        curves = dam_break_curves(r, geo)
        fluid = r.kind == 0
        kept = r.frame(-1, ["active"])["active"][fluid].all()
        return curves, kept, r.attrs["l0"], int(fluid.sum())


def _front_and_column(curves, results_dir, name):
    """The front (shifted by T + 0.175, as in 2D) and the column against Martin & Moyce, their
    table written to results_dir/name."""
    from pmps.post.analysis import (compare_column_height, compare_martin_moyce, load_reference,
                                    reference_path)
    a = 0.25
    front = compare_martin_moyce(curves["time"], curves["front"], a,
                                 load_reference(reference_path("martin_moyce_1952_front_n2.csv")),
                                 shift=0.175, t_range=(1.0, 3.1))
    column = compare_column_height(curves["time"], curves["column"], a, 2.0,
                                   load_reference(reference_path("martin_moyce_1952_height_n2.csv")),
                                   shift=0.175 / np.sqrt(2), tau_max=3.5)
    table = ["| T | Z experiment | Z pmps 3D (T+0.175) | error |", "|---|---|---|---|"]
    table += [f"| {T:.2f} | {Z:.2f} | {zs:.3f} | {es:+.1%} |" for T, Z, zs, es, _, _ in front]
    table += ["", "| tau | H experiment | H pmps 3D | difference |", "|---|---|---|---|"]
    table += [f"| {tau:.2f} | {H:.2f} | {h:.3f} | {d:+.3f} |" for tau, H, h, d, *_ in column]
    write_report(results_dir, name, table)
    assert len(front) >= 10 and len(column) >= 14
    return front, column


@pytest.fixture(scope="module")
def dam_break_3d(background_runs):
    """The 3D dam break (cases/dam_break_3d.toml: a = 0.25 m, n^2 = 2, the tank's full 0.15 m
    width, l0 = a/10) to t = 0.56 s: its front and column."""
    return _dam_break_3d(background_runs.wait("dam_break_3d"))


@pytest.mark.validation
def test_dam_break_3d_front_and_column_follow_martin_moyce(dam_break_3d, results_dir):
    """The surge front (shifted by T + 0.175, as in 2D) and the residual column against Martin &
    Moyce, over the full width of the tank: the figures and their bands are in
    docs/validation.md (at this coarse a/l0 = 10 the front lags at late times)."""
    curves, kept, _, _ = dam_break_3d
    assert kept                                  # no particle left the domain by 0.56 s
    front, column = _front_and_column(curves, results_dir, "dam_break_3d.md")
    band("dam_break_3d_front", np.abs(front[:, 3]).max())
    band("dam_break_3d_column", np.abs(column[:, 3]).max())


FINE_DAM_BREAK_3D = ["particles.spacing=0.0125", "domain.upper=[1.15,0.3,1.6]",
                     "wall.1.size=[0.1,0.35,1.3]", "wall.2.size=[0.1,0.35,1.3]",
                     "wall.3.size=[1.2,0.1,1.3]", "wall.4.size=[1.2,0.1,1.3]"]


@pytest.fixture(scope="module")
def fine_dam_break_3d(tmp_path_factory, results_dir):
    """The 3D dam break at a/l0 = 20 (l0 = 12.5 mm, 9600 fluid particles; ./run.sh validate).
    At this resolution the run-up on the far wall climbs past the case's walls (0.6 m) and
    domain (0.8 m) by 0.52 s: walls to 1.2 m and the domain to 1.6 m keep every particle."""
    out = tmp_path_factory.mktemp("db3d_fine") / "dam_break_3d_fine.h5"
    run_pmps(DAM_BREAK_3D + ["--out", out, "--set", *FINE_DAM_BREAK_3D], np=validation_ranks(2),
             timeout=3600)
    curves, kept, l0, n = _dam_break_3d(out)
    assert kept and l0 == 0.0125 and n == 9600
    return _front_and_column(curves, results_dir, "dam_break_3d_fine.md")


@pytest.mark.fine
@pytest.mark.validation
def test_fine_dam_break_3d_front_and_column(fine_dam_break_3d):
    """The surge front against Martin & Moyce with the customary shift T + 0.175 and the
    residual column, at a/l0 = 20; figures and bands in docs/validation.md."""
    front, column = fine_dam_break_3d
    band("fine_dam_break_3d_front", np.abs(front[:, 3]).max())
    band("fine_dam_break_3d_column", np.abs(column[:, 3]).max())


@pytest.mark.fine
@pytest.mark.validation
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="at a/l0 = 20 the front leads by 5.4 % at T = 1.19 (within 1 % from T = 2.3)")
def test_fine_dam_break_3d_front_within_5_percent(fine_dam_break_3d):
    """Issue 15's target: the front within 5 % over 1.0 <= T <= 3.1, as the 2D dam break is at
    a/l0 = 24."""
    front, _ = fine_dam_break_3d
    assert np.abs(front[:, 3]).max() <= 0.05


@pytest.mark.validation
def test_spherical_drop_laplace_pressure(spherical_drop, results_dir):
    """A still ethanol sphere (cases/spherical_drop.toml: R = 8 l0, the curvature model with the
    3D quadric fit) holds Laplace's 2 sigma / R inside (R of the particles' volume): the
    pressure more than 4 l0 inside, averaged over 20-60 ms (it settles in about 20 ms; over
    5-20 ms its mean is 10 % lower, with a standard error of 7 %); no particle lost."""
    error, _ = _spherical_drop_error(spherical_drop, results_dir, "spherical_drop_laplace.md")
    band("laplace_spherical_drop", error)


def _spherical_drop_error(out, results_dir, report):
    """A run of cases/spherical_drop.toml that reached its end (60 ms) and kept every particle:
    its Laplace error over 20-60 ms (the table written to results_dir/report), and its fluid
    particle count."""
    with pmps.open(out) as res:
        l0, kind, time = res.attrs["l0"], res.kind, res.times
        position, pressure, active = (res.series(n) for n in ("position", "pressure", "active"))
    fluid = kind == 0
    assert time[-1] >= 0.06 - 1e-9
    assert active[:, fluid].all()
    return drop_laplace_error(results_dir, report, time, position, pressure, fluid, l0, 0.02361,
                              t_from=0.02), int(fluid.sum())


SPHERICAL_DROP_RADII = (8, 12, 16)   # R / l0 of the resolution series (R = 2 mm)


@pytest.mark.fine
@pytest.mark.validation
def test_fine_spherical_drop_converges(tmp_path, results_dir):
    """The spherical drop at R = 8, 12 and 16 l0 (2176 to 17,256 fluid particles; ./run.sh
    validate, 3 min on 2 ranks, 6 on one): its excess over 2 sigma / R, measured as in the
    suite's test, falls at each refinement, and at R = 16 l0 it is in its band
    (docs/validation.md)."""
    ranks = validation_ranks(2)
    rows, errors = ["| R / l0 | fluid particles | pressure inside vs 2 sigma/R | wall [s] |",
                    "|---|---|---|---|"], []
    for n in SPHERICAL_DROP_RADII:
        out = tmp_path / f"spherical_drop_{n}.h5"
        start = clock.monotonic()
        run_pmps(["run", "cases/spherical_drop.toml", "--quiet", "--out", out,
                  "--set", f"particles.spacing={0.002 / n!r}"], np=ranks, timeout=3600)
        wall = clock.monotonic() - start
        error, fluid = _spherical_drop_error(out, results_dir, f"spherical_drop_{n}_laplace.md")
        errors.append(error)
        rows.append(f"| {n} | {fluid} | {error:+.1%} | {wall:.0f} |")
    write_report(results_dir, "spherical_drop_convergence.md",
                 f"The spherical drop (cases/spherical_drop.toml, R = 2 mm) on {ranks} rank(s), "
                 "the pressure more than 4 l0 inside over 20-60 ms:\n\n" + "\n".join(rows))
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    band("fine_laplace_spherical_drop", errors[-1])


@pytest.fixture(scope="module")
def spherical_drop(background_runs):
    """cases/spherical_drop.toml to its end (60 ms): the output file."""
    return background_runs.wait("spherical_drop")


def _sloshing_3d(out, wall):
    """A run of cases/sloshing_3d.toml written to `out` in `wall` seconds."""
    with pmps.open(out) as res:
        return types.SimpleNamespace(
            attrs=res.attrs, kind=res.kind, time=res.times, probes=res.probes, wall=wall,
            **{name: res.series(name) for name in ("position", "active")})


def _first_mode(r):
    """The run completed, kept its particles and stayed finite; the damped sinusoid fitted to the
    centre of mass along x after the forcing: (T, T1, amplitude, decay, fit rms, damping ratio)."""
    from pmps.post.analysis import fit_damped_oscillation, sloshing_period
    fluid = r.kind == 0
    assert r.time[-1] == pytest.approx(3.5)                 # the run reached its end
    assert r.active[:, fluid].all()                        # kept every particle
    assert np.isfinite(r.position).all()
    x_cm = r.position[:, fluid, 0].mean(axis=1)
    free = r.time > 0.82
    T1 = sloshing_period(0.5, 0.3, G)
    T, a, decay, rms = fit_damped_oscillation(r.time[free], x_cm[free], T1)
    return T, T1, a, decay, rms, decay / (2 * np.pi / T)


@pytest.fixture(scope="module")
def sloshing_3d(background_runs):
    """cases/sloshing_3d.toml (water 0.5 x 0.15 x 0.3 m, l0 = 2.5 cm, 1440 fluid particles): one
    period of motion along x, then free sloshing to 3.5 s; its wall time (beside other runs)."""
    out = background_runs.wait("sloshing_3d")
    return _sloshing_3d(out, background_runs.wall("sloshing_3d"))


@pytest.mark.slow
@pytest.mark.validation
def test_sloshing_3d_first_mode_period(sloshing_3d, results_dir):
    """After the forcing the water sloshes at the tank's first longitudinal period, the 2D tank's
    (linear theory: the mode does not depend on the width). A damped sinusoid fitted to the
    centre of mass along x over 0.82-3.5 s gives the period and the damping ratio; the level
    gauges at the two end walls swing in opposition, each with the centre of mass. Figures and
    bands: docs/validation.md."""
    r = sloshing_3d
    l0 = r.attrs["l0"]
    fluid = r.kind == 0
    x_cm = r.position[:, fluid, 0].mean(axis=1)
    T, T1, a, decay, rms, zeta = _first_mode(r)
    g = r.probes
    after = g.time > 0.82
    left, right = (g.values[n][after] - g.values[n][after].mean()
                   for n in ("level_left", "level_right"))
    # the first mode raises one end as it lowers the other, in step with the centre of mass;
    # each gauge also carries motion of its own (higher modes, single particles at L/l0 = 20), so
    # each is held against the centre of mass rather than the two against each other
    x_at_gauge = np.interp(g.time[after], r.time, x_cm)
    follow = [float(np.corrcoef(level, x_at_gauge)[0, 1]) for level in (left, right)]
    swing = float(np.corrcoef(left, right)[0, 1])
    write_report(results_dir, "sloshing_3d.md",
                 f"3D sloshing (l0 = {l0} m, {fluid.sum()} fluid particles, {r.wall:.0f} s wall "
                 f"time on {VALIDATION_RANKS} rank(s), beside other runs), first mode: period {T:.4f} s against "
                 f"linear theory {T1:.4f} s ({T / T1 - 1:+.2%}); centre-of-mass amplitude "
                 f"{a * 1e3:.2f} mm, decay {decay:.2f} 1/s (damping ratio {zeta:.1%}), fit residual "
                 f"{rms * 1e3:.3f} mm; end-wall levels: ranges {np.ptp(left) * 1e3:.1f} and "
                 f"{np.ptp(right) * 1e3:.1f} mm, correlation with the centre of mass "
                 f"{follow[0]:+.2f} and {follow[1]:+.2f}, with each other {swing:+.2f}")
    assert rms < 0.1 * a                                   # a clean oscillation, not noise
    band("sloshing_3d_period", T / T1 - 1)
    assert 0.0 < zeta < 0.15
    assert follow[0] < -0.5 and follow[1] > 0.5            # the end walls' levels in opposition


@pytest.mark.slow
@pytest.mark.validation
def test_sloshing_3d_stays_symmetric_across_the_width(sloshing_3d, results_dir):
    """The forcing along x excites no mode across the width (linear theory), and the tank, its
    lattice and the slabs (cut along x) are mirror-symmetric about its mid-plane y = W/2: a 3D
    failure (a kernel that mixes the axes, a ghost layer that is not seamless) breaks the
    mirror. During the forcing each particle mirrors its partner to round-off, which the flow
    amplifies (up to t = 0.4 s: 2.3e-8 / 3.1e-8 l0 on 2 / 1 ranks; the particles' disorder from
    1.3 s on); over the whole run the centre of mass stays on the mid-plane and the
    antisymmetric moment <(x - L/2)(y - W/2)> / (W/4), that a sloshing of the two halves against
    each other would give, stays at the particles' noise (measured on 2 / 1 ranks: 0.0027 /
    0.0018 l0 and 0.0168 / 0.0209 l0), against the first mode's amplitude of the centre of mass,
    4.7 mm = 0.19 l0. Bounds three times the larger measured value."""
    r = sloshing_3d
    l0 = r.attrs["l0"]
    L, W = 0.5, 0.15
    fluid = r.kind == 0
    p = r.position[:, fluid]
    # each particle's mirror partner in the initial lattice
    site = np.rint(p[0] / l0 - 0.5).astype(int)
    index = {tuple(k): n for n, k in enumerate(site)}
    mirrored = site.copy()
    mirrored[:, 1] = round(W / l0) - 1 - site[:, 1]
    partner = np.array([index[tuple(k)] for k in mirrored])
    early = r.time <= 0.4
    image = p[early][:, partner]
    image[..., 1] = W - image[..., 1]
    mirror = float(np.abs(p[early] - image).max())
    x, y = p[..., 0] - L / 2, p[..., 1] - W / 2
    off = float(np.abs(y.mean(axis=1)).max())
    moment = float(np.abs((x * y).mean(axis=1) / (W / 4)).max())
    swing = float(np.ptp(x.mean(axis=1)[r.time > 0.82]))
    write_report(results_dir, "sloshing_3d_symmetry.md",
                 f"3D sloshing across the width: each particle mirrors its partner within "
                 f"{mirror / l0:.1e} l0 up to t = 0.4 s; over the run the centre of mass stays "
                 f"within {off / l0:.4f} l0 of the mid-plane and the antisymmetric moment within "
                 f"{moment / l0:.4f} l0 (the centre of mass swings over {swing / l0:.3f} l0 along x)")
    assert mirror < 3 * 3.1e-8 * l0
    assert off < 3 * 0.0027 * l0
    assert moment < 3 * 0.0209 * l0


@pytest.mark.fine
@pytest.mark.validation
def test_fine_sloshing_3d_first_mode_period(tmp_path, results_dir):
    """The 3D sloshing at L/l0 = 40 (l0 = 12.5 mm, 11,520 fluid particles; ./run.sh validate):
    the first mode's period against linear theory, as the 2D tank at the same L/l0; figures and
    bands in docs/validation.md. Six minutes on 2 ranks, ten on one."""
    out, ranks = tmp_path / "sloshing_3d_fine.h5", validation_ranks(2)
    start = clock.monotonic()
    run_pmps(SLOSHING_3D + ["--out", out, "--set", "particles.spacing=0.0125"], np=ranks,
             timeout=3600)
    r = _sloshing_3d(out, clock.monotonic() - start)
    assert r.attrs["l0"] == 0.0125 and (r.kind == 0).sum() == 11520
    T, T1, a, decay, rms, zeta = _first_mode(r)
    write_report(results_dir, "sloshing_3d_fine.md",
                 f"3D sloshing at L/l0 = 40 ({r.wall:.0f} s wall time on {ranks} "
                 f"rank(s)), first mode: period {T:.4f} s against linear theory {T1:.4f} s "
                 f"({T / T1 - 1:+.2%}); centre-of-mass amplitude {a * 1e3:.2f} mm, decay "
                 f"{decay:.2f} 1/s (damping ratio {zeta:.1%}), fit residual {rms * 1e3:.3f} mm")
    assert rms < 0.1 * a
    band("fine_sloshing_3d_period", T / T1 - 1)
    # the fit's decay rates start at 0: at this resolution the mode damps by 0-2 % of critical
    # (2 and 1 ranks), where L/l0 = 20 damps it by 6 %
    assert 0.0 <= zeta < 0.05
