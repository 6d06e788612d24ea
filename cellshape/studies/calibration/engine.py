"""Running a calibration: pyABC's ABC-SMC on Dask, its history, resuming, the results.

The forward model of a particle (one parameter set) is `TransitModel`: its transits for
each group, run one after another in one Dask task with `montecarlo.run_sample`, then the
calibration's statistics of them.  pyABC (`pyabc.ABCSMC`) proposes the particles, runs
the model through its `DaskDistributedSampler` and keeps every population in an SQLite
history, ``DIR/history.db``.  The populations are run one `ABCSMC.run` call at a time, so
each ends with a progress line and a stop can fall between two of them; a re-run of the
same command continues from the history's last population (pyABC's ``load``), which is
also how an interrupted or killed calibration resumes.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import os
import sys
import time as wallclock
from pathlib import Path

import numpy as np

from ...support.errors import OutputConflictError, OutputError, ScenarioError
from ...output.manifest import read_json_nofollow
from ...output.safefiles import output_error, write_json_atomic
from . import statistics as st
from .spec import (DEFINITION_FILE, HISTORY_FILE, KIND, LOCK_FILE, OUTPUTS, POSTERIOR_FILE,
                   PREDICTIVE_FILE, SUMMARY_FILE, Calibration, prior_bounds, rv_spec, transit)

#: Salt of the posterior predictive's transit seeds (the particles' transits use 0).
PREDICTIVE_SALT = 1


def require_pyabc():
    """pyABC, or a one-line error naming the extra that installs it (exit 2)."""
    try:
        import pyabc
    except ImportError:
        raise ScenarioError("cellshape calibrate", "", "pyABC installed: pip install -e "
                            "'.[calibrate]' (the optional extra; it pulls pyABC and its "
                            "dependencies)") from None
    return pyabc


@dataclasses.dataclass(frozen=True)
class TransitModel:
    """A particle's forward model: plain data, so that it pickles to any Dask worker."""

    calibration: Calibration

    def simulate(self, parameters: dict, salt: int = 0) -> list[dict]:
        """The particle's transits: `transits_per_particle` per group, as table rows (a
        failed run is a row with ``status`` and NaN values)."""
        from ..montecarlo.execution import run_sample

        cal = self.calibration
        rows = []
        for group in cal.groups:
            for i in range(cal.transits_per_particle):
                data, seed = transit(cal, group, parameters, i, salt)
                r = run_sample(data, seed, list(OUTPUTS), f"{cal.source} [{group.name}, "
                               f"transit {i}]")
                if r["status"] == "completed":
                    row = st.simulated_row(group.name, r["outputs"])
                    row["max_fallback_um"] = r["outputs"].get("max_fallback")
                else:
                    row = {"group": group.name, "phase3": math.nan}
                row["status"] = r["status"]
                rows.append(row)
        return rows

    def __call__(self, parameters) -> dict:
        rows = self.simulate(dict(parameters))
        ok = [r for r in rows if r["status"] == "completed"]
        stats = self.calibration.summarise(st.table(ok)) if ok else {}
        out = {k: stats.get(k, math.nan) for k in self.calibration.observed_statistics}
        out["failed_transits"] = len(rows) - len(ok)      # not in the distance: x_0 lacks it
        return out


def check_out(out: Path, cal: Calibration) -> bool:
    """Whether `out` holds this calibration (resume); refuse anything else but an absent
    or empty directory (exit 2, nothing written)."""
    try:
        entries = os.listdir(out)
    except FileNotFoundError:
        return False
    except NotADirectoryError:
        raise OutputError(str(out), "exists and is not a directory") from None
    except OSError as err:
        raise output_error(err, out) from None
    if not entries:
        return False
    definition = read_json_nofollow(out / DEFINITION_FILE)
    if not isinstance(definition, dict) or definition.get("kind") != KIND:
        raise OutputConflictError(str(out), f"is not empty and not a calibration's directory "
                                  f"(no {DEFINITION_FILE}); refusing to write into it: choose "
                                  "another --out")
    if definition.get("fingerprint") != cal.fingerprint:
        raise OutputConflictError(str(out), f"holds a calibration of another definition "
                                  f"({definition.get('source')}, fingerprint "
                                  f"{definition.get('fingerprint')}; this file's is "
                                  f"{cal.fingerprint}): choose another --out")
    return True


def _lock(out: Path) -> int:
    from ..montecarlo.directory import _lock as lock_directory

    return lock_directory(out, LOCK_FILE, "calibrate")


def _definition(cal: Calibration) -> dict:
    return {"kind": KIND, "name": cal.name, "source": cal.source, "base": cal.base,
            "fingerprint": cal.fingerprint, "seed": cal.seed,
            "groups": [g.name for g in cal.groups],
            "priors": {k: d.spec() for k, d in cal.priors.items()},
            "observed": {k: v for k, v in cal.observed.items() if k != "summaries"},
            "observed_statistics": cal.observed_statistics,
            "standard_errors": cal.standard_errors, "statistics": cal.statistics_spec,
            "transits_per_particle": cal.transits_per_particle, "population": cal.population}


def _abc(pyabc, cal: Calibration, client):
    """The ABCSMC object: priors, distance, sampler."""
    rvs = {}
    for key, dist in cal.priors.items():
        name, args, kwargs = rv_spec(dist)
        rvs[key] = pyabc.RV(name, *args, **kwargs)
    sampler = pyabc.sampler.DaskDistributedSampler(client, batch_size=1)
    return pyabc.ABCSMC(TransitModel(cal), pyabc.Distribution(**rvs), _distance(pyabc, cal),
                        population_size=cal.population, sampler=sampler)


def _distance(pyabc, cal: Calibration):
    """Aggregates: each statistic in its own standard error; transits: each statistic in
    its spread over the last population (sd; the package docstring says why not MAD)."""
    if cal.standard_errors is not None:
        return pyabc.PNormDistance(p=2, fixed_weights={k: 1.0 / se for k, se in
                                                       cal.standard_errors.items()})
    return pyabc.AdaptivePNormDistance(p=2, scale_function=pyabc.distance.standard_deviation)


class _ProgressLines(logging.Handler):
    """One line per population from pyABC's log records ("t: 3, eps: ..." when a
    population starts, "Accepted: 100 / 412 = ..., ESS: ..." when it ends); pyABC's
    other records are dropped (warnings go on to stderr)."""

    def __init__(self, cal: Calibration, say, start: float, first: int):
        super().__init__(logging.INFO)
        self.cal, self.say, self.start = cal, say, start
        self.t, self.eps, self.transits = first - 1, math.nan, 0

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            self.say(f"pyABC: {text}")
            return
        try:
            if text.startswith("t: ") and ", eps: " in text:
                t, eps = text[3:].rstrip(".").split(", eps: ")
                self.t, self.eps = int(t), float(eps)
            elif text.startswith("Accepted: "):
                counts, ess = text[len("Accepted: "):].rstrip(".").split(", ESS: ")
                accepted, rest = counts.split(" / ")
                sets = int(rest.split(" = ")[0])
                self.transits += sets * self.cal.transits_per_particle * len(self.cal.groups)
                row = {"population": self.t + 1, "epsilon": self.eps,
                       "particles": int(accepted), "parameter_sets": sets,
                       "acceptance_rate": int(accepted) / max(sets, 1), "ess": float(ess),
                       "transits": self.transits}
                self.say(_line(row, self.cal, wallclock.perf_counter() - self.start))
        except ValueError:          # a message of another form: not ours to show
            pass


def _stop_reason(pyabc, history, cal: Calibration, elapsed: float) -> str:
    done = history.max_t + 1
    if done >= cal.max_populations:
        return "completed"
    if cal.max_walltime_min is not None and elapsed >= 60 * cal.max_walltime_min:
        return f"stopped: wall-time cap of {cal.max_walltime_min:g} min"
    rows = _populations(pyabc, history, cal)
    if rows and rows[-1]["acceptance_rate"] < cal.min_acceptance_rate:
        return (f"stopped: acceptance rate {rows[-1]['acceptance_rate']:.3g} below "
                f"{cal.min_acceptance_rate:g}")
    return f"stopped after {done} populations (pyABC's stopping rule)"


def run(cal: Calibration, out_dir: str | Path, *, workers: int | None = None,
        scheduler: str | None = None, progress: bool = True, plots: bool = True,
        figure_options=None) -> dict:
    """Run (or resume) the calibration `cal` into `out_dir`; returns the summary."""
    pyabc = require_pyabc()
    from ..montecarlo.execution import _kill_local_workers, _open_client

    out = Path(out_dir)
    resume = check_out(out, cal)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise output_error(err, out) from None
    lock = _lock(out)
    start = wallclock.perf_counter()
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if progress else (lambda t: None)
    for name in ("ABC", "pyabc"):
        logging.getLogger(name).setLevel(logging.WARNING)
    try:
        if not resume:
            write_json_atomic(out / DEFINITION_FILE, _definition(cal))
        client, cluster, n_workers = _open_client(workers, scheduler)
        interrupted = False
        try:
            abc = _abc(pyabc, cal, client)
            db = f"sqlite:///{(out / HISTORY_FILE).resolve()}"
            history = _history(pyabc, out / HISTORY_FILE)
            if history is not None and history.max_t >= -1 and history.id is not None:
                abc.load(db, history.id)
                done = abc.history.max_t + 1
                say(f"{cal.name}: resuming after population {done} of {cal.max_populations} "
                    f"({out / HISTORY_FILE})")
            else:
                abc.new(db, cal.observed_statistics)
                done = 0
                say(f"{cal.name}: ABC-SMC, {len(cal.priors)} parameters, {cal.population} "
                    f"particles, {cal.transits_per_particle} transits per group and particle, "
                    f"{n_workers} worker{'s' if n_workers != 1 else ''}")
            remaining = cal.max_populations - (abc.history.max_t + 1)
            if remaining > 0:
                from datetime import timedelta

                cap = (None if cal.max_walltime_min is None
                       else timedelta(minutes=cal.max_walltime_min))
                handler = _ProgressLines(cal, say, start, first=abc.history.max_t + 1)
                logger = logging.getLogger("ABC")      # pyABC's own handler prints every
                saved = logger.handlers, logger.level, logger.propagate   # record: ours
                logger.handlers, logger.level, logger.propagate = [handler], logging.INFO, False
                try:
                    abc.run(max_nr_populations=remaining, max_walltime=cap,
                            min_acceptance_rate=cal.min_acceptance_rate)
                finally:
                    logger.handlers, logger.level, logger.propagate = saved
            stopped = _stop_reason(pyabc, abc.history, cal, wallclock.perf_counter() - start)
            if abc.history.max_t < 0:
                raise OutputError(str(out), "no population completed")
            summary = _results(pyabc, cal, abc.history, out, stopped,
                               wallclock.perf_counter() - start, client, plots, figure_options)
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            if interrupted and cluster is not None:
                _kill_local_workers(cluster)
            with contextlib.suppress(Exception):
                client.close()
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()
    finally:
        os.close(lock)
    return summary


def _history(pyabc, path: Path):
    """The history of an earlier invocation, or None (no file, or no run stored in it)."""
    if not path.is_file():
        return None
    history = pyabc.History(f"sqlite:///{path.resolve()}")
    try:
        runs = history.all_runs()
    except Exception:  # noqa: BLE001 - a file SQLite cannot read
        raise OutputError(str(path), "is not a readable pyABC history (SQLite): move it away "
                          "to start again") from None
    if not runs:
        return None
    history.id = max(r.id for r in runs)
    return history


def _populations(pyabc, history, cal: Calibration) -> list[dict]:
    """One row per completed population: epsilon, parameter sets simulated, acceptance,
    effective sample size, transits simulated, wall time."""
    from pyabc.weighted_statistics import effective_sample_size

    table = history.get_all_populations()
    rows = []
    per_set = cal.transits_per_particle * len(cal.groups)
    for _, r in table.iterrows():
        t = int(r["t"])
        if t < 0:
            continue
        _, w = history.get_distribution(m=0, t=t)
        rows.append({"population": t + 1, "epsilon": float(r["epsilon"]),
                     "parameter_sets": int(r["samples"]), "particles": int(r["particles"]),
                     "acceptance_rate": float(r["particles"]) / max(int(r["samples"]), 1),
                     "ess": float(effective_sample_size(w)),
                     "transits": int(r["samples"]) * per_set,
                     "wall_time_s": float(r["wall_time"]) if r["wall_time"] is not None
                     else None})
    return rows


def _line(row: dict, cal: Calibration, elapsed: float) -> str:
    return (f"population {row['population']}/{cal.max_populations}: epsilon "
            f"{row['epsilon']:.4g}, {row['particles']} particles of {row['parameter_sets']} "
            f"parameter sets ({row['acceptance_rate']:.0%} accepted), ESS {row['ess']:.1f}, "
            f"{row['transits']} transits this run, {elapsed / 60:.1f} min")


def weighted_quantiles(values: np.ndarray, weights: np.ndarray, qs) -> np.ndarray:
    """Quantiles of a weighted sample (the inverse of its weighted empirical CDF, with the
    mass of each point centred on it)."""
    order = np.argsort(values)
    v, w = values[order], weights[order] / weights.sum()
    cdf = np.cumsum(w) - 0.5 * w
    return np.interp(qs, cdf, v)


def _results(pyabc, cal: Calibration, history, out: Path, stopped: str, wall: float, client,
             plots: bool, figure_options) -> dict:
    df, w = history.get_distribution(m=0, t=history.max_t)
    keys = list(cal.priors)
    w = np.asarray(w, float)
    table = df[keys].copy()
    table["weight"] = w / w.sum()
    _write_csv(out / POSTERIOR_FILE, table)
    populations = _populations(pyabc, history, cal)
    calibration_sets = int(history.get_all_populations().query("t == -1")["samples"].sum())
    parameters = {}
    for key in keys:
        x = df[key].to_numpy(float)
        q = weighted_quantiles(x, w, [0.05, 0.25, 0.5, 0.75, 0.95])
        lo, hi = prior_bounds(cal.priors[key])
        mean = float(np.average(x, weights=w))
        entry = {"mean": mean, "median": float(q[2]),
                 "sd": float(np.sqrt(np.average((x - mean) ** 2, weights=w))),
                 "ci50": [float(q[1]), float(q[3])], "ci90": [float(q[0]), float(q[4])],
                 "prior": cal.priors[key].spec(), "prior_range": [lo, hi],
                 "ci90_over_prior_width": float((q[4] - q[0]) / (hi - lo))}
        if cal.truth is not None and key in cal.truth:
            t = cal.truth[key]
            entry["truth"] = t
            entry["truth_in_ci50"] = bool(q[1] <= t <= q[3])
            entry["truth_in_ci90"] = bool(q[0] <= t <= q[4])
            entry["truth_quantile"] = float(np.sum(w[x <= t]) / w.sum())
        parameters[key] = entry
    sets = sum(p["parameter_sets"] for p in populations) + calibration_sets
    per_set = cal.transits_per_particle * len(cal.groups)
    stats = history.get_weighted_sum_stats(t=history.max_t)[1]
    failed = int(sum(s.get("failed_transits", 0) for s in stats))
    summary = {"kind": KIND, "name": cal.name, "source": cal.source, "fingerprint": cal.fingerprint,
               "status": stopped, "method": "ABC-SMC (pyABC "
               f"{pyabc.__version__}): {'PNormDistance weighted by 1/se' if cal.standard_errors else 'AdaptivePNormDistance (p = 2, sd scales)'}, median epsilon",
               "groups": [g.name for g in cal.groups], "population": cal.population,
               "transits_per_particle": cal.transits_per_particle,
               "populations": populations, "parameters": parameters,
               "simulations": {"parameter_sets": sets, "of_which_prior_calibration": calibration_sets,
                               "transits": sets * per_set,
                               "failed_transits_in_final_population": failed},
               "wall_time_s_this_invocation": wall,
               "observed": {k: v for k, v in cal.observed.items() if k != "summaries"},
               "observed_statistics": cal.observed_statistics,
               "standard_errors": cal.standard_errors}
    if cal.predictive and client is not None:
        summary["predictive"] = _predictive(cal, df, w, out, client)
    write_json_atomic(out / SUMMARY_FILE, summary)
    if plots:
        from .plots import write_plots

        write_plots(cal, summary, out, figure_options)
    return summary


def _predictive(cal: Calibration, df, w: np.ndarray, out: Path, client) -> dict:
    """Simulate `cal.predictive` posterior draws (by weight), `transits_per_particle`
    transits per group each, with fresh seeds; write the transits to predictive.csv and
    return their statistics."""
    rng = np.random.default_rng(np.random.SeedSequence(cal.seed, spawn_key=(PREDICTIVE_SALT,)))
    picks = rng.choice(len(df), size=cal.predictive, p=w / w.sum())
    model = TransitModel(cal)
    draws = [{k: float(df.iloc[i][k]) for k in cal.priors} for i in picks]
    futures = [client.submit(model.simulate, d, PREDICTIVE_SALT, pure=False) for d in draws]
    rows = []
    per_draw = []
    for j, (d, fut) in enumerate(zip(draws, futures)):
        sim = fut.result()
        for r in sim:
            r.update({"draw": j, **d})
        rows += sim
        ok = [r for r in sim if r["status"] == "completed"]
        per_draw.append(cal.summarise(st.table(ok)) if ok else {})
    import pandas as pd

    frame = pd.DataFrame(rows)
    _write_csv(out / PREDICTIVE_FILE, frame)
    statistics = {}
    for key, x0 in cal.observed_statistics.items():
        values = np.array([p.get(key, math.nan) for p in per_draw], float)
        values = values[np.isfinite(values)]
        if not values.size:
            continue
        statistics[key] = {"observed": x0, "predictive_median": float(np.median(values)),
                           "predictive_90": [float(v) for v in np.percentile(values, [5, 95])],
                           "observed_quantile": float(np.mean(values <= x0))}
    return {"draws": cal.predictive, "transits": len(rows),
            "failed": int(sum(r["status"] != "completed" for r in rows)),
            "statistics": statistics}


def _write_csv(path: Path, frame) -> None:
    """A DataFrame as CSV, written atomically (`manifest.write_atomic`)."""
    from ...output.manifest import write_atomic

    write_atomic(path, lambda fh: fh.write(frame.to_csv(index=False).encode("utf-8")))


def read_summary(directory: str | Path) -> dict:
    return json.loads((Path(directory) / SUMMARY_FILE).read_text(encoding="utf-8"))


def describe(summary: dict) -> list[str]:
    """Lines for the terminal: the status, then per parameter its posterior."""
    sims = summary["simulations"]
    lines = [f"{summary['name']}: {summary['status']} after {len(summary['populations'])} "
             f"populations, {sims['parameter_sets']} parameter sets, {sims['transits']} "
             f"transits ({sims['failed_transits_in_final_population']} failed in the final "
             "population)"]
    for key, p in summary["parameters"].items():
        line = (f"{key}: median {p['median']:.4g}, 50% [{p['ci50'][0]:.4g}, {p['ci50'][1]:.4g}], "
                f"90% [{p['ci90'][0]:.4g}, {p['ci90'][1]:.4g}] "
                f"({p['ci90_over_prior_width']:.0%} of the prior's width)")
        if "truth" in p:
            line += f"; truth {p['truth']:.4g} {'inside' if p['truth_in_ci90'] else 'OUTSIDE'} the 90% interval"
        lines.append(line)
    return lines


def synthesise(path: str | Path, parameters: dict, n: int, seed: int,
               out_csv: str | Path | None = None) -> list[dict]:
    """Synthetic observed data: `n` transits per group of the calibration file `path`
    (its base, variants and set; its own observed data are not read) at `parameters`
    (key path -> value), through the calibration's forward model with the root seed
    `seed` (use one the calibration does not).  Written to `out_csv` in the observed
    format when given, with the scenario's tolerance and frame interval as metadata (and
    without a group column for a scenario base: its one group is compared with every
    variant of a Monte Carlo the file is given to)."""
    from ...scenario import shipped, yamlfile
    from ..montecarlo import observed as obs
    from .spec import from_data

    path = shipped.resolve(path)
    raw = dict(yamlfile.read(path))
    base = yamlfile.read(Path(path).parent / raw["base"])
    names = (raw.get("variants") or list(base.get("variants") or {})) \
        if isinstance(base, dict) and ("variants" in base or "samples" in base) else [obs.NO_GROUP]
    raw["observed"] = {"summaries": {g: {"p_phase3": {"value": 0.5, "se": 1.0}} for g in names}}
    raw["statistics"] = ["phase3"]
    raw.pop("truth", None)
    cal = dataclasses.replace(from_data(raw, Path(path)), seed=int(seed),
                              transits_per_particle=int(n))
    rows = [r for r in TransitModel(cal).simulate(dict(parameters), salt=2)]
    if out_csv is not None:
        from ...scenario.schema import from_data as scenario_from_data

        s = scenario_from_data(dict(cal.groups[0].data), cal.source)
        metadata = {"source": f"synthetic: {n} transits per group of {Path(path).name} at "
                    + ", ".join(f"{k} = {v:g}" for k, v in parameters.items())
                    + f", seed {seed}", "tolerance_um": f"{s.phases.tolerance:g}",
                    "frame_interval_min": f"{s.time.dt * s.time.output_every:g}"}
        keep = ("phase3", "phase1_min", "phase2_min", "phase3_min", "phase4_min",
                "transit_min") + (() if names == [obs.NO_GROUP] else ("group",))
        obs.write(out_csv, [{k: v for k, v in r.items() if k in keep}
                            for r in rows if r["status"] == "completed"], metadata)
    return rows
