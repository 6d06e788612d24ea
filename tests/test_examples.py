"""Every script in examples/ runs, on its short setting, and writes the files it names.

Each example reads ``CELLSHAPE_EXAMPLE_SHORT=1`` as "a smoke test": a minute or less of
model time, no figures. It runs here as ``python3 examples/NAME.py`` would run it
(``runpy`` with ``__name__ == "__main__"``), in an empty working directory, in this
process (so the compiled kernels load once for all of them); its module-level tuple
``WRITES`` lists files, relative to that directory, that the run must have written.
"""
from __future__ import annotations

import re
import runpy
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def test_there_are_four_to_six_examples():
    assert 4 <= len(EXAMPLES) <= 6, [p.name for p in EXAMPLES]


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs(path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CELLSHAPE_EXAMPLE_SHORT", "1")
    monkeypatch.setattr(sys, "argv", [str(path)])
    namespace = runpy.run_path(str(path), run_name="__main__")
    writes = namespace.get("WRITES")
    assert writes, f"{path.name}: no WRITES tuple"
    for name in writes:
        assert (tmp_path / name).is_file(), f"{path.name} did not write {name}"
    assert capsys.readouterr().out.strip(), f"{path.name} printed nothing"
    assert (namespace.get("__doc__") or "").strip(), f"{path.name}: no docstring"


def test_examples_named_in_the_docs_exist():
    named = set()
    for page in [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")]:
        named |= set(re.findall(r"examples/([A-Za-z0-9_]+\.py)", page.read_text(encoding="utf-8")))
    assert named, "the docs name no example"
    assert named <= {p.name for p in EXAMPLES}, named - {p.name for p in EXAMPLES}
