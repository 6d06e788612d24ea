"""The `cellshape` command: check | run | plot | animate | montecarlo | validate | bench."""
from __future__ import annotations

import argparse
import json
import logging
import sys

from ._version import __version__
from .support.errors import EXIT_INTERRUPTED, CellshapeError, ScenarioError
from .scenario.schema import DEFAULT_LIMITS

EXIT_BAD_INPUT = ScenarioError.exit_code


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


def _add_study_args(p: argparse.ArgumentParser, resume: str, figures: str, quiet: str) -> None:
    """--out, --workers | --scheduler, --no-plots, the figure options and -q of a study."""
    p.add_argument("--out", help=f"output directory (default results/<name>); {resume}")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int,
                       help="worker processes of a local Dask cluster (default: CPU count)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--no-plots", action="store_true", help=f"do not write {figures}")
    _add_figure_args(p, shapes_at=False)
    p.add_argument("-q", "--quiet", action="store_true", help=quiet)


def _figure_options(args):
    """The `plotting.FigureOptions` of --format, --dpi (and --shapes-at)."""
    from .output.plotting import FigureOptions

    return FigureOptions.from_text(args.formats, args.dpi, getattr(args, "shapes_at", None))


def _limits(args):
    """The resource caps of `scenario.check_limits` from --no-limits and --max-memory."""
    import dataclasses

    if args.max_memory is not None and not (args.max_memory > 0 and args.max_memory < 1e9):
        raise ScenarioError("--max-memory", "", "a number of GB > 0", args.max_memory)
    if args.no_limits:
        return None
    if args.max_memory is not None:
        return dataclasses.replace(DEFAULT_LIMITS, max_memory_gb=args.max_memory)
    return DEFAULT_LIMITS


def _notify(message: str) -> None:
    print(f"cellshape: {message}", file=sys.stderr, flush=True)


def _is_montecarlo_file(path: str) -> bool:
    from .scenario.schema import is_montecarlo_file

    return is_montecarlo_file(path)


def _cmd_check(args) -> int:
    from .scenario.schema import load

    try:
        scenario = load(args.scenario, args.overrides)
    except ScenarioError as err:
        # a Monte Carlo file loads as a scenario with an unknown key `base`
        if not (err.key == "base" and _is_montecarlo_file(args.scenario)):
            raise
        scenario = None
    if scenario is None:
        from pathlib import Path

        from .studies import montecarlo

        if args.overrides:
            raise ScenarioError(args.scenario, "--set", "no --set for a Monte Carlo file "
                                "(its `set:` key overrides the base scenario)")
        mc = montecarlo.load(args.scenario)       # checks every variant and distribution
        groups = ", ".join(dict.fromkeys(v.group or v.name for v in mc.variants.values()))
        points = f", {len(mc.variants)} sweep points" if mc.sweep else ""
        print(f"# {args.scenario}: a valid Monte Carlo file ({mc.samples} samples per "
              f"{'point' if mc.sweep else 'variant'}; variants: {groups}{points}); run it with "
              "`cellshape montecarlo`.")
        print(f"# Its base scenario {mc.base}, resolved (before the file's `set` and draws):")
        scenario = load(Path(mc.base))
    if args.explain:
        from .scenario.schema import explain

        sys.stdout.write(explain(scenario))
    else:
        sys.stdout.write(scenario.dump())
    return 0


def _cmd_run(args) -> int:
    from .output.safefiles import safe_name
    from .runs.runner import StopRequest, run
    from .scenario.schema import check_limits, load, named_with_overrides

    if args.seed is not None and args.seed < 0:
        raise ScenarioError("--seed", "", "an integer >= 0", args.seed)
    for name in ("gif_every", "vtk_every"):
        if getattr(args, name) < 1:
            raise ScenarioError("--" + name.replace("_", "-"), "", "an integer >= 1",
                                getattr(args, name))
    if args.fps <= 0:
        raise ScenarioError("--fps", "", "a number > 0", args.fps)
    figure_options = _figure_options(args)
    limits = _limits(args)
    try:
        scenario = load(args.scenario, args.overrides, limits=limits)
    except ScenarioError as err:
        # a Monte Carlo file loads as a scenario with an unknown key `base`: say what it is
        if err.key == "base" and _is_montecarlo_file(args.scenario):
            raise ScenarioError(args.scenario, "base", "a scenario file; this is a Monte "
                                f"Carlo file: use `cellshape montecarlo {args.scenario}`") from None
        raise
    source = args.scenario + (" (with --set)" if args.overrides else "")
    # the animation is drawn from the snapshots on disk: no field is kept in memory
    check_limits(scenario, limits, source, keep_fields=False)
    out = args.out or f"results/{safe_name(scenario.name)}"
    if args.overrides:      # the name in summary.json and the figures' titles says so
        scenario = scenario.replace(name=named_with_overrides(scenario.name, args.overrides))
    command = " ".join(["cellshape run", args.scenario] +
                       [f"--set {o}" for o in args.overrides])
    _refused_early(out, args.overwrite)
    from .runs.warmup import warm_up

    warm_up(_notify)   # the compiled kernels, under a lock (see cellshape.runs.warmup)
    stop = StopRequest()
    with stop.installed():
        summary, _ = run(scenario, out, seed=args.seed, gif=not args.no_gif, vtk=args.vtk,
                         overwrite=args.overwrite,
                         progress=None if not args.quiet else False, stop=stop,
                         gif_every=args.gif_every, fps=args.fps,
                         gif_substrate=args.gif_substrate, vtk_every=args.vtk_every,
                         figure_options=figure_options,
                         provenance=[f"written by: {command}",
                                     "--set overrides applied: " + ("; ".join(args.overrides) or "none")])
    status = summary["status"]
    print(f"{status}: {summary['steps']} steps, t = {summary['t_end']:.4g} min, "
          f"{summary['wall_time_s']:.1f} s wall; results in {out}/"
          + (f" ({summary['reason']})" if status == "completed" and summary.get("reason") else ""))
    if status == "failed":
        print(f"cellshape: run failed: {summary['reason']}", file=sys.stderr)
        return 1
    return EXIT_INTERRUPTED if status == "interrupted" else 0


def _refused_early(out: str, overwrite: bool) -> None:
    """An --out that `run` will refuse (a run without --overwrite, a foreign folder) is
    refused before the kernels and the simulation are set up; the rest `RunWriter` says."""
    import os

    from .output.rundir import check_reuse

    try:
        if os.path.isdir(out) and not os.path.islink(out):
            check_reuse(out, overwrite)
    except OSError:
        pass                                  # unreadable: RunWriter says so, exit 3


def _cmd_status(args) -> int:
    from .support.errors import escape
    from .studies.montecarlo.directory import is_store, store_status
    from .output.rundir import run_status

    if is_store(args.dir):
        code, line = store_status(args.dir)
        print(line)
        return code
    status, summary = run_status(args.dir)
    line = f"{args.dir}: {status}"
    if status == "killed":
        line += (f" (summary.json says running: pid {summary.get('pid')} on "
                 f"{summary.get('host')}, started {summary.get('started')}, is gone; the "
                 "files are those of a run cut off anywhere)")
    elif status == "running":
        line += f" (pid {summary.get('pid')} on {summary.get('host')}, started {summary.get('started')})"
    else:
        line += (f": {summary.get('steps')} of {summary.get('steps_planned')} steps, "
                 f"t = {summary.get('t_end')} min, seed {summary.get('seed')}")
        if summary.get("reason"):
            line += f"; {summary['reason']}"
    print(escape(line))                 # summary.json's values: no control character echoed
    return {"completed": 0, "running": 0}.get(status, 1)


def _not_running(directory: str) -> None:
    """A run directory that a live run is still writing is left alone (exit 3)."""
    from .support.errors import OutputConflictError, OutputError
    from .output.rundir import run_status

    try:
        status, summary = run_status(directory)
    except OutputError:
        from .studies.montecarlo.directory import is_store

        if is_store(directory):
            raise OutputConflictError(directory, "is a Monte Carlo store, not a run directory: "
                                      "`cellshape montecarlo FILE --out DIR` draws its figures "
                                      "(`cellshape status DIR` reports its samples)") from None
        return                          # not a run directory: rundata.load says what is missing
    if status == "running":
        raise OutputConflictError(directory, f"a cellshape run (pid {summary.get('pid')}) is "
                                             "still writing this directory; wait until it ends")


def _cmd_plot(args) -> int:
    from .output import rundata
    from .output.figures import write_figures
    from .output.interrupts import call_interruptibly
    from .output.files import DirectoryUpdate
    from .studies.montecarlo.directory import is_store

    options = _figure_options(args)
    if is_store(args.dir):                  # a Monte Carlo, sweep or sensitivity directory
        from .studies.montecarlo.redraw import redraw

        for path in redraw(args.dir, options):
            print(path)
        return 0
    _not_running(args.dir)
    run = rundata.load(args.dir)
    with DirectoryUpdate(args.dir, "plot") as update:
        drawn = _drawn(call_interruptibly, write_figures, run, update.staging,
                       options=options)
        for path in update.publish([p.name for p in drawn]):
            print(path)
    return 0


def _drawn(call, *args, **kwargs):
    """call(*args, **kwargs), an OSError from writing the files as a one-line OutputError."""
    from .output.safefiles import output_error

    try:
        return call(*args, **kwargs)
    except OSError as err:
        raise output_error(err) from None


def _animation_name(name: str) -> str:
    """`animate --file`: one file name in DIR (no directory part) with a known extension."""
    from pathlib import PurePath

    from .output.manifest import valid_name

    expected = "a file name in DIR (no directory part) ending in .gif, .webp, .png or .apng"
    if (not valid_name(name) or PurePath(name).name != name or name.startswith(".")
            or PurePath(name).suffix.lower() not in (".gif", ".webp", ".png", ".apng")):
        raise ScenarioError("--file", "", expected, name)
    return name


def _animate(run, path, **kwargs):
    """write_animation's path and frame count (the pixels stay in the drawing process)."""
    from .output.animation import write_animation

    path, n, _ = write_animation(run, path, **kwargs)
    return path, n


def _cmd_animate(args) -> int:
    from .output import rundata
    from .output.interrupts import call_interruptibly
    from .output.files import DirectoryUpdate

    if args.every < 1:
        raise ScenarioError("--every", "", "an integer >= 1", args.every)
    if args.fps <= 0:
        raise ScenarioError("--fps", "", "a number > 0", args.fps)
    name = _animation_name(args.file)
    _not_running(args.dir)
    run = rundata.load(args.dir)
    with DirectoryUpdate(args.dir, "animate") as update:
        _, n = _drawn(call_interruptibly, _animate, run, update.staging / name,
                      every=args.every, fps=args.fps, substrate=args.substrate,
                      progress=False if args.quiet else None)
        path, = update.publish([name])
    print(f"{path}: {n} frames at {args.fps:g} fps")
    return 0


def _cmd_montecarlo(args) -> int:
    import signal

    from .studies import montecarlo

    if args.rerun is not None:
        return _rerun(args)
    mc = montecarlo.load(args.mc, observed=args.observed is None)
    if args.observed is not None:
        mc = mc.with_observed(args.observed)          # instead of the file's `observed`
    variants = None
    if args.variants is not None:
        variants = mc.select([v.strip() for v in args.variants.split(",") if v.strip()],
                             "--variants")
    if args.samples is not None and args.samples < 1:
        raise ScenarioError("--samples", "", "an integer >= 1", args.samples)
    if args.workers is not None and args.workers < 1:
        raise ScenarioError("--workers", "", "an integer >= 1", args.workers)
    figure_options = _figure_options(args)
    if not args.verbose:
        import distributed  # noqa: F401 - importing it sets its loggers up; quieten them after

        logging.getLogger("distributed").setLevel(logging.ERROR)
    from .output.safefiles import safe_name

    out = args.out or f"results/{safe_name(mc.name)}"     # one path component, as for runs

    def on_term(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        summary = montecarlo.run(mc, out, samples=args.samples, workers=args.workers,
                                 scheduler=args.scheduler, variants=variants,
                                 progress=False if args.quiet else None, plots=not args.no_plots,
                                 repair=args.repair, figure_options=figure_options)
    finally:
        signal.signal(signal.SIGTERM, previous)
    for name, entry in summary["variants"].items():
        line = f"{name}: {entry['records']}/{entry['samples_planned']} samples"
        if entry.get("p_phase3") is not None:
            tol = "drawn" if entry["tolerance"] is None else f"{entry['tolerance']:g} um"
            from .observation.stats import wilson_interval

            lo, hi = wilson_interval(round(entry["p_phase3"] * entry["n"]), entry["n"])
            line += (f", P(phase 3) = {entry['p_phase3']:.3f} (95% Wilson interval "
                     f"{lo:.3f}-{hi:.3f}, n = {entry['n']}; tolerance {tol})")
        line += f", {entry['failures']} failed"
        print(line)
    if summary.get("observed"):
        from .studies.montecarlo.summary import observed_lines

        for line in observed_lines(summary["observed"]):
            print(line)
    print(f"results in {out}/")
    return 0


def _rerun(args) -> int:
    """One sample of a Monte Carlo (file or directory) again, as a full run directory."""
    from .api import run
    from .scenario.schema import from_data

    variant, sep, index = args.rerun.rpartition(":")
    if not sep or not index.isdigit() or not variant:
        raise ScenarioError("--rerun", "", "VARIANT:INDEX (e.g. v10:17)", args.rerun)
    if not args.out:
        raise ScenarioError("--rerun", "--out", "the run directory to write the sample to")
    from .studies.montecarlo.redraw import definition

    mc = definition(args.mc)
    source = mc.source
    if variant not in mc.variants:
        raise ScenarioError("--rerun", variant, f"a variant of {source} (one of "
                            f"{', '.join(mc.variants)})")
    sample = mc.sample(variant, int(index))
    scenario = from_data(sample.data, f"{source} (sample {variant}:{index})")
    r = run(scenario, args.out, gif=not args.no_plots, plots=not args.no_plots,
            progress=False if args.quiet else None)
    drawn = ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
                      for k, v in sample.parameters.items())
    print(f"sample {variant}:{index} (seed {sample.seed}{'; ' + drawn if drawn else ''}): "
          f"{r.status}; results in {args.out}/")
    return 0 if r.status == "completed" else 1


def _study(args, name: str, call):
    """A Dask study's shared set-up: --workers checked, Dask's loggers quietened (unless
    -v), ``--out`` defaulting to results/<name>, and SIGTERM as Ctrl-C while
    ``call(out)`` runs; returns (out, what call returned)."""
    import signal

    if args.workers is not None and args.workers < 1:
        raise ScenarioError("--workers", "", "an integer >= 1", args.workers)
    if not args.verbose:
        import distributed  # noqa: F401 - importing it sets its loggers up; quieten them after

        logging.getLogger("distributed").setLevel(logging.ERROR)
    from .output.safefiles import safe_name

    out = args.out or f"results/{safe_name(name)}"

    def on_term(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        return out, call(out)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _cmd_calibrate(args) -> int:
    from .studies import calibration

    calibration.require_pyabc()          # before the file: a missing extra is one line
    cal = calibration.load(args.file)
    figure_options = _figure_options(args)
    out, summary = _study(args, cal.name, lambda out: calibration.run(
        cal, out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet,
        plots=not args.no_plots, figure_options=figure_options))
    for line in calibration.describe(summary):
        print(line)
    print(f"results in {out}/")
    return 0


def _cmd_sensitivity(args) -> int:
    from .studies.montecarlo import sensitivity

    study = sensitivity.load(args.file)
    figure_options = _figure_options(args)
    out, results = _study(args, study.mc.name, lambda out: sensitivity.run(
        study, out, workers=args.workers, scheduler=args.scheduler,
        progress=False if args.quiet else None, plots=not args.no_plots,
        figure_options=figure_options))
    print(f"{study.method}: {results['runs']} runs over {len(study.problem['names'])} "
          f"parameters ({results['confidence']:.0%} bootstrap intervals)")
    for line in sensitivity.describe(results):
        print(line)
    print(f"results in {out}/")
    return 0


def _cmd_validate(args) -> int:
    if args.what == "fe-convergence":
        from .studies.verification import fe_convergence

        result = fe_convergence(levels=args.levels, n_nodes=args.nodes, forces=args.forces,
                                exclude_radius=args.exclude_radius)
        if args.json:
            keys = ("observed_rate", "pairwise_rates", "pairwise_errors", "rates_vs_finest",
                    "rates", "h", "errors", "theory")
            out = {k: result[k] for k in keys if k in result}
            out["configuration"] = {"n_nodes": args.nodes, "forces": args.forces,
                                    "exclude_radius": args.exclude_radius}
            print(json.dumps(out))
            return 0
        print("Thesis 7.3.1: one large fixed cell pulling with traction point forces (Eq 7.4) on")
        print(f"the unit square, dimensionless parameters; {args.nodes} force points, "
              f"{args.forces} forces" + (f", error away from the forces (r > {args.exclude_radius})"
                                          if args.exclude_radius else "") + ".")
        print("L2 error of the velocity against the finest mesh (the thesis's measure):")
        print(f"{'h':>10} {'L2 error':>12} {'rate':>7} {'rate (consecutive meshes)':>26}")
        rates = [float("nan")] + list(result["rates_vs_finest"])
        pair = [float("nan")] + list(result["pairwise_rates"]) + [float("nan")]
        for h, e, r, q in zip(result["h"], result["errors"], rates, pair):
            print(f"{h:10.4g} {e:12.4e} {r:7.3f} {q:26.3f}")
        print(f"observed rate {result['observed_rate']:.4f}: the last consecutive-mesh rate "
              "(the rates against the finest mesh are biased upwards at the last level); "
              "thesis: 1.8998")
        print(f"Theory: {result['theory']}.")
        print("(--forces gaussian: smooth forces; --exclude-radius 0.1: the error away from the "
              "force points; --nodes 40: point forces sparser than the mesh.)")
        return 0
    raise AssertionError(args.what)


def _cmd_bench(args) -> int:
    from .runs.bench import format_report, run_bench

    names = args.scenarios.split(",") if args.scenarios else None   # every single-run one
    mesh_h = None
    if args.mesh_h:
        try:
            mesh_h = tuple(float(h) for h in args.mesh_h.split(","))
        except ValueError:
            mesh_h = ()
        if not mesh_h or not all(h > 0 for h in mesh_h):
            raise ScenarioError("--mesh-h", "", "comma-separated positive mesh.h values (um), "
                                "e.g. 2,0.5", args.mesh_h)
    report = run_bench(names, steps=args.steps, workers=args.workers, mesh_h=mesh_h)
    print(json.dumps(report) if args.json else format_report(report))
    return 0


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
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int,
                       help="worker processes of a local Dask cluster (default: CPU count)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="address of an existing Dask scheduler, e.g. tcp://host:8786")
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


def _single_threaded_blas() -> None:
    """One BLAS thread per process unless the user says otherwise.

    The meshes here are small (~10^4 unknowns): multithreaded OpenBLAS made the solver's
    small products and SuperLU solves 2-100x slower on this 2-core class of machine, and
    the Monte Carlo already uses one worker process per core.  Set before numpy loads.
    """
    import os

    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")


def _on_term(signum, frame):
    """SIGTERM as Ctrl-C: KeyboardInterrupt, exit 130, wherever it lands."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    previous_term = signal.signal(signal.SIGTERM, _on_term) if main_thread else None
    try:
        return _main(argv)
    except KeyboardInterrupt:            # before or after the command's own handling
        print("cellshape: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous_term)


def console() -> None:
    """The `cellshape` program: `main`, then exit.  An interrupted command (exit 130)
    leaves at once, without the interpreter's clean-up of its modules (~0.5 s of CPU with
    numba, scipy and matplotlib loaded, seconds on a busy machine): its files are already
    closed and its directory committed.  A signal during the clean-up of any other
    command ends it at once with the command's exit code."""
    import os
    import signal

    code = main()

    def leave(signum=None, frame=None):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)

    if code == EXIT_INTERRUPTED:
        leave()
    for sig in (signal.SIGINT, signal.SIGTERM):     # the clean-up cut short, same code
        signal.signal(sig, leave)
    sys.exit(code)


def _main(argv: list[str] | None) -> int:
    _single_threaded_blas()
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger().setLevel(logging.INFO if args.verbose else logging.WARNING)
    logging.getLogger("skfem").setLevel(logging.WARNING)   # ~24 INFO lines of mesh set-up
    import warnings

    from pathlib import Path

    from .support.errors import escape
    from .scenario.schema import ScenarioWarning

    def one_line(message, category, filename, lineno, file=None, line=None):
        """Every warning as one escaped line: a library's (numpy, matplotlib) too, with its
        category and origin instead of the raw two-line form with the source line."""
        text = escape(str(message))                    # a line break too: one line
        if not issubclass(category, ScenarioWarning):
            text = f"{category.__name__} ({escape(Path(filename).name)}:{lineno}): {text}"
        print(f"cellshape: warning: {text}", file=sys.stderr)

    warnings.showwarning = one_line
    try:
        if args.func in (_cmd_validate, _cmd_bench):   # `run`: after its scenario is checked
            from .runs.warmup import warm_up

            warm_up(_notify)   # the compiled kernels, under a lock (see cellshape.runs.warmup)
        return args.func(args)
    except CellshapeError as err:
        print(f"cellshape: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("cellshape: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError:
        print("cellshape: error: out of memory (the estimate of README, Limits, was passed: "
              "lower mesh.h, time.t_end or the outputs)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    console()
