"""SIGINT and SIGTERM around the parts of a command that write a directory.

- `signals_deferred`: both held back around a short commit (renames, summary.json), and
  delivered when it ends (`signal_pending`: one is waiting);
- `signals_noted`: both only noted (restored by `restore_handlers`), for a part that acts
  on them between its steps;
- `call_interruptibly`: a long part that cannot be stopped at any instant from inside
  (matplotlib drawing, a GIF encoder, a pool of processes) runs in a forked child in its
  own process group; at a signal the parent kills the whole group (within ~0.05 s) and
  raises KeyboardInterrupt, so nothing it was writing survives the parent's clean-up.

Imports only the standard library.
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: How often (s) the parent looks at its child and at the signals it noted.
POLL = 0.05


@contextlib.contextmanager
def signals_deferred():
    """SIGINT and SIGTERM held back (delivered on exit) around a short commit of a
    directory, so that no signal cuts it in the middle."""
    sigs = set(SIGNALS)
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, OSError, ValueError):     # not POSIX
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def signal_pending() -> bool:
    """True if a SIGINT or SIGTERM is held back (`signals_deferred`) and not yet delivered."""
    try:
        return bool(signal.sigpending() & set(SIGNALS))
    except (AttributeError, OSError):
        return False


def signals_noted(noted: list) -> dict:
    """SIGINT and SIGTERM only append their number to `noted` (in the main thread; elsewhere
    nothing changes), for a part that acts on them between its steps: raised inside a
    library's bookkeeping (a weakref callback) a handler's exception would be lost, with a
    traceback printed.  Returns the handlers replaced, for `restore_handlers`."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, lambda signum, frame: noted.append(signum))
            for sig in SIGNALS}


def restore_handlers(previous: dict) -> None:
    """Put back the signal handlers `signals_noted` replaced."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def can_fork() -> bool:
    import multiprocessing

    return (threading.current_thread() is threading.main_thread()
            and "fork" in multiprocessing.get_all_start_methods())


def call_interruptibly(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a forked child (its own process group); its result, or
    its exception raised here.

    Meanwhile a SIGINT or SIGTERM to this process kills the child and everything it
    started (SIGKILL to the group) and raises KeyboardInterrupt here, within `POLL`
    seconds.  The result and the exception must pickle.  Where processes cannot be
    forked (or off the main thread) `fn` runs in this process.
    """
    if not can_fork():
        return fn(*args, **kwargs)
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)
    noted: list[int] = []
    previous = signals_noted(noted)          # the main thread: `can_fork`
    child = None
    try:
        # not a daemon: the child may start processes of its own (the figures, a GIF pool)
        child = ctx.Process(target=_child, args=(fn, args, kwargs, send), daemon=False)
        child.start()
        send.close()
        with contextlib.suppress(OSError):
            os.setpgid(child.pid, child.pid)   # also done by the child: no race either way
        while True:
            if noted:
                raise KeyboardInterrupt
            if receive.poll(POLL):
                ok, value = receive.recv()
                child.join()
                if ok:
                    return value
                raise value
            if not child.is_alive() and not receive.poll(0):
                raise RuntimeError(f"the drawing process ended with exit code {child.exitcode}")
    finally:
        if child is not None and child.pid is not None:
            _kill_group(child)
        receive.close()
        restore_handlers(previous)


def _kill_group(child) -> None:
    if child.is_alive():
        try:
            os.killpg(child.pid, signal.SIGKILL)
        except OSError:
            child.kill()
    child.join()
    with contextlib.suppress(OSError):      # its own children, killed with it: gone
        os.killpg(child.pid, signal.SIGKILL)


def _child(fn, args, kwargs, conn) -> None:
    with contextlib.suppress(OSError):
        os.setpgrp()
    # the parent handles Ctrl-C and SIGTERM and ends this group
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        result = (True, fn(*args, **kwargs))
    except BaseException as err:          # noqa: BLE001 (sent to the parent, raised there)
        result = (False, err)
    try:
        conn.send(result)
    except Exception as err:              # a result or an exception that cannot be pickled
        conn.send((False, RuntimeError(f"{type(result[1]).__name__}: {result[1]} ({err})")))
    conn.close()
