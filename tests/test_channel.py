"""The microtube: width profile, wall constraint (Eq 7.13-7.14), wall forces (Eq 7.8)."""
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp

from cellshape.geometry.channel import (KPA_PER_STRESS_UNIT, Channel, clamp, constrain_step,
                                        in_contact, wall_normal)
from cellshape.contact.law import effective_modulus
from cellshape.contact.walls import wall_forces

Y0 = 2.0                       # a non-zero axis catches y_axis bugs
CH = Channel(x_start=0.0, y_axis=Y0)   # LC [0, 40], SNB [40, 50], LC [50, 90]
EPS = 1e-9


def circle(r, n=40, centre=(0.0, 0.0)):
    th = 2.0 * np.pi * np.arange(n) / n
    return np.asarray(centre) + r * np.stack([np.cos(th), np.sin(th)], axis=1)


# --------------------------------------------------------------------- profile
def test_default_is_snb10_with_stated_lengths():
    assert (CH.snb_start, CH.snb_end, CH.x_end) == (40.0, 50.0, 90.0)
    assert CH.snb_end - CH.snb_start == 10.0
    assert CH.profile == ((40.0, 15.0), (10.0, 3.3), (40.0, 15.0))


def test_width_at_and_around_section_boundaries():
    x = np.array([-EPS, 0.0, EPS, 40.0 - EPS, 40.0, 40 + EPS, 45.0,
                  50.0 - EPS, 50.0, 50.0 + EPS, 90.0 - EPS, 90.0, 90.0 + EPS, -100.0, 500.0])
    expected = [np.inf, 15, 15, 15, 3.3, 3.3, 3.3, 3.3, 3.3, 15, 15, 15, np.inf, np.inf, np.inf]
    np.testing.assert_array_equal(CH.width(x), expected)
    np.testing.assert_array_equal(CH.half_width(x), 0.5 * np.asarray(expected))
    assert CH.width(45.0) == 3.3 and isinstance(CH.width(45.0), float)
    assert CH.width(np.zeros((3, 4))).shape == (3, 4)


def test_snb_and_periodic_constructors():
    for length in (10.0, 30.0, 50.0):
        ch = Channel.snb(length, x_start=5.0, y_axis=Y0)
        assert ch.snb_end - ch.snb_start == length
        assert ch.snb_start == 45.0 and ch.x_end == 5.0 + 80.0 + length
        assert ch.width(ch.snb_start + 0.5 * length) == 3.3
    per = Channel.periodic(3, lc_length=20.0, snb_length=10.0)
    np.testing.assert_array_equal(per.widths, [15, 3.3, 15, 3.3, 15, 3.3, 15])
    assert per.x_end == 4 * 20.0 + 3 * 10.0
    assert (per.snb_start, per.snb_end) == (20.0, 30.0)      # the first barrier
    assert per.width(55.0) == 3.3 and per.width(65.0) == 15.0
    # a general profile; dataclasses.replace keeps working
    gen = Channel(x_start=0.0, y_axis=0.0, sections=[(10, 8.0), (5, 2.0), (10, 8.0)])
    assert (gen.snb_start, gen.snb_end) == (10.0, 15.0)
    moved = dataclasses.replace(Channel.snb(30.0), x_start=10.0)
    assert moved.snb_start == 50.0 and moved.snb_end == 80.0


def test_invalid_profiles_raise():
    with pytest.raises(ValueError, match="not both"):
        Channel(0.0, 0.0, snb_width=2.0, sections=[(10.0, 5.0)])
    with pytest.raises(ValueError):
        Channel(0.0, 0.0, sections=[(10.0, -1.0)])
    with pytest.raises(ValueError):
        Channel(0.0, 0.0, snb_length=0.0)


@settings(max_examples=100, deadline=None)
@given(secs=st.lists(st.tuples(st.floats(0.5, 20.0), st.floats(0.5, 20.0)), min_size=1,
                     max_size=6),
       x=hnp.arrays(float, 30, elements=st.floats(-10.0, 130.0)))
def test_width_matches_brute_force_profile(secs, x):
    ch = Channel(x_start=3.0, y_axis=0.0, sections=secs)
    edges = 3.0 + np.concatenate([[0.0], np.cumsum([s[0] for s in secs])])
    ref = np.full(x.shape, np.inf)
    for (a, b), (_, w) in zip(zip(edges[:-1], edges[1:]), secs):
        ref = np.where((x >= a) & (x <= b), np.minimum(ref, w), ref)
    np.testing.assert_array_equal(ch.width(x), ref)


# --------------------------------------------------------------------- wall rule
def test_contact_and_normal():
    x = np.array([[20.0, Y0 + 7.5], [20.0, Y0 - 7.5], [20.0, Y0 + 7.0],
                  [45.0, Y0 + 1.65], [45.0, Y0 + 1.0], [-1.0, Y0 + 30.0], [95.0, Y0 + 30.0],
                  [20.0, Y0 + 7.5 - 1e-8]])
    np.testing.assert_array_equal(in_contact(CH, x),
                                  [True, True, False, True, False, False, False, True])
    np.testing.assert_array_equal(wall_normal(CH, x)[:4], [[0, 1], [0, -1], [0, 1], [0, 1]])


def test_only_the_inward_normal_component_is_removed():
    x = np.array([[20.0, Y0 + 7.5]] * 4 + [[20.0, Y0 - 7.5]] * 2 + [[20.0, Y0]])
    dx = np.array([[0.3, 0.4], [0.3, -0.4], [-0.2, 0.0], [0.0, 2.0],
                   [0.3, -0.4], [0.3, 0.4], [0.3, 0.4]])
    out = constrain_step(CH, x, dx, forces_mag=0.0, mu_f=0.03)
    expected = np.array([[0.3, 0.0], [0.3, -0.4], [-0.2, 0.0], [0.0, 0.0],
                         [0.3, 0.0], [0.3, 0.4], [0.3, 0.4]])
    np.testing.assert_allclose(out, expected, atol=1e-12)


@pytest.mark.parametrize("f", [0.0, 1.0, 10.0, 33.3, 1000.0])
def test_friction_reduces_tangential_motion_by_min_1_mu_f(f):
    mu_f = 0.03
    x = np.array([[20.0, Y0 + 7.5], [20.0, Y0 - 7.5], [20.0, Y0 + 5.0]])
    dx = np.array([[0.7, 0.2], [-0.5, 0.1], [0.7, 0.2]])
    out = constrain_step(CH, x, dx, forces_mag=np.full(3, f), mu_f=mu_f)
    factor = 1.0 - min(1.0, mu_f * f)
    np.testing.assert_allclose(out[:2, 0], dx[:2, 0] * factor, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(out[2], dx[2])            # not in contact: no friction
    assert out[0, 1] == 0.0 and out[1, 1] == pytest.approx(0.1)


def test_node_crossing_into_the_snb_is_squeezed_not_blocked():
    x = np.array([[39.5, Y0 + 7.0],        # free node in the LC heading into the SNB
                  [39.8, Y0 + 7.5],        # node on the LC wall
                  [39.8, Y0 - 7.5],
                  [49.9, Y0 + 1.65]])      # node leaving the SNB into the second LC
    dx = np.array([[1.0, 0.3], [0.5, 0.0], [0.5, -0.1], [0.6, -0.2]])
    f, mu_f = 5.0, 0.03
    out = constrain_step(CH, x, dx, forces_mag=f, mu_f=mu_f)
    end = x + out
    np.testing.assert_allclose(out[0, 0], 1.0)                         # not blocked
    np.testing.assert_allclose(out[1:3, 0], 0.5 * (1 - mu_f * f))      # only friction
    np.testing.assert_allclose(end[:3, 1] - Y0, [1.65, 1.65, -1.65], atol=1e-12)
    # on the SNB wall, leaving it: friction, moving off the wall is allowed, no clamp
    np.testing.assert_allclose(end[3], [49.9 + 0.6 * (1 - mu_f * f), Y0 + 1.45], atol=1e-12)


def test_reservoir_and_mouth():
    x = np.array([[-0.5, Y0 + 8.5],   # enters the mouth from the reservoir: squeezed
                  [-5.0, Y0 + 20.0],  # stays in the reservoir: free
                  [95.0, Y0 - 30.0],  # past the exit: free
                  [89.8, Y0 + 7.5]])  # leaves the exit: free once outside
    dx = np.array([[1.0, 0.0], [1.0, 1.0], [-1.0, -1.0], [0.5, 0.5]])
    out = constrain_step(CH, x, dx, forces_mag=0.0, mu_f=0.0)
    np.testing.assert_allclose(out[0], [1.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(out[1:3], dx[1:3])
    np.testing.assert_allclose(out[3], [0.5, 0.0])   # in contact at the start: no outward dy


def test_clamp():
    x = np.array([[45.0, Y0 + 4.0], [20.0, Y0 - 9.0], [20.0, Y0 + 1.0], [-3.0, Y0 + 50.0]])
    np.testing.assert_allclose(clamp(CH, x), [[45.0, Y0 + 1.65], [20.0, Y0 - 7.5],
                                              [20.0, Y0 + 1.0], [-3.0, Y0 + 50.0]])


@settings(max_examples=200, deadline=None)
@given(
    x=hnp.arrays(float, (25, 2), elements=st.floats(-1.0, 1.0)),
    dx=hnp.arrays(float, (25, 2), elements=st.floats(-6.0, 6.0)),
    f=hnp.arrays(float, 25, elements=st.floats(0.0, 100.0)),
    mu_f=st.floats(0.0, 0.1),
    snb=st.sampled_from([10.0, 30.0]),
)
def test_constrain_step_never_ends_inside_a_wall(x, dx, f, mu_f, snb):
    ch = Channel.snb(snb, x_start=0.0, y_axis=Y0)
    # nodes anywhere from the reservoir to past the exit, on and off the walls
    pos = np.column_stack([-10.0 + (x[:, 0] + 1.0) * 0.5 * (ch.x_end + 20.0),
                           Y0 + 9.0 * x[:, 1]])
    pos = np.where(ch.contains(pos[:, 0])[:, None], clamp(ch, pos), pos)  # a valid state
    out = constrain_step(ch, pos, dx, f, mu_f)
    end = pos + out
    inside = ch.contains(end[:, 0])
    assert np.all(np.abs(end[inside, 1] - Y0) <= ch.half_width(end[inside, 0]) + 1e-12)
    # x is changed only by friction, and only at contact nodes
    contact = in_contact(ch, pos)
    np.testing.assert_array_equal(out[~contact, 0], dx[~contact, 0])
    assert np.all(np.abs(out[contact, 0]) <= np.abs(dx[contact, 0]))


# --------------------------------------------------------------------- wall forces
E_C, NU_C = 5.0, 0.32


def squeezed_cell(r=9.0, snb=30.0, n=40):
    """A circle of radius r clamped into the middle of a long SNB (symmetric squeeze)."""
    ch = Channel.snb(snb, x_start=0.0, y_axis=Y0)
    centre = np.array([0.5 * (ch.snb_start + ch.snb_end), Y0])
    xhat = circle(r, n)
    nodes = clamp(ch, centre + xhat)
    return ch, nodes, xhat


def test_pressure_of_a_9um_cell_squeezed_to_3_3um():
    ch, nodes, xhat = squeezed_cell()
    centre = nodes.mean(axis=0)
    load = wall_forces(ch, nodes, xhat, centre, E_C, NU_C)
    d_max = 9.0 - 3.3 / 2.0                 # the node at the top of the circle
    expected = np.pi / 4.0 * d_max * E_C / (1.0 - NU_C**2) * KPA_PER_STRESS_UNIT
    assert load.d_max == pytest.approx(d_max, rel=1e-12)
    assert load.pressure == pytest.approx(expected, rel=1e-12)
    assert 8.5 < load.pressure < 9.5        # ~8.9 kPa, docs/model.md section 3
    assert KPA_PER_STRESS_UNIT == pytest.approx(0.27778, rel=1e-4)


def test_symmetric_squeeze_has_zero_net_force_and_outward_forces():
    ch, nodes, xhat = squeezed_cell()
    load = wall_forces(ch, nodes, xhat, nodes.mean(axis=0), E_C, NU_C)
    scale = load.total_force
    assert scale > 0
    np.testing.assert_allclose(load.forces.sum(axis=0), 0.0, atol=1e-12 * scale)
    # forces push into the walls: +y on the upper wall, -y on the lower
    upper = load.points[:, 1] > Y0
    assert np.all(load.forces[upper, 1] > 0) and np.all(load.forces[~upper, 1] < 0)
    # contact lengths: both sides equal, node forces sum to the total
    lo, up = load.contact_length_sides
    assert lo == pytest.approx(up) and load.contact_length == pytest.approx(lo + up)
    assert load.node_force_lumped.sum() == pytest.approx(load.total_force)


@pytest.mark.parametrize("delta", [0.5, 2.0, 4.0])
@pytest.mark.parametrize("e_wall", [np.inf, 20.0])
def test_uniform_compression_gives_hertz_total_per_side(delta, e_wall):
    ch, nodes, _ = squeezed_cell()
    centre = nodes.mean(axis=0)
    y = nodes - centre
    xhat = y * (1.0 + delta / np.linalg.norm(y, axis=1))[:, None]   # d_j = delta for all j
    load = wall_forces(ch, nodes, xhat, centre, E_C, NU_C, E_wall=e_wall, nu_wall=0.45)
    e_star = 1.0 / ((1 - NU_C**2) / E_C + (0.0 if np.isinf(e_wall) else (1 - 0.45**2) / e_wall))
    np.testing.assert_allclose(load.compression, delta, rtol=1e-12)
    hertz = np.pi / 4.0 * delta * e_star
    mag = np.linalg.norm(load.forces, axis=1)
    upper = load.points[:, 1] >= Y0
    assert mag[upper].sum() == pytest.approx(hertz, rel=1e-12)
    assert mag[~upper].sum() == pytest.approx(hertz, rel=1e-12)
    assert load.total_force == pytest.approx(2 * hertz, rel=1e-12)


def test_friction_force_is_the_per_length_force_and_independent_of_n():
    """|f_j| of Eq 7.14 is Q_m, the repelling force per membrane length (docs/model.md s.2):
    for a uniform compression it equals (pi/4) delta E* / |l_m| at every contact node
    whose two segments touch the same wall, and it does not change with N, while the
    lumped point force shrinks like 1/N (the reason it is not used for friction)."""
    delta = 2.0
    density, lumped = {}, {}
    for n in (40, 80, 160):
        ch, nodes, _ = squeezed_cell(n=n)
        centre = nodes.mean(axis=0)
        y = nodes - centre
        xhat = y * (1.0 + delta / np.linalg.norm(y, axis=1))[:, None]
        load = wall_forces(ch, nodes, xhat, centre, E_C, NU_C)
        upper = nodes[:, 1] >= Y0
        both = load.node_contact & np.roll(load.node_contact, 1) & np.roll(load.node_contact, -1)
        both &= upper == np.roll(upper, 1)
        q_side = np.pi / 4 * delta * load.e_star / load.contact_length_sides
        expected = np.where(upper, q_side[1], q_side[0])
        np.testing.assert_allclose(load.node_force[both], expected[both], rtol=1e-12)
        density[n] = load.node_force[load.node_contact].mean()
        lumped[n] = load.node_force_lumped[load.node_contact].mean()
    assert density[160] == pytest.approx(density[40], rel=0.05)
    assert density[80] == pytest.approx(density[40], rel=0.05)
    assert lumped[80] / lumped[40] == pytest.approx(0.5, rel=0.1)
    assert lumped[160] / lumped[40] == pytest.approx(0.25, rel=0.1)


def test_effective_modulus():
    assert effective_modulus(E_C, NU_C) == pytest.approx(E_C / (1 - NU_C**2))
    # two equal bodies: E* = E / (2 (1 - nu^2)), thesis below Eq 7.6
    assert effective_modulus(E_C, NU_C, E_C, NU_C) == pytest.approx(E_C / (2 * (1 - NU_C**2)))


def test_no_contact_no_force_and_clockwise_polygon():
    ch = CH
    xhat = circle(5.0)
    free = wall_forces(ch, np.array([20.0, Y0]) + xhat, xhat, [20.0, Y0], E_C, NU_C)
    assert free.segments.size == 0 and free.forces.shape == (0, 2)
    assert free.total_force == 0.0 and free.pressure == 0.0 and free.contact_length == 0.0
    # a clockwise node order gives the same (outward-pushing) forces
    _, nodes, xhat = squeezed_cell()
    c = nodes.mean(axis=0)
    ccw = wall_forces(Channel.snb(30.0, y_axis=Y0), nodes, xhat, c, E_C, NU_C)
    cw = wall_forces(Channel.snb(30.0, y_axis=Y0), nodes[::-1], xhat[::-1], c, E_C, NU_C)
    assert cw.total_force == pytest.approx(ccw.total_force)
    np.testing.assert_allclose(np.sort(cw.forces[:, 1]), np.sort(ccw.forces[:, 1]), atol=1e-12)


def test_single_touching_node_transmits_force():
    # a R = 7 circle centred 0.55 um above the LC axis: only its top node reaches the wall
    xhat = circle(7.0)
    centre = np.array([20.0, Y0 + 0.55])
    nodes = clamp(CH, centre + xhat)
    load = wall_forces(CH, nodes, xhat, nodes.mean(axis=0), E_C, NU_C)
    assert load.node_contact.sum() == 1
    assert load.segments.size == 2 and load.total_force > 0
    assert np.all(load.forces[:, 1] > 0)


# --------------------------------------------------------------------- a whole cell
def test_cell_driven_through_the_snb_is_not_stuck_and_never_in_a_wall():
    """docs/model.md section 2's decision: a R = 9 cell pushed at V = 10 against E_c = 5
    springs enters and leaves the 3.3 um SNB (it would stick with step faces)."""
    ch = CH
    dt, v, mu_f = 0.07, 10.0, 0.03
    xhat = circle(9.0)
    nodes = np.array([-10.0, Y0]) + xhat
    f_nodes = np.zeros(len(nodes))
    rear_passed, peak = None, (0.0, None)
    for k in range(600):
        c = nodes.mean(axis=0)
        dx = (v * np.array([1.0, 0.0]) + E_C * (c + xhat - nodes)) * dt
        nodes = nodes + constrain_step(ch, nodes, dx, f_nodes, mu_f)
        inside = ch.contains(nodes[:, 0])
        assert np.all(np.abs(nodes[inside, 1] - Y0) <= ch.half_width(nodes[inside, 0]) + 1e-9)
        load = wall_forces(ch, nodes, xhat, nodes.mean(axis=0), E_C, NU_C)
        f_nodes = load.node_force
        if load.pressure > peak[0]:
            peak = (load.pressure, nodes.mean(axis=0)[0])
        if nodes[:, 0].min() >= ch.snb_end:
            rear_passed = (k + 1) * dt
            break
    assert rear_passed is not None, "the cell got stuck before leaving the SNB"
    # the pressure peaks while the centre is in the barrier region and is bounded by
    # the full squeeze of the R = 9 template
    assert ch.snb_start - 9.0 < peak[1] < ch.snb_end + 9.0
    bound = np.pi / 4 * (9.0 - 1.65) * effective_modulus(E_C, NU_C) * KPA_PER_STRESS_UNIT
    assert 0.5 * bound < peak[0] <= bound + 1e-9
