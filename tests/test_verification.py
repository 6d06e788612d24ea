"""Mesh convergence of the substrate solver (thesis section 7.3.1; cellshape.studies.verification).

The thesis reports an observed L2 rate of 1.8998 for the velocity of one large fixed
cell pulling with point forces.  What P1 elements can deliver depends on the norm:

* smooth (Gaussian-smoothed) forces: order 2;
* Dirac point forces, error away from the force points: order 2 (up to log h);
* Dirac point forces whose spacing is below the mesh size (a line of traction, the
  thesis's "large cell" regime): order ~2 against the finest mesh;
* Dirac point forces, global error: v ~ log r at each force point, and no P1 function
  approximates that better than ~h in L2, so the rate is ~1 -- the thesis's 1.9 is not
  reproducible there.
"""
import numpy as np
import pytest

from cellshape.studies.verification import circle_traction, fe_convergence


def test_circle_traction_is_eq_7_4():
    pts, frc = circle_traction(n_nodes=40, radius=0.3, centre=(0.5, 0.5), P=2.0)
    assert pts.shape == frc.shape == (40, 2)
    assert np.allclose(np.linalg.norm(pts - 0.5, axis=1), 0.3 * np.cos(np.pi / 40))
    dgamma = 2 * 0.3 * np.sin(np.pi / 40)
    assert np.allclose(np.linalg.norm(frc, axis=1), 2.0 * dgamma)
    inward = -(pts - 0.5) / np.linalg.norm(pts - 0.5, axis=1)[:, None]
    assert np.allclose(frc / (2.0 * dgamma), inward)  # pulling towards the centre
    assert np.allclose(frc.sum(axis=0), 0.0, atol=1e-14)


def test_second_order_with_smooth_forces():
    r = fe_convergence(forces="gaussian", width=0.03)
    assert r["observed_rate"] >= 1.8, r
    assert r["pairwise_rates"][-1] >= 1.8, r
    assert np.all(np.diff(r["errors"]) < 0)


def test_second_order_away_from_the_point_forces():
    r = fe_convergence(exclude_radius=0.1)
    assert r["rates_vs_finest"][-1] >= 1.8, r
    assert r["pairwise_rates"][-1] >= 1.6, r  # h^2 |log h| between 1/64 and 1/128 reads 1.78
    assert r["max_strain"] < 0.02  # the linear regime the rates refer to
    assert r["seconds"] < 30


def test_second_order_for_a_dense_line_of_point_forces():
    r = fe_convergence(n_nodes=400)
    assert r["observed_rate"] >= 1.8, r
    assert r["pairwise_rates"][-1] >= 1.6, r


def test_global_error_of_point_forces_is_limited_by_the_singularity():
    r = fe_convergence()
    errors = np.array(r["errors"])
    assert np.all(np.diff(errors) < 0)  # it converges...
    assert 0.4 < np.mean(r["rates"]) < 1.5, r  # ...at about first order, not two


def test_fe_convergence_input_checks():
    with pytest.raises(ValueError):
        fe_convergence(levels=2)
    with pytest.raises(ValueError):
        fe_convergence(forces="smooth")
