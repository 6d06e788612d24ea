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
