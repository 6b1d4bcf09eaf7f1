"""One MPS time step as a list of verbs, over the particles this rank owns plus its ghosts.

    balance and migrate -> ghosts -> neighbours -> number density -> time step size
    -> move walls -> viscosity and gravity -> predict -> collide -> number density n*
    -> free surface -> pressure (PPE) -> pressure gradient correction -> wall collision
    -> leave the domain

The three steps of the seed (explicit viscosity and gravity; pressure Poisson equation;
pressure-gradient correction of velocity and position) are the middle of the list.
"""
import math

import numpy as np

from . import DUMMY, FLUID
from . import kernels as K
from .decomposition import SlabDecomposition
from .errors import SolverError
from .petsc import log_event

# Fields a kernel reads at ghosts; the rest is derived from these (density, viscosity).
GHOST_STATIC = ("kind", "fluid", "slip")

# The gradient correction is applied where the neighbourhood's moment matrix has a determinant of
# at least this fraction of the full lattice's: inside the fluid. Particles at the free surface,
# the front or in spray keep the K&O form; corrected there, the push of the pressurised particles
# behind is amplified and the dam-break front runs ahead (measured: 8.6 % vs 4.8 % off Martin &
# Moyce at threshold 0.1 vs 0.9).
CORRECTION_MIN_DET = 0.9
# Verlet skin of the neighbour list [l0]: two particles approach each other by at most
# 2 Courant l0 in a step's prediction; 25 % margin (a step that moves more rebuilds the list)
SKIN_PER_COURANT = 2.5


class Simulation:
    """The state of a run on one rank and the time step that advances it."""

    def __init__(self, case, particles, comm, restart=None):
        """particles: this rank's initial slab or the whole set (see below). restart: the state
        of a run between two steps (pmps.restart.load_restart): particles is then any block of
        them with their ids, and restart.time, .step and the per-particle .pressure and
        .active (aligned with particles) continue that run."""
        self.case = case
        self.comm = comm
        d = case.data
        m = d["method"]
        self.l0 = l0 = float(d["particles"]["spacing"])
        self.dim = K.DIM
        self.re_nd = m["re_number_density"] * l0
        self.re_grad = m["re_gradient"] * l0
        self.re_lap = m["re_laplacian"] * l0
        self.n0, _ = K.ideal_lattice_constants(m["re_number_density"])
        self.n0_grad, _ = K.ideal_lattice_constants(m["re_gradient"])
        self.n0_lap, self.lambda0 = K.ideal_lattice_constants(m["re_laplacian"], l0)
        self.neighbours0 = len(K.lattice_distances(m["re_number_density"]))
        # names are validated by the case schema (pmps.case.SCHEMA)
        self.source = m["source"]
        self.detector = m["surface_detector"]
        self.corrected_gradient = m["gradient"] == "corrected"
        self.surface_tension_model = m["surface_tension_model"]
        self.beta = m["surface_beta"]
        self.count_ratio = m["neighbour_count_ratio"]
        self.relaxation = m["relaxation"]
        self.compressibility = m["compressibility"]
        self.collision_distance = m["collision_distance"] * l0
        self.restitution = m["restitution"]
        self.clip_negative = m.get("clip_negative_pressure", True)
        ph = d["physics"]
        self.gravity = np.asarray(ph["gravity"], float)
        self.tank_amplitude, self.tank_period = ph["tank_amplitude"], ph["tank_period"]
        self.tank_cycles = ph["tank_cycles"]
        t = d["time"]
        self.courant, self.dt_max, self.end_time = t["courant"], t["dt_max"], t["end"]

        self.fluid_names = list(particles.fluid_names)
        fl = d["fluids"]
        dens = [fl[n]["density"] for n in self.fluid_names]
        visc = [fl[n].get("viscosity", 0.0) for n in self.fluid_names]
        # table index -1 (solids) is the last entry: walls take the first fluid's density so that
        # 2/(rho_i + rho_j) equals 1/rho for a one-fluid run
        self.density_table = np.array(dens + [dens[0]])
        self.viscosity_table = np.array(visc + [0.0])
        nu = np.array(visc) / np.array(dens)
        self.nu_max = float(nu.max()) if len(nu) else 0.0
        # several densities: a wall takes the density of the fluid it touches (solid_density)
        self.several_densities = len(set(dens)) > 1
        self.re_st = m["re_surface_tension"] * l0
        self.r0_st = 1.0   # zero of the pair force [l0]: Kondo et al.'s potential has its minimum at l0
        self.tension_coefficients, self.capillary_dt = surface_tension_setup(
            case, self.fluid_names, l0, m["re_surface_tension"], self.r0_st)
        self.sigma_table = np.array([fl[n]["surface_tension"] for n in self.fluid_names] + [0.0])
        # liquid-liquid tensions of the curvature model; its interface pass runs only when a
        # pair has one (a one-liquid run is the free-surface model alone)
        self.pair_sigma = interface_tensions(case, self.fluid_names)
        self.curvature_interfaces = bool(np.any(self.pair_sigma > 0))
        self.curvature_estimate = m.get("curvature_estimate", "fit")
        self.n_flat_st = K.flat_surface_number_density(m["re_surface_tension"])
        self.n0_st = K.ideal_lattice_constants(m["re_surface_tension"])[0]
        # a model with nothing to act on is off, and so is its capillary limit
        if self.surface_tension_model == "curvature":
            active = bool(np.any(self.sigma_table > 0)) or self.curvature_interfaces
        else:
            active = self.surface_tension_model != "none" and bool(np.any(self.tension_coefficients))
        if not active:
            self.surface_tension_model = "none"
            self.capillary_dt = math.inf

        dom = d["domain"]
        self.lower = np.asarray(dom["lower"], float)
        self.upper = np.asarray(dom["upper"], float)
        self.max_re = max(self.re_nd, self.re_grad, self.re_lap,
                          self.re_st if self.surface_tension_model != "none" else 0.0)
        self.skin = max(0.3, SKIN_PER_COURANT * self.courant) * l0
        self.list_radius = self.max_re + self.skin
        # number density, gradient and collisions read only the inner part of each row
        self.short_radius = max(self.re_nd, self.re_grad, self.collision_distance) + self.skin
        # room for the neighbours of a lattice particle, with margin for compression
        self.row_capacity = int(1.5 * math.pi * (self.list_radius / l0) ** 2) + 16
        self.decomp = SlabDecomposition(comm, self.lower, self.upper, self.list_radius)
        # the PPE's preconditioner is built on the couplings within this radius (0: on A itself)
        self.pc_radius = d["solver"]["preconditioner_radius"] * l0

        # `particles` is this rank's initial slab with its global ids (geometry.
        # build_local_particles), or the whole set (build_particles), of which it keeps its slab.
        if restart is None:
            owner = self.decomp.owner(particles.position)
            mine = np.flatnonzero(owner == comm.rank)
            stray = particles.gid is not None and mine.size != len(particles)
            if self.decomp.max(int(stray)):  # on every rank alike: none waits for the others
                raise ValueError("a slab-local particle set must hold only this rank's initial slab")
        else:
            mine = np.arange(len(particles))  # a block read from a file: migrated below
        gid = mine if particles.gid is None else particles.gid[mine]
        self.n_total = self.decomp.sum(int(mine.size))
        # collective below (the pistons' ghosts): every rank must agree
        self.has_pistons = bool(self.decomp.max(int(np.any(particles.piston[mine] >= 0))))
        self.owned = {
            "gid": gid.astype(np.int64),
            "kind": particles.kind[mine].astype(np.int8),
            "fluid": particles.fluid[mine].astype(np.int16),
            "slip": particles.slip[mine].astype(np.bool_),
            "piston": particles.piston[mine].astype(np.int16),
            "active": np.ones(mine.size, np.bool_),
            "position": particles.position[mine].astype(np.float64),
            "velocity": particles.velocity[mine].astype(np.float64),
            "pressure": np.zeros(mine.size),
            "number_density": np.zeros(mine.size),
            "home": particles.position[mine].astype(np.float64),
        }
        self.time = 0.0
        self.step_count = 0
        if restart is not None:
            self._restore(restart)
        self.start_time, self.start_step = self.time, self.step_count
        self.dt = 0.0
        self.cg_iterations = 0
        self.fluid_count0 = self.count(FLUID)
        self.pressure_solver = None  # created on the first step, after PETSc is initialised
        self.timers = {"neighbours": 0.0, "ppe_assembly": 0.0, "ppe_solve": 0.0, "rest": 0.0}
        # the same phases as PETSc log events, for -log_view
        self._events = {name: log_event(event) for name, event in (
            ("neighbours", "MPSNeighbours"), ("assembly", "MPSAssembly"), ("kernels", "MPSKernels"))}
        self._prepare()
        self._number_density_now()

    def _restore(self, state):
        """Continue a run: its time, step, pressures (the warm start and the compressibility
        term of the next PPE), which particles are still in the domain, and the pistons' home
        positions; then every particle goes to the rank whose slab holds it."""
        o = self.owned
        self.time, self.step_count = float(state.time), int(state.step)
        o["pressure"] = np.asarray(state.pressure, np.float64).copy()
        o["active"] = np.asarray(state.active, np.bool_).copy()
        if self.has_pistons:
            from .geometry import piston_displacement
            sel = np.flatnonzero(o["piston"] >= 0)
            disp = np.asarray(piston_displacement(self.case, self.time)).reshape(-1, 2)
            o["home"][sel] = o["position"][sel] - disp[o["piston"][sel]]
        self.owned = self.decomp.migrate(o)

    # ------------------------------------------------------------------ bookkeeping
    def count(self, kind):
        o = self.owned
        return self.decomp.sum(int(np.count_nonzero((o["kind"] == kind) & o["active"])))

    def _prepare(self, migrate=True):
        """Balance, migrate, put in cell order, find ghosts, build local arrays and the
        neighbour list. migrate=False (mid-step, when the skin is used up): the owned particles
        keep their order, since arrays of this step refer to it; only ghosts and list anew."""
        self._events["neighbours"].begin()
        dec = self.decomp
        if migrate:
            if dec.size > 1:
                dec.balance(self.owned["position"], self.owned["kind"])
                self.owned = dec.migrate(self.owned)
            # cell order: neighbours are near in memory and the list rows ascending
            order = K.cell_order(self.owned["position"], self.owned["active"],
                                 K.neighbour_cell_size(self.list_radius), self.lower[0],
                                 self.lower[1])
            self.owned = {name: a[order] for name, a in self.owned.items()}
        o = self.owned
        n_ghost = dec.plan_ghosts(o["position"], o["active"])
        self.m = m = len(o["gid"])
        self.n_local = m + n_ghost
        L = self.local = {}
        for name in ("position", "velocity") + GHOST_STATIC:
            L[name] = np.concatenate([o[name], dec.ghosts(o[name])])
        L["density"] = self.density_table[L["fluid"]]
        L["viscosity"] = self.viscosity_table[L["fluid"]]
        # only active particles are sent as ghosts
        L["searchable"] = np.concatenate([o["active"], np.ones(n_ghost, np.bool_)])
        L["pressure"] = np.concatenate([o["pressure"], np.zeros(n_ghost)])
        self.centres = np.flatnonzero(o["active"] & (o["kind"] != DUMMY)).astype(np.int64)
        self._build_list()
        self._events["neighbours"].end()

    def _build_list(self):
        L = self.local
        # the number density at these positions comes with the list (same sums, one pass less)
        self.list_number_density = np.zeros(self.n_local)
        indptr, self.indices, self.short_end = K.neighbour_list(
            L["position"], L["searchable"], self.centres, self.list_radius, self.short_radius,
            self.row_capacity, self.lower[0], self.lower[1], self.re_nd, self.list_number_density,
            L["kind"])
        self.start, self.end = indptr[:-1], indptr[1:]
        self.list_position = L["position"].copy()

    def _update_ghosts(self, *names):
        if self.decomp.size == 1:
            return
        L, m = self.local, self.m
        for name in names:
            L[name][m:] = self.decomp.ghosts(L[name][:m])

    def _number_density_now(self):
        """n^k of the owned particles at the positions the list was built at (after _prepare)."""
        self.owned["number_density"][:] = self.list_number_density[: self.m]

    # ------------------------------------------------------------------ the time step
    def time_step_size(self):
        o = self.owned
        umax = self.decomp.max(K.max_fluid_speed(o["velocity"], o["kind"], o["active"]))
        dt = self.dt_max
        if umax > 0.0:
            dt = min(dt, self.courant * self.l0 / umax)
        if self.nu_max > 0.0:
            dt = min(dt, 0.125 * self.l0 ** 2 / self.nu_max)  # explicit viscosity stability
        return min(dt, self.capillary_dt)  # capillary waves: dt <= sqrt(rho l0^3 / (2 pi sigma))

    def advance(self, t_target):
        """Take one step towards t_target (never past it; the last steps are evened out)."""
        import time as _t
        t_start = _t.perf_counter()
        if self.pressure_solver is None:
            from .ppe import PressureSolver
            self.pressure_solver = PressureSolver(self.comm)
        kernels = self._events["kernels"]
        kernels.begin()
        dt = self.time_step_size()
        remaining = t_target - self.time
        dt = remaining / math.ceil(remaining / dt - 1e-9)
        self.dt = dt
        L, c = self.local, self.centres
        pos, vel = L["position"], L["velocity"]
        n_now = self.owned["number_density"]

        self.move_walls(self.time + dt)
        if self.several_densities:
            self.wall_density()
        acc = np.zeros((self.n_local, 2))
        K.viscosity_and_gravity(pos, vel, L["kind"], L["slip"], L["density"], L["viscosity"], c,
                                self.start, self.end, self.indices, self.re_lap,
                                2 * self.dim / (self.lambda0 * self.n0_lap),
                                self.body_force(self.time + 0.5 * dt), acc)
        self.surface_tension(acc)
        K.predict(pos, vel, acc, L["kind"], c, dt)
        self._update_ghosts("position", "velocity")
        kernels.end()  # the skin check and a mid-step list rebuild count as neighbours
        t_skin = _t.perf_counter()
        self._check_skin()
        t_skin = _t.perf_counter() - t_skin
        kernels.begin()
        L, c = self.local, self.centres
        pos, vel = L["position"], L["velocity"]
        K.collision(pos, vel, L["kind"], L["density"], c, self.start, self.short_end, self.indices,
                    self.collision_distance, self.restitution, dt)
        self._update_ghosts("position", "velocity")

        n_star = np.zeros(self.n_local)
        # the mixed source's divergence of u* in the same pass as n*
        div = np.zeros(self.n_local) if self.source == "mixed" else None
        counts = K.number_density(pos, c, self.start, self.short_end, self.indices, self.re_nd,
                                  n_star, vel, self.re_grad, self.dim / self.n0_grad, div)
        surface = self.free_surface(n_star[c], counts)
        t_mid = _t.perf_counter()
        kernels.end()
        pressure = self.pressure(dt, surface, n_now, n_star, div)
        kernels.begin()
        self.pressure_gradient(dt)
        self.wall_collision(dt)
        self.leave_domain()
        self.time += dt
        self.step_count += 1
        t_end = _t.perf_counter()
        kernels.end()
        self.timers["rest"] += (t_mid - t_start - t_skin) + (t_end - self._t_solved)
        self._prepare()
        self.timers["neighbours"] += t_skin + _t.perf_counter() - t_end
        self._number_density_now()
        return pressure

    def body_force(self, t):
        """Gravity plus, when the tank moves (physics.tank_amplitude), the inertial force of its
        frame: the tank at x = A (1 - cos w t) accelerates at A w^2 cos w t, so the fluid in its
        frame feels -A w^2 cos w t along x (at the step's midpoint time t) [m/s^2]."""
        if self.tank_amplitude == 0.0:
            return self.gravity
        w = 2.0 * math.pi / self.tank_period
        if self.tank_cycles and t >= self.tank_cycles * self.tank_period:
            return self.gravity
        return self.gravity + np.array([-self.tank_amplitude * w * w * math.cos(w * t), 0.0])

    def surface_tension(self, acc):
        """Add the surface-tension acceleration of fluid centres to acc (method.surface_tension_model).

        "curvature" (default): a continuum surface force sigma kappa n / (rho l0) on the surface
        row, kappa from the particle number density after Nomura et al. 2001 and Duan, Koshizuka
        & Oka 2003 (Nucl. Eng. Des. 225:37), refined by a parabola fit through the surface row
        (`kernels.surface_curvature`, `kernels.curvature_fit`, `kernels.curvature_force`). At a
        liquid-liquid interface the same estimate of each fluid's own particles (the other
        fluids outside, a colour function; `kernels.interface_curvature`), sigma_ab kappa n
        shared by the two rows that face each other, sigma_ab from `interface_tensions`.
        "potential": the inter-particle potential force of Kondo, Koshizuka,
        Suzuki & Takimoto 2007 (FEDSM2007-37215), `kernels.potential_force`, with the pair
        coefficients of `surface_tension_setup` (surface energy = sigma; interfacial tension
        between liquids; Young's equation at walls). "none": nothing.
        """
        if self.surface_tension_model == "none":
            return
        L = self.local
        if self.surface_tension_model == "curvature":
            sigma = self.sigma_table[L["fluid"]]
            self.curvature = self._surface_force(acc, sigma)
            if self.curvature_interfaces:
                self.interface_curvature = self._interface_force(acc)
            return
        K.potential_force(L["position"], L["kind"], L["fluid"], L["density"],
                          self.tension_coefficients, self.centres, self.start, self.end, self.indices,
                          self.re_st, self.l0, self.r0_st * self.l0, acc)

    def _surface_force(self, acc, sigma):
        """Free surfaces: the surface row's curvature (`kernels.surface_curvature`), refined by
        the fit, and its force (`kernels.curvature_force`); returns the smoothed curvature."""
        L = self.local
        L["curvature"] = np.zeros(self.n_local)
        L["surface_row"] = np.zeros(self.n_local)
        K.surface_curvature(L["position"], L["kind"], sigma, self.centres, self.start, self.end,
                            self.indices, self.re_st, self.l0, self.n_flat_st, self.n0_st,
                            L["curvature"], L["surface_row"])
        self._curvature_refine("curvature", "surface_row", False)
        smoothed = np.zeros(self.n_local)
        K.curvature_force(L["position"], L["kind"], sigma, L["density"], self.centres,
                          self.start, self.end, self.indices, self.re_st, self.l0, L["curvature"],
                          L["surface_row"], acc, smoothed)
        return smoothed

    def _interface_force(self, acc):
        """Liquid-liquid interfaces: each fluid's own curvature (`kernels.interface_curvature`),
        refined by the fit, and the force sigma_ab kappa grad c (`kernels.interface_force`, the
        colour gradient with the number-density radius); returns the smoothed curvature."""
        L = self.local
        L["interface_curvature"] = np.zeros(self.n_local)
        L["interface_row"] = np.zeros(self.n_local)
        K.interface_curvature(L["position"], L["kind"], L["fluid"], self.pair_sigma, self.centres,
                              self.start, self.end, self.indices, self.re_st, self.l0,
                              self.n_flat_st, self.n0_st, L["interface_curvature"],
                              L["interface_row"])
        self._curvature_refine("interface_curvature", "interface_row", True)
        smoothed = np.zeros(self.n_local)
        K.interface_force(L["position"], L["kind"], L["fluid"], self.pair_sigma, L["density"],
                          self.centres, self.start, self.end, self.indices, self.re_nd,
                          self.dim / self.n0, self.re_st, L["interface_curvature"],
                          L["interface_row"], acc, smoothed)
        return smoothed

    def _curvature_refine(self, curv, row, colour):
        """Rows and curvatures to the ghosts; with curvature_estimate "fit" the parabola fit
        (`kernels.curvature_fit`) replaces the number-density estimate (and goes to the ghosts)."""
        L = self.local
        self._update_ghosts(curv, row)
        if self.curvature_estimate == "fit":
            fit = np.zeros(self.n_local)
            K.curvature_fit(L["position"], L["kind"], L["fluid"], L[row], L[curv], self.centres,
                            self.start, self.end, self.indices, self.re_st,
                            6.0 * self.n_flat_st * self.l0 ** 2 / self.re_st ** 3, colour, fit)
            L[curv] = fit
            self._update_ghosts(curv)

    def wall_density(self):
        """Walls take the density of the fluid they touch (w-weighted over the Laplacian radius;
        the first fluid's when none is near), so that a_ij = w_ij 2/(rho_i + rho_j) of a fluid
        next to a wall is its own 1/rho. Exchanged to the ghosts: the PPE matrix stays symmetric."""
        L = self.local
        K.solid_density(L["position"], L["kind"], L["density"], self.centres, self.start, self.end,
                        self.indices, self.re_lap, float(self.density_table[-1]), L["density"])
        self._update_ghosts("density")

    def move_walls(self, t_new):
        """Pistons move with their prescribed kinematics; other solids stay put (velocity 0)."""
        if not self.has_pistons:
            return
        from .geometry import piston_displacement, piston_velocity
        o = self.owned
        L = self.local
        pist = o["piston"]
        sel = np.flatnonzero(pist >= 0)
        disp = np.asarray(piston_displacement(self.case, t_new)).reshape(-1, 2)
        velo = np.asarray(piston_velocity(self.case, self.time)).reshape(-1, 2)
        L["position"][sel] = o["home"][sel] + disp[pist[sel]]
        L["velocity"][sel] = velo[pist[sel]]
        self._update_ghosts("position", "velocity")

    def _check_skin(self):
        moved = K.max_displacement(self.local["position"], self.list_position, self.centres)
        if self.decomp.max(moved) > 0.5 * self.skin:
            # rare: re-plan ghosts and rebuild the list at the predicted positions
            self._sync_owned("position", "velocity")
            self._prepare(migrate=False)
            if self.several_densities:
                self.wall_density()

    def _sync_owned(self, *names):
        for name in names:
            self.owned[name][:] = self.local[name][: self.m]

    def free_surface(self, n_star, counts):
        """Boolean per centre: a free-surface particle (Dirichlet p = 0)."""
        if self.detector == "number_density":
            return n_star < self.beta * self.n0
        return counts < self.count_ratio * self.neighbours0

    def pressure(self, dt, surface, n_now, n_star, div):
        """Assemble and solve the PPE; the pressure of every owned particle and of the ghosts."""
        import time as _t
        t0 = _t.perf_counter()
        assembly = self._events["assembly"]
        assembly.begin()
        L, m, c = self.local, self.m, self.centres
        unknown_centre = ~surface
        rows_local = np.full(c.size, -1, np.int64)
        n_rows = int(np.count_nonzero(unknown_centre))
        offset, n_global = self.decomp.exscan_offset(n_rows)
        rows_local[unknown_centre] = np.arange(n_rows)
        unknown = np.full(self.n_local, -1, np.int64)
        unknown[c[unknown_centre]] = offset + np.arange(n_rows)
        if self.decomp.size > 1:
            unknown[m:] = self.decomp.ghosts(unknown[:m])
        shift = self.compressibility / dt ** 2
        scale = self.lambda0 * self.n0_lap / (2 * self.dim)
        pc_radius = (self.pc_radius if self.pressure_solver.wants_sparser_pc_matrix(n_global)
                     else 0.0)
        a_csr, pc_csr = K.ppe_matrix(L["position"], L["kind"], L["density"], unknown, c,
                                      self.start, self.short_end, self.end, self.indices,
                                      self.re_lap, scale * shift, rows_local, pc_radius, offset,
                                      offset + n_rows, self.pressure_solver.index_like)
        source = self.source_term(dt, n_now, n_star, div)
        p_old = L["pressure"][c[unknown_centre]]
        rhs = -scale * (source[unknown_centre] - shift * p_old)
        t1 = _t.perf_counter()
        assembly.end()
        try:
            p_rows = self.pressure_solver.solve(a_csr, pc_csr if pc_radius > 0 else None, rhs,
                                                p_old, n_global)
        except SolverError as e:
            raise SolverError(f"step {self.step_count + 1}, t = {self.time + dt:.6g} s: {e}") from None
        t2 = _t.perf_counter()
        self.cg_iterations = self.pressure_solver.iterations
        p = np.zeros(self.n_local)
        p[c[unknown_centre]] = p_rows
        if self.clip_negative:
            np.maximum(p, 0.0, out=p)
        L["pressure"] = p
        self._update_ghosts("pressure")
        self.owned["pressure"][:] = p[:m]
        self.timers["ppe_assembly"] += t1 - t0
        self.timers["ppe_solve"] += t2 - t1
        self._t_solved = t2
        return p[:m]

    def source_term(self, dt, n_now, n_star, div):
        """Right-hand side S of (1/rho) lap p = S at the centres [1/s^2].

        "mixed" (default; Tanaka & Masunaga 2010, J. Comput. Phys. 229:4279): the velocity
        divergence of the predicted field plus a small relaxation of the number-density error,
        S = div u*/dt + gamma (n0 - n^k)/(n0 dt^2); with the quasi-compressibility term
        (alpha/dt^2)(p - p^k) it damps the pressure noise of the original source. "original" (Koshizuka & Oka 1996, the
        seed's formula 10): S = gamma (n0 - n*)/(n0 dt^2), computed from the predicted n*.
        div: div u* at the local particles (advance computes it with n*; None for "original").
        """
        c = self.centres
        if self.source == "mixed":
            n_k = np.asarray(n_now)[c]
            return div[c] / dt + self.relaxation * (self.n0 - n_k) / (self.n0 * dt * dt)
        return self.relaxation * (self.n0 - n_star[c]) / (self.n0 * dt * dt)

    def pressure_gradient(self, dt):
        L = self.local
        K.pressure_gradient_correction(L["position"], L["velocity"], L["pressure"], L["kind"],
                                       L["density"], self.centres, self.start, self.short_end,
                                       self.indices, self.re_grad, self.dim / self.n0_grad, dt,
                                       self.corrected_gradient, CORRECTION_MIN_DET)
        self._sync_owned("position", "velocity")

    def wall_collision(self, dt):
        """Walls stay impermeable through the pressure correction. At an impact a free-surface
        particle (p = 0) between the wall and a neighbour holding the impact pressure is pushed
        by it toward the wall, whose surface particles hold p = 0 too; the correction can carry
        it most of a spacing into the wall in one step (seen as particles shot off at tens of
        m/s in the dam break at t = 0.35 s). Fluid-solid pairs closer than the collision
        distance and approaching after the correction collide as after the prediction."""
        L = self.local
        K.collision(L["position"], L["velocity"], L["kind"], L["density"], self.centres,
                    self.start, self.short_end, self.indices, self.collision_distance,
                    self.restitution, dt, True)
        self._sync_owned("position", "velocity")

    def leave_domain(self):
        """A fluid particle outside the domain is deactivated: frozen, out of every sum."""
        o = self.owned
        K.deactivate_outside(o["position"], o["velocity"], o["pressure"], o["active"],
                             self.lower, self.upper)


def surface_tension_setup(case, fluid_names, l0, re_over_l0, r0_over_l0=1.0):
    """Pair coefficients C[a, b] [N/m^3] of the potential model and the capillary time step.

    From the work of adhesion W_ab of each pair [N/m] and the lattice sum S of
    `kernels.potential_lattice_sum`: C_ab = W_ab / (S l0^2) (Kondo et al. 2007: the energy of a
    cut through the lattice is the energy of the two surfaces it makes).
      - a fluid with itself: W_aa = 2 sigma_a;
      - two fluids: W_ab = sigma_a + sigma_b - sigma_ab (Dupre), sigma_ab the [[interface]]
        tension; without one, Girifalco & Good's geometric mean W_ab = 2 sqrt(sigma_a sigma_b),
        i.e. sigma_ab = (sqrt sigma_a - sqrt sigma_b)^2;
      - a fluid with walls (last column): W = sigma_a (1 + cos theta_a) (Young-Dupre), theta_a
        the fluid's contact_angle; Kondo et al.'s C_ls = C_ll (1 + cos theta)/2.
    The capillary limit dt <= sqrt(rho l0^3 / (2 pi sigma)) (Brackbill et al. 1992) uses each
    fluid's largest tension (against the void or another fluid).
    """
    d = case.data
    fl = d["fluids"]
    nf = len(fluid_names)
    sig = np.array([fl[n]["surface_tension"] for n in fluid_names], float)
    rho = np.array([fl[n]["density"] for n in fluid_names], float)
    theta = np.radians([fl[n].get("contact_angle", 90.0) for n in fluid_names])
    tension = interface_tensions(case, fluid_names)
    work = np.zeros((nf, nf + 1))
    sig_max = sig.copy()
    for a in range(nf):
        work[a, nf] = sig[a] * (1.0 + math.cos(theta[a]))
        for b in range(nf):
            if a == b:
                work[a, a] = 2.0 * sig[a]
                continue
            s_ab = tension[a, b]
            work[a, b] = sig[a] + sig[b] - s_ab
            sig_max[a] = max(sig_max[a], s_ab)
    coeff = work / (K.potential_lattice_sum(re_over_l0, r0_over_l0) * l0 * l0)
    with np.errstate(divide="ignore"):
        dt = np.where(sig_max > 0, np.sqrt(rho * l0 ** 3 / (2 * math.pi * np.maximum(sig_max, 1e-300))),
                      np.inf)
    return coeff, float(dt.min()) if nf else math.inf



def interface_tensions(case, fluid_names):
    """Interfacial tension sigma_ab [N/m] of every pair of fluids (zero diagonal), both models.

    The [[interface]] tension where one is given; otherwise Girifalco & Good's geometric-mean
    rule (J. Phys. Chem. 61:904, 1957), work of adhesion W_ab = 2 sqrt(sigma_a sigma_b), i.e.
    sigma_ab = (sqrt sigma_a - sqrt sigma_b)^2: zero for two fluids of equal surface tension and
    for a fluid without one next to any other.
    """
    fl = case.data["fluids"]
    nf = len(fluid_names)
    sig = [fl[n]["surface_tension"] for n in fluid_names]
    out = np.zeros((nf, nf))
    for a in range(nf):
        for b in range(nf):
            if a != b:
                out[a, b] = (math.sqrt(sig[a]) - math.sqrt(sig[b])) ** 2
    for itf in case.data.get("interface", []):
        a, b = (fluid_names.index(x) for x in itf["fluids"])
        out[a, b] = out[b, a] = itf["tension"]
    return out
