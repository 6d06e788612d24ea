"""Key paths into scenario data: the one grammar of ``--set`` overrides and Monte Carlo files.

``cells[1].shape.a`` (or ``cells.1.shape.a``) names ``data["cells"][1]["shape"]["a"]``:
pieces separated by dots, each a key optionally followed by ``[i]`` indices (i >= 0), or
an index on its own.  :func:`parse` splits a path, :func:`format` writes the canonical
form (``cells[1].shape.a``), :func:`assign` sets a value in plain data.  Imports nothing
of the package but its errors.
"""
from __future__ import annotations

import copy
from typing import Any, Sequence

from ..support.errors import ScenarioError

__all__ = ["EXPECTED", "assign", "format", "parse"]

#: What a malformed path is told it should be.
EXPECTED = "a key path like cells[1].shape.a"


def parse(path: Any, source: str, key: str | None = None) -> tuple:
    """'cells[1].shape.a' or 'cells.1.shape.a' -> ('cells', 1, 'shape', 'a').

    A malformed path is a `ScenarioError` at `key` of `source` (default: the path).
    """
    where = path if key is None else key
    if not isinstance(path, str):
        raise ScenarioError(source, str(where), EXPECTED, path)
    parts: list = []
    for piece in path.split("."):
        if not piece:
            raise ScenarioError(source, where, EXPECTED)
        name, *indices = piece.split("[")
        if name:
            parts.append(int(name) if name.isascii() and name.isdigit() else name)
        for index in indices:
            if not index.endswith("]") or not (index[:-1].isascii() and index[:-1].isdigit()):
                raise ScenarioError(source, where, EXPECTED)
            parts.append(int(index[:-1]))
    if not parts or any(p == "" for p in parts):
        raise ScenarioError(source, where, EXPECTED)
    return tuple(parts)


def format(parts: Sequence) -> str:  # noqa: A001 - the inverse of parse
    """('cells', 1, 'shape', 'a') -> 'cells[1].shape.a' (the canonical form)."""
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _join(path: str, key: Any) -> str:
    return f"{path}.{key}" if path else str(key)


def assign(data: dict, parts: Sequence, value: Any, source: str, *, merge: bool = False) -> dict:
    """Set `value` at `parts` in plain data, in place; returns `data`.

    Lists and mappings on the way are copied before they change (aliases and the
    caller's nested data stay as they were); a missing or null mapping on the way is
    created.  An index past a list's end, or a key into a value, is a `ScenarioError` at
    the path walked so far.  With `merge`, a mapping value is merged into the mapping it
    replaces (recursively), except that a mapping with a different ``kind`` (a shape)
    replaces it whole.
    """
    node: Any = data
    walked = ""
    parts = list(parts)
    for part, nxt in zip(parts, parts[1:] + [None]):
        label = f"{walked}[{part}]" if isinstance(part, int) else _join(walked, part)
        if isinstance(part, int):
            if not isinstance(node, list) or not -len(node) <= part < len(node):
                size = len(node) if isinstance(node, list) else 0
                raise ScenarioError(source, label, f"an index below {size} (the list's length)")
        elif not isinstance(node, dict):
            raise ScenarioError(source, label, "a key of a mapping")
        if nxt is None:
            node[part] = _merge(node.get(part) if isinstance(node, dict) else node[part],
                                value) if merge else value
        else:
            if isinstance(part, str) and node.get(part) is None:
                node[part] = {}
            child = node[part]
            if isinstance(child, (dict, list)):  # copy on write
                child = node[part] = copy.copy(child)
            node = child
        walked = label
    return data


def _merge(old: Any, new: Any) -> Any:
    same_kind = isinstance(old, dict) and isinstance(new, dict) \
        and new.get("kind", old.get("kind")) == old.get("kind")
    if same_kind:
        out = dict(old)
        for k, v in new.items():
            out[k] = _merge(old[k], v) if k in old else copy.deepcopy(v)
        return out
    return copy.deepcopy(new)
