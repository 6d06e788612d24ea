"""Reading YAML files safely: one-line errors, no duplicate keys, bounded size and depth.

`read(path)` is what every loader of the package (scenarios, Monte Carlo files) uses: a
regular UTF-8 file under `MAX_FILE_BYTES`, nested at most `MAX_YAML_DEPTH` levels, with at
most `MAX_YAML_ALIASES` aliases, parsed within `MAX_PARSE_SECONDS`; ``1e-6`` reads as a
number (YAML 1.2) and a repeated key is an error.  Whatever is wrong raises one
`ScenarioError` naming the file.
"""
from __future__ import annotations

import errno
import os
import re
import stat
import time
from pathlib import Path
from typing import Any

import yaml

from ..support.errors import ScenarioError

MAX_FILE_BYTES = 1_000_000
MAX_YAML_ALIASES = 100
MAX_YAML_DEPTH = 32          # collections inside collections; a scenario needs 6
MAX_PARSE_SECONDS = 2.0      # of the event pass that checks the caps above


class _Loader(yaml.SafeLoader):
    """Safe YAML loader that also reads ``1e-6`` as a number (YAML 1.2), not a string."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+)$"""),
    list("-+0123456789"))


def _no_duplicates(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        if isinstance(key_node, yaml.ScalarNode) and key_node.tag != "tag:yaml.org,2002:merge":
            key = loader.construct_object(key_node)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"found duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep)


_Loader.construct_mapping = _no_duplicates


class _Dumper(yaml.SafeDumper):
    """Quotes the strings that _Loader would read as numbers (``'1e5'``)."""


_Dumper.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+)$"""),
    list("-+0123456789"))

_LINE_BREAKS = "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"


def _one_line(text) -> str:
    text = str(text)
    return " ".join(text.split()) if any(c in text for c in _LINE_BREAKS) else text


def _yaml(text: str) -> Any:
    """Parse YAML; whatever the constructor chokes on comes out as a yaml.YAMLError."""
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError:
        raise
    except RecursionError:
        raise yaml.MarkedYAMLError(problem="nested too deeply") from None
    except (ValueError, TypeError, KeyError, AttributeError, OverflowError) as err:
        raise yaml.MarkedYAMLError(problem=_one_line(f"a value that cannot be read: {err}")) from None


def _bounded(text: str, source: str) -> None:
    """Refuse YAML that is too deep, has too many aliases or parses too long, from its
    events alone (PyYAML's composer and constructor are quadratic in the nesting depth: a
    1 MB ``[[[...]]]`` took minutes; the event pass stops at the first excess)."""
    aliases = depth = 0
    deadline = time.monotonic() + MAX_PARSE_SECONDS
    for k, event in enumerate(yaml.parse(text, Loader=_Loader)):
        if isinstance(event, yaml.AliasEvent):
            aliases += 1
        elif isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                mark = event.start_mark
                raise ScenarioError(source, "", f"YAML nested at most {MAX_YAML_DEPTH} levels "
                                    f"deep (a scenario needs 6), got deeper at line "
                                    f"{mark.line + 1}, column {mark.column + 1}")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1
        if k % 1000 == 999 and time.monotonic() > deadline:
            raise ScenarioError(source, "", f"a YAML file that parses within "
                                f"{MAX_PARSE_SECONDS:g} s (stopped after {k + 1} events)")
    if aliases > MAX_YAML_ALIASES:
        raise ScenarioError(source, "", f"at most {MAX_YAML_ALIASES} YAML aliases", aliases)


def _parse(text: str, source: str) -> Any:
    """YAML text -> plain data, with the depth, alias and time caps; errors as one-line
    ScenarioErrors."""
    try:
        _bounded(text, source)
        return _yaml(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = _one_line(getattr(err, "problem", None) or "unreadable")
        raise ScenarioError(source, "", f"valid YAML ({problem}{where})") from None


def read(path: Path) -> Any:
    """Plain data from the YAML file at `path` (see the module docstring)."""
    source = str(path)
    try:   # O_NONBLOCK: opening a FIFO does not wait for a writer; it is then refused
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as err:
        raise ScenarioError(source, "", "a readable file", err.strerror) from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise ScenarioError(source, "", "a readable file", os.strerror(errno.EISDIR))
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket"
                if stat.S_ISSOCK(mode) else "something else")
        raise ScenarioError(source, "", f"a regular file (this is {kind})")
    with os.fdopen(fd, "rb") as stream:
        try:
            raw = stream.read(MAX_FILE_BYTES + 1)
            size = os.fstat(fd).st_size
        except OSError as err:
            raise ScenarioError(source, "", "a readable file", err.strerror) from None
    if len(raw) > MAX_FILE_BYTES:
        got = f"{size} bytes" if size > MAX_FILE_BYTES else f"more than {MAX_FILE_BYTES} bytes"
        raise ScenarioError(source, "", f"a scenario file under {MAX_FILE_BYTES} bytes", got)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(source, "", "UTF-8 text (this looks like a binary file)") from None
    if not text.strip():
        raise ScenarioError(source, "", "a YAML mapping (the file is empty)")
    return _parse(text, source)
