"""The compiled passes of `cellshape.cells.step` equal the public functions they fuse.

`walled_node_step`, `propose` and `check` are compared with `cells.node_step`,
`channel.constrain_step`, `channel.clamp`, `channel.hold_edges`, `geometry.extent`,
`geometry.is_simple`, `channel.edges_clear` and `geometry.sharpened` on perturbed cells in
a channel; `step_alone`, the whole membrane step of a cell that touches no other, is
compared over a SNB10 transit (and a run without walls) with the time loop written out of
those public functions (`_reference_move`, the loop before `cell_step`).  All equal bit
for bit: the passes call the same kernels in the same order.
"""
from pathlib import Path

import numpy as np
import pytest

from cellshape.cells import step as cell_step, cell as cellmod, membrane, spring
from cellshape.geometry import channel as channelmod, polygon as geometry
from cellshape.scenario import schema as scenario
from cellshape.observation.transit import TransitObserver
from cellshape.simulation.loop import Simulation

ROOT = Path(__file__).parent.parent


# ------------------------------------------------------------------ the time loop, unfused
def _reference_move(sim: Simulation, grad_c, v_nodes) -> None:
    """`Simulation._node_steps` then `_move_cells` for cells that do not touch, from the
    public functions (the oracle of `cell_step.step_alone`)."""
    s, dt, mot, offsets = sim.scenario, sim.dt, sim.scenario.motility, sim._offsets
    cells, ch = sim.cells, sim.channel
    n = len(cells)
    z = [None] * n
    for i in sim._draw_order:
        z[i] = spring.noise_block(sim.rng, mot.noise, cells[i].n_nodes)
    displacements = []
    for i, cell in enumerate(cells):
        rows = slice(offsets[i], offsets[i + 1])
        active = cellmod.active_rate(cell, sim.mechanism, None if grad_c is None else grad_c[rows])
        dx = spring.node_step(cell, dt, active, None if v_nodes is None else v_nodes[rows],
                               mot.sigma_rw, None, mot.noise, z=z[i])
        if ch is not None:
            st = sim.states[i]
            dx = channelmod.constrain_step(ch, cell.nodes, dx, sim.loads.wall_node_force[i],
                                           s.channel.mu_f, corner=st.corner)
        displacements.append(dx)
    if not all(np.isfinite(dx).all() for dx in displacements):
        for cell, dx in zip(cells, displacements):
            cell.nodes = cell.nodes + dx
        return
    starts = [c.nodes for c in cells]
    levels = [None] * n
    last = len(membrane.BACKOFF) - 1
    fractions = np.array(membrane.BACKOFF)
    while True:
        proposed, corners, ok = [], [], []
        for i in range(n):
            lv = levels[i]
            if lv is not None and lv.min() == last:
                proposed.append(starts[i])
                corners.append(sim.states[i].corner)
                ok.append(True)
                continue
            dx = displacements[i] if lv is None else fractions[lv][:, None] * displacements[i]
            held, corner = True, None
            if ch is not None:
                x = starts[i] + dx if lv is None else channelmod.clamp(ch, starts[i] + dx)
                x, corner, held = channelmod.hold_edges(ch, x)
            else:
                x = starts[i] + dx
            proposed.append(x)
            corners.append(corner)
            ok.append(held)
        bad_cell, bad_nodes = [False] * n, [None] * n
        for i in range(n):
            x = proposed[i]
            if not ok[i] or not (geometry.extent(x)[4] > 0.0 and geometry.is_simple(x)):
                bad_cell[i] = True
                continue
            sharp = geometry.sharpened(starts[i], x, membrane.MAX_TURN, cells[i].xhat)
            if sharp.any():
                bad_nodes[i] = sharp | np.roll(sharp, 1) | np.roll(sharp, -1)
        if not any(bad_cell) and all(b is None for b in bad_nodes):
            break
        stuck = True
        for i in range(n):
            if not bad_cell[i] and bad_nodes[i] is None:
                continue
            lv = levels[i] if levels[i] is not None else np.zeros(len(starts[i]), int)
            grow = np.ones(len(lv), bool) if bad_cell[i] else bad_nodes[i]
            if bad_cell[i] and lv.min() == last:
                continue
            new = np.where(grow, np.minimum(lv + 1, last), lv)
            if not np.array_equal(new, lv):
                stuck = False
            levels[i] = new
        if stuck:
            done = True
            for i in range(n):
                if (bad_cell[i] or bad_nodes[i] is not None) and levels[i].min() < last:
                    levels[i] = np.full(len(starts[i]), last)
                    done = False
            if done:
                break
    sim.backoffs += sum(1 for lv in levels if lv is not None)
    for i, cell in enumerate(cells):
        cell.nodes = proposed[i]
        sim.states[i].corner = corners[i]


class _Reference(Simulation):
    def _move_alone(self, grad_c, v_nodes):
        _reference_move(self, grad_c, v_nodes)


def _same_run(s, seed: int, steps: int, channel: bool) -> tuple[int, int]:
    fused, reference = Simulation(s, seed=seed), _Reference(s, seed=seed)
    observed = TransitObserver(), TransitObserver()
    for o, sim in zip(observed, (fused, reference)):
        o.collect(sim)
    assert not fused._touching
    for _ in range(steps):
        fused.step()
        reference.step()
        for o, sim in zip(observed, (fused, reference)):
            o.collect(sim)
        for a, b in zip(fused.cells, reference.cells):
            assert np.array_equal(a.nodes, b.nodes), f"step {fused.step_index}"
        for a, b in zip(fused.states, reference.states):
            assert (a.corner is None) == (b.corner is None)
            assert a.corner is None or np.array_equal(a.corner, b.corner)
        assert fused.backoffs == reference.backoffs
        if channel and observed[0].transit_done():
            break
    assert np.array_equal(observed[0].track, observed[1].track, equal_nan=True)
    return fused.step_index, fused.backoffs


def test_fused_step_equals_the_unfused_loop_over_a_transit():
    # a strong random walk (sigma_rw 6 um/min^1/2) so that steps back off (22 of 237 here)
    s = scenario.load(ROOT / "scenarios/microtube_snb10.yaml",
                      ["mesh.h=4", "mesh.h_coarse=50", "motility.sigma_rw=6"])
    steps, backoffs = _same_run(s, seed=2, steps=400, channel=True)
    assert steps > 150 and backoffs > 5


def test_fused_step_equals_the_unfused_loop_without_walls():
    s = scenario.load(ROOT / "scenarios/migration.yaml",
                      ["contact.enabled=false", "mesh.h=8", "motility.sigma_rw=6"])
    assert len(s.cells) > 1
    _same_run(s, seed=4, steps=40, channel=False)


# ------------------------------------------------------------------ the single passes
def _perturbed_cells(seed: int, count: int = 30):
    """(cell, channel) pairs: a 40-node cell at the SNB entrance, its nodes jittered."""
    s = scenario.load(ROOT / "scenarios/microtube_snb10.yaml")
    sim = Simulation(s, seed=seed)
    ch = sim.channel
    rng = np.random.default_rng(seed)
    base = sim.cells[0]
    x_entry = ch._edges[1]
    out = []
    for _ in range(count):
        cell = base.copy()
        shift = np.array([x_entry - cell.centre[0] + rng.uniform(-8, 8), 0.0])
        nodes = cell.nodes + shift + rng.normal(0.0, 0.4, cell.nodes.shape)
        cell.nodes = channelmod.clamp(ch, nodes)
        out.append((cell, ch, sim.mechanism))
    return out


@pytest.mark.parametrize("noise", ["per_cell", "per_node"])
def test_walled_node_step_is_node_step_then_constrain_step(noise):
    rng = np.random.default_rng(5)
    for cell, ch, mechanism in _perturbed_cells(1, 10):
        n = cell.n_nodes
        g = rng.normal(0.0, 1e-3, (n, 2))
        v = rng.normal(0.0, 0.1, (n, 2))
        z = rng.standard_normal((1, 2) if noise == "per_cell" else (n, 2))
        f = np.abs(rng.normal(0.0, 50.0, n))
        corner = rng.random(n) < 0.1
        for vel in (None, v):
            want = spring.node_step(cell, 0.07, cellmod.active_rate(cell, mechanism, g), vel,
                                     1.0, None, noise, z=z)
            got = cell_step.walled_node_step(cell, mechanism, g, vel, 0.07, 1.0, noise, z)
            assert np.array_equal(got, want)
            want = channelmod.constrain_step(ch, cell.nodes, want, f, 0.03, corner=corner)
            got = cell_step.walled_node_step(cell, mechanism, g, vel, 0.07, 1.0, noise, z, ch,
                                             f, 0.03, corner)
            assert np.array_equal(got, want)
        fixed = cellmod.FixedVelocity(V=2.0, direction=(1.0, 0.2))
        want = spring.node_step(cell, 0.07, cellmod.active_rate(cell, fixed), None, 1.0,
                                 None, noise, z=z)
        got = cell_step.walled_node_step(cell, fixed, None, None, 0.07, 1.0, noise, z)
        assert np.array_equal(got, want)


def test_propose_and_check_are_their_public_functions():
    rng = np.random.default_rng(7)
    fractions = np.array(membrane.BACKOFF)
    verdicts = set()
    for cell, ch, _ in _perturbed_cells(2):
        start = cell.nodes
        n = cell.n_nodes
        dx = rng.normal(0.0, 0.8, (n, 2))
        for levels in (None, rng.integers(0, len(fractions), n)):
            step = dx if levels is None else fractions[levels][:, None] * dx
            for walls in (None, ch):
                x = start + step
                corner, held = None, True
                if walls is not None:
                    x = x if levels is None else channelmod.clamp(walls, x)
                    x, corner, held = channelmod.hold_edges(walls, x)
                got, got_corner, got_held = cell_step.propose(start, dx, levels, fractions, walls)
                assert np.array_equal(got, x) and got_held == held
                assert (got_corner is None) == (corner is None)
                assert corner is None or np.array_equal(got_corner, corner)
                for moved in (False, True):
                    bad = not (geometry.extent(x)[4] > 0.0 and geometry.is_simple(x)) or (
                        moved and walls is not None and not channelmod.edges_clear(walls, x))
                    sharp = geometry.sharpened(start, x, membrane.MAX_TURN, cell.xhat)
                    verdict, grow = cell_step.check(start, x, cell.xhat, membrane.MAX_TURN,
                                                    walls, moved)
                    verdicts.add(verdict)
                    if bad:
                        assert verdict == cell_step.BAD_CELL
                    elif sharp.any():
                        assert verdict == cell_step.BAD_NODES
                        assert np.array_equal(grow, sharp | np.roll(sharp, 1) | np.roll(sharp, -1))
                    else:
                        assert verdict == cell_step.ACCEPTED and grow is None
    assert verdicts == {cell_step.ACCEPTED, cell_step.BAD_CELL, cell_step.BAD_NODES}
