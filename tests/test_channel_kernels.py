"""The compiled microtube wall kernels against their numpy statements (Eq 7.6-7.8, 7.13-7.14).

:func:`cellshape.contact.walls.wall_forces` and :func:`~cellshape.geometry.channel.constrain_step` run the
numba kernels ``_wall_kernel`` and ``_constrain_kernel``; numpy statements of the same
rules, ``channel_wall_forces`` and ``channel_constrain_step`` of tests/oracle_walls.py,
are the oracle here.  Every field of :class:`WallLoad` and
the constrained displacement must agree to 1e-12 (relative, or absolute on the field's
scale) on random and realistic cells in the SNB10 device, a periodic device and a general
profile: in the reservoir, straddling the mouth and the exit, pressed on both walls of the
barrier, with nodes exactly on section boundaries and exactly at the contact threshold
``|y - y_axis| = w/2 - tol``, clockwise, with zero-length segments, N > 128 (numpy's
pairwise summation in the oracle splits there, the kernels sum in node order), scalar
and per-node ``mu_f`` and ``forces_mag``.
"""
import dataclasses

import numpy as np
import pytest

from cellshape.geometry import channel as cm

from cellshape.contact import walls
from cellshape.geometry.channel import Channel, kernels
from cellshape.contact.walls import WallLoad
from cellshape.support.tolerances import WALL_CLEAR_TOL, WALL_CONTACT_TOL
from oracle_walls import channel_constrain_step, channel_wall_forces

E_C, NU_C = 5.0, 0.32
RTOL = 1e-12

CHANNELS = {
    "snb10": Channel(x_start=0.0, y_axis=2.0),
    "snb10_scenario": Channel.snb(10.0, x_start=155.0, y_axis=200.0),
    "periodic": Channel.periodic(3, x_start=5.0, y_axis=-3.0, lc_length=20.0),
    "profile_int_axis": Channel(x_start=0, y_axis=0, sections=[(12, 8.0), (6, 2.5), (4, 5.0),
                                                                (10, 11.0)]),
    # sloped walls: LC, a taper in, the SNB, a taper out, an LC, a taper to a narrow exit
    "tapered": Channel(x_start=2.0, y_axis=1.0, sections=[(20, 15.0), (10, 15.0, 3.3), (10, 3.3),
                                                         (10, 3.3, 15.0), (15, 15.0),
                                                         (12, 15.0, 6.0)]),
}


def circle(r, n):
    th = 2.0 * np.pi * np.arange(n) / n
    return r * np.stack([np.cos(th), np.sin(th)], axis=1)


def rotate(v, phi):
    c, s = np.cos(phi), np.sin(phi)
    return v @ np.array([[c, s], [-s, c]])


# --------------------------------------------------------------------- comparison
def assert_close(got, ref, what):
    got, ref = np.asarray(got), np.asarray(ref)
    assert got.shape == ref.shape, f"{what}: shape {got.shape} != {ref.shape}"
    assert got.dtype == ref.dtype, f"{what}: dtype {got.dtype} != {ref.dtype}"
    if ref.dtype.kind in "bi":
        np.testing.assert_array_equal(got, ref, err_msg=what)
        return
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref), err_msg=what)
    finite = ref[np.isfinite(ref)]
    scale = max(1.0, float(np.max(np.abs(finite), initial=0.0)))
    np.testing.assert_allclose(got, ref, rtol=RTOL, atol=RTOL * scale, err_msg=what)


def assert_same_load(got: WallLoad, ref: WallLoad, what=""):
    for f in dataclasses.fields(WallLoad):
        a, b = getattr(got, f.name), getattr(ref, f.name)
        assert type(a) is type(b), f"{what} {f.name}: {type(a)} != {type(b)}"
        assert_close(a, b, f"{what} {f.name}")


def both_loads(ch, nodes, xhat, centre, **kw):
    got = walls.wall_forces(ch, nodes, xhat, centre, E_C, NU_C, **kw)
    ref = channel_wall_forces(ch, nodes, xhat, centre, E_C, NU_C, **kw)
    return got, ref


def check_cell(ch, nodes, xhat, centre, rng, what, **kw):
    """Compare the loads, then a step of the constraint with several argument forms."""
    got, ref = both_loads(ch, nodes, xhat, centre, **kw)
    assert_same_load(got, ref, what)
    n = len(nodes)
    tol = kw.get("tol", WALL_CONTACT_TOL)
    dx = rng.normal(scale=rng.choice([0.05, 0.5, 3.0]), size=(n, 2))
    for f, mu in [(ref.node_force, 0.03), (ref.node_force, rng.uniform(0.0, 0.1, n)),
                  (30.0 * ref.node_force, 0.06), (rng.uniform(0, 50, n), np.array([0.04])),
                  (2.5, 0.03), (0.0, 0.0), (np.array([7.0]), rng.uniform(0, 1, n))]:
        out = cm.constrain_step(ch, nodes, dx, f, mu, tol=tol)
        assert_close(out, channel_constrain_step(ch, nodes, dx, f, mu, tol=tol),
                     f"{what} constrain_step")


# --------------------------------------------------------------------- configurations
def random_cell(ch, rng, x_c=None, n=None):
    """A deformed R ~ 5-10 um cell (N nodes) at centre x_c, made a valid state by the wall
    clamp (its nodes in the channel lie on or inside the walls, as in the simulation)."""
    n = int(rng.choice([40, 41, 80])) if n is None else n
    r = rng.uniform(5.0, 10.0)
    aspect = rng.uniform(0.6, 1.0)
    phi = rng.uniform(0.0, 2.0 * np.pi)
    template = circle(r, n) * [1.0, aspect]
    xhat = rotate(template, phi)
    if x_c is None:
        x_c = rng.uniform(ch.x_start - 15.0, ch.x_end + 15.0)
    centre = np.array([x_c, ch.y_axis + rng.uniform(-3.0, 3.0)])
    nodes = centre + xhat * rng.uniform(0.85, 1.05) + rng.normal(scale=0.2, size=(n, 2))
    nodes = np.where(ch.contains(nodes[:, 0])[:, None], cm.clamp(ch, nodes), nodes)
    return nodes, xhat, nodes.mean(axis=0)


@pytest.mark.parametrize("name", CHANNELS)
def test_random_cells_anywhere_along_the_device(name):
    ch = CHANNELS[name]
    rng = np.random.default_rng(1)
    for i in range(150):
        nodes, xhat, centre = random_cell(ch, rng)
        check_cell(ch, nodes, xhat, centre, rng, f"{name} #{i}")
        if i % 5 == 0:         # the same cell clockwise
            check_cell(ch, nodes[::-1], xhat[::-1], centre, rng, f"{name} #{i} cw")


@pytest.mark.parametrize("name", CHANNELS)
def test_reservoir_mouth_exit_and_narrowest_section(name):
    ch = CHANNELS[name]
    rng = np.random.default_rng(2)
    narrow = int(np.argmin(ch.widths))
    middle = 0.5 * (ch.edges[narrow] + ch.edges[narrow + 1])
    places = {"reservoir": ch.x_start - 20.0, "mouth": ch.x_start, "exit": ch.x_end,
              "past exit": ch.x_end + 20.0, "barrier": middle}
    for where, x_c in places.items():
        for i in range(20):
            nodes, xhat, centre = random_cell(ch, rng, x_c=x_c + rng.uniform(-3.0, 3.0))
            got, ref = both_loads(ch, nodes, xhat, centre)
            assert_same_load(got, ref, f"{name} {where}")
            check_cell(ch, nodes, xhat, centre, rng, f"{name} {where}")
            if where == "reservoir" and x_c + 12.0 < ch.x_start:
                assert got.segments.size == 0 and got.total_force == 0.0
    # a 9 um cell clamped into the barrier touches both walls
    xhat = circle(9.0, 40)
    nodes = cm.clamp(ch, np.array([middle, ch.y_axis]) + xhat)
    got, ref = both_loads(ch, nodes, xhat, nodes.mean(axis=0))
    assert_same_load(got, ref, f"{name} squeezed")
    assert np.all(got.contact_length_sides > 0) and got.d_max > 0


@pytest.mark.parametrize("name", CHANNELS)
def test_nodes_exactly_on_section_boundaries_and_contact_threshold(name):
    """Nodes with x exactly on every section edge (the narrower width applies there) and
    y exactly at, one ulp around and tol around the contact threshold w/2 - tol."""
    ch = CHANNELS[name]
    rng = np.random.default_rng(3)
    edges = ch.edges
    for i in range(60):
        tol = [WALL_CONTACT_TOL, 0.0, 1e-3][i % 3]
        nodes, xhat, centre = random_cell(ch, rng, x_c=rng.choice(edges) + rng.uniform(-6, 6))
        n = len(nodes)
        k = rng.random(n) < 0.5
        nodes[k, 0] = rng.choice(edges, k.sum())                   # exactly on an edge
        hw = ch.half_width(nodes[:, 0])
        side = np.where(rng.random(n) < 0.5, 1.0, -1.0)
        level = np.where(np.isfinite(hw), hw, 7.5) - tol
        level = rng.choice([0, 1, 2, 3], n).choose(
            [level, np.nextafter(level, np.inf), np.nextafter(level, -np.inf), level + tol])
        on = rng.random(n) < 0.6
        nodes[on, 1] = ch.y_axis + side[on] * level[on]
        check_cell(ch, nodes, xhat, nodes.mean(axis=0), rng, f"{name} edges #{i}", tol=tol)
        # steps that end exactly on an edge, and on the wall of the wider section there
        dx = rng.normal(scale=0.5, size=(n, 2))
        dx[:, 0] = rng.choice(edges, n) - nodes[:, 0]
        dx[:, 0] = np.where(np.abs(dx[:, 0]) < 4.0, dx[:, 0], 0.3)
        f = rng.uniform(0.0, 3.0, n)
        assert_close(cm.constrain_step(ch, nodes, dx, f, 0.03, tol=tol),
                     channel_constrain_step(ch, nodes, dx, f, 0.03, tol=tol),
                     f"{name} edge steps #{i}")


def test_zero_length_segments_degenerate_and_large_polygons():
    ch = CHANNELS["snb10"]
    rng = np.random.default_rng(4)
    nodes, xhat, centre = random_cell(ch, rng, x_c=45.0, n=40)
    dup = np.repeat(nodes[::2], 2, axis=0)                         # every other segment 0
    cases = {
        "duplicated nodes": (dup, xhat, centre),
        "all nodes equal (zero area)": (np.tile([45.0, ch.y_axis + 1.65], (40, 1)), xhat, centre),
        "one node": (nodes[:1], xhat[:1], centre),
        "two nodes": (nodes[:2], xhat[:2], centre),
        "no nodes": (np.zeros((0, 2)), np.zeros((0, 2)), centre),
    }
    for n in (129, 300, 1100):          # numpy's pairwise sums split above 128 terms
        cases[f"N = {n}"] = random_cell(ch, rng, x_c=rng.uniform(35.0, 55.0), n=n)
    for what, (x, xh, c) in cases.items():
        check_cell(ch, x, xh, c, rng, what)
        check_cell(ch, x, xh, c, rng, what + ", soft wall", E_wall=20.0, nu_wall=0.45)


def test_a_driven_cell_through_each_device_step_by_step():
    """The realistic states: a R = 9 cell pushed at V = 10 um/min against E_c = 5 springs
    (as in test_channel) from the reservoir through every barrier, moved by the kernel's
    constrained step; kernel and reference compared at every step."""
    rng = np.random.default_rng(5)
    for name in ("snb10", "periodic"):
        ch = CHANNELS[name]
        dt, v, mu_f = 0.07, 10.0, 0.03
        xhat = circle(9.0, 40)
        nodes = np.array([ch.x_start - 10.0, ch.y_axis]) + xhat
        f_nodes = np.zeros(len(nodes))
        squeezed = 0
        for k in range(2000):
            c = nodes.mean(axis=0)
            dx = (v * np.array([1.0, 0.0]) + E_C * (c + xhat - nodes)) * dt
            dx += rng.normal(scale=0.05, size=dx.shape)
            step = cm.constrain_step(ch, nodes, dx, f_nodes, mu_f)
            assert_close(step, channel_constrain_step(ch, nodes, dx, f_nodes, mu_f),
                         f"{name} step {k}")
            nodes = nodes + step
            got, ref = both_loads(ch, nodes, xhat, nodes.mean(axis=0))
            assert_same_load(got, ref, f"{name} step {k}")
            squeezed += bool(np.all(got.contact_length_sides > 0) and got.d_max > 5.0)
            f_nodes = got.node_force
            if nodes[:, 0].min() > ch.x_end:
                break
        assert nodes[:, 0].min() > ch.x_end, f"{name}: the cell did not leave the device"
        assert squeezed > 10            # it was pressed on both walls of a barrier


def test_kernels_match_the_references_on_cells_of_40_and_200_nodes():
    """The kernels against the oracles at 1e-12 on cells of 40 and 200 nodes (above 128,
    where numpy's pairwise summation in the oracle splits a sum)."""
    rng = np.random.default_rng(6)
    for name, ch in CHANNELS.items():
        for i in range(40):
            nodes, xhat, centre = random_cell(ch, rng, n=int(rng.choice([40, 200])))
            got, ref = both_loads(ch, nodes, xhat, centre)
            assert_same_load(got, ref, f"{name} #{i}")
            dx = rng.normal(scale=1.0, size=nodes.shape)
            assert_close(cm.constrain_step(ch, nodes, dx, ref.node_force, 0.03),
                         channel_constrain_step(ch, nodes, dx, ref.node_force, 0.03),
                         f"{name} #{i} constrain_step")


# --------------------------------------------------------------------- arguments
def test_argument_forms_and_errors_are_those_of_the_reference():
    ch = CHANNELS["snb10"]
    rng = np.random.default_rng(7)
    nodes, xhat, centre = random_cell(ch, rng, x_c=45.0, n=40)
    # non-contiguous, Fortran-ordered, integer and list inputs
    fortran = np.asfortranarray(nodes)
    strided = np.repeat(nodes, 2, axis=0)[::2]
    for x in (fortran, strided, nodes.tolist()):
        assert_same_load(walls.wall_forces(ch, x, xhat, tuple(centre), E_C, NU_C),
                         channel_wall_forces(ch, x, xhat, tuple(centre), E_C, NU_C))
    ints = np.rint(nodes).astype(int)
    assert_same_load(walls.wall_forces(ch, ints, np.rint(xhat).astype(int), [45, 2], 5, 0),
                     channel_wall_forces(ch, ints, np.rint(xhat).astype(int), [45, 2], 5, 0))
    dx = np.asfortranarray(rng.normal(size=nodes.shape))
    f = np.repeat(rng.uniform(0, 40, 40), 2)[::2]
    for args in [(strided, dx, f, 0.03), (nodes, dx.tolist(), f.tolist(), [0.03]),
                 (ints, dx, 3, np.full(40, 0.05))]:
        assert_close(cm.constrain_step(ch, *args), channel_constrain_step(ch, *args),
                     "argument forms")
    out = cm.constrain_step(ch, nodes, dx, f, 0.03)
    assert out is not dx and isinstance(out, np.ndarray)
    # the same errors
    bad_calls = [
        lambda fn: fn(ch, nodes, dx[:5], f, 0.03),
        lambda fn: fn(ch, nodes[:, :1], dx, f, 0.03),
        lambda fn: fn(ch, nodes, dx, f[:5], 0.03),
        lambda fn: fn(ch, nodes, dx, f, np.full((40, 1), 0.03)),
    ]
    for call in bad_calls:
        for fn in (cm.constrain_step, channel_constrain_step):
            with pytest.raises(ValueError):
                call(fn)
    for args in [(nodes, xhat[:5], centre), (nodes, xhat, [1.0, 2.0, 3.0]),
                 (nodes.ravel(), xhat, centre)]:
        for fn in (walls.wall_forces, channel_wall_forces):
            with pytest.raises(ValueError):
                fn(ch, *args, E_C, NU_C)


def test_non_finite_displacements_propagate_as_in_numpy():
    ch = CHANNELS["snb10"]
    rng = np.random.default_rng(8)
    nodes, xhat, centre = random_cell(ch, rng, x_c=45.0, n=40)
    dx = rng.normal(size=nodes.shape)
    dx[::7, 0] = np.nan
    dx[3::7, 1] = np.inf
    dx[5::7, 0] = -np.inf
    f = rng.uniform(0, 5, 40)
    f[::5] = np.nan
    with np.errstate(invalid="ignore"):       # inf - inf and 0 * inf in the reference
        ref = channel_constrain_step(ch, nodes, dx, f, 0.03)
    out = cm.constrain_step(ch, nodes, dx, f, 0.03)
    assert np.isnan(out).any()
    assert_close(out, ref, "non-finite dx")


# --------------------------------------------------------------------- hold_edges
def hold_edges_every_sweep(ch, x, max_sweeps=64):
    """`hold_edges` as it was before it stopped at a sweep that moves nothing: sweeps
    while any edge cuts a corner by delta > 0 (also by a rounding residue that moves no
    node), up to max_sweeps.  Returns (x, corner, held, sweeps run)."""
    x = np.array(x, dtype=float)
    args = (float(ch.y_axis), ch._edges, ch._half_pad, ch._half_pad_end)
    n = len(x)
    corner = np.zeros(n, dtype=bool)
    sweeps = 0
    for _ in range(max_sweeps):
        sweeps += 1
        moved = False
        for j in range(n):
            k = (j + 1) % n
            delta, s, sign, left = kernels._cut(x, j, k, *args)
            if delta > 0.0:
                if (x[j, 0] < x[k, 0]) == (left > 0.5):
                    x[k, 1] -= sign * delta / s
                else:
                    x[j, 1] -= sign * delta / (1.0 - s)
                kernels._clamp_node(x, j, *args)
                kernels._clamp_node(x, k, *args)
                corner[j] = True
                moved = True
        if not moved:
            break
    kernels._corner_scan(x, corner, float(ch.y_axis), WALL_CONTACT_TOL, *args[1:])
    held = all(kernels._cut(x, j, (j + 1) % n, *args)[0] <= WALL_CLEAR_TOL for j in range(n))
    return x, corner, held, sweeps


def test_hold_edges_stops_early_with_the_result_of_every_sweep():
    """The kernel stops at the first sweep that moves no node by a bit; every later sweep
    would repeat it, so x, corner and held are those of sweeping on to max_sweeps (the
    cases where that happens are there: a residual cut that moves nothing)."""
    rng = np.random.default_rng(8)
    exhausted = 0
    for name, ch in CHANNELS.items():
        for i in range(150):
            nodes, _, _ = random_cell(ch, rng, x_c=rng.uniform(ch.x_start, ch.x_end))
            nodes = np.where(ch.contains(nodes[:, 0])[:, None], cm.clamp(ch, nodes), nodes)
            x_ref, corner_ref, held_ref, sweeps = hold_edges_every_sweep(ch, nodes)
            exhausted += sweeps == 64
            x, corner, held = cm.hold_edges(ch, nodes)
            np.testing.assert_array_equal(x, x_ref, err_msg=f"{name} #{i}")
            np.testing.assert_array_equal(corner, corner_ref, err_msg=f"{name} #{i}")
            assert held == held_ref, f"{name} #{i}"
    assert exhausted > 20
