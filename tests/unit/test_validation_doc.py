"""docs/validation.md and the README quote the validation figures the tests hold (tests/validation/
figures.toml): their tables are the ones tests/validation/figures.py prints, so that they cannot
drift apart."""
import sys

from conftest import ROOT


def _figures():
    sys.path.insert(0, str(ROOT / "tests" / "validation"))
    try:
        import figures
    finally:
        sys.path.pop(0)
    return figures


def _between(path, start, end="<!-- end of table -->"):
    text = path.read_text()
    assert start in text and end in text, f"{path.name}: no {start} ... {end}"
    return text.split(start)[1].split(end)[0].strip()


def test_docs_validation_table_is_the_figures_table():
    table = _between(ROOT / "docs" / "validation.md", "<!-- figures.py table -->")
    assert table == _figures().table(), "docs/validation.md: run python3 tests/validation/figures.py"


def test_readme_validation_table_is_written_from_the_figures():
    table = _between(ROOT / "README.md", "<!-- figures.py --readme -->")
    assert table == _figures().readme_table(), \
        "README.md: run python3 tests/validation/figures.py --readme"
