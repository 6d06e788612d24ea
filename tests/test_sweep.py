"""Sweeps: a Monte Carlo file's `sweep:` grid, one set of samples and one result per point."""
import gzip
import json
from pathlib import Path

import pytest

from cellshape.studies import montecarlo
from cellshape.cli import main
from cellshape.support.errors import ScenarioError

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

SWEEP = """
name: ec_sweep
base: {base}
seed: 5
samples: {samples}
set: {set}
sweep:
{sweep}
outputs: {outputs}
"""


def _file(tmp_path, sweep, *, base="microtube_snb10.yaml", samples=2,
          set_="{motility.mechanism: velocity, motility.V: 10, motility.direction: [1, 0]}",
          outputs="[phase3, phase_durations]", name="mc.yaml", extra=""):
    path = tmp_path / name
    path.write_text(SWEEP.format(base=SCENARIOS / base, samples=samples, set=set_,
                                 sweep=sweep, outputs=outputs) + extra)
    return path


def test_a_sweep_is_one_variant_per_point_with_seeds_of_its_own(tmp_path):
    three = montecarlo.load(_file(tmp_path, "  cells[0].E_c: [1, 3, 8]"))
    assert list(three.variants) == ["cells[0].E_c=1", "cells[0].E_c=3", "cells[0].E_c=8"]
    assert [v.scenario.cells[0].E_c for v in three.variants.values()] == [1, 3, 8]
    assert [v.point for v in three.variants.values()] == [{"cells[0].E_c": e} for e in (1, 3, 8)]
    four = montecarlo.load(_file(tmp_path, "  cells[0].E_c: [8, 1, 3, 5]", name="four.yaml"))
    for name in three.variants:                     # a point's samples ignore the other points
        assert three.variants[name].fingerprint == four.variants[name].fingerprint
        assert three.sample(name, 1).seed == four.sample(name, 1).seed
    seeds = {three.sample(name, 0).seed for name in three.variants}
    assert len(seeds) == 3


def test_two_keys_give_their_grid_per_variant_of_the_file(tmp_path):
    mc = montecarlo.load(_file(tmp_path, "  cells[0].E_c: [1, 8]\n  motility.V: [6, 12]",
                               set_="{motility.mechanism: velocity, motility.direction: [1, 0]}",
                               extra="variants: {a: {}, b: {set: {motility.sigma_rw: 0.5}}}\n"))
    assert len(mc.variants) == 8
    assert {v.group for v in mc.variants.values()} == {"a", "b"}
    assert "b: cells[0].E_c=8, motility.V=6" in mc.variants
    assert mc.select(["b"]) == [n for n in mc.variants if n.startswith("b: ")]


@pytest.mark.parametrize("sweep, key, message", [
    ("  cells[0].E_c: [1, -2]", "sweep.cells[0].E_c[1]", "got -2"),
    ("  cells[0].E_c: []", "sweep.cells[0].E_c", "a non-empty list"),
    ("  cells[0].E_c: [1, 1]", "sweep.cells[0].E_c", "each value once"),
    ("  cells[0].nosuch: [1]", "sweep.cells[0].nosuch", "nosuch"),
    ("  channel.mu_f: [0.03]", "sweep.channel.mu_f", "not drawn"),
])
def test_a_bad_sweep_is_one_line_at_load(tmp_path, capsys, sweep, key, message):
    path = _file(tmp_path, sweep, extra="parameters: {channel.mu_f: {uniform: [0.03, 0.06]}}\n")
    with pytest.raises(ScenarioError) as err:
        montecarlo.load(path)
    assert f"{path}: {key}: " in str(err.value) and message in str(err.value)
    assert main(["check", str(path)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"cellshape: error: {err.value}"]


@pytest.mark.slow
def test_a_migration_sweep_gives_a_value_per_point_and_a_grown_sweep_runs_only_new_points(tmp_path):
    out = tmp_path / "out"
    common = dict(base="migration.yaml", samples=2, set_="{time.t_end: 0.3}",
                  outputs="[csi_min]", extra="keep: [timeseries]\n")
    path = _file(tmp_path, "  cells[0].E_c: [1, 8]", **common)
    assert main(["montecarlo", str(path), "--out", str(out), "--workers", "1", "-q"]) == 0
    first = (out / "samples.jsonl").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sweep"]["keys"] == ["cells[0].E_c"]
    cells = len(montecarlo.load(path).variants["cells[0].E_c=1"].scenario.cells)
    for e in (1, 8):
        entry = summary["variants"][f"cells[0].E_c={e}"]
        assert entry["point"] == {"cells[0].E_c": e} and entry["n"] == 2
        assert len(entry["cell_outputs"]["csi_min"]) == cells
        assert 0 < entry["cell_outputs"]["csi_min"][0]["median"] <= 1
    assert (out / "sweep_csi_min_cell0.png").is_file()
    (out / "sweep_csi_min_cell0.png").unlink()              # plot and status on the store
    assert main(["plot", str(out)]) == 0 and (out / "sweep_csi_min_cell0.png").is_file()
    assert main(["status", str(out)]) == 0
    record = next(json.loads(line) for line in first.splitlines()
                  if json.loads(line)["variant"] == "cells[0].E_c=8" and json.loads(line)["index"] == 1)
    rerun = tmp_path / "rerun"                       # one sample alone, as a full run
    assert main(["montecarlo", str(out), "--rerun", "cells[0].E_c=8:1", "--out", str(rerun),
                 "-q", "--no-plots"]) == 0
    again = json.loads((rerun / "summary.json").read_text())
    assert again["seed"] == record["seed"]
    assert [c["csi_min"] for c in again["cells"]] == record["outputs"]["csi_min"]
    kept = out / "timeseries" / "cells[0].E_c=8" / "000001.csv.gz"     # keep: [timeseries]
    assert gzip.decompress(kept.read_bytes()) == (rerun / "timeseries.csv").read_bytes()
    assert len(list((out / "timeseries").glob("*/*.csv.gz"))) == 4

    path = _file(tmp_path, "  cells[0].E_c: [1, 8, 3]", **common)
    assert main(["montecarlo", str(path), "--out", str(out), "--workers", "1", "-q"]) == 0
    grown = (out / "samples.jsonl").read_text()
    assert grown.startswith(first)                    # nothing redone
    added = [json.loads(line) for line in grown[len(first):].splitlines()]
    assert sorted((r["variant"], r["index"]) for r in added) == [("cells[0].E_c=3", 0),
                                                                 ("cells[0].E_c=3", 1)]
