"""Every shipped case gives the answer stored in tests/reference/frames, to round-off.

The stored states are the final frames of 50 steps on 1 and 2 ranks. A change meant to keep the
physics (a refactoring, a faster kernel) must pass this unchanged; a change that alters the
physics on purpose regenerates them in the same commit and says why in CHANGELOG.md:

    mpiexec -n 1 python3 tests/mpi/same_answers.py tests/reference/frames
    mpiexec -n 2 python3 tests/mpi/same_answers.py tests/reference/frames

The runs take each case's `solver.options` (CG to rtol 1e-8), as `pmps run` does. On one rank
count, the same code gives the same bits; 1 and 2 ranks differ by the CG tolerance (in the dam
break 1.9e-12 of the extent in positions, 3.2e-10 m/s in velocities, 3.5e-9 of the peak
pressure; at most 3.2e-9, 2.1e-8 m/s and 2.7e-7, in the ethanol drop), which the bounds below
mostly cover: they leave room for a change of summation order, and the test compares each rank
count with its own stored state.
"""
import subprocess

import numpy as np
import pytest

from conftest import PYTHON, ROOT, pmps_env

REF = ROOT / "tests" / "reference" / "frames"
CASES = sorted(p.stem for p in (ROOT / "cases").glob("*.toml"))
POSITION_RTOL = 1e-10   # of the case's extent
FIELD_RTOL = 1e-8       # of the field's largest magnitude


# left out of --quick (25 s for each rank count), where test_cases_run runs every case a few steps
@pytest.fixture(scope="module", params=[pytest.param(1, marks=pytest.mark.slow),
                                        pytest.param(2, marks=pytest.mark.slow)])
def fresh(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"same{request.param}")
    subprocess.run(["mpiexec", "--quiet", "-n", str(request.param), PYTHON,
                    str(ROOT / "tests" / "mpi" / "same_answers.py"), str(out)],
                   cwd=ROOT, env=pmps_env(), check=True, capture_output=True, timeout=900)
    return request.param, out


def test_every_case_has_a_reference():
    stored = {p.name.split(".")[0] for p in REF.glob("*.npz")}
    assert stored == set(CASES)


@pytest.mark.mpi
def test_shipped_cases_give_the_stored_answers(fresh):
    ranks, out = fresh
    bad = []
    for name in CASES:
        ref = np.load(REF / f"{name}.np{ranks}.npz")
        new = np.load(out / f"{name}.np{ranks}.npz")
        assert new["step"] == ref["step"] and new["time"] == ref["time"], name
        extent = np.ptp(ref["position"], axis=0).max()
        dpos = np.abs(new["position"] - ref["position"]).max() / extent
        if not dpos <= POSITION_RTOL:
            bad.append(f"{name}: positions off by {dpos:.2e} of the extent")
        for field in ("velocity", "pressure"):
            scale = max(np.abs(ref[field]).max(), 1e-300)
            d = np.abs(new[field] - ref[field]).max() / scale
            if not d <= FIELD_RTOL:
                bad.append(f"{name}: {field} off by {d:.2e} of its largest value")
    assert not bad, f"{ranks} rank(s): " + "; ".join(bad)
