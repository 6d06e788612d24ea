"""What a scientist takes away from a run: figures and animation re-drawn from the run's
files alone, VTK a ParaView user can open with the cells, units everywhere."""
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from cellshape.scenario import schema as scenario
from cellshape.cli import main
from cellshape.output.snapshots import SnapshotWriter, load as load_snapshots

ROOT = Path(__file__).parent.parent


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "cellshape", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


@pytest.fixture(scope="module")
def no_gif_run(tmp_path_factory):
    """A --no-gif two-cell run of 11 output times."""
    out = tmp_path_factory.mktemp("runs") / "tc"
    assert main(["run", str(ROOT / "scenarios/two_cell_contact.yaml"), "--out", str(out),
                 "--set", "time.t_end=1", "--no-gif", "-q"]) == 0
    return out


def test_snapshots_are_float32_npy_files_cut_to_complete_output_times(tmp_path):
    w = SnapshotWriter(tmp_path)
    for k in range(4):
        w.record(0.1 * k, {"c": np.full(5, k, float), "u": np.zeros((5, 2)),
                           "sources_on": np.array([True])})
    w.close(n=3)                       # e.g. an interrupt between two arrays of time 3
    snaps = load_snapshots(tmp_path)
    assert snaps["c"].dtype == np.float32 and snaps["c"].shape == (3, 5)
    assert snaps["u"].shape == (3, 5, 2) and snaps["t"].tolist() == [0.0, 0.1, 0.2]
    assert snaps["c"][2].tolist() == [2.0] * 5
    assert not list((tmp_path / "snapshots").glob("*tmp*"))


def test_plot_and_animate_from_a_no_gif_runs_files(no_gif_run):
    import imageio.v2 as imageio

    out = no_gif_run
    assert not (out / "animation.gif").exists()
    n_out = len(np.load(out / "cells.npz")["t"])
    assert n_out == 11
    for name in ("csi_area.png", "shapes.png", "wound_area.png"):
        (out / name).unlink()
    assert main(["plot", str(out)]) == 0
    for name in ("csi_area.png", "shapes.png", "wound_area.png"):
        assert (out / name).stat().st_size > 10_000, name
    assert main(["animate", str(out), "-q"]) == 0
    assert len(imageio.mimread(out / "animation.gif", memtest=False)) == n_out
    assert main(["animate", str(out), "--every", "3", "--file", "every3.gif", "-q"]) == 0
    frames = imageio.mimread(out / "every3.gif", memtest=False)
    assert len(frames) == 5            # output times 0, 3, 6, 9 and the last, 10
    from cellshape.output import rundata
    from cellshape.output.frames import FrameRenderer

    drawn = np.asarray(FrameRenderer(rundata.load(out)).render(6))[..., :3]
    stored = np.asarray(frames[2])[..., :3]          # a partial frame over frames 0 and 1
    assert drawn.shape == stored.shape
    assert np.abs(drawn.astype(int) - stored).mean() < 2.0
    assert not list(out.glob("*.tmp*"))


def test_animation_frame_shows_axes_in_um_and_phenotype_colours(no_gif_run):
    from cellshape.output import frames, rundata

    run = rundata.load(no_gif_run)
    r = frames.FrameRenderer(run)
    texts = [t.get_text() for t in r.fig.findobj(match=lambda a: hasattr(a, "get_text"))]
    assert "x (um)" in texts and "y (um)" in texts
    assert any("signal unit" in t for t in texts)
    assert "fibroblast" in texts and "initial outline" in texts
    frame = np.asarray(r.render(5))[..., :3].astype(int)
    (row, col), = r.pixel(run.frame_nodes(5)[0].mean(axis=0), frame.shape)
    assert np.abs(frame[row, col] - [0x2c, 0xa0, 0x2c]).max() < 30      # fibroblast green
    assert len(r.palette()) <= 256


def _gif_frames(path):
    """The GIF's frames as a viewer shows them (transparent pixels keep the frame before)."""
    from PIL import Image, ImageSequence

    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB")).astype(int) for f in ImageSequence.Iterator(im)]


def test_gif_frames_show_the_drawn_frames_with_the_colour_scale_exact(no_gif_run, tmp_path):
    """Each stored frame (a part over the frame before, unchanged pixels transparent) is
    the frame drawn: the field's pixels exactly its colour-scale level (no bands), the
    artists' edges within the palette's reach."""
    from cellshape.output import animation, frames, rundata

    run = rundata.load(no_gif_run)
    path, n, _ = animation.write_animation(run, tmp_path / "a.gif", progress=False)
    stored = _gif_frames(path)
    assert n == len(stored) == run.n_out
    r = frames.FrameRenderer(run)
    (_, rows, cols, *_), = r.samplers
    for k in (0, 1, 5, run.n_out - 1):
        drawn = np.asarray(r.render(k))[..., :3].astype(int)
        diff = np.abs(stored[k] - drawn).max(axis=-1)
        assert (diff == 0).mean() > 0.95 and diff.mean() < 1.0, k
        corner = diff[rows.start:rows.start + 40, cols.start:cols.start + 40]
        assert (corner == 0).all(), k                  # the field alone: exact
        assert len(np.unique(drawn[rows, cols].reshape(-1, 3), axis=0)) > 20   # a scale shown


def test_time_label_changes_with_the_frame(no_gif_run):
    from cellshape.output import frames, rundata

    r = frames.FrameRenderer(rundata.load(no_gif_run))
    lab = r.label
    box = (slice(lab.anchor[1] - 20, lab.anchor[1] + 5), slice(lab.anchor[0] - 60, lab.anchor[0] + 60))
    a = np.asarray(r.render(1))[box][..., :3].astype(int).copy()
    b = np.asarray(r.render(9))[box][..., :3].astype(int)
    assert a.min() < 80 and b.min() < 80               # dark text on white
    assert (np.abs(a - b).max(axis=-1) > 60).sum() > 10      # "0.10" against "0.90"


def test_gif_drawn_by_worker_processes_equals_one_process(tmp_path):
    out = tmp_path / "tc"
    assert main(["run", str(ROOT / "scenarios/two_cell_contact.yaml"), "--out", str(out),
                 "--set", "time.dt=0.1", "--set", "time.output_every=1",
                 "--set", "time.t_end=4.5", "--no-gif", "-q"]) == 0
    from cellshape.output import animation, rundata

    run = rundata.load(out)
    assert run.n_out >= 40 and animation._workers(run.n_out, 2) == 2
    one, n1, _ = animation.write_animation(run, tmp_path / "one.gif", workers=1, progress=False)
    two, n2, _ = animation.write_animation(run, tmp_path / "two.gif", workers=2, progress=False)
    a, b = _gif_frames(one), _gif_frames(two)
    assert n1 == n2 == len(a) == len(b) == run.n_out
    for k in range(len(a)):
        assert (a[k] == b[k]).all(), k


def test_vtk_pvd_references_eps_and_cell_polygons(tmp_path):
    import meshio

    out = tmp_path / "vtk"
    assert main(["run", str(ROOT / "scenarios/two_cell_contact.yaml"), "--out", str(out),
                 "--set", "time.t_end=1", "--vtk", "--vtk-every", "5", "--no-gif", "-q"]) == 0
    datasets = ET.parse(out / "fields.pvd").getroot().iter("DataSet")
    by_part = {}
    for d in datasets:
        by_part.setdefault(d.get("part"), []).append((float(d.get("timestep")), d.get("file")))
    assert [t for t, _ in by_part["0"]] == pytest.approx([0.0, 0.5, 1.0])
    for t, name in by_part["0"]:
        m = meshio.read(out / name)
        assert m.point_data["eps"].shape == (len(m.points), 9)
        assert m.cell_data["eps"][0].shape == (len(m.cells[0].data), 9)
    assert np.abs(meshio.read(out / by_part["0"][-1][1]).point_data["eps"]).max() > 0
    for t, name in by_part["1"]:
        cells = meshio.read(out / name)
        assert [b.type for b in cells.cells] == ["polygon"]
        assert cells.cells[0].data.shape == (2, 40)
        assert cells.cell_data["cell"][0].tolist() == [0, 1]
        assert cells.cell_data["phenotype"][0].tolist() == [0, 0]
        assert 0.9 < cells.cell_data["csi"][0].min() <= 1.0


def test_vtk_walls_of_a_channel(tmp_path):
    import meshio

    out = tmp_path / "snb"
    assert main(["run", str(ROOT / "scenarios/microtube_snb10.yaml"), "--out", str(out),
                 "--set", "time.t_end=0.14", "--vtk", "--no-gif", "-q"]) == 0
    files = {d.get("part"): d.get("file") for d in ET.parse(out / "fields.pvd").getroot().iter("DataSet")}
    walls = meshio.read(out / files["2"])
    ys = np.unique(walls.points[:, 1].round(6))
    assert len(ys) == 4                # y_axis +- 15/2 and +- 3.3/2
    assert (out / "transit.png").is_file() and (out / "shapes.png").is_file()


def test_run_of_a_monte_carlo_file_names_the_right_command(tmp_path):
    proc = _cli("run", "scenarios/mak2013_snb10.yaml", "--out", str(tmp_path / "D"))
    assert proc.returncode == 2
    assert "cellshape montecarlo" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "D").exists()
    proc = _cli("check", "scenarios/mak2013_snb10.yaml")
    assert proc.returncode == 0, proc.stderr
    assert "Monte Carlo" in proc.stdout


def test_verbose_after_the_subcommand_without_scikit_fem_info(tmp_path):
    proc = _cli("run", "scenarios/two_cell_contact.yaml", "-v", "--out", str(tmp_path / "v"),
                "--set", "signal.sources[0].engulf=true", "--set", "time.dt=0.1",  # logs the engulfment
                "--set", "time.output_every=1", "--set", "time.t_end=0.2", "--no-gif", "-q")
    assert proc.returncode == 0, proc.stderr
    assert "INFO cellshape" in proc.stderr
    assert "skfem" not in proc.stderr


def test_overrides_recorded_in_the_runs_scenario_file(no_gif_run):
    text = (no_gif_run / "scenario.yaml").read_text()
    assert re.search(r"^# --set overrides applied: time\.t_end=1$", text, re.M)
    again = scenario.load(no_gif_run / "scenario.yaml")
    assert again.time.t_end == 1


def test_explain_gives_every_physical_key_a_unit():
    proc = _cli("check", "--explain", "scenarios/migration.yaml")
    assert proc.returncode == 0, proc.stderr
    numeric = re.compile(r"^\s*(- )?\w+: (-?[0-9.e+-]+|\[[-0-9., e+]+\])(\s|$)")
    lines = [ln for ln in proc.stdout.splitlines() if numeric.match(ln)]
    assert len(lines) > 40
    for line in lines:
        assert re.search(r"\[[^\]]+\]$", line), line
    assert scenario.loads(proc.stdout) == scenario.load(ROOT / "scenarios/migration.yaml")


def test_many_cells_get_distinct_colours():
    from cellshape.output.plotting import cell_colours

    colours = cell_colours(12)
    assert len({tuple(np.round(c, 3)) for c in colours}) == 12


def test_importing_the_figure_modules_selects_no_backend():
    code = ("import matplotlib; matplotlib.use('svg'); import cellshape.runs.runner, "
            "cellshape.output.figures, cellshape.output.animation; print(matplotlib.get_backend())")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert proc.stdout.strip() == "svg", proc.stderr


def test_readme_and_docs_name_no_file_the_repository_lacks():
    top = ("cellshape/", "tests/", "benchmarks/", "validation/", "scenarios/", "docs/")
    for doc in (ROOT / "README.md", ROOT / "docs/model.md", ROOT / "docs/usage.md"):
        text = doc.read_text()
        names = [t for t in re.findall(r"`([^`\s]+)`", text) if t.startswith(top)]
        names += re.findall(r"\]\(([^)#\s]+)\)", text)
        names += [t for t in re.findall(r"`([^`\s/]+\.md)`", text)]
        assert names, doc
        for name in names:
            base = ROOT if doc.name == "README.md" or name.startswith(top) else doc.parent
            assert (base / name.rstrip("/")).exists() or list(ROOT.glob(name)), (doc.name, name)
    table = re.findall(r"^\| `([\w.]+\.yaml)` \|", (ROOT / "README.md").read_text(), re.M)
    assert len(table) >= 5             # the shipped-scenario table was parsed
    for name in table:
        assert (ROOT / "scenarios" / name).is_file(), name
    assert "MODEL.md" not in (ROOT / "README.md").read_text()


def test_monte_carlo_plots_draw_wilson_intervals_at_p_zero(tmp_path):
    from cellshape.studies.montecarlo import plot_durations, plot_phase3

    summary = {"name": "mc", "variants": {
        "a": {"p_phase3": 0.0, "mc_error": 0.0, "n": 8, "tolerance": 0.5},
        "b": {"p_phase3": 0.5, "mc_error": 0.18, "n": 8, "tolerance": 0.5}}}
    plot_phase3(summary, tmp_path / "p.png")
    plot_durations({"a": {"1": [1.0, 2.0], "2": [1.0], "3": [], "4": [3.0]}}, tmp_path / "d.png")
    assert (tmp_path / "p.png").stat().st_size > 10_000 and (tmp_path / "d.png").is_file()


def test_plot_and_animate_leave_a_directory_a_live_run_is_writing(tmp_path, capsys):
    import json
    import os
    import platform

    out = tmp_path / "live"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({
        "kind": "cellshape run", "status": "running", "steps_planned": 10,
        "pid": os.getpid(), "host": platform.node()}))
    for command in ("plot", "animate"):
        assert main([command, str(out)]) == 2
        assert "still writing" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]


@pytest.mark.parametrize("forked", [True, False])
def test_a_figure_that_cannot_be_drawn_fails_the_run_with_its_reason(tmp_path, monkeypatch, forked):
    """Beside the animation, on an idle core, the figures are drawn by a forked process:
    its error is the run's, as when they are drawn in the run's own process."""
    from cellshape.output import figures
    from cellshape.runs import drawing, runner

    def broken(run, path, options=None):
        raise ValueError("no such axis")

    monkeypatch.setattr(figures, "csi_area", broken)
    monkeypatch.setattr(drawing, "_can_fork", lambda: forked)
    s = scenario.load(ROOT / "scenarios/two_cell_contact.yaml", ["time.t_end=0.3"])
    summary, _ = runner.run(s, tmp_path / "r", progress=False)
    assert summary["status"] == "failed"
    assert summary["reason"] == "figures: ValueError: no such axis"


def test_idle_cores_counts_this_process_as_idle(monkeypatch):
    from cellshape.output import animation

    monkeypatch.setattr(animation.os, "cpu_count", lambda: 2)
    for load, idle in [(0.1, 2), (1.0, 2), (1.6, 1), (5.5, 1)]:
        monkeypatch.setattr(animation.os, "getloadavg", lambda: (load, 0.0, 0.0))
        assert animation.idle_cores() == idle, load
    assert animation._workers(600, None) == 1 and animation._workers(600, 2) == 2
