"""SPHERIC benchmark test 2 (Kleefsman et al. 2005, J. Comput. Phys. 206:363-393; the MARIN
dam break against a box on the floor) in 3D, against the measured water heights H1-H4 and the
pressures P1, P3, P5, P7 (cases/dam_break_obstacle_3d.toml; the data and their sources in
tests/reference/kleefsman_2005_water_heights.csv and kleefsman_2005_pressures.csv).

One coarse run, l0 = 0.05 m and dt_max = 2 ms (5280 fluid particles, 28136 in all; the box
3 x 8 x 3 lattice steps, its front face at x = 0.80 m, its top at 0.15 m), to t = 1.5 s: the surge, its impact on the box and on the far wall, the water over the box's top.
Compared, with the same operations on the record of pmps's gauges (every 1 ms) and on the
measured one (the 5 ms rows of the reference files):

- the front's arrival at H3 (0.504 m ahead of the water) and at H2 (beyond the box): the first
  time the height reaches 0.05 m (one particle layer at this l0, the gauge counting only
  particles with half the lattice's number density), in s;
- the rms of (pmps - measured) height over 0 <= t <= 1.5 s at each of H1-H4, in m;
- P1's arrival (5 ms running mean first at 2000 Pa), in s, and its impact peak (the largest
  5 ms running mean in the 0.1 s after arrival), relative;
- the mean pressure at P1 and P3 (the box's face) over 0.6 <= t <= 1.5 s, after the impact, and
  at P5 and P7 (its top, taken together) over 1.2 <= t <= 1.5 s, relative.

The water in the experiment is released by lifting a door; pmps releases it at once, and
still its front lags the measured one at this resolution. The bands are
docs/validation.md's rule (recorded value, half-width max(3 x the 2-rank / 1-rank scatter, the
figure's resolution)); the figures are in tests/validation/figures.toml and its table.
"""
import numpy as np
import pytest

from conftest import ROOT, write_report
from figures import band
from pmps.io.output import read_frames, read_probes
from pmps.post.analysis import arrival_time, load_reference, running_mean

REF = ROOT / "tests" / "reference"
L0 = 0.05                    # [m] the test's spacing (the case ships l0 = 0.04 m)
DT_MAX = 0.002               # [s] (the case: 1 ms)
END = 1.5                    # [s]
N_FLUID = 24 * 20 * 11       # the water block on the l0 = 0.05 m lattice
LEVEL = 0.05                 # [m] arrival threshold of the height gauges
P_ARRIVAL = 2000.0           # [Pa] arrival threshold of P1's 5 ms running mean
WINDOW = 0.005               # [s] pressure running-mean window
HEIGHT_WINDOW = (0.0, END)   # [s] rms of the height difference
FACE_WINDOW = (0.6, END)     # [s] mean at P1, P3
TOP_WINDOW = (1.2, END)      # [s] mean at P5, P7
TANK = ((0.0, 3.22), (0.0, 1.0), (0.0, 1.6))   # [m] inside of the tank, up to the domain's top


def pressure_measures(t, p1, p3, p5, p7):
    """P1's arrival and impact peak, the window means of P1, P3 and (P5 + P7)/2 of one record."""
    m1 = running_mean(t, p1, WINDOW)
    t_arr = arrival_time(t, m1, P_ARRIVAL)
    impact = (t >= t_arr) & (t <= t_arr + 0.1)
    face = (t >= FACE_WINDOW[0]) & (t <= FACE_WINDOW[1])
    top = (t >= TOP_WINDOW[0]) & (t <= TOP_WINDOW[1])
    return {"P1_arrival": t_arr, "P1_peak": float(m1[impact].max()),
            "P1_mean": float(p1[face].mean()), "P3_mean": float(p3[face].mean()),
            "top_mean": float(0.5 * (p5[top] + p7[top]).mean())}


# the run starts with the session (conftest.BackgroundRuns), on the validations' ranks
BACKGROUND = {"spheric": {"spheric": (47, [
    "run", "cases/dam_break_obstacle_3d.toml", "--quiet", "--set", f"particles.spacing={L0}",
    "--set", f"time.dt_max={DT_MAX}", "--set", "output.interval=0.5", "--end-time", str(END)])}}


@pytest.fixture(scope="module")
def spheric(background_runs):
    out = background_runs.wait("spheric")
    probes = read_probes(out)
    frames = read_frames(out, fields=("position", "velocity", "pressure", "active"))
    return probes, frames


@pytest.mark.slow
@pytest.mark.validation
def test_spheric_obstacle_runs_and_keeps_its_water(spheric, results_dir):
    """The run reaches 1.5 s with every value finite; the water's particles are all there (no
    id lost or doubled between ranks) and stay inside the tank, save those counted leaving."""
    probes, f = spheric
    assert probes.time[-1] == pytest.approx(END, abs=1e-3)
    assert f.time[-1] == pytest.approx(END, abs=1e-3)
    fluid = f.kind == 0
    assert fluid.sum() == N_FLUID
    assert np.array_equal(np.sort(f.id), np.arange(len(f.id)))
    assert all(np.isfinite(v).all() for v in probes.values.values())
    active = f.active[-1] & fluid
    left = int(fluid.sum() - active.sum())
    for name in ("position", "velocity", "pressure"):
        assert np.isfinite(getattr(f, name)[-1][active]).all(), name
    x = f.position[-1][active]
    inside = np.ones(len(x), bool)
    for axis, (lo, hi) in enumerate(TANK):
        inside &= (x[:, axis] > lo) & (x[:, axis] < hi)
    write_report(results_dir, "spheric_obstacle_particles.md",
                 f"SPHERIC test 2 at l0 = {L0} m, t = {f.time[-1]:.3f} s: {fluid.sum()} fluid "
                 f"particles, {active.sum()} active, {left} left the domain, "
                 f"{(~inside).sum()} active outside the tank")
    assert inside.all()
    band("spheric_fluid_left", left / N_FLUID)


def compare(probes, results_dir):
    """The figures (pmps - measured) and the report's table of one run's gauges."""
    t = probes.time
    hm = load_reference(REF / "kleefsman_2005_water_heights.csv")
    pm = load_reference(REF / "kleefsman_2005_pressures.csv")
    th = hm["t_s"]
    rows = ["| measure | measured | pmps (l0 = 0.05 m) | pmps - measured |", "|---|---|---|---|"]
    fig = {}
    for g in ("H3", "H2"):
        a_m = arrival_time(th, hm[f"{g}_m"], LEVEL)
        a_p = arrival_time(t, probes.values[g], LEVEL)
        fig[f"{g}_arrival"] = a_p - a_m
        rows.append(f"| {g} arrival (height >= {LEVEL} m) [s] | {a_m:.3f} | {a_p:.3f} | "
                    f"{a_p - a_m:+.3f} |")
    sel = (th >= HEIGHT_WINDOW[0]) & (th <= HEIGHT_WINDOW[1])
    for g in ("H1", "H2", "H3", "H4"):
        h_p = np.interp(th[sel], t, probes.values[g])
        h_m = hm[f"{g}_m"][sel]
        rms = float(np.sqrt(((h_p - h_m) ** 2).mean()))
        fig[f"{g}_rms"] = rms
        rows.append(f"| {g} mean height over {HEIGHT_WINDOW[0]}-{HEIGHT_WINDOW[1]} s [m] | "
                    f"{h_m.mean():.3f} | {h_p.mean():.3f} | rms {rms:.3f} |")
    for tt in (0.25, 0.5, 0.75, 1.0, 1.25, 1.5):
        rows.append("| heights H1-H4 at t = %.2f s [m] | %s | %s | |" % (
            tt, " ".join(f"{np.interp(tt, th, hm[g + '_m']):.3f}" for g in ("H1", "H2", "H3", "H4")),
            " ".join(f"{np.interp(tt, t, probes.values[g]):.3f}" for g in ("H1", "H2", "H3", "H4"))))
    tp = pm["t_s"]
    meas = pressure_measures(tp, pm["P1_Pa"], pm["P3_Pa"], pm["P5_Pa"], pm["P7_Pa"])
    sim = pressure_measures(t, *(probes.values[n] for n in ("P1", "P3", "P5", "P7")))
    fig["P1_arrival"] = sim["P1_arrival"] - meas["P1_arrival"]
    rows.append(f"| P1 arrival (5 ms mean >= {P_ARRIVAL:.0f} Pa) [s] | {meas['P1_arrival']:.3f} | "
                f"{sim['P1_arrival']:.3f} | {fig['P1_arrival']:+.3f} |")
    for key, what in (("P1_peak", "P1 impact peak, 5 ms mean [Pa]"),
                      ("P1_mean", f"P1 mean over {FACE_WINDOW[0]}-{FACE_WINDOW[1]} s [Pa]"),
                      ("P3_mean", f"P3 mean over {FACE_WINDOW[0]}-{FACE_WINDOW[1]} s [Pa]"),
                      ("top_mean", f"(P5 + P7)/2 mean over {TOP_WINDOW[0]}-{TOP_WINDOW[1]} s [Pa]")):
        fig[key] = sim[key] / meas[key] - 1
        rows.append(f"| {what} | {meas[key]:.0f} | {sim[key]:.0f} | {fig[key]:+.1%} |")
    write_report(results_dir, "spheric_obstacle.md", rows)
    return fig


@pytest.fixture(scope="module")
def compared(spheric, results_dir):
    return compare(spheric[0], results_dir)


@pytest.mark.slow
@pytest.mark.validation
def test_spheric_obstacle_water_heights(compared):
    """H1-H4 against the measured heights: the front's arrival at H3 and H2, the rms difference
    at each gauge over the first 1.5 s (the figures and bands in docs/validation.md)."""
    for g in ("H3", "H2"):
        band(f"spheric_{g}_arrival", compared[f"{g}_arrival"])
    for g in ("H1", "H2", "H3", "H4"):
        band(f"spheric_{g}_rms", compared[f"{g}_rms"])


@pytest.mark.slow
@pytest.mark.validation
def test_spheric_obstacle_pressures(compared):
    """P1, P3 (the box's face) and P5, P7 (its top) against the measured pressures."""
    for key in ("P1_arrival", "P1_peak", "P1_mean", "P3_mean", "top_mean"):
        band(f"spheric_{key}", compared[key])
