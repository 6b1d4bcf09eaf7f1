"""3D runs under mpiexec: rank independence and restarts, as in 2D (tests/mpi/test_parallel.py,
tests/mpi/test_restart.py), on the 3D dam break."""
import numpy as np
import pytest

from conftest import ROOT, run_pmps

CASE = "cases/dam_break_3d.toml"
SETS = ["--set", "output.interval=0.01"]
REF = ROOT / "tests" / "reference" / "frames"


def _read(path):
    from pmps.io.output import read_frames
    return read_frames(path)


@pytest.mark.parametrize("name", ["dam_break_3d", "still_tank_3d"])
def test_3d_cases_give_the_same_answer_on_one_and_two_ranks(name):
    """The stored 50-step states on 1 and 2 ranks (which tests/mpi/test_same_answers.py
    reproduces) agree to the CG tolerance (rtol 1e-8), as in 2D: the sums differ in order only
    (measured 2.5e-11 and 3.6e-11 of the extent in positions, 1.0e-9 and 4.5e-10 m/s in
    velocities; the 2D still tank 1.7e-12 and 1.9e-10; bounds about 3 times the larger)."""
    one, two = (np.load(REF / f"{name}.np{r}.npz") for r in (1, 2))
    assert one["position"].shape[1] == 3
    extent = np.ptp(one["position"], axis=0).max()
    assert np.abs(one["position"] - two["position"]).max() < 1e-10 * extent
    assert np.abs(one["velocity"] - two["velocity"]).max() < 3e-9
    if name == "dam_break_3d":
        assert np.abs(one["velocity"]).max() > 0.1      # the column is falling


@pytest.mark.slow
def test_3d_dam_break_on_three_ranks_is_the_one_rank_answer(tmp_path):
    """The 3D dam break's 50 steps on 3 ranks (three slabs, two cuts) against the stored 1-rank
    state, to the bounds that 1 and 2 ranks keep (measured: 2.6e-11 of the extent in positions,
    9.7e-10 m/s in velocities; 1 against 2 ranks 2.5e-11 and 1.0e-9)."""
    import subprocess
    from conftest import PYTHON, pmps_env
    subprocess.run(["mpiexec", "--quiet", "-n", "3", PYTHON,
                    str(ROOT / "tests" / "mpi" / "same_answers.py"), str(tmp_path), "dam_break_3d"],
                   cwd=ROOT, env=pmps_env(), check=True, capture_output=True, timeout=600)
    one, three = np.load(REF / "dam_break_3d.np1.npz"), np.load(tmp_path / "dam_break_3d.np3.npz")
    assert three["step"] == one["step"] == 50
    extent = np.ptp(one["position"], axis=0).max()
    assert np.abs(one["position"] - three["position"]).max() < 1e-10 * extent
    assert np.abs(one["velocity"] - three["velocity"]).max() < 3e-9
    assert np.abs(one["velocity"]).max() > 0.1


@pytest.mark.slow
def test_3d_restart_on_two_ranks_continues_the_run(tmp_path):
    """The 3D dam break to t = 0.03 s on 2 ranks, and the same stopped at 0.02 s and continued
    from its file: the same state to round-off (the bounds of tests/mpi/test_restart.py)."""
    full, part = tmp_path / "full.h5", tmp_path / "part.h5"
    run_pmps(["run", CASE, "--out", full, "--quiet", "--end-time", "0.03"] + SETS, np=2)
    run_pmps(["run", CASE, "--out", part, "--quiet", "--end-time", "0.02"] + SETS, np=2)
    run_pmps(["run", "--restart", part, "--end-time", "0.03", "--quiet"], np=2)
    a, b = _read(full), _read(part)
    assert a.position.shape[-1] == 3 and b.step[-1] == a.step[-1]
    assert np.array_equal(a.active[-1], b.active[-1])
    assert np.abs(a.position[-1] - b.position[-1]).max() < 1e-10
    assert np.abs(a.velocity[-1] - b.velocity[-1]).max() < 1e-8
    assert (np.abs(a.pressure[-1] - b.pressure[-1]).max()
            < 1e-7 * np.abs(a.pressure[-1]).max())
