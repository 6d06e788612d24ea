"""The SNB10 microtube application end to end (thesis section 7.3.5, Table 7.4, Fig 7.13).

Runs ``scenarios/microtube_snb10.yaml`` through ``cellshape.runs.runner.run`` with every step
recorded (the scenario has ``output_every: 1``) for 20 seeds, and checks

* the wall rule and the polygon at every step of every run;
* that the cell transits (enters the LC, passes the SNB, reaches the far LC);
* the trends of Fig 7.13: CSI ~0.95 wholly in an LC, the CSI minimum, the speed minimum
  and the pressure maximum while the cell is in the SNB, LC speeds in 6-20 um/min, a
  pressure peak of 5-20 kPa (thesis ~12 kPa);
* that more wall friction (Eq 7.14) makes the transit longer, on paired seeds.

Nothing is shortened: every run is the default scenario (full substrate and signal, the
scenario's mesh), except that the friction comparison changes mu_f.  The runtime is
dominated by the 37 runs of ~240 steps (~20 s on the 2-core machine).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from cellshape.geometry import polygon as geometry
from cellshape.runs import runner
from cellshape.scenario import schema as scenario
from cellshape.observation.trends import sections, window_speed
from cellshape.simulation.loop import build_channel

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "microtube_snb10.yaml"
SEEDS = range(20)
FRICTION_SEEDS = range(8)
SPEED_WINDOW = 1.0      # min; the per-step speed is random-walk noise (~3.8 um/min)


@dataclass
class Transit:
    """One recorded run: per-step series of cell 0 and the node arrays."""

    seed: int
    summary: dict
    t: np.ndarray
    xy: np.ndarray
    csi: np.ndarray
    pressure: np.ndarray
    front: np.ndarray
    rear: np.ndarray
    nodes: list

    @classmethod
    def run(cls, s, seed):
        summary, rec = runner.run(s, None, seed=seed, gif=False, plots=False, progress=False)
        cols = rec.columns
        rows = [r for r in rec.rows if r[1] == 0]
        col = lambda k: np.array([r[cols.index(k)] for r in rows], float)  # noqa: E731
        return cls(seed, summary, col("t"), np.c_[col("x"), col("y")], col("csi"),
                   col("hertz_load"), col("front"), col("rear"), [n[0] for n in rec.nodes])

    @property
    def events(self):
        return self.summary["phase_events"]

    @property
    def transit_time(self):
        ev = self.events
        return None if ev["exit"] is None else ev["exit"] - ev["enter"]


@pytest.fixture(scope="module")
def default():
    s = scenario.load(SCENARIO)
    assert s.time.output_every == 1, "the checks below need every step recorded"
    return s


@pytest.fixture(scope="module")
def channel(default):
    return build_channel(default)


@pytest.fixture(scope="module")
def runs(default):
    return [Transit.run(default, seed) for seed in SEEDS]


def masks(run, ch):
    return sections(run.front, run.rear, x_start=ch.x_start, s0=ch.snb_start,
                    s1=ch.snb_end, x_end=ch.x_end)


# --------------------------------------------------------------------------- invariants
def test_no_node_in_a_wall_and_a_simple_polygon_at_every_step(runs, channel):
    ch = channel
    touched_snb_wall = 0
    for run in runs:
        assert run.summary["status"] == "completed", (run.seed, run.summary["reason"])
        assert len(run.nodes) == run.summary["steps"] + 1         # every step recorded
        for k, x in enumerate(run.nodes):
            # |y - y_axis| - w(x)/2 (-inf outside the channel: no walls there)
            excess = np.abs(x[:, 1] - ch.y_axis) - ch.half_width(x[:, 0])
            assert np.all(excess <= 1e-9), (run.seed, k, excess.max())
            assert geometry.is_simple(x), (run.seed, k)
            assert geometry.area(x) > 0, (run.seed, k)               # counter-clockwise
            in_snb = (x[:, 0] >= ch.snb_start) & (x[:, 0] <= ch.snb_end)
            touched_snb_wall += int(np.any(in_snb & (excess > -1e-6)))
    # the check is not vacuous: nodes sat on the SNB walls in many steps
    assert touched_snb_wall > 50 * len(runs)


def test_the_cell_transits_in_nearly_every_seed(runs, default, channel):
    done = 0
    for run in runs:
        ev = run.events
        passed = (ev["enter"] is not None and ev["s0"] is not None and ev["s1"] is not None
                  and ev["exit"] is not None)
        done += passed
        if passed:
            assert ev["enter"] < ev["s0"] < ev["s1"] < ev["exit"] <= default.time.t_end
            assert run.rear[-1] >= channel.snb_end                # wholly in the far LC
            assert run.front[-1] >= channel.x_end
    assert done >= 18, f"only {done}/20 seeds transited"


# --------------------------------------------------------------------------- Fig 7.13
def test_fig_7_13_trends(runs, channel):
    ch = channel
    transited = [run for run in runs if run.transit_time is not None]
    assert len(transited) >= 18
    for run in transited:
        m = masks(run, ch)
        in_channel = (run.front >= ch.x_start) & (run.front < ch.x_end)
        v = window_speed(run.t, run.xy, SPEED_WINDOW)
        ok = in_channel & np.isfinite(v)
        # CSI ~0.95 while wholly in an LC (thesis: "stays stable around 0.95")
        assert m["lc1"].sum() > 20 and m["lc2"].sum() > 20
        csi_lc = run.csi[m["lc"]].mean()
        assert 0.90 <= csi_lc <= 0.98, (run.seed, csi_lc)
        # the CSI minimum, the speed minimum and the pressure maximum: in the SNB
        i_csi = np.argmin(np.where(in_channel, run.csi, np.inf))
        i_v = np.argmin(np.where(ok, v, np.inf))
        i_p = np.argmax(np.where(in_channel, run.pressure, -np.inf))
        assert m["snb"][i_csi] and m["snb"][i_v] and m["snb"][i_p], (run.seed, i_csi, i_v, i_p)
        assert run.csi[i_csi] < csi_lc - 0.2          # a real dip, not noise
        # mean speeds while wholly in each LC: 6-20 um/min
        for key in ("lc1", "lc2"):
            i = np.flatnonzero(m[key])
            speed = (run.xy[i[-1], 0] - run.xy[i[0], 0]) / (run.t[i[-1]] - run.t[i[0]])
            assert 6.0 <= speed <= 20.0, (run.seed, key, speed)
        # the pressure peak: 5-20 kPa (thesis ~12 kPa), far above the LC level
        assert 5.0 <= run.pressure[i_p] <= 20.0, (run.seed, run.pressure[i_p])
        assert run.pressure[i_p] > 2.0 * run.pressure[m["lc"]].max()


# --------------------------------------------------------------------------- friction
def test_more_wall_friction_makes_the_transit_longer(runs, default):
    """Paired seeds: the same noise with mu_f = 0.03 (Table 7.1, the default), 0.06 (the
    top of the thesis's Monte Carlo range U(0.03, 0.06)) and 0.3.

    The effect within the thesis's range is small (about +0.1 min on ~14 min, i.e. one or
    two steps of 0.07 min; see cellshape/channel), so there it is tested on the mean
    of the paired differences; the tenfold contrast must lengthen every transit.
    """
    assert default.channel.mu_f == 0.03
    base = {r.seed: r.transit_time for r in runs}
    diffs = {}
    for mu_f in (0.06, 0.3):
        s = scenario.load(SCENARIO, [f"channel.mu_f={mu_f}"])
        d = []
        for seed in FRICTION_SEEDS:
            slow = Transit.run(s, seed)
            assert slow.transit_time is not None and base[seed] is not None
            d.append(slow.transit_time - base[seed])
        diffs[mu_f] = d = np.array(d)
        assert d.mean() > 3 * d.std(ddof=1) / np.sqrt(d.size), (mu_f, d)   # paired t > 3
    assert np.sum(diffs[0.06] > 0) >= 6, diffs[0.06]
    assert np.all(diffs[0.3] > 0), diffs[0.3]
    assert diffs[0.3].mean() > diffs[0.06].mean()


def test_fixed_velocity_mechanism_transits_at_about_v(channel):
    """`motility.mechanism: velocity` (Table 7.5's alternative to chemotaxis): the same
    device at V = 10 um/min.  All nodes share the drive V mu_m (CSI/CSI_0 + A/A_0)/2 e,
    so the LC speed is at most V mu_m, less the friction, plus the random walk's spread
    over the averaging time."""
    s = scenario.load(SCENARIO, ["motility.mechanism=velocity"])
    run = Transit.run(s, seed=0)
    assert run.transit_time is not None
    m = masks(run, channel)
    for key in ("lc1", "lc2"):
        i = np.flatnonzero(m[key])
        span = run.t[i[-1]] - run.t[i[0]]
        speed = (run.xy[i[-1], 0] - run.xy[i[0], 0]) / span
        noise = 3.0 * s.motility.sigma_rw / np.sqrt(span)
        assert 6.0 <= speed <= s.motility.V * s.motility.mu_m + noise, (key, speed)


def test_an_unread_signal_is_not_solved_and_the_run_is_the_same():
    """A fixed-velocity cell reads no grad c and none differentiates: with
    ``fields_read=False`` (a Monte Carlo sample) the signal is not built, and the records,
    the nodes and the summary are those of the run that solves it, to the bit.  A
    chemotactic cell reads the signal, so it is kept."""
    s = scenario.load(SCENARIO, ["motility.mechanism=velocity", "time.t_end=8"])
    full = runner.run(s, None, seed=4, gif=False, plots=False, progress=False)
    lean = runner.run(s, None, seed=4, gif=False, plots=False, progress=False,
                      fields_read=False)
    assert full[1].sim.signal is not None and lean[1].sim.signal is None
    assert repr(full[1].rows) == repr(lean[1].rows)       # repr: nan == nan
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(full[1].nodes, lean[1].nodes))
    drop = ("wall_time_s", "timings_s")
    assert {k: v for k, v in full[0].items() if k not in drop} == \
        {k: v for k, v in lean[0].items() if k not in drop}
    chemo = runner.run(scenario.load(SCENARIO, ["time.t_end=0.7"]), None, seed=4, gif=False,
                       plots=False, progress=False, fields_read=False)
    assert chemo[1].sim.signal is not None
