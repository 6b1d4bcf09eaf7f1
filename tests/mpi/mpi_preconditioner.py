"""Run under mpiexec by test_parallel.py: is the default multigrid V-cycle a symmetric positive
definite operator (what CG needs of a preconditioner) on this many ranks?

A few steps of the dam break at a spacing that gives the default hypre preconditioner, then the
set-up PC of the last step is applied to random vectors x, y: reports (one result line) max |<y,Mx> - <x,My>| /
(|<y,Mx>| + |<x,My>|) and min <x,Mx>/<x,x>. argv: spacing [m], then optionally hypre options
(name value ..., without "-pc_"): a second result line is then the check of a PC built on the same
matrix with the defaults changed so.
"""
import sys

import numpy as np
from helper_result import emit

from pmps.io.case import load_case
from pmps.io.geometry import build_local_particles
from pmps.parallel.petsc import init

case = load_case("cases/dam_break.toml", [f"particles.spacing={sys.argv[1]}"])
init(case.data["solver"]["options"].split())
from mpi4py import MPI  # noqa: E402

from pmps.parallel.petsc import PETSc  # noqa: E402
from pmps.physics.pressure.solve import HYPRE_DEFAULTS  # noqa: E402
from pmps.solver import Simulation  # noqa: E402

comm = MPI.COMM_WORLD
sim = Simulation(case, build_local_particles(case, comm), comm)
for _ in range(3):
    sim.advance(1.0)
ksp = sim.pressure_solver.ksp
pc = ksp.getPC()
_, P = ksp.getOperators()


def check(pc):
    """(largest asymmetry, smallest Rayleigh quotient) of pc over 10 random pairs."""
    rng = np.random.default_rng(12345 + comm.rank)
    x, y, mx, my = (P.createVecRight() for _ in range(4))
    asymmetry, rayleigh = 0.0, np.inf
    for _ in range(10):
        x.getArray()[:] = rng.standard_normal(x.getLocalSize())
        y.getArray()[:] = rng.standard_normal(y.getLocalSize())
        pc.apply(x, mx)
        pc.apply(y, my)
        a, b = y.dot(mx), x.dot(my)
        asymmetry = max(asymmetry, abs(a - b) / (abs(a) + abs(b)))
        rayleigh = min(rayleigh, x.dot(mx) / x.dot(x))
    return asymmetry, rayleigh


def report(pc):
    asymmetry, rayleigh = check(pc)
    if comm.rank == 0:
        emit({"pc": pc.getType(), "rows": P.getSize()[0], "asymmetry": asymmetry,
              "min_rayleigh": rayleigh})


report(pc)
changes = dict(zip(sys.argv[2::2], sys.argv[3::2]))
if changes:
    opts = PETSc.Options("check_")
    for k, v in HYPRE_DEFAULTS.items():
        opts[k] = v  # the keys start with pc_
    for k, v in changes.items():
        opts["pc_" + k] = v
    changed = PETSc.PC().create(comm=comm)
    changed.setOptionsPrefix("check_")
    changed.setOperators(P, P)
    changed.setType("hypre")
    changed.setFromOptions()
    changed.setUp()
    report(changed)
