"""Wall quantities with honest units (issue 14 item 5).

``hertz_load`` = (pi/4) d_max E* is a force per unit length (kg/min^2 = 0.27778 kPa um);
``wall_stress`` = total wall force / (contact length x channel depth) is a stress (kPa).
"""
from pathlib import Path

import pytest

from cellshape import scenario
from cellshape.runner import run, wall_stress_kpa

SNB10 = Path(__file__).parent.parent / "scenarios" / "microtube_snb10.yaml"


def test_wall_stress_units_from_si():
    # 3.6 kg um/min^2 over 2 um x 1.5 um: 1.2 kg/(um min^2) = 1.2 kg / (1e-6 m * 3600 s^2)
    pa = 1.2 / (1e-6 * 3600.0)
    assert wall_stress_kpa(3.6, 2.0, 1.5) == pytest.approx(pa / 1000.0, rel=1e-12)
    assert wall_stress_kpa(3.6, 2.0, 3.0) == pytest.approx(0.5 * wall_stress_kpa(3.6, 2.0, 1.5))
    assert wall_stress_kpa(0.0, 0.0, 1.0) == 0.0          # no contact, no stress


def test_channel_run_writes_both_quantities_with_the_depth():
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
        assert r[i_s] == pytest.approx(r[i_f] / r[i_l] * 1.0 / (1e-6 * 3600.0) / 1000.0, rel=1e-12)
    # the depth only scales the stress: same dynamics, same hertz load
    same = list(zip(r1.rows, r4.rows))
    assert len(r1.rows) == len(r4.rows)
    assert all(a[i_h] == b[i_h] for a, b in same)
    assert all(b[i_s] == pytest.approx(a[i_s] / 4.0, rel=1e-12, abs=0) for a, b in same)
    assert s1["hertz_load_max_kpa_um"] == max(r[i_h] for r in r1.rows)
    assert s1["wall_stress_max_kpa"] == max(r[i_s] for r in r1.rows)
    assert s1["channel_depth_um"] == 1.0 and s4["channel_depth_um"] == 4.0
    assert "pressure_max_kpa" not in s1
