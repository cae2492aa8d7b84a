"""Forked worker processes of a stage run (an env stepper, say): what each side does at the ends.

Part of the runner machinery (outside the cache keys): how a stage's children are started and
stopped changes no artifact.
"""

from __future__ import annotations

import os
import signal

from synth.pipeline.store import LOCK_PREFIX


def become_child() -> None:
    """What a forked worker does first: close the run locks it inherited
    (:func:`close_inherited_locks`), ignore Ctrl-C (the terminal sends it to the whole process
    group: the parent handles it and stops the child) and take SIGTERM's default (die), not the
    parent's handler."""
    close_inherited_locks()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def close_inherited_locks() -> None:
    """Close the run lock files a forked child inherited from its parent (call it first thing in the
    child): a child holding its parent's ``flock`` would make a killed run look running until the child
    is gone."""
    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.path.basename(os.readlink(f"/proc/self/fd/{fd}")).startswith(LOCK_PREFIX):
                os.close(int(fd))
        except OSError:
            pass


def stop_child(proc, conn, timeout_s: float = 5.0) -> None:
    """Stop a child serving requests on ``conn`` (a ``multiprocessing`` pipe end): ask it to finish
    (``None``), wait up to ``timeout_s``, kill it if it is still there, and close the pipe."""
    if proc.is_alive():
        try:
            conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        proc.join(timeout=timeout_s)
        if proc.is_alive():
            proc.kill()
            proc.join()
    conn.close()
