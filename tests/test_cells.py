"""Cell state and the node step of Eq 7.12 (cellshape.cells.cell).

The analytic facts checked here:

- rigid drift: an equilibrium cell under a fixed velocity moves at V mu_m, unchanged in
  shape and orientation (its shape factor stays 1);
- relaxation: without other terms the deviation from the rotated template is multiplied
  by exactly (1 - E_c dt) each explicit Euler step -- the Euler image of exp(-E_c t),
  first order in dt -- monotone for E_c dt < 1, oscillating for 1 < E_c dt < 2;
- diffusion: the centre is the node mean and the springs sum to zero over the nodes, so
  the centre moves by mean(a) dt + sigma mean(dW) exactly; its mean-squared displacement
  is 2 sigma^2 t (per-cell increments) or 2 sigma^2 t / N (per-node increments).
"""
import math

import numpy as np
import pytest
from scipy import stats

from cellshape.cells import cell as cells, spring
from cellshape.geometry import polygon as geometry, shapes

ELLIPSE = shapes.ellipse(6.25, 4.0, 40)
ASTROID = shapes.hypocycloid(20 / math.sqrt(6), 5 / math.sqrt(6), 40)
CIRCLE = shapes.circle(5.0, 40)


def _cell(xhat=ELLIPSE, centre=(3.0, -2.0), angle=2.5, **kw):
    return cells.Cell.from_template(centre, xhat, angle=angle, **kw)


def _deformed(xhat, angle, seed, scale=0.8, E_c=5.0):
    c = _cell(xhat, angle=angle, E_c=E_c)
    c.nodes = c.nodes + np.random.default_rng(seed).normal(scale=scale, size=c.nodes.shape)
    return c


# ------------------------------------------------------------------ cell state


def test_from_template_places_rotated_template():
    c = _cell(ASTROID, centre=(10.0, 20.0), angle=-4.0, E_c=2.0, nu_c=0.4, phenotype="myo", mu_m=0.7)
    np.testing.assert_allclose(c.centre, [10.0, 20.0], atol=1e-13)
    assert abs(geometry.wrap_angle(c.orientation + 4.0)) < 1e-12
    np.testing.assert_allclose(c.nodes - c.centre, geometry.rotate(c.xhat, -4.0), atol=1e-13)
    assert c.area_0 == pytest.approx(geometry.area(ASTROID), rel=1e-14)
    assert c.csi_0 == pytest.approx(geometry.csi(ASTROID), rel=1e-14)
    assert c.area == pytest.approx(c.area_0, rel=1e-13) and c.shape_factor == pytest.approx(1.0, rel=1e-13)
    assert (c.E_c, c.nu_c, c.phenotype, c.mu_m, c.n_nodes) == (2.0, 0.4, "myo", 0.7, 40)
    assert "myo" in repr(c) and "N=40" in repr(c)


def test_template_is_centred_read_only_and_caches_follow_it():
    c = _cell(CIRCLE)
    off = ELLIPSE + np.array([1.0, 2.0])  # an off-centre template is stored centred
    c.set_template(off)
    np.testing.assert_allclose(c.xhat, ELLIPSE, atol=1e-14)
    assert c.area_0 == pytest.approx(geometry.area(ELLIPSE)) and c.csi_0 == pytest.approx(geometry.csi(ELLIPSE))
    c.xhat = ASTROID  # assignment refreshes the caches too
    assert c.area_0 == pytest.approx(geometry.area(ASTROID)) and c.csi_0 == pytest.approx(geometry.csi(ASTROID))
    with pytest.raises(ValueError):
        c.xhat[0, 0] = 1.0
    with pytest.raises(AttributeError, match="derived"):
        c.area_0 = 1.0


@pytest.mark.parametrize(
    "xhat, match",
    [(CIRCLE[::-1], "counter-clockwise"), (shapes.circle(5.0, 30), "30 nodes"), (np.zeros((2, 2)), "shape")],
)
def test_bad_templates(xhat, match):
    c = _cell(CIRCLE)
    with pytest.raises(ValueError, match=match):
        c.set_template(xhat)


def test_copy_is_independent():
    c = _cell()
    d = c.copy()
    spring.apply(d, np.ones_like(d.nodes))
    np.testing.assert_allclose(d.centre - c.centre, [1.0, 1.0])
    assert d.area_0 == c.area_0


# ------------------------------------------------------------------ active rates


def test_mobility_and_shape_factor():
    assert cells.mobility(10.0, 0.8, 0.9, 70.0, 0.9, 70.0) == pytest.approx(8.0)
    # a compressed, less round cell is less mobile: beta_0 mu_m (0.5 + 0.8)/2
    assert cells.mobility(10.0, 1.0, 0.45, 56.0, 0.9, 70.0) == pytest.approx(6.5)
    c = _cell(CIRCLE)
    c.nodes = c.centre + 0.8 * (c.nodes - c.centre)  # shrunk: CSI kept, A/A_0 = 0.64
    assert c.shape_factor == pytest.approx((1 + 0.64) / 2, rel=1e-12)


def test_active_chemotaxis():
    g = np.array([[3.0, 4.0], [0.0, 0.0], [1e-6, 0.0]])
    a = cells.active_chemotaxis(g, beta=2.0, gamma=1e-6)
    np.testing.assert_allclose(a[0], 2.0 * np.array([0.6, 0.8]) * 5 / (5 + 1e-6))
    np.testing.assert_array_equal(a[1], [0.0, 0.0])  # finite where grad c = 0
    np.testing.assert_allclose(a[2], [1.0, 0.0])  # |grad c| = gamma: half speed
    assert np.all(np.linalg.norm(a, axis=1) < 2.0)
    with pytest.raises(ValueError, match="gamma"):
        cells.active_chemotaxis(g, 1.0, 0.0)


def test_active_velocity_normalises_direction():
    np.testing.assert_allclose(cells.active_velocity(10.0, 0.5, 0.9, (3.0, 4.0)), [2.7, 3.6])
    with pytest.raises(ValueError, match="direction"):
        cells.active_velocity(10.0, 1.0, 1.0, (0.0, 0.0))


def test_uniform_gradient_chemotaxis_equals_fixed_velocity():
    """In a uniform gradient chemotaxis is the fixed-velocity mode with V = beta_0 |g|/(|g|+gamma)."""
    g = np.array([0.3, -0.4])
    gamma, beta_0, dt = 1e-2, 10.0, 0.05
    chem = cells.Chemotaxis(beta_0=beta_0, gamma=gamma)
    fixed = cells.FixedVelocity(V=beta_0 * 0.5 / (0.5 + gamma), direction=tuple(g))
    a, b = _deformed(ASTROID, 1.0, seed=3, scale=0.5), _deformed(ASTROID, 1.0, seed=3, scale=0.5)
    a.mu_m = b.mu_m = 0.7
    ra, rb = np.random.default_rng(5), np.random.default_rng(5)
    for _ in range(50):
        grad = lambda pts: np.broadcast_to(g, pts.shape)  # noqa: E731  a callable field
        spring.apply(a, spring.node_step(a, dt, cells.active_rate(a, chem, grad), None, 1.0, ra))
        spring.apply(b, spring.node_step(b, dt, cells.active_rate(b, fixed), None, 1.0, rb))
    np.testing.assert_allclose(a.nodes, b.nodes, rtol=0, atol=1e-12)


def test_chemotaxis_needs_gradient_and_none_mechanism_is_zero():
    c = _cell()
    with pytest.raises(ValueError, match="grad_c"):
        cells.active_rate(c, cells.Chemotaxis(beta_0=10.0))
    np.testing.assert_array_equal(cells.active_rate(c, None), np.zeros((40, 2)))


def test_chemotaxis_forms_a_nose_towards_a_source():
    """Per-node evaluation: nodes facing a point source feel it most and lead the cell."""
    src = np.array([20.0, 0.0])
    c = _cell(CIRCLE, centre=(0.0, 0.0), angle=0.0)

    def grad(pts):  # c = exp(-|x - src| / 5): gradient towards the source, larger nearby
        r = src - pts
        d = np.linalg.norm(r, axis=1, keepdims=True)
        return np.exp(-d / 5) * r / d / 5

    mech = cells.Chemotaxis(beta_0=10.0, gamma=1e-3)
    for _ in range(20):
        spring.apply(c, spring.node_step(c, 0.05, cells.active_rate(c, mech, grad), None, 0.0, None))
    front, rear = c.nodes[:, 0].max() - c.centre[0], c.centre[0] - c.nodes[:, 0].min()
    assert c.centre[0] > 1.0 and front > rear + 0.05
    assert c.csi < c.csi_0


# ------------------------------------------------------------------ deterministic dynamics


@pytest.mark.parametrize("xhat", [ELLIPSE, ASTROID], ids=["ellipse", "astroid"])
@pytest.mark.parametrize("angle", [0.0, 2.5, -4.0])
def test_fixed_velocity_moves_equilibrium_cell_rigidly(xhat, angle):
    V, mu_m, dt, steps = 10.0, 0.8, 0.07, 500
    e = np.array([np.cos(0.4), np.sin(0.4)])
    c = _cell(xhat, angle=angle, mu_m=mu_m)
    x0, offsets0 = c.centre, c.nodes - c.centre
    mech = cells.FixedVelocity(V=V, direction=tuple(3 * e))
    for _ in range(steps):
        spring.apply(c, spring.node_step(c, dt, cells.active_rate(c, mech), None, 0.0, None))
    expected = V * mu_m * dt * steps * e  # 280 um along e
    np.testing.assert_allclose(c.centre - x0, expected, rtol=1e-12)
    np.testing.assert_allclose(c.nodes - c.centre, offsets0, rtol=0, atol=1e-12)
    assert abs(geometry.wrap_angle(c.orientation - angle)) < 1e-12  # no snap back to 0
    assert c.shape_factor == pytest.approx(1.0, abs=1e-12)


def test_rotated_cell_at_rest_stays_put():
    c = _cell(ASTROID, angle=3.9)
    dx = spring.node_step(c, 0.1, None, None, 0.0, None)
    np.testing.assert_allclose(dx, 0.0, atol=1e-13)


@pytest.mark.parametrize("xhat", [ELLIPSE, ASTROID], ids=["ellipse", "astroid"])
@pytest.mark.parametrize("k_dt", [0.1, 0.5, 1.0, 1.5, 1.9, 2.5])
def test_relaxation_factor_is_one_minus_Ec_dt_per_step(xhat, k_dt):
    """d^n = (1 - E_c dt)^n d^0 exactly: decay (k dt < 1), one-step snap (= 1),
    oscillating decay (1 < k dt < 2), oscillating growth (> 2, unstable)."""
    E_c = 5.0
    dt = k_dt / E_c
    c = _deformed(xhat, angle=2.0, seed=1, scale=0.3, E_c=E_c)
    xc, phi = c.centre, c.orientation
    target = xc + geometry.rotate(c.xhat, phi)
    d0 = c.nodes - target
    steps = 6 if k_dt > 2 else 30
    for n in range(1, steps + 1):
        spring.apply(c, spring.node_step(c, dt, None, None, 0.0, None))
        expected = (1 - k_dt) ** n * d0
        np.testing.assert_allclose(c.nodes - target, expected, rtol=0, atol=1e-12 * max(1, abs(1 - k_dt) ** n))
    np.testing.assert_allclose(c.centre, xc, atol=1e-12)
    if k_dt < 2:  # relaxes to the *rotated* template
        assert abs(geometry.wrap_angle(c.orientation - phi)) < 1e-12


def test_explicit_relaxation_converges_to_exp_at_first_order():
    """(1 - E_c dt)^(t/dt) -> exp(-E_c t) with error ~ E_c^2 t dt exp(-E_c t) / 2: rate 1."""
    E_c, t_end = 5.0, 1.0
    errors = []
    for k in range(5):
        dt = 0.02 / 2**k
        c = _deformed(ELLIPSE, angle=-1.0, seed=2, scale=0.3, E_c=E_c)
        target = c.centre + geometry.rotate(c.xhat, c.orientation)
        d0 = np.linalg.norm(c.nodes - target)
        for _ in range(round(t_end / dt)):
            spring.apply(c, spring.node_step(c, dt, None, None, 0.0, None))
        ratio = np.linalg.norm(c.nodes - target) / d0
        errors.append(abs(ratio - math.exp(-E_c * t_end)))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(rates - 1.0) < 0.05), rates
    leading = 0.5 * E_c**2 * t_end * (0.02 / 16) * math.exp(-E_c * t_end)
    assert errors[-1] == pytest.approx(leading, rel=0.02)


def test_uniform_substrate_velocity_translates_cell():
    c = _cell(ASTROID, angle=1.2)
    off0 = c.nodes - c.centre
    v = np.array([0.5, -0.25])
    for _ in range(100):
        spring.apply(c, spring.node_step(c, 0.1, None, np.tile(v, (40, 1)), 0.0, None))
    np.testing.assert_allclose(c.centre, np.array([3.0, -2.0]) + 10 * v, atol=1e-12)
    np.testing.assert_allclose(c.nodes - c.centre, off0, atol=1e-12)


def test_rotating_substrate_turns_cell_without_snap_back():
    """v = omega J (x - x0), a rigid rotation of the tissue, turns the cell with it.

    The offsets from the centre stay a scaled rotated template, s B(theta) xhat: one
    explicit step maps them by s (I + omega dt J) + E_c dt (1 - s) I = alpha I + beta J,
    again a scaled rotation, so theta advances by atan2(beta, alpha) exactly (the Euler
    step of the field slightly inflates, the springs deflate).  The orientation fit
    follows theta; the template does not pull the cell back to its initial angle.
    """
    omega, dt, steps, E_c = 0.3, 0.1, 40, 5.0
    x0 = np.array([1.0, 1.0])
    J = np.array([[0.0, -1.0], [1.0, 0.0]])
    c = _cell(ELLIPSE, centre=(4.0, 1.0), angle=0.5, E_c=E_c)
    theta, scale = 0.5, 1.0
    for _ in range(steps):
        field = lambda p: omega * (p - x0) @ J.T  # noqa: E731
        spring.apply(c, spring.node_step(c, dt, None, field, 0.0, None))
        alpha, beta = scale + E_c * dt * (1 - scale), scale * omega * dt
        theta, scale = theta + math.atan2(beta, alpha), math.hypot(alpha, beta)
        np.testing.assert_allclose(c.nodes - c.centre, scale * geometry.rotate(c.xhat, theta), atol=1e-12)
    assert abs(geometry.wrap_angle(c.orientation - theta)) < 1e-12
    assert abs(theta - 0.5 - omega * dt * steps) < 0.01 * omega * dt * steps  # turned with the tissue
    assert c.csi == pytest.approx(c.csi_0, rel=1e-12)


# ------------------------------------------------------------------ random walk


def test_springs_never_move_the_centre():
    for seed in range(20):
        c = _deformed(ASTROID, angle=seed * 0.7 - 5, seed=seed, scale=1.5)
        s = spring.spring_rate(c)
        assert np.max(np.abs(s)) > 1.0  # strongly deformed
        np.testing.assert_allclose(s.mean(axis=0), 0.0, atol=1e-13)


def _centre_walk(noise, mechanism, sigma, dt, steps, n_seeds, seed=1234):
    """Centre displacement minus the accumulated mean active displacement, per seed."""
    out = np.empty((n_seeds, 2))
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(n_seeds)):
        rng = np.random.default_rng(ss)
        c = _cell(ASTROID, angle=0.3 * i)
        x0, drift = c.centre, np.zeros(2)
        for _ in range(steps):
            a = cells.active_rate(c, mechanism)
            drift += a.mean(axis=0) * dt
            spring.apply(c, spring.node_step(c, dt, a, None, sigma, rng, noise=noise))
        out[i] = c.centre - x0 - drift
    return out


@pytest.mark.parametrize("noise", ["per_cell", "per_node"])
@pytest.mark.parametrize("mechanism", [None, cells.FixedVelocity(V=10.0, direction=(1.0, 0.0))], ids=["springs", "springs+active"])
def test_centre_mean_squared_displacement(noise, mechanism):
    """MSD = 2 sigma^2 t (per cell) or 2 sigma^2 t / N (per node), chi-square test.

    The springs sum to zero over the nodes, so the noise part of the centre displacement
    is sigma * sum_k mean_j dW_j^k exactly: Gaussian with per-component variance
    sigma^2 t (shared increments) or sigma^2 t / N (N independent ones).  Hence
    sum over seeds of |D|^2 / (variance) ~ chi^2 with 2 n_seeds degrees of freedom.
    """
    sigma, dt, steps, n_seeds, n = 1.3, 0.1, 10, 800, ASTROID.shape[0]
    t = steps * dt
    d = _centre_walk(noise, mechanism, sigma, dt, steps, n_seeds)
    var = sigma**2 * t / (n if noise == "per_node" else 1)
    msd = np.mean(np.sum(d**2, axis=1))
    q = np.sum(d**2) / var
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], 2 * n_seeds)
    assert lo < q < hi, (msd, 2 * var)
    # equivalently: |msd - 2 var| < 4 standard errors (var(|D|^2) = 4 var^2 for 2-D Gaussians)
    assert abs(msd - 2 * var) < 4 * 2 * var / math.sqrt(n_seeds)


def test_centre_increment_identity_and_per_cell_drift():
    """Exact bookkeeping: x_c^n - x_c^0 = sum mean(a) dt + sigma sum mean(dW) (springs: 0)."""
    sigma, dt, steps = 1.0, 0.1, 30
    mech = cells.FixedVelocity(V=10.0, direction=(0.0, 1.0))
    for noise in ("per_cell", "per_node"):
        rng, replay = np.random.default_rng(99), np.random.default_rng(99)
        c = _deformed(ELLIPSE, angle=0.8, seed=4)
        x0, drift, walk = c.centre, np.zeros(2), np.zeros(2)
        for _ in range(steps):
            a = cells.active_rate(c, mech)
            drift += a.mean(axis=0) * dt
            walk += sigma * spring.wiener_increment(replay, dt, c.n_nodes, noise).mean(axis=0)
            spring.apply(c, spring.node_step(c, dt, a, None, sigma, rng, noise=noise))
        np.testing.assert_allclose(c.centre - x0, drift + walk, atol=1e-12)
    # per-cell noise translates rigidly: an equilibrium cell keeps factor 1, drift V mu_m t
    c, rng = _cell(ASTROID), np.random.default_rng(3)
    for _ in range(steps):
        drift_rate = cells.active_rate(c, mech)
        np.testing.assert_allclose(drift_rate, np.tile([0.0, 10.0], (40, 1)), atol=1e-11)
        spring.apply(c, spring.node_step(c, dt, drift_rate, None, sigma, rng))
    np.testing.assert_allclose(c.nodes - c.centre, geometry.rotate(c.xhat, 2.5), atol=1e-11)


def test_noise_modes_and_reproducibility():
    c = _cell()
    d1 = spring.node_step(c, 0.1, None, None, 1.0, np.random.default_rng(8))
    d2 = spring.node_step(c, 0.1, None, None, 1.0, np.random.default_rng(8))
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_allclose(d1, np.tile(d1[0], (40, 1)), atol=1e-14)  # per_cell: one shared increment
    dn = spring.node_step(c, 0.1, None, None, 1.0, np.random.default_rng(8), noise="per_node")
    assert len(np.unique(dn[:, 0])) == 40
    np.testing.assert_allclose(dn[0], d1[0])  # same stream: the first draw is the same
    # one block is drawn per call whatever sigma_rw is: the stream position depends only
    # on the number of steps
    r0, r1 = np.random.default_rng(1), np.random.default_rng(1)
    spring.node_step(c, 0.1, None, None, 0.0, r0)
    spring.node_step(c, 0.1, None, None, 2.0, r1)
    assert r0.random() == r1.random()


def test_node_step_argument_errors():
    c = _cell()
    with pytest.raises(ValueError, match="rng"):
        spring.node_step(c, 0.1, None, None, 1.0, None)
    with pytest.raises(ValueError, match="noise"):
        spring.node_step(c, 0.1, None, None, 1.0, np.random.default_rng(), noise="per_edge")
    with pytest.raises(ValueError, match="dt"):
        spring.node_step(c, 0.0, None, None, 0.0, None)
    with pytest.raises(ValueError, match="substrate_velocity"):
        spring.node_step(c, 0.1, None, np.zeros((39, 2)), 0.0, None)
    with pytest.raises(ValueError, match="dx"):
        spring.apply(c, np.zeros((39, 2)))


# ------------------------------------------------------------------ template in the tissue


def test_carry_template_isotropic_contraction_scales_area():
    c = _cell(ASTROID, angle=1.0)
    a0, csi0 = c.area_0, c.csi_0
    L = -0.05 * np.eye(2)  # uniform contraction rate 0.05 /min
    dt, steps = 0.1, 50
    for _ in range(steps):
        cells.carry_template(c, L, dt)
    assert c.area_0 == pytest.approx(a0 * (1 - 0.05 * dt) ** (2 * steps), rel=1e-12)
    assert c.csi_0 == pytest.approx(csi0, rel=1e-12)
    # the cell then relaxes onto its smaller equilibrium: recovered shape, not area
    for _ in range(100):
        spring.apply(c, spring.node_step(c, 0.1, None, None, 0.0, None))
    assert c.area == pytest.approx(c.area_0, rel=1e-9) and c.area < 0.8 * a0
    assert c.csi == pytest.approx(csi0, rel=1e-9)


@pytest.mark.parametrize("angle", [0.0, 0.9, -2.4])
def test_carry_template_stretches_lab_axes_of_a_rotated_cell(angle):
    """The equilibrium offsets B(phi) xhat are carried by (I + dt sym(L)) in the lab frame."""
    c = _cell(ELLIPSE, angle=angle)
    L = np.array([[0.2, 0.3], [-0.1, -0.05]])  # stretch plus a rotation part
    S = 0.5 * (L + L.T)
    dt = 0.1
    before = geometry.rotate(c.xhat, angle)
    det = np.linalg.det(np.eye(2) + dt * S)
    a0 = c.area_0
    new = cells.carry_template(c, L, dt)
    np.testing.assert_allclose(geometry.rotate(new, angle), before @ (np.eye(2) + dt * S).T, atol=1e-13)
    assert c.area_0 == pytest.approx(det * a0, rel=1e-13)


def test_stretch_matrices_compose():
    """Accumulated stretch M2 M1 applied to a base template equals two carried steps."""
    c = _cell(ASTROID, angle=0.4)
    base = c.xhat.copy()
    L1, L2 = np.array([[0.1, 0.2], [0.0, -0.3]]), np.array([[-0.2, 0.0], [0.1, 0.05]])
    m1 = cells.stretch_matrix(c, L1, 0.1)
    cells.carry_template(c, L1, 0.1)
    m2 = cells.stretch_matrix(c, L2, 0.1)
    cells.carry_template(c, L2, 0.1)
    np.testing.assert_allclose(c.xhat, base @ (m2 @ m1).T, atol=1e-13)
    np.testing.assert_allclose(m1, m1.T, atol=1e-15)


def test_carry_template_ignores_rotation_part():
    c = _cell(ASTROID)
    before = c.xhat.copy()
    cells.carry_template(c, np.array([[0.0, -0.7], [0.7, 0.0]]), 0.1)
    np.testing.assert_allclose(c.xhat, before, atol=1e-15)
    with pytest.raises(ValueError, match="2x2"):
        cells.carry_template(c, np.zeros(2), 0.1)


def test_frame_is_centre_orientation_and_rotated_template():
    rng = np.random.default_rng(21)
    for n in (3, 7, 40, 129):
        xhat = shapes.template("ellipse", n, a=9.0, b=5.0) if n > 3 else np.array(
            [[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])
        for _ in range(20):
            c = cells.Cell.from_template(rng.uniform(-50, 50, 2), xhat, rng.uniform(-4, 4))
            c.nodes = c.nodes + 0.3 * rng.standard_normal(c.nodes.shape)
            centre, phi, rotated = cells.frame(c)
            want_phi = geometry.orientation(c.xhat, c.nodes)
            np.testing.assert_allclose(centre, geometry.centre(c.nodes), rtol=0, atol=1e-12)
            assert abs(phi - want_phi) < 1e-12
            np.testing.assert_allclose(rotated, geometry.rotate(c.xhat, want_phi), rtol=0, atol=1e-12)


def test_carry_stretch_is_stretch_matrix_composed_then_set_template():
    """The compiled carry of the Simulation equals M = stretch_matrix(...) applied to the
    accumulated stretch and set_template(base @ (M stretch)^T), for random gradients,
    orientations and stretches."""
    rng = np.random.default_rng(5)
    base = shapes.ellipse(12.0, 5.0, 40)
    for _ in range(50):
        L = rng.normal(scale=0.3, size=(2, 2))
        phi = rng.uniform(-7, 7)
        stretch = np.eye(2) + rng.normal(scale=0.05, size=(2, 2))
        dt = rng.uniform(0.01, 0.2)
        ref = cells.Cell.from_template((50.0, 50.0), base)
        new_cell = ref.copy()
        m = cells.stretch_matrix(ref, L, dt, phi=phi)
        ref.set_template(base @ (m @ stretch).T)
        new = cells.carry_stretch(new_cell, base, stretch, L, dt, phi)
        assert np.allclose(new, m @ stretch, rtol=0, atol=1e-14)
        assert np.allclose(new_cell.xhat, ref.xhat, rtol=0, atol=1e-12)
        assert abs(new_cell.area_0 - ref.area_0) < 1e-11 * ref.area_0
        assert abs(new_cell.csi_0 - ref.csi_0) < 1e-13
        assert not new_cell.xhat.flags.writeable
    cell = cells.Cell.from_template((50.0, 50.0), base)
    with pytest.raises(ValueError, match="positive area"):   # a stretch that inverts it
        cells.carry_stretch(cell, base, np.diag([1.0, -1.0]), np.zeros((2, 2)), 0.1, 0.0)
    with pytest.raises(ValueError, match="2x2"):
        cells.carry_stretch(cell, base, np.eye(2), np.zeros(3), 0.1, 0.0)
