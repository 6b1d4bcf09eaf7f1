"""pmps info, preview and new on 3D cases."""
from pathlib import Path

import numpy as np
import pytest

from pmps.errors import PmpsError
from pmps.io.case import load_case
from pmps.io.geometry import build_layout
from pmps.tools.constructor import CommandError, Session, main as new_main
from pmps.tools.preview import FLUID_COLOURS, main as preview_main, parse_cut

ROOT = Path(__file__).resolve().parents[2]
STILL = ROOT / "cases" / "still_tank_3d.toml"


def read_png(path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    return mpimg.imread(path)


def has_colour(img, hexcol, tol=0.02):
    rgb = np.array([int(hexcol[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    return np.any(np.all(np.abs(img[..., :3] - rgb) < tol, axis=-1))


def test_info_of_a_3d_case(capsys):
    from pmps.tools.cli import main
    assert main(["info", str(STILL)]) == 0
    out = capsys.readouterr().out
    assert "(3D, spacing l0 = 0.02 m)" in out
    assert "particles: 7077 = 2250 fluid" in out
    assert "gravity [0.0, 0.0, -9.81]" in out
    # the cubic lattice: 32 neighbours within 2.1 l0 (number density and, in 3D, the Laplacian)
    assert "re_laplacian = 2.1 l0 = 0.042 m: n0 = 14.4186" in out
    assert "32 neighbours on the cubic lattice" in out
    assert main(["info", str(STILL), "--set", "method.re_laplacian=3.1"]) == 0
    assert "122 neighbours on the cubic lattice" in capsys.readouterr().out


@pytest.mark.parametrize("cut", [None, "y=0.15", "z=0.05"])
def test_preview_of_a_3d_case(tmp_path, capsys, cut):
    out = tmp_path / "p.png"
    argv = [str(STILL), "-o", str(out), "--dpi", "60"] + (["--cut", cut] if cut else [])
    assert preview_main(argv) == 0
    img = read_png(out)
    assert img.shape[1] == 480 and img[..., :3].std() > 0.05
    assert has_colour(img, FLUID_COLOURS[0])
    assert "7077 particles" in capsys.readouterr().out


def test_preview_cut_errors(tmp_path):
    assert parse_cut("Z=0.1") == (2, 0.1)
    for bad in ("w=1", "z", "z=abc", "z=inf"):
        with pytest.raises(ValueError):
            parse_cut(bad)
    with pytest.raises(PmpsError, match="--cut q=1: give the plane as AXIS=VALUE"):
        preview_main([str(STILL), "--cut", "q=1", "-o", str(tmp_path / "x.png")])
    with pytest.raises(PmpsError, match="--cut is for 3D cases"):
        preview_main([str(ROOT / "cases" / "dam_break.toml"), "--cut", "z=0.1", "-o", str(tmp_path / "x.png")])


SCRIPT_3D = """\
dimension 3
spacing 0.02
tank 0.4 0.3 0.3
add block water 0 0 0 0.2 0.3 0.2
add wall 0.3 0.1 0 0.06 0.06 0.2 shape=cylinder
add piston 0.37 0 0 0.03 0.3 0.04 0 0 0.1 0.1 start=0.1
grow 0 0 0.02
move 0 0 0.04
velocity 0 0 0.2
check
show {png}
save {out}
"""


def test_scripted_3d_session(tmp_path, capsys):
    out, png = tmp_path / "box.toml", tmp_path / "box.png"
    script = tmp_path / "s.txt"
    script.write_text(SCRIPT_3D.format(out=out, png=png))
    assert new_main(["--script", str(script)]) == 0
    assert "ok: " in capsys.readouterr().out and png.exists()
    case = load_case(out)
    d = case.data
    assert case.dim == 3 and len(d["wall"]) == 6
    assert d["wall"][5]["shape"] == "cylinder" and d["wall"][5]["axis"] == "z"
    p = d["piston"][0]
    assert p["origin"] == [0.37, 0.0, 0.04] and p["size"] == [0.03, 0.3, 0.06]
    assert p["velocity"] == [0.0, 0.0, 0.2] and p["travel"] == 0.1
    lay = build_layout(case)
    assert lay.block_counts == [10 * 15 * 10] and lay.piston_counts[0] > 0


def test_3d_commands_and_their_errors():
    s = Session()
    s.run("add block water 0 0 0.1 0.1")
    with pytest.raises(CommandError, match="delete them first"):
        s.run("dimension 3")
    s.run("delete")
    s.run("dimension 3")
    assert s.dim == 3 and len(s.data["wall"]) == 5
    with pytest.raises(CommandError, match="usage: add block FLUID X Y Z W D H"):
        s.run("add block water 0 0 0.1 0.1")
    s.run("add block water 0 0 0 0.1 0.1 0.1 shape=sphere vz=-1")
    assert s.data["fluid_block"][0]["velocity"] == [0.0, 0.0, -1.0]
    with pytest.raises(CommandError, match="move takes 3 numbers"):
        s.run("move 0.1 0")
    for line, msg in (("round 0.01", "2D blocks"), ("add block water 0 0 0 1 1 1 radius=0.1", "radius= is for 2D"),
                      ("add wall 0 0 0 1 1 1 shape=cone", 'shape is "box"'),
                      ("add wall 0 0 0 1 1 1 angle=5", "unknown option")):
        with pytest.raises(CommandError, match=msg):
            s.run(line)
    s.run("select wall 0")
    with pytest.raises(CommandError, match="angle is for 2D"):
        s.run("angle 5")
    s.run("delete")
    s.run("select block 0")
    s.run("delete")
    s.run("dimension 2")
    assert s.dim == 2 and "domain" not in s.data and len(s.data["wall"]) == 3
    with pytest.raises(CommandError, match='shape= and axis= are for 3D'):
        s.run("add block water 0 0 0.1 0.1 shape=sphere")


def test_new_with_dimension_flag(tmp_path, monkeypatch):
    import io
    import sys
    out = tmp_path / "n.toml"
    monkeypatch.setattr(sys, "stdin", io.StringIO("add block water 0 0 0 0.2 0.2 0.2\n"))
    assert new_main(["--dimension", "3", "--script", "-", "-o", str(out)]) == 0
    case = load_case(out)
    assert case.dim == 3 and build_layout(case).block_counts == [20 ** 3]
