"""Surface tension and several fluids: coarse and short runs, side by side on the validations'
ranks (conftest.BackgroundRuns).

Each test prints its comparison (see it with `./run.sh test -s tests/validation/test_surface_tension.py`)
and writes it to results/tests/.
"""
import math

import numpy as np
import pytest

from conftest import drop_laplace_error, write_report
from figures import band
from pmps.post.analysis import (block_standard_error, lamb_period, linear_fit, mode_amplitude,
                                 zero_crossings)
from pmps.io.output import read_frames

G = 9.81
SIGMA_ETHANOL, RHO_ETHANOL = 0.02361, 797.88
CIRCLE_SETTLED = 0.05   # [s]: from here the circular drop's inside pressure is averaged


def case_run(name, *sets, end=None):
    """`pmps run` arguments (without --out) of cases/NAME.toml with `--set` overrides."""
    args = ["run", f"cases/{name}.toml", "--quiet"]
    if end is not None:
        args += ["--end-time", end]
    if sets:
        args += ["--set", *sets]
    return args


DROPS_IN_LIQUID = [([], "equal densities"),
                   (["fluids.B.density=1200"], "outer liquid 1.2 times denser"),
                   (["fluids.A.density=1200"], "drop 1.2 times denser")]

# The runs start with the session, side by side (conftest.BackgroundRuns), on the validations'
# ranks: {fixture: {label: (CPU seconds, for the order; arguments)}}; the sessile drops' below
BACKGROUND = {
    "ethanol": {"ethanol_drop": (5, case_run("ethanol_drop", end=0.021))},
    "circular": {"circular_drop": (12, case_run("circular_drop", "particles.spacing=0.0002"))},
    "potential_drop": {"circular_drop_potential": (
        2, case_run("circular_drop", "particles.spacing=0.0002",
                    "method.surface_tension_model=potential", end=0.01))},
    "layered": {"layered_tank": (10, case_run("layered_tank", "particles.spacing=0.2/24", end=1.3))},
    "melt": {"melt_into_water": (5, case_run("melt_into_water", "particles.spacing=0.005", end=0.3))},
    "drops_in_liquid": {f"drop_in_liquid_{k}": (5, case_run("drop_in_liquid", *sets, end=0.02))
                        for k, (sets, _) in enumerate(DROPS_IN_LIQUID)},
}


def frames(background_runs, label):
    return read_frames(background_runs.wait(label))


@pytest.fixture(scope="module")
def ethanol(background_runs):
    """The square drop of Gudemenko et al. (2016) with 30 x 30 particles (l0 = 0.1 mm, the case's) to t = 0.021 s."""
    return frames(background_runs, "ethanol_drop")


@pytest.fixture(scope="module")
def circular(background_runs):
    """The still circular drop, R = 2 mm, l0 = 0.2 mm (316 particles), to 0.2 s (the case's end)."""
    return frames(background_runs, "circular_drop")


@pytest.fixture(scope="module")
def potential_drop(background_runs):
    """The circular drop held by the potential model, to 0.01 s."""
    return frames(background_runs, "circular_drop_potential")


@pytest.fixture(scope="module")
def layered(background_runs):
    """Water under kerosene, l0 = 0.2/24 m (288 particles per layer), to 1.3 s: the slopes are
    averaged over 1 s, as the still-water test averages its bottom pressure (the slopes of 0.1 s
    windows scatter by +-10-25 %; over 0.3-0.8 s they were -3.4 % and +3.0 %)."""
    return frames(background_runs, "layered_tank")


@pytest.fixture(scope="module")
def melt(background_runs):
    """Tin into water at l0 = 5 mm to t = 0.3 s (the melt is in the pool by then)."""
    return frames(background_runs, "melt_into_water")


@pytest.fixture(scope="module")
def drops_in_liquid(background_runs):
    """The three drops in liquid of DROPS_IN_LIQUID, by label, to 0.02 s."""
    return {label: frames(background_runs, f"drop_in_liquid_{k}")
            for k, (_, label) in enumerate(DROPS_IN_LIQUID)}


@pytest.mark.validation
def test_square_drop_oscillates_with_lambs_mode_4_period(ethanol, results_dir):
    r = ethanol
    fluid = r.kind == 0
    R = 0.003 / math.sqrt(math.pi)
    expected = lamb_period(4, SIGMA_ETHANOL, RHO_ETHANOL, R)
    a4 = mode_amplitude(r.position[:, fluid], r.active[:, fluid], n=4)
    cross = zero_crossings(r.time, a4)
    period = 2 * np.diff(cross).mean() if len(cross) >= 2 else float("nan")
    k16 = int(np.argmin(abs(r.time - 0.016)))
    lines = ["| t [ms] | a4 |", "|---|---|"]
    lines += [f"| {t * 1e3:.1f} | {a:+.3f} |" for t, a in zip(r.time[::2], a4[::2])]
    lines.append("\nzero crossings of the cos 4theta mode [ms]: "
                 + ", ".join(f"{c * 1e3:.2f}" for c in cross))
    lines.append(f"period {period * 1e3:.2f} ms vs Lamb's mode 4 {expected * 1e3:.2f} ms "
                 f"(R = {R * 1e3:.4f} mm): {period / expected - 1:+.1%}")
    lines.append(f"a4 at t = {r.time[k16]:.4f} s: {a4[k16]:+.3f} (> 0: a diamond)")
    write_report(results_dir, "ethanol_drop_period.md", "\n".join(lines))
    assert abs(expected - 0.0104) < 0.0001
    assert a4[0] < 0                       # a square to start with
    assert len(cross) >= 3
    band("ethanol_drop_period", period / expected - 1)
    assert a4[k16] > 0                     # the paper's figure at 0.016 s: a diamond


@pytest.mark.validation
def test_square_drop_keeps_its_particles(ethanol):
    fluid = ethanol.kind == 0
    assert ethanol.active[:, fluid].all()
    speed = np.hypot(*ethanol.velocity[:, fluid].T)
    assert speed.max() < 1.0                 # mode-4 velocities are ~0.3 m/s


@pytest.mark.validation
def test_circular_drop_laplace_pressure(circular, results_dir):
    r = circular
    l0 = r.attrs["l0"]
    fluid = r.kind == 0
    # R of the circle of the particles' area; the pressure more than 4 l0 inside, averaged from
    # CIRCLE_SETTLED on: the drop's pressure oscillates for tens of ms (over 5-20 ms its mean is
    # +4 % with a standard error of 9 %)
    error = drop_laplace_error(results_dir, "circular_drop_laplace.md", r.time, r.position,
                               r.pressure, fluid, l0, SIGMA_ETHANOL, CIRCLE_SETTLED)
    assert r.active[:, fluid].all()
    band("laplace_circular_drop", error)


@pytest.mark.validation
def test_circular_drop_pressure_potential_model(potential_drop, results_dir):
    """Kondo et al.'s potential holds the drop; its MPS pressure inside carries, besides
    Laplace's sigma/R, the potential's cohesion: an internal pressure P_int = C l0 x (the
    lattice's virial, `pmps.physics.surface_tension.potential.potential_virial`), 1.7 sigma/l0 at re = 4 l0, which the
    pressure balances in the bulk. Measured (2 ranks, l0 = 0.2 mm, 1-10 ms): 209.2 Pa =
    P_int 197.2 Pa + 12.0 Pa against sigma/R = 11.8 Pa; the frames scatter by 24.7 Pa (standard
    deviation, 10 frames). Bound: p - P_int is sigma/R within three standard errors of the
    frames' mean (23 Pa); and the run completes, keeps its particles and stays finite."""
    from pmps.physics.surface_tension.potential import potential_virial
    from pmps.io.case import load_case
    from pmps.physics.surface_tension.potential import pair_coefficients
    r = potential_drop
    l0 = r.attrs["l0"]
    fluid = r.kind == 0
    R = math.sqrt(fluid.sum() * l0 * l0 / math.pi)
    assert r.time[-1] == pytest.approx(0.01)
    assert r.active[:, fluid].all() and np.isfinite(r.position).all() and np.isfinite(r.pressure).all()
    pin = np.array([r.pressure[k][fluid][np.hypot(*(r.position[k][fluid]
                    - r.position[k][fluid].mean(0)).T) < R - 4 * l0].mean()
                    for k in range(1, len(r.time))])
    case = load_case("cases/circular_drop.toml", ["particles.spacing=0.0002"])
    re = case.data["method"]["re_surface_tension"]
    C = pair_coefficients(case, case.fluid_names, l0, re)[0, 0]
    p_int = C * l0 * potential_virial(re)            # the cohesion's tension, as a pressure
    write_report(results_dir, "circular_drop_potential.md",
                 f"potential model, circular drop: pressure inside {pin.mean():.1f} Pa (frames' "
                 f"spread {pin.std():.1f} Pa), internal pressure of the potential {p_int:.1f} Pa, "
                 f"difference {pin.mean() - p_int:+.1f} Pa vs sigma/R = {SIGMA_ETHANOL / R:.2f} Pa")
    assert p_int > 0
    assert abs(pin.mean() - p_int - SIGMA_ETHANOL / R) < 3 * 24.7 / math.sqrt(len(pin))


# ----------------------------------------------------------------------------------------------
# Contact angle with a wall (potential model, Young's equation at walls)
# ----------------------------------------------------------------------------------------------
SESSILE = {
    60.0: (),
    90.0: (),
    # a non-wetting drop needs half the case's time step: at 1e-5 s the potential's noise lifts
    # particles off it (in 2 of 4 runs to 0.2 s, 52-120 of 358)
    120.0: ("time.dt_max=5e-6",),
}


# each drop on one rank, in the variant too: a drop of 358 particles gains nothing from a second
# rank (bench/results.md: at 1152 particles a step on 2 ranks takes longer than on 1); the
# 120-degree drop (as many steps as the other two together) first
BACKGROUND["sessile_drops"] = {
    f"sessile_drop_{angle:g}": (85 if sets else 45,
                                case_run("sessile_drop", f"fluids.water.contact_angle={angle}", *sets), 1)
    for angle, sets in SESSILE.items()}


@pytest.fixture(scope="module")
def sessile_drops(background_runs):
    """The three drops of the test below: angle -> frames."""
    return {angle: read_frames(background_runs.wait(f"sessile_drop_{angle:g}"))
            for angle in SESSILE}


@pytest.mark.validation
@pytest.mark.parametrize("angle", list(SESSILE))
def test_sessile_drop_contact_angle(sessile_drops, results_dir, angle):
    """A half-disc of radius 15 l0 on the floor spreads (or draws back) to a circular cap whose
    apparent contact angle (`analysis.sessile_drop_angle`: a circle fitted to the outline more
    than 2 l0 above the wall surface y = 0, theta = arccos(-h/R)), time-averaged over 100-200 ms,
    once the spreading has ended, is the prescribed one within 15 degrees, the model's accuracy;
    the drop stays on the floor and keeps its particles.

    Which angle a run settles at changes with round-off (the contact line wanders between
    nearby states): over runs on 1-3 ranks, with dt_max 1 % smaller and with the floor 8, 16 or
    32 mm long, 60 deg gave 47.0-55.2 (9 runs, mean 50.0), 90 deg 93.4-100.6 (11, mean 96.4),
    120 deg 123.5-129.3 (4, mean 127): the model pushes angles away from 90 deg. The mean over
    30-80 ms, which this test used before with a 10-degree bound, caught a 60-degree drop
    still spreading (53.9-56.3 deg in those runs) and passed by chance."""
    from pmps.post.analysis import sessile_drop_angle
    r = sessile_drops[angle]
    l0 = r.attrs["l0"]
    fluid = r.kind == 0
    rows = []
    for k, t in enumerate(r.time):
        p = r.position[k][fluid & r.active[k]]
        m = sessile_drop_angle(p, l0)
        rows.append((t, m["theta"], m["left"], m["right"], p[:, 1].min()))
    late = [row for row in rows if row[0] >= 0.1 - 1e-9]
    theta = float(np.mean([row[1] for row in late]))
    sd = float(np.std([row[1] for row in late]))
    left = float(np.mean([row[2] for row in late]))
    right = float(np.mean([row[3] for row in late]))
    lines = [f"sessile drop, contact angle {angle:g} deg, l0 = {l0 * 1e3:g} mm",
             "| t [ms] | theta [deg] | contact line left, right [mm] |", "|---|---|---|"]
    lines += [f"| {t * 1e3:.0f} | {th:.1f} | {a * 1e3:+.3f}, {b * 1e3:+.3f} |"
              for t, th, a, b, _ in rows[::3]]
    lines.append(f"\ntime-averaged (t >= 100 ms) angle {theta:.1f} deg (sd {sd:.1f}) vs {angle:g} deg; "
                 f"contact line {left * 1e3:+.3f} .. {right * 1e3:+.3f} mm (width "
                 f"{(right - left) * 1e3:.3f} mm); {int(r.active[-1][fluid].sum())} of "
                 f"{int(fluid.sum())} particles active")
    write_report(results_dir, f"sessile_drop_angle_{angle:g}.md", "\n".join(lines))
    assert r.active[:, fluid].all()
    assert max(row[4] for row in rows) < l0          # the drop never leaves the floor
    assert abs(theta - angle) < 15.0


# ----------------------------------------------------------------------------------------------
# Interfacial tension between two liquids (curvature model)
# ----------------------------------------------------------------------------------------------
SIGMA_AB = 0.02    # cases/drop_in_liquid.toml


def _laplace_jump(r, t_from):
    """Time mean (t >= t_from) of the mean pressure in the drop's core (more than 3 l0 inside)
    less that of the outer liquid more than 3 l0 from the interface and from the walls, and the
    radius of the circle of the drop's area."""
    l0 = r.attrs["l0"]
    names = list(r.attrs["fluid_names"])
    a = (r.kind == 0) & (r.fluid == names.index("A"))
    b = (r.kind == 0) & (r.fluid == names.index("B"))
    R = math.sqrt(a.sum() * l0 * l0 / math.pi)
    half = 0.005                                   # the box's inner half-width [m]
    rows = []
    for k, t in enumerate(r.time):
        c = r.position[k][a].mean(axis=0)
        core = np.hypot(*(r.position[k][a] - c).T) < R - 3 * l0
        pb = r.position[k][b]
        far = (np.hypot(*(pb - c).T) > R + 3 * l0) & (np.abs(pb).max(axis=1) < half - 3 * l0)
        rows.append((t, r.pressure[k][a][core].mean() - r.pressure[k][b][far].mean()))
    late = [d for t, d in rows if t >= t_from]
    return float(np.mean(late)), R, rows


@pytest.mark.validation
@pytest.mark.parametrize("label", [label for _, label in DROPS_IN_LIQUID])
def test_drop_in_liquid_laplace_pressure(drops_in_liquid, results_dir, label):
    """A circular drop of A at rest in B (closed box, no gravity), R = 10 l0: the pressure
    jump p_A - p_B is Laplace's sigma_AB / R, time-averaged over 8-20 ms. Measured (2 ranks):
    +4.1 % (equal densities), -0.2 % (outer liquid denser), +12.1 % (drop denser: a bias of
    the denser drop not found yet; +11 % to +13 % for windows from 5 or 10 ms); the standard
    errors of these means are 1-2 %, and the jump swings with the drop's slow oscillation (with
    equal densities +13 % over 20-50 ms, -0.2 % over 50-80 ms). With the outer liquid denser the
    interface goes unstable after 37 ms (docs/validation.md), so the window ends at 20 ms. Bands:
    tests/validation/figures.toml (the rank-count variant sets their width, docs/validation.md),
    and the run completes, keeps its particles and stays finite."""
    r = drops_in_liquid[label]
    a = r.kind == 0
    assert r.time[-1] == pytest.approx(0.02)
    assert r.active[:, a].all() and np.isfinite(r.position).all() and np.isfinite(r.pressure).all()
    jump, R, rows = _laplace_jump(r, 0.008)
    expected = SIGMA_AB / R
    lines = [f"drop in liquid, {label}", "| t [ms] | p_A - p_B [Pa] |", "|---|---|"]
    lines += [f"| {t * 1e3:.1f} | {d:.2f} |" for t, d in rows[::2]]
    error = block_standard_error([d for t, d in rows if t >= 0.008])
    lines.append(f"\ntime-averaged (t >= 8 ms) jump {jump:.2f} Pa vs sigma_AB/R = {expected:.2f} Pa "
                 f"(R = {R * 1e3:.3f} mm): {jump / expected - 1:+.1%} (standard error of the mean, "
                 f"from 4 blocks: {error / expected:.1%})")
    write_report(results_dir, f"drop_in_liquid_laplace_{label.split()[0]}.md", "\n".join(lines))
    band(f"drop_in_liquid_{label.split()[0]}", jump / expected - 1)


def _layers(r):
    names = list(r.attrs["fluid_names"])
    return names.index("water"), names.index("kerosene")


@pytest.mark.validation
def test_layered_tank_hydrostatic_slopes(layered, results_dir):
    r = layered
    l0 = r.attrs["l0"]
    iw, ik = _layers(r)
    last = r.time >= 0.3
    rows = []
    for name, idx, rho in (("kerosene (upper)", ik, 800.0), ("water (lower)", iw, 1000.0)):
        sel = r.fluid == idx
        y0 = r.position[0][sel, 1]
        x0 = r.position[0][sel, 0]
        # interior of the layer: 2 l0 away from its top and bottom, 3 l0 from the walls (at t = 0)
        inner = (y0 > y0.min() + 2 * l0) & (y0 < y0.max() - 2 * l0) & (x0 > 3 * l0) & (x0 < 0.2 - 3 * l0)
        ids = np.flatnonzero(sel)[inner]
        y = r.position[last][:, ids, 1].ravel()
        p = r.pressure[last][:, ids].ravel()
        slope, _ = linear_fit(y, p)
        rows.append((name, -slope, rho * G, -slope / (rho * G) - 1))
    lines = ["| layer | -dp/dy [Pa/m] | rho g [Pa/m] | error |", "|---|---|---|---|"]
    lines += [f"| {n} | {s:.1f} | {e:.1f} | {err:+.2%} |" for n, s, e, err in rows]
    lines.append("(least-squares slope of p(y) over 0.3 s <= t <= 1.3 s, interior particles of each layer)")
    write_report(results_dir, "layered_tank_slopes.md", "\n".join(lines))
    band("layered_slope_kerosene", rows[0][3])
    band("layered_slope_water", rows[1][3])


@pytest.mark.validation
def test_layered_tank_interface_stays_flat(layered, results_dir):
    """The interface height in 6 columns of the tank, each from the water's area in it
    (count x l0^2 / column width): within l0 of each other and of 0.1 m at every frame."""
    r = layered
    l0 = r.attrs["l0"]
    iw, _ = _layers(r)
    water = r.fluid == iw
    edges = np.linspace(0.0, 0.2, 7)
    worst = (0.0, 0.0, 0.0)
    for k in range(len(r.time)):
        x = r.position[k][water, 0]
        counts, _ = np.histogram(x, edges)
        h = counts * l0 * l0 / np.diff(edges)
        spread, offset = h.max() - h.min(), np.abs(h - 0.1).max()
        if max(spread, offset) > max(worst[1:]):
            worst = (r.time[k], spread, offset)
    write_report(results_dir, "layered_tank_interface.md",
           f"interface heights in 6 columns: largest spread {worst[1] / l0:.2f} l0, largest "
           f"departure from 0.1 m {worst[2] / l0:.2f} l0 (at t = {worst[0]:.2f} s)")
    assert worst[1] < l0 and worst[2] < l0


def _counts_conserved(r):
    for idx, name in enumerate(r.attrs["fluid_names"]):
        sel = r.fluid == idx
        assert sel.any()
        counts = r.active[:, sel].sum(axis=1)
        assert (counts == sel.sum()).all(), f"{name}: {counts.min()} of {sel.sum()} active"


@pytest.mark.validation
def test_mass_and_count_of_every_fluid_conserved_layered(layered):
    _counts_conserved(layered)     # one particle is one mass rho l0^2: counts are masses


@pytest.mark.validation
def test_mass_and_count_of_every_fluid_conserved_melt(melt):
    _counts_conserved(melt)


@pytest.mark.validation
def test_melt_into_water_runs_to_its_end(melt, results_dir):
    r = melt
    fluid = r.kind == 0
    assert abs(r.time[-1] - 0.3) < 1e-9
    assert np.isfinite(r.position).all() and np.isfinite(r.pressure).all()
    speed = np.hypot(*r.velocity[-1][fluid].T)
    assert speed.max() < 5.0                 # no blow-up: free fall from 4 cm gives ~1 m/s
    names = list(r.attrs["fluid_names"])
    tin = r.fluid == names.index("tin")
    assert r.position[-1][tin, 1].mean() < 0.1     # the melt is in the pool (depth 0.1 m)
    write_report(results_dir, "melt_into_water.md",
                 f"molten tin into water at t = {r.time[-1]:.2f} s: the melt's mean height "
                 f"{r.position[-1][tin, 1].mean() * 100:.2f} cm, fastest particle {speed.max():.2f} m/s, "
                 f"largest pressure over the run {r.pressure[:, fluid].max() / 1e3:.2f} kPa")
    band("melt_height", r.position[-1][tin, 1].mean())
    band("melt_fastest", speed.max())
    band("melt_pressure_max", r.pressure[:, fluid].max())
