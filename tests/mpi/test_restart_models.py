"""Restarts of every model on 2 ranks: a run stopped halfway and continued with --restart ends
where the uninterrupted run ends, to round-off. Surface tension (curvature model), two fluids,
the potential model, the moving tank (restarted mid-cycle) and a piston restarted mid-stroke
after crossing the slab cut. Also every restart error path, and the SIGTERM continuation
against the uninterrupted run.

Round-off grows from the restart on (particles are stored in another order, so sums are taken in
another order; tests/mpi/test_restart.py); the differences are the largest over the fluid [m,
m/s, of the peak pressure].
"""
import h5py
import numpy as np
import pytest

from conftest import PYTHON, ROOT, assert_one_error_line, pmps_env, run_batch, run_pmps
from pmps.io.output import read_frames

TIGHT = ["-ksp_rtol", "1e-12"]
# Measured after the restart (2 ranks before and after, solver tolerance 1e-12): 1e-17 to 5e-15 m,
# 4e-15 to 2e-13 m/s, 3e-14 to 8e-13 of the peak pressure. Bounds: 20 to 10^4 times those, and
# 10^8 times below what a restart that loses its pressures gives (1e-5 m, test_restart.py).
BOUNDS = (1e-13, 1e-11, 1e-10)

# case, overrides, restart time, end time, bounds (position [m], velocity [m/s], pressure [rel])
MODELS = {
    "surface_tension": ("ethanol_drop", ["output.interval=0.0005"], 0.001, 0.002, BOUNDS),
    "two_fluids": ("two_fluids", ["output.interval=0.02"], 0.02, 0.04, BOUNDS),
    "potential": ("sessile_drop", ["output.interval=0.001"], 0.001, 0.002, BOUNDS),
    "moving_tank": ("sloshing", ["output.interval=0.03"], 0.03, 0.06, BOUNDS),
    # a low piston (5 cm, under 15 cm of water) dragged along the floor at 3 m/s for 0.45 m
    # from t = 0: it starts behind the cut between the 2 slabs and is ahead of it at the
    # restart (t = 0.14 s, still moving; it stops at 0.15 s); water splashes out of the domain
    "piston_mid_stroke": ("piston", ["output.interval=0.02", "piston.0.start=0.0",
                                     "piston.0.velocity=[3.0,0.0]", "piston.0.origin=[0.25,0.0]",
                                     "piston.0.size=[0.04,0.05]", "piston.0.travel=0.45"],
                          0.14, 0.16, BOUNDS),
}


def _weights_at(frames, k):
    """The particles' cost weights by id (Simulation.weights) at frame k of `frames`, as one
    rank weighs them: from a list built at the frame's positions."""
    from mpi4py import MPI
    from pmps.io.geometry import build_particles
    from pmps.io.restart import restart_case
    from pmps.solver import Simulation
    case = restart_case(frames.path)
    sim = Simulation(case, build_particles(case), MPI.COMM_SELF)
    o = sim.owned
    o["position"][:] = frames.position[k][o["gid"]]
    o["active"][:] = frames.active[k][o["gid"]]
    sim._prepare()
    w = np.empty(sim.n_total)
    w[sim.owned["gid"]] = sim.weights()
    return w


def _runs(*runs):
    """pmps command lines on 2 ranks with the tight tolerance, in one batch."""
    return run_batch([args + TIGHT for args in runs], np=2, timeout=900)


@pytest.fixture(scope="module")
def every_model_run(tmp_path_factory):
    """Each model's uninterrupted run, its run to the restart time and the restart, all in one
    batch: name -> (full, part) output files."""
    runs, out = [], {}
    for name, (case, sets, t_restart, t_end, _) in MODELS.items():
        d = tmp_path_factory.mktemp(name)
        full, part = out[name] = d / "full.h5", d / "part.h5"
        common = ["run", f"cases/{case}.toml", "--quiet", "--set", *sets]
        runs += [common + ["--out", full, "--end-time", t_end],
                 common + ["--out", part, "--end-time", t_restart],
                 ["run", "--restart", part, "--end-time", t_end, "--quiet"]]
    _runs(*runs)
    return out


@pytest.fixture(params=list(MODELS))
def model_runs(request, every_model_run):
    name = request.param
    _, _, t_restart, _, bounds = MODELS[name]
    full, part = every_model_run[name]
    return name, read_frames(full), read_frames(part), t_restart, bounds


@pytest.mark.slow
def test_every_model_restarts_on_two_ranks(model_runs):
    name, a, b, t_restart, (tx, tu, tp) = model_runs
    assert np.allclose(a.time, b.time, atol=1e-12) and np.array_equal(a.step, b.step)
    k = int(np.argmin(np.abs(a.time - t_restart)))
    assert 0 < k < a.n_frames - 1
    for field in ("position", "velocity", "pressure", "active"):      # up to the restart: as is
        assert np.array_equal(getattr(a, field)[:k + 1], getattr(b, field)[:k + 1]), field
    assert np.array_equal(a.active[-1], b.active[-1])
    fluid = a.kind == 0
    dx = np.abs(a.position[-1] - b.position[-1])[fluid].max()
    du = np.abs(a.velocity[-1] - b.velocity[-1])[fluid].max()
    dp = np.abs(a.pressure[-1] - b.pressure[-1]).max() / np.abs(a.pressure[-1]).max()
    print(f"\n{name}: restart at t = {t_restart} s, differences at the end {dx:.1e} m, "
          f"{du:.1e} m/s, {dp:.1e} of the peak pressure")
    assert dx < tx and du < tu and dp < tp, (dx, du, dp)
    # the run moved: the comparison is not between two still states
    assert np.abs(a.velocity[-1][fluid]).max() > 1e-4          # [m/s]: the fluid moves
    solid = ~fluid
    with h5py.File(a.path, "r") as f:
        piston = f["particles/piston"][()]
    if name == "piston_mid_stroke":
        sel = piston >= 0
        # in both runs the piston is where its kinematics put it: 3 m/s x 0.14 s at the
        # restart, its whole travel (0.45 m) at the end
        assert np.allclose(a.position[k][sel, 0] - a.position[0][sel, 0], 0.42, atol=1e-12)
        assert np.allclose(a.position[-1][sel, 0] - a.position[0][sel, 0], 0.45, atol=1e-12)
        assert np.array_equal(a.position[-1][sel], b.position[-1][sel])
        assert (~a.active[-1]).any()                   # and water left the domain
        # it crossed the cut: the slabs balance the particles' cost weights (Simulation.weights,
        # from their list rows) to within 5 %, so the cut lies between the 45 % and 55 %
        # quantiles of x (a margin for the step's motion: the weights are the last list's); the
        # piston is wholly behind the first at t = 0, wholly ahead of the second at the restart
        def quantile(t, f):
            x, w = a.position[t][:, 0], _weights_at(a, t)
            o = np.argsort(x)
            return x[o][np.searchsorted(np.cumsum(w[o]), f * w.sum())]
        assert a.position[0][sel, 0].max() < quantile(0, 0.45)
        assert a.position[k][sel, 0].min() > quantile(k, 0.55)
    else:
        assert np.array_equal(a.position[-1][solid], b.position[-1][solid])


# ------------------------------------------------------------------ restart errors
@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    """Two-step outputs of the dam break and the piston case (one rank, one batch), to be
    spoilt by the tests."""
    d = tmp_path_factory.mktemp("bad")
    out = {case: d / f"{case}.h5" for case in ("dam_break", "piston")}
    run_batch([["run", f"cases/{case}.toml", "--out", path, "--quiet", "--max-steps", "2"]
               for case, path in out.items()], np=1)
    return out


def _spoilt(short_runs, tmp_path, case, spoil):
    import shutil
    path = tmp_path / f"{case}.h5"
    shutil.copyfile(short_runs[case], path)
    with h5py.File(path, "r+") as f:
        spoil(f)
    return path


def _no_frame(f):
    for name in ("time", "step"):
        f["frames/" + name].resize(0, axis=0)


def _no_slip(f):
    del f["particles/slip"]


def _no_velocity(f):
    del f["frames/velocity"]


RESTART_ERRORS = [
    ("no complete frame", "dam_break", _no_frame, [], "no complete frame"),
    ("no slip flags", "dam_break", _no_slip, [], "/particles/slip"),
    ("no velocities", "dam_break", _no_velocity, [], "/frames/velocity"),
    ("other fluids", "dam_break", None, ["BRINE"], "its fluids are"),
    ("fewer pistons", "piston", None, ["NO_PISTON"], "more pistons than the case"),
]


@pytest.fixture(scope="module")
def restart_errors(short_runs, tmp_path_factory):
    """what -> the result of each restart below on 2 ranks, all in one batch."""
    runs = []
    for what, case, spoil, extra, _ in RESTART_ERRORS:
        tmp_path = tmp_path_factory.mktemp("spoilt")
        path = _spoilt(short_runs, tmp_path, case, spoil) if spoil else short_runs[case]
        if extra == ["BRINE"]:                     # the dam break with its water renamed
            brine = tmp_path / "brine.toml"
            text = (ROOT / "cases" / "dam_break.toml").read_text()
            brine.write_text(text.replace("fluids.water", "fluids.brine")
                             .replace('fluid = "water"', 'fluid = "brine"'))
            extra = [brine]
        if extra == ["NO_PISTON"]:
            text = (ROOT / "cases" / "piston.toml").read_text()
            start = text.index("[[piston]]")
            end = text.index("[[wall]]", start)
            nopiston = tmp_path / "no_piston.toml"
            nopiston.write_text(text[:start] + text[end:])
            extra = [nopiston]
        runs.append(["run", *extra, "--restart", path])
    done = run_batch(runs, np=2, timeout=300, check=False)
    return {what: r for (what, *_), r in zip(RESTART_ERRORS, done)}


@pytest.mark.parametrize("what, case, spoil, extra, expect", RESTART_ERRORS)
def test_every_restart_error_is_one_line_exit_2(restart_errors, what, case, spoil, extra, expect):
    r = restart_errors[what]
    assert_one_error_line(r, expect)
    assert r.stderrs[1] == ""


# ------------------------------------------------------------------ SIGTERM
@pytest.mark.slow
def test_sigterm_continuation_is_the_uninterrupted_run(tmp_path):
    """Stopped by SIGTERM mid-interval on 2 ranks and continued on 2 to the next output time:
    the same state as the run never stopped (the step sequence is unchanged: the signal only
    ends the step under way). Measured 3e-13 m; bounds those of test_restart.py."""
    import signal
    import subprocess
    import time
    sets = ["--set", "output.interval=0.02"]
    out = tmp_path / "t.h5"
    cmd = ["mpiexec", "--quiet", "-n", "2", PYTHON, "-m", "pmps", "run", "cases/dam_break.toml",
           "--out", str(out), "--end-time", "5"] + sets + TIGHT
    proc = subprocess.Popen(cmd, cwd=ROOT, env=pmps_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    xmf = out.with_suffix(".xmf")
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None:
        if xmf.exists() and xmf.read_text().count("<Time ") >= 3:
            break
        time.sleep(0.05)
    assert proc.poll() is None
    time.sleep(0.3)                                         # well inside an output interval
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=180)
    a = read_frames(out)
    t_stop = a.time[-1]
    next_output = 0.02 * (np.floor(t_stop / 0.02 + 1e-9) + 1)
    run_pmps(["run", "--restart", out, "--end-time", f"{next_output:.6f}", "--quiet"] + TIGHT, np=2,
             timeout=300)
    ref = tmp_path / "ref.h5"
    run_pmps(["run", "cases/dam_break.toml", "--out", ref, "--end-time", f"{next_output:.6f}",
              "--quiet"] + sets + TIGHT, np=2, timeout=300)
    b, c = read_frames(out), read_frames(ref)
    assert b.step[-1] == c.step[-1] and b.time[-1] == pytest.approx(c.time[-1], abs=1e-12)
    assert np.array_equal(b.active[-1], c.active[-1])
    assert np.abs(b.position[-1] - c.position[-1]).max() < 1e-10
    assert np.abs(b.velocity[-1] - c.velocity[-1]).max() < 1e-8
    assert np.abs(b.pressure[-1] - c.pressure[-1]).max() < 1e-7 * np.abs(c.pressure[-1]).max()
