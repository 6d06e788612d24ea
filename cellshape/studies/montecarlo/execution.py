"""Running a Monte Carlo on Dask: one sample's work, the cluster, streaming the results."""
from __future__ import annotations

import asyncio
import contextlib
import copy
import logging
import os
import time as wallclock
from pathlib import Path
from typing import Sequence

from ...scenario import schema as sc
from ...support.errors import MonteCarloError, OutputError, ScenarioError
from ...output.manifest import write_atomic
from ...output.safefiles import jsonable, output_error, write_json_atomic
from ...output.progress import Progress
from ...runs.warmup import warm_up
from .plots import write_plots
from .spec import CELL_OUTPUTS, MAX_SAMPLES, MonteCarlo, Sample
from .directory import _lock, check_out
from .store import (LOCK_FILE, MC_KIND, SAMPLES_FILE, SUMMARY_FILE, _Appender, read_samples,
                    repair as repair_store)
from .summary import summarise

log = logging.getLogger(__name__)
IN_FLIGHT_PER_WORKER = 4


def run_sample(scenario_data: dict, seed: int, outputs: Sequence[str],
               source: str = "<sample>", keep: Sequence[str] = ()) -> dict:
    """Build and run one scenario from plain data; never raises.

    scenario_data : explicit scenario data (as `Scenario.to_dict`); seed : the run's seed;
    outputs : keys of the run summary to return.  Returns ``{status, error, outputs,
    wall_time_s}``; status is the run's (``completed``, ``failed``, ``interrupted``) or
    ``error`` if building or running raised (the message is in ``error``).
    """
    start = wallclock.perf_counter()
    try:
        from ...runs.runner import run as run_scenario

        warm_up()    # once a worker process (a no-op after the first sample)
        scenario = sc.from_data(copy.deepcopy(scenario_data), source)
        summary, record = run_scenario(scenario, None, seed=seed, gif=False, plots=False,
                                       progress=False, fields_read=False)
        status = summary["status"]
        error = summary.get("reason") if status != "completed" else None
        values = {k: jsonable(_output(summary, k)) for k in outputs}
        artefacts = {"timeseries": _timeseries_gz(record)} if "timeseries" in keep else {}
    except Exception as err:  # noqa: BLE001 - a failed sample is data, the run goes on
        status, error, values, artefacts = "error", f"{type(err).__name__}: {err}", None, {}
    return {"status": status, "error": error, "outputs": values,
            "wall_time_s": wallclock.perf_counter() - start, "artefacts": artefacts}


def _timeseries_gz(record) -> bytes:
    """The run's timeseries.csv (the bytes `cellshape run` writes), gzip-compressed."""
    import gzip

    from ...output.csvrows import _csv_line

    text = "".join(_csv_line(row) for row in [record.columns] + record.rows)
    return gzip.compress(text.encode("utf-8"), mtime=0)


def artefact_path(out: Path, variant: str, index: int, kind: str = "timeseries") -> Path:
    """Where a kept artefact of sample `index` of `variant` is stored in the directory."""
    from ...output.safefiles import safe_name

    return Path(out) / kind / safe_name(variant) / f"{int(index):06d}.csv.gz"



def _output(summary: dict, key: str):
    """The run summary's value `key`; for a per-cell value (`CELL_OUTPUTS`), one per cell."""
    if key in CELL_OUTPUTS:
        return [cell.get(key) for cell in summary.get("cells") or []]
    return summary.get(key)


#: Dask settings of the local cluster's workers (the same as ``docs/dask/cellshape.yaml``,
#: for workers started by the user for ``--scheduler``: README).
#:
#: - Dask's statistical profiler samples a worker's stack every 10 ms and keeps one call
#:   tree a second for the last 1000 s (``profile_history`` and ``profile_keys_history``):
#:   ~30 KB a tree for our call stacks, ~100 MB a worker after 1000 s of work.  Off.
#: - A Nanny starts its worker with ``MALLOC_TRIM_THRESHOLD_=65536`` (Dask's default
#:   ``pre-spawn-environ``, to return freed memory to the system at once).  Set explicitly,
#:   it also fixes glibc's mmap threshold at 128 KB, so every array of a step above that
#:   (the strain, the velocity gradient: 170-230 KB on the SNB10 mesh) is a fresh mmap
#:   whose pages the kernel faults in and zeroes: the workers spent 22-24% of their CPU
#:   time in the kernel (``/proc/PID/stat``), and 300 V = 10 samples on 2 workers took
#:   43.6 s wall (22.5 s system time) against 34.2 s (1.9 s) with the variable unset (the
#:   samples identical; 2-core machine).  Unset (None: Dask leaves it out),
#:   glibc's dynamic thresholds keep such blocks on the heap.
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                       "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def _open_client(workers: int | None, scheduler: str | None):
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, ValueError) as err:
            raise MonteCarloError("--scheduler", scheduler, f"the address of a running Dask "
                                  f"scheduler ({type(err).__name__}: {err})") from None
        try:
            client.wait_for_workers(1, timeout=120)
        except TimeoutError:
            client.close()
            raise MonteCarloError("--scheduler", scheduler, "a scheduler with at least one "
                                  "worker (none joined within 120 s)") from None
        return client, None, max(1, sum(client.nthreads().values()))
    n = workers or os.cpu_count() or 1
    warm_up()        # compile (or load) the kernels here, before the workers read the cache
    import dask

    # Without LOCAL_WORKER_CONFIG a worker grew from ~240 MB to 310 MB over 2000 samples;
    # each Nanny hands the config of its creation to its worker process (also on restart).
    # No dashboard; the scheduler's small HTTP server (health routes) on a free local port.
    with dask.config.set(LOCAL_WORKER_CONFIG):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    return Client(cluster), cluster, n


def run(mc: MonteCarlo, out_dir: str | Path, *, samples: int | None = None,
        workers: int | None = None, scheduler: str | None = None,
        variants: Sequence[str] | None = None, progress: bool | None = None,
        plots: bool = True, repair: bool = False,
        figure_options=None) -> dict:
    """Run (or resume) the Monte Carlo `mc` on Dask, streaming samples to `out_dir`.

    samples : samples per variant (default the file's); workers : processes of the local
    cluster (default os.cpu_count()); scheduler : address of an existing Dask scheduler
    (instead of a local cluster); variants : names to run (default all).  `out_dir` must
    be absent, empty or a store of this Monte Carlo (`directory.check_out`: nothing is
    written otherwise).  Samples already in ``out_dir/samples.jsonl`` are verified and
    skipped; a bad record stops the run (`OutputError`) unless ``repair``: then the bad
    records are dropped and their samples run again.  Writes summary.json (and plots,
    in the formats and dpi of `figure_options`, a `plotting.FigureOptions`; default png)
    from every sample in the file (with the table of ``mc.observed`` against the
    variants, `summary.observed_table`), and returns the summary; when interrupted, the
    summary.json only (the local workers killed), then raises KeyboardInterrupt.
    """
    out = Path(out_dir)
    names = mc.select(variants)
    n = mc.samples if samples is None else int(samples)
    if not 1 <= n <= MAX_SAMPLES:
        raise ScenarioError("--samples", "", f"an integer in [1, {MAX_SAMPLES}]", n)
    source = Path(mc.source)
    own = (source.name,) if source.parent.resolve() == out.resolve() else ()
    check_out(out, own)                  # before anything is written: a foreign
    try:                                 # directory is left as it was
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(str(out), "exists and is not a directory") from None
    except OSError as err:
        raise output_error(err, out) from None
    path = out / SAMPLES_FILE
    lock = _lock(out)
    try:
        check_out(out, own + (LOCK_FILE,))                   # and again under the lock
        if repair:
            repair_store(path, mc.fingerprints, mc.seed)
        records = read_samples(path, variants=mc.fingerprints, root_seed=mc.seed,
                               truncate_torn=True)
        done: set[tuple[str, int]] = set()
        failed = 0
        for r in records:
            if r["variant"] in names and r["index"] < n:
                done.add((r["variant"], r["index"]))
                failed += r["status"] != "completed"
        del records
        todo = [(v, i) for v, i in mc.plan(names, n) if (v, i) not in done]
        total = n * len(names)
        interrupted = False
        if todo:
            interrupted = _execute(mc, todo, path, workers, scheduler,
                                   Progress(total, progress, unit="samples", done=len(done)),
                                   failed)
        summary = summarise(mc, read_samples(path, variants=mc.fingerprints, root_seed=mc.seed), n)
        try:
            write_json_atomic(out / SUMMARY_FILE, {"kind": MC_KIND, **summary})
            if plots and not interrupted:      # seconds of drawing: a re-run draws them
                write_plots(mc, summary, out, n, options=figure_options)
        except OSError as err:
            raise output_error(err) from None
    finally:
        os.close(lock)
    if interrupted:
        raise KeyboardInterrupt
    return summary


def _execute(mc: MonteCarlo, todo: list, path: Path, workers, scheduler, bar: Progress,
             failed: int) -> bool:
    """Submit `todo` with a bounded number in flight; append each result as it arrives."""
    from concurrent.futures import CancelledError

    from distributed import as_completed

    appender = _Appender(path)
    client, cluster, n_workers = _open_client(workers, scheduler)
    noise = _ReconnectNoise()            # a lost scheduler gives our one line, not Dask's
    logging.getLogger("distributed.client").addFilter(noise)
    pending = iter(todo)
    interrupted = False
    meta: dict[str, Sample] = {}
    ac = as_completed()

    def submit() -> bool:
        try:
            v, i = next(pending)
        except StopIteration:
            return False
        s = mc.sample(v, i)
        key = f"cellshape-mc-{mc.variants[v].fingerprint[:8]}-{v}-{i}"
        future = client.submit(run_sample, s.data, s.seed, list(mc.outputs),
                               f"{mc.source} [variant {v}, sample {i}]", list(mc.keep),
                               key=key, pure=False)
        meta[future.key] = s
        ac.add(future)
        return True

    try:
        for _ in range(IN_FLIGHT_PER_WORKER * n_workers):
            if not submit():
                break
        for future in ac:
            s = meta.pop(future.key)
            try:
                result = future.result()
            except CancelledError as err:
                lost = "scheduler-connection-lost" in str(err)
                why = ("the connection to the scheduler was lost" if lost else
                       " ".join(str(err).split()))
                raise MonteCarloError(str(path), "", "a cluster that keeps the tasks (Dask "
                                      f"cancelled sample {s.index} of {s.variant}: {why}); "
                                      "the finished samples are saved: re-run the same "
                                      "command to resume") from None
            except Exception as err:  # noqa: BLE001 - e.g. KilledWorker: record, go on
                result = {"status": "error", "error": f"{type(err).__name__}: {err}",
                          "outputs": None, "wall_time_s": None}
            del future
            if result["status"] != "interrupted":          # an interrupted run is redone
                for kind, data in (result.get("artefacts") or {}).items():   # before its record
                    target = artefact_path(path.parent, s.variant, s.index, kind)
                    try:
                        target.parent.mkdir(parents=True, exist_ok=True)
                        write_atomic(target, lambda fh, data=data: fh.write(data))
                    except OSError as err:
                        raise output_error(err, target) from None
                appender.write({"variant": s.variant, "index": s.index, "seed": s.seed,
                                "definition": mc.variants[s.variant].fingerprint,
                                "parameters": s.parameters, "status": result["status"],
                                "error": result["error"], "outputs": result["outputs"],
                                "wall_time_s": result["wall_time_s"]})
                failed += result["status"] != "completed"
                bar.update(bar.done + 1, f", {failed} failed")
            submit()
        return False
    except KeyboardInterrupt:
        interrupted = True
        return True
    finally:
        bar.close()
        appender.close()
        if interrupted and cluster is not None:
            _kill_local_workers(cluster)   # their samples are redone on resume
        client.close()
        logging.getLogger("distributed.client").removeFilter(noise)
        if cluster is not None:
            cluster.close()


def _kill_local_workers(cluster) -> None:
    """SIGKILL the worker processes of this process's local cluster (its only children),
    their nannies told first not to restart them: the cluster's close after an interrupt
    then takes ~0.1 s instead of 2-4 s."""
    import multiprocessing

    for nanny in list(getattr(cluster, "workers", {}).values()):
        with contextlib.suppress(Exception):
            nanny.close_gracefully(reason="cellshape-interrupted")
    children = multiprocessing.active_children()
    for child in children:
        child.kill()
    for child in children:
        child.join(1)


class _ReconnectNoise(logging.Filter):
    """Drops what Dask's client logs when it loses its scheduler: its failed reconnection
    ("Failed to reconnect ...") and the traceback of the attempts that closing cancels.
    The run then stops with one line and the resume hint (`MonteCarloError`)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and record.exc_info[0] is not None \
                and issubclass(record.exc_info[0], asyncio.CancelledError):
            return False
        return not str(record.msg).startswith("Failed to reconnect to scheduler")
