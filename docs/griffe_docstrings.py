"""Griffe extension: cellshape's ``name : description`` docstring items, for the API pages.

cellshape's numpydoc sections often give an item's description on its first line, where
numpydoc expects a type (``out : the run directory (default ...)``), and may continue it
without an indent. Parsed as numpydoc, that prose lands in the reference's "Type" column
and a continuation line becomes an item of its own. Before the docstring is parsed, this
extension rewrites such items to numpydoc's layout: the name alone, the prose indented
below it (the type then comes from the signature's annotation):

    out : the run directory (default ...),        out
    written as ``cellshape run --out`` ...   ->        the run directory (default ...),
                                                       written as ``cellshape run --out`` ...

Names grouped on one line (``gif, plots, vtk``) become one item each. An item whose text after `` : `` reads as a type (``int``, ``str | Path``,
``float, optional``: at most three words of names, dots, brackets and ``|``, none of
them an article or a preposition) is left as it is. Only the lines from a listed section's title to the next blank line are touched; the docstring text is changed for the site
only, never in the source.
"""
from __future__ import annotations

import re

import griffe

SECTIONS = {"Parameters", "Other Parameters", "Returns", "Yields", "Receives",
            "Attributes", "Raises", "Warns"}
ITEM = re.compile(r"^(\*{0,2}[A-Za-z_][\w.]*(?:\s*,\s*\*{0,2}[A-Za-z_][\w.]*)*) : ?(.*)$")
TYPE = re.compile(r"[\w.\[\]|, ()]+")
PROSE_WORDS = {"a", "an", "the", "of", "in", "to", "for", "with", "is", "from", "as", "per"}


def _is_type(text: str) -> bool:
    words = [w for w in text.replace("|", " ").replace(",", " ").split()
             if w not in ("or", "optional")]
    return (bool(TYPE.fullmatch(text.strip())) and len(words) <= 3
            and not PROSE_WORDS.intersection(w.lower() for w in words)
            and not text.rstrip().endswith("."))


def rewrite(text: str) -> str:
    """The docstring `text` (dedented) with prose items in numpydoc layout."""
    lines = text.split("\n")
    out: list[str] = []
    section, prose = None, False
    for k, line in enumerate(lines):
        following = lines[k + 1] if k + 1 < len(lines) else ""
        if line.strip() and set(following.strip()) == {"-"} and len(following.strip()) >= 3:
            section, prose = line.strip(), False          # a section title
            out.append(line)
            continue
        if not line.strip():
            section, prose = None, False                  # a section ends at a blank line
        if section not in SECTIONS or not line.strip() or line[0].isspace() or set(line.strip()) == {"-"}:
            out.append(line)
            continue
        match = ITEM.match(line)
        if match and not _is_type(match.group(2)) and match.group(2):
            out += [match.group(1), "    " + match.group(2)]
            prose = True
        elif match or _is_type(line):
            out.append(line)                              # numpydoc as it is
            prose = False
        elif prose:
            out.append("    " + line)                     # an unindented continuation
        else:
            out.append(line)
    return "\n".join(_split_groups(out))


def _split_groups(lines: list[str]) -> list[str]:
    """``gif, plots, vtk`` + description -> one item per name with the same description
    (griffe would show the first name's default for all of them)."""
    out: list[str] = []
    k = 0
    while k < len(lines):
        line = lines[k]
        names = [n.strip() for n in line.split(",")]
        if (line and not line[0].isspace() and len(names) > 1
                and all(re.fullmatch(r"\*{0,2}[A-Za-z_]\w*", n) for n in names)
                and k + 1 < len(lines) and lines[k + 1].startswith("    ")):
            end = k + 1
            while end < len(lines) and lines[end].startswith("    "):
                end += 1
            for name in names:
                out += [name, *lines[k + 1:end]]
            k = end
            continue
        out.append(line)
        k += 1
    return out


class ProseItems(griffe.Extension):
    """Rewrites every docstring of the loaded objects (see the module's docstring)."""

    def on_instance(self, *, node, obj, agent, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rewrite(obj.docstring.value)
