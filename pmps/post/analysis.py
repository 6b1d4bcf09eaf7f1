"""Post-processing used by the validation tests and by users: surge front and residual column
height and their comparison with Martin & Moyce (1952); drop and layer measures for the
surface-tension tests."""
from pathlib import Path

import numpy as np

from pmps import FLUID


def surge_front(position, kind, active, wall_x=0.0, l0=None, min_neighbours=2):
    """Front position x_front - wall_x [m] of the fluid along the floor, per frame.

    The front is the largest x of a fluid particle that belongs to the connected water: a
    particle counts when at least `min_neighbours` other fluid particles lie within 1.5 l0, so
    that an isolated droplet thrown ahead does not define the front (as an experiment's eye would).
    """
    out = []
    for pos, act in zip(position, active):
        sel = (kind == FLUID) & act
        p = pos[sel]
        out.append(_front(p, l0, min_neighbours) - wall_x)
    return np.array(out)


def _front(p, l0, min_neighbours):
    order = np.argsort(p[:, 0])[::-1]
    i = _first_connected(p, order[: max(50, len(order) // 10)], l0, min_neighbours)
    return p[order[0] if i is None else i, 0] + 0.5 * l0  # the particle's extent, not its centre


def _first_connected(p, candidates, l0, min_neighbours):
    """The first of `candidates` (indices into p) with at least min_neighbours other particles
    of p within 1.5 l0: part of the connected water, not a lone drop. None if there is none."""
    for i in candidates:
        d = p - p[i]
        r = np.hypot(*d.T) if d.shape[1] == 2 else np.sqrt((d * d).sum(axis=1))
        if np.count_nonzero(r < 1.5 * l0) - 1 >= min_neighbours:
            return i
    return None


def reference_path(name):
    """The path of an experiment's data shipped with pmps (pmps/data/NAME)."""
    return Path(__file__).resolve().parents[1] / "data" / name


def dam_break_geometry(case):
    """The dam break's column from a case (a pmps Case or its data): its one [[fluid_block]] is
    the column, of width a (along x) and height n^2 a (along the last axis, up: y in 2D, z in
    3D), its left side against the wall at wall_x, its base on the floor at floor_y; g is the
    downward gravity. Raises ValueError for another case."""
    data = getattr(case, "data", case)
    blocks = data.get("fluid_block", [])
    if len(blocks) != 1:
        raise ValueError(f"the surge front and residual column need a dam break: one "
                         f"[[fluid_block]], the column (this case has {len(blocks)})")
    origin, size = blocks[0]["origin"], blocks[0]["size"]
    (x0, y0), (w, h) = (origin[0], origin[-1]), (size[0], size[-1])
    gravity = data.get("physics", {}).get("gravity", [0.0] * (len(origin) - 1) + [-9.81])
    if not gravity[-1] < 0:
        raise ValueError("the surge front and residual column need gravity pointing down "
                         f"(physics.gravity = {list(gravity)})")
    return {"a": float(w), "n2": float(h) / float(w), "wall_x": float(x0), "floor_y": float(y0),
            "g": float(-gravity[-1])}


def dam_break_curves(results, geometry=None):
    """The surge front (front - wall_x) and the residual column's height (column - floor_y)
    [m] at every complete frame of an output file opened with pmps.open, one frame read at a
    time; geometry from dam_break_geometry (default: the file's case). Returns a dict of
    arrays: time, front, column."""
    geo = geometry or dam_break_geometry(results.case)
    l0 = results.l0
    kind = results.kind
    time, front, column = [], [], []
    fields = ["position"] + (["active"] if "active" in results.fields else [])
    for fr in results.frames(fields=fields):
        act = fr.get("active", np.ones(len(kind), bool))
        time.append(fr.time)
        front.append(surge_front([fr["position"]], kind, [act], wall_x=geo["wall_x"], l0=l0)[0])
        column.append(column_height([fr["position"]], kind, [act], wall_x=geo["wall_x"],
                                    floor_y=geo["floor_y"], l0=l0)[0])
    return {"time": np.array(time), "front": np.array(front), "column": np.array(column)}


def load_reference(path):
    """A reference CSV (comment lines start with #) as a dict of columns."""
    lines = [ln.strip() for ln in open(path) if ln.strip() and not ln.lstrip().startswith("#")]
    names = [n.strip() for n in lines[0].split(",")]
    values = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    return {name: values[:, k] for k, name in enumerate(names)}


def compare_martin_moyce(time, front, a, reference, shift=0.175, g=9.81, t_range=(1.0, 3.1)):
    """Relative error of Z = x_front/a at the tabulated T = t sqrt(2g/a) (shifted and not)."""
    T_sim = time * np.sqrt(2 * g / a)
    Z_sim = front / a
    rows = []
    for T, Z in zip(reference["T"], reference["Z"]):
        if not (t_range[0] <= T <= t_range[1]):
            continue
        z_shift = np.interp(T, T_sim + shift, Z_sim)
        z_raw = np.interp(T, T_sim, Z_sim)
        rows.append((T, Z, z_shift, (z_shift - Z) / Z, z_raw, (z_raw - Z) / Z))
    return np.array(rows)


def column_height(position, kind, active, wall_x=0.0, floor_y=0.0, l0=None, strip=2.0,
                  min_neighbours=2):
    """Height h - floor_y [m] of the residual water column at the wall x = wall_x, per frame.

    The highest fluid particle (its top edge, y + l0/2) within `strip` l0 of the wall that
    belongs to the connected water (at least `min_neighbours` other fluid particles within
    1.5 l0): a drop falling back onto the column does not count. 0 when no water is there.
    """
    out = []
    for pos, act in zip(position, active):
        p = pos[(kind == FLUID) & act]
        near = p[:, 0] - wall_x < strip * l0
        highest_first = np.flatnonzero(near)[np.argsort(p[near, -1])[::-1]]
        i = _first_connected(p, highest_first[:50], l0, min_neighbours)
        out.append(0.0 if i is None else p[i, -1] + 0.5 * l0 - floor_y)
    return np.array(out)


def compare_column_height(time, height, a, n2, reference, shift=0.0, g=9.81, tau_max=3.5):
    """The residual column against Martin & Moyce's Table 6: H = h/(n^2 a) at the tabulated
    tau = t sqrt(g/a) up to tau_max. Rows: tau, H experiment, H simulated (at tau, and with the
    simulated tau shifted by `shift`), the differences as fractions of the initial height, and
    the relative error of the unshifted one."""
    tau_sim = time * np.sqrt(g / a)
    H_sim = height / (n2 * a)
    rows = []
    for tau, H in zip(reference["tau"], reference["H"]):
        if tau > tau_max:
            continue
        h_raw = np.interp(tau, tau_sim, H_sim)
        h_shift = np.interp(tau, tau_sim + shift, H_sim)
        rows.append((tau, H, h_raw, h_raw - H, (h_raw - H) / H, h_shift, h_shift - H))
    return np.array(rows)


# ----------------------------------------------------------------------------------------------
# Drops and layers (surface tension and several fluids)
# ----------------------------------------------------------------------------------------------
def mode_amplitude(position, active=None, n=4):
    """Signed mode-n shape measure of a drop per frame: sum r^n cos(n theta) / sum r^n about the
    centroid of the particles (positions (F, N, 2)). For n = 4 a square with its sides along the
    axes gives a negative value (its far points are at 45 degrees), a diamond a positive one."""
    out = []
    for k, pos in enumerate(position):
        p = pos if active is None else pos[active[k]]
        d = p - p.mean(axis=0)
        r = np.hypot(d[:, 0], d[:, 1])
        th = np.arctan2(d[:, 1], d[:, 0])
        out.append(float((r ** n * np.cos(n * th)).sum() / (r ** n).sum()))
    return np.array(out)


def zero_crossings(time, signal):
    """Times where signal changes sign (linear interpolation between frames)."""
    t, s = np.asarray(time), np.asarray(signal)
    k = np.flatnonzero(np.sign(s[:-1]) * np.sign(s[1:]) < 0)
    return t[k] - s[k] * (t[k + 1] - t[k]) / (s[k + 1] - s[k])


def lamb_period(n, sigma, rho, radius):
    """Period [s] of mode n of a 2D (cylindrical) drop: omega^2 = n (n^2 - 1) sigma / (rho R^3)
    (Rayleigh 1879; Lamb, Hydrodynamics: the free oscillations of a liquid cylinder)."""
    return 2 * np.pi / np.sqrt(n * (n * n - 1) * sigma / (rho * radius ** 3))


def sloshing_period(length, depth, g=9.81):
    """First natural period [s] of a rectangular tank of the length along the forcing and the
    water depth [m] (linear theory; Lamb 1932, art. 257; Faltinsen & Timokha 2009, ch. 4): the
    mode cos(pi x / L), uniform across the width, has w1^2 = g (pi/L) tanh(pi h/L), in 2D and
    in 3D whatever the width is."""
    k = np.pi / length
    return 2 * np.pi / np.sqrt(g * k * np.tanh(k * depth))


def drop_inside_pressure(time, position, pressure, fluid, l0, margin=4.0, t_from=0.005):
    """The pressure inside a drop, for Laplace's law: R, the radius of the disc (2D) or ball
    (3D) of the fluid particles' area or volume [m]; per frame the mean pressure of the fluid
    particles more than margin l0 inside R from the drop's centre of mass [Pa]; and the mean
    of those over the frames at t >= t_from [s]. position (F, N, d), pressure (F, N), fluid a
    mask of N."""
    from pmps.core.lattice import ball_volume
    dim = position.shape[-1]
    R = (fluid.sum() * l0 ** dim / ball_volume(dim, 1.0)) ** (1.0 / dim)
    per_frame = []
    for k in range(len(time)):
        p = position[k][fluid]
        d = np.sqrt(((p - p.mean(axis=0)) ** 2).sum(axis=1))
        per_frame.append(float(pressure[k][fluid][d < R - margin * l0].mean()))
    per_frame = np.array(per_frame)
    return float(R), per_frame, float(per_frame[np.asarray(time) >= t_from].mean())


def block_standard_error(values, blocks=4):
    """The standard error of the mean of a time series whose neighbouring samples are
    correlated (a drop's pressure oscillates over many frames): the series cut into `blocks`
    consecutive blocks, the standard deviation of the block means over sqrt(blocks)."""
    means = np.array([b.mean() for b in np.array_split(np.asarray(values, float), blocks)])
    return float(means.std(ddof=1) / np.sqrt(blocks))


def linear_fit(x, y):
    """Slope and intercept of the least-squares line y = a x + b."""
    a, b = np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)
    return float(a), float(b)


def fit_circle(points):
    """Centre (x, y) and radius of the least-squares circle through points (N, 2) (Kasa 1976:
    linear least squares of x^2 + y^2 + D x + E y + F = 0)."""
    p = np.asarray(points, float)
    A = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
    b = -(p ** 2).sum(axis=1)
    (D, E, F), *_ = np.linalg.lstsq(A, b, rcond=None)
    xc, yc = -D / 2, -E / 2
    return float(xc), float(yc), float(np.sqrt(xc * xc + yc * yc - F))


def sessile_drop_angle(position, l0, wall_y=0.0, skip_layers=2, bins=None):
    """Apparent contact angle of a 2D drop on a horizontal wall from one frame's fluid positions.

    The outline is the outermost particle in each angular bin about the foot of the drop's
    centroid on the wall line y = wall_y (the drop, a circle cut by the wall, is convex, so every
    ray from there meets its surface once), less the particles within `skip_layers` spacings of
    the wall line (the rows the wall's potential and the no-slip condition shape); a circle is
    fitted to their centres (`fit_circle`) and widened by l0/2 (a particle's extent, so that R is
    the radius of the liquid's surface). With h the height of the circle's centre above the wall
    line, theta = arccos(-h / R) (> 90 degrees when the centre is above the wall) and the contact
    line is where the circle meets the wall line, x = xc -+ sqrt(R^2 - h^2). Returns a dict:
    theta [deg], R, xc, h, left, right (contact-line x [m]; nan when the circle does not reach
    the wall line), and the outline used (M, 2).
    """
    p = np.asarray(position, float)
    d = p - np.array([p[:, 0].mean(), wall_y])
    ang = np.arctan2(d[:, 1], d[:, 0])
    dist = np.hypot(d[:, 0], d[:, 1])
    if bins is None:       # about one bin per surface particle of a half-disc of the drop's area
        bins = max(16, int(np.pi * np.sqrt(2 * len(p) / np.pi)))
    k = np.clip((ang / np.pi * bins).astype(int), 0, bins - 1)
    outer = []
    for b in range(bins):
        sel = np.flatnonzero(k == b)
        if sel.size:
            outer.append(sel[np.argmax(dist[sel])])
    outer = np.array(outer)
    outer = outer[p[outer, 1] > wall_y + skip_layers * l0]
    xc, yc, r = fit_circle(p[outer])
    R = r + 0.5 * l0
    h = yc - wall_y
    theta = float(np.degrees(np.arccos(np.clip(-h / R, -1.0, 1.0))))
    half = np.sqrt(R * R - h * h) if R > abs(h) else np.nan
    return {"theta": theta, "R": R, "xc": xc, "h": h, "left": xc - half, "right": xc + half,
            "outline": p[outer]}


def fit_damped_oscillation(t, x, period_guess):
    """Least-squares fit x ~ c + a exp(-d (t - t0)) cos(2 pi t / T + phi) over a grid of periods
    (0.7 to 1.3 times the guess) and decay rates d (0 to 2/guess); returns (T [s], a, d [1/s],
    rms residual). For a signal much cleaner than its amplitude, e.g. a centre of mass."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    best = None
    for d in np.linspace(0.0, 2.0 / period_guess, 21):
        e = np.exp(-d * (t - t[0]))
        for T in np.linspace(0.7, 1.3, 601) * period_guess:
            w = 2 * np.pi / T
            M = np.column_stack([e * np.cos(w * t), e * np.sin(w * t), np.ones_like(t)])
            c = np.linalg.lstsq(M, x, rcond=None)[0]
            r = float(((M @ c - x) ** 2).sum())
            if best is None or r < best[0]:
                best = (r, T, float(np.hypot(c[0], c[1])), d)
    r, T, a, d = best
    return T, a, d, (r / len(t)) ** 0.5


# ----------------------------------------------------------------------------------------------
# Gauges (pressure time series sampled every step, at uneven times)
# ----------------------------------------------------------------------------------------------
def running_mean(t, x, window):
    """The centred running mean of x(t) over `window` [s of t], at every sample time: the
    integral of the piecewise-linear x over [t - window/2, t + window/2] divided by the length
    of that interval inside the record (shorter at the ends). Samples may be unevenly spaced
    (a gauge sampled every time step)."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))])
    lo = np.clip(t - 0.5 * window, t[0], t[-1])
    hi = np.clip(t + 0.5 * window, t[0], t[-1])
    span = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (np.interp(hi, t, integral) - np.interp(lo, t, integral)) / span
    return np.where(span > 0, out, x)


def gauge_noise(t, x, window, t_range):
    """Step-to-step noise of a gauge: the standard deviation of x about its running mean over
    `window` (running_mean), for the samples with t in t_range, as a fraction of the mean of x
    there (a 20 ms window over t sqrt(g/H) in [3.5, 5.5] for the Lobovsky dam break)."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    sel = (t >= t_range[0]) & (t <= t_range[1])
    residual = x[sel] - running_mean(t, x, window)[sel]
    return float(residual.std() / x[sel].mean())


def arrival_time(t, x, threshold):
    """The first time x reaches `threshold` (linear interpolation between samples); nan if never."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    above = np.flatnonzero(x >= threshold)
    if above.size == 0:
        return float("nan")
    k = above[0]
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (threshold - x[k - 1]) * (t[k] - t[k - 1]) / (x[k] - x[k - 1]))
