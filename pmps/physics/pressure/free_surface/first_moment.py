"""The number-density test with a condition on the neighbourhood's first moment, after the
asymmetry condition of Khayyer, Gotoh & Shao (2009, Appl. Ocean Res. 31:111)."""
import numpy as np
from numba import njit

from pmps.core.kernel import separation, weight
from pmps.core.schema import Key, in_range
from pmps.core.vector import add, dot, scale, zero
from pmps.physics.pressure.free_surface import DETECTORS
from pmps.physics.pressure.free_surface.number_density import NumberDensityDetector


@njit(cache=True)
def first_moment(pos, centres, start, end, indices, re, out, dim):
    """out[k] = |sum_j w_ij r_ij| / sum_j w_ij |r_ij| for centre k over every neighbour kind
    within re, r_ij = r_j - r_i: 0 where the neighbours surround i evenly, 1 where they all lie
    in one direction (1 as well for a particle with no neighbour)."""
    for k in range(centres.shape[0]):
        i = centres[k]
        moment = zero(dim)
        total = 0.0
        for q in range(start[k], end[k]):
            j = indices[q]
            r_ij, r2, r = separation(pos, i, j, dim)
            w = weight(r, re)
            moment = add(moment, scale(w, r_ij))
            total += w * r
        out[k] = np.sqrt(dot(moment, moment)) / total if total > 0.0 else 1.0


@DETECTORS.register("first_moment")
class FirstMomentDetector(NumberDensityDetector):
    """The number-density test (n* < surface_beta n0) and a lopsided neighbourhood: the first
    moment |sum w r_ij| / sum w |r_ij| above `surface_moment`. Inside a disordered flow n* often
    dips below beta n0 (12 % of the particles at each step near the Lobovsky case's sensors); the
    number-density test alone holds each of them at p = 0. Their neighbourhood is still nearly
    symmetric, and this test keeps them in the PPE. On the ideal lattice (re = 2.1 l0) a flat
    surface's moment is 0.44 in 2D and 0.31 in 3D, that of a particle next to a vacancy 0.17 and
    0.06 at most (tests/unit/test_solver_steps.py). Use it with re_gradient = 2.1 (the two are
    the 3D defaults): with 2D's default 1.5 the pressure alternates from step to step
    (docs/validation.md)."""

    keys = {"surface_moment": Key("float", 0.2, in_range(0, 1), "",
                                  "first moment above it (and n* < beta n0) -> free surface")}

    def __init__(self, sim):
        super().__init__(sim)
        self.threshold = sim.case.data["method"]["surface_moment"]

    def detect(self, sim, n_star, counts):
        # the moment only where the number-density test holds: elsewhere it decides nothing, and
        # over every centre its pass took 4 % of a 3D step (100k, 1 rank)
        surface = super().detect(sim, n_star, counts)
        k = np.flatnonzero(surface)
        start, end, indices = sim.neighbours.short_rows()
        moment = np.zeros(k.size)
        first_moment(sim.local["position"], sim.centres[k], start[k], end[k], indices, sim.re_nd,
                     moment, sim.space)
        surface[k] = moment > self.threshold
        return surface
