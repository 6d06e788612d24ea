"""Nothing a user made is destroyed, and a signal ends any command at once.

`run` replaces a run directory only with --overwrite, and then removes exactly the files
cellshape commands wrote there (the manifest); `plot` and `animate` stage their files and
rename them, never through a symlink and never outside DIR; SIGTERM/SIGINT end `run`,
`plot` and `animate` within 1 s with exit 130, no temporary file and a consistent
directory (see docs/guarantees.md).
"""
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cellshape.cli import main
from cellshape.output.csvrows import read_timeseries
from tiny_channel import tiny_channel

ROOT = Path(__file__).parent.parent
TWO_CELLS = str(ROOT / "scenarios/two_cell_contact.yaml")
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
STAGING = ".cellshape-tmp"
#: 121 output times: `animate` draws for seconds, `run` draws its figures for seconds
LONG = ["--set", "time.t_end=3", "--set", "time.output_every=1"]


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "cellshape", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env=ENV)


def _start(*args):
    return subprocess.Popen([sys.executable, "-m", "cellshape", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=ENV)


def _wait_for(predicate, what, proc, timeout=300):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        if proc.poll() is not None:
            pytest.fail(f"the command ended (exit {proc.returncode}) before {what}: "
                        f"{proc.stderr.read()}")
        time.sleep(0.01)
    pytest.fail(f"{what} within {timeout} s")


def _signal_and_wait(proc, sig) -> float:
    """Send `sig`; the seconds until the process has ended."""
    sent = time.monotonic()
    proc.send_signal(sig)
    proc.wait(timeout=60)
    return time.monotonic() - sent


def _one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def _tree(path: Path) -> dict:
    """Every entry under `path` (not following symlinks): name -> bytes, link or dir."""
    out = {}
    for p in sorted(path.rglob("*")):
        rel = str(p.relative_to(path))
        if p.is_symlink():
            out[rel] = ("link", os.readlink(p))
        elif p.is_dir():
            out[rel] = ("dir",)
        else:
            out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def _no_temporary(out: Path) -> None:
    assert not (out / STAGING).exists()
    assert not [p for p in out.rglob("*") if ".tmp" in p.name], sorted(out.rglob("*"))


def _consistent(out: Path, status: str) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == status, summary
    series = read_timeseries(out / "timeseries.csv")
    arrays = np.load(out / "cells.npz")
    n_cells = len([k for k in arrays.files if k.startswith("cell")])
    assert len(series["t"]) == n_cells * len(arrays["t"])
    assert np.array_equal(np.unique(series["t"]), arrays["t"])
    _no_temporary(out)
    return summary


@pytest.fixture(scope="module")
def long_run(tmp_path_factory):
    """A completed --no-gif run of 121 output times, with its figures."""
    out = tmp_path_factory.mktemp("runs") / "long"
    assert main(["run", TWO_CELLS, "--out", str(out), *LONG, "--no-gif", "-q"]) == 0
    return out


@pytest.fixture
def a_run(long_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(long_run, out, symlinks=True)
    return out


# ------------------------------------------------------------------ run --overwrite
def test_a_run_over_a_completed_run_is_refused_naming_overwrite(a_run, capsys):
    before = _tree(a_run)
    code = main(["run", TWO_CELLS, "--out", str(a_run), "--set", "time.t_end=0.5", "-q"])
    assert code == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"cellshape: error: {a_run}: holds a cellshape run (completed)")
    assert "--overwrite" in line
    assert _tree(a_run) == before                    # byte-identical, no lock file added


def test_overwrite_removes_every_file_cellshape_wrote_and_keeps_the_users(a_run, capsys):
    assert main(["animate", str(a_run), "--file", "old.webp", "--every", "20", "-q"]) == 0
    assert main(["animate", str(a_run), "--every", "20", "-q"]) == 0      # animation.gif
    assert (a_run / "old.webp").is_file() and (a_run / "animation.gif").is_file()
    (a_run / "notes.txt").write_text("the user's own file\n")
    (a_run / "mine").mkdir()
    (a_run / "mine" / "data.csv").write_text("1,2\n")
    old_csv = (a_run / "timeseries.csv").read_bytes()
    code = main(["run", TWO_CELLS, "--out", str(a_run), "--set", "time.t_end=0.3", "--no-gif",
                 "-q", "--overwrite"])
    assert code == 0, capsys.readouterr().err
    names = sorted(p.name for p in a_run.iterdir())
    assert names == [".cellshape-manifest", ".cellshape.lock", "cells.npz", "csi_area.png",
                     "mine", "notes.txt", "scenario.yaml", "shapes.png", "snapshots",
                     "summary.json", "timeseries.csv", "wound_area.png"]
    assert (a_run / "notes.txt").read_text() == "the user's own file\n"
    assert (a_run / "mine" / "data.csv").read_text() == "1,2\n"
    assert (a_run / "timeseries.csv").read_bytes() != old_csv
    summary = _consistent(a_run, "completed")
    assert summary["steps"] == 12 and len(np.load(a_run / "cells.npz")["t"]) == 4


def test_overwrite_of_a_directory_without_a_manifest_keeps_unknown_files(a_run):
    """A run directory written before the manifest existed: the files a run writes go."""
    (a_run / ".cellshape-manifest").unlink()
    (a_run / "notes.txt").write_text("mine\n")
    assert main(["run", TWO_CELLS, "--out", str(a_run), "--set", "time.t_end=0.3", "--no-gif",
                 "-q", "--overwrite"]) == 0
    assert (a_run / "notes.txt").read_text() == "mine\n"
    _consistent(a_run, "completed")


def test_a_tampered_manifest_names_nothing_outside_the_directory(a_run, tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("precious\n")
    (a_run / ".cellshape-manifest").write_text(json.dumps({
        "kind": "cellshape manifest",
        "entries": ["cells.npz", "../outside.txt", str(outside), "..", ".", "a/b"]}))
    assert main(["run", TWO_CELLS, "--out", str(a_run), "--set", "time.t_end=0.3", "--no-gif",
                 "-q", "--overwrite"]) == 0
    assert outside.read_text() == "precious\n"
    assert a_run.is_dir()
    _consistent(a_run, "completed")


# ------------------------------------------------------------------ plot / animate
TEMPORARY_NAMES = ["shapes.tmp.png", "csi_area.tmp.png", "wound_area.tmp.png",
                   "animation.tmp.gif", "shapes.png.tmp", "animation.gif.tmp",
                   ".cellshape-manifest.tmp", "shapes.png", "animation.gif"]


def test_symlinks_planted_at_the_temporary_names_are_not_followed(a_run, tmp_path):
    victims = tmp_path / "victims"
    victims.mkdir()
    for name in TEMPORARY_NAMES:
        target = victims / f"v-{name}"
        target.write_text("precious\n")
        if os.path.lexists(a_run / name):
            (a_run / name).unlink()
        (a_run / name).symlink_to(target)
    planted = a_run / STAGING                  # a staging folder left with symlinks in it
    planted.mkdir()
    for name in TEMPORARY_NAMES:
        (planted / name).symlink_to(victims / f"v-{name}")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("precious\n")
    before = _tree(victims)
    assert main(["plot", str(a_run)]) == 0
    assert main(["animate", str(a_run), "--every", "20", "-q"]) == 0
    shutil.rmtree(a_run / STAGING, ignore_errors=True)
    (a_run / STAGING).symlink_to(elsewhere)    # the staging folder itself a symlink
    assert main(["plot", str(a_run)]) == 0
    assert main(["animate", str(a_run), "--every", "20", "-q"]) == 0
    assert _tree(victims) == before
    assert sorted(p.name for p in elsewhere.iterdir()) == ["keep.txt"]
    for name in ("shapes.png", "csi_area.png", "wound_area.png", "animation.gif"):
        assert (a_run / name).is_file() and not (a_run / name).is_symlink(), name
        assert (a_run / name).stat().st_size > 1000
    assert not (a_run / STAGING).exists()


@pytest.mark.parametrize("name", ["../x.gif", "sub/x.gif", "/tmp/cellshape-escaped-x.gif",
                                  "..", ".hidden.gif", "x.txt", "x\n.gif"])
def test_animate_writes_only_one_file_name_in_dir(a_run, capsys, name):
    before = _tree(a_run.parent)
    assert main(["animate", str(a_run), "--file", name, "-q"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("cellshape: error: --file: expected a file name in DIR")
    assert _tree(a_run.parent) == before
    assert not Path("/tmp/cellshape-escaped-x.gif").exists()


def test_animate_file_dotdot_from_the_cli_is_exit_2(a_run):
    proc = _cli("animate", str(a_run), "--file", "../x.gif", "-q")
    assert proc.returncode == 2
    assert "--file" in _one_line(proc.stderr)
    assert not (a_run.parent / "x.gif").exists()


@pytest.mark.parametrize("command,sig", [("animate", signal.SIGTERM), ("animate", signal.SIGINT),
                                         ("plot", signal.SIGTERM)])
def test_a_signal_during_plot_or_animate_exits_130_and_leaves_no_temporary_file(a_run, command,
                                                                                 sig):
    before = _tree(a_run)
    proc = _start(command, str(a_run), *(["-q"] if command == "animate" else []))
    try:
        _wait_for(lambda: (a_run / STAGING).is_dir() and any((a_run / STAGING).iterdir()),
                  f"{command} staged a file", proc)
        time.sleep(0.1)
        took = _signal_and_wait(proc, sig)
    finally:
        if proc.poll() is None:
            proc.kill()
    stderr = proc.stderr.read()
    assert proc.returncode == 130, stderr
    assert _one_line(stderr) == "cellshape: interrupted"
    assert took < 1.0
    _no_temporary(a_run)
    after = _tree(a_run)
    after.pop(".cellshape.lock")
    before.pop(".cellshape.lock", None)
    assert after == before                      # nothing new, nothing replaced, no GIF


# ------------------------------------------------------------------ run: signals
def test_sigterm_half_a_second_after_the_time_series_appears_exits_130_within_1s(tmp_path):
    out = tmp_path / "run"
    proc = _start("run", TWO_CELLS, "--out", str(out), *LONG, "-q")
    try:
        _wait_for(lambda: (out / "timeseries.csv").exists(), "timeseries.csv in DIR", proc)
        time.sleep(0.5)
        took = _signal_and_wait(proc, signal.SIGTERM)
    finally:
        if proc.poll() is None:
            proc.kill()
    stderr = proc.stderr.read()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert took < 1.0
    summary = _consistent(out, "interrupted")
    assert summary["steps"] == summary["steps_planned"] == 120
    assert summary["reason"].startswith("interrupted by signal")
    status = _cli("status", str(out))
    assert status.returncode == 1
    assert status.stdout.startswith(f"{out}: interrupted")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_during_the_deletion_of_a_replaced_run_stops_at_once(a_run, sig):
    """The old run's files are moved aside, then deleted: a signal there exits 130 and the
    directory is the new run's, interrupted, with the rest of the old one in the trash."""
    for k in range(20000):                        # many files: a deletion of a second or more
        (a_run / "snapshots" / f"old_{k:05d}.npy").write_bytes(b"x")
    proc = _start("run", TWO_CELLS, "--out", str(a_run), "--set", "time.t_end=0.5", "-q",
                  "--overwrite")
    try:
        _wait_for(lambda: (a_run / ".cellshape-trash").exists(), "the old run moved aside",
                  proc)
        took = _signal_and_wait(proc, sig)
    finally:
        if proc.poll() is None:
            proc.kill()
    stderr = proc.stderr.read()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert took < 1.0
    summary = json.loads((a_run / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["steps_planned"] == 20
    assert not (a_run / "cells.npz").exists() or _consistent(a_run, "interrupted")
    assert not (a_run / "snapshots").exists() or not list((a_run / "snapshots").glob("old_*"))
    again = _cli("run", TWO_CELLS, "--out", str(a_run), "--set", "time.t_end=0.3", "--no-gif",
                 "-q", "--overwrite")
    assert again.returncode == 0, again.stderr
    assert not (a_run / ".cellshape-trash").exists()
    _consistent(a_run, "completed")


def test_disk_full_while_plot_draws_is_one_line_exit_3_and_the_old_figures_stay(a_run, capsys,
                                                                                monkeypatch):
    import errno

    from cellshape.output import figures

    def full(fig, path, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(figures, "_save", full)        # inherited by the drawing process
    before = _tree(a_run)
    assert main(["plot", str(a_run)]) == 3
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("cellshape: error: ") and line.endswith(": No space left on device")
    after = _tree(a_run)
    after.pop(".cellshape.lock")
    before.pop(".cellshape.lock", None)
    assert after == before


# ------------------------------------------------------------------ montecarlo: signals
TINY_BASE = tiny_channel()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_during_a_monte_carlo_exits_130_within_1s_and_it_resumes(tmp_path, sig):
    import yaml

    (tmp_path / "base.yaml").write_text(yaml.safe_dump(TINY_BASE))
    (tmp_path / "mc.yaml").write_text(yaml.safe_dump({
        "name": "tiny_mc", "base": "base.yaml", "seed": 11, "samples": 400,
        "parameters": {"motility.V": {"uniform": [3, 8]}},
        "variants": {"slow": {"set": {}}}}, sort_keys=False))
    out = tmp_path / "out"
    samples = out / "samples.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "cellshape", "montecarlo",
                             str(tmp_path / "mc.yaml"), "--out", str(out), "--workers", "1",
                             "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env=ENV, start_new_session=True)
    try:
        _wait_for(lambda: samples.exists() and samples.read_bytes().count(b"\n") >= 3,
                  "3 samples streamed", proc)
        took = _signal_and_wait(proc, sig)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:     # the workers went with it
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            pytest.fail("worker processes outlived the interrupted montecarlo")
    finally:
        if proc.poll() is None:
            proc.kill()
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    stderr = proc.stderr.read()
    assert proc.returncode == 130, stderr
    assert _one_line(stderr) == "cellshape: interrupted"
    assert took < 1.0
    lines = samples.read_text().splitlines()
    assert len(lines) >= 3 and all(json.loads(line)["variant"] == "slow" for line in lines)
    assert json.loads((out / "summary.json").read_text())
    assert not list(out.glob("*.png"))            # drawn by the run that completes
    again = _cli("montecarlo", str(tmp_path / "mc.yaml"), "--out", str(out), "--workers", "1",
                 "--samples", "3", "-q")
    assert again.returncode == 0, again.stderr
    assert samples.read_text().splitlines() == lines      # resumed: nothing run again
