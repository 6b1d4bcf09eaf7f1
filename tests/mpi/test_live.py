"""The live view (pmps run --live): the headless PNG, the bounded gather, the window, and Ctrl-C."""
import os
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest

from conftest import PYTHON, ROOT, assert_one_error_line, pmps_env, run_batch, run_pmps

CASE = "cases/dam_break.toml"


def _headless_env():
    env = pmps_env()
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    return env


def _valid_png(path):
    """The file's bytes as an image: a PNG whose pixels decode, of a sane size (None when it is
    not there at this instant)."""
    from PIL import Image
    try:
        data = open(path, "rb").read()
    except FileNotFoundError:
        return None
    import io
    img = Image.open(io.BytesIO(data))
    img.verify()                               # raises on a truncated or damaged file
    img = Image.open(io.BytesIO(data))
    img.load()
    assert img.format == "PNG" and img.size[0] == 800 and 300 < img.size[1] < 2000, img.size
    rgb = np.asarray(img.convert("RGB"))
    assert rgb.std() > 5                        # a picture, not a blank
    return data


@pytest.mark.slow   # a run long enough for the PNG to be replaced: 6 s
def test_headless_png_rewritten_during_a_run_on_two_ranks(tmp_path):
    """Without a display the picture replaces results/CASE.live.png: a viewer polling it sees it
    change at least three times during the run, and a whole, valid image every time."""
    out = tmp_path / "db.h5"
    png = tmp_path / "db.live.png"
    cmd = ["mpiexec", "--quiet", "-n", "2", PYTHON, "-m", "pmps", "run", CASE, "--out", str(out),
           "--end-time", "0.06", "--live", "--every", "4", "--quiet"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=_headless_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    versions, seen_xmf = [], []
    deadline = time.time() + 300
    while proc.poll() is None and time.time() < deadline:
        data = _valid_png(png)
        if data is not None and (not versions or data != versions[-1]):
            versions.append(data)
        xmf = out.with_suffix(".xmf")
        if xmf.exists():
            seen_xmf.append(xmf.read_text().count("<Time "))
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stdout + stderr
    assert "live view in" in stdout and str(png) in stdout
    assert len(versions) >= 3, f"the PNG changed {len(versions)} times"
    assert not list(tmp_path.glob(".*.tmp"))          # no temporary file left behind
    # the run's file and its .xmf went on in step meanwhile
    import pmps
    with pmps.open(out) as r:
        assert r.n_frames == 7
    assert seen_xmf == sorted(seen_xmf) and 0 < seen_xmf[0] and seen_xmf[-1] <= 7
    assert out.with_suffix(".xmf").read_text().count("<Time ") == 7


@pytest.mark.skipif(shutil.which("mpiexec") is None, reason="no mpiexec")
def test_gather_is_bounded_and_exact_on_three_ranks():
    r = subprocess.run(["mpiexec", "--quiet", "-n", "3", PYTHON, str(ROOT / "tests" / "mpi" / "mpi_live.py"),
                        "120001", "10000"], cwd=ROOT, env=pmps_env(), capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("ok")]
    assert line, r.stdout
    _, rows, stride = line[0].split()
    assert int(stride) == 13 and int(rows) <= 10000      # ceil(120001 / 10000)


def test_stride_and_pick():
    from pmps.post.live import MAX_PARTICLES, pick
    gid = np.arange(10, 40)
    active = gid != 20
    assert list(gid[pick(gid, active, 5)]) == [10, 15, 25, 30, 35]
    assert MAX_PARTICLES == 50_000


def _xvfb():
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("Xvfb is not installed (Debian: apt-get install xvfb): no display to test "
                    "the window on")
    display = f":{90 + os.getpid() % 9}"
    proc = subprocess.Popen([xvfb, display, "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    if proc.poll() is not None:
        pytest.skip("Xvfb did not start")
    return proc, display


def test_window_keys_and_closing_it(tmp_path):
    """With a display: a window; keys switch the colouring and the vectors; closing the window
    ends the live view, not the run (which then also runs on 2 ranks with a window)."""
    pytest.importorskip("tkinter")
    xvfb, display = _xvfb()
    try:
        env = pmps_env() | {"DISPLAY": display}
        r = subprocess.run([PYTHON, str(ROOT / "tests" / "mpi" / "live_window.py")], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "ok" in r.stdout.split(), r.stdout + r.stderr
        assert "pmps: live view closed; the run goes on" in r.stdout
        out = tmp_path / "w.h5"
        env_run = subprocess.run(["mpiexec", "--quiet", "-n", "2", PYTHON, "-m", "pmps", "run", CASE,
                                  "--out", str(out), "--end-time", "0.02", "--live", "--quiet"],
                                 cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
        assert env_run.returncode == 0, env_run.stdout + env_run.stderr
        assert "live view in a window" in env_run.stdout
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)


def _in_the_loop(png, proc, timeout=300):
    """Wait until the live PNG has been replaced once after the start's picture: the run is
    in its time loop (where the signal handlers are)."""
    deadline = time.time() + timeout
    first = None
    while time.time() < deadline and proc.poll() is None:
        try:
            stat = png.stat()
        except FileNotFoundError:
            stat = None
        if stat is not None:
            key = (stat.st_ino, stat.st_mtime_ns)
            if first is None:
                first = key
            elif key != first:
                return True
        time.sleep(0.02)
    return False


@pytest.mark.slow   # OpenMPI's kill timer: 6 s of waiting by design
def test_ctrl_c_writes_the_state_and_the_run_restarts(tmp_path):
    """Ctrl-C reaches mpiexec (the ranks run in process groups of their own), which sends the
    ranks SIGTERM: each finishes its step, the state becomes one more frame, the run stops with
    one line, and --restart continues it. Without mpiexec the process gets SIGINT itself."""
    out = tmp_path / "c.h5"
    cmd = ["mpiexec", "--quiet", "-n", "2", PYTHON, "-m", "pmps", "run", CASE, "--out", str(out),
           "--end-time", "5", "--live", "--every", "3", "--quiet"]
    # mpiexec turns Ctrl-C into SIGTERM to the ranks and kills them this many seconds later
    # (OpenMPI's default: 1 s): time to finish the step and write the state (docs/running.md).
    # It waits twice this long even when the ranks are done (10 s made the test 20 s longer);
    # a 20k step and its frame take well under 1 s
    env = dict(_headless_env(), OMPI_MCA_odls_base_sigkill_timeout="3")
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    assert _in_the_loop(tmp_path / "c.live.png", proc), proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)                 # the terminal's Ctrl-C
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode != 0, stdout + stderr
    assert "pmps: stopped: SIGTERM at step" in stderr and "Traceback" not in stdout + stderr, \
        stdout + stderr
    import pmps
    with pmps.open(out) as r:
        n0, t_stop = r.n_frames, r.times[-1]
        assert n0 >= 2 and r.steps[-1] > r.steps[-2], (r.times, r.steps)
    end = 0.01 * (np.floor(t_stop / 0.01 + 1e-9) + 1)      # the next output time (0.01 s)
    run_pmps(["run", "--restart", out, "--end-time", repr(end), "--quiet"])
    with pmps.open(out) as r:
        assert r.n_frames == n0 + 1 and r.times[-1] == pytest.approx(end, abs=1e-12), r.times
    # one process, no mpiexec: SIGINT itself
    single = tmp_path / "s.h5"
    proc = subprocess.Popen([PYTHON, "-m", "pmps", "run", CASE, "--out", str(single),
                             "--end-time", "5", "--live", "--every", "3", "--quiet"], cwd=ROOT,
                            env=_headless_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert _in_the_loop(tmp_path / "s.live.png", proc), proc.communicate()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signal.SIGINT, stdout + stderr
    assert "pmps: stopped: SIGINT (Ctrl-C) at step" in stderr and "Traceback" not in stderr, \
        stdout + stderr
    with pmps.open(single) as r:
        assert r.n_frames >= 2 and r.steps[-1] > r.steps[-2], (r.times, r.steps)


BAD_OPTIONS = [
    (["--vectors"], "--vectors is an option of the live view: add --live"),
    (["--every", "5"], "--every is an option of the live view"),
    (["--live", "--color-by", "density"], "--color-by must be one of pressure, speed, fluid, kind"),
    (["--live", "--every", "0"], "--every must be a positive number of steps"),
    (["--live", "--every", "3", "--interval", "1"], "--every and --interval: give one"),
]


@pytest.fixture(scope="module")
def bad_option_runs(tmp_path_factory):
    """The bad options below, in one batch on 2 ranks (conftest.run_batch), each with an
    output file of its own: {args: (result, output path)}."""
    d = tmp_path_factory.mktemp("live_bad")
    outs = [d / f"x{k}.h5" for k in range(len(BAD_OPTIONS))]
    runs = run_batch([["run", CASE, "--out", out] + args for out, (args, _) in zip(outs, BAD_OPTIONS)],
                     np=2, timeout=300, check=False)
    return {tuple(args): (r, out) for (args, _), r, out in zip(BAD_OPTIONS, runs, outs)}


@pytest.mark.parametrize("args, expect", BAD_OPTIONS)
def test_live_bad_options_one_line_exit_2(bad_option_runs, args, expect):
    r, out = bad_option_runs[tuple(args)]
    assert_one_error_line(r, expect)
    assert r.stderrs[1] == ""
    assert not out.exists()
