"""Compact field snapshots of a run, streamed to disk: what `cellshape animate DIR` needs.

At every output time the run appends, as float32, the signal c at the mesh vertices and the
substrate displacement u (um) at the vertices, plus the sources' on/off state and the
wound-subdomain markers (um), to temporary files in ``DIR/snapshots/``.  Nothing is kept in
memory.  `SnapshotWriter.close` turns each into a plain ``.npy`` file (written under a
temporary name, then renamed), readable with ``numpy.load(..., mmap_mode="r")``:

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

    def _raw(self, name: str) -> Path:
        return self.dir / f"{name}.raw.tmp"

    def record(self, t: float, arrays: dict[str, np.ndarray]) -> None:
        """One output time: `arrays` maps names of `FIELDS` (but t) to this time's array."""
        arrays = dict(arrays, t=np.float64(t))
        for name, value in arrays.items():
            dtype = FIELDS[name][0]
            value = np.asarray(value, dtype=dtype)          # tobytes: C order, also 0-d
            fh = self._files.get(name)
            if fh is None:
                fh = self._files[name] = open(self._raw(name), "wb")
                self._shapes[name] = value.shape
            elif value.shape != self._shapes[name]:
                raise ValueError(f"snapshot {name!r}: shape {value.shape}, "
                                 f"expected {self._shapes[name]}")
            fh.write(value.tobytes())
        self.count += 1

    def close(self, n: int | None = None) -> None:
        """Write the first `n` output times (default: all) of each array as DIR/snapshots/*.npy."""
        n = self.count if n is None else min(n, self.count)
        for name, fh in self._files.items():
            fh.close()
            dtype, shape = np.dtype(FIELDS[name][0]), self._shapes[name]
            per = dtype.itemsize * int(np.prod(shape, dtype=int))
            raw, tmp = self._raw(name), self.dir / f"{name}.tmp.npy"
            with open(raw, "rb") as src, open(tmp, "wb") as dst:
                np.lib.format.write_array_header_1_0(
                    dst, {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                          "shape": (n, *shape)})
                left = n * per
                while left > 0:
                    chunk = src.read(min(left, 1 << 22))
                    if not chunk:
                        raise OSError(f"{raw}: ends before output time {n}")
                    dst.write(chunk)
                    left -= len(chunk)
                dst.flush()
                os.fsync(dst.fileno())
            os.replace(tmp, self.dir / f"{name}.npy")
            raw.unlink()
        self._files.clear()


def load(out_dir: str | Path) -> dict[str, np.ndarray]:
    """The snapshot arrays of a run directory, memory-mapped (missing ones absent)."""
    folder = Path(out_dir) / FOLDER
    return {name: np.load(folder / f"{name}.npy", mmap_mode="r")
            for name in FIELDS if (folder / f"{name}.npy").is_file()}
