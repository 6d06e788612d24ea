"""Progress on stderr: a line every tenth of the work off a terminal, a sane time left from
the first update, and a run that stops early (a transit at the channel exit) says why."""
import io
import re
import subprocess
import sys

from cellshape.output.progress import Progress


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_off_a_terminal_a_line_every_tenth_and_a_last_line():
    out = io.StringIO()
    bar = Progress(200, stream=out, describe=lambda: "t = 1 min")
    for done in range(1, 201):
        bar.update(done)
    bar.close("stopped early")
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 + 10 + 1              # the first unit, each 10%, the end
    assert lines[0].startswith("cellshape: 1/200 steps (0%), t = 1 min")
    assert lines[-2].startswith("cellshape: 200/200 steps (100%)")
    assert lines[-1].startswith("cellshape: done: 200/200 steps in ")
    assert lines[-1].endswith("(stopped early)")
    assert not any("nan" in line for line in lines)


def test_silent_when_disabled_and_the_time_left_is_never_nan_on_a_terminal():
    quiet = io.StringIO()
    bar = Progress(10, enabled=False, stream=quiet)
    bar.update(5)
    bar.close()
    assert quiet.getvalue() == ""
    tty = _Tty()
    bar = Progress(10, stream=tty)
    bar.update(0)
    bar.update(10)
    assert "nan" not in tty.getvalue() and "left" in tty.getvalue()


def test_a_piped_transit_shows_progress_lines_and_why_it_stopped(tmp_path):
    out = tmp_path / "D"
    done = subprocess.run([sys.executable, "-m", "cellshape", "run", "microtube_snb10",
                           "--out", str(out), "--no-gif"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("cellshape: ")]
    counts = [line for line in lines if re.match(r"cellshape: \d+/\d+ steps", line)]
    assert len(counts) >= 3, done.stderr
    assert "nan" not in done.stderr
    assert re.search(r"stopped at the channel exit at t = [\d.]+ min \(step \d+\)", lines[-1])
