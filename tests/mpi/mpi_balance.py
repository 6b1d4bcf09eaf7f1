"""Run under mpiexec by test_parallel.py: load balance and conservation through migration."""
import sys

import numpy as np
from helper_result import emit

from pmps.io.case import load_case
from pmps.io.geometry import build_local_particles
from pmps.parallel.petsc import init

init([])
from mpi4py import MPI  # noqa: E402

from pmps import FLUID  # noqa: E402
from pmps.solver import Simulation  # noqa: E402

comm = MPI.COMM_WORLD
case = load_case(sys.argv[1], sys.argv[3:])
steps = int(sys.argv[2])
sim = Simulation(case, build_local_particles(case, comm), comm)
n_total = sim.n_total
n_fluid = sim.fluid_count0
worst = 0.0
for _ in range(steps):
    sim.advance(1.0)
    o = sim.owned
    load = sim.weights().sum()
    loads = comm.allgather(load)
    worst = max(worst, max(loads) / np.mean(loads) - 1)
    ids = np.concatenate(comm.allgather(o["gid"]))
    assert len(ids) == n_total and np.array_equal(np.sort(ids), np.arange(n_total)), "lost or doubled"
    assert sim.count(FLUID) == n_fluid
    # every owned particle lies in this rank's slab
    own = sim.decomp.owner(o["position"])
    assert (own == comm.rank).all(), "a particle sits on the wrong rank"
# the work: the entries of the last list (every neighbour pass is over them) on each rank
entries = comm.allgather(int(sim.neighbours.end[-1]) if len(sim.centres) else 0)
if comm.rank == 0:
    # imbalance is corrected the step after it passes 5 %; a step's motion adds a little
    emit({"worst_imbalance": worst, "rebalances": sim.decomp.rebalances,
          "entries_imbalance": max(entries) / np.mean(entries) - 1})
