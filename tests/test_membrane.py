"""The membrane holds (issue 13): no edge cuts a wall corner, no fold, no overlap, the
contact does not depend on the cells' order, and the optional area elasticity.

The wall oracle is `tests/wallcheck.py` (shapely: polygon intersected with the wall
solids), which knows nothing of the corner rule it checks.
"""
from pathlib import Path

import numpy as np
import pytest
import yaml

from cellshape.cells import cell as cellmod, spring
from cellshape.geometry import channel as cm
from cellshape.contact import walls
from cellshape.contact import cellcell as contact
from cellshape.geometry import polygon as geometry
from cellshape.scenario import schema as scenario
from cellshape.observation.transit import TransitObserver
from cellshape.simulation.loop import Simulation, build_channel
from oracle_walls import channel_wall_forces
from wallcheck import area_in_walls, wall_solids

ROOT = Path(__file__).parent.parent
CH = cm.Channel.snb(10.0, x_start=20.0, y_axis=30.0)


def circle(centre, R, n=40, phase=0.0):
    th = phase + 2 * np.pi * np.arange(n) / n
    return np.asarray(centre, float) + R * np.column_stack([np.cos(th), np.sin(th)])


def test_hold_edges_puts_a_cutting_edge_on_the_corner():
    s0 = CH.snb_start                                   # LC (7.5) -> SNB (1.65) at s0
    x = np.array([[s0 - 0.5, 30 + 7.0], [s0 + 0.5, 30 + 1.65], [s0 + 0.5, 29.0], [s0 - 0.5, 29.0]])
    assert area_in_walls(CH, x) > 0.1                   # the edge cuts the SNB's corner
    y, corner, held = cm.hold_edges(CH, x)
    assert held and corner[0]
    assert area_in_walls(CH, y) < 1e-12
    # the lever rule moves the end nodes towards the axis only, and puts the edge on the corner
    assert y[0, 1] < x[0, 1] and y[1, 1] <= x[1, 1]
    s = (s0 - y[0, 0]) / (y[1, 0] - y[0, 0])
    assert y[0, 1] + s * (y[1, 1] - y[0, 1]) == pytest.approx(30 + 1.65, abs=1e-12)
    assert cm.edges_clear(CH, y) and not cm.edges_clear(CH, x)


def test_hold_edges_keeps_the_node_inside_the_narrower_section():
    """Rear of a cell entering the SNB (the geometry of the stalled steps of the default
    run, seed 1): node 1 lies on the SNB's lower wall, node 0 behind the step face in
    the LC far below the corner.  The wide-side node pivots the edge onto the corner;
    the SNB node stays on its wall rather than being pushed across the 3.3 um gap into
    the cell's upper side (nodes 2, 3), which folded the polygon."""
    s0 = CH.snb_start
    x = np.array([[s0 - 0.9, 30 - 6.5], [s0 + 0.5, 30 - 1.65], [s0 + 1.5, 30 - 1.65],
                  [s0 + 1.5, 30 + 1.65], [s0 + 0.3, 30 + 1.65], [s0 - 1.0, 30 + 7.0]])
    assert geometry.is_simple(x) and area_in_walls(CH, x) > 0.1
    y, corner, held = cm.hold_edges(CH, x)
    assert held and corner[0]
    assert area_in_walls(CH, y) < 1e-12
    np.testing.assert_array_equal(y[1:5], x[1:5])       # the SNB nodes stay on their walls
    s = (s0 - y[0, 0]) / (y[1, 0] - y[0, 0])
    assert y[0, 1] + s * (y[1, 1] - y[0, 1]) == pytest.approx(30 - 1.65, abs=1e-12)
    assert geometry.is_simple(y)


def test_hold_edges_random_polygons_never_in_the_walls():
    rng = np.random.default_rng(5)
    solids = wall_solids(CH)
    cut = 0
    for _ in range(300):
        x = circle((rng.uniform(CH.x_start - 8, CH.x_end + 8), 30 + rng.uniform(-3, 3)),
                   rng.uniform(2, 9), n=rng.integers(8, 60), phase=rng.uniform(0, 6))
        x = cm.clamp(CH, x)
        cut += area_in_walls(CH, x, solids) > 1e-9
        y, _, held = cm.hold_edges(CH, x)
        assert held
        assert area_in_walls(CH, y, solids) < 1e-9
        assert np.all(np.abs(y[:, 1] - 30) <= np.abs(x[:, 1] - 30) + 1e-12)   # towards the axis
    assert cut > 50                                      # the oracle does see cuts


def test_corner_segments_are_wall_contact():
    s0 = CH.snb_start
    x = np.array([[s0 - 0.5, 30 + 3.0], [s0 + 0.5, 30 + 1.0], [s0 + 0.5, 29.0], [s0 - 0.5, 29.0]])
    y, corner, _ = cm.hold_edges(CH, x)
    xhat = y - y.mean(axis=0)
    with_corner = walls.wall_forces(CH, y, 1.3 * xhat, y.mean(axis=0), 5.0, 0.32, corner=corner)
    without = walls.wall_forces(CH, y, 1.3 * xhat, y.mean(axis=0), 5.0, 0.32)
    assert 0 in with_corner.segments and 0 not in without.segments
    ref = channel_wall_forces(CH, y, 1.3 * xhat, y.mean(axis=0), 5.0, 0.32, corner=corner)
    np.testing.assert_allclose(with_corner.forces, ref.forces, rtol=1e-12, atol=1e-14)


def test_resolve_pair_separates_and_is_symmetric():
    rng = np.random.default_rng(3)
    for _ in range(100):
        a = circle(rng.uniform(-1, 1, 2), rng.uniform(3, 6), phase=rng.uniform(0, 1))
        b = circle(rng.uniform(-1, 1, 2) + [rng.uniform(4, 9), 0], rng.uniform(3, 6), phase=rng.uniform(0, 1))
        ca, cb = rng.uniform(0.1, 1, 2)
        da, db = contact.resolve_pair(a, b, ca, cb)
        eb, ea = contact.resolve_pair(b, a, cb, ca)
        np.testing.assert_array_equal(da, ea)
        np.testing.assert_array_equal(db, eb)
        assert not contact.overlap(a + da, b + db, tol=0.0)


def test_sharpened_flags_a_fold_is_simple_lets_pass():
    x = circle((0, 0), 5.0, n=12)
    y = x.copy()
    y[3] = x[1] + 1e-3 * (x[2] - x[1])       # node 3 doubled back onto the edge 1-2
    assert geometry.sharpened(x, y, 150.0)[2:4].any()
    assert not geometry.sharpened(x, x, 150.0).any()
    t = geometry.turning_angles(x)
    np.testing.assert_allclose(t, 2 * np.pi / 12)


def _run(s, n_steps=None):
    """The simulation after each step, with its observer (`TransitObserver`)."""
    sim = Simulation(s)
    observer = TransitObserver()
    observer.collect(sim)
    for _ in range(n_steps or sim.n_steps):
        sim.step()
        observer.collect(sim)
        yield sim, observer


@pytest.mark.parametrize("E_c", [1.0, 5.0])
def test_snb10_transit_keeps_the_cell_out_of_the_walls_and_simple(E_c):
    s = scenario.load(ROOT / "scenarios/microtube_snb10.yaml",
                      ["mesh.h=4", "mesh.h_coarse=50", f"cells[0].E_c={E_c}", "seed=1"])
    ch = build_channel(s)
    solids = wall_solids(ch)
    worst = 0.0
    for sim, observer in _run(s):
        x = sim.cells[0].nodes
        assert geometry.is_simple(x) and geometry.area(x) > 0
        if sim.step_index % 5 == 0:
            worst = max(worst, area_in_walls(ch, x, solids))
        if observer.transit_done():
            break
    assert observer.transit_done()
    assert worst < 1e-6


def _two_cells(swap: bool):
    data = yaml.safe_load((ROOT / "scenarios/two_cell_contact.yaml").read_text())
    if swap:
        data["cells"] = data["cells"][::-1]
    data["signal"]["sources"][0]["engulf"] = False
    data["time"]["t_end"] = 5.0
    assert data["motility"].get("sigma_rw", 1.0) == 1.0   # with the random walk on
    return scenario.from_data(data, "<two cells>")


def test_two_cells_pressed_together_smooth_and_order_independent():
    runs = []
    for swap in (False, True):
        frames = []
        for sim, _ in _run(_two_cells(swap)):
            a, b = (c.nodes.copy() for c in sim.cells)
            assert not contact.overlap(a, b, tol=0.0)
            for x in (a, b):
                t = np.degrees(geometry.turning_angles(x))
                assert t.min() >= -45 and t.max() <= 120, (sim.t, t.min(), t.max())
            frames.append((a, b) if not swap else (b, a))
        runs.append(frames)
    for (a0, b0), (a1, b1) in zip(*runs):
        np.testing.assert_array_equal(a0, a1)
        np.testing.assert_array_equal(b0, b1)


def test_area_stiffness_keeps_area_and_centre():
    x = circle((10, 10), 5.0)
    cell = cellmod.Cell.from_template((10, 10), x - 10, k_A=50.0, E_c=5.0)
    cell.nodes = 10 + 0.8 * (x - 10)          # squeezed to 64% of its area
    dx = spring.node_step(cell, 0.1, None, None, 0.0, None)
    plain = cellmod.Cell.from_template((10, 10), x - 10, E_c=5.0)
    plain.nodes = cell.nodes
    dx0 = spring.node_step(plain, 0.1, None, None, 0.0, None)
    a1 = geometry.area(cell.nodes + dx)
    assert abs(a1 - cell.area_0) < 0.2 * abs(geometry.area(cell.nodes + dx0) - cell.area_0)
    np.testing.assert_allclose((dx - dx0).sum(axis=0), 0.0, atol=1e-12)   # no net motion
    for k_A in (1e3, 1e6):                    # linearly implicit: stable for any k_A
        cell.k_A = k_A
        y = cell.nodes + spring.node_step(cell, 0.1, None, None, 0.0, None)
        assert 0.95 * cell.area_0 < geometry.area(y) < 1.05 * cell.area_0
