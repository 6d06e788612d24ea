"""ParaView output of a run (``--vtk``), written while the run goes.

Every ``vtk_every``-th output time writes, each under a temporary name then renamed:

- ``fields/step_XXXXX.vtu``: the mesh (um) with point data ``c`` (signal unit), ``v``
  (um/min), ``u`` (um) and ``eps`` (effective strain, dimensionless, 3 x 3 tensor with zero
  z-row and column: the element values of Eq 7.3 averaged to the vertices, weighted by
  element area) and the same ``eps`` per element as cell data;
- ``fields/cells_XXXXX.vtu``: one polygon per cell (node coordinates, um) with cell data
  ``cell`` (index), ``phenotype`` (0 fibroblast, 1 myofibroblast, 2 other) and ``csi``;

and once ``fields/walls.vtu`` (the channel walls as line segments, um).  ``fields.pvd``,
written at the end of the run (also of a failed or interrupted one; temporary name +
rename), lists them as parts 0 (fields), 1 (cells) and 2 (walls) of each time step.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

PHENOTYPE_CODES = {"fibroblast": 0, "myofibroblast": 1}


def _write(path: Path, mesh) -> None:
    import meshio

    tmp = path.with_name(path.stem + ".tmp.vtu")
    meshio.write(tmp, mesh, file_format="vtu")
    os.replace(tmp, path)


def _tensor3(e: np.ndarray) -> np.ndarray:
    """(n, 2, 2) -> (n, 9): the 3 x 3 tensor ParaView reads, zero z-row and column."""
    out = np.zeros((len(e), 3, 3))
    out[:, :2, :2] = e
    return out.reshape(-1, 9)


class VtkWriter:
    """Writes the VTK datasets of every `every`-th output time of `sim` into `out_dir`."""

    def __init__(self, out_dir: str | Path, sim, every: int = 1):
        import scipy.sparse as sp

        self.out, self.sim, self.every = Path(out_dir), sim, max(1, int(every))
        self.folder = self.out / "fields"
        self.folder.mkdir(parents=True, exist_ok=True)
        mesh = sim.mesh
        self.points = np.c_[mesh.p.T, np.zeros(mesh.n_vertices)]
        self.triangles = np.ascontiguousarray(mesh.t.T)
        area = np.asarray(mesh.element_areas, float)
        A = sp.csr_matrix((np.repeat(area, 3), (mesh.t.T.ravel(), np.repeat(np.arange(mesh.n_elements), 3))),
                          shape=(mesh.n_vertices, mesh.n_elements))
        self.to_vertices = sp.diags(1.0 / np.asarray(A.sum(axis=1)).ravel()) @ A
        self.entries: list[str] = []
        self.count = 0
        self.walls = self._walls()

    def _walls(self) -> str | None:
        ch = self.sim.channel
        if ch is None:
            return None
        import meshio

        xs = np.unique(np.r_[ch.edges, ch.edges - 1e-9, ch.edges + 1e-9, ch.x_start, ch.x_end])
        xs = xs[(xs >= ch.x_start) & (xs <= ch.x_end)]
        hw = ch.half_width(xs)
        pts, segs = [], []
        for sign in (1, -1):
            base = len(pts)
            pts += [[x, ch.y_axis + sign * h, 0.0] for x, h in zip(xs, hw)]
            segs += [[base + j, base + j + 1] for j in range(len(xs) - 1)]
        _write(self.folder / "walls.vtu", meshio.Mesh(np.array(pts), [("line", np.array(segs))]))
        return "fields/walls.vtu"

    def record(self, t: float, csi: list[float]) -> None:
        """One output time (every `every`-th is written); csi: each cell's CSI."""
        k = self.count
        self.count += 1
        if k % self.every:
            return
        import meshio

        sim = self.sim
        point, cell = {}, {}
        if sim.signal is not None:
            point["c"] = np.asarray(sim.signal.c, float)
        if sim.substrate is not None:
            sub = sim.substrate
            point["v"] = np.c_[sub.v, np.zeros(len(self.points))]
            point["u"] = np.c_[sub.u, np.zeros(len(self.points))]
            eps = sub.eps
            cell["eps"] = [_tensor3(eps)]
            point["eps"] = _tensor3((self.to_vertices @ eps.reshape(len(eps), 4)).reshape(-1, 2, 2))
        name = f"step_{k:05d}.vtu"
        _write(self.folder / name, meshio.Mesh(self.points, [("triangle", self.triangles)],
                                                point_data=point, cell_data=cell))
        parts = [f'    <DataSet timestep="{t:.9g}" part="0" file="fields/{name}"/>']
        if sim.cells:
            pts, blocks, ids, codes, csis, offset = [], [], [], [], [], 0
            for i, (c, extra) in enumerate(zip(sim.cells, sim.states)):
                n = c.n_nodes
                pts.append(np.c_[c.nodes, np.zeros(n)])
                blocks.append(("polygon", np.arange(offset, offset + n)[None, :]))
                offset += n
                ids.append([i])
                codes.append([PHENOTYPE_CODES.get(extra.phenotype, 2)])
                csis.append([csi[i]])
            cname = f"cells_{k:05d}.vtu"
            _write(self.folder / cname, meshio.Mesh(
                np.concatenate(pts), blocks,
                cell_data={"cell": [np.array(v, np.int32) for v in ids],
                           "phenotype": [np.array(v, np.int32) for v in codes],
                           "csi": [np.array(v, float) for v in csis]}))
            parts.append(f'    <DataSet timestep="{t:.9g}" part="1" file="fields/{cname}"/>')
        if self.walls is not None:
            parts.append(f'    <DataSet timestep="{t:.9g}" part="2" file="{self.walls}"/>')
        self.entries += parts

    def close(self) -> None:
        """Write fields.pvd (temporary name + rename) listing the datasets written."""
        pvd, tmp = self.out / "fields.pvd", self.out / "fields.tmp.pvd"
        tmp.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                       "  <Collection>\n" + "\n".join(self.entries) + "\n  </Collection>\n"
                       "</VTKFile>\n", encoding="utf-8")
        os.replace(tmp, pvd)
