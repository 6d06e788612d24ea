"""The `cellshape` command line: its subcommands and options (`build_parser`)."""
from __future__ import annotations

import argparse

from .._version import __version__
from ..scenario.schema import DEFAULT_LIMITS
from .runcommands import _cmd_animate, _cmd_check, _cmd_plot, _cmd_run, _cmd_status
from .studycommands import (_cmd_bench, _cmd_calibrate, _cmd_montecarlo, _cmd_sensitivity,
                            _cmd_validate)


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, e.g. --set motility.beta_0=5 or "
                        "--set cells[1].shape.R=4 (repeatable; VALUE is read as YAML)")


def _add_figure_args(p: argparse.ArgumentParser, shapes_at: bool = True) -> None:
    p.add_argument("--format", dest="formats", metavar="FMT[,FMT]",
                   help="figure formats, comma-separated, of png, svg, pdf (default png)")
    p.add_argument("--dpi", type=float, help="resolution of png figures and of the images "
                   "inside svg/pdf (default 130; Monte Carlo plots 120)")
    if shapes_at:
        p.add_argument("--shapes-at", metavar="T[,T]",
                       help="times (min) drawn in shapes.png besides the detected events")


def _add_cluster_args(p: argparse.ArgumentParser) -> None:
    """--workers | --scheduler: where a study's Dask work runs."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int,
                       help="worker processes of a local Dask cluster (default: CPU count)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="address of an existing Dask scheduler, e.g. tcp://host:8786")


def _add_study_args(p: argparse.ArgumentParser, resume: str, figures: str, quiet: str) -> None:
    """--out, --workers | --scheduler, --no-plots, the figure options and -q of a study."""
    p.add_argument("--out", help=f"output directory (default results/<name>); {resume}")
    _add_cluster_args(p)
    p.add_argument("--no-plots", action="store_true", help=f"do not write {figures}")
    _add_figure_args(p, shapes_at=False)
    p.add_argument("-q", "--quiet", action="store_true", help=quiet)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cellshape",
        description="Cell-shape evolution during migration and microchannel transit "
                    "(Peng, Vermolen & Weihs 2021).")
    parser.add_argument("--version", action="version", version=f"cellshape {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    # -v also after the subcommand; SUPPRESS: an absent -v there keeps the top-level value
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                        help="log progress details")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_parser = sub.add_parser

    def add_parser(*a, **kw):
        return _add_parser(*a, parents=[common], **kw)

    sub.add_parser = add_parser

    p = sub.add_parser("check", help="check a scenario (or Monte Carlo) file and print the "
                                     "scenario with every default")
    _add_scenario_args(p)
    p.add_argument("--explain", action="store_true",
                   help="comment every key with its meaning and unit")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("run", help="run a scenario and write its result files")
    _add_scenario_args(p)
    p.add_argument("--out", help="output directory (default results/<scenario name>)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run in --out (the files cellshape wrote there go, "
                        "other files stay); without it a run directory is left as it is")
    p.add_argument("--seed", type=int, help="seed of the run (default: the scenario's seed)")
    p.add_argument("--no-gif", action="store_true", help="do not write animation.gif")
    p.add_argument("--gif-every", type=int, default=1, metavar="K",
                   help="draw every K-th output time into the animation (default 1)")
    p.add_argument("--fps", type=float, default=10.0, help="animation frames per second (default 10)")
    p.add_argument("--gif-substrate", action="store_true",
                   help="add a panel of the substrate displacement |u| (um) to the animation")
    p.add_argument("--vtk", action="store_true", help="write fields.pvd + fields/*.vtu for ParaView")
    p.add_argument("--vtk-every", type=int, default=1, metavar="K",
                   help="write every K-th output time to VTK (default 1)")
    p.add_argument("--max-memory", type=float, metavar="GB",
                   help="refuse a run whose estimated memory exceeds GB (default "
                        f"{DEFAULT_LIMITS.max_memory_gb:g}; README, Limits)")
    p.add_argument("--no-limits", action="store_true",
                   help="lift the caps on steps, output rows, mesh vertices and memory")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _add_figure_args(p)
    p.set_defaults(func=_cmd_run)

    for name in ("status", "check-run"):
        p = sub.add_parser(name, help="status of a run directory: completed, failed, "
                                      "interrupted, running, or killed (exit 0 only for "
                                      "completed or running)")
        p.add_argument("dir", help="a directory written by `cellshape run` (or a Monte Carlo "
                                   "store: its samples per variant, verified)")
        p.set_defaults(func=_cmd_status)

    p = sub.add_parser("plot", help="draw every figure of a run from its directory's files")
    p.add_argument("dir", help="a run's output directory (finished, failed or interrupted)")
    _add_figure_args(p)
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("animate", help="draw the animation of a run from its directory's files")
    p.add_argument("dir", help="a run's output directory (finished, failed or interrupted)")
    p.add_argument("--every", type=int, default=1, metavar="K",
                   help="draw every K-th output time (and the last; default 1)")
    p.add_argument("--fps", type=float, default=10.0, help="frames per second (default 10)")
    p.add_argument("--substrate", action="store_true",
                   help="add a panel of the substrate displacement |u| (um)")
    p.add_argument("--file", default="animation.gif",
                   help="file name in DIR (no directory part); .gif, .webp, .png or .apng "
                        "(animated PNG) (default animation.gif)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_cmd_animate)

    p = sub.add_parser("montecarlo", help="run (or resume) a Monte Carlo study on Dask")
    p.add_argument("mc", help="Monte Carlo YAML file (base scenario, distributions, variants)")
    p.add_argument("--out", help="output directory (default results/<name>); re-running resumes")
    p.add_argument("--samples", type=int, help="samples per variant (default: the file's)")
    _add_cluster_args(p)
    p.add_argument("--variants", help="comma-separated variants to run (default: all)")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--observed", metavar="CSV",
                   help="CSV file of observed transits to compare the variants with (instead "
                        "of the file's `observed`; docs/howto/montecarlo.md)")
    p.add_argument("--repair", action="store_true",
                   help="drop the bad records of DIR's samples.jsonl (damaged, changed, "
                        "duplicated, of a wrong seed) and run their samples again")
    p.add_argument("--rerun", metavar="VARIANT:INDEX",
                   help="run that sample alone again (same seed and drawn values) to a full run "
                        "directory --out; MC may then be the Monte Carlo directory")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _add_figure_args(p, shapes_at=False)
    p.set_defaults(func=_cmd_montecarlo)

    p = sub.add_parser("sensitivity", help="Sobol indices or Morris screening of a study's "
                       "outputs over parameter ranges (SALib), on Dask")
    p.add_argument("file", help="sensitivity YAML file (a Monte Carlo file with method: and "
                   "uniform parameter ranges)")
    _add_study_args(p, "re-running resumes", "the bar charts", "no progress display")
    p.set_defaults(func=_cmd_sensitivity)

    p = sub.add_parser("calibrate", help="infer parameters from observed transits by "
                       "ABC-SMC (pyABC) on Dask; needs the extra .[calibrate]")
    p.add_argument("file", help="calibration YAML file (base, priors, observed data, budget)")
    _add_study_args(p, "re-running resumes from its history", "the figures", "no progress lines")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("validate", help="run a verification or validation study")
    p.add_argument("what", choices=["fe-convergence"],
                   help="fe-convergence: the mesh-refinement study of thesis 7.3.1")
    p.add_argument("--levels", type=int, default=5, help="number of meshes (default 5)")
    p.add_argument("--nodes", type=int, default=400,
                   help="force points on the cell membrane (default 400: a large cell whose "
                        "traction points are denser than the mesh)")
    p.add_argument("--forces", choices=["dirac", "gaussian"], default="dirac",
                   help="point forces as Dirac deltas (default) or Gaussians (thesis Part II)")
    p.add_argument("--exclude-radius", type=float, default=None,
                   help="measure the error only farther than this from every force point")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_validate)
    p = sub.add_parser("bench", help="time the steps of real scenarios and report where time goes")
    p.add_argument("--steps", type=int, default=300, help="steps timed per scenario, at most to the channel exit (default 300: a whole SNB10 transit)")
    p.add_argument("--workers", type=int, default=None, help="Monte Carlo workers to project for")
    p.add_argument("--scenarios", help="comma-separated shipped scenario names (default: "
                   "every shipped single-run scenario)")
    p.add_argument("--mesh-h", help="also time the first scenario at these comma-separated "
                   "mesh.h values (um), e.g. 2,0.5: the cost of a step against the mesh")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_bench)
    return parser
