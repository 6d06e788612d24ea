"""The study commands: montecarlo (with --rerun), sensitivity, calibrate, validate, bench."""
from __future__ import annotations

import contextlib
import json
import logging
import signal

from ..support.errors import ScenarioError
from .runcommands import _figure_options


def _cmd_montecarlo(args) -> int:
    from ..studies import montecarlo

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
    from ..output.safefiles import safe_name

    out = args.out or f"results/{safe_name(mc.name)}"     # one path component, as for runs

    with _signals_as_ctrl_c():
        summary = montecarlo.run(mc, out, samples=args.samples, workers=args.workers,
                                 scheduler=args.scheduler, variants=variants,
                                 progress=False if args.quiet else None, plots=not args.no_plots,
                                 repair=args.repair, figure_options=figure_options)
    for name, entry in summary["variants"].items():
        line = f"{name}: {entry['records']}/{entry['samples_planned']} samples"
        if entry.get("p_phase3") is not None:
            tol = "drawn" if entry["tolerance"] is None else f"{entry['tolerance']:g} um"
            from ..observation.stats import wilson_interval

            lo, hi = wilson_interval(round(entry["p_phase3"] * entry["n"]), entry["n"])
            line += (f", P(phase 3) = {entry['p_phase3']:.3f} (95% Wilson interval "
                     f"{lo:.3f}-{hi:.3f}, n = {entry['n']}; tolerance {tol})")
        line += f", {entry['failures']} failed"
        print(line)
    if summary.get("observed"):
        from ..studies.montecarlo.summary import observed_lines

        for line in observed_lines(summary["observed"]):
            print(line)
    print(f"results in {out}/")
    return 0


def _rerun(args) -> int:
    """One sample of a Monte Carlo (file or directory) again, as a full run directory."""
    from ..api import run
    from ..scenario.schema import from_data

    variant, sep, index = args.rerun.rpartition(":")
    if not sep or not index.isdigit() or not variant:
        raise ScenarioError("--rerun", "", "VARIANT:INDEX (e.g. v10:17)", args.rerun)
    if not args.out:
        raise ScenarioError("--rerun", "--out", "the run directory to write the sample to")
    from ..studies.montecarlo.redraw import definition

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
    -v), ``--out`` defaulting to results/<name>, and SIGINT and SIGTERM as Ctrl-C while
    ``call(out)`` runs; returns (out, what call returned)."""
    if args.workers is not None and args.workers < 1:
        raise ScenarioError("--workers", "", "an integer >= 1", args.workers)
    if not args.verbose:
        import distributed  # noqa: F401 - importing it sets its loggers up; quieten them after

        logging.getLogger("distributed").setLevel(logging.ERROR)
    from ..output.safefiles import safe_name

    out = args.out or f"results/{safe_name(name)}"

    with _signals_as_ctrl_c():
        return out, call(out)


@contextlib.contextmanager
def _signals_as_ctrl_c():
    """SIGINT and SIGTERM raise KeyboardInterrupt while the block runs, the handlers put
    back after: also when the command was started with SIGINT ignored (a shell does that
    to a background job), so a signal ends a study as it ends a run."""
    def on_signal(signum, frame):
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _cmd_calibrate(args) -> int:
    from ..studies import calibration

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
    from ..studies.montecarlo import sensitivity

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
        from ..studies.verification import fe_convergence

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
    from ..runs.bench import format_report, run_bench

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
