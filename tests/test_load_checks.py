"""Inputs that must stop at load, quickly, in one line and without allocating (issue 17):
resource limits with their estimate, a bounded YAML loader, non-regular files, cells in
the channel's walls and a negative seed."""
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cellshape.scenario import schema as sc

ROOT = Path(__file__).parent.parent
SNB10 = str(ROOT / "scenarios/microtube_snb10.yaml")
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


#: Runs the command given as its arguments, waits for it and prints its peak RSS (kB) on
#: stdout.  A child forked straight from pytest would report pytest's own resident size as
#: its peak (Linux carries the parent's high-water mark through fork and exec), so the
#: measured process is forked from this small interpreter instead, as /usr/bin/time does.
_MEASURE = ("import os, subprocess, sys\n"
            "p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL)\n"
            "_, status, usage = os.wait4(p.pid, 0)\n"
            "print(usage.ru_maxrss, flush=True)\n"
            "sys.exit(os.waitstatus_to_exitcode(status))\n")


def _peak_mb(*args, timeout=60):
    """Exit code, stderr, wall seconds and peak RSS (MB) of one CLI process (wait4)."""
    start = time.monotonic()
    try:
        proc = subprocess.run([sys.executable, "-c", _MEASURE, sys.executable, "-m", "cellshape",
                               *args], capture_output=True, cwd=ROOT, env=ENV, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{args} still running after {timeout} s")
    wall = time.monotonic() - start
    return proc.returncode, proc.stderr.decode(), wall, int(proc.stdout.split()[-1]) / 1024


def _deep_file(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("[" * 499_999 + "]" * 499_999)       # 999,998 bytes, under the 1 MB cap
    return path


def _fifo(tmp_path):
    path = tmp_path / "scenario.fifo"
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("case, expected", [
    (["--set", "time.t_end=1e6"], "time: expected at most 10,000,000 time steps, got t_end / dt "
                                   "= 1e+06 / 0.07 = 1.43e+07 steps; --no-limits lifts the caps"),
    (["--set", "time.t_end=1e9"], "time.t_end: expected a number in (0, 1e6], got 1000000000.0"),
    (["--set", "mesh.h=0.01"], "mesh.h: expected a mesh of at most 2,000,000 vertices, got about "
                                "3.7e+07 vertices for h = 0.01 um; --no-limits lifts the caps"),
    (["--set", "time.dt=1e-300"], "time: expected at most 10,000,000 time steps, got t_end / dt "
                                   "= 60 / 1e-300 = 6e+301 steps; --no-limits lifts the caps"),
    (["--seed", "-1"], "--seed: expected an integer >= 0, got -1"),
    ("deep", "expected YAML nested at most 32 levels deep (a scenario needs 6), got deeper at "
             "line 1, column 33"),
    ("fifo", "expected a regular file (this is a FIFO)"),
])
def test_absurd_inputs_stop_at_load_in_one_line_quickly_and_small(tmp_path, case, expected):
    if case == "deep":
        args, source = [str(_deep_file(tmp_path))], str(tmp_path / "deep.yaml")
    elif case == "fifo":
        args, source = [str(_fifo(tmp_path))], str(tmp_path / "scenario.fifo")
    else:
        args, source = [SNB10, *case], SNB10 + (" (with --set)" if "--set" in case else "")
    code, err, wall, peak = _peak_mb("run", *args, "--out", str(tmp_path / "out"), "-q")
    assert code == 2, err
    prefix = "cellshape: error: " + ("" if case == ["--seed", "-1"] else f"{source}: ")
    assert err == prefix + expected + "\n"
    assert wall < 5.0, wall
    assert peak < 500, peak
    assert not (tmp_path / "out").exists()


def test_a_cell_in_the_barrier_wall_is_refused_naming_the_cell_and_the_wall(tmp_path):
    code, err, wall, _ = _peak_mb("run", SNB10, "--set", "cells[0].centre=[200,207]", "--out",
                                  str(tmp_path / "out"), "-q")
    assert code == 2
    assert err == (f"cellshape: error: {SNB10} (with --set): cells[0].centre: expected a cell in "
                   "the channel's free region or wholly outside the channel (x in [155, 245] um), "
                   "not overlapping its walls: cell 0 overlaps the upper wall of the subnuclear "
                   "barrier (x in [195, 205], y >= 201.65 um), got [200.0, 207.0]\n")


@pytest.mark.parametrize("centre, wall", [
    ([153, 200], "the upper wall of the first large channel"),    # straddles the entrance
    ([175, 200], "the upper wall of the first large channel"),    # R = 9 > the LC's 7.5
    ([200, 300], "the upper wall of the subnuclear barrier"),     # inside the wall material
    ([240, 190], "the lower wall of the second large channel"),
])
def test_cells_overlapping_a_wall_are_refused(centre, wall):
    with pytest.raises(sc.ScenarioError, match=f"cell 0 overlaps {wall} "):
        sc.load(SNB10, [f"cells[0].centre={centre}"])


@pytest.mark.parametrize("overrides", [
    [],                                                             # the reservoir
    ["cells[0].centre=[175,200]", "cells[0].shape.R=7"],            # in the LC's lumen
    ["cells[0].centre=[175,200]", "cells[0].shape.R=7.5"],          # touching both walls
    ["cells[0].centre=[300,200]"],                                  # past the exit
    ["cells[0].centre=[200,200]", "cells[0].shape.R=1.5"],          # in the SNB's lumen
])
def test_cells_in_the_free_region_or_outside_the_channel_load(overrides):
    sc.load(SNB10, overrides)


def test_the_estimate_names_memory_and_the_flags_set_or_lift_the_caps(tmp_path):
    s = sc.load(SNB10)
    need = sc.check_limits(s, sc.DEFAULT_LIMITS, "x.yaml")
    assert need["steps"] == pytest.approx(60 / 0.07)
    assert need["vertices"] == pytest.approx(3649, rel=0.1)       # the mesh built: 3649
    with pytest.raises(sc.ScenarioError) as err:
        sc.check_limits(s, sc.Limits(max_memory_gb=0.2), "x.yaml", keep_fields=True)
    assert str(err.value) == (
        "x.yaml: (resources): expected a run needing at most 0.2 GB of memory (--max-memory), "
        "got an estimated 0.389 GB (857 steps, 859 output rows, 3.87e+03 mesh vertices, fields "
        "kept for the GIF/VTK); --no-limits lifts the caps")
    code, err, _, _ = _peak_mb("run", SNB10, "--max-memory", "0.2", "--out", str(tmp_path / "o"))
    assert code == 2 and "expected a run needing at most 0.2 GB" in err
    assert sc.check_limits(sc.load(SNB10, ["time.t_end=1e6"]), None)["steps"] > 1e7  # lifted


def test_the_vertex_estimate_follows_the_mesh_without_building_it():
    from cellshape.simulation.loop import build_mesh

    for name, overrides in [("microtube_snb10", []), ("migration", []), ("migration", ["mesh.h=0.7"]),
                            ("microtube_snb10", ["mesh.h=0.5"]),
                            ("microtube_snb10", ["mesh.h=1.3", "mesh.ratio=1.0"])]:
        s = sc.load(ROOT / f"scenarios/{name}.yaml", overrides)
        assert sc.mesh_vertices(s) == pytest.approx(build_mesh(s).n_vertices, rel=0.07), (name, overrides)
    start = time.perf_counter()
    assert sc.mesh_vertices(sc.load(SNB10, ["mesh.h=1e-300", "mesh.ratio=1.0"])) > 1e300
    assert time.perf_counter() - start < 1.0


def test_an_override_nested_too_deep_is_refused():
    with pytest.raises(sc.ScenarioError, match="nested at most 32 levels deep"):
        sc.load(SNB10, ["description=" + "[" * 5000 + "]" * 5000])


def test_memory_model_against_a_measured_run():
    """The memory model's constants: peak RSS of a real 3-step run, this machine."""
    script = ("import resource, sys; from cellshape.scenario import schema as sc; "
              "from cellshape.simulation.loop import Simulation; "
              f"s = sc.load({str(ROOT / 'scenarios/migration.yaml')!r}, ['mesh.h=0.7', 'time.t_end=0.3']); "
              "sim = Simulation(s); [sim.step() for _ in range(3)]; "
              "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, sc.estimate(s)['memory'])")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=ENV,
                         cwd=ROOT, timeout=300).stdout.split()
    measured, estimated = map(float, out)
    assert 0.8 * measured < estimated < 1.5 * measured, (measured, estimated)
