"""The validation figures and their bands (docs/validation.md, "How the bounds are set").

figures.toml holds each figure as measured on the rank count the suite runs it on (`ranks`: 1,
or 2 for the shared dam break and the fine validations; conftest.validation_ranks), on the
other rank count (`other_ranks`: the rank-count variant, the same physics summed in another
order), and the figure's resolution. A test calls `band(name, value)`: the live value must lie
within

    half-width = max(3 |measured - v| over v in other_ranks and the variants, resolution)

of the recorded one (`variants`: the same code's figure measured again, e.g. on another
machine, whose compiled kernels round differently), so that its error stays within
|measured| + half-width, the bound docs/validation.md tabulates. Every value a run gives is
also written to results/tests/figures_suite.json (figures_rank_variant.json in the variant);
after a deliberate change of the physics,

    python3 tests/validation/figures.py --update      (after PMPS_FIGURES=record ./run.sh test
                                                       tests/validation and the same with
                                                       PMPS_RANK_VARIANT=1)

writes them into figures.toml and prints the table for docs/validation.md; say why in
CHANGELOG.md. `python3 tests/validation/figures.py` prints the table alone, and
`python3 tests/validation/figures.py --readme` the README's validation table, whose measured
column is written from the same figures (README_ROWS).
"""
import json
import os
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
FILE = HERE / "figures.toml"
# PMPS_RANK_VARIANT=1: the runs on the other rank count (conftest.validation_ranks)
VARIANT = os.environ.get("PMPS_RANK_VARIANT", "") == "1"
# PMPS_FIGURES=record: record every figure, assert none (the run before --update, after a
# deliberate change: a test's first figure out of its band would stop it before its others)
RECORD_ONLY = os.environ.get("PMPS_FIGURES", "") == "record"


def load():
    with open(FILE, "rb") as f:
        return tomllib.load(f)


def half_width(f):
    others = [f["other_ranks"], *f.get("variants", [])]
    return max(max(3 * abs(f["measured"] - v) for v in others), f["resolution"])


def _record(name, value):
    out = ROOT / "results" / "tests" / f"figures_{'rank_variant' if VARIANT else 'suite'}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(out.read_text()) if out.exists() else {}
    data[name] = float(value)
    out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def band(name, value):
    """Record the figure; on the suite's rank count assert that it lies in its band."""
    _record(name, value)
    if VARIANT or RECORD_ONLY:
        return
    f = load()[name]
    w = half_width(f)
    assert abs(value - f["measured"]) <= w, (
        f"{name} ({f['what']}): {value:.6g}, recorded {f['measured']:.6g} +- {w:.3g} "
        f"(docs/validation.md)")


def _fmt(f, x):
    return f"{x * 100:+.2f} %" if f["unit"] == "relative" else f"{x:.4g} {f['unit']}"


def table():
    lines = ["| figure | ranks | measured | on the other rank count | band (half-width) "
             "| bound on the error | test |",
             "|---|---|---|---|---|---|---|"]
    for name, f in load().items():
        w = half_width(f)
        bound = _fmt(f, abs(f["measured"]) + w).lstrip("+") if f.get("error", True) else "-"
        lines.append(f"| {f['what']} | {f.get('ranks', 1)} | {_fmt(f, f['measured'])} | "
                     f"{_fmt(f, f['other_ranks'])} | "
                     f"{_fmt(f, w).lstrip('+')} | {bound} | "
                     f"`{f['test'].split('::')[-1]}` |")
    return "\n".join(lines)


# The README's validation table: case, what is measured, against what. {name} is a figure as
# the suite measures it, signed; {name:abs} its size; {a,b,c:range} the smallest and largest of
# several. Rows without a figure quote the bound their test asserts.
README_ROWS = [
    ("dam break, 1152 particles",
     "surge front within {dam_break_front:abs} (shifted T), residual column within "
     "{dam_break_column:abs}", "Martin & Moyce 1952 (MPS-Basic: 6.5–7.6 %)"),
    ("Lobovsky dam break, H = 0.3 m, 7200 particles",
     "impact at the lowest sensor within 0.24 t√(g/H) of the measured, its quasi-static pressure "
     "within 8 %; gauge noise far above the 10 % a smooth pressure would give",
     "Lobovsky et al. 2014"),
    ("still tank, 0.3 m, 2 s", "bottom pressure {hydrostatic_mean} of ρ g h, noise "
     "{hydrostatic_noise:abs}", "hydrostatics"),
    ("sloshing, 960 particles (L/l0 = 40)", "first-mode period {sloshing_period}", "linear theory"),
    ("square ethanol drop", "mode-4 period {ethanol_drop_period}", "Lamb"),
    ("circular drop / drop in liquid", "Laplace pressure {laplace_circular_drop} / "
     "{drop_in_liquid_equal}", "σ/R"),
    ("layered tank", "hydrostatic slopes within "
     "{layered_slope_kerosene,layered_slope_water:largest}", "ρ g of each fluid"),
    ("sessile drops, potential model", "within 15° of 60°, 90°, 120°", "Young"),
    ("still tank in 3D, 2250 particles", "bottom pressure {still_tank_3d_mean} of ρ g h over "
     "0.5–1 s, time spread {still_tank_3d_noise:abs}", "hydrostatics"),
    ("dam break in 3D, 1200 particles", "surge front within {dam_break_3d_front:abs} (shifted T), "
     "residual column within {dam_break_3d_column:abs}", "Martin & Moyce 1952"),
    ("dam break in 3D, a/l0 = 20, 9600 particles (`./run.sh validate`)",
     "surge front within {fine_dam_break_3d_front:abs} (shifted T), residual column within "
     "{fine_dam_break_3d_column:abs}", "Martin & Moyce 1952"),
    ("sloshing in 3D, 1440 particles (L/l0 = 20)", "first-mode period {sloshing_3d_period}",
     "linear theory"),
    ("sloshing in 3D, L/l0 = 40, 11,520 particles (`./run.sh validate`)",
     "first-mode period {fine_sloshing_3d_period}", "linear theory"),
    ("spherical drop in 3D, R = 8 l0 / 16 l0 (`./run.sh validate`)", "Laplace pressure "
     "{laplace_spherical_drop} / {fine_laplace_spherical_drop} (a known excess, see docs)", "2σ/R"),
    ("dam break against a box in 3D (SPHERIC test 2), 5280 particles",
     "water heights within {spheric_H2_rms,spheric_H3_rms,spheric_H4_rms:range} rms (H2–H4); "
     "impact on the box {spheric_P1_arrival:abs} late", "Kleefsman et al. 2005"),
]


def _readme_value(f, x, size=False):
    if f["unit"] == "relative":
        d = 2 if abs(x) < 0.01 else 1
        return f"{abs(x) * 100:.{d}f} %" if size else f"{x * 100:+.{d}f} %".replace("-", "−")
    if f["unit"].startswith("of "):
        return f"{abs(x) if size else x:.2f} {f['unit']}"
    return f"{abs(x) if size else x:.2g} {f['unit']}"


def readme_table():
    import re
    figs = load()

    def cell(m):
        names, _, how = m.group(1).partition(":")
        names = names.split(",")
        if how == "range":
            values = [figs[n]["measured"] for n in names]
            return f"{min(values):.3f}–{max(values):.3f} {figs[names[0]]['unit']}"
        if how == "largest":
            n = max(names, key=lambda n: abs(figs[n]["measured"]))
            return _readme_value(figs[n], figs[n]["measured"], size=True)
        return _readme_value(figs[names[0]], figs[names[0]]["measured"], size=how == "abs")

    lines = ["| case | measured | against |", "|---|---|---|"]
    for case, measured, against in README_ROWS:
        lines.append(f"| {case} | {re.sub(r'{([^}]+)}', cell, measured)} | {against} |")
    return "\n".join(lines)


def update():
    """Rewrite measured/other_ranks in figures.toml from the last runs' JSON records."""
    def records(which):
        f = ROOT / "results" / "tests" / f"figures_{which}.json"
        return json.loads(f.read_text()) if f.exists() else {}
    suite, variant = records("suite"), records("rank_variant")
    text = FILE.read_text().splitlines()
    name = None
    for i, line in enumerate(text):
        if line.startswith("["):
            name = line.strip("[] ")
        elif name and line.startswith("measured =") and name in suite:
            text[i] = f"measured = {suite[name]:.6g}"
        elif name and line.startswith("other_ranks =") and name in variant:
            text[i] = f"other_ranks = {variant[name]:.6g}"
    FILE.write_text("\n".join(text) + "\n")


if __name__ == "__main__":
    if "--update" in sys.argv:
        update()
    print(readme_table() if "--readme" in sys.argv else table())
