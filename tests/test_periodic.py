"""The channel library (issue 18): width profiles of segments with tapers and repeats, the
source placed on the channel, phases per barrier, passage memory, per-barrier Monte Carlo.

What must hold:

* the SNB10 shorthand and the same channel written as ``channel.segments`` give the same
  run, bit for bit (timeseries.csv), and the same seeded Monte Carlo samples;
* in a tapered profile no node and no polygon area lies inside the walls in any frame
  (shapely oracle of tests/wallcheck.py, sloped wall solids);
* ``microtube_snb10.yaml --set channel.snb_length=30`` transits (the source follows the
  exit); a chemotactic source short of the exit is a one-line error naming the key;
* ``microtube_periodic.yaml`` goes through its four barriers, one summary entry each.
"""
from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from wallcheck import area_in_walls, node_depth, wall_solids

from cellshape.geometry import channel as cm
from cellshape.runs import runner
from cellshape.scenario import schema as scenario
from cellshape.geometry.channel import Channel
from cellshape.support.errors import ScenarioError
from cellshape.studies.montecarlo.execution import run_sample
from cellshape.studies.montecarlo.summary import _per_barrier
from cellshape.simulation.loop import build_channel

ROOT = Path(__file__).resolve().parent.parent
SNB10 = ROOT / "scenarios" / "microtube_snb10.yaml"
PERIODIC = ROOT / "scenarios" / "microtube_periodic.yaml"
AS_SEGMENTS = ("channel.segments=[{length: 40, width: 15}, {length: 10, width: 3.3}, "
               "{length: 40, width: 15}]")
TAPERED = ("channel.segments=[{length: 40, width: 15}, {length: 10, width: 15, width_end: 3.3}, "
           "{length: 10, width: 3.3}, {length: 10, width: 3.3, width_end: 15}, "
           "{length: 40, width: 15}]")


def run_csv(tmp_path, name, overrides=(), seed=None):
    s = scenario.load(SNB10, overrides)
    out = tmp_path / name
    summary, rec = runner.run(s, out, seed=seed, gif=False, plots=False, progress=False)
    return summary, rec, (out / "timeseries.csv").read_bytes()


# --------------------------------------------------------------------- the profile
def test_shorthand_and_segments_give_the_same_channel():
    short = build_channel(scenario.load(SNB10))
    seg = build_channel(scenario.load(SNB10, [AS_SEGMENTS]))
    default = Channel(x_start=155.0, y_axis=200.0)
    for ch in (short, seg):
        np.testing.assert_array_equal(ch.edges, default.edges)
        np.testing.assert_array_equal(ch._half_pad, default._half_pad)
        np.testing.assert_array_equal(ch._half_pad_end, default._half_pad_end)
        assert ch.barriers == ((195.0, 205.0),)


def test_taper_is_linear_and_closed_at_its_ends():
    ch = Channel(x_start=0.0, y_axis=0.0, sections=[(10, 15.0), (10, 15.0, 5.0), (10, 5.0)])
    assert ch.tapered and ch.profile == ((10.0, 15.0), (10.0, 15.0, 5.0), (10.0, 5.0))
    np.testing.assert_allclose(ch.width([10.0, 12.5, 15.0, 17.5, 20.0, 25.0]),
                               [15.0, 12.5, 10.0, 7.5, 5.0, 5.0], rtol=0, atol=1e-12)
    assert ch.half_width(20.0) == 2.5                    # the kink: both sides 5
    assert ch.barriers == ((10.0, 30.0),)                # the taper is part of the narrowing
    # a widening taper next to a step takes the smaller one-sided value at the step
    step = Channel(x_start=0.0, y_axis=0.0, sections=[(10, 4.0), (10, 8.0, 12.0), (5, 12.0)])
    assert step.width(10.0) == 4.0 and step.width(10.0 + 1e-9) == pytest.approx(8.0)


def test_every_narrowing_is_a_barrier_and_repeat_repeats_the_pattern():
    s = scenario.load(PERIODIC)
    ch = build_channel(s)
    assert len(s.channel.sections()) == 12 and s.channel.x_end == ch.x_end == 355.0
    assert ch.barriers == ((175.0, 185.0), (225.0, 235.0), (275.0, 285.0), (325.0, 335.0))
    two = Channel(x_start=0.0, y_axis=0.0, sections=[(10, 15), (5, 3.3), (10, 15), (5, 5.0),
                                                     (10, 15)])
    assert two.barriers == ((10.0, 15.0), (25.0, 30.0))


def test_segments_and_shorthand_keys_do_not_mix():
    with pytest.raises(ScenarioError, match=r"channel\.snb_length: expected either channel\.segments"):
        scenario.load(SNB10, [AS_SEGMENTS, "channel.snb_length=30"])
    with pytest.raises(ScenarioError, match=r"channel\.segments\[1\]\.width: expected a number > 0"):
        scenario.load(SNB10, ["channel.segments=[{length: 40, width: 15}, {length: 10}]"])
    with pytest.raises(ScenarioError, match=r"channel\.segments\[0\]\.width_end: expected a number > 0"):
        scenario.load(SNB10, ["channel.segments=[{length: 40, width: 15, width_end: -1}]"])


# --------------------------------------------------------------------- walls in a taper
def test_hold_edges_puts_an_edge_on_a_taper_kink():
    """An edge from the taper to the SNB cuts the kink where the sloped wall meets the flat
    one; hold_edges moves the node in the taper (which has room) and clears it."""
    ch = Channel(x_start=0.0, y_axis=0.0, sections=[(10, 15.0, 3.3), (10, 3.3)])
    h_kink = 1.65
    a = np.array([8.0, ch.half_width(8.0)])              # on the sloped wall
    b = np.array([10.6, h_kink])                         # on the SNB wall
    x = np.array([a, b, [10.6, -h_kink], [8.0, -ch.half_width(8.0)]])
    assert not cm.edges_clear(ch, x)                     # the straight edge a-b cuts the kink
    y, corner, held = cm.hold_edges(ch, x)
    assert held and cm.edges_clear(ch, y) and corner[0]
    assert y[1, 1] == x[1, 1] and y[0, 1] < x[0, 1]      # the SNB node stays, the taper's moves
    assert area_in_walls(ch, y, wall_solids(ch)) < 1e-12 < area_in_walls(ch, x, wall_solids(ch))


def test_random_polygons_held_clear_of_tapered_walls():
    ch = Channel(x_start=0.0, y_axis=0.0, sections=[(10, 15.0), (8, 15.0, 3.3), (6, 3.3),
                                                   (8, 3.3, 15.0), (10, 15.0)])
    solids = wall_solids(ch)
    rng = np.random.default_rng(18)
    cut = 0
    for _ in range(200):
        n = 40
        th = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(4.0, 9.0)
        x = np.c_[rng.uniform(5, 37) + r * np.cos(th), 0.7 * r * np.sin(th)]
        x = cm.clamp(ch, x)
        cut += not cm.edges_clear(ch, x)
        y, _, held = cm.hold_edges(ch, x)
        if held:
            assert node_depth(ch, y) <= 1e-12
            assert area_in_walls(ch, y, solids) < 1e-9
    assert cut > 20                                       # the test sees cutting edges


def test_tapered_profile_keeps_every_frame_out_of_the_walls():
    s = scenario.load(SNB10, [TAPERED])
    ch = build_channel(s)
    assert ch.tapered and s.signal.sources[0].x == ch.x_end == 265.0    # follows the exit
    summary, rec = runner.run(s, None, gif=False, plots=False, progress=False)
    assert summary["status"] == "completed" and summary["transit_complete"]
    solids = wall_solids(ch)
    frames = [nodes[0] for nodes in rec.nodes]
    assert len(frames) > 250
    assert max(node_depth(ch, x) for x in frames) <= 1e-9
    assert max(area_in_walls(ch, x, solids) for x in frames) < 1e-6


# --------------------------------------------------------------------- SNB10 unchanged
def test_snb10_written_as_segments_is_the_same_run_bit_for_bit(tmp_path):
    a, _, csv_a = run_csv(tmp_path, "short")
    b, _, csv_b = run_csv(tmp_path, "seg", [AS_SEGMENTS])
    assert csv_a == csv_b
    assert a["phase3"] == b["phase3"] and a["phase_durations"] == b["phase_durations"]
    assert a["barriers"] == b["barriers"] and len(a["barriers"]) == 1
    assert a["barriers"][0]["phase_durations"] == a["phase_durations"]   # barrier 0's keys


def test_snb10_as_segments_gives_the_same_seeded_monte_carlo_samples():
    rng = np.random.default_rng(2013)
    short = scenario.load(SNB10).to_dict()
    seg = scenario.load(SNB10, [AS_SEGMENTS]).to_dict()
    outputs = ["phase3", "phase_durations", "max_fallback", "transit_complete", "barriers"]
    for seed in (11, 12, 13):
        mu_f, mu_m = rng.uniform(0.03, 0.06), rng.uniform(0.6, 1.0)
        runs = []
        for data in (short, seg):
            d = copy.deepcopy(data)
            d["channel"]["mu_f"], d["motility"]["mu_m"] = mu_f, mu_m
            runs.append(run_sample(d, seed, outputs))
        assert runs[0]["status"] == "completed"
        assert runs[0]["outputs"] == runs[1]["outputs"]


# --------------------------------------------------------------------- the source
def test_source_follows_the_exit_and_snb30_transits():
    s = scenario.load(SNB10, ["channel.snb_length=30"])
    assert (s.signal.sources[0].x, s.signal.sources[0].y) == (265.0, 200.0)
    summary, _ = runner.run(s, None, gif=False, plots=False, progress=False)
    assert summary["status"] == "completed" and summary["transit_complete"]
    assert summary["t_end"] < 40.0                       # not a 60-min park


@pytest.mark.parametrize("overrides", [
    ["signal.sources=[{x: 245, y: 200, engulf: false}]", "channel.snb_length=30"],  # inside
    ["signal.sources=[{x: 245, y: 200, engulf: false}]", "channel.x_start=300"],    # upstream
])
def test_a_source_short_of_the_exit_is_a_one_line_error(overrides):
    with pytest.raises(ScenarioError) as err:
        scenario.load(SNB10, overrides)
    text = str(err.value)
    assert "signal.sources[0].x" in text and "microtube_snb10.yaml" in text
    assert "at: channel_exit" in text and "\n" not in text


def test_source_error_exits_2_from_the_cli(tmp_path):
    r = subprocess.run([sys.executable, "-m", "cellshape", "run", str(SNB10), "--set",
                        "signal.sources=[{x: 200, y: 200}]", "--out", str(tmp_path / "x"), "-q"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "signal.sources[0].x" in lines[0]


def test_at_and_a_different_x_conflict_but_a_dump_reloads():
    with pytest.raises(ScenarioError, match=r"signal\.sources\[0\]\.x: expected either x or at"):
        scenario.load(SNB10, ["signal.sources=[{at: channel_exit, x: 100}]"])
    s = scenario.load(SNB10, ["channel.snb_length=50"])
    assert scenario.loads(s.dump()) == s
    entrance = scenario.load(SNB10, ["signal.sources=[{at: channel_entrance, dx: -5, dy: 2}]",
                                     "channel.stop_at_exit=false"])
    assert (entrance.signal.sources[0].x, entrance.signal.sources[0].y) == (150.0, 202.0)


def test_run_name_lists_the_overrides():
    assert scenario.named_with_overrides("m", []) == "m"
    assert (scenario.named_with_overrides("m", ["channel.snb_length=30", "seed=2"])
            == "m (--set channel.snb_length=30, seed=2)")
    long = scenario.named_with_overrides("m", [TAPERED])
    assert long.startswith("m (--set channel.segments=") and long.endswith("...)")
    assert len(long) < 80


# --------------------------------------------------------------------- phases per barrier
@pytest.fixture(scope="module")
def periodic(tmp_path_factory):
    out = tmp_path_factory.mktemp("periodic") / "run"
    summary, rec = runner.run(scenario.load(PERIODIC), out, gif=False, plots=False,
                              progress=False)
    return summary, rec


def test_periodic_device_goes_through_every_barrier(periodic):
    summary, rec = periodic
    assert summary["status"] == "completed" and summary["transit_complete"]
    bars = summary["barriers"]
    assert [b["barrier"] for b in bars] == [0, 1, 2, 3]
    for b in bars:
        assert b["complete"] and isinstance(b["phase3"], bool)
        assert set(b["phase_durations"]) == {"1", "2", "3", "4"}
        assert b["phase_durations"]["2"] > 0 and b["phase_events"]["exit"] is not None
        assert b["x_from"] <= b["s0"] < b["s1"] <= b["x_to"]
    # the single-barrier keys are barrier 0's
    assert summary["phase_durations"] == bars[0]["phase_durations"]
    assert summary["phase3"] == bars[0]["phase3"]
    assert summary["cells"][0]["barriers_passed"] == 4
    # the CSV's barrier column walks 0 -> 3 and its phase column is that barrier's phase
    cols = rec.columns
    barrier = np.array([r[cols.index("barrier")] for r in rec.rows])
    phase = np.array([r[cols.index("phase")] for r in rec.rows])
    assert barrier[0] == 0 and barrier[-1] == 3 and np.all(np.diff(barrier) >= 0)
    assert phase[-1] == 5 and set(phase[barrier == 3]) >= {2, 4}
    t = np.array([r[0] for r in rec.rows])
    for b in bars:           # phase 2 of barrier b starts when the column says so
        first = t[(barrier == b["barrier"]) & (phase == 2)].min()
        assert first == pytest.approx(b["phase_events"]["s0"], abs=0.071)


def test_softening_per_passage_multiplies_e_c_after_each_barrier(periodic):
    base, _ = periodic
    s = scenario.load(PERIODIC, ["cell_defaults.softening_per_passage=0.5"])
    summary, _ = runner.run(s, None, gif=False, plots=False, progress=False)
    assert summary["status"] == "completed"
    assert summary["cells"][0]["E_c"] == 5.0 * 0.5 ** 4
    assert base["cells"][0]["E_c"] == 5.0
    # barrier 0 is the same run (same seed) until the rear passes it; the later ones differ
    assert summary["barriers"][0]["phase_events"]["s1"] == base["barriers"][0]["phase_events"]["s1"]
    assert summary["barriers"][3]["phase_durations"] != base["barriers"][3]["phase_durations"]
    with pytest.raises(ScenarioError, match="softening_per_passage: expected a number in"):
        scenario.load(PERIODIC, ["cell_defaults.softening_per_passage=1.5"])


def test_monte_carlo_per_barrier_probabilities():
    def record(flags, exits):
        return {"outputs": {"barriers": [
            {"barrier": b, "s0": 10.0 * b, "s1": 10.0 * b + 5, "phase3": f,
             "phase_events": {"s0": 1.0 if f is not None else None, "exit": 2.0 if e else None},
             "phase_durations": {"1": 1.0, "2": 2.0, "3": 3.0 if f else None, "4": 4.0 * b}}
            for b, (f, e) in enumerate(zip(flags, exits))]}}

    recs = [record([True, False], [True, True]), record([False, False], [True, False]),
            record([True, None], [True, False])]
    out = _per_barrier(recs)
    assert [o["barrier"] for o in out] == [0, 1]
    assert (out[0]["n_reached"], out[0]["n_phase3"], out[0]["p_phase3"]) == (3, 2, 2 / 3)
    assert (out[1]["n_reached"], out[1]["n_through"], out[1]["p_phase3"]) == (2, 1, 0.0)
    lo, hi = out[0]["wilson_95"]
    assert 0.2 < lo < 2 / 3 < hi < 0.95
    assert out[1]["phase_durations"]["4"]["n"] == 1 and out[1]["phase_durations"]["4"]["mean"] == 4.0
