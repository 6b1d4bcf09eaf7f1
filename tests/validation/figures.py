"""The validation figures and their bands (docs/validation.md, "How the bounds are set").

figures.toml holds each figure as measured on 2 ranks (what CI runs) and on 1 rank (the
rank-count variant: the same physics summed in another order), and the figure's resolution.
A test calls `band(name, value)`: the live value must lie within

    half-width = max(3 |measured - ranks1|, resolution)

of the recorded one, so that its error stays within |measured| + half-width, the bound
docs/validation.md tabulates. Every value a run gives is also written to
results/tests/figures_ranks{N}.json; after a deliberate change of the physics,

    python3 tests/validation/figures.py --update      (after PMPS_FIGURES=record ./run.sh test
                                                       tests/validation and the same with
                                                       PMPS_VALIDATION_RANKS=1)

writes them into figures.toml and prints the table for docs/validation.md; say why in
CHANGELOG.md. `python3 tests/validation/figures.py` prints the table alone.
"""
import json
import os
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
FILE = HERE / "figures.toml"
RANKS = int(os.environ.get("PMPS_VALIDATION_RANKS", "2"))
# PMPS_FIGURES=record: record every figure, assert none (the run before --update, after a
# deliberate change: a test's first figure out of its band would stop it before its others)
RECORD_ONLY = os.environ.get("PMPS_FIGURES", "") == "record"


def load():
    with open(FILE, "rb") as f:
        return tomllib.load(f)


def half_width(f):
    return max(3 * abs(f["measured"] - f["ranks1"]), f["resolution"])


def _record(name, value):
    out = ROOT / "results" / "tests" / f"figures_ranks{RANKS}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(out.read_text()) if out.exists() else {}
    data[name] = float(value)
    out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def band(name, value):
    """Record the figure; on 2 ranks assert that it lies in its band."""
    _record(name, value)
    if RANKS != 2 or RECORD_ONLY:
        return
    f = load()[name]
    w = half_width(f)
    assert abs(value - f["measured"]) <= w, (
        f"{name} ({f['what']}): {value:.6g}, recorded {f['measured']:.6g} +- {w:.3g} "
        f"(docs/validation.md)")


def _fmt(f, x):
    return f"{x * 100:+.2f} %" if f["unit"] == "relative" else f"{x:.4g} {f['unit']}"


def table():
    lines = ["| figure | 2 ranks | 1 rank | band (half-width) | bound on the error | test |",
             "|---|---|---|---|---|---|"]
    for name, f in load().items():
        w = half_width(f)
        bound = _fmt(f, abs(f["measured"]) + w).lstrip("+") if f.get("error", True) else "-"
        lines.append(f"| {f['what']} | {_fmt(f, f['measured'])} | {_fmt(f, f['ranks1'])} | "
                     f"{_fmt(f, w).lstrip('+')} | {bound} | "
                     f"`{f['test'].split('::')[-1]}` |")
    return "\n".join(lines)


def update():
    """Rewrite measured/ranks1 in figures.toml from the last runs' JSON records."""
    def records(ranks):
        f = ROOT / "results" / "tests" / f"figures_ranks{ranks}.json"
        return json.loads(f.read_text()) if f.exists() else {}
    two, one = records(2), records(1)
    text = FILE.read_text().splitlines()
    name = None
    for i, line in enumerate(text):
        if line.startswith("["):
            name = line.strip("[] ")
        elif name and line.startswith("measured =") and name in two:
            text[i] = f"measured = {two[name]:.6g}"
        elif name and line.startswith("ranks1 =") and name in one:
            text[i] = f"ranks1 = {one[name]:.6g}"
    FILE.write_text("\n".join(text) + "\n")


if __name__ == "__main__":
    if "--update" in sys.argv:
        update()
    print(table())
