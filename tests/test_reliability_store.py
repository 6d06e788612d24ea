"""A Monte Carlo store is verified and never destroys what it did not write.

Every record of samples.jsonl carries a checksum and its seed is re-derived from the
Monte Carlo file: a duplicated line, a wrong seed, a flipped ``phase3`` and two
conflicting records of one sample are each refused on read (exit 3, one line naming the
lines), and ``--repair`` drops them and reruns their samples.  ``--out`` at a run
directory or a foreign folder is refused (exit 2) with both left byte-identical; at a
file, or where the system refuses to write, exit 3 with one line.

One tiny Monte Carlo (3 samples of a short transit, ~0.2 s each; P(phase 3) = 1/3) is
run once; the tampering tests read copies of its store (refused before any cluster
starts); the repair test runs the dropped samples again.  The samples run on an
in-process Dask cluster (one worker thread: no worker process to start and warm up);
tests/test_montecarlo.py shows the samples are the same on any cluster.
"""
from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path

import pytest
import yaml

from cellshape.studies import montecarlo as mcmod
from cellshape.cli import main
from cellshape.studies.montecarlo import directory, store
from tiny_channel import tiny_channel

BASE = tiny_channel(0.18)      # max fallbacks 0.11-0.22 um: P(phase 3) = 1/3
SAMPLES = 3
MC = {
    "name": "tiny_store",
    "base": "base.yaml",
    "seed": 11,
    "samples": SAMPLES,
    "parameters": {"channel.mu_f": {"uniform": [0.03, 0.06]},
                   "motility.mu_m": {"uniform": [0.6, 1.0]}},
    "variants": {"slow": {"parameters": {"motility.V": {"uniform": [3, 8]}}}},
    "tolerances": [0.1, 0.25, 0.5],
}


def tree(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` (relative path -> bytes), and the directories as None."""
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


def _in_process(workers, scheduler):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                           dashboard_address=None)
    return Client(cluster), cluster, 1


@pytest.fixture(scope="module", autouse=True)
def in_process_cluster():
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mcmod.execution, "_open_client", _in_process)
        yield


@pytest.fixture(scope="module")
def reference(tmp_path_factory, in_process_cluster):
    folder = tmp_path_factory.mktemp("store")
    (folder / "base.yaml").write_text(yaml.safe_dump(BASE))
    path = folder / "mc.yaml"
    path.write_text(yaml.safe_dump(MC, sort_keys=False))
    out = folder / "out"
    assert main(["montecarlo", str(path), "--out", str(out), "--workers", "1", "-q",
                 "--no-plots"]) == 0
    found = (out / "samples.jsonl").read_bytes().splitlines(keepends=True)
    lines = sorted(found, key=lambda line: json.loads(line)["index"])     # by sample index
    assert len(lines) == SAMPLES
    p = json.loads((out / "summary.json").read_text())["variants"]["slow"]["p_phase3"]
    assert [json.loads(line)["outputs"]["phase3"] for line in lines] == [True, False, False]
    assert p == pytest.approx(1 / 3)
    return path, out, lines, p


def _store(tmp_path: Path, lines: list[bytes]) -> Path:
    out = tmp_path / "tampered"
    out.mkdir()
    (out / "samples.jsonl").write_bytes(b"".join(lines))
    return out


def _refused(path, out, capsys, *expected):
    before = tree(out)
    assert main(["montecarlo", str(path), "--out", str(out), "-q", "--no-plots"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "samples.jsonl: " in err and "--repair" in err, err
    for text in expected:
        assert text in err, err
    assert tree(out) == {**before, ".montecarlo.lock": b""}     # nothing else written
    return err


def _flip_phase3(line: bytes) -> bytes:
    record = json.loads(line)
    record["outputs"]["phase3"] = not record["outputs"]["phase3"]
    return (json.dumps(record, separators=(",", ":")) + "\n").encode()


def test_a_duplicated_line_is_refused_naming_both_lines(reference, tmp_path, capsys):
    path, _, lines, _ = reference
    out = _store(tmp_path, lines[:3] + [lines[1]] + lines[3:])
    _refused(path, out, capsys, "lines 2 and 4 are sample", "the same outcome")


def test_a_wrong_seed_is_refused_naming_the_line(reference, tmp_path, capsys):
    path, _, lines, _ = reference
    record = json.loads(lines[2])
    right = record["seed"]
    record["seed"] = right + 1
    record.pop("checksum")
    line = store.encode(record)               # a valid checksum: only the seed is wrong
    out = _store(tmp_path, lines[:2] + [line] + lines[3:])
    _refused(path, out, capsys, f"line 3: the seed of sample {record['index']} of slow "
             f"(root seed 11), {right}; got {right + 1}")


def test_a_flipped_phase3_is_refused_naming_the_line(reference, tmp_path, capsys):
    path, _, lines, _ = reference
    out = _store(tmp_path, [lines[0], _flip_phase3(lines[1])] + lines[2:])   # P would be 2/3
    _refused(path, out, capsys, "line 2: the checksum does not match the record of sample 1 "
             "of slow (it was changed after it was written)")


def test_conflicting_records_of_one_sample_are_refused_naming_both(reference, tmp_path, capsys):
    path, _, lines, _ = reference
    record = json.loads(lines[0])
    record["outputs"]["phase3"] = not record["outputs"]["phase3"]
    record.pop("checksum")
    other = store.encode(record)              # checksummed: a second, different record
    out = _store(tmp_path, lines + [other])
    _refused(path, out, capsys, f"lines 1 and {SAMPLES + 1} are different records of sample")


def test_a_record_without_checksum_is_refused(reference, tmp_path, capsys):
    path, _, lines, _ = reference
    record = json.loads(lines[2])
    record.pop("checksum")
    out = _store(tmp_path, lines[:2] + [(json.dumps(record) + "\n").encode()])
    _refused(path, out, capsys, "line 3: expected a checksum")


def _without_checksum(line: bytes) -> bytes:
    record = json.loads(line)
    record.pop("checksum")
    return (json.dumps(record, separators=(",", ":")) + "\n").encode()


def test_a_store_written_before_checksums_is_refused_as_such_and_upgraded(reference, tmp_path,
                                                                          capsys):
    path, ref_out, _, _ = reference
    lines = (ref_out / "samples.jsonl").read_bytes().splitlines(keepends=True)   # file order
    old = [_without_checksum(line) for line in lines]
    out = tmp_path / "old"
    out.mkdir()
    shutil.copy(ref_out / "summary.json", out)
    samples = out / "samples.jsonl"
    text = "records): a store written before records were checksummed"
    samples.write_bytes(b"".join(old))
    assert main(["status", str(out)]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"no record has a checksum ({SAMPLES} {text}" in err, err
    assert "docs/usage.md" in err and "Traceback" not in err, err
    for bad, where in ((old[:1] + [_without_checksum(_wrong_seed(lines[1]))] + old[2:],
                        "line 2: the seed of sample"),
                       (old + old[:1],
                        f"line {SAMPLES + 1}: one record each (lines 1 and {SAMPLES + 1} are")):
        samples.write_bytes(b"".join(bad))
        with pytest.raises(store.OutputError) as info:
            directory.add_checksums(samples)
        assert where in str(info.value) and "the file is not changed" in str(info.value)
        assert samples.read_bytes() == b"".join(bad)
        _refused(path, out, capsys, text)       # still refused as an old store, not changed
        (out / store.LOCK_FILE).unlink()
    samples.write_bytes(b"".join(old))
    _refused(path, out, capsys, text)
    assert directory.add_checksums(samples) == SAMPLES                   # root seed of summary.json
    assert samples.read_bytes() == b"".join(lines)                   # the records as written
    assert directory.add_checksums(samples) == 0
    assert main(["status", str(out)]) == 0
    assert f"slow {SAMPLES}/{SAMPLES}" in capsys.readouterr().out


def _wrong_seed(line: bytes) -> bytes:
    record = json.loads(line)
    record["seed"] += 1
    record.pop("checksum")
    return store.encode(record)


def test_repair_drops_the_bad_records_and_completes_with_the_right_p_phase3(reference, tmp_path,
                                                                           capsys):
    path, ref_out, lines, p = reference
    record = json.loads(lines[2])
    record["seed"] += 1
    record.pop("checksum")
    # sample 1's phase3 flipped (read blindly: P(phase 3) = 2/3), sample 2 of a wrong seed,
    # sample 0 twice
    content = [lines[0], _flip_phase3(lines[1]), store.encode(record), lines[0]]
    out = _store(tmp_path, content)
    (out / "notes.txt").write_text("mine\n")
    assert main(["montecarlo", str(path), "--out", str(out), "-q", "--no-plots"]) == 3
    err = capsys.readouterr().err
    assert "line 2: the checksum" in err and "line 3: the seed" in err and "lines 1 and 4" in err
    assert main(["montecarlo", str(path), "--out", str(out), "-q", "--no-plots",
                 "--repair"]) == 0
    capsys.readouterr()
    got = out / "samples.jsonl"
    kept = got.read_bytes().splitlines(keepends=True)
    assert kept[0] == lines[0]                          # the good line kept byte for byte
    assert sorted(json.loads(x)["index"] for x in kept) == list(range(SAMPLES))
    canon = sorted((json.loads(x) for x in kept), key=lambda r: r["index"])
    ref = [json.loads(x) for x in lines]
    for a, b in zip(canon, ref):                          # the rerun samples are the same
        for r in (a, b):
            r.pop("wall_time_s"), r.pop("checksum")
        assert a == b
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kind"] == store.MC_KIND
    assert summary["variants"]["slow"]["p_phase3"] == p == pytest.approx(1 / 3)
    assert (out / "notes.txt").read_text() == "mine\n"
    assert mcmod.read_samples(got, root_seed=MC["seed"]) == [json.loads(x) for x in kept]
    assert main(["status", str(out)]) == 0              # and it reads as verified, complete
    line = capsys.readouterr().out
    assert line.count("\n") == 1 and ": complete" in line and f"slow {SAMPLES}/{SAMPLES}" in line


def test_out_at_a_run_directory_or_a_foreign_folder_exit_2_byte_identical(reference, tmp_path,
                                                                          capsys):
    path = reference[0]
    from cellshape.runs import runner
    from cellshape.scenario import schema as scenario

    run = tmp_path / "run"                      # a completed run (without its figures)
    short = scenario.load(path.parent / "base.yaml", ["time.t_end=0.3"])
    summary = runner.run(short, run, gif=False, plots=False, progress=False)[0]
    assert summary["status"] == "completed"
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("my notes\n")
    capsys.readouterr()
    for directory, text in ((run, "is a `cellshape run` directory"),
                            (foreign, "is not empty and not a Monte Carlo store")):
        before = tree(directory)
        assert main(["montecarlo", str(path), "--out", str(directory), "-q"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and text in err and "choose another --out" in err, err
        assert tree(directory) == before
    assert main(["status", str(run)]) == 0                   # the run is still a run
    assert "completed" in capsys.readouterr().out


def test_out_at_a_file_exit_3_one_line(reference, tmp_path, capsys):
    path = reference[0]
    somefile = tmp_path / "somefile"
    somefile.write_text("x\n")
    for out, text in ((somefile, "exists and is not a directory"),
                      (somefile / "sub", "Not a directory")):
        assert main(["montecarlo", str(path), "--out", str(out), "-q"]) == 3
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and text in err and str(somefile) in err, err
    assert somefile.read_text() == "x\n"


def test_out_where_the_system_refuses_to_write_exit_3_one_line(reference, tmp_path, capsys,
                                                               monkeypatch):
    """A read-only file system, simulated: the tests run as root, for whom chmod 0555
    stops nothing; Path.mkdir raises what the kernel gives on a read-only mount."""
    path = reference[0]
    out = tmp_path / "ro" / "out"

    def read_only(self, *args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(self))

    monkeypatch.setattr(Path, "mkdir", read_only)
    assert main(["montecarlo", str(path), "--out", str(out), "-q"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Read-only file system" in err and str(out) in err, err
    monkeypatch.undo()
    # the store's directory exists, but its lock file cannot be created
    out.mkdir(parents=True)
    real_open = store.os.open

    def refuse(name, flags, *args):
        if str(name).endswith(store.LOCK_FILE):
            raise OSError(errno.EACCES, "Permission denied", str(name))
        return real_open(name, flags, *args)

    monkeypatch.setattr(store.os, "open", refuse)
    assert main(["montecarlo", str(path), "--out", str(out), "-q"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Permission denied" in err and store.LOCK_FILE in err, err


def test_status_and_plot_on_a_monte_carlo_store_verify_it(reference, tmp_path, capsys):
    _, ref_out, lines, _ = reference
    copy = tmp_path / "copy"
    shutil.copytree(ref_out, copy)
    assert main(["status", str(copy)]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and f"slow {SAMPLES}/{SAMPLES}" in out
    assert "seeds checked against root seed 11" in out
    assert main(["plot", str(copy)]) == 0            # its figures, again from its samples
    assert "phase3_probability.png" in capsys.readouterr().out
    (copy / "samples.jsonl").write_bytes(lines[0] + _flip_phase3(lines[1]) + b"".join(lines[2:]))
    for command in ("status", "plot"):
        assert main([command, str(copy)]) == 3
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "line 2: the checksum does not match" in err
