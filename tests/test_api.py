"""The Python API (cellshape.load / run / open_run / open_montecarlo, Scenario.with_):
what a script written from the docs does, and that it checks input exactly as the CLI does."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import cellshape
from cellshape.cli import main

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = """
import cellshape
s = cellshape.load("migration", ["cells[0].E_c=2", "time.t_end=5"])   # same checks as --set
r = cellshape.run(s, out="apirun", gif=False)
print(r.timeseries.groupby("cell").csi.min())                          # a pandas DataFrame
print(cellshape.open_run("apirun").summary["status"])
try:
    cellshape.load("migration", ["time.dt=-0.1"])
except cellshape.CellshapeError as e:                                  # one line, names the key
    print(e)
"""


@pytest.mark.slow
def test_the_documented_script_runs_as_written_in_a_fresh_process(tmp_path):
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(SCRIPT)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[-2] == "completed"
    assert "time.dt: expected a number > 0, got -0.1" in lines[-1]
    assert "Traceback" not in done.stderr
    # one minimum CSI per cell of the scenario, each a shape index in (0, 1]
    table = [line.split() for line in lines if line[:1].isdigit()]
    cells = len(cellshape.load("migration").cells)
    assert [int(row[0]) for row in table] == list(range(cells))
    assert all(0 < float(row[1]) <= 1 for row in table)
    r = cellshape.open_run(tmp_path / "apirun")
    assert r.scenario.cells[0].E_c == 2 and r.scenario.time.t_end == 5
    assert r.nodes(0).shape[0] == len(r.times) and r.nodes(0).shape[2] == 2
    assert set(r.timeseries.cell) == set(range(cells))
    with pytest.raises(cellshape.ScenarioError, match="a cell index below"):
        r.nodes(cells)


def _cli_message(capsys, *args) -> str:
    assert main(["check", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cellshape: error: ")
    return err.removeprefix("cellshape: error: ")


def test_with_checks_exactly_as_set(capsys):
    expected = _cli_message(capsys, "migration", "--set", "time.dt=-0.1")
    s = cellshape.load("migration")
    for change in (lambda: s.with_(["time.dt=-0.1"]), lambda: s.with_(**{"time.dt": -0.1}),
                   lambda: cellshape.load("migration", ["time.dt=-0.1"])):
        with pytest.raises(cellshape.ScenarioError) as err:
            change()
        assert str(err.value) == expected


def test_with_changes_a_copy_and_keeps_the_original():
    s = cellshape.load("migration")
    t = s.with_(**{"cells[0].E_c": 3, "time.t_end": 7.5})
    assert (t.cells[0].E_c, t.time.t_end) == (3, 7.5)
    assert (s.cells[0].E_c, s.time.t_end) != (3, 7.5)
    assert t.with_(["cells[0].E_c=4"]).cells[0].E_c == 4     # a changed scenario changes again
    with pytest.raises(cellshape.ScenarioError, match="nosuchkey"):
        s.with_(**{"time.nosuchkey": 1})
    with pytest.raises(cellshape.ScenarioError, match="time.t_end"):
        s.with_(**{"time.t_end": object()})


def test_a_monte_carlo_file_is_named_as_one():
    with pytest.raises(cellshape.ScenarioError, match="cellshape montecarlo"):
        cellshape.load("mak2013_snb10")


def test_open_run_and_open_montecarlo_refuse_other_directories(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(cellshape.OutputError):
        cellshape.open_run(tmp_path)
    with pytest.raises(cellshape.OutputError, match="samples.jsonl"):
        cellshape.open_montecarlo(tmp_path)


def test_open_montecarlo_gives_one_row_per_stored_sample():
    store = ROOT / "validation" / "mak2013" / "results" / "n100"
    mc = cellshape.open_montecarlo(store)
    lines = [json.loads(line) for line in (store / "samples.jsonl").read_text().splitlines()
             if line.strip()]
    frame = mc.samples
    assert len(frame) == len(lines)
    assert {"variant", "index", "seed", "phase3"} <= set(frame.columns)
    ok = frame[frame.status == "completed"]          # the summary counts completed samples
    by_variant = ok.groupby("variant").phase3.mean()
    for variant, stats in mc.summary["variants"].items():
        assert by_variant[variant] == pytest.approx(stats["p_phase3"])
