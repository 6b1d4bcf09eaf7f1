"""pmps animate: movies (mp4 through ffmpeg, gif through Pillow) of an output file's frames."""
import shutil
import subprocess

import h5py
import numpy as np
import pytest

from conftest import PYTHON, ROOT, pmps_env
from pmps import FLUID
from pmps.tools.animate import BadInput, animate, movie_scales, parse_frames
from pmps.io.results import Results
from test_plot import L0, _tank

FFMPEG, FFPROBE = shutil.which("ffmpeg"), shutil.which("ffprobe")
need_ffmpeg = pytest.mark.skipif(FFMPEG is None or FFPROBE is None,
                                 reason="ffmpeg/ffprobe not installed (Debian: apt-get install "
                                        "ffmpeg)")


def _growing(path, frames=6):
    """The tank with its pressure (1 + k) times the hydrostatic one at frame k."""
    pos, kind, _ = _tank(path, frames=frames)
    with h5py.File(path, "r+") as f:
        p = f["frames/pressure"]
        for k in range(frames):
            p[k] = p[0] * (1 + k)
    return pos, kind


def _pmps(args, env=None):
    return subprocess.run([PYTHON, "-m", "pmps"] + [str(a) for a in args], cwd=ROOT,
                          env=env or pmps_env(), capture_output=True, text=True, timeout=300)


def _nb_frames(movie):
    r = subprocess.run([FFPROBE, "-v", "error", "-count_frames", "-select_streams", "v:0",
                        "-show_entries", "stream=nb_read_frames,width,height", "-of", "csv=p=0",
                        str(movie)], capture_output=True, text=True, check=True)
    w, h, n = (int(v) for v in r.stdout.strip().split(","))
    return n, w, h


def _one_line(r, expect):
    assert r.returncode == 2, r.stdout + r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("pmps animate: ") and expect in lines[0], \
        r.stderr
    assert "Traceback" not in r.stderr


def test_parse_frames():
    assert list(parse_frames(None, 5)) == [0, 1, 2, 3, 4]
    assert list(parse_frames("1:4", 5)) == [1, 2, 3]
    assert list(parse_frames("::2", 5)) == [0, 2, 4]
    assert list(parse_frames("-2:", 5)) == [3, 4]
    assert list(parse_frames("3", 5)) == [3] and list(parse_frames("-1", 5)) == [4]
    for bad in ("0:9", "7", "-6:", "3:1", "1:3:0", "a:b", "1:2:3:4"):
        with pytest.raises(BadInput):
            parse_frames(bad, 5)


@need_ffmpeg
@pytest.mark.slow   # an mp4 encoded and decoded again: 3 s
def test_mp4_has_one_video_frame_per_output_frame(tmp_path):
    h5 = tmp_path / "t.h5"
    _growing(h5, frames=6)
    r = _pmps(["animate", h5, "-o", tmp_path / "m.mp4", "--vectors", "--fps", "10"])
    assert r.returncode == 0, r.stderr
    assert "6/6 frames" in r.stderr and "left" in r.stderr        # the progress bar
    n, w, h = _nb_frames(tmp_path / "m.mp4")
    assert n == 6 and w % 2 == 0 and h % 2 == 0 and w == 800
    r = _pmps(["animate", h5, "-o", tmp_path / "part.mp4", "--frames", "1:6:2", "--quiet"])
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert _nb_frames(tmp_path / "part.mp4")[0] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.mp4", "part.mp4", "t.h5", "t.xmf"]


def _fluid_colour(img, scene_pixel):
    x, y = scene_pixel
    return np.asarray(img.convert("RGB"), float)[y, x] / 255.0


def test_gif_frames_and_a_colour_scale_fixed_across_frames(tmp_path):
    """The pressure grows with the frame: with the movie's fixed scale the fluid turns from dark
    to bright, and a particle's colour is the colour map at its value (--clim)."""
    import matplotlib
    from PIL import Image
    from pmps.post.plot import Scene
    h5 = tmp_path / "t.h5"
    pos, kind = _growing(h5, frames=4)
    out, n = animate(h5, tmp_path / "m.gif", dpi=50, width=6, progress=False)
    assert n == 4
    with Results(h5) as r:
        bounds, clim, _ = movie_scales(r, np.arange(4), "pressure")
        pooled = np.concatenate([r.frame(k)["pressure"][kind == FLUID] for k in range(4)])
    assert clim == pytest.approx((0.0, np.percentile(pooled, 99.5)))
    # where a particle in the middle of the water sits in the picture
    scene = Scene(bounds, L0, "pressure", ["water"], width=6, dpi=50)
    p = pos[kind == FLUID]
    mid = p[np.argmin(np.hypot(*(p - p.mean(axis=0)).T))]
    scene.fig.canvas.draw()
    px, py = scene.ax.transData.transform(mid)
    at = (int(px), int(scene.fig.bbox.height - py))
    gif = Image.open(out)
    assert gif.n_frames == 4
    colours = []
    for k in range(4):
        gif.seek(k)
        colours.append(_fluid_colour(gif, at))
    cmap = matplotlib.colormaps["viridis"]
    p_mid = 1000 * 9.81 * (15 * L0 - mid[1])
    for k in (0, 3):
        expect = np.array(cmap((p_mid * (1 + k) - clim[0]) / (clim[1] - clim[0]))[:3])
        assert np.abs(colours[k] - expect).max() < 0.08, (k, colours[k], expect)
    assert np.abs(colours[0] - colours[3]).max() > 0.3          # not rescaled per frame
    # --clim sets the scale: everything above it saturates to the top colour
    out, _ = animate(h5, tmp_path / "c.gif", dpi=50, width=6, clim=(0.0, 1.0), progress=False)
    gif = Image.open(out)
    gif.seek(2)
    assert np.abs(_fluid_colour(gif, at) - np.array(cmap(1.0)[:3])).max() < 0.08
    if FFPROBE:
        assert _nb_frames(out)[0] == 4


def test_a_killed_runs_file_gives_its_complete_frames(tmp_path):
    h5 = tmp_path / "t.h5"
    _tank(h5, frames=3)
    with h5py.File(h5, "r+") as f:    # as a kill while writing a fourth frame leaves it
        for name in ("position", "velocity", "pressure", "number_density", "active"):
            ds = f["frames/" + name]
            ds.resize(ds.shape[0] + 1, axis=0)
    out, n = animate(h5, tmp_path / "k.gif", dpi=40, width=5, progress=False,
                     region=(np.zeros(2), np.array([0.2, 0.1])))
    assert n == 3
    from PIL import Image
    assert Image.open(out).n_frames == 3


def test_one_frame_in_memory_at_a_time(tmp_path, monkeypatch):
    """Each frame is read alone (no field over all frames), once for the movie plus the few
    the scales are sampled from."""
    h5 = tmp_path / "t.h5"
    _tank(h5, frames=5)
    reads = []
    real = Results.frame
    monkeypatch.setattr(Results, "frame", lambda self, i, fields=None: reads.append(i) or
                        real(self, i, fields))
    monkeypatch.setattr(Results, "series", lambda *a, **k: pytest.fail("read all frames"))
    animate(h5, tmp_path / "m.gif", dpi=30, width=4, progress=False)
    assert sorted(reads) == sorted(list(range(5)) * 2)


def test_an_interrupted_movie_leaves_nothing(tmp_path, monkeypatch):
    from pmps.post.plot import Scene
    h5 = tmp_path / "t.h5"
    _tank(h5, frames=4)
    calls = []
    real = Scene.draw

    def draw(self, frame, title=""):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, frame, title)
    monkeypatch.setattr(Scene, "draw", draw)
    with pytest.raises(KeyboardInterrupt):
        animate(h5, tmp_path / "m.gif", dpi=30, width=4, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.h5", "t.xmf"]


def test_bad_input_one_line_exit_2_nothing_written(tmp_path):
    h5 = tmp_path / "t.h5"
    _tank(h5, frames=3)
    (tmp_path / "afile").write_text("x")
    cases = [
        (["--color-by", "vorticity"], "m.gif", "--color-by must be one of"),
        (["--field", "temperature"], "m.gif", "--field must be one of pressure, speed"),
        (["--frames", "2:9"], "m.gif", "--frames 2:9: out of range (the file has 3 complete"),
        (["--frames", "5"], "m.gif", "out of range"),
        (["--clim", "3:1"], "m.gif", "--clim 3:1: needs LO < HI"),
        ([], "afile/m.gif", "cannot write there"),
        ([], "m.avi", "must end in .mp4 or .gif"),
        (["--fps", "x"], "m.gif", "--fps"),
        (["--region", "0:1"], "m.gif", "--region 0:1: expected X0:X1:Y0:Y1"),
    ]
    for extra, name, expect in cases:
        _one_line(_pmps(["animate", h5, "-o", tmp_path / name] + extra), expect)
    _one_line(_pmps(["animate", tmp_path / "none.h5", "-o", tmp_path / "m.gif"]), "no such file")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "t.h5", "t.xmf"]


def test_missing_ffmpeg_is_one_line(tmp_path):
    """matplotlib runs the ffmpeg of rcParams animation.ffmpeg_path: point it nowhere."""
    h5 = tmp_path / "t.h5"
    _tank(h5, frames=2)
    cfg = tmp_path / "mpl"
    cfg.mkdir()
    (cfg / "matplotlibrc").write_text("animation.ffmpeg_path: /nonexistent/ffmpeg\n")
    env = pmps_env() | {"MPLCONFIGDIR": str(cfg)}
    _one_line(_pmps(["animate", h5, "-o", tmp_path / "m.mp4"], env=env),
              "an .mp4 needs ffmpeg, which is not installed")
    assert not (tmp_path / "m.mp4").exists()
    assert _pmps(["animate", h5, "-o", tmp_path / "m.gif", "--quiet"], env=env).returncode == 0
