"""The scenarios shipped with the package (package data), by name.

The canonical files are ``cellshape/scenarios/*.yaml``, installed with the package and
read through :mod:`importlib.resources`; the repository's top-level ``scenarios/`` is a
symlink to that directory, so ``scenarios/migration.yaml`` in a clone and ``migration``
anywhere name the same file.  Imports nothing of the package.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["directory", "names", "resolve"]


def directory() -> Path:
    """The directory of the shipped scenario files (inside the installed package)."""
    return Path(str(resources.files("cellshape") / "scenarios"))


def names() -> list[str]:
    """Names of the shipped files (scenarios and Monte Carlo files), sorted."""
    return sorted(p.stem for p in directory().glob("*.yaml"))


def resolve(path: str | Path) -> Path:
    """`path` itself if it exists or names a directory part; else the shipped file of that
    name (``migration`` or ``migration.yaml``) if there is one; else `path` unchanged (the
    loader then reports it as not found)."""
    p = Path(path)
    if p.exists() or len(p.parts) != 1:
        return p
    stem = p.name[:-5] if p.name.endswith(".yaml") else p.name
    shipped = directory() / f"{stem}.yaml"
    return shipped if shipped.is_file() else p
