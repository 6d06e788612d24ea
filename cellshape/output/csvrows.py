"""timeseries.csv's lines, formatted as csv.writer writes them, and read back as columns."""
from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np



def _csv_value(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # shortest exact round-trip: bit-identical files across runs
    return v


def _csv_line(row) -> str:
    """One CSV line, as ``csv.writer`` (default dialect) writes ``[_csv_value(v) for v in row]``.

    Numbers (the bulk of a row) are formatted directly; a row with text that needs
    quoting goes through the csv module.
    """
    fields = []
    for v in row:
        if isinstance(v, (float, np.floating)):
            fields.append(repr(float(v)))
        elif v is None:
            fields.append("")
        elif isinstance(v, str):
            if _NEEDS_QUOTES.search(v) or v == "":
                return _csv_line_slow(row)
            fields.append(v)
        elif isinstance(v, (int, np.integer)):
            fields.append(str(int(v)) if not isinstance(v, bool) else str(v))
        else:
            return _csv_line_slow(row)
    return ",".join(fields) + "\r\n"


_NEEDS_QUOTES = re.compile(r'[,"\r\n]')     # what the default dialect quotes


def _csv_line_slow(row) -> str:
    buf = io.StringIO(newline="")
    csv.writer(buf).writerow([_csv_value(v) for v in row])
    return buf.getvalue()


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """timeseries.csv as columns: numeric columns as float arrays, others as str arrays."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    columns = {}
    for j, name in enumerate(header):
        values = [r[j] for r in body]
        try:
            columns[name] = np.array([float(v) if v != "" else np.nan for v in values])
        except ValueError:
            columns[name] = np.array(values)
    return columns
