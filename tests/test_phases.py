"""Transit phases (docs/model.md section 6) on hand-made trajectories and random walks."""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp

from cellshape.observation.phases import (EXITED, PhaseTracker, detect_phases,
                                          fallback_profile, max_fallback, observe,
                                          phase3_probability)
from cellshape.observation.trends import sections, window_speed

# channel: first LC [0, 40], SNB [40, 50], second LC [50, 90]
GEOM = dict(x_start=0.0, s0=40.0, s1=50.0, x_end=90.0)
HALF = 9.0          # half cell length: front = centre + 9, rear = centre - 9
DT = 0.01


def trajectory(knots_t, knots_c, t_end, dt=DT):
    """Piecewise-linear centre path sampled every dt; front/rear at +-HALF."""
    t = np.arange(0.0, t_end + 0.5 * dt, dt)
    c = np.interp(t, knots_t, knots_c)
    return t, c, c + HALF, c - HALF


def detect(traj, tolerance=0.5):
    return detect_phases(*traj, **GEOM, tolerance=tolerance)


def assert_event(observed, exact, dt=DT):
    """First-sample rule: the event is seen at the first sample at or after it."""
    assert observed is not None
    assert exact - 1e-9 <= observed < exact + dt + 1e-9


def test_straight_transit_has_phases_1_2_4_with_analytic_durations():
    # centre from -12 at 10 um/min: front enters at t=0.3, reaches s0 at 4.3,
    # rear passes s1 at 7.1, front reaches x_end at 9.3
    ph = detect(trajectory([0.0, 12.0], [-12.0, 108.0], 12.0))
    assert_event(ph.events["enter"], 0.3)
    assert_event(ph.events["s0"], 4.3)
    assert_event(ph.events["s1"], 7.1)
    assert_event(ph.events["exit"], 9.3)
    assert not ph.phase3 and ph.events["phase3"] is None
    assert ph.intervals["3"] is None and ph.durations["3"] is None
    assert ph.durations["1"] == pytest.approx(4.0, abs=DT + 1e-9)
    assert ph.durations["2"] == pytest.approx(2.8, abs=DT + 1e-9)
    assert ph.durations["4"] == pytest.approx(2.2, abs=DT + 1e-9)
    assert ph.intervals["1"][1] == ph.intervals["2"][0]
    assert ph.intervals["2"][1] == ph.intervals["4"][0]
    assert ph.complete and ph.exited and ph.last_phase == EXITED
    assert ph.max_fallback == 0.0
    assert np.all(np.diff(ph.labels) >= 0)
    assert set(np.unique(ph.labels)) == {0, 1, 2, 4, EXITED}


def fallback_trajectory(b):
    """Front reaches s0 at t=4.3; at t=5.2 (centre 40, cell overlapping the SNB) the
    centre falls back by b over 0.5 min, then moves on at 10 um/min."""
    return trajectory([0.0, 5.2, 5.7, 12.0], [-12.0, 40.0, 40.0 - b, 40.0 - b + 63.0], 12.0)


def test_fallback_just_below_tolerance_gives_no_phase3():
    ph = detect(fallback_trajectory(0.45), tolerance=0.5)
    assert not ph.phase3
    assert ph.max_fallback == pytest.approx(0.45, abs=1e-9)
    # phase 2 lasts until the rear passes s1: 40 - 0.45 + 10 (t - 5.7) = 59
    assert_event(ph.events["s1"], 5.7 + 1.945)
    assert ph.durations["2"] == pytest.approx(5.7 + 1.945 - 4.3, abs=2 * DT)


def test_fallback_just_above_tolerance_gives_phase3():
    b = 0.55
    ph = detect(fallback_trajectory(b), tolerance=0.5)
    assert ph.phase3
    assert ph.max_fallback == pytest.approx(b, abs=1e-9)
    t3 = 5.2 + 0.5 * 0.5 / b              # fall-back exceeds 0.5 um
    t_s1 = 5.7 + (59.0 - (40.0 - b)) / 10.0
    assert_event(ph.events["phase3"], t3)
    assert_event(ph.events["s1"], t_s1)
    assert ph.durations["2"] == pytest.approx(t3 - 4.3, abs=2 * DT)
    assert ph.durations["3"] == pytest.approx(t_s1 - t3, abs=2 * DT)
    assert ph.intervals["2"][1] == ph.intervals["3"][0]
    assert ph.intervals["3"][1] == ph.intervals["4"][0]
    assert set(np.unique(ph.labels)) == {0, 1, 2, 3, 4, EXITED}
    # the same trajectory with a larger tolerance has no phase 3
    assert not detect(fallback_trajectory(b), tolerance=0.6).phase3


def test_fallbacks_outside_the_snb_do_not_count():
    # a 3 um fall-back in the first LC (front 29 < s0) and one in the second LC
    # (rear 61 > s1) are not phase 3
    traj = trajectory([0.0, 3.2, 3.7, 9.0, 9.5, 14.0],
                      [-12.0, 20.0, 17.0, 70.0, 67.0, 100.0], 14.0)
    ph = detect(traj, tolerance=0.5)
    assert not ph.phase3
    assert ph.max_fallback == 0.0
    fb = fallback_profile(*traj[1:], s0=40.0, s1=50.0)
    assert np.all(fb == 0.0)
    assert ph.complete and ph.exited


def test_cell_backing_out_of_the_snb_is_phase3_until_it_leaves_it():
    # front reaches 45 (t=4.8), the cell retreats until the front is at 35, returns
    traj = trajectory([0.0, 4.8, 5.8, 12.0], [-12.0, 36.0, 26.0, 88.0], 12.0)
    ph = detect(traj, tolerance=0.5)
    assert ph.phase3
    assert_event(ph.events["phase3"], 4.8 + 0.5 / 10.0)
    assert_event(ph.events["s1"], 5.8 + (59.0 - 26.0) / 10.0)
    assert ph.max_fallback == pytest.approx(5.0, abs=1e-6)   # front at s0 = 40: c = 31
    # the phase does not restart when the front re-enters: events are first passages
    assert np.all(np.diff(ph.labels) >= 0)


def test_trajectory_that_never_reaches_the_snb():
    traj = trajectory([0.0, 2.2, 6.0], [-12.0, 10.0, 10.0], 6.0)
    ph = detect(traj)
    assert_event(ph.events["enter"], 0.3)
    assert ph.intervals["1"][1] == traj[0][-1]          # closed by the end of the run
    assert ph.durations["1"] == pytest.approx(6.0 - 0.3, abs=DT + 1e-9)
    assert all(ph.intervals[k] is None for k in "234")
    assert all(ph.durations[k] is None for k in "234")
    assert not ph.phase3 and not ph.complete and not ph.exited
    assert ph.last_phase == 1
    assert set(np.unique(ph.labels)) == {0, 1}


def test_trajectory_that_ends_inside_phase2():
    traj = trajectory([0.0, 5.7, 8.0], [-12.0, 45.0, 45.0], 8.0)
    ph = detect(traj)
    assert_event(ph.events["s0"], 4.3)
    assert ph.intervals["2"] == (ph.events["s0"], traj[0][-1])
    assert ph.durations["2"] == pytest.approx(8.0 - 4.3, abs=DT + 1e-9)
    assert ph.intervals["3"] is None and ph.intervals["4"] is None
    assert ph.last_phase == 2 and not ph.complete
    assert ph.max_fallback == 0.0          # stopping is not falling back


def test_trajectory_that_never_enters():
    traj = trajectory([0.0, 5.0], [-20.0, -15.0], 5.0)
    ph = detect(traj)
    assert all(v is None for v in ph.intervals.values())
    assert all(v is None for v in ph.durations.values())
    assert np.all(ph.labels == 0) and ph.last_phase == 0


def test_input_validation():
    t, c, f, r = trajectory([0.0, 1.0], [0.0, 1.0], 1.0)
    with pytest.raises(ValueError):
        detect_phases(t[::-1], c, f, r, **GEOM)
    with pytest.raises(ValueError):
        detect_phases(t, c[:-1], f, r, **GEOM)
    with pytest.raises(ValueError):
        detect_phases(t, c, f, r, x_start=0.0, s0=50.0, s1=40.0, x_end=90.0)
    with pytest.raises(ValueError):
        detect_phases(t, c, f, r, **GEOM, tolerance=-1.0)


def reference_phases(t, c, front, rear, x_start, s0, s1, x_end, tol):
    """Straightforward sample-by-sample state machine of docs/model.md section 6."""
    state, runmax = 0, -np.inf
    labels = np.zeros(t.size, dtype=int)
    for i in range(t.size):
        if state == 0 and front[i] >= x_start:
            state = 1
        if state == 1 and front[i] >= s0:
            state, runmax = 2, -np.inf
        if state in (2, 3):
            if rear[i] >= s1:
                state = 4
            else:
                runmax = max(runmax, c[i])
                overlap = front[i] >= s0 and rear[i] <= s1
                if state == 2 and overlap and runmax - c[i] > tol:
                    state = 3
        if state == 4 and front[i] >= x_end:
            state = 5
        labels[i] = state
    return labels


walks = st.integers(min_value=20, max_value=400).flatmap(
    lambda n: st.tuples(
        hnp.arrays(float, n, elements=st.floats(0.005, 0.1)),         # dt
        hnp.arrays(float, n, elements=st.floats(-12.0, 20.0)),        # velocity
        hnp.arrays(float, n, elements=st.floats(3.0, 12.0)),          # front - centre
        hnp.arrays(float, n, elements=st.floats(3.0, 12.0)),          # centre - rear
    )
)


@settings(max_examples=150, deadline=None)
@given(walk=walks, c0=st.floats(-20.0, 30.0), tol=st.floats(0.0, 3.0))
def test_random_walks_match_reference_state_machine(walk, c0, tol):
    dts, vel, ahead, behind = walk
    t = np.cumsum(dts)
    c = c0 + np.cumsum(vel * dts)
    front, rear = c + ahead, c - behind
    ph = detect_phases(t, c, front, rear, **GEOM, tolerance=tol)
    ref = reference_phases(t, c, front, rear, 0.0, 40.0, 50.0, 90.0, tol)
    np.testing.assert_array_equal(ph.labels, ref)
    m = max_fallback(c, front, rear, s0=40.0, s1=50.0)
    assert ph.max_fallback == m
    assert ph.phase3 == (m > tol)
    # durations of the phases that occurred tile [enter, exit or end of run]
    present = [d for d in ph.durations.values() if d is not None]
    if present:
        end = ph.events["exit"] if ph.exited else t[-1]
        assert sum(present) == pytest.approx(end - ph.events["enter"], abs=1e-9)
        assert all(d >= 0.0 for d in present)


def test_phase3_probability_recomputes_detection_for_any_tolerance():
    rng = np.random.default_rng(7)
    fallbacks, runs = [], []
    for _ in range(30):
        # drift 10 um/min plus a random walk, dt = 0.01 min
        t = np.arange(1, 1501) * 0.01
        c = -12.0 + np.cumsum(10.0 * 0.01 + 1.5 * np.sqrt(0.01) * rng.standard_normal(1500))
        runs.append((t, c, c + HALF, c - HALF))
        fallbacks.append(max_fallback(c, c + HALF, c - HALF, s0=40.0, s1=50.0))
    tols = np.array([0.0, 0.25, 0.5, 1.0, 2.0, 5.0])
    p, se = phase3_probability(fallbacks, tols)
    direct = [np.mean([detect_phases(*r, **GEOM, tolerance=tl).phase3 for r in runs])
              for tl in tols]
    np.testing.assert_array_equal(p, direct)
    assert np.all(np.diff(p) <= 0)                       # larger tolerance, fewer phase 3
    np.testing.assert_allclose(se, np.sqrt(p * (1 - p) / 30))
    assert 0.0 < p[2] < 1.0                              # the sample is not degenerate


def test_sections_partition_a_straight_transit():
    t, c, front, rear = trajectory([0.0, 12.0], [-12.0, 108.0], 12.0)
    m = sections(front, rear, **GEOM)
    # wholly in LC1 for centre in [9, 31], overlapping the SNB for centre in [31, 59],
    # wholly in LC2 for centre in [59, 81] (front/rear = centre +- 9)
    near = lambda x: np.abs(c - x) < 1e-6  # noqa: E731
    for key, (lo, hi) in (("lc1", (9, 31)), ("snb", (31, 59)), ("lc2", (59, 81))):
        inside = (c > lo) & (c < hi)
        assert np.all(m[key][inside])
        assert not np.any(m[key][~inside & ~near(lo) & ~near(hi)])
    np.testing.assert_array_equal(m["lc"], m["lc1"] | m["lc2"])


def test_window_speed_recovers_drift_and_averages_noise():
    rng = np.random.default_rng(3)
    dt, v, sigma, window = 0.07, np.array([8.0, 0.0]), 1.0, 1.4
    t = np.arange(4000) * dt
    xy = np.cumsum(np.tile(v * dt, (t.size, 1)) + sigma * np.sqrt(dt) * rng.standard_normal((t.size, 2)), axis=0)
    w = window_speed(t, xy, window)
    half = int(round(0.5 * window / dt))
    assert np.all(np.isnan(w[:half])) and np.all(np.isnan(w[-half:]))
    # the windowed x-velocity has mean v and spread sigma / sqrt(window)
    vx = (xy[2 * half:, 0] - xy[:-2 * half, 0]) / (2 * half * dt)
    assert vx.mean() == pytest.approx(8.0, abs=0.1)
    assert vx.std() == pytest.approx(sigma / np.sqrt(2 * half * dt), rel=0.15)
    assert np.nanmean(w) == pytest.approx(np.hypot(8.0, 0.0), rel=0.02)
    # the per-step speed is dominated by the noise
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1) / dt
    assert step.std() > 3 * np.nanstd(w)
    with pytest.raises(ValueError):
        window_speed(t, xy, 0.5 * dt)


# ------------------------------------------------ PhaseTracker: the last label, online
def assert_tracker_is_detect_phases_on_every_prefix(t, c, front, rear, tol, geom=GEOM,
                                                    observe_every=None):
    """Feed the samples one by one; after each, the tracker must say what detect_phases
    says on the samples so far (last label, phase 3, max fall-back)."""
    tracker = PhaseTracker(**geom, tolerance=tol, observe_every=observe_every)
    labels = []
    for k in range(t.size):
        label = tracker.update(t[k], c[k], front[k], rear[k])
        ph = detect_phases(t[:k + 1], c[:k + 1], front[:k + 1], rear[:k + 1], **geom,
                           tolerance=tol, observe_every=observe_every)
        assert label == tracker.label == ph.labels[-1] == ph.last_phase, (k, tol)
        assert tracker.phase3 == ph.phase3, (k, tol)
        assert tracker.max_fallback == ph.max_fallback or (
            np.isnan(tracker.max_fallback) and np.isnan(ph.max_fallback)), (k, tol)
        assert tracker.n == ph.times.size and tracker.samples == k + 1
        if observe_every is None:
            assert tracker.n == k + 1
        labels.append(label)
    # no label is revised later: the prefix labels are the full run's labels
    full = detect_phases(t, c, front, rear, **geom, tolerance=tol, observe_every=observe_every)
    if observe_every is None:
        np.testing.assert_array_equal(labels, full.labels)
    else:   # the label after each sample is that of the latest observation at or before it
        idx = np.searchsorted(full.times, t + 1e-9 * observe_every, side="right") - 1
        np.testing.assert_array_equal(labels, full.labels[idx])
    return full


@settings(max_examples=120, deadline=None)
@given(walk=walks, c0=st.floats(-20.0, 30.0), tol=st.floats(0.0, 3.0),
       ties=st.booleans(), nan_at=st.none() | st.integers(0, 399))
def test_tracker_matches_detect_phases_on_random_walks(walk, c0, tol, ties, nan_at):
    dts, vel, ahead, behind = walk
    if ties:                               # repeated sample times are allowed (dt = 0)
        dts = np.where(np.arange(dts.size) % 3 == 0, 0.0, dts)
    t = np.cumsum(dts)
    c = c0 + np.cumsum(vel * dts)
    front, rear = c + ahead, c - behind
    if nan_at is not None and nan_at < c.size:
        c = c.copy()
        c[nan_at] = np.nan                 # a NaN centre: numpy's NaN propagation, copied
    assert_tracker_is_detect_phases_on_every_prefix(t, c, front, rear, tol)


def test_tracker_covers_every_phase_and_the_tolerance_edge():
    # straight transit (1, 2, 4, 5), a fall-back in the SNB (3) and one just at tolerance
    straight = trajectory([0.0, 12.0], [-12.0, 108.0], 12.0)
    back = trajectory([0.0, 5.0, 5.5, 12.0], [-12.0, 38.0, 37.0, 100.0], 12.0)
    seen = set()
    for traj in (straight, back):
        for tol in (0.0, 0.5, 1.0 - 1e-9, 1.0, 3.0):
            ph = assert_tracker_is_detect_phases_on_every_prefix(*traj, tol)
            seen |= set(ph.labels.tolist())
            if traj is back:
                assert ph.phase3 == (tol < ph.max_fallback)
    assert seen == {0, 1, 2, 3, 4, EXITED}


def test_tracker_validation():
    with pytest.raises(ValueError):
        PhaseTracker(x_start=0.0, s0=50.0, s1=40.0, x_end=90.0)
    with pytest.raises(ValueError):
        PhaseTracker(**GEOM, tolerance=-1.0)
    tracker = PhaseTracker(**GEOM)
    with pytest.raises(ValueError):
        tracker.label                       # no sample yet (detect_phases needs one too)
    tracker.update(1.0, 0.0, 9.0, -9.0)
    with pytest.raises(ValueError):
        tracker.update(0.5, 0.0, 9.0, -9.0)  # time going back, as detect_phases refuses


SNB10 = Path(__file__).parent.parent / "scenarios/microtube_snb10.yaml"


def test_tracker_matches_detect_phases_on_snb10_transits():
    """Real SNB10 runs (seeds 0, 1, 5, the shipped mesh), with tolerances that give phase
    3 and that do not - including the run's largest fall-back itself, where phase 3
    needs a fall-back strictly above the tolerance."""
    from cellshape.scenario import schema as scenario
    from cellshape.runs.runner import run

    s = scenario.load(SNB10)
    with_p3 = without_p3 = 0
    for seed in (0, 1, 5):
        summary, rec = run(s, None, seed=seed, gif=False, plots=False, progress=False)
        assert summary["status"] == "completed" and summary["transit_complete"]
        sim = rec.sim
        tr = rec.observer.track[: sim.step_index + 1, 0]
        ch = sim.channel
        geom = dict(x_start=ch.x_start, s0=ch.snb_start, s1=ch.snb_end, x_end=ch.x_end)
        m = summary["max_fallback"]
        for tol in (0.0, 0.25, 0.5, np.nextafter(m, -np.inf), m, 1.0):
            ph = assert_tracker_is_detect_phases_on_every_prefix(
                tr[:, 0], tr[:, 1], tr[:, 3], tr[:, 4], tol, geom)
            assert ph.exited and ph.phase3 == (tol < m)
            with_p3 += ph.phase3
            without_p3 += not ph.phase3
    assert with_p3 >= 3 and without_p3 >= 3


# ------------------------------------------------ observation at a fixed interval (issue 14)
def sim_times(dt, t_end):
    """Step times as the simulation makes them: round(k dt, 12)."""
    return np.array([round(k * dt, 12) for k in range(int(round(t_end / dt)) + 1)])


def smooth_transit(t):
    """A smooth centre path that stops and falls back 1.2 um in the SNB (um, t in min)."""
    # forward at 10 um/min, back at 15 um/min for 0.25 min from t = 5.2 (centre ~ 40: in
    # the SNB), a fall-back of 3.75 um, then forward again
    c = -12.0 + 10.0 * t - 25.0 * np.clip(t - 5.2, 0.0, 0.25) + 25.0 * np.clip(t - 5.45, 0.0, 0.25)
    return c


@pytest.mark.parametrize("every", [0.07, 0.14, 0.5])
def test_observed_phases_do_not_depend_on_dt(every):
    """The same continuous transit sampled at five step sizes (some not dividing the
    observation interval): the observed events are the same grid times and the largest
    fall-back agrees to the interpolation error; read at every step they do not."""
    results, per_step = [], []
    for dt in (0.07, 0.035, 0.0175, 0.01, 0.007):
        t = sim_times(dt, 12.6)             # 12.6 min: a whole number of every step size
        c = smooth_transit(t)
        ph = detect_phases(t, c, c + HALF, c - HALF, **GEOM, tolerance=0.5, observe_every=every)
        results.append(ph)
        per_step.append(detect_phases(t, c, c + HALF, c - HALF, **GEOM, tolerance=0.5))
    ref = results[-1]
    for ph in results:
        assert ph.events == ref.events
        assert ph.durations == ref.durations
        assert ph.phase3 == ref.phase3
        assert ph.max_fallback == pytest.approx(ref.max_fallback, abs=1e-9)
        np.testing.assert_array_equal(ph.labels, ref.labels)
        np.testing.assert_allclose(ph.times, ref.times, rtol=0, atol=1e-9)
    # the per-step reading moves with dt (events on each dt's own sample times)
    assert len({ph.events["s0"] for ph in per_step}) > 1


def test_observed_random_walk_is_the_same_for_a_finer_step():
    """A random-walk path at dt/4 and its every-4th samples (dt): observed every dt, the
    same observations, hence bit-identical phases; read at every step, P(phase 3)-like
    statistics (the largest fall-back) grow with the finer sampling."""
    rng = np.random.default_rng(3)
    dt, fine = 0.07, 0.0175
    t_fine = sim_times(fine, 14.0)
    c_fine = -12.0 + 8.0 * t_fine + np.concatenate(
        [[0.0], np.cumsum(rng.standard_normal(t_fine.size - 1) * np.sqrt(fine))])
    t_coarse, c_coarse = t_fine[::4], c_fine[::4]
    np.testing.assert_allclose(t_coarse, sim_times(dt, 14.0), atol=1e-12)
    a = detect_phases(t_fine, c_fine, c_fine + HALF, c_fine - HALF, **GEOM, observe_every=dt)
    b = detect_phases(t_coarse, c_coarse, c_coarse + HALF, c_coarse - HALF, **GEOM, observe_every=dt)
    assert a.events == b.events and a.max_fallback == b.max_fallback
    np.testing.assert_array_equal(a.labels, b.labels)
    per_fine = max_fallback(c_fine, c_fine + HALF, c_fine - HALF, s0=40.0, s1=50.0)
    assert per_fine >= a.max_fallback
    assert max_fallback(c_fine, c_fine + HALF, c_fine - HALF, s0=40.0, s1=50.0,
                        t=t_fine, observe_every=dt) == a.max_fallback


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), dt=st.sampled_from([0.07, 0.035, 0.1, 0.0175]),
       tol=st.floats(0.0, 1.5))
def test_observing_every_dt_is_the_per_step_detection(seed, dt, tol):
    rng = np.random.default_rng(seed)
    t = sim_times(dt, 14.0)
    c = -12.0 + 9.0 * t + np.concatenate([[0.0], np.cumsum(rng.standard_normal(t.size - 1) * np.sqrt(dt))])
    a = detect_phases(t, c, c + HALF, c - HALF, **GEOM, tolerance=tol, observe_every=dt)
    b = detect_phases(t, c, c + HALF, c - HALF, **GEOM, tolerance=tol)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.times, b.times)
    assert a.events == b.events and a.durations == b.durations
    assert a.max_fallback == b.max_fallback and a.phase3 == b.phase3


@pytest.mark.parametrize("every", [0.07, 0.05, 0.3])
def test_tracker_matches_detect_phases_with_an_observation_interval(every):
    rng = np.random.default_rng(11)
    t = sim_times(0.035, 12.0)
    c = -12.0 + 10.0 * t + np.concatenate([[0.0], np.cumsum(rng.standard_normal(t.size - 1) * 0.3)])
    for tol in (0.0, 0.3, 0.8):
        ph = assert_tracker_is_detect_phases_on_every_prefix(t, c, c + HALF, c - HALF, tol,
                                                             observe_every=every)
        assert ph.times[0] == t[0] and np.all(np.diff(ph.times) > 0)
        np.testing.assert_allclose(np.diff(ph.times), every, rtol=1e-9)


def test_observe_interpolates_and_validates():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    x = np.array([0.0, 1.0, 3.0, 6.0])
    tau, xo = observe(t, x, every=0.15)
    np.testing.assert_allclose(tau, [0.0, 0.15, 0.3])
    np.testing.assert_allclose(xo, [0.0, 2.0, 6.0])
    assert xo[-1] == 6.0                      # at a step time: the sample itself
    tau, xo = observe(t, x, every=None)
    np.testing.assert_array_equal(xo, x)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            observe(t, x, every=bad)
    with pytest.raises(ValueError):
        max_fallback(x, x, x, s0=1.0, s1=2.0, observe_every=0.1)   # needs t
