"""Calibration (ABC-SMC with pyABC): the statistics, the seeds, the file's checks, and a
toy-sized calibration of the tiny channel end to end: its files, one progress line per
population, resuming (also after SIGKILL), refusing another definition, the missing
extra."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import pytest
import yaml

from cellshape.studies.calibration import spec as calspec
from cellshape.studies.calibration import statistics as st
from cellshape.support.errors import ScenarioError
from tiny_channel import tiny_channel

pyabc = pytest.importorskip("pyabc", reason="the calibrate extra: pip install -e '.[calibrate]'")

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
HEADER = "group,phase3,phase1_min,phase2_min,phase3_min,phase4_min\n"


def _files(tmp_path: Path, **changes) -> Path:
    """A calibration of the tiny channel's V from 6 observed transits; returns its path."""
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(tiny_channel()))
    (tmp_path / "observed.csv").write_text(HEADER + "".join(
        f"tiny,{p},{a},{b},{c},{d}\n" for p, a, b, c, d in
        [(0, 1.2, 1.5, "", 2.0), (0, 1.1, 1.6, "", 2.1), (1, 1.3, 1.4, 0.5, 2.2),
         (0, 1.2, 1.5, "", 2.0), (0, 1.0, 1.7, "", 1.9), (0, 1.2, 1.6, "", 2.0)]))
    cal = {"name": "toy", "base": "tiny.yaml", "seed": 5,
           "parameters": {"motility.V": {"uniform": [4, 8]}}, "observed": "observed.csv",
           "transits_per_particle": 2, "population": 4, "max_populations": 2,
           "predictive": 2, "truth": {"motility.V": 6}}
    cal.update(changes)
    path = tmp_path / "cal.yaml"
    path.write_text(yaml.safe_dump(cal))
    return path


def _calibrate(path: Path, out: Path, *extra, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cellshape", "calibrate", str(path), "--out",
                           str(out), "--workers", "1", *extra], capture_output=True, text=True,
                          env=ENV, timeout=600, **kw)


# ---------------------------------------------------------------------------------------
# Statistics and seeds

def test_the_built_in_statistics_of_a_table_computed_by_hand():
    rows = [st.simulated_row("g", {"phase3": True, "phase_durations": {"1": 1.0, "2": 2.0,
                                                                        "3": 4.0, "4": 1.0}}),
            st.simulated_row("g", {"phase3": False, "phase_durations": {"1": 3.0, "2": 2.0,
                                                                         "3": None, "4": 1.0}})]
    out = st.built_in(("phase3", "phase_durations"))(st.table(rows))
    assert out["g:p_phase3"] == 0.5
    # phase 3: 4 min and 0 min (did not occur): quartiles of [0, 4]
    assert (out["g:phase3_q25"], out["g:phase3_q50"], out["g:phase3_q75"]) == (1.0, 2.0, 3.0)
    assert out["g:phase1_q50"] == 2.0 and out["g:phase2_q75"] == 2.0
    assert rows[0]["transit_min"] == 8.0 and math.isnan(rows[1]["phase3_min"])


def test_observed_and_simulated_transits_are_summarised_alike(tmp_path):
    path = tmp_path / "o.csv"
    path.write_text(HEADER + "a,1,1,2,4,1\na,0,3,2,,1\n")
    from cellshape.studies.montecarlo import observed

    table = st.observed_table(observed.read(path))
    simulated = st.table([st.simulated_row("a", {"phase3": True, "phase_durations":
                                                 {"1": 1, "2": 2, "3": 4, "4": 1}}),
                          st.simulated_row("a", {"phase3": False, "phase_durations":
                                                 {"1": 3, "2": 2, "4": 1}})])
    f = st.built_in(st.BUILT_IN)
    assert f(table) == f(simulated)


def test_a_measured_phase_3_without_a_duration_is_left_out_not_counted_as_zero(tmp_path):
    path = tmp_path / "o.csv"
    path.write_text(HEADER + "a,1,1,2,,1\na,1,1,2,3,1\n")
    from cellshape.studies.montecarlo import observed

    out = st.built_in(("phase_durations",))(st.observed_table(observed.read(path)))
    assert out["a:phase3_q25"] == out["a:phase3_q75"] == 3.0


def test_transit_seeds_depend_on_the_values_the_group_the_index_and_the_salt(tmp_path):
    cal = calspec.load(_files(tmp_path))
    g = cal.groups[0]
    a = calspec.transit(cal, g, {"motility.V": 5.0}, 0)
    assert a == calspec.transit(cal, g, {"motility.V": 5.0}, 0)          # reproducible
    seeds = {calspec.transit(cal, g, {"motility.V": v}, i, salt)[1]
             for v in (5.0, 5.000001) for i in (0, 1) for salt in (0, 1)}
    assert len(seeds) == 8
    assert a[0]["motility"]["V"] == 5.0


# ---------------------------------------------------------------------------------------
# The file's checks

@pytest.mark.parametrize("changes, where", [
    ({"parameters": {"motility.nope": {"uniform": [1, 2]}}}, "parameters.motility.nope"),
    ({"parameters": {"motility.V": {"fixed": [5]}}}, "parameters.motility.V.fixed"),
    ({"parameters": {"motility.V": {"uniform": [-5, 8]}}}, "parameters.motility.V.uniform"),
    ({"observed": {"summaries": {"tiny": {"p_phase3": {"value": 0.2, "se": 0}}}}},
     "observed.summaries.tiny.p_phase3"),
    ({"observed": "missing.csv"}, "missing.csv"),
    ({"statistics": ["phase5"]}, "statistics"),
    ({"truth": {"motility.sigma_rw": 1}}, "truth.motility.sigma_rw"),
    ({"transits_per_particle": 0}, "transits_per_particle"),
])
def test_a_bad_calibration_file_is_one_line_naming_the_key(tmp_path, changes, where):
    with pytest.raises(ScenarioError) as err:
        calspec.load(_files(tmp_path, **changes))
    assert where in str(err.value) and "\n" not in str(err.value)


def test_a_monte_carlo_base_needs_observed_data_for_each_fitted_variant(tmp_path):
    _files(tmp_path)
    (tmp_path / "mc.yaml").write_text(yaml.safe_dump({
        "base": "tiny.yaml", "samples": 2,
        "parameters": {"channel.mu_f": {"uniform": [0.03, 0.06]}},
        "variants": {"tiny": {"set": {"motility.V": 6}}, "other": {"set": {"motility.V": 7}}}}))
    with pytest.raises(ScenarioError, match="none for other"):
        calspec.load(_files(tmp_path, base="mc.yaml", truth=None, parameters={
            "motility.sigma_rw": {"uniform": [0.5, 1.5]}}))
    cal = calspec.load(_files(tmp_path, base="mc.yaml", variants=["tiny"], truth=None,
                              parameters={"motility.sigma_rw": {"uniform": [0.5, 1.5]}}))
    (g,) = cal.groups
    assert g.name == "tiny" and set(g.draws) == {"channel.mu_f"}
    data, _ = calspec.transit(cal, g, {"motility.sigma_rw": 1.0}, 0)
    assert 0.03 <= data["channel"]["mu_f"] <= 0.06 and data["motility"]["V"] == 6


def test_users_statistics_come_from_a_module_beside_the_file(tmp_path):
    (tmp_path / "mystats.py").write_text(
        "def summary(t):\n    return {'mean_phase1': float(t['phase1_min'].mean())}\n")
    cal = calspec.load(_files(tmp_path, statistics="mystats:summary"))
    assert cal.observed_statistics == {"mean_phase1": pytest.approx(7.0 / 6)}
    with pytest.raises(ScenarioError, match="statistics"):
        calspec.load(_files(tmp_path, statistics="mystats:absent"))


# ---------------------------------------------------------------------------------------
# A toy calibration end to end (the tiny channel, 4 particles, 2 transits each)

@pytest.mark.slow
def test_a_toy_calibration_writes_its_posterior_and_resumes(tmp_path):
    path = _files(tmp_path, max_populations=1)
    out = tmp_path / "out"
    r = _calibrate(path, out)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("population ")]
    assert len(lines) == 1 and lines[0].startswith("population 1/1: epsilon "), r.stderr
    for name in ("calibration.json", "history.db", "posterior.csv", "summary.json",
                 "posterior.png", "predictive.png", "predictive.csv"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    v = summary["parameters"]["motility.V"]
    assert 4 <= v["ci90"][0] <= v["ci50"][0] <= v["median"] <= v["ci50"][1] <= v["ci90"][1] <= 8
    assert summary["status"] == "completed" and len(summary["populations"]) == 1
    import pandas as pd

    post = pd.read_csv(out / "posterior.csv")
    assert len(post) == 4 and post["weight"].sum() == pytest.approx(1.0)
    import cellshape

    c = cellshape.open_calibration(out)                  # the Python API reads the same files
    assert c.posterior.equals(post) and c.history.max_t == 0
    assert c.summary["parameters"]["motility.V"] == v
    assert set(c.predictive["draw"]) == {0, 1}
    first = summary["populations"][0]
    # a larger budget continues the same history: population 1 is kept, population 2 added
    path2 = _files(tmp_path, max_populations=2)
    r = _calibrate(path2, out, "-q")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["populations"]) == 2 and summary["populations"][0] == first
    # another definition into the same directory: refused, nothing changed
    before = (out / "summary.json").read_bytes()
    r = _calibrate(_files(tmp_path, parameters={"motility.V": {"uniform": [4, 9]}}), out)
    assert r.returncode == 2 and "another definition" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert (out / "summary.json").read_bytes() == before


@pytest.mark.slow
def test_a_calibration_killed_mid_population_resumes_and_finishes(tmp_path):
    path = _files(tmp_path, max_populations=3, transits_per_particle=3, predictive=0)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "cellshape", "calibrate", str(path), "--out",
                          str(out), "--workers", "1", "--no-plots"], stderr=subprocess.PIPE,
                         stdout=subprocess.DEVNULL, text=True, env=ENV, start_new_session=True)
    deadline = time.monotonic() + 300
    for line in p.stderr:
        if line.startswith("population 1/3"):
            break
        assert time.monotonic() < deadline
    history = pyabc.History(f"sqlite:///{out / 'history.db'}")
    while (history.max_t if history.max_t is not None else -1) < 0:   # population 1 stored
        assert time.monotonic() < deadline
        time.sleep(0.02)
    os.killpg(p.pid, signal.SIGKILL)                 # in population 2 (ms after 1)
    p.wait(30)
    assert history.max_t == 0                        # population 1 stored, 2 not
    r = _calibrate(path, out, "--no-plots")
    assert r.returncode == 0, r.stderr
    assert "resuming after population 1 of 3" in r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [p["population"] for p in summary["populations"]] == [1, 2, 3]


def test_aggregate_observations_are_fitted_with_their_standard_errors(tmp_path):
    path = _files(tmp_path, observed={"summaries": {"tiny": {"p_phase3": {"value": 0.3,
                                                                          "se": 0.1}}}},
                  max_populations=1, predictive=2)
    cal = calspec.load(path)
    assert cal.observed_statistics == {"tiny:p_phase3": 0.3}
    assert cal.standard_errors == {"tiny:p_phase3": 0.1}
    from cellshape.studies.calibration.engine import _distance

    d = _distance(pyabc, cal)
    assert type(d) is pyabc.PNormDistance                # not adaptive: the errors are known
    d.initialize(t=0, get_sample=lambda: None, x_0=cal.observed_statistics, total_sims=0)
    assert d({"tiny:p_phase3": 0.5, "failed_transits": 3}, cal.observed_statistics, t=0) \
        == pytest.approx(2.0)                            # (0.5 - 0.3) / 0.1


def test_without_the_extra_calibrate_is_one_line_naming_it(tmp_path):
    path = _files(tmp_path)
    code = ("import sys; sys.modules['pyabc'] = None; from cellshape.cli import console; "
            f"sys.argv = ['cellshape', 'calibrate', {str(path)!r}]; console()")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV,
                       timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and ".[calibrate]" in r.stderr


@pytest.mark.slow
def test_the_coverage_study_runs_at_toy_size(tmp_path):
    """validation/calibration/coverage_study.py end to end on the tiny channel: two data
    sets, each calibrated through `calibration.run`, and the coverage table."""
    path = _files(tmp_path, max_populations=1, predictive=0, truth=None)
    script = Path(__file__).resolve().parents[1] / "validation" / "calibration" / "coverage_study.py"
    out = tmp_path / "coverage"
    r = subprocess.run([sys.executable, str(script), "--file", str(path), "--datasets", "2",
                        "--workers", "1", "--out", str(out)], capture_output=True, text=True,
                       env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr
    report = json.loads((out / "coverage.json").read_text())
    assert report["datasets"] == 2 and (out / "coverage.png").is_file()
    e = report["parameters"]["motility.V"]
    assert 0 <= e["in_ci50"] <= e["in_ci90"] <= 2
    details = report["datasets_detail"]
    assert details[0]["motility.V"]["truth"] != details[1]["motility.V"]["truth"]
    for d in details:
        v = d["motility.V"]
        assert v["in_ci90"] == (v["ci90"][0] <= v["truth"] <= v["ci90"][1])


@pytest.mark.parametrize("spec", [{"uniform": [6, 20]}, {"normal": {"mean": 1, "sd": 0.2}},
                                  {"lognormal": {"mean": 0.1, "sd": 0.5}}])
def test_pyabc_priors_and_the_plotted_priors_are_the_same_distribution(spec):
    from cellshape.studies.calibration.spec import rv_spec, scipy_rv
    from cellshape.studies.montecarlo.distributions import Distribution

    dist = Distribution.parse(spec, "<test>", "p")
    name, args, kwargs = rv_spec(dist)
    rv = pyabc.RV(name, *args, **kwargs)
    x = np.linspace(0.5, 19.5, 39)
    assert np.allclose([rv.pdf(v) for v in x], scipy_rv(dist).pdf(x))
    if dist.kind == "uniform":
        assert scipy_rv(dist).pdf(5.9) == 0 and scipy_rv(dist).pdf(6.1) == pytest.approx(1 / 14)
