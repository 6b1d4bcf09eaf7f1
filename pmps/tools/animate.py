"""Movies of pmps output: ``pmps animate FILE.h5 [-o movie.mp4|movie.gif] [--color-by ...]
[--vectors] [--field pressure|speed] [--fps N] [--frames A:B[:S]] [--dpi N] [--width IN]
[--clim LO:HI] [--region X0:X1:Y0:Y1]``.

An .mp4 goes through matplotlib's ffmpeg writer (H.264, yuv420p: plays everywhere; Debian's
``ffmpeg``), a .gif through Pillow, written frame by frame as it is drawn. Either way one frame
of the file is in memory at a time (read through pmps.open), so files larger than memory make
movies too, and a killed run's file gives its complete frames. The picture is fixed across frames:
its bounds hold every particle of up to SAMPLE frames spread over the selection, the colour range
is the robust range of their values (0.5 and 99.5 percentiles, `--clim` to set it) and the
arrows' scale their 99th percentile speed. The movie is written under a temporary name and renamed
when complete: an interrupted or failed command leaves no partial movie. A progress bar with the
time left goes to stderr.
"""
import os
import pathlib
import sys
import time

import numpy as np

SAMPLE = 12               # frames that set the bounds and the scales
FORMATS = (".mp4", ".gif")


class BadInput(ValueError):
    """One line for the user, exit code 2."""


def parse_frames(text, n_frames):
    """`--frames A:B[:S]` (Python's slice: A included, B not; negative from the end; either may
    be empty) or `K` (one frame) -> the indices of complete frames it selects. BadInput when an
    end lies outside -F..F or nothing is selected."""
    F = n_frames
    parts = text.split(":") if text is not None else ["", ""]
    if len(parts) == 1:
        parts = [parts[0], str(int(parts[0]) + 1) if parts[0].strip() not in ("", "-1") else ""]
    if len(parts) not in (2, 3):
        raise BadInput(f"--frames {text}: expected A:B or A:B:S (frame indices, B not included)")
    try:
        a, b = (int(p) if p.strip() else None for p in parts[:2])
        s = int(parts[2]) if len(parts) == 3 and parts[2].strip() else 1
    except ValueError:
        raise BadInput(f"--frames {text}: expected integers A:B or A:B:S") from None
    if s <= 0:
        raise BadInput(f"--frames {text}: the step must be positive")
    for v in (a, b):
        if v is not None and not -F <= v <= F:
            raise BadInput(f"--frames {text}: out of range (the file has {F} complete frames: "
                           f"0..{F - 1})")
    idx = np.arange(F)[slice(a, b, s)]
    if len(idx) == 0:
        raise BadInput(f"--frames {text}: selects no frame (the file has {F} complete frames: "
                       f"0..{F - 1})")
    return idx


def parse_clim(text):
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise BadInput(f"--clim {text}: expected LO:HI (two numbers)") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise BadInput(f"--clim {text}: needs LO < HI")
    return lo, hi


def movie_scales(results, select, color_by, vectors=False, field=None, cut=None):
    """Bounds, colour range and arrow speed fixed for a movie of frames `select`: from up to
    SAMPLE of them, evenly spread, each read alone. Returns (lo, hi), clim or None, speed or None."""
    from pmps.post.plot import FLUID, _VALUE, color_key, frame_bounds, frame_values, needed_fields
    from pmps.post.plot import planar_view, robust_range, shown_mask
    key = field or color_key(color_by)
    need = needed_fields(key, vectors, field) | ({"active"} & set(results.fields))
    pick = np.unique(select[np.linspace(0, len(select) - 1, min(SAMPLE, len(select))).astype(int)])
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    values, speeds = [], []
    for k in pick:
        fr = planar_view(results.frame(int(k), sorted(need)), results.l0, cut)
        a, b = frame_bounds(fr, results.l0)
        lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        fluid = shown_mask(fr) & (fr["kind"] == FLUID)
        if key in _VALUE:
            values.append(frame_values(fr, key)[fluid])
        if vectors:
            u = fr["velocity"][fluid]
            speeds.append(np.sqrt((u * u).sum(axis=1)))
    clim = robust_range(np.concatenate(values), key) if values else None
    speed = None
    if speeds:
        s = np.concatenate(speeds)
        speed = float(np.percentile(s, 99)) if len(s) else None
    return (lo, hi), clim, speed


class GifWriter:
    """A GIF written frame by frame with Pillow (matplotlib's PillowWriter keeps every frame in
    memory until the end): each frame quantized to its own 256-colour table, looping."""

    def __init__(self, fps):
        self.fps = fps

    def setup(self, fig, outfile, dpi):
        self.fig, self.dpi = fig, dpi
        self._fp = open(outfile, "wb")
        self._first = True

    def grab_frame(self):
        import io
        from PIL import GifImagePlugin, Image
        buf = io.BytesIO()
        self.fig.savefig(buf, format="rgba", dpi=self.dpi)
        w, h = self._size()
        im = Image.frombuffer("RGBA", (w, h), buf.getbuffer(), "raw", "RGBA", 0, 1)
        im = im.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE)
        if self._first:
            header, _ = GifImagePlugin.getheader(im, info={"loop": 0})
            for part in header:
                self._fp.write(part)
            self._first = False
        for part in GifImagePlugin.getdata(im, duration=round(1000 / self.fps),
                                           include_color_table=True):
            self._fp.write(part)

    def _size(self):
        w, h = self.fig.get_size_inches()
        return int(w * self.dpi), int(h * self.dpi)

    def finish(self):
        self._fp.write(b";")
        self._fp.close()

    def abort(self):
        if not self._fp.closed:
            self._fp.close()


class _FFMpeg:
    """matplotlib's FFMpegWriter (frames piped to one ffmpeg process) behind the same three
    calls as GifWriter."""

    def __init__(self, fps):
        from matplotlib.animation import FFMpegWriter
        self._w = FFMpegWriter(fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"])

    def setup(self, fig, outfile, dpi):
        self._w.setup(fig, str(outfile), dpi=dpi)

    def grab_frame(self):
        self._w.grab_frame()

    def finish(self):
        self._w.finish()

    def abort(self):
        proc = getattr(self._w, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()


def ffmpeg_path():
    """The ffmpeg matplotlib would run (rcParams animation.ffmpeg_path), or None."""
    import shutil
    import matplotlib
    return shutil.which(matplotlib.rcParams["animation.ffmpeg_path"])


class Progress:
    """A progress bar with the time left on stderr (a line every 10 % when not a terminal)."""

    def __init__(self, total, label="pmps animate", stream=None):
        self.total, self.label = total, label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self.last_decile = -1

    def update(self, done):
        from pmps.run import _hms
        elapsed = time.perf_counter() - self.t0
        left = elapsed / done * (self.total - done) if done else float("nan")
        frac = done / self.total
        if self.tty:
            bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
            end = "\n" if done == self.total else ""
            print(f"\r{self.label}: [{bar}] {done}/{self.total} frames, {_hms(left)} left",
                  end=end, file=self.stream, flush=True)
        elif int(10 * frac) > self.last_decile or done == self.total:
            self.last_decile = int(10 * frac)
            print(f"{self.label}: {done}/{self.total} frames ({frac:.0%}), {_hms(left)} left",
                  file=self.stream, flush=True)


def animate(h5path, out, color_by="pressure", vectors=False, field=None, fps=20, frames=None,
            dpi=100, width=8.0, clim=None, region=None, progress=True, cut=None):
    """Write a movie of the complete frames of a pmps output file; returns (path, number of
    frames). region ((x0, y0), (x1, y1)) [m]: the part shown (default: every particle of the
    sampled frames). Raises BadInput (nothing written) for an input the movie cannot be made
    of."""
    from pmps.post.plot import FIELDS, Scene, color_key, needed_fields, shown_mask
    from pmps.io.results import Results
    out = pathlib.Path(out)
    if out.suffix.lower() not in FORMATS:
        raise BadInput(f"-o {out}: the movie must end in .mp4 or .gif")
    try:
        color_key(color_by)
    except ValueError as e:
        raise BadInput(str(e)) from None
    if field is not None and field not in FIELDS:
        raise BadInput(f"--field must be one of {', '.join(FIELDS)}, not {field!r}")
    if not fps > 0 or not dpi > 0 or not width > 0:
        raise BadInput("--fps, --dpi and --width must be positive")
    mp4 = out.suffix.lower() == ".mp4"
    if mp4 and ffmpeg_path() is None:
        import matplotlib
        raise BadInput(f"-o {out}: an .mp4 needs ffmpeg, which is not installed (looked for "
                       f"{matplotlib.rcParams['animation.ffmpeg_path']!r}; Debian: apt-get "
                       "install ffmpeg), or write a .gif")
    try:
        r = Results(h5path)
    except (OSError, ValueError) as e:
        raise BadInput(str(e)) from None
    with r:
        if r.n_frames == 0:
            raise BadInput(f"{h5path}: the file holds no complete frame yet")
        select = parse_frames(frames, r.n_frames)
        need = needed_fields(color_by, vectors, field)
        absent = sorted(need - set(r.fields))
        if absent:
            raise BadInput(f"{h5path}: this movie needs /frames/{absent[0]}, which the file "
                           f"lacks (it has {', '.join(r.fields)})")
        fields = sorted(need | ({"active"} & set(r.fields)))
        bounds, auto_clim, speed = movie_scales(r, select, color_by, vectors, field, cut)
        scene = Scene(region or bounds, r.l0, color_by, r.fluid_names, vectors=vectors, field=field,
                      clim=clim or auto_clim, vector_speed=speed, width=width, dpi=dpi, cut=cut)
        tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            with open(tmp, "wb"):
                pass
        except OSError as e:
            raise BadInput(f"-o {out}: cannot write there ({e.strerror or e})") from None
        writer = _FFMpeg(fps) if mp4 else GifWriter(fps)
        bar = Progress(len(select)) if progress else None
        try:
            writer.setup(scene.fig, tmp, dpi)
            for done, k in enumerate(select, start=1):
                fr = r.frame(int(k), fields)
                n_fluid = int((shown_mask(fr) & (fr["kind"] == 0)).sum())
                scene.draw(fr, f"{r.case_name}   t = {fr.time:.4f} s   frame {fr.index}   "
                               f"{n_fluid} fluid particles")
                writer.grab_frame()
                if bar:
                    bar.update(done)
            writer.finish()
            os.replace(tmp, out)
        except BaseException:
            writer.abort()
            tmp.unlink(missing_ok=True)
            raise
    return out, len(select)


def main(argv=None):
    """CLI: ``pmps animate FILE.h5 [-o OUT.mp4|OUT.gif] ...``; argv excludes "animate".
    Returns 0 on success, 2 on bad input (one line on stderr, nothing written)."""
    from pmps.errors import Parser
    from pmps.errors import PmpsError
    from pmps.post.plot import COLOR_BY
    p = Parser(prog="pmps animate", description="A movie of a pmps output file's frames: .mp4 "
               "(ffmpeg) or .gif (Pillow), one frame in memory at a time, the colour scale fixed.")
    p.add_argument("file", help="pmps HDF5 output file (a killed run's file gives its complete "
                   "frames)")
    p.add_argument("-o", "--output", help="movie to write, .mp4 or .gif (default FILE.mp4)")
    p.add_argument("--color-by", default="pressure", metavar="|".join(COLOR_BY),
                   help="what colours the fluid (default pressure)")
    p.add_argument("--vectors", action="store_true", help="velocity vectors (decimated quiver)")
    p.add_argument("--field", metavar="pressure|speed",
                   help="the fluid's field interpolated onto a grid, a filled contour")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    p.add_argument("--frames", metavar="A:B[:S]",
                   help="the frames to show: A to B (B not included), every S-th; negative "
                        "from the end (default all)")
    p.add_argument("--clim", metavar="LO:HI", help="the colour range (default: the robust range "
                   "over the movie)")
    p.add_argument("--region", metavar="X0:X1:Y0:Y1",
                   help="the part of the domain to show [m] (default: every particle; 3D: of "
                        "the x-z plane)")
    p.add_argument("--cut", type=float, metavar="Y",
                   help="3D: the particles within half a spacing of the plane y = Y [m] "
                        "(default: all, projected along y)")
    p.add_argument("--dpi", type=float, default=100.0, help="pixels per inch (default 100)")
    p.add_argument("--width", type=float, default=8.0, help="width in inches (default 8)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    try:
        args = p.parse_args(argv)
        path = pathlib.Path(args.file)
        out = pathlib.Path(args.output) if args.output else path.with_suffix(".mp4")
        clim = parse_clim(args.clim) if args.clim else None
        region = None
        if args.region:
            from pmps.post.plot import parse_region
            try:
                region = parse_region(args.region)
            except ValueError as e:
                raise BadInput(str(e)) from None
        out, n = animate(path, out, color_by=args.color_by, vectors=args.vectors,
                         field=args.field, fps=args.fps, frames=args.frames, dpi=args.dpi,
                         width=args.width, clim=clim, region=region, progress=not args.quiet,
                         cut=args.cut)
    except BadInput as e:
        print(f"pmps animate: {e}", file=sys.stderr)
        return 2
    except PmpsError as e:          # a usage error (argparse)
        print(e, file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pmps animate: interrupted; no movie written", file=sys.stderr)
        return 130
    print(f"{out} ({n} frames, {n / args.fps:.1f} s at {args.fps:g} fps)")
    return 0
