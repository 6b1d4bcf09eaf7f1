"""The 3D initial particles built slab by slab (geometry.build_local_layout) on 2 and 3 ranks are
the serial build: positions, kinds, fluid, slip, piston, block, owner and ids, for the 3D cases
of test_geometry_3d and the shipped 3D cases, and each 3D error is the serial one on every rank."""
import json
import subprocess
import sys

import pytest

from conftest import PYTHON, ROOT, pmps_env
from helper_result import results


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_slab_local_builds_in_3d_are_the_serial_build(tmp_path, ranks):
    sys.path.insert(0, str(ROOT / "tests" / "unit"))
    from test_geometry_3d import ERROR_CASES_3D, SLAB_CASES_3D
    spec = [[str(ROOT / "cases" / f"{name}.toml"), []] for name in ("still_tank_3d", "dam_break_3d")]
    for name, text, overrides in SLAB_CASES_3D + ERROR_CASES_3D:
        f = tmp_path / f"{name}.toml"
        f.write_text(text)
        spec.append([str(f), list(overrides)])
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    cmd = ["mpiexec", "--quiet", "-n", str(ranks), PYTHON, str(ROOT / "tests" / "mpi" / "mpi_geometry.py"),
           "build", str(tmp_path / "spec.json")]
    r = subprocess.run(cmd, cwd=ROOT, env=pmps_env(), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    res = results(r.stdout)
    assert len(res) == len(spec), r.stdout + r.stderr
    for one in res:
        assert not one["problems"], (one["path"], one["problems"])
    errors = [one for one in res if one["error"] is not None]
    assert len(errors) == len(ERROR_CASES_3D), [e["error"] for e in errors]
    for one in res:
        if one["error"] is None:
            assert len(one["local"]) == ranks and sum(one["local"]) == one["n"]
            assert min(one["local"]) > 0, (one["path"], one["local"])
