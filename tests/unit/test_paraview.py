"""The .xmf in ParaView: each of ParaView's three XDMF readers (XDMF Reader, Xdmf3ReaderS,
Xdmf3ReaderT), the file given by an absolute and by a relative path, delivers every frame of the
HDF5 file with the values h5py reads (tests/unit/pv_read.py runs under `pvpython`).

Skipped where ParaView's `pvpython` is absent (Debian: apt-get install paraview).
"""
import shutil
import subprocess

import h5py
import numpy as np
import pytest

from conftest import ROOT, pmps_env, run_pmps

PVPYTHON = shutil.which("pvpython")
pytestmark = [pytest.mark.skipif(PVPYTHON is None, reason="ParaView's pvpython is not installed "
                                 "(Debian: apt-get install paraview)"),
              pytest.mark.slow]   # pvpython starts in 2-5 s: 22 s for the module
READERS = ("XDMFReader", "Xdmf3ReaderS", "Xdmf3ReaderT")
FIELDS = ("position", "velocity", "pressure", "number_density", "active")
STATIC = ("id", "kind", "fluid", "slip", "piston")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A dam break on 2 ranks (three frames), and a copy as a kill while writing a fourth frame
    leaves it: the fields one row longer than /frames/time."""
    tmp = tmp_path_factory.mktemp("pv")
    run = tmp / "run" / "db.h5"
    run_pmps(["run", "cases/dam_break.toml", "--out", run, "--quiet", "--end-time", "0.02"], np=2,
             timeout=300)
    killed = tmp / "killed" / "db.h5"
    killed.parent.mkdir()
    shutil.copy(run, killed)
    shutil.copy(run.with_suffix(".xmf"), killed.with_suffix(".xmf"))
    with h5py.File(killed, "r+") as f:
        for name in FIELDS:
            ds = f["frames/" + name]
            ds.resize(ds.shape[0] + 1, axis=0)
            ds[-1] = np.nan if ds.dtype.kind == "f" else 0
    return tmp, run, killed


def _expected(path):
    with h5py.File(path, "r") as f:
        n = len(f["frames/time"])
        out = {"times": f["frames/time"][()], "n": len(f["particles/id"]), "frames": []}
        for k in range(n):
            fr = {name: f["frames/" + name][k] for name in FIELDS}
            fr.update({name: f["particles/" + name][()] for name in STATIC})
            out["frames"].append(fr)
    return out


@pytest.mark.parametrize("reader", READERS)
def test_paraview_reads_every_frame_and_array(files, reader, tmp_path):
    tmp, run, killed = files
    # relative to the working directory (with a directory: see docs/viewing.md) and absolute
    paths = ["run/db.xmf", str(run.with_suffix(".xmf")), "killed/db.xmf"]
    r = subprocess.run([PVPYTHON, str(ROOT / "tests" / "unit" / "pv_read.py"), reader, str(tmp_path)]
                       + paths, cwd=tmp, env=pmps_env(), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and r.stdout.count("pv_read: ok") == len(paths), r.stdout + r.stderr
    for i, h5 in enumerate([run, run, killed]):
        got = np.load(tmp_path / f"{i}.npz")
        ref = _expected(h5)
        assert len(ref["times"]) == 3
        np.testing.assert_array_equal(got["times"], ref["times"])   # the complete frames only
        assert sorted(got["names"]) == sorted(set(FIELDS) - {"position"} | set(STATIC))
        for k, fr in enumerate(ref["frames"]):
            points = got[f"points_{k}"]
            assert points.shape == (ref["n"], 3) and int(got[f"cells_{k}"]) == ref["n"]
            np.testing.assert_array_equal(points[:, :2], fr["position"])
            assert (points[:, 2] == 0).all()          # a 2D run: z = 0
            velocity = got[f"velocity_{k}"]
            np.testing.assert_array_equal(velocity[:, :2], fr["velocity"])
            assert (velocity[:, 2] == 0).all()
            for name in ("pressure", "number_density", "active") + STATIC:
                np.testing.assert_array_equal(got[f"{name}_{k}"], fr[name].astype(
                    got[f"{name}_{k}"].dtype), err_msg=f"{reader} {h5} frame {k} {name}")
        assert np.ptp(ref["frames"][-1]["pressure"]) > 0   # values that can differ


def test_restart_of_a_killed_file_mends_its_xdmf(files, tmp_path):
    """A restart from the killed copy drops the unfinished frame and lists the new ones."""
    _, _, killed = files
    part = tmp_path / "part.h5"
    shutil.copy(killed, part)
    run_pmps(["run", "--restart", part, "--end-time", "0.03", "--quiet"], np=2, timeout=300)
    with h5py.File(part, "r") as f:
        times = f["frames/time"][()]
        assert sorted(f["xdmf/pressure"], key=int) == [str(k) for k in range(len(times))]
    xmf = part.with_suffix(".xmf").read_text()
    assert xmf.count("<Time ") == len(times) == 4
    r = subprocess.run([PVPYTHON, str(ROOT / "tests" / "unit" / "pv_read.py"), "Xdmf3ReaderS",
                        str(tmp_path), str(part.with_suffix(".xmf"))], env=pmps_env(),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    got = np.load(tmp_path / "0.npz")
    np.testing.assert_array_equal(got["times"], times)
    with h5py.File(part, "r") as f:
        np.testing.assert_array_equal(got["pressure_3"], f["frames/pressure"][3])


def test_paraview_reads_a_3d_run(tmp_path):
    """A 3D run's .xmf: ParaView's points are the (N, 3) positions, its vectors the (N, 3)
    velocities, frame by frame (Xdmf3ReaderS; the readers share the file layout of 2D runs)."""
    run = tmp_path / "st3d.h5"
    run_pmps(["run", "cases/still_tank_3d.toml", "--out", run, "--quiet", "--end-time", "0.04"],
             np=2, timeout=300)
    r = subprocess.run([PVPYTHON, str(ROOT / "tests" / "unit" / "pv_read.py"), "Xdmf3ReaderS",
                        str(tmp_path), str(run.with_suffix(".xmf"))], env=pmps_env(),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    got = np.load(tmp_path / "0.npz")
    ref = _expected(run)
    assert len(ref["times"]) == 3
    for k, fr in enumerate(ref["frames"]):
        assert fr["position"].shape == (ref["n"], 3)
        np.testing.assert_array_equal(got[f"points_{k}"], fr["position"])
        np.testing.assert_array_equal(got[f"velocity_{k}"], fr["velocity"])
        np.testing.assert_array_equal(got[f"pressure_{k}"], fr["pressure"])
    assert np.ptp(got["points_2"][:, 2]) > 0.2          # the depth of the tank and its walls
