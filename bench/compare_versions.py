"""Time two versions of pmps on the benchmark's rows, interleaved, in one sitting.

    python3 bench/compare_versions.py OLD_TREE NEW_TREE [--repeat 3] [--out bench/versions.md]

OLD_TREE and NEW_TREE are checkouts (e.g. `git worktree add /tmp/old REV`). Each row of
`pmps bench`'s default table runs the old tree, then the new, --repeat times, through the same
driver (this file's `--driver` mode, with the tree on PYTHONPATH): the tree's own case and sizes,
its warm-up, then every step timed alone (between barriers, the slowest rank's time).

Two figures per run: the mean over its steps (what `pmps bench` reports) and the median step,
which a burst of other work lengthening a few steps does not move. Both versions run the same
steps (the same physics to round-off), so their medians compare like with like. Each row keeps
every version's fastest run and the range of all its runs. A refactoring that keeps the physics
should keep every row within a few per cent; on a shared virtual machine whole runs are fast or
slow, and their scatter is often larger than that (docs/performance.md).

    python3 bench/compare_versions.py OLD_TREE NEW_TREE --instructions [--out bench/instructions.md]

counts instead of timing: each row runs once per tree under Valgrind's callgrind (the Debian
package `valgrind`), which counts the instructions every rank executes in the timed steps
(between two markers, `os.getsid`, on which callgrind dumps its counters). The count does not
depend on what else the machine runs, so it separates versions that differ by a fraction of a
per cent. Polling inside the MPI library while a rank waits depends on timing, so a rank's work is
the instructions outside the MPI library (Open MPI's libmpi, libopen-pal and its components); the
table gives the slowest rank's, per fluid particle and step, and the MPI calls each rank makes per
step (messages and collectives, which cost latency that no count shows). Callgrind runs the code
about 50 times slower, and Numba compiles every kernel once for the CPU that Valgrind emulates
(its cache then serves the later runs): the whole table takes about 40 minutes on 2 cores.
"""
import argparse
import collections
import glob
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

# steps timed per run: twice `pmps bench`'s, for a steadier median
STEP_FACTOR = 2
# steps counted under callgrind: counts need no repeats, only the same steps in both versions
COUNTED_STEPS = {"1k": 50, "20k": 10, "40k": 6, "80k": 4, "100k-3d": 2, "400k-3d": 1, "1M-3d": 1}
# the MPI library's own code (its polling while a rank waits is not the rank's work)
MPI_OBJECT = re.compile(r"lib(mpi|open-pal|open-rte|pmix|event|hwloc|uc[pst])[.-]|/openmpi/|mca_")
MPI_CALL = re.compile(r"^P?MPI_(I?(Send|Recv|Sendrecv)|(I?(Allreduce|Allgatherv?|Alltoallv?|Bcast|"
                      r"Reduce|Scan|Exscan|Barrier|Gatherv?|Scatterv?))|Neighbor_\w+)$")


def driver(size, from_time, n=None):
    """Run under mpiexec with a tree's pmps first on sys.path; print one JSON line."""
    import numpy as np
    from mpi4py import MPI
    from pmps.io.case import load_case
    from pmps.io.geometry import build_local_particles
    from pmps.parallel.petsc import init
    from pmps.tools import bench
    three_d = size in bench.SIZES_3D      # the 3D rows (`pmps bench --3d`), in a tree that has them
    case_file = (Path(bench.__file__).resolve().parents[2] / "cases"
                 / ("dam_break_3d.toml" if three_d else "dam_break.toml"))
    columns = bench.SIZES_3D[size] if three_d else bench.SIZES[size]
    case = load_case(case_file, [f"particles.spacing={0.25 / columns!r}"])
    init(case.data["solver"]["options"].split())
    from pmps.solver import Simulation
    comm = MPI.COMM_WORLD
    sim = Simulation(case, build_local_particles(case, comm), comm)
    while sim.time < from_time - 1e-12:
        sim.advance(from_time)
    for _ in range(bench.WARMUP):
        sim.advance(1.0)
    n = n or STEP_FACTOR * bench.STEPS[size]
    steps = np.zeros(n)
    if os.environ.get("PMPS_CALLGRIND_READY"):
        # counting from here: tell the caller this rank's pid, wait for its go (`counted`)
        ready = Path(os.environ["PMPS_CALLGRIND_READY"])
        (ready / f"rank{comm.rank}").write_text(str(os.getpid()))
        while not (ready / "go").exists():
            time.sleep(0.05)
    comm.Barrier()
    os.getsid(0)             # a marker for callgrind's --dump-before=getsid (see `counted`)
    start = time.perf_counter()
    for k in range(n):
        t0 = time.perf_counter()
        sim.advance(1.0)
        comm.Barrier()
        steps[k] = time.perf_counter() - t0
    wall = time.perf_counter() - start
    os.getsid(0)
    comm.Allreduce(MPI.IN_PLACE, steps, op=MPI.MAX)
    if comm.rank == 0:
        per = 1e6 / sim.fluid_count0
        print(json.dumps({"mean": per * wall / n, "median": per * float(np.median(steps)),
                          "fluid": int(sim.fluid_count0)}), flush=True)


def _tree_env(tree, **extra):
    """The environment in which the driver runs a tree's pmps (and its own Numba cache)."""
    return dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(Path(tree) / ".numba_cache"),
                **extra)


def _driver_result(stdout):
    """The driver's JSON line, the last one its rank 0 printed."""
    line = [ln for ln in stdout.splitlines() if ln.lstrip().startswith("{")][-1]
    return json.loads(line[line.index("{"):])


def _flow(row):
    return "start" if row[2] == 0 else f"developed (t = {row[2]:g} s)"


def worker(tree, size, ranks, t0):
    cmd = ["mpiexec", "--quiet", "-n", str(ranks), sys.executable, os.path.abspath(__file__),
           "--driver", size, str(t0)]
    r = subprocess.run(cmd, capture_output=True, text=True, env=_tree_env(tree), cwd=tree)
    if r.returncode != 0:
        sys.exit(f"{tree}: {' '.join(cmd)} failed:\n{r.stderr}")
    return _driver_result(r.stdout)


def counted(tree, size, ranks, t0, workdir):
    """Run one row under callgrind (its files in workdir, a fresh directory): per rank
    (instructions outside MPI, inside MPI, MPI calls by name) in the timed steps, and the number
    of fluid particles."""
    stem = Path(workdir) / f"{Path(tree).name}.{size}.{ranks}.{t0:g}"
    ready = Path(f"{stem}.ready")
    ready.mkdir()
    env = _tree_env(tree, PYTHONHASHSEED="0", PMPS_CALLGRIND_READY=str(ready))
    # instrumented only from the timed steps' eve: the set-up and the run to t0 go at the speed of
    # Valgrind without instrumentation (a few times native)
    cmd = ["mpiexec", "--quiet", "-n", str(ranks), "valgrind", "--tool=callgrind",
           "--instr-atstart=no", "--dump-before=getsid", "--compress-strings=no",
           "--compress-pos=no", f"--callgrind-out-file={stem}.%p", sys.executable,
           os.path.abspath(__file__), "--driver", size, str(t0), str(COUNTED_STEPS[size])]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=tree)
    pids = [ready / f"rank{k}" for k in range(ranks)]
    while not all(p.exists() and p.read_text() for p in pids) and proc.poll() is None:
        time.sleep(0.5)
    for p in pids if proc.poll() is None else []:
        subprocess.run(["callgrind_control", "--instr=on", p.read_text()], capture_output=True,
                       check=True)
    (ready / "go").touch()
    out, err = proc.communicate()
    if proc.returncode != 0:
        sys.exit(f"{tree}: {' '.join(cmd)} failed:\n{err[-3000:]}")
    fluid = _driver_result(out)["fluid"]
    # each rank's second dump holds the timed steps (the first: up to the first marker)
    return [_callgrind_counts(f) for f in sorted(glob.glob(f"{stem}.*.2"))], fluid


def _callgrind_counts(path):
    """Instructions outside and inside the MPI library, and calls to MPI functions made from
    outside it, in a callgrind output written with --compress-strings=no --compress-pos=no."""
    work = mpi = 0
    calls = collections.Counter()
    obj, callee, inclusive_next = "", "", False
    with open(path, errors="replace") as f:
        for line in f:
            if line.startswith("ob="):
                obj = line[3:].strip()
            elif line.startswith("cfn="):
                callee = line[4:].strip()
            elif line.startswith("calls="):
                inclusive_next = True       # the cost line after it is the call's, not this function's
                if MPI_CALL.match(callee) and not MPI_OBJECT.search(obj):
                    calls[callee.lstrip("P")] += int(line[6:].split()[0])
            elif line[:1].isdigit() or line[:1] in "+-*":
                if inclusive_next:
                    inclusive_next = False
                    continue
                cost = line.split()
                if len(cost) > 1:
                    if MPI_OBJECT.search(obj):
                        mpi += int(cost[1])
                    else:
                        work += int(cost[1])
    return work, mpi, calls


def main_instructions(a, rows):
    import tempfile
    workdir = tempfile.mkdtemp(prefix="pmps-callgrind-")
    res, start = {}, time.perf_counter()
    plan = [(row, v, tree) for row in rows for v, tree in (("old", a.old), ("new", a.new))]
    for done, (row, v, tree) in enumerate(plan, 1):
        res[(row, v)] = counted(tree, *row, workdir)
        eta = (time.perf_counter() - start) / done * (len(plan) - done)
        ranks, fluid = res[(row, v)]
        print(f"[{done}/{len(plan)}] {row} {v}: "
              f"{max(w for w, _, _ in ranks) / COUNTED_STEPS[row[0]] / fluid:.0f} instructions "
              f"per particle-step (slowest rank)  ETA {eta:.0f} s", flush=True)
    lines = ["# Old and new pmps: instructions (callgrind)", "",
             f"old: {a.old}; new: {a.new}; written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
             ". Per fluid particle and step of the dam break, the rank with the most: instructions "
             "outside the MPI library in the timed steps (`compare_versions.py --instructions`: "
             "the same steps as `pmps bench --worker` after its warm-up, fewer of them). MPI calls: "
             "point-to-point and collective calls per step and rank, old → new.", "",
             "| size | ranks | flow | steps | old | new | new/old | MPI calls per step | "
             "instructions in MPI, old → new |", "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        (o, fluid), (n, _) = res[(row, "old")], res[(row, "new")]
        steps = COUNTED_STEPS[row[0]]
        wo, wn = (max(w for w, _, _ in x) / steps / fluid for x in (o, n))
        co, cn = (sum(sum(c.values()) for _, _, c in x) / len(x) / steps for x in (o, n))
        mo, mn = (sum(m for _, m, _ in x) / len(x) / steps / fluid for x in (o, n))
        lines.append(f"| {row[0]} | {row[1]} | {_flow(row)} | {steps} | {wo:.0f} | {wn:.0f} | "
                     f"{wn / wo:.4f} | {co:.1f} → {cn:.1f} | {mo:.0f} → {mn:.0f} |")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _scatter(runs):
    """Median over rows and versions of slowest/fastest and second-fastest/fastest, minus one."""
    spread = sorted(max(r) / min(r) - 1 for r in runs)
    second = sorted(sorted(r)[1] / min(r) - 1 for r in runs if len(r) > 1)
    text = f"slowest over fastest median {spread[len(spread) // 2]:.0%}, largest {spread[-1]:.0%}"
    if second:
        text += f"; second-fastest over fastest median {second[len(second) // 2]:.0%}"
    return text


def main():
    if sys.argv[1:2] == ["--driver"]:
        sys.path.pop(0)          # this file's folder holds no pmps; the tree's comes from PYTHONPATH
        return driver(sys.argv[2], float(sys.argv[3]), *map(int, sys.argv[4:5]))
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--out", help="default bench/versions.md, with --instructions "
                                 "bench/instructions.md")
    p.add_argument("--instructions", action="store_true",
                   help="count instructions under callgrind instead of timing")
    p.add_argument("--rows", help="SIZE:RANKS:FROM_TIME,... (default: pmps bench's table)")
    a = p.parse_args()
    sys.path.insert(0, a.new)
    from pmps.tools.bench import DEFAULT_ROWS
    rows = ([(s, int(r), float(t)) for s, r, t in (x.split(":") for x in a.rows.split(","))]
            if a.rows else DEFAULT_ROWS)
    if a.instructions:
        a.out = a.out or "bench/instructions.md"
        return main_instructions(a, rows)
    a.out = a.out or "bench/versions.md"
    runs = {(row, v): [] for row in rows for v in ("old", "new")}
    total = a.repeat * len(rows) * 2
    done, start = 0, time.perf_counter()
    for rep in range(a.repeat):
        for row in rows:
            for v, tree in (("old", a.old), ("new", a.new)):
                runs[(row, v)].append(worker(tree, *row))
                done += 1
                eta = (time.perf_counter() - start) / done * (total - done)
                r = runs[(row, v)][-1]
                print(f"[{done}/{total}] {row} {v}: median step {r['median']:.2f} us, "
                      f"mean {r['mean']:.2f} us  ETA {eta:.0f} s", flush=True)
    lines = [f"# Old and new pmps, interleaved ({a.repeat} runs each, fastest kept)", "",
             f"old: {a.old}; new: {a.new}; written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} "
             f"on {os.cpu_count()} cores. µs per fluid particle and step of the dam break, "
             f"{STEP_FACTOR}× `pmps bench`'s steps timed one by one (`compare_versions.py --driver`): "
             "the median step of a run, and its mean step.", "",
             "| size | ranks | flow | old median step | old range | new median step | new range "
             "| new/old | new/old of the mean |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        o = [r["median"] for r in runs[(row, "old")]]
        n = [r["median"] for r in runs[(row, "new")]]
        om = min(r["mean"] for r in runs[(row, "old")])
        nm = min(r["mean"] for r in runs[(row, "new")])
        lines.append(f"| {row[0]} | {row[1]} | {_flow(row)} | {min(o):.2f} | {min(o):.2f}–{max(o):.2f} "
                     f"| {min(n):.2f} | {min(n):.2f}–{max(n):.2f} | {min(n) / min(o):.3f} "
                     f"| {nm / om:.3f} |")
    # how far the same code's runs scatter on this machine in this sitting: a new/old ratio
    # inside that scatter is not a difference between the versions
    lines += ["", "Scatter of one version's repeated runs, median step: "
              + _scatter([[r["median"] for r in v] for v in runs.values()])
              + ". Mean step: " + _scatter([[r["mean"] for r in v] for v in runs.values()])
              + ". A new/old ratio within the second-fastest scatter does not separate the versions."]
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
