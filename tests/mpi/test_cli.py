"""The command line as a user meets it: errors, PETSc options, what is stored in the output."""
import h5py
import pytest

from conftest import assert_one_error_line, run_batch, run_pmps


BAD_INPUTS = [
    (["run", "no_such_case.toml"], "no_such_case.toml"),
    (["run", "cases/dam_break.toml", "--set", "method.source=foo"], "method.source"),
    (["run", "cases/dam_break.toml", "--set", "particles.spacing=-1"], "particles.spacing"),
    (["run", "cases/dam_break.toml", "--bogus"], "--bogus"),
]


@pytest.fixture(scope="module")
def bad_input_runs():
    """The bad inputs below, in one batch on 2 ranks (conftest.run_batch)."""
    runs = run_batch([args for args, _ in BAD_INPUTS], np=2, timeout=300, check=False)
    return {tuple(args): r for (args, _), r in zip(BAD_INPUTS, runs)}


@pytest.mark.parametrize("args, expect", BAD_INPUTS)
def test_bad_input_one_message_exit_2_on_two_ranks(bad_input_runs, args, expect):
    r = bad_input_runs[tuple(args)]
    assert_one_error_line(r, expect)
    assert r.stderrs[1] == ""              # rank 0 reports, rank 1 is silent


def test_petsc_options_reach_petsc_and_are_stored(tmp_path):
    out = tmp_path / "o.h5"
    r = run_pmps(["run", "cases/dam_break.toml", "--out", out, "--max-steps", "3", "--quiet",
                  "--set", "time.end=0.01", "-pc_type", "jacobi", "-ksp_rtol", "1e-9",
                  "-no_such_option", "5"], np=2)
    # unused options are reported, as -options_left does
    assert "no_such_option" in r.stdout + r.stderr
    with h5py.File(out, "r") as f:
        opts = f.attrs["petsc_options"]
        assert "-pc_type jacobi" in opts and "-ksp_rtol 1e-9" in opts
        assert "None" not in opts and "-options_left" in opts   # a flag is stored bare
        assert "end = 0.01" in f.attrs["case"]
        assert f["frames/time"].shape[0] >= 1


def test_log_view_shows_the_time_loop_and_pmps_phases(tmp_path):
    r = run_pmps(["run", "cases/dam_break.toml", "--out", tmp_path / "o.h5", "--max-steps", "3",
                  "--quiet", "-log_view"], np=2)
    log = r.stdout
    assert "MPS time steps" in log
    # the loop's stage holds the solver and the pmps phases, one count per step (3 steps)
    loop = log[log.index("--- Event Stage", log.index("Event Stage 0")) :]
    loop = loop[loop.index("MPS time steps"):]
    counts = {line.split()[0]: int(line.split()[1]) for line in loop.splitlines()
              if line.split() and line.split()[0] in ("KSPSolve", "MPSNeighbours", "MPSAssembly",
                                                      "MPSKernels", "MPSOutput")}
    assert counts["KSPSolve"] == 3 and counts["MPSAssembly"] == 3
    assert counts["MPSNeighbours"] == 6  # the skin check and the list after the step
    # before the skin check, after it, after the solve, after the PPE (pmps.solver.advance)
    assert counts["MPSKernels"] == 12
    assert counts["MPSOutput"] >= 1


def test_unconverged_solve_is_reported_and_frames_kept(tmp_path):
    out = tmp_path / "o.h5"
    # the run and its restart in one batch (conftest.run_batch)
    r, cont = run_batch([
        ["run", "cases/dam_break.toml", "--out", out, "--quiet", "--set", "time.end=0.05",
         "-ksp_max_it", "1", "-ksp_rtol", "1e-14", "-pc_type", "jacobi"],
        # and the run goes on from it, with the options corrected on the restart's command line
        ["run", "--restart", out, "--quiet", "--end-time", "0.01", "-ksp_max_it", "10000",
         "-ksp_rtol", "1e-8"]], np=2, check=False)
    assert r.returncode == 3
    assert "did not converge" in r.stderr and "step 1" in r.stderr and "t = " in r.stderr
    assert f"--restart {out}" in r.stderr
    # the initial frame survived, and the restart went on from it
    assert cont.returncode == 0, cont.stdout + cont.stderr
    with h5py.File(out, "r") as f:
        assert list(f["frames/step"]) == [0, 10] and f["frames/time"][-1] == pytest.approx(0.01)


def test_help_lists_commands():
    r = run_pmps(["--help"], np=1)
    for cmd in ("run", "info", "preview", "new", "plot", "bench"):
        assert cmd in r.stdout


PRECONDITIONERS = {"jacobi": ["-pc_type", "jacobi"],
                   "bjacobi+icc": ["-pc_type", "bjacobi", "-sub_pc_type", "icc"],
                   "gamg": ["-pc_type", "gamg"], "hypre": ["-pc_type", "hypre"]}
SLOW_PRECONDITIONERS = {"ml": ["-pc_type", "ml"]}


def _pc_run(out, pc):
    return ["run", "cases/dam_break.toml", "--out", out, "--max-steps", "10", "--quiet",
            "--set", "output.interval=0.002", "-ksp_rtol", "1e-12", *pc]


@pytest.fixture(scope="module")
def preconditioner_runs(tmp_path_factory):
    """The dam break's first 10 steps with each preconditioner, in one batch on 2 ranks."""
    d = tmp_path_factory.mktemp("pc")
    out = {name: d / f"{name}.h5" for name in PRECONDITIONERS}
    run_batch([_pc_run(out[name], pc) for name, pc in PRECONDITIONERS.items()], np=2)
    return out


@pytest.mark.slow   # seven runs: 6 s; test_petsc_options_reach_petsc_and_are_stored stays in --quick
@pytest.mark.parametrize("name", [*PRECONDITIONERS,
                                  *(pytest.param(n, marks=pytest.mark.slow) for n in SLOW_PRECONDITIONERS)])
def test_every_preconditioner_gives_the_same_pressure(request, tmp_path, name, gamg_reference):
    if name in PRECONDITIONERS:
        out = request.getfixturevalue("preconditioner_runs")[name]
    else:
        out = tmp_path / "pc.h5"
        run_pmps(_pc_run(out, SLOW_PRECONDITIONERS[name]), np=2)
    from pmps.io.output import read_frames
    p, ref = read_frames(out).pressure[-1], gamg_reference
    assert abs(p - ref).max() < 1e-6 * abs(ref).max()


@pytest.fixture(scope="module")
def gamg_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref.h5"
    run_pmps(["run", "cases/dam_break.toml", "--out", out, "--max-steps", "10", "--quiet",
              "--set", "output.interval=0.002", "-ksp_rtol", "1e-13", "-pc_type", "lu"], np=1)
    from pmps.io.output import read_frames
    return read_frames(out).pressure[-1]


def _colorama_or_skip():
    import subprocess
    from conftest import PYTHON
    if subprocess.run([PYTHON, "-c", "import colorama"], capture_output=True).returncode != 0:
        pytest.skip(f"colorama is not importable by {PYTHON}: the escape code it would write at "
                    "exit cannot be provoked here (apt-get install python3-colorama)")


@pytest.mark.mpi
def test_no_escape_bytes_in_output_where_colorama_is_installed(tmp_path):
    """Numba's colour shell calls colorama.init() where colorama is installed, and colorama's
    exit handler then writes ESC[0m to each rank's stdout (a pty under mpiexec). pmps's output
    holds only its own text."""
    import subprocess
    from conftest import PYTHON, ROOT, pmps_env
    _colorama_or_skip()
    cmd = ["mpiexec", "--quiet", "-n", "2", PYTHON, "-m", "pmps", "run", "cases/dam_break.toml",
           "--out", str(tmp_path / "o.h5"), "--max-steps", "2", "--progress-interval", "0"]
    r = subprocess.run(cmd, cwd=ROOT, env=pmps_env(), capture_output=True, timeout=300)
    assert r.returncode == 0, (r.stdout + r.stderr).decode(errors="replace")
    assert b"pmps: 2 steps" in r.stdout            # it ran and reported
    assert b"\x1b" not in r.stdout and b"\x1b" not in r.stderr, r.stdout[-200:]


def test_a_users_colorama_still_works_after_importing_pmps():
    """pmps turns Numba's colours off, not colorama: a script's own colorama.init() wraps the
    streams as usual."""
    import subprocess
    from conftest import PYTHON, ROOT, pmps_env
    _colorama_or_skip()
    code = ("import pmps.physics.viscosity, colorama, sys\n"
            "colorama.init(strip=True)\n"
            "print(type(sys.stdout).__name__, colorama.Fore.RED + 'red' + colorama.Style.RESET_ALL)\n")
    r = subprocess.run([PYTHON, "-c", code], cwd=ROOT, env=pmps_env(), capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "StreamWrapper red\n"   # colorama's wrapper stripped the colour codes
