"""Synthetic observed transits for a calibration file: `n` transits per group at the
file's `truth`, through the calibration's own forward model, written in the observed CSV
format (cellshape.studies.montecarlo.observed).

    python3 synthetic.py recovery.yaml [--n 200] [--seed 2021] [--out synthetic_transits.csv]
"""
import argparse
from pathlib import Path

from cellshape.studies import calibration
from cellshape.scenario import yamlfile

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("file")
parser.add_argument("--n", type=int, default=200, help="transits per group (default 200)")
parser.add_argument("--seed", type=int, default=2021, help="root seed of the data (default 2021)")
parser.add_argument("--out", help="CSV written (default: the file's observed: path)")
args = parser.parse_args()
raw = yamlfile.read(Path(args.file))
out = args.out or Path(args.file).parent / raw["observed"]
rows = calibration.synthesise(args.file, raw["truth"], args.n, args.seed, out)
print(f"{out}: {sum(r['status'] == 'completed' for r in rows)} transits "
      f"({sum(r['status'] != 'completed' for r in rows)} failed) at {raw['truth']}")
