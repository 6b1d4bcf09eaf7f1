"""The pressure Poisson equation: a distributed PETSc AIJ matrix solved by KSP (CG by default).

Each rank hands its own rows (CSR with global column numbers, built by
pmps.physics.pressure.matrix.ppe_matrix) to PETSc in one call per step. The KSP reads the
options database at every step (-ksp_type, -pc_type hypre|gamg|ml|bjacobi|jacobi|..., -ksp_monitor, ...) as a PETSc user expects, and is
made anew when the number of rows changes; the previous pressure is the initial guess. Multigrid
preconditioners are built on a sparser matrix of the same rows (ppe_matrix's P), CG
solves the full one to a true-residual tolerance.
"""
import difflib
import re

import numpy as np

from pmps.errors import PmpsError, SolverError
from pmps.parallel.petsc import PETSc
from pmps.physics.pressure.matrix import split_diagonal_block


# Without -pc_type, the preconditioner follows the size of the system: below SMALL_SYSTEM rows
# a one-level method costs least per step (nothing to set up): on one rank SSOR with Eisenstat's
# trick, on several (PETSc has that trick for sequential matrices only) block Jacobi with
# incomplete Cholesky; above, an algebraic multigrid (hypre's BoomerAMG where PETSc has hypre,
# else GAMG) keeps CG's iterations bounded as N grows.
SMALL_SYSTEM = 5000
# BoomerAMG for 2D Poisson-like matrices: HMIS coarsening, ext+i interpolation and aggressive
# coarsening of the first level keep the set-up (every step: the matrix changes) cheap while CG
# still needs few iterations. Smoothing: one forward l1-Gauss-Seidel sweep going down and one
# backward sweep coming up. The up-smoother is the adjoint of the down-smoother, so the V-cycle is
# symmetric (CG needs that), and the l1 variant converges also across ranks (Baker, Falgout,
# Kolev & Yang 2011, SIAM J. Sci. Comput. 33:2864). hypre's default, a symmetric sweep both
# ways, costs twice the smoothing for 3 % fewer iterations: 9 % slower a step at 20k particles.
HYPRE_DEFAULTS = {
    "pc_hypre_type": "boomeramg",
    "pc_hypre_boomeramg_coarsen_type": "HMIS",
    "pc_hypre_boomeramg_interp_type": "ext+i",
    "pc_hypre_boomeramg_P_max": "4",
    "pc_hypre_boomeramg_agg_nl": "1",
    "pc_hypre_boomeramg_strong_threshold": "0.5",
    "pc_hypre_boomeramg_relax_type_down": "l1-Gauss-Seidel",
    "pc_hypre_boomeramg_relax_type_up": "backward-l1-Gauss-Seidel",
}
BJACOBI_DEFAULTS = {"sub_pc_type": "icc"}
# SSOR-preconditioned CG with Eisenstat's trick (Eisenstat 1981, SIAM J. Sci. Stat. Comput. 2:1):
# an iteration costs about one product with A instead of a product and two triangular solves.
# omega = 1.5 measured best on the 1k dam break (1.4-1.6 within 1 %); it needs ~1.4x the
# iterations of ICC(0) and is 6-16 % faster a step at 1k-5k particles.
EISENSTAT_DEFAULTS = {"pc_eisenstat_omega": "1.5"}
MULTIGRID = ("hypre", "gamg", "ml")
# from this many rows on a rank, BoomerAMG's hierarchy and the operators are let go after each
# solve (KSPReset): held to the next step, they were a quarter of a large 3D run's peak (1M
# fluid particles on one rank: 3.7 GiB against 2.7). Not for GAMG: after a KSPReset it
# refuses the next step's row count in PETSc 3.18 ("Cannot change local size of Amat")
RELEASE_FROM_ROWS = 50_000


class PressureSolver:
    """The PPE's KSP. symmetric: whether A is (the method's Laplacian): CG if so, else GMRES
    preconditioned on the symmetric preconditioning matrix that comes with A."""

    def __init__(self, comm, options_prefix=None, symmetric=True):
        self.comm = comm
        self.symmetric = symmetric
        self.options_prefix = options_prefix or ""
        self.ksp = None
        self._size = None
        opts = PETSc.Options()
        self.auto_pc = not opts.hasName(self.options_prefix + "pc_type")
        self.iterations = 0
        self.total_iterations = 0
        self.sparser_pc_matrix = False
        # an empty array of PETSc's integer type: ppe_matrix writes its indices in it
        self.index_like = np.empty(0, PETSc.IntType)

    def solve(self, matrix, preconditioner, rhs, guess, n_global):
        """Solve A p = rhs for this rank's rows; returns p for those rows.

        matrix, preconditioner: this rank's rows of A and of the matrix the PC is built on (None:
        A itself), as ppe_matrix gives them or as (row pointer, global columns, values).
        Raises SolverError when the KSP does not converge (the caller reports step and time).
        """
        m = len(rhs)
        # only rows with global columns still to be split need their offset
        first_row = ((self.comm.exscan(m) or 0) if self.comm.size > 1 and len(matrix) == 3
                     else 0)
        A = self._matrix(matrix, m, n_global, first_row, self.symmetric)
        if self.pc_type(n_global) == "eisenstat":
            preconditioner = None  # Eisenstat's trick is SSOR of the operator itself
        P = (self._matrix(preconditioner, m, n_global, first_row, True)
             if preconditioner is not None else A)
        self.sparser_pc_matrix = P is not A
        b = A.createVecLeft()
        x = A.createVecRight()
        b.setArray(rhs)
        x.setArray(guess)
        # one reduction: whether the local size differs on some rank (-> every rank makes a
        # new KSP, collective) and the largest local size (-> whether to release after it)
        changed, largest = self._largest(int(self._size != m), m)
        if changed or self.ksp is None:
            # a new KSP when the row count changes: some PCs (GAMG) keep work space of the old size
            self._new_ksp(n_global)
        self._size = m
        self.ksp.setOperators(A, P)
        try:
            self.ksp.setFromOptions()
            self._norm_type()
            if P is not A and not PETSc.Options().hasName(self.options_prefix + "pc_use_amat"):
                # multigrid smoothers on P like the coarse levels: smoothing with A but coarse
                # corrections from the weaker P over-corrects (GAMG, ML: indefinite V-cycle)
                self.ksp.getPC().setUseAmat(False)
            self.ksp.solve(b, x)
        except PETSc.Error as e:
            raise SolverError(f"pressure solve failed in PETSc: {_petsc_reason(e)}") from None
        reason = self.ksp.getConvergedReason()
        self.iterations = self.ksp.getIterationNumber()
        self.total_iterations += self.iterations
        p = x.getArray().copy()
        rnorm = self.ksp.getResidualNorm()
        for obj in (b, x, A) if P is A else (b, x, A, P):
            obj.destroy()
        if largest >= RELEASE_FROM_ROWS and self.ksp.getPC().getType() == "hypre":
            self.ksp.reset()   # on every rank; the next solve builds it all anew anyway
        if reason < 0:
            raise SolverError(f"pressure solve did not converge: KSP reason {_reason_name(reason)} "
                              f"after {self.iterations} iterations, residual norm {rnorm:.3e}")
        return p

    def _largest(self, *values):
        """The largest of each value over the ranks."""
        from mpi4py import MPI
        v = np.array(values, np.int64)
        if self.comm.size > 1:
            self.comm.Allreduce(MPI.IN_PLACE, v, op=MPI.MAX)
        return [int(x) for x in v]

    def _matrix(self, csr, m, n_global, first_row, symmetric):
        """An AIJ matrix on the run's communicator over these rows. PETSc uses the arrays in
        place (kept alive with the Mat). csr: the six arrays of ppe_matrix (diagonal
        block with local columns, the rest with global ones: MPIAIJ's own layout, built by the
        kernel in PETSc's integer type), or (indptr, global columns, values), split here. The
        unsplit form's row-by-row insertion was a sixth of a step at 80k particles on 2 ranks,
        a split in a separate pass (and a cast to PETSc's integers) a twelfth."""
        it = PETSc.IntType
        if len(csr) == 3:
            csr = split_diagonal_block(*csr, first_row, first_row + m)
        rd, cd, vd, ro, co, vo = (a.astype(it, copy=False) if a.dtype.kind == "i" else a
                                  for a in csr)
        if self.comm.size == 1:
            if len(co):
                raise ValueError("columns outside the rows of a one-rank matrix")
            data = (rd, cd, vd)
        else:
            data = ((rd, cd, vd), (ro, co, vo))
        M = PETSc.Mat().createAIJWithArrays(size=((m, n_global), (m, n_global)), csr=data,
                                            comm=self.comm)
        M.setOption(PETSc.Mat.Option.SYMMETRIC, symmetric)
        # no inodes (runs of rows with the same columns, e.g. two particles that see only each
        # other): PETSc 3.18's Eisenstat PC with omega != 1 crashes (SEGV) on an inode matrix, in
        # MatMultDiagonalBlock_SeqAIJ_Inode; a particle matrix seldom has inodes to speed up
        M.setOption(PETSc.Mat.Option.USE_INODES, False)
        M.assemble()
        return M

    def _norm_type(self):
        # CG stops on the true residual |b - A p| <= rtol |b| unless -ksp_norm_type says
        # otherwise: the tolerance then means the same for every preconditioner; GMRES does
        # with the preconditioner on the right (-ksp_pc_side right)
        opts = PETSc.Options()
        if self.ksp.getType() == "cg" and not opts.hasName(self.options_prefix + "ksp_norm_type"):
            self.ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
        elif self.ksp.getType() == "gmres" and not opts.hasName(self.options_prefix
                                                               + "ksp_pc_side"):
            self.ksp.setPCSide(PETSc.PC.Side.RIGHT)

    def _new_ksp(self, n_global):
        if self.ksp is not None:
            self.ksp.destroy()
        self.ksp = _configured_ksp(self.comm, self.options_prefix, self.pc_type(n_global),
                                   self.auto_pc, self.symmetric)

    def pc_type(self, n_global):
        """The preconditioner this solve will use: -pc_type if given, else by size."""
        if not self.auto_pc:
            return PETSc.Options().getString(self.options_prefix + "pc_type")
        return self.default_pc(n_global)

    def wants_sparser_pc_matrix(self, n_global):
        """Multigrid preconditioners gain from a sparser matrix to build on (their set-up and
        V-cycles cost ~3x less on the nearest-ring couplings, CG needs a few more iterations);
        incomplete factorisations do not (measured at 1k rows: more iterations, no gain)."""
        return self.pc_type(n_global) in MULTIGRID

    def default_pc(self, n_global):
        return _default_pc(self.comm.size, n_global, self.symmetric)

    def describe(self):
        pc = self.ksp.getPC()
        on = ("" if not self.sparser_pc_matrix else " (on the nearest ring)" if self.symmetric
              else " (on the MPS matrix)")
        return f"{self.ksp.getType()}+{pc.getType()}{on}"


def _configured_ksp(comm, prefix, pc_type, auto_pc, symmetric=True):
    """A KSP as pmps runs it: CG (GMRES for a matrix that is not symmetric) from the previous
    pressure, and pmps's settings for the
    preconditioner in use, chosen by size or by -pc_type (so that -pc_type hypre is the tuned
    BoomerAMG, not hypre's 3D-minded defaults, 1.5x slower a step here); every option the user
    gives wins. The settings go into the options database under `prefix`."""
    ksp = PETSc.KSP().create(comm=comm)
    if prefix:
        ksp.setOptionsPrefix(prefix)
    ksp.setType("cg" if symmetric else "gmres")
    ksp.setInitialGuessNonzero(True)
    defaults = {"hypre": HYPRE_DEFAULTS, "bjacobi": BJACOBI_DEFAULTS,
                "eisenstat": EISENSTAT_DEFAULTS}.get(pc_type, {})
    opts = PETSc.Options()
    if pc_type == "hypre" and opts.getString(prefix + "pc_hypre_type", "boomeramg") != "boomeramg":
        defaults = {}  # Euclid, ParaSails, ...: hypre's own settings
    for k, v in defaults.items():
        if not opts.hasName(prefix + k):
            opts[prefix + k] = v
    if auto_pc:
        ksp.getPC().setType(pc_type)
    return ksp


# ----------------------------------------------------------------------------------------------
# The solver options, tried before the run starts
# ----------------------------------------------------------------------------------------------
CHECK_PREFIX = "pmps_check_"
# options that print or draw (monitors, viewers): not copied to the trial solver
_SILENT = re.compile(r"monitor|view|converged_reason|draw|^log|^options_|^info$|^help$|^history")


def check_options(comm, sources=None, prefix="", symmetric=True):
    """Collective. Try the PETSc options in the database on a small system the way the pressure
    solve will use them, before the run starts: CG (GMRES where the case's Laplacian is not
    symmetric) set up and applied once with each preconditioner the run may choose (-pc_type,
    or the ones pmps picks by size). Raises
    PmpsError, the same on every rank, with one line naming the option, its value and what
    PETSc accepts. sources: option name (no dash) -> where it was given ("the command line",
    "CASE: solver.options", ...), for the message.

    The trial solver reads copies of the options under a prefix of its own, deleted afterwards:
    monitors and viewers stay silent, and -options_left still lists the options the run itself
    never uses."""
    opts = PETSc.Options()
    given = opts.getAll()
    if "help" in given:
        return                  # -help prints every solver option; nothing to try
    sources = sources or {}
    auto = not opts.hasName(prefix + "pc_type")
    candidates = ([opts.getString(prefix + "pc_type")] if not auto else
                  [_default_pc(comm.size, SMALL_SYSTEM - 1, symmetric),
                   _default_pc(comm.size, SMALL_SYSTEM, symmetric)])
    problem = None
    if not auto and candidates[0] == "eisenstat" and comm.size > 1:
        # PETSc would fail in the first solve (and crash at exit)
        problem = _named(prefix + "pc_type", given, sources, "PETSc has it for one rank only; "
                         "on several ranks use e.g. -pc_type bjacobi -sub_pc_type eisenstat, or "
                         "-pc_type hypre")
    trial = CHECK_PREFIX + prefix
    copied = [k for k in given if not _SILENT.search(k) and not k.startswith(CHECK_PREFIX)]
    for k in copied:
        opts[CHECK_PREFIX + k] = given[k] if given[k] is not None else ""
    try:
        for pc_type in candidates:
            if problem:
                break
            problem = _try_solver(comm, trial, pc_type, auto, sources, given, prefix, symmetric)
    finally:
        for k in opts.getAll():
            if k.startswith(CHECK_PREFIX):
                opts.delValue(k)
    found = [p for p in comm.allgather(problem) if p]
    if found:
        raise PmpsError(found[0])


def _default_pc(size, n_global, symmetric=True):
    if n_global < SMALL_SYSTEM:
        # Eisenstat's SSOR is of A itself; a matrix that is not symmetric is preconditioned on
        # the symmetric one that comes with it
        return "eisenstat" if size == 1 and symmetric else "bjacobi"
    return "hypre" if PETSc.Sys.hasExternalPackage("hypre") else "gamg"


def _laplacian(comm, rows_per_rank=8):
    """The 1D Laplacian (2, -1), symmetric positive definite, with a few rows on every rank."""
    A = PETSc.Mat().createAIJ(((rows_per_rank, None), (rows_per_rank, None)), nnz=(3, 1),
                              comm=comm)
    start, stop = A.getOwnershipRange()
    n = A.getSize()[0]
    for i in range(start, stop):
        cols = [j for j in (i - 1, i, i + 1) if 0 <= j < n]
        A.setValues([i], cols, [2.0 if j == i else -1.0 for j in cols])
    A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    A.assemble()
    return A


def _try_solver(comm, trial, pc_type, auto, sources, given, prefix, symmetric=True):
    """None if the trial solver with this preconditioner sets up and applies, else the message.
    The trial matrix is symmetric either way: a run's preconditioner is built on a symmetric
    matrix whether its Laplacian is or not."""
    A = _laplacian(comm)
    b, x = A.createVecLeft(), A.createVecRight()
    b.set(1.0)
    x.set(0.0)
    ksp = None
    try:
        ksp = _configured_ksp(comm, trial, pc_type, auto, symmetric)
        ksp.setOperators(A, A)
        ksp.setFromOptions()
        problem = _tolerance_problem(ksp, sources, given, prefix)
        if problem:
            return problem
        ksp.setUp()
        ksp.solve(b, x)
        return None
    except PETSc.Error as e:
        return _option_message(e, trial, sources, given, prefix)
    finally:
        for obj in (ksp, b, x, A):
            if obj is not None:
                try:
                    obj.destroy()
                except PETSc.Error:
                    pass


def _tolerance_problem(ksp, sources, given, prefix):
    rtol, atol, _, max_it = ksp.getTolerances()
    for name, bad, allowed in (("ksp_rtol", not 0 <= rtol < 1, "must be >= 0 and < 1"),
                               ("ksp_atol", atol < 0, "must be >= 0"),
                               ("ksp_max_it", max_it < 1, "must be an integer >= 1")):
        if bad:
            return _named(prefix + name, given, sources, allowed)
    return None


def _named(name, given, sources, what):
    value = given.get(name)
    shown = f"-{name}" + (f" {value}" if value not in (None, "") else "")
    return f"{sources.get(name, 'PETSc options')}: {shown}: {what}"


def _registered(kind):
    """The types of PC or KSP this PETSc has (those setType accepts)."""
    cls = getattr(PETSc, kind)
    names = sorted({getattr(cls.Type, a) for a in dir(cls.Type) if not a.startswith("_")})
    have = []
    for t in names:
        obj = cls().create(comm=PETSc.COMM_SELF)
        try:
            obj.setType(t)
            have.append(t)
        except PETSc.Error:
            pass
        finally:
            try:
                obj.destroy()
            except PETSc.Error:
                pass
    return have


def _by_value(suffix, value, given):
    """The option ending in `suffix` whose value is `value` (the one PETSc complains about)."""
    hits = [k for k, v in given.items() if (k == suffix or k.endswith("_" + suffix))
            and v == value]
    return hits[0] if hits else suffix


def _option_message(error, trial, sources, given, prefix):
    """PETSc's error about the options as one line: the option, its value, what is allowed."""
    text = _petsc_reason(error)
    m = re.search(r"Unable to find requested (PC|KSP) type ?(\S*)", text)
    if m:
        kind, value = m.groups()
        if not value:
            name = "pc_type" if kind == "PC" else "ksp_type"
            name = next((k for k, v in given.items() if k.endswith(name) and v in (None, "")),
                        prefix + name)
            return _named(name, given, sources, "has no value: give one, e.g. -"
                          + ("pc_type hypre" if kind == "PC" else "ksp_type cg"))
        name = _by_value("pc_type" if kind == "PC" else "ksp_type", value, given)
        have = _registered(kind)
        what = "preconditioner" if kind == "PC" else "Krylov method"
        near = difflib.get_close_matches(value, have, n=1)
        hint = f' (did you mean "{near[0]}"?)' if near else ""
        return _named(name, given, sources, f"not a {what} this PETSc has{hint}; it has: "
                      + ", ".join(have))
    m = re.search(r"Unknown option (\S*) for -(\S+)\. Available options: (.*)", text)
    if m:
        value, name, choices = m.groups()
        name = name[len(trial) - len(prefix):] if name.startswith(trial) else name
        return _named(name, given, sources, "not a value PETSc knows; it knows: "
                      + ", ".join(choices.split()))
    m = re.search(r"Unknown GAMG type (\S*) given", text)
    if m:
        name = _by_value("pc_gamg_type", m.group(1), given)
        kinds = sorted(getattr(PETSc.PC.GAMGType, a) for a in dir(PETSc.PC.GAMGType)
                       if not a.startswith("_"))
        return _named(name, given, sources, "not a GAMG type; PETSc knows: " + ", ".join(kinds))
    m = re.search(r"Input string (\S*) has no (numeric|integer) value", text)
    if m:
        value, kind = m.groups()
        hits = [k for k, v in given.items() if v == value]
        return _named(hits[0] if hits else "?", given, sources,
                      "must be a number" if kind == "numeric" else "must be an integer")
    m = re.search(r"Could not locate (?:a )?solver type (\S* )?for factorization type (\S+) "
                  r"and matrix type (\w+)", text)
    if m:
        solver, factor, mat = m.groups()
        if solver:
            name = _by_value("pc_factor_mat_solver_type", solver.strip(), given)
            return _named(name, given, sources, f"PETSc has no such {factor} solver for {mat} "
                          "matrices (see https://petsc.org/release/overview/linear_solve_table/)")
        return _named(prefix + "pc_type", given, sources, f"PETSc has no {factor} "
                      f"factorisation for {mat} matrices (on several ranks: -pc_type bjacobi "
                      f"-sub_pc_type {factor.lower()})")
    shown = " ".join(f"-{k}" + (f" {v}" if v not in (None, "") else "")
                     for k, v in given.items() if not _SILENT.search(k))
    where = sorted({sources[k] for k in given if k in sources}) or ["PETSc options"]
    return f"{', '.join(where)}: PETSc rejects the solver options ({shown}): {text}"


def _petsc_reason(error):
    """The message of a petsc4py error without PETSc's call stack: '... at file.c:123' lines
    dropped, the rest joined on one line."""
    lines = [re.sub(r"^\[\d+\]\s*", "", ln).strip() for ln in str(error).splitlines()[1:]]
    lines = [ln for ln in lines if ln and not re.search(r"\(\) at \S+:\d+$", ln)]
    return "; ".join(lines) or str(error).splitlines()[0]


def _reason_name(reason):
    names = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}
    return f"{names.get(reason, reason)} ({reason})"
