"""Figures for a paper: the Monte Carlo plots stay readable with many variants (no two
texts overlap, measured with matplotlib's text extents), every figure is written in
every format asked, and the run figures use the symbols of docs/model.md."""
import itertools
from pathlib import Path

import numpy as np
import pytest

from cellshape.figures import FigureOptions
from cellshape.montecarlo import plots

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
@pytest.mark.parametrize("draw", ["phase3", "phase3_experiment", "durations", "tolerance"])
def test_monte_carlo_plots_keep_every_text_apart(draw, n_variants):
    names = (NAMES + ["control", "a rather long variant name"])[:n_variants]
    summary = summary_of(names)
    fig = {"phase3": lambda: plots.phase3_figure(summary),
           "phase3_experiment": lambda: plots.phase3_figure(
               summary, {"p": 0.4, "error": 0.1, "label": "Mak et al. 2013",
                         "source": "experiment (Mak et al. 2013, data file)"}),
           "durations": lambda: plots.durations_figure(durations_of(names), "durations"),
           "tolerance": lambda: plots.tolerance_figure(summary)}[draw]()
    items = texts(fig)
    ticks = [i for i in items if i[0] == "tick"]
    n_labels = [i for i in items if i[1].startswith("n = ") or "(n = " in i[1]]
    # one n-label per variant (per panel of the durations), so the check is not vacuous
    assert len(n_labels) == n_variants * (4 if draw == "durations" else 1), [i[1] for i in n_labels]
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
    from cellshape.errors import ScenarioError

    kw = {"--format": {"formats": text}, "--shapes-at": {"shapes_at": text}}[key]
    with pytest.raises(ScenarioError, match=key):
        FigureOptions.from_text(**kw)
    with pytest.raises(ScenarioError, match="--dpi"):
        FigureOptions(dpi=0)


def test_figure_options_parse_the_command_line():
    o = FigureOptions.from_text("SVG, pdf,svg", 300, "2,5.5")
    assert o == FigureOptions(("svg", "pdf"), 300, (2.0, 5.5))
