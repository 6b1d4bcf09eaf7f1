"""Measure pressure variants (method keys set on the command line) on the three flows of issue 13:
the Lobovsky et al. (2014) dam break (gauge noise over t* 3.5-5.5, p* at t* = 4 and 5 against the
data, the 1 ms impact peak), the Martin & Moyce dam break (front and residual column, as the
validation measures them) and the still tank (bottom-row pressure, its spread and checkerboard).

    $PMPS_PYTHON bench/pressure_models.py NAME [KEY=VALUE ...] [--cases lobovsky,dam_break,still]
        [--np 2] [--keep DIR]

prints one markdown row per case and appends it to bench/pressure_models.md. Each case is one
`mpiexec -n NP python3 -m pmps run CASE --set KEY=VALUE ...`.
"""
import argparse
import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import pmps  # noqa: E402
from pmps.io.output import read_probes  # noqa: E402
from pmps.post.analysis import (compare_column_height, compare_martin_moyce,  # noqa: E402
                                dam_break_curves, dam_break_geometry, load_reference,
                                reference_path)


def _lobovsky_module():
    spec = importlib.util.spec_from_file_location(
        "test_lobovsky", ROOT / "tests" / "validation" / "test_lobovsky.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(case, out, sets, np_, end=None):
    cmd = ["mpiexec", "--quiet", "-n", str(np_), sys.executable, "-m", "pmps", "run", case,
           "--out", str(out), "--quiet"]
    if end:
        cmd += ["--end-time", str(end)]
    if sets:
        cmd += ["--set"] + list(sets)
    t0 = time.time()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if r.returncode:
        return None, r.stderr[-2000:]
    return time.time() - t0, ""


def lobovsky(out):
    lob = _lobovsky_module()
    probes = read_probes(out)
    t_star = probes.time / lob.T_SCALE
    ref = load_reference(lob.REF / "lobovsky_2014_h300_sensors.csv")
    m = {n: lob.sensor_measures(t_star, probes.values[n] / (lob.RHO * lob.G * lob.H))
         for n in lob.SENSORS}
    peak = ref["peak_median_mbar"][0] / lob.RHO_G_H_EXPERIMENT
    noise = "/".join(f"{m[n]['noise']:.0%}" for n in lob.SENSORS)
    p4 = "/".join(f"{m[n]['p4'] / ref['p_t4'][k] - 1:+.0%}" for k, n in enumerate(lob.SENSORS))
    p5 = "/".join(f"{m[n]['p5'] / ref['p_t5'][k] - 1:+.0%}" for k, n in enumerate(lob.SENSORS))
    with pmps.open(out) as r:
        fluid = r.kind == 0
        lost = int((~r.series("active")[-1][fluid]).sum())
    return (f"noise {noise} | p(4) {p4} | p(5) {p5} | 1 ms peak {m['sensor_1']['peak_1ms']:.2f} "
            f"({m['sensor_1']['peak_1ms'] / peak:.2f} x median) | arrival "
            f"{m['sensor_1']['arrival']:.3f} | mean(3.5-5.5) {m['sensor_1']['mean_quasi']:.3f} "
            f"| lost {lost} | steps {len(probes.time)}")


def dam_break(out):
    with pmps.open(out) as r:
        geo = dam_break_geometry(r.case)
        c = dam_break_curves(r, geo)
        n0 = r.attrs["n0"]
        nd = r.series("number_density")[:, r.kind == 0]
        steps = r.steps[-1]
    a = 0.25
    rows = compare_martin_moyce(c["time"], c["front"], a,
                                load_reference(reference_path("martin_moyce_1952_front_n2.csv")),
                                shift=0.175, t_range=(1.0, 3.1))
    col = compare_column_height(c["time"], c["column"], a, 2.0,
                                load_reference(reference_path("martin_moyce_1952_height_n2.csv")),
                                shift=0.175 / np.sqrt(2), tau_max=3.5)
    dev = np.mean([float((nd[k][nd[k] > 0.97 * n0] / n0 - 1).mean()) for k in range(len(nd))])
    return (f"front {np.abs(rows[:, 3]).max():.2%} (unshifted {np.abs(rows[:, 5]).max():.2%}) | "
            f"column {np.abs(col[:, 3]).max():.4f} | n/n0-1 {dev:+.3%} | steps {steps}")


def still(out):
    with pmps.open(out) as res:
        pos, p, t = res.series("position"), res.series("pressure"), res.times
        kind, l0 = res.kind, res.attrs["l0"]
        g = res.probes
    fluid = kind == 0
    y0 = pos[0][fluid, 1]
    H = y0.max() + 0.5 * l0
    bottom = fluid.copy()
    bottom[fluid] = y0 < y0.min() + 0.5 * l0
    pb = p[:, bottom].mean(axis=1)
    yb = pos[:, bottom, 1].mean(axis=1)
    last = t > t[-1] - 1.0
    expected = 1000.0 * 9.81 * (H - yb[last]).mean()
    row = np.flatnonzero(bottom)
    row = row[np.argsort(pos[0][row, 0])]
    pr = p[last][:, row]
    second = pr[:, 1:-1] - 0.5 * (pr[:, :-2] + pr[:, 2:])
    mean = pb[last].mean()
    gl = g.time > g.time[-1] - 1.0
    gp = g.values["p_depth_0.2"][gl]
    return (f"bottom {mean / expected - 1:+.2%} | spread {pb[last].std() / mean:.2%} | "
            f"checkerboard {np.sqrt((second ** 2).mean()) / mean:.2%} | gauge noise "
            f"{gp.std() / gp.mean():.2%}")


CASES = {"lobovsky": ("cases/dam_break_lobovsky.toml", None, lobovsky),
         "dam_break": ("cases/dam_break.toml", 0.56, dam_break),
         "still": ("cases/hydrostatic.toml", None, still)}


def main(argv):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("name")
    p.add_argument("sets", nargs="*")
    p.add_argument("--cases", default="lobovsky,dam_break,still")
    p.add_argument("--np", type=int, default=2)
    p.add_argument("--keep", default="/tmp/pressure_models")
    p.add_argument("--case-file", help="run this file in place of the shipped one (one case only)")
    a = p.parse_args(argv)
    keep = Path(a.keep)
    keep.mkdir(parents=True, exist_ok=True)
    for name in a.cases.split(","):
        case, end, measure = CASES[name]
        case = a.case_file or case
        out = keep / f"{a.name}_{name}.h5"
        wall, err = run(case, out, a.sets, a.np, end)
        line = (f"| {a.name} | {' '.join(a.sets) or '(defaults)'} | {name} | "
                + (f"{measure(out)} | {wall:.0f} s |" if wall is not None
                   else f"FAILED: {err.strip().splitlines()[-1] if err.strip() else '?'} |"))
        print(line, flush=True)
        with open(ROOT / "bench" / "pressure_models.md", "a") as f:  # the record of variants
            f.write(line + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
