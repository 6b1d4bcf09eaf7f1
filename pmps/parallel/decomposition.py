"""Domain decomposition by weighted slabs: each rank owns the particles inside its slab.

Slabs cut the longer side of the domain; their boundaries are quantiles of the particle weight
along that axis, recomputed from a global histogram (no rank ever gathers the particles) when the
imbalance passes `imbalance` (5 %). Ghosts are the particles of other ranks within `ghost_width`
of a slab; migration sends every particle to the owner of its new position. All exchanges are
mpi4py Alltoallv calls on numpy buffers, so they work for any number of ranks, also when a
slab is narrower than the ghost layer or empty.
"""
import numpy as np


# Relative cost of a particle kind. A fluid particle is the centre of seven neighbour passes
# (list, n*, viscosity, two collision passes, PPE, gradient), a wall of two or three (list, n*,
# the PPE where wet); dummies are only neighbours (no list row, no PPE row).
KIND_WEIGHT = np.array([1.0, 0.3, 0.05])
# What every particle costs, centre or not (cell sort, ghosts, migration): a dummy's weight.
BASE_WEIGHT = KIND_WEIGHT[2]
HISTOGRAM_BINS = 4096


def particle_weight(kind, row_entries=None, full_row=1.0):
    """The cost weight of each particle. Without a neighbour list, KIND_WEIGHT by kind; with
    one, BASE_WEIGHT plus the kind's weight times the particle's row entries over a full row's
    (`full_row`): every neighbour pass costs in proportion to the entries it reads, so a dry wall
    (an empty row; most walls of the empty part of a dam-break tank) or an inactive particle
    weighs as a dummy, and a fluid particle at the surface less than one in the bulk. Weighed by
    kind alone, a 3D dam break (400k, 2 ranks) left one rank 1.2 times the other's list entries.
    """
    weights = KIND_WEIGHT[kind]
    if row_entries is not None:
        weights = BASE_WEIGHT + weights * (row_entries / full_row)
    return weights


class SlabDecomposition:
    def __init__(self, comm, lower, upper, ghost_width, imbalance=0.05):
        self.comm = comm
        self.size = comm.size
        self.rank = comm.rank
        lower = np.asarray(lower, float)
        upper = np.asarray(upper, float)
        self.axis = int(np.argmax(upper - lower))
        self.lo, self.hi = float(lower[self.axis]), float(upper[self.axis])
        self.ghost_width = float(ghost_width)
        self.imbalance = imbalance
        self.cuts = np.linspace(self.lo, self.hi, self.size + 1)
        self.cuts[0], self.cuts[-1] = -np.inf, np.inf
        self.rebalances = 0

    # -- ownership -------------------------------------------------------------------------
    def owner(self, pos):
        return np.searchsorted(self.cuts[1:-1], pos[:, self.axis], side="right").astype(np.int64)

    def balance(self, pos, weights, force=False):
        """Move the cuts to the quantiles of the particles' cost weights (`particle_weight`)
        along the axis when the imbalance passes the threshold, or whenever `force`.

        Returns True when the cuts changed (the caller then migrates).
        """
        if self.size == 1:
            return False
        load = np.array([weights.sum()])
        loads = np.empty(self.size)
        self.comm.Allgather(load, loads)
        mean = loads.mean()
        if mean == 0.0 or (not force and loads.max() <= (1.0 + self.imbalance) * mean):
            return False
        x = np.clip(pos[:, self.axis], self.lo, self.hi)
        hist, edges = np.histogram(x, bins=HISTOGRAM_BINS, range=(self.lo, self.hi), weights=weights)
        total = np.empty_like(hist)
        self.comm.Allreduce(hist, total)
        cdf = np.concatenate([[0.0], np.cumsum(total)])
        targets = cdf[-1] * np.arange(1, self.size) / self.size
        inner = np.interp(targets, cdf, edges)
        self.cuts = np.concatenate([[-np.inf], inner, [np.inf]])
        self.rebalances += 1
        return True

    # -- exchanges ------------------------------------------------------------------------
    def _alltoallv(self, send, counts, recv_counts):
        """Exchange rows of `send` (grouped by destination rank, counts per rank)."""
        row = int(np.prod(send.shape[1:]))
        recv = np.empty((int(recv_counts.sum()),) + send.shape[1:], send.dtype)
        sc = counts * row
        rc = recv_counts * row
        sd = np.concatenate([[0], np.cumsum(sc)[:-1]])
        rd = np.concatenate([[0], np.cumsum(rc)[:-1]])
        self.comm.Alltoallv([np.ascontiguousarray(send), (sc, sd)], [recv, (rc, rd)])
        return recv

    def migrate(self, fields):
        """Send each owned particle to the owner of its position. fields: dict of (m, ...) arrays,
        must include 'position'. Returns the new dict; particles that stay keep their order."""
        if self.size == 1:
            return fields
        dest = self.owner(fields["position"])
        leaving = dest != self.rank
        if self.sum(int(np.count_nonzero(leaving))) == 0:
            return fields  # most steps: nobody crosses a cut
        # only the leavers travel; the others stay in place, the arrivals are appended
        idx = np.flatnonzero(leaving)
        order = idx[np.argsort(dest[idx], kind="stable")]
        counts = np.bincount(dest[idx], minlength=self.size).astype(np.int64)
        recv_counts = np.empty(self.size, np.int64)
        self.comm.Alltoall(counts, recv_counts)
        stay = ~leaving
        return {name: np.concatenate([a[stay], self._alltoallv(a[order], counts, recv_counts)])
                for name, a in fields.items()}

    def plan_ghosts(self, pos, searchable):
        """Find which owned particles each other rank needs (within ghost_width of its slab).

        Stores the plan used by `ghosts`; returns the number of ghosts this rank receives.
        """
        if self.size == 1:
            self._send_idx = np.empty(0, np.int64)
            self._send_counts = np.zeros(1, np.int64)
            self._recv_counts = np.zeros(1, np.int64)
            return 0
        x = pos[:, self.axis]
        idx_all = []
        counts = np.zeros(self.size, np.int64)
        for q in range(self.size):  # loop over ranks, not particles
            if q == self.rank:
                continue
            lo = self.cuts[q] - self.ghost_width
            hi = self.cuts[q + 1] + self.ghost_width
            sel = np.flatnonzero(searchable & (x >= lo) & (x < hi))
            idx_all.append(sel)
            counts[q] = sel.size
        self._send_idx = np.concatenate(idx_all) if idx_all else np.empty(0, np.int64)
        self._send_counts = counts
        self._recv_counts = np.empty(self.size, np.int64)
        self.comm.Alltoall(counts, self._recv_counts)
        return int(self._recv_counts.sum())

    def ghosts(self, owned):
        """Values of an owned-particle array at this rank's ghosts (plan from plan_ghosts)."""
        if self.size == 1:
            return owned[:0]
        return self._alltoallv(owned[self._send_idx], self._send_counts, self._recv_counts)

    # -- global reductions ----------------------------------------------------------------
    def sum(self, value):
        from mpi4py import MPI
        return self.comm.allreduce(value, op=MPI.SUM)

    def max(self, value):
        from mpi4py import MPI
        return self.comm.allreduce(value, op=MPI.MAX)

    def exscan_offset(self, count, also=0):
        """Global offset of this rank's first item when every rank has `count` items, their
        total, and the total over the ranks of `also` (a second count, in the same allgather)."""
        counts = self.comm.allgather((int(count), int(also)))
        return (sum(c for c, _ in counts[: self.rank]), sum(c for c, _ in counts),
                sum(a for _, a in counts))

