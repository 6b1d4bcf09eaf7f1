"""Shared helpers: run pmps under mpiexec as a user would, read its output.

The suite is grouped by what a test needs: tests/unit (one process, no mpiexec: kernels,
operators, case files, geometry, output), tests/mpi (pmps under mpiexec: rank independence,
restarts, the command line, flows with analytic answers) and tests/validation (physics against
experiment and analysis, minutes of simulated flow). `./run.sh test --quick` runs tests/unit and
the tests/mpi tests not marked `slow` (under 2 minutes on 2 cores); `./run.sh test` runs all.
"""
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON = os.environ.get("PMPS_PYTHON", sys.executable)
# The validations' rank counts: 1 for the CI-sized ones (conftest.BackgroundRuns runs them side
# by side), 2 for the fine ones (./run.sh validate) and the shared dam break (the migration test
# reads it too). PMPS_RANK_VARIANT=1 swaps them: the rank-count variant from which
# docs/validation.md takes the scatter (its tables then go to results/tests/rank_variant/)
RANK_VARIANT = os.environ.get("PMPS_RANK_VARIANT", "") == "1"


def validation_ranks(usual):
    """A validation run's rank count: its usual one (1 or 2), or the other in the variant."""
    return 3 - usual if RANK_VARIANT else usual


VALIDATION_RANKS = validation_ranks(1)


def pytest_addoption(parser):
    parser.addoption("--quick", action="store_true",
                     help="the quick part: tests/unit and tests/mpi without the slow ones")
    parser.addoption("--fine", action="store_true",
                     help="also the fine validations (./run.sh validate): resolutions that CI "
                          "cannot afford")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: left out of --quick (long mpiexec runs)")


def _deselect(config, items, leave_out):
    """Drop the items for which leave_out(item) holds, reported as deselected."""
    keep, drop = [], []
    for item in items:
        (drop if leave_out(item) else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep


def pytest_collection_modifyitems(config, items):
    if not config.getoption("--fine"):
        _deselect(config, items, lambda item: item.get_closest_marker("fine") is not None)
    if config.getoption("--quick"):
        validation = ROOT / "tests" / "validation"
        _deselect(config, items, lambda item: item.get_closest_marker("slow") is not None
                  or validation in Path(str(item.fspath)).resolve().parents)
    # the tests that wait for background runs go last (a stable sort): the runs have the session
    items.sort(key=lambda item: bool(_background_of(item)))


def _background_of(item):
    """The background runs (conftest.BackgroundRuns) that the fixtures of a test declare."""
    declared = getattr(getattr(item, "module", None), "BACKGROUND", {})
    return [declared[name] for name in getattr(item, "fixturenames", ()) if name in declared]


def plain(text):
    """Text without terminal escape sequences (a library may print ESC[0m at exit)."""
    return re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", text)


def pmps_env():
    env = dict(os.environ)
    # the repository, and tests/ for the helper scripts' shared helper_result
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "tests"), env.get("PYTHONPATH", "")])
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    env.setdefault("OMPI_MCA_btl_vader_single_copy_mechanism", "none")
    # mpiexec binds rank 0 to core 0 in every job it starts, so runs started side by side
    # (the sessile drops) would share one core while the other stays idle
    env.setdefault("OMPI_MCA_hwloc_base_binding_policy", "none")
    # the suite's ranks share one machine: Open MPI's shared-memory transport (ob1 with vader);
    # probing for UCX's network transports first cost 0.25 s of every mpiexec's start
    env.setdefault("OMPI_MCA_pml", "ob1")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def run_pmps(args, np=1, timeout=600, check=True):
    """`mpiexec -n np python3 -m pmps ARGS`; returns the CompletedProcess."""
    cmd = ["mpiexec", "--quiet", "-n", str(np), PYTHON, "-m", "pmps"] + [str(a) for a in args]
    r = subprocess.run(cmd, cwd=ROOT, env=pmps_env(), capture_output=True, text=True, timeout=timeout)
    if check and r.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return r


class Batched:
    """One command line of a batch (run_batch), as a real process's result reads: returncode
    (the ranks' common exit code; their list where they differ), stdout and stderr (every
    rank's, rank 0's first); codes, stdouts and stderrs per rank."""

    def __init__(self, res):
        self.argv, self.codes = res["argv"], res["codes"]
        self.stdouts, self.stderrs = res["stdout"], res["stderr"]
        self.returncode = self.codes[0] if len(set(map(str, self.codes))) == 1 else self.codes
        self.stdout, self.stderr = "".join(self.stdouts), "".join(self.stderrs)


def run_batch(runs, np=2, timeout=900, check=True):
    """Several `pmps` command lines (argument lists) in one mpiexec on np ranks, one after the
    other in one process per rank (tests/mpi/mpi_runs.py): one start-up for all. Returns a
    Batched per command line; check: each must exit with 0."""
    import json
    import tempfile
    from helper_result import results
    runs = [[str(a) for a in argv] for argv in runs]
    with tempfile.TemporaryDirectory() as d:
        spec = Path(d) / "runs.json"
        spec.write_text(json.dumps(runs))
        cmd = ["mpiexec", "--quiet", "-n", str(np), PYTHON, str(ROOT / "tests" / "mpi" / "mpi_runs.py"),
               str(spec)]
        r = subprocess.run(cmd, cwd=ROOT, env=pmps_env(), capture_output=True, text=True,
                           timeout=timeout)
    done = [Batched(res) for res in results(r.stdout)]
    if r.returncode != 0 or len(done) != len(runs):
        raise AssertionError(f"{' '.join(cmd)} failed ({r.returncode}) after {len(done)} of "
                             f"{len(runs)} runs:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    for b in done:
        if check and b.returncode != 0:
            raise AssertionError(f"pmps {' '.join(b.argv)} on {np} rank(s) failed ({b.codes}):"
                                 f"\n{b.stdout}\n{b.stderr}")
    return done


def assert_one_error_line(r, expect, code=2):
    """A user error as pmps reports it: exit code `code`, one line on stderr (from one rank)
    starting "pmps: error:" and naming `expect`, no traceback."""
    assert r.returncode == code, r.stdout + r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("pmps: error:") and expect in lines[0], lines[0]
    assert "Traceback" not in r.stderr + r.stdout


# The background runs' priority. At nice 19 a 1-rank run beside a 2-rank test slows the test
# (by 10-110 %, measured on the 1k dam break) and takes part of its ranks' waiting time; under
# SCHED_IDLE (chrt --idle) it leaves the test alone but gets less done, and the whole suite took
# longer (471 s against 443 s from a fresh clone)
LOWEST_PRIORITY = ["nice", "-n", "19"]


class BackgroundRuns:
    """The `pmps run`s that fixtures need (the validations' and the sessile drops'), started as
    soon as the session's tests are collected, at the lowest CPU priority (LOWEST_PRIORITY), the
    costliest first, as many at a time as their ranks fit on the machine's cores.

    Why: these cases are small (300-7,000 fluid particles), and on two cores two one-rank runs
    side by side finish sooner than the same two runs one after the other on two ranks each
    (the Lobovsky dam break to 0.25 s: 19.7 s for two 1-rank runs at once, against 2 x 16.2 s
    on 2 ranks; 19 and 31 CPU-s a run). They take the cores that the rest of the suite leaves
    idle (pytest itself, mpiexec start-ups, one-process tests, a 2-rank test's waiting ranks; at
    a cost to the tests beside them, LOWEST_PRIORITY), and have both cores once tests/validation
    waits for them.

    A test module declares them as BACKGROUND = {fixture name: {label: (cost, pmps arguments
    without --out[, ranks])}} (cost: the run's CPU seconds, for the order; ranks: the
    validations' by default); the fixture calls `background_runs.wait(label)`, which returns
    the run's output file, and `background_runs.wall(label)` its wall time."""

    def __init__(self):
        self.dir = None
        self.queue, self.running, self.done = [], {}, {}
        self.specs, self.ranks, self.walls = {}, {}, {}
        self.lock = threading.Lock()
        self.thread = None
        try:
            self.cores = len(os.sched_getaffinity(0))
        except AttributeError:
            self.cores = os.cpu_count() or 2

    def add(self, runs):
        with self.lock:
            for label, spec in runs.items():
                cost, args, *ranks = spec
                if label not in self.specs:
                    self.specs[label] = args
                    self.ranks[label] = ranks[0] if ranks else VALIDATION_RANKS
                    self.queue.append((cost, label))
            self.queue.sort(key=lambda c: -c[0])
            self._start()
        if self.thread is None:
            # a finished run makes room for the next even while one long test holds pytest
            self.thread = threading.Thread(target=self._keep_going, daemon=True)
            self.thread.start()

    def _keep_going(self):
        while True:
            time.sleep(0.2)
            self.poll()

    def _start(self):
        """Start queued runs, the costliest first, while their ranks fit on the free cores (one
        run at least: a run of more ranks than cores starts alone)."""
        import tempfile
        while self.queue:
            busy = sum(self.ranks[label] for label in self.running)
            fits = [k for k, (_, label) in enumerate(self.queue)
                    if busy + self.ranks[label] <= self.cores]
            if not fits and self.running:
                return
            _, label = self.queue.pop(fits[0] if fits else 0)
            if self.dir is None:
                self.dir = Path(tempfile.mkdtemp(prefix="pmps-background-"))
            d = self.dir / label
            d.mkdir()
            cmd = [*LOWEST_PRIORITY, "mpiexec", "--quiet", "-n", str(self.ranks[label]),
                   PYTHON, "-m", "pmps",
                   *[str(a) for a in self.specs[label]], "--out", str(d / "out.h5")]
            log = open(d / "log.txt", "w+")
            proc = subprocess.Popen(cmd, cwd=ROOT, env=pmps_env(), stdout=log,
                                    stderr=subprocess.STDOUT)
            self.running[label] = (proc, log, d, time.monotonic())

    def poll(self):
        with self.lock:
            for label, (proc, log, d, start) in list(self.running.items()):
                if proc.poll() is not None:
                    self.walls[label] = time.monotonic() - start
                    log.seek(0)
                    self.done[label] = (proc.returncode, log.read(), d / "out.h5")
                    log.close()
                    del self.running[label]
            self._start()

    def wait(self, label, timeout=1800):
        if label not in self.specs:
            raise KeyError(f"{label}: no background run of that name was declared")
        end = time.monotonic() + timeout
        while label not in self.done:
            if time.monotonic() > end:
                raise AssertionError(f"background run {label} took more than {timeout} s")
            time.sleep(0.2)
            self.poll()
        code, log, out = self.done[label]
        assert code == 0, f"background run {label} ({' '.join(self.specs[label])}) failed ({code}):\n{log}"
        return out

    def wall(self, label):
        """The wall time of a finished run [s] (beside other runs and tests)."""
        return self.walls[label]

    def stop(self):
        import shutil
        with self.lock:
            self.queue.clear()
            for proc, log, _, _ in self.running.values():
                proc.kill()
                proc.wait()
                log.close()
            self.running.clear()
        if self.dir is not None:
            shutil.rmtree(self.dir, ignore_errors=True)


BACKGROUND = BackgroundRuns()


# What the suite runs, as cases and options, in two sets (2D, 3D) that compile every kernel
# signature the pmps runs of the suite use (the unit tests' own calls compile in pytest)
WARM_UP = {
    "2d": [("circular_drop",), ("drop_in_liquid",), ("sessile_drop",), ("hydrostatic",),
           ("dam_break", "method.laplacian=least_squares", "method.shifting=lind",
            "method.surface_detector=first_moment", "method.source=higher_order"),
           ("dam_break", "method.laplacian=higher_order", "method.shifting=optimized"),
           ("melt_into_water",), ("piston",), ("sloshing",), ("layered_tank",)],
    "3d": [("spherical_drop",), ("still_tank_3d",), ("dam_break_3d",), ("sloshing_3d",)],
}


def _compile_kernels_side_by_side(quick=False):
    """With an empty kernel cache (a fresh clone), compile the kernels before the tests start
    (pytest_collection_finish: when the selection has pmps runs, tests/mpi or tests/validation):
    two steps of each run of WARM_UP, the 2D set and the 3D set in two processes at once (about
    20 s; for --quick, whose runs use fewer kernels, the first run of each set). Otherwise a kernel compiles where it is first used, on every rank of that run and in
    the background runs beside it (in a fresh clone the suite took 465 s and 885 CPU-s, against
    422 s and 798 CPU-s with the cache warm). A failure here shows again in the tests, so it is
    not reported."""
    cache = os.environ.get("NUMBA_CACHE_DIR")
    if not cache or any(Path(cache).rglob("*.nbi")):
        return
    import json
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        procs = []
        for name, runs in WARM_UP.items():
            runs = runs[:1] if quick else runs
            spec = [["run", f"cases/{case}.toml", "--max-steps", "2", "--quiet",
                     "--out", str(Path(d) / f"{name}_{k}.h5")]
                    + [a for s in sets for a in ("--set", s)]
                    for k, (case, *sets) in enumerate(runs)]
            (Path(d) / f"{name}.json").write_text(json.dumps(spec))
            procs.append(subprocess.Popen(
                [PYTHON, str(ROOT / "tests" / "mpi" / "mpi_runs.py"), str(Path(d) / f"{name}.json")],
                cwd=ROOT, env=pmps_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        for proc in procs:
            try:
                proc.wait(timeout=600)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def pytest_collection_finish(session):
    """Start the background runs of the fixtures that the selected tests use (after the
    kernels are compiled, if the cache is empty)."""
    if session.config.option.collectonly:
        return
    # the warm-up is for the pmps processes of tests/mpi and tests/validation; a selection of
    # unit tests alone compiles what it uses in pytest's own process
    runners = [ROOT / "tests" / "mpi", ROOT / "tests" / "validation"]
    if any(d in Path(str(item.fspath)).resolve().parents for item in session.items for d in runners):
        _compile_kernels_side_by_side(quick=session.config.getoption("--quick"))
    for item in session.items:
        for runs in _background_of(item):
            BACKGROUND.add(runs)


def pytest_sessionfinish(session):
    BACKGROUND.stop()


@pytest.fixture(scope="session")
def background_runs():
    return BACKGROUND


@pytest.fixture(scope="session")
def results_dir():
    d = ROOT / "results" / "tests"
    if RANK_VARIANT:
        d = d / "rank_variant"
    d.mkdir(parents=True, exist_ok=True)
    return d


def write_report(results_dir, name, text):
    """A validation's comparison table (text, or its lines): to results/tests/NAME and to the
    terminal (-s)."""
    if not isinstance(text, str):
        text = "\n".join(text)
    (results_dir / name).write_text(text + "\n")
    print("\n" + text)


def drop_laplace_error(results_dir, name, time, position, pressure, fluid, l0, sigma, t_from):
    """A still drop's pressure more than 4 l0 inside (pmps.post.analysis.drop_inside_pressure: R
    of the particles' area or volume) against Laplace's (d - 1) sigma / R, time-averaged from
    t_from on. Writes its table (per frame; the mean with its block standard error) to
    results_dir/name and returns the mean's relative error."""
    import numpy as np
    from pmps.post.analysis import block_standard_error, drop_inside_pressure
    time = np.asarray(time)
    R, inside, mean = drop_inside_pressure(time, position, pressure, fluid, l0, t_from=t_from)
    standard_error = block_standard_error(inside[time >= t_from])
    factor = position.shape[-1] - 1
    expected = factor * sigma / R
    law = "sigma/R" if factor == 1 else f"{factor} sigma/R"
    lines = ["| t [ms] | p inside [Pa] |", "|---|---|"]
    lines += [f"| {t * 1e3:.0f} | {p:.2f} |" for t, p in zip(time, inside)]
    lines.append(f"\ntime-averaged (t >= {t_from * 1e3:.0f} ms) pressure more than 4 l0 inside: "
                 f"{mean:.2f} Pa vs {law} = {expected:.2f} Pa (R = {R * 1e3:.3f} mm): "
                 f"{mean / expected - 1:+.1%} (standard error of the mean, from 4 blocks: "
                 f"{standard_error / expected:.1%})")
    write_report(results_dir, name, "\n".join(lines))
    return mean / expected - 1


@pytest.fixture(scope="session")
def dam_break(tmp_path_factory):
    """The shipped dam break (1152 fluid particles) to t = 0.56 s (T = 4.9, tau = 3.5) on 2 ranks,
    shared by the validation and the migration tests (whose water crosses the slabs' cut)."""
    from pmps.io.output import read_frames
    out = tmp_path_factory.mktemp("db") / "dam_break.h5"
    run_pmps(["run", "cases/dam_break.toml", "--out", out, "--quiet", "--end-time", "0.56"],
             np=validation_ranks(2), timeout=600)
    return read_frames(out)
