"""The documentation site builds with warnings as errors, and its scenario-key reference
lists every key of the schema with its unit and meaning.

The build is the command the README gives (``python3 -m mkdocs build --strict``), into a
temporary directory; the schema is walked here from the dataclasses of
`cellshape.scenario.schema`, independently of the hook that writes the page.
"""
from __future__ import annotations

import dataclasses
import html
import importlib.util
import os
import re
import subprocess
import sys
import types
import typing
from html.parser import HTMLParser
from pathlib import Path
from typing import Union

import pytest

from cellshape.scenario import schema as sc

ROOT = Path(__file__).resolve().parent.parent
# The README's command (python3 -m mkdocs build --strict). Not -q: with it mkdocs drops
# the warnings before strict mode counts them, and a broken link passes.
BUILD = [sys.executable, "-m", "mkdocs", "build", "--strict"]

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings") is None,
    reason="mkdocs / mkdocstrings not installed (pip install -e '.[test]')")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]),
        NO_MKDOCS_2_WARNING="1")
    proc = subprocess.run(BUILD + ["-d", str(out)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def test_readme_gives_the_tested_build_command():
    assert "python3 -m mkdocs build --strict" in (ROOT / "README.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("text, message", [
    ("[a page](nothere.md)", "not found among documentation files"),
    ("[an anchor](#nothere)", "no such anchor"),
])
def test_the_build_fails_on_a_broken_link(tmp_path, text, message):
    """The command with the site's settings (strict, validation) fails on a broken link."""
    import yaml

    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    small = {"site_name": "t", "docs_dir": "docs", "strict": config["strict"],
             "validation": config["validation"], "nav": ["index.md"]}
    (tmp_path / "mkdocs.yml").write_text(yaml.safe_dump(small), encoding="utf-8")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text(f"# Home\n\n{text}\n", encoding="utf-8")
    proc = subprocess.run(BUILD + ["-d", str(tmp_path / "site")], cwd=tmp_path,
                          env=dict(os.environ, NO_MKDOCS_2_WARNING="1"), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode != 0 and message in proc.stderr, proc.stderr


def test_site_builds_strict(site):
    for page in ("index.html", "tutorial/index.html", "reference/scenario-keys/index.html",
                 "reference/montecarlo-file/index.html", "reference/outputs/index.html",
                 "reference/api/index.html", "model/index.html", "usage/index.html"):
        assert (site / page).is_file(), page


# --- the schema, walked here ----------------------------------------------------------

def _classes(hint):
    """('one' | 'list' | 'union', [dataclasses]) for a field's type, or ('', [])."""
    if dataclasses.is_dataclass(hint):
        return "one", [hint]
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is list:
        return ("list", [args[0]]) if dataclasses.is_dataclass(args[0]) else ("", [])
    if origin in (Union, types.UnionType):
        found = [a for a in args if dataclasses.is_dataclass(a)]
        if len(found) > 1:
            return "union", found
        if found:
            return "one", found
        for a in args:
            if typing.get_origin(a) is list:
                return _classes(a)
    return "", []


def _schema(cls=sc.Scenario, path="", kind="", out=None) -> dict:
    """{(key path, shape kind or ""): (unit or "", meaning)} of every key."""
    out = {} if out is None else out
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if kind and f.name == "kind":          # the kind names the section
            continue
        key = f"{path}.{f.name}" if path else f.name
        out[(key, kind)] = (f.metadata.get("unit") or "", f.metadata.get("doc", ""))
        how, classes = _classes(hints[f.name])
        for c in classes:
            sub = f"{key}[i]" if how == "list" else key
            _schema(c, sub, c.__dataclass_fields__["kind"].default if how == "union" else "", out)
    return out


class _Rows(HTMLParser):
    """(key, kind) -> (unit, meaning) of the tables of the built scenario-key page."""

    def __init__(self):
        super().__init__()
        self.rows, self.kind, self._cells, self._in = {}, "", None, None
        self._h3 = None

    def handle_starttag(self, tag, attrs):
        if tag == "h3":
            self._h3 = ""
        elif tag == "tr":
            self._cells = []
        elif tag == "td" and self._cells is not None:
            self._in = ""

    def handle_data(self, data):
        if self._h3 is not None:
            self._h3 += data
        if self._in is not None:
            self._in += data

    def handle_endtag(self, tag):
        if tag == "h3":
            text = self._h3
            self.kind = text.split("kind: ", 1)[1].strip(" ¶") if "kind: " in text else ""
            self._h3 = None
        elif tag == "td" and self._in is not None:
            self._cells.append(html.unescape(self._in).strip())
            self._in = None
        elif tag == "tr" and self._cells:
            key, _default, unit, _allowed, meaning = self._cells[:5]
            assert (key, self.kind) not in self.rows, f"{key} ({self.kind}) listed twice"
            self.rows[(key, self.kind)] = (unit, meaning)
            self._cells = None


def test_scenario_key_reference_lists_every_key_with_its_unit(site):
    parser = _Rows()
    parser.feed((site / "reference/scenario-keys/index.html").read_text(encoding="utf-8"))
    schema = _schema()
    assert len(schema) > 100                          # the walk found the schema
    assert set(parser.rows) == set(schema)
    for key, (unit, meaning) in schema.items():
        # the page renders the meaning's `code` spans, so their backticks are gone
        assert parser.rows[key] == (unit, " ".join(meaning.replace("`", "").split())), key
    # spot checks, stated by hand
    assert parser.rows[("time.dt", "")][0] == "min"
    assert parser.rows[("cells[i].shape.a", "ellipse")][0] == "um"
    assert parser.rows[("channel.segments[i].width_end", "")][0] == "um"


def test_montecarlo_reference_lists_the_output_names_and_distributions(site):
    from cellshape.studies.montecarlo import distributions, spec

    text = (site / "reference/montecarlo-file/index.html").read_text(encoding="utf-8")
    for name in spec.CHANNEL_OUTPUTS + spec.GENERAL_OUTPUTS + distributions.KINDS:
        assert f"<code>{name}</code>" in text, name
    for f in dataclasses.fields(spec._MonteCarloFile):
        assert f"<td><code>{f.name}</code></td>" in text, f.name


def test_output_reference_shows_every_timeseries_column(site):
    from cellshape.runs import recorder

    text = (site / "reference/outputs/index.html").read_text(encoding="utf-8")
    for name in ("microtube_snb10", "migration"):          # a channel; a wound
        for column in recorder.columns_for(sc.load(name)):
            assert f"<code>{column}</code>" in text, (name, column)


def test_api_reference_documents_every_public_name(site):
    import cellshape

    text = (site / "reference/api/index.html").read_text(encoding="utf-8")
    ids = set(re.findall(r'id="(cellshape[\w.]*)"', text))
    for name in cellshape.__all__:
        assert any(i.split(".")[-1] == name for i in ids), name
    for name in ("cellshape.scenario.schema.Scenario.with_", "cellshape.api.Run.nodes",
                 "cellshape.api.open_run", "cellshape.api.open_montecarlo"):
        assert name in ids, name
    # Run's data attributes are documented in its docstring's Attributes section
    run = text[text.index('id="cellshape.api.Run"'):text.index('id="cellshape.api.Run.nodes"')]
    for attribute in ("path", "summary", "status", "timeseries", "times", "scenario"):
        assert f'title="cellshape.api.Run.{attribute}"' in run, attribute


def test_docstring_items_in_numpydoc_layout_for_the_site():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        from griffe_docstrings import rewrite
    finally:
        sys.path.remove(str(ROOT / "docs"))
    text = ("Run it.\n\nParameters\n----------\nout : the run directory, written as\n"
            "``cellshape run`` writes it.\nseed : int, optional\n    the seed.\n"
            "gif, plots : write the figures.\n\nReturns\n-------\nRun : the run read\n"
            "back.\n\nout : not a section item")
    assert rewrite(text) == (
        "Run it.\n\nParameters\n----------\nout\n    the run directory, written as\n"
        "    ``cellshape run`` writes it.\nseed : int, optional\n    the seed.\n"
        "gif\n    write the figures.\nplots\n    write the figures.\n\nReturns\n-------\n"
        "Run\n    the run read\n    back.\n\nout : not a section item")
