"""The dam break of Lobovsky et al. (2014, J. Fluids Struct. 48:407-434), H = 0.3 m, against the
measured pressures on the downstream wall (cases/dam_break_lobovsky.toml; the data and their
sources in tests/reference/lobovsky_2014_h300_sensors.csv and lobovsky_2014_h300_curves.csv).

One run on the validations' ranks (1; conftest.BackgroundRuns), to t* = t sqrt(g/H) = 5.6 (the case's end is t* = 6; the last measure, the
noise to t* = 5.5 about a 20 ms running mean, needs 10 ms past it). Per sensor (gauges at the
sensors' centres, their averaging the particles whose patch meets the 4.2 mm sensor): the arrival of the impact (the
1 ms running mean first at p* = p/(rho g H) = 0.1), the peak of the 1 ms running mean in the
impact (t* up to 3.5) against the median and 2.5-97.5 % percentiles of the measured peaks, the
20 ms running mean at t* = 4 and 5 against the measured curve there, and the step-to-step noise
(the standard deviation of the gauge about its 20 ms running mean over t* in [3.5, 5.5], as a
fraction of its mean there).

How the bounds were set. The case was run on 1 and 2 ranks, and once more on 2 ranks with the
domain's top raised (one spray particle was lost through it at t = 0.66 s): the runs part after
the impact (round-off grows in the breaking flow; they take different time steps), so the spread
of the three is the run-to-run scatter of each measure. A bound is the largest of the runs'
distances from the measurement plus twice that scatter, rounded up to the next 0.01 (in t*, or as a fraction);
only measures whose scatter is small beside that distance are bounded (sensor 1's arrival and
quasi-static mean); the rest are in the table (docs/validation.md). What a smooth pressure would give (pressure within 10 % at t* = 4 and 5, noise at most
10 %, the 1 ms peak at sensor 1 within a factor 1.5 of the measured median) does not hold with
today's pressure and is a strict xfail.
"""
import math

import numpy as np
import pytest

from conftest import ROOT, VALIDATION_RANKS, run_pmps, validation_ranks, write_report
from pmps.post.analysis import arrival_time, gauge_noise, load_reference, running_mean
from pmps.io.output import read_frames, read_probes

G = 9.81
H = 0.3                      # [m] initial column height
RHO = 1000.0                 # [kg/m^3] the case's water
T_SCALE = math.sqrt(H / G)   # [s]: t* = t / T_SCALE
END_T_STAR = 5.6
RHO_G_H_EXPERIMENT = 997.0 * G * H / 100.0   # [mbar]: Table 2's peaks as p*
SENSORS = ["sensor_1", "sensor_2", "sensor_3", "sensor_4"]
REF = ROOT / "tests" / "reference"

# Bounds (rule in the module docstring). Measured on 2 ranks / 1 rank with the domain's top at
# 1.0 m, and on 2 ranks as shipped (top at 1.6 m, where no spray is lost; the same to t = 0.66 s):
# sensor 1's arrival 2.561 / 2.559 / 2.560 against 2.408 (0.15 late); its mean p* over t*
# 3.5-5.5 0.578 / 0.584 / 0.572 against 0.593 (-2.5 / -1.5 / -3.5 %, scatter 2.1 %). The arrival
# moves by more than those three runs showed: on another machine of the same kind the same code
# gives 2.574 on 2 ranks (before and after the dimension-generic kernels) and 2.549 on 1 rank,
# so its scatter is 0.025 and the bound 0.166 + 3 x 0.025.
ARRIVAL_BOUND = 0.24         # [t*] |arrival - measured| at sensor 1
QUASI_STATIC_BOUND = 0.08    # relative: sensor 1's mean p* over t* in [3.5, 5.5] against the curve's
PEAK_FACTOR = 1.5            # issue 13's target: sensor 1's 1 ms peak within this factor of the measured median


def sensor_measures(t_star, p_star):
    """arrival, 1 ms peak, p* at t* = 4 and 5 (20 ms running means), noise over [3.5, 5.5] and
    mean over [3.5, 5.5] of one gauge's record (t* and p* per step)."""
    ms = 1e-3 / T_SCALE                                   # 1 ms in t*
    p1 = running_mean(t_star, p_star, 1 * ms)
    p20 = running_mean(t_star, p_star, 20 * ms)
    t_arr = arrival_time(t_star, p1, 0.1)
    impact = (t_star >= t_arr) & (t_star <= 3.5)
    quasi = (t_star >= 3.5) & (t_star <= 5.5)
    return {"arrival": t_arr,
            "peak_1ms": float(p1[impact].max()),
            "peak_step": float(p_star[impact].max()),
            "p4": float(np.interp(4.0, t_star, p20)),
            "p5": float(np.interp(5.0, t_star, p20)),
            "noise": gauge_noise(t_star, p_star, 20 * ms, (3.5, 5.5)),
            "mean_quasi": float(p_star[quasi].mean())}


RUN = ["run", "cases/dam_break_lobovsky.toml", "--quiet", "--end-time", repr(END_T_STAR * T_SCALE)]
# the run starts with the session (conftest.BackgroundRuns), on the validations' ranks
BACKGROUND = {"lobovsky": {"lobovsky": (80, RUN)}}


@pytest.fixture(scope="module")
def lobovsky(background_runs, results_dir):
    return _measure_lobovsky(background_runs.wait("lobovsky"), results_dir, "dam_break_lobovsky.md",
                             VALIDATION_RANKS)


def _measure_lobovsky(out, results_dir, report, ranks):
    """The records and measures the tests read, of a run written to `out` on `ranks` ranks; its
    table written to results_dir/report."""
    probes = read_probes(out)
    frames = read_frames(out, fields=("position", "velocity", "pressure", "active"))
    t_star = probes.time / T_SCALE
    measures = {name: sensor_measures(t_star, probes.values[name] / (RHO * G * H))
                for name in SENSORS}
    ref = load_reference(REF / "lobovsky_2014_h300_sensors.csv")
    curves = load_reference(REF / "lobovsky_2014_h300_curves.csv")
    rows = ["| sensor | y [mm] | arrival t* (measured) | 1 ms peak p* | single-step peak p* "
            "| measured peak p*: median (2.5-97.5 %) | p* at t* = 4 (measured) "
            "| p* at t* = 5 (measured) | noise 3.5-5.5 |",
            "|---|---|---|---|---|---|---|---|---|"]
    for k, name in enumerate(SENSORS):
        m = measures[name]
        peak = [ref[c][k] / RHO_G_H_EXPERIMENT
                for c in ("peak_median_mbar", "peak_p2.5_mbar", "peak_p97.5_mbar")]
        rows.append(f"| {k + 1} | {ref['y_mm'][k]:.0f} | {m['arrival']:.2f} ({ref['t_arrival'][k]:.2f}) "
                    f"| {m['peak_1ms']:.2f} | {m['peak_step']:.2f} "
                    f"| {peak[0]:.2f} ({peak[1]:.2f}-{peak[2]:.2f}) "
                    f"| {m['p4']:.2f} ({ref['p_t4'][k]:.2f}) | {m['p5']:.2f} ({ref['p_t5'][k]:.2f}) "
                    f"| {m['noise']:.0%} |")
    sel = (curves["sensor"] == 1) & (curves["t_star"] >= 3.5) & (curves["t_star"] <= 5.5)
    curve_quasi = float(curves["p_star"][sel].mean())
    rows.append(f"\nl0 = {frames.attrs['l0'] * 1000:.1f} mm, {ranks} rank(s), to t* = {t_star[-1]:.2f}. "
                f"Sensor 1, mean p* over t* 3.5-5.5: {measures['sensor_1']['mean_quasi']:.3f} "
                f"(digitised curve: {curve_quasi:.3f}).")
    write_report(results_dir, report, rows)
    return {"probes": probes, "frames": frames, "t_star": t_star, "measures": measures,
            "ref": ref, "curve_quasi": curve_quasi}


def _ran_whole_and_sane(r):
    """The run reached its end, kept every fluid particle and stayed finite (an explanation, or
    None)."""
    f = r["frames"]
    fluid = f.kind == 0
    if r["t_star"][-1] < END_T_STAR - 0.01:
        return f"the run stopped at t* = {r['t_star'][-1]:.2f}"
    if not f.active[:, fluid].all():
        return f"{int((~f.active[-1][fluid]).sum())} fluid particles left the domain"
    for field in ("position", "velocity", "pressure"):
        if not np.isfinite(getattr(f, field)).all():
            return f"non-finite {field}"
    if not all(np.isfinite(v).all() for v in r["probes"].values.values()):
        return "non-finite gauge samples"
    return None


def _assert_arrivals(r):
    """Sensor 1's arrival within ARRIVAL_BOUND of the measured one; the sensors reached in order."""
    arrival = np.array([r["measures"][name]["arrival"] for name in SENSORS])
    assert abs(arrival[0] - r["ref"]["t_arrival"][0]) < ARRIVAL_BOUND, arrival
    assert np.all(np.diff(arrival) > 0), arrival


def _assert_quasi_static(r):
    """Sensor 1's mean p* over t* in [3.5, 5.5] within QUASI_STATIC_BOUND of the curve's."""
    simulated, measured = r["measures"]["sensor_1"]["mean_quasi"], r["curve_quasi"]
    assert abs(simulated / measured - 1) < QUASI_STATIC_BOUND, (simulated, measured)


def _peak_ratio(r):
    """Sensor 1's 1 ms peak over the measured median peak."""
    return r["measures"]["sensor_1"]["peak_1ms"] / (r["ref"]["peak_median_mbar"][0]
                                                     / RHO_G_H_EXPERIMENT)


@pytest.mark.validation
def test_lobovsky_run_completes_keeps_particles_finite(lobovsky):
    assert _ran_whole_and_sane(lobovsky) is None, _ran_whole_and_sane(lobovsky)


@pytest.mark.validation
def test_lobovsky_impact_arrives_when_measured(lobovsky):
    """The impact at sensor 1 (its 1 ms mean first at p* = 0.1) within ARRIVAL_BOUND of the
    measured curve's, and the sensors reached in the measured order, 1, 2, 3, 4 from the floor
    up, as the jet climbs the wall. The higher sensors' arrivals are in the table, not bounded:
    after the first impact the runs part (1 and 2 ranks: 0.06, 0.07 and 0.18 apart at sensors
    2, 3 and 4)."""
    _assert_arrivals(lobovsky)


@pytest.mark.validation
def test_lobovsky_quasi_static_pressure_at_the_lowest_sensor(lobovsky):
    """Sensor 1's mean p* over t* in [3.5, 5.5] (the water piled against the wall after the
    run-up fell back) within QUASI_STATIC_BOUND of the digitised measured curve's mean there."""
    _assert_quasi_static(lobovsky)


@pytest.mark.validation
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="gauge noise 50-70 % of the mean; the pressure is not yet smooth")
def test_lobovsky_meets_issue_13_bounds(lobovsky):
    """The targets of a smooth pressure, at this resolution: at t* = 4 and 5 each sensor within 10 % of the
    measurement, its noise over 3.5-5.5 at most 10 % of its mean, and sensor 1's 1 ms peak within
    a factor 1.5 of the measured median peak. A run that did not complete, lost particles or went
    non-finite fails outright (pytest.fail is not the AssertionError this xfail expects)."""
    problem = _ran_whole_and_sane(lobovsky)
    if problem:
        pytest.fail(problem)
    m, ref = lobovsky["measures"], lobovsky["ref"]
    for k, name in enumerate(SENSORS):
        assert abs(m[name]["p4"] / ref["p_t4"][k] - 1) <= 0.10, (name, m[name]["p4"])
        assert abs(m[name]["p5"] / ref["p_t5"][k] - 1) <= 0.10, (name, m[name]["p5"])
        assert m[name]["noise"] <= 0.10, (name, m[name]["noise"])
    ratio = _peak_ratio(lobovsky)
    assert 1 / PEAK_FACTOR <= ratio <= PEAK_FACTOR, m["sensor_1"]["peak_1ms"]


# twice the resolution, in the validation command (./run.sh validate): 28,800 fluid particles,
# about 10 min on 2 ranks; the gauges' radius for the same 4.2 mm sensor (the case file's comment)
FINE = ("particles.spacing=0.0025",) + tuple(f"probe.{k}.radius=1.07" for k in range(4))


@pytest.mark.validation
@pytest.mark.fine
def test_fine_lobovsky_at_twice_the_resolution(tmp_path, results_dir):
    """l0 = 2.5 mm: the run completes, keeps its particles and stays finite; sensor 1's arrival
    within ARRIVAL_BOUND of the measured one and the sensors reached from the floor up; sensor
    1's quasi-static mean within QUASI_STATIC_BOUND of the curve's; and sensor 1's 1 ms peak
    within the factor PEAK_FACTOR of the measured median, which the 5 mm run misses (measured
    2026-12-21: 1.11 times the median at 2.5 mm, 1.60 at 5 mm). The noise and the other sensors
    are in the table (results/tests/dam_break_lobovsky_fine.md): the noise is 54-63 %, as at 5 mm."""
    out = tmp_path / "dam_break_lobovsky_fine.h5"
    ranks = validation_ranks(2)
    run_pmps(RUN + ["--out", out, "--set", *FINE], np=ranks, timeout=3600)
    r = _measure_lobovsky(out, results_dir, "dam_break_lobovsky_fine.md", ranks)
    assert r["frames"].attrs["l0"] == pytest.approx(0.0025)
    problem = _ran_whole_and_sane(r)
    assert problem is None, problem
    _assert_arrivals(r)
    _assert_quasi_static(r)
    ratio = _peak_ratio(r)
    assert 1 / PEAK_FACTOR <= ratio <= PEAK_FACTOR, ratio
