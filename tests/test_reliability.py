"""Numerical failure and interrupted runs keep everything computed so far (issue 8)."""
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from cellshape.scenario import schema as scenario
from cellshape.output.csvrows import read_timeseries
from cellshape.runs.runner import run
from cellshape.fields.substrate import Substrate

ROOT = Path(__file__).parent.parent


def _check_partial_files(out: Path, status: str) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == status
    series = read_timeseries(out / "timeseries.csv")
    arrays = np.load(out / "cells.npz")
    n_cells = len([k for k in arrays.files if k.startswith("cell")])
    assert len(series["t"]) == n_cells * len(arrays["t"])          # CSV and NPZ agree
    assert np.array_equal(np.unique(series["t"]), arrays["t"])
    assert summary["steps"] == round(arrays["t"][-1] / summary["dt"]) or status != "completed"
    return summary


def test_nan_in_the_substrate_stops_the_run_and_keeps_its_files(tmp_path, monkeypatch):
    original = Substrate.step
    calls = {"n": 0}

    def poisoned(self, load):             # a NaN load: the solve's velocity is NaN
        calls["n"] += 1
        if calls["n"] == 7:
            load = load.copy()
            load[300] = np.nan
        return original(self, load)

    monkeypatch.setattr(Substrate, "step", poisoned)
    s = scenario.load(ROOT / "scenarios/two_cell_contact.yaml", ["time.t_end=2", "time.dt=0.1", "time.output_every=1"])
    summary, rec = run(s, tmp_path, gif=False, progress=False)
    assert summary["status"] == "failed"
    assert summary["reason"] == "the substrate velocity is not finite (NaN/inf) (step 7, t = 0.7 min)"
    saved = _check_partial_files(tmp_path, "failed")
    assert saved["reason"] == summary["reason"]
    assert len(np.load(tmp_path / "cells.npz")["t"]) == 7          # t = 0 .. 0.6 recorded


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_node_stops_the_run_before_the_fields(tmp_path, monkeypatch, bad):
    from cellshape.cells import step as cell_step
    from cellshape.fields import coupling

    original = cell_step.walled_node_step      # the node step of cells that may touch
    calls = {"n": 0}

    def poisoned(cell, *args, **kwargs):
        dx = original(cell, *args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 2 * 4 + 1:          # two cells: cell 0 of step 5
            dx[7, 1] = bad
        return dx

    located = []
    locate = coupling.locate
    monkeypatch.setattr(cell_step, "walled_node_step", poisoned)
    monkeypatch.setattr(coupling, "locate", lambda mesh, pts: located.append(np.isfinite(pts).all())
                        or locate(mesh, pts))
    s = scenario.load(ROOT / "scenarios/two_cell_contact.yaml", ["time.t_end=2", "time.dt=0.1", "time.output_every=1"])
    summary, _ = run(s, tmp_path, gif=False, plots=False, progress=False)
    assert summary["status"] == "failed"
    assert summary["reason"] == "a node position is not finite (NaN/inf) (step 5, t = 0.5 min, cell 0)"
    assert all(located)                      # no non-finite point reached the mesh
    saved = _check_partial_files(tmp_path, "failed")
    assert saved["steps"] == 4


def test_cli_reports_a_failed_run_with_exit_code_1(tmp_path, monkeypatch, capsys):
    from cellshape.cli import main

    original = Substrate.step          # infinite loads: the velocity is not finite
    monkeypatch.setattr(Substrate, "step", lambda self, load: original(self, np.full_like(load, np.inf)))
    code = main(["run", str(ROOT / "scenarios/two_cell_contact.yaml"), "--out", str(tmp_path),
                 "--set", "time.dt=0.1", "--set", "time.t_end=1", "--no-gif", "-q"])
    err = capsys.readouterr().err
    assert code == 1
    assert "run failed: the substrate velocity is not finite (NaN/inf) (step 1, t = 0.1 min)" in err
    _check_partial_files(tmp_path, "failed")


def test_sigterm_leaves_a_consistent_interrupted_result(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cellshape", "run", str(ROOT / "scenarios/migration.yaml"),
         "--out", str(out), "--set", "time.t_end=5000", "--no-gif", "-q"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        deadline = time.time() + 120
        csv = out / ".cellshape-tmp" / "timeseries.csv"    # streamed there, renamed at the end
        while time.time() < deadline:
            if csv.exists() and csv.read_text().count("\n") > 4 * 20:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the run wrote no rows in 120 s")
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert stdout.startswith("interrupted")
    assert took < 1.0                       # no figures drawn: `cellshape plot DIR` does it
    summary = _check_partial_files(out, "interrupted")
    assert 20 <= summary["steps"] < summary["steps_planned"]
    assert summary["reason"] == ("interrupted by signal (figures not drawn: `cellshape plot "
                                 "DIR` and `cellshape animate DIR` draw them)")
    assert not (out / "csi_area.png").exists()
    from cellshape.cli import main

    assert main(["plot", str(out)]) == 0
    assert (out / "csi_area.png").is_file()


def test_stiff_spring_time_step_warns_and_loads():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s = scenario.from_data({"time": {"dt": 0.25}}, "x.yaml")
    assert s.time.dt == 0.25
    messages = [str(w.message) for w in caught if issubclass(w.category, scenario.ScenarioWarning)]
    assert messages == ["x.yaml: cell_defaults.E_c: E_c * time.dt = 1.25 >= 1: the spring update "
                        "of Eq 7.12 overshoots the template each step (decaying oscillation); use a "
                        "smaller time.dt"]


def test_node_leaving_the_domain_is_a_named_failure(tmp_path):
    s = scenario.from_data({"cells": [{"centre": [6, 60]}], "motility": {"mechanism": "velocity",
                            "V": 30, "direction": [-1, 0]}, "time": {"t_end": 2}}, "edge.yaml")
    summary, _ = run(s, tmp_path, gif=False, plots=False, progress=False)
    assert summary["status"] == "failed"
    assert summary["reason"].startswith("a node left the domain (step ")
    assert summary["reason"].endswith(", cell 0)")


def test_ctrl_c_inside_an_output_write_keeps_csv_and_npz_consistent(tmp_path, monkeypatch):
    """A KeyboardInterrupt between writing an output time's CSV rows and its nodes (the
    worst moment) still leaves files that agree: the part-written time is cut off."""
    from cellshape.output import files as output

    original = output.RunWriter.record
    calls = {"n": 0}

    def interrupted_record(self, t, rows, nodes):
        calls["n"] += 1
        if calls["n"] == 6:
            self._write(rows[:1])     # the CSV rows of this output time only in part
            self.flush()              # and on disk
            raise KeyboardInterrupt
        return original(self, t, rows, nodes)

    monkeypatch.setattr(output.RunWriter, "record", interrupted_record)
    s = scenario.load(ROOT / "scenarios/two_cell_contact.yaml", ["time.t_end=2", "time.dt=0.1", "time.output_every=1"])
    summary, _ = run(s, tmp_path, gif=False, plots=False, progress=False)
    assert summary["status"] == "interrupted"
    _check_partial_files(tmp_path, "interrupted")
    assert len(np.load(tmp_path / "cells.npz")["t"]) == 5


def test_any_exception_in_a_step_is_recorded_as_failed(tmp_path, monkeypatch):
    """A RuntimeError from inside a step (a solver, a bug) must not leave `completed`."""
    from cellshape.simulation.loop import Simulation

    original = Simulation.step

    def broken(self):
        if self.step_index == 3:
            raise RuntimeError("injected at step 3")
        return original(self)

    monkeypatch.setattr(Simulation, "step", broken)
    s = scenario.load(ROOT / "scenarios/two_cell_contact.yaml", ["time.t_end=2", "time.dt=0.1", "time.output_every=1"])
    summary, _ = run(s, tmp_path, gif=False, progress=False)
    assert summary["status"] == "failed"
    assert summary["reason"] == "RuntimeError: injected at step 3"
    saved = _check_partial_files(tmp_path, "failed")
    assert saved["reason"] == summary["reason"]
