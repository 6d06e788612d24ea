"""cellshape.contact.forces: the compiled segments and contact masks give the point forces of the
cell-by-cell Python loop (kept here as the oracle) to rounding."""
import copy
import math
from pathlib import Path

import numpy as np

from cellshape.geometry import channel as channelmod

from cellshape.contact import walls
from cellshape.contact import cellcell as contact, forces, law
from cellshape.geometry import polygon as geometry
from cellshape.scenario import schema as scenario
from cellshape.simulation.loop import Simulation
from cellshape.support.tolerances import CELL_CONTACT_TOL

ROOT = Path(__file__).parent.parent


def oracle_contact_nodes(a, b, tol=CELL_CONTACT_TOL):
    """Nodes of a within tol of polygon b or inside it (numpy distances, GEOS inside)."""
    _, dist = contact.nearest_on_polygon(a, b)
    return (dist <= tol) | contact.inside(a, b)


def oracle_near(box, pad):
    """All pairs tested: for each cell the others whose padded boxes meet its own."""
    lo, hi = box[:, 0], box[:, 1]
    meet = np.all(lo[:, None, :] - pad <= hi[None, :, :], axis=2)
    meet &= meet.T
    np.fill_diagonal(meet, False)
    return [np.flatnonzero(row).tolist() for row in meet]


class OracleLoads:
    """What `oracle_load` finds per cell: the Hertz force, the overlap depth, the wall load."""

    def __init__(self, n):
        self.contact_force = [0.0] * n
        self.penetration = [0.0] * n
        self.wall = [None] * n


def oracle_load(cells, states, frames, near, channel=None, E_wall=np.inf,
                nu_wall=walls.NU_WALL):
    """The point forces cell by cell in Python (Eq 7.4-7.8): (points, forces, OracleLoads)."""
    pts, frc = [], []
    out = OracleLoads(len(cells))
    for i, cell in enumerate(cells):
        st = states[i]
        touching = []
        if near is not None:
            for k in near[i]:
                seg = contact.contact_segments(oracle_contact_nodes(cell.nodes, cells[k].nodes))
                if seg.any():
                    touching.append((k, seg))
        traction = st.traction
        force = None
        if traction != 0.0 or touching:
            mid, length, normal = geometry.segments(cell.nodes)
            force = traction * normal * length[:, None]
            for k, seg in touching:
                d = contact.penetration_depth(frames[i].centre, frames[i].equilibrium,
                                              frames[k].centre, frames[k].equilibrium)
                e_star = law.effective_modulus(cell.E_c, cell.nu_c, cells[k].E_c, cells[k].nu_c)
                l_m = float(length[seg].sum())
                q = math.pi / 4 * d * e_star / l_m
                force[seg] = -q * normal[seg] * length[seg, None]
                out.contact_force[i] += q * l_m
                out.penetration[i] = max(out.penetration[i], d)
        if channel is not None:
            wall = walls.wall_forces(channel, cell.nodes, frames[i].equilibrium,
                                          frames[i].centre, cell.E_c, cell.nu_c,
                                          E_wall=E_wall, nu_wall=nu_wall, corner=st.corner)
            out.wall[i] = wall
            if force is not None:
                force[wall.segments] = 0.0
            pts.append(wall.points)
            frc.append(wall.forces)
        if force is not None:
            pts.append(mid)
            frc.append(force)
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2)), out
    return np.concatenate(pts), np.concatenate(frc), out


FOUR = """name: four_pressed
seed: 3
time: {dt: 0.1, t_end: 1.0, output_every: 1}
domain: {width: 60, height: 60}
mesh: {h: 4.0}
signal: {D: 200, gamma: 1.0e-4, sources: [{x: 30, y: 30, k: 2.5, engulf: false}]}
motility: {mechanism: chemotaxis}
cells:
  - {centre: [24, 24], shape: {kind: circle, R: 5}, E_c: 1}
  - {centre: [36, 24], shape: {kind: circle, R: 5}, E_c: 2}
  - {centre: [24, 36], shape: {kind: circle, R: 5}, E_c: 5, traction: 0}
  - {centre: [48, 48], shape: {kind: circle, R: 4}, E_c: 8, traction: 0}
"""


def _compare(sim, shifts):
    """Move the cells by `shifts`, then compare substrate_load with the oracle."""
    for cell, dx in zip(sim.cells, shifts):
        cell.nodes = cell.nodes + np.asarray(dx, float)
    frames = sim._frames()
    box = np.array([[c.nodes.min(0), c.nodes.max(0)] for c in sim.cells])
    before = copy.deepcopy(sim.states)
    ref_p, ref_f, ref = oracle_load(sim.cells, sim.states, frames,
                                    oracle_near(box, CELL_CONTACT_TOL))
    loads = forces.substrate_load(sim.cells, sim.states, frames,
                                  contact.box_neighbours(box, CELL_CONTACT_TOL))
    np.testing.assert_allclose(loads.points, ref_p, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(loads.forces, ref_f, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(loads.contact_force, ref.contact_force, rtol=1e-12, atol=0)
    assert loads.penetration == tuple(ref.penetration)
    for st, was in zip(sim.states, before):      # a pure function: the states unchanged
        for name, value in vars(was).items():
            now = getattr(st, name)
            assert (now is None and value is None) or np.array_equal(now, value), name
    return ref


def test_four_cells_equal_the_python_loop():
    sim = Simulation(scenario.loads(FOUR, "four_pressed"), seed=3)
    # cells 0-2 pushed 1.5 um into each other (their nodes inside the others), cell 3 alone
    # with no traction: it exerts nothing and is left out
    ref = _compare(sim, [(1.5, 1.5), (-1.5, 1.5), (1.5, -1.5), (0.0, 0.0)])
    assert sum(f > 0 for f in ref.contact_force) == 3
    assert ref.contact_force[3] == 0.0
    # after steps of the simulation (cells on shared interfaces, nodes within tol)
    for _ in range(3):
        sim.step()
    ref = _compare(sim, [(0.0, 0.0)] * 4)
    assert sum(f > 0 for f in ref.contact_force) >= 2


def test_one_cell_in_a_channel_equals_the_python_loop():
    s = scenario.load(ROOT / "scenarios/microtube_snb10.yaml", ["mesh.h=4", "mesh.h_coarse=50"])
    sim = Simulation(s, seed=0)
    c = s.channel
    kw = dict(E_wall=np.inf if c.E_wall is None else c.E_wall, nu_wall=c.nu_wall)
    walled = 0
    for _ in range(60):
        sim.step()
        frames = sim._frames()
        ref_p, ref_f, ref = oracle_load(sim.cells, sim.states, frames, None, sim.channel, **kw)
        loads = forces.substrate_load(sim.cells, sim.states, frames, None, sim.channel, **kw)
        np.testing.assert_allclose(loads.points, ref_p, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(loads.forces, ref_f, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(loads.wall_node_force[0], ref.wall[0].node_force)
        assert np.array_equal(loads.wall[0].segments, ref.wall[0].segments)
        walled += bool(ref.wall[0].segments.any())
    assert walled > 0


def test_point_order_is_the_lexsort_of_the_four_keys():
    rng = np.random.default_rng(11)
    for trial in range(200):
        m = int(rng.integers(1, 300))
        points = rng.uniform(0.0, 100.0, (m, 2))
        f = rng.normal(size=(m, 2))
        if trial % 2:                  # ties in x (a grid's columns), in y, and in forces
            points[:, 0] = np.round(points[:, 0] / 20.0)
            points[rng.random(m) < 0.3, 1] = 1.0
            f[rng.random(m) < 0.3] = 0.0
        if trial % 7 == 0:
            points[0, 0] = np.nan
        order = np.lexsort((f[:, 1], f[:, 0], points[:, 1], points[:, 0]))
        p, q = forces.in_point_order(points, f)
        np.testing.assert_array_equal(p, points[order])
        np.testing.assert_array_equal(q, f[order])
