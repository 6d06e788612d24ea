"""Files written and read safely: one-line OutputErrors, safe names, atomic JSON, no links."""
from __future__ import annotations

import errno
import json
import math
import re
from pathlib import Path

import numpy as np

from .manifest import write_atomic
from ..support.errors import OutputError


def output_error(err: OSError, path: str | Path | None = None) -> OutputError:
    """An OSError (EACCES, ENOSPC, ENOTDIR, ELOOP...) as a one-line OutputError."""
    where = path if path is not None else (err.filename or "output")
    problem = err.strerror or type(err).__name__
    if err.errno == errno.ELOOP:
        problem = "is a symbolic link (refused: a run writes only its own files)"
    return OutputError(str(where), problem)


#: A file name's limit on Linux, macOS and Windows file systems (NAME_MAX), in UTF-8 bytes
NAME_MAX_BYTES = 255


def safe_name(name: str) -> str:
    """`name` as one path component: separators and control characters become ``_``,
    leading dots are dropped (so ``../../x`` is ``.._.._x`` -> ``_.._x``, never a parent),
    then it is cut to 120 characters and to `NAME_MAX_BYTES` bytes of UTF-8 (at a
    character's boundary: 300 emoji give 63, 252 bytes); a lone surrogate becomes ``?``."""
    text = re.sub(r"[/\\\x00-\x1f\x7f]", "_", str(name)).lstrip(".")[:120]
    raw = text.encode("utf-8", "replace")[:NAME_MAX_BYTES]
    return raw.decode("utf-8", "ignore") or "run"


def write_json_atomic(path: Path, data: dict) -> None:
    """Write JSON so a reader never sees a half-written file (write, fsync, rename)."""
    text = json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n"
    write_atomic(path, lambda fh: fh.write(text.encode("utf-8")))


def jsonable(obj):
    """obj with numpy scalars and arrays as Python numbers and lists, tuples as lists, keys
    as strings and non-finite floats as None (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    return obj
