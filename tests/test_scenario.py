"""Scenario files: defaults, overrides, and one clear error for every kind of bad input."""
import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cellshape.scenario import schema as sc
from cellshape.cli import main

DATA = Path(__file__).parent / "data"
BAD = DATA / "bad"
EXPECTED = yaml.safe_load((BAD / "expected.yaml").read_text(encoding="utf-8"))
SCENARIOS = Path(__file__).parent.parent / "scenarios"


def test_every_bad_file_has_an_expectation_and_vice_versa():
    files = {p.stem for p in BAD.glob("*.yaml")} - {"expected"}
    assert files == set(EXPECTED)
    assert len(files) >= 30


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_file_gives_one_line_error_and_exit_code_2(name, capsys):
    path = BAD / f"{name}.yaml"
    code = main(["check", str(path)])
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    assert err == f"cellshape: error: {path}: {EXPECTED[name]}\n"


BAD_OVERRIDES = [
    (["signal.D=-1"], "signal.D: expected a number > 0, got -1"),
    (["motility.beta_0=abc"], "motility.beta_0: expected a number, got 'abc'"),
    (["nokey=1"], "nokey: expected one of the keys"),
    (["signal.Dx=1"], "signal.Dx: expected one of the keys enabled, D, kappa_s"),
    (["cells[3].E_c=1"], "cells[3]: expected an index below 1 (the list's length)"),
    (["cells[0].shape.R=-4"], "cells[0].shape.R: expected a number > 0, got -4"),
    (["cells[0].shape.kind=star"], "cells[0].shape.kind: expected one of 'circle', 'ellipse'"),
    (["time.dt=0"], "time.dt: expected a number > 0, got 0"),
    (["substrate.nu_s=0.5"], "substrate.nu_s: expected a Poisson ratio in (-1, 0.5), got 0.5"),
    (["signal.D"], "expected an override of the form key.path=value"),
    (["cells[x].E_c=1"], "cells[x].E_c: expected a key path like cells[1].shape.a"),
    (["time.dt.x=1"], "time.dt: expected a number, got {'x': 1}"),
    (["time=[1]"], "time: expected a mapping of time keys, got [1]"),
    (["cells[0]=3"], "cells[0]: expected a mapping of cell keys, got 3"),
    (["cell_defaults.n_nodes=2.5"], "cell_defaults.n_nodes: expected an integer, got 2.5"),
    (["seed=[1, 2]"], "seed: expected an integer, got [1, 2]"),
]


@pytest.mark.parametrize("overrides, message", BAD_OVERRIDES)
def test_bad_override_names_the_key(tmp_path, capsys, overrides, message):
    path = tmp_path / "ok.yaml"
    path.write_text("cells:\n  - centre: [60, 60]\n")
    args = ["check", str(path)]
    for o in overrides:
        args += ["--set", o]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"cellshape: error: {path}")
    assert message in err
    assert err.count("\n") == 1


def test_cli_exit_code_and_no_traceback_in_a_real_process():
    path = BAD / "negative_diffusion.yaml"
    proc = subprocess.run([sys.executable, "-m", "cellshape", "check", str(path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"cellshape: error: {path}: {EXPECTED['negative_diffusion']}"


def test_defaults_are_table_7_1():
    s = sc.from_data({})
    assert (s.substrate.E_s, s.cell_defaults.E_c, s.substrate.nu_s, s.cell_defaults.nu_c) == (100, 5, 0.49, 0.32)
    assert (s.substrate.mu_1, s.substrate.mu_2, s.substrate.alpha) == (33.783, 22.523, 0.1)
    assert (s.motility.beta_0, s.motility.mu_m, s.motility.sigma_rw) == (10, 1, 1)
    assert (s.cell_defaults.n_nodes, s.signal.kappa_s) == (40, 100)
    assert s.differentiation.target.a == pytest.approx(20 / math.sqrt(6))


def test_scenario_is_frozen():
    s = sc.from_data({})
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.seed = 3  # type: ignore[misc]


def test_overrides_apply_with_types_and_cell_defaults_resolve():
    s = sc.from_data({"cells": [{"centre": [30, 30]}, {"centre": [90, 90], "E_c": 1}]},
                     overrides=["cells[0].shape={kind: ellipse, a: 6.25, b: 4}",
                                "cell_defaults.E_c=2.5", "signal.sources=[{x: 60, y: 60}]",
                                "time.t_end=12"])
    assert isinstance(s.cells[0].shape, sc.Ellipse)
    assert s.cell_param(0, "E_c") == 2.5 and s.cell_param(1, "E_c") == 1
    assert s.signal.sources[0].k == 2.5 and s.time.t_end == 12.0


def test_dump_then_load_gives_the_same_scenario(tmp_path):
    s = sc.from_data({"name": "rt", "cells": [{"centre": [40, 40], "shape": {"kind": "hypocycloid"}}],
                      "channel": None, "wound": {"x": 60, "y": 60}})
    path = tmp_path / "s.yaml"
    path.write_text(s.dump())
    assert sc.load(path) == s


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_load(path):
    text = path.read_text()
    if text.lstrip().startswith("# montecarlo"):
        pytest.skip("Monte Carlo file")
    sc.load(path)
