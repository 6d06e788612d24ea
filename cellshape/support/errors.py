"""The exceptions cellshape raises on purpose: one family, each class with its exit code.

Every error the package raises deliberately derives from `CellshapeError`; its `str()` is one
line that says what is wrong and where (file, key, cell, step).  The CLI prints that line
(without a traceback unless ``-v``) and exits with the class's `exit_code`:

======================  ====  ===================================================
class                   exit  meaning
======================  ====  ===================================================
`ScenarioError`         2     a scenario or Monte Carlo file, override or option
                              that cannot be used (bad input)
`SimulationError`       1     a run that cannot go on (non-finite field, a cell
                              leaving the domain, ...)
`SolverError`           1     a field solver that did not converge
`MonteCarloError`       1     a Monte Carlo run that cannot go on (damaged results
                              file, lost scheduler, ...)
`OutputConflictError`   2     an output directory that is not this run's to write
                              (another run is writing to it, it holds files that
                              are not a cellshape run's, a Monte Carlo store of
                              another definition): choose another ``--out``
`OutputError`           3     an output directory or file the system refuses
                              (permission, not a directory, disk full) or a
                              damaged results file
======================  ====  ===================================================

An interrupted run (Ctrl-C, SIGTERM) exits 130.  This module imports nothing of the package.
"""
from __future__ import annotations

import dataclasses
import unicodedata
from typing import Any

__all__ = ["CellshapeError", "ScenarioError", "ScenarioWarning", "SimulationError",
           "SolverError", "MonteCarloError", "OutputError", "OutputConflictError",
           "EXIT_INTERRUPTED", "escape"]

EXIT_INTERRUPTED = 130


#: Format characters that reorder or hide text on a terminal (bidirectional controls)
_BIDI = set("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def _printable(ch: str) -> bool:
    if ch in _BIDI:
        return False
    return unicodedata.category(ch) not in ("Cc", "Cs", "Zl", "Zp") or ch == " "


def escape(text: str) -> str:
    """`text` with every control character (C0, DEL, C1: ESC, CR, ...), lone surrogate,
    line/paragraph separator and bidirectional control written as ``\\x1b``,
    ``\\ud83d``, ...: safe to print on a terminal and encodable as UTF-8.  Printable
    text (letters of any script, emoji) is left as it is."""
    if text.isprintable() and text.isascii():
        return text
    out = []
    for ch in text:
        if _printable(ch):
            out.append(ch)
        else:
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000
                       else f"\\U{code:08x}")
    return "".join(out)


class CellshapeError(Exception):
    """Base of every exception cellshape raises on purpose.  Its `str()` is escaped
    (`escape`): a value echoed from a file or an override cannot drive the terminal."""

    exit_code = 1

    def __str__(self) -> str:
        return escape(super().__str__())


class _Enough(Exception):
    pass


def _repr_prefix(value: Any, limit: int) -> str:
    """The first `limit` characters of repr(value), without building the rest (alias bombs)."""
    out: list = []
    size = 0

    def emit(text):
        nonlocal size
        out.append(text)
        size += len(text)
        if size > limit:
            raise _Enough

    def walk(v):
        if isinstance(v, (list, tuple)):
            emit("[" if isinstance(v, list) else "(")
            for i, x in enumerate(v):
                emit(", " if i else "")
                walk(x)
            emit("]" if isinstance(v, list) else ("," if len(v) == 1 else "") + ")")
        elif isinstance(v, dict):
            emit("{")
            for i, (k, x) in enumerate(v.items()):
                emit(", " if i else "")
                walk(k)
                emit(": ")
                walk(x)
            emit("}")
        elif isinstance(v, int) and not isinstance(v, bool) and v.bit_length() > 14000:
            emit(f"<an integer of about {int(v.bit_length() * 0.30103)} digits>")
        else:
            emit(repr(v))
    try:
        walk(value)
    except _Enough:
        pass
    return "".join(out)


def _show(value: Any) -> str:
    text = _repr_prefix(value, 61)
    return text if len(text) <= 60 else text[:57] + "..."


def _message(source: str, key: str, expected: str, got: Any) -> str:
    """"source: key: expected ..., got ..." on one line."""
    where = f"{source}: {key}" if key else source
    message = f"{where}: expected {expected}"
    if got is not dataclasses.MISSING:
        message += f", got {_show(got)}"
    return message


class ScenarioError(CellshapeError, ValueError):
    """A scenario file or override that cannot be used.  `str()` is one line."""

    exit_code = 2

    def __init__(self, source: str, key: str, expected: str, got: Any = dataclasses.MISSING):
        self.source, self.key, self.expected = source, key, expected
        super().__init__(_message(source, key, expected, got))


class ScenarioWarning(UserWarning):
    """A scenario that loads but is probably not what the user wants (one line)."""


class SimulationError(CellshapeError, RuntimeError):
    """The run cannot go on: names the cause, the step, the time and the cell."""

    def __init__(self, cause: str, step: int, t: float, cell: int | None = None):
        self.cause, self.step, self.t, self.cell = cause, step, t, cell
        where = f"step {step}, t = {t:.4g} min" + ("" if cell is None else f", cell {cell}")
        super().__init__(f"{cause} ({where})")


class SolverError(CellshapeError, RuntimeError):
    """A field solver did not converge (names the solver and what it reached)."""


class MonteCarloError(CellshapeError):
    """A Monte Carlo run that cannot go on (damaged results file, changed definition...)."""

    def __init__(self, source: str, key: str, expected: str, got: Any = dataclasses.MISSING):
        self.source, self.key, self.expected = source, key, expected
        super().__init__(_message(source, key, expected, got))


class OutputError(CellshapeError):
    """An output directory or file that cannot be used: "path: problem" on one line."""

    exit_code = 3

    def __init__(self, path: str, problem: str):
        self.path, self.problem = path, problem
        super().__init__(f"{path}: {problem}")


class OutputConflictError(OutputError):
    """An output directory that belongs to another run or holds someone else's files: the
    user must choose another one (a usage error, like bad input: exit 2)."""

    exit_code = 2
