"""The commands on one scenario or run directory: check, run, status, plot, animate."""
from __future__ import annotations

import sys

from ..support.errors import EXIT_INTERRUPTED, ScenarioError
from ..scenario.schema import DEFAULT_LIMITS


def _figure_options(args):
    """The `plotting.FigureOptions` of --format, --dpi (and --shapes-at)."""
    from ..output.plotting import FigureOptions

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
    from ..scenario.schema import is_montecarlo_file

    return is_montecarlo_file(path)


def _cmd_check(args) -> int:
    from ..scenario.schema import load

    try:
        scenario = load(args.scenario, args.overrides)
    except ScenarioError as err:
        # a Monte Carlo file loads as a scenario with an unknown key `base`
        if not (err.key == "base" and _is_montecarlo_file(args.scenario)):
            raise
        scenario = None
    if scenario is None:
        from pathlib import Path

        from ..studies import montecarlo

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
        from ..scenario.schema import explain

        sys.stdout.write(explain(scenario))
    else:
        sys.stdout.write(scenario.dump())
    return 0


def _cmd_run(args) -> int:
    from ..output.safefiles import safe_name
    from ..runs.runner import StopRequest, run
    from ..scenario.schema import check_limits, load, named_with_overrides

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
    from ..runs.warmup import warm_up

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

    from ..output.rundir import check_reuse

    try:
        if os.path.isdir(out) and not os.path.islink(out):
            check_reuse(out, overwrite)
    except OSError:
        pass                                  # unreadable: RunWriter says so, exit 3


def _cmd_status(args) -> int:
    from ..support.errors import escape
    from ..studies.montecarlo.directory import is_store, store_status
    from ..output.rundir import run_status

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
    from ..support.errors import OutputConflictError, OutputError
    from ..output.rundir import run_status

    try:
        status, summary = run_status(directory)
    except OutputError:
        from ..studies.montecarlo.directory import is_store

        if is_store(directory):
            raise OutputConflictError(directory, "is a Monte Carlo store, not a run directory: "
                                      "`cellshape montecarlo FILE --out DIR` draws its figures "
                                      "(`cellshape status DIR` reports its samples)") from None
        return                          # not a run directory: rundata.load says what is missing
    if status == "running":
        raise OutputConflictError(directory, f"a cellshape run (pid {summary.get('pid')}) is "
                                             "still writing this directory; wait until it ends")


def _cmd_plot(args) -> int:
    from ..output import rundata
    from ..output.figures import write_figures
    from ..output.interrupts import call_interruptibly
    from ..output.files import DirectoryUpdate
    from ..studies.montecarlo.directory import is_store

    options = _figure_options(args)
    if is_store(args.dir):                  # a Monte Carlo, sweep or sensitivity directory
        from ..studies.montecarlo.redraw import redraw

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
    from ..output.safefiles import output_error

    try:
        return call(*args, **kwargs)
    except OSError as err:
        raise output_error(err) from None


def _animation_name(name: str) -> str:
    """`animate --file`: one file name in DIR (no directory part) with a known extension."""
    from pathlib import PurePath

    from ..output.manifest import valid_name

    expected = "a file name in DIR (no directory part) ending in .gif, .webp, .png or .apng"
    if (not valid_name(name) or PurePath(name).name != name or name.startswith(".")
            or PurePath(name).suffix.lower() not in (".gif", ".webp", ".png", ".apng")):
        raise ScenarioError("--file", "", expected, name)
    return name


def _animate(run, path, **kwargs):
    """write_animation's path and frame count (the pixels stay in the drawing process)."""
    from ..output.animation import write_animation

    path, n, _ = write_animation(run, path, **kwargs)
    return path, n


def _cmd_animate(args) -> int:
    from ..output import rundata
    from ..output.interrupts import call_interruptibly
    from ..output.files import DirectoryUpdate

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
