"""Case files: loading, defaults, overrides, the TOML writer and every user error."""
import tomllib
from pathlib import Path

import pytest

from pmps.io.case import SCHEMA, Key, dumps, key_lines, load_case, valid_keys
from pmps.errors import CaseError

ROOT = Path(__file__).resolve().parents[2]
CASES = sorted((ROOT / "cases").glob("*.toml"))

BASE = """\
[particles]
spacing = 0.01

[fluids.water]
density = 1000.0

[[fluid_block]]
fluid = "water"
origin = [0.0, 0.0]
size = [0.2, 0.3]

[[wall]]
origin = [-0.05, -0.05]
size = [0.35, 0.05]

[[wall]]
origin = [-0.05, -0.05]
size = [0.05, 0.45]

[[wall]]
origin = [0.25, -0.05]
size = [0.05, 0.45]
"""


def write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def error_of(path, overrides=()):
    with pytest.raises(CaseError) as e:
        load_case(path, overrides)
    return e.value, str(e.value)


def test_shipped_cases_exist():
    names = {p.stem for p in CASES}
    assert {"hydrostatic", "dam_break", "dam_break_fine", "piston", "two_fluids",
            "rounded_block"} <= names


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_shipped_case_text_loads_back(path, tmp_path):
    case = load_case(path)
    assert case.name == path.stem and case.path == path
    assert tomllib.loads(case.text) == case.data
    again = load_case(write(tmp_path, case.text, path.name))
    assert again.data == case.data


def test_defaults_filled(tmp_path):
    case = load_case(write(tmp_path, BASE))
    d = case.data
    assert d["fluids"]["water"] == {"density": 1000.0, "viscosity": 0.0, "surface_tension": 0.0,
                                    "contact_angle": 90.0}
    assert d["interface"] == [] and d["method"]["surface_tension_model"] == "curvature"
    assert d["fluid_block"][0]["velocity"] == [0.0, 0.0]
    assert d["fluid_block"][0]["corner_radius"] == 0.0
    assert d["wall"][0]["condition"] == "no-slip" and d["wall"][0]["angle"] == 0.0
    assert d["piston"] == []
    assert d["physics"]["gravity"] == [0.0, -9.81]
    assert d["method"]["re_laplacian"] == 3.1 and d["method"]["wall_layers"] == 1
    assert d["method"]["source"] == "mixed"
    assert d["time"] == {"end": 1.0, "dt_max": 1.0e-3, "courant": 0.2}
    assert d["output"]["file"] == "" and d["view"]["dpi"] == 120
    # domain: bounding box of the primitives widened by 4 l0
    assert d["domain"]["lower"] == pytest.approx([-0.09, -0.09])
    assert d["domain"]["upper"] == pytest.approx([0.34, 0.44])
    assert case["particles"]["spacing"] == 0.01          # __getitem__
    assert case.dummy_layers == 3                         # ceil(3.1) - 1
    assert isinstance(d["fluids"]["water"]["density"], float)


def test_ints_accepted_for_floats(tmp_path):
    case = load_case(write(tmp_path, BASE.replace("density = 1000.0", "density = 1000")))
    v = case["fluids"]["water"]["density"]
    assert v == 1000.0 and isinstance(v, float)


def test_overrides(tmp_path):
    p = write(tmp_path, BASE)
    case = load_case(p, ["particles.spacing=0.01/2", "physics.gravity=[0,-1]",
                         "method.source=original", "fluid_block.0.size=[0.1,0.2]",
                         "fluids.oil.density=900", "output.file=out.h5",
                         "solver.options=-ksp_type gmres -pc_type jacobi"])
    d = case.data
    assert d["particles"]["spacing"] == 0.005
    assert d["physics"]["gravity"] == [0.0, -1.0]
    assert d["method"]["source"] == "original"
    assert d["fluid_block"][0]["size"] == [0.1, 0.2]
    assert d["fluids"]["oil"]["density"] == 900.0
    assert d["output"]["file"] == "out.h5"
    assert d["solver"]["options"] == "-ksp_type gmres -pc_type jacobi"
    assert tomllib.loads(case.text) == d
    assert "spacing = 0.005" in case.text


def test_override_appends_table(tmp_path):
    case = load_case(write(tmp_path, BASE), ["fluid_block.1.fluid=water", "fluid_block.1.origin=[0,0.3]",
                                            "fluid_block.1.size=[0.05,0.05]"])
    assert len(case["fluid_block"]) == 2


def test_override_errors(tmp_path):
    p = write(tmp_path, BASE)
    _, msg = error_of(p, ["particles.spacng=0.1"])
    assert "particles.spacng" in msg and "particles.spacing" in msg and "--set" in msg
    _, msg = error_of(p, ["particles.spacing"])
    assert "section.key=value" in msg
    _, msg = error_of(p, ["particles.spacing=-1"])
    assert "must be > 0" in msg and "--set" in msg
    _, msg = error_of(p, ["fluid_block.5.size=[1,1]"])
    assert "out of range" in msg


def test_string_override_of_number_text(tmp_path):
    case = load_case(write(tmp_path, BASE), ["output.file=123"])
    assert case["output"]["file"] == "123"


def test_writer_round_trip_odd_values():
    data = {"a": {"x": 1.0e-8, "y": -0.0, "s": 'q"uote\\ \n', "b": True, "n": 3, "big": 1e300},
            "b": {"sp ace": {"k": [1.0, 2.5]}}, "arr": [{"u": 1}, {"u": 2}], "empty": []}
    assert tomllib.loads(dumps(data)) == data


def test_key_lines():
    lines = key_lines(BASE)
    assert lines[("particles", "spacing")] == 2
    assert lines[("fluids", "water", "density")] == 5
    assert lines[("fluid_block", 0, "size")] == 10
    assert lines[("wall", 2, "origin")] == 21


def test_schema_is_table_driven():
    # adding a key is one line: the schema is plain data
    SCHEMA["time"].keys["test_only_key"] = Key("float", 1.5, None, "", "test")
    try:
        case_text = BASE + "\n[time]\ntest_only_key = 2\n"
        from pmps.io.case import case_from_text
        assert case_from_text(case_text, "x.toml")["time"]["test_only_key"] == 2.0
        assert "time.test_only_key" in valid_keys()
    finally:
        del SCHEMA["time"].keys["test_only_key"]


def test_readme_key_tables_are_the_schema():
    # the registries' models and keys included: regenerate with schema_markdown()
    from pmps.io.case import schema_markdown
    assert schema_markdown() in (ROOT / "cases" / "README.md").read_text()


def test_readme_documents_every_key():
    readme = (ROOT / "cases" / "README.md").read_text()
    for sec, spec in SCHEMA.items():
        for k in spec.keys:
            assert f"`{k}`" in readme, f"{sec}.{k} not documented in cases/README.md"


# ----------------------------------------------------------------------------------------------
# errors: one CaseError naming file, line, key and what is allowed
# ----------------------------------------------------------------------------------------------
def test_missing_file(tmp_path):
    e, msg = error_of(tmp_path / "nope.toml")
    assert "nope.toml" in msg and "no such case file" in msg


def test_malformed_toml(tmp_path):
    p = write(tmp_path, BASE.replace("size = [0.2, 0.3]", "size = [0.2, 0.3"))
    e, msg = error_of(p)
    assert e.line is not None and f"case.toml:{e.line}" in msg and "malformed TOML" in msg


def test_unknown_key_suggests(tmp_path):
    p = write(tmp_path, BASE.replace("density = 1000.0", "densty = 1000.0"))
    e, msg = error_of(p)
    assert "fluids.water.densty" in msg and 'did you mean "fluids.water.density"' in msg
    assert e.line == 5 and "case.toml:5" in msg


def test_unknown_section(tmp_path):
    p = write(tmp_path, BASE + "\n[phisics]\ngravity = [0, -9.81]\n")
    e, msg = error_of(p)
    assert "phisics" in msg and '"physics"' in msg and e.line == 24


def test_unknown_key_in_array_table(tmp_path):
    p = write(tmp_path, BASE.replace('[[wall]]\norigin = [0.25', '[[wall]]\nconditon = "slip"\norigin = [0.25'))
    e, msg = error_of(p)
    assert "wall.2.conditon" in msg and "wall.2.condition" in msg and e.line == 21


def test_wrong_type(tmp_path):
    p = write(tmp_path, BASE.replace("size = [0.2, 0.3]", 'size = "big"'))
    e, msg = error_of(p)
    assert "fluid_block.0.size" in msg and "array of 2 numbers" in msg and e.line == 10
    p = write(tmp_path, BASE + '\n[method]\nwall_layers = 1.5\n')
    _, msg = error_of(p)
    assert "method.wall_layers" in msg and "integer" in msg
    p = write(tmp_path, BASE + '\n[physics]\ngravity = true\n')
    _, msg = error_of(p)
    assert "physics.gravity" in msg


def test_missing_required(tmp_path):
    p = write(tmp_path, BASE.replace("spacing = 0.01\n", ""))
    e, msg = error_of(p)
    assert "particles.spacing" in msg and "missing required value" in msg and "[m]" in msg
    p = write(tmp_path, BASE.replace("density = 1000.0\n", ""))
    _, msg = error_of(p)
    assert "fluids.water.density" in msg and "kg/m^3" in msg


@pytest.mark.parametrize("old,new,key", [
    ("spacing = 0.01", "spacing = 0.0", "particles.spacing"),
    ("spacing = 0.01", "spacing = -0.01", "particles.spacing"),
    ("size = [0.2, 0.3]", "size = [0.2, -0.3]", "fluid_block.0.size"),
    ("size = [0.35, 0.05]", "size = [0.35, 0.0]", "wall.0.size"),
    ("density = 1000.0", "density = 0", "fluids.water.density"),
])
def test_non_positive(tmp_path, old, new, key):
    p = write(tmp_path, BASE.replace(old, new))
    e, msg = error_of(p)
    assert key in msg and "must be > 0" in msg and e.line is not None


def test_block_smaller_than_particle(tmp_path):
    p = write(tmp_path, BASE.replace("size = [0.2, 0.3]", "size = [0.005, 0.3]"))
    e, msg = error_of(p)
    assert "fluid_block.0.size" in msg and "smaller than one particle" in msg and "0.01" in msg


def test_undefined_fluid(tmp_path):
    p = write(tmp_path, BASE.replace('fluid = "water"', 'fluid = "watr"'))
    e, msg = error_of(p)
    assert "fluid_block.0.fluid" in msg and 'undefined fluid "watr"' in msg and '"water"' in msg
    assert e.line == 8


def test_no_fluid(tmp_path):
    text = BASE.split("[[fluid_block]]")[0] + "[[wall]]" + BASE.split("[[wall]]", 1)[1]
    e, msg = error_of(write(tmp_path, text))
    assert "no fluid" in msg and "fluid_block" in msg


PISTON = """
[[piston]]
origin = [0.0, 0.0]
size = [0.03, 0.2]
velocity = [0.1, 0.0]
travel = 0.05
"""


def test_piston_no_travel(tmp_path):
    e, msg = error_of(write(tmp_path, BASE + PISTON.replace("travel = 0.05", "travel = 0.0")))
    assert "piston.0.travel" in msg and "must be > 0" in msg
    e, msg = error_of(write(tmp_path, BASE + PISTON.replace("travel = 0.05\n", "")))
    assert "piston.0.travel" in msg and "missing required" in msg
    e, msg = error_of(write(tmp_path, BASE + PISTON.replace("[0.1, 0.0]", "[0.0, 0.0]")))
    assert "piston.0.velocity" in msg and "non-zero" in msg


@pytest.mark.parametrize("old,new,key,allowed", [
    ('size = [0.35, 0.05]', 'size = [0.35, 0.05]\ncondition = "sticky"', "wall.0.condition", '"no-slip", "slip"'),
    ("spacing = 0.01", 'spacing = 0.01\n[method]\nsource = "magic"', "method.source", '"mixed", "error_compensating", "higher_order", "original"'),
    ("spacing = 0.01", 'spacing = 0.01\n[method]\nsurface_detector = "x"', "method.surface_detector",
     '"number_density", "first_moment", "neighbour_count"'),
    ("spacing = 0.01", 'spacing = 0.01\n[output]\nfields = ["position", "colour"]', "output.fields", '"pressure"'),
    ("spacing = 0.01", 'spacing = 0.01\n[time]\ncourant = 1.5', "time.courant", "(0, 1]"),
])
def test_unknown_names(tmp_path, old, new, key, allowed):
    e, msg = error_of(write(tmp_path, BASE.replace(old, new)))
    assert key in msg and allowed in msg and e.line is not None


def test_domain_order(tmp_path):
    e, msg = error_of(write(tmp_path, BASE + "\n[domain]\nlower = [0, 0]\nupper = [-1, 1]\n"))
    assert "domain.upper" in msg


def test_error_is_one_line_with_file_and_line(tmp_path):
    e, msg = error_of(write(tmp_path, BASE.replace("spacing = 0.01", "spacing = -1")))
    assert msg.startswith(str(tmp_path / "case.toml") + ":2: particles.spacing: ")
    assert "\n" not in msg and e.exit_code == 2


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    """Some editors start UTF-8 files with a byte-order mark; the case is the same case."""
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    assert load_case(p).data == load_case(write(tmp_path, BASE)).data


def test_cli_exit_path(tmp_path, capsys):
    # through the command line: one line on stderr, exit code 2, no traceback
    from pmps.tools.cli import main as cli_main
    p = write(tmp_path, BASE.replace('fluid = "water"', 'fluid = "oil"'))
    assert cli_main(["preview", str(p), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{p}:8: fluid_block.0.fluid" in err and 'undefined fluid "oil"' in err and '"water"' in err


PROBE = '\n[[probe]]\nname = "{name}"\nquantity = "{quantity}"\nposition = {position}\n'


@pytest.mark.parametrize("probes, key, expect", [
    ([("p1", "pressure", "[0.1, 0.1]"), ("p1", "water_level", "[0.1, 0.0]")], "probe.1.name",
     "given twice"),
    ([("p/1", "pressure", "[0.1, 0.1]")], "probe.0.name", "letters, digits"),
    ([("p1", "pressure", "[5.0, 0.1]")], "probe.0.position", "outside the domain"),
    ([("p1", "speed", "[0.1, 0.1]")], "probe.0.quantity", '"pressure", "water_level"'),
])
def test_bad_probes(tmp_path, probes, key, expect):
    text = BASE + "".join(PROBE.format(name=n, quantity=q, position=p) for n, q, p in probes)
    e, msg = error_of(write(tmp_path, text))
    assert key in msg and expect in msg and e.line is not None, msg


def test_probes_load_with_defaults(tmp_path):
    case = load_case(write(tmp_path, BASE + PROBE.format(name="gauge_1", quantity="water_level",
                                                        position="[0.1, 0.0]")))
    assert case.data["probe"] == [{"name": "gauge_1", "quantity": "water_level",
                                   "position": [0.1, 0.0], "radius": 2.1}]
    assert case.data["output"]["probe_interval"] == 0.0
