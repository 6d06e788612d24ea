"""Wall quantities with honest units (issue 14 item 5).

``hertz_load`` = (pi/4) d_max E* is a force per unit length (kg/min^2 = 0.27778 kPa um);
``wall_force`` is the total repelling force per unit depth (kg/min^2) and ``wall_stress`` =
wall_force / contact length is a stress (kPa) that does not depend on the channel depth;
the depth only turns the force per depth into a force (``wall_force_max_nN``).
"""
from pathlib import Path

import pytest

from cellshape.scenario import schema as scenario
from cellshape.runs.recorder import wall_force_nn, wall_stress_kpa
from cellshape.runs.runner import run

SNB10 = Path(__file__).parent.parent / "scenarios" / "microtube_snb10.yaml"


def test_wall_stress_and_force_units_from_si():
    # 3.6 kg/min^2 per unit depth over 2 um: 1.8 kg/(um min^2) = 1.8 kg / (1e-6 m * 3600 s^2)
    pa = 1.8 / (1e-6 * 3600.0)
    assert wall_stress_kpa(3.6, 2.0) == pytest.approx(pa / 1000.0, rel=1e-12)
    assert wall_stress_kpa(0.0, 0.0) == 0.0          # no contact, no stress
    # 3.6 kg/min^2 x 5 um = 18 kg um/min^2 = 18e-6 kg m / 3600 s^2 = 5e-9 N
    assert wall_force_nn(3.6, 5.0) == pytest.approx(5.0, rel=1e-12)


def test_channel_run_writes_the_quantities_and_the_depth_scales_only_the_force():
    base = scenario.load(SNB10, ["time.t_end=9"])
    deep = scenario.load(SNB10, ["time.t_end=9", "channel.depth=4"])
    (s1, r1), (s4, r4) = (run(s, None, seed=2, gif=False, plots=False, progress=False)
                          for s in (base, deep))
    cols = r1.columns
    for name in ("hertz_load", "contact_length", "wall_force", "wall_stress"):
        assert name in cols
    assert "pressure" not in cols
    i_h, i_l, i_f, i_s = (cols.index(c) for c in ("hertz_load", "contact_length", "wall_force",
                                                   "wall_stress"))
    touching = [r for r in r1.rows if r[i_l] > 0]
    assert touching, "the cell must touch the walls by t = 9 min"
    for r in touching:
        assert r[i_s] == pytest.approx(r[i_f] / r[i_l] / (1e-6 * 3600.0) / 1000.0, rel=1e-12)
    # the depth changes neither the dynamics nor the stress; it scales the force in nN
    assert repr(r1.rows) == repr(r4.rows)          # (repr: the first speed is NaN)
    assert s1["hertz_load_max_kpa_um"] == max(r[i_h] for r in r1.rows)
    assert s1["wall_stress_max_kpa"] == max(r[i_s] for r in r1.rows) == s4["wall_stress_max_kpa"]
    assert s1["channel_depth_um"] == 1.0 and s4["channel_depth_um"] == 4.0
    assert s4["wall_force_max_nN"] == pytest.approx(4.0 * s1["wall_force_max_nN"], rel=1e-12)
    assert s1["wall_force_max_nN"] == pytest.approx(
        max(r[i_f] for r in r1.rows) * 1e-6 / 3600.0 * 1e9, rel=1e-12)
    assert "pressure_max_kpa" not in s1
