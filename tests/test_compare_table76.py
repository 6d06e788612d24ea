"""validation/behaviour/compare_table76.py: the committed Table 7.6 store against itself
passes; a store with changed outcomes fails."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parent.parent
SCRIPT = ROOT / "validation" / "behaviour" / "compare_table76.py"
BASELINE = ROOT / "validation" / "mak2013" / "results" / "full" / "samples.jsonl"


def _compare(store: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), "--store", str(store)],
                          capture_output=True, text=True)


def _store(tmp_path: Path, flip: int, only_to_phase3: bool = False) -> Path:
    """The baseline with the phase-3 outcome of the first `flip` v10 samples flipped (or
    of the first `flip` that have none, given one)."""
    lines, flipped = [], 0
    for line in BASELINE.read_text().splitlines():
        r = json.loads(line)
        if (r["variant"] == "v10" and flipped < flip
                and not (only_to_phase3 and r["outputs"]["phase3"])):
            r["outputs"]["phase3"] = not r["outputs"]["phase3"]
            flipped += 1
        lines.append(json.dumps(r))
    (tmp_path / "samples.jsonl").write_text("\n".join(lines) + "\n")
    return tmp_path


def test_the_baseline_against_itself_changes_nothing(tmp_path):
    out = _compare(_store(tmp_path, 0))
    assert out.returncode == 0, out.stdout + out.stderr
    assert "all: 0 of 7000 samples changed (0.00%)" in out.stdout


def test_changed_outcomes_beyond_the_bounds_fail(tmp_path):
    few = _compare(_store(tmp_path, 5))           # 5 of 7000: P moves 0.4%, < 1 se
    assert few.returncode == 0 and "all: 5 of 7000" in few.stdout, few.stdout
    many = _compare(_store(tmp_path, 80))         # 80 of 7000 = 1.14%, P(v10) within 1 se
    assert many.returncode == 1 and "OUTSIDE" not in many.stdout, many.stdout
    shifted = _compare(_store(tmp_path, 30, only_to_phase3=True))   # 0.43%, P(v10) + 2.1%
    assert shifted.returncode == 1 and "OUTSIDE" in shifted.stdout, shifted.stdout
