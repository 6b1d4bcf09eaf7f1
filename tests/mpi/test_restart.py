"""Restarts: a run continued from its output file goes on as if it had never stopped.

The continuation cannot be bit-identical: a restarted rank stores the particles of a cell in id
order, the running one in the order they came in, so sums are taken in another order. What is
left is round-off, grown over the steps since the restart (measured for the dam break over 20
steps: 2e-12 m in position, 4e-10 m/s in velocity, 2e-9 of the peak pressure). The bounds are
~50x that, and tests/restart_perturbed.py shows they catch a restart that loses a state: one
without its pressures is off by 1e-5 m, one whose velocities are off by one part in a million by
2e-8 m.
"""
import json

import h5py
import numpy as np
import pytest

from conftest import PYTHON, ROOT, assert_one_error_line, pmps_env, run_batch, run_pmps

CASE = "cases/dam_break.toml"
SETS = ["--set", "output.interval=0.02"]
FIELDS = ("position", "velocity", "pressure", "number_density", "active")
POSITION_TOL = 1e-10       # [m] (l0 = 10 mm)
VELOCITY_TOL = 1e-8        # [m/s]
PRESSURE_TOL = 1e-7        # of the peak pressure


def _read(path):
    from pmps.io.output import read_frames
    return read_frames(path)


def _differences(a, b):
    """Largest differences of the last frames of two runs: position [m], velocity [m/s],
    pressure (relative to the peak)."""
    return (float(np.abs(a.position[-1] - b.position[-1]).max()),
            float(np.abs(a.velocity[-1] - b.velocity[-1]).max()),
            float(np.abs(a.pressure[-1] - b.pressure[-1]).max() / np.abs(a.pressure[-1]).max()))


def _assert_continues(a, b):
    dx, du, dp = _differences(a, b)
    assert b.step[-1] == a.step[-1] and b.time[-1] == pytest.approx(a.time[-1], abs=1e-12)
    assert np.array_equal(a.active[-1], b.active[-1])
    assert dx < POSITION_TOL and du < VELOCITY_TOL and dp < PRESSURE_TOL, (dx, du, dp)


@pytest.fixture(scope="module")
def one_rank_runs(tmp_path_factory):
    """The runs on one rank that the tests below start from, in one batch (conftest.run_batch):
    name -> output file.
      full: the coarse dam break to t = 0.06 s (60 steps), frames every 0.02 s;
      part: the same run stopped at t = 0.04 s (step 40; tests take a copy);
      finished: to t = 0.01 s;
      options: to t = 0.01 s with -pc_type jacobi -ksp_rtol 1e-9, then restarted to 0.02 s
        with -ksp_rtol 1e-10;
      two_steps, no_pressure: 2 steps, the second without pressures (output.fields)."""
    d = tmp_path_factory.mktemp("restart")
    out = {name: d / f"{name}.h5" for name in ("full", "part", "finished", "options",
                                               "two_steps", "no_pressure")}
    run_batch([
        ["run", CASE, "--out", out["full"], "--quiet", "--end-time", "0.06"] + SETS,
        ["run", CASE, "--out", out["part"], "--quiet", "--end-time", "0.04"] + SETS,
        ["run", CASE, "--out", out["finished"], "--quiet", "--end-time", "0.01"],
        ["run", CASE, "--out", out["options"], "--quiet", "--end-time", "0.01", "-pc_type",
         "jacobi", "-ksp_rtol", "1e-9"],
        ["run", "--restart", out["options"], "--quiet", "--end-time", "0.02", "-ksp_rtol", "1e-10"],
        ["run", CASE, "--out", out["two_steps"], "--quiet", "--max-steps", "2"],
        ["run", CASE, "--out", out["no_pressure"], "--quiet", "--max-steps", "2",
         "--set", "output.fields=['position','velocity','active']"],
    ], np=1)
    return out


@pytest.fixture(scope="module")
def uninterrupted(one_rank_runs):
    """The coarse dam break to t = 0.06 s (60 steps) on one rank, frames every 0.02 s."""
    return _read(one_rank_runs["full"])


@pytest.fixture(scope="module")
def stopped_at_004(one_rank_runs):
    """The same run stopped at t = 0.04 s (step 40); tests take a copy."""
    return one_rank_runs["part"]


def _copy(src, dst):
    import shutil
    shutil.copyfile(src, dst)
    return dst


BAD_RESTARTS = ["missing", "fields", "spacing", "not_hdf5"]


@pytest.fixture(scope="module")
def restarts(tmp_path_factory, one_rank_runs):
    """The restarts of the tests below, from copies of one_rank_runs' files, in one batch per
    rank count (conftest.run_batch): name -> (result, the file(s) it wrote).
    On one rank:
      appends: the run stopped at 0.04 s, killed while writing its next frame (fields written,
        its time not yet), continued to 0.06 s into its own file;
      info: `pmps info` of the stopped run, its restart to 0.06 s, `pmps info` again;
    on two:
      ranks_1_2: the stopped run continued into a new file;
      in_place: the stopped run continued into its own file;
      bad_KIND: the restarts of BAD_RESTARTS, each refused."""
    d = tmp_path_factory.mktemp("restarts")
    part = one_rank_runs["part"]
    appends = _copy(part, d / "appends.h5")
    with h5py.File(appends, "r+") as f:
        for name in ("position", "velocity"):
            f["frames/" + name].resize(f["frames/" + name].shape[0] + 1, axis=0)
    info = _copy(part, d / "info.h5")
    a, info_before, _, info_after = run_batch([
        ["run", "--restart", appends, "--end-time", "0.06"],
        ["info", info],
        ["run", "--restart", info, "--end-time", "0.06", "--quiet"],
        ["info", info]], np=1)
    other, cont, in_place = _copy(part, d / "part.h5"), d / "cont.h5", _copy(part, d / "in_place.h5")
    bad = d / "bad.h5"
    bad.write_text("not a file of frames")
    refused = {"missing": (["run", "--restart", d / "none.h5"], "none.h5"),
               "fields": (["run", "--restart", one_rank_runs["no_pressure"]], "/frames/pressure"),
               "spacing": (["run", CASE, "--restart", one_rank_runs["two_steps"], "--set",
                            "particles.spacing=0.02"], "particles.spacing"),
               "not_hdf5": (["run", "--restart", bad], "bad.h5")}
    two = run_batch([
        ["run", CASE, "--restart", other, "--out", cont, "--quiet", "--end-time", "0.06"] + SETS,
        ["run", "--restart", in_place, "--quiet", "--end-time", "0.06"],
        *(refused[k][0] for k in BAD_RESTARTS)], np=2, timeout=600, check=False)
    for r in two[:2]:
        assert r.returncode == 0, r.stdout + r.stderr
    out = {"appends": (a, appends), "info": ((info_before, info_after), info),
           "ranks_1_2": (two[0], (other, cont)), "in_place": (two[1], in_place)}
    out.update({f"bad_{k}": (r, refused[k][1]) for k, r in zip(BAD_RESTARTS, two[2:])})
    return out


def test_restart_appends_to_the_file_and_continues_the_run(uninterrupted, restarts):
    """Killed while writing its next frame (fields written, its time not yet), continued."""
    r, part = restarts["appends"]
    assert "from t = 0.04 s to t = 0.06 s" in r.stdout
    a, b = uninterrupted, _read(part)
    assert np.allclose(b.time, [0.0, 0.02, 0.04, 0.06], atol=1e-12)
    for name in FIELDS:   # the frames of the first run are kept as they were
        assert np.array_equal(getattr(a, name)[:3], getattr(b, name)[:3]), name
    _assert_continues(a, b)
    history = json.loads(b.attrs["restarts"])
    assert len(history) == 1 and history[0]["step"] == 40
    assert history[0]["time"] == pytest.approx(0.04, abs=1e-12)
    assert "end = 1.0" in b.attrs["case"]      # the first run's attributes stay
    assert b.attrs["case"] == a.attrs["case"]
    assert part.with_suffix(".xmf").read_text().count("<Time ") == 4


@pytest.mark.parametrize("first, then", [pytest.param(2, 1, marks=pytest.mark.slow), (1, 2)])
def test_restart_on_another_number_of_ranks(request, tmp_path, uninterrupted, first, then):
    if first == 1:
        _, (part, cont) = request.getfixturevalue("restarts")["ranks_1_2"]
    else:
        part, cont = tmp_path / "part.h5", tmp_path / "cont.h5"
        run_pmps(["run", CASE, "--out", part, "--quiet", "--end-time", "0.04"] + SETS, np=first)
        run_pmps(["run", CASE, "--restart", part, "--out", cont, "--quiet", "--end-time", "0.06"]
                 + SETS, np=then)
    b = _read(cont)
    # a new file starts with the frame restarted from
    assert np.allclose(b.time, [0.04, 0.06], atol=1e-12) and list(b.step) == [40, 60]
    assert np.array_equal(b.kind, uninterrupted.kind) and np.array_equal(b.fluid, uninterrupted.fluid)
    assert len(_read(part).time) == 3          # the file restarted from is left alone
    if first == 1:
        # the same ranks as the uninterrupted run up to the restart: its state exactly (the
        # number density is recomputed, on other ranks: equal to round-off)
        for name in ("position", "velocity", "pressure", "active"):
            assert np.array_equal(getattr(b, name)[0], getattr(uninterrupted, name)[2]), name
    _assert_continues(uninterrupted, b)


@pytest.mark.parametrize("lose", ["pressure", pytest.param("velocity", marks=pytest.mark.slow)])
def test_the_comparison_catches_a_restart_that_loses_state(tmp_path, uninterrupted, stopped_at_004,
                                                          lose):
    """The control of the tests above: the same restart, with its pressures zeroed or its
    velocities off by 1e-6, is far outside their bounds."""
    import subprocess
    part = _copy(stopped_at_004, tmp_path / "part.h5")
    subprocess.run([PYTHON, str(ROOT / "tests" / "mpi" / "restart_perturbed.py"), str(part), lose, "0.06"],
                   cwd=ROOT, env=pmps_env(), check=True, capture_output=True, timeout=300)
    dx, du, dp = _differences(uninterrupted, _read(part))
    assert dx > 100 * POSITION_TOL and du > 100 * VELOCITY_TOL, (dx, du, dp)


@pytest.mark.mpi
def test_a_file_written_on_one_rank_is_extended_in_place_on_two(uninterrupted, restarts):
    """The run of one rank, continued into its own file on two: parallel HDF5 writes only
    chunks whose file space exists, so the writer allocates each chunk when a dataset is
    extended (the file of one rank otherwise leaves the new frame's chunks to the first write,
    and the two ranks' append fails and damages the file)."""
    _, part = restarts["in_place"]
    b = _read(part)
    assert list(b.step) == list(uninterrupted.step)
    _assert_continues(uninterrupted, b)


@pytest.mark.slow
def test_restart_with_pistons_on_two_ranks(tmp_path):
    """Pistons keep their prescribed motion through a restart (their home positions are
    recovered from the frame); 2 ranks before and after."""
    full, part = tmp_path / "full.h5", tmp_path / "part.h5"
    common = ["cases/piston.toml", "--quiet", "--set", "output.interval=0.05"]
    run_batch([["run"] + common + ["--out", full, "--end-time", "0.1"],
               ["run"] + common + ["--out", part, "--end-time", "0.05"],
               ["run", "--restart", part, "--end-time", "0.1", "--quiet"]], np=2)
    a, b = _read(full), _read(part)
    with h5py.File(part, "r") as f:
        piston = f["particles/piston"][()]
    assert (piston >= 0).sum() > 0
    sel = piston >= 0
    assert np.abs(a.position[-1][sel] - b.position[-1][sel]).max() < 1e-12
    assert np.abs(a.velocity[-1][sel] - b.velocity[-1][sel]).max() < 1e-12
    # the piston case's round-off grows faster (1 and 2 ranks differ by 1e-6 m after 0.1 s)
    fluid = a.kind == 0
    assert np.abs(a.position[-1][fluid] - b.position[-1][fluid]).max() < 1e-6


def test_restart_of_a_finished_run_has_nothing_to_do(tmp_path, one_rank_runs):
    """A real process (PETSc's report of unused options would come at its exit)."""
    out = _copy(one_rank_runs["finished"], tmp_path / "o.h5")
    r = run_pmps(["run", "--restart", out, "--end-time", "0.01"], np=2)
    assert "nothing to do" in r.stdout and "Option left" not in r.stdout + r.stderr
    assert len(_read(out).time) == 2


@pytest.mark.parametrize("kind", BAD_RESTARTS)
def test_bad_restart_one_message_exit_2_on_two_ranks(restarts, kind):
    r, expect = restarts[f"bad_{kind}"]
    assert_one_error_line(r, expect)
    assert r.stderrs[1] == ""


@pytest.mark.slow
def test_sigterm_writes_the_state_stops_and_the_run_continues(tmp_path):
    """A batch system's SIGTERM before its time limit: every rank finishes the step, the state
    goes into one more frame, the run stops (one line, no traceback), and --restart goes on."""
    import signal
    import subprocess
    import time
    out = tmp_path / "t.h5"
    cmd = ["mpiexec", "--quiet", "-n", "2", PYTHON, "-m", "pmps", "run", CASE, "--out", str(out),
           "--end-time", "5"] + SETS
    proc = subprocess.Popen(cmd, cwd=ROOT, env=pmps_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    xmf = out.with_suffix(".xmf")
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None:
        if xmf.exists() and xmf.read_text().count("<Time ") >= 3:   # rank 0 writes it per frame
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be signalled"
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=180)
    assert proc.returncode != 0
    assert "pmps: stopped: SIGTERM" in stderr and "Traceback" not in stdout + stderr, stderr
    a = _read(out)
    assert a.n_frames >= 4 and a.step[-1] > a.step[-2]
    # the frames before it lie on the output times; the last is where it stopped
    assert np.allclose(a.time[:-1], 0.02 * np.arange(a.n_frames - 1), atol=1e-12)
    next_output = 0.02 * (np.floor(a.time[-1] / 0.02 + 1e-9) + 1)
    run_pmps(["run", "--restart", out, "--end-time", f"{next_output:.6f}", "--quiet"])
    b = _read(out)
    assert b.n_frames == a.n_frames + 1 and b.time[-1] == pytest.approx(next_output, abs=1e-12)
    assert np.array_equal(b.position[:a.n_frames], a.position)


def test_info_tells_what_a_file_holds_and_where_a_restart_goes_on(restarts):
    (r, after), part = restarts["info"]
    assert "frames: 3, t = 0 ... 0.04 s, steps 0 ... 40" in r.stdout
    assert f"--restart {part}" in r.stdout and "continues from t = 0.04 s" in r.stdout
    assert "restarted at t = 0.04 s (step 40) on 1 rank" in after.stdout


def test_restart_keeps_the_runs_petsc_options_and_the_command_line_wins(one_rank_runs):
    """Run with -pc_type jacobi -ksp_rtol 1e-9, restarted with -ksp_rtol 1e-10 (one_rank_runs)."""
    options = json.loads(_read(one_rank_runs["options"]).attrs["restarts"])[0]["petsc_options"]
    assert "-pc_type jacobi" in options and "-ksp_rtol 1e-10" in options, options
    assert "1e-9" not in options


@pytest.mark.slow
def test_probes_go_on_through_a_restart(tmp_path):
    """The hydrostatic case's gauges every 5 ms: a restart drops samples taken after the frame
    it starts from (a run killed between them) and goes on with the same sampling."""
    from pmps.io.output import read_probes
    sets = ["--set", "output.interval=0.02", "output.probe_interval=0.005"]
    full, part = tmp_path / "full.h5", tmp_path / "part.h5"
    run_batch([["run", "cases/hydrostatic.toml", "--out", full, "--quiet", "--end-time", "0.06"] + sets,
               ["run", "cases/hydrostatic.toml", "--out", part, "--quiet", "--end-time", "0.04"] + sets],
              np=1)
    with h5py.File(part, "r+") as f:    # samples written after the last frame, then killed
        for name in f["probes"]:
            ds = f["probes/" + name]
            ds.resize(ds.shape[0] + 2, axis=0)
            ds[-2:] = 99.0
    run_pmps(["run", "--restart", part, "--end-time", "0.06", "--quiet"])
    a, b = read_probes(full), read_probes(part)
    assert np.allclose(a.time, 0.005 * np.arange(13), atol=1e-12)
    assert np.array_equal(a.time, b.time) and np.array_equal(a.step, b.step)
    for name, v in a.values.items():
        assert np.array_equal(v[:9], b.values[name][:9])         # up to the restart, as written
        assert np.allclose(v, b.values[name], rtol=1e-7, atol=1e-9), name
