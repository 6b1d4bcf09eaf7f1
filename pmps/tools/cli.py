"""The pmps command line: `python3 -m pmps COMMAND ...` (run, info, preview, new, plot, animate,
bench).

Options with a single dash (-ksp_type cg, -pc_type hypre, -ksp_monitor, -log_view, -help, ...)
go to PETSc's options database, as in any PETSc program; pmps's own options have two dashes.
"""
import argparse
import difflib
import math
import os
import re
import sys

from pmps.errors import Parser, PmpsError, rank_from_environment as _rank

COMMANDS = ("run", "info", "preview", "new", "plot", "animate", "bench")
_PETSC_OPTION = re.compile(r"^-[A-Za-z_]")


def split_petsc_options(argv):
    """Split argv into (pmps args, PETSc args): a PETSc option is '-name' (one dash), followed by
    its value when the next token is not itself an option (numbers like -1 are values)."""
    ours, petsc = [], []
    i = 0
    while i < len(argv):
        a = argv[i]
        if _PETSC_OPTION.match(a) and a not in ("-h",) and not a.startswith("--"):
            petsc.append(a)
            if i + 1 < len(argv) and not _PETSC_OPTION.match(argv[i + 1]) and not argv[i + 1].startswith("--"):
                petsc.append(argv[i + 1])
                i += 1
        else:
            ours.append(a)
        i += 1
    return ours, petsc


def _number(kind, low, low_open, what):
    """An argparse type: a finite number of `kind` (int or float) above `low`."""
    def convert(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not math.isfinite(v) or v < low or (low_open and v == low):
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
        return v
    convert.__name__ = what
    return convert


_positive_float = _number(float, 0.0, True, "a number of seconds > 0")
_non_negative_float = _number(float, 0.0, False, "a number of seconds >= 0")
_positive_int = _number(int, 1, False, "a whole number >= 1")
# pmps's own options, which a tired user may type with one dash (PETSc's style)
_OWN_OPTIONS = ("out", "restart", "end-time", "end_time", "set", "max-steps", "max_steps",
                "quiet", "progress-interval", "np")


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return _dispatch(argv)
    except PmpsError as e:
        # raised alike on every rank (the case is read by all, solves are collective):
        # one message, every rank exits with the same code
        if _rank() == 0:
            print(f"pmps: {e.label}: {e}", file=sys.stderr, flush=True)
        if e.exit_code == 2:
            _quiet_petsc_exit()
        if getattr(e, "broken", False):
            _end_now(e.exit_code)
        return e.exit_code
    except KeyboardInterrupt:
        if _rank() == 0:
            print("pmps: interrupted; frames written so far are kept (pmps run --restart FILE "
                  "continues from the last)", file=sys.stderr)
        return 130


def _end_now(code):
    """End the process (every rank) at once: after a failed HDF5 write, closing the file at exit
    would write to it again and may crash in the library."""
    sys.stdout.flush()
    sys.stderr.flush()
    from mpi4py import MPI
    if MPI.COMM_WORLD.size > 1:
        MPI.COMM_WORLD.Abort(code)
    os._exit(code)


def _quiet_petsc_exit():
    """Bad input: the run never started, so PETSc's reports at exit (-options_left's table of
    options, -log_view) would only bury the one line that matters."""
    from pmps.parallel.petsc import initialised
    if not initialised():
        return
    from petsc4py import PETSc
    opts = PETSc.Options()
    for name in ("options_left", "options_view", "log_view", "log_summary"):
        if opts.hasName(name):
            opts.delValue(name)


def _dispatch(argv):
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if argv[0] == "--version":
        from pmps import __version__
        print(__version__)
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        near = difflib.get_close_matches(cmd, COMMANDS, n=1)
        raise PmpsError(f"unknown command '{cmd}'" + (f" (did you mean '{near[0]}'?)" if near else "")
                        + f"; choose from {', '.join(COMMANDS)}")
    if cmd == "run":
        return cmd_run(rest)
    if cmd == "info":
        return cmd_info(rest)
    if cmd == "preview":
        from pmps.tools.preview import main as m
    elif cmd == "new":
        from pmps.tools.constructor import main as m
    elif cmd == "plot":
        from pmps.post.plot import main as m
    elif cmd == "animate":
        from pmps.tools.animate import main as m
    else:
        from pmps.tools.bench import main as m
    return m(rest)


def _usage():
    return """usage: python3 -m pmps COMMAND [options]   (or ./run.sh COMMAND ...)

commands:
  run CASE      run a case (under mpiexec on any number of ranks; --live to watch it)
  info CASE     particle counts, MPS constants and time-step limits of a case
  preview CASE  draw the initial layout to a PNG
  new [CASE]    the case constructor (interactive, or --script FILE)
  plot FILE.h5  draw a frame of a result to a PNG (--vectors, --field, --probes, --front)
  animate FILE.h5 -o movie.mp4|movie.gif   a movie of a result's frames
  bench         time the dam break at several sizes, write bench/results.md

`python3 -m pmps COMMAND --help` shows the options of a command. Options with one dash
(-ksp_type cg -pc_type hypre -ksp_monitor -log_view ...) go to PETSc."""


def _run_parser():
    p = Parser(
        prog="pmps run", description="Run an MPS case. PETSc options (one dash, e.g. -pc_type hypre "
        "-ksp_rtol 1e-10 -ksp_monitor -log_view) are passed to PETSc; the case's [solver] options "
        "come first, the command line overrides them.")
    p.add_argument("case", nargs="?", help="case file (TOML); with --restart, default: the case "
                   "stored in the file")
    p.add_argument("--out", help="output HDF5 file (default: [output] file, else results/CASE.h5; "
                   "with --restart, the file restarted from, which the new frames extend)")
    p.add_argument("--restart", metavar="FILE.h5",
                   help="continue the run in FILE.h5 from its last complete frame (on any number "
                   "of ranks); --end-time runs it past its end")
    p.add_argument("--end-time", type=_positive_float, metavar="S",
                   help="end time [s] (overrides [time] end)")
    p.add_argument("--set", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                   help="override a case key, e.g. --set particles.spacing=0.005")
    p.add_argument("--max-steps", type=_positive_int, metavar="N",
                   help="stop after this many steps (for tests and benchmarks)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--progress-interval", type=_non_negative_float, default=2.0, metavar="S",
                   help="seconds of wall time between progress lines (default 2)")
    g = p.add_argument_group("live view", "watch the run as it goes: a window where there is a "
                             "display, else FILE.live.png beside the output, replaced atomically")
    g.add_argument("--live", action="store_true", help="show the run as it goes")
    g.add_argument("--live-png", action="store_true",
                   help="write FILE.live.png even where there is a display (implies --live)")
    g.add_argument("--color-by", metavar="pressure|speed|fluid|kind",
                   help="what colours the fluid in the live view (default pressure)")
    g.add_argument("--vectors", action="store_true", help="velocity vectors in the live view")
    g.add_argument("--every", type=int, metavar="STEPS", help="refresh every STEPS steps")
    g.add_argument("--interval", type=float, metavar="SECONDS",
                   help="refresh every SECONDS of wall time (default 2)")
    p.add_argument("--np", type=_positive_int, metavar="P",
                   help="the number of ranks the run is meant for: an error if mpiexec started "
                   "another number (./run.sh run --np P starts P)")
    return p


def _live_options(parser, args):
    """The live view's options (pmps.post.live.LiveView), None without --live; usage errors."""
    live = args.live or args.live_png
    given = [flag for flag, v in (("--color-by", args.color_by), ("--vectors", args.vectors or None),
                                  ("--every", args.every), ("--interval", args.interval))
             if v is not None]
    if not live:
        if given:
            parser.error(f"{given[0]} is an option of the live view: add --live")
        return None
    from pmps.post.live import COLOR_BY
    color_by = "speed" if args.color_by == "velocity" else (args.color_by or "pressure")
    if color_by not in COLOR_BY:
        parser.error(f"--color-by must be one of {', '.join(COLOR_BY)}, not {args.color_by!r}")
    if args.every is not None and args.interval is not None:
        parser.error("--every and --interval: give one")
    if args.every is not None and args.every < 1:
        parser.error(f"--every must be a positive number of steps, not {args.every}")
    if args.interval is not None and not args.interval > 0:
        parser.error(f"--interval must be a positive number of seconds, not {args.interval:g}")
    return {"color_by": color_by, "vectors": args.vectors, "every": args.every,
            "interval": args.interval, "png": args.live_png}


def cmd_run(argv):
    ours, petsc = split_petsc_options(argv)
    parser = _run_parser()
    for word in petsc:
        if word.startswith("-") and word[1:] in _OWN_OPTIONS:
            parser.error(f"{word}: pmps's own options take two dashes (-{word})")
    args = parser.parse_args(ours)
    if args.case is None and args.restart is None:
        parser.error("the following arguments are required: case (or --restart FILE)")
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    if args.np is not None and args.np != comm.size:
        parser.error(f"--np {args.np}: this run has {comm.size} rank{'s' * (comm.size > 1)} "
                     f"(start it with mpiexec -n {args.np}, or ./run.sh run --np {args.np})")
    live = _live_options(parser, args)
    if args.case is None:
        from pmps.io.restart import restart_case
        case = restart_case(args.restart, args.set)
    else:
        from pmps.io.case import load_case
        case = load_case(args.case, args.set)
    end = float(case.data["time"]["end"] if args.end_time is None else args.end_time)
    if args.restart is not None:
        from pmps.io.restart import check_restart, nothing_to_do
        # before PETSc: a bad file is one line, a finished run one message, nothing else
        done = nothing_to_do(args.restart, check_restart(args.restart, case), end)
        if done:
            if _rank() == 0:
                print(done, flush=True)
            return 0
    out, named = _output_path(args, case)
    # before PETSc and the solver start: every rank can write there, or none starts (after
    # every rank has closed the restart file: rank 0 checks that no one holds it open)
    from pmps.io.output import output_path_problem
    comm.Barrier()
    problems = [p for p in comm.allgather(output_path_problem(out, comm.rank)) if p]
    if problems:
        raise PmpsError(f"{named}: {problems[0]}")
    from pmps.parallel.petsc import init
    case_opts = case.data["solver"]["options"].split()
    stored = []
    if args.restart is not None:
        # the run goes on with the PETSc options it had; the case's and the command line's win
        from pmps.io.restart import stored_petsc_options
        stored = stored_petsc_options(args.restart)
    init(stored + case_opts + petsc + ["-options_left"] * ("-options_left" not in " ".join(petsc)))
    from petsc4py import PETSc
    from pmps.physics.pressure.laplacian import LAPLACIANS
    from pmps.physics.pressure.solve import check_options
    check_options(comm, _option_sources([
        (stored, f"{args.restart} (the options stored in it)"),
        (case_opts, f"{case.path}: solver.options"), (petsc, "command line")]),
        symmetric=LAPLACIANS.get(case.data["method"]["laplacian"]).symmetric)
    opts = PETSc.Options().getAll()
    # a flag (-options_left, -ksp_monitor) has no value: getAll gives None or ""
    options_text = " ".join(f"-{k} {v}".strip() if v not in (None, "") else f"-{k}"
                            for k, v in sorted(opts.items()))
    from pmps.run import run_case
    run_case(case, comm, out, petsc_options=options_text, end_time=args.end_time,
             progress=not args.quiet, progress_interval=args.progress_interval,
             max_steps=args.max_steps, restart=args.restart, live=live)
    return 0


def _output_path(args, case):
    """The output file of a run and how the user named it (for messages)."""
    if args.out is not None:
        return args.out, f"--out {args.out or repr(args.out)}"
    if args.restart is not None:
        return args.restart, f"--restart {args.restart} (the new frames extend it)"
    if case.data["output"].get("file"):
        return case.data["output"]["file"], f"{case.path}: output.file"
    return os.path.join("results", case.name + ".h5"), f"the output file results/{case.name}.h5"


def _option_sources(groups):
    """Option name (no dash) -> where it was given; later groups win, as in PETSc."""
    from pmps.parallel.petsc import _is_number
    out = {}
    for words, where in groups:
        for w in words:
            if w.startswith("-") and not _is_number(w):
                out[w.lstrip("-")] = where
    return out


def cmd_info(argv):
    p = Parser(prog="pmps info", description="Summarise a case without running it, or what an "
               "output file holds (FILE.h5: frames, times, restarts; what --restart continues).")
    p.add_argument("case", help="case file (TOML) or pmps output file (.h5)")
    p.add_argument("--set", action="extend", nargs="+", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    if args.case.endswith((".h5", ".hdf5")):
        return _info_output(args.case)
    import numpy as np
    from pmps import DUMMY, FLUID, WALL
    from pmps.io.case import load_case
    from pmps.io.geometry import build_particles
    from pmps.core.lattice import ideal_lattice_constants, lattice_distances
    case = load_case(args.case, args.set)
    ps = build_particles(case)
    d = case.data
    l0 = d["particles"]["spacing"]
    m = d["method"]
    dim = case.dim
    print(f"case {case.path}  ({dim}D, spacing l0 = {l0:g} m)")
    print(f"particles: {len(ps)} = {np.sum(ps.kind == FLUID)} fluid + {np.sum(ps.kind == WALL)} wall "
          f"+ {np.sum(ps.kind == DUMMY)} dummy")
    lo, hi = d["domain"]["lower"], d["domain"]["upper"]
    print(f"domain: {' x '.join(f'[{a:.4g}, {b:.4g}]' for a, b in zip(lo, hi))} m; gravity "
          f"{d['physics']['gravity']} m/s^2")
    for k, name in enumerate(ps.fluid_names):
        f = d["fluids"][name]
        print(f"  fluid {name}: {np.sum(ps.fluid == k)} particles, density {f['density']:g} kg/m^3, "
              f"viscosity {f.get('viscosity', 0):g} Pa s")
    for key in ("re_number_density", "re_gradient", "re_laplacian"):
        n0, lam = ideal_lattice_constants(m[key], l0, dim=dim)
        count = len(lattice_distances(m[key], dim))
        print(f"  {key} = {m[key]:g} l0 = {m[key] * l0:.4g} m: n0 = {n0:.4f}, lambda0 = {lam:.4g} m^2, "
              f"{count} neighbours on the {'square' if dim == 2 else 'cubic'} lattice")
    print(f"method: source {m['source']}, gradient {m['gradient']}, detector {m['surface_detector']}, "
          f"beta {m['surface_beta']}, relaxation {m['relaxation']}, compressibility {m['compressibility']:g} 1/Pa, "
          f"collision below {m['collision_distance']:g} l0")
    from pmps.physics.surface_tension import SURFACE_TENSION, capillary_time_step
    model = m["surface_tension_model"]
    if SURFACE_TENSION.get(model).acts(case, ps.fluid_names):
        dt_cap = capillary_time_step(case, ps.fluid_names, l0)
        print(f"surface tension: model {model}, radius {m['re_surface_tension']:g} l0; capillary "
              f"time-step limit sqrt(rho l0^3 / (2 pi sigma)) = {dt_cap:.3g} s")
    else:
        print("surface tension: none")
    t = d["time"]
    print(f"time: end {t['end']:g} s, dt_max {t['dt_max']:g} s, Courant {t['courant']:g}; "
          f"output every {d['output']['interval']:g} s")
    for pr in d["probe"]:
        every = d["output"]["probe_interval"]
        what = (f"pressure within {pr['radius']:g} l0" if pr["quantity"] == "pressure"
                else "water level on its vertical line")
        print(f"probe {pr['name']}: {what} at {pr['position']} m, "
              + (f"every {every:g} s" if every > 0 else "after every step"))
    return 0


def _info_output(path):
    """`pmps info FILE.h5`: what a run wrote and where a restart would go on from."""
    import numpy as np
    from pmps.io.restart import previous_restarts
    if not os.path.isfile(path):
        raise PmpsError(f"{path}: no such file")
    from pmps.io.results import Results
    try:
        a = Results(path)
        times, steps = a.times, a.steps
        unfinished = a.unfinished_frame
        kinds = np.bincount(a.kind, minlength=3)
        g = a.probes
    except OSError as e:
        from pmps.io.restart import unreadable
        raise PmpsError(f"{path}: {unreadable(e)}") from None
    except (ValueError, KeyError, TypeError) as e:
        text = str(e).strip("'\"")
        raise PmpsError(text if text.startswith(str(path)) else f"{path}: not a pmps output "
                        f"file ({text})") from None
    at = a.attrs
    print(f"output {path}: case {at.get('case_name', '?')}, pmps {at.get('pmps_version', '?')}, "
          f"written on {_ranks(at.get('ranks', '?'))}")
    print(f"particles: {a.n_particles} = {kinds[0]} fluid + {kinds[1]} wall + {kinds[2]} dummy; "
          f"l0 = {at.get('l0', float('nan')):g} m; fluids {at.get('fluid_names', [])}")
    if len(times):
        print(f"frames: {len(times)}, t = {times[0]:.6g} ... {times[-1]:.6g} s, steps "
              f"{steps[0]} ... {steps[-1]}; fields {', '.join(a.fields)}")
    else:
        print("frames: none complete")
    if unfinished:
        print("  one frame after these is unfinished (the run was killed while writing it); "
              "readers and restarts ignore it")
    a.close()
    for name, v in g.values.items():
        print(f"probe {name}: {g.attrs[name].get('quantity', '?')} [{g.units[name]}] at "
              f"{g.attrs[name].get('position')}, {len(v)} samples")
    for r in previous_restarts(path):
        print(f"restarted at t = {r.get('time', float('nan')):.6g} s (step {r.get('step')}) on "
              f"{_ranks(r.get('ranks'))}")
    print(f"options: {at.get('petsc_options', '')}")
    if len(times):
        print(f"`pmps run --restart {path} --end-time T` continues from t = {times[-1]:.6g} s")
    return 0


def _ranks(n):
    return f"{n} rank" if n == 1 else f"{n} ranks"
