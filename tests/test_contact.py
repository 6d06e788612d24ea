"""cellshape.contact: the bounding-box pre-selection of nodes changes no result (issue 7)."""
import numpy as np

from cellshape import contact
from cellshape.tolerances import CELL_CONTACT_TOL


def circle(centre, R, n=40, phase=0.0):
    th = phase + 2 * np.pi * np.arange(n) / n
    return np.asarray(centre, float) + R * np.column_stack([np.cos(th), np.sin(th)])


def brute_contact_nodes(a, b, tol=CELL_CONTACT_TOL):
    _, dist = contact.nearest_on_polygon(a, b)
    return (dist <= tol) | contact.inside(a, b)


def test_box_preselection_equals_all_nodes():
    rng = np.random.default_rng(2)
    checked = touched = 0
    for _ in range(200):
        b = circle((0.0, 0.0), 5.0, phase=rng.uniform(0, 1))
        a = circle(rng.uniform(-10.5, 10.5, 2), rng.uniform(3.0, 6.0), phase=rng.uniform(0, 1))
        # put a few of a's nodes exactly on b's boundary (as contact leaves them)
        k = rng.integers(0, 40, 3)
        a[k], _ = contact.nearest_on_polygon(a[k], b)
        dx = rng.normal(0.0, 0.5, a.shape)
        np.testing.assert_array_equal(contact.contact_nodes(a, b), brute_contact_nodes(a, b))
        checked += 1
        touched += brute_contact_nodes(a, b).any()
    assert checked == 200 and touched > 50
