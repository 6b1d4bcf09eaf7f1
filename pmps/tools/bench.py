"""`pmps bench`: time the dam break at several sizes on 1 and 2 ranks; write bench/results.md+json.

Each row is a separate `mpiexec -n P python3 -m pmps bench --worker ...` so that timings include
nothing of the others. Times are per step, after the first steps (JIT and PETSc set-up) are
discarded; the split comes from the solver's own timers (the slowest rank's). The table is run
--repeat times, the rows interleaved, and each row keeps its fastest run: on a shared machine other
work can only slow a run down, and interleaving spreads slow phases over all rows. The spread of
the runs is reported with it.
"""
import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

# the developed flow's rows start at this simulated time [s] (below)
DEVELOPED = 0.1
SIZES = {"1k": 24, "20k": 100, "40k": 141, "80k": 200}  # columns of the 0.25 m water column
STEPS = {"1k": 200, "20k": 30, "40k": 20, "80k": 12}
# 3D (`pmps bench --3d`): cases/dam_break_3d.toml, the same column over the tank's 0.15 m width,
# a/l0 columns along x (1.2 (a/l0)^3 fluid particles); the developed flow's rows at 100k show
# what the start's hide (CG's iterations grow as the particles leave the lattice)
SIZES_3D = {"100k-3d": 44, "400k-3d": 69, "1M-3d": 94}
STEPS.update({"100k-3d": 6, "400k-3d": 3, "1M-3d": 2})
THREE_D_ROWS = [("100k-3d", 1, 0.0), ("100k-3d", 2, 0.0), ("400k-3d", 1, 0.0), ("400k-3d", 2, 0.0),
                ("1M-3d", 1, 0.0), ("1M-3d", 2, 0.0),
                ("100k-3d", 1, DEVELOPED), ("100k-3d", 2, DEVELOPED)]
# (size, ranks, start) rows of the default table: 1 and 2 ranks at each size, plus 40k on 2 ranks
# for weak scaling against 20k on 1, timed from the start (particles still on the lattice, the
# column just released); and at 1k and 20k once more in the developed flow (the surge running
# along the floor at t = DEVELOPED s), which costs more a step: particles off the lattice make
# the kernels' distance tests unpredictable and CG needs more iterations
DEFAULT_ROWS = [("1k", 1, 0.0), ("1k", 2, 0.0), ("20k", 1, 0.0), ("20k", 2, 0.0), ("40k", 2, 0.0),
                ("80k", 1, 0.0), ("80k", 2, 0.0), ("1k", 1, DEVELOPED), ("20k", 1, DEVELOPED),
                ("20k", 2, DEVELOPED)]
WARMUP = 5
# the live view's cost (`pmps bench --live-cost`): 20k on 2 ranks from the start, LIVE_STEPS steps
# without and with the live view at its default refresh (the PNG every 2 s of wall time), interleaved
LIVE_SIZE, LIVE_RANKS, LIVE_STEPS = "20k", 2, 300


def main(argv):
    p = argparse.ArgumentParser(prog="pmps bench", description=__doc__)
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--size", default="1k")
    p.add_argument("--from-time", type=float, default=0.0,
                   help="with --sizes: time the rows from this simulated time [s] (the developed "
                        "flow is %g s), not from the start" % DEVELOPED)
    p.add_argument("--sizes", help="comma list of 1k, 20k, 40k, 80k, with --3d of 100k-3d, "
                                   "400k-3d, 1M-3d (default: the standard table); "
                                   "the table's other rows stay as they were measured")
    p.add_argument("--ranks", default="1,2", help="comma list of rank counts (with --sizes)")
    p.add_argument("--out", default="bench/results.md")
    p.add_argument("--repeat", type=int, default=3, help="runs of each row; the fastest is kept")
    p.add_argument("--live-cost", action="store_true",
                   help="time only the live view's cost (20k, 2 ranks, %d steps without and with "
                        "`--live` at its default refresh) and add those rows to the existing "
                        "table" % LIVE_STEPS)
    p.add_argument("--3d", dest="three_d", action="store_true",
                   help="time only the 3D dam break (cases/dam_break_3d.toml at about 100k, 400k "
                        "and 1M fluid particles, 1 and 2 ranks, and 100k in the developed flow) "
                        "and add those rows to the existing table")
    p.add_argument("--live", choices=("off", "on"), help=argparse.SUPPRESS)
    p.add_argument("--steps", type=int, help=argparse.SUPPRESS)
    args, petsc = p.parse_known_args(argv)
    if args.worker:
        return _worker(args.size, args.from_time, petsc, live=args.live, steps=args.steps)
    if args.live_cost:
        plan = [(LIVE_SIZE, LIVE_RANKS, 0.0, "off"), (LIVE_SIZE, LIVE_RANKS, 0.0, "on")]
    elif args.three_d:
        plan = ([(s, int(r), args.from_time, None) for s in args.sizes.split(",")
                 for r in args.ranks.split(",")] if args.sizes
                else [row + (None,) for row in THREE_D_ROWS])
    else:
        plan = ([(s, int(r), args.from_time, None) for s in args.sizes.split(",")
                 for r in args.ranks.split(",")] if args.sizes
                else [row + (None,) for row in DEFAULT_ROWS])
    runs = {key: [] for key in plan}
    order = [key for _ in range(max(1, args.repeat)) for key in plan]   # the rows interleaved
    started = time.time()
    for done, (size, ranks, t0, live) in enumerate(order):
        cmd = ["mpiexec", "--quiet", "-n", str(ranks), sys.executable, "-m", "pmps", "bench",
               "--worker", "--size", size, "--from-time", str(t0)]
        if live:
            cmd += ["--live", live, "--steps", str(LIVE_STEPS)]
        cmd += petsc
        print(f"pmps bench: run {done + 1} of {len(order)}{_eta(order, done, started)}:",
              " ".join(cmd[3:]), flush=True)
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            print(r.stdout, r.stderr, file=sys.stderr)
            return 1
        # the worker's JSON line (the object alone: a library may print after it)
        line = [ln for ln in r.stdout.splitlines() if ln.startswith("{")][-1]
        row = json.JSONDecoder().raw_decode(line)[0]
        runs[(size, ranks, t0, live)].append(row)
        print("  ", _line(row), flush=True)
    rows = []
    for key in plan:
        best = min(runs[key], key=lambda r: r["wall_per_step_s"])
        best["runs_us_per_particle_step"] = [r["us_per_particle_step"] for r in runs[key]]
        if key[3] == "on":
            best["runs_live_share"] = [r["live_share"] for r in runs[key]]
        best["measured_utc"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        rows.append(best)
    out = Path(args.out)
    # every sitting, whole or partial, replaces the rows it measured; the others stay as they were
    old_json = out.with_suffix(".json")
    old = json.loads(old_json.read_text()) if old_json.exists() else []
    _write(_merged(old, rows, _written_date(out)), out, petsc)
    return 0


def _work(key):
    """A run's expected wall time [s], for the time left (only its ratio to the measured time is
    used): a start-up of 3 s and particles x steps (with the warm-up) at 3 us per particle-step
    in 2D, 14 in 3D, over the ranks."""
    size, ranks, _, live = key
    three_d = size in SIZES_3D
    particles = 1.2 * SIZES_3D[size] ** 3 if three_d else 2 * SIZES[size] ** 2
    steps = (LIVE_STEPS if live else STEPS[size]) + WARMUP
    return 3.0 + particles * steps * (14e-6 if three_d else 3e-6) / ranks


def _eta(order, done, started):
    """', about M min left': the time so far per unit of work (_work) times the work left."""
    if done == 0:
        return ""
    left = (time.time() - started) / sum(map(_work, order[:done])) * sum(map(_work, order[done:]))
    return f", about {left / 60:.0f} min left" if left >= 90 else f", about {left:.0f} s left"


def _key(r):
    return (r["size"], r["ranks"], r.get("from_time_s", 0.0), r.get("live"))


def _merged(old, rows, old_date=None):
    """The table's rows after a sitting: each new row replaces the old row of its size, rank
    count, flow and live setting; the other old rows keep their own sitting (dated old_date
    where they carry no date). Order: the 2D rows as in DEFAULT_ROWS, the 3D rows as in
    THREE_D_ROWS (the start's, then the developed flow's; other rows after those of their
    dimension, by size, then ranks), the live-view rows last."""
    again = {_key(r) for r in rows}
    kept = [dict(r) for r in old if _key(r) not in again]
    for r in kept:
        if old_date and "measured_utc" not in r:
            r["measured_utc"] = old_date
    default = {row: k for k, row in enumerate(DEFAULT_ROWS + THREE_D_ROWS)}
    sizes = {s: k for k, s in enumerate(list(SIZES) + list(SIZES_3D))}

    def place(r):
        k = (r["size"], r["ranks"], r.get("from_time_s", 0.0))
        return (bool(r.get("live")), r["size"] in SIZES_3D, default.get(k, len(default)),
                sizes.get(r["size"], len(sizes)), r["ranks"], k[2], str(r.get("live")))
    return sorted(kept + rows, key=place)


def _worker(size, from_time, petsc, live=None, steps=None):
    from pmps.io.case import load_case
    from pmps.io.geometry import build_local_particles
    from pmps.parallel.petsc import init
    three_d = size in SIZES_3D
    case_file = (Path(__file__).resolve().parents[2] / "cases"
                 / ("dam_break_3d.toml" if three_d else "dam_break.toml"))
    columns = SIZES_3D[size] if three_d else SIZES[size]
    case = load_case(case_file, [f"particles.spacing={0.25 / columns!r}"])
    init(case.data["solver"]["options"].split() + list(petsc))
    import resource
    import numpy as np
    from mpi4py import MPI
    from pmps.solver import Simulation
    comm = MPI.COMM_WORLD
    sim = Simulation(case, build_local_particles(case, comm), comm)
    while sim.time < from_time - 1e-12:
        sim.advance(from_time)
    for _ in range(WARMUP):
        sim.advance(1.0)
    view = None
    if live == "on":     # as `pmps run --live` where there is no display: the PNG, default refresh
        import tempfile
        from pmps.post.live import LiveView
        tmp = Path(tempfile.mkdtemp(prefix="pmps-bench-")) if comm.rank == 0 else Path(".")
        view = LiveView(comm, sim.n_total, sim.l0, tmp / "bench.h5", "bench", sim.fluid_names,
                        png=True)
        view.update(sim)                   # the start (run_case draws it before the loop)
        view.seconds, view.updates = 0.0, 0
    sim.timers = dict.fromkeys(sim.timers, 0.0)
    it0 = sim.pressure_solver.total_iterations
    t_sim0 = sim.time
    comm.Barrier()
    t0 = time.perf_counter()
    n = steps or STEPS[size]
    flags = np.zeros(2, np.int64)
    for _ in range(n):
        sim.advance(1.0)
        if live:         # the time loop's one allreduce per step (signals, the live view's turn)
            flags[:] = (0, int(view.due()) if view else 0)
            comm.Allreduce(MPI.IN_PLACE, flags, op=MPI.MAX)
            if flags[1]:
                view.update(sim)
    comm.Barrier()
    wall = time.perf_counter() - t0
    timers = {k: comm.allreduce(v, op=MPI.MAX) / n for k, v in sim.timers.items()}
    rss = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, op=MPI.MAX) / 1024
    n_fluid = sim.fluid_count0
    n_all = sim.n_total
    per_step = wall / n
    # steps per simulated second of the full dam break: Courant-limited by the front speed
    u_typical = np.sqrt(2 * 9.81 * 0.5)
    steps_per_s = u_typical / (case.data["time"]["courant"] * sim.l0)
    row = {"size": size, "dimension": sim.dim, "ranks": comm.size, "from_time_s": from_time,
           "fluid_particles": int(n_fluid), "all_particles": int(n_all),
           "steps": n, "wall_per_step_s": per_step,
           "us_per_particle_step": 1e6 * per_step / n_fluid,
           "split_us_per_particle_step": {k: 1e6 * v / n_fluid for k, v in timers.items()},
           "cg_iterations_per_step": (sim.pressure_solver.total_iterations - it0) / n,
           "peak_memory_mib_per_rank": rss, "simulated_time_s": sim.time - t_sim0,
           "est_wall_per_simulated_second_s": per_step * steps_per_s,
           "solver": sim.pressure_solver.describe()}
    if live:
        row["live"] = live
    if view is not None:
        from pmps.post.live import DEFAULT_INTERVAL
        # what the view costs: the slowest rank's time in its refreshes (rank 0 draws while the
        # others wait at the next step's collectives) over the wall time
        row["live_share"] = comm.allreduce(view.seconds, op=MPI.MAX) / wall
        row["live_refreshes"] = view.updates
        row["live_interval_s"] = DEFAULT_INTERVAL
        row["live_seconds_per_refresh"] = comm.allreduce(view.seconds, op=MPI.MAX) / max(view.updates, 1)
    if comm.rank == 0:
        print(json.dumps(row), flush=True)
        if view is not None:
            import shutil
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


def _flow(r):
    t0 = r.get("from_time_s", 0.0)
    flow = "start" if t0 == 0.0 else f"developed (t = {t0:g} s)"
    if r.get("live"):
        flow += f", {r['steps']} steps" + (", live view" if r["live"] == "on" else "")
    return flow


def _line(r):
    s = r["split_us_per_particle_step"]
    return (f"{r['size']:>4} {r['fluid_particles']:6d} fluid, {r['ranks']} rank(s), {_flow(r)}: "
            f"{r['us_per_particle_step']:.2f} us/particle-step (neighbours {s['neighbours']:.2f}, "
            f"assembly {s['ppe_assembly']:.2f}, solve {s['ppe_solve']:.2f}, rest {s['rest']:.2f}); "
            f"CG {r['cg_iterations_per_step']:.1f} it/step; {r['peak_memory_mib_per_rank']:.0f} MiB/rank")


def _written_date(out):
    """The date in an existing table's "written ..." line, or None."""
    import re
    m = re.search(r"written (\d{4}-\d\d-\d\d \d\d:\d\d UTC)",
                  out.read_text() if out.exists() else "")
    return m.group(1) if m else None


def _written(rows, out):
    """When the main table was last measured: its newest row's date, else the one the existing
    file gives, else now."""
    dates = [r["measured_utc"] for r in rows
             if not r.get("live") and r["size"] not in SIZES_3D and "measured_utc" in r]
    if dates:
        return max(dates)
    return _written_date(out) or time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())


def _write(rows, out, petsc):
    out.parent.mkdir(parents=True, exist_ok=True)
    written = _written(rows, out)
    out.with_suffix(".json").write_text(json.dumps(rows, indent=1) + "\n")
    live_rows = [r for r in rows if r.get("live")]
    rows_3d = [r for r in rows if r["size"] in SIZES_3D]
    rows = [r for r in rows if not r.get("live") and r["size"] not in SIZES_3D]
    host = os.uname()
    lines = [
        "# pmps benchmark: dam break (cases/dam_break.toml at four spacings)", "",
        f"Machine: {host.nodename} {host.machine}, {os.cpu_count()} cores; written "
        f"{written} by `./run.sh bench` {' '.join(petsc)}", "",
        "Times per step after 5 warm-up steps, per fluid particle, timed from the start (flow "
        "'start': particles still near their lattice) or from the developed flow (the surge on the "
        f"floor at t = {DEVELOPED:g} s; a step costs more there). The split is the slowest rank's "
        "(neighbours: migration, ghosts and the neighbour list; rest: viscosity, prediction, "
        "collision, number density, gradient). The wall time per simulated second is estimated "
        "from the Courant-limited time step at u = sqrt(2 g 2a). Each row is the fastest of its "
        "runs, interleaved with the other rows of its sitting (other work on a shared machine "
        "only slows a run down): 'all runs' gives their range, 'runs' their number, 'measured' "
        "the sitting (a partial sitting, `--sizes`, replaces only its own rows).", "",
        "| size | fluid particles | ranks | flow | µs/particle-step | all runs | runs | neighbours "
        "| PPE assembly | PPE solve | rest | CG it/step | peak MiB/rank | solver "
        "| est. wall s per simulated s | measured |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s = r["split_us_per_particle_step"]
        lines.append(
            f"| {r['size']} | {r['fluid_particles']} | {r['ranks']} | {_flow(r)} "
            f"| {r['us_per_particle_step']:.2f} "
            f"| {min(r['runs_us_per_particle_step']):.2f}–{max(r['runs_us_per_particle_step']):.2f} "
            f"| {len(r['runs_us_per_particle_step'])} "
            f"| {s['neighbours']:.2f} | {s['ppe_assembly']:.2f} | {s['ppe_solve']:.2f} | {s['rest']:.2f} "
            f"| {r['cg_iterations_per_step']:.1f} | {r['peak_memory_mib_per_rank']:.0f} | {r['solver']} "
            f"| {r['est_wall_per_simulated_second_s']:.0f} | {r.get('measured_utc', '?')} |")
    by = _by_key(rows)
    eff = _scaling(by, SIZES)
    if ("20k", 1, 0.0) in by and ("40k", 2, 0.0) in by:
        # the same work per rank: wall time per step 20k/1 over 40k/2 (~ us ratio / 2 per particle)
        eff.append("- weak scaling, 20k on 1 rank -> 40k on 2 ranks: efficiency "
                   f"{_efficiency(by[('20k', 1, 0.0)], by[('40k', 2, 0.0)])}")
    if eff:
        lines += ["", "Scaling (wall time per step):"] + eff
    lines += ["", "Reference: MPS-Basic (C++, Eigen BiCGSTAB + Jacobi, OpenMP) on this kind of machine: "
              "2.6 µs/particle-step at 600 particles, 13.4 µs at 16,000 (one core)."]
    if rows_3d:
        lines += _three_d_section(rows_3d)
    if live_rows:
        lines += _live_section(live_rows)
    out.write_text("\n".join(lines) + "\n")


def _efficiency(one, two):
    """1 -> 2 ranks, of the fastest runs, and the range over the repeats taken pairwise (rows of
    two sittings are not compared: the machine's speed differs between sittings)."""
    if one.get("measured_utc") != two.get("measured_utc"):
        return "not given (the two rows come from different sittings)"
    best = one["us_per_particle_step"] / (2 * two["us_per_particle_step"])
    pairs = [a / (2 * b) for a, b in zip(one["runs_us_per_particle_step"],
                                         two["runs_us_per_particle_step"])]
    return f"{best:.0%} (run by run {min(pairs):.0%}–{max(pairs):.0%})"


def _by_key(rows):
    """(size, ranks, from_time_s) -> row."""
    return {(r["size"], r["ranks"], r.get("from_time_s", 0.0)): r for r in rows}


def _scaling(by, sizes):
    """A line per size and flow measured on both 1 and 2 ranks. by: (size, ranks, from) -> row."""
    return [f"- {size}, {_flow(by[(size, 1, t0)])}: parallel efficiency 1 -> 2 ranks "
            f"{_efficiency(by[(size, 1, t0)], by[(size, 2, t0)])}"
            for t0 in sorted({key[2] for key in by}) for size in sizes
            if (size, 1, t0) in by and (size, 2, t0) in by]


def _three_d_section(rows):
    """The 3D dam break (`pmps bench --3d`): its own table."""
    lines = ["", "## 3D", "",
             "cases/dam_break_3d.toml (the Martin & Moyce column over the full 0.15 m width of the "
             "tank) at three spacings, from the start and at 100k from the developed flow too, by "
             "`./run.sh bench --3d`. Per fluid particle as above "
             "(the tank's walls add 1-2 solid particles per fluid one); each row the fastest of "
             "its runs (interleaved with the other rows of its sitting), their number and when.", "",
             "| size | fluid particles | all particles | ranks | flow | µs/particle-step "
             "| all runs | runs | neighbours | PPE assembly | PPE solve | rest | CG it/step | peak MiB/rank "
             "| est. wall s per simulated s | measured |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s, runs = r["split_us_per_particle_step"], r["runs_us_per_particle_step"]
        lines.append(
            f"| {r['size']} | {r['fluid_particles']} | {r['all_particles']} | {r['ranks']} "
            f"| {_flow(r)} | {r['us_per_particle_step']:.2f} | {min(runs):.2f}–{max(runs):.2f} "
            f"| {len(runs)} "
            f"| {s['neighbours']:.2f} | {s['ppe_assembly']:.2f} | {s['ppe_solve']:.2f} "
            f"| {s['rest']:.2f} | {r['cg_iterations_per_step']:.1f} "
            f"| {r['peak_memory_mib_per_rank']:.0f} | {r['est_wall_per_simulated_second_s']:.0f} "
            f"| {r.get('measured_utc', '?')} |")
    eff = _scaling(_by_key(rows), SIZES_3D)
    if eff:
        lines += ["", "Scaling (wall time per step):"] + eff
    return lines


def _live_section(rows):
    """The live view's cost (`pmps bench --live-cost`): its own table."""
    off = next((r for r in rows if r["live"] == "off"), None)
    on = next((r for r in rows if r["live"] == "on"), None)
    lines = ["", "## Live view", "",
             f"`pmps run --live` where there is no display (the PNG replaced every "
             f"{on.get('live_interval_s', 2):g} s of wall time, the default), "
             f"{on['size']} dam break on {on['ranks']} ranks, {on['steps']} steps from the start, "
             "runs without and with it interleaved (fastest of each kept); measured "
             f"{on.get('measured_utc', '?')} by `./run.sh bench --live-cost` while other work "
             "shared the machine. The cost is the slowest rank's time in the view's refreshes "
             "(gather and drawing; the other ranks wait for rank 0 at the next step) over the "
             "run's wall time.", "",
             "| size | fluid particles | ranks | flow | µs/particle-step | all runs | CG it/step "
             "| refreshes | s per refresh | live view's share of the wall time |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in (off, on):
        if r is None:
            continue
        runs = r["runs_us_per_particle_step"]
        share = (f"{r['live_share']:.1%} (all runs {min(r['runs_live_share']):.1%}–"
                 f"{max(r['runs_live_share']):.1%})" if r["live"] == "on" else "")
        lines.append(
            f"| {r['size']} | {r['fluid_particles']} | {r['ranks']} | {_flow(r)} "
            f"| {r['us_per_particle_step']:.2f} | {min(runs):.2f}–{max(runs):.2f} "
            f"| {r['cg_iterations_per_step']:.1f} | {r.get('live_refreshes', '')} "
            f"| {r['live_seconds_per_refresh']:.3f} | {share} |" if r["live"] == "on" else
            f"| {r['size']} | {r['fluid_particles']} | {r['ranks']} | {_flow(r)} "
            f"| {r['us_per_particle_step']:.2f} | {min(runs):.2f}–{max(runs):.2f} "
            f"| {r['cg_iterations_per_step']:.1f} | | | |")
    if off is not None and on is not None:
        lines += ["", f"Wall time with the live view over without (fastest runs): "
                  f"{on['wall_per_step_s'] / off['wall_per_step_s'] - 1:+.1%} (single runs on "
                  "this shared machine scatter by about ±15 %, see above)."]
    return lines
