"""Richer stills (pmps plot --vectors, --field, --front, colour by fluid) and their pieces."""
import numpy as np
import pytest

from conftest import ROOT, run_pmps
from pmps import DUMMY, FLUID, WALL
from pmps.io.output import FrameWriter, read_frames
from pmps.post.plot import FLUID_COLOURS, MAX_ARROWS_ACROSS, Scene, decimate, grid_field, main

L0 = 0.02
CASE = (ROOT / "cases" / "two_fluids.toml").read_text()   # a valid case, but no dam break


def _lattice(nx, ny, l0=L0, x0=0.0, y0=0.0):
    xs, ys = np.meshgrid(x0 + (np.arange(nx) + 0.5) * l0, y0 + (np.arange(ny) + 0.5) * l0)
    return np.c_[xs.ravel(), ys.ravel()]


def _tank(path, fluids=("water",), frames=2):
    """Water (and oil beside it) in a box of wall and dummy particles; pressure rho g (H - y),
    velocity (x, -y) in the fluid."""
    water = _lattice(10, 15)
    parts = [water]
    fluid_of = [np.zeros(len(water), np.int16)]
    if len(fluids) > 1:
        oil = _lattice(10, 15, x0=10 * L0)
        parts.append(oil)
        fluid_of.append(np.ones(len(oil), np.int16))
    box = _lattice(26, 19, x0=-3 * L0, y0=-3 * L0)
    inner = (box[:, 0] > 0) & (box[:, 0] < 20 * L0) & (box[:, 1] > 0)
    solid = box[~inner]
    wall = (solid[:, 0] > -L0) & (solid[:, 0] < 21 * L0) & (solid[:, 1] > -L0)
    pos = np.vstack(parts + [solid])
    nf = sum(len(p) for p in parts)
    kind = np.r_[np.full(nf, FLUID), np.where(wall, WALL, DUMMY)].astype(np.int8)
    fluid = np.r_[np.concatenate(fluid_of), np.full(len(solid), -1)].astype(np.int16)
    n = len(pos)
    ids = np.arange(n)
    attrs = dict(pmps_version="t", dimension=2, l0=L0, case=CASE, fluid_names=list(fluids))
    is_f = kind == FLUID
    with FrameWriter(path, None, n, attrs) as w:
        w.write_static(ids, kind, fluid)
        for k in range(frames):
            vel = np.where(is_f[:, None], np.c_[pos[:, 0], -pos[:, 1]] * (1 + k), 0.0)
            w.write_frame(0.1 * k, k, ids, dict(
                position=pos, velocity=vel,
                pressure=np.where(is_f, 1000 * 9.81 * (15 * L0 - pos[:, 1]), 0.0),
                number_density=np.full(n, 6.0), active=np.ones(n, bool)))
    return pos, kind, fluid


def test_grid_field_reproduces_a_linear_field_and_masks_outside():
    pos = _lattice(30, 20)
    p = 1000.0 - 9810.0 * pos[:, 1] + 300.0 * pos[:, 0]
    lo, hi = np.array([-0.2, -0.2]), np.array([0.8, 0.6])
    x, y, z = grid_field(pos, p, L0, lo, hi)
    X, Y = np.meshgrid(x, y)
    deep = (X > 3 * L0) & (X < 27 * L0) & (Y > 3 * L0) & (Y < 17 * L0)
    exact = 1000.0 - 9810.0 * Y + 300.0 * X
    assert not z.mask[deep].any()
    # the Shepard average of a linear field on a lattice: within 2 % of the change over l0
    assert np.abs(z[deep] - exact[deep]).max() < 0.02 * 9810.0 * L0
    far = (X < -1.5 * L0) | (X > 31.5 * L0) | (Y < -1.5 * L0) | (Y > 21.5 * L0)
    assert z.mask[far].all()
    # the masked edge lies within a spacing of the particles' outer edge (0 .. 30 l0)
    row = np.argmin(np.abs(y - 10 * L0))
    inside_x = x[~z.mask[row]]
    assert abs(inside_x.min() - 0.0) < L0 and abs(inside_x.max() - 30 * L0) < L0


def test_decimate_keeps_one_point_per_cell():
    pos = _lattice(40, 40, l0=0.01)
    pick = decimate(pos, 0.05)
    cells = {tuple(c) for c in np.floor((pos[pick] - pos.min(axis=0)) / 0.05).astype(int)}
    assert len(pick) == len(cells) == 64
    assert len(decimate(np.zeros((0, 2)), 1.0)) == 0


def test_vectors_drawn_decimated_and_scaled(tmp_path):
    h5 = tmp_path / "t.h5"
    pos, kind, _ = _tank(h5)
    fr = read_frames(h5, frames=-1)
    frame = {k: getattr(fr, k)[0] for k in fr.fields} | {"kind": fr.kind, "fluid": fr.fluid}
    scene = Scene((pos.min(axis=0) - L0, pos.max(axis=0) + L0), L0, "pressure", ["water"],
                  vectors=True, width=6, dpi=80)
    scene.draw(frame)
    q = scene._quiver
    n_arrows = len(q.U)
    assert 0 < n_arrows <= MAX_ARROWS_ACROSS ** 2 and n_arrows < (kind == FLUID).sum()
    speed = np.hypot(frame["velocity"][kind == FLUID, 0], frame["velocity"][kind == FLUID, 1])
    assert scene.vector_ref == pytest.approx(np.percentile(speed, 99))
    # an arrow of the reference speed is one arrow spacing long in data units
    assert q.scale == pytest.approx(scene.vector_ref / scene.arrow_cell)
    assert main([str(h5), "--vectors", "-o", str(tmp_path / "v.png")]) == 0
    assert main([str(h5), "-o", str(tmp_path / "n.png")]) == 0
    import matplotlib.image
    a = matplotlib.image.imread(tmp_path / "v.png")[..., :3]
    b = matplotlib.image.imread(tmp_path / "n.png")[..., :3]
    black = lambda img: (img.max(axis=2) < 0.15).sum()   # noqa: E731
    assert black(a) > black(b) + 50    # the arrows


def _pixel(scene, xy):
    scene.fig.canvas.draw()
    rgba = np.asarray(scene.fig.canvas.buffer_rgba())
    px, py = scene.ax.transData.transform(xy)
    return rgba[int(rgba.shape[0] - py), int(px), :3] / 255.0


def test_field_pressure_is_a_masked_contour(tmp_path):
    import matplotlib
    h5 = tmp_path / "t.h5"
    pos, kind, _ = _tank(h5)
    fr = read_frames(h5, frames=-1)
    frame = {k: getattr(fr, k)[0] for k in fr.fields} | {"kind": fr.kind, "fluid": fr.fluid}
    scene = Scene((pos.min(axis=0) - L0, pos.max(axis=0) + L0), L0, "pressure", ["water"],
                  field="pressure", width=6, dpi=100)
    scene.draw(frame)
    vmin, vmax = scene._mappable.norm.vmin, scene._mappable.norm.vmax
    cmap = matplotlib.colormaps["viridis"]
    for y in (2.5 * L0, 12.5 * L0):        # the contour shows the pressure there
        expect = cmap((1000 * 9.81 * (15 * L0 - y) - vmin) / (vmax - vmin))[:3]
        assert np.abs(_pixel(scene, (5 * L0, y)) - expect).max() < 0.12, y
    assert np.allclose(_pixel(scene, (15 * L0, 10 * L0)), 1.0)   # no fluid there: blank
    assert main([str(h5), "--field", "pressure", "-o", str(tmp_path / "f.png")]) == 0
    assert main([str(h5), "--field", "speed", "--vectors", "-o", str(tmp_path / "s.png")]) == 0


def test_colour_by_fluid_has_a_legend_entry_and_colour_per_fluid(tmp_path):
    h5 = tmp_path / "two.h5"
    pos, kind, fluid = _tank(h5, fluids=("water", "oil"))
    fr = read_frames(h5, frames=-1)
    frame = {k: getattr(fr, k)[0] for k in fr.fields} | {"kind": fr.kind, "fluid": fr.fluid}
    scene = Scene((pos.min(axis=0) - L0, pos.max(axis=0) + L0), L0, "fluid", ["water", "oil"],
                  width=6, dpi=100)
    scene.draw(frame)
    (legend,) = scene.fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["dummy", "wall", "water", "oil"]
    groups = {label: sc for label, _, _, _, sc in scene.groups}
    assert len(groups["water"].get_offsets()) == np.sum(fluid == 0)
    assert len(groups["oil"].get_offsets()) == np.sum(fluid == 1)
    for name, i in (("water", 0), ("oil", 1)):
        hexcol = FLUID_COLOURS[i]
        rgb = np.array([int(hexcol[j:j + 2], 16) / 255 for j in (1, 3, 5)])
        mine = pos[fluid == i]
        centre = mine[np.argmin(np.hypot(*(mine - mine.mean(axis=0)).T))]  # a particle's centre
        assert np.abs(_pixel(scene, centre) - rgb).max() < 0.05, name
    assert main([str(h5), "--color-by", "fluid", "-o", str(tmp_path / "c.png")]) == 0


def test_plot_bad_input_one_line_exit_2(tmp_path, capsys):
    h5 = tmp_path / "t.h5"
    _tank(h5)
    for args, expect in ((["--field", "vorticity"], "--field must be one of pressure, speed"),
                         (["--color-by", "temperature"], "--color-by must be one of"),
                         (["--frame", "7"], "out of range"),
                         (["--front"], "one [[fluid_block]], the column (this case has 2)"),
                         (["--probes", "--front"], "give one"),
                         (["--region", "0:1:2"], "--region 0:1:2: expected X0:X1:Y0:Y1"),
                         (["--region", "1:0:0:1"], "needs X0 < X1")):
        assert main([str(h5)] + args) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and expect in err and "Traceback" not in err, (args, err)
    assert not list(tmp_path.glob("*.png"))       # nothing written


@pytest.mark.validation
@pytest.mark.slow   # the validation's dam break (11 s), which the full suite runs anyway
def test_front_plot_shows_the_curves_the_validation_measures(dam_break, tmp_path):
    """`pmps plot --front` on the shared dam break: its curves are the analysis' surge front and
    column (computed here from all frames at once), the front runs out past 2a."""
    from pmps.post.analysis import column_height, surge_front
    from pmps.post.plot import plot_front
    png, curves = plot_front(dam_break.path, tmp_path / "front.png", dpi=60)
    assert png.is_file()
    r = dam_break
    np.testing.assert_array_equal(curves["time"], r.time)
    np.testing.assert_array_equal(curves["front"], surge_front(r.position, r.kind, r.active,
                                                               l0=r.attrs["l0"]))
    np.testing.assert_array_equal(curves["column"], column_height(r.position, r.kind, r.active,
                                                                  l0=r.attrs["l0"]))
    assert curves["front"][0] == pytest.approx(0.25, abs=1e-12)   # the column's edge at t = 0
    assert curves["front"][-1] > 0.5
    r2 = run_pmps(["plot", dam_break.path, "--front", "-o", tmp_path / "f2.png"])
    assert (tmp_path / "f2.png").is_file() and str(tmp_path / "f2.png") in r2.stdout


def test_region_shows_that_part(tmp_path):
    """--region: the axes hold the region (equal scale: one side may widen), not the rest."""
    import matplotlib.image
    h5 = tmp_path / "t.h5"
    _tank(h5)
    assert main([str(h5), "--region", "0:0.1:0:0.1", "-o", str(tmp_path / "z.png"),
                 "--width", "6", "--dpi", "50"]) == 0
    from pmps.post.plot import Scene
    scene = Scene(((0.0, 0.0), (0.1, 0.1)), L0, "kind", ["water"], width=6, dpi=50)
    scene.ax.apply_aspect()
    (x0, x1), (y0, y1) = scene.ax.get_xlim(), scene.ax.get_ylim()
    assert x0 <= 0.0 and x1 >= 0.1 and y0 <= 0.0 and y1 >= 0.1
    assert min(x1 - x0, y1 - y0) == pytest.approx(0.1)
    img = matplotlib.image.imread(tmp_path / "z.png")
    assert img.shape[1] == 300


def test_planar_view_of_a_3d_frame_projects_or_cuts():
    """A 3D frame is drawn in the x-z plane: all particles projected along y (far ones first),
    or with a cut the particles within half a spacing of the plane y = cut; velocities keep
    (u, w) and the speed colour the full |u|."""
    from pmps.post.plot import frame_bounds, frame_values, planar_view
    rng = np.random.default_rng(2)
    pos = rng.uniform(0, 1, (500, 3))
    vel = rng.normal(size=(500, 3))
    fr = {"position": pos, "velocity": vel, "pressure": pos[:, 2].copy(),
          "kind": np.zeros(500, np.int8), "fluid": np.zeros(500, np.int16), "time": 0.5}
    side = planar_view(fr, 0.1)
    assert np.all(np.diff(pos[:, 1][np.argsort(-pos[:, 1], kind="stable")]) <= 0)
    assert side["position"].shape == (500, 2) and side["time"] == 0.5
    order = np.argsort(-pos[:, 1], kind="stable")
    assert np.array_equal(side["position"], pos[order][:, [0, 2]])
    assert np.array_equal(side["pressure"], pos[order, 2])
    assert np.allclose(frame_values(side, "speed"), np.linalg.norm(vel[order], axis=1))
    cut = planar_view(fr, 0.1, cut=0.5)
    keep = np.abs(pos[:, 1] - 0.5) <= 0.05
    assert len(cut["position"]) == keep.sum() > 0
    assert np.array_equal(cut["velocity"], vel[keep][:, [0, 2]])
    lo, hi = frame_bounds(fr, 0.1)
    assert np.allclose(lo, pos[:, [0, 2]].min(axis=0) - 0.1)
    flat = {"position": pos[:, :2], "kind": fr["kind"]}
    assert planar_view(flat, 0.1) is flat          # 2D frames as they are


def _box_3d(path, fluids=("water", "oil")):
    """A 3D block of two fluids (x < 0.1 m water, beyond oil) on a floor of wall particles; the
    speed grows with height, 0 at the bottom to 1 m/s at the top."""
    g = (np.arange(10) + 0.5) * L0
    X, Y, Z = np.meshgrid(g, g[:6], g[:8], indexing="ij")
    fl = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    FX, FY = np.meshgrid(g, g[:6], indexing="ij")
    floor = np.c_[FX.ravel(), FY.ravel(), np.full(FX.size, -0.5 * L0)]
    pos = np.vstack([fl, floor])
    nf, n = len(fl), len(pos)
    kind = np.r_[np.full(nf, FLUID), np.full(len(floor), WALL)].astype(np.int8)
    fluid = np.r_[(fl[:, 0] > 0.1).astype(np.int16), np.full(len(floor), -1)].astype(np.int16)
    speed = np.r_[fl[:, 2] / fl[:, 2].max(), np.zeros(len(floor))]
    vel = np.c_[speed, np.zeros(n), np.zeros(n)]
    attrs = dict(pmps_version="t", dimension=3, l0=L0, case=CASE, fluid_names=list(fluids))
    with FrameWriter(path, None, n, attrs) as w:
        w.write_static(np.arange(n), kind, fluid)
        w.write_frame(0.0, 0, np.arange(n), dict(position=pos, velocity=vel,
                                                 pressure=np.zeros(n), active=np.ones(n, bool),
                                                 number_density=np.full(n, 6.0)))


def test_oblique_view_of_a_3d_frame(tmp_path, capsys):
    """`pmps plot --oblique`: a 3D frame in perspective, the fluid coloured by speed (both ends
    of the colour map appear: the block's still bottom and fast top) or by fluid (both fluids'
    colours); a 2D file or a malformed camera is one clear error."""
    import matplotlib
    from matplotlib import colormaps
    h5 = tmp_path / "b.h5"
    _box_3d(h5)
    out = tmp_path / "speed.png"
    assert main([str(h5), "--oblique", "-o", str(out), "--dpi", "60"]) == 0
    img = matplotlib.image.imread(out)[..., :3]

    def near(rgb, tol=0.08):
        return np.any(np.all(np.abs(img - np.asarray(rgb)[:3]) < tol, axis=-1))
    cmap = colormaps["plasma"]
    assert near(cmap(0.02)) and near(cmap(0.98))
    out = tmp_path / "fluid.png"
    assert main([str(h5), "--oblique", "30:-120", "--color-by", "fluid", "-o", str(out),
                 "--dpi", "60"]) == 0
    img = matplotlib.image.imread(out)[..., :3]
    for hexcol in FLUID_COLOURS[:2]:
        assert near([int(hexcol[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    capsys.readouterr()
    assert main([str(h5), "--oblique", "high", "-o", str(tmp_path / "x.png")]) == 2
    assert "--oblique high: give the camera as ELEV:AZIM" in capsys.readouterr().err
    flat = tmp_path / "flat.h5"
    _tank(flat)
    assert main([str(flat), "--oblique", "-o", str(tmp_path / "y.png")]) == 2
    assert "--oblique draws 3D runs; this one is 2D" in capsys.readouterr().err
