"""The `cellshape` command: check | run | validate (montecarlo and bench grow later)."""
from __future__ import annotations

import argparse
import json
import logging
import sys

from . import __version__
from .scenario import ScenarioError

EXIT_BAD_INPUT = 2


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, e.g. --set motility.beta_0=5 or "
                        "--set cells[1].shape.R=4 (repeatable; VALUE is read as YAML)")


def _cmd_check(args) -> int:
    from .scenario import load

    scenario = load(args.scenario, args.overrides)
    sys.stdout.write(scenario.dump())
    return 0


def _cmd_validate(args) -> int:
    if args.what == "fe-convergence":
        from .verification import fe_convergence

        result = fe_convergence(levels=args.levels)
        if args.json:
            print(json.dumps({k: result[k] for k in ("observed_rate", "rates", "h")}))
        else:
            print("Thesis 7.3.1: one large fixed cell with traction forces; L2 error of v")
            print("against the finest mesh (dimensionless parameters).")
            print(f"{'h':>10} {'L2 error':>12} {'rate':>7}")
            rates = [float("nan")] + list(result["rates"])
            for h, e, r in zip(result["h"], result["errors"], rates):
                print(f"{h:10.4g} {e:12.4e} {r:7.3f}")
            print(f"observed rate {result['observed_rate']:.4f} (thesis: 1.8998, theory: 2)")
        return 0
    raise AssertionError(args.what)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cellshape",
        description="Cell-shape evolution during migration and microchannel transit "
                    "(Peng, Vermolen & Weihs 2021).")
    parser.add_argument("--version", action="version", version=f"cellshape {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("check", help="check a scenario file and print it with every default")
    _add_scenario_args(p)
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("validate", help="run a verification or validation study")
    p.add_argument("what", choices=["fe-convergence"],
                   help="fe-convergence: the mesh-refinement study of thesis 7.3.1")
    p.add_argument("--levels", type=int, default=5, help="number of meshes (default 5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_validate)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except ScenarioError as err:
        print(f"cellshape: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("cellshape: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
