"""Physics against experiment and analysis (coarse and short, so that CI runs them).

Each test prints its comparison table (see it with `./run.sh test -s -m validation`) and writes
it to results/tests/.
"""
import types

import numpy as np
import pytest

import pmps
from conftest import ROOT, write_report
from figures import band
from pmps.post.analysis import (compare_column_height, compare_martin_moyce, dam_break_curves,
                                dam_break_geometry, load_reference, reference_path)

G = 9.81


def _dam_break_curves(dam_break):
    """The front and the column of the shared dam-break run, as `pmps plot --front` reads them
    (pmps.open, one frame at a time; the column from the case: a = 0.25 m at x = 0, y = 0)."""
    with pmps.open(dam_break.path) as r:
        geo = dam_break_geometry(r.case)
        assert geo == {"a": 0.25, "n2": 2.0, "wall_x": 0.0, "floor_y": 0.0, "g": G}
        return dam_break_curves(r, geo)


@pytest.mark.validation
def test_dam_break_front_follows_martin_moyce(dam_break, results_dir):
    curves = _dam_break_curves(dam_break)
    a = 0.25
    ref = load_reference(reference_path("martin_moyce_1952_front_n2.csv"))
    rows = compare_martin_moyce(curves["time"], curves["front"], a, ref, shift=0.175,
                                t_range=(1.0, 3.1))
    table = ["| T | Z experiment | Z pmps (T+0.175) | error | Z pmps (unshifted) | error |",
             "|---|---|---|---|---|---|"]
    table += [f"| {T:.2f} | {Z:.2f} | {zs:.3f} | {es:+.1%} | {zr:.3f} | {er:+.1%} |"
              for T, Z, zs, es, zr, er in rows]
    worst_shift, worst_raw = np.abs(rows[:, 3]).max(), np.abs(rows[:, 5]).max()
    table.append(f"\nworst error: {worst_shift:.1%} shifted, {worst_raw:.1%} unshifted "
                 f"(MPS-Basic: 6.5-7.6 % shifted, 18 % unshifted)")
    write_report(results_dir, "dam_break_front.md", table)
    assert len(rows) >= 10
    band("dam_break_front", worst_shift)
    band("dam_break_front_unshifted", worst_raw)


@pytest.mark.validation
def test_dam_break_residual_column_follows_martin_moyce(dam_break, results_dir):
    """The height of the water at the left wall against Martin & Moyce's Table 6 (H = h/2a at
    tau = t sqrt(g/a)), up to tau = 3.44 (t = 0.55 s, before the water thrown up at the right
    wall comes back). Bound: a tenth of the initial height at every tabulated tau. Measured
    (1152 particles, 2 ranks): within 0.03 until tau = 1.84; from tau = 2 the column stands up to
    0.08 higher than the experiment. That lag is the same at 4608 particles, in a tank three times
    as long and with the original source or the other surface detector."""
    curves = _dam_break_curves(dam_break)
    a = 0.25
    ref = load_reference(reference_path("martin_moyce_1952_height_n2.csv"))
    # the front's gate-opening shift (T + 0.175) in tau; shown, not tested: the early collapse
    # matches without it
    rows = compare_column_height(curves["time"], curves["column"], a, 2.0, ref,
                                 shift=0.175 / np.sqrt(2), tau_max=3.5)
    table = ["| tau | H experiment | H pmps | difference | relative | H pmps (tau+0.124) | difference |",
             "|---|---|---|---|---|---|---|"]
    table += [f"| {tau:.2f} | {H:.2f} | {h:.3f} | {d:+.3f} | {e:+.1%} | {hs:.3f} | {ds:+.3f} |"
              for tau, H, h, d, e, hs, ds in rows]
    worst = np.abs(rows[:, 3]).max()
    table.append(f"\nworst difference: {worst:.3f} of the initial height "
                 f"({np.abs(rows[:, 6]).max():.3f} shifted)")
    write_report(results_dir, "dam_break_column.md", table)
    assert len(rows) >= 14
    band("dam_break_column", worst)


@pytest.mark.validation
def test_dam_break_conserves_particles_and_stays_in_tank(dam_break):
    r = dam_break
    fluid = r.kind == 0
    assert r.active[:, fluid].all()
    x, y = r.position[:, fluid, 0], r.position[:, fluid, 1]
    assert x.min() > -0.5 * r.attrs["l0"] and x.max() < 1.0 + 0.5 * r.attrs["l0"]
    assert y.min() > -0.5 * r.attrs["l0"]
    # walls do not move
    solid = ~fluid
    assert np.array_equal(r.position[0][solid], r.position[-1][solid])
    # incompressibility: the number density of the particles off the surface (n > beta n0)
    # stays at n0; its mean deviation over the frames (a source that under-weights the
    # velocity divergence lets the water compress: +0.1 % instead of -0.38 %)
    n0 = r.attrs["n0"]
    nd = r.number_density[:, fluid]
    dev = [float((nd[k][nd[k] > 0.97 * n0] / n0 - 1).mean()) for k in range(r.n_frames)]
    band("dam_break_number_density", float(np.mean(dev)))


# The runs start with the session, side by side (conftest.BackgroundRuns), on the validations'
# ranks: {fixture: {label: (CPU seconds, for the order; arguments)}}
BACKGROUND = {"hydrostatic": {"hydrostatic": (15, ["run", "cases/hydrostatic.toml", "--quiet"])},
              "sloshing": {"sloshing": (25, ["run", "cases/sloshing.toml", "--quiet"])}}


@pytest.fixture(scope="module")
def hydrostatic(background_runs, results_dir):
    """Still water 0.3 m deep for 2 s; the bottom row's pressure over the last second."""
    out = background_runs.wait("hydrostatic")
    with pmps.open(out) as res:
        r = types.SimpleNamespace(
            attrs=res.attrs, kind=res.kind, time=res.times, step=res.steps, probes=res.probes,
            **{name: res.series(name) for name in ("position", "pressure", "active",
                                                   "number_density")})
    l0 = r.attrs["l0"]
    fluid = r.kind == 0
    y0 = r.position[0][fluid, 1]
    H = y0.max() + 0.5 * l0
    bottom = fluid.copy()
    bottom[fluid] = y0 < y0.min() + 0.5 * l0
    p = r.pressure[:, bottom].mean(axis=1)
    yb = r.position[:, bottom, 1].mean(axis=1)
    last = r.time > r.time[-1] - 1.0
    expected = 1000.0 * G * (H - yb[last]).mean()
    mean, std = p[last].mean(), p[last].std()
    # particle-scale noise (the checkerboard, which the row mean averages out): each bottom-row
    # particle against the mean of its two neighbours in the row, rms over the last second
    row = np.flatnonzero(bottom)
    row = row[np.argsort(r.position[0][row, 0])]
    pr = r.pressure[last][:, row]
    second = pr[:, 1:-1] - 0.5 * (pr[:, :-2] + pr[:, 2:])
    checker = float(np.sqrt((second ** 2).mean()) / mean)
    text = (f"bottom-row pressure over the last second: mean {mean:.1f} Pa vs rho g (H - y) = "
            f"{expected:.1f} Pa ({mean / expected - 1:+.2%}); std {std / mean:.2%} of the mean; "
            f"particle-scale noise (rms of p_i - (p_i-1 + p_i+1)/2) {checker:.2%} of the mean")
    write_report(results_dir, "hydrostatic.md", text)
    return r, mean, std, expected, checker


@pytest.mark.validation
def test_hydrostatic_mean_pressure_and_containment(hydrostatic):
    r, mean, std, expected, checker = hydrostatic
    fluid = r.kind == 0
    assert r.active[:, fluid].all()
    assert np.isfinite(r.position).all()
    x, y = r.position[:, fluid, 0], r.position[:, fluid, 1]
    assert x.min() > 0 and x.max() < 0.5 and y.min() > 0
    band("hydrostatic_mean", mean / expected - 1)


@pytest.mark.validation
def test_hydrostatic_pressure_noise(hydrostatic):
    r, mean, std, expected, checker = hydrostatic
    band("hydrostatic_noise", std / mean)
    band("hydrostatic_checkerboard", checker)


def _probe_from_frame(spec, l0, n0, r, k):
    """A probe's value from frame k, by its definition (pmps.io.probes), for the comparison."""
    x, p, kind, act = r.position[k], r.pressure[k], r.kind, r.active[k]
    px, py = spec["position"]
    if spec["quantity"] == "pressure":
        re = spec["radius"] * l0
        d = np.hypot(x[:, 0] - px, x[:, 1] - py)
        sel = act & (kind != 2) & (d < re)
        w = (1 - d[sel] / re) ** 2
        return float((w * p[sel]).sum() / w.sum()) if sel.any() else 0.0
    sel = (act & (kind == 0) & (np.abs(x[:, 0] - px) < l0) & (x[:, 1] >= py)
           & (r.number_density[k] >= 0.5 * n0))
    return float(x[sel, 1].max() + 0.5 * l0) if sel.any() else py


@pytest.mark.validation
def test_hydrostatic_gauges(hydrostatic, results_dir):
    """The case's gauges (sampled after every step): the pressure 0.2 m below the
    surface is rho g times its depth below the measured level, the level is the water's depth,
    and at every frame each gauge reads what its definition gives from the frame's particles."""
    import tomllib
    r = hydrostatic[0]
    g = r.probes
    case = tomllib.loads(r.attrs["case"])
    l0, n0 = r.attrs["l0"], r.attrs["n0"]
    assert set(g.values) == {"p_depth_0.2", "level_middle"}
    assert g.units == {"p_depth_0.2": "Pa", "level_middle": "m"}
    # one sample per step, the last with the last frame
    assert np.array_equal(g.step, np.arange(len(g.step))) and g.time[-1] == r.time[-1]
    last = g.time > g.time[-1] - 1.0
    level = g.values["level_middle"][last]
    p = g.values["p_depth_0.2"][last]
    expected = 1000.0 * G * (level.mean() - 0.1)
    write_report(results_dir, "hydrostatic_gauges.md",
                 f"gauges over the last second: level {level.mean():.4f} m (std {level.std():.1e} m) "
                 f"for 0.3 m; pressure at y = 0.1 m {p.mean():.1f} Pa (std {p.std() / p.mean():.2%}) "
                 f"vs rho g (level - y) = {expected:.1f} Pa ({p.mean() / expected - 1:+.2%})")
    assert abs(level.mean() - 0.3) < 0.5 * l0 and level.std() < 0.1 * l0
    band("gauge_level", level.mean() - 0.3)
    band("gauge_pressure", p.mean() / expected - 1)
    band("gauge_noise", p.std() / p.mean())
    at_frames = np.searchsorted(g.step, r.step)
    assert np.array_equal(g.step[at_frames], r.step)
    for spec in case["probe"]:
        probe = g.values[spec["name"]][at_frames]
        again = [_probe_from_frame(spec, l0, n0, r, k) for k in range(len(r.time))]
        assert np.allclose(probe, again, rtol=1e-12, atol=1e-9), spec["name"]


@pytest.fixture(scope="module")
def sloshing(background_runs):
    """cases/sloshing.toml: one period of sideways motion, then free sloshing to 4 s."""
    out = background_runs.wait("sloshing")
    with pmps.open(out) as r:
        return types.SimpleNamespace(kind=r.kind, time=r.times, position=r.series("position"),
                                     active=r.series("active"))


@pytest.mark.validation
def test_sloshing_first_mode_period(sloshing, results_dir):
    """After the forcing the water sloshes at the tank's first natural period. The centre of
    mass averages the particles' noise (in the still tank it wanders by 0.1-0.25 mm); a damped
    sinusoid fitted to it over 0.82-4 s gives the period. Measured: -1.6 % (2 ranks, A = 2 and
    4 mm), -2.7 % (1 rank, 4 mm), -3.0 % (6 mm, where the softening of a finite amplitude adds);
    the same code run again on 2026-12-21 -3.2 % (2 ranks) and -3.4 % (1 rank), round-off of
    another machine: the band (figures.toml) holds all of them. MPS damps the mode by 4-6 % of
    critical; the laminar boundary layers of water in a tank this size would give a few tenths
    of a percent."""
    from pmps.post.analysis import fit_damped_oscillation, sloshing_period
    r = sloshing
    fluid = r.kind == 0
    assert r.active[:, fluid].all()
    x_cm = r.position[:, fluid, 0].mean(axis=1)
    free = r.time > 0.82
    T1 = sloshing_period(0.5, 0.3, G)
    T, a, decay, rms = fit_damped_oscillation(r.time[free], x_cm[free], T1)
    zeta = decay / (2 * np.pi / T)
    write_report(results_dir, "sloshing.md",
                 f"sloshing, first mode: period {T:.4f} s against linear theory {T1:.4f} s "
                 f"({T / T1 - 1:+.2%}); centre-of-mass amplitude {a * 1e3:.2f} mm, decay "
                 f"{decay:.2f} 1/s (damping ratio {zeta:.1%}), fit residual {rms * 1e3:.3f} mm")
    assert rms < 0.1 * a                       # a clean oscillation, not noise
    band("sloshing_period", T / T1 - 1)
    assert 0.0 < zeta < 0.15


def test_tank_motion_body_force():
    """The tank at x = A (1 - cos w t) accelerates at A w^2 cos w t: in its frame the fluid
    feels minus that along x, and nothing once its cycles are over."""
    from pmps.io.case import load_case
    from pmps.io.geometry import build_particles
    from pmps.solver import Simulation
    from mpi4py import MPI
    from pmps.parallel.petsc import init
    init([])
    case = load_case(ROOT / "cases" / "sloshing.toml", ["physics.tank_cycles=2"])
    sim = Simulation(case, build_particles(case), MPI.COMM_SELF)
    A, T = 0.004, 0.82
    w = 2 * np.pi / T
    for t, expect in ((0.0, -A * w * w), (T / 4, 0.0), (T / 2, A * w * w), (1.5 * T, A * w * w),
                      (2 * T + 1e-9, 0.0), (10.0, 0.0)):
        f = sim.body_force(t)
        assert f[0] == pytest.approx(expect, abs=1e-12) and f[1] == -G
