"""Bit-identical behaviour: every shipped single-run scenario's timeseries.csv, from a
shortened run of this checkout and of another (the baseline), compared byte for byte.

Run from the repository root::

    python validation/behaviour/compare_runs.py --base /path/to/baseline/checkout \
        [--t-end 3] [--scenarios migration,two_cell_contact] [--out /tmp/compare_runs]

Each scenario (default: every shipped file that is not a Monte Carlo file, i.e. has no
``base:`` key) is run as ``cellshape run <name> --set time.t_end=<t-end> --no-gif -q``
once with ``PYTHONPATH`` set to this checkout and once to the baseline's, into
``<out>/this/<name>`` and ``<out>/base/<name>`` (removed first if present); then the two ``timeseries.csv`` are compared with ``cmp``.
Prints one line per scenario (``same`` or ``DIFFERENT``) and exits 1 if any differs or
a run fails.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]


def single_run_scenarios(root: Path) -> list[str]:
    """The shipped scenario names that are single runs (Monte Carlo files have ``base:``)."""
    names = []
    for path in sorted((root / "cellshape" / "scenarios").glob("*.yaml")):
        data = yaml.safe_load(path.read_text())
        if isinstance(data, dict) and "base" not in data:
            names.append(path.stem)
    return names


def run(checkout: Path, name: str, t_end: float, out: Path) -> Path:
    shutil.rmtree(out, ignore_errors=True)       # a run refuses an existing directory
    out.parent.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(checkout))
    cmd = [sys.executable, "-m", "cellshape", "run", name, "--set", f"time.t_end={t_end}",
           "--no-gif", "-q", "--out", str(out)]
    subprocess.run(cmd, cwd=checkout, env=env, check=True, stdout=subprocess.DEVNULL)
    return out / "timeseries.csv"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, type=Path, help="the baseline checkout")
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--scenarios", default=None, help="comma-separated (default: all)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/compare_runs"))
    a = ap.parse_args(argv)
    names = a.scenarios.split(",") if a.scenarios else single_run_scenarios(ROOT)
    failed = False
    for name in names:
        try:
            mine = run(ROOT, name, a.t_end, a.out / "this" / name)
            base = run(a.base.resolve(), name, a.t_end, a.out / "base" / name)
        except subprocess.CalledProcessError as exc:
            print(f"{name}: run failed ({exc})")
            failed = True
            continue
        same = subprocess.run(["cmp", "-s", str(mine), str(base)]).returncode == 0
        print(f"{name}: {'same' if same else 'DIFFERENT'} ({mine} vs {base})")
        failed |= not same
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
