"""Equilibrium templates (cellshape.geometry.shapes): areas, convergence rates, CSI closed forms."""
import math

import numpy as np
import pytest

from cellshape.geometry import polygon as geometry, shapes

A_E, B_E = 6.25, 4.0  # Table 7.3 fibroblast ellipse (um)
A_H, B_H = 20 / math.sqrt(6), 5 / math.sqrt(6)  # Table 7.3 myofibroblast astroid (um)
NS = [20, 40, 80, 160, 320, 640]


def _observed_rates(errors):
    e = np.abs(np.asarray(errors))
    return np.log2(e[:-1] / e[1:])


@pytest.mark.parametrize(
    "kind, params",
    [("ellipse", dict(a=A_E, b=B_E)), ("hypocycloid", dict(a=A_H, b=B_H))],
)
def test_table_7_3_template_areas_converge_to_25pi_at_second_order(kind, params):
    errors = [geometry.area(shapes.template(kind, n, **params)) - 25 * np.pi for n in NS]
    rates = _observed_rates(errors)
    # polygon area error is O(N^-2): rate 2, approached from the coarse side
    assert np.all(np.abs(rates[-3:] - 2.0) < 0.01), rates
    assert abs(errors[-1]) < 0.005 * 25 * np.pi / 100  # < 0.005 % at N = 640
    # the two thesis cell types have equal equilibrium volumes at every N to O(N^-2)
    assert np.all(np.diff(np.abs(errors)) < 0)


def test_ellipse_polygon_area_matches_closed_form():
    for n in [3, 7, 40, 1000]:
        exact = 0.5 * n * A_E * B_E * math.sin(2 * math.pi / n)
        assert geometry.area(shapes.ellipse(A_E, B_E, n)) == pytest.approx(exact, rel=1e-13)


@pytest.mark.parametrize("k", [3, 4, 5, 7])
def test_hypocycloid_area_converges_to_closed_form(k):
    a = 3.0
    exact = math.pi * a * a * (k - 1) * (k - 2) / k**2
    errors = [geometry.area(shapes.hypocycloid(a, a / k, n)) - exact for n in NS]
    rates = _observed_rates(errors)
    assert np.all(np.abs(rates[-3:] - 2.0) < 0.02), rates


def test_regular_polygon_csi_closed_form_and_limit():
    ns = np.arange(3, 400)
    measured = np.array([geometry.csi(shapes.circle(2.5, int(n))) for n in ns])
    closed = (np.pi / ns) / np.tan(np.pi / ns)
    np.testing.assert_allclose(measured, closed, rtol=1e-13, atol=0)
    assert np.all(np.diff(measured) > 0) and np.all(measured < 1)
    # 1 - CSI ~ pi^2 / (3 N^2): tends to 1 at second order
    deficit = [1 - geometry.csi(shapes.circle(1.0, n)) for n in NS]
    assert np.all(np.abs(_observed_rates(deficit) - 2) < 0.01)
    assert deficit[-1] == pytest.approx(np.pi**2 / (3 * NS[-1] ** 2), rel=1e-4)


def test_circle_polygon_area_closed_form():
    for n in [3, 4, 40, 999]:
        exact = 0.5 * n * 25.0 * math.sin(2 * math.pi / n)
        assert geometry.area(shapes.circle(5.0, n)) == pytest.approx(exact, rel=1e-13)


@pytest.mark.parametrize(
    "xhat",
    [
        shapes.circle(5.0, 40),
        shapes.ellipse(A_E, B_E, 40),
        shapes.hypocycloid(A_H, B_H, 40),
        shapes.hypocycloid(3.0, 1.0, 41),
    ],
    ids=["circle", "ellipse", "astroid", "deltoid"],
)
def test_templates_are_ccw_centred_simple(xhat):
    assert xhat.shape[1] == 2 and xhat.dtype == float
    assert geometry.area(xhat) > 0
    assert geometry.is_simple(xhat)
    np.testing.assert_allclose(xhat.mean(axis=0), 0.0, atol=1e-14)


def test_templates_sample_parameter_angles():
    n = 40
    t = 2 * np.pi * np.arange(n) / n
    np.testing.assert_allclose(shapes.parameter_angles(n), t)
    e = shapes.ellipse(A_E, B_E, n)
    np.testing.assert_allclose(e[:, 0] / A_E, np.cos(t), atol=1e-15)
    np.testing.assert_allclose(e[:, 1] / B_E, np.sin(t), atol=1e-15)
    c = shapes.circle(5.0, n)
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 5.0, rtol=1e-15)


def test_astroid_cusps_and_extent():
    n = 40  # divisible by 4: nodes 0, 10, 20, 30 sit on the cusps
    h = shapes.hypocycloid(A_H, B_H, n)
    r = np.linalg.norm(h, axis=1)
    cusps = h[:: n // 4]
    np.testing.assert_allclose(cusps, A_H * np.array([[1, 0], [0, 1], [-1, 0], [0, -1]]), atol=1e-13)
    assert r.max() <= A_H * (1 + 1e-14)
    # between cusps the astroid comes closest to the centre: a - 2b at t = pi/4
    mid = h[n // 8]
    assert np.linalg.norm(mid) == pytest.approx(A_H - 2 * B_H, rel=1e-13)


@pytest.mark.parametrize("a, b", [(4.0, 2.0), (5.0, 2.0), (1.0, 1.0), (1.0, 2.0)])
def test_hypocycloid_rejects_non_closing_or_degenerate_ratios(a, b):
    with pytest.raises(ValueError, match="a/b"):
        shapes.hypocycloid(a, b, 40)


def test_blend_is_nodewise_linear():
    e = shapes.ellipse(A_E, B_E, 40)
    h = shapes.hypocycloid(A_H, B_H, 40)
    np.testing.assert_array_equal(shapes.blend(e, h, 0.0), e)
    np.testing.assert_array_equal(shapes.blend(e, h, 1.0), h)
    w = 0.3
    np.testing.assert_allclose(shapes.blend(e, h, w), 0.7 * e + 0.3 * h, rtol=0, atol=1e-15)
    # node-wise blend is linear in w, so its area is a quadratic in w with the end values
    ws = np.linspace(0, 1, 11)
    areas = np.array([geometry.area(shapes.blend(e, h, w)) for w in ws])
    coeff = np.polyfit(ws, areas, 2)
    np.testing.assert_allclose(np.polyval(coeff, ws), areas, rtol=1e-12)
    assert areas[0] == pytest.approx(geometry.area(e)) and areas[-1] == pytest.approx(geometry.area(h))
    assert all(geometry.is_simple(shapes.blend(e, h, w)) for w in ws)


@pytest.mark.parametrize("w", [-0.1, 1.5, float("nan")])
def test_blend_rejects_weight_outside_unit_interval(w):
    e = shapes.ellipse(A_E, B_E, 10)
    with pytest.raises(ValueError, match="w"):
        shapes.blend(e, e, w)


def test_blend_rejects_mismatched_templates():
    with pytest.raises(ValueError, match="equal shape"):
        shapes.blend(shapes.circle(1, 10), shapes.circle(1, 12), 0.5)


def test_template_dispatch():
    np.testing.assert_array_equal(shapes.template("circle", 12, R=5), shapes.circle(5, 12))
    np.testing.assert_array_equal(shapes.template("ellipse", 12, a=3, b=2), shapes.ellipse(3, 2, 12))
    np.testing.assert_array_equal(
        shapes.template("hypocycloid", 12, a=A_H, b=B_H), shapes.hypocycloid(A_H, B_H, 12)
    )
    assert set(shapes.KINDS) == {"circle", "ellipse", "hypocycloid"}


@pytest.mark.parametrize(
    "kind, params, match",
    [
        ("square", dict(a=1), "unknown template kind"),
        ("circle", dict(), "missing R"),
        ("circle", dict(R=1, a=2), "unexpected a"),
        ("ellipse", dict(a=1), "missing b"),
    ],
)
def test_template_errors(kind, params, match):
    with pytest.raises(ValueError, match=match):
        shapes.template(kind, 10, **params)


@pytest.mark.parametrize("n", [2, 0, 3.5, True])
def test_bad_node_counts(n):
    with pytest.raises(ValueError, match="n must be an integer"):
        shapes.circle(1.0, n)


@pytest.mark.parametrize("R", [0.0, -1.0, float("inf")])
def test_bad_lengths(R):
    with pytest.raises(ValueError, match="positive"):
        shapes.circle(R, 10)
