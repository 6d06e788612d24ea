"""The Mak et al. (2013) validation report computes what it says from the samples."""
import importlib.util
import json
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
spec = importlib.util.spec_from_file_location("mak_report", ROOT / "validation/mak2013/report.py")
report = importlib.util.module_from_spec(spec)
spec.loader.exec_module(report)


def _record(variant, index, phase3, durations, fallback):
    return {"variant": variant, "index": index, "seed": index, "status": "completed", "error": None,
            "parameters": {}, "wall_time_s": 1.0,
            "outputs": {"phase3": phase3, "transit_complete": True, "max_fallback": fallback,
                        "phase_durations": dict(zip("1234", durations))}}


def test_report_numbers_and_missing_experiment(tmp_path):
    recs = [_record("chemotaxis", i, i < 3, [5.0 + i, 4.0 + 0.1 * i, 3.0 if i < 3 else None, 2.0 + 0.2 * i], 0.6 if i < 3 else 0.2)
            for i in range(10)]
    recs += [_record("v10", i, i < 2, [5.0 - 0.1 * i, 4.0 + i, 2.0 if i < 2 else None, 2.5 + 0.1 * i], 0.7 if i < 2 else 0.1)
             for i in range(10)]
    (tmp_path / "samples.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    summary = {"root_seed": 1, "samples": 10, "tolerances": [0.5],
               "variants": {v: {"tolerance": 0.5, "phase3_vs_tolerance": None} for v in ("chemotaxis", "v10")}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    text, findings = report.build_report(tmp_path, None)
    assert "| chemotaxis | 10 | 0.300 ± 0.145" in text          # sqrt(0.3 * 0.7 / 10)
    assert "missing (1)" in text and "no comparison is made" in text
    z = abs(0.3 - 0.2) / math.hypot(math.sqrt(0.21 / 10), math.sqrt(0.16 / 10))
    assert findings["chemotaxis_equals_v10"]["z"] == pytest.approx(z)
    assert findings["chemotaxis_equals_v10"]["holds"]


def test_wilson_interval_brackets_and_handles_zero():
    lo, hi = report.wilson(0.0, 100)
    assert lo == 0.0 and 0.03 < hi < 0.04
    lo, hi = report.wilson(0.5, 100)
    assert lo == pytest.approx(0.4038, abs=1e-3) and hi == pytest.approx(0.5962, abs=1e-3)


def test_thesis_implied_p_phase3_in_both_readings():
    """Table 7.6's n and MC error imply P(phase 3) (issue 14): absolute reading
    sqrt(p(1-p)/n) -> 0.138 / 0.155 / 0.275 / 0.193 (or the complements), relative reading
    sqrt((1-p)/(p n)) -> 0.894 / 0.884 / 0.834 / 0.865; each reproduces its error."""
    expected = {"chemotaxis": (0.138, 0.894), "v10": (0.155, 0.884), "v6_15": (0.275, 0.834),
                "v6_20": (0.193, 0.865)}
    for name, (absolute, relative) in expected.items():
        n, e = report.THESIS_TABLE_7_6[name]
        d = report.thesis_implied(n, e)
        assert d["absolute"][0] == pytest.approx(absolute, abs=5e-4)
        assert d["absolute"][1] == pytest.approx(1 - absolute, abs=5e-4)
        assert d["relative"] == pytest.approx(relative, abs=5e-4)
        for p in d["absolute"]:
            assert math.sqrt(p * (1 - p) / n) == pytest.approx(e, rel=1e-9)
        assert report.relative_error(d["relative"], n) == pytest.approx(e, rel=1e-9)
    lines, implied = report.thesis_section({"v10": (0.3, math.sqrt(0.21 / 100), 100)})
    text = "\n".join(lines)
    assert "0.155 (or 0.845) | 0.884 | 0.300 ± 0.046 | 0.153 | 100" in text
    assert implied["v10"]["ours"]["relative_error"] == pytest.approx(math.sqrt(0.7 / 30))
