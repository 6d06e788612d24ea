"""The animation of a run, drawn from its saved files one frame at a time.

`write_animation` reads a run directory (`rundata.load`: cells.npz, timeseries.csv and the
float32 field snapshots of ``snapshots/``, memory-mapped) and writes each frame straight to
the file, so memory does not grow with the run length.  A frame shows, in um:

- the concentration c (colour bar in the signal's unit, square-root scale: c peaks sharply
  at a source) under everything, sampled onto the frame's pixel grid by a sparse
  barycentric interpolation built once (P1 on the mesh);
- the channel walls (grey, the solid outside the channel);
- each cell filled by phenotype (fibroblast green, myofibroblast purple), its initial
  outline dashed black; sources as stars, red while secreting, grey once engulfed;
  the deformed wound subdomain (blue line); a legend outside the axes;
- optionally (``substrate=True``) a second panel with the substrate displacement |u| (um).

Formats by file extension: ``.gif`` (one global palette: the 180 levels of the colour
scale and the figure's fixed colours; the field's pixels get their level's palette index
directly, so the background is exact and shows no bands), ``.webp`` and ``.png``
(animated PNG, lossless).  Matplotlib's object API is used (`Figure` + `FigureCanvasAgg`):
no global backend is selected.  A frame is drawn by `frames.FrameRenderer`, the file
written by `encoders`.
"""
from __future__ import annotations

import os
import sys
import time as wallclock
from pathlib import Path

import numpy as np

from .encoders import GifStream, _PillowAll, _create
from .frames import FrameRenderer
from .interrupts import restore_handlers, signals_noted


def frame_indices(n_out: int, every: int = 1, max_frames: int | None = None) -> np.ndarray:
    """Output-time indices drawn: every `every`-th (and the last), thinned to `max_frames`."""
    idx = np.arange(0, n_out, max(1, int(every)))
    if n_out and idx[-1] != n_out - 1:
        idx = np.r_[idx, n_out - 1]
    if max_frames is not None and len(idx) > max_frames:
        idx = idx[np.linspace(0, len(idx) - 1, max_frames).round().astype(int)]
    return idx


_WORKER: dict = {}


def _start_worker() -> None:
    import signal

    # the parent handles Ctrl-C and SIGTERM (and terminates the pool): a worker does not
    # inherit the run's handlers, it ends silently when terminated
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _render_fragment(task) -> tuple[int, tuple[int, int], list]:
    """Worker: frames `indices` into the GIF fragment `path` (no header, no trailer)."""
    j, indices, path, fps, pal = task
    renderer = _WORKER["renderer"]
    out = GifStream(Path(path), fps, pal, whole=False, full_first=j == 0)
    pixels, size = [], None
    try:
        for k in indices:
            frame = renderer.render(int(k))
            size = (frame.shape[1], frame.shape[0])
            out.add(*renderer.gif_frame(whole=out.frames == 0 and out.full_first))
            pixels.append(renderer.pixel(_centres(renderer.run, int(k)), frame.shape))
    finally:
        out.close()
    return j, size, pixels


def _centres(run, k: int) -> np.ndarray:
    return np.array([n.mean(axis=0) for n in run.frame_nodes(k)]).reshape(-1, 2)


def idle_cores() -> int:
    """Cores this process may use besides its own (>= 1): the cores less the 1-min load
    average, this process counted as idle.  On a machine busy with other work, more
    processes only add their start-up (measured: 2 processes 10-20% slower than 1 at a
    load of 5-6 on 2 cores; ~2x quicker when the second core is free)."""
    n = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):        # not on this platform
        return n
    return max(1, min(n, round(n - load + 1)))


def _workers(n_frames: int, workers: int | None) -> int:
    """Processes drawing a GIF: one per idle core (at most 4, `idle_cores`), one for short
    animations or where processes cannot be forked (the forked child inherits the
    loaded run)."""
    import multiprocessing

    if workers is None:
        workers = min(4, idle_cores())
    if n_frames < 40 or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    return max(1, min(int(workers), n_frames // 20))


def write_animation(run_dir, path=None, *, every: int = 1, fps: float = 10.0,
                    substrate: bool = False, max_frames: int | None = None,
                    progress: bool | None = None, stream=None,
                    workers: int | None = None, should_stop=None):
    """Draw the animation of the run in `run_dir` into `path` (default DIR/animation.gif).

    The file is written under a temporary name and renamed when complete.  `every` draws
    every K-th output time (and the last); `fps` frames per second.  Returns
    (path, frames, pixels): pixels[j] holds the (row, column) of each cell's node mean in
    frame j, so a caller can check what is drawn there.  `should_stop()`, checked after
    every frame (or every finished part), ends the drawing with KeyboardInterrupt (a
    signal handler's exception can be lost in a garbage-collector callback; its flag
    is not).  A GIF of many frames is drawn by
    `workers` forked processes (default: one per idle core, at most 4), each a contiguous run of
    frames into a fragment file; the fragments are joined behind one header (the frames
    of a GIF with a global palette are independent).
    """
    from . import rundata

    run = run_dir if isinstance(run_dir, rundata.RunData) else rundata.load(run_dir)
    path = Path(path) if path is not None else run.dir / "animation.gif"
    ext = path.suffix.lower()
    formats = {".gif": "GIF", ".webp": "WEBP", ".png": "PNG", ".apng": "PNG"}
    if ext not in formats:
        from ..support.errors import ScenarioError

        raise ScenarioError("animation", str(path), "a file name ending in .gif, .webp, .png "
                            "or .apng", ext or "no extension")
    if fps <= 0:
        from ..support.errors import ScenarioError

        raise ScenarioError("--fps", "", "a number > 0", fps)
    indices = frame_indices(run.n_out, every, max_frames)
    tmp = path.with_name(f"{path.stem}.tmp{path.suffix}")
    stream = sys.stderr if stream is None else stream       # at call time (may be replaced)
    show = stream.isatty() if progress is None else progress
    n_proc = _workers(len(indices), workers) if ext == ".gif" else 1
    try:
        if n_proc > 1:
            pixels = _write_gif_parallel(run, indices, tmp, fps, substrate, n_proc, show,
                                         stream, path.name, should_stop)
        else:
            pixels = _write_serial(run, indices, tmp, fps, substrate, formats[ext], show,
                                   stream, path.name, should_stop)
    except BaseException:                 # an interrupt: no half-written file stays
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return path, len(indices), pixels


def _write_serial(run, indices, tmp: Path, fps, substrate, fmt, show, stream, name,
                  should_stop=None) -> list:
    """`write_animation` in this process; returns the pixels."""
    renderer = FrameRenderer(run, substrate=substrate)
    out = GifStream(tmp, fps, renderer.palette()) if fmt == "GIF" else _PillowAll(tmp, fps, fmt)
    start, last = wallclock.perf_counter(), 0.0
    pixels = []
    try:
        for j, k in enumerate(indices):
            frame = renderer.render(int(k))
            if fmt == "GIF":
                out.add(*renderer.gif_frame(whole=j == 0))
            else:
                out.add(frame)
            pixels.append(renderer.pixel(_centres(run, int(k)), frame.shape))
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt
            now = wallclock.perf_counter()
            if show and (now - last > 0.2 or j == len(indices) - 1):
                last = now
                stream.write(f"\rwriting {name}: frame {j + 1}/{len(indices)}  "
                             f"{now - start:5.1f}s")
                stream.flush()
    finally:
        out.close()
        if show:
            stream.write("\n")
    return pixels


def _write_gif_parallel(run, indices, tmp: Path, fps, substrate, n_proc, show, stream, name,
                        should_stop=None):
    """`write_animation`'s GIF by `n_proc` forked processes; returns the pixels."""
    import multiprocessing

    # built once, here: the forked workers inherit it (`_WORKER`)
    _WORKER["renderer"] = FrameRenderer(run, substrate=substrate)
    pal = _WORKER["renderer"].palette()
    # parts of <= ~40 frames: an interrupt is seen within a part's time (~1 s)
    chunks = [c for c in np.array_split(np.asarray(indices), max(4 * n_proc, len(indices) // 40))
              if len(c)]
    parts = [tmp.with_name(f"{tmp.name}.part{j}") for j in range(len(chunks))]
    tasks = [(j, c.tolist(), str(parts[j]), fps, pal) for j, c in enumerate(chunks)]
    start = wallclock.perf_counter()
    results, done = {}, 0
    ctx = multiprocessing.get_context("fork")
    # While the pool runs, SIGINT/SIGTERM only note the request, acted on between parts:
    # raised asynchronously inside the pool's bookkeeping (a weakref callback) the
    # handler's exception would be lost, with a traceback printed.
    noted: list[int] = []
    previous = signals_noted(noted)
    try:
        with ctx.Pool(n_proc, initializer=_start_worker) as pool:
            for j, size, pixels in pool.imap_unordered(_render_fragment, tasks):
                if noted or (should_stop is not None and should_stop()):
                    raise KeyboardInterrupt
                results[j] = (size, pixels)
                done += len(chunks[j])
                if show:
                    stream.write(f"\rwriting {name}: frame {done}/{len(indices)}  "
                                 f"{wallclock.perf_counter() - start:5.1f}s ({n_proc} processes)")
                    stream.flush()
        with _create(tmp) as fh:
            for block in GifStream.header(results[0][0], pal):
                fh.write(block)
            for part in parts:
                with open(part, "rb") as src:
                    while chunk := src.read(1 << 22):
                        fh.write(chunk)
            fh.write(b";")
            fh.flush()
            os.fsync(fh.fileno())
    finally:
        _WORKER.clear()
        restore_handlers(previous)
        for part in parts:
            part.unlink(missing_ok=True)
        if show:
            stream.write("\n")
    return [p for j in range(len(chunks)) for p in results[j][1]]
