"""Compact field snapshots of a run, streamed to disk: what `cellshape animate DIR` needs.

At every output time the run appends, as float32, the signal c at the mesh vertices and the
substrate displacement u (um) at the vertices, plus the sources' on/off state and the
wound-subdomain markers (um), to temporary ``.npy`` files in ``DIR/snapshots/`` (a header
of fixed length `HEADER`, then the rows).  Nothing is kept in memory.
`SnapshotWriter.close` writes each file's final header in place, cuts it to the complete
output times and renames it: a plain ``.npy`` file, readable with
``numpy.load(..., mmap_mode="r")``, at a cost that does not grow with the run (no copy):

- ``t.npy``          (n_out,) output times (min), float64;
- ``c.npy``          (n_out, n_vertices) concentration (the signal's unit), float32;
- ``u.npy``          (n_out, n_vertices, 2) substrate displacement (um), float32;
- ``sources_on.npy`` (n_out, n_sources) bool: source still secreting;
- ``wound.npy``      (n_out, n_markers, 2) wound-subdomain markers (um), float32.

The mesh is not stored: it is rebuilt from the run's ``scenario.yaml``
(`simulation.build_mesh`), which fixes it exactly.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

FOLDER = "snapshots"
#: Bytes reserved for the ``.npy`` header of a snapshot file (format 1.0: magic, version,
#: length, then the dict padded with spaces); room for any shape of 20-digit sizes.
HEADER = 256

#: name -> (dtype, what it holds); the order of the files in the folder
FIELDS = {
    "t": (np.float64, "output times (min)"),
    "c": (np.float32, "concentration at the mesh vertices (signal unit)"),
    "u": (np.float32, "substrate displacement at the mesh vertices (um)"),
    "sources_on": (np.bool_, "source still secreting"),
    "wound": (np.float32, "wound-subdomain markers (um)"),
}


class SnapshotWriter:
    """Appends one output time's arrays to raw temporary files; `close` writes the .npy files."""

    def __init__(self, out_dir: str | Path):
        self.dir = Path(out_dir) / FOLDER
        self.dir.mkdir(parents=True, exist_ok=True)
        self._files: dict[str, object] = {}
        self._shapes: dict[str, tuple] = {}
        self.count = 0

    def _tmp(self, name: str) -> Path:
        return self.dir / f"{name}.tmp.npy"

    def record(self, t: float, arrays: dict[str, np.ndarray]) -> None:
        """One output time: `arrays` maps names of `FIELDS` (but t) to this time's array."""
        arrays = dict(arrays, t=np.float64(t))
        for name, value in arrays.items():
            dtype = FIELDS[name][0]
            value = np.asarray(value, dtype=dtype)          # tobytes: C order, also 0-d
            fh = self._files.get(name)
            if fh is None:
                fh = self._files[name] = open(self._tmp(name), "wb")
                self._shapes[name] = value.shape
                fh.write(_header(dtype, (0, *value.shape)))    # rewritten by `close`
            elif value.shape != self._shapes[name]:
                raise ValueError(f"snapshot {name!r}: shape {value.shape}, "
                                 f"expected {self._shapes[name]}")
            fh.write(value.tobytes())
        self.count += 1

    def close(self, n: int | None = None) -> None:
        """Make the first `n` output times (default: all) of each array DIR/snapshots/*.npy:
        the header written in place, the file cut to `n` rows, fsync, rename."""
        n = self.count if n is None else min(n, self.count)
        for name, fh in self._files.items():
            dtype, shape = np.dtype(FIELDS[name][0]), self._shapes[name]
            per = dtype.itemsize * int(np.prod(shape, dtype=int))
            fh.flush()
            if os.fstat(fh.fileno()).st_size < HEADER + n * per:
                raise OSError(f"{self._tmp(name)}: ends before output time {n}")
            fh.seek(0)
            fh.write(_header(dtype, (n, *shape)))
            fh.truncate(HEADER + n * per)
            fh.flush()
            os.fsync(fh.fileno())
            fh.close()
            os.replace(self._tmp(name), self.dir / f"{name}.npy")
        self._files.clear()


def _header(dtype: np.dtype, shape: tuple) -> bytes:
    """The ``.npy`` (format 1.0) header of a C-order array, `HEADER` bytes long."""
    text = repr({"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)),
                 "fortran_order": False, "shape": tuple(int(k) for k in shape)})
    length = HEADER - 10                   # magic (6), version (2), header length (2)
    body = text.encode("latin1").ljust(length - 1) + b"\n"
    if len(body) != length:
        raise ValueError(f"snapshot header of shape {shape} longer than {HEADER} bytes")
    return b"\x93NUMPY\x01\x00" + length.to_bytes(2, "little") + body


def load(out_dir: str | Path) -> dict[str, np.ndarray]:
    """The snapshot arrays of a run directory, memory-mapped (missing ones absent)."""
    folder = Path(out_dir) / FOLDER
    return {name: np.load(folder / f"{name}.npy", mmap_mode="r")
            for name in FIELDS if (folder / f"{name}.npy").is_file()}
