"""Observed transits against a Monte Carlo: the CSV reader's one-line errors, the model-vs-data
table of summary.json, the figures, `cellshape plot` with and without the file, and that the
`observed` key leaves the variants' fingerprints (the store) alone.

The Monte Carlo is the tiny channel (tests/tiny_channel.py): 5 samples of 2 variants, run
once on a LocalCluster of 1 worker; every other run of it resumes with nothing to do.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from scipy.stats import fisher_exact, ks_2samp
from tiny_channel import tiny_channel

from cellshape.cli import main
from cellshape.support.errors import ScenarioError
from cellshape.studies.montecarlo import load, observed
from cellshape.observation.stats import wilson_interval

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = 5
MC = {"name": "tiny_observed", "base": "base.yaml", "seed": 3, "samples": SAMPLES,
      "parameters": {"motility.mu_m": {"uniform": [0.6, 1.0]}},
      "variants": {"slow": {"set": {"motility.V": 4}}, "fast": {"set": {"motility.V": 8}}}}
HEADER = "group,phase3,phase1_min,phase2_min,phase3_min,phase4_min,transit_min\n"
ROWS = ["slow,1,2.0,1.5,0.4,1.0,4.9", "slow,0,2.4,1.1,,1.2,4.7", "slow,1,1.8,1.7,0.6,0.9,5.0",
        "slow,0,2.1,,,1.1,", "fast,0,1.0,0.8,,0.7,2.5", "fast,0,1.2,0.6,,0.9,2.7",
        "MDA-MB-231,1,3.0,2.0,1.0,1.5,7.5"]


def write_csv(path: Path, rows=ROWS, header=HEADER, meta="# tolerance_um: 0.25\n") -> Path:
    path.write_text(meta + header + "".join(r + "\n" for r in rows))
    return path


def write_mc(folder: Path, extra: dict | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yaml").write_text(yaml.safe_dump(tiny_channel()))
    path = folder / "mc.yaml"
    path.write_text(yaml.safe_dump({**MC, **(extra or {})}, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A store made without observed data: (folder, mc file, output directory)."""
    folder = tmp_path_factory.mktemp("observed")
    path = write_mc(folder)
    out = folder / "out"
    assert main(["montecarlo", str(path), "--out", str(out), "--workers", "1", "-q"]) == 0
    assert "observed" not in json.loads((out / "summary.json").read_text())
    return folder, path, out


# ---------------------------------------------------------------------------------------
# The reader's errors: one line naming the file, the row and the column (exit 2)

BAD = {
    "non-numeric duration": (HEADER, ["slow,1,2.0,abc,0.4,1.0,4.9"],
                             ("row 1 (line 3), column phase2_min: expected a duration in min "
                              "(a number >= 0) or blank")),
    "phase3 of 2": (HEADER, ["slow,0,2.0,1.0,,1.0,4.0", "slow,2,2.0,1.0,,1.0,4.0"],
                    "row 2 (line 4), column phase3: expected 0 or 1"),
    "missing column": ("group,phase3,phase1_min,phase2_min,phase4_min\n", ["slow,0,1,1,1"],
                       "line 2 (header): expected a column 'phase3_min'"),
    "wrong field count": (HEADER, ["slow,0,2.0,1.0,,1.0"],
                          "row 1 (line 3): expected 7 fields (the header's), got 6"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_csv_is_one_line_naming_file_row_and_column(tmp_path, case):
    header, rows, message = BAD[case]
    bad = write_csv(tmp_path / "bad.csv", rows, header)
    with pytest.raises(ScenarioError) as err:
        observed.read(bad)
    assert str(err.value).startswith(f"{bad}: {message}"), str(err.value)
    mc = write_mc(tmp_path)
    result = subprocess.run([sys.executable, "-m", "cellshape", "montecarlo", str(mc),
                             "--observed", str(bad), "--out", str(tmp_path / "out")],
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 2, result.stderr
    assert result.stderr.splitlines() == [f"cellshape: error: {err.value}"]
    assert result.stdout == "" and not (tmp_path / "out").exists()


def test_the_observed_key_is_checked_at_load(tmp_path, capsys):
    path = write_mc(tmp_path, {"observed": "missing.csv"})
    with pytest.raises(ScenarioError, match=r"mc.yaml: observed: expected an existing CSV file "
                       r"of observed transits \(.*missing.csv not found\)"):
        load(path)
    write_csv(tmp_path / "bad.csv", ["slow,2,1,1,,1,3"])
    path = write_mc(tmp_path, {"observed": "bad.csv"})
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"cellshape: error: {tmp_path / 'bad.csv'}: row 1 (line 3), column "
                          "phase3: expected 0 or 1") and "\n" not in err
    assert load(path, observed=False).observed is None


# ---------------------------------------------------------------------------------------
# The model-vs-data table

def test_the_observed_key_keeps_the_fingerprints_and_the_store_resumes(store):
    folder, path, out = store
    before = (out / "samples.jsonl").read_bytes()
    write_csv(folder / "obs.csv")
    with_key = write_mc(folder / "keyed", {"observed": "../obs.csv", "base": "../base.yaml"})
    assert load(with_key).fingerprints == load(path).fingerprints
    assert load(with_key).observed.path == str(folder / "keyed" / "../obs.csv")
    assert main(["montecarlo", str(with_key), "--out", str(out), "--workers", "1", "-q"]) == 0
    assert (out / "samples.jsonl").read_bytes() == before          # nothing run again
    table = json.loads((out / "summary.json").read_text())["observed"]
    assert table["file"] == str((folder / "obs.csv").resolve())
    assert table["metadata"] == {"tolerance_um": "0.25"}


def test_summary_compares_each_group_with_its_variant(store, capsys):
    folder, path, out = store
    csv = write_csv(folder / "groups.csv")
    assert main(["montecarlo", str(path), "--observed", str(csv), "--out", str(out),
                 "--workers", "1", "-q"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("observed")]
    summary = json.loads((out / "summary.json").read_text())
    table = summary["observed"]
    assert table["name"] == "groups.csv" and list(table["groups"]) == ["slow", "fast", "MDA-MB-231"]
    records = [json.loads(line) for line in (out / "samples.jsonl").read_text().splitlines()]
    slow = table["groups"]["slow"]
    assert (slow["n"], slow["n_phase3"], slow["p_phase3"]) == (4, 2, 0.5)
    assert slow["wilson_95"] == pytest.approx(wilson_interval(2, 4))
    assert slow["phase_durations"]["3"] == {"n": 2, "median_min": 0.5, "q1_min": 0.45,
                                            "q3_min": 0.55}
    assert slow["phase_durations"]["2"]["n"] == 3 and slow["note"] is None
    for group in ("slow", "fast"):
        row = table["groups"][group]
        assert list(row["compared_with"]) == [group]
        model, entry = row["compared_with"][group], summary["variants"][group]
        ok = [r for r in records if r["variant"] == group and r["status"] == "completed"]
        k = sum(r["outputs"]["phase3"] for r in ok)
        assert (model["n"], model["n_phase3"], model["p_phase3"]) == (len(ok), k, entry["p_phase3"])
        assert model["wilson_95"] == pytest.approx(wilson_interval(k, len(ok)))
        expected = fisher_exact([[row["n_phase3"], row["n"] - row["n_phase3"]], [k, len(ok) - k]])
        assert model["fisher_exact"]["p_value"] == pytest.approx(expected.pvalue)
        done = [r for r in ok if r["outputs"]["transit_complete"]]
        obs_rows = [r.split(",") for r in ROWS if r.startswith(group + ",")]
        for ph in "1234":
            sim = [r["outputs"]["phase_durations"][ph] for r in done
                   if r["outputs"]["phase_durations"][ph] is not None]
            obs = [float(r[1 + int(ph)]) for r in obs_rows if r[1 + int(ph)]]
            d = model["phase_durations"][ph]
            assert d["n"] == len(sim) == entry["phase_durations"][ph]["n"]
            if len(sim) >= 2 and len(obs) >= 2:
                ks = ks_2samp(obs, sim)
                assert d["ks_2samp"] == pytest.approx({"statistic": ks.statistic,
                                                       "p_value": ks.pvalue})
            else:
                assert d["ks_2samp"] is None
    other = table["groups"]["MDA-MB-231"]
    assert other["compared_with"] == {} and other["note"] == "no variant of that name"
    assert len(lines) == 3 and lines[0].startswith("observed slow (n = 4): P(phase 3) = 0.50 "
                                                   "[0.15, 0.85] vs model slow ")
    assert "Fisher p = " in lines[0] and lines[2] == ("observed MDA-MB-231 (n = 1): P(phase 3) "
                                                      "= 1.00 [0.21, 1.00]; no variant of that name")
    for name in ("phase3_probability.png", "phase_durations.png"):
        assert (out / name).read_bytes().startswith(b"\x89PNG")


def test_a_file_without_groups_is_compared_with_every_variant(store):
    folder, path, out = store
    rows = [r.partition(",")[2] for r in ROWS]
    csv = write_csv(folder / "plain.csv", rows, HEADER.partition(",")[2], meta="")
    assert main(["montecarlo", str(path), "--observed", str(csv), "--out", str(out),
                 "--workers", "1", "-q", "--no-plots"]) == 0
    table = json.loads((out / "summary.json").read_text())["observed"]
    assert list(table["groups"]) == [observed.NO_GROUP] and table["metadata"] == {}
    row = table["groups"][observed.NO_GROUP]
    assert row["n"] == 7 and row["n_phase3"] == 3 and list(row["compared_with"]) == ["slow", "fast"]


def test_plot_redraws_with_the_recorded_file_and_without_it_when_gone(store, capsys):
    folder, path, out = store
    csv = write_csv(folder / "redraw.csv")
    assert main(["montecarlo", str(path), "--observed", str(csv), "--out", str(out),
                 "--workers", "1", "-q", "--no-plots"]) == 0
    for name in ("phase3_probability.png", "phase_durations.png"):
        (out / name).unlink(missing_ok=True)
    capsys.readouterr()
    assert main(["plot", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and (out / "phase_durations.png").is_file()
    csv.unlink()
    assert main(["plot", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [(f"cellshape: warning: {out}: figures drawn without the observed transits "
                    f"({csv}: expected the observed-transit CSV file summary.json records "
                    "(it is gone))")]
    assert (out / "phase3_probability.png").is_file()
