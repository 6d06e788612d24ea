"""Global sensitivity (SALib): the indices through cellshape's own table and analysis on
functions with known indices, the random walk's share, the file's checks, a small study."""
import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cellshape.cli import main
from cellshape.support.errors import ScenarioError
from cellshape.studies.montecarlo import sensitivity

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
ISHIGAMI = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-math.pi, math.pi]] * 3}


def _ishigami(x, a=7.0, b=0.1):
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def _ishigami_indices(a=7.0, b=0.1):
    """Analytic first-order and total Sobol indices of the Ishigami function."""
    v1 = 0.5 * (1 + b * math.pi ** 4 / 5) ** 2
    v2 = a ** 2 / 8
    v13 = b ** 2 * math.pi ** 8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return [v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v], v


def test_sobol_indices_of_the_ishigami_function_match_the_analytic_values():
    table, replicates = sensitivity.sample_table(ISHIGAMI, "sobol", 1024, seed=1)
    assert table.shape == (1024 * 5 + 1024, 3) and replicates == 1024
    r = sensitivity.analyse(ISHIGAMI, "sobol", table, _ishigami(table), replicates, seed=1)
    s1, st, _ = _ishigami_indices()
    for j, name in enumerate(ISHIGAMI["names"]):
        got = r["parameters"][name]
        assert abs(got["S1"] - s1[j]) <= got["S1_conf"], (name, got, s1[j])
        assert abs(got["ST"] - st[j]) <= got["ST_conf"], (name, got, st[j])
    assert r["noise_share"] == 0            # a deterministic function: its replicates agree


def test_the_noise_share_is_the_noise_variance_over_the_output_variance():
    table, replicates = sensitivity.sample_table(ISHIGAMI, "sobol", 1024, seed=2)
    rng = np.random.default_rng(0)
    sd = 2.0
    y = _ishigami(table) + rng.normal(0, sd, len(table))
    r = sensitivity.analyse(ISHIGAMI, "sobol", table, y, replicates, seed=2)
    _, _, v = _ishigami_indices()
    assert r["noise_variance"] == pytest.approx(sd ** 2, rel=0.15)
    assert r["noise_share"] == pytest.approx(sd ** 2 / (v + sd ** 2), rel=0.15)
    s1, _, _ = _ishigami_indices()
    got = r["parameters"]["x2"]                 # S1 is a fraction of the noisy variance
    assert abs(got["S1"] - s1[1] * v / (v + sd ** 2)) <= got["S1_conf"]


def test_morris_elementary_effects_of_a_linear_function():
    problem = {"num_vars": 2, "names": ["a", "b"], "bounds": [[0, 2], [0, 1]]}
    table, replicates = sensitivity.sample_table(problem, "morris", 50, seed=3)
    assert replicates == 0 and table.shape == (50 * 3, 2)
    y = 3 * table[:, 0] + 0 * table[:, 1]
    r = sensitivity.analyse(problem, "morris", table, y, 0, seed=3)
    assert r["parameters"]["a"]["mu_star"] == pytest.approx(6.0)   # 3 per unit, range 2
    assert r["parameters"]["b"]["mu_star"] == pytest.approx(0.0, abs=1e-12)


def test_a_missing_or_constant_output_is_not_analysed():
    table, rep = sensitivity.sample_table(ISHIGAMI, "sobol", 8, seed=1)
    y = _ishigami(table)
    y[3] = np.nan
    assert sensitivity.analyse(ISHIGAMI, "sobol", table, y, rep, 1) == {
        "analysed": False, "reason": f"1 of {len(y)} runs have no value"}
    assert not sensitivity.analyse(ISHIGAMI, "sobol", table, np.ones(len(y)), rep, 1)["analysed"]


FILE = """
name: sa
base: {base}
seed: 3
samples: {samples}
parameters:
{parameters}
set: {{time.t_end: 0.3}}
outputs: [csi_min]
"""


def _file(tmp_path, samples=2, parameters="  cells[0].E_c: {uniform: [1, 8]}", extra=""):
    path = tmp_path / "sa.yaml"
    path.write_text(FILE.format(base=SCENARIOS / "migration.yaml", samples=samples,
                                parameters=parameters) + extra)
    return path


@pytest.mark.parametrize("kwargs, key, expected", [
    (dict(samples=3), "samples", "a power of 2"),
    (dict(parameters="  cells[0].E_c: {normal: {mean: 3, sd: 1}}"), "parameters.cells[0].E_c",
     "a uniform range"),
    (dict(parameters="  cells[0].E_c: {uniform: [-1, 8]}"), "parameters.cells[0].E_c.uniform",
     "-1"),
    (dict(extra="method: latin\n"), "method", "one of sobol, morris"),
    (dict(extra="variants: {a: {}}\n"), "variants", "no variants or sweep"),
])
def test_a_bad_sensitivity_file_is_one_line(tmp_path, capsys, kwargs, key, expected):
    path = _file(tmp_path, **kwargs)
    with pytest.raises(ScenarioError) as err:
        sensitivity.load(path)
    assert f"{path}: {key}: " in str(err.value) and expected in str(err.value)
    assert main(["sensitivity", str(path), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"cellshape: error: {err.value}"]
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_small_study_writes_its_indices_and_resumes_without_rerunning(tmp_path, capsys):
    path = _file(tmp_path, parameters="  cells[0].E_c: {uniform: [1, 8]}\n"
                 "  motility.sigma_rw: {uniform: [0.5, 1.5]}")
    out = tmp_path / "out"
    assert main(["sensitivity", str(path), "--out", str(out), "--workers", "1", "-q"]) == 0
    study = sensitivity.load(path)
    assert len(study.table) == 2 * (2 + 2) + 2
    records = [json.loads(line) for line in (out / "samples.jsonl").read_text().splitlines()]
    assert sorted(r["index"] for r in records) == list(range(len(study.table)))
    for r in records:                     # row i of the table is sample i
        assert r["parameters"]["cells[0].E_c"] == pytest.approx(study.table[r["index"], 0])
    results = json.loads((out / "sensitivity.json").read_text())
    entry = results["outputs"]["csi_min_cell0"]
    assert entry["analysed"] and set(entry["parameters"]) == {"cells[0].E_c", "motility.sigma_rw"}
    assert "noise_share" in entry
    with open(out / "indices.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["parameter"] for r in rows if r["output"] == "csi_min_cell0"} == set(entry["parameters"])
    assert (out / "sensitivity_csi_min_cell0.png").is_file()
    before = (out / "samples.jsonl").read_bytes()
    assert main(["sensitivity", str(path), "--out", str(out), "--workers", "1", "-q"]) == 0
    assert (out / "samples.jsonl").read_bytes() == before
    assert "csi_min_cell0:" in capsys.readouterr().out
