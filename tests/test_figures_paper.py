"""Figures for a paper: the Monte Carlo plots stay readable with many variants (no two
texts overlap, measured with matplotlib's text extents), every figure is written in
every format asked, and the run figures use the symbols of docs/model.md."""
import itertools
from pathlib import Path

import numpy as np
import pytest

from cellshape.output.plotting import FigureOptions
from cellshape.studies.montecarlo import plots

ROOT = Path(__file__).parent.parent
NAMES = [f"E_c = {e}, mu_f = {m}" for e in (1, 2, 5, 10) for m in (0.06, 0.6)]
TOLERANCES = [0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0]


def summary_of(names):
    rng = np.random.default_rng(4)
    out = {"name": "mak2013_snb10", "variants": {}}
    for i, v in enumerate(names):
        n = 8 + i
        out["variants"][v] = {
            "p_phase3": round(rng.uniform(0.05, 0.95) * n) / n, "n": n, "tolerance": 0.5,
            "phase3_vs_tolerance": {"tolerance": TOLERANCES, "n": n,
                                    "p": sorted(rng.uniform(0, 1, len(TOLERANCES)))[::-1]}}
    return out


def durations_of(names):
    rng = np.random.default_rng(5)
    out = {v: {ph: list(rng.gamma(3.0, 2.0 + i, 8 + i)) for ph in "1234"}
           for i, v in enumerate(names)}
    out[names[1]]["3"] = []                     # a phase without samples: "n = 0"
    return out


def with_observed(summary, names):
    """The summary with an observed table (`summary.observed_table`'s keys the figure
    reads): a group for the first variant, and one matching no variant."""
    groups = {g: {"n": 30, "n_phase3": 9, "p_phase3": 0.3, "wilson_95": [0.17, 0.48]}
              for g in (names[0], "MDA-MB-231 cells")}
    return {**summary, "observed": {"name": "mak2013_transits.csv", "groups": groups}}


def observed_durations_of(names):
    rng = np.random.default_rng(6)
    return {g: {ph: list(rng.gamma(3.0, 2.5, 30)) for ph in "1234"}
            for g in (names[0], "MDA-MB-231 cells")}


def drawn_ticklabels(axis):
    """The tick labels `axis` draws (both sides; `texts` drops the invisible ones): those
    of the ticks inside its view interval, as matplotlib keeps labels of the locator's
    ticks outside it that it does not draw."""
    lo, hi = sorted(axis.get_view_interval())
    slack = 1e-9 * max(hi - lo, 1.0)
    ticks = [tick for tick, loc in zip(axis.get_major_ticks(), axis.get_majorticklocs())
             if lo - slack <= loc <= hi + slack]
    return [tick.label1 for tick in ticks] + [tick.label2 for tick in ticks]


def texts(fig):
    """Every visible, non-empty text the figure draws with its window extent (pixels):
    tick labels of every axes (secondary axes included), titles, axis labels, legends."""
    renderer = fig.canvas.get_renderer()
    fig.draw(renderer)
    found = []
    for ax in fig.axes:
        for a in [ax] + list(ax.child_axes):
            if not a.get_visible():
                continue
            for axis in (a.xaxis, a.yaxis):       # a secondary axis draws only one
                if axis.get_visible():
                    found += [("tick", t) for t in drawn_ticklabels(axis)]
                    found.append(("text", axis.label))
            found += [("text", t) for t in [a.title, a._left_title, a._right_title] + a.texts]
    for legend in fig.legends:
        found += [("legend", t) for t in legend.get_texts() + [legend.get_title()]]
    if fig._suptitle is not None:
        found.append(("text", fig._suptitle))
    out = []
    for kind, t in found:
        if t.get_visible() and t.get_text().strip():
            out.append((kind, t.get_text(), t.get_window_extent(renderer)))
    return out


def overlapping(items):
    """Pairs of texts whose extents overlap by more than half a pixel."""
    bad = []
    for (k1, s1, b1), (k2, s2, b2) in itertools.combinations(items, 2):
        dx = min(b1.x1, b2.x1) - max(b1.x0, b2.x0)
        dy = min(b1.y1, b2.y1) - max(b1.y0, b2.y0)
        if dx > 0.5 and dy > 0.5:
            bad.append((s1, s2))
    return bad


def inside(box, fig):
    w, h = fig.canvas.get_width_height()
    return box.x0 >= -1 and box.y0 >= -1 and box.x1 <= w + 1 and box.y1 <= h + 1


@pytest.mark.parametrize("n_variants", [2, 8, 10])
@pytest.mark.parametrize("draw", ["phase3", "phase3_observed", "durations",
                                  "durations_observed", "tolerance"])
def test_monte_carlo_plots_keep_every_text_apart(draw, n_variants):
    names = (NAMES + ["control", "a rather long variant name"])[:n_variants]
    summary = summary_of(names)
    fig = {"phase3": lambda: plots.phase3_figure(summary),
           "phase3_observed": lambda: plots.phase3_figure(with_observed(summary, names)),
           "durations": lambda: plots.durations_figure(durations_of(names), "durations"),
           "durations_observed": lambda: plots.durations_figure(
               durations_of(names), "durations", observed_durations_of(names),
               "mak2013_transits.csv"),
           "tolerance": lambda: plots.tolerance_figure(summary)}[draw]()
    items = texts(fig)
    ticks = [i for i in items if i[0] == "tick"]
    n_labels = [i for i in items if i[1].startswith("n = ") or "(n = " in i[1]]
    # one n-label per row (per panel of the durations), so the check is not vacuous
    rows = n_variants + (2 if draw.endswith("_observed") else 0)
    assert len(n_labels) == rows * (4 if draw.startswith("durations") else 1), \
        [i[1] for i in n_labels]
    assert len(ticks) >= n_variants
    assert not overlapping(ticks), overlapping(ticks)
    assert not overlapping(n_labels), overlapping(n_labels)
    assert not overlapping(items), overlapping(items)       # titles, legends, labels too
    assert all(inside(b, fig) for _, _, b in items), [s for _, s, b in items if not inside(b, fig)]
    # the legend sits outside every data area
    renderer = fig.canvas.get_renderer()
    for legend in fig.legends:
        lb = legend.get_window_extent(renderer)
        for ax in fig.axes:
            if ax.get_visible():
                assert not lb.overlaps(ax.get_window_extent(renderer)), draw


def test_the_experiment_note_is_off_the_bars():
    fig = plots.phase3_figure(summary_of(NAMES))
    renderer = fig.canvas.get_renderer()
    fig.draw(renderer)
    note = [t for t in texts(fig) if "no data file" in t[1]]
    assert len(note) == 1
    assert not note[0][2].overlaps(fig.axes[0].get_window_extent(renderer))


def test_observed_rows_sit_below_their_variant_with_the_file_in_the_legend():
    fig = plots.phase3_figure(with_observed(summary_of(NAMES[:3]), NAMES[:3]))
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels == [NAMES[0], f"{NAMES[0]} (observed)", NAMES[1], NAMES[2],
                      "MDA-MB-231 cells (observed)"]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["model (95% Wilson interval)", "observed (mak2013_transits.csv)"]
    assert not [t for t in texts(fig) if "no data file" in t[1]]
    fig = plots.durations_figure(durations_of(NAMES[:3]), "d", observed_durations_of(NAMES[:3]),
                                 "mak2013_transits.csv")
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels[:2] == [NAMES[0], f"{NAMES[0]} (observed)"] and len(labels) == 5


def test_monte_carlo_plots_are_written_in_every_format(tmp_path):
    summary = summary_of(NAMES)
    options = FigureOptions(("svg", "pdf", "png"), dpi=200)
    plots.plot_phase3(summary, tmp_path / "p.png", options=options)
    plots.plot_durations(durations_of(NAMES), tmp_path / "d.png", options=options)
    plots.plot_tolerance(summary, tmp_path / "t.png", options=options)
    for stem in "pdt":
        assert (tmp_path / f"{stem}.svg").read_text().lstrip().startswith("<?xml")
        assert (tmp_path / f"{stem}.pdf").read_bytes().startswith(b"%PDF")
        assert (tmp_path / f"{stem}.png").read_bytes().startswith(b"\x89PNG")
    assert not list(tmp_path.glob("*.tmp.*"))
    from matplotlib.image import imread

    # 7.5 in wide at 200 dpi
    assert imread(tmp_path / "p.png").shape[1] == 1500


@pytest.mark.parametrize("text, key", [("png,gif", "--format"), ("", "--format"),
                                       ("2,x", "--shapes-at"), ("-1", "--shapes-at")])
def test_bad_figure_options_name_the_option(text, key):
    from cellshape.support.errors import ScenarioError

    kw = {"--format": {"formats": text}, "--shapes-at": {"shapes_at": text}}[key]
    with pytest.raises(ScenarioError, match=key):
        FigureOptions.from_text(**kw)
    with pytest.raises(ScenarioError, match="--dpi"):
        FigureOptions(dpi=0)


def test_figure_options_parse_the_command_line():
    o = FigureOptions.from_text("SVG, pdf,svg", 300, "2,5.5")
    assert o == FigureOptions(("svg", "pdf"), 300, (2.0, 5.5))


# --------------------------------------------------------------------------- run figures
SCENARIOS = ROOT / "scenarios"


def figure_stems(out):
    """The figures `write_figures` draws for the run in `out` (without their suffix)."""
    from cellshape.output import rundata

    run = rundata.load(out)
    stems = ["csi_area", "shapes"]
    if run.scenario.wound is not None:
        stems.append("wound_area")
    if run.scenario.channel is not None:
        stems.append("transit")
    return stems


@pytest.fixture(scope="module")
def snb10_svg_pdf(tmp_path_factory):
    """A whole SNB10 transit, its figures as svg and pdf at 300 dpi."""
    from cellshape.cli import main

    out = tmp_path_factory.mktemp("snb10") / "run"
    assert main(["run", str(SCENARIOS / "microtube_snb10.yaml"), "--out", str(out),
                 "--no-gif", "-q", "--format", "svg,pdf", "--dpi", "300",
                 "--shapes-at", "0.5"]) == 0
    return out


def written_formats(out, stem):
    return sorted(p.suffix for p in out.glob(stem + ".*"))


def test_run_writes_every_figure_in_both_formats_asked(snb10_svg_pdf):
    out = snb10_svg_pdf
    stems = figure_stems(out)
    assert "transit" in stems
    for stem in stems:
        assert written_formats(out, stem) == [".pdf", ".svg"], stem
        assert (out / f"{stem}.svg").read_text().lstrip().startswith("<?xml")
        assert (out / f"{stem}.pdf").read_bytes().startswith(b"%PDF")
    assert not list(out.glob("*.png")) and not list(out.glob("*.tmp.*"))


def test_plot_and_a_rerun_follow_the_formats_of_the_command(snb10_svg_pdf, tmp_path):
    import shutil

    from matplotlib.image import imread

    from cellshape.cli import main

    out = tmp_path / "copy"
    shutil.copytree(snb10_svg_pdf, out)
    assert main(["plot", str(out), "--format", "png", "--dpi", "60"]) == 0
    for stem in figure_stems(out):
        assert written_formats(out, stem) == [".pdf", ".png", ".svg"], stem
    from cellshape.output import rundata

    assert imread(out / "transit.png").shape[1] == round(7.5 * 60)     # 7.5 in at 60 dpi
    # a rerun into the directory removes the earlier run's figures of every format
    assert main(["run", str(SCENARIOS / "microtube_snb10.yaml"), "--out", str(out),
                 "--overwrite", "--no-gif", "-q", "--set", "time.t_end=0.21"]) == 0
    for stem in figure_stems(out):
        assert written_formats(out, stem) == [".png"], stem
    assert rundata.load(out).n_out == 4


def test_figures_drawn_beside_the_animation_follow_the_formats(tmp_path, monkeypatch):
    """With the animation, on an idle core, a forked process draws the figures: in the
    formats asked too."""
    from cellshape.runs import drawing
    from cellshape.cli import main

    monkeypatch.setattr(drawing, "_can_fork", lambda: True)
    out = tmp_path / "two"
    assert main(["run", str(SCENARIOS / "two_cell_contact.yaml"), "--out", str(out), "-q",
                 "--set", "time.t_end=0.3", "--format", "pdf,svg", "--shapes-at", "0.1"]) == 0
    stems = figure_stems(out)
    assert stems == ["csi_area", "shapes", "wound_area"]
    for stem in stems:
        assert written_formats(out, stem) == [".pdf", ".svg"], stem
    assert (out / "animation.gif").is_file()


def test_bad_figure_flags_exit_2_before_the_run(tmp_path, capsys):
    from cellshape.cli import main

    for flags, key in ((["--format", "png,tiff"], "--format"), (["--dpi", "0"], "--dpi"),
                       (["--shapes-at", "a"], "--shapes-at")):
        assert main(["run", str(SCENARIOS / "microtube_snb10.yaml"), "--out",
                     str(tmp_path / "r"), "--no-gif", "-q"] + flags) == 2
        assert key in capsys.readouterr().err
        assert not (tmp_path / "r").exists()


def test_speed_is_blank_before_one_minute_of_track(snb10_svg_pdf):
    from cellshape.output import rundata

    run = rundata.load(snb10_svg_pdf)
    t, speed = run.column("t", 0), run.column("speed", 0)
    window = round(1.0 / run.scenario.time.dt)         # the steps nearest one minute
    early = np.arange(len(t)) < window                 # every step is an output time
    assert early.sum() >= 10 and t[window] == pytest.approx(window * run.scenario.time.dt)
    assert np.isnan(speed[early]).all()
    assert np.isfinite(speed[~early]).all()


def test_transit_phases_from_the_files_are_the_runs_at_every_barrier(tmp_path):
    """transit.png's phases, from timeseries.csv (every step an output time), are those
    of summary.json at each of the periodic device's barriers, and barrier_stretches is
    the simulation's."""
    import json

    from cellshape.output import figures, rundata
    from cellshape.scenario import schema as scenario
    from cellshape.cli import main
    from cellshape.observation.transit import barrier_stretches
    from cellshape.simulation.loop import Simulation

    out = tmp_path / "periodic"
    assert main(["run", str(SCENARIOS / "microtube_periodic.yaml"), "--out", str(out),
                 "--no-gif", "-q"]) == 0
    run = rundata.load(out)
    sim = Simulation(scenario.load(SCENARIOS / "microtube_periodic.yaml"))
    summary = json.loads((out / "summary.json").read_text())
    assert barrier_stretches(run.channel) == barrier_stretches(sim.channel) == [
        (b["x_from"], b["s0"], b["s1"], b["x_to"]) for b in summary["barriers"]]
    per_barrier = figures.transit_phases(run)
    assert len(per_barrier) == len(summary["barriers"]) == 4
    for ph, mine in zip(per_barrier, summary["barriers"]):
        for key, when in mine["phase_events"].items():
            assert ph.events[key] == pytest.approx(when, abs=1e-9), (mine["barrier"], key)
        for key, span in mine["phase_intervals"].items():
            assert (ph.intervals[key] is None) == (span is None)
            if span is not None:
                assert ph.intervals[key] == pytest.approx(span, abs=1e-9)
    moments = " | ".join(what for _, what in figures.shape_moments(run))
    for b, mine in enumerate(summary["barriers"]):
        if mine["phase_events"]["s0"] is not None:
            assert f"front reaches barrier {b}" in moments, moments
        if mine["phase_events"]["s1"] is not None:
            assert f"rear passes barrier {b}" in moments, moments
        if mine["phase3"]:
            assert f"falls back in barrier {b}" in moments, moments


def test_shapes_are_drawn_at_the_transit_events_and_the_asked_times(snb10_svg_pdf):
    from cellshape.output import figures, rundata

    run = rundata.load(snb10_svg_pdf)
    moments = figures.shape_moments(run, (0.5,))
    said = " | ".join(what for _, what in moments)
    for event in ("start", "enters the channel", "front reaches the barrier",
                  "rear passes the barrier", "exits the channel", "asked: t = 0.5"):
        assert event in said, said
    (ph,) = figures.transit_phases(run)
    at = {what: k for k, what in moments}
    dt = run.scenario.time.dt
    assert abs(run.times[at["front reaches the barrier"]] - ph.events["s0"]) < 0.5 * dt + 1e-9
    asked = next(k for k, what in moments if "asked" in what)
    assert abs(run.times[asked] - 0.5) <= 0.5 * dt + 1e-9


def test_legend_names_each_cell_with_its_phenotype_and_E_c(tmp_path):
    from cellshape.output import plotting, rundata
    from cellshape.cli import main

    out = tmp_path / "d"
    assert main(["run", str(SCENARIOS / "differentiation.yaml"), "--out", str(out),
                 "--no-gif", "-q", "--set", "time.t_end=0.2", "--format", "svg"]) == 0
    run = rundata.load(out)
    labels = [plotting.cell_label(run, i) for i in range(run.n_cells)]
    assert len(set(labels)) == run.n_cells            # four cells of equal E_c told apart
    for i, lab in enumerate(labels):
        assert lab.startswith(f"cell {i} at (") and "fibroblast" in lab and "E_c = 5 1/min" in lab


def test_cellshape_montecarlo_with_8_variants_draws_plots_whose_texts_stay_apart(
        tmp_path, monkeypatch):
    """End to end: `cellshape montecarlo` on a tiny channel with 8 variants; every figure
    it writes is measured as above, and written in each format asked."""
    import yaml

    from cellshape.cli import main

    base = {"name": "tiny_channel", "time": {"dt": 0.1, "t_end": 8.0},
            "domain": {"width": 64, "height": 30}, "mesh": {"h": 6},
            "signal": {"D": 200, "sources": [{"x": 60, "y": 15, "k": 2.5}]},
            "motility": {"mechanism": "velocity", "V": 6},
            "cell_defaults": {"n_nodes": 16},
            "cells": [{"centre": [8, 15], "shape": {"kind": "circle", "R": 5}}],
            "channel": {"x_start": 14, "y_axis": 15, "lc_width": 12, "snb_width": 7,
                        "snb_length": 4, "lc_length_before": 4, "lc_length_after": 12},
            "phases": {"tolerance": 0.25}}
    variants = {f"V_{v}_mu_m_{m:g}".replace(".", "p"): {"set": {"motility.V": v,
                                                                 "motility.mu_m": m}}
                for v in (4, 6, 8, 10) for m in (0.6, 1.0)}
    mc = {"name": "tiny_mc_8", "base": "base.yaml", "seed": 3, "samples": 2,
          "parameters": {"channel.mu_f": {"uniform": [0.03, 0.06]}},
          "variants": variants, "tolerances": [0.05, 0.1, 0.25, 0.5, 1.0]}
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    (tmp_path / "mc.yaml").write_text(yaml.safe_dump(mc, sort_keys=False))
    drawn = {}
    real_save = plots._save

    def save(fig, path, options=None, dpi=100):
        drawn[Path(path).stem] = fig
        return real_save(fig, path, options, dpi)

    monkeypatch.setattr(plots, "_save", save)
    out = tmp_path / "out"
    assert main(["montecarlo", str(tmp_path / "mc.yaml"), "--out", str(out), "--workers", "1",
                 "-q", "--format", "png,svg", "--dpi", "100"]) == 0
    assert set(drawn) == {"phase3_probability", "phase3_tolerance", "phase_durations"}
    for stem, fig in drawn.items():
        assert written_formats(out, stem) == [".png", ".svg"], stem
        items = texts(fig)
        ticks = [i for i in items if i[0] == "tick"]
        assert sum(name in i[1] for i in ticks + items for name in variants) >= 8, stem
        assert not overlapping(ticks), (stem, overlapping(ticks))
        assert not overlapping(items), (stem, overlapping(items))
        assert all(inside(b, fig) for _, _, b in items), stem


def test_the_overlap_check_sees_the_collisions_of_vertical_bars():
    """The measure can fail: eight long variant names under vertical bars (the earlier
    layout, 7 x 4 in, labels turned by 20 degrees) collide."""
    from cellshape.output.plotting import _figure

    fig = _figure(7, 4)
    ax = fig.subplots()
    ax.bar(range(8), np.linspace(0.1, 0.8, 8))
    ax.set_xticks(range(8), NAMES, rotation=20)
    fig.tight_layout()
    assert overlapping([i for i in texts(fig) if i[0] == "tick"])


def test_run_figures_keep_their_texts_apart(snb10_svg_pdf, tmp_path, monkeypatch):
    """Titles, tick labels, axis labels and legends of the run figures (SNB10 with six
    event panels, two touching cells with contact insets) neither overlap nor leave the
    figure."""
    from cellshape.output import figures, plotting
    from cellshape.cli import main

    two = tmp_path / "two"
    assert main(["run", str(SCENARIOS / "two_cell_contact.yaml"), "--out", str(two), "-q",
                 "--no-gif", "--set", "time.t_end=1"]) == 0
    drawn = {}
    real_save = figures._save

    def save(fig, path, options=None, dpi=plotting.DPI):
        drawn[Path(path).stem] = fig
        return real_save(fig, path, options, dpi)

    monkeypatch.setattr(figures, "_save", save)
    for out in (snb10_svg_pdf, two):
        drawn.clear()
        (tmp_path / f"{out.name}-figures").mkdir()
        figures.write_figures(out, tmp_path / f"{out.name}-figures")
        assert set(drawn) == set(figure_stems(out))
        for stem, fig in drawn.items():
            items = texts(fig)
            assert not overlapping(items), (out.name, stem, overlapping(items))
            assert all(inside(b, fig) for _, _, b in items), (out.name, stem)
