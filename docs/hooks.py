"""mkdocs hook: the reference tables generated from the code at build time.

A page may hold a marker line ``<!-- cellshape:NAME -->``; `on_page_markdown` replaces it
with the Markdown `GENERATORS[NAME]` returns:

* ``scenario-keys``: every key of the scenario schema (`cellshape.scenario.schema`) with its
  default, unit, allowed values, meaning and thesis source; the meaning and unit are the
  field metadata that ``cellshape check --explain`` prints as comments.
* ``montecarlo-keys``: the keys of a Monte Carlo file and of a variant
  (`cellshape.studies.montecarlo.spec`), the distributions and the output names.
* ``run-files``: docs/usage.md's section "Files of a run" (the output files and columns),
  so the reference shows the one text usage.md holds.

Run as a script (``python3 docs/hooks.py scenario-keys``) it prints one table.
"""
from __future__ import annotations

import dataclasses
import inspect
import re
import sys
import types
import typing
from pathlib import Path
from typing import Literal, Union

import yaml

DOCS = Path(__file__).resolve().parent
MARKER = re.compile(r"^<!-- cellshape:([a-z-]+) -->$", re.M)

# Thesis (and source) references inside a field's meaning: the "source" column.
SOURCE = re.compile(
    r"(?:Tables?|Eqs?|Figs?|[Ss]ection)\s7\.\d+(?:\.\d+)?(?:-7\.\d+)?"
    r"|Mak et al\.? 2013|ref\. \[\d+\]|docs/model\.md section \d+|not in the thesis")


def _scalar(value) -> str:
    """A value as ``check --explain`` writes it (YAML flow style)."""
    from cellshape.scenario.schema import _Dumper, _plain

    return yaml.dump(_plain(value), Dumper=_Dumper, default_flow_style=True,
                     width=10_000).strip().removesuffix("...").strip()


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _allowed(f, hint) -> str:
    """Literal choices, else the expectation of the field's range check."""
    options = _literal(hint)
    if options:
        return ", ".join(f"`{o}`" for o in options)
    check = f.metadata.get("check")
    if check is not None:
        return inspect.getclosurevars(check).nonlocals.get("description", "")
    return ""


def _literal(hint):
    if typing.get_origin(hint) is Literal:
        return typing.get_args(hint)
    for a in typing.get_args(hint):
        if typing.get_origin(a) is Literal:
            return typing.get_args(a)
    return ()


def _dataclasses_in(hint) -> tuple[str, list[type]]:
    """('one', [cls]), ('list', [cls]), ('union', [classes]) or ('', [])."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return "one", [hint]
    if origin in (Union, types.UnionType):
        classes = [a for a in args if dataclasses.is_dataclass(a)]
        lists = [a for a in args if typing.get_origin(a) is list]
        if len(classes) > 1:
            return "union", classes
        if classes:
            return "one", classes
        if lists:
            return _dataclasses_in(lists[0])
    if origin is list and args and dataclasses.is_dataclass(args[0]):
        return "list", [args[0]]
    return "", []


@dataclasses.dataclass
class Section:
    path: str               # dotted path of the section ("" for the top level)
    variant: str            # the shape kind for a tagged union, else ""
    doc: str
    rows: list[tuple]       # (key path, default, unit, allowed, meaning, source)


def scenario_sections(cls=None, path: str = "", variant: str = "", doc: str = "",
                      out: list | None = None) -> list[Section]:
    """The schema walked from `cls` (default `cellshape.scenario.schema.Scenario`): one `Section`
    per mapping of keys, in the order of the schema."""
    from cellshape.scenario import schema as sc

    cls = cls or sc.Scenario
    out = [] if out is None else out
    section = Section(path, variant, doc, [])
    out.append(section)
    nested = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{path}.{f.name}" if path else f.name
        hint = hints[f.name]
        how, classes = _dataclasses_in(hint)
        meaning = f.metadata.get("doc", "")
        default = sc.default(cls, f.name)
        if how == "union":        # a tagged shape: one section per kind
            section.rows.append((key, _scalar(default) if default is not None else "null",
                                 None, "a mapping with `kind`: " + ", ".join(
                                     f"`{c.__dataclass_fields__['kind'].default}`" for c in classes),
                                 meaning, _sources(meaning)))
            for c in classes:
                nested.append((c, key, c.__dataclass_fields__["kind"].default, meaning))
            continue
        if how in ("one", "list"):
            sub = f"{key}[i]" if how == "list" else key
            if how == "one" and default is not None:
                shown = "the section's defaults"
            else:
                shown = _scalar(default)
            section.rows.append((key, shown, None,
                                 "a list of mappings" if how == "list" else "a mapping",
                                 meaning, _sources(meaning)))
            nested.append((classes[0], sub, "", meaning))
            continue
        section.rows.append((key, _scalar(default), f.metadata.get("unit"), _allowed(f, hint),
                             meaning, _sources(meaning)))
    for c, sub, kind, meaning in nested:
        scenario_sections(c, sub, kind, meaning, out)
    return out


def _sources(meaning: str) -> str:
    return "; ".join(dict.fromkeys(m.group(0) for m in SOURCE.finditer(meaning)))


def _table(rows, header=("key", "default", "unit", "allowed", "meaning", "source")) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key, default, unit, allowed, meaning, source in rows:
        lines.append("| " + " | ".join((
            f"`{key}`", f"`{_cell(default)}`" if default != "the section's defaults" else default,
            _cell(unit) if unit else "", _cell(allowed), _cell(meaning), _cell(source)))
            + " |")
    return "\n".join(lines)


def scenario_keys() -> str:
    parts = []
    for s in scenario_sections():
        if not s.rows:
            continue
        if s.variant:
            title = f"`{s.path}` with `kind: {s.variant}`"
        else:
            title = f"`{s.path}`" if s.path else "Top level"
        parts.append(f"### {title}\n")
        if s.doc:
            parts.append(f"{s.doc}.\n")
        parts.append(_table([r for r in s.rows if not (s.variant and r[0].endswith(".kind"))]))
        parts.append("")
    return "\n".join(parts)


def montecarlo_keys() -> str:
    from cellshape.studies.montecarlo import distributions, spec

    parts = []
    for title, cls in (("The Monte Carlo file", spec._MonteCarloFile),
                       ("A variant (`variants.NAME`)", spec._VariantFile)):
        rows = []
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            meaning = f.metadata.get("doc", "")
            rows.append((f.name, _scalar(dataclasses.MISSING if False else
                                         (f.default_factory() if f.default is dataclasses.MISSING
                                          else f.default)),
                         f.metadata.get("unit"), _allowed(f, hints[f.name]), meaning, _sources(meaning)))
        parts += [f"### {title}\n", _table(rows), ""]
    parts += ["### Output names (`outputs`)\n",
              "In a channel: " + ", ".join(f"`{o}`" for o in spec.CHANNEL_OUTPUTS) + ".\n",
              "In any scenario: " + ", ".join(f"`{o}`" for o in spec.GENERAL_OUTPUTS) + ".\n",
              "Default with a channel: " + ", ".join(f"`{o}`" for o in spec.DEFAULT_OUTPUTS)
              + "; without one: `steps`, `t_end`.\n",
              "### Distributions\n",
              "One key each: " + ", ".join(f"`{k}`" for k in distributions.KINDS) + ".\n"]
    return "\n".join(parts)


def run_files() -> str:
    """docs/usage.md from its heading "## Files of a run" to the next "## " heading, the
    headings one level lower."""
    text = (DOCS / "usage.md").read_text(encoding="utf-8")
    start = re.search(r"^## Files of a run.*$", text, re.M)
    if start is None:
        raise RuntimeError("docs/usage.md has no section '## Files of a run'")
    end = re.search(r"^## ", text[start.end():], re.M)
    body = text[start.end(): start.end() + end.start() if end else len(text)]
    return re.sub(r"^(#{3,}) ", lambda m: m.group(1)[:-1] + " ", body.strip(), flags=re.M)


GENERATORS = {"scenario-keys": scenario_keys, "montecarlo-keys": montecarlo_keys,
              "run-files": run_files}


def on_page_markdown(markdown: str, page, config, files) -> str:
    def replace(m):
        name = m.group(1)
        if name not in GENERATORS:
            raise ValueError(f"{page.file.src_uri}: unknown marker cellshape:{name}")
        return GENERATORS[name]()

    return MARKER.sub(replace, markdown)


if __name__ == "__main__":
    sys.stdout.write(GENERATORS[sys.argv[1] if len(sys.argv) > 1 else "scenario-keys"]() + "\n")
