"""A run's directory never lies (issue 17): a transactional store of one run.

Each test is one case of the issue: an exception in a step, SIGKILL during a rerun, two
runs into one directory, planted symlinks, disk full / not a directory, a non-run
directory, a rerun's stale files, a run name with path separators, signals during the
figures and a second signal.
"""
import errno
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

from cellshape.output import manifest, rundir, files as output
from cellshape.scenario import schema as scenario
from cellshape.cli import main
from cellshape.support.errors import OutputError
from cellshape.output.csvrows import read_timeseries
from cellshape.runs.runner import run

ROOT = Path(__file__).parent.parent
TWO_CELLS = str(ROOT / "scenarios/two_cell_contact.yaml")
MIGRATION = str(ROOT / "scenarios/migration.yaml")
STAGING = ".cellshape-tmp"           # where a run writes its files before renaming them
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _cli(*args, cwd=ROOT, timeout=300):
    return subprocess.run([sys.executable, "-m", "cellshape", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=ENV)


def _start(*args):
    return subprocess.Popen([sys.executable, "-m", "cellshape", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=ENV)


def _wait_for(predicate, what, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    pytest.fail(f"{what} within {timeout} s")


def _streamed_rows(out: Path) -> int:
    part = out / STAGING / "timeseries.csv"
    try:
        return part.read_bytes().count(b"\n") - 1
    except OSError:
        return -1


def _consistent(out: Path, status: str) -> dict:
    """summary.json last and true: CSV and NPZ agree, no temporary file is left."""
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == status, summary
    series = read_timeseries(out / "timeseries.csv")
    arrays = np.load(out / "cells.npz")
    n_cells = len([k for k in arrays.files if k.startswith("cell")])
    assert len(series["t"]) == n_cells * len(arrays["t"])
    assert np.array_equal(np.unique(series["t"]), arrays["t"])
    assert not (out / STAGING).exists()
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    return summary


def _one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


BROKEN_STEP = """
import sys
from cellshape.simulation.loop import Simulation
original = Simulation.step
def broken(self):
    if self.step_index == 3:
        raise RuntimeError("injected at step 3")
    return original(self)
Simulation.step = broken
from cellshape.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_an_exception_in_a_step_is_failed_without_a_traceback(tmp_path):
    out = tmp_path / "run"
    args = ["run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=1", "--no-gif", "-q"]
    proc = subprocess.run([sys.executable, "-c", BROKEN_STEP, *args], capture_output=True,
                          text=True, timeout=300, cwd=ROOT, env=ENV)
    assert proc.returncode == 1
    assert _one_line(proc.stderr) == "cellshape: run failed: RuntimeError: injected at step 3"
    summary = _consistent(out, "failed")
    assert summary["reason"] == "RuntimeError: injected at step 3"
    assert rundir.run_status(out)[0] == "failed"
    proc = subprocess.run([sys.executable, "-c", BROKEN_STEP, "-v", *args, "--overwrite"],
                          capture_output=True,
                          text=True, timeout=300, cwd=ROOT, env=ENV)
    assert proc.returncode == 1 and "Traceback" in proc.stderr       # -v shows where


def test_the_directory_is_marked_running_before_the_first_step(tmp_path, monkeypatch):
    from cellshape.simulation.loop import Simulation

    out = tmp_path / "run"
    seen = []
    original = Simulation.step

    def look(self):
        if self.step_index == 0:
            seen.append(json.loads((out / "summary.json").read_text()))
            seen.append(sorted(p.name for p in out.iterdir()))
        return original(self)

    monkeypatch.setattr(Simulation, "step", look)
    s = scenario.load(TWO_CELLS, ["time.t_end=0.3"])
    run(s, out, seed=5, gif=False, plots=False, progress=False)
    marker, names = seen
    assert marker["status"] == "running" and marker["pid"] == os.getpid()
    assert marker["seed"] == 5 and marker["host"] and marker["started"]
    assert "timeseries.csv" not in names and "cells.npz" not in names     # only when complete
    assert _consistent(out, "completed")["pid"] == os.getpid()


def test_sigkill_during_a_rerun_over_a_completed_run_is_reported_killed(tmp_path):
    out = tmp_path / "run"
    assert _cli("run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=1", "--no-gif",
                "-q").returncode == 0
    assert _cli("status", str(out)).returncode == 0
    proc = _start("run", MIGRATION, "--out", str(out), "--set", "time.t_end=5000", "--no-gif", "-q",
                  "--overwrite")
    try:
        _wait_for(lambda: _streamed_rows(out) > 40, "the rerun streamed rows")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "running" and summary["pid"] == proc.pid      # not "completed"
    assert not (out / "timeseries.csv").exists() and not (out / "cells.npz").exists()  # no mix
    status = _cli("status", str(out))
    assert status.returncode == 1
    assert status.stdout.startswith(f"{out}: killed (summary.json says running: pid {proc.pid}")
    assert _cli("check-run", str(out)).stdout.split()[1] == "killed"
    again = _cli("run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=0.5", "--no-gif", "-q",
                 "--overwrite")
    assert again.returncode == 0
    assert "the previous run (pid" in again.stderr and "was killed" in again.stderr
    _consistent(out, "completed")


def test_a_second_run_into_a_running_directory_is_refused_and_the_first_is_intact(tmp_path):
    out = tmp_path / "run"
    first = _start("run", MIGRATION, "--out", str(out), "--set", "time.t_end=5000", "--no-gif", "-q")
    try:
        _wait_for(lambda: _streamed_rows(out) > 20, "the first run streamed rows")
        second = _cli("run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=1", "-q")
        assert second.returncode == 2
        line = _one_line(second.stderr)
        assert line == (f"cellshape: error: {out}: another cellshape run is writing to this "
                        f"directory (pid {first.pid}); choose another --out")
        assert json.loads((out / "summary.json").read_text())["pid"] == first.pid
        assert _cli("status", str(out)).stdout.startswith(f"{out}: running (pid {first.pid}")
        rows = _streamed_rows(out)
        _wait_for(lambda: _streamed_rows(out) > rows + 8, "the first run went on")
        first.send_signal(signal.SIGTERM)
        _, stderr = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 130 and "Traceback" not in stderr
    summary = _consistent(out, "interrupted")
    # the run's name lists its --set overrides (issue 18)
    assert summary["scenario"] == "migration (--set time.t_end=5000)" and summary["pid"] == first.pid
    assert set(read_timeseries(out / "timeseries.csv")["cell"]) == {0.0, 1.0, 2.0, 3.0}  # 4 cells


def test_symlinks_planted_in_the_directory_are_replaced_not_followed(tmp_path):
    out = tmp_path / "run"
    assert main(["run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=0.5", "--no-gif",
                 "-q", "--vtk"]) == 0
    victims = {}
    for name in ("timeseries.csv", "scenario.yaml", "cells.npz", "csi_area.png", "fields.pvd"):
        target = tmp_path / f"victim-{name}"
        target.write_text("precious\n")
        (out / name).unlink()
        (out / name).symlink_to(target)
        victims[name] = target
    elsewhere = tmp_path / "victim-dir"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("precious\n")
    shutil.rmtree(out / "fields")
    (out / "fields").symlink_to(elsewhere)
    (out / STAGING).symlink_to(elsewhere)     # a planted staging directory, too
    assert main(["run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=0.5", "--no-gif",
                 "-q", "--vtk", "--overwrite"]) == 0
    for name, target in victims.items():
        assert target.read_text() == "precious\n", name
        assert not (out / name).is_symlink() and (out / name).is_file()
    assert sorted(p.name for p in elsewhere.iterdir()) == ["keep.txt"]
    assert not (out / "fields").is_symlink() and len(list((out / "fields").glob("step_*.vtu"))) == 6
    _consistent(out, "completed")


def test_a_symlinked_summary_or_a_foreign_directory_is_refused_untouched(tmp_path, capsys):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("do not touch\n")
    code = main(["run", TWO_CELLS, "--out", str(foreign), "--set", "time.t_end=0.5", "-q"])
    assert code == 2
    assert _one_line(capsys.readouterr().err) == (
        f"cellshape: error: {foreign}: is not empty and not a cellshape run (no summary.json "
        "of a run; 1 entries); refusing to write into it: choose another --out")
    assert [p.name for p in foreign.iterdir()] == ["thesis.tex"]
    assert (foreign / "thesis.tex").read_text() == "do not touch\n"
    with pytest.raises(OutputError, match="not a cellshape run directory"):
        rundir.run_status(foreign)

    planted = tmp_path / "planted"
    planted.mkdir()
    real = tmp_path / "a-summary.json"
    real.write_text(json.dumps({"status": "completed", "steps_planned": 1}))
    (planted / "summary.json").symlink_to(real)
    assert main(["run", TWO_CELLS, "--out", str(planted), "--set", "time.t_end=0.5", "-q"]) == 2
    assert json.loads(real.read_text()) == {"status": "completed", "steps_planned": 1}


def test_a_rerun_replaces_the_old_files_without_stale_ones(tmp_path):
    out = tmp_path / "run"
    assert main(["run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=0.5", "-q", "--vtk"]) == 0
    assert (out / "animation.gif").is_file() and (out / "fields").is_dir()
    (out / "transit.png").write_bytes(b"an old channel run's figure")
    manifest.add(out, ["transit.png"])        # as the channel run that drew it listed it
    (out / "notes.txt").write_text("the user's own file\n")
    assert main(["run", TWO_CELLS, "--out", str(out), "--set", "time.dt=0.1", "--set", "time.output_every=1", "--set", "time.t_end=0.3",
                 "--no-gif", "-q", "--overwrite"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".cellshape-manifest", ".cellshape.lock", "cells.npz", "csi_area.png",
                     "notes.txt", "scenario.yaml", "shapes.png", "snapshots", "summary.json",
                     "timeseries.csv", "wound_area.png"]
    assert _consistent(out, "completed")["steps"] == 3


def test_a_run_name_is_one_path_component(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(Path(TWO_CELLS).read_text() + "\nname: ../../../escaped\n"
                   if "name:" not in Path(TWO_CELLS).read_text() else
                   Path(TWO_CELLS).read_text().replace("name: two_cell_contact",
                                                       "name: ../../../escaped"))
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    proc = _cli("run", str(bad), "--set", "time.t_end=0.3", "--no-gif", "-q", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (work / "results").iterdir()) == ["_.._.._escaped"]
    assert not list(tmp_path.rglob("escaped"))
    _consistent(work / "results" / "_.._.._escaped", "completed")


def test_disk_full_while_streaming_is_one_line_exit_3_and_a_failed_summary(tmp_path, monkeypatch,
                                                                             capsys):
    class FullDisk:
        def __init__(self, fh):
            self.fh, self.writes = fh, 0

        def write(self, data):
            self.writes += 1
            if self.writes > 2:
                raise OSError(errno.ENOSPC, "No space left on device")
            return self.fh.write(data)

        def __getattr__(self, name):
            return getattr(self.fh, name)

    original = output.RunWriter._open

    def opened(self, *args):
        original(self, *args)
        self._csv_file = FullDisk(self._csv_file)

    monkeypatch.setattr(output.RunWriter, "_open", opened)
    monkeypatch.setattr(output.RunWriter, "FLUSH_SECONDS", 0.0)
    out = tmp_path / "run"
    code = main(["run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=1", "-q"])
    assert code == 3
    line = _one_line(capsys.readouterr().err)
    assert line == f"cellshape: error: {out / 'timeseries.csv'}: No space left on device"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["reason"] == f"OutputError: {out / 'timeseries.csv'}: No space left on device"
    assert sorted(p.name for p in out.iterdir()) == [".cellshape-manifest", ".cellshape.lock",
                                                     "scenario.yaml", "summary.json"]
    assert rundir.run_status(out)[0] == "failed"


def test_disk_full_writing_the_arrays_leaves_no_temporary_file(tmp_path, monkeypatch, capsys):
    def full(fh, **arrays):
        fh.write(b"PK partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    out = tmp_path / "run"
    code = main(["run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=0.5", "-q"])
    assert code == 3
    assert "No space left on device" in _one_line(capsys.readouterr().err)
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"
    assert not (out / "cells.npz").exists() and not (out / "cells.npz.tmp").exists()
    assert not (out / STAGING).exists()


def test_an_output_path_through_a_file_or_without_permission_is_exit_3(tmp_path, monkeypatch,
                                                                        capsys):
    (tmp_path / "file").write_text("x")
    code = main(["run", TWO_CELLS, "--out", str(tmp_path / "file" / "run"), "-q"])
    assert code == 3
    assert _one_line(capsys.readouterr().err).endswith(": Not a directory")
    code = main(["run", TWO_CELLS, "--out", str(tmp_path / "file"), "-q"])
    assert code == 3
    assert _one_line(capsys.readouterr().err) == (f"cellshape: error: {tmp_path / 'file'}: "
                                                  "exists and is not a directory")

    def denied(self, *args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(Path, "mkdir", denied)
    code = main(["run", TWO_CELLS, "--out", str(tmp_path / "ro" / "run"), "-q"])
    assert code == 3
    assert _one_line(capsys.readouterr().err) == (f"cellshape: error: {tmp_path / 'ro' / 'run'}: "
                                                  "Permission denied")


def test_sigterm_while_the_gif_is_written_stops_at_once_and_consistently(tmp_path):
    out = tmp_path / "run"
    proc = _start("run", MIGRATION, "--out", str(out), "--set", "time.t_end=60", "-q")
    try:
        _wait_for(lambda: (out / "csi_area.png").exists() or (out / STAGING /
                                                              "csi_area.png").exists(),
                  "the plots were drawn", timeout=300)
        time.sleep(0.3)                            # inside the GIF's 600 frames
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert took < 5.0
    summary = _consistent(out, "interrupted")
    assert summary["steps"] == summary["steps_planned"] == 600
    assert summary["reason"].startswith("interrupted by signal while the figures were drawn")
    assert not (out / "animation.gif").exists() and not (out / "csi_area.png").exists()


@pytest.mark.parametrize("gap", [0.0, 0.003, 0.02, 0.2])     # s between the two signals
def test_a_second_sigint_stops_at_once_without_a_traceback(tmp_path, gap):
    out = tmp_path / "run"
    proc = _start("run", MIGRATION, "--out", str(out), "--set", "time.t_end=5000", "-q")
    try:
        _wait_for(lambda: _streamed_rows(out) > 40, "the run streamed rows")
        proc.send_signal(signal.SIGINT)
        time.sleep(gap)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    summary = _consistent(out, "interrupted")
    assert summary["steps"] < summary["steps_planned"]


def test_an_output_error_after_the_running_mark_records_failed(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    assert main(["run", TWO_CELLS, "--out", str(out), "--set", "time.dt=0.1", "--set", "time.output_every=1", "--set", "time.t_end=0.3",
                 "--no-gif", "-q"]) == 0

    def denied(path):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    monkeypatch.setattr(output, "_remove", denied)      # the old files cannot be removed
    assert main(["run", TWO_CELLS, "--out", str(out), "--set", "time.t_end=0.3", "-q",
                 "--overwrite"]) == 3
    assert _one_line(capsys.readouterr().err).endswith(": Permission denied")
    status, summary = rundir.run_status(out)
    assert status == "failed" and summary["reason"].startswith("OutputError: ")


def test_a_monte_carlo_name_is_one_path_component_too(tmp_path, monkeypatch):
    from cellshape.studies import montecarlo

    seen = {}

    def fake_run(mc, out, **kwargs):
        seen["out"] = out
        return {"variants": {}}

    mc_file = tmp_path / "mc.yaml"
    mc_file.write_text(Path(ROOT / "scenarios/mak2013_snb10.yaml").read_text()
                       .replace("name: mak2013_snb10", "name: ../../escaped")
                       .replace("base: microtube_snb10.yaml",
                                f"base: {ROOT / 'scenarios/microtube_snb10.yaml'}"))
    monkeypatch.setattr(montecarlo, "run", fake_run)
    assert main(["montecarlo", str(mc_file), "-q"]) == 0
    assert seen["out"] == "results/_.._escaped"
