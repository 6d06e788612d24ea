"""Damaged or odd input is one line, physical ranges keep a run finite, errors leak nothing.

Each case is checked from the command line where the user meets it (one line on stderr,
the documented exit code, no traceback, no file of the run directory changed), or at the
function that decides it when a whole CLI run would add nothing.
"""
import dataclasses
import hashlib
import io
import os
import pickle
import shutil
import subprocess
import sys
import types
import typing
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cellshape.output import rundata
from cellshape.runs import recorder, runner
from cellshape.scenario import schema as sc
from cellshape.support.errors import OutputError, ScenarioError, SimulationError, escape
from cellshape.output.safefiles import NAME_MAX_BYTES, safe_name

ROOT = Path(__file__).parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

#: A field-only run: one source, no cells, a coarse small mesh (a few seconds)
FIELD_ONLY = """\
name: field-only
domain: {width: 40, height: 40}
mesh: {h: 4}
time: {dt: 0.1, t_end: 0.5}
signal:
  sources: [{x: 20, y: 20}]
cells: []
wound: null
"""

#: One cell and a source on the same mesh
ONE_CELL = FIELD_ONLY.replace("name: field-only", "name: one-cell").replace(
    "cells: []", "cells: [{centre: [12, 20]}]").replace("{x: 20, y: 20}", "{x: 30, y: 20}")

SECRET = "hunter2-do-not-print"


def _cli(*args, cwd=None, env=None, timeout=300):
    proc = subprocess.run([sys.executable, "-m", "cellshape", *args], capture_output=True,
                          cwd=cwd or ROOT, env=env or ENV, timeout=timeout)
    return proc.returncode, proc.stdout.decode("utf-8", "replace"), proc.stderr.decode("utf-8", "replace")


def _one_error_line(err: str) -> str:
    assert err.count("\n") == 1 and err.startswith("cellshape: error: "), err
    assert "Traceback" not in err
    return err


def _digest(directory: Path) -> dict:
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------------------------------
# Physical ranges

def _schema_classes():
    seen, todo = [], [sc.Scenario]
    while todo:
        cls = todo.pop()
        if cls in seen:
            continue
        seen.append(cls)
        for hint in typing.get_type_hints(cls).values():
            stack = [hint]
            while stack:
                h = stack.pop()
                if dataclasses.is_dataclass(h):
                    todo.append(h)
                stack += list(typing.get_args(h))
    return seen


def _is_float(hint) -> bool:
    return hint is float or (typing.get_origin(hint) in (typing.Union, types.UnionType)
                             and float in typing.get_args(hint))


#: Pairs of numbers bounded by a whole-scenario check (inside the domain), not a field range
BOUNDED_BY_THE_DOMAIN = {("Mesh", "x_band"), ("Mesh", "y_band"), ("CellParams", "centre")}


def test_every_float_key_of_the_schema_has_a_finite_documented_range():
    classes = _schema_classes()
    assert {c.__name__ for c in classes} >= {"Scenario", "Source", "Segment", "CellParams", "Hypocycloid"}
    checked = 0
    for cls in classes:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            hint = hints[f.name]
            pair = typing.get_origin(hint) is tuple or any(
                typing.get_origin(a) is tuple for a in typing.get_args(hint))
            if (cls.__name__, f.name) in BOUNDED_BY_THE_DOMAIN:
                continue
            if not (_is_float(hint) or pair):
                continue
            check = f.metadata.get("check")
            bounds = getattr(check, "bounds", None)
            assert bounds is not None, f"{cls.__name__}.{f.name}: no range"
            low, high = bounds[:2]
            assert np.isfinite(low) and np.isfinite(high) and low < high, (cls.__name__, f.name)
            assert sc.range_text(check) is not None
            checked += 1
    assert checked > 60


def test_explain_states_each_float_keys_range_and_still_loads():
    s = sc.load(ROOT / "scenarios/microtube_snb10.yaml")
    text = sc.explain(s)
    lines = {line.split(":")[0].strip(): line for line in text.splitlines()}
    assert "; 0 <= value <= 1e6]" in lines["k"]                    # the source's k
    assert "[min; 0 < value <= 1e4]" in lines["dt"]
    assert "-1 < value < 0.5]" in lines["nu_s"]
    assert sc.loads(text).to_dict() == s.to_dict()


@pytest.mark.parametrize("assignment, expected", [
    ("signal.sources[0].k=1e308", "signal.sources[0].k: expected a number in [0, 1e6], got 1e+308"),
    ("signal.D=1e300", "signal.D: expected a number in (0, 1e7], got 1e+300"),
    ("substrate.E_s=-1", "substrate.E_s: expected a number > 0, got -1"),
    ("cells[0].angle=1e20", "cells[0].angle: expected a number in [-1000, 1000], got 1e+20"),
    ("motility.direction=[1e300, 0]", "motility.direction: expected two numbers in [-1e6, 1e6], "
                                       "got [1e+300, 0]"),
])
def test_an_out_of_range_value_is_one_line_naming_the_key(assignment, expected):
    with pytest.raises(ScenarioError) as err:
        sc.load(ROOT / "scenarios/migration.yaml", [assignment])
    assert str(err.value).endswith(expected)


def test_k_1e308_from_the_cli_is_exit_2_naming_the_key_and_nothing_else(tmp_path):
    code, out, err = _cli("run", "migration", "--set", "signal.sources[0].k=1e308",
                          "--out", str(tmp_path / "o"), "-q")
    assert code == 2
    _one_error_line(err)
    assert "signal.sources[0].k: expected a number in [0, 1e6], got 1e+308" in err
    assert not (tmp_path / "o").exists()


def test_a_field_beyond_float32_at_an_output_names_the_quantity():
    fine = SimpleNamespace(signal=SimpleNamespace(c=np.ones(5)), substrate=None, cells=[],
                           step_index=3, t=0.3)
    recorder.check_output_fields(fine)                               # no error
    cases = [("the concentration c", {"signal": SimpleNamespace(c=np.array([0.0, 1e39]))}),
             ("the substrate displacement u", {"substrate": SimpleNamespace(
                 v=np.zeros((4, 2)), u=np.array([[0.0, np.nan]]))}),
             ("cell 0's node positions", {"cells": [SimpleNamespace(nodes=np.array([[1e300, 0.0]]))]})]
    for name, changes in cases:
        sim = SimpleNamespace(**{**vars(fine), **changes})
        with pytest.raises(SimulationError) as err:
            recorder.check_output_fields(sim)
        assert str(err.value).startswith(name) and "(step 3, t = 0.3 min)" in str(err.value)


def test_the_output_check_fails_the_run_with_the_quantity_named(tmp_path, monkeypatch):
    monkeypatch.setattr(recorder, "FIELD_MAX", 1e-4)     # the real c passes it after one step
    s = sc.loads(FIELD_ONLY, "field.yaml")
    summary, _ = runner.run(s, tmp_path / "o", gif=False, progress=False)
    assert summary["status"] == "failed"
    assert summary["reason"].startswith("the concentration c is not finite in float32 at the output")


# ---------------------------------------------------------------------------------------
# Odd names and strings

@pytest.mark.parametrize("key", ["name", "description", "cell_defaults.phenotype"])
def test_a_lone_surrogate_is_exit_2_in_one_line(tmp_path, key):
    value = '"\\ud83d\\ude00 ok \\ud83d"'         # an emoji, then half of one
    text = {"name": FIELD_ONLY.replace("name: field-only", f"name: {value}"),
            "description": FIELD_ONLY + f"description: {value}\n",
            "cell_defaults.phenotype": FIELD_ONLY + f"cell_defaults: {{phenotype: {value}}}\n"}
    path = tmp_path / "s.yaml"
    path.write_text(text[key])
    code, out, err = _cli("check", str(path))
    assert code == 2, err
    _one_error_line(err)
    assert f"{key}: expected a string of valid Unicode" in err and "\\ud83d" in err


def test_a_lone_surrogate_from_the_command_line_is_exit_2_in_one_line(tmp_path):
    code, out, err = _cli("check", "migration", "--set", "name=\udcff")
    assert code == 2
    _one_error_line(err)
    assert "name: expected a string of valid Unicode" in err and "\\udcff" in err


def test_a_name_becomes_one_path_component_of_at_most_255_bytes():
    emoji = safe_name("\U0001f9a0" * 300)
    assert len(emoji.encode("utf-8")) <= NAME_MAX_BYTES and set(emoji) == {"\U0001f9a0"}
    long = safe_name("é" * 200)                        # 2 bytes each: cut by bytes too
    assert len(long.encode()) <= NAME_MAX_BYTES
    for name in ("../../x", "a/b\\c", "\x1b[31m", ".", "", "\ud83d"):
        part = safe_name(name)
        assert part and "/" not in part and "\\" not in part and part not in (".", "..")
        part.encode("utf-8")                            # valid: no lone surrogate left
        assert escape(part) == part                     # no control character


@pytest.mark.parametrize("where", ["file", "set"])
def test_control_characters_in_an_echoed_key_are_escaped(tmp_path, where):
    path = tmp_path / "s.yaml"
    if where == "file":
        path.write_text(FIELD_ONLY + '"\\e[2J\\e]0;pwned\\a": 1\n')
        code, out, err = _cli("check", str(path))
    else:
        path.write_text(FIELD_ONLY)
        code, out, err = _cli("check", str(path), "--set", "\x1b[2J=1")
    assert code == 2
    _one_error_line(err)
    assert "\x1b" not in err and "\x07" not in err and "\\x1b" in err


# ---------------------------------------------------------------------------------------
# Run directories: a field-only run, damaged files

def test_a_field_only_run_with_a_300_emoji_name_and_a_planted_lock_completes(tmp_path):
    """cells: [] with one source: the run completes and draws its field; its default
    directory is one component of <= 255 bytes; a directory at the JIT lock path is one
    warning line, and nothing else reaches stderr (no raw library warning)."""
    cache = tmp_path / "cache"
    env = {**ENV, "XDG_CACHE_HOME": str(cache)}
    probe = subprocess.run([sys.executable, "-c", "from cellshape.runs.warmup import lock_path; "
                            "print(lock_path())"], capture_output=True, text=True, env=env, check=True)
    lock = Path(probe.stdout.strip())
    assert lock.is_relative_to(cache)
    lock.mkdir(parents=True)                       # a directory where the lock file goes
    path = tmp_path / "s.yaml"
    path.write_text(FIELD_ONLY.replace("name: field-only", "name: " + "\U0001f9a0" * 300),
                    encoding="utf-8")
    code, out, err = _cli("run", str(path), "--no-gif", "-q", cwd=tmp_path, env=env)
    assert code == 0, err
    lines = err.splitlines()
    assert len(lines) <= 1, err
    assert all(line.startswith("cellshape: warning: ") and "compilation lock" in line for line in lines)
    (run_dir,) = (tmp_path / "results").iterdir()
    assert len(run_dir.name.encode("utf-8")) <= NAME_MAX_BYTES
    assert (run_dir / "shapes.png").stat().st_size > 10_000
    data = rundata.load(run_dir)
    assert data.n_cells == 0 and data.n_out == 6 and data.snaps["c"].max() > 0
    code, out, err = _cli("plot", str(run_dir), env=env)
    assert code == 0 and err == "", err


def test_the_lock_that_cannot_be_taken_is_one_warning_and_the_warm_up_goes_on(tmp_path, monkeypatch):
    from cellshape.runs import warmup

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    path = warmup.lock_path()
    assert path.parent == tmp_path / "cellshape"
    path.mkdir(parents=True)
    said = []
    assert warmup._take_lock(said.append) is None
    assert len(said) == 1 and "\n" not in said[0] and "cannot take the compilation lock" in said[0]
    path.rmdir()
    fd = warmup._take_lock(said.append)
    assert fd is not None and len(said) == 1
    os.close(fd)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "fresh"))   # created by the lock
    os.close(warmup._take_lock(said.append))
    assert oct((tmp_path / "fresh" / "cellshape").stat().st_mode & 0o777) == oct(0o700)


@pytest.fixture(scope="module")
def a_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "one-cell"
    summary, _ = runner.run(sc.loads(ONE_CELL, "one.yaml"), out, gif=False, progress=False)
    assert summary["status"] == "completed"
    return out


def _copy(a_run, tmp_path) -> Path:
    d = tmp_path / "run"
    shutil.copytree(a_run, d)
    return d


def _cut(path: Path) -> None:
    text = path.read_bytes()
    path.write_bytes(text[: len(text) - 7])        # mid-line


def _header_only(path: Path) -> None:
    path.write_bytes(path.read_bytes().split(b"\n")[0] + b"\n")


def _garbage(path: Path) -> None:
    path.write_bytes(os.urandom(3000))


@pytest.mark.parametrize("command", ["plot", "animate"])
@pytest.mark.parametrize("damage, file, words", [
    (_cut, "timeseries.csv", "the file ends mid-row"),
    (_header_only, "timeseries.csv", "the file has a header only"),
    (_garbage, "cells.npz", "cannot be read as a .npz archive"),
])
def test_plot_and_animate_on_a_damaged_file_are_one_line_and_change_nothing(
        a_run, tmp_path, command, damage, file, words):
    d = _copy(a_run, tmp_path)
    damage(d / file)
    before = _digest(d)
    code, out, err = _cli(command, str(d), "-q") if command == "animate" else _cli(command, str(d))
    assert code == 3, err
    _one_error_line(err)
    assert f"{d / file}: " in err and words in err
    assert _digest(d) == before


class _Trap:
    """Unpickling it would create the file `marker`."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _npz(path: Path, **arrays) -> None:
    with zipfile.ZipFile(path, "w") as z:
        for name, payload in arrays.items():
            z.writestr(f"{name}.npy", payload)


def _npy_bytes(a, allow_pickle=False) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=allow_pickle)
    return buf.getvalue()


@pytest.mark.parametrize("case", ["pickled", "one array", "wrong shape", "nan", "empty zip"])
def test_a_bad_cells_npz_is_refused_without_unpickling(a_run, tmp_path, case):
    d = _copy(a_run, tmp_path)
    good = np.load(d / "cells.npz")
    t, cell0 = good["t"], good["cell0"]
    marker = tmp_path / "unpickled"
    if case == "pickled":
        trap = np.empty(1, dtype=object)
        trap[0] = _Trap(str(marker))
        _npz(d / "cells.npz", t=_npy_bytes(t), cell0=_npy_bytes(trap, allow_pickle=True))
        assert pickle.loads(pickle.dumps(_Trap(str(tmp_path / "probe")))) is not None
        assert (tmp_path / "probe").exists()           # the trap works when unpickled
    elif case == "one array":
        (d / "cells.npz").write_bytes(_npy_bytes(t))
    elif case == "wrong shape":
        _npz(d / "cells.npz", t=_npy_bytes(t), cell0=_npy_bytes(cell0[:, :, 0]))
    elif case == "nan":
        bad = cell0.copy()
        bad[1, 2, 0] = np.nan
        _npz(d / "cells.npz", t=_npy_bytes(t), cell0=_npy_bytes(bad))
    else:
        _npz(d / "cells.npz")
    with pytest.raises(OutputError) as err:
        rundata.load(d)
    assert err.value.exit_code == 3 and str(err.value).startswith(f"{d / 'cells.npz'}: ")
    assert not marker.exists()


def test_a_garbage_snapshot_is_one_line(a_run, tmp_path):
    d = _copy(a_run, tmp_path)
    (d / "snapshots" / "c.npy").write_bytes(b"\x93NUMPY garbage" + os.urandom(100))
    with pytest.raises(OutputError) as err:
        rundata.load(d)
    assert str(err.value).startswith(f"{d / 'snapshots' / 'c.npy'}: ")


# ---------------------------------------------------------------------------------------
# No leaks: a file the user did not name is never quoted

@pytest.mark.parametrize("contents", [
    f"root:x:0:0:{SECRET}:/root:/bin/bash\nuser:{SECRET}\n",     # a plain string
    f"password: {SECRET}\n",                                     # a mapping, not a scenario
    f"key: [unclosed {SECRET}\n",                                # not valid YAML
    f"- {SECRET}\n",                                             # a list
])
def test_a_run_directorys_foreign_scenario_yaml_is_not_quoted(a_run, tmp_path, contents):
    d = _copy(a_run, tmp_path)
    (d / "scenario.yaml").write_text(contents)
    code, out, err = _cli("plot", str(d))
    assert code == 2, err
    _one_error_line(err)
    assert SECRET not in err and "password" not in err and "root:x" not in err
    assert str(d / "scenario.yaml") in err


@pytest.mark.parametrize("base, contents", [
    ("secret.txt", f"{SECRET}\n"),
    ("secret.yaml", f"password: {SECRET}\n"),
    ("secret.yaml", f"{SECRET}: [\n"),
    ("secret.yaml", f"just a string {SECRET}\n"),
])
def test_a_monte_carlo_base_that_is_not_a_scenario_is_not_quoted(tmp_path, base, contents):
    from cellshape.studies.montecarlo import loading

    (tmp_path / base).write_text(contents)
    mc = tmp_path / "mc.yaml"
    mc.write_text(f"name: mc\nbase: {tmp_path / base}\nseed: 1\nsamples: 2\n"
                  "parameters:\n  channel.mu_f: {uniform: [0.03, 0.06]}\n")
    with pytest.raises(ScenarioError) as err:
        loading.load(mc)
    assert SECRET not in str(err.value) and "password" not in str(err.value)


def test_a_library_warning_reaches_stderr_as_one_escaped_line(monkeypatch, capsys):
    import warnings

    from cellshape import cli
    from cellshape.cli import parser

    def warns(args):
        warnings.warn("overflow encountered\nin multiply \x1b[2J", RuntimeWarning)
        return 0

    monkeypatch.setattr(warnings, "showwarning", warnings.showwarning)   # restored after
    monkeypatch.setattr(parser, "_cmd_check", warns)          # the command `check` calls
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert cli.main(["check", "migration"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "\x1b" not in err
    assert err.startswith("cellshape: warning: RuntimeWarning (test_reliability_input.py:")
    assert err.endswith("overflow encountered\\x0ain multiply \\x1b[2J\n")


def test_status_escapes_the_values_of_a_tampered_summary(a_run, tmp_path):
    import json

    d = _copy(a_run, tmp_path)
    summary = json.loads((d / "summary.json").read_text())
    summary.update(status="failed", reason="boom \x1b]0;pwned\x07\x1b[2J\nsecond line")
    (d / "summary.json").write_text(json.dumps(summary))
    code, out, err = _cli("status", str(d))
    assert code == 1, err
    assert out.count("\n") == 1 and "\x1b" not in out and "\x07" not in out
    assert "boom \\x1b]0;pwned\\x07\\x1b[2J\\x0asecond line" in out
