"""Monte Carlo on Dask: the file format, seeds, exactly-once streamed results, summaries.

The runs use a tiny channel scenario (one R = 5 cell, a 7 um barrier, h = 6 mesh, up to
80 steps; ~0.1-0.3 s a sample) so that real Dask clusters - a LocalCluster of 1 and 2
processes, and a scheduler and a worker started as separate processes - can be compared
within the time budget.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from cellshape.studies import montecarlo as mcmod
from cellshape.cli import main
from cellshape.support.errors import OutputError
from cellshape.scenario.schema import ScenarioError
from tiny_channel import tiny_channel

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"

BASE = tiny_channel()
SAMPLES = 8
MC = {
    "name": "tiny_mc",
    "base": "base.yaml",
    "seed": 11,
    "samples": SAMPLES,
    "parameters": {"channel.mu_f": {"uniform": [0.03, 0.06]},
                   "motility.mu_m": {"uniform": [0.6, 1.0]}},
    "variants": {"slow": {"parameters": {"motility.V": {"uniform": [3, 8]}}},
                 "chemo": {"set": {"motility.mechanism": "chemotaxis"}}},
    "tolerances": [0.05, 0.1, 0.25, 0.5, 1.0],
}
TIMEOUT = 120


def write_mc(folder: Path, mc: dict | None = None, base: dict | None = None, name="mc.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yaml").write_text(yaml.safe_dump(BASE if base is None else base))
    path = folder / name
    path.write_text(yaml.safe_dump(MC if mc is None else mc, sort_keys=False))
    return path


def canonical(path: Path) -> list[dict]:
    """The samples file's records without wall times (nor the checksums, which cover
    them), sorted by (variant, index)."""
    records = [json.loads(line) for line in path.read_text().splitlines()]
    for r in records:
        r.pop("wall_time_s")
        r.pop("checksum")
    return sorted(records, key=lambda r: (r["variant"], r["index"]))


def keys(path: Path) -> list[tuple[str, int]]:
    return [(r["variant"], r["index"]) for r in map(json.loads, path.read_text().splitlines())]


def stop(proc: subprocess.Popen) -> None:
    """Terminate a process started in its own session, and everything in its group."""
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 10)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    try:
        os.killpg(proc.pid, signal.SIGKILL)       # children that outlived the leader
    except ProcessLookupError:
        pass
    proc.wait(10)


def group_gone(pgid: int, timeout: float = 20.0) -> bool:
    """Whether every process of the group has exited (SIGKILL is not instantaneous)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def start(args: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with open(log, "wb") as fh:
        return subprocess.Popen(args, cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)


# ---------------------------------------------------------------------------------------
# Fixtures: a reference run on a LocalCluster of 1 worker; a separately started cluster

@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reference")
    path = write_mc(folder)
    code = main(["montecarlo", str(path), "--out", str(folder / "out"), "--workers", "1", "-q"])
    assert code == 0
    return path, folder / "out"


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """A Dask scheduler and one worker as separate processes on 127.0.0.1."""
    folder = tmp_path_factory.mktemp("cluster")
    info = folder / "scheduler.json"
    procs = []
    try:
        procs.append(start([sys.executable, "-m", "distributed.cli.dask_scheduler",
                            "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                            "--dashboard-address", "127.0.0.1:0",
                            "--scheduler-file", str(info)], folder / "scheduler.log"))
        deadline = time.monotonic() + TIMEOUT
        while not (info.exists() and info.stat().st_size > 0):
            assert procs[0].poll() is None, (folder / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(start([sys.executable, "-m", "distributed.cli.dask_worker", address,
                            "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                            "--death-timeout", "60"], folder / "worker.log"))
        yield address
    finally:
        for p in reversed(procs):
            stop(p)


# ---------------------------------------------------------------------------------------
# Execution on Dask: the same samples whatever the cluster

def test_same_samples_on_one_and_two_local_workers_and_a_remote_scheduler(reference, scheduler, tmp_path):
    path, ref_out = reference
    ref = canonical(ref_out / "samples.jsonl")
    assert len(ref) == SAMPLES * len(MC["variants"])
    assert sorted(keys(ref_out / "samples.jsonl")) == sorted(
        (v, i) for v in MC["variants"] for i in range(SAMPLES))
    assert all(r["status"] == "completed" for r in ref)
    assert len({r["seed"] for r in ref}) == len(ref)              # every sample its own seed

    assert main(["montecarlo", str(path), "--out", str(tmp_path / "two"), "--workers", "2", "-q"]) == 0
    assert canonical(tmp_path / "two" / "samples.jsonl") == ref

    assert main(["montecarlo", str(path), "--out", str(tmp_path / "remote"),
                 "--scheduler", scheduler, "-q"]) == 0
    assert canonical(tmp_path / "remote" / "samples.jsonl") == ref


def _busy(seconds: float) -> float:
    end, x = time.perf_counter() + seconds, 0.0
    while time.perf_counter() < end:
        x += math.sqrt(x + 1.0)
    return x


def test_local_workers_keep_no_profiler_history():
    """Dask's statistical profiler (one call tree a second of work, kept for 1000 s: the
    growth of a long-lived worker) is off in the local cluster's worker processes."""
    client, cluster, n = mcmod._open_client(1, None)
    try:
        assert n == 1
        enabled = client.run(lambda: __import__("dask").config.get(
            "distributed.worker.profile.enabled"))
        assert list(enabled.values()) == [False]
        client.submit(_busy, 2.5, pure=False).result()
        history = client.run(lambda dask_worker: (len(dask_worker.profile_history),
                                                  len(dask_worker.profile_keys_history)))
        assert list(history.values()) == [(0, 0)]
    finally:
        client.close()
        cluster.close()


def test_sigkill_part_way_then_the_same_command_gives_every_sample_exactly_once(reference, tmp_path):
    path, ref_out = reference
    out = tmp_path / "out"
    samples_file = out / "samples.jsonl"
    command = [sys.executable, "-m", "cellshape", "montecarlo", str(path), "--out", str(out),
               "--workers", "1", "-q", "--no-plots"]
    proc = start(command, tmp_path / "killed.log")
    try:
        deadline = time.monotonic() + TIMEOUT
        while not (samples_file.exists() and samples_file.read_bytes().count(b"\n") >= 3):
            assert proc.poll() is None, (tmp_path / "killed.log").read_text()
            assert time.monotonic() < deadline, "no samples appeared"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        stop(proc)
    assert group_gone(proc.pid), "processes of the killed run survived"
    total = SAMPLES * len(MC["variants"])
    before = keys(samples_file)
    assert 3 <= len(before) < total, "the kill came too late to test a resume"
    assert len(set(before)) == len(before)

    again = subprocess.run(command, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                           capture_output=True, text=True, timeout=TIMEOUT)
    assert again.returncode == 0, again.stderr
    after = keys(samples_file)
    assert len(after) == len(set(after)) == total
    assert after[:len(before)] == before                 # kept, not redone
    assert canonical(samples_file) == canonical(ref_out / "samples.jsonl")


def test_torn_last_line_is_cut_away_and_redone(reference, scheduler, tmp_path):
    path, ref_out = reference
    ref_lines = (ref_out / "samples.jsonl").read_bytes().splitlines(keepends=True)
    cases = {
        "unterminated": b"".join(ref_lines[:-1]) + ref_lines[-1][: len(ref_lines[-1]) // 2],
        "zero-filled": b"".join(ref_lines[:-1]) + b"\0" * 40 + b"\n",
    }
    for name, content in cases.items():
        out = tmp_path / name
        out.mkdir()
        (out / "samples.jsonl").write_bytes(content)
        assert main(["montecarlo", str(path), "--out", str(out), "--scheduler", scheduler,
                     "-q", "--no-plots"]) == 0
        lines = (out / "samples.jsonl").read_bytes().splitlines(keepends=True)
        assert all(line.endswith(b"\n") for line in lines)
        assert lines[:-1] == ref_lines[:-1]
        assert canonical(out / "samples.jsonl") == canonical(ref_out / "samples.jsonl")


def test_a_damaged_middle_line_or_a_changed_definition_is_refused(reference, tmp_path, capsys):
    path, ref_out = reference
    lines = (ref_out / "samples.jsonl").read_bytes().splitlines(keepends=True)
    out = tmp_path / "damaged"
    out.mkdir()
    (out / "samples.jsonl").write_bytes(lines[0] + b"{not json\n" + b"".join(lines[1:]))
    assert main(["montecarlo", str(path), "--out", str(out), "-q"]) == 3     # OutputError
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "samples.jsonl: line 2: expected a JSON sample record" in err

    import fcntl                                    # a second run on the same directory

    busy = tmp_path / "busy"
    busy.mkdir()
    fd = os.open(busy / mcmod.LOCK_FILE, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        assert main(["montecarlo", str(path), "--out", str(busy), "-q"]) == 2
    finally:
        os.close(fd)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "another `cellshape montecarlo` is writing to this output directory" in err

    changed = dict(MC, parameters={"channel.mu_f": {"uniform": [0.03, 0.07]},
                                   "motility.mu_m": {"uniform": [0.6, 1.0]}})
    other = write_mc(tmp_path / "changed", changed)
    shutil.copytree(ref_out, tmp_path / "copy")
    assert main(["montecarlo", str(other), "--out", str(tmp_path / "copy"), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "same Monte Carlo definition" in err
    assert (tmp_path / "copy" / "samples.jsonl").read_bytes() == (ref_out / "samples.jsonl").read_bytes()


@pytest.mark.parametrize("field, value, expected", [
    ("index", -1, "line 1: expected an integer sample index in [0, 10000000) (got -1)"),
    ("index", "3", "line 1: expected an integer sample index in [0, 10000000) (got '3')"),
    ("index", True, "line 1: expected an integer sample index"),
    ("seed", 1.5, "line 1: expected an integer seed >= 0 (got 1.5)"),
    ("status", "fine", "line 1: expected a status, one of completed, failed, error"),
    ("outputs", [1], "line 1: expected a mapping of outputs or null"),
    ("variant", 7, "line 1: expected a variant name (got 7)"),
])
def test_a_record_of_wrong_type_or_index_is_refused_and_never_counted(reference, tmp_path,
                                                                      capsys, field, value,
                                                                      expected):
    path, ref_out = reference
    lines = (ref_out / "samples.jsonl").read_bytes().splitlines(keepends=True)
    bad = json.loads(lines[0])
    bad[field] = value
    out = tmp_path / "out"
    out.mkdir()
    content = (json.dumps(bad) + "\n").encode() + b"".join(lines)
    (out / "samples.jsonl").write_bytes(content)
    assert main(["montecarlo", str(path), "--out", str(out), "-q", "--no-plots"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err
    assert (out / "samples.jsonl").read_bytes() == content          # nothing appended
    assert not (out / "summary.json").exists()                      # nothing counted
    with pytest.raises(OutputError):
        mcmod.read_samples(out / "samples.jsonl")


def test_a_store_of_another_definition_is_refused_whole(reference, tmp_path, capsys):
    path, ref_out = reference
    renamed = dict(MC, variants={"slow": MC["variants"]["slow"],            # slow unchanged,
                                 "chemo2": MC["variants"]["chemo"]})        # chemo renamed
    other = write_mc(tmp_path / "renamed", renamed)
    shutil.copytree(ref_out, tmp_path / "copy")
    before = (tmp_path / "copy" / "samples.jsonl").read_bytes()
    assert main(["montecarlo", str(other), "--out", str(tmp_path / "copy"), "-q",
                 "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "expected samples of this Monte Carlo file's variants (slow, chemo2; got 'chemo')" in err
    assert "written by another definition" in err
    assert (tmp_path / "copy" / "samples.jsonl").read_bytes() == before    # not appended to


def test_a_killed_scheduler_gives_one_line_with_the_resume_hint(tmp_path):
    path = write_mc(tmp_path, dict(MC, samples=200))
    info, out = tmp_path / "scheduler.json", tmp_path / "out"
    procs = []
    try:
        procs.append(start([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                            "127.0.0.1", "--port", "0", "--no-dashboard",
                            "--scheduler-file", str(info)], tmp_path / "scheduler.log"))
        deadline = time.monotonic() + TIMEOUT
        while not (info.exists() and info.stat().st_size > 0):
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        procs.append(start([sys.executable, "-m", "distributed.cli.dask_worker", address,
                            "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                            "--death-timeout", "60"], tmp_path / "worker.log"))
        run = start([sys.executable, "-m", "cellshape", "montecarlo", str(path), "--out",
                     str(out), "--scheduler", address, "-q", "--no-plots"], tmp_path / "mc.log")
        procs.append(run)
        samples = out / "samples.jsonl"
        while not (samples.exists() and samples.read_bytes().count(b"\n") >= 3):
            assert run.poll() is None, (tmp_path / "mc.log").read_text()
            assert time.monotonic() < deadline, "no samples within the time budget"
            time.sleep(0.05)
        os.killpg(procs[0].pid, signal.SIGKILL)
        assert run.wait(TIMEOUT) == 1
    finally:
        for p in reversed(procs):
            stop(p)
    err = (tmp_path / "mc.log").read_text()
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "connection to the scheduler was lost" in err
    assert "re-run the same command to resume" in err
    assert len(mcmod.read_samples(samples)) >= 3                   # what finished is kept


def test_only_the_reconnect_noise_of_a_lost_scheduler_is_dropped():
    """Under load Dask's client may give up reconnecting (30 s) before the run stops: that
    message and the traceback of cancelled reconnect attempts are dropped, nothing else."""
    import asyncio
    import logging

    from cellshape.studies.montecarlo.execution import _ReconnectNoise

    def record(msg, exc=None):
        return logging.LogRecord("distributed.client", logging.ERROR, __file__, 1, msg,
                                 (30.0,), (exc, exc(), None) if exc else None)

    noise = _ReconnectNoise()
    assert not noise.filter(record("Failed to reconnect to scheduler after %.2f seconds, "
                                   "closing client"))
    assert not noise.filter(record("", asyncio.CancelledError))
    assert noise.filter(record("Worker %s failed", ValueError))
    assert noise.filter(record("something else"))


def test_failed_samples_are_recorded_once_and_the_run_goes_on(scheduler, tmp_path):
    mc = dict(MC, samples=10, variants={
        "wild": {"parameters": {"motility.V": {"normal": {"mean": 2.0, "sd": 3.0}}}}})
    path = write_mc(tmp_path, mc)
    out = tmp_path / "out"
    assert main(["montecarlo", str(path), "--out", str(out), "--scheduler", scheduler, "-q",
                 "--samples", "6", "--no-plots"]) == 0
    first = (out / "samples.jsonl").read_bytes()
    assert sorted(keys(out / "samples.jsonl")) == [("wild", i) for i in range(6)]
    assert json.loads((out / "summary.json").read_text())["variants"]["wild"]["records"] == 6
    # the file's 10 samples: the first 6 kept, 4 more added
    assert main(["montecarlo", str(path), "--out", str(out), "--scheduler", scheduler, "-q"]) == 0
    assert (out / "samples.jsonl").read_bytes().startswith(first)
    records = canonical(out / "samples.jsonl")
    assert [r["index"] for r in records] == list(range(10))
    negative = [r for r in records if r["parameters"]["motility.V"] < 0]
    assert 0 < len(negative) < 10                     # P(V < 0) = 0.25 for N(2, 3)
    for r in records:
        if r["parameters"]["motility.V"] < 0:
            assert r["status"] == "error" and r["outputs"] is None
            assert "motility.V: expected a number >= 0" in r["error"]
        else:
            assert r["status"] == "completed" and r["error"] is None
    summary = json.loads((out / "summary.json").read_text())["variants"]["wild"]
    assert summary["failures"] == len(negative)
    assert summary["n"] == 10 - len(negative)
    before = (out / "samples.jsonl").read_bytes()
    assert main(["montecarlo", str(path), "--out", str(out), "--scheduler", scheduler, "-q"]) == 0
    assert (out / "samples.jsonl").read_bytes() == before    # failures are not redone


# ---------------------------------------------------------------------------------------
# Summary: MC error, tolerance curve, duration statistics

def test_summary_matches_the_recorded_outcomes(reference):
    path, out = reference
    summary = json.loads((out / "summary.json").read_text())
    records = canonical(out / "samples.jsonl")
    tolerance = BASE["phases"]["tolerance"]
    for name, entry in summary["variants"].items():
        mine = [r for r in records if r["variant"] == name and r["status"] == "completed"]
        n = len(mine)
        p = sum(r["outputs"]["phase3"] for r in mine) / n
        assert entry["n"] == n == SAMPLES
        assert entry["tolerance"] == tolerance
        assert entry["p_phase3"] == pytest.approx(p, abs=1e-15)
        assert entry["mc_error"] == pytest.approx(math.sqrt(p * (1 - p) / n), rel=1e-12)
        # phase 3 <=> max fallback > tolerance: the curve recomputed from max_fallback
        curve = entry["phase3_vs_tolerance"]
        k = curve["tolerance"].index(tolerance)
        assert curve["p"][k] == pytest.approx(p, abs=1e-15)
        assert all(a >= b for a, b in zip(curve["p"], curve["p"][1:]))   # non-increasing
        for j, t in enumerate(curve["tolerance"]):
            q = np.mean([r["outputs"]["max_fallback"] > t for r in mine])
            assert curve["p"][j] == pytest.approx(q, abs=1e-15)
            assert curve["mc_error"][j] == pytest.approx(math.sqrt(q * (1 - q) / n), rel=1e-12)
        done = [r for r in mine if r["outputs"]["transit_complete"]]
        for ph, stats in entry["phase_durations"].items():
            d = [r["outputs"]["phase_durations"][ph] for r in done
                 if r["outputs"]["phase_durations"][ph] is not None]
            assert stats["n"] == len(d)
            if d:
                assert stats["median"] == pytest.approx(np.median(d))
                assert stats["q1"] == pytest.approx(np.percentile(d, 25))
                assert stats["mean"] == pytest.approx(np.mean(d))
    slow = summary["variants"]["slow"]
    assert 0 < slow["p_phase3"] < 1 and slow["mc_error"] > 0      # the formula is exercised
    # phase 3 is counted only for samples whose durations say it happened
    for r in records:
        assert r["outputs"]["phase3"] == (r["outputs"]["phase_durations"]["3"] is not None)
    for png in ("phase3_probability.png", "phase_durations.png", "phase3_tolerance.png"):
        assert (out / png).stat().st_size > 1000


# ---------------------------------------------------------------------------------------
# Seeds and draws (no cluster)

def test_samples_are_deterministic_per_variant_and_index(tmp_path):
    mc = mcmod.load(write_mc(tmp_path / "a"))
    a, b = mc.sample("slow", 3), mc.sample("slow", 3)
    assert a == b
    assert mc.sample("slow", 4).seed != a.seed and mc.sample("chemo", 3).seed != a.seed
    assert a.data["seed"] == a.seed
    # another variant added, the order changed: the same sample for the same (name, index)
    more = dict(MC, variants={"extra": {}, **{k: MC["variants"][k] for k in ("chemo", "slow")}})
    other = mcmod.load(write_mc(tmp_path / "b", more))
    assert other.sample("slow", 3) == a
    assert other.sample("chemo", 5) == mc.sample("chemo", 5)
    # the variant's set and the draws are applied to the sample's scenario
    c = mc.sample("chemo", 0)
    assert c.data["motility"]["mechanism"] == "chemotaxis"
    assert c.data["channel"]["mu_f"] == c.parameters["channel.mu_f"]
    assert set(c.parameters) == {"channel.mu_f", "motility.mu_m"}
    assert set(a.parameters) == {"channel.mu_f", "motility.mu_m", "motility.V"}


def test_draws_follow_their_distributions(tmp_path):
    from scipy import stats

    mc = dict(MC, variants={"d": {"parameters": {
        "motility.V": {"uniform": [6, 20]},
        "motility.beta_0": {"lognormal": {"mean": 1.0, "sd": 0.5}},
        "motility.sigma_rw": {"normal": {"mean": 1.0, "sd": 0.1}},
        "cell_defaults.n_nodes": {"fixed": [16, 20, 24]},
        "motility.mechanism": {"choice": {"values": ["chemotaxis", "velocity"], "p": [0.2, 0.8]}},
    }}})
    loaded = mcmod.load(write_mc(tmp_path, mc))
    n = 1500
    draws = [loaded.sample("d", i).parameters for i in range(n)]
    V = np.array([d["motility.V"] for d in draws])
    assert V.min() >= 6 and V.max() <= 20
    assert stats.kstest(V, stats.uniform(6, 14).cdf).pvalue > 1e-3
    beta = np.array([d["motility.beta_0"] for d in draws])
    assert stats.kstest(np.log(beta), stats.norm(1.0, 0.5).cdf).pvalue > 1e-3
    sig = np.array([d["motility.sigma_rw"] for d in draws])
    assert stats.kstest(sig, stats.norm(1.0, 0.1).cdf).pvalue > 1e-3
    assert [d["cell_defaults.n_nodes"] for d in draws[:7]] == [16, 20, 24, 16, 20, 24, 16]
    chemo = sum(d["motility.mechanism"] == "chemotaxis" for d in draws)
    assert abs(chemo / n - 0.2) < 4 * math.sqrt(0.2 * 0.8 / n)
    # parameters of one sample are independent draws: uniform V against normal sigma_rw
    assert abs(stats.spearmanr(V, sig).statistic) < 4 / math.sqrt(n)


# ---------------------------------------------------------------------------------------
# Bad Monte Carlo files: one line naming the file and the key path, exit code 2

BAD = [
    ({"parameters": {"motility.V": {"uniform": [15, 6]}}},
     "parameters.motility.V.uniform: expected a list [low, high] of two numbers with low < high, "
     "got [15, 6]"),
    ({"variants": {"v6_15": {"parameters": {"motility.V": {"uniform": [6, "fast"]}}}}},
     "variants.v6_15.parameters.motility.V.uniform: expected a list [low, high] of two numbers "
     "with low < high, got 'fast'"),
    ({"variants": {"v6_15": {"parameters": {"motility.V": {"uniform": [-5, 5]}}}}},
     "variants.v6_15.parameters.motility.V.uniform: expected a number >= 0, got -5.0"),
    ({"parameters": {"motility.Vmax": {"uniform": [1, 2]}}},
     "parameters.motility.Vmax: expected a scenario key path ('Vmax' is not one of the keys of motility:"),
    ({"parameters": {"cells[3].E_c": {"uniform": [1, 2]}}},
     "parameters.cells[3].E_c: expected a scenario key path (cells has 1 entries; index 3)"),
    ({"parameters": {"wound.x": {"uniform": [1, 2]}}},
     "parameters.wound.x: expected a key of a section the scenario has (wound is absent"),
    ({"parameters": {"motility": {"uniform": [1, 2]}}},
     "parameters.motility: expected a key path to a single value, not a section"),
    ({"parameters": {"motility.V": {"gauss": {"mean": 1, "sd": 1}}}},
     "parameters.motility.V: expected a mapping with one of uniform, normal, lognormal, fixed, choice"),
    ({"parameters": {"motility.V": 10}},
     "parameters.motility.V: expected a mapping with one of uniform, normal, lognormal, fixed, choice"),
    ({"parameters": {"motility.V": {"normal": {"mean": 5, "sd": -1}}}},
     "parameters.motility.V.normal.sd: expected a number >= 0, got -1"),
    ({"parameters": {"motility.mechanism": {"uniform": [0, 1]}}},
     "parameters.motility.mechanism.uniform: expected a distribution of values the key takes "
     "(motility.mechanism takes one of 'chemotaxis', 'velocity', not any number"),
    ({"parameters": {"motility.mechanism": {"choice": {"values": ["chemotaxis", "walk"]}}}},
     "parameters.motility.mechanism.choice: expected one of 'chemotaxis', 'velocity', got 'walk'"),
    ({"parameters": {"motility.V": {"choice": {"values": [1, 2], "p": [0.5, 0.6]}}}},
     "parameters.motility.V.choice.p: expected a list of 2 probabilities >= 0 summing to 1"),
    ({"parameters": {"time.dt": {"uniform": [0.1, 2.0]}}},
     "parameters.time.dt.uniform: expected values that give a valid scenario (with time.dt = 2.0: "
     "cell_defaults.E_c: expected E_c * time.dt < 2 for a stable spring update"),
    ({"set": {"motility.mechanism": "walk"}},
     "set.motility.mechanism: expected one of 'chemotaxis', 'velocity', got 'walk'"),
    ({"variants": {"a": {"set": {"time.dt": -1}}}},
     "variants.a.set.time.dt: expected a number > 0, got -1"),
    ({"variants": {"a": {"set": {"channel": {"lc_width": 2}}}}},
     "variants.a.set.channel.snb_width: expected a width <= channel.lc_width (2), got 7.0"),
    ({"variants": {"a": {"sett": {}}}},
     "variants.a.sett: expected one of the keys description, set, parameters (unknown key)"),
    ({"variants": {"a.b": {}}}, "variants.a.b: expected a variant name of letters, digits, _ and -"),
    ({"variants": {}}, "variants: expected a non-empty mapping of variant names"),
    ({"samples": 0}, "samples: expected an integer in [1, 10000000], got 0"),
    ({"samples": None}, "samples: expected an integer in [1, 10000000], got None"),
    ({"seed": -1}, "seed: expected an integer >= 0, got -1"),
    ({"base": "missing.yaml"}, "base: expected an existing scenario file"),
    ({"colour": "red"}, "colour: expected one of the keys name, description, base, set, seed"),
    ({"outputs": ["phase4"]}, "outputs[0]: expected one of phase3, phase_durations"),
    ({"tolerances": [0.5, -1]}, "tolerances: expected a non-empty list of tolerances >= 0 (um)"),
]


@pytest.mark.parametrize("change, message", BAD, ids=[m.split(":")[0] for _, m in BAD])
def test_bad_monte_carlo_file_gives_one_line_error(tmp_path, change, message):
    path = write_mc(tmp_path, {**MC, **change})
    with pytest.raises(ScenarioError) as info:
        mcmod.load(path)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: {message}"), text


def test_bad_files_through_the_cli_exit_2_with_one_line(tmp_path, capsys):
    path = write_mc(tmp_path, {**MC, **BAD[2][0]})
    assert main(["montecarlo", str(path), "--out", str(tmp_path / "out")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == f"cellshape: error: {path}: {BAD[2][1]}\n"
    good = write_mc(tmp_path / "good")
    assert main(["montecarlo", str(good), "--out", str(tmp_path / "out"), "--variants", "slow,fast"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--variants: fast: expected a variant of" in err
    assert not (tmp_path / "out").exists()
    # an error in the base scenario names the base file and its key
    bad_base = {**BASE, "signal": {"D": -1}}
    path = write_mc(tmp_path / "base", base=bad_base)
    assert main(["montecarlo", str(path)]) == 2
    err = capsys.readouterr().err
    base_file = tmp_path / "base" / "base.yaml"
    assert err == f"cellshape: error: {base_file}: signal.D: expected a number > 0, got -1\n"


def test_cell_defaults_shadowed_by_a_cell_value_is_an_error(tmp_path):
    base = {**BASE, "cells": [{"centre": [8, 15], "shape": {"kind": "circle", "R": 5}, "E_c": 5}]}
    mc = dict(MC, variants={"soft": {"set": {"cell_defaults.E_c": 1}}})
    with pytest.raises(ScenarioError, match=r"variants\.soft\.set\.cell_defaults\.E_c: expected a key "
                       r"that takes effect \(cells\[0\]\.E_c"):
        mcmod.load(write_mc(tmp_path, mc, base))


# ---------------------------------------------------------------------------------------
# The shipped Monte Carlo file of the thesis set-up

def test_mak2013_file_defines_the_thesis_monte_carlo(tmp_path):
    shutil.copy(SCENARIOS / "mak2013_snb10.yaml", tmp_path / "mak2013_snb10.yaml")
    real = SCENARIOS / "microtube_snb10.yaml"
    if real.exists():
        shutil.copy(real, tmp_path / "microtube_snb10.yaml")
    else:   # a stand-in with a channel and a source until the real file exists
        (tmp_path / "microtube_snb10.yaml").write_text(yaml.safe_dump(BASE))
    mc = mcmod.load(tmp_path / "mak2013_snb10.yaml")
    assert mc.samples == 1400
    assert list(mc.variants) == ["chemotaxis", "v10", "v6_15", "v6_20", "ec1_v6_20"]
    common = {"channel.mu_f": ("uniform", (0.03, 0.06)), "motility.mu_m": ("uniform", (0.6, 1.0))}
    V = {"v6_15": (6.0, 15.0), "v6_20": (6.0, 20.0), "ec1_v6_20": (6.0, 20.0)}
    for name, v in mc.variants.items():
        got = {k: (d.kind, d.args) for k, d in v.distributions.items()}
        want = dict(common)
        if name in V:
            want["motility.V"] = ("uniform", V[name])
        assert got == want, name
        s = v.scenario
        assert s.motility.mechanism == ("chemotaxis" if name == "chemotaxis" else "velocity")
        stiff = mc.variants["v10"].scenario.cell_param(0, "E_c")
        assert s.cell_param(0, "E_c") == (1.0 if name == "ec1_v6_20" else stiff)
    assert mc.variants["v10"].scenario.motility.V == 10
    assert mc.variants["v10"].scenario.motility.direction == (1.0, 0.0)
    assert "phase3" in mc.outputs and "max_fallback" in mc.outputs
    if not real.exists():
        pytest.skip("scenarios/microtube_snb10.yaml does not exist yet: checked against a stand-in")


def test_one_sample_of_the_thesis_monte_carlo_runs_through(tmp_path):
    if not (SCENARIOS / "microtube_snb10.yaml").exists():
        pytest.skip("scenarios/microtube_snb10.yaml does not exist yet")
    mc = mcmod.load(SCENARIOS / "mak2013_snb10.yaml")
    s = mc.sample("v6_20", 0)
    assert 6 <= s.parameters["motility.V"] <= 20
    assert 0.03 <= s.data["channel"]["mu_f"] <= 0.06 and 0.6 <= s.data["motility"]["mu_m"] <= 1
    result = mcmod.run_sample(s.data, s.seed, mc.outputs)
    assert result["status"] == "completed", result["error"]
    out = result["outputs"]
    tolerance = mc.variants["v6_20"].tolerance
    assert out["phase3"] == (out["max_fallback"] > tolerance)
    assert out["transit_complete"] and all(out["phase_durations"][p] is not None for p in "124")


def test_progress_is_a_bar_on_a_terminal_and_lines_elsewhere_by_default():
    import io

    from cellshape.output.progress import Progress        # one display for runs and Monte Carlo

    bar = Progress(10, None, unit="samples")
    assert bar.enabled and bar.tty == sys.stderr.isatty()
    assert not Progress(10, False, unit="samples").enabled
    stream = io.StringIO()
    bar = Progress(3, None, stream=stream, unit="samples")
    for done, failed in ((1, 0), (2, 1), (3, 1)):
        bar.update(done, f", {failed} failed")
    bar.close()
    assert "cellshape: 3/3 samples (100%), 1 failed" in stream.getvalue()


def test_local_workers_run_without_dask_malloc_trim_threshold():
    """Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 by default, which makes every array
    above 128 KB a fresh mmap (~22% of a worker's time in the kernel): the local cluster's
    workers run without it, with the profiler off, and docs/dask/cellshape.yaml (for a
    cluster of the user's own) says the same."""
    import os

    import dask
    import yaml
    from distributed.nanny import _get_env_variables

    key = "distributed.nanny.pre-spawn-environ"
    assert "MALLOC_TRIM_THRESHOLD_" in _get_env_variables(key)      # Dask's default
    with dask.config.set(mcmod.LOCAL_WORKER_CONFIG):
        assert "MALLOC_TRIM_THRESHOLD_" not in _get_env_variables(key)
    doc = yaml.safe_load((ROOT / "docs" / "dask" / "cellshape.yaml").read_text())
    with dask.config.set(doc):
        assert "MALLOC_TRIM_THRESHOLD_" not in _get_env_variables(key)
        assert dask.config.get("distributed.worker.profile.enabled") is False
    assert set(mcmod.LOCAL_WORKER_CONFIG) == {"distributed.worker.profile.enabled",
                                              key + ".MALLOC_TRIM_THRESHOLD_"}

    client, cluster, n = mcmod._open_client(1, None)
    try:
        seen = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
    finally:
        client.close()
        cluster.close()
    assert n == 1 and list(seen.values()) == [None]
