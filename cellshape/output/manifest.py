"""The manifest of a run directory: the names of the entries cellshape commands wrote there.

``DIR/.cellshape-manifest`` (JSON: ``{"kind": "cellshape manifest", "entries": [...]}``)
lists every top-level file or folder that ``cellshape run``, ``plot`` and ``animate``
(also ``animate --file NAME``) put into the directory.  A name is added before its entry
appears (write-ahead), so a command killed at any moment never leaves an entry of its own
that the manifest does not list.  ``cellshape run --overwrite`` removes exactly what the
manifest lists (`to_replace`); the user's own files stay.

The store's control entries (the lock, the staging and trash folders, summary.json and
this file) are never listed: they are the store's, not a run's outputs.  A name read back
is used only if it is one path component (no separator, not ``.`` or ``..``, no control
character): a tampered manifest can name entries of DIR, never anything outside it.
Imports only the standard library.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import stat
from pathlib import Path

MANIFEST = ".cellshape-manifest"
LOCK_FILE = ".cellshape.lock"
STAGING = ".cellshape-tmp"
#: Where ``run --overwrite`` moves the entries it replaces (renames: quick), then deletes them.
TRASH = ".cellshape-trash"
SUMMARY = "summary.json"
CONTROL = frozenset({MANIFEST, LOCK_FILE, STAGING, TRASH, SUMMARY})
KIND = "cellshape manifest"

#: What a run directory written before the manifest existed may hold of cellshape's:
#: ``run --overwrite`` on such a directory removes these (as every rerun did then).
LEGACY_FILES = ("scenario.yaml", "timeseries.csv", "cells.npz", "fields.pvd", "animation.gif",
                "fields", "snapshots")
LEGACY_PATTERNS = ("*.png", "*.gif")

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_BAD = re.compile(r"[/\\\x00-\x1f\x7f]")


def valid_name(name) -> bool:
    """True for one path component that is not a control entry of the store."""
    return (isinstance(name, str) and name not in ("", ".", "..") and not _BAD.search(name)
            and name not in CONTROL)


def read_json_nofollow(path: Path):
    """The JSON at `path` (not following a symlink), or None if missing or unreadable."""
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW | _CLOEXEC)
    except OSError:
        return None
    try:
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                return None
            return json.loads(fh.read(10_000_000).decode("utf-8"))
    except (OSError, ValueError):
        return None


def read(directory: str | Path) -> set[str] | None:
    """The names the manifest of `directory` lists (invalid ones dropped), or None when it
    has none that can be read (absent, a symlink, not JSON of a manifest)."""
    data = read_json_nofollow(Path(directory) / MANIFEST)
    if not isinstance(data, dict) or data.get("kind") != KIND or not isinstance(
            data.get("entries"), list):
        return None
    return {name for name in data["entries"] if valid_name(name)}


def create_new(path: Path) -> int:
    """A fresh regular file at `path` for writing (fd): an old file or a symlink planted
    there is removed, never followed (O_CREAT | O_EXCL | O_NOFOLLOW)."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o644)


def write_atomic(path: Path, write) -> None:
    """Call ``write(binary file)`` on a temporary file next to `path`, fsync, rename into place.

    A reader (or a crash) sees the old file or the whole new one, never a part; a symlink
    at `path` is replaced, not followed.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with os.fdopen(create_new(tmp), "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write(directory: str | Path, names) -> None:
    """Replace the manifest of `directory` by `names` (temporary file, fsync, rename; a
    symlink at either name is replaced, never followed)."""
    directory = Path(directory)
    entries = sorted({n for n in names if valid_name(n)})
    text = json.dumps({"kind": KIND, "entries": entries}, indent=1) + "\n"
    write_atomic(directory / MANIFEST, lambda fh: fh.write(text.encode("utf-8")))


def add(directory: str | Path, names) -> None:
    """List `names` too (call before the entries appear in the directory)."""
    names = set(names)
    listed = read(directory) or set()
    if not names <= listed:
        write(directory, listed | names)


def to_replace(directory: str | Path) -> set[str]:
    """The entries of `directory` that ``run --overwrite`` removes: the manifest's, or for a
    directory without a readable manifest the `LEGACY_FILES` and `LEGACY_PATTERNS`."""
    directory = Path(directory)
    listed = read(directory)
    if listed is None:
        listed = set(LEGACY_FILES)
        for pattern in LEGACY_PATTERNS:
            listed |= {p.name for p in directory.glob(pattern)}
    return {n for n in listed if valid_name(n) and os.path.lexists(directory / n)}
