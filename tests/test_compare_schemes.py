"""validation/substrate_scheme/compare_schemes.py at toy size: the two substrate schemes of a
short two-cell run differ far less than the implicit scheme's own dt error."""
import importlib.util
from pathlib import Path

ROOT = Path(__file__).parent.parent
SCRIPT = ROOT / "validation" / "substrate_scheme" / "compare_schemes.py"


def _script():
    spec = importlib.util.spec_from_file_location("compare_schemes", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_schemes_differ_less_than_the_time_step_does():
    row = _script().compare("two_cell_contact", [1, 2], t_end=0.5)
    paired, quiet, dt_error = row["lagged_vs_implicit"], row["lagged_vs_implicit_quiet"], row["dt_error"]
    assert len(paired) == 2 and len(row["seeds"]) == 1
    assert dt_error["nodes"] > 0 and dt_error["u"] > 0          # dt / 2 is another run
    assert 0 < quiet["u"] < 0.5 * dt_error["u"]                  # the schemes do differ, a little
    assert max(p["nodes"] for p in paired) < 0.5 * row["seeds"][0]["nodes"]
    assert "wound" in quiet and "switch" not in quiet            # a wound, no differentiation
