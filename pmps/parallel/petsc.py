"""petsc4py, initialised once with the PETSc options given on the command line.

Debian installs petsc4py under PETSC_DIR; when that variable is not set we look in the usual
Debian place so that `mpiexec python3 -m pmps ...` works from any shell.
"""
import glob
import os
import sys


def _import_petsc4py():
    try:
        import petsc4py  # noqa: F401
        return
    except ImportError:
        pass
    for d in sorted(glob.glob("/usr/lib/petscdir/petsc*/*-real/lib/python3/dist-packages"), reverse=True):
        if d not in sys.path:
            sys.path.append(d)
            os.environ.setdefault("PETSC_DIR", os.path.dirname(os.path.dirname(os.path.dirname(d))))
        try:
            import petsc4py  # noqa: F401
            return
        except ImportError:
            continue
    raise ImportError("petsc4py not found: run ./run.sh once, or install petsc4py")


_import_petsc4py()
import petsc4py  # noqa: E402

# the options set_defaults put into the database (a case's, not the command line's): the next
# case run in the same process replaces them with its own
_FROM_CASE = {}


def init(petsc_args=()):
    """Initialise PETSc with ['pmps'] + petsc_args (before PETSc is first used). Once PETSc is
    running (a script that calls pmps.tools.cli.main more than once), the options go into its
    options database instead."""
    if "petsc4py.PETSc" not in sys.modules:
        petsc4py.init(["pmps"] + list(petsc_args))
        return
    from petsc4py import PETSc as _P
    opts = _P.Options()
    for name, value in _pairs(petsc_args):
        opts[name] = value
        _FROM_CASE.pop(name, None)   # now the caller's, not a case's default


def _pairs(petsc_args):
    """(name without the dash, value; "" for a flag) of each option in a PETSc argument list."""
    args = list(petsc_args)
    for i, a in enumerate(args):
        if a.startswith("-") and not _is_number(a):
            value = args[i + 1] if i + 1 < len(args) and (
                not args[i + 1].startswith("-") or _is_number(args[i + 1])) else ""
            yield a.lstrip("-"), value


def set_defaults(petsc_args):
    """Put the options of petsc_args (a case's `solver.options`) into PETSc's options database
    where it holds no value for them yet, or only the value an earlier case put there: the
    command line (`init`) wins, and each case run from Python, not from `pmps run`, solves with
    its own options (an earlier case's that it does not name are taken out)."""
    from petsc4py import PETSc as _P
    opts = _P.Options()
    for name in _FROM_CASE:
        opts.delValue(name)
    _FROM_CASE.clear()
    for name, value in _pairs(petsc_args):
        if not opts.hasName(name):
            opts[name] = value
            _FROM_CASE[name] = value


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def initialised():
    """Whether PETSc has been started in this process."""
    return "petsc4py.PETSc" in sys.modules


class _Lazy:
    """`from .petsc import PETSc` gives the module, initialising it with no options if needed."""

    def __getattr__(self, name):
        from petsc4py import PETSc as _P
        return getattr(_P, name)


PETSc = _Lazy()


_events = {}


class _Unlogged:
    def begin(self):
        pass

    end = push = pop = begin


def log_event(name):
    """A PETSc log event for a pmps phase (MPSNeighbours, MPSAssembly, MPSKernels, MPSOutput):
    -log_view lists them with PETSc's own (KSPSolve, PCSetUp, MatMult, ...)."""
    return _registered("Event", name)


def log_stage(name):
    """A PETSc log stage (-log_view reports each stage apart): pmps pushes "MPS time steps"
    around the time loop, so the set-up stays in the main stage."""
    return _registered("Stage", name)


def _registered(what, name):
    """PETSc.Log.<what>(name), registered once. Before PETSc is initialised (a Simulation built
    in a script that has not called init) one that logs nothing: registering would initialise
    PETSc without the command line's options."""
    if "petsc4py.PETSc" not in sys.modules:
        return _Unlogged()
    key = (what, name)
    if key not in _events:
        _events[key] = getattr(PETSc.Log, what)(name)
    return _events[key]
